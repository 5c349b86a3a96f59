/* visemed — co-articulation (paper §2.1): the time course of one viseme and
 * how overlapping visemes combine into a frame.
 *
 * A viseme instance rises from zero `lead` before its phoneme starts to its
 * apex weight, holds it, and falls back to zero `tail` after the phoneme
 * ends:
 *
 *        rise_from   rise_to         fall_from   fall_to
 *   0 ______/‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾\______ 0
 *           |<lead>|start              end|<tail>|
 *
 * rise_to = start + min(ramp, duration / 2) and fall_from = end - the same
 * (capped at the lookahead), so a short phoneme peaks at its midpoint and a
 * long one holds a plateau.
 * Both ramps are smoothstep (3u^2 - 2u^3): no step and no kink, so the
 * frame-to-frame change at 60 Hz stays bounded.  lead = c(prev, this) *
 * onset * rate and tail = c(this, next) * offset * rate (the influence
 * parameter c by transition class, the rate factor for fast speech).
 *
 * All functions are allocation-free.  [RT]
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_COART_H
#define VISEMED_COART_H

#include <stdbool.h>

#include "visemed/model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What a neighbour is for the influence table. */
enum vm_coart_kind { VM_KIND_CONSONANT = 0, VM_KIND_VOWEL = 1, VM_KIND_PAUSE = 2 };

struct vm_instance {
	int viseme;
	double start_s, end_s; /* the phoneme (or half of a diphthong) */
	double rise_from_s, rise_to_s, fall_from_s, fall_to_s;
	double weight; /* apex weight, 0..1 */
};

enum vm_coart_kind vm_coart_kind_of(enum vm_phone_class cls);

/* c for the transition from -> to: the emotion's table, or c_pause when
 * either side is a pause. */
double vm_coart_influence(const struct vm_emotion *e, enum vm_coart_kind from,
			  enum vm_coart_kind to);

/* The speech-rate factor for a phoneme of duration dur_s after one of
 * prev_dur_s (negative: none). */
double vm_coart_rate(const struct vm_emotion *e, double prev_dur_s, double dur_s);

/* True when phone p of duration dur_s is dropped under emotion e. */
bool vm_coart_deleted(const struct vm_emotion *e, vm_phone p, double dur_s);

/* Fills the timing of an instance for the interval [start_s, end_s].  The
 * lead is capped at max_lead_s (the lookahead: a viseme cannot start rising
 * before its phoneme is known) and the fall's ramp inside the phoneme at
 * max_fall_ramp_s (so that the neighbour deciding the tail is known when the
 * fall begins).  The rise needs only the phoneme itself and is not capped. */
void vm_coart_timing(const struct vm_emotion *e, double start_s, double end_s,
		     enum vm_coart_kind prev, enum vm_coart_kind self, enum vm_coart_kind next,
		     double rate, double max_lead_s, double max_fall_ramp_s, struct vm_instance *out);

/* The envelope of an instance at media time t, 0..1 (the apex weight not
 * applied). */
double vm_coart_envelope(const struct vm_instance *in, double t_s);

/* Combining a frame.  Start with vm_coart_frame_begin(), add every active
 * instance's weighted value, finish with vm_coart_frame_end(), which writes
 * the n_visemes weights:
 * - instances of one viseme combine as 1 - prod(1 - w): never above 1, and
 *   smooth where a plain max would kink;
 * - dominant visemes (lip closure) scale every other one by
 *   1 - (combined dominant weight);
 * - the rest viseme is prod over the others of (1 - w).
 * `acc` is scratch of n_visemes doubles. */
void vm_coart_frame_begin(const struct vm_model *m, double *acc);
void vm_coart_frame_add(double *acc, int viseme, double w);
void vm_coart_frame_end(const struct vm_model *m, double *acc, float *weights);

#ifdef __cplusplus
}
#endif

#endif
