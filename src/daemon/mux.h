/* visemed — a multiplexed connection (/v1/mux, docs/PROTOCOL.md "Many
 * sessions on one connection"): any number of sessions over one WebSocket.
 *
 * Each session the connection joins gets a virtual connection (struct
 * vm_mux_vconn): the opaque `conn` pointer the session layer sees, with its
 * own frame slot (latest frame wins) and control queue, so that session.c
 * treats it as one more consumer and one session's errors, limits and fatal
 * errors stay its own (a fatal error leaves that session, not the
 * connection).  The frames that wait when the tick ends leave in one
 * WebSocket message per connection: {"type":"frames","frames":[...]} or the
 * binary layout of docs/PROTOCOL.md.
 *
 * Memory: a vconn and its buffers are allocated when a session joins, the
 * batch buffer grows then too, a vconn's speech audio queue at its first
 * `speak`; sending, batching and receiving audio do not allocate.  Control
 * queues are bounded: non-fatal errors beyond their share are dropped and
 * counted, and the client is told how many ("dropped").  Main thread only.
 */
#ifndef VISEMED_MUX_H
#define VISEMED_MUX_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "auth.h"
#include "session.h"

struct lws;
struct vm_mux;

/* What the mux needs from the server (server.c). */
struct vm_mux_env {
	/* The session called id, made if need be; NULL with the error (code
	 * and message) when it cannot be had (max_sessions, draining). */
	struct vm_session *(*open_session)(const char *id, int64_t now, enum vm_error_code *e,
					   char *why, size_t why_len);
	/* A consumer left s: the server frees it when nobody started it. */
	void (*left)(struct vm_session *s, int64_t now);
	/* The daemon's tokens now (a reload replaces them). */
	const struct vm_auth *(*auth)(void);
};

/* The mux of the connection on wsi; who and g are copied.  binary: frames in the
 * binary layout.  0, or -ENOMEM. */
int vm_mux_new(struct lws *wsi, const struct vm_client *who, const struct vm_grant *g,
	       bool binary, const struct vm_mux_env *env, struct vm_mux **out);
/* Leaves every session (NULL allowed). */
void vm_mux_free(struct vm_mux *m, int64_t now);

/* True for a vconn (every other conn the session layer holds is the
 * server's struct conn, whose first member is 0). */
bool vm_mux_is_vconn(const void *conn);

/* A complete text message, and a fragment of a binary one. */
void vm_mux_text(struct vm_mux *m, const char *msg, size_t len, int64_t now);
void vm_mux_audio(struct vm_mux *m, const void *data, size_t len, bool first, bool last,
		  int64_t now);
/* A connection-level error (not of one session), e.g. too_big. */
void vm_mux_error(struct vm_mux *m, enum vm_error_code e, const char *message);

/* The real connection may be written: one message.  -1 closes it. */
int vm_mux_writable(struct vm_mux *m);
/* The tick's end: the frames that wait leave now, in one message.  [RT] */
void vm_mux_flush(struct vm_mux *m);
/* The oldest unsent message (monotonic ns), 0: nothing waits. */
int64_t vm_mux_waiting_since(const struct vm_mux *m);
/* s is being freed (evicted): its vconn leaves with a fatal error. */
void vm_mux_drop_session(struct vm_mux *m, struct vm_session *s, enum vm_error_code e,
			 const char *message, int64_t now);
size_t vm_mux_sessions(const struct vm_mux *m);

/* The session layer's ops for a vconn (server.c dispatches to them). */
void vm_mux_send(void *vc, const char *msg, size_t len, enum vm_send_kind kind);
void vm_mux_close(void *vc);
bool vm_mux_frame_pending(void *vc);
bool vm_mux_wants_values(void *vc);
void vm_mux_send_frame(void *vc, const struct vm_session_frame *f, enum vm_send_kind kind);
/* `speak`: the session's audio as a binary message (sid, then the PCM), in
 * order with its other messages; and the room in the vconn's audio queue
 * (allocated at the first call: 0 when it cannot be). */
void vm_mux_send_audio(void *vc, const void *data, size_t len);
size_t vm_mux_audio_room(void *vc);

#endif
