/* visemed — audio files through libsndfile (command-line programs only):
 * the one reader of render, analyse and align. */
#ifndef VISEMED_WAVIO_H
#define VISEMED_WAVIO_H

#include <stddef.h>
#include <stdint.h>

struct vm_wav;

/* The rates the pipeline takes; a file outside them is resampled to the
 * nearer end (libsoxr, README "Dependencies and why"). */
#define VM_WAV_MIN_RATE_HZ 8000
#define VM_WAV_MAX_RATE_HZ 48000

/* Opens any file libsndfile reads (WAV, FLAC, Ogg Vorbis, Opus, MP3, AIFF
 * ...) in any of its encodings (8/16/24/32-bit, float, u-law ...).  Several
 * channels are averaged to one; a rate outside 8-48 kHz is resampled.  On
 * failure returns a negative errno and writes a one-line reason (without
 * the path) to why[0..why_len). */
int vm_wav_open(const char *path, struct vm_wav **out, char *why, size_t why_len);
/* The rate of the samples vm_wav_read gives (after resampling). */
double vm_wav_rate_hz(const struct vm_wav *w);
/* How many samples vm_wav_read gives in all (after resampling). */
uint64_t vm_wav_frames(const struct vm_wav *w);
/* What was done to the file to make it mono 8-48 kHz ("2 channels averaged
 * to mono; 96000 Hz resampled to 48000 Hz"), for a warning line; NULL when
 * nothing was.  Owned by w. */
const char *vm_wav_note(const struct vm_wav *w);
/* Reads up to n samples, scaled to -1..1 (16-bit: x / 32768).  Returns the
 * count, 0 at the end. */
size_t vm_wav_read(struct vm_wav *w, float *x, size_t n);
void vm_wav_close(struct vm_wav *w);

/* Writes mono 16-bit PCM.  Returns 0 or a negative errno with a reason. */
int vm_wav_write_s16(const char *path, const int16_t *x, size_t n, int rate_hz, char *why,
		     size_t why_len);

#endif
