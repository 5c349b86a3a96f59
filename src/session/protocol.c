/* visemed — protocol vocabulary (docs/PROTOCOL.md). */
#include <stdio.h>
#include <string.h>

#include "protocol.h"
#include "visemed/encode.h"

static const struct {
	const char *name;
	bool fatal;
} codes[VM_ERR_COUNT] = {
	[VM_ERR_BAD_JSON] = {"bad_json", false},
	[VM_ERR_UNKNOWN_TYPE] = {"unknown_type", false},
	[VM_ERR_BAD_FIELD] = {"bad_field", false},
	[VM_ERR_BAD_TIME] = {"bad_time", false},
	[VM_ERR_OVERLAP] = {"overlap", false},
	[VM_ERR_TOO_LATE] = {"too_late", false},
	[VM_ERR_TOO_EARLY] = {"too_early", false},
	[VM_ERR_QUEUE_FULL] = {"queue_full", false},
	[VM_ERR_UNKNOWN_PHONEME] = {"unknown_phoneme", false},
	[VM_ERR_NOT_STARTED] = {"not_started", false},
	[VM_ERR_NOT_PRODUCER] = {"not_producer", false},
	[VM_ERR_ODD_LENGTH] = {"odd_length", false},
	[VM_ERR_UNSUPPORTED] = {"unsupported", false},
	[VM_ERR_TOO_BIG] = {"too_big", false},
	[VM_ERR_TOO_MANY_SESSIONS] = {"too_many_sessions", true},
	[VM_ERR_TOO_MANY_CLIENTS] = {"too_many_clients", true},
	[VM_ERR_BAD_PATH] = {"bad_path", true},
	[VM_ERR_TOO_SLOW] = {"too_slow", true},
	[VM_ERR_SHUTDOWN] = {"shutdown", true},
	[VM_ERR_LIMIT] = {"limit", false},
	[VM_ERR_TOO_MANY_CONNECTIONS] = {"too_many_connections", true},
	[VM_ERR_FORBIDDEN] = {"forbidden", true},
	[VM_ERR_DRAINING] = {"draining", true},
};

const char *vm_error_code_name(enum vm_error_code e)
{
	return e >= 0 && e < VM_ERR_COUNT ? codes[e].name : "?";
}

bool vm_error_code_fatal(enum vm_error_code e)
{
	return e >= 0 && e < VM_ERR_COUNT && codes[e].fatal;
}

size_t vm_protocol_error_json(char *buf, size_t cap, enum vm_error_code e, const char *message)
{
	int n = vm_encode_error(buf, cap, vm_error_code_name(e), message, vm_error_code_fatal(e));
	return n > 0 ? (size_t)n : 0;
}

bool vm_protocol_session_id(const char *path, char *id, size_t cap)
{
	static const char prefix[] = "/v1/sessions/";
	if (strncmp(path, prefix, sizeof prefix - 1))
		return false;
	const char *p = path + sizeof prefix - 1;
	size_t n = 0;
	for (; p[n] && p[n] != '?'; n++) {
		char c = p[n];
		bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
			  (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
		if (!ok || n >= 64)
			return false;
	}
	if (n == 0 || n + 1 > cap)
		return false;
	memcpy(id, p, n);
	id[n] = '\0';
	return true;
}
