/* visemed — short-term intensity, as Praat's "To Intensity" (internal). */
#ifndef VISEMED_INTENSITY_H
#define VISEMED_INTENSITY_H

#include "history.h"

struct vm_intensity;

/* Window of 6.4 / f0_min_hz seconds at sample_rate_hz.  NULL on ENOMEM. */
struct vm_intensity *vm_intensity_new(double sample_rate_hz, double f0_min_hz);
void vm_intensity_free(struct vm_intensity *in);

/* Samples needed on each side of a frame's centre sample. */
int64_t vm_intensity_half_window(const struct vm_intensity *in);

/* Intensity in dB (re 2e-5, full scale = 1) of the window centred on sample
 * `centre`; samples centre - half .. centre + half must be in the history.
 * -300 for digital silence, as Praat.  [RT] */
float vm_intensity_frame(struct vm_intensity *in, const struct vm_history *h, int64_t centre);

#endif
