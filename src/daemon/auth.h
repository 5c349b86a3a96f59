/* visemed — who may connect (docs/OPERATIONS.md, "Security"): bearer tokens,
 * each with its roles and the session ids it may use, and the Origins
 * browsers may connect from.  No libwebsockets here: the server hands over
 * the header values, so the rules read (and are tested) on their own.
 *
 * A token is presented as "Authorization: Bearer TOKEN" or as the URL's
 * access_token=TOKEN (browsers cannot set WebSocket headers).  Tokens are
 * compared in constant time and never written anywhere: not to the log,
 * not into an error message.
 *
 * Main thread only.  An auth object is immutable once loaded and reference
 * counted: the daemon swaps in a new one on SIGHUP while connections keep
 * what they were granted when they connected.
 */
#ifndef VISEMED_AUTH_H
#define VISEMED_AUTH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

enum vm_role {
	VM_ROLE_PRODUCE = 1 << 0, /* send start, audio, phonemes, emotion, end */
	VM_ROLE_WATCH = 1 << 1,   /* receive a session's frames */
	VM_ROLE_METRICS = 1 << 2, /* GET /metrics */
};
#define VM_ROLES_ALL (VM_ROLE_PRODUCE | VM_ROLE_WATCH | VM_ROLE_METRICS)

struct vm_auth;

/* What one request was granted.  `token` is an index into the auth object
 * it came from, valid only with that object. */
struct vm_grant {
	unsigned roles;     /* enum vm_role bits */
	bool authenticated; /* by a token (false: tokens are off) */
	uint64_t principal; /* the token's identity (top bit set); 0 without one */
	int token;          /* -1 without one */
};

/* The "auth" object and the "allowed_origins" array of a configuration
 * (either may be NULL), and the token file that "auth" names, read now.
 * `where` names the configuration in messages.  Returns 0 and a new object
 * (reference count 1) in *out, or a negative errno with the reason naming
 * the file and key. */
int vm_auth_load(const cJSON *auth, const cJSON *origins, struct vm_auth **out, char *why,
		 size_t why_len);
struct vm_auth *vm_auth_ref(struct vm_auth *a);
void vm_auth_unref(struct vm_auth *a); /* NULL allowed */

/* True when tokens are required: "tokens" is not empty or a token_file is
 * named (an empty token file then refuses everyone).  NULL: false. */
bool vm_auth_required(const struct vm_auth *a);
/* auth.allow_unauthenticated: listening beyond loopback without tokens. */
bool vm_auth_allow_unauthenticated(const struct vm_auth *a);
size_t vm_auth_token_count(const struct vm_auth *a);
const char *vm_auth_token_file(const struct vm_auth *a); /* NULL: none */

/* The token of a request: `authorization` is the Authorization header's
 * value (NULL: absent), `query_token` the URL's access_token (NULL: absent).
 * Without required tokens every request is granted every role.  Returns 0
 * with *g filled, or -EACCES (no token, or not one of ours: HTTP 401). */
int vm_auth_check(const struct vm_auth *a, const char *authorization, const char *query_token,
		  struct vm_grant *g);

/* Is `principal` (vm_grant's) still one of the tokens' (a reload may have
 * removed it)? */
bool vm_auth_principal_known(const struct vm_auth *a, uint64_t principal);

/* May the grant's token use this session id (its "sessions" globs)? */
bool vm_auth_session_allowed(const struct vm_auth *a, const struct vm_grant *g,
			     const char *session_id);

/* A browser's Origin: one of allowed_origins exactly, or the daemon's own
 * pages (http:// or https:// followed by the request's Host header).
 * `origin` NULL (a native client, no Origin header) is always allowed. */
bool vm_auth_origin_allowed(const struct vm_auth *a, const char *origin, const char *host);

/* Is `address` (a listen address) loopback only: 127.0.0.0/8, ::1 or
 * localhost? */
bool vm_auth_address_is_loopback(const char *address);

#endif
