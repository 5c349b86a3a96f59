/* visemed — expressive viseme weights, paper §2.
 *
 * The printed Eq. 1-2 multiply by (Fmax - F̄) and (F̄ - Fmin) where the
 * phoneme's own deviation belongs, which makes both branches constant; the
 * evident intent, implemented here, is the piecewise-linear map through
 * (Fmin, Wmin), (F̄, W̄), (Fmax, Wmax) (docs/MODEL.md).
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "visemed/weights.h"

double vm_weight_map(double x, const struct vm_ref_range *ref, const struct vm_weight_range *w)
{
	double y;
	if (isnan(x))
		return w->mean;
	if (x >= ref->mean) {
		double span = ref->max - ref->mean;
		if (x == ref->mean)
			y = w->mean;
		else if (span <= 0.0)
			y = w->max;
		else
			y = w->mean + (x - ref->mean) * (w->max - w->mean) / span;
	} else {
		double span = ref->mean - ref->min;
		if (span <= 0.0)
			y = w->min;
		else
			y = w->min + (x - ref->min) * (w->mean - w->min) / span;
	}
	if (y < w->min)
		y = w->min;
	if (y > w->max)
		y = w->max;
	return y;
}

double vm_expressive_weight(enum vm_phone_class cls, const struct vm_weight_range *w,
			    const struct vm_interval_stats *ph, const struct vm_ref_range *f0_ref,
			    const struct vm_ref_range *int_ref)
{
	double wf = ph->n_voiced ? vm_weight_map(ph->f0_mean_hz, f0_ref, w) : w->mean;
	double wi = ph->n_frames ? vm_weight_map(ph->intensity_db, int_ref, w) : w->mean;
	switch (cls) {
	case VM_PC_VOWEL:
	case VM_PC_DIPHTHONG:
		return 0.5 * (wf + wi);
	case VM_PC_PLOSIVE:
	case VM_PC_FRICATIVE:
	case VM_PC_AFFRICATE:
		return wf;
	default:
		return w->mean;
	}
}

/* Histogram geometry. */
#define F0_BASE_HZ 40.0
#define F0_BINS_PER_OCTAVE 48.0
#define DB_STEP 0.25

/* The bins clamp before converting: a value out of range (an intensity of
 * inf from samples of 1e38 in f32 input) lands in the end bin, NaN in 0. */
static int f0_bin(double f)
{
	double b = floor(log2(f / F0_BASE_HZ) * F0_BINS_PER_OCTAVE);
	return !(b >= 0.0) ? 0 : b >= VM_REFSTATS_F0_BINS ? VM_REFSTATS_F0_BINS - 1 : (int)b;
}

static double f0_of_bin(double b)
{
	return F0_BASE_HZ * exp2((b + 0.5) / F0_BINS_PER_OCTAVE);
}

static int db_bin(double d)
{
	double b = floor(d / DB_STEP);
	return !(b >= 0.0) ? 0 : b >= VM_REFSTATS_DB_BINS ? VM_REFSTATS_DB_BINS - 1 : (int)b;
}

int vm_refstats_init(struct vm_refstats *r, size_t window_frames)
{
	memset(r, 0, sizeof *r);
	r->cap = window_frames ? window_frames : 1;
	r->f0_hz = calloc(r->cap, sizeof *r->f0_hz);
	r->db = calloc(r->cap, sizeof *r->db);
	if (!r->f0_hz || !r->db) {
		vm_refstats_destroy(r);
		return -ENOMEM;
	}
	return 0;
}

void vm_refstats_destroy(struct vm_refstats *r)
{
	free(r->f0_hz);
	free(r->db);
	r->f0_hz = r->db = NULL;
}

void vm_refstats_clear(struct vm_refstats *r)
{
	r->head = r->count = r->n_voiced = 0;
	r->f0_sum = r->db_sum = 0.0;
	r->version++;
	memset(r->f0_hist, 0, sizeof r->f0_hist);
	memset(r->db_hist, 0, sizeof r->db_hist);
	memset(r->f0_block, 0, sizeof r->f0_block);
	memset(r->db_block, 0, sizeof r->db_block);
}

void vm_refstats_add(struct vm_refstats *r, const struct vm_track_frame *f)
{
	r->version++;
	if (r->count == r->cap) {
		float of = r->f0_hz[r->head], od = r->db[r->head];
		if (of > 0.0f) {
			int fb = f0_bin(of), dbb = db_bin(od);
			r->f0_hist[fb]--;
			r->db_hist[dbb]--;
			r->f0_block[fb / 16]--;
			r->db_block[dbb / 16]--;
			r->f0_sum -= of;
			r->db_sum -= od;
			r->n_voiced--;
		}
		r->head = (r->head + 1) % r->cap;
		r->count--;
	}
	size_t at = (r->head + r->count) % r->cap;
	float fv = f->voiced ? f->f0_hz : 0.0f;
	r->f0_hz[at] = fv;
	r->db[at] = f->intensity_db;
	r->count++;
	if (fv > 0.0f) {
		int fb = f0_bin(fv), dbb = db_bin(f->intensity_db);
		r->f0_hist[fb]++;
		r->db_hist[dbb]++;
		r->f0_block[fb / 16]++;
		r->db_block[dbb / 16]++;
		r->f0_sum += fv;
		r->db_sum += f->intensity_db;
		r->n_voiced++;
	}
}

/* Percentile from a histogram, interpolating inside the bin. */
static double hist_pct(const unsigned *h, const unsigned *blk, int bins, size_t n, double pct)
{
	double target = pct / 100.0 * (double)n, acc = 0.0;
	for (int B = 0; B < bins / 16; B++) {
		/* no bin of this block can reach the target: skip it whole */
		if (acc + blk[B] < target) {
			acc += blk[B];
			continue;
		}
		for (int b = 16 * B; b < 16 * B + 16; b++) {
			if (!h[b])
				continue;
			if (acc + h[b] >= target)
				return b + (target - acc) / h[b] - 0.5;
			acc += h[b];
		}
	}
	return bins - 1;
}

static double blend(double seed, double measured, double alpha)
{
	return seed + alpha * (measured - seed);
}

void vm_refstats_range(const struct vm_refstats *r, double lo_pct, double hi_pct,
		       size_t min_voiced, const struct vm_voice_profile *seed,
		       struct vm_ref_range *f0, struct vm_ref_range *intensity)
{
	*f0 = seed->f0_hz;
	*intensity = seed->intensity_db;
	if (r->n_voiced == 0)
		return;
	double alpha = min_voiced ? (double)r->n_voiced / (double)min_voiced : 1.0;
	if (alpha > 1.0)
		alpha = 1.0;
	double n = (double)r->n_voiced;
	struct vm_ref_range mf = {
		.min = f0_of_bin(hist_pct(r->f0_hist, r->f0_block, VM_REFSTATS_F0_BINS,
					  r->n_voiced, lo_pct)),
		.mean = r->f0_sum / n,
		.max = f0_of_bin(hist_pct(r->f0_hist, r->f0_block, VM_REFSTATS_F0_BINS,
					  r->n_voiced, hi_pct)),
	};
	struct vm_ref_range mi = {
		.min = (hist_pct(r->db_hist, r->db_block, VM_REFSTATS_DB_BINS, r->n_voiced,
				 lo_pct) + 0.5) * DB_STEP,
		.mean = r->db_sum / n,
		.max = (hist_pct(r->db_hist, r->db_block, VM_REFSTATS_DB_BINS, r->n_voiced,
				 hi_pct) + 0.5) * DB_STEP,
	};
	f0->min = blend(f0->min, mf.min, alpha);
	f0->mean = blend(f0->mean, mf.mean, alpha);
	f0->max = blend(f0->max, mf.max, alpha);
	intensity->min = blend(intensity->min, mi.min, alpha);
	intensity->mean = blend(intensity->mean, mi.mean, alpha);
	intensity->max = blend(intensity->max, mi.max, alpha);
	/* keep min <= mean <= max whatever the blend did */
	if (f0->mean < f0->min)
		f0->mean = f0->min;
	if (f0->mean > f0->max)
		f0->mean = f0->max;
	if (intensity->mean < intensity->min)
		intensity->mean = intensity->min;
	if (intensity->mean > intensity->max)
		intensity->mean = intensity->max;
}
