/* visemed — expressive viseme weights (paper §2, Eq. 1-2 as corrected in
 * docs/MODEL.md) and the reference ranges they compare against.
 *
 * All functions are allocation-free.  [RT]
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_WEIGHTS_H
#define VISEMED_WEIGHTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "visemed/analyser.h"
#include "visemed/model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Eq. 1 (and 2): the piecewise-linear map of a phoneme's mean value x onto
 * the viseme's weight range: ref.mean -> w.mean, ref.max -> w.max,
 * ref.min -> w.min, linear in between, clamped to [w.min, w.max].  A
 * zero-width half of the reference range (ref.max == ref.mean, or ref.mean ==
 * ref.min) maps every x on that side to the end of the weight range (w.max,
 * or w.min) except x == ref.mean, which maps to w.mean.  A NaN x gives
 * w.mean. */
double vm_weight_map(double x, const struct vm_ref_range *ref, const struct vm_weight_range *w);

/* The expressive weight of a phoneme of class `cls` whose audio had the
 * statistics `ph` (mean F0 of its voiced frames, energy-mean intensity):
 * vowels and diphthongs (W_F + W_I) / 2, plosives, fricatives and
 * affricates W_F, every other class W̄.  No voiced frame: W_F = W̄; no frame
 * at all: W_I = W̄ too.  The result lies in [w.min, w.max]. */
double vm_expressive_weight(enum vm_phone_class cls, const struct vm_weight_range *w,
			    const struct vm_interval_stats *ph, const struct vm_ref_range *f0_ref,
			    const struct vm_ref_range *int_ref);

/* Running reference for the "auto" voice profile: histograms of the voiced
 * frames of a sliding window, so that percentiles cost O(bins) however long
 * the window.  F0 bins are 1/4 semitone from 40 Hz, intensity bins 0.25 dB
 * from 0 dB.  Values are those of the bin centres. */
#define VM_REFSTATS_F0_BINS 256
#define VM_REFSTATS_DB_BINS 480

struct vm_refstats {
	/* frames of the window, oldest first (ring) */
	float *f0_hz, *db;
	size_t cap, head, count;
	size_t n_voiced;
	unsigned f0_hist[VM_REFSTATS_F0_BINS];
	unsigned db_hist[VM_REFSTATS_DB_BINS];
	/* sums of 16 bins, so that percentiles skip empty stretches */
	unsigned f0_block[VM_REFSTATS_F0_BINS / 16];
	unsigned db_block[VM_REFSTATS_DB_BINS / 16];
	double f0_sum, db_sum;
	uint64_t version; /* counts the changes (add, clear): equal, same range */
};

/* window_frames: frames in the window (e.g. 10 s at 10 ms = 1000).  Returns
 * 0 or -ENOMEM.  Not [RT]. */
int vm_refstats_init(struct vm_refstats *r, size_t window_frames);
void vm_refstats_destroy(struct vm_refstats *r);
void vm_refstats_clear(struct vm_refstats *r);
/* Adds one analysis frame, dropping the oldest once the window is full. */
void vm_refstats_add(struct vm_refstats *r, const struct vm_track_frame *f);
/* The reference range: lo/hi percentiles as min/max and the mean, blended
 * with `seed` by n_voiced / min_voiced (all seed when nothing is voiced). */
void vm_refstats_range(const struct vm_refstats *r, double lo_pct, double hi_pct,
		       size_t min_voiced, const struct vm_voice_profile *seed,
		       struct vm_ref_range *f0, struct vm_ref_range *intensity);

#ifdef __cplusplus
}
#endif

#endif
