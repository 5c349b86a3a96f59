/* visemed — helpers shared by the subcommands. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"

void vm_cli_error(const char *cmd, const char *fmt, ...)
{
	va_list ap;
	fprintf(stderr, "visemed %s: ", cmd);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
}

int vm_cli_double(const char *cmd, const char *opt, const char *text, double *out)
{
	char *end;
	errno = 0;
	double v = strtod(text, &end);
	if (errno || end == text || *end || !isfinite(v)) {
		vm_cli_error(cmd, "%s wants a number, not '%s'", opt, text);
		return -1;
	}
	*out = v;
	return 0;
}

int vm_cli_int(const char *cmd, const char *opt, const char *text, int *out)
{
	char *end;
	errno = 0;
	long v = strtol(text, &end, 10);
	if (errno || end == text || *end || v < INT_MIN || v > INT_MAX) {
		vm_cli_error(cmd, "%s wants a whole number, not '%s'", opt, text);
		return -1;
	}
	*out = (int)v;
	return 0;
}

int vm_cli_usage(const char *usage, bool asked)
{
	fputs(usage, asked ? stdout : stderr);
	return asked ? 0 : 2;
}

int vm_cli_transcript(const char *cmd, const char *text, const char *file, char **out)
{
	*out = NULL;
	if (text && file) {
		vm_cli_error(cmd, "--text and --text-file: give one of them");
		return -1;
	}
	if (text) {
		if (!(*out = strdup(text))) {
			vm_cli_error(cmd, "out of memory");
			return -1;
		}
		return 0;
	}
	if (!file)
		return 0;
	FILE *f = fopen(file, "rb");
	if (!f) {
		vm_cli_error(cmd, "%s: cannot open: %s", file, strerror(errno));
		return -1;
	}
	size_t cap = 1 << 20;
	char *buf = malloc(cap + 1);
	size_t n = buf ? fread(buf, 1, cap + 1, f) : 0;
	bool bad = ferror(f);
	fclose(f);
	if (!buf || bad || n > cap) {
		vm_cli_error(cmd, "%s: %s", file,
			     !buf ? "out of memory" : bad ? "read error" : "larger than 1 MiB");
		free(buf);
		return -1;
	}
	buf[n] = '\0';
	*out = buf;
	return 0;
}
