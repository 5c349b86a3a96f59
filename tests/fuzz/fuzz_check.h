/* visemed — what every fuzz harness checks of the text the code under test
 * writes for others to read (protocol messages, encoded frames). */
#ifndef VISEMED_FUZZ_CHECK_H
#define VISEMED_FUZZ_CHECK_H

#include <stdbool.h>
#include <stddef.h>

/* True when s[0..len) is well-formed UTF-8 (RFC 3629: no overlong forms,
 * no surrogates, nothing above U+10FFFF). */
bool fuzz_utf8_valid(const char *s, size_t len);

/* Aborts, printing `what` and the message, unless msg[0..len) is one JSON
 * object in valid UTF-8 with no raw control character (the daemon writes
 * each message on one line) and a string "type" when want_type. */
void fuzz_check_json(const char *what, const char *msg, size_t len, bool want_type);

#endif
