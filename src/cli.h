/* visemed — the subcommands of the visemed program. */
#ifndef VISEMED_CLI_H
#define VISEMED_CLI_H

/* Each returns the process exit status: 0 on success, 1 on a runtime error,
 * 2 on a usage error.  argv[0] is the subcommand's name. */
int vm_cmd_analyse(int argc, char **argv);

/* Prints "visemed CMD: " and the formatted message as one line to stderr. */
void vm_cli_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Parses a double option value; on failure prints an error and returns -1. */
int vm_cli_double(const char *cmd, const char *opt, const char *text, double *out);
int vm_cli_int(const char *cmd, const char *opt, const char *text, int *out);

#endif
