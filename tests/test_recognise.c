/* Tests of the phone recogniser (include/visemed/recognise.h).
 *
 * The speech is espeak-ng's, made by `visemed say` (the program VISEMED
 * names) in three voices: en-us; en+f3 at pitch 80; en at 250 words a
 * minute.  Its phoneme events are the truth of the accuracy floor: the share
 * of 10 ms frames whose recognised phone has the coarse class of the true
 * one (vowel, bilabial p b m, labiodental f v, sibilant s z S Z tS dZ, other
 * consonant, silence), both decoded through visemed/phoneme.h.  Other rates
 * than espeak-ng's 22.05 kHz are made here by a windowed-sinc resampler.
 *
 * Back ends: VM_TEST_RECOGNISE_METHOD names the one under test (meson runs
 * the file once per back end): "spectral" (the default) or "allphone".
 * Builds: without PocketSphinx allphone is recognise_none.c, and only its
 * -ENOSYS test runs; without espeak-ng (no `visemed say`) the tests that
 * need speech are skipped, and without the model (pocketsphinx-en-us) every
 * allphone test that needs it.  VM_TEST_RECOGNISE_VERBOSE=1 prints each
 * utterance's figures.
 */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "visemed/recognise.h"

static const char *method = "spectral";

static bool allphone(void)
{
	return !strcmp(method, "allphone");
}


#include <cjson/cJSON.h>
#include <sndfile.h>

#include "visemed/phoneme.h"

#define BLOCK_S 0.02 /* the recogniser's decision step */

static bool verbose(void)
{
	const char *v = getenv("VM_TEST_RECOGNISE_VERBOSE");
	return v && *v && strcmp(v, "0");
}

/* ---- coarse classes ---- */

enum cls { C_SIL, C_VOWEL, C_BILABIAL, C_LABIODENTAL, C_SIBILANT, C_OTHER };

static enum cls classify(enum vm_alphabet alpha, const char *sym)
{
	enum vm_phone_class near = VM_PC_SILENCE;
	const struct vm_phone_info *i = vm_phone_get(vm_phone_decode(alpha, sym, &near));
	enum vm_phone_class c = i ? i->cls : near;
	if (c == VM_PC_SILENCE)
		return C_SIL;
	if (vm_phone_class_is_vowel(c))
		return C_VOWEL;
	static const char *const groups[][7] = {
	    {"p", "b", "m"}, {"f", "v"}, {"s", "z", "S", "Z", "tS", "dZ"}};
	static const enum cls of[] = {C_BILABIAL, C_LABIODENTAL, C_SIBILANT};
	for (size_t g = 0; i && g < 3; g++)
		for (size_t k = 0; groups[g][k]; k++)
			if (!strcmp(i->name, groups[g][k]))
				return of[g];
	return C_OTHER;
}

/* ---- speech ---- */

struct truth {
	enum cls c;
	double s, e;
};

struct speech {
	const char *name, *voice, *pitch, *speed, *text;
	float *x;
	size_t n;
	double rate;
	struct truth *t;
	size_t nt;
};

static struct speech speech[] = {
    {.name = "en-us",
     .voice = "en-us",
     .text = "The quick brown fox jumps over the lazy dog. Peter Piper picked a peck of "
	     "pickled peppers."},
    {.name = "en+f3, pitch 80",
     .voice = "en+f3",
     .pitch = "80",
     .text = "She sells sea shells by the sea shore, and the shells she sells are surely "
	     "sea shells."},
    {.name = "en, 250 wpm",
     .voice = "en",
     .speed = "250",
     .text = "Five brave men moved the heavy boxes, then we went home for a warm meal by "
	     "the fire."},
};
#define N_SPEECH (sizeof speech / sizeof *speech)

static char workdir[256];
static char no_speech[512] = "";
static char no_model[512] = "";

static int read_wav(const char *path, struct speech *s)
{
	SF_INFO info = {0};
	SNDFILE *f = sf_open(path, SFM_READ, &info);
	if (!f || info.channels != 1 || info.frames <= 0) {
		if (f)
			sf_close(f);
		return -1;
	}
	s->x = malloc((size_t)info.frames * sizeof *s->x);
	s->n = s->x ? (size_t)sf_readf_float(f, s->x, info.frames) : 0;
	s->rate = info.samplerate;
	sf_close(f);
	return s->n > 0 ? 0 : -1;
}

static int read_truth(const char *path, struct speech *s)
{
	FILE *f = fopen(path, "r");
	if (!f)
		return -1;
	char *line = NULL;
	size_t cap = 0, tcap = 0;
	while (getline(&line, &cap, f) > 0) {
		cJSON *o = cJSON_Parse(line);
		const cJSON *p = cJSON_GetObjectItemCaseSensitive(o, "p");
		const cJSON *a = cJSON_GetObjectItemCaseSensitive(o, "start");
		const cJSON *b = cJSON_GetObjectItemCaseSensitive(o, "end");
		if (cJSON_IsString(p) && cJSON_IsNumber(a) && cJSON_IsNumber(b)) {
			if (s->nt == tcap) {
				tcap = tcap ? 2 * tcap : 128;
				s->t = realloc(s->t, tcap * sizeof *s->t);
			}
			s->t[s->nt++] = (struct truth){classify(VM_ALPHA_ESPEAK, p->valuestring),
						       a->valuedouble, b->valuedouble};
		}
		cJSON_Delete(o);
	}
	free(line);
	fclose(f);
	return s->nt > 0 ? 0 : -1;
}

/* `visemed say` into workdir/N/: speech.wav and phonemes.jsonl. */
static int say(size_t i, struct speech *s)
{
	const char *visemed = getenv("VISEMED");
	if (!visemed) {
		snprintf(no_speech, sizeof no_speech, "VISEMED is not set");
		return -1;
	}
	char dir[300], cmd[1200], path[400];
	snprintf(dir, sizeof dir, "%s/%zu", workdir, i);
	snprintf(cmd, sizeof cmd,
		 "'%s' say --tts-voice '%s' %s%s %s%s '%s' -o '%s' >/dev/null 2>&1", visemed,
		 s->voice, s->pitch ? "--pitch " : "", s->pitch ? s->pitch : "",
		 s->speed ? "--speed " : "", s->speed ? s->speed : "", s->text, dir);
	if (system(cmd) != 0) {
		snprintf(no_speech, sizeof no_speech,
			 "visemed say failed (a build without espeak-ng?)");
		return -1;
	}
	snprintf(path, sizeof path, "%s/speech.wav", dir);
	if (read_wav(path, s) < 0) {
		snprintf(no_speech, sizeof no_speech, "%s: not a mono WAV", path);
		return -1;
	}
	snprintf(path, sizeof path, "%s/phonemes.jsonl", dir);
	if (read_truth(path, s) < 0) {
		snprintf(no_speech, sizeof no_speech, "%s: no phonemes", path);
		return -1;
	}
	return 0;
}

static int setup(void **state)
{
	const char *tmp = getenv("TMPDIR");
	snprintf(workdir, sizeof workdir, "%s/test-recognise-XXXXXX", tmp && *tmp ? tmp : "/tmp");
	if (!mkdtemp(workdir))
		return -1;
	for (size_t i = 0; i < N_SPEECH && !no_speech[0]; i++)
		say(i, &speech[i]);
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, 16000);
	c.method = method;
	struct vm_recogniser *r = NULL;
	char why[512] = "";
	if (vm_recogniser_new(&c, &r, why, sizeof why) < 0)
		snprintf(no_model, sizeof no_model, "%s", why);
	vm_recogniser_free(r);
	return 0;
}

static int teardown(void **state)
{
	char cmd[400];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", workdir);
	if (system(cmd) != 0)
		return -1;
	for (size_t i = 0; i < N_SPEECH; i++) {
		free(speech[i].x);
		free(speech[i].t);
	}
	return 0;
}

#define NEED_MODEL()                                                                               \
	do {                                                                                       \
		if (no_model[0]) {                                                                 \
			printf("# no model: %s\n", no_model);                                      \
			skip();                                                                    \
		}                                                                                  \
	} while (0)

#define NEED_SPEECH()                                                                              \
	do {                                                                                       \
		NEED_MODEL();                                                                      \
		if (no_speech[0]) {                                                                \
			printf("# no speech: %s\n", no_speech);                                    \
			skip();                                                                    \
		}                                                                                  \
	} while (0)

/* ---- resampling, for the other rates (not the recogniser's own) ---- */

#define RS_ZEROS 24
#define RS_PHASES 512

/* x at `from` Hz as `to` Hz: Blackman-windowed sinc, cutoff 0.95 of the
 * lower Nyquist frequency; *m samples. */
static float *resample(const float *x, size_t n, double from, double to, size_t *m)
{
	static float tab[RS_ZEROS * RS_PHASES + 2];
	for (size_t j = 0; j < sizeof tab / sizeof *tab; j++) {
		double u = (double)j / RS_PHASES, v = u / RS_ZEROS;
		double sinc = u == 0 ? 1 : sin(M_PI * u) / (M_PI * u);
		double w = v < 1 ? 0.42 + 0.5 * cos(M_PI * v) + 0.08 * cos(2 * M_PI * v) : 0;
		tab[j] = (float)(sinc * w);
	}
	double step = from / to, fc = 0.95 * (to < from ? to / from : 1.0), half = RS_ZEROS / fc;
	*m = (size_t)floor((double)n * to / from);
	float *y = malloc(*m * sizeof *y);
	assert_non_null(y);
	for (size_t k = 0; k < *m; k++) {
		double t = (double)k * step, acc = 0;
		long lo = (long)ceil(t - half), hi = (long)floor(t + half);
		for (long i = lo < 0 ? 0 : lo; i <= hi && i < (long)n; i++) {
			double u = fabs(t - (double)i) * fc * RS_PHASES;
			size_t j = (size_t)u;
			if (j >= RS_ZEROS * RS_PHASES)
				continue;
			acc += x[i] * (tab[j] + (u - (double)j) * (tab[j + 1] - tab[j]));
		}
		y[k] = (float)(acc * fc);
	}
	return y;
}

/* ---- running the recogniser ---- */

struct list {
	struct vm_recognised *v;
	size_t n, cap;
};

static void keep(struct list *l, const struct vm_recognised *v)
{
	if (l->n == l->cap) {
		l->cap = l->cap ? 2 * l->cap : 256;
		l->v = realloc(l->v, l->cap * sizeof *l->v);
		assert_non_null(l->v);
	}
	l->v[l->n++] = *v;
}

static struct vm_recogniser *make(double rate, double delay)
{
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, rate);
	c.method = method;
	if (delay >= 0)
		c.delay_s = delay;
	struct vm_recogniser *r = NULL;
	char why[512] = "";
	int e = vm_recogniser_new(&c, &r, why, sizeof why);
	if (e != 0)
		fail_msg("vm_recogniser_new: %d %s", e, why);
	return r;
}

/* Takes every final phoneme; each must be known by the audio pushed so far
 * (`pushed` seconds), which is what lets a caller render the phonemes the
 * same however far ahead its audio is. */
static void drain(struct vm_recogniser *r, struct list *l, double pushed)
{
	struct vm_recognised v;
	while (vm_recogniser_next(r, &v) == 1) {
		if (v.known_s > pushed + 1e-9)
			fail_msg("%s %.4f-%.4f known at %.4f s, after the %.4f s pushed", v.symbol,
				 v.start_s, v.end_s, v.known_s, pushed);
		keep(l, &v);
	}
}

/* Pushes x in chunks of `chunk` samples (0: all at once), as float or as
 * 16-bit, then finishes; the recogniser is made when r is NULL. */
static struct list run_on(struct vm_recogniser *r, const float *x, size_t n, double rate,
			  size_t chunk, bool s16)
{
	struct list l = {0};
	if (!chunk)
		chunk = n ? n : 1;
	int16_t *buf = s16 ? malloc(chunk * sizeof *buf) : NULL;
	for (size_t i = 0; i < n; i += chunk) {
		size_t k = n - i < chunk ? n - i : chunk;
		if (s16) {
			for (size_t j = 0; j < k; j++) {
				double v = round(x[i + j] * 32768.0);
				buf[j] = (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
			}
			assert_int_equal(vm_recogniser_push_s16(r, buf, k), 0);
		} else {
			assert_int_equal(vm_recogniser_push_f32(r, x + i, k), 0);
		}
		drain(r, &l, (double)(i + k) / rate);
	}
	free(buf);
	assert_int_equal(vm_recogniser_finish(r), 0);
	drain(r, &l, (double)n / rate);
	return l;
}

static struct list run(const float *x, size_t n, double rate, size_t chunk, double delay)
{
	struct vm_recogniser *r = make(rate, delay);
	struct list l = run_on(r, x, n, rate, chunk, false);
	vm_recogniser_free(r);
	return l;
}

static void expect_same(const struct list *a, const struct list *b, const char *what)
{
	if (a->n != b->n)
		fail_msg("%s: %zu phonemes against %zu", what, a->n, b->n);
	for (size_t i = 0; i < a->n; i++) {
		const struct vm_recognised *p = &a->v[i], *q = &b->v[i];
		if (strcmp(p->symbol, q->symbol) || p->start_s != q->start_s ||
		    p->end_s != q->end_s || p->known_s != q->known_s)
			fail_msg("%s: phoneme %zu: %s %.6f-%.6f known %.6f against %s %.6f-%.6f "
				 "known %.6f",
				 what, i, p->symbol, p->start_s, p->end_s, p->known_s, q->symbol,
				 q->start_s, q->end_s, q->known_s);
	}
}

/* From 0 to the end of the audio, in order, no gap, no overlap, nothing
 * empty, ARPAbet symbols without stress; known_s never going back. */
static void expect_well_formed(const struct list *l, double dur)
{
	assert_true(l->n > 0);
	assert_true(l->v[0].start_s == 0.0);
	for (size_t i = 0; i < l->n; i++) {
		const struct vm_recognised *v = &l->v[i];
		if (!(v->end_s > v->start_s))
			fail_msg("phoneme %zu (%s): %.4f-%.4f", i, v->symbol, v->start_s, v->end_s);
		if (i > 0 && v->start_s != l->v[i - 1].end_s)
			fail_msg("phoneme %zu (%s) starts at %.6f, the previous one ends at %.6f",
				 i, v->symbol, v->start_s, l->v[i - 1].end_s);
		if (i > 0 && v->known_s < l->v[i - 1].known_s)
			fail_msg("phoneme %zu (%s) known at %.4f, before the previous one", i,
				 v->symbol, v->known_s);
		enum vm_phone_class near;
		if (strcmp(v->symbol, "SIL") &&
		    vm_phone_decode(VM_ALPHA_ARPABET, v->symbol, &near) == VM_PHONE_UNKNOWN)
			fail_msg("phoneme %zu: '%s' is not ARPAbet", i, v->symbol);
		for (const char *c = v->symbol; *c; c++)
			if (*c < 'A' || *c > 'Z')
				fail_msg("phoneme %zu: '%s' is not plain upper case", i, v->symbol);
	}
	if (l->v[l->n - 1].end_s != dur)
		fail_msg("the last phoneme ends at %.9f, the audio at %.9f", l->v[l->n - 1].end_s,
			 dur);
}

/* Final between delay and delay + one block after its end, but for what
 * vm_recogniser_finish made final (known at the end of the audio). */
/* allphone: a phoneme is final delay (to a block) after its end; spectral:
 * at most its own delay after, never before (`delay` is then that). */
static void expect_finality(const struct list *l, double delay, double dur)
{
	size_t early = 0;
	for (size_t i = 0; i < l->n; i++) {
		const struct vm_recognised *v = &l->v[i];
		if (v->known_s >= dur - 1e-9) {
			early++;
			continue;
		}
		double late = v->known_s - v->end_s;
		bool wrong = allphone() ? late > delay + BLOCK_S + 1e-9 || late < delay - 1e-9
					: late > delay + 1e-9 || late < -1e-9;
		if (wrong)
			fail_msg(
			    "phoneme %zu (%s %.4f-%.4f) final at %.4f s: %.4f s after its end, "
			    "delay %.2f",
			    i, v->symbol, v->start_s, v->end_s, v->known_s, late, delay);
	}
	/* What the end leaves to finish() is what ends in its last delay. */
	assert_true(early < l->n);
}

/* What expect_finality() checks against: the delay asked for (allphone)
 * or the back end's own. */
static double finality(double rate, double delay)
{
	if (allphone())
		return delay < 0 ? 0.2 : delay;
	struct vm_recogniser *r = make(rate, delay);
	double d = vm_recogniser_delay_s(r);
	vm_recogniser_free(r);
	return d;
}

static enum cls class_at(const struct list *l, double t)
{
	for (size_t i = 0; i < l->n; i++)
		if (l->v[i].start_s <= t && t < l->v[i].end_s)
			return classify(VM_ALPHA_ARPABET, l->v[i].symbol);
	return C_SIL;
}

static enum cls truth_at(const struct speech *s, double t)
{
	for (size_t i = 0; i < s->nt; i++)
		if (s->t[i].s <= t && t < s->t[i].e)
			return s->t[i].c;
	return C_SIL;
}

/* The share of 10 ms frames whose classes agree, and the mean over the
 * classes of the truth of the share of each class's frames recognised as
 * that class (*balanced): saying "vowel" throughout gets a fair share of
 * frames when vowels are many, but not more than 1/6 of balanced. */
static double agreement(const struct list *l, const struct speech *s, double dur, double *balanced)
{
	size_t same = 0, total = 0, hit[6] = {0}, of[6] = {0};
	for (double t = 0.005; t < dur; t += 0.01, total++) {
		enum cls truth = truth_at(s, t), got = class_at(l, t);
		same += got == truth;
		of[truth]++;
		hit[truth] += got == truth;
	}
	double sum = 0;
	int classes = 0;
	for (int c = 0; c < 6; c++)
		if (of[c]) {
			sum += (double)hit[c] / (double)of[c];
			classes++;
		}
	*balanced = classes ? sum / classes : 0;
	return (double)same / (double)total;
}

static void free_list(struct list *l)
{
	free(l->v);
	*l = (struct list){0};
}

/* ---- tests ---- */

static void test_config_defaults(void **state)
{
	struct vm_recogniser_config c;
	memset(&c, 0x55, sizeof c);
	vm_recogniser_config_init(&c, 22050);
	assert_true(c.sample_rate_hz == 22050);
	assert_null(c.model_dir);
	assert_null(c.phone_lm);
	assert_float_equal(c.delay_s, 0.2, 1e-12);
	vm_recogniser_config_init(NULL, 16000); /* does nothing */

	assert_null(c.method);

	NEED_MODEL();
	struct vm_recogniser *r = make(16000, -1);
	if (!allphone()) { /* its delay is its own, about 0.1 s */
		double d = vm_recogniser_delay_s(r);
		assert_true(d > 0.05 && d < 0.15);
		vm_recogniser_free(r);
		r = make(48000, 0.3);
		assert_true(vm_recogniser_delay_s(r) == d);
		vm_recogniser_free(r);
		vm_recogniser_config_init(&c, 16000);
		c.method = "nonesuch";
		char why[512] = "";
		assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), -EINVAL);
		assert_non_null(strstr(why, "nonesuch"));
		return;
	}
	assert_float_equal(vm_recogniser_delay_s(r), 0.2, 1e-12);
	vm_recogniser_free(r);
	r = make(48000, 0.125);
	assert_float_equal(vm_recogniser_delay_s(r), 0.125, 1e-12);
	vm_recogniser_free(r);
	/* The package's folder works as well as the acoustic model's. */
	vm_recogniser_config_init(&c, 16000);
	c.method = method;
	c.model_dir = "/usr/share/pocketsphinx/model/en-us";
	char why[512];
	assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), 0);
	vm_recogniser_free(r);
}

static void expect_einval(double rate, double delay, const char *word)
{
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, rate);
	c.method = method;
	c.delay_s = delay;
	struct vm_recogniser *r = (struct vm_recogniser *)&c; /* must stay as it is */
	char why[512] = "";
	assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), -EINVAL);
	assert_ptr_equal(r, (struct vm_recogniser *)&c);
	if (!strstr(why, word))
		fail_msg("rate %g, delay %g: '%s' does not say '%s'", rate, delay, why, word);
	assert_null(strchr(why, '\n'));
}

static void test_bad_config(void **state)
{
	const double rates[] = {0, 7999, 48001, -16000, NAN, INFINITY};
	for (size_t i = 0; i < sizeof rates / sizeof *rates; i++)
		expect_einval(rates[i], 0.2, "sample rate");
	const double delays[] = {-0.01, NAN, INFINITY, 30.5};
	for (size_t i = 0; i < sizeof delays / sizeof *delays; i++)
		expect_einval(16000, delays[i], "delay");
	struct vm_recogniser *r = NULL;
	char why[512] = "";
	assert_int_equal(vm_recogniser_new(NULL, &r, why, sizeof why), -EINVAL);
	assert_null(r);
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, 16000);
	c.method = method;
	assert_int_equal(vm_recogniser_new(&c, NULL, why, sizeof why), -EINVAL);
	/* No room for a reason is no reason to crash. */
	c.sample_rate_hz = 1;
	assert_int_equal(vm_recogniser_new(&c, &r, NULL, 0), -EINVAL);
	assert_null(r);
}

static void test_missing_model(void **state)
{
	struct vm_recogniser_config c;
	if (!allphone()) { /* its weights are built in: PocketSphinx's paths are not its */
		vm_recogniser_config_init(&c, 16000);
		c.method = method;
		c.model_dir = "/nonexistent/visemed-test/en-us";
		c.phone_lm = "/nonexistent/visemed-test/phone.lm.bin";
		struct vm_recogniser *r = NULL;
		char why[512] = "";
		assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), 0);
		vm_recogniser_free(r);
		return;
	}
	vm_recogniser_config_init(&c, 16000);
	c.method = method;
	c.model_dir = "/nonexistent/visemed-test/en-us";
	struct vm_recogniser *r = NULL;
	char why[512] = "";
	assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), -ENOENT);
	assert_null(r);
	assert_non_null(strstr(why, "/nonexistent/visemed-test/en-us"));
	assert_non_null(strstr(why, "apt-get install pocketsphinx-en-us"));

	NEED_MODEL(); /* the acoustic model must be there to get to the LM */
	vm_recogniser_config_init(&c, 16000);
	c.method = method;
	c.phone_lm = "/nonexistent/visemed-test/phone.lm.bin";
	assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), -ENOENT);
	assert_null(r);
	assert_non_null(strstr(why, "/nonexistent/visemed-test/phone.lm.bin"));
	assert_non_null(strstr(why, "apt-get install pocketsphinx-en-us"));
}

static void test_null_safety(void **state)
{
	struct vm_recognised v;
	vm_recogniser_free(NULL);
	assert_int_equal(vm_recogniser_next(NULL, &v), 0);
	assert_true(vm_recogniser_delay_s(NULL) == 0.0);
	assert_int_equal(vm_recogniser_reset(NULL), -EINVAL);
	assert_int_equal(vm_recogniser_push_f32(NULL, NULL, 0), -EINVAL);
	assert_int_equal(vm_recogniser_push_s16(NULL, NULL, 0), -EINVAL);
	assert_int_equal(vm_recogniser_finish(NULL), -EINVAL);

	NEED_MODEL();
	struct vm_recogniser *r = make(16000, -1);
	assert_int_equal(vm_recogniser_push_f32(r, NULL, 10), -EINVAL);
	assert_int_equal(vm_recogniser_push_f32(r, NULL, 0), 0);
	assert_int_equal(vm_recogniser_next(r, NULL), 0);
	assert_int_equal(vm_recogniser_next(r, &v), 0);
	vm_recogniser_free(r);
}

/* The three voices one after the other, a second of silence between: long
 * enough for the utterance to be restarted in pauses. */
static float *joined(size_t *n)
{
	size_t gap = (size_t)speech[0].rate, total = 0;
	for (size_t i = 0; i < N_SPEECH; i++)
		total += speech[i].n + gap;
	float *x = calloc(total, sizeof *x);
	assert_non_null(x);
	size_t at = 0;
	for (size_t i = 0; i < N_SPEECH; i++) {
		assert_true(speech[i].rate == speech[0].rate);
		memcpy(x + at, speech[i].x, speech[i].n * sizeof *x);
		at += speech[i].n + gap;
	}
	*n = total;
	return x;
}

static void test_chunk_invariance(void **state)
{
	NEED_SPEECH();
	size_t n;
	float *x = joined(&n);
	double rate = speech[0].rate;
	struct list all = run(x, n, rate, 0, -1);
	expect_well_formed(&all, (double)n / rate);
	const size_t chunks[] = {1, 37, 160, 1000};
	for (size_t c = 0; c < sizeof chunks / sizeof *chunks; c++) {
		struct list l = run(x, n, rate, chunks[c], -1);
		char what[64];
		snprintf(what, sizeof what, "chunks of %zu against all at once", chunks[c]);
		expect_same(&l, &all, what);
		free_list(&l);
	}
	if (verbose())
		printf("# %.1f s, %zu phonemes, the same in chunks of 1, 37, 160, 1000 and all\n",
		       (double)n / rate, all.n);
	free_list(&all);

	/* 16-bit input, at the model's rate (no resampling) and at 48 kHz. */
	const double rates[] = {16000, 48000};
	for (size_t k = 0; k < 2; k++) {
		size_t m;
		float *y = resample(speech[1].x, speech[1].n, speech[1].rate, rates[k], &m);
		struct list ref = {0};
		for (size_t c = 0; c < 3; c++) {
			struct vm_recogniser *r = make(rates[k], -1);
			struct list l = run_on(r, y, m, rates[k],
					       c == 0	? 0
					       : c == 1 ? 37
							: 1000,
					       true);
			vm_recogniser_free(r);
			if (c == 0)
				ref = l;
			else {
				expect_same(&l, &ref, "16-bit in chunks against all at once");
				free_list(&l);
			}
		}
		free_list(&ref);
		free(y);
	}
	free(x);
}

static void test_finality_and_order(void **state)
{
	NEED_SPEECH();
	const double delays[] = {-1, 0.1, 0.3};
	for (size_t i = 0; i < N_SPEECH; i++) {
		const struct speech *s = &speech[i];
		double dur = (double)s->n / s->rate;
		for (size_t d = 0; d < sizeof delays / sizeof *delays; d++) {
			struct list l = run(s->x, s->n, s->rate, 441, delays[d]);
			expect_well_formed(&l, dur);
			expect_finality(&l, finality(s->rate, delays[d]), dur);
			free_list(&l);
		}
	}
}

static void test_silence(void **state)
{
	NEED_MODEL();
	const double rates[] = {8000, 16000, 48000};
	for (size_t k = 0; k < 3; k++) {
		size_t n = (size_t)(3 * rates[k]);
		float *x = calloc(n, sizeof *x);
		assert_non_null(x);
		for (int pass = 0; pass < 2; pass++) {
			if (pass == 1) {
				/* Faint white noise, -60 dB full scale. */
				uint32_t seed = 12345;
				for (size_t i = 0; i < n; i++) {
					seed = seed * 1664525u + 1013904223u;
					x[i] = (float)(1e-3 * ((double)seed / 4294967296.0 - 0.5) *
						       3.4641);
				}
			}
			struct list l = run(x, n, rates[k], 480, -1);
			for (size_t i = 0; i < l.n; i++)
				if (strcmp(l.v[i].symbol, "SIL"))
					fail_msg("%s at %.0f Hz: %s at %.3f-%.3f s",
						 pass ? "noise" : "silence", rates[k],
						 l.v[i].symbol, l.v[i].start_s, l.v[i].end_s);
			if (l.n)
				expect_well_formed(&l, (double)n / rates[k]);
			free_list(&l);
		}
		free(x);
	}
}

/* Floors well below what was measured on these utterances (run with
 * VM_TEST_RECOGNISE_VERBOSE=1): class agreement 0.55-0.76 and balanced
 * 0.37-0.64 at 16-48 kHz, 0.43-0.57 and 0.22-0.40 at 8 kHz, where the
 * model (trained on 16 kHz audio, up to 6.8 kHz) sees half its band empty.
 * Saying "vowel" throughout would get 0.39-0.54 of the frames here (they
 * are mostly vowels), but 1/6 balanced. */
#define FLOOR 0.45
#define BALANCED 0.25
#define FLOOR_8K 0.33
#define BALANCED_8K 0.18

static void test_rates_and_accuracy(void **state)
{
	NEED_SPEECH();
	const double rates[] = {8000, 16000, 22050, 48000};
	for (size_t i = 0; i < N_SPEECH; i++) {
		const struct speech *s = &speech[i];
		double dur = (double)s->n / s->rate;
		for (size_t k = 0; k < sizeof rates / sizeof *rates; k++) {
			size_t m = s->n;
			float *y = s->x;
			if (rates[k] != s->rate)
				y = resample(s->x, s->n, s->rate, rates[k], &m);
			double d = (double)m / rates[k], bal;
			struct list l = run(y, m, rates[k], 480, -1);
			expect_well_formed(&l, d);
			expect_finality(&l, finality(rates[k], -1), d);
			double a = agreement(&l, s, fmin(d, dur), &bal);
			if (verbose())
				printf("# %s at %.0f Hz: %zu phonemes, class agreement %.3f, "
				       "balanced %.3f\n",
				       s->name, rates[k], l.n, a, bal);
			bool low = rates[k] < 16000;
			if (a < (low ? FLOOR_8K : FLOOR) || bal < (low ? BALANCED_8K : BALANCED))
				fail_msg(
				    "%s at %.0f Hz: class agreement %.3f, balanced %.3f: below "
				    "%.2f, %.2f",
				    s->name, rates[k], a, bal, low ? FLOOR_8K : FLOOR,
				    low ? BALANCED_8K : BALANCED);
			free_list(&l);
			if (y != s->x)
				free(y);
		}
	}
}

static void test_reset_equals_new(void **state)
{
	NEED_SPEECH();
	const struct speech *a = &speech[0], *b = &speech[2];
	struct list fresh = run(b->x, b->n, b->rate, 1000, -1);
	struct vm_recogniser *r = make(a->rate, -1);
	/* Reset in the middle of a stream ... */
	assert_int_equal(vm_recogniser_push_f32(r, a->x, a->n / 2), 0);
	assert_int_equal(vm_recogniser_reset(r), 0);
	struct list l = run_on(r, b->x, b->n, b->rate, 1000, false);
	expect_same(&l, &fresh, "after a reset in a stream against a new recogniser");
	free_list(&l);
	/* ... and after one has finished. */
	assert_int_equal(vm_recogniser_reset(r), 0);
	l = run_on(r, b->x, b->n, b->rate, 333, false);
	expect_same(&l, &fresh, "after a reset at the end against a new recogniser");
	free_list(&l);
	vm_recogniser_free(r);
	free_list(&fresh);
}

static void test_finish(void **state)
{
	NEED_SPEECH();
	const struct speech *s = &speech[1];
	struct vm_recogniser *r = make(s->rate, -1);
	struct vm_recognised v;
	assert_int_equal(vm_recogniser_finish(r), 0); /* an empty stream */
	assert_int_equal(vm_recogniser_next(r, &v), 0);
	assert_int_equal(vm_recogniser_push_f32(r, s->x, 10), -EPIPE);
	assert_int_equal(vm_recogniser_finish(r), 0);
	assert_int_equal(vm_recogniser_reset(r), 0);

	/* A stream shorter than one block still ends covered. */
	assert_int_equal(vm_recogniser_push_f32(r, s->x, 100), 0);
	assert_int_equal(vm_recogniser_finish(r), 0);
	struct list l = {0};
	drain(r, &l, 100 / s->rate);
	expect_well_formed(&l, 100 / s->rate);
	free_list(&l);

	/* NaN and infinities are silence, not a crash. */
	assert_int_equal(vm_recogniser_reset(r), 0);
	float *x = malloc(s->n * sizeof *x);
	memcpy(x, s->x, s->n * sizeof *x);
	for (size_t i = 0; i < s->n; i += 997)
		x[i] = i % 2 ? NAN : -INFINITY;
	l = run_on(r, x, s->n, s->rate, 4096, false);
	expect_well_formed(&l, (double)s->n / s->rate);
	free_list(&l);
	free(x);
	vm_recogniser_free(r);
}

#ifdef VM_TEST_NO_ALLPHONE
/* allphone in a build without PocketSphinx: recognise_none.c */
static void test_none(void **state)
{
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, 16000);
	assert_true(c.sample_rate_hz == 16000);
	assert_null(c.model_dir);
	assert_null(c.phone_lm);
	assert_float_equal(c.delay_s, 0.2, 1e-12);
	c.method = "allphone";
	struct vm_recogniser *r = (struct vm_recogniser *)&c;
	char why[512] = "";
	assert_int_equal(vm_recogniser_new(&c, &r, why, sizeof why), -ENOSYS);
	assert_ptr_equal(r, (struct vm_recogniser *)&c);
	assert_non_null(strstr(why, "libpocketsphinx-dev"));
	assert_int_equal(vm_recogniser_new(&c, &r, NULL, 0), -ENOSYS);
	struct vm_recognised v;
	vm_recogniser_free(NULL);
	assert_int_equal(vm_recogniser_next(NULL, &v), 0);
	assert_true(vm_recogniser_delay_s(NULL) == 0.0);
	assert_true(vm_recogniser_reset(NULL) < 0);
	assert_true(vm_recogniser_push_f32(NULL, NULL, 0) < 0);
	assert_true(vm_recogniser_push_s16(NULL, NULL, 0) < 0);
	assert_true(vm_recogniser_finish(NULL) < 0);
}
#endif

int main(void)
{
	const char *m = getenv("VM_TEST_RECOGNISE_METHOD");
	if (m && *m)
		method = m;
#ifdef VM_TEST_NO_ALLPHONE
	if (allphone()) {
		const struct CMUnitTest none[] = {
		    cmocka_unit_test(test_none),
		};
		return cmocka_run_group_tests_name("recognise", none, NULL, NULL);
	}
#endif
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_config_defaults),  cmocka_unit_test(test_bad_config),
	    cmocka_unit_test(test_missing_model),    cmocka_unit_test(test_null_safety),
	    cmocka_unit_test(test_chunk_invariance), cmocka_unit_test(test_finality_and_order),
	    cmocka_unit_test(test_silence),	     cmocka_unit_test(test_rates_and_accuracy),
	    cmocka_unit_test(test_reset_equals_new), cmocka_unit_test(test_finish),
	};
	return cmocka_run_group_tests_name("recognise", tests, setup, teardown);
}

