/* visemed — speech from text with espeak-ng, streamed: the audio and
 * espeak-ng's own phoneme events of one text, handed over in pieces while
 * synthesis goes on in a worker thread, so that a caller on an event loop
 * never waits for espeak-ng.
 *
 * espeak-ng is one engine per process: a single worker thread synthesises
 * the texts in the order they were given, each in one espeak_Synth call (so
 * that the audio equals what `visemed say` makes of the same text).  A text
 * waiting behind another starts when that one is synthesised (espeak-ng
 * runs at some 50-100 times real time).
 *
 * Phonemes: espeak-ng stamps an event at each phoneme's audio position; a
 * phoneme lasts until the next one's, and a voiceless stop (p, t, k), which
 * espeak-ng stamps at its release, takes the closure before it (50 ms, at
 * most half of the previous phoneme).  A phoneme is handed over once the
 * next one's position is known (the last at the end).
 *
 * Threads: vm_speech_* are called from one thread (the caller's, e.g. the
 * daemon's loop); they take the object's mutex for a copy, never for
 * synthesis.  Built with espeak-ng only (VM_HAVE_SPEECH in the build).
 */
#ifndef VISEMED_SPEECH_H
#define VISEMED_SPEECH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

struct vm_speech_opts {
	const char *voice; /* espeak-ng voice name ("en-us"); NULL: "en-us" */
	int rate_wpm;      /* 80-450; <= 0: espeak-ng's default (175) */
	int pitch;         /* 0-99; < 0: espeak-ng's default (50) */
};

struct vm_speech_phoneme {
	char symbol[16]; /* espeak-ng mnemonic (alphabet espeak) */
	double start_s, end_s;
};

struct vm_speech;

/* The rate of espeak-ng's audio (22050 Hz), initialising espeak-ng once if
 * need be; a negative errno with a reason when it cannot be. */
int vm_speech_rate_hz(char *why, size_t why_len);

/* Queues `text` (copied) for synthesis.  The voice is checked at once
 * (-ENOENT: espeak-ng has none of that name); empty text is -EINVAL.
 * Returns 0 and the object in *out, or a negative errno with a reason. */
int vm_speech_new(const char *text, const struct vm_speech_opts *o, struct vm_speech **out,
		  char *why, size_t why_len);

/* Takes up to n samples synthesised and not yet taken.  Returns the count. */
size_t vm_speech_audio(struct vm_speech *s, int16_t *x, size_t n);
/* Samples synthesised so far and not yet taken. */
size_t vm_speech_audio_ready(struct vm_speech *s);
/* The next final phoneme: 1 and *out, or 0 when none is final yet. */
int vm_speech_phoneme(struct vm_speech *s, struct vm_speech_phoneme *out);
/* Media time up to which every phoneme starting before it has been handed
 * over or is final (the whole text: INFINITY once synthesis ended). */
double vm_speech_phonemes_known_s(struct vm_speech *s);
/* True once synthesis ended; *err then 0 or a negative errno (why). */
bool vm_speech_done(struct vm_speech *s, int *err, char *why, size_t why_len);
/* Cancels what is not synthesised yet and frees s (the worker lets go of
 * it when it has finished with it).  NULL is allowed. */
void vm_speech_free(struct vm_speech *s);

#ifdef __cplusplus
}
#endif

#endif
