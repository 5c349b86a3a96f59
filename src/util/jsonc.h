/* visemed — JSON documents as visemed's files write them: // and block
 * comments allowed, and readers of fields whose errors name the key at
 * fault ("limits.max_sessions: want a number from 1 to 1e+06").  Used by the
 * model (core) and by the daemon's settings; cJSON stays out of every public
 * header.
 *
 * Errors: functions return 0 or a negative errno and write a one-line reason
 * into the caller's why[why_len], as the public API does (visemed/visemed.h).
 */
#ifndef VISEMED_JSONC_H
#define VISEMED_JSONC_H

#include <stdbool.h>
#include <stddef.h>

#include <cjson/cJSON.h>

/* Reads a whole file (at most 16 MiB) into a NUL-terminated buffer that the
 * caller frees.  The reason names the path. */
int vm_jsonc_read_file(const char *path, char **text, size_t *len, char *why, size_t why_len);

/* Parses JSON text with comments into *root (free with cJSON_Delete). */
int vm_jsonc_parse(const char *text, size_t len, cJSON **root, char *why, size_t why_len);

/* The first error of a run of field reads: later ones are not recorded, so
 * that a parser may read on and check `failed` once. */
struct vm_jsonc_ctx {
	char *why;
	size_t why_len;
	bool failed;
};

void vm_jsonc_fail(struct vm_jsonc_ctx *c, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));

/* obj.key as a number in [lo, hi]; `fallback` when absent (or wrong, after
 * recording the error).  `where` names obj in the message. */
double vm_jsonc_number(struct vm_jsonc_ctx *c, const cJSON *obj, const char *key,
		       const char *where, double lo, double hi, double fallback);

/* obj.key as a string of fewer than cap bytes, copied into dst; absent or
 * null leaves dst as it is. */
void vm_jsonc_string(struct vm_jsonc_ctx *c, const cJSON *obj, const char *key,
		     const char *where, char *dst, size_t cap);

#endif
