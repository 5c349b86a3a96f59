/* visemed — helpers shared by the subcommands. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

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
