/* visemed — many sessions over one WebSocket (mux.h, docs/PROTOCOL.md).
 *
 * Order: a session's messages leave in the order it made them (each gets a
 * number from the connection's counter, as the server's conn does), so its
 * `ended` follows its last frame; between sessions there is no order.  A
 * frame waits in its vconn's slot until the connection's next batch: a
 * consumer slower than the clock gets the latest frame of each session.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <libwebsockets.h>

#include "metrics.h"
#include "mux.h"
#include "protocol.h"
#include "visemed/encode.h"
#include "visemed/retarget.h"

#define VCONN_KIND 0x78756d76u /* "vmux": the first member of a vconn */
#define VC_CTRL 8              /* control messages a session may queue */
/* of which non-fatal errors may take VC_CTRL - VC_RESERVE: ready, ended,
 * joined, left and fatal errors always find room */
#define VC_RESERVE 3
#define VC_CTRL_MAX 1200       /* the server's CTRL_MAX plus the session and dropped fields */
/* Speech audio for a speaking session (server.c's AUDIO_SLOTS, AUDIO_MAX):
 * binary messages of sid + PCM, never dropped; allocated at its first. */
#define CTRL_PER_PASS 32       /* control and audio messages written per POLLOUT */
#define VC_AUDIO_SLOTS 16
#define VC_AUDIO_MAX 2048
#define VC_AUDIO_BUF (LWS_PRE + 4 + VC_AUDIO_MAX)
/* Sessions that left and whose last messages wait to be written: a client
 * that joins and leaves without reading holds no more than this many. */
#define MUX_MAX_LEAVING 256
/* No sid has 'F', 1 as its first two bytes (a binary frames message). */
#define SID_CLASH(slot) (((slot) & 0xffffu) == 0x0146u)
#define SID_SLOT_BITS 20       /* a sid: its slot, and a generation above */
#define MUX_MAX_SESSIONS (1u << SID_SLOT_BITS)
/* Binary frames: weights as unsigned 16-bit fractions of [-1, 1]. */
#define W_OFFSET (-1.0)
#define W_SCALE (2.0 / 65535.0)
#define BIN_HEADER 4
#define BIN_RECORD(n) (16 + 2 + 2 * (size_t)(n))

/* A queue of control messages: a session's, or the connection's own
 * errors.  Non-fatal errors beyond their share are dropped and counted;
 * the next message of the queue that gets in says how many ("dropped"). */
struct ctrlq {
	unsigned char *buf; /* VC_CTRL x (LWS_PRE + VC_CTRL_MAX) */
	size_t len[VC_CTRL];
	uint64_t order[VC_CTRL];
	bool minor[VC_CTRL]; /* a non-fatal error: may be dropped */
	/* the messages a queued one stands for if it is dropped: itself (not
	 * a "dropped" notice), and those its "dropped" field tells of */
	uint32_t tells[VC_CTRL];
	int head, n;
	int reserve;      /* slots non-fatal errors may not take */
	uint32_t dropped; /* since the last message that said so */
	char dropped_code[24]; /* the last one's */
};

struct vm_mux_vconn {
	uint32_t kind; /* VCONN_KIND */
	struct vm_mux *mux;
	struct vm_session *s; /* NULL once the session is gone */
	bool attached;        /* a consumer of s */
	bool closing;         /* leaves once its queue is written */
	bool in_batch;
	uint32_t sid;
	char id[72];
	size_t id_len;
	/* the frame slot: the frame as it goes into a batch */
	unsigned char *frame;
	size_t frame_cap, frame_len;
	bool frame_pending;
	uint64_t frame_order;
	struct ctrlq q;
	/* speech audio (`speak`): VC_AUDIO_SLOTS x VC_AUDIO_BUF, NULL until used */
	unsigned char *audio;
	size_t audio_len[VC_AUDIO_SLOTS];
	uint64_t audio_order[VC_AUDIO_SLOTS];
	int audio_head, audio_n;
};

struct vm_mux {
	struct lws *wsi;
	struct vm_client who;
	struct vm_grant grant;
	bool binary;
	const struct vm_mux_env *env;
	struct vm_mux_vconn **slots;
	size_t n_slots, n_vconns, n_leaving;
	uint32_t generation;
	uint64_t queued;
	struct ctrlq q; /* the connection's own errors (no session, or a join refused) */
	size_t frames_waiting; /* vconns with a frame */
	size_t msgs_waiting;   /* control and audio messages queued, all queues */
	size_t ctrl_cursor;    /* where the next look for control begins */
	int64_t waiting_since_ns;
	unsigned char *batch; /* LWS_PRE + batch_cap */
	size_t batch_cap;
	/* the binary message being received */
	unsigned char hdr[4];
	size_t hdr_len;
	struct vm_mux_vconn *rx_vc; /* its session; NULL: discarded */
	bool rx_discard, rx_started;
};

static int64_t now_mono_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void note_waiting(struct vm_mux *m)
{
	if (!m->waiting_since_ns)
		m->waiting_since_ns = now_mono_ns();
	lws_callback_on_writable(m->wsi);
}

bool vm_mux_is_vconn(const void *conn)
{
	return conn && *(const uint32_t *)conn == VCONN_KIND;
}

size_t vm_mux_sessions(const struct vm_mux *m)
{
	return m->n_vconns;
}

int64_t vm_mux_waiting_since(const struct vm_mux *m)
{
	return m->waiting_since_ns;
}

/* ---- control queues ---- */

static int ctrlq_init(struct ctrlq *q, int reserve)
{
	q->reserve = reserve;
	q->buf = malloc((size_t)VC_CTRL * (LWS_PRE + VC_CTRL_MAX));
	return q->buf ? 0 : -ENOMEM;
}

static unsigned char *ctrlq_at(const struct ctrlq *q, int k) /* k-th from the head */
{
	return q->buf + (size_t)((q->head + k) % VC_CTRL) * (LWS_PRE + VC_CTRL_MAX) + LWS_PRE;
}

/* count more messages dropped, the last of them msg (its code is kept). */
static void note_dropped(struct ctrlq *q, const unsigned char *msg, size_t len, uint32_t count)
{
	static const char key[] = "\"code\":\"";
	q->dropped += count;
	vm_metrics.log_suppressed++;
	const unsigned char *p = msg, *end = msg + len;
	while (p + sizeof key - 1 <= end && memcmp(p, key, sizeof key - 1))
		p++;
	if (p + sizeof key - 1 > end)
		return;
	p += sizeof key - 1;
	size_t n = 0;
	while (p + n < end && p[n] != '"' && n + 1 < sizeof q->dropped_code)
		n++;
	memcpy(q->dropped_code, p, n);
	q->dropped_code[n] = 0;
}

/* Removes the newest non-fatal error to make room: false when there is
 * none. */
static bool ctrlq_evict_minor(struct vm_mux *m, struct ctrlq *q)
{
	int k = q->n - 1;
	while (k >= 0 && !q->minor[(q->head + k) % VC_CTRL])
		k--;
	if (k < 0)
		return false;
	int at = (q->head + k) % VC_CTRL;
	note_dropped(q, ctrlq_at(q, k), q->len[at], q->tells[at]);
	for (; k + 1 < q->n; k++) {
		int a = (q->head + k) % VC_CTRL, b = (q->head + k + 1) % VC_CTRL;
		memcpy(ctrlq_at(q, k), ctrlq_at(q, k + 1), q->len[b]);
		q->len[a] = q->len[b];
		q->order[a] = q->order[b];
		q->minor[a] = q->minor[b];
		q->tells[a] = q->tells[b];
	}
	q->n--;
	m->msgs_waiting--;
	return true;
}

/* Queues `head` (which ends in '{' or ','), then `rest` (the message
 * without its opening brace).  A non-fatal error (minor) gets in while the
 * queue has room beyond VC_RESERVE, anything else while it has room at all
 * (a queued non-fatal error gives its place up): a client that provokes
 * errors faster than it reads loses errors, counted, never its session's
 * ready, ended, left or fatal error.  notice: the message is the
 * "dropped" notice itself, which answers nothing.  Returns whether it was
 * queued. */
static bool ctrlq_put_as(struct vm_mux *m, struct ctrlq *q, const char *head, size_t head_len,
			 const char *rest, size_t rest_len, bool minor, bool notice)
{
	uint32_t self = notice ? 0 : 1;
	bool room = minor ? q->n < VC_CTRL - q->reserve : q->n < VC_CTRL;
	if (!room && !minor && ctrlq_evict_minor(m, q))
		room = true;
	if (!room) {
		note_dropped(q, (const unsigned char *)rest, rest_len, self);
		return false;
	}
	char note[32];
	int nn = 0;
	if (q->dropped)
		nn = snprintf(note, sizeof note, "\"dropped\":%u,", q->dropped);
	if (head_len + (size_t)nn + rest_len > VC_CTRL_MAX) {
		note_dropped(q, (const unsigned char *)rest, rest_len, self);
		return false;
	}
	unsigned char *p = ctrlq_at(q, q->n);
	int at = (q->head + q->n) % VC_CTRL;
	memcpy(p, head, head_len);
	memcpy(p + head_len, note, (size_t)nn);
	memcpy(p + head_len + nn, rest, rest_len);
	q->len[at] = head_len + (size_t)nn + rest_len;
	q->order[at] = ++m->queued;
	q->minor[at] = minor;
	q->tells[at] = self + q->dropped;
	q->n++;
	q->dropped = 0;
	m->msgs_waiting++;
	note_waiting(m);
	return true;
}

static bool ctrlq_put(struct vm_mux *m, struct ctrlq *q, const char *head, size_t head_len,
		      const char *rest, size_t rest_len, bool minor)
{
	return ctrlq_put_as(m, q, head, head_len, rest, rest_len, minor, false);
}

/* The head of q goes, unsent or written. */
static void ctrlq_drop_head(struct vm_mux *m, struct ctrlq *q)
{
	q->head = (q->head + 1) % VC_CTRL;
	q->n--;
	m->msgs_waiting--;
}

/* The head of q has been written.  When messages were dropped and no
 * later one has said so yet, a message of type "dropped" says how many, as
 * soon as it fits: `session` names q's session (NULL: the connection's). */
static void ctrlq_pop(struct vm_mux *m, struct ctrlq *q, const char *session)
{
	ctrlq_drop_head(m, q);
	if (!q->dropped || q->n >= VC_CTRL - q->reserve)
		return;
	char buf[300], head[96];
	int n = snprintf(buf, sizeof buf, "{\"type\":\"dropped\",\"message\":\"%u messages were "
					  "dropped: the client provoked errors faster than it read "
					  "them (the last: %s)\"}",
			 q->dropped, q->dropped_code[0] ? q->dropped_code : "-");
	int k = session ? snprintf(head, sizeof head, "{\"session\":\"%s\",", session)
			: snprintf(head, sizeof head, "{");
	if (n > 1 && (size_t)n < sizeof buf)
		ctrlq_put_as(m, q, head, (size_t)k, buf + 1, (size_t)n - 1, true, true);
}

/* An error message of vm_protocol_error_json() that is not fatal. */
static bool minor_error(const char *msg, size_t len)
{
	static const char head[] = "{\"type\":\"error\",", tail[] = "\"fatal\":false}";
	return len > sizeof head + sizeof tail && !memcmp(msg, head, sizeof head - 1) &&
	       !memcmp(msg + len - (sizeof tail - 1), tail, sizeof tail - 1);
}

/* ---- connection-level messages ---- */

/* An error that concerns the connection, or a session named by `session`
 * (NULL: none) that is not on it, in the connection's own queue: every
 * such error answers something the client sent, so each may be dropped
 * (and counted) when the client sends faster than it reads. */
static void conn_error(struct vm_mux *m, const char *session, enum vm_error_code e,
		       const char *message)
{
	char buf[640], head[96];
	size_t n = vm_protocol_error_json(buf, sizeof buf, e, message);
	vm_metrics.rejected[e]++;
	int k = 1;
	head[0] = '{';
	if (session && strlen(session) <= 64)
		k = snprintf(head, sizeof head, "{\"session\":\"%s\",", session);
	if (n > 1)
		ctrlq_put(m, &m->q, head, (size_t)k, buf + 1, n - 1, true);
}

void vm_mux_error(struct vm_mux *m, enum vm_error_code e, const char *message)
{
	conn_error(m, NULL, e, message);
}

/* ---- vconns ---- */

static size_t frame_room(void)
{
	size_t json = vm_encode_frame_max(VM_RETARGET_MAX_TARGETS) + 96;
	size_t bin = BIN_RECORD(VM_RETARGET_MAX_TARGETS);
	return json > bin ? json : bin;
}

/* The batch holds one frame of every session, plus its framing. */
static int grow_batch(struct vm_mux *m, size_t n_sessions)
{
	size_t cap = 64 + n_sessions * (frame_room() + 1);
	if (cap <= m->batch_cap)
		return 0;
	unsigned char *b = realloc(m->batch, LWS_PRE + cap);
	if (!b)
		return -ENOMEM;
	m->batch = b;
	m->batch_cap = cap;
	return 0;
}

static struct vm_mux_vconn *vconn_new(struct vm_mux *m, const char *id)
{
	size_t slot = 0;
	while (slot < m->n_slots && (m->slots[slot] || SID_CLASH(slot)))
		slot++;
	if (slot == MUX_MAX_SESSIONS || grow_batch(m, m->n_vconns + 1) < 0)
		return NULL;
	if (slot == m->n_slots) {
		size_t n = m->n_slots ? m->n_slots * 2 : 16;
		struct vm_mux_vconn **p = realloc(m->slots, n * sizeof *p);
		if (!p)
			return NULL;
		memset(p + m->n_slots, 0, (n - m->n_slots) * sizeof *p);
		m->slots = p;
		m->n_slots = n;
	}
	struct vm_mux_vconn *vc = calloc(1, sizeof *vc);
	if (!vc)
		return NULL;
	vc->frame_cap = frame_room();
	vc->frame = malloc(vc->frame_cap);
	if (!vc->frame || ctrlq_init(&vc->q, VC_RESERVE) < 0) {
		free(vc->frame);
		free(vc);
		return NULL;
	}
	vc->kind = VCONN_KIND;
	vc->mux = m;
	m->generation = (m->generation + 1) & ((1u << (32 - SID_SLOT_BITS)) - 1);
	if (!m->generation)
		m->generation = 1; /* sid 0 is never given */
	vc->sid = (uint32_t)slot | (m->generation << SID_SLOT_BITS);
	vc->id_len = (size_t)snprintf(vc->id, sizeof vc->id, "%s", id);
	m->slots[slot] = vc;
	m->n_vconns++;
	return vc;
}

static struct vm_mux_vconn *by_sid(struct vm_mux *m, uint32_t sid)
{
	size_t slot = sid & (MUX_MAX_SESSIONS - 1);
	struct vm_mux_vconn *vc = slot < m->n_slots ? m->slots[slot] : NULL;
	return vc && vc->sid == sid && !vc->closing ? vc : NULL;
}

static struct vm_mux_vconn *by_id(struct vm_mux *m, const char *id)
{
	for (size_t i = 0; i < m->n_slots; i++) {
		struct vm_mux_vconn *vc = m->slots[i];
		if (vc && !vc->closing && !strcmp(vc->id, id))
			return vc;
	}
	return NULL;
}

/* vc stops being a consumer of its session (nothing when it is not). */
static void vconn_detach(struct vm_mux_vconn *vc, int64_t now)
{
	if (!vc->attached || !vc->s)
		return;
	vc->attached = false;
	vm_session_detach(vc->s, vc, now);
	vm_metrics.clients--;
	vc->mux->env->left(vc->s, now);
	vc->s = NULL;
}

/* vc leaves once its queues are written (reap). */
static void vconn_closing(struct vm_mux_vconn *vc)
{
	if (vc->closing)
		return;
	vc->closing = true;
	vc->mux->n_leaving++;
	note_waiting(vc->mux);
}

/* Leaves its session (when still a consumer) and frees vc. */
static void vconn_release(struct vm_mux_vconn *vc, int64_t now)
{
	struct vm_mux *m = vc->mux;
	vconn_detach(vc, now);
	if (vc->frame_pending)
		m->frames_waiting--;
	m->msgs_waiting -= (size_t)vc->q.n + (size_t)vc->audio_n;
	if (vc->closing)
		m->n_leaving--;
	if (m->rx_vc == vc) {
		m->rx_vc = NULL;
		m->rx_discard = true;
	}
	m->slots[vc->sid & (MUX_MAX_SESSIONS - 1)] = NULL;
	m->n_vconns--;
	free(vc->frame);
	free(vc->q.buf);
	free(vc->audio);
	free(vc);
}

/* Queues a control message of vc's session: `head` is written first, then
 * the message without its opening brace. */
static void vconn_queue(struct vm_mux_vconn *vc, const char *head, size_t head_len,
			const char *rest, size_t rest_len, bool minor)
{
	ctrlq_put(vc->mux, &vc->q, head, head_len, rest, rest_len, minor);
}

static const char ready_prefix[] = "{\"type\":\"ready\",";

static void send_control(struct vm_mux_vconn *vc, const char *msg, size_t len)
{
	char head[200];
	int n;
	if (len < 2 || msg[0] != '{')
		return;
	if (len > sizeof ready_prefix && !memcmp(msg, ready_prefix, sizeof ready_prefix - 1)) {
		/* ready names its session already: add its number (and how
		 * binary weights decode) */
		if (vc->mux->binary)
			n = snprintf(head, sizeof head,
				     "%s\"sid\":%u,\"frames\":\"binary\",\"weight_offset\":%.1f,"
				     "\"weight_scale\":%.17g,",
				     ready_prefix, vc->sid, W_OFFSET, W_SCALE);
		else
			n = snprintf(head, sizeof head, "%s\"sid\":%u,", ready_prefix, vc->sid);
		vconn_queue(vc, head, (size_t)n, msg + sizeof ready_prefix - 1,
			    len - (sizeof ready_prefix - 1), false);
		return;
	}
	n = snprintf(head, sizeof head, "{\"session\":\"%s\",", vc->id);
	vconn_queue(vc, head, (size_t)n, msg + 1, len - 1, minor_error(msg, len));
}

static void put_u16(unsigned char *p, unsigned v)
{
	p[0] = (unsigned char)v;
	p[1] = (unsigned char)(v >> 8);
}

static void put_u32(unsigned char *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (unsigned char)(v >> (8 * i));
}

static void put_f32(unsigned char *p, float f)
{
	uint32_t v;
	memcpy(&v, &f, sizeof v);
	put_u32(p, v);
}

static void slot_frame(struct vm_mux_vconn *vc, size_t n);

void vm_mux_send(void *p, const char *msg, size_t len, enum vm_send_kind kind)
{
	struct vm_mux_vconn *vc = p;
	struct vm_mux *m = vc->mux;
	if (kind == VM_SEND_CONTROL) {
		send_control(vc, msg, len);
		return;
	}
	if (vc->closing || len < 2 || m->binary)
		return; /* a binary connection's frames come to vm_mux_send_frame */
	size_t n = (size_t)snprintf((char *)vc->frame, vc->frame_cap, "{\"session\":\"%s\",", vc->id);
	if (n + len - 1 > vc->frame_cap)
		return;
	memcpy(vc->frame + n, msg + 1, len - 1);
	slot_frame(vc, n + len - 1);
}

bool vm_mux_wants_values(void *p)
{
	return ((struct vm_mux_vconn *)p)->mux->binary;
}

/* A frame of a binary connection as its record (docs/PROTOCOL.md): sid,
 * seq, f0, dB, n, then each weight as q = round((w - offset) / scale) of
 * [-1, 1].  [RT] */
void vm_mux_send_frame(void *p, const struct vm_session_frame *f, enum vm_send_kind kind)
{
	(void)kind;
	struct vm_mux_vconn *vc = p;
	int n = f->n < VM_RETARGET_MAX_TARGETS ? f->n : VM_RETARGET_MAX_TARGETS;
	if (vc->closing || BIN_RECORD(n) > vc->frame_cap)
		return;
	unsigned char *out = vc->frame;
	put_u32(out, vc->sid);
	put_u32(out + 4, (uint32_t)f->seq);
	put_f32(out + 8, f->f0_hz);
	put_f32(out + 12, f->intensity_db);
	put_u16(out + 16, (unsigned)n);
	for (int i = 0; i < n; i++) {
		float x = f->w[i];
		x = x < -1.0f ? -1.0f : x > 1.0f ? 1.0f : x == x ? x : 0.0f;
		put_u16(out + 18 + 2 * i, (unsigned)lround(((double)x - W_OFFSET) / W_SCALE));
	}
	slot_frame(vc, BIN_RECORD(n));
}

/* The frame of n bytes at vc->frame waits for the connection's next batch,
 * replacing one that waited (latest frame wins). */
static void slot_frame(struct vm_mux_vconn *vc, size_t n)
{
	struct vm_mux *m = vc->mux;
	vc->frame_len = n;
	if (vc->frame_pending)
		vm_metrics.frames_dropped++; /* latest frame wins */
	else
		m->frames_waiting++;
	vc->frame_pending = true;
	vc->frame_order = ++m->queued;
	note_waiting(m);
}

void vm_mux_close(void *p)
{
	vconn_closing(p);
}

size_t vm_mux_audio_room(void *p)
{
	struct vm_mux_vconn *vc = p;
	if (vc->closing || !vc->attached)
		return 0;
	if (!vc->audio && !(vc->audio = malloc((size_t)VC_AUDIO_SLOTS * VC_AUDIO_BUF)))
		return 0;
	return (size_t)(VC_AUDIO_SLOTS - vc->audio_n) * VC_AUDIO_MAX;
}

void vm_mux_send_audio(void *p, const void *data, size_t len)
{
	struct vm_mux_vconn *vc = p;
	struct vm_mux *m = vc->mux;
	if (vc->closing || !vc->audio || vc->audio_n == VC_AUDIO_SLOTS || len > VC_AUDIO_MAX)
		return; /* audio_room said no room: the session sends none */
	int at = (vc->audio_head + vc->audio_n) % VC_AUDIO_SLOTS;
	unsigned char *b = vc->audio + (size_t)at * VC_AUDIO_BUF + LWS_PRE;
	put_u32(b, vc->sid);
	memcpy(b + 4, data, len);
	vc->audio_len[at] = 4 + len;
	vc->audio_order[at] = ++m->queued;
	vc->audio_n++;
	m->msgs_waiting++;
	note_waiting(m);
}

bool vm_mux_frame_pending(void *p)
{
	return ((struct vm_mux_vconn *)p)->frame_pending;
}

/* ---- writing ---- */

static void after_write(struct vm_mux *m)
{
	m->waiting_since_ns = (m->frames_waiting || m->msgs_waiting) ? now_mono_ns() : 0;
	if (m->frames_waiting || m->msgs_waiting)
		lws_callback_on_writable(m->wsi);
}

/* The order of vc's oldest control or audio message (UINT64_MAX: none);
 * audio: which of them it is. */
static uint64_t next_message(const struct vm_mux_vconn *vc, bool *audio)
{
	uint64_t c = vc->q.n ? vc->q.order[vc->q.head] : UINT64_MAX;
	uint64_t a = vc->audio_n ? vc->audio_order[vc->audio_head] : UINT64_MAX;
	*audio = a < c;
	return a < c ? a : c;
}

/* One batch of the frames that may leave (those queued before their
 * session's next control or audio message).  1: nothing to send, 0: sent,
 * -1: the socket failed. */
static int write_frames(struct vm_mux *m)
{
	if (!m->frames_waiting)
		return 1;
	unsigned char *start = m->batch + LWS_PRE, *p = start;
	size_t count = 0;
	if (m->binary)
		p += BIN_HEADER;
	else {
		static const char head[] = "{\"type\":\"frames\",\"frames\":[";
		memcpy(p, head, sizeof head - 1);
		p += sizeof head - 1;
	}
	for (size_t i = 0; i < m->n_slots; i++) {
		struct vm_mux_vconn *vc = m->slots[i];
		bool audio;
		if (!vc || !vc->frame_pending || next_message(vc, &audio) < vc->frame_order)
			continue;
		if (!m->binary && count)
			*p++ = ',';
		memcpy(p, vc->frame, vc->frame_len);
		p += vc->frame_len;
		vc->frame_pending = false;
		vc->in_batch = true;
		m->frames_waiting--;
		count++;
	}
	if (!count)
		return 1;
	if (m->binary) {
		start[0] = 'F';
		start[1] = 1;
		put_u16(start + 2, (unsigned)(count > 65535 ? 65535 : count));
	} else {
		*p++ = ']';
		*p++ = '}';
	}
	size_t len = (size_t)(p - start);
	int r = lws_write(m->wsi, start, len, m->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
	vm_metrics.mux_batches++;
	/* asap sessions may make their next frame now */
	for (size_t i = 0; i < m->n_slots; i++) {
		struct vm_mux_vconn *vc = m->slots[i];
		if (!vc || !vc->in_batch)
			continue;
		vc->in_batch = false;
		if (vc->attached && vc->s)
			vm_session_writable(vc->s, vc);
	}
	return r < (int)len ? -1 : 0;
}

/* One control or audio message: the connection's own errors first, then
 * one session's (round robin over the sessions). */
static int write_control(struct vm_mux *m)
{
	if (!m->msgs_waiting)
		return 1;
	if (m->q.n) {
		size_t len = m->q.len[m->q.head];
		if (lws_write(m->wsi, ctrlq_at(&m->q, 0), len, LWS_WRITE_TEXT) < (int)len)
			return -1;
		ctrlq_pop(m, &m->q, NULL);
		return 0;
	}
	for (size_t k = 0; k < m->n_slots; k++) {
		size_t i = (m->ctrl_cursor + k) % m->n_slots;
		struct vm_mux_vconn *vc = m->slots[i];
		bool audio;
		uint64_t next = vc ? next_message(vc, &audio) : UINT64_MAX;
		if (next == UINT64_MAX || (vc->frame_pending && vc->frame_order < next))
			continue;
		m->ctrl_cursor = i + 1;
		if (audio) {
			size_t len = vc->audio_len[vc->audio_head];
			unsigned char *b = vc->audio + (size_t)vc->audio_head * VC_AUDIO_BUF + LWS_PRE;
			if (lws_write(m->wsi, b, len, LWS_WRITE_BINARY) < (int)len)
				return -1;
			vc->audio_head = (vc->audio_head + 1) % VC_AUDIO_SLOTS;
			vc->audio_n--;
			m->msgs_waiting--;
			if (vc->attached && vc->s)
				vm_session_writable(vc->s, vc); /* room for more speech */
			return 0;
		}
		size_t len = vc->q.len[vc->q.head];
		if (lws_write(m->wsi, ctrlq_at(&vc->q, 0), len, LWS_WRITE_TEXT) < (int)len)
			return -1;
		ctrlq_pop(m, &vc->q, vc->id);
		return 0;
	}
	return 1; /* each waits for a frame before it */
}

/* The vconns that closed and have nothing more to say go. */
static void reap(struct vm_mux *m)
{
	int64_t now = 0;
	for (size_t i = 0; i < m->n_slots; i++) {
		struct vm_mux_vconn *vc = m->slots[i];
		if (!vc || !vc->closing || vc->q.n || vc->audio_n)
			continue;
		if (!now)
			now = now_mono_ns();
		vconn_release(vc, now);
	}
}

int vm_mux_writable(struct vm_mux *m)
{
	/* a burst of control messages (a crowd's joined and ready) leaves in
	 * one pass, while the socket takes them */
	int r = write_control(m);
	for (int k = 1; r == 0 && k < CTRL_PER_PASS && !lws_partial_buffered(m->wsi); k++)
		r = write_control(m);
	if (r == 1)
		r = write_frames(m);
	if (r < 0)
		return -1;
	reap(m);
	after_write(m);
	return r;
}

void vm_mux_flush(struct vm_mux *m)
{
	if (!m->frames_waiting || lws_partial_buffered(m->wsi))
		return; /* its POLLOUT (note_waiting asked) writes them */
	if (write_frames(m) < 0) {
		lws_set_timeout(m->wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
		return;
	}
	after_write(m);
}

/* ---- receiving ---- */

/* A fatal error of vc's session: it leaves the connection after the
 * message (the others stay). */
static void vconn_fatal(struct vm_mux_vconn *vc, enum vm_error_code e, const char *message,
			int64_t now)
{
	char buf[512];
	size_t n = vm_protocol_error_json(buf, sizeof buf, e, message);
	vm_metrics.rejected[e]++;
	send_control(vc, buf, n);
	vconn_detach(vc, now);
	vconn_closing(vc);
}

static void join(struct vm_mux *m, const char *id, const char *output, int64_t now)
{
	char path[96], checked[72], why[256];
	snprintf(path, sizeof path, "/v1/sessions/%s", id);
	if (!vm_protocol_session_id(path, checked, sizeof checked) || strcmp(checked, id)) {
		conn_error(m, NULL, VM_ERR_BAD_FIELD,
			   "session: an id of 1-64 characters A-Za-z0-9_.-");
		return;
	}
	struct vm_mux_vconn *vc = by_id(m, id);
	if (vc) {
		snprintf(why, sizeof why, "session %s is already on this connection (sid %u): "
					  "one connection joins a session once", id, vc->sid);
		conn_error(m, id, VM_ERR_BAD_FIELD, why);
		return;
	}
	if (!(m->grant.roles & (VM_ROLE_WATCH | VM_ROLE_PRODUCE)) ||
	    !vm_auth_session_allowed(m->env->auth(), &m->grant, id)) {
		snprintf(why, sizeof why, "this token may not use session %s (its sessions and roles)",
			 id);
		conn_error(m, id, VM_ERR_FORBIDDEN, why);
		return;
	}
	if (m->n_leaving >= MUX_MAX_LEAVING) {
		snprintf(why, sizeof why, "%zu sessions left this connection and their last messages "
					  "(left, ended) wait to be read: read them, then join", m->n_leaving);
		conn_error(m, id, VM_ERR_LIMIT, why);
		return;
	}
	enum vm_error_code e = VM_ERR_TOO_MANY_SESSIONS;
	struct vm_session *s = m->env->open_session(id, now, &e, why, sizeof why);
	if (!s) {
		conn_error(m, id, e, why);
		return;
	}
	vc = vconn_new(m, id);
	if (!vc) {
		m->env->left(s, now);
		conn_error(m, id, VM_ERR_LIMIT, "out of memory for another session on this connection");
		return;
	}
	vc->s = s;
	char msg[160];
	int n = snprintf(msg, sizeof msg, "{\"type\":\"joined\",\"session\":\"%s\",\"sid\":%u}", id,
			 vc->sid);
	vconn_queue(vc, msg, 1, msg + 1, (size_t)n - 1, false);
	if (vm_session_attach_output(s, vc, &m->who, output, now) == 0) {
		vc->attached = true;
		vm_metrics.clients++;
	} else {
		/* refused (too_many_clients, ...): its error goes, not the
		 * joined queued before it, so that a client never sees a join
		 * succeed that did not */
		ctrlq_drop_head(m, &vc->q);
		vconn_closing(vc); /* the error is queued; it leaves after it */
		m->env->left(s, now);
		vc->s = NULL;
	}
}

void vm_mux_text(struct vm_mux *m, const char *msg, size_t len, int64_t now)
{
	cJSON *root = cJSON_ParseWithLength(msg, len);
	if (!root || !cJSON_IsObject(root)) {
		cJSON_Delete(root);
		conn_error(m, NULL, VM_ERR_BAD_JSON, "not a JSON object");
		return;
	}
	const cJSON *sj = cJSON_GetObjectItemCaseSensitive(root, "session");
	const cJSON *tj = cJSON_GetObjectItemCaseSensitive(root, "type");
	const char *type = cJSON_IsString(tj) ? tj->valuestring : "";
	if (!cJSON_IsString(sj)) {
		conn_error(m, NULL, VM_ERR_BAD_FIELD,
			   "session: every message on /v1/mux names its session "
			   "(\"session\": \"npc-7\")");
		goto out;
	}
	const char *id = sj->valuestring;
	if (!strcmp(type, "join")) {
		const cJSON *oj = cJSON_GetObjectItemCaseSensitive(root, "output");
		join(m, id, cJSON_IsString(oj) ? oj->valuestring : NULL, now);
		goto out;
	}
	struct vm_mux_vconn *vc = by_id(m, id);
	char why[320];
	if (!vc) {
		snprintf(why, sizeof why, "session %.64s is not on this connection: send {\"type\": "
					  "\"join\", \"session\": \"%.64s\"} first", id, id);
		conn_error(m, id, VM_ERR_NOT_STARTED, why);
		goto out;
	}
	if (!strcmp(type, "leave")) {
		char msg2[128];
		int n = snprintf(msg2, sizeof msg2, "{\"type\":\"left\",\"session\":\"%s\"}", id);
		vconn_detach(vc, now);
		vconn_queue(vc, msg2, 1, msg2 + 1, (size_t)n - 1, false);
		vconn_closing(vc);
		goto out;
	}
	if (!(m->grant.roles & VM_ROLE_PRODUCE)) {
		vconn_fatal(vc, VM_ERR_FORBIDDEN,
			    "this connection's token may watch, not produce: it may send join and "
			    "leave only (its roles lack \"produce\"); the session left this "
			    "connection", now);
		goto out;
	}
	if (vc->attached && vc->s)
		vm_session_text(vc->s, vc, msg, len, now);
out:
	cJSON_Delete(root);
}

void vm_mux_audio(struct vm_mux *m, const void *data, size_t len, bool first, bool last,
		  int64_t now)
{
	const unsigned char *p = data;
	char why[200];
	if (first) {
		m->hdr_len = 0;
		m->rx_vc = NULL;
		m->rx_discard = false;
		m->rx_started = false;
	}
	if (m->rx_discard)
		return;
	while (m->hdr_len < 4 && len) {
		m->hdr[m->hdr_len++] = *p++;
		len--;
	}
	if (m->hdr_len < 4) {
		if (last) {
			snprintf(why, sizeof why, "a binary message of %zu bytes: on /v1/mux it begins "
						  "with its session's sid, 4 bytes little-endian",
				 m->hdr_len);
			conn_error(m, NULL, VM_ERR_BAD_FIELD, why);
		}
		return;
	}
	if (!m->rx_vc) {
		uint32_t sid = (uint32_t)m->hdr[0] | (uint32_t)m->hdr[1] << 8 |
			       (uint32_t)m->hdr[2] << 16 | (uint32_t)m->hdr[3] << 24;
		m->rx_vc = by_sid(m, sid);
		if (!m->rx_vc || !m->rx_vc->attached) {
			m->rx_vc = NULL;
			m->rx_discard = true;
			snprintf(why, sizeof why, "binary message for sid %u, which is no session of "
						  "this connection (joined and ready give the sids); "
						  "discarded", sid);
			conn_error(m, NULL, VM_ERR_BAD_FIELD, why);
			return;
		}
		if (!(m->grant.roles & VM_ROLE_PRODUCE)) {
			m->rx_discard = true;
			vconn_fatal(m->rx_vc, VM_ERR_FORBIDDEN,
				    "this connection's token may watch, not produce: audio discarded; "
				    "the session left this connection", now);
			return;
		}
	}
	if (!len && !last)
		return;
	vm_session_audio(m->rx_vc->s, m->rx_vc, p, len, !m->rx_started, last, now);
	m->rx_started = true;
}

/* ---- life ---- */

int vm_mux_new(struct lws *wsi, const struct vm_client *who, const struct vm_grant *g,
	       bool binary, const struct vm_mux_env *env, struct vm_mux **out)
{
	struct vm_mux *m = calloc(1, sizeof *m);
	if (!m)
		return -ENOMEM;
	m->wsi = wsi;
	m->who = *who;
	m->grant = *g;
	m->binary = binary;
	m->env = env;
	if (grow_batch(m, 16) < 0 || ctrlq_init(&m->q, 0) < 0) {
		free(m->batch);
		free(m);
		return -ENOMEM;
	}
	*out = m;
	return 0;
}

void vm_mux_drop_session(struct vm_mux *m, struct vm_session *s, enum vm_error_code e,
			 const char *message, int64_t now)
{
	for (size_t i = 0; i < m->n_slots; i++) {
		struct vm_mux_vconn *vc = m->slots[i];
		if (!vc || vc->s != s)
			continue;
		if (vc->attached) {
			vm_session_detach(s, vc, now);
			vm_metrics.clients--;
		}
		vc->attached = false;
		vc->s = NULL;
		char buf[512];
		size_t n = vm_protocol_error_json(buf, sizeof buf, e, message);
		vm_metrics.rejected[e]++;
		send_control(vc, buf, n);
		vconn_closing(vc);
	}
}

void vm_mux_free(struct vm_mux *m, int64_t now)
{
	if (!m)
		return;
	for (size_t i = 0; i < m->n_slots; i++)
		if (m->slots[i])
			vconn_release(m->slots[i], now);
	free(m->slots);
	free(m->batch);
	free(m->q.buf);
	free(m);
}
