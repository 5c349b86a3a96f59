/* visemed — a session of the daemon (see session.h and docs/PROTOCOL.md).
 *
 * An utterance runs from `start` to `ended`:
 *   IDLE --start--> RUNNING --end / idle / producer gone--> ENDING --last frame--> IDLE
 * Frames are produced by the pacing tick (realtime) or as soon as the data
 * and the consumers allow (asap).  Audio is kept as received in a small
 * pending buffer: an asap utterance's is analysed at once, a realtime one's
 * from the tick (just before a frame that needs it, or after the tick's
 * frames are out), so that receiving never delays the clock.  Either way no
 * further than vm_pipeline_audio_ahead_s() past the next frame: audio beyond
 * waits in the buffer, and while the buffer is nearly full its producer is
 * paused (TCP then holds the rest back).
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <cjson/cJSON.h>

#include "metrics.h"
#include "session.h"
#include "visemed/encode.h"
#include "visemed/pipeline.h"
#include "visemed/retarget.h"
#include "visemed/timing.h"
#ifdef VM_HAVE_SPEECH
#include "visemed/speech.h"
#endif

#define NS 1000000000LL
#define MAX_ITEM_ERRORS 8
#define CONTROL_MAX 4096 /* a ready of VM_RETARGET_MAX_TARGETS names */
/* Output sets computed at once per session: every shipped set fits. */
#define MAX_STREAMS 8
#define CONV_SAMPLES 1024
/* Realtime audio received and not yet analysed, in bytes; the producer is
 * paused while less than PENDING_ROOM is free (one receive of the server). */
#define PENDING_BYTES 16384
#define PENDING_ROOM 4096

enum state { IDLE, RUNNING, ENDING };
enum encoding { S16LE, F32LE, MULAW, ALAW };

static const char *const encoding_names[] = {"s16le", "f32le", "mulaw", "alaw"};

/* Bytes per sample. */
static size_t enc_width(enum encoding e)
{
	return e == S16LE ? 2 : e == F32LE ? 4 : 1;
}

/* G.711 (ITU-T G.711, 1988): a byte to its 16-bit linear value, one table
 * per law, filled once (main thread, vm_session_new) so that decoding is a
 * lookup and never allocates. */
static int16_t law_table[2][256];
static bool law_ready;

static void law_tables_init(void)
{
	if (law_ready)
		return;
	for (int b = 0; b < 256; b++) {
		/* mu-law: the byte is sent inverted; 4 mantissa bits, 3
		 * exponent bits, a bias of 0x84 (33 in 14-bit units) */
		int u = ~b & 0xff;
		int t = (((u & 0x0f) << 3) + 0x84) << ((u & 0x70) >> 4);
		law_table[0][b] = (int16_t)((u & 0x80) ? 0x84 - t : t - 0x84);
		/* A-law: every other bit inverted (0x55); segment 0 is linear */
		int a = b ^ 0x55;
		int seg = (a & 0x70) >> 4;
		int v = (a & 0x0f) << 4;
		v = seg ? (v + 0x108) << (seg - 1) : v + 8;
		law_table[1][b] = (int16_t)((a & 0x80) ? v : -v);
	}
	law_ready = true;
}

struct consumer {
	void *conn;
	struct vm_client who;
	/* The consumer's own output set (a shipped name; "" follows the
	 * session's), and the stream it reads while an utterance runs. */
	char want[VM_RETARGET_NAME_MAX];
	int stream;
	bool frames;
	bool values;     /* its frames go to ops->send_frame, as numbers */
	bool audio_open; /* its binary message being received was accepted */
};

/* One output set computed for a session: each tick's frame is retargeted
 * and encoded once, and every consumer of the set sends the same text. */
struct stream {
	struct vm_retarget *set; /* NULL: the slot is free */
	bool identity;           /* set is the model's visemes: the pipeline's text */
	bool want_text;          /* a consumer reads this tick's text */
	struct vm_retarget_state *state;
	float *values;
	char *text; /* this tick's frame message */
	size_t cap;
	int len;
	int users; /* consumers reading it, plus one for the session's set */
};

struct vm_session {
	char id[65];
	struct vm_session_config cfg;
	struct consumer *cons;
	size_t n_cons;
	void *producer;
	struct vm_client owner; /* principal 0: nobody owns the session */
	bool local;             /* fed by the capture device, not a connection */
	bool draining;          /* the daemon leaves: no new utterance (vm_session_drain) */
	int64_t created_ns;
	int64_t empty_since_ns; /* when the last connection left; 0 = attached */

	/* the utterance */
	enum state state;
	struct vm_pipeline *p; /* made at the first start, restarted at each */
	bool recognise;        /* the pipeline finds the phonemes in the audio */
	double rate;
	enum encoding enc;
	double lookahead;
	bool asap;
	uint64_t samples;
	bool have_t0;
	int64_t t0_ns;
	uint64_t next_k, frames;
	int64_t last_input_ns;
	const char *end_reason; /* why the audio ended: for `ended` */
	struct stream streams[MAX_STREAMS]; /* bound to the pipeline's model */
	int stream;                         /* the session's own set (start.output) */

	uint8_t carry[4]; /* the producer's sample split across fragments */
	size_t carry_len;
	uint8_t *pending;   /* PENDING_BYTES of samples as received */
	size_t pending_len; /* bytes */
	uint64_t analysed;  /* samples the pipeline has taken */
	bool finished;      /* the pipeline has been told the audio ended */
	void *paused;       /* the producer, while it is paused */
	bool audio_refused; /* refuse_beyond() has told the producer */
	/* the producer's timings in a TTS engine's format (visemed/timing.h),
	 * made by its first such `phonemes`: the decoder holds the last mark
	 * until the next message or the end of the audio gives its end */
	struct vm_timing *timing;
	enum vm_timing_format timing_format;
	char timing_voice[64];

	/* `speak`: the synthesis this utterance plays (NULL: none), a
	 * phoneme it gave that the scheduler had no room for yet (its audio
	 * is copied through speech_buf) */
	struct vm_speech *speech;
	bool speech_held;
	double speech_known_s; /* its phonemes were final up to here at the last feed */
	struct {
		char symbol[16];
		double start_s, end_s;
	} held;

	int64_t now_ns; /* the time the call being handled was given, for the log */

	/* log rate limit */
	int64_t log_window_ns;
	int log_count;
};

static void slog(struct vm_session *s, int64_t now, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static void slog(struct vm_session *s, int64_t now, const char *fmt, ...)
{
	if (now - s->log_window_ns >= NS) {
		s->log_window_ns = now;
		s->log_count = 0;
	}
	if (s->log_count++ >= s->cfg.log_lines_per_s) {
		vm_metrics.log_suppressed++;
		return;
	}
	char line[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(line, sizeof line, fmt, ap);
	va_end(ap);
	fprintf(stderr, "visemed: session %s: %s\n", s->id, line);
}

static void send_control(struct vm_session *s, void *conn, const char *msg, size_t len)
{
	s->cfg.ops->send(conn, msg, len, VM_SEND_CONTROL);
}

static void broadcast(struct vm_session *s, const char *msg, size_t len)
{
	for (size_t i = 0; i < s->n_cons; i++)
		send_control(s, s->cons[i].conn, msg, len);
}

/* Sends an error; `counted` says whether it refuses something new (a
 * summary of refusals already counted is not). */
static void send_error(struct vm_session *s, void *conn, enum vm_error_code e, const char *message,
		       bool counted)
{
	char buf[512];
	size_t n = vm_protocol_error_json(buf, sizeof buf, e, message);
	if (counted)
		vm_metrics.rejected[e]++;
	slog(s, s->now_ns, "%s: %s", vm_error_code_name(e), message);
	send_control(s, conn, buf, n);
	if (vm_error_code_fatal(e))
		s->cfg.ops->close(conn);
}

void vm_session_error(struct vm_session *s, void *conn, enum vm_error_code e, const char *message)
{
	send_error(s, conn, e, message, true);
}

static void errorf(struct vm_session *s, void *conn, enum vm_error_code e, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
static void errorf(struct vm_session *s, void *conn, enum vm_error_code e, const char *fmt, ...)
{
	char msg[300];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	vm_session_error(s, conn, e, msg);
}

int vm_session_new(const char *id, const struct vm_session_config *c, struct vm_session **out)
{
	law_tables_init();
	struct vm_session *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	snprintf(s->id, sizeof s->id, "%s", id);
	s->cfg = *c;
	s->cons = calloc(c->max_clients ? c->max_clients : 1, sizeof *s->cons);
	s->pending = malloc(PENDING_BYTES);
	if (!s->cons || !s->pending) {
		vm_session_free(s);
		return -ENOMEM;
	}
	*out = s;
	return 0;
}

static void stream_clear(struct stream *st)
{
	vm_retarget_free(st->set);
	vm_retarget_state_free(st->state);
	free(st->values);
	free(st->text);
	*st = (struct stream){0};
}

void vm_session_free(struct vm_session *s)
{
	if (!s)
		return;
	for (int i = 0; i < MAX_STREAMS; i++)
		stream_clear(&s->streams[i]);
#ifdef VM_HAVE_SPEECH
	vm_speech_free(s->speech);
#endif
	vm_pipeline_free(s->p);
	vm_timing_free(s->timing);
	free(s->cons);
	free(s->pending);
	free(s);
}

const char *vm_session_id(const struct vm_session *s)
{
	return s->id;
}

void vm_session_set_config(struct vm_session *s, const struct vm_session_config *c)
{
	/* max_clients is fixed at creation (the consumer array) */
	size_t keep = s->cfg.max_clients;
	s->cfg = *c;
	s->cfg.max_clients = keep;
}

size_t vm_session_clients(const struct vm_session *s)
{
	return s->n_cons;
}

static struct consumer *consumer(struct vm_session *s, void *conn);

/* ---- output sets ---- */

/* A set's stream: the one already computed for it, else a new one that
 * takes the set (freed on failure).  Its index, or a negative errno. */
static int stream_add(struct vm_session *s, struct vm_retarget *set)
{
	int free_slot = -1;
	for (int i = 0; i < MAX_STREAMS; i++) {
		struct stream *st = &s->streams[i];
		if (st->set && !strcmp(vm_retarget_set_name(st->set), vm_retarget_set_name(set))) {
			vm_retarget_free(set);
			st->users++;
			return i;
		}
		if (!st->set && free_slot < 0)
			free_slot = i;
	}
	if (free_slot < 0) {
		vm_retarget_free(set);
		return -ENOSPC;
	}
	struct stream *st = &s->streams[free_slot];
	int n = vm_retarget_count(set);
	st->set = set;
	st->identity = vm_retarget_identity(set);
	st->cap = vm_encode_frame_max(n);
	st->values = calloc((size_t)n, sizeof *st->values);
	st->text = malloc(st->cap);
	if (!st->values || !st->text ||
	    (vm_retarget_has_state(set) && vm_retarget_state_new(set, s->cfg.fps, &st->state) < 0)) {
		stream_clear(st);
		return -ENOMEM;
	}
	st->users = 1;
	return free_slot;
}

static void stream_release(struct vm_session *s, int i)
{
	if (i >= 0 && i < MAX_STREAMS && s->streams[i].set && --s->streams[i].users <= 0)
		stream_clear(&s->streams[i]);
}

/* Loads a shipped set by name against model m: network clients name sets,
 * they never make the daemon read a file. */
static int load_set(const char *name, const struct vm_model *m, struct vm_retarget **out,
		    char *why, size_t why_len)
{
	if (!vm_retarget_builtin_json(name)) {
		snprintf(why, why_len,
			 "no output set '%.40s' (visemes, oculus, arkit, vrm, vrm0, live2d, rhubarb)",
			 name);
		return -ENOENT;
	}
	return vm_retarget_load(name, m, out, why, why_len);
}

/* conn's stream for the running utterance: its own set, else the
 * session's.  An own set that cannot be computed is reported and the
 * consumer follows the session's. */
static void consumer_bind(struct vm_session *s, struct consumer *c)
{
	c->stream = s->stream;
	if (s->stream < 0)
		return; /* the utterance did not begin */
	if (c->want[0]) {
		struct vm_retarget *set;
		char why[300];
		int e = load_set(c->want, vm_pipeline_model(s->p), &set, why, sizeof why);
		if (e >= 0 && (e = stream_add(s, set)) < 0)
			snprintf(why, sizeof why, "output: no room for another output set (%d at most)",
				 MAX_STREAMS);
		if (e >= 0) {
			c->stream = e;
			return;
		}
		errorf(s, c->conn, VM_ERR_BAD_FIELD, "output: %s; frames follow the session's set",
		       why);
		c->want[0] = '\0';
	}
	s->streams[c->stream].users++;
}

/* The utterance's streams: the session's set (taken), then each consumer's. */
static void streams_begin(struct vm_session *s, struct vm_retarget *set)
{
	for (int i = 0; i < MAX_STREAMS; i++)
		stream_clear(&s->streams[i]);
	s->stream = stream_add(s, set); /* the first slot of an empty table */
	if (s->stream < 0)
		return;
	for (size_t i = 0; i < s->n_cons; i++)
		consumer_bind(s, &s->cons[i]);
}

/* This tick's frame for every stream: retargeted, and encoded when a
 * consumer reads it as text (want_text).  [RT] */
static void streams_frame(struct vm_session *s, uint64_t k, const struct vm_frame_out *f)
{
	for (int i = 0; i < MAX_STREAMS; i++) {
		struct stream *st = &s->streams[i];
		if (!st->set)
			continue;
		if (st->identity)
			continue; /* the pipeline's own numbers and text */
		vm_retarget_apply(st->set, st->state, f->weights, st->values);
		if (!st->want_text)
			continue;
		struct vm_frame_out g = *f;
		g.weights = st->values;
		st->len = vm_encode_frame_json(st->text, st->cap, k, &g,
					       vm_retarget_count(st->set), true);
	}
}

/* The stream of c's own output set this tick; NULL: c reads the
 * pipeline's frame (the model's visemes). */
static struct stream *own_stream(struct vm_session *s, const struct consumer *c)
{
	struct stream *st = c->stream >= 0 ? &s->streams[c->stream] : NULL;
	return st && st->set && !st->identity ? st : NULL;
}

/* Which texts this tick's consumers read: the pipeline's (returned) and
 * each stream's (want_text).  Consumers that take numbers read none. */
static bool texts_wanted(struct vm_session *s)
{
	bool base = false;
	for (int i = 0; i < MAX_STREAMS; i++)
		s->streams[i].want_text = false;
	for (size_t i = 0; i < s->n_cons; i++) {
		const struct consumer *c = &s->cons[i];
		if (!c->frames || c->values)
			continue;
		struct stream *st = own_stream(s, c);
		if (st)
			st->want_text = true;
		else
			base = true;
	}
	return base;
}

static void send_ready(struct vm_session *s, void *conn)
{
	char buf[CONTROL_MAX];
	struct consumer *c = consumer(s, conn);
	const struct vm_retarget *set =
		c && c->stream >= 0 && c->stream < MAX_STREAMS ? s->streams[c->stream].set : NULL;
	struct vm_ready_info r;
	vm_pipeline_ready_info(s->p, s->id, s->asap ? "asap" : "realtime", set, &r);
	r.instance = s->cfg.instance;
	int n = vm_encode_ready(buf, sizeof buf, &r);
	if (n > 0)
		send_control(s, conn, buf, (size_t)n);
}

static void set_paused(struct vm_session *s, void *conn);

static double duration_s(const struct vm_session *s)
{
	return (double)s->samples / s->rate;
}

static void finish_utterance(struct vm_session *s, const char *reason)
{
	char buf[256];
	int n = vm_encode_ended(buf, sizeof buf, s->frames, duration_s(s), reason);
	if (n > 0)
		broadcast(s, buf, (size_t)n);
	set_paused(s, NULL);
#ifdef VM_HAVE_SPEECH
	vm_speech_free(s->speech);
#endif
	s->speech = NULL;
	s->speech_held = false;
	s->pending_len = 0;
	s->state = IDLE;
	s->producer = NULL;
	s->have_t0 = false;
}

/* Stops taking audio: the rest of the frames follow, then `ended`.  The
 * pipeline is told that the audio ended once it has taken all of it. */
static void flush_timing(struct vm_session *s);

static void end_audio(struct vm_session *s, const char *reason)
{
	if (s->state != RUNNING)
		return;
	flush_timing(s);
	s->state = ENDING;
	s->end_reason = reason;
	vm_session_analyse(s);
	if (s->samples == 0)
		finish_utterance(s, reason);
}

static void produce(struct vm_session *s, uint64_t k)
{
	const char *msg = NULL;
	const struct vm_frame_out *f;
	int len = texts_wanted(s) ? vm_pipeline_frame_json(s->p, k, &msg, &f)
				  : vm_pipeline_frame(s->p, k, &f);
	if (len < 0)
		return;
	/* made before the audio up to its horizon came (a late producer, or
	 * a daemon over budget): it may differ from render's */
	if (s->state == RUNNING &&
	    (double)s->analysed < ((double)k / s->cfg.fps + s->lookahead) * s->rate)
		vm_metrics.frames_early++;
	if (s->cfg.ops->frame)
		s->cfg.ops->frame(s, vm_pipeline_model(s->p), k, f->weights);
	streams_frame(s, k, f);
	for (size_t i = 0; i < s->n_cons; i++) {
		if (!s->cons[i].frames)
			continue;
		const struct stream *own = own_stream(s, &s->cons[i]);
		enum vm_send_kind kind = s->asap ? VM_SEND_FRAME : VM_SEND_FRAME_NOW;
		if (s->cons[i].values) {
			struct vm_session_frame v = {
				.seq = k,
				.w = own ? own->values : f->weights,
				.n = own ? vm_retarget_count(own->set) : vm_pipeline_model(s->p)->n_visemes,
				.f0_hz = (float)vm_encode_rounded(f->f0_hz, VM_ENCODE_AUDIO_DECIMALS),
				.intensity_db = (float)vm_encode_rounded(f->intensity_db,
									 VM_ENCODE_AUDIO_DECIMALS),
			};
			s->cfg.ops->send_frame(s->cons[i].conn, &v, kind);
			vm_metrics.frames_sent++;
			continue;
		}
		const char *text = own ? own->text : msg;
		int n = own ? own->len : len;
		if (n < 0)
			continue;
		s->cfg.ops->send(s->cons[i].conn, text, (size_t)n, kind);
		vm_metrics.frames_sent++;
	}
	s->frames++;
}

static bool complete(const struct vm_session *s)
{
	return s->state == ENDING && (double)s->next_k / s->cfg.fps >= duration_s(s);
}

static void speak_feed(struct vm_session *s);
static bool speak_waits(struct vm_session *s, double t);

/* asap: the next frame as soon as its audio is in and every consumer took
 * the previous one. */
static void pump(struct vm_session *s)
{
	while (s->state != IDLE && s->asap) {
		speak_feed(s);
		if (s->state == IDLE)
			return;
		if (complete(s)) {
			finish_utterance(s, s->end_reason);
			return;
		}
		for (size_t i = 0; i < s->n_cons; i++)
			if (s->cons[i].frames && s->cfg.ops->frame_pending(s->cons[i].conn))
				return;
		double t = (double)s->next_k / s->cfg.fps;
		if (s->state == RUNNING && duration_s(s) < t + s->lookahead)
			return;
		if (speak_waits(s, t))
			return;
		vm_session_analyse(s); /* what waited for the frames to catch up */
		produce(s, s->next_k++);
	}
}

int vm_session_tick(struct vm_session *s, int64_t now)
{
	return vm_session_tick_ex(s, now, true);
}

int vm_session_tick_ex(struct vm_session *s, int64_t now, bool analyse_first)
{
	if (s->state == IDLE)
		return 0;
	s->now_ns = now;
	if (s->state == RUNNING && !s->local && s->cfg.idle_timeout_s > 0 &&
	    now - s->last_input_ns > (int64_t)(s->cfg.idle_timeout_s * NS)) {
		slog(s, now, "the producer sent nothing for %g s; utterance ended",
		     s->cfg.idle_timeout_s);
		end_audio(s, "idle");
		if (s->state == IDLE)
			return 0;
	}
	if (s->asap) {
		pump(s);
		return 0;
	}
	speak_feed(s);
	if (s->state == IDLE)
		return 0;
	if (!s->have_t0) {
		if (s->state == ENDING)
			finish_utterance(s, s->end_reason);
		return 0;
	}
	/* frame k is due at t0 + lookahead + k / fps */
	double since = (double)(now - s->t0_ns) / NS - s->lookahead;
	if (since < 0.0)
		return 0;
	uint64_t due = (uint64_t)floor(since * s->cfg.fps + 1e-9);
	if (due < s->next_k)
		return 0;
	if (due > s->next_k) { /* missed ticks: skip, never burst */
		vm_metrics.frames_skipped += due - s->next_k;
		s->next_k = due;
	}
	if (complete(s)) {
		finish_utterance(s, s->end_reason);
		return 0;
	}
	if (analyse_first)
		vm_session_analyse(s); /* everything received counts for this frame */
	produce(s, s->next_k++);
	if (complete(s))
		finish_utterance(s, s->end_reason);
	return 1;
}

void vm_session_writable(struct vm_session *s, void *conn)
{
	(void)conn;
	if (s->asap)
		pump(s);
}

bool vm_session_claimed(const struct vm_session *s)
{
	return s->local || s->owner.principal || s->state != IDLE;
}

bool vm_session_expired(const struct vm_session *s, int64_t now)
{
	if (s->local || s->n_cons || !s->empty_since_ns)
		return false;
	return !vm_session_claimed(s) ||
	       now - s->empty_since_ns >= (int64_t)(s->cfg.idle_timeout_s * NS);
}

bool vm_session_owner(const struct vm_session *s, struct vm_client *out)
{
	if (out)
		*out = s->owner;
	return s->owner.principal != 0;
}

bool vm_session_speaking(const struct vm_session *s)
{
	return s->state != IDLE && s->speech;
}

bool vm_session_recognising(const struct vm_session *s)
{
	return s->state != IDLE && s->recognise;
}

bool vm_session_running(const struct vm_session *s)
{
	return s->state != IDLE;
}

void vm_session_drain(struct vm_session *s)
{
	s->draining = true;
}

void vm_session_cut(struct vm_session *s, const char *reason)
{
	if (s->state != IDLE)
		finish_utterance(s, reason);
}

int64_t vm_session_created_ns(const struct vm_session *s)
{
	return s->created_ns;
}

static struct consumer *consumer(struct vm_session *s, void *conn)
{
	for (size_t i = 0; i < s->n_cons; i++)
		if (s->cons[i].conn == conn)
			return &s->cons[i];
	return NULL;
}

/* The identity of a connection; NULL for one that is not attached. */
static const struct vm_client *client_of(struct vm_session *s, void *conn)
{
	struct consumer *c = consumer(s, conn);
	return c ? &c->who : NULL;
}

int vm_session_attach(struct vm_session *s, void *conn, const struct vm_client *who,
		      int64_t now)
{
	return vm_session_attach_output(s, conn, who, NULL, now);
}

int vm_session_attach_output(struct vm_session *s, void *conn, const struct vm_client *who,
			     const char *output, int64_t now)
{
	s->now_ns = now;
	if (!s->created_ns)
		s->created_ns = now ? now : 1;
	struct vm_client w = who ? *who : (struct vm_client){.principal = (uintptr_t)conn};
	/* the last place waits for the owner, who may come back */
	bool owner = s->owner.principal && w.principal == s->owner.principal;
	size_t room = s->cfg.max_clients - (s->owner.principal && !owner && s->cfg.max_clients > 1);
	if (s->n_cons >= room) {
		errorf(s, conn, VM_ERR_TOO_MANY_CLIENTS, "session %s already has %zu clients%s",
		       s->id, s->n_cons, room < s->cfg.max_clients ? " (the last place is its "
								     "owner's)" : "");
		return -ENOSPC;
	}
	struct consumer *c = &s->cons[s->n_cons++];
	*c = (struct consumer){.conn = conn, .who = w, .frames = true};
	c->values = s->cfg.ops->wants_values && s->cfg.ops->send_frame &&
		    s->cfg.ops->wants_values(conn);
	s->empty_since_ns = 0;
	if (output && output[0]) {
		/* checked against the model of the next utterance (the running
		 * one's when bound below) */
		struct vm_retarget *set;
		char why[300];
		if (load_set(output, s->p ? vm_pipeline_model(s->p) : s->cfg.model, &set, why,
			     sizeof why) < 0) {
			errorf(s, conn, VM_ERR_BAD_FIELD, "output: %s; frames follow the session's "
							  "set", why);
		} else {
			vm_retarget_free(set);
			snprintf(c->want, sizeof c->want, "%s", output);
		}
	}
	if (s->p)
		consumer_bind(s, c);
	if (s->state != IDLE)
		send_ready(s, conn);
	return 0;
}

void vm_session_detach(struct vm_session *s, void *conn, int64_t now)
{
	s->now_ns = now;
	struct consumer *c = consumer(s, conn);
	if (c) {
		if (s->p)
			stream_release(s, c->stream);
		*c = s->cons[--s->n_cons];
	}
	/* An owner without a token cannot come back: the session is free. */
	if (s->owner.principal && !(s->owner.principal & VM_PRINCIPAL_TOKEN)) {
		bool left = true;
		for (size_t i = 0; i < s->n_cons; i++)
			left = left && s->cons[i].who.principal != s->owner.principal;
		if (left)
			s->owner = (struct vm_client){0};
	}
	if (s->paused == conn)
		s->paused = NULL; /* it is gone: nothing to resume */
	if (s->producer == conn) {
		s->producer = NULL;
		if (s->state == RUNNING)
			end_audio(s, "producer_left");
	}
	if (s->n_cons == 0) {
		s->empty_since_ns = now ? now : 1;
		if (s->state != IDLE && !s->local)
			finish_utterance(s, "producer_left");
	}
}

/* ---- messages ---- */

static bool is_producer(struct vm_session *s, void *conn, const char *what)
{
	if (s->state == IDLE) {
		errorf(s, conn, VM_ERR_NOT_STARTED, "%s before start", what);
		return false;
	}
	/* A capture session takes phonemes and emotions from any client. */
	bool annotation = !strcmp(what, "phonemes") || !strcmp(what, "emotion");
	if (s->producer != conn && !(s->local && annotation)) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "%s from a connection that is not the producer",
		       what);
		return false;
	}
	if (s->state == ENDING) {
		errorf(s, conn, VM_ERR_NOT_STARTED, "%s after end", what);
		return false;
	}
	return true;
}

static bool field_number(struct vm_session *s, void *conn, const cJSON *o, const char *key,
			 double lo, double hi, double *out)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(o, key);
	if (!j)
		return true;
	if (!cJSON_IsNumber(j) || !(j->valuedouble >= lo && j->valuedouble <= hi)) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: %s must be a number from %g to %g", key, lo,
		       hi);
		return false;
	}
	*out = j->valuedouble;
	return true;
}

static const char *field_string(struct vm_session *s, void *conn, const cJSON *o,
				const char *msg, const char *key, bool *ok)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(o, key);
	if (!j)
		return NULL;
	if (!cJSON_IsString(j)) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "%s: %s must be a string", msg, key);
		*ok = false;
		return NULL;
	}
	return j->valuestring;
}

/* What `start` (or the capture device) asks of an utterance. */
struct utterance {
	double rate;
	enum encoding enc;
	double lookahead_s;
	int emotion, profile;
	bool asap;
	bool recognise; /* phonemes from the audio, not from the producer */
	struct vm_retarget *set; /* the session's output set: taken by begin_utterance */
};

static int begin_utterance(struct vm_session *s, void *producer, const struct utterance *u,
			   int64_t now, char *why, size_t why_len);
static void push_samples(struct vm_session *s, const uint8_t *p, size_t n_samples);

static void on_start(struct vm_session *s, void *conn, const cJSON *o, int64_t now)
{
	if (s->local) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "start: session %s is fed by the capture device",
		       s->id);
		return;
	}
	if (s->draining) {
		errorf(s, conn, VM_ERR_DRAINING, "start: this daemon%s%s is draining (it takes no "
			"new utterance): connect again, the balancer sends you to another",
		       s->cfg.instance ? " " : "", s->cfg.instance ? s->cfg.instance : "");
		return;
	}
	const struct vm_client *who = client_of(s, conn);
	if (!who) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "start: not a client of session %s", s->id);
		return;
	}
	if (s->owner.principal && s->owner.principal != who->principal) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "start: session %s belongs to another client",
		       s->id);
		return;
	}
	if (s->state != IDLE && s->producer && s->producer != conn) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER,
		       "start: session %s already has a producer", s->id);
		return;
	}
	const struct vm_model *m = s->cfg.model;
	double rate = -1, channels = 1, lookahead_ms = -1;
	const cJSON *jr = cJSON_GetObjectItemCaseSensitive(o, "sample_rate");
	if (!cJSON_IsNumber(jr)) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: sample_rate (Hz) is required");
		return;
	}
	rate = jr->valuedouble;
	if (!(rate >= 8000 && rate <= 48000) || rate != floor(rate)) {
		errorf(s, conn, VM_ERR_UNSUPPORTED,
		       "start: sample_rate %g Hz is not supported (8000-48000)", rate);
		return;
	}
	bool ok = true;
	const char *enc = field_string(s, conn, o, "start", "encoding", &ok);
	if (!ok)
		return;
	int enc_i = -1;
	for (int i = 0; enc && i < (int)(sizeof encoding_names / sizeof *encoding_names); i++)
		if (!strcmp(enc, encoding_names[i]))
			enc_i = i;
	if (enc_i < 0) {
		errorf(s, conn, VM_ERR_UNSUPPORTED, "start: encoding must be \"s16le\", \"f32le\", "
						    "\"mulaw\" or \"alaw\" (G.711)");
		return;
	}
	if (!field_number(s, conn, o, "channels", 0, 64, &channels))
		return;
	if (channels != 1) {
		errorf(s, conn, VM_ERR_UNSUPPORTED, "start: only mono audio (channels 1)");
		return;
	}
	if (!field_number(s, conn, o, "lookahead_ms", 0, 2000, &lookahead_ms))
		return;
	const char *voice = field_string(s, conn, o, "start", "voice", &ok);
	const char *emotion = field_string(s, conn, o, "start", "emotion", &ok);
	const char *pacing = field_string(s, conn, o, "start", "pacing", &ok);
	const char *output = field_string(s, conn, o, "start", "output", &ok);
	const char *phonemes = field_string(s, conn, o, "start", "phonemes", &ok);
	if (!ok)
		return;
	if (phonemes && strcmp(phonemes, "client") && strcmp(phonemes, "recognize")) {
		errorf(s, conn, VM_ERR_BAD_FIELD,
		       "start: phonemes must be \"client\" (sent by the producer) or \"recognize\" "
		       "(found in the audio)");
		return;
	}
	int profile = m->default_profile, emo = m->default_emotion;
	if (voice && vm_model_profile(m, voice, &profile) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: no voice profile '%.40s' (auto, male, "
						  "female, ...)", voice);
		return;
	}
	if (emotion && (emo = vm_model_emotion(m, emotion)) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: no emotion '%.40s'", emotion);
		return;
	}
	if (pacing && strcmp(pacing, "realtime") && strcmp(pacing, "asap")) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: pacing must be \"realtime\" or \"asap\"");
		return;
	}
	const cJSON *jframes = cJSON_GetObjectItemCaseSensitive(o, "frames");
	if (jframes && !cJSON_IsBool(jframes)) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: frames must be true or false");
		return;
	}

	bool recognise = phonemes && !strcmp(phonemes, "recognize");
	struct vm_session_claim claim = {
		.who = who, .owns = !s->owner.principal, .recognise = recognise};
	char why[300];
	if (s->cfg.ops->admit && (claim.owns || (recognise && !vm_session_recognising(s))) &&
	    s->cfg.ops->admit(conn, s, &claim, why, sizeof why) < 0) {
		errorf(s, conn, VM_ERR_LIMIT, "start: %s", why);
		return;
	}
	/* the set is checked against the next utterance's model before the
	 * running utterance gives way */
	struct vm_retarget *set;
	if (load_set(output ? output : VM_RETARGET_DEFAULT, s->cfg.model, &set, why,
		     sizeof why) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "start: output: %s", why);
		return;
	}

	if (s->state != IDLE) /* the producer starts over */
		finish_utterance(s, "restart");
	const cJSON *jf = cJSON_GetObjectItemCaseSensitive(o, "frames");
	struct utterance u = {
		.rate = rate,
		.enc = (enum encoding)enc_i,
		.emotion = emo,
		.profile = profile,
		.asap = pacing && !strcmp(pacing, "asap"),
		.recognise = recognise,
		.set = set,
	};
	u.lookahead_s = lookahead_ms >= 0 ? lookahead_ms / 1e3
			: u.recognise ? vm_pipeline_recognise_lookahead_s(s->cfg.recognise_method)
				      : s->cfg.lookahead_s;
	if (begin_utterance(s, conn, &u, now, why, sizeof why) < 0) {
		errorf(s, conn, VM_ERR_UNSUPPORTED, "start: %s", why);
		return;
	}
	s->owner = *who;
	/* every connection receives frames, but a producer that declines */
	for (size_t i = 0; i < s->n_cons; i++)
		s->cons[i].frames = s->cons[i].conn != conn || !(jf && cJSON_IsFalse(jf));
	for (size_t i = 0; i < s->n_cons; i++)
		send_ready(s, s->cons[i].conn);
}

static int begin_utterance(struct vm_session *s, void *producer, const struct utterance *u,
			   int64_t now, char *why, size_t why_len)
{
	vm_timing_free(s->timing);
	s->timing = NULL;
	struct vm_pipeline_config pc;
	vm_pipeline_config_init(&pc, s->cfg.model, u->rate);
	pc.fps = s->cfg.fps;
	pc.lookahead_s = u->lookahead_s;
	pc.emotion = u->emotion;
	pc.profile = u->profile;
	pc.max_events = s->cfg.max_events;
	pc.recognise = u->recognise;
	pc.recognise_method = s->cfg.recognise_method;
	int r = s->p ? vm_pipeline_restart(s->p, &pc, why, why_len)
		     : vm_pipeline_new(&pc, &s->p, why, why_len);
	if (r < 0) {
		vm_retarget_free(u->set);
		return r;
	}
	streams_begin(s, u->set);
	if (s->stream < 0) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	s->rate = u->rate;
	s->enc = u->enc;
	s->lookahead = u->lookahead_s;
	s->asap = u->asap;
	s->recognise = u->recognise;
	s->samples = s->analysed = 0;
	s->finished = false;
	s->pending_len = 0;
	s->have_t0 = false;
	s->next_k = s->frames = 0;
	s->carry_len = 0;
	s->last_input_ns = now;
	s->producer = producer;
	s->state = RUNNING;
	s->end_reason = "end";
	return 0;
}

int vm_session_start_local(struct vm_session *s, double rate, bool recognise, int64_t now,
			   char *why, size_t why_len)
{
	const struct vm_model *m = s->cfg.model;
	struct vm_retarget *set;
	int e = load_set(VM_RETARGET_DEFAULT, m, &set, why, why_len);
	if (e < 0)
		return e;
	if (s->state != IDLE)
		finish_utterance(s, "restart");
	s->local = true;
	struct utterance u = {
		.rate = rate,
		.enc = F32LE,
		.lookahead_s = recognise ? vm_pipeline_recognise_lookahead_s(s->cfg.recognise_method)
				       : s->cfg.lookahead_s,
		.emotion = m->default_emotion,
		.profile = m->default_profile,
		.recognise = recognise,
		.set = set,
	};
	e = begin_utterance(s, NULL, &u, now, why, why_len);
	if (e < 0)
		return e;
	for (size_t i = 0; i < s->n_cons; i++)
		send_ready(s, s->cons[i].conn);
	return 0;
}

void vm_session_local_audio(struct vm_session *s, const float *x, size_t n, int64_t now)
{
	if (!s->local || s->state != RUNNING || n == 0)
		return;
	if (!s->have_t0) {
		s->have_t0 = true;
		s->t0_ns = now;
	}
	s->last_input_ns = now;
	push_samples(s, (const uint8_t *)x, n);
}

void vm_session_end_local(struct vm_session *s, const char *reason)
{
	if (s->local)
		end_audio(s, reason);
}

/* The protocol's code for an error of vm_scheduler_add. */
static enum vm_error_code event_error_code(int err)
{
	switch (err) {
	case -EEXIST:
		return VM_ERR_OVERLAP;
	case -ETIME:
		return VM_ERR_TOO_LATE;
	case -ERANGE:
		return VM_ERR_TOO_EARLY;
	case -ENOSPC:
		return VM_ERR_QUEUE_FULL;
	default:
		return VM_ERR_BAD_TIME;
	}
}

/* The refusals of one `phonemes` message: MAX_ITEM_ERRORS errors, then a
 * summary under their code (bad_field when their codes differ). */
struct refusals {
	struct vm_session *s;
	void *conn; /* NULL: nobody to tell (counted only) */
	int errors;
	enum vm_error_code rest_code;
	bool full; /* the queue is full: the rest is refused unread */
};

static void refuse(struct refusals *r, int item, enum vm_error_code code, const char *why)
{
	if (r->errors++ < MAX_ITEM_ERRORS) {
		if (r->conn)
			errorf(r->s, r->conn, code, "phonemes item %d: %s", item, why);
		else
			vm_metrics.rejected[code]++;
		return;
	}
	vm_metrics.rejected[code]++;
	/* the summary names the refusals' code when they share one */
	if (r->errors == MAX_ITEM_ERRORS + 1)
		r->rest_code = code;
	else if (r->rest_code != code)
		r->rest_code = VM_ERR_BAD_FIELD;
}

static void refusals_done(struct refusals *r)
{
	if (r->errors > MAX_ITEM_ERRORS && r->conn) {
		/* each refused item is counted above: the summary is not */
		char msg[96];
		snprintf(msg, sizeof msg, "phonemes: %d more items refused",
			 r->errors - MAX_ITEM_ERRORS);
		send_error(r->s, r->conn, r->rest_code, msg, false);
	}
}

/* One phoneme to the pipeline, or its refusal. */
static void add_phoneme(struct vm_session *s, struct refusals *r, int item, enum vm_alphabet alpha,
			const char *symbol, double start_s, double end_s)
{
	char why[160];
	if (r->full) {
		/* nothing more fits in this message: refused unread (a
		 * message of 25k items must not cost other sessions their
		 * frames) */
		refuse(r, item, VM_ERR_QUEUE_FULL, vm_scheduler_error_text(-ENOSPC));
		return;
	}
	enum vm_phone_class nearest = VM_PC_SILENCE;
	vm_phone ph = vm_phone_decode(alpha, symbol, &nearest);
	int e = vm_pipeline_phoneme(s->p, ph, nearest, start_s, end_s, NULL);
	if (e < 0) {
		r->full = e == -ENOSPC;
		refuse(r, item, event_error_code(e), vm_scheduler_error_text(e));
	} else if (ph == VM_PHONE_UNKNOWN) {
		snprintf(why, sizeof why, "unknown %s phoneme '%.32s', used as %s",
			 vm_alphabet_name(alpha), symbol, vm_phone_class_name(nearest));
		refuse(r, item, VM_ERR_UNKNOWN_PHONEME, why);
	}
}

/* The decoder's phonemes ready to the pipeline; item numbers from its
 * record numbers (1-based). */
static void take_timed(struct vm_session *s, struct refusals *r)
{
	const struct vm_timed_phone *ph;
	size_t n = vm_timing_take(s->timing, &ph);
	for (size_t i = 0; i < n; i++)
		add_phoneme(s, r, ph[i].record - 1, ph[i].alphabet, ph[i].symbol, ph[i].start_s,
			    ph[i].end_s);
}

static void timing_refused(int record, int err, const char *why, void *arg)
{
	refuse(arg, record - 1, err == -ERANGE ? VM_ERR_BAD_TIME : VM_ERR_BAD_FIELD, why);
}

/* The held mark ends with the audio. */
static void flush_timing(struct vm_session *s)
{
	if (!s->timing || !s->p)
		return;
	struct refusals r = {.s = s, .conn = s->producer};
	if (vm_timing_finish(s->timing, s->rate > 0 ? (double)s->samples / s->rate : 0.0) >= 0)
		take_timed(s, &r);
	refusals_done(&r);
}

/* A `phonemes` message in a TTS engine's or an aligner's format: its
 * records (the `items`) through the session's decoder. */
static void timed_phonemes(struct vm_session *s, void *conn, const cJSON *o,
			   enum vm_timing_format f, const cJSON *items)
{
	bool ok = true;
	const char *voice = field_string(s, conn, o, "phonemes", "voice", &ok);
	if (!ok)
		return;
	if (voice && (strlen(voice) >= sizeof s->timing_voice || !voice[0])) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "phonemes: voice must be an espeak-ng voice name "
						  "(1-63 bytes)");
		return;
	}
	struct refusals r = {.s = s, .conn = conn};
	if (s->timing && (s->timing_format != f ||
			  strcmp(s->timing_voice, voice ? voice : ""))) {
		/* another format: the held mark of the old one ends here */
		if (vm_timing_finish(s->timing, 0.0) >= 0)
			take_timed(s, &r);
		vm_timing_free(s->timing);
		s->timing = NULL;
	}
	char why[300];
	if (!s->timing) {
		snprintf(s->timing_voice, sizeof s->timing_voice, "%s", voice ? voice : "");
		struct vm_timing_config c;
		vm_timing_config_init(&c, f);
		c.voice = s->timing_voice[0] ? s->timing_voice : NULL;
		if (vm_timing_new(&c, &s->timing, why, sizeof why) < 0) {
			errorf(s, conn, VM_ERR_BAD_FIELD, "phonemes: %s", why);
			refusals_done(&r);
			return;
		}
		s->timing_format = f;
	}
	char *text = cJSON_PrintUnformatted(items);
	if (!text) {
		errorf(s, conn, VM_ERR_QUEUE_FULL, "phonemes: out of memory");
		refusals_done(&r);
		return;
	}
	int e = vm_timing_push(s->timing, text, strlen(text), timing_refused, &r, why, sizeof why);
	free(text);
	if (e == -ENOSYS || e == -ENOENT || e == -EIO)
		errorf(s, conn, VM_ERR_UNSUPPORTED, "phonemes: %s", why);
	else if (e < 0 && cJSON_GetArraySize(items) > 0)
		errorf(s, conn, VM_ERR_BAD_FIELD, "phonemes: %s", why);
	take_timed(s, &r);
	refusals_done(&r);
}

static void on_phonemes(struct vm_session *s, void *conn, const cJSON *o, int64_t now)
{
	if (!is_producer(s, conn, "phonemes"))
		return;
	if (s->recognise) {
		errorf(s, conn, VM_ERR_UNSUPPORTED,
		       "phonemes: session %s recognises its phonemes in the audio (start it with "
		       "\"phonemes\": \"client\" to send them)", s->id);
		return;
	}
	s->last_input_ns = now;
	enum vm_alphabet alpha = VM_ALPHA_SAMPA;
	enum vm_timing_format format = VM_TIMING_ITEMS;
	bool ok = true;
	const char *an = field_string(s, conn, o, "phonemes", "alphabet", &ok);
	const char *fn = ok ? field_string(s, conn, o, "phonemes", "format", &ok) : NULL;
	if (!ok)
		return;
	if (an && vm_alphabet_from_name(an, &alpha) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD,
		       "phonemes: alphabet '%.40s' is not sampa, xsampa, arpabet, ipa or espeak", an);
		return;
	}
	if (fn && vm_timing_format_from_name(fn, &format) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD,
		       "phonemes: format '%.40s' is not items, polly, azure or words", fn);
		return;
	}
	const cJSON *items = cJSON_GetObjectItemCaseSensitive(o, "items"), *it;
	if (!cJSON_IsArray(items)) {
		errorf(s, conn, VM_ERR_BAD_FIELD,
		       format == VM_TIMING_ITEMS
			       ? "phonemes: items must be an array of {\"p\", \"start\", \"end\"}"
			       : "phonemes: items must be an array of the format's records");
		return;
	}
	if (format != VM_TIMING_ITEMS) {
		timed_phonemes(s, conn, o, format, items);
		return;
	}
	struct refusals r = {.s = s, .conn = conn};
	int i = 0;
	cJSON_ArrayForEach(it, items)
	{
		const cJSON *p = cJSON_GetObjectItemCaseSensitive(it, "p");
		const cJSON *st = cJSON_GetObjectItemCaseSensitive(it, "start");
		const cJSON *en = cJSON_GetObjectItemCaseSensitive(it, "end");
		if (r.full)
			refuse(&r, i, VM_ERR_QUEUE_FULL, vm_scheduler_error_text(-ENOSPC));
		else if (!cJSON_IsObject(it) || !cJSON_IsString(p))
			refuse(&r, i, VM_ERR_BAD_FIELD, "p must be a string");
		else if (!cJSON_IsNumber(st) || !cJSON_IsNumber(en))
			refuse(&r, i, VM_ERR_BAD_TIME, "start and end must be numbers (seconds)");
		else
			add_phoneme(s, &r, i, alpha, p->valuestring, st->valuedouble,
				    en->valuedouble);
		i++;
	}
	refusals_done(&r);
}

/* {"type":"output","output":NAME}: this consumer's own set from now on
 * (null: the session's again).  A set that cannot be had is refused and the
 * consumer keeps the one it has. */
static void on_output(struct vm_session *s, void *conn, const cJSON *o)
{
	struct consumer *c = consumer(s, conn);
	if (!c)
		return;
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(o, "output");
	if (!j || !(cJSON_IsString(j) || cJSON_IsNull(j))) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "output: want \"output\": a set's name (visemes, "
						  "oculus, arkit, vrm, vrm0, live2d, rhubarb) or null");
		return;
	}
	const char *name = cJSON_IsString(j) ? j->valuestring : "";
	int stream = s->stream;
	if (name[0]) {
		struct vm_retarget *set;
		char why[300];
		const struct vm_model *m = s->p ? vm_pipeline_model(s->p) : s->cfg.model;
		if (load_set(name, m, &set, why, sizeof why) < 0) {
			errorf(s, conn, VM_ERR_BAD_FIELD, "output: %s; the set stays %s", why,
			       c->want[0] ? c->want : "the session's");
			return;
		}
		if (!s->p) {
			vm_retarget_free(set); /* bound at the first start */
		} else if ((stream = stream_add(s, set)) < 0) {
			errorf(s, conn, VM_ERR_LIMIT, "output: no room for another output set in "
						      "session %s (%d at most)", s->id, MAX_STREAMS);
			return;
		}
	} else if (s->p && stream >= 0) {
		s->streams[stream].users++;
	}
	snprintf(c->want, sizeof c->want, "%s", name);
	if (s->p) {
		stream_release(s, c->stream);
		c->stream = stream;
	}
	if (s->state != IDLE)
		send_ready(s, conn);
}

static void on_emotion(struct vm_session *s, void *conn, const cJSON *o, int64_t now)
{
	if (!is_producer(s, conn, "emotion"))
		return;
	s->last_input_ns = now;
	bool ok = true;
	const char *name = field_string(s, conn, o, "emotion", "emotion", &ok);
	if (!ok)
		return;
	int e = name ? vm_model_emotion(vm_pipeline_model(s->p), name) : -1;
	if (e < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "emotion: no emotion '%.40s'", name ? name : "");
		return;
	}
	double at = (double)s->next_k / s->cfg.fps + s->lookahead;
	const cJSON *ja = cJSON_GetObjectItemCaseSensitive(o, "at");
	if (ja && (!cJSON_IsNumber(ja) || !(ja->valuedouble >= 0 && ja->valuedouble < 1e7))) {
		errorf(s, conn, VM_ERR_BAD_TIME, "emotion: at must be a media time >= 0 s");
		return;
	}
	if (ja)
		at = ja->valuedouble;
	if (vm_pipeline_emotion(s->p, at, e) < 0)
		errorf(s, conn, VM_ERR_QUEUE_FULL, "emotion: too many emotion changes pending");
}

/* {"type":"speak","text":...}: an utterance of its own whose audio and
 * phonemes come from espeak-ng (visemed/speech.h); the audio goes to the
 * producer as binary messages, each no later than the frames of its time. */
static void on_speak(struct vm_session *s, void *conn, const cJSON *o, int64_t now)
{
#ifndef VM_HAVE_SPEECH
	(void)o;
	(void)now;
	errorf(s, conn, VM_ERR_UNSUPPORTED, "speak: this daemon was built without espeak-ng");
#else
	if (s->local) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "speak: session %s is fed by the capture device",
		       s->id);
		return;
	}
	const struct vm_client *who = client_of(s, conn);
	if (!who) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "speak: not a client of session %s", s->id);
		return;
	}
	if (s->owner.principal && s->owner.principal != who->principal) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "speak: session %s belongs to another client",
		       s->id);
		return;
	}
	if (s->state != IDLE && s->producer && s->producer != conn) {
		errorf(s, conn, VM_ERR_NOT_PRODUCER, "speak: session %s already has a producer",
		       s->id);
		return;
	}
	bool ok = true;
	const char *text = field_string(s, conn, o, "speak", "text", &ok);
	const char *voice = field_string(s, conn, o, "speak", "voice", &ok);
	const char *profile_name = field_string(s, conn, o, "speak", "profile", &ok);
	const char *emotion = field_string(s, conn, o, "speak", "emotion", &ok);
	const char *pacing = field_string(s, conn, o, "speak", "pacing", &ok);
	const char *output = field_string(s, conn, o, "speak", "output", &ok);
	if (!ok)
		return;
	if (!text) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: text (a string) is required");
		return;
	}
	size_t text_len = strlen(text);
	if (text_len > VM_SPEAK_MAX_TEXT) {
		errorf(s, conn, VM_ERR_TOO_BIG, "speak: text is %zu bytes; at most %d (split it into "
						"several speak messages)", text_len, VM_SPEAK_MAX_TEXT);
		return;
	}
	double rate_wpm = -1, pitch = -1, lookahead_ms = -1;
	const char *rate_key = cJSON_GetObjectItemCaseSensitive(o, "rate") ? "rate" : "speed";
	const cJSON *jr = cJSON_GetObjectItemCaseSensitive(o, rate_key);
	if (jr && (!cJSON_IsNumber(jr) || !(jr->valuedouble >= 80 && jr->valuedouble <= 450))) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: %s must be words per minute from 80 to 450",
		       rate_key);
		return;
	}
	if (jr)
		rate_wpm = jr->valuedouble;
	const cJSON *jp = cJSON_GetObjectItemCaseSensitive(o, "pitch");
	if (jp && (!cJSON_IsNumber(jp) || !(jp->valuedouble >= 0 && jp->valuedouble <= 99))) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: pitch must be a number from 0 to 99");
		return;
	}
	if (jp)
		pitch = jp->valuedouble;
	const cJSON *jl = cJSON_GetObjectItemCaseSensitive(o, "lookahead_ms");
	if (jl && (!cJSON_IsNumber(jl) || !(jl->valuedouble >= 0 && jl->valuedouble <= 2000))) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: lookahead_ms must be a number from 0 to 2000");
		return;
	}
	if (jl)
		lookahead_ms = jl->valuedouble;
	const struct vm_model *m = s->cfg.model;
	int profile = m->default_profile, emo = m->default_emotion;
	if (profile_name && vm_model_profile(m, profile_name, &profile) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: no voice profile '%.40s' (auto, male, "
						  "female, ...)", profile_name);
		return;
	}
	if (emotion && (emo = vm_model_emotion(m, emotion)) < 0) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: no emotion '%.40s'", emotion);
		return;
	}
	if (pacing && strcmp(pacing, "realtime") && strcmp(pacing, "asap")) {
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: pacing must be \"realtime\" or \"asap\"");
		return;
	}
	char why[300];
	int rate_hz = vm_speech_rate_hz(why, sizeof why);
	if (rate_hz < 0) {
		errorf(s, conn, VM_ERR_UNSUPPORTED, "speak: %s", why);
		return;
	}
	struct vm_session_claim claim = {
		.who = who, .owns = !s->owner.principal, .speak = true};
	if (s->cfg.ops->admit && (claim.owns || !vm_session_speaking(s)) &&
	    s->cfg.ops->admit(conn, s, &claim, why, sizeof why) < 0) {
		errorf(s, conn, VM_ERR_LIMIT, "speak: %s", why);
		return;
	}
	struct vm_speech_opts so = {.voice = voice, .rate_wpm = (int)rate_wpm, .pitch = (int)pitch};
	struct vm_speech *sp;
	int e = vm_speech_new(text, &so, &sp, why, sizeof why);
	if (e < 0) {
		errorf(s, conn, e == -ENOMEM ? VM_ERR_LIMIT : VM_ERR_BAD_FIELD, "speak: %s", why);
		return;
	}
	struct vm_retarget *set;
	if (load_set(output ? output : VM_RETARGET_DEFAULT, s->cfg.model, &set, why,
		     sizeof why) < 0) {
		vm_speech_free(sp);
		errorf(s, conn, VM_ERR_BAD_FIELD, "speak: output: %s", why);
		return;
	}
	if (s->state != IDLE)
		finish_utterance(s, "restart");
	struct utterance u = {
		.rate = rate_hz,
		.enc = S16LE,
		.lookahead_s = lookahead_ms >= 0 ? lookahead_ms / 1e3 : s->cfg.lookahead_s,
		.emotion = emo,
		.profile = profile,
		.asap = pacing && !strcmp(pacing, "asap"),
		.set = set,
	};
	if (begin_utterance(s, conn, &u, now, why, sizeof why) < 0) {
		vm_speech_free(sp);
		errorf(s, conn, VM_ERR_UNSUPPORTED, "speak: %s", why);
		return;
	}
	s->speech = sp;
	s->speech_held = false;
	s->speech_known_s = 0.0;
	s->owner = *who;
	for (size_t i = 0; i < s->n_cons; i++)
		s->cons[i].frames = true;
	for (size_t i = 0; i < s->n_cons; i++)
		send_ready(s, s->cons[i].conn);
	speak_feed(s);
#endif
}

/* True when a JSON text holds a NUL (raw, or \u0000 in a string): cJSON's
 * strings end there, so "start\u0000x" would read as "start". */
static bool has_nul(const char *msg, size_t len)
{
	if (!len)
		return false;
	if (memchr(msg, '\0', len))
		return true;
	for (size_t i = 0; i + 6 <= len; i++) {
		if (msg[i] != '\\')
			continue;
		if (msg[i + 1] == 'u' && !memcmp(msg + i + 2, "0000", 4))
			return true;
		i++; /* an escape: the next character is not one */
	}
	return false;
}

void vm_session_text(struct vm_session *s, void *conn, const char *msg, size_t len, int64_t now)
{
	s->now_ns = now;
	if (has_nul(msg, len)) {
		errorf(s, conn, VM_ERR_BAD_JSON, "a message may not contain NUL (\\u0000)");
		return;
	}
	const char *end = NULL;
	cJSON *o = cJSON_ParseWithLengthOpts(msg, len, &end, false);
	/* nothing but blanks may follow the object */
	while (o && end && end < msg + len && strchr(" \t\r\n", *end) && *end)
		end++;
	if (o && end && end < msg + len) {
		cJSON_Delete(o);
		o = NULL;
	}
	if (!cJSON_IsObject(o)) {
		errorf(s, conn, VM_ERR_BAD_JSON, "not a JSON object");
		cJSON_Delete(o);
		return;
	}
	const cJSON *t = cJSON_GetObjectItemCaseSensitive(o, "type");
	const char *type = cJSON_IsString(t) ? t->valuestring : NULL;
	if (!type)
		errorf(s, conn, VM_ERR_UNKNOWN_TYPE, "a message needs a \"type\"");
	else if (!strcmp(type, "start"))
		on_start(s, conn, o, now);
	else if (!strcmp(type, "speak"))
		on_speak(s, conn, o, now);
	else if (!strcmp(type, "phonemes"))
		on_phonemes(s, conn, o, now);
	else if (!strcmp(type, "emotion"))
		on_emotion(s, conn, o, now);
	else if (!strcmp(type, "output"))
		on_output(s, conn, o);
	else if (!strcmp(type, "end")) {
		if (is_producer(s, conn, "end")) {
			end_audio(s, "end");
			pump(s);
		}
	} else
		errorf(s, conn, VM_ERR_UNKNOWN_TYPE, "unknown message type '%.40s'", type);
	cJSON_Delete(o);
}

/* Scratch used within one call, so one per thread rather than 6 kB in every
 * session: aligned copies of received samples, and `speak`'s audio on its
 * way to the producer and the pipeline (the two are live at once). */
static _Thread_local union {
	int16_t s16[CONV_SAMPLES];
	float f32[CONV_SAMPLES];
} conv;
#ifdef VM_HAVE_SPEECH
static _Thread_local int16_t speech_buf[CONV_SAMPLES];
#endif

/* Runs the pipeline over samples in the utterance's encoding. */
static void analyse_samples(struct vm_session *s, const uint8_t *p, size_t n_samples)
{
	size_t width = enc_width(s->enc);
	while (n_samples) {
		size_t k = n_samples < CONV_SAMPLES ? n_samples : CONV_SAMPLES;
		/* little-endian host (x86, arm): the bytes are the samples */
		if (s->enc == MULAW || s->enc == ALAW) {
			const int16_t *law = law_table[s->enc == ALAW];
			for (size_t i = 0; i < k; i++)
				conv.s16[i] = law[p[i]];
			vm_pipeline_push_s16(s->p, conv.s16, k);
		} else if (s->enc == S16LE) {
			memcpy(conv.s16, p, k * width);
			vm_pipeline_push_s16(s->p, conv.s16, k);
		} else {
			memcpy(conv.f32, p, k * width);
			vm_pipeline_push_f32(s->p, conv.f32, k);
		}
		p += k * width;
		n_samples -= k;
		s->analysed += k;
	}
}

/* Holds conn back (NULL: lets the one held go).  A producer that cannot be
 * held alone (a session of a mux connection) is not: s->paused stays NULL. */
static void set_paused(struct vm_session *s, void *conn)
{
	if (s->paused == conn)
		return;
	if (s->cfg.ops->pause && s->paused)
		s->cfg.ops->pause(s->paused, false);
	s->paused = NULL;
	if (s->cfg.ops->pause && conn && s->cfg.ops->pause(conn, true)) {
		s->paused = conn;
		vm_metrics.producers_paused++;
	}
}

/* How many of n received samples the pipeline may take now: up to its
 * audio_ahead_s past the next frame. */
static size_t analysable(const struct vm_session *s, size_t n)
{
	double limit = ((double)s->next_k / s->cfg.fps + vm_pipeline_audio_ahead_s(s->p)) * s->rate;
	if (limit <= (double)s->analysed)
		return 0;
	double room = limit - (double)s->analysed;
	return (double)n < room ? n : (size_t)room;
}

size_t vm_session_analyse(struct vm_session *s)
{
	if (s->state == IDLE)
		return 0;
	size_t width = enc_width(s->enc);
	size_t k = analysable(s, s->pending_len / width);
	if (k) {
		analyse_samples(s, s->pending, k);
		s->pending_len -= k * width;
		memmove(s->pending, s->pending + k * width, s->pending_len);
	}
	if (PENDING_BYTES - s->pending_len >= PENDING_ROOM)
		set_paused(s, NULL);
	if (s->state == ENDING && !s->pending_len && !s->finished) {
		vm_pipeline_finish(s->p);
		s->finished = true;
	}
	return k;
}

/* Audio of a producer that cannot be held back (its connection carries
 * other sessions): what the frames' horizon and the pending buffer take is
 * taken, the rest refused; the producer is told once until its audio fits
 * again.  Its frames then equal render of the audio taken. */
static void refuse_beyond(struct vm_session *s, const uint8_t *p, size_t n_samples)
{
	size_t width = enc_width(s->enc);
	size_t k = s->pending_len ? 0 : analysable(s, n_samples);
	analyse_samples(s, p, k);
	size_t fit = (PENDING_BYTES - s->pending_len) / width;
	if (fit > n_samples - k)
		fit = n_samples - k;
	memcpy(s->pending + s->pending_len, p + k * width, fit * width);
	s->pending_len += fit * width;
	s->samples += k + fit;
	size_t refused = n_samples - k - fit;
	vm_metrics.audio_refused_samples += refused;
	if (!refused || s->audio_refused)
		return;
	s->audio_refused = true;
	errorf(s, s->producer, VM_ERR_TOO_EARLY,
	       "audio more than %.0f s ahead of this session's frames, on a connection that "
	       "carries other sessions and so cannot be held back: %zu samples refused (send "
	       "audio at most that far ahead of the frames received)",
	       vm_pipeline_audio_ahead_s(s->p) + (double)PENDING_BYTES / width / s->rate, refused);
}

/* Received samples wait in the pending buffer: an asap utterance's are
 * analysed at once, a realtime one's at the tick, as far as the frames
 * allow; the producer is paused while the buffer is nearly full. */
static void push_samples(struct vm_session *s, const uint8_t *p, size_t n_samples)
{
	size_t width = enc_width(s->enc), bytes = n_samples * width;
	if (s->pending_len + bytes > PENDING_BYTES)
		vm_session_analyse(s); /* make room, as far as the frames allow */
	if (s->pending_len + bytes <= PENDING_BYTES) {
		s->samples += n_samples;
		s->audio_refused = false;
		memcpy(s->pending + s->pending_len, p, bytes);
		s->pending_len += bytes;
		if (PENDING_BYTES - s->pending_len < PENDING_ROOM && s->producer)
			set_paused(s, s->producer); /* until the frames have taken it */
		if (s->asap)
			vm_session_analyse(s);
		return;
	}
	if (s->producer) {
		set_paused(s, s->producer);
		if (!s->paused) { /* it cannot be held back */
			refuse_beyond(s, p, n_samples);
			return;
		}
	}
	s->samples += n_samples;
	/* More than the buffer holds in one piece, while it is full with audio
	 * far ahead of the frames (a message larger than the buffer): taken as
	 * it is, though the frames that need the oldest of it may differ. */
	analyse_samples(s, s->pending, s->pending_len / width);
	s->pending_len = 0;
	analyse_samples(s, p, n_samples);
}

/* Moves what the synthesis has ready into the utterance: its final phonemes
 * to the scheduler (as far as its queue takes them), its audio to the
 * producer and the pending buffer (as far as both have room), and ends the
 * audio when synthesis has ended and everything is taken.  The clock of a
 * realtime utterance starts with its first audio. */
static void speak_feed(struct vm_session *s)
{
#ifdef VM_HAVE_SPEECH
	if (!s->speech || s->state != RUNNING)
		return;
	s->last_input_ns = s->now_ns; /* synthesis is the input: never idle */
	/* Read before taking the phonemes: every one final by then is taken
	 * below (or held), so the frames wait for this, not for what the
	 * synthesis thread has made since, which the scheduler has not got */
	s->speech_known_s = vm_speech_phonemes_known_s(s->speech);
	for (;;) {
		if (!s->speech_held) {
			struct vm_speech_phoneme ph;
			if (vm_speech_phoneme(s->speech, &ph) != 1)
				break;
			/* times to the microsecond, as `visemed say` writes them
			 * (phonemes.jsonl): the frames equal render of its files */
			memcpy(s->held.symbol, ph.symbol, sizeof s->held.symbol);
			s->held.start_s = round(ph.start_s * 1e6) / 1e6;
			s->held.end_s = round(ph.end_s * 1e6) / 1e6;
			s->speech_held = true;
		}
		enum vm_phone_class nearest = VM_PC_SILENCE;
		vm_phone p = vm_phone_decode(VM_ALPHA_ESPEAK, s->held.symbol, &nearest);
		int e = vm_pipeline_phoneme(s->p, p, nearest, s->held.start_s, s->held.end_s, NULL);
		if (e == -ENOSPC || e == -ERANGE)
			break; /* held until the frames have made room */
		s->speech_held = false;
	}
	for (;;) {
		size_t room = (PENDING_BYTES - s->pending_len) / 2;
		if (s->cfg.ops->audio_room && s->producer) {
			size_t r = s->cfg.ops->audio_room(s->producer) / 2;
			room = r < room ? r : room;
		}
		if (room > CONV_SAMPLES)
			room = CONV_SAMPLES;
		size_t k = room ? vm_speech_audio(s->speech, speech_buf, room) : 0;
		if (!k)
			break;
		if (s->cfg.ops->send_audio && s->producer)
			s->cfg.ops->send_audio(s->producer, speech_buf, k * 2);
		if (!s->have_t0) {
			s->have_t0 = true;
			s->t0_ns = s->now_ns;
		}
		push_samples(s, (const uint8_t *)speech_buf, k);
	}
	int err;
	char why[200];
	if (vm_speech_done(s->speech, &err, why, sizeof why)) {
		if (err < 0) {
			if (s->producer)
				errorf(s, s->producer, err == -ENOENT ? VM_ERR_BAD_FIELD : VM_ERR_UNSUPPORTED,
				       "speak: %s", why);
			end_audio(s, "error");
		} else if (!s->speech_held && vm_speech_audio_ready(s->speech) == 0 &&
			   isinf(s->speech_known_s)) {
			/* done before its phonemes were taken above: the last
			 * one is in (else the next feed ends it) */
			end_audio(s, "end");
		}
	}
#else
	(void)s;
#endif
}

/* True while the frame at t must wait for phonemes not yet final. */
static bool speak_waits(struct vm_session *s, double t)
{
#ifdef VM_HAVE_SPEECH
	double horizon = t + s->lookahead;
	return s->speech && s->state == RUNNING &&
	       ((s->speech_held && s->held.start_s <= horizon) || s->speech_known_s <= horizon);
#else
	(void)s;
	(void)t;
	return false;
#endif
}

void vm_session_audio(struct vm_session *s, void *conn, const void *data, size_t len, bool first,
		      bool last, int64_t now)
{
	s->now_ns = now;
	/* Whether a message is taken is decided at its first fragment and kept
	 * per connection: another connection's fragments never join it. */
	struct consumer *c = consumer(s, conn);
	if (!c)
		return;
	if (first) {
		c->audio_open = is_producer(s, conn, "audio");
		if (c->audio_open)
			s->carry_len = 0;
	}
	bool take = c->audio_open && s->producer == conn && s->state == RUNNING;
	if (last)
		c->audio_open = false;
	if (!take)
		return;
	s->last_input_ns = now;
	if (!s->have_t0 && len > 0) {
		s->have_t0 = true;
		s->t0_ns = now;
	}
	size_t width = enc_width(s->enc);
	const uint8_t *p = data;
	/* complete a sample split across fragments */
	while (s->carry_len && len) {
		s->carry[s->carry_len++] = *p++;
		len--;
		if (s->carry_len == width) {
			push_samples(s, s->carry, 1);
			s->carry_len = 0;
		}
	}
	size_t whole = len / width;
	push_samples(s, p, whole);
	p += whole * width;
	len -= whole * width;
	memcpy(s->carry + s->carry_len, p, len);
	s->carry_len += len;
	if (last && s->carry_len) {
		errorf(s, conn, VM_ERR_ODD_LENGTH,
		       "audio: %zu trailing bytes are not a whole %s sample; dropped", s->carry_len,
		       encoding_names[s->enc]);
		s->carry_len = 0;
	}
	if (s->asap)
		pump(s);
}
