/* visemed — short-term intensity.
 *
 * Follows Praat's Sound: To Intensity (P. Boersma, Praat manual, "Intensity"):
 * the window is 6.4 / f0_min seconds long (effective duration 3.2 / f0_min),
 * shaped I0((2 pi^2 + 0.5) sqrt(1 - x^2)) for x in -1..1 (a Kaiser window,
 * side lobes below -190 dB), so that pitch periods down to f0_min are
 * smoothed out.  The mean of the window is subtracted first ("subtract mean
 * pressure"), then intensity = sum w (x - mean)^2 / sum w, in dB re
 * (2e-5)^2.  Digital silence reads -300 dB, as in Praat.
 */
#include <math.h>
#include <stdlib.h>

#include "intensity.h"
#include "table_cache.h"

/* The Kaiser window of one (sample rate, pitch floor), shared by all the
 * analysers of that configuration: computed by the first vm_intensity_new(),
 * freed with the last vm_intensity_free(), the list guarded by a mutex
 * that only those two take. */
struct kaiser {
	struct vm_shared shared; /* first: the cache's entry and key */
	int64_t half;
	size_t len;
	float *window; /* len */
	double sum_w;
};

/* The copy of a window that wraps around the ring, shared by the analysers
 * of one configuration and thread: they take turns with it (one frame is
 * done before the next starts), as with pitch.c's scratch arrays. */
struct scratch {
	struct vm_shared shared; /* first: the cache's entry and key */
	float x[];
};

struct vm_intensity {
	int64_t half;   /* samples on each side of the centre */
	size_t len;     /* 2 * half + 1 */
	const float *window; /* len (shared) */
	double sum_w;
	struct kaiser *k;
	struct scratch *s;
	float *scratch; /* len, for a window that wraps around the ring (s) */
};

/* Modified Bessel function of the first kind, order 0, by its power series
 * (converges for all x; 60 terms are ample for x <= 25). */
static double bessel_i0(double x)
{
	double sum = 1.0, term = 1.0, q = x * x / 4.0;
	for (int k = 1; k < 200; k++) {
		term *= q / ((double)k * k);
		sum += term;
		if (term < sum * 1e-17)
			break;
	}
	return sum;
}

static struct vm_shared *kaiser_create(double sample_rate_hz, double f0_min_hz, const void *arg)
{
	(void)arg;
	struct kaiser *k = calloc(1, sizeof *k);
	if (!k)
		return NULL;
	double half_s = 0.5 * 6.4 / f0_min_hz;
	k->half = (int64_t)floor(half_s * sample_rate_hz);
	k->len = (size_t)(2 * k->half + 1);
	k->window = malloc(k->len * sizeof *k->window);
	if (!k->window) {
		free(k);
		return NULL;
	}
	const double beta = 2.0 * M_PI * M_PI + 0.5;
	double norm = bessel_i0(beta);
	k->sum_w = 0.0;
	for (int64_t i = -k->half; i <= k->half; i++) {
		double x = (double)i / sample_rate_hz / half_s;
		double root = 1.0 - x * x;
		double w = root <= 0.0 ? 0.0 : bessel_i0(beta * sqrt(root)) / norm;
		k->window[i + k->half] = (float)w;
		k->sum_w += (float)w;
	}
	return &k->shared;
}

static void kaiser_destroy(struct vm_shared *e)
{
	struct kaiser *k = (struct kaiser *)e;
	free(k->window);
	free(k);
}

static struct vm_shared_cache kaisers = VM_SHARED_CACHE(kaiser_create, kaiser_destroy, 0);

static struct vm_shared *scratch_create(double sample_rate_hz, double f0_min_hz, const void *arg)
{
	(void)sample_rate_hz;
	(void)f0_min_hz;
	const struct kaiser *k = arg;
	struct scratch *s = calloc(1, sizeof *s + k->len * sizeof s->x[0]);
	return s ? &s->shared : NULL;
}

static void scratch_destroy(struct vm_shared *e)
{
	free(e);
}

static struct vm_shared_cache scratches = VM_SHARED_CACHE(scratch_create, scratch_destroy, 1);

struct vm_intensity *vm_intensity_new(double sample_rate_hz, double f0_min_hz)
{
	struct vm_intensity *in = calloc(1, sizeof *in);
	if (!in)
		return NULL;
	in->k = (struct kaiser *)vm_shared_get(&kaisers, sample_rate_hz, f0_min_hz, NULL);
	if (!in->k) {
		free(in);
		return NULL;
	}
	in->half = in->k->half;
	in->len = in->k->len;
	in->window = in->k->window;
	in->sum_w = in->k->sum_w;
	in->s = (struct scratch *)vm_shared_get(&scratches, sample_rate_hz, f0_min_hz, in->k);
	if (!in->s) {
		vm_intensity_free(in);
		return NULL;
	}
	in->scratch = in->s->x;
	return in;
}

void vm_intensity_free(struct vm_intensity *in)
{
	if (!in)
		return;
	vm_shared_put(&scratches, in->s ? &in->s->shared : NULL);
	vm_shared_put(&kaisers, in->k ? &in->k->shared : NULL);
	free(in);
}

int64_t vm_intensity_half_window(const struct vm_intensity *in)
{
	return in->half;
}

/* The float accumulators: 32 independent partial sums (lane j sums the
 * samples i with i % 32 == j), so that the loops vectorise without
 * -ffast-math and are not bound by the latency of a single chain of
 * additions.  They are four arrays of eight, not one of 32, so that gcc
 * keeps them in registers. */
#define LANES 32

float vm_intensity_frame(struct vm_intensity *in, const struct vm_history *h, int64_t centre)
{
	/* The window is read in place unless it wraps around the end of the
	 * ring (rarely); the arithmetic is the same either way. */
	const size_t at = (size_t)(centre - in->half) & h->mask;
	const float *x = h->buf + at;
	if (at + in->len > h->mask + 1) {
		vm_history_read(h, centre - in->half, in->scratch, in->len);
		x = in->scratch;
	}

	/* Two passes (mean, then the weighted square of the deviation) over
	 * y = x - x[centre]: a DC offset then costs no precision in the float
	 * sums (the old code lost up to 0.2 dB on quiet frames riding on a
	 * half-scale offset, against a computation in double). */
	const float ref = x[in->half];
	float m0[8] = {0}, m1[8] = {0}, m2[8] = {0}, m3[8] = {0};
	size_t i = 0, n8 = in->len - in->len % LANES;
	const float *w = in->window;
	for (; i < n8; i += LANES) {
		const float *xi = x + i;
		for (int l = 0; l < 8; l++)
			m0[l] += xi[l] - ref;
		for (int l = 0; l < 8; l++)
			m1[l] += xi[8 + l] - ref;
		for (int l = 0; l < 8; l++)
			m2[l] += xi[16 + l] - ref;
		for (int l = 0; l < 8; l++)
			m3[l] += xi[24 + l] - ref;
	}
	double ms = 0.0;
	for (int l = 0; l < 8; l++)
		ms += m0[l];
	for (int l = 0; l < 8; l++)
		ms += m1[l];
	for (int l = 0; l < 8; l++)
		ms += m2[l];
	for (int l = 0; l < 8; l++)
		ms += m3[l];
	for (; i < in->len; i++)
		ms += x[i] - ref;
	const float mean = (float)(ms / (double)in->len); /* of y */
	float b0[8] = {0}, b1[8] = {0}, b2[8] = {0}, b3[8] = {0};
	for (i = 0; i < n8; i += LANES) {
		const float *xi = x + i, *wi = w + i;
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++) {
			float d = (xi[l] - ref) - mean;
			b0[l] += wi[l] * d * d;
		}
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++) {
			float d = (xi[8 + l] - ref) - mean;
			b1[l] += wi[8 + l] * d * d;
		}
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++) {
			float d = (xi[16 + l] - ref) - mean;
			b2[l] += wi[16 + l] * d * d;
		}
#pragma GCC unroll 8
		for (int l = 0; l < 8; l++) {
			float d = (xi[24 + l] - ref) - mean;
			b3[l] += wi[24 + l] * d * d;
		}
	}
	double sum = 0.0;
	for (int l = 0; l < 8; l++)
		sum += b0[l];
	for (int l = 0; l < 8; l++)
		sum += b1[l];
	for (int l = 0; l < 8; l++)
		sum += b2[l];
	for (int l = 0; l < 8; l++)
		sum += b3[l];
	for (; i < in->len; i++) {
		double d = (x[i] - ref) - mean;
		sum += w[i] * d * d;
	}
	double intensity = sum / in->sum_w / 4.0e-10;
	return intensity < 1e-30 ? -300.0f : (float)(10.0 * log10(intensity));
}
