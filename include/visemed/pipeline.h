/* visemed — the pipeline of one voice: analyser, scheduler and encoder,
 * built and sized by one rule.  `visemed render`, every session of the
 * daemon and a game engine that embeds libvisemed run this same object, so
 * that their frames agree byte for byte.
 *
 * An utterance: push its audio (any chunk size), add its phonemes (in any
 * order within the lookahead), evaluate frames k = 0, 1, 2 ... at media time
 * k / fps.  The frame at t uses only what the horizon rule of
 * visemed/scheduler.h allows (audio and phonemes up to t + lookahead), so a
 * caller that feeds ahead of time gets the same frames as one that feeds
 * just in time.
 *
 * Recognising: with `recognise` set, the pipeline finds the phonemes in the
 * audio it is pushed (visemed/recognise.h) and hands each to the scheduler
 * when the frames reach the audio position at which it became final (the
 * frame at t sees the phonemes final by t + lookahead), so that how far
 * ahead the audio is pushed changes nothing.
 *
 * Memory: everything is allocated by vm_pipeline_new() and
 * vm_pipeline_restart(); the functions marked [RT] never allocate, but for
 * the recogniser's own work while audio is pushed to a recognising
 * pipeline.
 * Thread safety: one thread, the one that made it (as the analyser).
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_PIPELINE_H
#define VISEMED_PIPELINE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "visemed/analyser.h"
#include "visemed/model.h"
#include "visemed/phoneme.h"
#include "visemed/recognise.h"
#include "visemed/scheduler.h"

#ifdef __cplusplus
extern "C" {
#endif

struct vm_pipeline_config {
	struct vm_model *model; /* the pipeline takes a reference */
	double sample_rate_hz;  /* 8000 ... 48000 */
	double fps;             /* default model->fps */
	double lookahead_s;     /* default model->lookahead_s; 0 ... 2 */
	int emotion;            /* default model->default_emotion */
	int profile;            /* default model->default_profile (-1: auto) */
	size_t max_events;      /* phonemes queued at once; default 256 */
	/* Phonemes from the audio itself (visemed/recognise.h) instead of
	 * vm_pipeline_phoneme(); default false.  recogniser: its settings
	 * (NULL: vm_recogniser_config_init's, with recognise_method, NULL for
	 * the default, and a delay that suits frames). */
	bool recognise;
	const struct vm_recogniser_config *recogniser;
	const char *recognise_method; /* "spectral", "allphone" (recognise.h) */
};

/* The lookahead a recognising pipeline gets by default, for a recogniser
 * method (NULL: the default): a recognised phoneme is final some time after
 * its end (vm_recogniser_delay_s), and a frame can show only the phonemes
 * final by its horizon.  Measured (docs/BENCHMARKS.md, Recognition): 0.175 s
 * for spectral (99.7 % of the agreement at 0.25 s), 0.25 s for allphone. */
double vm_pipeline_recognise_lookahead_s(const char *method);

/* Fills *c with the model's defaults for audio at sample_rate_hz. */
void vm_pipeline_config_init(struct vm_pipeline_config *c, struct vm_model *model,
			     double sample_rate_hz);

struct vm_pipeline;

/* Makes a pipeline ready for its first utterance.  -EINVAL (with the
 * reason) for a bad configuration, -ENOMEM. */
int vm_pipeline_new(const struct vm_pipeline_config *c, struct vm_pipeline **out, char *why,
		    size_t why_len);
/* NULL is allowed. */
void vm_pipeline_free(struct vm_pipeline *p);

/* A new utterance under new settings (model, rate, lookahead ...): the
 * analyser is reset when the rate is unchanged, made anew otherwise, and the
 * scheduler is made anew.  On failure the pipeline keeps its previous
 * settings and may be restarted again.  Not [RT]. */
int vm_pipeline_restart(struct vm_pipeline *p, const struct vm_pipeline_config *c, char *why,
			size_t why_len);

/* Audio of the utterance, mono: 16-bit (scaled by 1/32768) or float
 * (NaN and infinities are taken as 0).  0, or -EPIPE after
 * vm_pipeline_finish().  [RT] */
int vm_pipeline_push_s16(struct vm_pipeline *p, const int16_t *samples, size_t n);
int vm_pipeline_push_f32(struct vm_pipeline *p, const float *samples, size_t n);
/* How far past the next frame to be evaluated audio may be pushed: the
 * track keeps this much for the frames still to come.  A caller whose audio
 * arrives further ahead (a producer that sends a whole file at once) holds
 * the rest back until the frames have caught up; audio pushed beyond it
 * makes the frames that need the oldest of it differ.  [RT] */
double vm_pipeline_audio_ahead_s(const struct vm_pipeline *p);

/* The audio has ended (see vm_analyser_finish).  [RT] */
void vm_pipeline_finish(struct vm_pipeline *p);

/* A phoneme [start_s, end_s] of the utterance: as vm_scheduler_add;
 * -EPERM in a recognising pipeline.  [RT] */
int vm_pipeline_phoneme(struct vm_pipeline *p, vm_phone phone, enum vm_phone_class nearest,
			double start_s, double end_s, bool *late);
/* From media time from_s on, phonemes follow `emotion`.  [RT] */
int vm_pipeline_emotion(struct vm_pipeline *p, double from_s, int emotion);

/* Evaluates frame k, at media time k / fps (k never smaller than the
 * previous call's), and encodes it: as the protocol's `frame` message with
 * seq k (vm_pipeline_frame_json) or as a CSV row.  Returns the length of
 * the text at *text, which stays valid until the next call; -EINVAL if k
 * went backwards.  *frame (may be NULL) gets the frame's numbers.  [RT] */
int vm_pipeline_frame_json(struct vm_pipeline *p, uint64_t k, const char **text,
			   const struct vm_frame_out **frame);
/* The same, its numbers only (no text): returns 0 or -EINVAL.  [RT] */
int vm_pipeline_frame(struct vm_pipeline *p, uint64_t k, const struct vm_frame_out **frame);
int vm_pipeline_frame_csv(struct vm_pipeline *p, uint64_t k, const char **text,
			  const struct vm_frame_out **frame);

/* The `ready` message of this utterance (visemed/encode.h): session and
 * pacing may be NULL, and so the sample rate is told only with a session. */
int vm_pipeline_ready_json(const struct vm_pipeline *p, const char *session, const char *pacing,
			   char *buf, size_t cap);

/* The same for frames retargeted to an output set (visemed/retarget.h):
 * its names, and its name as "output" (NULL: the model's visemes). */
struct vm_retarget;
int vm_pipeline_ready_json_output(const struct vm_pipeline *p, const char *session,
				  const char *pacing, const struct vm_retarget *output, char *buf,
				  size_t cap);

/* What those messages say, for a caller that adds to it (the daemon's
 * instance name) before vm_encode_ready(). */
struct vm_ready_info;
void vm_pipeline_ready_info(const struct vm_pipeline *p, const char *session, const char *pacing,
			    const struct vm_retarget *output, struct vm_ready_info *out);

/* The settings of the current utterance, and its parts (borrowed: valid
 * until the next restart or free). */
const struct vm_pipeline_config *vm_pipeline_config(const struct vm_pipeline *p);
const struct vm_model *vm_pipeline_model(const struct vm_pipeline *p);
struct vm_analyser *vm_pipeline_analyser(struct vm_pipeline *p);
struct vm_scheduler *vm_pipeline_scheduler(struct vm_pipeline *p);

#ifdef __cplusplus
}
#endif

#endif
