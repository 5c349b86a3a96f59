/* visemed — encoding for the outside: the protocol's JSON messages
 * (docs/PROTOCOL.md: frame, ready, ended, error) and CSV rows.  `visemed
 * render` and the daemon write every message with these functions, so their
 * bytes agree.
 *
 * Each writes into the caller's buffer, NUL-terminated, and returns the
 * length written or -ENOSPC when cap is too small.  Allocation-free.  [RT]
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_ENCODE_H
#define VISEMED_ENCODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "visemed/model.h"
#include "visemed/scheduler.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Digits after the decimal point of weights and times: 1e-6 resolution. */
#define VM_ENCODE_DECIMALS 6
/* Weights are written within +-this (an output set's ranges are too). */
#define VM_ENCODE_WEIGHT_MAX 1000.0f

/* Digits after the decimal point of the frame message's f0_hz and
 * intensity_db. */
#define VM_ENCODE_AUDIO_DECIMALS 2

/* {"type":"frame","seq":S,"t":T,"w":[...]} plus "f0_hz" and "intensity_db"
 * when with_audio. */
int vm_encode_frame_json(char *buf, size_t cap, uint64_t seq, const struct vm_frame_out *f,
			 int n_weights, bool with_audio);

/* time_s,f0_hz,intensity_db,w0,w1,...\n */
int vm_encode_frame_csv(char *buf, size_t cap, const struct vm_frame_out *f, int n_weights);

/* The CSV header: time_s,f0_hz,intensity_db, then the model's viseme names. */
int vm_encode_csv_header(char *buf, size_t cap, const struct vm_model *m);

/* The same with an output set's target names (visemed/retarget.h). */
struct vm_retarget;
int vm_encode_csv_header_output(char *buf, size_t cap, const struct vm_retarget *r);

/* v as the encoder writes it with `decimals` digits: rounded half away
 * from zero, 0 when not finite or 1e12 or more. */
double vm_encode_rounded(double v, int decimals);

/* Room a frame message or CSV row of n weights needs at most. */
size_t vm_encode_frame_max(int n_weights);

/* What `ready` says of an utterance.  The optional fields are left out of
 * the message when NULL (or 0 for the rate): `visemed render --format json`
 * has no session, pacing or sample rate to tell. */
struct vm_ready_info {
	const struct vm_model *model; /* "names": its visemes, in order */
	/* Optional: the output set (visemed/retarget.h) whose names the frames
	 * carry instead, told as "output" unless it is the default set. */
	const struct vm_retarget *output;
	double fps;
	double lookahead_s;
	const char *session;   /* optional */
	const char *instance;  /* optional: the daemon's name (its "instance") */
	const char *pacing;    /* optional: "realtime" or "asap" */
	double sample_rate_hz; /* optional */
	const char *phonemes;  /* optional: "recognize" when found in the audio */
};
int vm_encode_ready(char *buf, size_t cap, const struct vm_ready_info *r);

/* {"type":"ended","frames":N,"duration_s":D,"reason":R}; with reason NULL
 * just {"type":"ended"}. */
int vm_encode_ended(char *buf, size_t cap, uint64_t frames, double duration_s,
		    const char *reason);

/* {"type":"error","code":C,"message":M,"fatal":F}: the message escaped and
 * cut to fit (between characters).  Every string these functions write is
 * valid UTF-8: a byte of the text that is not part of a well-formed UTF-8
 * character (a client's, or one cut short by the caller) becomes U+FFFD. */
int vm_encode_error(char *buf, size_t cap, const char *code, const char *message, bool fatal);

#ifdef __cplusplus
}
#endif

#endif
