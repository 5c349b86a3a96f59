/* visemed — the incremental co-articulation scheduler.
 *
 * The scheduler takes phoneme events a piece at a time, in any order within
 * the lookahead window, and is evaluated at increasing media times.  It reads
 * the pitch/intensity track from an analyser that the caller feeds with the
 * same session's audio.
 *
 * The rule that makes offline and live output identical: the frame for
 * media time t uses only
 *   - phoneme events whose start is at most t + lookahead, and
 *   - analysis frames that need no audio past t + lookahead (centre at most
 *     t + lookahead - vm_analyser_latency_s()),
 * whatever else has already arrived.  So `visemed render` (which feeds audio
 * and events as it goes) and `visemed serve` (which gets them from the
 * network, often ahead of time) produce the same frames when the input
 * arrives in time; input that arrives late changes later frames only.
 *
 * Memory: everything is sized at creation (max_events events, the analyser's
 * history); evaluation never allocates.  Events whose viseme has ended fall
 * out of the queue, so an utterance of any length runs in bounded memory.
 *
 * Thread safety: one thread at a time, like the analyser it reads.
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_SCHEDULER_H
#define VISEMED_SCHEDULER_H

#include <stdbool.h>
#include <stddef.h>

#include "visemed/analyser.h"
#include "visemed/model.h"
#include "visemed/phoneme.h"

#ifdef __cplusplus
extern "C" {
#endif

struct vm_scheduler_config {
	const struct vm_model *model; /* borrowed; must outlive the scheduler */
	double lookahead_s;           /* default: model->lookahead_s */
	int emotion;                  /* index into model->emotions */
	int profile;                  /* index into model->profiles, -1 = auto */
	size_t max_events;            /* queue capacity; default 256 */
	/* Rejects events starting more than this after the newest frame
	 * evaluated (a client far ahead of the audio); default 30 s. */
	double max_ahead_s;
	double max_phoneme_s; /* longest accepted phoneme; default 10 s */
};

/* Fills defaults from the model. */
void vm_scheduler_config_init(struct vm_scheduler_config *c, const struct vm_model *model);

struct vm_scheduler;

/* Creates a scheduler reading `analyser` (borrowed, must outlive it).
 * Returns 0, -EINVAL (bad configuration) or -ENOMEM.  Not [RT]. */
int vm_scheduler_new(const struct vm_scheduler_config *c, struct vm_analyser *analyser,
		     struct vm_scheduler **out);
void vm_scheduler_free(struct vm_scheduler *s);

/* Back to an empty timeline (after vm_analyser_reset of its analyser). [RT] */
void vm_scheduler_reset(struct vm_scheduler *s);

/* Adds a phoneme [start_s, end_s] in media time.  `phone` may be
 * VM_PHONE_UNKNOWN, with `nearest` its likely class (see the model's unknown
 * policy).  An event that starts before the newest frame already evaluated
 * plus the lookahead is accepted but marked late (*late = true, when
 * non-NULL): frames already produced cannot change.  Returns 0, or
 *   -EINVAL  a bad time: NaN, infinite, negative, end before start, too long
 *   -EEXIST  it overlaps an event already queued
 *   -ETIME   too late: its viseme would already be over
 *   -ERANGE  it starts more than max_ahead_s after the newest frame
 *   -ENOSPC  the queue is full
 * [RT] */
int vm_scheduler_add(struct vm_scheduler *s, vm_phone phone, enum vm_phone_class nearest,
		     double start_s, double end_s, bool *late);

/* One line on an error of vm_scheduler_add, for people. */
const char *vm_scheduler_error_text(int err);

/* From media time from_s on, phonemes starting then or later follow
 * `emotion`.  Returns 0, or -EINVAL for a bad index or time.  [RT] */
int vm_scheduler_set_emotion(struct vm_scheduler *s, double from_s, int emotion);

/* The output of one frame. */
struct vm_frame_out {
	double t_s;         /* media time */
	float *weights;     /* caller's array of model->n_visemes */
	float f0_hz;        /* analysis frame at t (0 unvoiced or unknown) */
	float intensity_db; /* -300 when unknown */
	bool audio_known;   /* the analysis frame at t was available */
};

/* Evaluates the frame at media time t_s (never earlier than the previous
 * call).  Writes model->n_visemes weights, each in [0, 1].  Returns 0, or
 * -EINVAL if t_s went backwards.  [RT] */
int vm_scheduler_frame(struct vm_scheduler *s, double t_s, struct vm_frame_out *out);

/* Counters, for logs and metrics. */
struct vm_scheduler_stats {
	size_t queued;       /* events in the queue now */
	size_t accepted, late, deleted, unknown;
	struct {
		size_t bad_time, overlap, too_late, too_early, queue_full;
	} rejected;
};
void vm_scheduler_stats(const struct vm_scheduler *s, struct vm_scheduler_stats *out);

double vm_scheduler_lookahead_s(const struct vm_scheduler *s);

#ifdef __cplusplus
}
#endif

#endif
