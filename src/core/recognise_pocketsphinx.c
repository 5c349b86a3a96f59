/* The phone recogniser on PocketSphinx (Debian's 0.8+5prealpha): the
 * allphone search with context-independent phones over the phone language
 * model of pocketsphinx-en-us, fed 16 kHz audio (8-48 kHz is resampled
 * here), decided incrementally.
 *
 * Determinism.  The caller's audio is cut into blocks of our own, 20 ms at
 * its rate; each block is resampled, everything the resampler has made is
 * decoded, and then the recogniser decides.  So the decoder sees the same
 * calls and the decisions fall at the same audio positions however the
 * caller cut the audio.  Deciding reads the partial segmentation of the
 * running utterance (ps_seg_iter: a Viterbi backtrace from the best state
 * of the last frame; it works mid-utterance in 5prealpha) and makes final
 * every segment that ends delay_s behind the audio edge: it is queued, in
 * time order, and never taken back.  known_s is that edge.
 *
 * Finality.  A segment the search has not finished yet (the last one) is
 * never final.  When the search moves a boundary back past where the
 * previous block's limit was, the segment would be final more than one
 * block after delay_s: its end is held at that limit instead (the next
 * segment starts there), so that known_s - end_s <= delay_s + 20 ms always.
 *
 * Long streams.  The decoder's history and each backtrace grow with the
 * utterance (without restarts: 0.039 x real time in the first 90 s of a
 * stream, 0.21 after 10 minutes), so the utterance is restarted: in a
 * pause that the search has settled on, or after MAX_UTT_S at the last
 * settled phone boundary.  The audio from the restart point on is decoded
 * again by the new utterance, so the cut lies in silence (or between
 * phones) rather than at the edge, and media time stays continuous.  Where
 * to restart is read from the segmentation alone, never from delay_s or the
 * caller, so it is the same for every chunking and every delay.
 *
 * 5prealpha quirks handled here:
 *   - ps_seg_frames() adds acmod's stream offset, which the front end's
 *     voice-activity bookkeeping sets wrong from the second utterance of a
 *     stream on (the previous utterances' frames less the VAD's pre-speech
 *     frames: segments of a second utterance start at frame 729 instead of
 *     0): each utterance starts its own stream (ps_start_stream), which
 *     makes the offset 0 (and restarts the noise estimate, at no measured
 *     cost: re-using the decoder's stream with the offset taken off gave the
 *     same figures);
 *   - -remove_silence (default yes) drops the frames its VAD calls silence,
 *     so frame indices would no longer be time: off;
 *   - the first history entry of an utterance never appears in the
 *     backtrace (its successor starts at frame 0 instead): harmless;
 *   - the segment list of the last backtrace is never freed by ps_free()
 *     (fixed upstream in 2018): an empty utterance before it empties the
 *     list, and the recogniser leaks nothing (LeakSanitizer, with no
 *     suppression).
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <pocketsphinx.h>

#include "recognise_backend.h"

#define MODEL_DIR "/usr/share/pocketsphinx/model/en-us/en-us"
#define PHONE_LM "/usr/share/pocketsphinx/model/en-us/en-us-phone.lm.bin"
#define INSTALL_HINT "apt-get install pocketsphinx-en-us"

#define RATE 16000	/* the model's rate */
#define FRAME 160	/* samples per frame at RATE (-frate 100) */
#define BLOCK 320	/* the audio a restart decodes again, per call */
#define IN_BLOCK_S 0.02 /* decisions every 20 ms of the caller's audio */
/* A frame's window (410 samples, -wlen 0.025625) starts FRAME * i; its
 * centre is 205 samples in, so the boundary between frames i - 1 and i lies
 * 125 samples past FRAME * i.  Measured on espeak-ng speech: +1.6 points of
 * frame-class agreement against no offset. */
#define CENTRE_OFFSET 125
/* The shortest phone the search makes: three states, a frame each. */
#define MIN_PIECE (3 * FRAME)

/* Utterance restarts (measured in bench/bench_recognise.c): */
#define GUARD_S 0.25   /* a restart point lies this far behind the decoder's edge */
#define PAUSE_S 0.15   /* a pause at least this long (before the guard) ... */
#define MIN_UTT_S 2.0  /* ... in an utterance at least this long restarts it */
#define MAX_UTT_S 10.0 /* longer utterances restart at a phone boundary */

struct seg {
	char sym[8];
	int64_t s, e; /* RATE samples from the stream's start */
};

struct allphone {
	struct vm_recogniser_config cfg;
	ps_decoder_t *ps;
	/* The cepstral mean as ps_init() leaves it, put back by reset so that
	 * a reset recogniser decodes as a new one. */
	cmn_t *cmn;
	mfcc_t *cmn_mean0, *cmn_sum0;
	int32 cmn_nframe0;
	cmn_type_t cmn_type0;

	/* caller's rate -> RATE */
	struct resampler *rs; /* NULL at RATE */
	float *in, *out;
	size_t in_n, in_block, out_cap;
	uint64_t in_total; /* caller's samples taken in whole blocks */
	uint64_t pushed;   /* caller's samples pushed */

	/* The running utterance: its RATE audio from its start u0 on, of
	 * which `fed` samples went to the decoder. */
	int16_t *utt;
	size_t utt_n, utt_cap, fed;
	int64_t u0;
	int64_t done; /* end of the last final phoneme */

	/* The segmentation after the last decoder block, and in front of it
	 * what the previous utterance left not final before the restart. */
	struct seg *seg, *carry;
	size_t seg_n, seg_cap, carry_n, carry_cap;

	struct vm_recognised *q; /* final phonemes not taken yet */
	size_t q_head, q_n, q_cap;

	bool in_utt, finished;
	/* At the end: the stream's last RATE sample, and its end in the
	 * caller's samples, which the last phoneme ends at exactly. */
	int64_t end16;
	double end_s;
};

/* ---- resampling to RATE ----
 *
 * A windowed-sinc interpolator of our own rather than libsoxr: soxr filters
 * in FFT blocks, and its output trails the input by up to 115 ms at 8 kHz
 * and 36 ms at 48 kHz (HQ; 13 and 4 ms at LQ with 256-point blocks).  The
 * recogniser decides at the input's edge, so every millisecond the decoder
 * trails it is lookahead lost.  With the same decoder, the phonemes
 * unchanged at a 0.15 s delay at 8 / 48 kHz: soxr HQ 30 / 78 %, soxr LQ with
 * 256-point blocks 79 / 89 %, this kernel 84 / 88 % (and 16 kHz audio
 * without resampling 91 %).  Here output sample k (input time k * step) is
 * made as soon as the input reaches k * step + half: 1.1 ms at 22.05-48 kHz,
 * 2.2 ms at 8 kHz.  Each output sample is a function of the input samples
 * alone, whatever the blocks.  Flat to 6 kHz, -0.6 dB at 6.8 kHz (the top
 * of the model's filter bank), below -70 dB from 8.5 kHz. */
#define RS_ZEROS 16    /* zero crossings of the kernel each side */
#define RS_PHASES 256  /* table entries per zero crossing */
#define RS_CUTOFF 0.92 /* of the lower rate's Nyquist frequency */
#define RS_BETA 7.0    /* Kaiser window: sidelobes near -70 dB */

struct resampler {
	double step; /* input samples per output sample */
	double fc;   /* cutoff, as a fraction of the input's Nyquist frequency */
	double half; /* the kernel's half width, input samples */
	float tab[RS_ZEROS * RS_PHASES + 2];
	float *x; /* input samples x0 ... x0 + xn - 1 */
	size_t xn, xcap;
	int64_t x0;
	uint64_t k; /* next output sample */
};

static double bessel_i0(double x)
{
	double sum = 1.0, term = 1.0, q = x * x / 4.0;
	for (int k = 1; k < 200 && term > sum * 1e-17; k++) {
		term *= q / ((double)k * k);
		sum += term;
	}
	return sum;
}

static struct resampler *rs_new(double rate, size_t block)
{
	struct resampler *z = calloc(1, sizeof *z);
	if (!z)
		return NULL;
	z->step = rate / RATE;
	z->fc = RS_CUTOFF * (rate > RATE ? RATE / rate : 1.0);
	z->half = RS_ZEROS / z->fc;
	for (size_t i = 0; i < sizeof z->tab / sizeof *z->tab; i++) {
		double u = (double)i / RS_PHASES, v = u / RS_ZEROS;
		double sinc = u == 0 ? 1.0 : sin(M_PI * u) / (M_PI * u);
		double w = v < 1 ? bessel_i0(RS_BETA * sqrt(1 - v * v)) / bessel_i0(RS_BETA) : 0;
		z->tab[i] = (float)(sinc * w);
	}
	z->xcap = block + (size_t)(2 * z->half) + 8;
	if (!(z->x = malloc(z->xcap * sizeof *z->x))) {
		free(z);
		return NULL;
	}
	return z;
}

static void rs_free(struct resampler *z)
{
	if (z)
		free(z->x);
	free(z);
}

static void rs_clear(struct resampler *z)
{
	z->xn = 0;
	z->x0 = 0;
	z->k = 0;
}

/* Output sample k; input outside what is kept is 0 (before the stream and,
 * at its end, after it). */
static float rs_one(const struct resampler *z, uint64_t k)
{
	double t = (double)k * z->step, acc = 0;
	int64_t lo = (int64_t)ceil(t - z->half), hi = (int64_t)floor(t + z->half);
	if (lo < z->x0)
		lo = z->x0;
	if (hi >= z->x0 + (int64_t)z->xn)
		hi = z->x0 + (int64_t)z->xn - 1;
	for (int64_t n = lo; n <= hi; n++) {
		double u = fabs(t - (double)n) * z->fc * RS_PHASES;
		size_t i = (size_t)u;
		if (i >= RS_ZEROS * RS_PHASES)
			continue;
		double f = u - (double)i;
		acc += z->x[n - z->x0] * (z->tab[i] + f * (z->tab[i + 1] - z->tab[i]));
	}
	return (float)(acc * z->fc);
}

/* Takes n input samples and writes to out the output samples they complete
 * (all up to the input's end, when `end`); returns their count. */
static size_t rs_run(struct resampler *z, const float *x, size_t n, bool end, float *out,
		     size_t cap)
{
	/* Keep what the next output sample still needs, then append. */
	int64_t need = (int64_t)ceil((double)z->k * z->step - z->half);
	if (need > z->x0) {
		size_t drop = (size_t)(need - z->x0) < z->xn ? (size_t)(need - z->x0) : z->xn;
		memmove(z->x, z->x + drop, (z->xn - drop) * sizeof *z->x);
		z->xn -= drop;
		z->x0 += (int64_t)drop;
	}
	if (n)
		memcpy(z->x + z->xn, x, n * sizeof *x);
	z->xn += n;
	int64_t have = z->x0 + (int64_t)z->xn;
	size_t m = 0;
	while (m < cap) {
		double t = (double)z->k * z->step;
		if (end ? t >= (double)have : floor(t + z->half) >= (double)have)
			break;
		out[m++] = rs_one(z, z->k++);
	}
	return m;
}

__attribute__((format(printf, 3, 4))) static void say(char *why, size_t why_len, const char *fmt,
						      ...)
{
	if (!why || !why_len)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(why, why_len, fmt, ap);
	va_end(ap);
}

/* The model's files, named before PocketSphinx tries them: it would say
 * nothing useful (its log goes to /dev/null).  model_dir is the acoustic
 * model's folder (mdef, means ...) or, as visemed/recognise.h names
 * Debian's, the package's folder that holds it as en-us/; the folder found
 * goes to dir[]. */
static int find_model(const char *model_dir, const char *lm, char dir[4096], char *why,
		      size_t why_len)
{
	char path[4096 + 16];
	if (strlen(model_dir) >= 4000) {
		say(why, why_len, "model folder %.100s...: path too long", model_dir);
		return -EINVAL;
	}
	snprintf(dir, 4096, "%s", model_dir);
	snprintf(path, sizeof path, "%s/mdef", dir);
	if (access(path, R_OK) != 0) {
		snprintf(path, sizeof path, "%s/en-us/mdef", model_dir);
		if (access(path, R_OK) != 0) {
			say(why, why_len, "acoustic model %s is missing (%s)", model_dir,
			    INSTALL_HINT);
			return -ENOENT;
		}
		snprintf(dir, 4096, "%s/en-us", model_dir);
	}
	if (access(lm, R_OK) != 0) {
		say(why, why_len, "phone language model %s is missing (%s)", lm, INSTALL_HINT);
		return -ENOENT;
	}
	return 0;
}

static ps_decoder_t *make_decoder(const char *dir, const char *lm)
{
	/* Measured with bench/bench_recognise.c on 13 espeak-ng utterances at
	 * 8, 16, 22.05 and 48 kHz: beams of 1e-8 agree with espeak-ng's
	 * phonemes as well as 1e-10 to 1e-15 do (frame classes within 0.3
	 * points), cost 0.036 instead of 0.043 x real time and settle sooner
	 * (unchanged at a 0.15 s delay: +1.7 to 2 points); lw 0.7 settles
	 * sooner than 1.0 (+1.1 to 1.4 points) for the same agreement (within
	 * 0.5), 1.5 and 2 are worse on both, and from lw 3 on the search loses
	 * every path but silence within seconds.  The front end's noise
	 * removal (default on) is worth 0.8 to 4 points of agreement at 16 to
	 * 48 kHz (at 8 kHz it costs 1). */
	cmd_ln_t *cfg = cmd_ln_init(NULL, ps_args(), TRUE, "-hmm", dir, "-allphone", lm,
				    "-allphone_ci", "yes", "-beam", "1e-8", "-pbeam", "1e-8", "-lw",
				    "0.7", "-remove_silence", "no", "-logfn", "/dev/null", NULL);
	if (!cfg)
		return NULL;
	ps_decoder_t *ps = ps_init(cfg);
	cmd_ln_free_r(cfg); /* the decoder holds its own reference */
	return ps;
}

static int save_cmn(struct allphone *r)
{
	feat_t *f = ps_get_feat(r->ps);
	if (!f || !f->cmn_struct)
		return 0;
	cmn_t *c = f->cmn_struct;
	r->cmn = c;
	r->cmn_mean0 = malloc((size_t)c->veclen * sizeof *r->cmn_mean0);
	r->cmn_sum0 = malloc((size_t)c->veclen * sizeof *r->cmn_sum0);
	if (!r->cmn_mean0 || !r->cmn_sum0)
		return -ENOMEM;
	memcpy(r->cmn_mean0, c->cmn_mean, (size_t)c->veclen * sizeof *c->cmn_mean);
	memcpy(r->cmn_sum0, c->sum, (size_t)c->veclen * sizeof *c->sum);
	r->cmn_nframe0 = c->nframe;
	r->cmn_type0 = f->cmn;
	return 0;
}

static void restore_cmn(struct allphone *r)
{
	if (!r->cmn)
		return;
	memcpy(r->cmn->cmn_mean, r->cmn_mean0, (size_t)r->cmn->veclen * sizeof *r->cmn_mean0);
	memcpy(r->cmn->sum, r->cmn_sum0, (size_t)r->cmn->veclen * sizeof *r->cmn_sum0);
	r->cmn->nframe = r->cmn_nframe0;
	ps_get_feat(r->ps)->cmn = r->cmn_type0;
}

static int start_utt(struct allphone *r)
{
	ps_start_stream(r->ps);
	if (ps_start_utt(r->ps) < 0)
		return -EIO;
	r->in_utt = true;
	return 0;
}

static int end_utt(struct allphone *r)
{
	if (!r->in_utt)
		return 0;
	r->in_utt = false;
	return ps_end_utt(r->ps) < 0 ? -EIO : 0;
}

static void ap_destroy(void *impl)
{
	struct allphone *r = impl;
	if (!r)
		return;
	if (r->ps) {
		/* 5prealpha's allphone search frees the segment list of its
		 * last backtrace only at the next one, not in ps_free() (fixed
		 * upstream in 2018): an empty utterance backtraces to nothing. */
		end_utt(r);
		if (ps_start_utt(r->ps) >= 0)
			ps_end_utt(r->ps);
		ps_free(r->ps);
	}
	rs_free(r->rs);
	free(r->cmn_mean0);
	free(r->cmn_sum0);
	free(r->in);
	free(r->out);
	free(r->utt);
	free(r->seg);
	free(r->carry);
	free(r->q);
	free(r);
}

static int ap_make(const struct vm_recogniser_config *c, void **out, char *why, size_t why_len)
{
	if (!c || !out) {
		say(why, why_len, "no configuration or no place for the recogniser");
		return -EINVAL;
	}
	int e;
	const char *lm = c->phone_lm ? c->phone_lm : PHONE_LM;
	char dir[4096];
	if ((e = find_model(c->model_dir ? c->model_dir : MODEL_DIR, lm, dir, why, why_len)) < 0)
		return e;

	struct allphone *r = calloc(1, sizeof *r);
	if (!r)
		return -ENOMEM;
	r->cfg = *c;
	/* The paths are needed by ps_init() only: not kept, so that the
	 * caller's strings need not outlive this call. */
	r->cfg.model_dir = r->cfg.phone_lm = NULL;
	e = -ENOMEM;
	r->in_block = (size_t)lround(c->sample_rate_hz * IN_BLOCK_S);
	r->in = malloc(r->in_block * sizeof *r->in);
	/* A restart comes at MAX_UTT_S at the latest, checked every block;
	 * the last block and the resampler's tail come on top. */
	r->utt_cap = (size_t)(MAX_UTT_S * RATE) + 4 * (size_t)(IN_BLOCK_S * RATE) + 1024;
	r->utt = malloc(r->utt_cap * sizeof *r->utt);
	if (!r->in || !r->utt)
		goto fail;
	if (c->sample_rate_hz != RATE) {
		/* An input block completes at most this many output samples. */
		r->out_cap = (size_t)ceil(r->in_block * RATE / c->sample_rate_hz) + 64;
		r->rs = rs_new(c->sample_rate_hz, r->in_block);
		r->out = malloc(r->out_cap * sizeof *r->out);
		if (!r->rs || !r->out)
			goto fail;
	}
	if (!(r->ps = make_decoder(dir, lm))) {
		say(why, why_len,
		    "PocketSphinx could not load the model in %s (apt-get install --reinstall "
		    "pocketsphinx-en-us)",
		    dir);
		e = -EINVAL;
		goto fail;
	}
	if ((e = save_cmn(r)) < 0 || (e = start_utt(r)) < 0)
		goto fail;
	*out = r;
	return 0;
fail:
	ap_destroy(r);
	return e;
}

static double ap_delay_s(const void *impl)
{
	const struct allphone *r = impl;
	return r ? r->cfg.delay_s : 0.0;
}

static int ap_reset(void *impl)
{
	struct allphone *r = impl;
	if (!r)
		return -EINVAL;
	end_utt(r); /* its result is of the stream left behind */
	restore_cmn(r);
	if (r->rs)
		rs_clear(r->rs);
	r->in_n = 0;
	r->in_total = r->pushed = 0;
	r->utt_n = r->fed = 0;
	r->u0 = r->done = 0;
	r->seg_n = r->carry_n = 0;
	r->q_head = r->q_n = 0;
	r->finished = false;
	return start_utt(r);
}

/* ---- final phonemes ---- */

static int queue(struct allphone *r, const char *sym, int64_t s, int64_t e, double known)
{
	if (r->q_head > 0 && r->q_head == r->q_n)
		r->q_head = r->q_n = 0;
	if (r->q_n == r->q_cap) {
		if (r->q_head > 0) {
			memmove(r->q, r->q + r->q_head, (r->q_n - r->q_head) * sizeof *r->q);
			r->q_n -= r->q_head;
			r->q_head = 0;
		} else {
			size_t cap = r->q_cap ? 2 * r->q_cap : 64;
			struct vm_recognised *q = realloc(r->q, cap * sizeof *q);
			if (!q)
				return -ENOMEM;
			r->q = q;
			r->q_cap = cap;
		}
	}
	struct vm_recognised *v = &r->q[r->q_n++];
	memset(v, 0, sizeof *v);
	snprintf(v->symbol, sizeof v->symbol, "%s", sym);
	v->start_s = (double)s / RATE;
	v->end_s = r->finished && e == r->end16 ? r->end_s : (double)e / RATE;
	v->known_s = known;
	r->done = e;
	return 0;
}

static int ap_next(void *impl, struct vm_recognised *out)
{
	struct allphone *r = impl;
	if (!r || !out || r->q_head == r->q_n)
		return 0;
	*out = r->q[r->q_head++];
	return 1;
}

/* ---- the segmentation ---- */

/* PocketSphinx's CI phone names are ARPAbet already; its silence and the
 * noise fillers (+NSN+, +SPN+ ...) are all silence to a face. */
static void symbol(const char *word, char out[8])
{
	if (!word || word[0] == '+' || !strcmp(word, "SIL") || strlen(word) > 7)
		strcpy(out, "SIL");
	else
		strcpy(out, word);
}

static int append(struct seg **v, size_t *n, size_t *cap, const struct seg *g)
{
	if (*n == *cap) {
		size_t c = *cap ? 2 * *cap : 256;
		struct seg *w = realloc(*v, c * sizeof *w);
		if (!w)
			return -ENOMEM;
		*v = w;
		*cap = c;
	}
	(*v)[(*n)++] = *g;
	return 0;
}

/* Reads the segmentation of the running utterance into r->seg, in RATE
 * samples of the stream, after the carry of the restart; adjacent segments
 * of one symbol merged. */
static int read_segments(struct allphone *r)
{
	r->seg_n = 0;
	for (size_t k = 0; k < r->carry_n; k++)
		if (append(&r->seg, &r->seg_n, &r->seg_cap, &r->carry[k]) < 0)
			return -ENOMEM;
	for (ps_seg_t *it = ps_seg_iter(r->ps); it; it = ps_seg_next(it)) {
		int sf, ef;
		ps_seg_frames(it, &sf, &ef);
		struct seg g;
		symbol(ps_seg_word(it), g.sym);
		g.s = r->u0 + (sf > 0 ? (int64_t)sf * FRAME + CENTRE_OFFSET : 0);
		g.e = r->u0 + (int64_t)(ef + 1) * FRAME + CENTRE_OFFSET;
		struct seg *prev = r->seg_n ? &r->seg[r->seg_n - 1] : NULL;
		if (prev && g.s < prev->e)
			g.s = prev->e;
		if (g.e <= g.s)
			continue;
		if (prev && !strcmp(prev->sym, g.sym)) {
			prev->e = g.e;
			continue;
		}
		if (append(&r->seg, &r->seg_n, &r->seg_cap, &g) < 0) {
			ps_seg_free(it);
			return -ENOMEM;
		}
	}
	return 0;
}

/* How much of the segmentation commit() makes final. */
enum reach {
	SETTLED, /* what ends by the limit, but the last segment (still growing) */
	ALL,	 /* everything up to the limit: the last segment ends there */
};

/* Makes final, in time order from r->done on, segments of the segmentation
 * up to `limit`.  A segment that the search has moved back over r->done
 * since leaves a remainder past it: if shorter than a phone can be
 * (MIN_PIECE), it goes to the next segment, which then starts at r->done.
 * A segment that ends before `floor` would be final later than the delay
 * allows (the search moved its end back past where the previous block's
 * limit was): it is made to end at floor, the next one starts there. */
static int commit(struct allphone *r, int64_t limit, int64_t floor, enum reach reach,
		  double known)
{
	size_t n = r->seg_n;
	if (reach == ALL)
		while (n > 0 && r->seg[n - 1].s >= limit)
			n--;
	for (size_t k = 0; k < n; k++) {
		const struct seg *g = &r->seg[k];
		bool last = k + 1 == n;
		int64_t e = reach == ALL && (last || g->e > limit) ? limit : g->e;
		if (e <= r->done)
			continue;
		if (e > limit || (reach == SETTLED && last))
			break;
		if (e < floor)
			e = floor;
		if (e - r->done < MIN_PIECE && !(reach == ALL && last))
			continue;
		int x = queue(r, g->sym, r->done, e, known);
		if (x < 0)
			return x;
	}
	if (reach == ALL && r->done < limit)
		return queue(r, "SIL", r->done, limit, known);
	return 0;
}

static double edge_s(const struct allphone *r)
{
	return (double)r->in_total / r->cfg.sample_rate_hz;
}

static int feed(struct allphone *r, size_t upto)
{
	while (r->fed < upto) {
		size_t n = upto - r->fed < BLOCK ? upto - r->fed : BLOCK;
		if (ps_process_raw(r->ps, r->utt + r->fed, n, FALSE, FALSE) < 0)
			return -EIO;
		r->fed += n;
	}
	return 0;
}

/* Ends the utterance at stream sample b (a frame boundary of it) and starts
 * the next one there, decoding again the audio past b that the old one had
 * seen.  What the old one found before b and is not final yet is carried in
 * front of the new one's segmentation, to be final by the same rule as the
 * rest (the part of a segment that b cuts then joins its continuation in
 * the new utterance, if the same phone). */
static int restart(struct allphone *r, int64_t b)
{
	int e = end_utt(r);
	if (e < 0 || (e = read_segments(r)) < 0)
		return e;
	r->carry_n = 0;
	int64_t covered = r->done;
	for (size_t k = 0; k < r->seg_n && covered < b; k++) {
		struct seg g = r->seg[k];
		if (g.e <= covered)
			continue;
		if (g.s < covered)
			g.s = covered;
		if (g.e > b)
			g.e = b;
		if (append(&r->carry, &r->carry_n, &r->carry_cap, &g) < 0)
			return -ENOMEM;
		covered = g.e;
	}
	if (covered < b) {
		struct seg g = {"SIL", covered, b};
		if (append(&r->carry, &r->carry_n, &r->carry_cap, &g) < 0)
			return -ENOMEM;
	}
	size_t skip = (size_t)(b - r->u0), fed = r->fed - skip;
	memmove(r->utt, r->utt + skip, (r->utt_n - skip) * sizeof *r->utt);
	r->utt_n -= skip;
	r->u0 = b;
	r->fed = 0;
	if ((e = start_utt(r)) < 0 || (e = feed(r, fed)) < 0)
		return e;
	return read_segments(r);
}

/* Where to restart, from the segmentation alone: -1 for not now.  A pause:
 * the part of a silence that lies GUARD_S behind the decoder's edge, if
 * PAUSE_S long, is cut in its middle.  A long utterance: at the last phone
 * boundary GUARD_S behind the edge. */
static int64_t restart_point(const struct allphone *r)
{
	size_t n = r->seg_n;
	int64_t edge = r->u0 + (int64_t)r->fed, settled = edge - (int64_t)(GUARD_S * RATE);
	int64_t len = edge - r->u0;
	if (len < (int64_t)(MIN_UTT_S * RATE))
		return -1;
	for (size_t k = n; k-- > 0;) {
		const struct seg *g = &r->seg[k];
		if (g->s >= settled)
			continue;
		if (strcmp(g->sym, "SIL"))
			break;
		/* Only its part in this utterance: a silence that a restart
		 * cut continues from the carry. */
		int64_t s0 = g->s > r->u0 ? g->s : r->u0, e = g->e < settled ? g->e : settled;
		if (e - s0 >= (int64_t)(PAUSE_S * RATE)) {
			int64_t mid = (s0 + e) / 2;
			return r->u0 + (mid - r->u0) / FRAME * FRAME;
		}
		break;
	}
	if (len < (int64_t)(MAX_UTT_S * RATE))
		return -1;
	int64_t b = settled;
	for (size_t k = n; k-- > 0;)
		if (r->seg[k].e <= settled) {
			b = r->seg[k].e;
			break;
		}
	b = r->u0 + (b - r->u0) / FRAME * FRAME;
	if (b <= r->u0 + FRAME)
		b = r->u0 + (settled - r->u0) / FRAME * FRAME;
	return b;
}

/* After each decoder block: the segmentation, and whether to restart. */
static int decide(struct allphone *r)
{
	int e = read_segments(r);
	if (e < 0)
		return e;
	int64_t b = restart_point(r);
	return b < 0 ? 0 : restart(r, b);
}

/* After each input block: what is final at the audio edge.  Whatever ended
 * by the previous block's limit was final then, so the floor of the clamp
 * is that limit. */
static int settle(struct allphone *r)
{
	double known = edge_s(r);
	double lim = (known - r->cfg.delay_s) * RATE;
	double flo = lim - (double)r->in_block * RATE / r->cfg.sample_rate_hz;
	return commit(r, lim > 0 ? (int64_t)floor(lim) : 0, flo > 0 ? (int64_t)ceil(flo) : 0,
		      SETTLED, known);
}

/* ---- audio ---- */

/* Dither for sample i of the stream (at RATE), in [-1, 1): a hash of i
 * (splitmix64), so that it is the same whatever the chunks or restarts. */
static float dither(uint64_t i)
{
	uint64_t z = i + 0x9e3779b97f4a7c15ull;
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	z ^= z >> 31;
	return (float)((double)(z >> 11) / 4503599627370496.0 - 1.0);
}

/* RATE audio into the utterance, 16-bit, with +-DITHER of white noise:
 * digital silence (a TTS engine's pauses, a gated microphone) leaves the
 * filter bank's log energies at their floor, which the model has never
 * seen.  Measured on espeak-ng speech: +2.5 points of class agreement at
 * 16 to 48 kHz, +0.7 at 8 kHz, 0.5 to 1 point more phonemes unchanged; on
 * speech with 20 dB of noise nothing changes. */
#define DITHER 8.0f
static void take16(struct allphone *r, const float *x, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		float v = x[i] * 32768.0f + DITHER * dither((uint64_t)(r->u0 + (int64_t)r->utt_n));
		v = v > 32767.0f ? 32767.0f : v < -32768.0f ? -32768.0f : v;
		r->utt[r->utt_n++] = (int16_t)lrintf(v);
	}
}

/* One input block, resampled and decoded, then what is final; at the end
 * (last), what is left of one, the resampler's tail, and no decision (the
 * caller makes everything final).  The decoder gets all the audio there is
 * at each block: what it has not seen when the block's decisions are made
 * is lookahead lost (decoding in blocks of 320 at 22.05 kHz left 10 ms
 * behind on average and cost 7 points of phonemes unchanged at 0.15 s). */
static int take_block(struct allphone *r, const float *x, size_t n, bool last)
{
	r->in_total += n;
	if (!r->rs) {
		take16(r, x, n);
	} else {
		take16(r, r->out, rs_run(r->rs, x, n, false, r->out, r->out_cap));
		for (size_t m; last && (m = rs_run(r->rs, NULL, 0, true, r->out, r->out_cap));)
			take16(r, r->out, m);
	}
	int e = feed(r, r->utt_n);
	if (e < 0 || last || (e = decide(r)) < 0)
		return e;
	return settle(r);
}

static int ap_push(void *impl, const float *f, const int16_t *s, size_t n)
{
	struct allphone *r = impl;
	r->pushed += n;
	for (size_t i = 0; i < n; i++) {
		float v = f ? f[i] : (float)s[i] / 32768.0f;
		r->in[r->in_n++] = isfinite(v) ? v : 0.0f;
		if (r->in_n == r->in_block) {
			r->in_n = 0;
			int e = take_block(r, r->in, r->in_block, false);
			if (e < 0)
				return e;
		}
	}
	return 0;
}

static int ap_finish(void *impl)
{
	struct allphone *r = impl;
	r->finished = true;
	int e = 0;
	if (r->in_n > 0 || r->rs)
		e = take_block(r, r->in, r->in_n, true);
	r->in_n = 0;
	if (e == 0)
		e = feed(r, r->utt_n);
	if (e == 0)
		e = end_utt(r);
	if (e == 0)
		e = read_segments(r);
	if (e < 0)
		return e;
	/* The stream's end, in the caller's samples: the resampler's output
	 * may be a sample short or long of it. */
	r->end_s = (double)r->pushed / r->cfg.sample_rate_hz;
	r->end16 = (int64_t)llround(r->end_s * RATE);
	return commit(r, r->end16, 0, ALL, r->end_s);
}

const struct vm_recogniser_ops vm_recogniser_allphone_ops = {
	.name = "allphone",
	.make = ap_make,
	.destroy = ap_destroy,
	.reset = ap_reset,
	.push = ap_push,
	.finish = ap_finish,
	.next = ap_next,
	.delay_s = ap_delay_s,
};
