/* visemed — espeak-ng's text-to-phoneme (see g2p.h). */
#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "g2p.h"

#ifdef VM_HAVE_ESPEAK
#include <espeak-ng/speak_lib.h>

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static bool initialised;

int vm_g2p_espeak(const char *text, const char *voice, bool *voice_set, char *out, size_t cap)
{
	if (!cap)
		return -EINVAL;
	out[0] = '\0';
	pthread_mutex_lock(&lock);
	if (!initialised) {
		/* Initialising resets espeak-ng, so not when the program has
		 * already (a voice is selected). */
		const espeak_VOICE *v = espeak_GetCurrentVoice();
		initialised = (v && v->name && v->name[0]) ||
			      espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL,
						espeakINITIALIZE_PHONEME_EVENTS |
							espeakINITIALIZE_DONT_EXIT) > 0;
	}
	if (!initialised) {
		pthread_mutex_unlock(&lock);
		return -EIO;
	}
	if (!*voice_set) {
		if (espeak_SetVoiceByName(voice ? voice : "en-us") != EE_OK) {
			pthread_mutex_unlock(&lock);
			return -ENOENT;
		}
		*voice_set = true;
	}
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
	pthread_mutex_unlock(&lock);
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
