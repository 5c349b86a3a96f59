/* visemed — the fuzz harnesses' output checks (fuzz_check.h). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "fuzz_check.h"

bool fuzz_utf8_valid(const char *str, size_t len)
{
	const unsigned char *s = (const unsigned char *)str;
	size_t i = 0;
	while (i < len) {
		unsigned c = s[i];
		size_t n;
		uint32_t cp, min;
		if (c < 0x80) {
			i++;
			continue;
		} else if ((c & 0xe0) == 0xc0) {
			n = 1, cp = c & 0x1f, min = 0x80;
		} else if ((c & 0xf0) == 0xe0) {
			n = 2, cp = c & 0x0f, min = 0x800;
		} else if ((c & 0xf8) == 0xf0) {
			n = 3, cp = c & 0x07, min = 0x10000;
		} else {
			return false;
		}
		if (len - i <= n)
			return false;
		for (size_t k = 1; k <= n; k++) {
			if ((s[i + k] & 0xc0) != 0x80)
				return false;
			cp = cp << 6 | (s[i + k] & 0x3f);
		}
		if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff))
			return false;
		i += n + 1;
	}
	return true;
}

static void fail(const char *what, const char *why, const char *msg, size_t len)
{
	fprintf(stderr, "fuzz: %s: %s: %.*s\n", what, why, (int)(len > 2000 ? 2000 : len), msg);
	abort();
}

void fuzz_check_json(const char *what, const char *msg, size_t len, bool want_type)
{
	if (!fuzz_utf8_valid(msg, len))
		fail(what, "not valid UTF-8", msg, len);
	/* one line: a trailing newline (frames end with one) is the only
	 * control character allowed */
	for (size_t i = 0; i < len; i++)
		if ((unsigned char)msg[i] < 0x20 && !(msg[i] == '\n' && i + 1 == len))
			fail(what, "raw control character", msg, len);
	const char *end = NULL;
	cJSON *o = cJSON_ParseWithLengthOpts(msg, len, &end, false);
	if (!o)
		fail(what, "not JSON", msg, len);
	while (end < msg + len && (*end == '\n' || *end == ' '))
		end++;
	if (end != msg + len)
		fail(what, "text after the JSON value", msg, len);
	if (!cJSON_IsObject(o))
		fail(what, "not a JSON object", msg, len);
	const cJSON *t = cJSON_GetObjectItemCaseSensitive(o, "type");
	if (want_type && !cJSON_IsString(t))
		fail(what, "no string \"type\"", msg, len);
	cJSON_Delete(o);
}
