/* visemed — espeak-ng as a phoneme source (see tts.h). */
#include <errno.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <espeak-ng/speak_lib.h>

#include "tts.h"

#define CLOSURE_S 0.05

struct collect {
	int16_t *samples;
	size_t n, cap;
	struct vm_tts_phoneme *ph;
	int *ph_sample;
	size_t n_ph, cap_ph;
	bool oom;
};

static struct collect *current;

/* A phoneme event that names no phoneme: espeak-ng's language switches
 * "(en)", "(cmn)" (a voice reading a word of another language), and empty
 * or mark-only mnemonics.  They are dropped, so that the phoneme before
 * lasts until the next real one. */
static bool not_a_phoneme(const char *s)
{
	if (s[0] == '(')
		return true;
	for (; *s; s++)
		if (!strchr("'\",:=%|", *s))
			return false;
	return true;
}

static int on_synth(short *wav, int num, espeak_EVENT *ev)
{
	struct collect *c = current;
	if (num > 0 && wav) {
		if (c->n + (size_t)num > c->cap) {
			size_t cap = c->cap ? c->cap * 2 : 1 << 16;
			while (cap < c->n + (size_t)num)
				cap *= 2;
			int16_t *p = realloc(c->samples, cap * sizeof *p);
			if (!p) {
				c->oom = true;
				return 1;
			}
			c->samples = p;
			c->cap = cap;
		}
		memcpy(c->samples + c->n, wav, (size_t)num * sizeof *wav);
		c->n += (size_t)num;
	}
	for (; ev && ev->type != espeakEVENT_LIST_TERMINATED; ev++) {
		if (ev->type != espeakEVENT_PHONEME)
			continue;
		if (c->n_ph == c->cap_ph) {
			size_t cap = c->cap_ph ? c->cap_ph * 2 : 256;
			struct vm_tts_phoneme *p = realloc(c->ph, cap * sizeof *p);
			int *s = realloc(c->ph_sample, cap * sizeof *s);
			if (p)
				c->ph = p;
			if (s)
				c->ph_sample = s;
			if (!p || !s) {
				c->oom = true;
				return 1;
			}
			c->cap_ph = cap;
		}
		struct vm_tts_phoneme *p = &c->ph[c->n_ph];
		memset(p, 0, sizeof *p);
		memcpy(p->symbol, ev->id.string, sizeof ev->id.string);
		p->symbol[sizeof ev->id.string] = '\0';
		if (not_a_phoneme(p->symbol))
			continue;
		c->ph_sample[c->n_ph++] = ev->sample;
	}
	return 0;
}

static bool is_voiceless_stop(const char *s)
{
	return !strcmp(s, "p") || !strcmp(s, "t") || !strcmp(s, "k");
}

int vm_tts_speak(const char *text, const struct vm_tts_opts *o, struct vm_tts_result *out,
		 char *why, size_t why_len)
{
	static int rate = 0;
	if (!rate) {
		rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL,
					 espeakINITIALIZE_PHONEME_EVENTS |
						 espeakINITIALIZE_DONT_EXIT);
		if (rate <= 0) {
			snprintf(why, why_len, "espeak-ng failed to initialise (is espeak-ng-data "
					       "installed?)");
			rate = 0;
			return -EIO;
		}
	}
	const char *p = text;
	while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')
		p++;
	if (!*p) {
		snprintf(why, why_len, "nothing to say: the text is empty");
		return -EINVAL;
	}
	const char *voice = o->voice ? o->voice : "en";
	if (espeak_SetVoiceByName(voice) != EE_OK) {
		snprintf(why, why_len, "espeak-ng has no voice '%s' (espeak-ng --voices lists them)",
			 voice);
		return -ENOENT;
	}
	if (o->pitch >= 0)
		espeak_SetParameter(espeakPITCH, o->pitch, 0);
	if (o->range >= 0)
		espeak_SetParameter(espeakRANGE, o->range, 0);
	if (o->rate_wpm > 0)
		espeak_SetParameter(espeakRATE, o->rate_wpm, 0);
	if (o->amplitude >= 0)
		espeak_SetParameter(espeakVOLUME, o->amplitude, 0);

	struct collect c = {0};
	current = &c;
	espeak_SetSynthCallback(on_synth);
	espeak_ERROR e = espeak_Synth(text, strlen(text) + 1, 0, POS_CHARACTER, 0,
				      espeakCHARS_UTF8, NULL, NULL);
	espeak_Synchronize();
	current = NULL;
	if (e != EE_OK || c.oom || c.n == 0 || c.n_ph == 0) {
		snprintf(why, why_len, "%s",
			 c.oom ? "out of memory" : "espeak-ng produced no speech for this text");
		free(c.samples);
		free(c.ph);
		free(c.ph_sample);
		return c.oom ? -ENOMEM : -EINVAL;
	}
	bool speech = false;
	for (size_t i = 0; i < c.n_ph && !speech; i++)
		speech = c.ph[i].symbol[0] != '_';
	if (!speech) {
		snprintf(why, why_len, "espeak-ng produced only pauses for this text");
		free(c.samples);
		free(c.ph);
		free(c.ph_sample);
		return -EINVAL;
	}
	/* Intervals from consecutive positions. */
	for (size_t i = 0; i < c.n_ph; i++) {
		double s = (double)c.ph_sample[i] / rate;
		double next = i + 1 < c.n_ph ? (double)c.ph_sample[i + 1] / rate
					     : (double)c.n / rate;
		c.ph[i].start_s = s;
		c.ph[i].end_s = next > s ? next : s;
	}
	/* Voiceless stops: the closure belongs to the stop. */
	for (size_t i = 1; i < c.n_ph; i++) {
		if (!is_voiceless_stop(c.ph[i].symbol))
			continue;
		double prev = c.ph[i - 1].end_s - c.ph[i - 1].start_s;
		double shift = prev / 2 < CLOSURE_S ? prev / 2 : CLOSURE_S;
		c.ph[i - 1].end_s -= shift;
		c.ph[i].start_s -= shift;
	}
	free(c.ph_sample);
	*out = (struct vm_tts_result){
		.samples = c.samples,
		.n_samples = c.n,
		.rate_hz = rate,
		.phonemes = c.ph,
		.n_phonemes = c.n_ph,
	};
	return 0;
}

void vm_tts_result_free(struct vm_tts_result *r)
{
	free(r->samples);
	free(r->phonemes);
	r->samples = NULL;
	r->phonemes = NULL;
}
