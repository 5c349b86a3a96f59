/* visemed — pitch by autocorrelation, after
 *
 *   P. Boersma (1993), "Accurate short-term analysis of the fundamental
 *   frequency and the harmonics-to-noise ratio of a sampled sound",
 *   Proceedings of the Institute of Phonetic Sciences 17, 97-110,
 *
 * the method of Praat's "Sound: To Pitch (ac)", with Praat's default
 * constants.  Per frame: subtract the local mean, apply a Hann window of three
 * periods of the pitch floor, take the autocorrelation through the power
 * spectrum and divide it by the window's own autocorrelation (Boersma's
 * eq. 9), list the local maxima as candidates, and choose a path through the
 * candidates by Viterbi search with octave-jump and voicing-transition costs.
 *
 * Two departures from Praat, both for live use:
 * - the input is first decimated to 8-16 kHz (a windowed-sinc low-pass);
 *   a pitch up to 600 Hz needs nothing above 4 kHz, and the autocorrelation
 *   costs a quarter of what it would at 48 kHz;
 * - Praat runs its path finder over the whole file; here a frame is decided
 *   `lag` frames after it was analysed, by tracing back from the best path
 *   ending at the newest frame (a fixed-lag Viterbi decoder).  The "global
 *   peak" for the silence threshold is the largest peak of the recent
 *   peak_window_s rather than of the whole file.
 * Candidate frequencies come from parabolic interpolation; the frequency of
 * the chosen candidate is then refined by maximising a windowed-sinc
 * interpolation of the autocorrelation (Praat refines every candidate).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fft.h"
#include "pitch.h"
#include "table_cache.h"

#define SINC_HALF 8        /* taps on each side for the refinement */
#define FEED_BLOCK 256     /* decimated samples produced per copy */

struct slot {
	int n;         /* candidates; [0] is the unvoiced one */
	float *freq;   /* Hz; 0 for [0] */
	float *strength;
	double *logf;  /* log2 of freq, for the jump cost */
	double *local; /* local score (Boersma's delta) */
	double *cum;   /* best path score ending here */
	int *psi;      /* back pointer into the previous frame */
	float *r;      /* normalised autocorrelation, lags 0..rlim */
};

struct vm_pitch {
	/* settings */
	double fs_d, f0_min, f0_max;
	double silence, voicing, octave, jump, vuv;
	int D, lag, maxc;
	int64_t peak_frames;

	/* decimation */
	int K;          /* FIR half length */
	struct pitch_tables *tab; /* shared constant tables and FFT plans */
	const float *fir;  /* 2K + 1 taps (tab) */
	float *feed_x;  /* D polyphase components of the FIR input (tab) */
	size_t phase_len; /* floats per component */
	const size_t *tap_at; /* 2K + 1: where tap k reads (tab) */
	struct vm_history dec;

	/* autocorrelation */
	int N, half, nfft, period, halfperiod, min_lag, max_lag, ixmax;
	int rlim;       /* r is computed and stored for lags 0..rlim <= ixmax */
	const float *window;   /* N (tab) */
	const float *window_r; /* normalised window autocorrelation, 0..ixmax (tab) */
	float *frame;   /* nfft, FFT input (tab: shared with the thread's analysers) */
	float *ac;      /* nfft, inverse FFT output (tab) */
	struct vm_fft_cpx *spec;
	float *x;       /* N, raw window when it wraps around the ring (tab) */
	double *score;  /* maxc: scores of the candidates being listed (tab) */
	/* sinc interpolation: tap j's sign (-1)^j, and (-1)^j cos / (-1)^j sin
	 * of j pi / SINC_HALF (tab) */
	const double *taper_sign, *taper_c, *taper_s;

	/* sliding maximum of frame peaks (monotonic deque); an entry keeps
	 * the low 32 bits of its frame, enough for its age, which is at most
	 * peak_frames (3.6 million at the limits): 8 bytes an entry, not 16 */
	struct dq_entry {
		uint32_t idx;
		float val;
	} *dq;
	int64_t dq_mask, dq_head, dq_tail; /* capacity: a power of two > peak_frames */

	/* path finder */
	struct slot *slots;
	int nslots;        /* a power of two >= lag + 2 */
	int64_t n_frames;  /* frames analysed */
	int64_t n_decided; /* frames decided */
	int *trace;        /* lag + 1 */
};

static double sinc(double x)
{
	if (fabs(x) < 1e-12)
		return 1.0;
	return sin(M_PI * x) / (M_PI * x);
}

static void *xcalloc(size_t n, size_t size, int *failed)
{
	void *p = calloc(n ? n : 1, size);
	if (!p)
		*failed = 1;
	return p;
}

/* Tables computed once per (sample rate, pitch floor) -- all that they
 * depend on -- and thread, and shared by that thread's analysers of that
 * configuration: the decimation filter, the Hann window and its
 * autocorrelation, the FFT plans, and the FFT's input, spectrum and output
 * arrays, which the analysers use in turn (one frame's autocorrelation is
 * finished before the next starts).  Shared, the arrays stay in the cache
 * when hundreds of sessions analyse one after the other: measured 5-18 %
 * faster with 1000 analysers (bench-sessions).  The list is guarded by a
 * mutex taken only by vm_pitch_new() and vm_pitch_free(); the FFT's plans
 * are made under it too (FFTW's planner is not thread-safe). */
struct pitch_tables {
	struct vm_shared shared; /* first: the cache's entry and key */
	float *fir;       /* 2K + 1 */
	size_t *tap_at;   /* 2K + 1: (t % D) * phase_len + t / D, t = 2K - k */
	float *window;    /* N */
	float *window_r;  /* ixmax + 1 */
	struct vm_fft *fft; /* real FFT of nfft points */
	/* scratch of the thread's analysers: FFT input (nfft; zero from N on,
	 * which the forward transform preserves), output (nfft), spectrum */
	float *frame, *ac;
	struct vm_fft_cpx *spec;
	/* more scratch of the thread's analysers: the decimation's polyphase
	 * input (phase_len * D), a wrapped window (N), candidate scores (as
	 * many as the largest pitch ceiling allows) */
	float *feed_x, *x;
	double *score;
	/* constants of the sinc interpolation (see struct vm_pitch) */
	double taper_sign[2 * SINC_HALF], taper_c[2 * SINC_HALF], taper_s[2 * SINC_HALF];
};


/* ac = autocorrelation of frame, through the power spectrum (spec is
 * scratch). */
static void autocorrelate_with(const struct pitch_tables *t, int nfft, float *frame,
			       struct vm_fft_cpx *spec, float *ac)
{
	vm_fft_forward(t->fft, frame, spec);
	for (int i = 0; i <= nfft / 2; i++) {
		float re = spec[i].re, im = spec[i].im;
		spec[i].re = re * re + im * im;
		spec[i].im = 0.0f;
	}
	vm_fft_inverse(t->fft, spec, ac);
}

/* p->ac = autocorrelation of p->frame. */
static void autocorrelate(struct vm_pitch *p)
{
	autocorrelate_with(p->tab, p->nfft, p->frame, p->spec, p->ac);
}

static void tables_destroy(struct vm_shared *e)
{
	struct pitch_tables *t = (struct pitch_tables *)e;
	vm_fft_free(t->fft);
	free(t->fir);
	free(t->tap_at);
	free(t->window);
	free(t->window_r);
	vm_fft_array_free(t->frame);
	vm_fft_array_free(t->ac);
	vm_fft_array_free(t->spec);
	free(t->feed_x);
	free(t->x);
	free(t->score);
	free(t);
}

/* Computes the tables for the geometry of the vm_pitch `arg`.  NULL on
 * ENOMEM. */
static struct vm_shared *tables_create(double sample_rate_hz, double f0_min_hz, const void *arg)
{
	(void)sample_rate_hz;
	(void)f0_min_hz;
	const struct vm_pitch *p = arg;
	struct pitch_tables *t = calloc(1, sizeof *t);
	if (!t)
		return NULL;
	int failed = 0;
	t->fir = xcalloc((size_t)(2 * p->K + 1), sizeof *t->fir, &failed);
	t->tap_at = xcalloc((size_t)(2 * p->K + 1), sizeof *t->tap_at, &failed);
	t->window = xcalloc((size_t)p->N, sizeof(float), &failed);
	t->window_r = xcalloc((size_t)p->ixmax + 1, sizeof(float), &failed);
	t->feed_x = xcalloc(p->phase_len * (size_t)p->D, sizeof(float), &failed);
	t->x = xcalloc((size_t)p->N, sizeof(float), &failed);
	/* the most candidates of any pitch ceiling (at most half the
	 * decimated rate) with this floor */
	int maxc = (int)floor(0.5 * p->fs_d / p->f0_min);
	if (maxc < 15)
		maxc = 15; /* as in vm_pitch_new() */
	t->score = xcalloc((size_t)maxc, sizeof(double), &failed);
	for (int j = 0; j < 2 * SINC_HALF; j++) {
		double sg = j % 2 ? -1.0 : 1.0;
		t->taper_sign[j] = sg;
		t->taper_c[j] = sg * cos(j * M_PI / SINC_HALF);
		t->taper_s[j] = sg * sin(j * M_PI / SINC_HALF);
	}
	float *frame = t->frame = vm_fft_array_alloc(sizeof(float) * (size_t)p->nfft);
	float *ac = t->ac = vm_fft_array_alloc(sizeof(float) * (size_t)p->nfft);
	struct vm_fft_cpx *spec = t->spec =
		vm_fft_array_alloc(sizeof(struct vm_fft_cpx) * (size_t)(p->nfft / 2 + 1));
	if (failed || !frame || !ac || !spec)
		goto fail;
	if (vm_fft_new(p->nfft, &t->fft) < 0)
		goto fail;

	/* Decimation filter: Blackman-windowed sinc, cut-off at 90 % of the new
	 * Nyquist frequency, unity gain at DC. */
	for (int k = 0; k <= 2 * p->K; k++) {
		int tt = 2 * p->K - k;
		t->tap_at[k] = (size_t)(tt % p->D) * p->phase_len + (size_t)(tt / p->D);
	}
	if (p->D == 1) {
		t->fir[0] = 1.0f;
	} else {
		double fc = 0.45 / p->D, sum = 0.0;
		for (int k = -p->K; k <= p->K; k++) {
			double w = 0.42 + 0.5 * cos(M_PI * k / (p->K + 1)) +
				   0.08 * cos(2.0 * M_PI * k / (p->K + 1));
			double h = 2.0 * fc * sinc(2.0 * fc * k) * w;
			t->fir[k + p->K] = (float)h;
			sum += h;
		}
		for (int k = 0; k <= 2 * p->K; k++)
			t->fir[k] = (float)(t->fir[k] / sum);
	}

	/* Hann window and its normalised autocorrelation (Boersma eq. 9). */
	for (int i = 0; i < p->N; i++)
		t->window[i] = (float)(0.5 - 0.5 * cos((i + 1) * 2.0 * M_PI / (p->N + 1)));
	for (int i = 0; i < p->nfft; i++)
		frame[i] = i < p->N ? t->window[i] : 0.0f;
	autocorrelate_with(t, p->nfft, frame, spec, ac);
	for (int i = 0; i <= p->ixmax; i++)
		t->window_r[i] = ac[i] / ac[0];
	for (int i = 0; i < p->nfft; i++)
		frame[i] = 0.0f;
	return &t->shared;
fail:
	tables_destroy(&t->shared);
	return NULL;
}

static struct vm_shared_cache tables = VM_SHARED_CACHE(tables_create, tables_destroy, 1);

struct vm_pitch *vm_pitch_new(const struct vm_analyser_config *c)
{
	struct vm_pitch *p = calloc(1, sizeof *p);
	int failed = 0;
	if (!p)
		return NULL;

	p->D = (int)floor(c->sample_rate_hz / 8000.0);
	if (p->D < 1)
		p->D = 1;
	p->fs_d = c->sample_rate_hz / p->D;
	p->f0_min = c->f0_min_hz;
	p->f0_max = fmin(c->f0_max_hz, 0.5 * p->fs_d);
	p->silence = c->silence_threshold;
	p->voicing = c->voicing_threshold;
	p->octave = c->octave_cost;
	/* Praat scales the transition costs to a 10 ms time step. */
	p->jump = c->octave_jump_cost * 0.01 / c->time_step_s;
	p->vuv = c->voiced_unvoiced_cost * 0.01 / c->time_step_s;
	p->lag = c->path_lag_frames;
	p->maxc = (int)floor(p->f0_max / p->f0_min);
	if (p->maxc < 15)
		p->maxc = 15;
	p->peak_frames = (int64_t)ceil(c->peak_window_s / c->time_step_s);
	if (p->peak_frames < 1)
		p->peak_frames = 1;

	/* Decimation: 2K + 1 taps (see tables_create()). */
	p->K = p->D == 1 ? 0 : 8 * p->D;
	p->phase_len = (size_t)FEED_BLOCK + (size_t)(2 * p->K / p->D) + 16;

	/* Window geometry as in Praat: an even number of samples spanning
	 * three periods of the pitch floor. */
	int nsamp = (int)floor(3.0 / p->f0_min * p->fs_d);
	p->half = nsamp / 2 - 1;
	p->N = 2 * p->half;
	p->period = (int)floor(p->fs_d / p->f0_min);
	p->halfperiod = p->period / 2 + 1;
	p->min_lag = (int)floor(p->fs_d / p->f0_max);
	if (p->min_lag < 2)
		p->min_lag = 2;
	p->max_lag = (int)floor(p->N / 3.0) + 2;
	if (p->max_lag > p->N)
		p->max_lag = p->N;
	p->ixmax = p->N / 2;
	/* Every lag read from r: the candidates lie below max_lag (r[i + 1],
	 * sinc taps to floor(i + 0.5) + SINC_HALF), refine() searches within
	 * one lag of a candidate (taps to max_lag + 1 + SINC_HALF); two more
	 * for the float rounding of the candidate's frequency. */
	p->rlim = p->max_lag + SINC_HALF + 3;
	if (p->rlim > p->ixmax)
		p->rlim = p->ixmax;
	p->nfft = 1;
	while (p->nfft < p->N * 1.5)
		p->nfft *= 2;

	/* The next frame waits for the end of the analyser's longest window
	 * (intensity's, 6.4 / f0_min s: ~1.07 N), so its window starts at
	 * most ~1.57 N behind the newest decimated sample, and a round of
	 * analysis follows each piece of input (at most 4 FEED_BLOCKs). */
	size_t dec_cap = vm_pow2_ceil((size_t)(2 * p->N + 4 * FEED_BLOCK));
	p->dec.buf = xcalloc(dec_cap, sizeof(float), &failed);
	p->dec.mask = dec_cap - 1;
	size_t dq_cap = vm_pow2_ceil((size_t)p->peak_frames + 1);
	p->dq = xcalloc(dq_cap, sizeof *p->dq, &failed);
	p->dq_mask = (int64_t)dq_cap - 1;
	p->nslots = (int)vm_pow2_ceil((size_t)p->lag + 2);
	p->slots = xcalloc((size_t)p->nslots, sizeof(struct slot), &failed);
	p->trace = xcalloc((size_t)p->lag + 1, sizeof(int), &failed);
	if (failed)
		goto fail;
	/* The slots' arrays, one block per kind (contiguous over the slots,
	 * for the path finder's trace-back). */
	{
		size_t n = (size_t)p->nslots * (size_t)p->maxc;
		size_t nr = (size_t)p->nslots * ((size_t)p->ixmax + 1);
		float *freq = xcalloc(n, sizeof(float), &failed);
		float *strength = xcalloc(n, sizeof(float), &failed);
		double *logf = xcalloc(n, sizeof(double), &failed);
		double *local = xcalloc(n, sizeof(double), &failed);
		double *cum = xcalloc(n, sizeof(double), &failed);
		int *psi = xcalloc(n, sizeof(int), &failed);
		float *r = xcalloc(nr, sizeof(float), &failed);
		for (int s = 0; s < p->nslots; s++) {
			struct slot *sl = &p->slots[s];
			size_t o = (size_t)s * (size_t)p->maxc;
			sl->freq = freq + o;
			sl->strength = strength + o;
			sl->logf = logf + o;
			sl->local = local + o;
			sl->cum = cum + o;
			sl->psi = psi + o;
			sl->r = r + (size_t)s * ((size_t)p->ixmax + 1);
		}
		if (failed) { /* vm_pitch_free() frees the blocks through slot 0 */
			free(freq);
			free(strength);
			free(logf);
			free(local);
			free(cum);
			free(psi);
			free(r);
			for (int s = 0; s < p->nslots; s++)
				p->slots[s] = (struct slot){0};
			goto fail;
		}
	}
	if (failed)
		goto fail;
	p->tab = (struct pitch_tables *)vm_shared_get(&tables, c->sample_rate_hz, c->f0_min_hz, p);
	if (!p->tab)
		goto fail;
	p->frame = p->tab->frame;
	p->ac = p->tab->ac;
	p->spec = p->tab->spec;
	p->fir = p->tab->fir;
	p->tap_at = p->tab->tap_at;
	p->window = p->tab->window;
	p->window_r = p->tab->window_r;
	p->feed_x = p->tab->feed_x;
	p->x = p->tab->x;
	p->score = p->tab->score;
	p->taper_sign = p->tab->taper_sign;
	p->taper_c = p->tab->taper_c;
	p->taper_s = p->tab->taper_s;

	vm_pitch_reset(p);
	return p;
fail:
	vm_pitch_free(p);
	return NULL;
}

void vm_pitch_free(struct vm_pitch *p)
{
	if (!p)
		return;
	vm_shared_put(&tables, p->tab ? &p->tab->shared : NULL);
	if (p->slots) {
		struct slot *sl = &p->slots[0];
		free(sl->freq);
		free(sl->strength);
		free(sl->logf);
		free(sl->local);
		free(sl->cum);
		free(sl->psi);
		free(sl->r);
	}
	free(p->slots);
	free(p->trace);
	free(p->dq);
	free(p->dec.buf);
	free(p);
}

void vm_pitch_reset(struct vm_pitch *p)
{
	memset(p->dec.buf, 0, (p->dec.mask + 1) * sizeof(float));
	p->dec.n = 0;
	p->dq_head = p->dq_tail = 0;
	p->n_frames = 0;
	p->n_decided = 0;
}

int vm_pitch_decimation(const struct vm_pitch *p)
{
	return p->D;
}

int vm_pitch_lag(const struct vm_pitch *p)
{
	return p->lag;
}

int64_t vm_pitch_reach_before(const struct vm_pitch *p)
{
	return (int64_t)(p->half + 1) * p->D + p->K + p->D;
}

int64_t vm_pitch_reach_after(const struct vm_pitch *p)
{
	return (int64_t)(p->half + 1) * p->D + p->K + p->D;
}

/* Decimation, vectorised across outputs: the input block is split into its
 * D polyphase components, so that tap k of eight consecutive outputs reads
 * eight consecutive samples of one component.  Each output still sums its
 * taps in the order k = 0 .. 2K, as the scalar loop did, so the result is
 * the same bit for bit. */
static void fir_block(const struct vm_pitch *p, const struct vm_history *in, int64_t start,
		      int64_t avail, float *out)
{
	const int D = p->D, K2 = 2 * p->K;
	const size_t cap = p->phase_len;
	const size_t len = (size_t)((avail + 7) & ~7) + (size_t)(K2 / D) + 1;
	/* Component r holds input start + i*D + r, i < len; the samples beyond
	 * the span are not needed by the outputs written, but are read (and
	 * discarded) by the last partial block of eight. */
	for (int r = 0; r < D; r++) {
		float *ph = p->feed_x + (size_t)r * cap;
		for (size_t i = 0; i < len; i++)
			ph[i] = vm_history_at(in, start + (int64_t)i * D + r);
	}
	for (int64_t j = 0; j < avail; j += 8) {
		float acc[8] = {0};
		for (int k = 0; k <= K2; k++) {
			const float c = p->fir[k];
			const float *x = p->feed_x + p->tap_at[k] + j;
			for (int l = 0; l < 8; l++)
				acc[l] += c * x[l];
		}
		for (int l = 0; l < 8; l++)
			out[j + l] = acc[l];
	}
}

void vm_pitch_feed(struct vm_pitch *p, const struct vm_history *in)
{
	/* Decimated sample j is the filtered input around input sample j*D;
	 * it needs input up to j*D + K. */
	for (;;) {
		int64_t j0 = p->dec.n;
		int64_t avail = (in->n - 1 - p->K) / p->D + 1 - j0; /* outputs computable */
		if (in->n - 1 - p->K < 0 || avail <= 0)
			return;
		if (avail > FEED_BLOCK)
			avail = FEED_BLOCK;
		int64_t start = j0 * p->D - p->K;
		float out[FEED_BLOCK];
		if (p->D == 1) {
			/* One tap of 1: acc = 0 + 1 * x, i.e. x with -0 read as +0. */
			for (int64_t j = 0; j < avail; j++)
				out[j] = vm_history_at(in, start + j) + 0.0f;
		} else {
			fir_block(p, in, start, avail, out);
		}
		vm_history_write(&p->dec, out, (size_t)avail);
	}
}

static int64_t dec_centre(const struct vm_pitch *p, int64_t centre)
{
	return (centre + p->D / 2) / p->D;
}

static void prefetch_span(const void *base, size_t bytes, int rw)
{
	const char *b = base;
	for (size_t i = 0; i < bytes; i += 64) {
		if (rw)
			__builtin_prefetch(b + i, 1, 3);
		else
			__builtin_prefetch(b + i, 0, 3);
	}
}

void vm_pitch_prefetch(const struct vm_pitch *p)
{
	/* Only the scattered small pieces: the sample windows and the FFT
	 * buffers are read in sequence, and the hardware prefetches those
	 * (prefetching them too measured no better). */
	/* path finder: the slots, this frame's arrays, the trace-back */
	prefetch_span(p->slots, sizeof *p->slots * (size_t)p->nslots, 0);
	const struct slot *s0 = &p->slots[0];
	size_t n = (size_t)p->nslots * (size_t)p->maxc;
	prefetch_span(s0->psi, n * sizeof(int), 1);
	prefetch_span(s0->cum, n * sizeof(double), 1);
	prefetch_span(s0->logf, n * sizeof(double), 1);
	prefetch_span(s0->local, n * sizeof(double), 1);
	prefetch_span(s0->freq, n * sizeof(float), 1);
	prefetch_span(s0->strength, n * sizeof(float), 1);
	const struct slot *sl = &p->slots[p->n_frames & (p->nslots - 1)];
	prefetch_span(sl->r, sizeof(float) * ((size_t)p->rlim + 1), 1);
	/* sliding peak: the deque's ends */
	__builtin_prefetch(&p->dq[p->dq_head & p->dq_mask], 0, 3);
	__builtin_prefetch(&p->dq[(p->dq_tail - 1) & p->dq_mask], 1, 3);
	__builtin_prefetch(&p->dq[p->dq_tail & p->dq_mask], 1, 3);
}

bool vm_pitch_can_analyse(const struct vm_pitch *p, int64_t centre)
{
	return dec_centre(p, centre) + p->half <= p->dec.n;
}

/* Sliding maximum of the per-frame peaks over the last peak_frames frames. */
static float global_peak(struct vm_pitch *p, int64_t frame, float peak)
{
	struct dq_entry *q = p->dq;
	const int64_t m = p->dq_mask;
	while (p->dq_tail > p->dq_head && q[(p->dq_tail - 1) & m].val <= peak)
		p->dq_tail--;
	q[p->dq_tail & m] = (struct dq_entry){.idx = (uint32_t)frame, .val = peak};
	p->dq_tail++;
	while ((uint32_t)((uint32_t)frame - q[p->dq_head & m].idx) >= (uint64_t)p->peak_frames)
		p->dq_head++;
	return q[p->dq_head & m].val;
}

static double r_at(const struct vm_pitch *p, const float *r, double x);

/* Maxima of |v| are taken on the bit patterns: for v >= 0 (not NaN) the
 * order of the IEEE bits as int32 is that of the values, and the integer
 * maximum vectorises without -ffast-math where the float one does not. */
static float float_of_bits(int32_t b)
{
	float f;
	memcpy(&f, &b, sizeof f);
	return f;
}

/* pk8[l] = max(pk8[l], |bits[l]|) on the bit patterns of eight floats. */
static inline void abs_max8(int32_t *restrict pk8, const int32_t *restrict bits)
{
#pragma GCC unroll 8
	for (int l = 0; l < 8; l++) {
		int32_t a = bits[l] & 0x7fffffff;
		pk8[l] = a > pk8[l] ? a : pk8[l];
	}
}

/* The largest of eight lanes of abs_max8(), as a float. */
static float peak8(const int32_t *pk8)
{
	float peak = 0.0f;
	for (int l = 0; l < 8; l++)
		if (float_of_bits(pk8[l]) > peak)
			peak = float_of_bits(pk8[l]);
	return peak;
}

/* out = (x - mean) * w over n samples; returns max |x - mean|.  Eight
 * lanes, so that gcc vectorises it. */
static float window_frame(const float *restrict x, const float *restrict w,
			  float *restrict out, int n, float mean)
{
	int32_t pk8[8] = {0};
	int i = 0;
	for (; i + 8 <= n; i += 8) {
		float v[8];
		int32_t b[8];
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++) {
			v[l] = x[i + l] - mean;
			out[i + l] = v[l] * w[i + l];
		}
		memcpy(b, v, sizeof b);
		abs_max8(pk8, b);
	}
	float peak = peak8(pk8);
	for (; i < n; i++) {
		float v = x[i] - mean;
		float a = fabsf(v);
		if (a > peak)
			peak = a;
		out[i] = v * w[i];
	}
	return peak;
}

/* max |x| over n samples. */
static float abs_peak(const float *restrict x, int n)
{
	int32_t pk8[8] = {0};
	int i = 0;
	for (; i + 8 <= n; i += 8) {
		int32_t b[8];
		memcpy(b, x + i, sizeof b);
		abs_max8(pk8, b);
	}
	float peak = peak8(pk8);
	for (; i < n; i++)
		if (fabsf(x[i]) > peak)
			peak = fabsf(x[i]);
	return peak;
}

/* r = ac / (ac[0] * wr) over n lags (Boersma eq. 9). */
static void normalise(const float *restrict ac, const float *restrict wr, float *restrict r,
		      int n)
{
	const float ac0 = ac[0];
	int i = 0;
	for (; i + 8 <= n; i += 8)
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++)
			r[i + l] = ac[i + l] / (ac0 * wr[i + l]);
	for (; i < n; i++)
		r[i] = ac[i] / (ac0 * wr[i]);
}

/* Lists the candidates of one frame into slot `sl` (Boersma section 4).
 *
 * The per-sample loops run on eight independent lanes so that gcc
 * vectorises them without -ffast-math; maxima and the elementwise
 * operations give the same values as one scalar loop would. */
static void candidates(struct vm_pitch *p, int64_t centre, struct slot *sl, int64_t index)
{
	int64_t jc = dec_centre(p, centre);
	/* The window is read in place unless it wraps around the ring. */
	const size_t at = (size_t)(jc - p->half) & p->dec.mask;
	const float *x = p->dec.buf + at;
	if (at + (size_t)p->N > p->dec.mask + 1) {
		vm_history_read(&p->dec, jc - p->half, p->x, (size_t)p->N);
		x = p->x;
	}
	const int N = p->N;

	/* Local mean over one longest period on each side of the centre
	 * (in double: eight partial sums). */
	const int m_lo = p->half - p->period, m_n = 2 * p->period, m_n8 = m_n & ~7;
	double m8[8] = {0};
	for (int i = 0; i < m_n8; i += 8)
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++)
			m8[l] += x[m_lo + i + l];
	double mean = 0.0;
	for (int l = 0; l < 8; l++)
		mean += m8[l];
	for (int i = m_n8; i < m_n; i++)
		mean += x[m_lo + i];
	mean /= 2.0 * p->period;

	float raw_peak = 0.0f, local_peak = 0.0f;
	int lo = p->half - p->halfperiod, hi = p->half + p->halfperiod;
	if (lo < 0)
		lo = 0;
	if (hi > p->N)
		hi = p->N;
	raw_peak = window_frame(x, p->window, p->frame, N, (float)mean);
	/* p->frame[N..nfft) stays zero: the r2c transform preserves its input. */
	local_peak = abs_peak(p->frame + lo, hi - lo);
	float gpeak = global_peak(p, index, raw_peak);
	double intensity = gpeak > 0.0f ? fmin(1.0, local_peak / gpeak) : 0.0;

	sl->n = 1;
	sl->freq[0] = 0.0f;
	sl->strength[0] = 0.0f;
	sl->logf[0] = 0.0;
	double unvoiced = 2.0 - intensity / (p->silence / (1.0 + p->voicing));
	sl->local[0] = p->voicing + (unvoiced > 0.0 ? unvoiced : 0.0);
	if (local_peak == 0.0f) {
		for (int k = 0; k <= p->rlim; k++)
			sl->r[k] = 0.0f;
		return;
	}

	autocorrelate(p);
	float *r = sl->r;
	normalise(p->ac, p->window_r, r, p->rlim + 1);
	r[0] = 1.0f;

	/* Scores of the listed candidates, for replacing the weakest when the
	 * list is full (computed from the stored float values, as before). */
	double *score = p->score;
	int last = p->max_lag < p->ixmax ? p->max_lag : p->ixmax;
	int first = p->min_lag - 1 > 1 ? p->min_lag - 1 : 1;
	for (int i = first + 1; i < last; i++) {
		if (!(r[i] > 0.5 * p->voicing && r[i] > r[i - 1] && r[i] >= r[i + 1]))
			continue;
		double dr = 0.5 * (r[i + 1] - r[i - 1]), d2r = 2.0 * r[i] - r[i - 1] - r[i + 1];
		double shift = d2r > 0.0 ? dr / d2r : 0.0;
		double f = p->fs_d / (i + shift);
		if (f > p->f0_max)
			continue;
		/* Strength by sinc interpolation at the parabolic peak: the
		 * parabola underestimates sharp peaks unevenly, which would
		 * decide octave ties (Praat does the same). */
		double s = r_at(p, r, i + shift);
		if (s > 1.0)
			s = 1.0 / s; /* high values from short windows: reflect (Praat) */
		double sc = s - p->octave * log2(p->f0_min / f);
		int place;
		if (sl->n < p->maxc) {
			place = sl->n++;
		} else {
			double weakest = 2.0;
			place = 0;
			for (int k = 1; k < p->maxc; k++) {
				if (score[k] < weakest) {
					weakest = score[k];
					place = k;
				}
			}
			if (sc <= weakest)
				place = 0;
		}
		if (place) {
			sl->freq[place] = (float)f;
			sl->strength[place] = (float)s;
			score[place] = (double)sl->strength[place] -
				       p->octave * log2(p->f0_min / (double)sl->freq[place]);
		}
	}
	for (int k = 1; k < sl->n; k++) {
		sl->logf[k] = log2(sl->freq[k]);
		sl->local[k] = sl->strength[k] - p->octave * log2(p->f0_max / sl->freq[k]);
	}
}

/* Windowed-sinc interpolation of r at fractional lag x, over the 2 SINC_HALF
 * lags k0 .. k0 + 15 around it (k0 = floor(x) - SINC_HALF + 1; lags mirror
 * at 0, and those beyond ixmax count as 0).  With d = x - k0 and
 * theta = pi d / SINC_HALF, tap j has
 *   sinc:  sin(pi (d - j)) / (pi (d - j)) = (-1)^j sin(pi d) / (pi (d - j)),
 *   taper: 0.5 + 0.5 cos(theta - j pi / SINC_HALF),
 * and sin(pi d) = sin(SINC_HALF theta) comes from theta's cosine and sine by
 * three complex squarings (SINC_HALF = 8), so the taps do not depend on one
 * another.  As d lies in (7, 8), theta = pi - u with u = pi (8 - d) / 8 in
 * (0, pi / 8), where Taylor polynomials of degree 13 (sine) and 14 (cosine)
 * are exact to well below a double's rounding (next terms < 1e-18). */
#define SINC_TAPS (2 * SINC_HALF)

static double r_at(const struct vm_pitch *p, const float *r, double x)
{
	int i0 = (int)floor(x);
	int k0 = i0 - SINC_HALF + 1;
	double d = x - k0;
	double frac = x - i0;
	if (frac < 1e-9 || frac > 1.0 - 1e-9) {
		int kk = (int)lround(x);
		kk = kk < 0 ? -kk : kk;
		return kk > p->ixmax ? 0.0 : r[kk];
	}
	double rr[SINC_TAPS];
	if (k0 >= 0 && k0 + SINC_TAPS - 1 <= p->ixmax) {
		for (int j = 0; j < SINC_TAPS; j++)
			rr[j] = r[k0 + j];
	} else {
		for (int j = 0; j < SINC_TAPS; j++) {
			int kk = k0 + j < 0 ? -(k0 + j) : k0 + j;
			rr[j] = kk <= p->ixmax ? r[kk] : 0.0;
		}
	}
	const double u = M_PI * (SINC_HALF - d) / SINC_HALF, v = u * u;
	const double su = u * (1.0 + v * (-1.0 / 6 + v * (1.0 / 120 + v * (-1.0 / 5040 +
			  v * (1.0 / 362880 + v * (-1.0 / 39916800 + v * (1.0 / 6227020800.0)))))));
	const double cu = 1.0 + v * (-1.0 / 2 + v * (1.0 / 24 + v * (-1.0 / 720 + v * (1.0 / 40320 +
			  v * (-1.0 / 3628800 + v * (1.0 / 479001600 + v * (-1.0 / 87178291200.0)))))));
	double c = -cu, sn = su; /* cos, sin of theta */
	double zr = c, zi = sn; /* (c + i sn)^8 */
	for (int q = 0; q < 3; q++) {
		double t = zr * zi;
		zr = (zr - zi) * (zr + zi);
		zi = t + t;
	}
	const double sx = zi; /* sin(pi d) */
	const double *ct = p->taper_c, *st = p->taper_s; /* (-1)^j cos, sin(j pi / 8) */
	double acc[4] = {0};
	for (int j = 0; j < SINC_TAPS; j += 4)
		for (int l = 0; l < 4; l++) {
			/* (-1)^j (0.5 + 0.5 cos(theta - j pi / 8)) */
			double w = 0.5 * p->taper_sign[j + l] + 0.5 * (c * ct[j + l] + sn * st[j + l]);
			acc[l] += rr[j + l] * w / (d - (j + l));
		}
	return ((acc[0] + acc[1]) + (acc[2] + acc[3])) * (sx / M_PI);
}

/* Golden-section search for the autocorrelation maximum near the candidate;
 * returns the refined frequency, and its strength in *strength. */
static double refine(const struct vm_pitch *p, const float *r, double f, float *strength)
{
	const double g = 0.5 * (sqrt(5.0) - 1.0);
	double lag = p->fs_d / f;
	double a = lag - 1.0, b = lag + 1.0;
	if (a < 1.0)
		a = 1.0;
	double x1 = b - g * (b - a), x2 = a + g * (b - a);
	double y1 = r_at(p, r, x1), y2 = r_at(p, r, x2);
	for (int it = 0; it < 12; it++) {
		if (y1 > y2) {
			b = x2;
			x2 = x1;
			y2 = y1;
			x1 = b - g * (b - a);
			y1 = r_at(p, r, x1);
		} else {
			a = x1;
			x1 = x2;
			y1 = y2;
			x2 = a + g * (b - a);
			y2 = r_at(p, r, x2);
		}
	}
	double x = 0.5 * (a + b), y = r_at(p, r, x);
	if (y > 1.0)
		y = 1.0 / y;
	*strength = (float)y;
	return p->fs_d / x;
}

static struct slot *slot_of(struct vm_pitch *p, int64_t frame)
{
	return &p->slots[frame & (p->nslots - 1)];
}

static int best_of(const struct slot *sl)
{
	int best = 0;
	for (int k = 1; k < sl->n; k++)
		if (sl->cum[k] > sl->cum[best])
			best = k;
	return best;
}

static void emit(struct vm_pitch *p, int64_t frame, int cand, struct vm_pitch_result *out)
{
	struct slot *sl = slot_of(p, frame);
	out->frame = frame;
	out->f0_hz = 0.0f;
	if (cand > 0) {
		float strength;
		out->f0_hz = (float)refine(p, sl->r, sl->freq[cand], &strength);
		if (out->f0_hz > p->f0_max || out->f0_hz <= 0.0f)
			out->f0_hz = sl->freq[cand];
	}
	p->n_decided = frame + 1;
}

int vm_pitch_analyse(struct vm_pitch *p, int64_t centre, struct vm_pitch_result *out)
{
	int64_t f = p->n_frames;
	struct slot *sl = slot_of(p, f);
	candidates(p, centre, sl, f);

	/* Viterbi step (Boersma section 5). */
	if (f == 0) {
		for (int k = 0; k < sl->n; k++) {
			sl->cum[k] = sl->local[k];
			sl->psi[k] = 0;
		}
	} else {
		const struct slot *pr = slot_of(p, f - 1);
		for (int k2 = 0; k2 < sl->n; k2++) {
			double best = -1e300;
			int arg = 0;
			for (int k1 = 0; k1 < pr->n; k1++) {
				double cost;
				bool v1 = k1 > 0, v2 = k2 > 0;
				if (v1 != v2)
					cost = p->vuv;
				else if (!v2)
					cost = 0.0;
				else
					cost = p->jump * fabs(pr->logf[k1] - sl->logf[k2]);
				double v = pr->cum[k1] - cost;
				if (v > best) {
					best = v;
					arg = k1;
				}
			}
			sl->cum[k2] = best + sl->local[k2];
			sl->psi[k2] = arg;
		}
	}
	/* Keep the scores near zero: only their differences matter. */
	double top = sl->cum[best_of(sl)];
	for (int k = 0; k < sl->n; k++)
		sl->cum[k] -= top;
	p->n_frames = f + 1;

	if (f < p->lag)
		return 0;
	int c = best_of(sl);
	for (int64_t k = f; k > f - p->lag; k--)
		c = slot_of(p, k)->psi[c];
	emit(p, f - p->lag, c, out);
	return 1;
}

int vm_pitch_finish(struct vm_pitch *p, struct vm_pitch_result *out)
{
	int64_t last = p->n_frames - 1;
	if (last < p->n_decided)
		return 0;
	int count = (int)(last - p->n_decided + 1);
	int c = best_of(slot_of(p, last));
	for (int64_t k = last; k >= p->n_decided; k--) {
		p->trace[k - p->n_decided] = c;
		c = slot_of(p, k)->psi[c];
	}
	int64_t first = p->n_decided;
	for (int i = 0; i < count; i++)
		emit(p, first + i, p->trace[i], &out[i]);
	return count;
}
