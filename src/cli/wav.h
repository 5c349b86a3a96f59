/* visemed — WAV files through libsndfile (command-line programs only). */
#ifndef VISEMED_WAVIO_H
#define VISEMED_WAVIO_H

#include <stddef.h>
#include <stdint.h>

struct vm_wav;

/* Opens a mono WAV of 16-bit PCM or 32-bit float at 8-48 kHz.  On failure
 * returns a negative errno and writes a one-line reason (without the path)
 * to why[0..why_len). */
int vm_wav_open(const char *path, struct vm_wav **out, char *why, size_t why_len);
double vm_wav_rate_hz(const struct vm_wav *w);
uint64_t vm_wav_frames(const struct vm_wav *w);
/* Reads up to n samples, scaled to -1..1 (16-bit: x / 32768).  Returns the
 * count, 0 at the end. */
size_t vm_wav_read(struct vm_wav *w, float *x, size_t n);
void vm_wav_close(struct vm_wav *w);

/* Writes mono 16-bit PCM.  Returns 0 or a negative errno with a reason. */
int vm_wav_write_s16(const char *path, const int16_t *x, size_t n, int rate_hz, char *why,
		     size_t why_len);

#endif
