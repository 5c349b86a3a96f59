/* visemed — real-time speech animation: one program, several subcommands. */
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "visemed/visemed.h"

static const struct command {
	const char *name;
	int (*run)(int argc, char **argv);
	const char *summary;
} commands[] = {
	{"analyse", vm_cmd_analyse, "pitch and intensity track of a WAV file, as CSV"},
	{"render", vm_cmd_render, "viseme weights for a WAV and its phonemes, offline"},
	{"align", vm_cmd_align, "the phonemes recognised in a WAV, with their times"},
#ifdef VM_HAVE_ESPEAK
	{"say", vm_cmd_say, "speak text with espeak-ng and render its visemes (the demo)"},
#endif
#ifdef VM_HAVE_DAEMON
	{"serve", vm_cmd_serve, "the daemon: WebSocket sessions, 60 Hz frames, capture"},
	{"devices", vm_cmd_devices, "list the audio capture devices"},
#endif
};

static void usage(FILE *to)
{
	/* capitalised headings, unlike the commands' own: help2man takes
	 * "Usage:" and "Options:" for the man page's SYNOPSIS and OPTIONS */
	fputs("Usage: visemed COMMAND [OPTIONS] ...\n\nCommands:\n", to);
	for (size_t i = 0; i < sizeof commands / sizeof *commands; i++)
		fprintf(to, "  %-9s %s\n", commands[i].name, commands[i].summary);
	fputs("\n'visemed COMMAND --help' describes each.\n"
	      "\nOptions:\n"
	      "  -h, --help     this text (also 'visemed help')\n"
	      "  --version      the version (also 'visemed version')\n",
	      to);
}

/* VM_VERSION is the program's own (src/meson.build).  The program links
 * libvisemed.a, so the library's agrees today; were it linked to the shared
 * one and run against another build of it, the mismatch is worth seeing. */
static int version(void)
{
	printf("visemed %s\n", VM_VERSION);
	if (strcmp(vm_version(), VM_VERSION) != 0)
		printf("libvisemed %s\n", vm_version());
	return 0;
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		usage(stderr);
		return 2;
	}
	if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
		usage(stdout);
		return 0;
	}
	if (!strcmp(argv[1], "--version") || !strcmp(argv[1], "version"))
		return version();
	for (size_t i = 0; i < sizeof commands / sizeof *commands; i++)
		if (!strcmp(argv[1], commands[i].name))
			return commands[i].run(argc - 1, argv + 1);
	fprintf(stderr, "visemed: unknown command '%s' (see visemed --help)\n", argv[1]);
	return 2;
}
