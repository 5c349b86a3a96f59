/* visemed benchmarks — shared helpers: CPU clock, deterministic noise, the
 * built-in synthetic speech-like signal and WAV reading.  Header-only (static
 * functions), included by each benchmark; nothing here is timed. */
#ifndef VISEMED_BENCH_COMMON_H
#define VISEMED_BENCH_COMMON_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <sndfile.h>

#ifndef BENCH_NAME
#define BENCH_NAME "bench"
#endif

struct audio {
	char name[64];
	double rate;
	float *x;
	size_t n;
};

static inline double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline void *xmalloc(size_t n)
{
	void *p = malloc(n ? n : 1);
	if (!p) {
		fprintf(stderr, BENCH_NAME ": out of memory\n");
		exit(1);
	}
	return p;
}

/* ---- deterministic noise ---- */

static uint64_t rng_state = 0x9e3779b97f4a7c15ull;

static inline double urand(void)
{
	rng_state ^= rng_state << 13;
	rng_state ^= rng_state >> 7;
	rng_state ^= rng_state << 17;
	return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static inline double grand(void)
{
	double u = urand(), v = urand();
	if (u < 1e-300)
		u = 1e-300;
	return sqrt(-2.0 * log(u)) * cos(2.0 * M_PI * v);
}

/* ---- built-in material ---- */

/* One segment of the synthetic signal, for benchmarks that need a phoneme
 * stream to go with it. */
enum seg_kind { SEG_VOICED = 0, SEG_FRICATIVE = 1, SEG_PAUSE = 2 };
struct segment {
	enum seg_kind kind;
	double start_s, end_s;
	int vowel; /* 0 a, 1 i, 2 u, 3 e, 4 o (voiced segments) */
};
struct segments {
	struct segment *v;
	size_t n, cap;
};

/* Gain of a harmonic at f through three formant resonances. */
static inline double formant_gain(double f, const double *fmt)
{
	double g = 0.0;
	for (int i = 0; i < 3; i++) {
		double bw = 60.0 + 0.06 * fmt[i];
		double d = (f - fmt[i]) / bw;
		g += 1.0 / (1.0 + d * d) / (double)(i + 1);
	}
	return g + 0.02;
}

static inline void seg_push(struct segments *s, enum seg_kind kind, double t0, double t1, int vowel)
{
	if (!s)
		return;
	if (s->n == s->cap) {
		s->cap = s->cap ? 2 * s->cap : 256;
		s->v = realloc(s->v, s->cap * sizeof *s->v);
		if (!s->v) {
			fprintf(stderr, BENCH_NAME ": out of memory\n");
			exit(1);
		}
	}
	s->v[s->n++] = (struct segment){kind, t0, t1, vowel};
}

/* A speech-like signal: syllables of a harmonic source (spectral tilt 1/k,
 * F0 gliding between f0_lo and f0_hi, slow jitter) shaped by changing
 * formants, separated by fricative noise and pauses, over a -60 dB noise
 * floor.  Peak around -6 dBFS.  When segs is not NULL, the segments are
 * recorded there (the signal does not depend on it). */
static inline void synth_speech_segs(struct audio *a, const char *name, double rate, double dur,
				     double f0_lo, double f0_hi, uint64_t seed,
				     struct segments *segs)
{
	static const double vowels[5][3] = {
		{730, 1090, 2440}, {270, 2290, 3010}, {300, 870, 2240},
		{530, 1840, 2480}, {570, 840, 2410},
	};
	rng_state = seed;
	snprintf(a->name, sizeof a->name, "%s", name);
	a->rate = rate;
	a->n = (size_t)(dur * rate);
	a->x = xmalloc(a->n * sizeof *a->x);
	double phase = 0.0, t_seg = 0.0, seg_len = 0.0, f0a = f0_lo, f0b = f0_hi;
	int kind = 2, vowel = 0; /* 0 voiced, 1 fricative, 2 pause */
	double lp = 0.0;
	for (size_t i = 0; i < a->n; i++) {
		double t = (double)i / rate;
		if (t >= t_seg + seg_len) {
			t_seg = t;
			double u = urand();
			kind = kind == 0 ? (u < 0.5 ? 1 : 2) : 0;
			seg_len = kind == 0 ? 0.15 + 0.2 * urand() : kind == 1 ? 0.05 + 0.08 * urand()
									     : 0.04 + 0.15 * urand();
			vowel = (int)(urand() * 5.0) % 5;
			f0a = f0_lo + (f0_hi - f0_lo) * urand();
			f0b = f0_lo + (f0_hi - f0_lo) * urand();
			seg_push(segs, (enum seg_kind)kind, t_seg, fmin(t_seg + seg_len, dur), vowel);
		}
		double s = (t - t_seg) / seg_len;
		double env = sin(M_PI * s);
		double y = 0.0;
		if (kind == 0) {
			double f0 = f0a + (f0b - f0a) * s;
			f0 *= 1.0 + 0.005 * sin(2.0 * M_PI * 5.5 * t);
			phase += 2.0 * M_PI * f0 / rate;
			if (phase > 2.0 * M_PI * 1000.0)
				phase -= 2.0 * M_PI * 1000.0;
			const double *fmt = vowels[vowel];
			for (int k = 1; k * f0 < 0.45 * rate && k * f0 < 5000.0; k++)
				y += formant_gain(k * f0, fmt) / k * sin(k * phase);
			y *= 0.35 * env;
		} else if (kind == 1) {
			double w = grand();
			double hp = w - lp; /* crude high-pass: hiss */
			lp = 0.7 * lp + 0.3 * w;
			y = 0.05 * env * hp;
		}
		y += 0.001 * grand();
		a->x[i] = (float)y;
	}
}

static inline void synth_speech(struct audio *a, const char *name, double rate, double dur,
				double f0_lo, double f0_hi, uint64_t seed)
{
	synth_speech_segs(a, name, rate, dur, f0_lo, f0_hi, seed, NULL);
}

/* ---- input files ---- */

/* Reads a WAV (any libsndfile format) as float, mixed down to mono. */
static inline int read_wav(const char *path, struct audio *a)
{
	SF_INFO info = {0};
	SNDFILE *f = sf_open(path, SFM_READ, &info);
	if (!f) {
		fprintf(stderr, BENCH_NAME ": %s: %s\n", path, sf_strerror(NULL));
		return -1;
	}
	if (info.frames <= 0 || info.channels < 1) {
		fprintf(stderr, BENCH_NAME ": %s: empty\n", path);
		sf_close(f);
		return -1;
	}
	size_t n = (size_t)info.frames, ch = (size_t)info.channels;
	float *inter = xmalloc(n * ch * sizeof *inter);
	sf_count_t got = sf_readf_float(f, inter, info.frames);
	sf_close(f);
	if (got <= 0) {
		fprintf(stderr, BENCH_NAME ": %s: read failed\n", path);
		free(inter);
		return -1;
	}
	n = (size_t)got;
	a->x = xmalloc(n * sizeof *a->x);
	for (size_t i = 0; i < n; i++) {
		double s = 0.0;
		for (size_t c = 0; c < ch; c++)
			s += inter[i * ch + c];
		a->x[i] = (float)(s / (double)ch);
	}
	free(inter);
	a->n = n;
	a->rate = info.samplerate;
	const char *base = strrchr(path, '/');
	snprintf(a->name, sizeof a->name, "%s", base ? base + 1 : path);
	return 0;
}

/* ---- statistics ---- */

static inline int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* Median and (max - min) / median of v[0..n), n <= 64. */
static inline void median_spread(const double *v, int n, double *median, double *spread)
{
	double s[64];
	if (n > 64)
		n = 64;
	memcpy(s, v, (size_t)n * sizeof *s);
	qsort(s, (size_t)n, sizeof *s, cmp_double);
	*median = n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
	*spread = *median > 0.0 ? (s[n - 1] - s[0]) / *median : 0.0;
}

#endif
