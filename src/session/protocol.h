/* visemed — protocol vocabulary shared by the session and the server:
 * error codes (docs/PROTOCOL.md) and the server's control messages. */
#ifndef VISEMED_PROTOCOL_H
#define VISEMED_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>

enum vm_error_code {
	VM_ERR_BAD_JSON,
	VM_ERR_UNKNOWN_TYPE,
	VM_ERR_BAD_FIELD,
	VM_ERR_BAD_TIME,
	VM_ERR_OVERLAP,
	VM_ERR_TOO_LATE,
	VM_ERR_TOO_EARLY,
	VM_ERR_QUEUE_FULL,
	VM_ERR_UNKNOWN_PHONEME,
	VM_ERR_NOT_STARTED,
	VM_ERR_NOT_PRODUCER,
	VM_ERR_ODD_LENGTH,
	VM_ERR_UNSUPPORTED,
	VM_ERR_TOO_BIG,
	VM_ERR_TOO_MANY_SESSIONS,
	VM_ERR_TOO_MANY_CLIENTS,
	VM_ERR_BAD_PATH,
	VM_ERR_TOO_SLOW,
	VM_ERR_SHUTDOWN,
	VM_ERR_LIMIT,                /* a start past a limit of the client or daemon */
	VM_ERR_TOO_MANY_CONNECTIONS, /* of one client address or token */
	VM_ERR_FORBIDDEN, /* the connection's token lacks the role or session */
	VM_ERR_DRAINING,  /* the daemon is draining: a new session or utterance */
	VM_ERR_COUNT
};

const char *vm_error_code_name(enum vm_error_code e);
bool vm_error_code_fatal(enum vm_error_code e);

/* {"type":"error","code":..,"message":..,"fatal":..} into buf (message
 * escaped, truncated to fit).  Returns the length. */
size_t vm_protocol_error_json(char *buf, size_t cap, enum vm_error_code e, const char *message);

/* Checks a session id from the URL path "/v1/sessions/{id}"; copies it. */
bool vm_protocol_session_id(const char *path, char *id, size_t cap);

#endif
