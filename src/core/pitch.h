/* visemed — pitch: Boersma's autocorrelation method with a fixed-lag path
 * finder (internal to the analyser).
 *
 * The pitch stage keeps its own history of the input decimated to 8-16 kHz.
 * For each frame it lists candidates (local maxima of the window-corrected
 * autocorrelation) and advances a Viterbi search over them; a frame's path
 * is decided `lag` frames later, or at vm_pitch_finish().
 */
#ifndef VISEMED_PITCH_H
#define VISEMED_PITCH_H

#include <stdbool.h>

#include "history.h"
#include "visemed/analyser.h"

struct vm_pitch;

/* A decided frame. */
struct vm_pitch_result {
	int64_t frame;
	float f0_hz; /* 0 = unvoiced */
};

/* NULL on ENOMEM.  The configuration has been checked by the caller. */
struct vm_pitch *vm_pitch_new(const struct vm_analyser_config *c);
void vm_pitch_free(struct vm_pitch *p);
void vm_pitch_reset(struct vm_pitch *p); /* [RT] */

int vm_pitch_decimation(const struct vm_pitch *p);
int vm_pitch_lag(const struct vm_pitch *p);
/* Input samples needed before and after a frame's centre sample. */
int64_t vm_pitch_reach_before(const struct vm_pitch *p);
int64_t vm_pitch_reach_after(const struct vm_pitch *p);

/* Decimates whatever new input the history holds.  [RT] */
void vm_pitch_feed(struct vm_pitch *p, const struct vm_history *in);

/* Prefetches the path-finder state that analysing the next frame will
 * touch: with many sessions per core it is cold by the time a session's
 * next chunk arrives.  No effect on any value.  [RT] */
void vm_pitch_prefetch(const struct vm_pitch *p);

/* True when the decimated history covers the frame centred on input sample
 * `centre`.  [RT] */
bool vm_pitch_can_analyse(const struct vm_pitch *p, int64_t centre);

/* Analyses the next frame (centred on input sample `centre`) and advances the
 * path finder.  Writes the frame decided by it, if any, to *out and returns
 * 1, else 0.  [RT] */
int vm_pitch_analyse(struct vm_pitch *p, int64_t centre, struct vm_pitch_result *out);

/* Decides every frame still pending, oldest first, into out[] (room for
 * vm_pitch_lag() + 1).  Returns how many.  [RT] */
int vm_pitch_finish(struct vm_pitch *p, struct vm_pitch_result *out);

#endif
