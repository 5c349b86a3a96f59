/* visemed — the daemon's transport: libwebsockets, the pacing clock,
 * signals, HTTP health and metrics, capture.  Protocol logic lives in
 * src/session/session.c; this file moves bytes and time.
 *
 * Everything runs on the main thread inside the event loop (loop.h): the
 * pacing clock (clock.h) ticks at 4 x fps on a CLOCK_MONOTONIC grid, and each
 * tick sends the frames that are due, analyses what came in and checks for
 * stalled clients; SIGTERM, SIGINT, SIGQUIT and SIGHUP arrive as calls from
 * the loop too (signals.h).  SIGQUIT and POST /drain drain the daemon (see
 * "drain" below): what runs may finish, nothing new starts.  The back ends behind those interfaces, and the io_uring
 * batch, are chosen in start_backends() and in src/daemon/meson.build.
 * Outgoing data per connection: a one-frame slot (latest frame wins) and a
 * short queue of control messages, all preallocated when it connects; a
 * consumer that takes nothing for client_max_lag_s is closed.  The tick's
 * frames go straight to their sockets, many per system call on io_uring
 * (sendq.h) when the kernel allows it.  Sinks (sink.h: VMC, VTube Studio)
 * get each frame of the session they follow from the session's frame hook,
 * in the same tick.
 */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <libwebsockets.h>

#include "auth.h"
#include "clock.h"
#include "loop.h"
#include "metrics.h"
#include "mux.h"
#include "notify.h"
#include "sendq.h"
#include "server.h"
#include "session.h"
#include "signals.h"
#include "sink.h"
#include "sink_vtubestudio.h"
#include "sockstat.h"
#include "tls.h"
#include "visemed/encode.h"
#include "watch.h"
#include "web.h"
#include "capture.h"

#define NS 1000000000LL
#define CTRL_SLOTS 16
#define CTRL_MAX 1024
#define SHUTDOWN_GRACE_NS (NS * 9 / 10)
#define CAPTURE_CHUNK 4096
/* Looks for stalled clients: every eighth of client_max_lag_s, at most
 * every 0.1 s (each look costs a system call per connection). */
#define STALL_CHECK_MIN_NS (NS / 10)
#define STALL_CHECK_PARTS 8
#define SENDQ_BATCH 64       /* frames per io_uring submission */
#define RX_KEEP 16384        /* a connection keeps a text buffer this large */
/* A speaking producer's audio (binary messages, never dropped): this many
 * queued at most, of up to AUDIO_MAX bytes each; allocated at its first. */
#define AUDIO_SLOTS 16
#define AUDIO_MAX 2048

struct conn {
	uint32_t kind; /* 0: the session layer tells it from a mux's vconn (mux.h) */
	struct lws *wsi;
	struct vm_mux *mux; /* a /v1/mux connection's sessions; NULL: one session */
	struct vm_session *session;
	struct vm_client who; /* principal and address (ownership, limits) */
	struct conn *prev, *next;
	bool is_http;
	unsigned roles; /* enum vm_role: what its token may do */
	/* outgoing */
	unsigned char *frame; /* LWS_PRE + frame_cap */
	size_t frame_cap, frame_len;
	bool frame_pending;
	bool in_flight;          /* queued in srv.sendq, result not yet known */
	size_t flight_hdr;       /* its WebSocket header, before frame + LWS_PRE */
	unsigned char *ctrl[CTRL_SLOTS]; /* LWS_PRE + CTRL_MAX each */
	size_t ctrl_len[CTRL_SLOTS];
	/* messages leave in the order they were queued ("ended" after the
	 * last frame): each gets a number */
	uint64_t queued, frame_order, ctrl_order[CTRL_SLOTS];
	int ctrl_head, ctrl_n;
	unsigned char *audio; /* AUDIO_SLOTS * (LWS_PRE + AUDIO_MAX); NULL until used */
	size_t audio_len[AUDIO_SLOTS];
	uint64_t audio_order[AUDIO_SLOTS];
	int audio_head, audio_n;
	int64_t waiting_since_ns; /* oldest unsent message; 0 = nothing waits */
	bool close_after;         /* close once the queue is written */
	bool going_away;          /* ... with 1001: the daemon drained */
	int64_t stall_since_ns;   /* data has waited, untaken, since (check_stalled) */
	uint64_t acked;           /* bytes its peer had acknowledged then */
	bool closing;
	/* incoming */
	char *rx; /* a text message's fragments; freed after a large one */
	size_t rx_len, rx_cap;
	bool rx_too_big, rx_binary_started;
	/* HTTP */
	char *http_body;
	size_t http_len;
	bool http_static; /* http_body is a compiled-in file (web.h): not freed */
};

struct server {
	struct vm_server_config cfg;
	const char *config_path;
	void (*overrides)(struct vm_server_config *, void *);
	void *overrides_arg;
	struct vm_loop *loop;
	struct lws_vhost *vh;
	struct vm_clock *clock;
	struct vm_signals *signals;
	struct vm_model *model; /* for new utterances; running ones hold theirs */
	struct vm_session **sessions;
	size_t n_sessions, sessions_cap;
	struct vm_session *capture_session;
	struct conn *conns;
	int64_t tick_next_ns, tick_period_ns; /* the clock's next nominal tick */
	uint64_t tick_expirations;            /* periods come and not yet ticked */
	bool tick_deferred;                   /* a late tick waits for tick_sul */
	lws_sorted_usec_list_t tick_sul;
	size_t analyse_from;      /* first session of the next tick's ingest */
	int64_t next_stall_check_ns;
	int64_t next_expiry_check_ns;
	bool stopping;
	int64_t stop_deadline_ns;
	bool draining;             /* SIGQUIT or POST /drain; stopping follows */
	size_t http_open;          /* HTTP connections (a drain answers them all) */
	size_t n_mux;              /* /v1/mux connections (make_frames flushes them) */
	int64_t drain_deadline_ns; /* then running utterances are cut */
	int exit_code;
	struct vm_notify *notify;
	struct vm_sendq *sendq; /* NULL: each frame through lws_write() */
	bool batching;          /* in make_frames(): frames go to sendq */
	struct vm_capture *capture; /* NULL: no capture configured */
	bool capture_cannot_recognise; /* tried, and this build or host cannot */
	bool capture_was_up;
	float *capture_buf;
	uint64_t next_principal; /* of connections without a token */
	struct vm_sink *sinks[VM_SINK_MAX];
	size_t n_sinks;
	char state_dir[1024];
};

static struct server srv;

static int64_t now_ns(void)
{
	return vm_clock_now_ns();
}

/* ---- outgoing ---- */

/* The header of an unmasked final text frame of len bytes (RFC 6455 5.2),
 * written just before the payload at p; returns its length. */
static size_t ws_text_header(unsigned char *p, size_t len)
{
	if (len < 126) {
		p[-2] = 0x81;
		p[-1] = (unsigned char)len;
		return 2;
	}
	if (len < 65536) {
		p[-4] = 0x81;
		p[-3] = 126;
		p[-2] = (unsigned char)(len >> 8);
		p[-1] = (unsigned char)len;
		return 4;
	}
	p[-10] = 0x81;
	p[-9] = 127;
	for (int i = 0; i < 8; i++)
		p[-1 - i] = (unsigned char)((uint64_t)len >> (8 * i));
	return 10;
}

/* A paced frame is written straight from the tick when nothing else waits
 * for this connection: it leaves at the tick's time, not after whatever the
 * next pass of the event loop brings, and costs no extra pass.  In the tick
 * it joins the io_uring batch (frame_sent() has its result); a short write
 * is kept by libwebsockets (lws_partial_buffered) and finished on POLLOUT
 * before anything else; until then frames take the slot. */
static bool conn_write_now(struct conn *c, const char *msg, size_t len)
{
	if (c->frame_pending || c->ctrl_n || c->audio_n || c->close_after || c->in_flight ||
	    len > c->frame_cap || lws_partial_buffered(c->wsi))
		return false;
	unsigned char *payload = c->frame + LWS_PRE;
	memcpy(payload, msg, len);
	if (srv.batching) {
		/* the WebSocket framing libwebsockets would add: no extension
		 * is negotiated, and a server does not mask */
		c->flight_hdr = ws_text_header(payload, len);
		c->frame_len = len;
		c->in_flight = true;
		vm_sendq_add(srv.sendq, lws_get_socket_fd(c->wsi), payload - c->flight_hdr,
			     c->flight_hdr + len, c);
		return true;
	}
	if (lws_write(c->wsi, payload, len, LWS_WRITE_TEXT) < (int)len) {
		c->closing = true; /* the socket failed: close it from its callback */
		lws_callback_on_writable(c->wsi);
	}
	return true;
}

/* Something waits for this connection: note since when, ask for POLLOUT. */
static void conn_wait(struct conn *c)
{
	if (!c->waiting_since_ns)
		c->waiting_since_ns = now_ns();
	lws_callback_on_writable(c->wsi);
}

/* The frame at c->frame + LWS_PRE (frame_len bytes) waits in the slot,
 * replacing one that waited there (latest frame wins). */
static void slot_frame(struct conn *c)
{
	if (c->frame_pending)
		vm_metrics.frames_dropped++;
	c->frame_pending = true;
	c->frame_order = ++c->queued;
	conn_wait(c);
}

/* The result of a batched frame (vm_sendq_done_fn). */
static void frame_sent(void *tag, int result, void *arg)
{
	(void)arg;
	struct conn *c = tag;
	size_t total = c->flight_hdr + c->frame_len;
	c->in_flight = false;
	vm_metrics.frames_batched++;
	if (result == (int)total)
		return;
	if (result == -EAGAIN || result == -EWOULDBLOCK) {
		slot_frame(c); /* the socket took nothing */
		return;
	}
	if (result > 0) {
		/* The rest of the frame must leave before any other byte:
		 * libwebsockets keeps it and drains it first (a raw write on
		 * a WebSocket connection is lws_issue_raw()). */
		vm_metrics.frames_partial++;
		unsigned char *rest = c->frame + LWS_PRE - c->flight_hdr + result;
		if (lws_write(c->wsi, rest, total - (size_t)result, LWS_WRITE_RAW) >= 0)
			return;
	}
	c->closing = true; /* the socket failed: close it from its callback */
	lws_callback_on_writable(c->wsi);
}

static void conn_send(void *p, const char *msg, size_t len, enum vm_send_kind kind)
{
	if (vm_mux_is_vconn(p)) {
		vm_mux_send(p, msg, len, kind);
		return;
	}
	struct conn *c = p;
	if (c->closing)
		return;
	if (kind == VM_SEND_FRAME_NOW && conn_write_now(c, msg, len))
		return;
	if (kind != VM_SEND_CONTROL) {
		if (len > c->frame_cap)
			return;
		if (c->in_flight) /* the slot's buffer is being sent: finish that */
			vm_sendq_flush(srv.sendq);
		memcpy(c->frame + LWS_PRE, msg, len);
		c->frame_len = len;
		slot_frame(c);
		return;
	}
	if (c->ctrl_n == CTRL_SLOTS || len > CTRL_MAX) {
		vm_metrics.log_suppressed++;
		return;
	}
	int at = (c->ctrl_head + c->ctrl_n) % CTRL_SLOTS;
	memcpy(c->ctrl[at] + LWS_PRE, msg, len);
	c->ctrl_len[at] = len;
	c->ctrl_order[at] = ++c->queued;
	c->ctrl_n++;
	conn_wait(c);
}

/* A binary message (speech audio) for the producer, in order with the rest;
 * the session asked conn_audio_room first. */
static void conn_send_audio(void *p, const void *data, size_t len)
{
	if (vm_mux_is_vconn(p)) {
		vm_mux_send_audio(p, data, len);
		return;
	}
	struct conn *c = p;
	if (c->closing || !c->audio || c->audio_n == AUDIO_SLOTS || len > AUDIO_MAX)
		return;
	int at = (c->audio_head + c->audio_n) % AUDIO_SLOTS;
	memcpy(c->audio + (size_t)at * (LWS_PRE + AUDIO_MAX) + LWS_PRE, data, len);
	c->audio_len[at] = len;
	c->audio_order[at] = ++c->queued;
	c->audio_n++;
	conn_wait(c);
}

static size_t conn_audio_room(void *p)
{
	if (vm_mux_is_vconn(p))
		return vm_mux_audio_room(p);
	struct conn *c = p;
	if (c->closing)
		return 0;
	if (!c->audio && !(c->audio = malloc((size_t)AUDIO_SLOTS * (LWS_PRE + AUDIO_MAX))))
		return 0;
	return (size_t)(AUDIO_SLOTS - c->audio_n) * AUDIO_MAX;
}

static void conn_close(void *p)
{
	if (vm_mux_is_vconn(p)) {
		vm_mux_close(p);
		return;
	}
	struct conn *c = p;
	c->close_after = true;
	lws_callback_on_writable(c->wsi);
}

static bool conn_frame_pending(void *p)
{
	if (vm_mux_is_vconn(p))
		return vm_mux_frame_pending(p);
	return ((struct conn *)p)->frame_pending;
}

/* A binary mux connection encodes its frames from their numbers. */
static bool conn_wants_values(void *p)
{
	return vm_mux_is_vconn(p) && vm_mux_wants_values(p);
}

static void conn_send_frame(void *p, const struct vm_session_frame *f, enum vm_send_kind kind)
{
	if (vm_mux_is_vconn(p))
		vm_mux_send_frame(p, f, kind);
}

/* A session of a mux connection is never held back: holding the socket
 * would hold every other session on it. */
static bool conn_pause(void *p, bool paused)
{
	if (vm_mux_is_vconn(p))
		return false;
	struct conn *c = p;
	if (!c->closing)
		lws_rx_flow_control(c->wsi, paused ? 0 : 1);
	return true;
}

static int admit_start(void *conn, const struct vm_session *self,
		       const struct vm_session_claim *claim, char *why, size_t why_len);
static void session_frame(const struct vm_session *s, const struct vm_model *m, uint64_t k,
			  const float *weights);

static const struct vm_session_ops session_ops = {
	.send = conn_send,
	.close = conn_close,
	.frame_pending = conn_frame_pending,
	.pause = conn_pause,
	.admit = admit_start,
	.frame = session_frame,
	.send_audio = conn_send_audio,
	.audio_room = conn_audio_room,
	.wants_values = conn_wants_values,
	.send_frame = conn_send_frame,
};

/* Writes one queued message; returns -1 to close the connection. */
static int conn_writable(struct conn *c)
{
	if (c->closing)
		return -1;
	if (c->mux && !c->ctrl_n) {
		int r = vm_mux_writable(c->mux); /* 1: it had nothing to write */
		if (r <= 0)
			return r;
	}
	unsigned char *buf;
	size_t len;
	bool frame = false;
	bool frame_first = c->frame_pending &&
			   (!c->ctrl_n || c->frame_order < c->ctrl_order[c->ctrl_head]);
	/* audio goes before whatever was queued after it */
	bool audio_first = c->audio_n &&
			   (!c->ctrl_n || c->audio_order[c->audio_head] < c->ctrl_order[c->ctrl_head]) &&
			   (!c->frame_pending || c->audio_order[c->audio_head] < c->frame_order);
	if (audio_first) {
		buf = c->audio + (size_t)c->audio_head * (LWS_PRE + AUDIO_MAX);
		len = c->audio_len[c->audio_head];
		if (lws_write(c->wsi, buf + LWS_PRE, len, LWS_WRITE_BINARY) < (int)len)
			return -1;
		c->audio_head = (c->audio_head + 1) % AUDIO_SLOTS;
		c->audio_n--;
		if (c->session)
			vm_session_writable(c->session, c); /* room for more speech */
		c->waiting_since_ns = (c->ctrl_n || c->frame_pending || c->audio_n) ? now_ns() : 0;
		lws_callback_on_writable(c->wsi);
		return 0;
	}
	if (c->ctrl_n && !frame_first) {
		buf = c->ctrl[c->ctrl_head];
		len = c->ctrl_len[c->ctrl_head];
	} else if (c->frame_pending) {
		buf = c->frame;
		len = c->frame_len;
		frame = true;
	} else {
		if (c->close_after && c->going_away) {
			lws_close_reason(c->wsi, LWS_CLOSE_STATUS_GOINGAWAY, (unsigned char *)"drained",
					 7);
			return -1;
		}
		if (c->close_after) {
			lws_close_reason(c->wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, NULL, 0);
			return -1;
		}
		return 0;
	}
	if (lws_write(c->wsi, buf + LWS_PRE, len, LWS_WRITE_TEXT) < (int)len)
		return -1;
	if (frame) {
		c->frame_pending = false;
		if (c->session)
			vm_session_writable(c->session, c);
	} else {
		c->ctrl_head = (c->ctrl_head + 1) % CTRL_SLOTS;
		c->ctrl_n--;
	}
	c->waiting_since_ns = (c->ctrl_n || c->frame_pending || c->audio_n) ? now_ns() : 0;
	if (c->ctrl_n || c->frame_pending || c->audio_n || c->close_after ||
	    (c->mux && vm_mux_waiting_since(c->mux)))
		lws_callback_on_writable(c->wsi);
	return 0;
}

static void send_fatal(struct conn *c, enum vm_error_code e, const char *message)
{
	char buf[512];
	size_t n = vm_protocol_error_json(buf, sizeof buf, e, message);
	vm_metrics.rejected[e]++;
	conn_send(c, buf, n, VM_SEND_CONTROL);
	conn_close(c);
}

/* ---- sessions ---- */

/* A frame of session s for the sinks that follow it (a few at most). */
static void session_frame(const struct vm_session *s, const struct vm_model *m, uint64_t k,
			  const float *weights)
{
	if (!srv.n_sinks)
		return;
	const char *id = vm_session_id(s);
	for (size_t i = 0; i < srv.n_sinks; i++)
		if (!strcmp(vm_sink_session(srv.sinks[i]), id))
			vm_sink_frame(srv.sinks[i], m, k, weights);
}

static struct vm_session_config session_config(void)
{
	return (struct vm_session_config){
		.model = srv.model,
		.ops = &session_ops,
		.fps = srv.cfg.fps,
		.lookahead_s = srv.cfg.lookahead_s,
		.max_clients = srv.cfg.max_clients_per_session,
		.max_events = srv.cfg.max_phonemes,
		.idle_timeout_s = srv.cfg.session_idle_timeout_s,
		.log_lines_per_s = srv.cfg.log_lines_per_s,
		.recognise_method = srv.cfg.recogniser,
		.instance = srv.cfg.instance,
	};
}

static struct vm_session *find_session(const char *id)
{
	for (size_t i = 0; i < srv.n_sessions; i++)
		if (!strcmp(vm_session_id(srv.sessions[i]), id))
			return srv.sessions[i];
	return NULL;
}

static void free_session_at(size_t i)
{
	vm_session_free(srv.sessions[i]);
	srv.sessions[i] = srv.sessions[--srv.n_sessions];
	vm_metrics.sessions = srv.n_sessions;
}

static void free_session(struct vm_session *s)
{
	for (size_t i = 0; i < srv.n_sessions; i++)
		if (srv.sessions[i] == s) {
			free_session_at(i);
			return;
		}
}

/* At max_sessions, the oldest session nobody has started for
 * session_start_timeout_s gives its place up: its connections are closed,
 * so that connections that never start hold no place for long. */
static bool evict_unstarted(int64_t now)
{
	int64_t limit = now - (int64_t)(srv.cfg.session_start_timeout_s * NS);
	struct vm_session *oldest = NULL;
	for (size_t i = 0; i < srv.n_sessions; i++) {
		struct vm_session *s = srv.sessions[i];
		if (!vm_session_claimed(s) && vm_session_created_ns(s) <= limit &&
		    (!oldest || vm_session_created_ns(s) < vm_session_created_ns(oldest)))
			oldest = s;
	}
	if (!oldest)
		return false;
	char msg[160];
	snprintf(msg, sizeof msg, "session %s was not started within %g s and its place was "
				  "needed", vm_session_id(oldest), srv.cfg.session_start_timeout_s);
	for (struct conn *c = srv.conns; c; c = c->next) {
		if (c->mux)
			vm_mux_drop_session(c->mux, oldest, VM_ERR_TOO_MANY_SESSIONS, msg, now);
		if (c->session != oldest)
			continue;
		vm_session_detach(oldest, c, now);
		c->session = NULL;
		vm_metrics.clients--;
		send_fatal(c, VM_ERR_TOO_MANY_SESSIONS, msg);
	}
	free_session(oldest);
	return true;
}

static struct vm_session *open_session(const char *id, int64_t now)
{
	struct vm_session *s = find_session(id);
	if (s)
		return s;
	if (srv.n_sessions >= srv.cfg.max_sessions && !evict_unstarted(now))
		return NULL;
	if (srv.n_sessions >= srv.sessions_cap) /* above a limit lowered by a reload */
		return NULL;
	struct vm_session_config sc = session_config();
	if (vm_session_new(id, &sc, &s) < 0)
		return NULL;
	srv.sessions[srv.n_sessions++] = s;
	vm_metrics.sessions = srv.n_sessions;
	return s;
}

static void drop_expired_sessions(int64_t now)
{
	for (size_t i = 0; i < srv.n_sessions;) {
		if (vm_session_expired(srv.sessions[i], now))
			free_session_at(i);
		else
			i++;
	}
}

/* ---- limits per client ---- */

static bool is_token(const struct vm_client *w)
{
	return w->principal & VM_PRINCIPAL_TOKEN;
}

/* The connections of conn's address, and of its token, but conn. */
static void count_connections(const struct conn *me, size_t *by_address, size_t *by_token)
{
	*by_address = *by_token = 0;
	for (const struct conn *c = srv.conns; c; c = c->next) {
		if (c == me || c->is_http)
			continue;
		*by_address += me->who.address && c->who.address == me->who.address;
		*by_token += is_token(&me->who) && c->who.principal == me->who.principal;
	}
}

/* The session's start, for the limits across sessions. */
static int admit_start(void *conn, const struct vm_session *self,
		       const struct vm_session_claim *claim, char *why, size_t why_len)
{
	(void)conn;
	size_t by_address = 0, by_token = 0, recognising = 0, speaking = 0;
	for (size_t i = 0; i < srv.n_sessions; i++) {
		const struct vm_session *s = srv.sessions[i];
		struct vm_client owner;
		if (s == self)
			continue;
		recognising += vm_session_recognising(s);
		speaking += vm_session_speaking(s);
		if (!vm_session_owner(s, &owner))
			continue;
		by_address += claim->who->address && owner.address == claim->who->address;
		by_token += is_token(claim->who) && owner.principal == claim->who->principal;
	}
	if (claim->owns && by_address >= srv.cfg.max_sessions_per_address) {
		snprintf(why, why_len, "this address already owns %zu sessions "
				       "(limits.max_sessions_per_address)", by_address);
		return -EUSERS;
	}
	if (claim->owns && is_token(claim->who) && by_token >= srv.cfg.max_sessions_per_token) {
		snprintf(why, why_len, "this token already owns %zu sessions "
				       "(limits.max_sessions_per_token)", by_token);
		return -EUSERS;
	}
	if (claim->speak && speaking >= srv.cfg.max_speaking_sessions) {
		snprintf(why, why_len, "the daemon already speaks in %zu sessions "
				       "(limits.max_speaking_sessions)", speaking);
		return -EBUSY;
	}
	if (claim->recognise && recognising >= srv.cfg.max_recognising_sessions) {
		snprintf(why, why_len, "the daemon already recognises %zu sessions "
				       "(limits.max_recognising_sessions)", recognising);
		return -EBUSY;
	}
	return 0;
}

/* 0, or a fatal error sent when conn is one too many of its address or
 * token. */
static int check_connection_limits(struct conn *c)
{
	size_t by_address, by_token;
	count_connections(c, &by_address, &by_token);
	char msg[160];
	if (by_address >= srv.cfg.max_connections_per_address)
		snprintf(msg, sizeof msg, "this address already has %zu connections "
					  "(limits.max_connections_per_address)", by_address);
	else if (is_token(&c->who) && by_token >= srv.cfg.max_connections_per_token)
		snprintf(msg, sizeof msg, "this token already has %zu connections "
					  "(limits.max_connections_per_token)", by_token);
	else
		return 0;
	send_fatal(c, VM_ERR_TOO_MANY_CONNECTIONS, msg);
	return -EUSERS;
}

/* FNV-1a: the address as a number (0 for none). */
static uint64_t hash_address(const char *a)
{
	uint64_t h = 14695981039346656037ULL;
	for (; *a; a++)
		h = (h ^ (unsigned char)*a) * 1099511628211ULL;
	return h ? h : 1;
}

/* ---- connections ---- */

static int conn_init(struct conn *c, struct lws *wsi)
{
	memset(c, 0, sizeof *c);
	c->wsi = wsi;
	c->frame_cap = vm_encode_frame_max(VM_MAX_VISEMES);
	c->frame = malloc(LWS_PRE + c->frame_cap);
	if (!c->frame)
		return -1;
	for (int i = 0; i < CTRL_SLOTS; i++)
		if (!(c->ctrl[i] = malloc(LWS_PRE + CTRL_MAX)))
			return -1;
	c->next = srv.conns;
	if (srv.conns)
		srv.conns->prev = c;
	srv.conns = c;
	return 0;
}

static void conn_destroy(struct conn *c)
{
	if (c->mux) {
		vm_mux_free(c->mux, now_ns());
		c->mux = NULL;
		srv.n_mux--;
		vm_metrics.mux_connections = srv.n_mux;
	}
	if (c->session) {
		int64_t now = now_ns();
		vm_session_detach(c->session, c, now);
		if (vm_session_expired(c->session, now)) /* nobody started it */
			free_session(c->session);
		c->session = NULL;
		vm_metrics.clients--;
	}
	if (c->prev)
		c->prev->next = c->next;
	else if (srv.conns == c)
		srv.conns = c->next;
	if (c->next)
		c->next->prev = c->prev;
	c->prev = c->next = NULL;
	free(c->frame);
	free(c->audio);
	c->audio = NULL;
	c->audio_n = 0;
	for (int i = 0; i < CTRL_SLOTS; i++)
		free(c->ctrl[i]);
	vm_metrics.rx_buffer_bytes -= c->rx_cap;
	free(c->rx);
	if (!c->http_static)
		free(c->http_body);
	c->frame = NULL;
	c->rx = NULL;
	c->http_body = NULL;
	memset(c->ctrl, 0, sizeof c->ctrl);
}

/* ---- who may connect (auth.h) ---- */

/* A request header's value in buf; NULL when there is none, "" when it does
 * not fit (no token or Origin that long is ours). */
static const char *header(struct lws *wsi, enum lws_token_indexes t, char *buf, int cap)
{
	if (lws_hdr_total_length(wsi, t) <= 0)
		return NULL;
	return lws_hdr_copy(wsi, buf, cap, t) >= 0 ? buf : "";
}

/* What the request's token grants: 0, or the HTTP status that refuses it
 * (403: a browser's page from an Origin not allowed; 401: no token, or not
 * one of ours). */
static int request_grant(struct lws *wsi, bool check_origin, struct vm_grant *g)
{
	char origin[320], host[320], authz[320], query[320];
	if (check_origin &&
	    !vm_auth_origin_allowed(srv.cfg.auth, header(wsi, WSI_TOKEN_ORIGIN, origin, sizeof origin),
				    header(wsi, WSI_TOKEN_HOST, host, sizeof host)))
		return HTTP_STATUS_FORBIDDEN;
	const char *q = lws_get_urlarg_by_name(wsi, "access_token=", query, sizeof query);
	const char *a = header(wsi, WSI_TOKEN_HTTP_AUTHORIZATION, authz, sizeof authz);
	return vm_auth_check(srv.cfg.auth, a, q, g) < 0 ? HTTP_STATUS_UNAUTHORIZED : 0;
}

static const char *refusal(int status)
{
	return status == HTTP_STATUS_UNAUTHORIZED
		       ? "unauthorized: this daemon wants a token (Authorization: Bearer TOKEN, or "
			 "?access_token=TOKEN in the URL)\n"
		       : "forbidden: this token lacks the role, or this Origin may not connect "
			 "(allowed_origins in the daemon's configuration)\n";
}

/* Status, headers and body of a refusal at once: an upgrade's answer must
 * be complete when LWS_CALLBACK_HTTP_CONFIRM_UPGRADE returns, and is written
 * by hand because libwebsockets has not yet read the request's HTTP version
 * then (its lws_add_http_header_status() would say HTTP/1.0, which
 * WebSocket clients refuse).  libwebsockets closes the connection after it.
 * 0 or -1. */
static int http_refuse(struct lws *wsi, int status)
{
	unsigned char buf[LWS_PRE + 1024], *start = buf + LWS_PRE;
	const char *body = refusal(status);
	int n = snprintf((char *)start, sizeof buf - LWS_PRE,
			 "HTTP/1.1 %d %s\r\n"
			 "content-type: text/plain; charset=utf-8\r\n"
			 "content-length: %zu\r\n"
			 "%s"
			 "connection: close\r\n\r\n%s",
			 status, status == HTTP_STATUS_UNAUTHORIZED ? "Unauthorized" : "Forbidden",
			 strlen(body),
			 status == HTTP_STATUS_UNAUTHORIZED
				 ? "www-authenticate: Bearer realm=\"visemed\"\r\n"
				 : "",
			 body);
	if (n < 0 || (size_t)n >= sizeof buf - LWS_PRE)
		return -1;
	return lws_write(wsi, start, (size_t)n, LWS_WRITE_HTTP) < n ? -1 : 0;
}

/* Before a WebSocket upgrade: the Origin and the token.  0 lets it proceed,
 * 1 says the refusal has been written, -1 hangs up. */
static int confirm_upgrade(struct lws *wsi)
{
	struct vm_grant g;
	int status = request_grant(wsi, true, &g);
	if (!status)
		return 0;
	if (status == HTTP_STATUS_UNAUTHORIZED)
		vm_metrics.refused_unauthorized++;
	else
		vm_metrics.refused_forbidden++;
	return http_refuse(wsi, status) < 0 ? -1 : 1;
}

/* The connection's token may use session `id` with some role: note its
 * roles and principal; else a fatal forbidden. */
static bool conn_may_use(struct conn *c, struct lws *wsi, const char *id)
{
	struct vm_grant g;
	char msg[160];
	if (request_grant(wsi, false, &g)) /* checked at the upgrade; a reload may fall between */
		snprintf(msg, sizeof msg, "this connection's token is no longer valid");
	else if (!(g.roles & (VM_ROLE_WATCH | VM_ROLE_PRODUCE)))
		snprintf(msg, sizeof msg, "this token may neither watch nor produce (its roles)");
	else if (!vm_auth_session_allowed(srv.cfg.auth, &g, id))
		snprintf(msg, sizeof msg, "this token may not use session %s (its sessions)", id);
	else {
		c->roles = g.roles;
		if (g.authenticated)
			c->who.principal = g.principal;
		return true;
	}
	send_fatal(c, VM_ERR_FORBIDDEN, msg);
	return false;
}

/* Listening beyond loopback without tokens must be asked for. */
static int check_exposure(const char *address, const struct vm_auth *auth, const char *who)
{
	if (vm_auth_required(auth) || vm_auth_address_is_loopback(address))
		return 0;
	if (!vm_auth_allow_unauthenticated(auth)) {
		fprintf(stderr, "%s: %s is not a loopback address, and without tokens anyone who "
				"reaches it could connect: configure auth.tokens or auth.token_file "
				"(docs/OPERATIONS.md, Security), listen on 127.0.0.1, or set "
				"auth.allow_unauthenticated\n",
			who, address[0] ? address : "(every interface)");
		return -1;
	}
	fprintf(stderr, "visemed: warning: listening on %s without tokens "
			"(auth.allow_unauthenticated): anyone who reaches this port may connect\n",
		address[0] ? address : "every interface");
	return 0;
}

static void mux_established(struct conn *c, struct lws *wsi);

static void on_established(struct conn *c, struct lws *wsi)
{
	char path[256] = "", id[72];
	vm_metrics.connections_total++;
	if (conn_init(c, wsi) < 0) {
		lws_set_timeout(wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
		return;
	}
	lws_hdr_copy(wsi, path, sizeof path, WSI_TOKEN_GET_URI);
	char addr[64] = "";
	lws_get_peer_simple(wsi, addr, sizeof addr);
	c->who.principal = ++srv.next_principal;
	c->who.address = addr[0] ? hash_address(addr) : 0;
	if (srv.stopping) {
		send_fatal(c, VM_ERR_SHUTDOWN, "the daemon is stopping");
		return;
	}
	if (!strcmp(path, "/v1/mux")) {
		mux_established(c, wsi);
		return;
	}
	if (!vm_protocol_session_id(path, id, sizeof id)) {
		send_fatal(c, VM_ERR_BAD_PATH,
			   "connect to /v1/sessions/{id} (id of 1-64 characters A-Za-z0-9_.-) or "
			   "/v1/mux");
		return;
	}
	if (srv.draining && !find_session(id)) { /* its running sessions may still be watched */
		send_fatal(c, VM_ERR_DRAINING, "the daemon is draining and takes no new session: "
					       "connect again, the balancer sends you to another");
		return;
	}
	if (!conn_may_use(c, wsi, id) || check_connection_limits(c) < 0)
		return;
	int64_t now = now_ns();
	struct vm_session *s = open_session(id, now);
	if (!s) {
		char msg[128];
		snprintf(msg, sizeof msg, "the daemon already serves %zu sessions", srv.n_sessions);
		send_fatal(c, VM_ERR_TOO_MANY_SESSIONS, msg);
		return;
	}
	/* ?output=NAME: this consumer's own output set (docs/PROTOCOL.md) */
	char output[64];
	const char *set = lws_get_urlarg_by_name(wsi, "output=", output, sizeof output);
	if (vm_session_attach_output(s, c, &c->who, set, now) == 0) {
		c->session = s;
		vm_metrics.clients++;
	}
}

/* Reassembles a text message's fragments up to max_message_bytes: true
 * when the message is complete in c->rx.  One too large is reported (to
 * its session, or to the mux) and discarded. */
static bool text_complete(struct conn *c, const void *in, size_t len, bool first, bool last)
{
	if (first) {
		c->rx_len = 0;
		c->rx_too_big = false;
	}
	if (!c->rx_too_big) {
		if (c->rx_len + len > srv.cfg.max_message_bytes) {
			c->rx_too_big = true;
			char msg[128];
			snprintf(msg, sizeof msg, "a message larger than %zu bytes; discarded",
				 srv.cfg.max_message_bytes);
			if (c->mux)
				vm_mux_error(c->mux, VM_ERR_TOO_BIG, msg);
			else
				vm_session_error(c->session, c, VM_ERR_TOO_BIG, msg);
		} else {
			if (c->rx_len + len > c->rx_cap) {
				size_t cap = c->rx_cap ? c->rx_cap : 4096;
				while (cap < c->rx_len + len)
					cap *= 2;
				char *p = realloc(c->rx, cap);
				if (!p) {
					c->rx_too_big = true;
					return false;
				}
				c->rx = p;
				vm_metrics.rx_buffer_bytes += cap - c->rx_cap;
				c->rx_cap = cap;
			}
			if (len) /* an empty message may come before any buffer */
				memcpy(c->rx + c->rx_len, in, len);
			c->rx_len += len;
		}
	}
	return last && !c->rx_too_big;
}

/* A large message's buffer goes back once it has been handled. */
static void rx_release(struct conn *c, bool last)
{
	if (last && c->rx_cap > RX_KEEP) {
		vm_metrics.rx_buffer_bytes -= c->rx_cap;
		free(c->rx);
		c->rx = NULL;
		c->rx_cap = c->rx_len = 0;
	}
}

static void mux_receive(struct conn *c, const void *in, size_t len, bool first, bool last)
{
	int64_t now = now_ns();
	if (lws_frame_is_binary(c->wsi)) {
		vm_mux_audio(c->mux, in, len, first, last, now);
		return;
	}
	if (text_complete(c, in, len, first, last))
		vm_mux_text(c->mux, c->rx, c->rx_len, now);
	rx_release(c, last);
}

/* ---- /v1/mux (mux.h) ---- */

static struct vm_session *mux_open_session(const char *id, int64_t now, enum vm_error_code *e,
					   char *why, size_t why_len)
{
	if (srv.stopping || (srv.draining && !find_session(id))) {
		*e = srv.stopping ? VM_ERR_SHUTDOWN : VM_ERR_DRAINING;
		snprintf(why, why_len, srv.stopping ? "the daemon is stopping"
						    : "the daemon is draining and takes no new "
						      "session: join it on another daemon");
		return NULL;
	}
	struct vm_session *s = open_session(id, now);
	if (!s) {
		*e = VM_ERR_TOO_MANY_SESSIONS;
		snprintf(why, why_len, "the daemon already serves %zu sessions", srv.n_sessions);
	}
	return s;
}

static void mux_left(struct vm_session *s, int64_t now)
{
	if (vm_session_expired(s, now)) /* nobody started it */
		free_session(s);
}

static const struct vm_auth *mux_auth(void)
{
	return srv.cfg.auth;
}

static const struct vm_mux_env mux_env = {
	.open_session = mux_open_session,
	.left = mux_left,
	.auth = mux_auth,
};

/* A /v1/mux connection: its token's grant is kept for each session it
 * joins; ?frames=binary asks for binary frames. */
static void mux_established(struct conn *c, struct lws *wsi)
{
	struct vm_grant g;
	char arg[32];
	if (request_grant(wsi, false, &g)) {
		send_fatal(c, VM_ERR_FORBIDDEN, "this connection's token is no longer valid");
		return;
	}
	if (!(g.roles & (VM_ROLE_WATCH | VM_ROLE_PRODUCE))) {
		send_fatal(c, VM_ERR_FORBIDDEN, "this token may neither watch nor produce (its roles)");
		return;
	}
	c->roles = g.roles;
	if (g.authenticated)
		c->who.principal = g.principal;
	if (check_connection_limits(c) < 0)
		return;
	const char *frames = lws_get_urlarg_by_name(wsi, "frames=", arg, sizeof arg);
	if (frames && strcmp(frames, "binary") && strcmp(frames, "json")) {
		send_fatal(c, VM_ERR_BAD_PATH, "frames= takes json or binary");
		return;
	}
	bool binary = frames && !strcmp(frames, "binary");
	if (vm_mux_new(wsi, &c->who, &g, binary, &mux_env, &c->mux) < 0) {
		send_fatal(c, VM_ERR_LIMIT, "out of memory");
		return;
	}
	srv.n_mux++;
	vm_metrics.mux_connections = srv.n_mux;
}

/* Text messages may arrive in fragments: reassemble up to the limit. */
static void on_receive(struct conn *c, const void *in, size_t len)
{
	struct lws *wsi = c->wsi;
	bool first = lws_is_first_fragment(wsi), last = lws_is_final_fragment(wsi);
	if (c->mux) {
		mux_receive(c, in, len, first, last);
		return;
	}
	if (!c->session)
		return;
	if (!(c->roles & VM_ROLE_PRODUCE)) {
		if (!c->close_after)
			send_fatal(c, VM_ERR_FORBIDDEN,
				   "this connection's token may watch, not produce: it may send "
				   "nothing (its roles lack \"produce\")");
		return;
	}
	int64_t now = now_ns();
	if (lws_frame_is_binary(wsi)) {
		vm_session_audio(c->session, c, in, len, first, last, now);
		return;
	}
	if (text_complete(c, in, len, first, last))
		vm_session_text(c->session, c, c->rx, c->rx_len, now);
	rx_release(c, last);
}

/* ---- HTTP ---- */

/* /metrics with tokens configured: 401 without a valid token, 403 with one
 * that lacks the metrics role; 0 lets it through. */
static int metrics_refused(struct lws *wsi)
{
	struct vm_grant g;
	int status = request_grant(wsi, false, &g);
	return status ? status : (g.roles & VM_ROLE_METRICS) ? 0 : HTTP_STATUS_FORBIDDEN;
}

/* GET /v1/sessions: the live sessions a preview may join, as JSON
 * {"sessions": [{"id", "clients", "started", "recognising"}]}.  With tokens:
 * 401 without a valid one, 403 with one that may neither watch nor produce,
 * and only the sessions its globs allow.  NULL when out of memory; *status
 * is set. */
static char *sessions_json(struct lws *wsi, int *status)
{
	struct vm_grant g;
	*status = request_grant(wsi, false, &g);
	if (!*status && !(g.roles & (VM_ROLE_WATCH | VM_ROLE_PRODUCE)))
		*status = HTTP_STATUS_FORBIDDEN;
	if (*status)
		return strdup(refusal(*status));
	*status = HTTP_STATUS_OK;
	cJSON *root = cJSON_CreateObject(), *list = cJSON_AddArrayToObject(root, "sessions");
	for (size_t i = 0; list && i < srv.n_sessions; i++) {
		const struct vm_session *s = srv.sessions[i];
		if (!vm_auth_session_allowed(srv.cfg.auth, &g, vm_session_id(s)))
			continue;
		cJSON *o = cJSON_CreateObject();
		if (!o)
			break;
		cJSON_AddStringToObject(o, "id", vm_session_id(s));
		cJSON_AddNumberToObject(o, "clients", (double)vm_session_clients(s));
		cJSON_AddBoolToObject(o, "started", vm_session_claimed(s));
		cJSON_AddBoolToObject(o, "recognising", vm_session_recognising(s));
		cJSON_AddItemToArray(list, o);
	}
	char *text = list ? cJSON_PrintUnformatted(root) : NULL;
	cJSON_Delete(root);
	if (!text)
		return NULL;
	char *out = malloc(strlen(text) + 2); /* with a newline, and our free() */
	if (out)
		sprintf(out, "%s\n", text);
	cJSON_free(text);
	return out;
}

static void begin_drain(const char *by);
static void drain_step(int64_t now);

/* /readyz: may a balancer send this daemon new sessions?  NULL: yes; else
 * why not, in buf. */
static const char *not_ready(char *buf, size_t cap)
{
	size_t n = 0; /* sessions nobody started give their place up (evict_unstarted) */
	for (size_t i = 0; i < srv.n_sessions; i++)
		n += srv.sessions[i] != srv.capture_session && vm_session_claimed(srv.sessions[i]);
	if (srv.stopping)
		return "stopping";
	if (srv.draining)
		return "draining";
	if (n >= srv.cfg.max_sessions) {
		snprintf(buf, cap, "full: %zu sessions (limits.max_sessions)", n);
		return buf;
	}
	if (srv.capture && !srv.capture_was_up)
		return "capture down: no audio from the capture device";
	return NULL;
}

static int http_request(struct conn *c, struct lws *wsi, const char *uri)
{
	if (!c->is_http) /* its first request (libwebsockets zeroes c) */
		srv.http_open++;
	memset(c, 0, sizeof *c);
	c->is_http = true;
	bool post = lws_hdr_total_length(wsi, WSI_TOKEN_POST_URI) > 0;
	bool guarded = !strcmp(uri, "/metrics") || !strcmp(uri, "/drain");
	int status = HTTP_STATUS_OK, refused = guarded ? metrics_refused(wsi) : 0;
	const char *type = "text/plain; charset=utf-8";
	const struct vm_web_file *file = vm_web_find(uri);
	char why[160];
	const char *busy;
	if (file) { /* the preview page (web/): compiled in, never needs a token */
		c->http_body = (char *)file->body;
		c->http_len = file->len;
		c->http_static = true;
		type = file->type;
	} else if (!strcmp(uri, "/healthz") || !strcmp(uri, "/readyz")) {
		/* /healthz: live (the loop answers), but not while leaving;
		 * /readyz: new sessions are welcome */
		char full[96];
		busy = uri[1] == 'r' ? not_ready(full, sizeof full)
		       : srv.stopping ? "stopping" : srv.draining ? "draining" : NULL;
		snprintf(why, sizeof why, "%s\n", busy ? busy : uri[1] == 'r' ? "ready" : "ok");
		c->http_body = strdup(why);
		if (busy)
			status = HTTP_STATUS_SERVICE_UNAVAILABLE;
	} else if (refused) {
		status = refused;
		c->http_body = strdup(refusal(status));
	} else if (!strcmp(uri, "/drain") && !post) {
		status = HTTP_STATUS_METHOD_NOT_ALLOWED;
		c->http_body = strdup("method not allowed: POST /drain drains the daemon\n");
	} else if (!strcmp(uri, "/drain")) {
		begin_drain("POST /drain");
		status = 202; /* Accepted: the drain has begun */
		c->http_body = strdup(srv.stopping ? "stopping\n" : "draining\n");
	} else if (!strcmp(uri, "/metrics")) {
		size_t cap = 16384;
		c->http_body = malloc(cap);
		int n = c->http_body ? vm_metrics_render(&vm_metrics, c->http_body, cap) : -1;
		if (n < 0) {
			free(c->http_body);
			c->http_body = NULL;
		}
		type = "text/plain; version=0.0.4; charset=utf-8";
	} else if (!strcmp(uri, "/v1/sessions")) {
		c->http_body = sessions_json(wsi, &status);
		if (status == HTTP_STATUS_OK)
			type = "application/json";
	} else {
		c->http_body = strdup("not found: visemed serves its preview page at /, /healthz, "
				      "/readyz, /metrics, POST /drain, /v1/sessions and WebSocket "
				      "sessions at /v1/sessions/{id}\n");
		status = HTTP_STATUS_NOT_FOUND;
	}
	if (!c->http_body)
		return -1;
	if (!c->http_static)
		c->http_len = strlen(c->http_body);
	unsigned char hdr[LWS_PRE + 2048], *start = hdr + LWS_PRE, *p = start,
					   *end = hdr + sizeof hdr - 1;
	static const char challenge[] = "Bearer realm=\"visemed\"", nosniff[] = "nosniff",
			  no_cache[] = "no-cache";
	char csp[1400], host[320];
	if (c->http_static)
		vm_web_csp(header(wsi, WSI_TOKEN_HOST, host, sizeof host), csp, sizeof csp);
	if (lws_add_http_common_headers(wsi, (unsigned int)status, type, c->http_len, &p, end) ||
	    (status == HTTP_STATUS_UNAUTHORIZED &&
	     lws_add_http_header_by_token(wsi, WSI_TOKEN_HTTP_WWW_AUTHENTICATE,
					  (const unsigned char *)challenge, sizeof challenge - 1, &p,
					  end)) ||
	    lws_add_http_header_by_name(wsi, (const unsigned char *)"x-content-type-options:",
					(const unsigned char *)nosniff, sizeof nosniff - 1, &p, end) ||
	    (c->http_static &&
	     (lws_add_http_header_by_name(wsi, (const unsigned char *)"content-security-policy:",
					  (const unsigned char *)csp, (int)strlen(csp), &p, end) ||
	      lws_add_http_header_by_token(wsi, WSI_TOKEN_HTTP_CACHE_CONTROL,
					   (const unsigned char *)no_cache, sizeof no_cache - 1,
					   &p, end))) ||
	    lws_finalize_write_http_header(wsi, start, &p, end))
		return -1;
	lws_callback_on_writable(wsi);
	return 0;
}

static int http_writable(struct conn *c, struct lws *wsi)
{
	if (!c->http_body)
		return -1;
	unsigned char *buf = malloc(LWS_PRE + c->http_len);
	if (!buf)
		return -1;
	memcpy(buf + LWS_PRE, c->http_body, c->http_len);
	int n = lws_write(wsi, buf + LWS_PRE, c->http_len, LWS_WRITE_HTTP_FINAL);
	free(buf);
	if (!c->http_static)
		free(c->http_body);
	c->http_body = NULL;
	if (n < (int)c->http_len)
		return -1;
	return lws_http_transaction_completed(wsi) ? -1 : 0;
}

/* ---- the clock, signals, capture ---- */

static void reload(void);

/* A client has stalled when something has waited for it (in our slots, in
 * libwebsockets, or in its socket, unsent because its receive window is
 * closed) and it has taken nothing (no byte acknowledged, no message of
 * ours written) for client_max_lag_s.  Frames are written straight into
 * the socket, so the kernel's queue, not only our slots, tells whether it
 * reads.  A message written since the stall began is progress too: an
 * asap consumer that keeps up always has the next frame waiting in our
 * slot while its socket is empty (a recognising asap utterance of 66 s
 * takes some 3 s to make, and its consumer was closed at 2 s). */
static bool conn_stalled(struct conn *c, int64_t now, int64_t lag)
{
	int64_t waiting = c->waiting_since_ns;
	if (c->mux && vm_mux_waiting_since(c->mux) > waiting)
		waiting = vm_mux_waiting_since(c->mux);
	bool waits = waiting || lws_partial_buffered(c->wsi);
	struct vm_sockstat st = {0};
	if (vm_sockstat(lws_get_socket_fd(c->wsi), &st) == 0 && st.unsent)
		waits = true;
	bool took = (st.unsent && st.acked != c->acked) ||
		    waiting > c->stall_since_ns; /* written since */
	if (!waits || !c->stall_since_ns || took)
		c->stall_since_ns = waits ? now : 0; /* nothing waits, or it took some */
	if (st.unsent)
		c->acked = st.acked;
	return waits && now - c->stall_since_ns > lag;
}

static void check_stalled(int64_t now)
{
	int64_t lag = (int64_t)(srv.cfg.client_max_lag_s * NS);
	for (struct conn *c = srv.conns; c; c = c->next) {
		if (c->closing || c->is_http || !conn_stalled(c, now, lag))
			continue;
		/* Its socket is full: no message can reach it; just close. */
		vm_metrics.rejected[VM_ERR_TOO_SLOW]++;
		fprintf(stderr, "visemed: closing a client of session %s: it took nothing for %g s\n",
			c->session ? vm_session_id(c->session) : "-", srv.cfg.client_max_lag_s);
		c->closing = true;
		lws_set_timeout(c->wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
	}
}

/* The capture session's utterance, recognising its phonemes when so
 * configured and built (else clients send them, and the log says why). */
static int start_local(int64_t now)
{
	char why[300];
	const struct vm_server_config *c = &srv.cfg;
	bool recognise = c->capture.recognise && !srv.capture_cannot_recognise;
	int e = vm_session_start_local(srv.capture_session, c->capture.sample_rate, recognise, now,
				       why, sizeof why);
	if (e < 0 && recognise) {
		/* said once: the device may come and go many times */
		fprintf(stderr, "visemed: session %s: its phonemes cannot be recognised (%s); its "
				"clients may send them\n",
			c->capture.session, why);
		srv.capture_cannot_recognise = true;
		e = vm_session_start_local(srv.capture_session, c->capture.sample_rate, false, now,
					   why, sizeof why);
	}
	if (e < 0)
		fprintf(stderr, "visemed: capture: %s\n", why);
	return e;
}

static void poll_capture(int64_t now)
{
	if (!srv.capture)
		return;
	bool up;
	size_t n;
	do {
		n = vm_capture_poll(srv.capture, now, srv.capture_buf, CAPTURE_CHUNK, &up);
		if (up && !srv.capture_was_up) {
			start_local(now);
		} else if (!up && srv.capture_was_up) {
			vm_session_end_local(srv.capture_session, "device_lost");
		}
		srv.capture_was_up = up;
		vm_session_local_audio(srv.capture_session, srv.capture_buf, n, now);
	} while (n == CAPTURE_CHUNK);
	vm_metrics.capture_up = up;
	vm_metrics.ring_overruns = vm_capture_overruns(srv.capture);
}

static void stop_loop(void)
{
	vm_loop_stop(srv.loop);
}

/* The frames due at this tick.  Each is made from all the audio received
 * for it, analysed just before, while the tick is within its period; past
 * that (an overloaded daemon) frames keep their time and use what has been
 * analysed, and producers whose audio waits are paused (TCP slows them down)
 * until it is. */
static void make_frames(int64_t tick_ns, int64_t t0)
{
	int64_t budget_end = t0 + srv.tick_period_ns;
	bool in_budget = true;
	srv.batching = srv.sendq != NULL;
	for (size_t i = 0; i < srv.n_sessions; i++) {
		if (vm_session_tick_ex(srv.sessions[i], tick_ns, in_budget) && in_budget &&
		    now_ns() > budget_end)
			in_budget = false;
	}
	for (struct conn *c = srv.n_mux ? srv.conns : NULL; c; c = c->next)
		if (c->mux && !c->closing)
			vm_mux_flush(c->mux); /* each connection's frames in one message */
	if (srv.batching) {
		vm_sendq_flush(srv.sendq);
		srv.batching = false;
		vm_metrics.batch_syscalls = vm_sendq_syscalls(srv.sendq);
	}
	if (!in_budget)
		vm_metrics.ticks_over_budget++;
}

/* The frames are out: now the audio that came in since, up to three
 * quarters of the period from the tick's start, starting each time where the
 * last one stopped; what is left waits for its session's next frame or
 * tick. */
static void analyse_received(int64_t t0)
{
	int64_t budget_end = t0 + srv.tick_period_ns * 3 / 4;
	size_t n = srv.n_sessions;
	for (size_t k = 0; k < n; k++) {
		if (vm_session_analyse(srv.sessions[(srv.analyse_from + k) % n]) &&
		    now_ns() > budget_end) {
			srv.analyse_from = (srv.analyse_from + k + 1) % n;
			break;
		}
	}
}

static void tick(void)
{
	uint64_t expirations = srv.tick_expirations;
	srv.tick_expirations = 0;
	int64_t t0 = now_ns();
	/* Frame deadlines are compared with the nominal time of this tick, not
	 * with when the loop got round to the timer: each frame then leaves at
	 * the tick the grid chooses, however late this wake-up was. */
	srv.tick_next_ns += (int64_t)expirations * srv.tick_period_ns;
	int64_t tick_ns = srv.tick_next_ns - srv.tick_period_ns;
	vm_metrics.ticks++;
	if (expirations > 1)
		vm_metrics.ticks_late += expirations - 1;
	poll_capture(t0);
	make_frames(tick_ns, t0);
	analyse_received(t0);
	if (t0 >= srv.next_stall_check_ns) {
		int64_t every = (int64_t)(srv.cfg.client_max_lag_s * NS) / STALL_CHECK_PARTS;
		srv.next_stall_check_ns = t0 + (every > STALL_CHECK_MIN_NS ? every : STALL_CHECK_MIN_NS);
		check_stalled(t0);
	}
	if (t0 >= srv.next_expiry_check_ns) { /* idle timeouts are seconds */
		srv.next_expiry_check_ns = t0 + NS / 4;
		drop_expired_sessions(t0);
	}
	drain_step(t0);
	vm_notify_watchdog(srv.notify, t0);
	double dt = (double)(now_ns() - t0) / NS;
	vm_metrics.tick_seconds_sum += dt;
	if (dt > vm_metrics.tick_seconds_max)
		vm_metrics.tick_seconds_max = dt;
	/* a drain's end waits for HTTP answers too (POST /drain's own) */
	bool gone = srv.conns == NULL && (!srv.draining || !srv.http_open);
	if (srv.stopping && (gone || t0 > srv.stop_deadline_ns))
		stop_loop();
}

static void deferred_tick(lws_sorted_usec_list_t *sul)
{
	(void)sul;
	srv.tick_deferred = false;
	tick();
}

/* A tick a period or more late (the daemon did not run: a busy machine, a
 * stop) waits for one pass of the event loop, whose input callbacks come
 * first: the audio that reached the sockets meanwhile is read before the
 * frames that need it are made (else they would be made without it and
 * differ from render; visemed_frames_early_total counts such frames). */
static void on_tick(uint64_t expirations, void *arg)
{
	(void)arg;
	srv.tick_expirations += expirations;
	if (srv.tick_deferred)
		return; /* deferred_tick() makes them all */
	if (expirations > 1) {
		srv.tick_deferred = true;
		lws_sul_schedule(vm_loop_context(srv.loop), 0, &srv.tick_sul, deferred_tick, 1);
		return;
	}
	tick();
}

static void begin_shutdown(void)
{
	if (srv.stopping)
		return;
	srv.stopping = true;
	srv.stop_deadline_ns = now_ns() + SHUTDOWN_GRACE_NS;
	vm_notify_stopping(srv.notify);
	fprintf(stderr, "visemed: stopping\n");
	for (struct conn *c = srv.conns; c; c = c->next) {
		if (c->closing)
			continue;
		lws_close_reason(c->wsi, LWS_CLOSE_STATUS_GOINGAWAY, (unsigned char *)"shutdown", 8);
		c->closing = true;
		lws_callback_on_writable(c->wsi);
	}
}

/* ---- drain ----
 *
 * SIGQUIT or POST /drain: a daemon leaving a balancer's pool.  /healthz and
 * /readyz say 503 "draining" at once, so that the balancer sends new
 * sessions elsewhere; a new session or a new `start` gets the fatal error
 * draining (its client connects again and lands on another daemon).  The
 * utterances running go on to their `ended`; when none is left, or after
 * drain_timeout_s (those still running are cut: `ended` with reason
 * drain_timeout), every connection gets its queued messages, then close
 * 1001, and the daemon exits 0.  SIGTERM meanwhile stops it at once. */

static bool utterances_running(void)
{
	for (size_t i = 0; i < srv.n_sessions; i++)
		if (srv.sessions[i] != srv.capture_session && vm_session_running(srv.sessions[i]))
			return true;
	return false;
}

static void begin_drain(const char *by)
{
	if (srv.draining || srv.stopping)
		return;
	srv.draining = true;
	vm_metrics.draining = 1;
	srv.drain_deadline_ns = now_ns() + (int64_t)(srv.cfg.drain_timeout_s * NS);
	for (size_t i = 0; i < srv.n_sessions; i++)
		vm_session_drain(srv.sessions[i]);
	vm_notify_stopping(srv.notify);
	fprintf(stderr, "visemed: draining (%s): no new sessions or utterances; the running "
			"ones may finish within %g s (drain_timeout_s)\n",
		by, srv.cfg.drain_timeout_s);
}

/* From the tick: once nothing runs (or time is up), the last messages, 1001
 * and the exit. */
static void drain_step(int64_t now)
{
	if (!srv.draining || srv.stopping)
		return;
	bool running = utterances_running();
	if (running && now < srv.drain_deadline_ns)
		return;
	if (running) {
		fprintf(stderr, "visemed: drain_timeout_s (%g s) is over: cutting the utterances "
				"still running\n", srv.cfg.drain_timeout_s);
		for (size_t i = 0; i < srv.n_sessions; i++)
			if (srv.sessions[i] != srv.capture_session)
				vm_session_cut(srv.sessions[i], "drain_timeout");
	}
	srv.stopping = true;
	srv.stop_deadline_ns = now + SHUTDOWN_GRACE_NS;
	fprintf(stderr, "visemed: drained; closing %s connections\n", srv.conns ? "the" : "no");
	for (struct conn *c = srv.conns; c; c = c->next) {
		if (c->closing || c->close_after)
			continue;
		c->going_away = true;
		conn_close(c);
	}
}

static void on_signal(int signo, void *arg)
{
	(void)arg;
	if (signo == SIGHUP)
		reload();
	else if (signo == SIGQUIT)
		begin_drain("SIGQUIT");
	else
		begin_shutdown();
}

/* ---- the lws callback ---- */

static int callback(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
		    size_t len)
{
	struct conn *c = user;
	switch (reason) {
	case LWS_CALLBACK_ESTABLISHED:
		on_established(c, wsi);
		break;
	case LWS_CALLBACK_RECEIVE:
		on_receive(c, in, len);
		break;
	case LWS_CALLBACK_SERVER_WRITEABLE:
		return conn_writable(c);
	case LWS_CALLBACK_WS_PEER_INITIATED_CLOSE:
		c->closing = true; /* nothing more may follow its close */
		break;
	case LWS_CALLBACK_CLOSED:
		conn_destroy(c);
		break;
	case LWS_CALLBACK_HTTP_CONFIRM_UPGRADE:
		return confirm_upgrade(wsi);
	case LWS_CALLBACK_HTTP:
		return http_request(c, wsi, in ? (const char *)in : "/");
	case LWS_CALLBACK_HTTP_WRITEABLE:
		return http_writable(c, wsi);
	case LWS_CALLBACK_CLOSED_HTTP:
		if (c && c->is_http) {
			srv.http_open--;
			if (!c->http_static)
				free(c->http_body);
			c->http_body = NULL;
		}
		break;
	case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
		break;
	default:
		break;
	}
	return 0;
}

/* A write goes to the socket in one send() of up to TX_PACKET_MAX bytes
 * (libwebsockets would otherwise cut it at the protocol's receive size,
 * 4096, and send one piece per pass of the event loop: a mux connection's
 * batch of a thousand frames is some 300 kB).  A read takes up to
 * RX_READ_MAX bytes (one buffer for the daemon, not one per connection):
 * a mux connection brings the audio of all its sessions. */
#define TX_PACKET_MAX (1u << 20)
#define RX_READ_MAX 65536

static const struct lws_protocols protocols[] = {
	/* First: WebSocket connections without a subprotocol and HTTP land
	 * here; clients asking for visemed.v1 too. */
	{"visemed.v1", callback, sizeof(struct conn), 4096, 0, NULL, TX_PACKET_MAX},
	{VM_WATCH_PROTOCOL_NAME, vm_watch_callback, 0, 0, 0, NULL, 0},
	{VM_SINK_VTS_PROTOCOL, vm_sink_vts_callback, 0, 4096, 0, NULL, 0},
	{NULL, NULL, 0, 0, 0, NULL, 0},
};

/* ---- set-up ---- */

static int load_model(struct vm_model **out, const struct vm_server_config *c)
{
	char why[320];
	int e = c->model_path[0] ? vm_model_load(c->model_path, out, why, sizeof why)
				 : vm_model_default(out, why, sizeof why);
	if (e < 0)
		fprintf(stderr, "visemed serve: %s\n", why);
	return e;
}

/* After a reload: a connection whose token is no longer configured is
 * closed (a token removed is revoked); the others keep what they were
 * granted when they connected. */
static void revoke_removed_tokens(void)
{
	size_t n = 0;
	for (struct conn *c = srv.conns; c; c = c->next) {
		if (!is_token(&c->who) || c->close_after ||
		    vm_auth_principal_known(srv.cfg.auth, c->who.principal))
			continue;
		send_fatal(c, VM_ERR_FORBIDDEN, "this connection's token was removed (revoked)");
		n++;
	}
	if (n)
		fprintf(stderr, "visemed: %zu connections of tokens the reload removed closed\n", n);
}

static void reload(void)
{
	struct vm_server_config c;
	vm_server_config_init(&c);
	char why[320];
	if (srv.config_path && vm_server_config_load(srv.config_path, &c, why, sizeof why) < 0) {
		fprintf(stderr, "visemed: reload failed, keeping the running settings: %s\n", why);
		vm_server_config_destroy(&c);
		return;
	}
	if (srv.overrides)
		srv.overrides(&c, srv.overrides_arg);
	if (strcmp(c.tls.cert, srv.cfg.tls.cert) || strcmp(c.tls.key, srv.cfg.tls.key)) {
		fprintf(stderr, "visemed: reload: other tls.cert or tls.key files need a restart; "
				"the running ones are read again\n");
		c.tls = srv.cfg.tls;
	}
	if (check_exposure(srv.cfg.address, c.auth, "visemed: reload failed, keeping the running "
						  "settings") < 0) {
		vm_server_config_destroy(&c);
		return;
	}
	/* A certificate renewed in place applies to new connections; checked
	 * first, since libwebsockets cannot say whether loading it worked. */
	if (c.tls.cert[0] && vm_tls_check(c.tls.cert, c.tls.key, why, sizeof why) < 0) {
		fprintf(stderr, "visemed: reload failed, keeping the running settings and "
				"certificate: %s\n", why);
		vm_server_config_destroy(&c);
		return;
	}
	struct vm_model *m = NULL;
	if (load_model(&m, &c) < 0) {
		fprintf(stderr, "visemed: reload failed, keeping the running settings\n");
		vm_server_config_destroy(&c);
		return;
	}
	/* What cannot change without a restart. */
	if (strcmp(c.address, srv.cfg.address) || c.port != srv.cfg.port)
		fprintf(stderr, "visemed: reload: the listen address and port need a restart\n");
	if (c.capture.enabled != srv.cfg.capture.enabled ||
	    strcmp(c.capture.device, srv.cfg.capture.device) ||
	    c.capture.sample_rate != srv.cfg.capture.sample_rate)
		fprintf(stderr, "visemed: reload: capture settings need a restart\n");
	if (strcmp(c.event_loop, srv.cfg.event_loop) || strcmp(c.frame_writes, srv.cfg.frame_writes))
		fprintf(stderr, "visemed: reload: backends need a restart\n");
	if (c.n_sinks != srv.cfg.n_sinks ||
	    memcmp(c.sinks, srv.cfg.sinks, c.n_sinks * sizeof *c.sinks) ||
	    strcmp(c.state_directory, srv.cfg.state_directory))
		fprintf(stderr, "visemed: reload: sinks and state_directory need a restart\n");
	memcpy(c.sinks, srv.cfg.sinks, sizeof c.sinks);
	c.n_sinks = srv.cfg.n_sinks;
	snprintf(c.state_directory, sizeof c.state_directory, "%s", srv.cfg.state_directory);
	snprintf(c.event_loop, sizeof c.event_loop, "%s", srv.cfg.event_loop);
	snprintf(c.frame_writes, sizeof c.frame_writes, "%s", srv.cfg.frame_writes);
	if (c.fps != srv.cfg.fps) {
		fprintf(stderr, "visemed: reload: fps needs a restart\n");
		c.fps = srv.cfg.fps;
	}
	if (c.max_clients_per_session != srv.cfg.max_clients_per_session)
		fprintf(stderr, "visemed: reload: max_clients_per_session applies to new sessions\n");
	/* The array never shrinks: sessions above a lowered limit stay until
	 * they expire, and the capture session has a place of its own. */
	if (c.max_sessions + 1 > srv.sessions_cap) {
		struct vm_session **grown =
			realloc(srv.sessions, (c.max_sessions + 1) * sizeof *srv.sessions);
		if (!grown) {
			fprintf(stderr, "visemed: reload failed (out of memory), keeping the running "
					"settings\n");
			vm_model_unref(m);
			vm_server_config_destroy(&c);
			return;
		}
		srv.sessions = grown;
		srv.sessions_cap = c.max_sessions + 1;
	}
	struct vm_model *old = srv.model;
	srv.model = m;
	snprintf(c.address, sizeof c.address, "%s", srv.cfg.address);
	c.port = srv.cfg.port;
	c.capture = srv.cfg.capture;
	vm_auth_unref(srv.cfg.auth);
	srv.cfg = c;
	if (c.tls.cert[0])
		lws_tls_cert_updated(vm_loop_context(srv.loop), c.tls.cert, c.tls.key, NULL, 0, NULL,
				     0);
	struct vm_session_config sc = session_config();
	for (size_t i = 0; i < srv.n_sessions; i++)
		vm_session_set_config(srv.sessions[i], &sc);
	vm_model_unref(old); /* utterances running on it hold references of their own */
	fprintf(stderr, "visemed: reloaded: limits, log, tokens (%zu%s) and Origins now%s; the "
			"model and lookahead from each session's next utterance\n",
		vm_auth_token_count(c.auth), vm_auth_token_file(c.auth) ? ", token_file read" : "",
		c.tls.cert[0] ? ", the certificate for new connections" : "");
	revoke_removed_tokens();
}

/* The clock ticks at 4 x fps, so that a frame leaves within a quarter of
 * its period of its deadline; the first tick comes before the daemon says it
 * is ready. */
static int start_clock(void)
{
	srv.tick_period_ns = llround(1e9 / (srv.cfg.fps * 4.0));
	srv.tick_next_ns = now_ns() + srv.tick_period_ns;
	return vm_clock_start(vm_loop_context(srv.loop), srv.vh, srv.tick_next_ns,
			      srv.tick_period_ns, on_tick, NULL, &srv.clock);
}

static void write_port_file(void)
{
	if (!srv.cfg.port_file[0])
		return;
	int port = lws_get_vhost_listen_port(srv.vh);
	FILE *f = fopen(srv.cfg.port_file, "w");
	if (f) {
		fprintf(f, "%d\n", port);
		fclose(f);
	}
}

static void lws_log_line(int level, const char *line)
{
	(void)level;
	fprintf(stderr, "visemed: lws: %s", line);
}

/* The tick's frames in batches on io_uring when frame_writes asks for it
 * ("auto": when the build and the kernel have it), else one lws_write()
 * each.  Returns -1 only when io_uring was required and is not there. */
static int start_batching(void)
{
	if (!strcmp(srv.cfg.frame_writes, "send"))
		return 0;
	char why[128];
	int e = vm_sendq_new(SENDQ_BATCH, frame_sent, NULL, &srv.sendq, why, sizeof why);
	if (e < 0 && !strcmp(srv.cfg.frame_writes, "io_uring")) {
		fprintf(stderr, "visemed serve: frame_writes \"io_uring\": %s\n", why);
		return -1;
	}
	if (e < 0)
		fprintf(stderr, "visemed: frames are written one system call each (%s)\n", why);
	return 0;
}

/* The back ends: the event loop and the frame writes as configured (the
 * clock's and the signals' are the build's, src/daemon/meson.build). */
static int start_backends(struct lws_context_creation_info *info)
{
	char why[256];
	if (vm_loop_new(srv.cfg.event_loop, info, &srv.loop, why, sizeof why) < 0) {
		fprintf(stderr, "visemed serve: %s\n", why);
		return -1;
	}
	int e;
	srv.vh = lws_get_vhost_by_name(vm_loop_context(srv.loop), "default");
	if (!srv.vh || (e = start_clock()) < 0 ||
	    (e = vm_signals_start(srv.vh, on_signal, NULL, &srv.signals)) < 0) {
		fprintf(stderr, "visemed serve: cannot set up the clock or signals: %s\n",
			strerror(srv.vh ? -e : EIO));
		return -1;
	}
	if (start_batching() < 0)
		return -1;
	fprintf(stderr, "visemed: event loop %s, clock %s, signals %s, frames %s, socket queues %s\n",
		vm_loop_name(srv.loop), vm_clock_name, vm_signals_name,
		srv.sendq ? "batched on io_uring" : "one send() each", vm_sockstat_name);
	return 0;
}

/* The sinks of the configuration, in the daemon's event loop; a bad one
 * (an unknown output set, a host that does not resolve) stops the start. */
static int start_sinks(void)
{
	char why[600];
	if (srv.cfg.state_directory[0])
		snprintf(srv.state_dir, sizeof srv.state_dir, "%s", srv.cfg.state_directory);
	else
		vm_sink_default_state_dir(srv.state_dir, sizeof srv.state_dir);
	struct vm_sink_env env = {
		.ctx = vm_loop_context(srv.loop),
		.vhost = srv.vh,
		.state_dir = srv.state_dir,
		.fps = srv.cfg.fps,
	};
	for (size_t i = 0; i < srv.cfg.n_sinks; i++) {
		if (vm_sink_new(&srv.cfg.sinks[i], (int)i, srv.model, &env, &srv.sinks[i], why,
				sizeof why) < 0) {
			fprintf(stderr, "visemed serve: %s%s%s\n",
				srv.config_path ? srv.config_path : "", srv.config_path ? ": " : "",
				why);
			return -1;
		}
		srv.n_sinks = i + 1;
	}
	return 0;
}

static int start_capture(void)
{
	const struct vm_server_config *cfg = &srv.cfg;
	if (!cfg->capture.enabled)
		return 0;
	char why[256];
	srv.capture_session = open_session(cfg->capture.session, now_ns());
	srv.capture_buf = malloc(CAPTURE_CHUNK * sizeof(float));
	if (!srv.capture_session || !srv.capture_buf) {
		fprintf(stderr, "visemed serve: capture: out of memory\n");
		return -1;
	}
	if (vm_capture_new(cfg->capture.device, cfg->capture.sample_rate, cfg->capture.retry_s,
			   &srv.capture, why, sizeof why) < 0) {
		fprintf(stderr, "visemed serve: capture: %s\n", why);
		return -1;
	}
	if (start_local(now_ns()) < 0)
		return -1;
	vm_metrics.capture_up = 0;
	return 0;
}

int vm_server_run(const struct vm_server_config *cfg, const char *config_path,
		  void (*overrides)(struct vm_server_config *c, void *arg), void *arg)
{
	memset(&srv, 0, sizeof srv);
	srv.cfg = *cfg;
	srv.config_path = config_path;
	srv.overrides = overrides;
	srv.overrides_arg = arg;
	int rc = 1;

	vm_signals_prepare(); /* before any thread exists */
	signal(SIGPIPE, SIG_IGN);

	char why[320];
	if (check_exposure(cfg->address, cfg->auth, "visemed serve") < 0)
		return 1;
	if (cfg->tls.cert[0] && vm_tls_check(cfg->tls.cert, cfg->tls.key, why, sizeof why) < 0) {
		fprintf(stderr, "visemed serve: %s\n", why);
		return 1;
	}
	if (load_model(&srv.model, cfg) < 0)
		return 1;
	srv.cfg.auth = vm_auth_ref(cfg->auth);
	vm_metrics.instance = srv.cfg.instance; /* the same place after a reload */
	srv.sessions_cap = cfg->max_sessions + 1;
	srv.sessions = calloc(srv.sessions_cap, sizeof *srv.sessions);
	if (!srv.sessions) {
		fprintf(stderr, "visemed serve: out of memory\n");
		goto out;
	}
	lws_set_log_level(LLL_ERR | LLL_WARN, lws_log_line);
	struct lws_context_creation_info info;
	memset(&info, 0, sizeof info);
	info.port = cfg->port;
	/* lws takes an interface name or an address: "localhost" is neither */
	info.iface = !strcmp(cfg->address, "localhost") ? "127.0.0.1" : cfg->address;
	info.protocols = protocols;
	info.options = LWS_SERVER_OPTION_DISABLE_IPV6 | LWS_SERVER_OPTION_VALIDATE_UTF8;
	info.fd_limit_per_thread = 0;
	info.pt_serv_buf_size = RX_READ_MAX;
	info.timeout_secs = 10;
	if (cfg->tls.cert[0]) {
		info.options |= LWS_SERVER_OPTION_DO_SSL_GLOBAL_INIT;
		info.ssl_cert_filepath = cfg->tls.cert;
		info.ssl_private_key_filepath = cfg->tls.key;
	}
	if (start_backends(&info) < 0 || start_sinks() < 0 || start_capture() < 0)
		goto out;
	write_port_file();
	fprintf(stderr, "visemed: serving on %s:%d (%s /v1/sessions/{id}, %s /healthz and "
			"/metrics; %s)\n",
		cfg->address, lws_get_vhost_listen_port(srv.vh), cfg->tls.cert[0] ? "wss://" : "ws://",
		cfg->tls.cert[0] ? "https://" : "http://",
		vm_auth_required(cfg->auth) ? "tokens required" : "no tokens");
	srv.notify = vm_notify_new();
	vm_notify_ready(srv.notify);
	vm_loop_run(srv.loop); /* until stop_loop() */
	rc = 0;
out:
	for (size_t i = 0; i < srv.n_sinks; i++) /* before the context their connections use */
		vm_sink_free(srv.sinks[i]);
	lws_sul_cancel(&srv.tick_sul);
	vm_loop_free(srv.loop); /* the context with it */
	vm_clock_free(srv.clock);
	vm_signals_free(srv.signals);
	vm_sendq_free(srv.sendq);
	vm_capture_free(srv.capture);
	free(srv.capture_buf);
	for (size_t i = 0; i < srv.n_sessions; i++)
		vm_session_free(srv.sessions[i]);
	free(srv.sessions);
	vm_model_unref(srv.model);
	vm_auth_unref(srv.cfg.auth);
	vm_notify_free(srv.notify);
	if (rc == 0)
		fprintf(stderr, "visemed: stopped\n");
	return rc;
}
