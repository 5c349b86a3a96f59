/* visemed — the phone recogniser's back ends (internal to libvisemed).
 *
 * recognise.c keeps the public interface of include/visemed/recognise.h and
 * picks a back end by the configuration's `method`:
 *   - "spectral" (recognise_spectral.c, always built): a small neural
 *     classifier over MFCC frames, trained on espeak-ng speech by
 *     scripts/train-spectral.py, its weights in config/spectral.json;
 *   - "allphone" (recognise_pocketsphinx.c, PocketSphinx's allphone
 *     search; recognise_none.c in a build without it, whose constructor
 *     says what to install).
 * Each back end is one `struct vm_recogniser_ops`; the functions have the
 * meanings and error convention of the public ones they stand behind. */
#ifndef VISEMED_RECOGNISE_BACKEND_H
#define VISEMED_RECOGNISE_BACKEND_H

#include "visemed/recognise.h"

/* The stream's state of the public functions (a push after finish is
 * -EPIPE, an error sticks until a reset, a second finish does nothing, bad
 * arguments are -EINVAL) is kept by recognise.c: a back end's push, finish
 * and reset are called only on a stream they may work on. */
struct vm_recogniser_ops {
	const char *name;
	int (*make)(const struct vm_recogniser_config *c, void **impl, char *why, size_t why_len);
	void (*destroy)(void *impl);
	int (*reset)(void *impl);
	/* n samples: f (float) or else s (16-bit) */
	int (*push)(void *impl, const float *f, const int16_t *s, size_t n);
	int (*finish)(void *impl);
	int (*next)(void *impl, struct vm_recognised *out);
	double (*delay_s)(const void *impl);
};

extern const struct vm_recogniser_ops vm_recogniser_spectral_ops;
extern const struct vm_recogniser_ops vm_recogniser_allphone_ops;

#endif
