/* visemed — espeak-ng's text-to-phoneme (see g2p.h). */
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "g2p.h"

#ifdef VM_HAVE_ESPEAK
#include <espeak-ng/speak_lib.h>

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int rate; /* espeak-ng's sample rate once initialised; 0: not yet */
static char current_voice[64];

void vm_espeak_lock(void)
{
	pthread_mutex_lock(&lock);
}

void vm_espeak_unlock(void)
{
	pthread_mutex_unlock(&lock);
}

int vm_espeak_init_locked(void)
{
	if (!rate) {
		/* Initialising resets espeak-ng: not when the program already has
		 * (src/cli/tts.c: a voice is selected); its rate is 22050 Hz */
		const espeak_VOICE *v = espeak_GetCurrentVoice();
		rate = v && v->name && v->name[0]
			       ? 22050
			       : espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, VM_ESPEAK_CHUNK_MS, NULL,
						   espeakINITIALIZE_PHONEME_EVENTS |
							   espeakINITIALIZE_DONT_EXIT);
	}
	if (rate <= 0) {
		rate = 0;
		return -EIO;
	}
	return rate;
}

int vm_espeak_voice_locked(const char *voice)
{
	if (!strcmp(current_voice, voice))
		return 0;
	current_voice[0] = '\0';
	if (espeak_SetVoiceByName(voice) != EE_OK)
		return -ENOENT;
	snprintf(current_voice, sizeof current_voice, "%s", voice);
	return 0;
}

int vm_g2p_espeak(const char *text, const char *voice, bool *voice_set, char *out, size_t cap)
{
	if (!cap)
		return -EINVAL;
	out[0] = '\0';
	(void)voice_set; /* the gate remembers the voice (another user may change it) */
	vm_espeak_lock();
	int e = vm_espeak_init_locked();
	if (e >= 0)
		e = vm_espeak_voice_locked(voice ? voice : "en-us");
	if (e < 0) {
		vm_espeak_unlock();
		return e;
	}
	*voice_set = true;
	size_t used = 0;
	int n = 0;
	const void *p = text;
	while (p) {
		/* mnemonics separated by spaces (bits 8-23: the separator) */
		const char *s = espeak_TextToPhonemes(&p, espeakCHARS_UTF8, ' ' << 8);
		if (!s)
			break;
		while (*s) {
			while (*s == ' ')
				s++;
			size_t len = strcspn(s, " ");
			if (len && used + len + 2 <= cap) {
				if (used)
					out[used++] = ' ';
				memcpy(out + used, s, len);
				used += len;
				out[used] = '\0';
				n++;
			}
			s += len;
		}
	}
	vm_espeak_unlock();
	return n;
}
#else
int vm_g2p_espeak(const char *text, const char *voice, bool *voice_set, char *out, size_t cap)
{
	(void)text;
	(void)voice;
	(void)voice_set;
	if (cap)
		out[0] = '\0';
	return -ENOSYS;
}
#endif
