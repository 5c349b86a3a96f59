/* visemed — speech synthesis with espeak-ng as a phoneme source: the audio
 * and espeak-ng's own phoneme events with their audio positions. */
#ifndef VISEMED_TTS_H
#define VISEMED_TTS_H

#include <stddef.h>
#include <stdint.h>

struct vm_tts_opts {
	const char *voice; /* espeak-ng voice, e.g. "en-us"; NULL: "en" */
	int pitch;         /* 0-99, espeak-ng's default 50; < 0: default */
	int range;         /* pitch range 0-99; < 0: default */
	int rate_wpm;      /* 80-450; <= 0: default */
	int amplitude;     /* 0-200, default 100; < 0: default */
};

struct vm_tts_phoneme {
	char symbol[16]; /* espeak-ng mnemonic */
	double start_s, end_s;
};

struct vm_tts_result {
	int16_t *samples;
	size_t n_samples;
	int rate_hz;
	struct vm_tts_phoneme *phonemes;
	size_t n_phonemes;
};

/* Synthesises `text`.  The phoneme intervals run from each event's position
 * to the next one's; events that name no phoneme (the language switches
 * "(en)", "(cmn)" of a voice reading a foreign word) are left out.  espeak-ng stamps a voiceless stop (p, t, k) at its
 * release, after the closure; since the lips or tongue close during that
 * closure, the boundary before such a stop is moved back by the closure
 * time (50 ms, at most half of the previous phoneme).  Returns 0, or a
 * negative errno with a one-line reason.  Main thread only; espeak-ng is
 * initialised once per process. */
int vm_tts_speak(const char *text, const struct vm_tts_opts *o, struct vm_tts_result *out,
		 char *why, size_t why_len);
void vm_tts_result_free(struct vm_tts_result *r);

#endif
