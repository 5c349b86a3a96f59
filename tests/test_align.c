/* Tests of the forced aligner (include/visemed/align.h).
 *
 * The speech is espeak-ng's, made here through its synthesis API, and its
 * phoneme events are the reference: each phoneme from its event's sample to
 * the next one's.  The aligner's ARPAbet and espeak-ng's mnemonics are
 * compared through the phone inventory of visemed/phoneme.h (both decode to
 * its phones, and the phones to coarse classes): the two phoneme sequences
 * are matched by a minimum-cost alignment, and a boundary counts where two
 * consecutive phonemes of each side are matched to each other by class;
 * its error is the distance between the two boundaries' times.
 *
 * Builds: without the aligner (align_none.c) only the -ENOSYS test runs;
 * without espeak-ng the tests that need speech are skipped; without the
 * model (pocketsphinx-en-us) every test that needs it is skipped.  Run with
 * VM_TEST_ALIGN_VERBOSE=1 for every utterance's figures and boundaries, and
 * VM_TEST_ALIGN_ONLY=NAME for one test.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "signal.h"
#include "visemed/align.h"
#include "visemed/phoneme.h"
#ifdef VM_TEST_ESPEAK
#include <espeak-ng/speak_lib.h>
#endif
#ifdef VM_TEST_ALIGN
#include <soxr.h>
#endif

#ifdef VM_TEST_ALIGN

/* ------------------------------------------------------------------------
 * Helpers
 * ------------------------------------------------------------------------ */

static bool verbose(void)
{
	const char *v = getenv("VM_TEST_ALIGN_VERBOSE");
	return v && *v && strcmp(v, "0");
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* One aligner for the whole run: the model takes a while to load. */
static struct vm_aligner *shared;
static double shared_rate;
static char no_model[300];

static struct vm_aligner *aligner(double rate)
{
	if (shared && shared_rate == rate)
		return shared;
	vm_aligner_free(shared);
	shared = NULL;
	struct vm_aligner_config c;
	vm_aligner_config_init(&c, rate);
	char why[300] = "";
	int r = vm_aligner_new(&c, &shared, why, sizeof why);
	if (r == -ENOENT) {
		snprintf(no_model, sizeof no_model, "%s", why);
		return NULL;
	}
	if (r != 0)
		fail_msg("vm_aligner_new: %d %s", r, why);
	shared_rate = rate;
	return shared;
}

#define NEED_ALIGNER(var, rate)                                                                    \
	struct vm_aligner *var = aligner(rate);                                                    \
	if (!var) {                                                                                \
		printf("# no model: %s\n", no_model);                                              \
		skip();                                                                            \
	}

struct warnings {
	size_t n;
	char last[512];
	char all[4096];
};

static void on_warning(const char *line, void *arg)
{
	struct warnings *w = arg;
	assert_null(strchr(line, '\n'));
	w->n++;
	snprintf(w->last, sizeof w->last, "%s", line);
	size_t used = strlen(w->all);
	snprintf(w->all + used, sizeof w->all - used, "%s\n", line);
	if (verbose())
		printf("# warning: %s\n", line);
}

/* The result's shape: from 0 to the end of the audio, in order, no gap or
 * overlap, known symbols, known_s at the end. */
static void expect_well_formed(const struct vm_recognised *v, size_t n, double dur)
{
	assert_true(n > 0);
	assert_float_equal(v[0].start_s, 0.0, 1e-9);
	assert_float_equal(v[n - 1].end_s, dur, 1e-6);
	for (size_t i = 0; i < n; i++) {
		if (!(v[i].end_s > v[i].start_s))
			fail_msg("phoneme %zu (%s): %.3f-%.3f is empty or reversed", i, v[i].symbol,
				 v[i].start_s, v[i].end_s);
		if (i && v[i].start_s != v[i - 1].end_s)
			fail_msg("phoneme %zu starts at %.6f, the previous ends at %.6f", i,
				 v[i].start_s, v[i - 1].end_s);
		if (i && !strcmp(v[i].symbol, "SIL") && !strcmp(v[i - 1].symbol, "SIL"))
			fail_msg("two silences in a row at %zu", i);
		assert_float_equal(v[i].known_s, dur, 1e-6);
		enum vm_phone_class cls;
		if (vm_phone_decode(VM_ALPHA_ARPABET, v[i].symbol, &cls) == VM_PHONE_UNKNOWN)
			fail_msg("phoneme %zu: unknown symbol '%s'", i, v[i].symbol);
	}
}

static size_t count_speech(const struct vm_recognised *v, size_t n)
{
	size_t k = 0;
	for (size_t i = 0; i < n; i++)
		k += strcmp(v[i].symbol, "SIL") != 0;
	return k;
}

/* ------------------------------------------------------------------------
 * Tests that need no speech
 * ------------------------------------------------------------------------ */

static void test_config_errors(void **state)
{
	struct vm_aligner_config c;
	struct vm_aligner *a = NULL;
	char why[300] = "";
	vm_aligner_config_init(&c, 4000);
	assert_int_equal(vm_aligner_new(&c, &a, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "sample rate"));
	assert_null(a);
	vm_aligner_config_init(&c, 16000);
	c.model_dir = "/nonexistent/visemed-model";
	assert_int_equal(vm_aligner_new(&c, &a, why, sizeof why), -ENOENT);
	assert_non_null(strstr(why, "/nonexistent/visemed-model/mdef"));
	assert_null(a);
	/* Debian's model, a dictionary that is not there */
	vm_aligner_config_init(&c, 16000);
	c.dict = "/nonexistent/visemed.dict";
	int r = vm_aligner_new(&c, &a, why, sizeof why);
	assert_int_equal(r, -ENOENT);
	assert_non_null(strstr(why, "/nonexistent/"));
	assert_null(a);
	assert_int_equal(vm_aligner_new(NULL, &a, why, sizeof why), -EINVAL);
	vm_aligner_free(NULL);
	struct vm_align_stats st;
	vm_aligner_stats(NULL, &st);
	assert_int_equal(st.words, 0);
	/* the default model: missing means the package */
	vm_aligner_config_init(&c, 16000);
	r = vm_aligner_new(&c, &a, why, sizeof why);
	if (r == -ENOENT)
		assert_non_null(strstr(why, "apt-get install pocketsphinx-en-us"));
	else
		assert_int_equal(r, 0);
	vm_aligner_free(a);
}

static void test_bad_text(void **state)
{
	NEED_ALIGNER(a, 16000);
	float *x = sig_noise(16000, 1.0, 0.01, 1);
	struct vm_recognised *v = (void *)&v; /* must stay untouched */
	size_t n = 99;
	char why[300] = "";
	const char *empty[] = {"", "   \n\t ", "!!! ... ?? -- ''", "-'-"};
	for (size_t i = 0; i < sizeof empty / sizeof *empty; i++) {
		why[0] = '\0';
		assert_int_equal(
		    vm_align(a, x, 16000, empty[i], &v, &n, NULL, NULL, why, sizeof why), -EINVAL);
		assert_true(why[0] != '\0');
		assert_ptr_equal(v, (void *)&v);
	}
	assert_int_equal(vm_align(a, x, 0, "hello", &v, &n, NULL, NULL, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "audio"));
	assert_int_equal(vm_align(a, NULL, 16000, "hello", &v, &n, NULL, NULL, why, sizeof why),
			 -EINVAL);
	assert_int_equal(vm_align(a, x, 16000, NULL, &v, &n, NULL, NULL, why, sizeof why), -EINVAL);
	assert_int_equal(vm_align(NULL, x, 16000, "hello", &v, &n, NULL, NULL, why, sizeof why),
			 -EINVAL);
	assert_ptr_equal(v, (void *)&v);
	free(x);
}

/* Words no dictionary has: espeak-ng pronounces them (with a warning
 * each), or, without espeak-ng, the call fails naming them. */
static void test_unknown_words(void **state)
{
	NEED_ALIGNER(a, 16000);
	float *x = sig_noise(16000, 2.0, 0.05, 2);
	struct vm_recognised *v = NULL;
	size_t n = 0;
	char why[300] = "";
	struct warnings w = {0};
	int r = vm_align(a, x, 32000, "Zqxjvw brrtplk", &v, &n, on_warning, &w, why, sizeof why);
#ifdef VM_TEST_ESPEAK
	assert_int_equal(r, 0);
	assert_true(w.n >= 2);
	assert_non_null(strstr(w.all, "'zqxjvw'"));
	assert_non_null(strstr(w.all, "'brrtplk'"));
	assert_non_null(strstr(w.all, "espeak-ng"));
	expect_well_formed(v, n, 2.0);
	struct vm_align_stats st;
	vm_aligner_stats(a, &st);
	assert_int_equal(st.words, 2);
	assert_int_equal(st.words_guessed, 2);
	free(v);
#else
	assert_int_equal(r, -EINVAL);
	assert_non_null(strstr(why, "no word of the text is in the dictionary"));
	assert_non_null(strstr(why, "zqxjvw"));
	assert_non_null(strstr(why, "brrtplk"));
	assert_int_equal(w.n, 2);
#endif
	/* a known word among them: aligned, the others named */
	w = (struct warnings){0};
	v = NULL;
	r = vm_align(a, x, 32000, "hello zqxjvw", &v, &n, on_warning, &w, why, sizeof why);
	assert_int_equal(r, 0);
	assert_true(w.n >= 1);
	assert_non_null(strstr(w.all, "zqxjvw"));
	expect_well_formed(v, n, 2.0);
	assert_true(count_speech(v, n) > 0);
	free(v);
	free(x);
}

/* Silence, noise and non-finite samples: phonemes, no crash. */
static void test_silence_and_noise(void **state)
{
	NEED_ALIGNER(a, 16000);
	const char *text = "Hello world, this is a test.";
	for (int k = 0; k < 4; k++) {
		float *x = k == 0   ? sig_alloc(48000)
			   : k == 1 ? sig_noise(16000, 3.0, 0.02, 3)
			   : k == 2 ? sig_noise(16000, 3.0, 0.9, 4)
				    : sig_sine(16000, 3.0, 220, 0.5);
		if (k == 3)
			for (size_t i = 0; i < 48000; i += 97)
				x[i] = i % 2 ? (float)NAN : (float)INFINITY;
		struct vm_recognised *v = NULL;
		size_t n = 0;
		char why[300] = "";
		struct warnings w = {0};
		int r = vm_align(a, x, 48000, text, &v, &n, on_warning, &w, why, sizeof why);
		if (r)
			fail_msg("signal %d: %d %s", k, r, why);
		expect_well_formed(v, n, 3.0);
		/* none of them is that text being said */
		if (w.n == 0)
			fail_msg("signal %d: no warning", k);
		if (verbose()) {
			struct vm_align_stats st;
			vm_aligner_stats(a, &st);
			printf("# signal %d: %zu phonemes, method %d, %zu warnings\n", k, n,
			       (int)st.method, w.n);
		}
		free(v);
		free(x);
	}
}

/* 10 000 words on two seconds: bounded time, phonemes, a warning. */
static void test_long_text_short_audio(void **state)
{
	NEED_ALIGNER(a, 16000);
	const char *words = "the quick brown fox jumps over the lazy dog and ";
	size_t len = strlen(words);
	/* 10 words a copy */
	char *text = malloc(len * 1000 + 1);
	for (size_t i = 0; i < 1000; i++)
		memcpy(text + i * len, words, len);
	text[len * 1000] = '\0';
	float *x = sig_noise(16000, 2.0, 0.05, 5);
	struct vm_recognised *v = NULL;
	size_t n = 0;
	char why[300] = "";
	struct warnings w = {0};
	double t0 = now_s();
	int r = vm_align(a, x, 32000, text, &v, &n, on_warning, &w, why, sizeof why);
	double dt = now_s() - t0;
	assert_int_equal(r, 0);
	expect_well_formed(v, n, 2.0);
	assert_true(w.n >= 1);
	assert_non_null(strstr(w.all, "more than"));
	struct vm_align_stats st;
	vm_aligner_stats(a, &st);
	assert_int_equal(st.words, 10000);
	assert_int_equal((int)st.method, (int)VM_ALIGN_RECOGNISED);
	printf("# 10000 words on 2 s: %.3f s\n", dt);
	if (dt > 10.0)
		fail_msg("10000 words on 2 s took %.1f s", dt);
	free(v);

	/* 10 000 words no dictionary has: each goes through espeak-ng (or is
	 * skipped), 20 warnings name them, one counts the rest */
	free(text);
	text = malloc(10000 * 7 + 1);
	for (int i = 0; i < 10000; i++)
		snprintf(text + 7 * i, 8, "zq%cxv%c ", 'a' + i % 26, 'a' + i / 26 % 26);
	w = (struct warnings){0};
	v = NULL;
	t0 = now_s();
	r = vm_align(a, x, 32000, text, &v, &n, on_warning, &w, why, sizeof why);
	dt = now_s() - t0;
	printf("# 10000 unknown words on 2 s: %.3f s, %zu warnings\n", dt, w.n);
	if (dt > 20.0)
		fail_msg("10000 unknown words on 2 s took %.1f s", dt);
#ifdef VM_TEST_ESPEAK
	assert_int_equal(r, 0);
	expect_well_formed(v, n, 2.0);
	assert_int_equal(w.n, 22); /* 20 words, the rest, too many phonemes */
	assert_non_null(strstr(w.all, "9980 more words"));
	free(v);
#else
	assert_int_equal(r, -EINVAL);
	assert_non_null(strstr(why, "no word of the text is in the dictionary"));
	assert_int_equal(w.n, 21);
#endif
	free(x);
	free(text);
}

#ifdef VM_TEST_ESPEAK

/* ------------------------------------------------------------------------
 * espeak-ng speech and its phoneme events
 * ------------------------------------------------------------------------ */

struct ref {
	char sym[9];
	double start_s, end_s;
	bool no_start; /* its start is not known (see synth()) */
};

struct speech {
	float *x;
	size_t n, cap;
	int rate;
	struct ref *ph;
	int *at; /* each event's sample */
	size_t n_ph, cap_ph;
};

static struct speech *synth_target;

static int on_synth(short *wav, int num, espeak_EVENT *ev)
{
	struct speech *s = synth_target;
	for (int i = 0; wav && i < num; i++) {
		if (s->n == s->cap) {
			s->cap = s->cap ? 2 * s->cap : 1 << 16;
			s->x = realloc(s->x, s->cap * sizeof *s->x);
			assert_non_null(s->x);
		}
		s->x[s->n++] = (float)wav[i] / 32768.0f;
	}
	for (; ev && ev->type != espeakEVENT_LIST_TERMINATED; ev++) {
		if (ev->type != espeakEVENT_PHONEME)
			continue;
		if (s->n_ph == s->cap_ph) {
			s->cap_ph = s->cap_ph ? 2 * s->cap_ph : 256;
			s->ph = realloc(s->ph, s->cap_ph * sizeof *s->ph);
			s->at = realloc(s->at, s->cap_ph * sizeof *s->at);
			assert_non_null(s->ph);
			assert_non_null(s->at);
		}
		memset(&s->ph[s->n_ph], 0, sizeof s->ph[s->n_ph]);
		memcpy(s->ph[s->n_ph].sym, ev->id.string, sizeof ev->id.string);
		s->at[s->n_ph++] = ev->sample;
	}
	return 0;
}

static int espeak_rate;

static struct speech synth(const char *text, const char *voice, int wpm, int pitch)
{
	if (!espeak_rate) {
		espeak_rate =
		    espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL,
				      espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_DONT_EXIT);
		assert_true(espeak_rate > 0);
	}
	assert_int_equal(espeak_SetVoiceByName(voice), EE_OK);
	espeak_SetParameter(espeakRATE, wpm, 0);
	espeak_SetParameter(espeakPITCH, pitch, 0);
	struct speech s = {.rate = espeak_rate};
	synth_target = &s;
	espeak_SetSynthCallback(on_synth);
	assert_int_equal(
	    espeak_Synth(text, strlen(text) + 1, 0, POS_CHARACTER, 0, espeakCHARS_UTF8, NULL, NULL),
	    EE_OK);
	espeak_Synchronize();
	synth_target = NULL;
	assert_true(s.n > 0 && s.n_ph > 0);
	for (size_t i = 0; i < s.n_ph; i++) {
		s.ph[i].start_s = (double)s.at[i] / s.rate;
		s.ph[i].end_s =
		    i + 1 < s.n_ph ? (double)s.at[i + 1] / s.rate : (double)s.n / s.rate;
	}
	/* espeak-ng stamps a voiceless stop at its release; its closure
	 * belongs to the stop (the lips or tongue close there), so the
	 * boundary moves to the closure's start where that is known: the
	 * start of the digital silence before the event, in the voices that
	 * make one.  Where it is not (breathy variants fill the closure with
	 * noise), the boundary is not compared.  After a pause the closure
	 * cannot be told from the pause: the boundary stays. */
	for (size_t i = 1; i < s.n_ph; i++) {
		const char *p = s.ph[i].sym;
		if (strcmp(p, "p") && strcmp(p, "t") && strcmp(p, "k") && strcmp(p, "tS"))
			continue;
		if (s.ph[i - 1].sym[0] == '_')
			continue;
		/* the silence ends at the event, within 5 ms */
		size_t end = (size_t)s.at[i],
		       stop = end > (size_t)s.rate / 200 ? end - (size_t)s.rate / 200 : 0;
		while (end > stop && s.x[end - 1] != 0.0f)
			end--;
		size_t begin = end;
		while (begin > 0 && s.x[begin - 1] == 0.0f)
			begin--;
		double closure = (double)(end - begin) / s.rate;
		double t = (double)begin / s.rate;
		if (closure < 0.01 || t <= s.ph[i - 1].start_s) {
			s.ph[i].no_start = true;
			continue;
		}
		s.ph[i - 1].end_s = t;
		s.ph[i].start_s = t;
	}
	return s;
}

static void speech_free(struct speech *s)
{
	free(s->x);
	free(s->ph);
	free(s->at);
}

/* ------------------------------------------------------------------------
 * Boundary errors
 * ------------------------------------------------------------------------ */

/* A phoneme for the comparison: its phone of visemed/phoneme.h and coarse
 * class (vowels and diphthongs one class). */
struct unit {
	vm_phone ph;
	int cls;
	double start_s, end_s;
	bool no_start;
};

static int coarse(vm_phone p)
{
	const struct vm_phone_info *i = vm_phone_get(p);
	if (!i)
		return -1;
	return i->cls == VM_PC_DIPHTHONG ? VM_PC_VOWEL : (int)i->cls;
}

static size_t units_of_ref(const struct speech *s, struct unit *u)
{
	size_t k = 0;
	for (size_t i = 0; i < s->n_ph; i++) {
		if (s->ph[i].end_s <= s->ph[i].start_s)
			continue;
		vm_phone p = vm_phone_decode(VM_ALPHA_ESPEAK, s->ph[i].sym, NULL);
		if (p == VM_PHONE_UNKNOWN)
			p = vm_phone_silence();
		/* consecutive pauses are one silence */
		if (k && p == vm_phone_silence() && u[k - 1].ph == p) {
			u[k - 1].end_s = s->ph[i].end_s;
			continue;
		}
		u[k++] = (struct unit){p, coarse(p), s->ph[i].start_s, s->ph[i].end_s,
				       s->ph[i].no_start};
		if (verbose())
			printf("#   ref %-4s %.3f-%.3f\n", s->ph[i].sym, s->ph[i].start_s,
			       s->ph[i].end_s);
	}
	return k;
}

static size_t units_of_hyp(const struct vm_recognised *v, size_t n, struct unit *u)
{
	for (size_t i = 0; i < n; i++) {
		vm_phone p = vm_phone_decode(VM_ALPHA_ARPABET, v[i].symbol, NULL);
		u[i] = (struct unit){p, coarse(p), v[i].start_s, v[i].end_s, false};
	}
	return n;
}

struct errors {
	double *e; /* seconds, signed: aligner minus reference */
	size_t n, cap;
	size_t ref_boundaries; /* all of the reference, matched or not */
};

static void add_error(struct errors *E, double e)
{
	if (E->n == E->cap) {
		E->cap = E->cap ? 2 * E->cap : 256;
		E->e = realloc(E->e, E->cap * sizeof *E->e);
		assert_non_null(E->e);
	}
	E->e[E->n++] = e;
}

/* Matches the two sequences (minimum cost: 0 for the same phone, 0.4 for
 * the same class, 1 for different classes, 0.7 to leave one out) and adds
 * the error of every boundary whose two sides are matched by class (and
 * whose reference time is known). */
static void boundary_errors(const struct unit *r, size_t nr, const struct unit *h, size_t nh,
			    struct errors *E)
{
	double *D = calloc((nr + 1) * (nh + 1), sizeof *D);
	char *B = calloc((nr + 1) * (nh + 1), 1);
	assert_non_null(D);
	assert_non_null(B);
#define AT(i, j) ((i) * (nh + 1) + (j))
	for (size_t i = 0; i <= nr; i++)
		for (size_t j = 0; j <= nh; j++) {
			if (!i && !j)
				continue;
			double best = 1e300;
			char how = 0;
			if (i && j) {
				double c = r[i - 1].ph == h[j - 1].ph	  ? 0.0
					   : r[i - 1].cls == h[j - 1].cls ? 0.4
									  : 1.0;
				best = D[AT(i - 1, j - 1)] + c;
				how = 'm';
			}
			if (i && D[AT(i - 1, j)] + 0.7 < best) {
				best = D[AT(i - 1, j)] + 0.7;
				how = 'r';
			}
			if (j && D[AT(i, j - 1)] + 0.7 < best) {
				best = D[AT(i, j - 1)] + 0.7;
				how = 'h';
			}
			D[AT(i, j)] = best;
			B[AT(i, j)] = how;
		}
	/* back from the end: pairs (i, j) matched by class, in reverse */
	size_t *mi = calloc(nr + nh + 1, sizeof *mi), *mj = calloc(nr + nh + 1, sizeof *mj);
	size_t nm = 0, i = nr, j = nh;
	while (i || j) {
		char how = B[AT(i, j)];
		if (how == 'm') {
			i--;
			j--;
			if (r[i].cls == h[j].cls) {
				mi[nm] = i;
				mj[nm++] = j;
			}
		} else if (how == 'r') {
			i--;
		} else {
			j--;
		}
	}
#undef AT
	E->ref_boundaries += nr ? nr - 1 : 0;
	/* mi/mj run backwards: consecutive pairs on both sides */
	for (size_t k = 0; k + 1 < nm; k++) {
		size_t i1 = mi[k], j1 = mj[k], i0 = mi[k + 1], j0 = mj[k + 1];
		if (i1 == i0 + 1 && j1 == j0 + 1 && !r[i1].no_start)
			add_error(E, h[j1].start_s - r[i1].start_s);
	}
	free(mi);
	free(mj);
	free(D);
	free(B);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

/* The q-quantile of |e| (0.5: median). */
static double abs_quantile(const struct errors *E, double q)
{
	if (!E->n)
		return 1e300;
	double *a = malloc(E->n * sizeof *a);
	for (size_t i = 0; i < E->n; i++)
		a[i] = fabs(E->e[i]);
	qsort(a, E->n, sizeof *a, cmp_double);
	double v = a[(size_t)(q * (double)(E->n - 1) + 0.5)];
	free(a);
	return v;
}

static double signed_median(const struct errors *E)
{
	if (!E->n)
		return 0;
	double *a = malloc(E->n * sizeof *a);
	memcpy(a, E->e, E->n * sizeof *a);
	qsort(a, E->n, sizeof *a, cmp_double);
	double v = a[E->n / 2];
	free(a);
	return v;
}

/* ------------------------------------------------------------------------
 * Speech tests
 * ------------------------------------------------------------------------ */

static const struct utterance {
	const char *text, *voice;
	int wpm, pitch;
} corpus[] = {
	{"The quick brown fox jumps over the lazy dog.", "en-us", 175, 50},
	{"She sells sea shells by the sea shore, and the shells she sells are surely "
	 "seashells.",
	 "en", 130, 30},
	{"Please call Stella and ask her to bring these things with her from the store.", "en+f3",
	 160, 80},
	{"A rainbow is a division of white light into many beautiful colours.", "en+m3", 200, 40},
	{"Hello world, this is visemed, a real time speech animation daemon.", "en-us", 230, 60},
	{"We were away a year ago when the yellow lion roared at the moon.", "en", 260, 70},
	{"Peter Piper picked a peck of pickled peppers.", "en+f3", 145, 55},
	{"How much wood would a woodchuck chuck if a woodchuck could chuck wood?", "en+m3", 175,
	 35},
	{"Thursday the thirteenth of June was a thoroughly thankless day.", "en-us", 130, 80},
	{"Judge the size of the vision by the measure of its treasure.", "en", 215, 45},
	{"Many animals, such as otters, beavers and moles, live near rivers.", "en+f3", 245, 65},
	{"It is easy to tell the depth of a well, but hard to reach the water.", "en+m3", 190, 30},
	/* a paragraph: the cost of a long grammar */
	{"When the sunlight strikes raindrops in the air, they act as a prism and form a "
	 "rainbow. The rainbow is a division of white light into many beautiful colours. These "
	 "take the shape of a long round arch, with its path high above, and its two ends "
	 "apparently beyond the horizon. There is, according to legend, a boiling pot of gold at "
	 "one end. People look, but no one ever finds it. When a man looks for something beyond "
	 "his reach, his friends say he is looking for the pot of gold at the end of the "
	 "rainbow.",
	 "en-us", 175, 50},
};
#define N_CORPUS (sizeof corpus / sizeof *corpus)

/* The whole corpus: well-formed results, boundary errors, cost, and how
 * often the retry and the fallback were needed. */
static void test_corpus(void **state)
{
	struct errors all = {0};
	size_t methods[4] = {0};
	double audio_s = 0, cpu_s = 0;
	for (size_t u = 0; u < N_CORPUS; u++) {
		const struct utterance *c = &corpus[u];
		struct speech s = synth(c->text, c->voice, c->wpm, c->pitch);
		NEED_ALIGNER(a, s.rate);
		struct vm_recognised *v = NULL;
		size_t n = 0;
		char why[300] = "";
		struct warnings w = {0};
		double t0 = now_s();
		int r = vm_align(a, s.x, s.n, c->text, &v, &n, on_warning, &w, why, sizeof why);
		double dt = now_s() - t0;
		if (r)
			fail_msg("utterance %zu: %d %s", u, r, why);
		double dur = (double)s.n / s.rate;
		expect_well_formed(v, n, dur);
		struct vm_align_stats st;
		vm_aligner_stats(a, &st);
		methods[st.method]++;
		audio_s += dur;
		cpu_s += dt;

		/* the speech is covered: the aligner's speech begins and ends
		 * near the reference's (a quiet last nasal may go to the final
		 * silence) */
		struct unit *ru = calloc(s.n_ph, sizeof *ru), *hu = calloc(n, sizeof *hu);
		size_t nr = units_of_ref(&s, ru), nh = units_of_hyp(v, n, hu);
		double rs = -1, re = -1, hs = -1, he = -1;
		for (size_t i = 0; i < nr; i++)
			if (ru[i].cls != VM_PC_SILENCE) {
				rs = rs < 0 ? ru[i].start_s : rs;
				re = ru[i].end_s;
			}
		for (size_t i = 0; i < nh; i++)
			if (hu[i].cls != VM_PC_SILENCE) {
				hs = hs < 0 ? hu[i].start_s : hs;
				he = hu[i].end_s;
			}
		if (fabs(hs - rs) > 0.15 || fabs(he - re) > 0.15)
			fail_msg("utterance %zu: speech %.3f-%.3f s, the reference's %.3f-%.3f s",
				 u, hs, he, rs, re);
		if (st.method != VM_ALIGN_RECOGNISED && count_speech(v, n) < st.phones)
			fail_msg("utterance %zu: %zu phonemes aligned, the text has %zu", u,
				 count_speech(v, n), st.phones);

		struct errors e = {0};
		boundary_errors(ru, nr, hu, nh, &e);
		all.ref_boundaries += e.ref_boundaries;
		for (size_t i = 0; i < e.n; i++)
			add_error(&all, e.e[i]);
		printf("# %2zu %-6s %3d wpm pitch %2d: %5.2f s, %3zu boundaries of %3zu, median "
		       "%5.1f ms, p90 %5.1f ms, bias %+5.1f ms, %.3fx real time, method %d, %zu "
		       "warnings\n",
		       u, c->voice, c->wpm, c->pitch, dur, e.n, e.ref_boundaries,
		       1000 * abs_quantile(&e, 0.5), 1000 * abs_quantile(&e, 0.9),
		       1000 * signed_median(&e), dt / dur, (int)st.method, w.n);
		if (verbose()) {
			for (size_t i = 0; i < n; i++)
				printf("#   hyp %-4s %.3f-%.3f\n", v[i].symbol, v[i].start_s,
				       v[i].end_s);
		}
		free(e.e);
		free(ru);
		free(hu);
		free(v);
		speech_free(&s);
	}
	double med = abs_quantile(&all, 0.5), p90 = abs_quantile(&all, 0.9);
	printf("# corpus: %zu utterances, %.1f s; %zu boundaries compared of %zu; median %.1f "
	       "ms, p90 %.1f ms, signed median %+.1f ms; %.3fx real time; first search %zu, "
	       "retry %zu, fallback %zu\n",
	       N_CORPUS, audio_s, all.n, all.ref_boundaries, 1000 * med, 1000 * p90,
	       1000 * signed_median(&all), cpu_s / audio_s, methods[0], methods[1], methods[2]);
	/* thresholds well above what is measured (see the report) */
	if (med > 0.040 || p90 > 0.120)
		fail_msg("boundary error: median %.1f ms, p90 %.1f ms", 1000 * med, 1000 * p90);
	if (all.n < all.ref_boundaries / 2)
		fail_msg("only %zu of %zu boundaries compared", all.n, all.ref_boundaries);
	if (methods[2] > N_CORPUS / 4)
		fail_msg("the fallback was used for %zu of %zu utterances", methods[2], N_CORPUS);
	free(all.e);
}

/* The median boundary error of one utterance aligned at `rate`. */
static double align_error(struct speech *s, const char *text, double rate, struct warnings *w,
			  struct vm_recognised **v, size_t *n)
{
	float *x = s->x;
	size_t nx = s->n;
	if (rate != s->rate) {
		nx = (size_t)((double)s->n * rate / s->rate + 0.5);
		x = sig_alloc(nx);
		soxr_quality_spec_t q = soxr_quality_spec(SOXR_HQ, 0);
		size_t done = 0;
		assert_null(
		    soxr_oneshot(s->rate, rate, 1, s->x, s->n, NULL, x, nx, &done, NULL, &q, NULL));
		nx = done;
	}
	struct vm_aligner *a = aligner(rate);
	assert_non_null(a);
	char why[300] = "";
	int r = vm_align(a, x, nx, text, v, n, on_warning, w, why, sizeof why);
	if (r)
		fail_msg("%g Hz: %d %s", rate, r, why);
	expect_well_formed(*v, *n, (double)nx / rate);
	struct unit *ru = calloc(s->n_ph, sizeof *ru), *hu = calloc(*n, sizeof *hu);
	size_t nr = units_of_ref(s, ru), nh = units_of_hyp(*v, *n, hu);
	struct errors e = {0};
	boundary_errors(ru, nr, hu, nh, &e);
	double med = abs_quantile(&e, 0.5);
	free(e.e);
	free(ru);
	free(hu);
	if (x != s->x)
		free(x);
	return med;
}

/* 8 to 48 kHz: the same utterance aligns about as well at every rate. */
static void test_sample_rates(void **state)
{
	NEED_ALIGNER(probe, 16000);
	(void)probe;
	const double rates[] = {8000, 11025, 16000, 22050, 44100, 48000};
	struct speech s = synth(corpus[0].text, corpus[0].voice, corpus[0].wpm, corpus[0].pitch);
	for (size_t k = 0; k < sizeof rates / sizeof *rates; k++) {
		struct warnings w = {0};
		struct vm_recognised *v = NULL;
		size_t n = 0;
		double med = align_error(&s, corpus[0].text, rates[k], &w, &v, &n);
		printf("# %5.0f Hz: median boundary error %.1f ms, %zu warnings\n", rates[k],
		       1000 * med, w.n);
		if (med > 0.040)
			fail_msg("%.0f Hz: median boundary error %.1f ms", rates[k], 1000 * med);
		free(v);
	}
	speech_free(&s);
}

/* The result is a function of the audio and the text only: the same call
 * after others gives the same phonemes and times. */
static void test_deterministic(void **state)
{
	struct speech s1 = synth(corpus[3].text, corpus[3].voice, corpus[3].wpm, corpus[3].pitch);
	struct speech s2 = synth(corpus[7].text, corpus[7].voice, corpus[7].wpm, corpus[7].pitch);
	NEED_ALIGNER(a, s1.rate);
	struct vm_recognised *v1 = NULL, *v2 = NULL, *v3 = NULL;
	size_t n1 = 0, n2 = 0, n3 = 0;
	char why[300] = "";
	assert_int_equal(
	    vm_align(a, s1.x, s1.n, corpus[3].text, &v1, &n1, NULL, NULL, why, sizeof why), 0);
	assert_int_equal(
	    vm_align(a, s2.x, s2.n, corpus[7].text, &v2, &n2, NULL, NULL, why, sizeof why), 0);
	assert_int_equal(
	    vm_align(a, s1.x, s1.n, corpus[3].text, &v3, &n3, NULL, NULL, why, sizeof why), 0);
	assert_int_equal(n1, n3);
	for (size_t i = 0; i < n1; i++) {
		assert_string_equal(v1[i].symbol, v3[i].symbol);
		assert_true(v1[i].start_s == v3[i].start_s && v1[i].end_s == v3[i].end_s);
	}
	free(v1);
	free(v2);
	free(v3);
	speech_free(&s1);
	speech_free(&s2);
}

/* The warnings as TAP comments, a line each. */
static void print_warnings(const struct warnings *w)
{
	for (const char *p = w->all; *p;) {
		size_t len = strcspn(p, "\n");
		printf("#   %.*s\n", (int)len, p);
		p += len + (p[len] == '\n');
	}
}

/* Appends s to the take, then `pause_s` of digital silence (a pause in the
 * reference too). */
static void take_append(struct speech *take, const struct speech *s, double pause_s)
{
	double at = (double)take->n / s->rate;
	size_t pause = (size_t)(pause_s * s->rate);
	take->rate = s->rate;
	take->x = realloc(take->x, (take->n + s->n + pause) * sizeof *take->x);
	take->ph = realloc(take->ph, (take->n_ph + s->n_ph + 1) * sizeof *take->ph);
	assert_non_null(take->x);
	assert_non_null(take->ph);
	memcpy(take->x + take->n, s->x, s->n * sizeof *s->x);
	memset(take->x + take->n + s->n, 0, pause * sizeof *take->x);
	take->n += s->n + pause;
	for (size_t i = 0; i < s->n_ph; i++) {
		struct ref r = s->ph[i];
		r.start_s += at;
		r.end_s += at;
		take->ph[take->n_ph++] = r;
	}
	struct ref gap = {"_:", at + (double)s->n / s->rate, (double)take->n / s->rate, false};
	take->ph[take->n_ph++] = gap;
}

/* The median and p90 boundary error of v against the take; prints them. */
static void take_errors(const struct speech *take, const struct vm_recognised *v, size_t n,
			const char *what, double *med, double *p90)
{
	struct unit *ru = calloc(take->n_ph, sizeof *ru), *hu = calloc(n, sizeof *hu);
	size_t nr = units_of_ref(take, ru), nh = units_of_hyp(v, n, hu);
	struct errors e = {0};
	boundary_errors(ru, nr, hu, nh, &e);
	*med = abs_quantile(&e, 0.5);
	*p90 = abs_quantile(&e, 0.9);
	printf("# long take, %s: %zu boundaries of %zu, median %.1f ms, p90 %.1f ms\n", what, e.n,
	       e.ref_boundaries, 1000 * *med, 1000 * *p90);
	free(e.e);
	free(ru);
	free(hu);
}

/* A long take, the first 12 lines of the corpus one after the other with
 * 0.8 s pauses (some 52 s), aligned piece by piece: with its own text
 * (every piece aligned, nothing left out, boundaries as good as the
 * corpus's), with a line more in the text than in the take (its 10 words
 * left out with a warning, every piece still aligned) and with a line less
 * (that piece recognised, with a warning naming its span, the others
 * aligned); its first seven lines (29 s) with the line more, where the
 * whole-file search fails first. */
static void test_long_take(void **state)
{
	struct speech take = {0};
	char text[4096] = "", more[4096] = "", less[4096] = "";
	const char *extra = "Bob may pop the bubble, and mum bought a map.";
	double line7_s = 0, line7_e = 0;
	for (size_t u = 0; u < 12; u++) {
		const struct utterance *c = &corpus[u];
		struct speech s = synth(c->text, c->voice, c->wpm, c->pitch);
		if (u == 6)
			line7_s = (double)take.n / s.rate;
		take_append(&take, &s, 0.8);
		if (u == 6)
			line7_e = (double)take.n / s.rate;
		speech_free(&s);
		size_t t = strlen(text), m = strlen(more), l = strlen(less);
		snprintf(text + t, sizeof text - t, "%s%s", u ? " " : "", c->text);
		snprintf(more + m, sizeof more - m, "%s%s%s%s", u ? " " : "", c->text,
			 u == 5 ? " " : "", u == 5 ? extra : "");
		if (u != 6)
			snprintf(less + l, sizeof less - l, "%s%s", l ? " " : "", c->text);
	}
	NEED_ALIGNER(a, take.rate);
	double dur = (double)take.n / take.rate;
	assert_true(dur > 40.0);
	const char *texts[] = {text, more, less};
	const char *names[] = {"its text", "a line more", "a line less"};
	for (size_t k = 0; k < 3; k++) {
		struct warnings w = {0};
		struct vm_recognised *v = NULL;
		size_t n = 0;
		char why[300] = "";
		double t0 = now_s();
		int r = vm_align(a, take.x, take.n, texts[k], &v, &n, on_warning, &w, why, sizeof why);
		double dt = now_s() - t0;
		if (r)
			fail_msg("%s: %d %s", names[k], r, why);
		expect_well_formed(v, n, dur);
		struct vm_align_stats st;
		vm_aligner_stats(a, &st);
		printf("# long take, %s: %.1f s, %zu pieces, %zu recognised, %zu words of %zu left "
		       "out, %.3fx real time, %zu warnings\n",
		       names[k], dur, st.pieces, st.pieces_recognised, st.words_left_out, st.words,
		       dt / dur, w.n);
		print_warnings(&w);
		assert_int_equal((int)st.method, (int)VM_ALIGN_PIECES);
		assert_true(st.pieces >= 6);
		double med, p90;
		take_errors(&take, v, n, names[k], &med, &p90);
		if (k < 2) {
			assert_int_equal(st.pieces_recognised, 0);
			assert_int_equal(st.words_left_out, k == 0 ? 0 : 10);
			if (med > 0.040 || p90 > 0.120)
				fail_msg("%s: boundary error: median %.1f ms, p90 %.1f ms", names[k],
					 1000 * med, 1000 * p90);
		}
		/* (its text has one word out of the dictionary: "visemed") */
		if (k == 0 && (strstr(w.all, "left out") || strstr(w.all, "recognised") ||
			       strstr(w.all, "may not match")))
			fail_msg("its own text: %s", w.all);
		/* lines 1-6 have 77 words; the 10 of the line more come next */
		if (k == 1 && !strstr(w.all, "words 78-87 of the text (of 157) are not in the audio"))
			fail_msg("a line more: no warning for its words 78-87: %s", w.all);
		if (k == 2) {
			/* the missing line's piece, and at most one word of the
			 * next line lost at the re-start */
			assert_true(st.pieces_recognised >= 1 && st.pieces_recognised <= 2);
			assert_true(st.words_left_out <= 2);
			double s0, s1;
			const char *p = strstr(w.all, "no alignment of the text for ");
			if (!p || sscanf(p, "no alignment of the text for %lf-%lf s", &s0, &s1) != 2)
				fail_msg("a line less: no warning with the span: %s", w.all);
			if (s0 > line7_s + 0.5 || s1 < line7_e - 0.9)
				fail_msg("a line less: recognised %.2f-%.2f s, the line is %.2f-%.2f s",
					 s0, s1, line7_s, line7_e);
			/* the other lines are aligned: as good as the corpus there */
			if (med > 0.040)
				fail_msg("a line less: median boundary error %.1f ms", 1000 * med);
		}
		free(v);
	}
	/* The first seven lines, 29 s, with the line more: under 40 s the
	 * whole-file search comes first; it finds no path, and the pieces
	 * leave the line out as above. */
	size_t cut = 0;
	for (size_t i = 0; i < take.n_ph; i++)
		if (take.ph[i].start_s < line7_e)
			cut = i + 1;
	take.n = (size_t)(line7_e * take.rate + 0.5);
	take.n_ph = cut;
	char *p7 = strstr(more, corpus[7].text);
	assert_non_null(p7);
	p7[-1] = '\0';
	struct warnings w = {0};
	struct vm_recognised *v = NULL;
	size_t n = 0;
	char why[300] = "";
	if (vm_align(a, take.x, take.n, more, &v, &n, on_warning, &w, why, sizeof why))
		fail_msg("seven lines: %s", why);
	expect_well_formed(v, n, line7_e);
	struct vm_align_stats st;
	vm_aligner_stats(a, &st);
	printf("# seven lines and a line more: %.1f s, method %d, %zu pieces, %zu words left out\n",
	       line7_e, (int)st.method, st.pieces, st.words_left_out);
	print_warnings(&w);
	assert_int_equal((int)st.method, (int)VM_ALIGN_PIECES);
	assert_non_null(strstr(w.all, "found no path through the text (beam 1e-300): aligning it "
				      "piece by piece"));
	assert_int_equal(st.words_left_out, 10);
	assert_int_equal(st.pieces_recognised, 0);
	double med, p90;
	take_errors(&take, v, n, "seven lines and a line more", &med, &p90);
	if (med > 0.040 || p90 > 0.120)
		fail_msg("seven lines: boundary error: median %.1f ms, p90 %.1f ms", 1000 * med,
			 1000 * p90);
	free(v);
	speech_free(&take);
}

/* A text that is not what was said: warnings, still phonemes. */
static void test_mismatched_text(void **state)
{
	struct speech s = synth(corpus[0].text, corpus[0].voice, corpus[0].wpm, corpus[0].pitch);
	NEED_ALIGNER(a, s.rate);
	const char *texts[] = {
	    corpus[2].text,				     /* another sentence */
	    "The quick brown fox.",			     /* the first words only */
	    "Lazy dog, the over jumps fox brown quick the.", /* backwards */
	    corpus[12].text,				     /* a longer text */
	};
	double dur = (double)s.n / s.rate;
	for (size_t k = 0; k < sizeof texts / sizeof *texts; k++) {
		struct warnings w = {0};
		struct vm_recognised *v = NULL;
		size_t n = 0;
		char why[300] = "";
		int r = vm_align(a, s.x, s.n, texts[k], &v, &n, on_warning, &w, why, sizeof why);
		if (r)
			fail_msg("text %zu: %d %s", k, r, why);
		expect_well_formed(v, n, dur);
		assert_true(count_speech(v, n) > 0);
		struct vm_align_stats st;
		vm_aligner_stats(a, &st);
		printf("# wrong text %zu: %zu phonemes, method %d, silence over %.0f %% of the "
		       "loud audio, %zu warnings: %s\n",
		       k, n, (int)st.method, 100 * st.silence_in_speech, w.n, w.last);
		if (w.n == 0)
			fail_msg("text %zu: no warning", k);
		free(v);
	}
	/* the right text: no warning */
	struct warnings w = {0};
	struct vm_recognised *v = NULL;
	size_t n = 0;
	char why[300] = "";
	assert_int_equal(
	    vm_align(a, s.x, s.n, corpus[0].text, &v, &n, on_warning, &w, why, sizeof why), 0);
	if (w.n)
		fail_msg("the right text: %zu warnings: %s", w.n, w.last);
	free(v);
	speech_free(&s);
}

#endif /* VM_TEST_ESPEAK */

static int teardown(void **state)
{
	vm_aligner_free(shared);
	shared = NULL;
	return 0;
}

int main(void)
{
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_config_errors),
	    cmocka_unit_test(test_bad_text),
	    cmocka_unit_test(test_unknown_words),
	    cmocka_unit_test(test_silence_and_noise),
	    cmocka_unit_test(test_long_text_short_audio),
#ifdef VM_TEST_ESPEAK
	    cmocka_unit_test(test_corpus),
	    cmocka_unit_test(test_sample_rates),
	    cmocka_unit_test(test_deterministic),
	    cmocka_unit_test(test_mismatched_text),
	    cmocka_unit_test(test_long_take),
#endif
	};
	/* VM_TEST_ALIGN_ONLY=test_corpus runs one test (a glob) */
	if (getenv("VM_TEST_ALIGN_ONLY"))
		cmocka_set_test_filter(getenv("VM_TEST_ALIGN_ONLY"));
	return cmocka_run_group_tests_name("align", tests, NULL, teardown);
}

#else /* no aligner in this build */

static void test_no_aligner(void **state)
{
	struct vm_aligner_config c;
	vm_aligner_config_init(&c, 16000);
	struct vm_aligner *a = NULL;
	char why[300] = "";
	assert_int_equal(vm_aligner_new(&c, &a, why, sizeof why), -ENOSYS);
	assert_null(a);
	assert_non_null(strstr(why, "libpocketsphinx-dev"));
	assert_non_null(strstr(why, "libsoxr-dev"));
	float x[160] = {0};
	struct vm_recognised *v = NULL;
	size_t n = 0;
	assert_int_equal(vm_align(a, x, 160, "hello", &v, &n, NULL, NULL, why, sizeof why),
			 -ENOSYS);
	vm_aligner_free(NULL);
	struct vm_align_stats st;
	vm_aligner_stats(NULL, &st);
	assert_int_equal(st.words, 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_no_aligner),
	};
	return cmocka_run_group_tests_name("align", tests, NULL, NULL);
}

#endif
