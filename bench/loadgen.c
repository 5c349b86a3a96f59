/* visemed benchmarks — load generator for `visemed serve` (issue 4).
 *
 *   loadgen --port P [-n SESSIONS] [--pid DAEMON_PID] [--mode stream|upfront]
 *           [--duration S] [--warmup S] [--stagger S] [--malloc-file FILE] ...
 *
 * One libwebsockets client context (on libev, i.e. epoll, by default: lws's
 * own poll() loop costs O(N) per wakeup and would make the client the
 * bottleneck), one connection per session; each connection is both the
 * producer and a consumer of /v1/sessions/load-<i>; or (--mux M) M
 * /v1/mux connections, session i on connection i % M, joined as load-<i>.
 * Session i connects (joins) at stagger * i / N.  On connecting it sends `start`
 * (16 kHz s16le, realtime pacing, lookahead 120 ms), then:
 *
 *   stream   (default) 16 kHz PCM in real time, one CHUNK ms message every
 *            CHUNK ms on an absolute schedule from its first chunk (late
 *            chunks are sent together, never dropped), and one `phonemes`
 *            message per second of speech, sent half a second before the
 *            audio of that second (the first before any audio);
 *   upfront  all phonemes and audio of an utterance of --utterance seconds
 *            at once, then nothing: the measured window then has no client
 *            messages at all, only the daemon's pacing tick, for counting
 *            allocations per tick.
 *
 * Client messages are written straight from the 1 ms pump (--send direct,
 * the default): the WebSocket frame is built here (masking key from a
 * per-process PRNG, not a read of /dev/urandom per frame as lws does) and
 * written with one send() while libwebsockets holds nothing for the
 * connection; a short write's tail goes to lws (lws_write LWS_WRITE_RAW,
 * drained before anything else), a full socket waits for lws's writable
 * callback.  That is one syscall per message instead of lws's send, urandom
 * read and epoll_ctl pair.  --send writable is the former way (lws_write()
 * from the writable callback), --send direct-lws lws_write() from the pump.
 * The messages and their schedule are the same in every mode.
 *
 * The audio is a synthetic voiced signal made once: 12 harmonics of an F0
 * gliding between 120 and 200 Hz, amplitude-modulated at a syllable rate.
 * The phonemes cycle through SAMPA "h @ l @U w 3: l d" with durations of
 * 50-150 ms (a fixed pseudo-random sequence), back to back.
 *
 * Every frame received is timed twice: when its callback runs
 * (CLOCK_MONOTONIC, the client's view) and by the kernel's receive timestamp
 * of the data (SO_TIMESTAMPNS, "wire": when the daemon's send reached this
 * machine's stack, without the client's own scheduling delay), and checked
 * (seq consecutive, t = seq / 60).  After the last session has
 * started and --warmup seconds have passed, a window of --duration seconds is
 * measured:
 *
 *   interval   between consecutive frames of a session: raw and
 *              |interval - 1/60 s|, p50 / p99 / max over all sessions;
 *   latency    arrival - (first audio chunk sent + seq / 60 + lookahead),
 *              the ideal send time of the frame on this client's clock;
 *   gaps       missing seq numbers per session (skipped or dropped frames);
 *   daemon     (--pid) CPU from /proc/PID/stat (utime + stime) and
 *              /proc/PID/schedstat as % of one core, the busy time of every
 *              CPU from /proc/stat (what other processes took), VmRSS from
 *              /proc/PID/status before the first connection and at the
 *              start and end of the window (per session = growth / N);
 *   /metrics   ticks, ticks_late, frames_skipped / dropped, tick duration,
 *              rejected messages: fetched with a plain HTTP GET at the start
 *              and the end of the window (the deltas are reported);
 *   malloc     (--malloc-file, bench/malloc_count.c preloaded into the
 *              daemon) allocation calls of the daemon inside the window,
 *              and per pacing tick (the daemon ticks at 4 x 60 Hz).
 *
 * The HTTP fetches, /proc reads and allocation snapshots run in a second
 * thread that sleeps until the window's edges, so the event loop is never
 * blocked; frames are recorded from 0.5 s after the window opens.  The last
 * line of output, "RESULT key=value ...", is for bench/run_load.sh; --dump
 * writes every frame of the window for closer looks.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#undef _FORTIFY_SOURCE /* recv() is defined below */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/random.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#include <libwebsockets.h>
#ifdef VM_HAVE_LIBEV
#include <ev.h>
#endif

#define NS 1000000000LL
#define RATE 16000
#define FPS 60.0
#define TICK_HZ (4 * FPS) /* the daemon's pacing clock */
#define AUDIO_LOOP_S 10
#define RX_MAX 8192
#define MAX_CATCHUP_S 1 /* a late stream sends at most this much at once */
#define UPFRONT_MSG_S 1 /* upfront: audio message size */

/* ---- the counters of bench/malloc_count.c (same layout) ---- */

#define MC_MAGIC 0x31746e636f6c6c61ULL

struct mc_counters {
	uint64_t magic;
	uint64_t malloc_calls, calloc_calls, realloc_calls, memalign_calls, free_calls;
	uint64_t bytes;
	int64_t trace_left;
	uint64_t traced;
};

/* ---- options ---- */

enum mode { STREAM, UPFRONT };

/* How client messages are written (--send):
 *   SEND_WRITABLE   lws_write() from lws's writable callback: each message
 *                   costs an epoll_ctl pair (POLLOUT on, off), an epoll
 *                   wake-up, and a read() of /dev/urandom for the mask;
 *   SEND_DIRECT_LWS lws_write() straight from the 1 ms pump when lws has
 *                   nothing buffered (the urandom read stays);
 *   SEND_DIRECT     from the pump, the frame built here (mask from a
 *                   per-process PRNG) and written with one send(); a short
 *                   write's tail is handed to lws (buffered, drained before
 *                   anything else), a full socket falls back to the
 *                   writable callback. */
enum send_mode { SEND_WRITABLE, SEND_DIRECT_LWS, SEND_DIRECT };

static struct {
	const char *host;
	int port;
	int n;
	int pid;
	enum mode mode;
	double duration, warmup, stagger, utterance;
	int chunk_ms, lookahead_ms;
	const char *malloc_file;
	int trace;
	bool evlib_ev;
	enum send_mode send;
	int sndbuf; /* SO_SNDBUF of each connection; 0: the kernel's */
	double collect_ms; /* libev: gather socket events this long per wake-up */
	const char *label;
	const char *dump;
	bool verbose;
	int mux; /* --mux M: the sessions over M /v1/mux connections; 0: a socket each */
	bool binary; /* --binary: the mux connections' frames in binary */
} opt = {
	.host = "127.0.0.1",
	.n = 100,
	.mode = STREAM,
	.duration = 20,
	.warmup = 5,
	.stagger = 2,
	.utterance = 25,
	.chunk_ms = 20,
	.lookahead_ms = 120,
	.label = "",
	.evlib_ev = true,
	.send = SEND_DIRECT,
};

/* ---- sessions ---- */

struct sess;
/* A /v1/mux connection of --mux: its sessions' messages share the socket. */
struct link {
	struct lws *wsi;
	bool connecting, established, closed, failed;
	char *rx;
	size_t rx_len;
	bool rx_overflow;
	int *by_slot; /* --binary: session index of each sid's slot, -1: none */
};
#define LINK_RX_MAX (8u << 20)
#define SID_SLOT_MASK ((1u << 20) - 1) /* a sid's slot (docs/PROTOCOL.md) */

struct sess {
	int idx;
	char path[48];
	struct lws *wsi;
	int64_t connect_at;
	int64_t next_check; /* the pump looks at it again from then on */
	bool connecting, established, closed, failed;
	bool write_req;
	struct link *link; /* --mux: its connection */
	bool join_sent;
	uint32_t sid; /* 0: not joined yet */
	/* producer */
	bool start_sent;
	int phon_sent;        /* phoneme messages sent: seconds [0, phon_sent) covered */
	int64_t first_audio;  /* when the first audio chunk was sent; 0: not yet */
	uint64_t samples_sent;
	/* consumer */
	bool ready;
	char rx[RX_MAX];
	size_t rx_len;
	bool rx_overflow;
	bool have_last;
	int64_t last_arrival, last_wire;
	uint64_t last_seq;
	uint64_t frames, frames_win, gaps_win, bad_order, bad_t;
	uint64_t jitter_win; /* intervals more than 2 ms off 1/60 s */
	int errors;
};

static struct {
	struct lws_context *ctx;
	struct sess *s;
	struct link *links;
	int64_t t0, t_win, t_rec, t_end;
	atomic_bool stop;
	lws_sorted_usec_list_t pump_sul;
	pthread_t sampler;
	FILE *dump;
	/* audio and phonemes */
	int16_t *audio;
	size_t audio_n;
	int *ph_sym, *ph_start_ms, *ph_end_ms;
	size_t ph_n;
	unsigned char *tx;
	size_t tx_cap;
	/* records of the window */
	float *interval_ms, *latency_ms;
	size_t n_int, cap_int, n_lat, cap_lat;
	/* the same from kernel receive timestamps, and arrival - timestamp */
	float *winterval_ms, *wlatency_ms, *cdelay_ms;
	size_t n_wint, cap_wint, n_wlat, cap_wlat, n_cdel, cap_cdel;
	uint64_t tx_msgs_win;
	int established, closed, failed, ready, errors;
	int64_t last_tx; /* the last client message sent (upfront: end of upload) */
	uint64_t raw_sent, raw_short, raw_full; /* SEND_DIRECT: frames, tails to lws, EAGAIN */
} g;

static const char *const phon_cycle[] = {"h", "@", "l", "@U", "w", "3:", "l", "d"};
#define N_PHON (sizeof phon_cycle / sizeof *phon_cycle)

static int64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

/* ---- kernel receive timestamps ----
 *
 * libwebsockets reads its sockets with recv(); this definition takes its
 * place (the executable's symbol wins over libc's) and reads with recvmsg()
 * instead, keeping the SO_TIMESTAMPNS time of the data read, per file
 * descriptor.  That is when the daemon's frame reached this machine's
 * network stack (on loopback: microseconds after its send()), independent of
 * when this client got round to it: the "wire" figures. */

#define RX_TS_FDS 65536

static int64_t rx_ts[RX_TS_FDS]; /* CLOCK_MONOTONIC ns; 0: none */
static int64_t real_minus_mono;
static uint64_t rx_ts_seen;

ssize_t recv(int fd, void *buf, size_t len, int flags)
{
	union {
		char buf[CMSG_SPACE(sizeof(struct timespec))];
		struct cmsghdr align;
	} ctl;
	struct iovec iov = {.iov_base = buf, .iov_len = len};
	struct msghdr mh = {.msg_iov = &iov, .msg_iovlen = 1, .msg_control = ctl.buf,
			    .msg_controllen = sizeof ctl.buf};
	ssize_t n = recvmsg(fd, &mh, flags);
	if (n > 0 && fd >= 0 && fd < RX_TS_FDS) {
		for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c)) {
			if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
				struct timespec ts;
				memcpy(&ts, CMSG_DATA(c), sizeof ts);
				rx_ts[fd] = (int64_t)ts.tv_sec * NS + ts.tv_nsec - real_minus_mono;
				rx_ts_seen++;
			}
		}
	}
	return n;
}

static int64_t real_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static void *xcalloc(size_t n, size_t size)
{
	void *p = calloc(n ? n : 1, size ? size : 1);
	if (!p) {
		fprintf(stderr, "loadgen: out of memory\n");
		exit(1);
	}
	return p;
}

static void push(float **a, size_t *n, size_t *cap, float v)
{
	if (*n == *cap) {
		*cap = *cap ? *cap * 2 : 1 << 16;
		float *p = realloc(*a, *cap * sizeof **a);
		if (!p) {
			fprintf(stderr, "loadgen: out of memory\n");
			exit(1);
		}
		*a = p;
	}
	(*a)[(*n)++] = v;
}

/* ---- material ---- */

static void make_audio(void)
{
	g.audio_n = (size_t)AUDIO_LOOP_S * RATE;
	g.audio = xcalloc(g.audio_n, sizeof *g.audio);
	double phase = 0.0;
	for (size_t i = 0; i < g.audio_n; i++) {
		double t = (double)i / RATE;
		double f0 = 160.0 + 40.0 * sin(2 * M_PI * 0.3 * t); /* 120-200 Hz */
		phase += 2 * M_PI * f0 / RATE;
		double x = 0.0;
		for (int h = 1; h <= 12; h++)
			x += sin(h * phase) / h;
		double env = 0.5 - 0.5 * cos(2 * M_PI * 3.5 * t); /* syllables */
		double a = 0.05 + 0.95 * env;
		g.audio[i] = (int16_t)lrint(0.18 * 32767.0 * a * x);
	}
}

static void make_phonemes(double seconds)
{
	size_t cap = (size_t)(seconds * 20) + 16;
	g.ph_sym = xcalloc(cap, sizeof *g.ph_sym);
	g.ph_start_ms = xcalloc(cap, sizeof *g.ph_start_ms);
	g.ph_end_ms = xcalloc(cap, sizeof *g.ph_end_ms);
	uint32_t r = 12345;
	int at = 0;
	while (g.ph_n < cap && at < seconds * 1000) {
		r = r * 1664525u + 1013904223u;
		int dur = 50 + (int)((r >> 8) % 101); /* 50-150 ms */
		g.ph_sym[g.ph_n] = (int)(g.ph_n % N_PHON);
		g.ph_start_ms[g.ph_n] = at;
		g.ph_end_ms[g.ph_n] = at + dur;
		at += dur;
		g.ph_n++;
	}
}

/* The phonemes that start in second m, as one message. */
static size_t phonemes_json(char *buf, size_t cap, int m)
{
	size_t n = (size_t)snprintf(buf, cap, "{\"type\":\"phonemes\",\"alphabet\":\"sampa\",\"items\":[");
	bool first = true;
	for (size_t i = 0; i < g.ph_n && n < cap; i++) {
		if (g.ph_start_ms[i] < m * 1000 || g.ph_start_ms[i] >= (m + 1) * 1000)
			continue;
		n += (size_t)snprintf(buf + n, cap - n, "%s{\"p\":\"%s\",\"start\":%.3f,\"end\":%.3f}",
				      first ? "" : ",", phon_cycle[g.ph_sym[i]],
				      g.ph_start_ms[i] / 1000.0, g.ph_end_ms[i] / 1000.0);
		first = false;
	}
	if (n < cap)
		n += (size_t)snprintf(buf + n, cap - n, "]}");
	return n < cap ? n : 0;
}

/* ---- sending ---- */

/* Seconds of phonemes wanted by now; audio samples wanted by now. */
static int phon_due(const struct sess *s, int64_t now)
{
	if (opt.mode == UPFRONT)
		return (int)ceil(opt.utterance);
	if (!s->first_audio)
		return 1;
	/* second m goes 0.5 s before its audio */
	double since = (double)(now - s->first_audio) / NS;
	return (int)floor(since + 0.5) + 1;
}

static uint64_t samples_due(const struct sess *s, int64_t now)
{
	uint64_t chunk = (uint64_t)opt.chunk_ms * RATE / 1000;
	if (opt.mode == UPFRONT)
		return (uint64_t)(opt.utterance * RATE);
	if (!s->first_audio)
		return chunk;
	uint64_t k = (uint64_t)((now - s->first_audio) / ((int64_t)opt.chunk_ms * 1000000)) + 1;
	return k * chunk;
}

static bool wants_tx(const struct sess *s, int64_t now)
{
	if (!s->established || s->closed)
		return false;
	return !s->start_sent || s->phon_sent < phon_due(s, now) ||
	       s->samples_sent < samples_due(s, now);
}

/* When wants_tx() (false now) can next be true: never later than that, so
 * the pump need not evaluate it before (wants_tx() stays the rule). */
static int64_t next_due(const struct sess *s)
{
	if (opt.mode == UPFRONT)
		return INT64_MAX; /* everything went at once */
	if (!s->first_audio)
		return 0;
	uint64_t chunk = (uint64_t)opt.chunk_ms * RATE / 1000;
	/* samples_due() > samples_sent from the start of chunk samples_sent / chunk */
	int64_t audio = s->first_audio +
			(int64_t)(s->samples_sent / chunk) * ((int64_t)opt.chunk_ms * 1000000);
	/* phon_due() > phon_sent from phon_sent - 0.5 s; 0.1 ms early against rounding */
	int64_t phon = s->first_audio + (int64_t)(((double)s->phon_sent - 0.5) * NS) - NS / 10000;
	return audio < phon ? audio : phon;
}

/* The masking keys of SEND_DIRECT: xorshift64*, seeded once from getrandom(). */
static uint64_t mask_rng;

static void mask_rng_seed(void)
{
	if (getrandom(&mask_rng, sizeof mask_rng, 0) != (ssize_t)sizeof mask_rng)
		mask_rng = (uint64_t)now_ns() ^ ((uint64_t)getpid() << 32);
	if (!mask_rng)
		mask_rng = 0x9e3779b97f4a7c15ULL;
}

static uint32_t mask_key(void)
{
	mask_rng ^= mask_rng >> 12;
	mask_rng ^= mask_rng << 25;
	mask_rng ^= mask_rng >> 27;
	return (uint32_t)((mask_rng * 0x2545f4914f6cdd1dULL) >> 32);
}

/* p[i] ^= key[i % 4], eight bytes at a time */
static void ws_mask(unsigned char *p, size_t len, const unsigned char key[4])
{
	uint32_t k32;
	memcpy(&k32, key, 4);
	uint64_t k64 = (uint64_t)k32 | (uint64_t)k32 << 32, w;
	size_t i = 0;
	for (; i + 8 <= len; i += 8) {
		memcpy(&w, p + i, 8);
		w ^= k64;
		memcpy(p + i, &w, 8);
	}
	for (; i < len; i++)
		p[i] ^= key[i & 3];
}

/* One client frame (RFC 6455 5.2: FIN, opcode, MASK, length, masking key,
 * masked payload) around the payload at p, which has LWS_PRE bytes of room
 * before it, in one send().  1: sent (a short write's tail handed to lws,
 * which sends it before anything else); 0: nothing sent, the socket is
 * full; -1: error. */
static int ws_send_raw(struct sess *s, unsigned char *p, size_t len, int opcode)
{
	size_t hl = len < 126 ? 2 : len < 65536 ? 4 : 10;
	unsigned char *h = p - hl - 4;
	h[0] = (unsigned char)(0x80 | opcode);
	if (len < 126) {
		h[1] = (unsigned char)(0x80 | len);
	} else if (len < 65536) {
		h[1] = 0x80 | 126;
		h[2] = (unsigned char)(len >> 8);
		h[3] = (unsigned char)len;
	} else {
		h[1] = 0x80 | 127;
		for (int i = 0; i < 8; i++)
			h[2 + i] = (unsigned char)((uint64_t)len >> (56 - 8 * i));
	}
	uint32_t key = mask_key();
	memcpy(h + hl, &key, 4);
	ws_mask(p, len, h + hl);
	size_t total = hl + 4 + len;
	ssize_t n = send(lws_get_socket_fd(s->wsi), h, total, MSG_DONTWAIT | MSG_NOSIGNAL);
	if (n == (ssize_t)total) {
		g.raw_sent++;
		return 1;
	}
	if (n < 0) {
		if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
			return -1;
		g.raw_full++;
		return 0;
	}
	/* lws_issue_raw(): buffered in its buflist_out, POLLOUT until drained */
	g.raw_sent++;
	g.raw_short++;
	return lws_write(s->wsi, h + n, total - (size_t)n, LWS_WRITE_RAW) < 0 ? -1 : 1;
}

/* Sends the next message due (start, then phonemes due, then audio), with
 * lws_write() or, raw, with ws_send_raw().  1: sent (or an empty phonemes
 * message skipped); 0: nothing due, or the socket full (raw); -1: error.
 * The session's state moves on only when the message went. */
static int tx_next(struct sess *s, int64_t now, bool raw)
{
	unsigned char *p = g.tx + LWS_PRE;
	size_t cap = g.tx_cap - LWS_PRE, n;
	enum lws_write_protocol kind = LWS_WRITE_TEXT;
	enum { START, PHON, AUDIO } what;
	uint64_t k = 0;
	size_t pre = 0; /* --mux: the session's name, or its sid */
	if (opt.mux && !s->join_sent) {
		n = (size_t)snprintf((char *)p, cap, "{\"type\":\"join\",\"session\":\"load-%d\"}",
				     s->idx);
		if (lws_write(s->wsi, p, n, LWS_WRITE_TEXT) < (int)n)
			return -1;
		s->join_sent = true;
		return 1;
	}
	if (opt.mux) {
		pre = (size_t)snprintf((char *)p, cap, "{\"session\":\"load-%d\"", s->idx);
		p += pre;
		cap -= pre;
	}
	if (!s->start_sent) {
		what = START;
		n = (size_t)snprintf((char *)p, cap,
				     "{\"type\":\"start\",\"sample_rate\":%d,\"encoding\":\"s16le\","
				     "\"channels\":1,\"lookahead_ms\":%d,\"pacing\":\"realtime\"}",
				     RATE, opt.lookahead_ms);
	} else if (s->phon_sent < phon_due(s, now)) {
		what = PHON;
		n = phonemes_json((char *)p, cap, s->phon_sent);
		if (!n) { /* too large: skipped, as ever */
			s->phon_sent++;
			return 1;
		}
	} else if (opt.mux && !s->sid) {
		return 0; /* its audio waits for its number (joined) */
	} else {
		what = AUDIO;
		uint64_t due = samples_due(s, now);
		if (s->samples_sent >= due)
			return 0;
		uint64_t max = (uint64_t)(opt.mode == UPFRONT ? UPFRONT_MSG_S : MAX_CATCHUP_S) * RATE;
		k = due - s->samples_sent;
		if (k > max)
			k = max;
		/* the audio loop from samples_sent, in at most two pieces */
		size_t at = (size_t)(s->samples_sent % g.audio_n), done = 0;
		while (done < k) {
			size_t m = g.audio_n - at;
			if (m > k - done)
				m = (size_t)(k - done);
			memcpy(p + 2 * done, g.audio + at, 2 * m);
			done += m;
			at = 0;
		}
		n = (size_t)k * 2;
		kind = LWS_WRITE_BINARY;
		if (opt.mux) { /* 4 bytes of sid, little-endian, then the PCM */
			memmove(p - pre + 4, p, n);
			p -= pre;
			for (int b = 0; b < 4; b++)
				p[b] = (unsigned char)(s->sid >> (8 * b));
			n += 4;
			pre = 0;
		}
	}
	if (pre) { /* the text message joins the session's name */
		p[0] = ',';
		p -= pre;
		n += pre;
	}
	int r;
	if (raw)
		r = ws_send_raw(s, p, n, kind == LWS_WRITE_BINARY ? 2 : 1);
	else
		r = lws_write(s->wsi, p, n, kind) < (int)n ? -1 : 1;
	if (r <= 0)
		return r;
	if (now >= g.t_win && now < g.t_end)
		g.tx_msgs_win++;
	g.last_tx = now;
	if (what == START) {
		s->start_sent = true;
	} else if (what == PHON) {
		s->phon_sent++;
	} else {
		if (!s->first_audio)
			s->first_audio = now;
		s->samples_sent += k;
	}
	return 1;
}

/* What one turn may send at most (raw): start, phonemes and audio due
 * together, or upfront's messages until the socket is full. */
#define TX_BURST 64

/* Raw: every message due, while the socket takes them; then the writable
 * callback if more is due (socket full, or lws holding a tail). */
static int tx_burst(struct sess *s, int64_t now)
{
	for (int i = 0; i < TX_BURST && !lws_partial_buffered(s->wsi); i++) {
		int r = tx_next(s, now, true);
		if (r < 0)
			return -1;
		if (r == 0)
			break;
	}
	if (wants_tx(s, now_ns())) {
		s->write_req = true;
		lws_callback_on_writable(s->wsi);
	}
	return 0;
}

static int on_writable(struct sess *s)
{
	s->write_req = false;
	if (s->closed)
		return -1;
	int64_t now = now_ns();
	if (opt.send == SEND_DIRECT)
		return tx_burst(s, now);
	if (tx_next(s, now, false) < 0)
		return -1;
	if (wants_tx(s, now_ns())) {
		s->write_req = true;
		lws_callback_on_writable(s->wsi);
	}
	return 0;
}

/* ---- receiving ---- */

static void on_frame(struct sess *s, uint64_t seq, double t, int64_t arrival, int64_t wire)
{
	s->frames++;
	if (fabs(t - (double)seq / FPS) > 1e-5)
		s->bad_t++;
	bool in_win = arrival >= g.t_rec && arrival < g.t_end;
	if (g.dump && in_win)
		fprintf(g.dump, "%d %llu %lld %lld %lld\n", s->idx, (unsigned long long)seq,
			(long long)(arrival - g.t0), (long long)(wire ? wire - g.t0 : 0),
			(long long)(s->first_audio - g.t0));
	if (s->have_last) {
		if (seq <= s->last_seq) {
			s->bad_order++;
		} else if (in_win) {
			s->gaps_win += seq - s->last_seq - 1;
			double ms = (double)(arrival - s->last_arrival) / 1e6;
			if (fabs(ms - 1e3 / FPS) > 2.0)
				s->jitter_win++;
			push(&g.interval_ms, &g.n_int, &g.cap_int, (float)ms);
			if (wire && s->last_wire)
				push(&g.winterval_ms, &g.n_wint, &g.cap_wint,
				     (float)((double)(wire - s->last_wire) / 1e6));
		}
	}
	if (in_win && s->first_audio) {
		s->frames_win++;
		/* ideal send time of frame seq on this clock, relative to the first chunk */
		int64_t ideal = s->first_audio + (int64_t)llround(((double)seq / FPS + opt.lookahead_ms / 1e3) * NS);
		push(&g.latency_ms, &g.n_lat, &g.cap_lat, (float)((double)(arrival - ideal) / 1e6));
		if (wire) {
			push(&g.wlatency_ms, &g.n_wlat, &g.cap_wlat,
			     (float)((double)(wire - ideal) / 1e6));
			push(&g.cdelay_ms, &g.n_cdel, &g.cap_cdel, (float)((double)(arrival - wire) / 1e6));
		}
	}
	s->have_last = true;
	s->last_seq = seq;
	s->last_arrival = arrival;
	s->last_wire = wire;
}

static void on_message(struct sess *s, const char *m, size_t len, int64_t arrival, int64_t wire)
{
	static const char fr[] = "{\"type\":\"frame\",\"seq\":";
	if (len > sizeof fr - 1 && !memcmp(m, fr, sizeof fr - 1)) {
		char *e;
		uint64_t seq = strtoull(m + sizeof fr - 1, &e, 10);
		double t = -1;
		if (!strncmp(e, ",\"t\":", 5))
			t = strtod(e + 5, NULL);
		on_frame(s, seq, t, arrival, wire);
		return;
	}
	if (strstr(m, "\"type\":\"ready\"")) {
		if (!s->ready)
			g.ready++;
		s->ready = true;
		return;
	}
	if (strstr(m, "\"type\":\"error\""))
		s->errors++, g.errors++;
	if (opt.verbose || g.errors <= 5)
		fprintf(stderr, "loadgen: session %d: %.*s\n", s->idx, (int)(len > 300 ? 300 : len), m);
}

static void on_receive(struct sess *s, struct lws *wsi, const void *in, size_t len)
{
	int64_t arrival = now_ns();
	int fd = lws_get_socket_fd(wsi);
	int64_t wire = fd >= 0 && fd < RX_TS_FDS ? rx_ts[fd] : 0;
	bool first = lws_is_first_fragment(wsi), last = lws_is_final_fragment(wsi);
	if (lws_frame_is_binary(wsi))
		return;
	if (first && last && len < RX_MAX) {
		memcpy(s->rx, in, len);
		s->rx[len] = 0;
		on_message(s, s->rx, len, arrival, wire);
		return;
	}
	if (first) {
		s->rx_len = 0;
		s->rx_overflow = false;
	}
	if (s->rx_len + len >= RX_MAX)
		s->rx_overflow = true;
	if (!s->rx_overflow) {
		memcpy(s->rx + s->rx_len, in, len);
		s->rx_len += len;
	}
	if (last && !s->rx_overflow) {
		s->rx[s->rx_len] = 0;
		on_message(s, s->rx, s->rx_len, arrival, wire);
	}
}

/* --mux: a message of a link, for its sessions (their names are load-N). */
static void on_link_message(char *m, size_t len, int64_t arrival, int64_t wire)
{
	static const char key[] = "\"session\":\"load-";
	if (!strncmp(m, "{\"type\":\"frames\",", 17)) {
		for (char *p = strstr(m, key); p; p = strstr(p, key)) {
			int i = atoi(p + sizeof key - 1);
			char *q = strstr(p, "\"seq\":");
			if (!q || i < 0 || i >= opt.n)
				break;
			char *e;
			uint64_t seq = strtoull(q + 6, &e, 10);
			double t = !strncmp(e, ",\"t\":", 5) ? strtod(e + 5, NULL) : -1;
			on_frame(&g.s[i], seq, t, arrival, wire);
			p = e;
		}
		return;
	}
	char *p = strstr(m, key);
	if (!p) {
		fprintf(stderr, "loadgen: mux: %.*s\n", (int)(len > 300 ? 300 : len), m);
		return;
	}
	int i = atoi(p + sizeof key - 1);
	if (i < 0 || i >= opt.n)
		return;
	if (strstr(m, "\"type\":\"joined\"")) {
		char *q = strstr(m, "\"sid\":");
		g.s[i].sid = q ? (uint32_t)strtoul(q + 6, NULL, 10) : 0;
		struct link *l = g.s[i].link;
		if (l->by_slot && (g.s[i].sid & SID_SLOT_MASK) < (uint32_t)opt.n)
			l->by_slot[g.s[i].sid & SID_SLOT_MASK] = i;
		return;
	}
	on_message(&g.s[i], m, len, arrival, wire);
}

static uint32_t get_u32(const unsigned char *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* --binary: a batch of binary frames (docs/PROTOCOL.md): 'F', 1, u16 count,
 * then per frame u32 sid, u32 seq, f32 f0, f32 dB, u16 n, n x u16. */
static void on_link_binary(struct link *l, const unsigned char *m, size_t len, int64_t arrival,
			   int64_t wire)
{
	if (len < 4 || m[0] != 'F' || m[1] != 1)
		return;
	size_t count = (size_t)m[2] | (size_t)m[3] << 8, at = 4;
	for (size_t k = 0; k < count && at + 18 <= len; k++) {
		uint32_t sid = get_u32(m + at), seq = get_u32(m + at + 4);
		size_t n = (size_t)m[at + 16] | (size_t)m[at + 17] << 8;
		at += 18 + 2 * n;
		uint32_t slot = sid & SID_SLOT_MASK;
		int i = slot < (uint32_t)opt.n ? l->by_slot[slot] : -1;
		if (i >= 0 && g.s[i].sid == sid)
			on_frame(&g.s[i], seq, (double)seq / FPS, arrival, wire);
	}
}

static void on_link_receive(struct link *l, struct lws *wsi, const void *in, size_t len)
{
	int64_t arrival = now_ns();
	int fd = lws_get_socket_fd(wsi);
	int64_t wire = fd >= 0 && fd < RX_TS_FDS ? rx_ts[fd] : 0;
	if (lws_frame_is_binary(wsi) && !opt.binary)
		return;
	if (lws_is_first_fragment(wsi)) {
		l->rx_len = 0;
		l->rx_overflow = false;
	}
	if (l->rx_len + len >= LINK_RX_MAX)
		l->rx_overflow = true;
	if (!l->rx_overflow) {
		memcpy(l->rx + l->rx_len, in, len);
		l->rx_len += len;
	}
	if (lws_is_final_fragment(wsi) && !l->rx_overflow) {
		l->rx[l->rx_len] = 0;
		if (lws_frame_is_binary(wsi))
			on_link_binary(l, (const unsigned char *)l->rx, l->rx_len, arrival, wire);
		else
			on_link_message(l->rx, l->rx_len, arrival, wire);
	}
}

/* The sessions of link l (every opt.mux-th from its index). */
static void link_sessions(struct link *l, bool established, bool closed)
{
	for (int i = (int)(l - g.links); i < opt.n; i += opt.mux) {
		struct sess *s = &g.s[i];
		if (established && !s->established) {
			s->wsi = l->wsi;
			s->established = true;
			s->connecting = false;
			g.established++;
		}
		if (closed && !s->closed && s->established) {
			s->closed = true;
			g.closed++;
		}
		if (closed && !s->established && !s->failed) {
			s->failed = true;
			s->connecting = false;
			g.failed++;
		}
	}
}

static int link_callback(struct lws *wsi, enum lws_callback_reasons reason, void *user,
			 void *in, size_t len)
{
	struct link *l = user;
	switch (reason) {
	case LWS_CALLBACK_CLIENT_ESTABLISHED: {
		int one = 1, fd = lws_get_socket_fd(wsi);
		if (fd >= 0)
			setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one);
		l->established = true;
		l->connecting = false;
		link_sessions(l, true, false);
		break;
	}
	case LWS_CALLBACK_CLIENT_RECEIVE:
		on_link_receive(l, wsi, in, len);
		break;
	case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
		if (l && !l->failed) {
			l->failed = true;
			fprintf(stderr, "loadgen: mux connection error: %s\n", in ? (const char *)in : "?");
			link_sessions(l, false, true);
		}
		break;
	case LWS_CALLBACK_CLIENT_CLOSED:
		if (l && !l->closed) {
			l->closed = true;
			link_sessions(l, false, true);
		}
		break;
	default:
		break;
	}
	return 0;
}

/* ---- lws ---- */

static int callback(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
		    size_t len)
{
	struct sess *s = user;
	switch (reason) {
	case LWS_CALLBACK_CLIENT_ESTABLISHED: {
		int one = 1, fd = lws_get_socket_fd(wsi);
		if (fd >= 0)
			setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one);
		if (fd >= 0 && opt.sndbuf > 0)
			setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &opt.sndbuf, sizeof opt.sndbuf);
		s->established = true;
		s->connecting = false;
		g.established++;
		s->write_req = true;
		lws_callback_on_writable(wsi);
		break;
	}
	case LWS_CALLBACK_CLIENT_RECEIVE:
		on_receive(s, wsi, in, len);
		break;
	case LWS_CALLBACK_CLIENT_WRITEABLE:
		return on_writable(s);
	case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
		if (s && !s->failed) {
			s->failed = true;
			s->connecting = false;
			g.failed++;
			if (g.failed <= 5)
				fprintf(stderr, "loadgen: session %d: connection error: %s\n", s->idx,
					in ? (const char *)in : "?");
		}
		break;
	case LWS_CALLBACK_CLIENT_CLOSED:
		if (s && !s->closed) {
			s->closed = true;
			g.closed++;
			if (!atomic_load(&g.stop) && g.closed <= 5)
				fprintf(stderr, "loadgen: session %d: closed by the daemon\n", s->idx);
		}
		break;
	default:
		break;
	}
	return 0;
}

static const struct lws_protocols protocols[] = {
	{"loadgen", callback, 0, RX_MAX, 0, NULL, 0},
	{"loadgen-mux", link_callback, 0, 65536, 0, NULL, 0},
	{NULL, NULL, 0, 0, 0, NULL, 0},
};

static void connect_session(struct sess *s)
{
	struct lws_client_connect_info i;
	memset(&i, 0, sizeof i);
	i.context = g.ctx;
	i.address = opt.host;
	i.port = opt.port;
	i.path = s->path;
	i.host = opt.host;
	i.origin = opt.host;
	i.ietf_version_or_minus_one = -1;
	i.userdata = s;
	i.local_protocol_name = "loadgen";
	i.pwsi = &s->wsi;
	s->connecting = true;
	if (!lws_client_connect_via_info(&i) && !s->failed) {
		s->failed = true;
		s->connecting = false;
		g.failed++;
	}
}

static void connect_link(struct link *l)
{
	struct lws_client_connect_info i;
	memset(&i, 0, sizeof i);
	i.context = g.ctx;
	i.address = opt.host;
	i.port = opt.port;
	i.path = opt.binary ? "/v1/mux?frames=binary" : "/v1/mux";
	i.host = opt.host;
	i.origin = opt.host;
	i.ietf_version_or_minus_one = -1;
	i.userdata = l;
	i.local_protocol_name = "loadgen-mux";
	i.pwsi = &l->wsi;
	l->connecting = true;
	if (!lws_client_connect_via_info(&i) && !l->failed) {
		l->failed = true;
		link_sessions(l, false, true);
	}
}

static void finish(void);

/* Every millisecond: connect whoever is due, send (or wake) whoever has data
 * due.  A session with nothing due is skipped until next_due(). */
static void pump(lws_sorted_usec_list_t *sul)
{
	int64_t now = now_ns();
	for (int i = 0; i < opt.n; i++) {
		struct sess *s = &g.s[i];
		if (now < s->next_check)
			continue;
		if (opt.mux && !s->established && !s->failed) {
			struct link *l = s->link;
			if (!l->connecting && !l->established && !l->failed && now >= s->connect_at)
				connect_link(l);
			continue;
		}
		if (opt.mux) { /* one socket for many: never wait for its POLLOUT */
			if (now < s->connect_at) { /* it joins at its own time */
				s->next_check = s->connect_at;
				continue;
			}
			if (s->closed || !wants_tx(s, now)) {
				s->next_check = s->closed ? INT64_MAX : next_due(s);
				continue;
			}
			for (int k = 0; k < 8 && !lws_partial_buffered(s->wsi); k++)
				if (tx_next(s, now, false) <= 0)
					break;
			continue;
		}
		if (!s->connecting && !s->established && !s->failed) {
			if (now >= s->connect_at)
				connect_session(s);
			else
				s->next_check = s->connect_at;
			continue;
		}
		if (s->write_req || !s->established || s->closed)
			continue;
		if (!wants_tx(s, now)) {
			s->next_check = next_due(s);
			continue;
		}
		/* straight from here while the socket takes it (as the daemon
		 * writes its frames); else on POLLOUT */
		if (opt.send != SEND_WRITABLE && !lws_partial_buffered(s->wsi)) {
			int r = opt.send == SEND_DIRECT ? tx_burst(s, now) : on_writable(s);
			if (r < 0) /* counted when closed */
				lws_set_timeout(s->wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
		} else {
			s->write_req = true;
			lws_callback_on_writable(s->wsi);
		}
	}
	if (now >= g.t_end + NS / 2) {
		/* with libev, lws_service() does not return while there are
		 * watchers: finish from here */
		atomic_store(&g.stop, true);
		finish();
	}
	lws_sul_schedule(g.ctx, 0, sul, pump, 1000);
}

/* ---- the daemon: /proc, /metrics ---- */

struct proc_sample {
	bool ok;
	double cpu_s;   /* utime + stime */
	double sched_s; /* /proc/PID/schedstat: time on a CPU */
	long rss_kb, hwm_kb;
};

static struct proc_sample read_proc(int pid)
{
	struct proc_sample r = {0};
	if (pid <= 0)
		return r;
	char path[64], buf[4096];
	snprintf(path, sizeof path, "/proc/%d/stat", pid);
	FILE *f = fopen(path, "r");
	if (!f)
		return r;
	size_t n = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[n] = 0;
	char *p = strrchr(buf, ')');
	if (!p)
		return r;
	/* fields after the name: state (3) ... utime (14), stime (15) */
	unsigned long long ut = 0, st = 0;
	int field = 2;
	for (char *tok = strtok(p + 1, " "); tok; tok = strtok(NULL, " ")) {
		field++;
		if (field == 14)
			ut = strtoull(tok, NULL, 10);
		else if (field == 15) {
			st = strtoull(tok, NULL, 10);
			break;
		}
	}
	r.cpu_s = (double)(ut + st) / (double)sysconf(_SC_CLK_TCK);
	snprintf(path, sizeof path, "/proc/%d/schedstat", pid);
	if ((f = fopen(path, "r"))) {
		unsigned long long ns = 0;
		if (fscanf(f, "%llu", &ns) == 1)
			r.sched_s = (double)ns / 1e9;
		fclose(f);
	}
	snprintf(path, sizeof path, "/proc/%d/status", pid);
	if ((f = fopen(path, "r"))) {
		char line[256];
		while (fgets(line, sizeof line, f)) {
			if (!strncmp(line, "VmRSS:", 6))
				r.rss_kb = strtol(line + 6, NULL, 10);
			else if (!strncmp(line, "VmHWM:", 6))
				r.hwm_kb = strtol(line + 6, NULL, 10);
		}
		fclose(f);
	}
	r.ok = true;
	return r;
}

/* Busy time of each CPU (/proc/stat), to tell other processes' load. */
#define MAX_CPUS 64

struct cpu_sample {
	int n;
	double busy_s[MAX_CPUS];
};

static struct cpu_sample read_cpus(void)
{
	struct cpu_sample r = {0};
	FILE *f = fopen("/proc/stat", "r");
	if (!f)
		return r;
	char line[512];
	double tck = (double)sysconf(_SC_CLK_TCK);
	while (fgets(line, sizeof line, f) && r.n < MAX_CPUS) {
		unsigned long long v[8] = {0};
		int cpu;
		if (sscanf(line, "cpu%d %llu %llu %llu %llu %llu %llu %llu %llu", &cpu, &v[0], &v[1],
			   &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]) == 9 && cpu == r.n) {
			/* user nice system idle iowait irq softirq steal */
			r.busy_s[r.n++] = (double)(v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) / tck;
		}
	}
	fclose(f);
	return r;
}

struct metrics {
	bool ok;
	double sessions, clients, frames_sent, ticks, ticks_late, skipped, dropped;
	double tick_sum, tick_count, tick_max, rejected;
	char rejected_list[512];
};

static double metric_value(const char *body, const char *name)
{
	size_t n = strlen(name);
	for (const char *p = body; (p = strstr(p, name)); p += n) {
		if ((p == body || p[-1] == '\n') && p[n] == ' ')
			return strtod(p + n + 1, NULL);
	}
	return NAN;
}

static struct metrics fetch_metrics(void)
{
	struct metrics m = {0};
	int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return m;
	struct timeval tv = {.tv_sec = 3};
	setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
	struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons((uint16_t)opt.port)};
	inet_pton(AF_INET, opt.host, &a.sin_addr);
	static char body[65536];
	size_t n = 0;
	if (connect(fd, (struct sockaddr *)&a, sizeof a) == 0) {
		const char req[] = "GET /metrics HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n";
		if (write(fd, req, sizeof req - 1) == (ssize_t)(sizeof req - 1)) {
			ssize_t k;
			while (n < sizeof body - 1 && (k = read(fd, body + n, sizeof body - 1 - n)) > 0) {
				n += (size_t)k;
				body[n] = 0;
				/* lws keeps HTTP/1.1 alive: stop at the end of the body */
				char *h = strstr(body, "\r\n\r\n");
				char *cl = strcasestr(body, "content-length:");
				if (h && cl && cl < h && (size_t)(body + n - (h + 4)) >= strtoul(cl + 15, NULL, 10))
					break;
			}
		}
	}
	close(fd);
	body[n] = 0;
	if (!strstr(body, "visemed_ticks_total"))
		return m;
	m.ok = true;
	m.sessions = metric_value(body, "visemed_sessions");
	m.clients = metric_value(body, "visemed_clients");
	m.frames_sent = metric_value(body, "visemed_frames_sent_total");
	m.ticks = metric_value(body, "visemed_ticks_total");
	m.ticks_late = metric_value(body, "visemed_ticks_late_total");
	m.skipped = metric_value(body, "visemed_frames_skipped_total");
	m.dropped = metric_value(body, "visemed_frames_dropped_total");
	m.tick_sum = metric_value(body, "visemed_tick_duration_seconds_sum");
	m.tick_count = metric_value(body, "visemed_tick_duration_seconds_count");
	m.tick_max = metric_value(body, "visemed_tick_duration_seconds_max");
	size_t w = 0;
	for (const char *p = body; (p = strstr(p, "visemed_rejected_messages_total{reason=\"")); p++) {
		const char *r = p + 40, *q = strchr(r, '"');
		if (!q)
			break;
		double v = strtod(q + 2, NULL);
		m.rejected += v;
		if (v > 0 && w < sizeof m.rejected_list - 64)
			w += (size_t)snprintf(m.rejected_list + w, sizeof m.rejected_list - w, "%s%.*s=%g",
					      w ? "," : "", (int)(q - r), r, v);
	}
	return m;
}

/* ---- the sampler thread ---- */

static struct {
	struct proc_sample before, a, b;
	struct metrics m0, ma, mb;
	struct rusage ra, rb;
	struct cpu_sample cpa, cpb;
	struct mc_counters ca, cb;
	int64_t ta, tb, ca_at, cb_at;
	volatile struct mc_counters *mc;
} smp;

static void sleep_until(int64_t t)
{
	struct timespec ts = {.tv_sec = t / NS, .tv_nsec = t % NS};
	while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
		;
}

static void mc_snapshot(struct mc_counters *out)
{
	if (!smp.mc)
		return;
	__atomic_thread_fence(__ATOMIC_SEQ_CST);
	memcpy(out, (const void *)smp.mc, sizeof *out);
}

static void *sampler(void *arg)
{
	(void)arg;
	sleep_until(g.t_win);
	smp.ta = now_ns();
	smp.ma = fetch_metrics();
	smp.a = read_proc(opt.pid);
	getrusage(RUSAGE_SELF, &smp.ra);
	smp.cpa = read_cpus();
	/* the daemon has freed what the request took; then count */
	sleep_until(now_ns() + NS / 5);
	smp.ca_at = now_ns();
	mc_snapshot(&smp.ca);
	if (smp.mc && opt.trace > 0)
		smp.mc->trace_left = opt.trace;
	sleep_until(g.t_end);
	if (smp.mc)
		smp.mc->trace_left = 0;
	mc_snapshot(&smp.cb);
	smp.cb_at = now_ns();
	getrusage(RUSAGE_SELF, &smp.rb);
	smp.cpb = read_cpus();
	smp.b = read_proc(opt.pid);
	smp.mb = fetch_metrics();
	smp.tb = now_ns();
	return NULL;
}

/* ---- results ---- */

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return (x > y) - (x < y);
}

struct dist {
	double p50, p99, max, min;
	size_t n;
};

static struct dist dist_of(float *v, size_t n)
{
	struct dist d = {NAN, NAN, NAN, NAN, n};
	if (!n)
		return d;
	qsort(v, n, sizeof *v, cmp_float);
	d.min = v[0];
	d.p50 = v[(size_t)floor(0.50 * (double)(n - 1) + 0.5)];
	d.p99 = v[(size_t)floor(0.99 * (double)(n - 1) + 0.5)];
	d.max = v[n - 1];
	return d;
}

static double tv_s(struct timeval t)
{
	return (double)t.tv_sec + (double)t.tv_usec / 1e6;
}

static int report(void)
{
	double win_s = (double)(g.t_end - g.t_rec) / NS;
	double period_ms = 1e3 / FPS;
	float *dev = xcalloc(g.n_int, sizeof *dev);
	size_t over2 = 0;
	for (size_t i = 0; i < g.n_int; i++) {
		dev[i] = fabsf(g.interval_ms[i] - (float)period_ms);
		if (dev[i] > 2.0f)
			over2++;
	}
	struct dist di = dist_of(g.interval_ms, g.n_int);
	struct dist dd = dist_of(dev, g.n_int);
	struct dist dl = dist_of(g.latency_ms, g.n_lat);
	free(dev);
	float *wdev = xcalloc(g.n_wint, sizeof *wdev);
	size_t wover2 = 0;
	for (size_t i = 0; i < g.n_wint; i++) {
		wdev[i] = fabsf(g.winterval_ms[i] - (float)period_ms);
		if (wdev[i] > 2.0f)
			wover2++;
	}
	struct dist wi = dist_of(g.winterval_ms, g.n_wint);
	struct dist wd = dist_of(wdev, g.n_wint);
	struct dist wl = dist_of(g.wlatency_ms, g.n_wlat);
	struct dist cd = dist_of(g.cdelay_ms, g.n_cdel);
	free(wdev);

	uint64_t frames = 0, gaps = 0, bad_order = 0, bad_t = 0, max_gaps = 0;
	int with_gaps = 0, silent = 0, jit_sess = 0, jit_sess10 = 0;
	for (int i = 0; i < opt.n; i++) {
		struct sess *s = &g.s[i];
		frames += s->frames_win;
		gaps += s->gaps_win;
		bad_order += s->bad_order;
		bad_t += s->bad_t;
		if (s->gaps_win)
			with_gaps++;
		if (s->gaps_win > max_gaps)
			max_gaps = s->gaps_win;
		if (!s->frames_win)
			silent++;
		if (s->jitter_win)
			jit_sess++;
		if (s->jitter_win * 10 > s->frames_win)
			jit_sess10++;
	}
	double expected = win_s * FPS * opt.n;

	printf("loadgen %s: %d sessions (%s), window %.1f s after %.1f s stagger + %.1f s warm-up\n",
	       opt.label, opt.n, opt.mode == STREAM ? "stream" : "upfront", win_s, opt.stagger,
	       opt.warmup);
	printf("  connections: %d established, %d failed, %d closed early, %d ready, %d errors\n",
	       g.established, g.failed, g.closed, g.ready, g.errors);
	printf("  frames in window: %llu of %.0f expected (%.2f %%); %d sessions without frames\n",
	       (unsigned long long)frames, expected, 100.0 * (double)frames / expected, silent);
	printf("  seq gaps: %llu frames missing in %d sessions (max %llu in one); "
	       "out of order %llu, bad t %llu\n",
	       (unsigned long long)gaps, with_gaps, (unsigned long long)max_gaps,
	       (unsigned long long)bad_order, (unsigned long long)bad_t);
	printf("  interval ms:              p50 %7.3f  p99 %7.3f  max %7.3f  min %7.3f  (n %zu)\n",
	       di.p50, di.p99, di.max, di.min, di.n);
	printf("  |interval - 16.667| ms:   p50 %7.3f  p99 %7.3f  max %7.3f  (> 2 ms: %zu = %.4f %%)\n",
	       dd.p50, dd.p99, dd.max, over2, di.n ? 100.0 * (double)over2 / (double)di.n : 0.0);
	printf("  sessions with intervals > 2 ms off: %d (%d with more than 10 %% of theirs)\n",
	       jit_sess, jit_sess10);
	printf("  latency ms (vs ideal):    p50 %7.3f  p99 %7.3f  max %7.3f  min %7.3f\n", dl.p50,
	       dl.p99, dl.max, dl.min);
	printf("  wire (kernel rx timestamps, %.1f %% of frames):\n",
	       g.n_lat ? 100.0 * (double)g.n_wlat / (double)g.n_lat : 0.0);
	printf("    interval ms:            p50 %7.3f  p99 %7.3f  max %7.3f  min %7.3f\n", wi.p50,
	       wi.p99, wi.max, wi.min);
	printf("    |interval - 16.667| ms: p50 %7.3f  p99 %7.3f  max %7.3f  (> 2 ms: %zu = %.4f %%)\n",
	       wd.p50, wd.p99, wd.max, wover2,
	       wi.n ? 100.0 * (double)wover2 / (double)wi.n : 0.0);
	printf("    latency ms (vs ideal):  p50 %7.3f  p99 %7.3f  max %7.3f  min %7.3f\n", wl.p50,
	       wl.p99, wl.max, wl.min);
	printf("    client delay ms (callback - rx timestamp): p50 %.3f  p99 %.3f  max %.3f\n",
	       cd.p50, cd.p99, cd.max);
	double cwin = (double)(smp.tb - smp.ta) / NS;
	double client_cpu = tv_s(smp.rb.ru_utime) + tv_s(smp.rb.ru_stime) - tv_s(smp.ra.ru_utime) -
			    tv_s(smp.ra.ru_stime);
	printf("  client CPU: %.1f %% of one core; tx messages in window: %llu\n",
	       100.0 * client_cpu / cwin, (unsigned long long)g.tx_msgs_win);
	double busy_all = 0.0;
	char cpus[256] = "";
	size_t cw = 0;
	for (int i = 0; i < smp.cpa.n && i < smp.cpb.n; i++) {
		double b = 100.0 * (smp.cpb.busy_s[i] - smp.cpa.busy_s[i]) / cwin;
		busy_all += b;
		if (cw < sizeof cpus - 32)
			cw += (size_t)snprintf(cpus + cw, sizeof cpus - cw, "%scpu%d %.1f %%",
					       i ? ", " : "", i, b);
	}

	double dcpu = NAN, dsched = NAN, per_sess_kib = NAN;
	long rss_full = 0;
	if (smp.a.ok && smp.b.ok) {
		dcpu = 100.0 * (smp.b.cpu_s - smp.a.cpu_s) / cwin;
		dsched = 100.0 * (smp.b.sched_s - smp.a.sched_s) / cwin;
		rss_full = smp.b.rss_kb > smp.a.rss_kb ? smp.b.rss_kb : smp.a.rss_kb;
		per_sess_kib = (double)(rss_full - smp.before.rss_kb) / opt.n;
		printf("  daemon CPU: %.1f %% of one core (utime+stime), %.1f %% (schedstat)\n", dcpu,
		       dsched);
		printf("  machine: %s busy; other processes %.1f %% of one core\n", cpus,
		       busy_all - dsched - 100.0 * client_cpu / cwin);
		printf("  daemon VmRSS: %ld kB before, %ld kB at load (window start %ld, end %ld), "
		       "VmHWM %ld kB: %.1f KiB per session\n",
		       smp.before.rss_kb, rss_full, smp.a.rss_kb, smp.b.rss_kb, smp.b.hwm_kb,
		       per_sess_kib);
	}
	double d_late = NAN, d_skip = NAN, d_drop = NAN, d_ticks = NAN, tick_mean_us = NAN;
	if (smp.ma.ok && smp.mb.ok) {
		d_ticks = smp.mb.ticks - smp.ma.ticks;
		d_late = smp.mb.ticks_late - smp.ma.ticks_late;
		d_skip = smp.mb.skipped - smp.ma.skipped;
		d_drop = smp.mb.dropped - smp.ma.dropped;
		tick_mean_us = 1e6 * (smp.mb.tick_sum - smp.ma.tick_sum) /
			       (smp.mb.tick_count - smp.ma.tick_count);
		printf("  /metrics in window: ticks %.0f (%.1f /s), ticks_late %.0f, frames_skipped %.0f, "
		       "frames_dropped %.0f, frames_sent %.0f\n",
		       d_ticks, d_ticks / cwin, d_late, d_skip, d_drop,
		       smp.mb.frames_sent - smp.ma.frames_sent);
		printf("  /metrics tick duration: mean %.1f us in window; since start: sum %.3f s, "
		       "count %.0f, max %.3f ms\n",
		       tick_mean_us, smp.mb.tick_sum, smp.mb.tick_count, 1e3 * smp.mb.tick_max);
		printf("  /metrics totals at end: sessions %.0f, clients %.0f, ticks_late %.0f, "
		       "frames_skipped %.0f, frames_dropped %.0f, rejected %.0f (%s)\n",
		       smp.mb.sessions, smp.mb.clients, smp.mb.ticks_late, smp.mb.skipped,
		       smp.mb.dropped, smp.mb.rejected, smp.mb.rejected_list[0] ? smp.mb.rejected_list : "-");
	} else {
		printf("  /metrics: fetch failed\n");
	}
	double allocs = NAN, per_tick = NAN, mwin = NAN;
	if (smp.mc) {
		mwin = (double)(smp.cb_at - smp.ca_at) / NS;
		allocs = (double)(smp.cb.malloc_calls - smp.ca.malloc_calls) +
			 (double)(smp.cb.calloc_calls - smp.ca.calloc_calls) +
			 (double)(smp.cb.realloc_calls - smp.ca.realloc_calls) +
			 (double)(smp.cb.memalign_calls - smp.ca.memalign_calls);
		per_tick = allocs / (mwin * TICK_HZ);
		printf("  daemon allocations in %.2f s (~%.0f ticks): %.0f (malloc %llu, calloc %llu, "
		       "realloc %llu, memalign %llu; free %llu; %llu bytes): %.4f per tick\n",
		       mwin, mwin * TICK_HZ, allocs,
		       (unsigned long long)(smp.cb.malloc_calls - smp.ca.malloc_calls),
		       (unsigned long long)(smp.cb.calloc_calls - smp.ca.calloc_calls),
		       (unsigned long long)(smp.cb.realloc_calls - smp.ca.realloc_calls),
		       (unsigned long long)(smp.cb.memalign_calls - smp.ca.memalign_calls),
		       (unsigned long long)(smp.cb.free_calls - smp.ca.free_calls),
		       (unsigned long long)(smp.cb.bytes - smp.ca.bytes), per_tick);
	}
	bool ok_jitter = dd.p99 <= 2.0, ok_ticks = d_late == 0 && d_skip == 0;
	printf("  targets: p99 |interval - 16.667 ms| <= 2 ms: %s; no skipped ticks: %s\n",
	       ok_jitter ? "met" : "MISSED", ok_ticks ? "met" : "MISSED");

	printf("RESULT label=%s n=%d mode=%s win_s=%.2f established=%d failed=%d closed=%d "
	       "errors=%d frames=%llu expected=%.0f gaps=%llu gap_sessions=%d max_gaps=%llu "
	       "int_p50=%.3f int_p99=%.3f int_max=%.3f int_min=%.3f dev_p50=%.3f dev_p99=%.3f "
	       "dev_max=%.3f over2=%zu lat_p50=%.3f lat_p99=%.3f lat_max=%.3f lat_min=%.3f "
	       "client_cpu=%.1f daemon_cpu=%.1f daemon_sched=%.1f rss_before_kb=%ld rss_load_kb=%ld "
	       "kib_per_session=%.1f ticks=%.0f ticks_late=%.0f skipped=%.0f dropped=%.0f "
	       "tick_mean_us=%.1f tick_max_ms=%.3f rejected=%.0f allocs=%.0f alloc_win_s=%.2f "
	       "allocs_per_tick=%.4f tx_in_window=%llu jitter_sessions=%d jitter10_sessions=%d "
	       "other_cpu=%.1f wint_p50=%.3f wint_p99=%.3f wint_max=%.3f wdev_p50=%.3f wdev_p99=%.3f "
	       "wdev_max=%.3f wover2=%zu wlat_p50=%.3f wlat_p99=%.3f wlat_max=%.3f cdelay_p50=%.3f "
	       "cdelay_p99=%.3f cdelay_max=%.3f\n",
	       opt.label[0] ? opt.label : "-", opt.n, opt.mode == STREAM ? "stream" : "upfront",
	       win_s, g.established, g.failed, g.closed, g.errors, (unsigned long long)frames,
	       expected, (unsigned long long)gaps, with_gaps, (unsigned long long)max_gaps, di.p50,
	       di.p99, di.max, di.min, dd.p50, dd.p99, dd.max, over2, dl.p50, dl.p99, dl.max, dl.min,
	       100.0 * client_cpu / cwin, dcpu, dsched, smp.before.rss_kb, rss_full, per_sess_kib,
	       d_ticks, d_late, d_skip, d_drop, tick_mean_us, smp.mb.ok ? 1e3 * smp.mb.tick_max : NAN,
	       smp.mb.ok ? smp.mb.rejected : NAN, allocs, mwin, per_tick,
	       (unsigned long long)g.tx_msgs_win, jit_sess, jit_sess10,
	       busy_all - dsched - 100.0 * client_cpu / cwin, wi.p50, wi.p99, wi.max, wd.p50, wd.p99,
	       wd.max, wover2, wl.p50, wl.p99, wl.max, cd.p50, cd.p99, cd.max);
	return g.established == opt.n && !g.failed ? 0 : 2;
}

/* ---- main ---- */

static const char usage[] =
	"usage: loadgen --port P [options]\n"
	"  -n N                 sessions (default 100)\n"
	"  --host A             daemon address (default 127.0.0.1)\n"
	"  --port P             daemon port\n"
	"  --port-file FILE     read the port from FILE (visemed serve --port-file)\n"
	"  --pid PID            the daemon's pid: CPU and memory from /proc\n"
	"  --mode M             stream (default) or upfront\n"
	"  --duration S         measured window (default 20)\n"
	"  --warmup S           after the last session started (default 5)\n"
	"  --stagger S          sessions start over S seconds (default 2)\n"
	"  --utterance S        upfront: seconds of audio and phonemes sent (default 25)\n"
	"  --chunk-ms MS        stream: audio message every MS ms (default 20)\n"
	"  --lookahead-ms MS    start's lookahead_ms (default 120)\n"
	"  --malloc-file FILE   counters of bench/malloc_count.c in the daemon\n"
	"  --trace K            with --malloc-file: backtraces of the first K\n"
	"                       allocations in the window (on the daemon's stderr)\n"
	"  --evlib ev|poll      event loop: libev with epoll (default), or lws's\n"
	"                       poll(), which costs O(N) per wakeup\n"
	"  --send direct|writable|direct-lws  how start, audio and phonemes are\n"
	"                       written: direct (default): framed here and sent with\n"
	"                       one send() from the 1 ms pump while the socket takes\n"
	"                       them (else on POLLOUT); writable: lws_write() from\n"
	"                       lws's writable callback (an epoll_ctl pair and a\n"
	"                       /dev/urandom read each); direct-lws: lws_write()\n"
	"                       from the pump\n"
	"  --mux M              the sessions over M /v1/mux connections (session i on\n"
	"                       connection i %% M), each joining its session at its\n"
	"                       time of the stagger\n"
	"  --binary             with --mux: frames in binary (/v1/mux?frames=binary)\n"
	"  --sndbuf BYTES       SO_SNDBUF of each connection (default: the kernel's);\n"
	"                       small values exercise short writes and full sockets\n"
	"  --collect-ms MS      with libev: after each wake-up, wait MS ms and take\n"
	"                       every socket event that came meanwhile at once\n"
	"                       (ev_set_io_collect_interval), as a client that reads\n"
	"                       its sockets once per loop turn does; the daemon's\n"
	"                       sends then rarely have to wake this process (on\n"
	"                       loopback that wake-up is paid by the sender).\n"
	"                       Default 0: woken by every frame\n"
	"  --label TEXT         label of the RESULT line\n"
	"  --dump FILE          every frame of the window: session seq arrival_ns\n"
	"                       first_audio_ns (ns from the start of the run)\n"
	"  -v                   print every non-frame message\n";

static int parse_args(int argc, char **argv)
{
	static const struct option opts[] = {
		{"host", required_argument, NULL, 'H'},
		{"port", required_argument, NULL, 'p'},
		{"port-file", required_argument, NULL, 'P'},
		{"pid", required_argument, NULL, 'i'},
		{"mode", required_argument, NULL, 'm'},
		{"duration", required_argument, NULL, 'd'},
		{"warmup", required_argument, NULL, 'w'},
		{"stagger", required_argument, NULL, 's'},
		{"utterance", required_argument, NULL, 'u'},
		{"chunk-ms", required_argument, NULL, 'c'},
		{"lookahead-ms", required_argument, NULL, 'l'},
		{"malloc-file", required_argument, NULL, 'M'},
		{"trace", required_argument, NULL, 'T'},
		{"evlib", required_argument, NULL, 'e'},
		{"send", required_argument, NULL, 'S'},
		{"sndbuf", required_argument, NULL, 'B'},
		{"mux", required_argument, NULL, 'X'},
		{"binary", no_argument, NULL, 'Y'},
		{"collect-ms", required_argument, NULL, 'C'},
		{"label", required_argument, NULL, 'L'},
		{"dump", required_argument, NULL, 'D'},
		{"help", no_argument, NULL, 'h'},
		{NULL, 0, NULL, 0},
	};
	int c;
	while ((c = getopt_long(argc, argv, "n:vh", opts, NULL)) != -1) {
		switch (c) {
		case 'n':
			opt.n = atoi(optarg);
			break;
		case 'H':
			opt.host = optarg;
			break;
		case 'p':
			opt.port = atoi(optarg);
			break;
		case 'P': {
			FILE *f = fopen(optarg, "r");
			if (!f || fscanf(f, "%d", &opt.port) != 1) {
				fprintf(stderr, "loadgen: cannot read a port from %s\n", optarg);
				return -1;
			}
			fclose(f);
			break;
		}
		case 'i':
			opt.pid = atoi(optarg);
			break;
		case 'm':
			if (!strcmp(optarg, "stream"))
				opt.mode = STREAM;
			else if (!strcmp(optarg, "upfront"))
				opt.mode = UPFRONT;
			else
				return -1;
			break;
		case 'd':
			opt.duration = atof(optarg);
			break;
		case 'w':
			opt.warmup = atof(optarg);
			break;
		case 's':
			opt.stagger = atof(optarg);
			break;
		case 'u':
			opt.utterance = atof(optarg);
			break;
		case 'c':
			opt.chunk_ms = atoi(optarg);
			break;
		case 'l':
			opt.lookahead_ms = atoi(optarg);
			break;
		case 'M':
			opt.malloc_file = optarg;
			break;
		case 'T':
			opt.trace = atoi(optarg);
			break;
		case 'e':
			opt.evlib_ev = !strcmp(optarg, "ev");
			break;
		case 'S':
			if (!strcmp(optarg, "direct"))
				opt.send = SEND_DIRECT;
			else if (!strcmp(optarg, "writable"))
				opt.send = SEND_WRITABLE;
			else if (!strcmp(optarg, "direct-lws"))
				opt.send = SEND_DIRECT_LWS;
			else
				return -1;
			break;
		case 'B':
			opt.sndbuf = atoi(optarg);
			break;
		case 'X':
			opt.mux = atoi(optarg);
			break;
		case 'Y':
			opt.binary = true;
			break;
		case 'C':
			opt.collect_ms = atof(optarg);
			break;
		case 'L':
			opt.label = optarg;
			break;
		case 'D':
			opt.dump = optarg;
			break;
		case 'v':
			opt.verbose = true;
			break;
		default:
			return -1;
		}
	}
	if (opt.port <= 0 || opt.n < 1 || opt.chunk_ms < 1 || opt.duration <= 0 ||
	    opt.utterance < 1 || opt.utterance > 30)
		return -1;
	return 0;
}

int main(int argc, char **argv)
{
	if (parse_args(argc, argv) < 0) {
		fputs(usage, stderr);
		return 1;
	}
	signal(SIGPIPE, SIG_IGN);
	struct rlimit rl;
	if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < (rlim_t)opt.n + 64) {
		rl.rlim_cur = rl.rlim_max;
		setrlimit(RLIMIT_NOFILE, &rl);
		getrlimit(RLIMIT_NOFILE, &rl);
		if (rl.rlim_cur < (rlim_t)opt.n + 64)
			fprintf(stderr, "loadgen: warning: only %llu file descriptors (ulimit -n)\n",
				(unsigned long long)rl.rlim_cur);
	}
	if (opt.malloc_file) {
		int fd = open(opt.malloc_file, O_RDWR | O_CLOEXEC);
		void *m = fd >= 0 ? mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0)
				  : MAP_FAILED;
		if (fd >= 0)
			close(fd);
		if (m == MAP_FAILED || ((struct mc_counters *)m)->magic != MC_MAGIC) {
			fprintf(stderr, "loadgen: %s holds no malloc_count counters\n", opt.malloc_file);
			return 1;
		}
		smp.mc = m;
	}

	double total_s = opt.stagger + opt.warmup + opt.duration + 2.0;
	if (opt.mode == UPFRONT && opt.stagger + opt.warmup + 0.7 + opt.duration > opt.utterance)
		fprintf(stderr, "loadgen: note: the window extends past the end of the audio "
				"(%.1f s utterance)\n", opt.utterance);
	mask_rng_seed();
	make_audio();
	make_phonemes(opt.mode == UPFRONT ? opt.utterance : total_s + 2.0);
	/* a whole second of audio, or the largest phoneme message */
	g.tx_cap = LWS_PRE + (size_t)RATE * 2 * (MAX_CATCHUP_S > UPFRONT_MSG_S ? MAX_CATCHUP_S : UPFRONT_MSG_S) + 65536;
	g.tx = xcalloc(g.tx_cap, 1);
	g.s = xcalloc((size_t)opt.n, sizeof *g.s);
	if (opt.mux) {
		g.links = xcalloc((size_t)opt.mux, sizeof *g.links);
		for (int i = 0; i < opt.mux; i++) {
			g.links[i].rx = xcalloc(LINK_RX_MAX + 1, 1);
			g.links[i].by_slot = xcalloc((size_t)opt.n, sizeof(int));
			for (int k = 0; k < opt.n; k++)
				g.links[i].by_slot[k] = -1;
		}
		for (int i = 0; i < opt.n; i++)
			g.s[i].link = &g.links[i % opt.mux];
	}
	if (opt.dump && !(g.dump = fopen(opt.dump, "w"))) {
		fprintf(stderr, "loadgen: cannot write %s\n", opt.dump);
		return 1;
	}

	lws_set_log_level(LLL_ERR | LLL_WARN, NULL);
	struct lws_context_creation_info info;
	memset(&info, 0, sizeof info);
	info.port = CONTEXT_PORT_NO_LISTEN;
	info.protocols = protocols;
	info.gid = -1;
	info.uid = -1;
	info.timeout_secs = 20;
	info.options = opt.evlib_ev ? LWS_SERVER_OPTION_LIBEV : 0;
#ifdef VM_HAVE_LIBEV
	/* libev's loop is ours when events are to be collected */
	struct ev_loop *loop = NULL;
	void *foreign[1];
	if (opt.evlib_ev && opt.collect_ms > 0) {
		loop = ev_loop_new(EVFLAG_AUTO | EVFLAG_NOSIGMASK);
		if (!loop) {
			fprintf(stderr, "loadgen: ev_loop_new failed\n");
			return 1;
		}
		ev_set_io_collect_interval(loop, opt.collect_ms / 1e3);
		foreign[0] = loop;
		info.foreign_loops = foreign;
	}
#else
	if (opt.collect_ms > 0) {
		fprintf(stderr, "loadgen: --collect-ms needs a build with libev\n");
		return 2;
	}
#endif
	g.ctx = lws_create_context(&info);
	if (!g.ctx) {
		fprintf(stderr, "loadgen: lws_create_context failed\n");
		return 1;
	}

	int64_t m1 = now_ns(), r = real_ns(), m2 = now_ns();
	real_minus_mono = r - (m1 + m2) / 2;
	smp.before = read_proc(opt.pid);
	smp.m0 = fetch_metrics();
	if (!smp.m0.ok)
		fprintf(stderr, "loadgen: warning: no /metrics from %s:%d\n", opt.host, opt.port);
	g.t0 = now_ns() + NS / 10;
	for (int i = 0; i < opt.n; i++) {
		struct sess *s = &g.s[i];
		s->idx = i;
		snprintf(s->path, sizeof s->path, "/v1/sessions/load-%d", i);
		s->connect_at = g.t0 + (int64_t)(opt.stagger * NS * i / opt.n);
	}
	g.t_win = g.t0 + (int64_t)((opt.stagger + opt.warmup) * NS);
	g.t_rec = g.t_win + NS / 2;
	g.t_end = g.t_rec + (int64_t)(opt.duration * NS);

	if (pthread_create(&g.sampler, NULL, sampler, NULL)) {
		fprintf(stderr, "loadgen: cannot start the sampler thread\n");
		return 1;
	}
	lws_sul_schedule(g.ctx, 0, &g.pump_sul, pump, 1000);
#ifdef VM_HAVE_LIBEV
	if (loop)
		ev_run(loop, 0); /* finish() (from the pump) exits */
#endif
	while (!atomic_load(&g.stop))
		if (lws_service(g.ctx, 0) < 0)
			break;
	finish();
	return 1;
}

/* Reports and exits; the daemon sees the connections close. */
static void finish(void)
{
	pthread_join(g.sampler, NULL);
	if (g.dump)
		fclose(g.dump);
	int rc = report();
	if (opt.send == SEND_DIRECT)
		fprintf(stderr, "loadgen: direct: %llu frames sent, %llu short writes finished by lws, "
				"%llu times the socket was full\n", (unsigned long long)g.raw_sent,
			(unsigned long long)g.raw_short, (unsigned long long)g.raw_full);
	fflush(stdout);
	fflush(stderr);
	_exit(rc);
}
