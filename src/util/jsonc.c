/* visemed — JSON documents with comments, and field readers (jsonc.h). */
#include <errno.h>
#include <stdbool.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jsonc.h"

void vm_jsonc_fail(struct vm_jsonc_ctx *c, const char *fmt, ...)
{
	if (c->failed)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(c->why, c->why_len, fmt, ap);
	va_end(ap);
	c->failed = true;
}

int vm_jsonc_read_file(const char *path, char **text, size_t *len, char *why, size_t why_len)
{
	FILE *f = fopen(path, "rb");
	if (!f) {
		int err = errno;
		snprintf(why, why_len, "%s: cannot open: %s", path, strerror(err));
		return -err;
	}
	size_t cap = 4096, n = 0;
	char *buf = malloc(cap);
	while (buf) {
		size_t k = fread(buf + n, 1, cap - n - 1, f);
		n += k;
		if (k == 0)
			break;
		if (n + 1 == cap) {
			if (cap >= (16u << 20)) {
				snprintf(why, why_len, "%s: larger than 16 MiB", path);
				free(buf);
				fclose(f);
				return -EFBIG;
			}
			char *nb = realloc(buf, cap * 2);
			if (!nb) {
				free(buf);
				buf = NULL;
				break;
			}
			buf = nb;
			cap *= 2;
		}
	}
	bool err = ferror(f);
	fclose(f);
	if (!buf || err) {
		snprintf(why, why_len, "%s: %s", path, buf ? "read error" : "out of memory");
		free(buf);
		return buf ? -EIO : -ENOMEM;
	}
	buf[n] = '\0';
	*text = buf;
	*len = n;
	return 0;
}

int vm_jsonc_parse(const char *text, size_t len, cJSON **out, char *why, size_t why_len)
{
	/* cJSON_Minify strips // and block comments in place. */
	char *copy = malloc(len + 1);
	if (!copy) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	memcpy(copy, text, len);
	copy[len] = '\0';
	cJSON_Minify(copy);
	const char *end = NULL;
	cJSON *root = cJSON_ParseWithOpts(copy, &end, 1);
	if (!root) {
		const char *at = end ? end : cJSON_GetErrorPtr();
		if (at && *at)
			snprintf(why, why_len, "invalid JSON near '%.20s'", at);
		else
			snprintf(why, why_len, "invalid JSON: it ends too early (unclosed { or [?)");
	}
	free(copy);
	if (!root)
		return -EINVAL;
	*out = root;
	return 0;
}

double vm_jsonc_number(struct vm_jsonc_ctx *c, const cJSON *obj, const char *key, const char *where,
		     double lo, double hi, double fallback)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(obj, key);
	if (!j)
		return fallback;
	if (!cJSON_IsNumber(j) || !(j->valuedouble >= lo && j->valuedouble <= hi)) {
		vm_jsonc_fail(c, "%s.%s: want a number from %g to %g", where, key, lo, hi);
		return fallback;
	}
	return j->valuedouble;
}

void vm_jsonc_string(struct vm_jsonc_ctx *c, const cJSON *obj, const char *key, const char *where,
			 char *dst, size_t cap)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(obj, key);
	if (!j || cJSON_IsNull(j))
		return;
	if (!cJSON_IsString(j) || strlen(j->valuestring) >= cap) {
		vm_jsonc_fail(c, "%s.%s: want a string of at most %zu characters", where, key, cap - 1);
		return;
	}
	snprintf(dst, cap, "%s", j->valuestring);
}

