/* visemed — the subcommands of the visemed program. */
#ifndef VISEMED_CLI_H
#define VISEMED_CLI_H

#include <stdbool.h>

/* Each returns the process exit status: 0 on success, 1 on a runtime error,
 * 2 on a usage error.  argv[0] is the subcommand's name. */
int vm_cmd_analyse(int argc, char **argv);
int vm_cmd_render(int argc, char **argv);
int vm_cmd_align(int argc, char **argv);
int vm_cmd_say(int argc, char **argv);
int vm_cmd_serve(int argc, char **argv);
int vm_cmd_devices(int argc, char **argv);

/* Prints "visemed CMD: " and the formatted message as one line to stderr. */
void vm_cli_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* The help and bad-option cases of a getopt loop: prints the usage (to
 * stdout when asked for, else stderr) and returns the exit status. */
int vm_cli_usage(const char *usage, bool asked);

/* The transcript of --text T or --text-file F (at most 1 MiB) into *out,
 * which the caller frees (NULL when neither was given).  0, or -1 after
 * printing the error. */
int vm_cli_transcript(const char *cmd, const char *text, const char *file, char **out);

/* Parses a double option value; on failure prints an error and returns -1. */
int vm_cli_double(const char *cmd, const char *opt, const char *text, double *out);
int vm_cli_int(const char *cmd, const char *opt, const char *text, int *out);

/* Options shared by render, say and serve. */
#include <stdbool.h>

#include "visemed/model.h"
#include "visemed/phoneme.h"

struct vm_render_opts;

enum {
	OPT_ALPHABET = 1000,
	OPT_EMOTION,
	OPT_VOICE,
	OPT_LOOKAHEAD,
	OPT_FPS,
	OPT_MODEL,
};

#define VM_CLI_COMMON_OPTIONS                                                                 \
	{"alphabet", required_argument, NULL, OPT_ALPHABET},                                  \
		{"emotion", required_argument, NULL, OPT_EMOTION},                            \
		{"voice", required_argument, NULL, OPT_VOICE},                                \
		{"lookahead", required_argument, NULL, OPT_LOOKAHEAD},                        \
		{"fps", required_argument, NULL, OPT_FPS},                                    \
		{"model", required_argument, NULL, OPT_MODEL}

struct vm_cli_common {
	enum vm_alphabet alphabet;
	bool alphabet_set;
	const char *emotion, *voice, *model_path;
	double lookahead_ms; /* < 0: not given */
	double fps;          /* <= 0: not given */
};
#define VM_CLI_COMMON_INIT {.lookahead_ms = -1.0}

/* Returns 1 if c was a common option (and took it), 0 if not, -1 on a bad
 * value (message printed). */
int vm_cli_common_option(const char *cmd, int c, const char *arg, struct vm_cli_common *o);
/* Loads the model named by --model, or the built-in one. */
int vm_cli_model_options(const char *cmd, const char *model_path, struct vm_model **out);
/* Applies the common options to render settings. */
int vm_cli_common_apply(const char *cmd, const struct vm_cli_common *c, const struct vm_model *m,
			struct vm_render_opts *o);

#endif
