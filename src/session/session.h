/* visemed — one session of the daemon: one voice, one audio timeline, its
 * consumers, and the pacing of its frames (docs/PROTOCOL.md).
 *
 * The session knows nothing of libwebsockets: connections are opaque
 * pointers and everything it sends goes through `ops`, so the whole protocol
 * logic can be driven by the server (src/server.c) or by a test.
 *
 * Main thread only.  Memory is allocated when a session is created and when
 * an utterance starts; pacing, frames and audio do not allocate.
 */
#ifndef VISEMED_SESSION_H
#define VISEMED_SESSION_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "protocol.h"
#include "visemed/model.h"

enum vm_send_kind {
	VM_SEND_CONTROL,   /* queued in order, never dropped silently */
	VM_SEND_FRAME,     /* a one-frame slot where the latest wins */
	VM_SEND_FRAME_NOW, /* a paced frame: written at once when conn has
			    * nothing queued, else as VM_SEND_FRAME */
};

/* Who a connection is, for ownership and limits.  `principal` is the
 * identity that owns what it starts: a connection of its own (no token), or
 * every connection of one token (VM_PRINCIPAL_TOKEN set), which keeps what
 * it owns across reconnects.  `address` groups the connections of one
 * client address (an opaque hash); 0: none. */
#define VM_PRINCIPAL_TOKEN (UINT64_C(1) << 63)
struct vm_client {
	uint64_t principal;
	uint64_t address;
};

/* What a `start` would add, for the server to admit or refuse. */
struct vm_session_claim {
	const struct vm_client *who;
	bool owns;      /* the session gets a new owner: who */
	bool recognise; /* the utterance runs a recogniser */
	bool speak;     /* the utterance synthesises speech (`speak`) */
};

/* The longest text a `speak` takes, in bytes: some four minutes of speech,
 * whose audio (22050 Hz, 16-bit: about 10 MB) the session holds. */
#define VM_SPEAK_MAX_TEXT 4000

struct vm_session;

/* A frame as numbers (vm_session_ops.send_frame). */
struct vm_session_frame {
	uint64_t seq;
	const float *w; /* n weights of the consumer's output set; borrowed */
	int n;
	float f0_hz, intensity_db; /* as the JSON frame writes them (2 decimals) */
};

struct vm_session_ops {
	/* Sends or queues a message for conn. */
	void (*send)(void *conn, const char *msg, size_t len, enum vm_send_kind kind);
	/* Closes conn after its queued messages (after a fatal error). */
	void (*close)(void *conn);
	/* True while conn still holds an unsent frame (asap pacing waits). */
	bool (*frame_pending)(void *conn);
	/* Optional: stop (true) or resume (false) reading from conn, while
	 * the audio it sent waits to be analysed (TCP then slows it down).
	 * Returns false when conn cannot be held back alone (a session of a
	 * connection that carries others): its audio beyond the frames'
	 * horizon is then refused with too_early. */
	bool (*pause)(void *conn, bool paused);
	/* Optional: admits a start (returns 0) or refuses it (a negative errno
	 * and the reason in why: the session answers too_many_sessions), e.g.
	 * for limits across sessions.  Called with the session's own claim
	 * not counted. */
	int (*admit)(void *conn, const struct vm_session *s, const struct vm_session_claim *c,
		     char *why, size_t why_len);
	/* Optional: every frame the session makes, as numbers, for outputs
	 * that are not connections (the daemon's sinks: VMC, VTube Studio).
	 * k is the frame's number in its utterance (0 at each start),
	 * weights the n_visemes weights of model m (the utterance's own;
	 * borrowed for the call).  Called once per frame, consumers or
	 * not.  Must not allocate. */
	void (*frame)(const struct vm_session *s, const struct vm_model *m, uint64_t k,
		      const float *weights);
	/* Optional: true when conn encodes its frames itself (asked once, as
	 * it joins); its frames then come to send_frame, as numbers, instead
	 * of to send.  Must not allocate. */
	bool (*wants_values)(void *conn);
	void (*send_frame)(void *conn, const struct vm_session_frame *f, enum vm_send_kind kind);
	/* Optional, for `speak`: queues a binary message (the synthesised
	 * audio, s16le) for conn, in order with its other messages, never
	 * dropped; and how many bytes conn can queue now (the session sends no
	 * more: a slow producer slows its own speech down).  Without them the
	 * audio is not sent. */
	void (*send_audio)(void *conn, const void *data, size_t len);
	size_t (*audio_room)(void *conn);
};

struct vm_session_config {
	struct vm_model *model; /* for the next utterance: its pipeline takes a reference */
	const struct vm_session_ops *ops;
	double fps;               /* frames per second of realtime pacing */
	double lookahead_s;       /* default for `start` */
	size_t max_clients;       /* connections per session */
	size_t max_events;        /* phoneme queue of the scheduler */
	double idle_timeout_s;    /* see vm_session_tick */
	int log_lines_per_s;      /* rate limit of this session's log */
	const char *recognise_method; /* of recognising utterances (recognise.h);
				       * NULL: the default */
	const char *instance; /* the daemon's name, told in `ready`; NULL: not told.
			       * Borrowed: must outlive the session or the next
			       * vm_session_set_config() */
};

struct vm_session;

/* Returns 0 and the session in *out, or -ENOMEM.  `id` is copied. */
int vm_session_new(const char *id, const struct vm_session_config *c, struct vm_session **out);
void vm_session_free(struct vm_session *s);
const char *vm_session_id(const struct vm_session *s);

/* New settings (a reload): the model and lookahead apply from the next
 * utterance, so that SIGHUP never changes a running one; max_clients stays
 * what it was at creation. */
void vm_session_set_config(struct vm_session *s, const struct vm_session_config *c);

/* Adds a consumer, `who` (NULL: a principal of its own, no address; copied).
 * Returns 0, or -ENOSPC (the error has been sent and the connection closed)
 * when the session is full.  The last place is kept for the owner: others
 * may take max_clients - 1. */
int vm_session_attach(struct vm_session *s, void *conn, const struct vm_client *who,
		      int64_t now_ns);
/* The same for a consumer that asks for its own output set (a shipped
 * set's name, visemed/retarget.h; NULL or "": the session's).  A name that
 * cannot be had is reported to conn, which then follows the session's set. */
int vm_session_attach_output(struct vm_session *s, void *conn, const struct vm_client *who,
			     const char *output, int64_t now);
/* Removes a connection; a producer leaving ends its utterance.  When the
 * last connection of an owner without a token leaves, the session has no
 * owner any more. */
void vm_session_detach(struct vm_session *s, void *conn, int64_t now_ns);
size_t vm_session_clients(const struct vm_session *s);
/* The owner (who started it and keeps it until the session is freed or,
 * without a token, until its connection leaves): false when it has none. */
bool vm_session_owner(const struct vm_session *s, struct vm_client *out);
/* True from a start (or the capture device) on while it has an owner or an
 * utterance: a session nobody started holds no place of max_sessions. */
bool vm_session_claimed(const struct vm_session *s);
/* True while an utterance synthesises speech (`speak`). */
bool vm_session_speaking(const struct vm_session *s);
/* True while an utterance runs a recogniser. */
bool vm_session_recognising(const struct vm_session *s);
/* True from a start to its `ended` (the capture session: while the device
 * delivers). */
bool vm_session_running(const struct vm_session *s);
/* The daemon is draining: from now on every `start` gets the fatal error
 * `draining`; the running utterance goes on to its `ended`. */
void vm_session_drain(struct vm_session *s);
/* Ends the running utterance at once (nothing when idle): `ended` with
 * `reason` to every consumer, the frames not yet made are not. */
void vm_session_cut(struct vm_session *s, const char *reason);
/* When the session was made (monotonic ns, as given to its first attach). */
int64_t vm_session_created_ns(const struct vm_session *s);

/* A complete text message from conn. */
void vm_session_text(struct vm_session *s, void *conn, const char *msg, size_t len,
		     int64_t now_ns);
/* A fragment of a binary message (audio).  `first`/`last` mark the
 * message's first and final fragment. */
void vm_session_audio(struct vm_session *s, void *conn, const void *data, size_t len,
		      bool first, bool last, int64_t now_ns);
/* Reports an error to conn (e.g. too_big from the server's reassembly). */
void vm_session_error(struct vm_session *s, void *conn, enum vm_error_code e,
		      const char *message);

/* Pacing: sends the frame that is due at monotonic time now_ns (skipping
 * missed ones), ends utterances that are complete or idle.  Returns the
 * number of frames produced.  Audio received for a realtime utterance is
 * analysed here, just before the frame that needs it, or by
 * vm_session_analyse(). */
int vm_session_tick(struct vm_session *s, int64_t now_ns);
/* The same; with analyse_first false the frame is made from what has been
 * analysed so far (an overloaded server keeps its clock). */
int vm_session_tick_ex(struct vm_session *s, int64_t now_ns, bool analyse_first);
/* Analyses the audio received and not yet analysed (the server calls it
 * after a tick's frames are out, so that ingest never delays them).
 * Returns the number of samples analysed. */
size_t vm_session_analyse(struct vm_session *s);
/* A consumer took its frame: asap pacing may produce the next. */
void vm_session_writable(struct vm_session *s, void *conn);

/* True when nobody has been attached for idle_timeout_s, or at once when
 * nobody is attached to a session without owner or utterance: the server
 * frees the session. */
bool vm_session_expired(const struct vm_session *s, int64_t now_ns);

/* A session fed by the capture device rather than a connection: starts an
 * utterance at `rate` (realtime pacing, the configured defaults; with
 * `recognise` the phonemes are found in the audio), takes float samples, and
 * ends it (the device stopped).  Any client of such a session may send
 * emotions, and phonemes when it does not recognise them.  0, or a
 * negative errno with the reason. */
int vm_session_start_local(struct vm_session *s, double rate, bool recognise, int64_t now_ns,
			   char *why, size_t why_len);
void vm_session_local_audio(struct vm_session *s, const float *x, size_t n, int64_t now_ns);
void vm_session_end_local(struct vm_session *s, const char *reason);

#endif
