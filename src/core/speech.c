/* visemed — espeak-ng streamed from a worker thread (visemed/speech.h).
 *
 * Locks: `engine` guards the queue of texts and espeak-ng's one-time
 * initialisation; each object's `m` guards what the worker appends (audio,
 * events) and what the caller takes.  The worker holds no lock while
 * espeak-ng synthesises, only for each append, so the caller's loop never
 * waits for synthesis. */
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <espeak-ng/speak_lib.h>

#include "g2p.h"
#include "visemed/speech.h"

#define CLOSURE_S 0.05 /* as tts.c: the closure of a voiceless stop */
#define MAX_VOICES 512

struct vm_speech {
	pthread_mutex_t m;
	int refs; /* the caller's and, while queued or synthesising, the worker's */
	bool cancel, done;
	int err;
	char why[160];
	char *text;
	char voice[64];
	int rate_wpm, pitch;
	int16_t *audio;
	size_t n_audio, cap_audio, taken;
	/* espeak-ng's phoneme events as they came */
	char (*ev_symbol)[16];
	int *ev_sample;
	size_t n_ev, cap_ev;
	/* the caller's side: the next phoneme to hand over and its start (the
	 * closure of a stop already taken off) */
	size_t next_ph;
	double next_start_s;
	struct vm_speech *queue_next;
};

static pthread_mutex_t engine = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t engine_cv = PTHREAD_COND_INITIALIZER;
static struct vm_speech *queue_head, *queue_tail;
static bool worker_up;
static int engine_rate; /* 0: not initialised */
static struct vm_speech *synthesising; /* the worker's current text */
/* the voices' names and languages, lower case, for the check at new */
static char voice_names[MAX_VOICES][48];
static size_t n_voice_names;

static void add_voice_name(const char *name)
{
	if (n_voice_names == MAX_VOICES || !name || !*name)
		return;
	char *d = voice_names[n_voice_names];
	snprintf(d, sizeof voice_names[0], "%s", name);
	for (char *p = d; *p; p++)
		*p = (char)(*p >= 'A' && *p <= 'Z' ? *p + 32 : *p);
	n_voice_names++;
}

/* With `engine` held; espeak-ng through the library's one gate (g2p.h). */
static int engine_init(char *why, size_t why_len)
{
	if (engine_rate)
		return 0;
	vm_espeak_lock();
	int rate = vm_espeak_init_locked();
	if (rate <= 0) {
		vm_espeak_unlock();
		snprintf(why, why_len, "espeak-ng failed to initialise (is espeak-ng-data installed?)");
		return -EIO;
	}
	/* espeak-ng takes a voice's name, its file's name, or a language */
	const espeak_VOICE **v = espeak_ListVoices(NULL);
	for (; v && *v; v++) {
		add_voice_name((*v)->name);
		const char *id = (*v)->identifier;
		if (id) {
			add_voice_name(id);
			const char *slash = strrchr(id, '/');
			if (slash)
				add_voice_name(slash + 1);
		}
		/* languages: a priority byte, then a NUL-terminated name, ... */
		for (const char *l = (*v)->languages; l && *l; l += strlen(l + 1) + 2)
			add_voice_name(l + 1);
	}
	vm_espeak_unlock();
	engine_rate = rate;
	return 0;
}

int vm_speech_rate_hz(char *why, size_t why_len)
{
	pthread_mutex_lock(&engine);
	int e = engine_init(why, why_len);
	pthread_mutex_unlock(&engine);
	return e < 0 ? e : engine_rate;
}

static bool known_voice(const char *name)
{
	char low[64];
	snprintf(low, sizeof low, "%s", name);
	char *plus = strchr(low, '+'); /* a variant: en-us+f3 */
	if (plus)
		*plus = '\0';
	for (size_t i = 0; i < n_voice_names; i++)
		if (!strcasecmp(voice_names[i], low))
			return true;
	return false;
}

static void unref(struct vm_speech *s)
{
	pthread_mutex_lock(&s->m);
	bool last = --s->refs == 0;
	pthread_mutex_unlock(&s->m);
	if (!last)
		return;
	pthread_mutex_destroy(&s->m);
	free(s->text);
	free(s->audio);
	free(s->ev_symbol);
	free(s->ev_sample);
	free(s);
}

/* espeak-ng's callback, on the worker: appends a piece of audio and its
 * events.  Returns 1 (stop) when the caller has let go, or out of memory. */
static int on_synth(short *wav, int num, espeak_EVENT *ev)
{
	struct vm_speech *s = synthesising;
	int stop = 0;
	pthread_mutex_lock(&s->m);
	if (s->cancel) {
		stop = 1;
		goto out;
	}
	/* events first: each carries its position, the audio follows */
	for (; ev && ev->type != espeakEVENT_LIST_TERMINATED; ev++) {
		if (ev->type != espeakEVENT_PHONEME)
			continue;
		if (s->n_ev == s->cap_ev) {
			size_t cap = s->cap_ev ? s->cap_ev * 2 : 256;
			char (*sym)[16] = realloc(s->ev_symbol, cap * sizeof *sym);
			if (sym)
				s->ev_symbol = sym;
			int *pos = realloc(s->ev_sample, cap * sizeof *pos);
			if (pos)
				s->ev_sample = pos;
			if (!sym || !pos) {
				s->err = -ENOMEM;
				stop = 1;
				goto out;
			}
			s->cap_ev = cap;
		}
		memset(s->ev_symbol[s->n_ev], 0, sizeof s->ev_symbol[0]);
		memcpy(s->ev_symbol[s->n_ev], ev->id.string, sizeof ev->id.string);
		s->ev_sample[s->n_ev++] = ev->sample;
	}
	if (num > 0 && wav) {
		if (s->n_audio + (size_t)num > s->cap_audio) {
			size_t cap = s->cap_audio ? s->cap_audio * 2 : 1 << 15;
			while (cap < s->n_audio + (size_t)num)
				cap *= 2;
			int16_t *p = realloc(s->audio, cap * sizeof *p);
			if (!p) {
				s->err = -ENOMEM;
				stop = 1;
				goto out;
			}
			s->audio = p;
			s->cap_audio = cap;
		}
		memcpy(s->audio + s->n_audio, wav, (size_t)num * sizeof *wav);
		s->n_audio += (size_t)num;
	}
out:
	pthread_mutex_unlock(&s->m);
	return stop;
}

static void synthesise(struct vm_speech *s)
{
	int err = 0;
	char why[160] = "";
	/* the whole text under the gate: the aligner's and the word timings'
	 * text-to-phoneme wait for it (a long text: a sentence at a time would
	 * shorten their wait; not done) */
	vm_espeak_lock();
	if (vm_espeak_voice_locked(s->voice) < 0) {
		err = -ENOENT;
		snprintf(why, sizeof why, "espeak-ng has no voice '%.40s' (espeak-ng --voices lists "
					  "them)", s->voice);
	} else {
		/* every setting each time: the engine keeps the last text's */
		espeak_SetParameter(espeakRATE, s->rate_wpm > 0 ? s->rate_wpm : espeakRATE_NORMAL, 0);
		espeak_SetParameter(espeakPITCH, s->pitch >= 0 ? s->pitch : 50, 0);
		espeak_SetSynthCallback(on_synth);
		synthesising = s;
		espeak_ERROR e = espeak_Synth(s->text, strlen(s->text) + 1, 0, POS_CHARACTER, 0,
					      espeakCHARS_UTF8, NULL, NULL);
		espeak_Synchronize();
		synthesising = NULL;
		if (e != EE_OK) {
			err = -EIO;
			snprintf(why, sizeof why, "espeak-ng could not synthesise this text");
		}
	}
	vm_espeak_unlock();
	pthread_mutex_lock(&s->m);
	if (!s->err)
		s->err = err;
	if (s->err == -ENOMEM)
		snprintf(s->why, sizeof s->why, "out of memory");
	else if (s->err)
		snprintf(s->why, sizeof s->why, "%s", why);
	if (!s->err && !s->cancel) {
		bool speech = false;
		for (size_t i = 0; i < s->n_ev && !speech; i++)
			speech = s->ev_symbol[i][0] != '_';
		if (!s->n_audio || !speech) {
			s->err = -EINVAL;
			snprintf(s->why, sizeof s->why, "espeak-ng produced no speech for this text");
		}
	}
	s->done = true;
	pthread_mutex_unlock(&s->m);
}

static void *worker(void *arg)
{
	(void)arg;
	pthread_mutex_lock(&engine);
	for (;;) {
		while (!queue_head)
			pthread_cond_wait(&engine_cv, &engine);
		struct vm_speech *s = queue_head;
		queue_head = s->queue_next;
		if (!queue_head)
			queue_tail = NULL;
		pthread_mutex_unlock(&engine);
		pthread_mutex_lock(&s->m);
		bool cancelled = s->cancel;
		pthread_mutex_unlock(&s->m);
		if (!cancelled)
			synthesise(s);
		unref(s);
		pthread_mutex_lock(&engine);
	}
	return NULL;
}

int vm_speech_new(const char *text, const struct vm_speech_opts *o, struct vm_speech **out,
		  char *why, size_t why_len)
{
	const char *p = text;
	while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')
		p++;
	if (!*p) {
		snprintf(why, why_len, "nothing to say: the text is empty");
		return -EINVAL;
	}
	const char *voice = o && o->voice ? o->voice : "en-us";
	pthread_mutex_lock(&engine);
	int e = engine_init(why, why_len);
	if (e == 0 && !known_voice(voice)) {
		snprintf(why, why_len, "espeak-ng has no voice '%.40s' (espeak-ng --voices lists them)",
			 voice);
		e = -ENOENT;
	}
	if (e == 0 && !worker_up) {
		pthread_t t;
		if (pthread_create(&t, NULL, worker, NULL) != 0) {
			snprintf(why, why_len, "cannot start the speech thread");
			e = -EAGAIN;
		} else {
			pthread_detach(t);
			worker_up = true;
		}
	}
	pthread_mutex_unlock(&engine);
	if (e < 0)
		return e;
	struct vm_speech *s = calloc(1, sizeof *s);
	if (!s || !(s->text = strdup(text))) {
		free(s);
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	pthread_mutex_init(&s->m, NULL);
	snprintf(s->voice, sizeof s->voice, "%s", voice);
	s->rate_wpm = o ? o->rate_wpm : 0;
	s->pitch = o ? o->pitch : -1;
	s->refs = 2;
	pthread_mutex_lock(&engine);
	if (queue_tail)
		queue_tail->queue_next = s;
	else
		queue_head = s;
	queue_tail = s;
	pthread_cond_signal(&engine_cv);
	pthread_mutex_unlock(&engine);
	*out = s;
	return 0;
}

size_t vm_speech_audio(struct vm_speech *s, int16_t *x, size_t n)
{
	pthread_mutex_lock(&s->m);
	size_t k = s->n_audio - s->taken;
	if (k > n)
		k = n;
	if (k) /* no audio yet: s->audio may still be NULL */
		memcpy(x, s->audio + s->taken, k * sizeof *x);
	s->taken += k;
	pthread_mutex_unlock(&s->m);
	return k;
}

size_t vm_speech_audio_ready(struct vm_speech *s)
{
	pthread_mutex_lock(&s->m);
	size_t k = s->n_audio - s->taken;
	pthread_mutex_unlock(&s->m);
	return k;
}

static bool is_voiceless_stop(const char *sym)
{
	return !strcmp(sym, "p") || !strcmp(sym, "t") || !strcmp(sym, "k");
}

int vm_speech_phoneme(struct vm_speech *s, struct vm_speech_phoneme *out)
{
	int got = 0;
	pthread_mutex_lock(&s->m);
	size_t i = s->next_ph;
	bool final = i + 1 < s->n_ev || (s->done && !s->err && i < s->n_ev);
	if (final) {
		double rate = engine_rate;
		double raw = s->ev_sample[i] / rate;
		double start = i == 0 ? raw : s->next_start_s;
		bool has_next = i + 1 < s->n_ev;
		double next = has_next ? s->ev_sample[i + 1] / rate : (double)s->n_audio / rate;
		double end = next > raw ? next : raw;
		double next_start = next;
		if (has_next && is_voiceless_stop(s->ev_symbol[i + 1])) {
			double prev = end - start;
			double shift = prev / 2 < CLOSURE_S ? prev / 2 : CLOSURE_S;
			end -= shift;
			next_start -= shift;
		}
		memcpy(out->symbol, s->ev_symbol[i], sizeof out->symbol);
		out->symbol[sizeof out->symbol - 1] = '\0';
		out->start_s = start;
		out->end_s = end;
		s->next_start_s = next_start;
		s->next_ph++;
		got = 1;
	}
	pthread_mutex_unlock(&s->m);
	return got;
}

double vm_speech_phonemes_known_s(struct vm_speech *s)
{
	pthread_mutex_lock(&s->m);
	double t = s->done ? INFINITY
		   : s->n_ev ? s->ev_sample[s->n_ev - 1] / (double)engine_rate - CLOSURE_S
			     : 0.0;
	pthread_mutex_unlock(&s->m);
	return t;
}

bool vm_speech_done(struct vm_speech *s, int *err, char *why, size_t why_len)
{
	pthread_mutex_lock(&s->m);
	bool done = s->done;
	if (done) {
		*err = s->err;
		snprintf(why, why_len, "%s", s->why);
	}
	pthread_mutex_unlock(&s->m);
	return done;
}

void vm_speech_free(struct vm_speech *s)
{
	if (!s)
		return;
	pthread_mutex_lock(&s->m);
	s->cancel = true;
	pthread_mutex_unlock(&s->m);
	unref(s);
}
