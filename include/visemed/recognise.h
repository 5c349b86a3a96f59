/* visemed — phonemes found in the audio itself: a phone recogniser that
 * turns a mono PCM stream, pushed in chunks of any size, into timed phoneme
 * events, incrementally, for audio that comes with no phonemes (a
 * microphone, a recorded line without its timings).
 *
 * Determinism: what the recogniser reports is a function of the samples
 * pushed only, never of how they were cut into chunks: it works in blocks
 * of its own and decides after each block.  So `visemed render` and a live
 * session, fed the same audio, get the same phonemes at the same audio
 * positions.
 *
 * Finality: a phoneme is reported once the recogniser will not change it,
 * `known_s` (the audio position at which it became final) is at most
 * vm_recogniser_delay_s() past its end for all but rare cases, and phonemes
 * come in time order without overlap.  vm_recogniser_finish() makes the
 * rest final.
 *
 * Back ends (the configuration's `method`): recognise_spectral.c, the
 * default, a classifier of the viseme class of each 10 ms of audio (English
 * phones; trained on espeak-ng voices by scripts/train-spectral.py), and
 * recognise_pocketsphinx.c, PocketSphinx's allphone search on Debian's
 * pocketsphinx-en-us model (US English phones), which a build without
 * PocketSphinx replaces by recognise_none.c (vm_recogniser_new() fails with
 * -ENOSYS for it).
 *
 * Memory and time: allocation happens in vm_recogniser_new() and, for
 * allphone, while audio is pushed (the decoder's lattice grows with the
 * utterance; it is restarted at pauses), so the recogniser is not [RT]; its
 * cost per second of audio is in docs/BENCHMARKS.md.  One thread at a
 * time.
 *
 * Errors follow the convention of visemed/visemed.h.
 */
#ifndef VISEMED_RECOGNISE_H
#define VISEMED_RECOGNISE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

struct vm_recogniser_config {
	double sample_rate_hz; /* of the audio pushed, 8000 ... 48000 */
	/* How: "spectral" (the default; every build): a small neural network
	 * over MFCC frames that names the viseme class of each 10 ms and
	 * calls a phoneme final 80 ms after its end, whatever delay_s says;
	 * "allphone": PocketSphinx's phone search (builds with PocketSphinx
	 * and Debian's pocketsphinx-en-us).  docs/BENCHMARKS.md compares them.
	 * NULL: the default. */
	const char *method;
	/* The acoustic model's folder (or the package folder above it) and the
	 * phone language model; NULL: Debian's pocketsphinx-en-us
	 * (/usr/share/pocketsphinx/model/en-us/en-us, en-us-phone.lm.bin). */
	const char *model_dir;
	const char *phone_lm;
	/* How long after a phoneme's end the recogniser waits before it calls
	 * the phoneme final (the search may still move it until then).
	 * Default 0.2 s: 97-98 % of phonemes are then as a 30 s wait would
	 * have them.  A pipeline uses 0.1 s, which its frames prefer
	 * (pipeline.c says why). */
	double delay_s;
};

/* One recognised phoneme, ARPAbet without stress ("AA", "P", "SIL"). */
struct vm_recognised {
	char symbol[8];
	double start_s, end_s; /* media time from the first sample pushed */
	double known_s;        /* the audio position at which it became final */
};

void vm_recogniser_config_init(struct vm_recogniser_config *c, double sample_rate_hz);

struct vm_recogniser;

/* -EINVAL for a bad configuration, -ENOENT when the model is not installed
 * (the reason names the path and the Debian package), -ENOSYS in a build
 * without a recogniser, -ENOMEM. */
int vm_recogniser_new(const struct vm_recogniser_config *c, struct vm_recogniser **out,
		      char *why, size_t why_len);
void vm_recogniser_free(struct vm_recogniser *r);

/* Back to a new stream (media time 0 again), keeping the model. */
int vm_recogniser_reset(struct vm_recogniser *r);

/* Appends audio: float full scale 1, or 16-bit.  0, or -EPIPE after
 * vm_recogniser_finish(), -ENOMEM. */
int vm_recogniser_push_f32(struct vm_recogniser *r, const float *x, size_t n);
int vm_recogniser_push_s16(struct vm_recogniser *r, const int16_t *x, size_t n);

/* The audio has ended: every phoneme becomes final. */
int vm_recogniser_finish(struct vm_recogniser *r);

/* Takes the oldest final phoneme not taken yet: returns 1 and *out, or 0
 * when there is none (yet). */
int vm_recogniser_next(struct vm_recogniser *r, struct vm_recognised *out);

/* The configured delay (see delay_s). */
double vm_recogniser_delay_s(const struct vm_recogniser *r);

#ifdef __cplusplus
}
#endif

#endif
