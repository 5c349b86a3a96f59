/* Tests of the model: configuration, Eq. 1-2, co-articulation and the
 * incremental scheduler (model.h, weights.h, coart.h, scheduler.h). */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "alloc_count.h"
#include "signal.h"
#include "visemed/coart.h"
#include "visemed/model.h"
#include "visemed/scheduler.h"
#include "visemed/weights.h"

static struct vm_model *model(void)
{
	char why[256] = "";
	struct vm_model *m = NULL;
	vm_model_default(&m, why, sizeof why);
	if (!m)
		fail_msg("default model: %s", why);
	return m;
}

static vm_phone ph(const char *sampa)
{
	vm_phone p = vm_phone_find(sampa);
	assert_true(p != VM_PHONE_UNKNOWN);
	return p;
}

/* ---- Eq. 1-2 ---- */

static void test_weight_map(void **state)
{
	struct vm_ref_range f = {85, 125, 180};
	struct vm_weight_range w = {0.4, 0.7, 1.0};
	assert_float_equal(vm_weight_map(125, &f, &w), 0.7, 1e-12);  /* F̄ -> W̄ */
	assert_float_equal(vm_weight_map(85, &f, &w), 0.4, 1e-12);   /* Fmin -> Wmin */
	assert_float_equal(vm_weight_map(180, &f, &w), 1.0, 1e-12);  /* Fmax -> Wmax */
	assert_float_equal(vm_weight_map(105, &f, &w), 0.55, 1e-12); /* linear below */
	assert_float_equal(vm_weight_map(152.5, &f, &w), 0.85, 1e-12); /* and above */
	assert_float_equal(vm_weight_map(300, &f, &w), 1.0, 1e-12);  /* clamped */
	assert_float_equal(vm_weight_map(20, &f, &w), 0.4, 1e-12);
	assert_float_equal(vm_weight_map(NAN, &f, &w), 0.7, 1e-12);
	/* zero-width halves */
	struct vm_ref_range top = {85, 125, 125}, bottom = {125, 125, 180}, none = {9, 9, 9};
	assert_float_equal(vm_weight_map(125, &top, &w), 0.7, 1e-12);
	assert_float_equal(vm_weight_map(130, &top, &w), 1.0, 1e-12);
	assert_float_equal(vm_weight_map(105, &top, &w), 0.55, 1e-12);
	assert_float_equal(vm_weight_map(124, &bottom, &w), 0.4, 1e-12);
	assert_float_equal(vm_weight_map(9, &none, &w), 0.7, 1e-12);
	assert_float_equal(vm_weight_map(10, &none, &w), 1.0, 1e-12);
	assert_float_equal(vm_weight_map(8, &none, &w), 0.4, 1e-12);
}

static void test_weight_by_class(void **state)
{
	struct vm_ref_range f = {85, 125, 180}, i = {58, 68, 78};
	struct vm_weight_range w = {0.4, 0.7, 1.0};
	/* high pitch, low intensity */
	struct vm_interval_stats s = {.n_frames = 10, .n_voiced = 10, .f0_mean_hz = 180,
				      .intensity_db = 58};
	assert_float_equal(vm_expressive_weight(VM_PC_VOWEL, &w, &s, &f, &i), 0.7, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_DIPHTHONG, &w, &s, &f, &i), 0.7, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_PLOSIVE, &w, &s, &f, &i), 1.0, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_FRICATIVE, &w, &s, &f, &i), 1.0, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_NASAL, &w, &s, &f, &i), 0.7, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_APPROXIMANT, &w, &s, &f, &i), 0.7, 1e-12);
	/* both high: vowel at Wmax */
	s.intensity_db = 78;
	assert_float_equal(vm_expressive_weight(VM_PC_VOWEL, &w, &s, &f, &i), 1.0, 1e-12);
	/* no voiced frame: W_F = W̄, intensity still counts for vowels */
	s.n_voiced = 0;
	assert_float_equal(vm_expressive_weight(VM_PC_PLOSIVE, &w, &s, &f, &i), 0.7, 1e-12);
	assert_float_equal(vm_expressive_weight(VM_PC_VOWEL, &w, &s, &f, &i), 0.85, 1e-12);
	/* no frame at all */
	s.n_frames = 0;
	assert_float_equal(vm_expressive_weight(VM_PC_VOWEL, &w, &s, &f, &i), 0.7, 1e-12);
}

static void test_refstats(void **state)
{
	struct vm_refstats r;
	assert_int_equal(vm_refstats_init(&r, 100), 0);
	struct vm_voice_profile seed = {.f0_hz = {85, 125, 180}, .intensity_db = {58, 68, 78}};
	struct vm_ref_range f, i;
	vm_refstats_range(&r, 5, 95, 50, &seed, &f, &i);
	assert_float_equal(f.mean, 125, 1e-9); /* nothing heard: the seed */
	/* 100 voiced frames from 200 to 299 Hz, 60..70 dB */
	for (int k = 0; k < 100; k++) {
		struct vm_track_frame fr = {.voiced = true, .f0_hz = 200.0f + k,
					    .intensity_db = 60.0f + k * 0.1f};
		vm_refstats_add(&r, &fr);
	}
	vm_refstats_range(&r, 5, 95, 50, &seed, &f, &i);
	assert_float_equal(f.mean, 249.5, 0.01);
	assert_float_equal(f.min, 205, 3.0); /* quarter-semitone bins */
	assert_float_equal(f.max, 295, 4.0);
	assert_float_equal(i.min, 60.5, 0.3);
	assert_float_equal(i.max, 69.5, 0.3);
	/* the window slides: 100 unvoiced frames push the voiced ones out */
	for (int k = 0; k < 100; k++) {
		struct vm_track_frame fr = {.voiced = false, .intensity_db = -300};
		vm_refstats_add(&r, &fr);
	}
	assert_int_equal(r.n_voiced, 0);
	vm_refstats_range(&r, 5, 95, 50, &seed, &f, &i);
	assert_float_equal(f.max, 180, 1e-9);
	/* blending: 25 of 50 voiced frames -> halfway between seed and measured */
	vm_refstats_clear(&r);
	for (int k = 0; k < 25; k++) {
		struct vm_track_frame fr = {.voiced = true, .f0_hz = 225, .intensity_db = 68};
		vm_refstats_add(&r, &fr);
	}
	vm_refstats_range(&r, 5, 95, 50, &seed, &f, &i);
	assert_float_equal(f.mean, 175, 0.01);
	vm_refstats_destroy(&r);
}

/* ---- co-articulation ---- */

static void test_envelope(void **state)
{
	struct vm_model *m = model();
	const struct vm_emotion *e = &m->emotions[vm_model_emotion(m, "neutral")];
	struct vm_instance in;
	/* a vowel after a consonant, before a consonant, 200 ms long */
	vm_coart_timing(e, 1.0, 1.2, VM_KIND_CONSONANT, VM_KIND_VOWEL, VM_KIND_CONSONANT, 1.0,
			0.12, 0.12, &in);
	assert_float_equal(in.rise_from_s, 1.0 - e->c[0][1] * e->onset_s, 1e-12);
	assert_float_equal(in.fall_to_s, 1.2 + e->c[1][0] * e->offset_s, 1e-12);
	assert_float_equal(in.rise_to_s, 1.0 + e->ramp_s, 1e-12);
	assert_float_equal(vm_coart_envelope(&in, in.rise_from_s), 0.0, 0.0);
	assert_true(vm_coart_envelope(&in, in.rise_from_s + 0.01) > 0.0);
	assert_float_equal(vm_coart_envelope(&in, 1.1), 1.0, 0.0); /* plateau */
	assert_float_equal(vm_coart_envelope(&in, in.fall_to_s), 0.0, 0.0);
	/* smooth: no step, slope bounded by 1.5 / ramp length */
	double prev = 0.0, maxd = 0.0;
	for (double t = 0.8; t < 1.5; t += 0.0005) {
		double v = vm_coart_envelope(&in, t);
		maxd = fmax(maxd, fabs(v - prev) / 0.0005);
		prev = v;
	}
	double shortest = fmin(in.rise_to_s - in.rise_from_s, in.fall_to_s - in.fall_from_s);
	assert_true(maxd <= 1.5 / shortest + 1e-6);
	/* lead capped by the lookahead; a short phoneme peaks at its middle */
	vm_coart_timing(e, 1.0, 1.04, VM_KIND_PAUSE, VM_KIND_CONSONANT, VM_KIND_VOWEL, 1.0, 0.05,
			0.05, &in);
	assert_float_equal(in.rise_from_s, 0.95, 1e-12);
	assert_float_equal(in.rise_to_s, 1.02, 1e-12);
	assert_float_equal(in.fall_from_s, 1.02, 1e-12);
	/* fast speech shortens the intervals */
	double slow = vm_coart_rate(e, 0.12, 0.12), fast = vm_coart_rate(e, 0.04, 0.04);
	assert_float_equal(slow, 1.0, 0.0);
	assert_true(fast < 0.5 && fast >= e->rate_min);
	/* influence by transition class */
	assert_float_equal(vm_coart_influence(e, VM_KIND_VOWEL, VM_KIND_VOWEL), e->c[1][1], 0);
	assert_float_equal(vm_coart_influence(e, VM_KIND_PAUSE, VM_KIND_VOWEL), e->c_pause, 0);
	vm_model_unref(m);
}

static void test_frame_combination(void **state)
{
	struct vm_model *m = model();
	double acc[VM_MAX_VISEMES];
	float w[VM_MAX_VISEMES];
	int ahh = vm_model_viseme(m, "AHH"), mbp = vm_model_viseme(m, "MBP");
	vm_coart_frame_begin(m, acc);
	vm_coart_frame_add(acc, ahh, 0.8);
	vm_coart_frame_add(acc, ahh, 0.5);
	vm_coart_frame_end(m, acc, w);
	assert_float_equal(w[ahh], 0.9, 1e-6); /* 1 - 0.2 * 0.5 */
	assert_float_equal(w[m->rest], 0.1, 1e-6);
	/* a dominant viseme holds against its neighbours */
	vm_coart_frame_begin(m, acc);
	vm_coart_frame_add(acc, ahh, 0.9);
	vm_coart_frame_add(acc, mbp, 0.9);
	vm_coart_frame_end(m, acc, w);
	assert_float_equal(w[mbp], 0.9, 1e-6);
	assert_float_equal(w[ahh], 0.09, 1e-6);
	for (int v = 0; v < m->n_visemes; v++)
		assert_true(w[v] >= 0.0f && w[v] <= 1.0f);
	vm_model_unref(m);
}

/* ---- the model file ---- */

static void test_default_model(void **state)
{
	struct vm_model *m = model();
	int v[2];
	/* Figure 1: h @ l @U -> GK AHH L OHH UUU */
	assert_int_equal(vm_model_visemes_of(m, ph("h"), VM_PC_SILENCE, v), 1);
	assert_string_equal(m->visemes[v[0]].name, "GK");
	assert_int_equal(vm_model_visemes_of(m, ph("@"), VM_PC_SILENCE, v), 1);
	assert_string_equal(m->visemes[v[0]].name, "AHH");
	assert_int_equal(vm_model_visemes_of(m, ph("l"), VM_PC_SILENCE, v), 1);
	assert_string_equal(m->visemes[v[0]].name, "L");
	assert_int_equal(vm_model_visemes_of(m, ph("@U"), VM_PC_SILENCE, v), 2);
	assert_string_equal(m->visemes[v[0]].name, "OHH");
	assert_string_equal(m->visemes[v[1]].name, "UUU");
	assert_int_equal(vm_model_visemes_of(m, ph("_"), VM_PC_SILENCE, v), 0);
	/* every phone of the inventory has a viseme or is a pause */
	for (size_t p = 0; p < vm_phone_count(); p++)
		assert_true(m->map[p][0] >= 0);
	/* unknown symbols: nearest class */
	assert_int_equal(vm_model_visemes_of(m, VM_PHONE_UNKNOWN, VM_PC_VOWEL, v), 1);
	assert_string_equal(m->visemes[v[0]].name, "AHH");
	assert_int_equal(vm_model_visemes_of(m, VM_PHONE_UNKNOWN, VM_PC_SILENCE, v), 0);
	assert_true(vm_model_emotion(m, "neutral") >= 0 && vm_model_emotion(m, "happy") >= 0 &&
		    vm_model_emotion(m, "sad") >= 0 && vm_model_emotion(m, "angry") >= 0);
	int idx;
	assert_int_equal(vm_model_profile(m, "male", &idx), 0);
	assert_float_equal(m->profiles[idx].f0_hz.min, 85, 0);
	assert_float_equal(m->profiles[idx].f0_hz.max, 180, 0);
	assert_int_equal(vm_model_profile(m, "female", &idx), 0);
	assert_float_equal(m->profiles[idx].f0_hz.min, 165, 0);
	assert_int_equal(vm_model_profile(m, "auto", &idx), 0);
	assert_int_equal(idx, -1);
	assert_int_equal(vm_model_profile(m, "robot", &idx), -ENOENT);
	/* emotions inherit from neutral and differ where they say so */
	const struct vm_emotion *n = &m->emotions[vm_model_emotion(m, "neutral")];
	const struct vm_emotion *h = &m->emotions[vm_model_emotion(m, "happy")];
	assert_float_equal(h->ramp_s, n->ramp_s, 0);
	assert_true(h->onset_s != n->onset_s);
	assert_true(n->deletable[ph("h")] && n->deletable[ph("t")] && !n->deletable[ph("p")]);
	vm_model_unref(m);
}

static void expect_model_error(const char *json, const char *words)
{
	char why[256] = "";
	struct vm_model *m = NULL;
	vm_model_parse(json, strlen(json), &m, why, sizeof why);
	if (m)
		fail_msg("accepted: %s", json);
	if (!strstr(why, words))
		fail_msg("error '%s' does not mention '%s'", why, words);
}

static void test_model_errors(void **state)
{
	expect_model_error("{", "invalid JSON");
	expect_model_error("[]", "object");
	expect_model_error("{\"visemes\": 3}", "visemes");
	expect_model_error("{\"visemes\": [{\"name\": \"sil\", \"rest\": true},"
			   "{\"name\": \"A\", \"weight\": [0.9, 0.5, 1.0]}]}",
			   "visemes[1].weight");
	expect_model_error("{\"visemes\": [{\"name\": \"sil\"}, {\"name\": \"A\", \"weight\": "
			   "[0.1, 0.5, 1.0]}]}",
			   "visemes[0]");
	expect_model_error("{\"visemes\": [{\"name\": \"sil\", \"rest\": true},"
			   "{\"name\": \"A\", \"weight\": [0.1, 0.5, 1]}],"
			   "\"phonemes\": {\"@\": \"B\"}}",
			   "phonemes.@");
	expect_model_error("{\"visemes\": [{\"name\": \"sil\", \"rest\": true},"
			   "{\"name\": \"A\", \"weight\": [0.1, 0.5, 1]}],"
			   "\"phonemes\": {\"qq\": \"A\"}}",
			   "phonemes.qq");
	/* comments are allowed, and a minimal model works */
	const char *ok = "// a comment\n{\"visemes\": [{\"name\": \"sil\", \"rest\": true}, /* x */"
			 "{\"name\": \"A\", \"weight\": [0.1, 0.5, 1]}],"
			 "\"phonemes\": {\"@\": \"A\"}, \"profiles\": {\"me\": {\"f0_hz\": "
			 "[100, 150, 200], \"intensity_db\": [50, 60, 70]}},"
			 "\"emotions\": {\"neutral\": {\"onset_ms\": 100}}}";
	char why[256] = "";
	struct vm_model *m = NULL;
	vm_model_parse(ok, strlen(ok), &m, why, sizeof why);
	if (!m)
		fail_msg("minimal model: %s", why);
	assert_float_equal(m->emotions[0].onset_s, 0.1, 1e-12);
	vm_model_unref(m);
	expect_model_error("{\"visemes\": [{\"name\": \"sil\", \"rest\": true},"
			   "{\"name\": \"A\", \"weight\": [0.1, 0.5, 1]}],"
			   "\"phonemes\": {}, \"profiles\": {\"me\": {\"f0_hz\": [100, 150, 200],"
			   "\"intensity_db\": [50, 60, 70]}},"
			   "\"emotions\": {\"neutral\": {\"onset_ms\": -5}}}",
			   "emotions.neutral.onset_ms");
}

/* ---- the scheduler ---- */

struct rig {
	struct vm_model *m;
	struct vm_analyser *a;
	struct vm_scheduler *s;
	float *audio;
	size_t n, pushed;
	double rate;
	bool finished;
};

/* 16 kHz voiced audio: a harmonic tone of f0 Hz and amplitude amp. */
static struct rig rig_new(double seconds, double f0, double amp, int emotion, int profile,
			  double lookahead_s)
{
	struct rig r = {.m = model(), .rate = 16000};
	r.n = (size_t)(seconds * r.rate);
	r.audio = sig_sawtooth(r.rate, seconds, f0, amp);
	struct vm_analyser_config ac;
	vm_analyser_config_init(&ac, r.rate);
	assert_int_equal(vm_analyser_new(&ac, &r.a), 0);
	struct vm_scheduler_config sc;
	vm_scheduler_config_init(&sc, r.m);
	if (emotion >= 0)
		sc.emotion = emotion;
	sc.profile = profile;
	if (lookahead_s >= 0)
		sc.lookahead_s = lookahead_s;
	assert_int_equal(vm_scheduler_new(&sc, r.a, &r.s), 0);
	return r;
}

static void rig_free(struct rig *r)
{
	vm_scheduler_free(r->s);
	vm_analyser_free(r->a);
	vm_model_unref(r->m);
	free(r->audio);
}

/* Pushes the audio up to `until` seconds (as render does). */
static void rig_audio(struct rig *r, double until)
{
	size_t want = (size_t)ceil(until * r->rate);
	if (want > r->n)
		want = r->n;
	if (want > r->pushed) {
		vm_analyser_push_f32(r->a, r->audio + r->pushed, want - r->pushed);
		r->pushed = want;
	}
	if (r->pushed == r->n && !r->finished) {
		vm_analyser_finish(r->a);
		r->finished = true;
	}
}

static void add(struct rig *r, const char *sampa, double s, double e)
{
	assert_int_equal(vm_scheduler_add(r->s, ph(sampa), VM_PC_SILENCE, s, e, NULL),
			 0);
}

/* Renders frames at 60 Hz into out[k * n_visemes + v]; audio fed with the
 * lookahead.  Returns the frame count. */
static size_t rig_run(struct rig *r, float *out, size_t max_frames)
{
	double L = vm_scheduler_lookahead_s(r->s);
	size_t k = 0;
	for (; k < max_frames && k / 60.0 < (double)r->n / r->rate; k++) {
		double t = k / 60.0;
		rig_audio(r, t + L);
		struct vm_frame_out f = {.weights = out + k * (size_t)r->m->n_visemes};
		assert_int_equal(vm_scheduler_frame(r->s, t, &f), 0);
	}
	return k;
}

#define MAXF 400

static void hello(struct rig *r)
{
	add(r, "_", 0.0, 0.1);
	add(r, "h", 0.1, 0.18);
	add(r, "@", 0.18, 0.26);
	add(r, "l", 0.26, 0.34);
	add(r, "@U", 0.34, 0.60);
	add(r, "_", 0.60, 0.8);
}

static int dominant(const struct vm_model *m, const float *w, float *value)
{
	int best = -1;
	for (int v = 0; v < m->n_visemes; v++)
		if (v != m->rest && (best < 0 || w[v] > w[best]))
			best = v;
	*value = w[best];
	return best;
}

static void test_figure1(void **state)
{
	struct rig r = rig_new(0.8, 130, 0.3, -1, -1, -1);
	hello(&r);
	float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
	size_t n = rig_run(&r, w, MAXF);
	const char *expect[] = {"GK", "AHH", "L", "OHH", "UUU"};
	size_t got = 0;
	int last = -1;
	for (size_t k = 0; k < n; k++) {
		float val;
		int d = dominant(r.m, w + k * r.m->n_visemes, &val);
		if (val < 0.3 || d == last)
			continue;
		last = d;
		if (got >= 5 || strcmp(r.m->visemes[d].name, expect[got]))
			fail_msg("frame %zu: dominant %s, expected %s", k, r.m->visemes[d].name,
				 got < 5 ? expect[got] : "nothing more");
		got++;
	}
	assert_int_equal(got, 5);
	free(w);
	rig_free(&r);
}

static void test_lead_and_tail(void **state)
{
	struct rig r = rig_new(1.0, 130, 0.3, -1, -1, -1);
	add(&r, "_", 0.0, 0.4);
	add(&r, "@", 0.4, 0.6);
	add(&r, "_", 0.6, 1.0);
	float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
	size_t n = rig_run(&r, w, MAXF);
	int ahh = vm_model_viseme(r.m, "AHH");
	const struct vm_emotion *e = &r.m->emotions[r.m->default_emotion];
	double lead = fmin(e->c_pause * e->onset_s, vm_scheduler_lookahead_s(r.s));
	double tail = e->c_pause * e->offset_s;
	for (size_t k = 0; k < n; k++) {
		double t = k / 60.0, v = w[k * r.m->n_visemes + ahh];
		if (t <= 0.4 - lead || t >= 0.6 + tail)
			assert_float_equal(v, 0.0, 0.0);
		else if (t > 0.4 - lead + 1.0 / 60 && t < 0.6 + tail - 1.0 / 60)
			assert_true(v > 0.0);
		if (fabs(t - 0.4) < 1e-9) /* rising before the sound */
			assert_true(v > 0.3);
	}
	free(w);
	rig_free(&r);

	/* without lookahead nothing can start before its phoneme */
	r = rig_new(1.0, 130, 0.3, -1, -1, 0.0);
	add(&r, "_", 0.0, 0.4);
	add(&r, "@", 0.4, 0.6);
	w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
	n = rig_run(&r, w, MAXF);
	for (size_t k = 0; k < n && k / 60.0 <= 0.4; k++)
		assert_float_equal(w[k * r.m->n_visemes + ahh], 0.0, 0.0);
	free(w);
	rig_free(&r);
}

static float peak(const struct rig *r, const float *w, size_t n, const char *name)
{
	int v = vm_model_viseme(r->m, name);
	float p = 0.0f;
	for (size_t k = 0; k < n; k++)
		p = fmaxf(p, w[k * r->m->n_visemes + v]);
	return p;
}

static void test_deletion(void **state)
{
	const double durs[] = {0.02, 0.08};
	for (int i = 0; i < 2; i++) {
		struct rig r = rig_new(0.8, 130, 0.3, -1, -1, -1);
		add(&r, "@", 0.2, 0.3);
		add(&r, "h", 0.3, 0.3 + durs[i]);
		add(&r, "@", 0.3 + durs[i], 0.5);
		float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
		size_t n = rig_run(&r, w, MAXF);
		float gk = peak(&r, w, n, "GK");
		if (i == 0)
			assert_float_equal(gk, 0.0, 0.0); /* 20 ms h: deleted */
		else
			assert_true(gk > 0.3);
		struct vm_scheduler_stats st;
		vm_scheduler_stats(r.s, &st);
		assert_int_equal(st.deleted, i == 0 ? 1 : 0);
		free(w);
		rig_free(&r);
	}
	/* p is never deleted, however short */
	struct rig r = rig_new(0.8, 130, 0.3, -1, -1, -1);
	add(&r, "@", 0.2, 0.3);
	add(&r, "p", 0.3, 0.31);
	add(&r, "@", 0.31, 0.5);
	float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
	size_t n = rig_run(&r, w, MAXF);
	/* and, dominant, it closes the lips in at least one frame */
	int mbp = vm_model_viseme(r.m, "MBP");
	bool closed = false;
	for (size_t k = 0; k < n; k++) {
		float val;
		closed |= dominant(r.m, w + k * r.m->n_visemes, &val) == mbp;
	}
	assert_true(closed);
	free(w);
	rig_free(&r);
}

static void test_diphthong_split(void **state)
{
	struct rig r = rig_new(0.8, 130, 0.3, -1, -1, -1);
	add(&r, "aI", 0.2, 0.5);
	float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof *w);
	size_t n = rig_run(&r, w, MAXF);
	int ahh = vm_model_viseme(r.m, "AHH"), iee = vm_model_viseme(r.m, "IEE");
	for (size_t k = 0; k < n; k++) {
		double t = k / 60.0;
		float val;
		int d = dominant(r.m, w + k * r.m->n_visemes, &val);
		if (t > 0.22 && t < 0.33)
			assert_int_equal(d, ahh);
		if (t > 0.37 && t < 0.48)
			assert_int_equal(d, iee);
	}
	free(w);
	rig_free(&r);
}

/* Random but valid phoneme streams: every weight in [0, 1], bounded
 * frame-to-frame change. */
static void test_bounds_and_smoothness(void **state)
{
	const char *phones[] = {"p", "@", "t", "i:", "s", "aI", "m", "O:", "l", "h", "_", "f"};
	uint32_t seed = 99;
	struct rig r = rig_new(6.0, 140, 0.3, -1, -1, -1);
	double t = 0.05;
	while (t < 5.8) {
		seed = seed * 1664525u + 1013904223u;
		double d = 0.015 + (seed >> 8) % 200 / 1000.0;
		add(&r, phones[(seed >> 4) % 12], t, t + d);
		t += d;
	}
	size_t maxf = 400;
	float *w = calloc(maxf * VM_MAX_VISEMES, sizeof *w);
	size_t n = rig_run(&r, w, maxf);
	double maxd = 0.0;
	for (size_t k = 0; k < n * (size_t)r.m->n_visemes; k++) {
		assert_true(w[k] >= 0.0f && w[k] <= 1.0f);
		if (k >= (size_t)r.m->n_visemes)
			maxd = fmax(maxd, fabs(w[k] - w[k - r.m->n_visemes]));
	}
	print_message("# largest frame-to-frame change at 60 Hz: %.3f\n", maxd);
	assert_true(maxd < 0.4);
	free(w);
	rig_free(&r);
}

static void render_emotion(const char *emotion, float *w, size_t *n)
{
	struct vm_model *m = model();
	int e = vm_model_emotion(m, emotion);
	vm_model_unref(m);
	struct rig r = rig_new(0.8, 130, 0.3, e, 0, -1);
	hello(&r);
	*n = rig_run(&r, w, MAXF);
	rig_free(&r);
}

static void test_emotions_differ(void **state)
{
	float *sad = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	float *angry = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	size_t n1, n2;
	render_emotion("sad", sad, &n1);
	render_emotion("angry", angry, &n2);
	assert_int_equal(n1, n2);
	double maxd = 0.0;
	for (size_t k = 0; k < n1 * 16; k++)
		maxd = fmax(maxd, fabs(sad[k] - angry[k]));
	assert_true(maxd > 0.05);
	/* angry articulates more strongly than sad (weight_scale) */
	struct vm_model *m = model();
	int ahh = vm_model_viseme(m, "AHH");
	float ps = 0, pa = 0;
	for (size_t k = 0; k < n1; k++) {
		ps = fmaxf(ps, sad[k * m->n_visemes + ahh]);
		pa = fmaxf(pa, angry[k * m->n_visemes + ahh]);
	}
	assert_true(pa > ps + 0.1);
	vm_model_unref(m);
	free(sad);
	free(angry);
}

static void test_emotion_change_at_time(void **state)
{
	/* two identical words; the change at 0.5 s touches only the second */
	float *a = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	float *b = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	for (int pass = 0; pass < 2; pass++) {
		struct rig r = rig_new(1.0, 130, 0.3, -1, 0, -1);
		add(&r, "m", 0.1, 0.18);
		add(&r, "A:", 0.18, 0.35);
		add(&r, "m", 0.6, 0.68);
		add(&r, "A:", 0.68, 0.85);
		if (pass == 1)
			assert_int_equal(vm_scheduler_set_emotion(r.s, 0.5,
								  vm_model_emotion(r.m, "sad")),
					 0);
		rig_run(&r, pass ? b : a, MAXF);
		assert_int_equal(vm_scheduler_set_emotion(r.s, 1.0, 99), -EINVAL);
		rig_free(&r);
	}
	for (size_t k = 0; k < 60 * 16 * 4 / 10; k++) /* frames before 0.4 s */
		assert_float_equal(a[k], b[k], 0.0);
	double maxd = 0.0;
	for (size_t k = 60 * 16 / 2; k < 60 * 16; k++)
		maxd = fmax(maxd, fabs(a[k] - b[k]));
	assert_true(maxd > 0.05);
	free(a);
	free(b);
}

/* Events trickling in (late within the lookahead window, out of order)
 * give exactly the frames of a batch where all events came first. */
static void test_incremental_equals_batch(void **state)
{
	struct {
		const char *p;
		double s, e;
	} evs[] = {{"_", 0.0, 0.12}, {"h", 0.12, 0.2}, {"@", 0.2, 0.28}, {"l", 0.28, 0.36},
		   {"@U", 0.36, 0.62}, {"w", 0.62, 0.7}, {"3:", 0.7, 0.9}, {"l", 0.9, 0.95},
		   {"d", 0.95, 1.02}, {"_", 1.02, 1.2}};
	size_t ne = sizeof evs / sizeof *evs;
	float *batch = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	float *inc = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	struct rig r = rig_new(1.2, 120, 0.3, -1, -1, -1);
	for (size_t i = 0; i < ne; i++)
		add(&r, evs[i].p, evs[i].s, evs[i].e);
	size_t n = rig_run(&r, batch, MAXF);
	rig_free(&r);

	r = rig_new(1.2, 120, 0.3, -1, -1, -1);
	double L = vm_scheduler_lookahead_s(r.s);
	bool sent[16] = {false};
	for (size_t k = 0; k < n; k++) {
		double t = k / 60.0;
		/* Each event arrives by the time it becomes visible, and those
		 * arriving together come newest first; some arrive early. */
		for (size_t i = ne; i-- > 0;) {
			if (sent[i] || evs[i].s > t + L + (i % 3 == 0 ? 0.1 : 0.0))
				continue;
			bool late = true;
			assert_int_equal(vm_scheduler_add(r.s, ph(evs[i].p), VM_PC_SILENCE,
							  evs[i].s, evs[i].e, &late),
					 0);
			assert_false(late);
			sent[i] = true;
		}
		rig_audio(&r, t + L);
		struct vm_frame_out f = {.weights = inc + k * (size_t)r.m->n_visemes};
		vm_scheduler_frame(r.s, t, &f);
	}
	for (size_t k = 0; k < n * (size_t)r.m->n_visemes; k++)
		if (inc[k] != batch[k])
			fail_msg("frame %zu viseme %zu: %.9f incremental vs %.9f batch",
				 k / r.m->n_visemes, k % r.m->n_visemes, inc[k], batch[k]);
	rig_free(&r);
	free(batch);
	free(inc);
}

static void test_audio_ahead_changes_nothing(void **state)
{
	/* A producer far ahead of real time (all audio pushed first) gets the
	 * same frames as one that keeps pace: the audio horizon rule. */
	float *paced = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	float *ahead = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	struct rig r = rig_new(0.8, 130, 0.3, -1, -1, -1);
	hello(&r);
	size_t n = rig_run(&r, paced, MAXF);
	rig_free(&r);
	r = rig_new(0.8, 130, 0.3, -1, -1, -1);
	hello(&r);
	rig_audio(&r, 10.0);
	assert_int_equal(rig_run(&r, ahead, MAXF), n);
	assert_memory_equal(paced, ahead, n * (size_t)r.m->n_visemes * sizeof(float));
	rig_free(&r);
	free(paced);
	free(ahead);
}

static void test_event_errors(void **state)
{
	struct rig r = rig_new(1.0, 130, 0.3, -1, -1, -1);
	vm_phone a = ph("A:");
	assert_int_equal(vm_scheduler_add(r.s, a, 0, NAN, 1, NULL), -EINVAL);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, -0.1, 0.1, NULL), -EINVAL);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.5, 0.4, NULL), -EINVAL);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.5, 1e6, NULL), -EINVAL);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 1e6, 1e6 + 1, NULL), -ERANGE);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.2, 0.4, NULL), 0);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.3, 0.5, NULL), -EEXIST);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.1, 0.25, NULL), -EEXIST);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.4, 0.5, NULL), 0); /* touching */
	float w[VM_MAX_VISEMES];
	struct vm_frame_out f = {.weights = w};
	rig_audio(&r, 0.8);
	assert_int_equal(vm_scheduler_frame(r.s, 0.7, &f), 0);
	assert_int_equal(vm_scheduler_frame(r.s, 0.6, &f), -EINVAL); /* backwards */
	bool late = false;
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.75, 0.8, &late), 0);
	assert_true(late);
	assert_int_equal(vm_scheduler_add(r.s, a, 0, 0.01, 0.05, NULL), -ETIME);
	/* an unknown symbol: counted, and the nearest class decides */
	assert_int_equal(vm_scheduler_add(r.s, VM_PHONE_UNKNOWN, VM_PC_VOWEL, 0.9, 0.95, NULL),
			 0);
	struct vm_scheduler_stats st;
	vm_scheduler_stats(r.s, &st);
	assert_int_equal(st.unknown, 1);
	assert_int_equal(st.late, 1);
	assert_int_equal(st.rejected.overlap, 2);
	assert_int_equal(st.rejected.bad_time, 4);
	rig_free(&r);
}

static void test_bounded_memory_and_no_alloc(void **state)
{
	/* Ten minutes of speech through a 64-event queue: old events leave. */
	struct vm_model *m = model();
	struct vm_analyser_config ac;
	vm_analyser_config_init(&ac, 16000);
	struct vm_analyser *a;
	assert_int_equal(vm_analyser_new(&ac, &a), 0);
	struct vm_scheduler_config sc;
	vm_scheduler_config_init(&sc, m);
	sc.max_events = 64;
	struct vm_scheduler *s;
	assert_int_equal(vm_scheduler_new(&sc, a, &s), 0);
	float *tone = sig_sawtooth(16000, 0.1, 150, 0.3);
	const char *phones[] = {"m", "A:", "t", "i:", "s", "aI"};
	float w[VM_MAX_VISEMES];
	size_t maxq = 0, allocs = 0;
	double next_ev = 0.0;
	int i = 0;
	for (int k = 0; k < 600 * 60; k++) {
		double t = k / 60.0;
		while (next_ev <= t + 0.12 + 0.5) {
			assert_int_equal(vm_scheduler_add(s, ph(phones[i++ % 6]), 0, next_ev,
							  next_ev + 0.09, NULL),
					 0);
			next_ev += 0.09;
		}
		if (k % 6 == 0) /* 100 ms of audio every 6 frames */
			vm_analyser_push_f32(a, tone, 1600);
		struct vm_frame_out f = {.weights = w};
		alloc_count_start();
		vm_scheduler_frame(s, t, &f);
		allocs += alloc_count_stop().allocs;
		struct vm_scheduler_stats st;
		vm_scheduler_stats(s, &st);
		maxq = st.queued > maxq ? st.queued : maxq;
	}
	assert_int_equal(allocs, 0);
	assert_true(maxq < 20);
	print_message("# most events queued over 10 minutes: %zu\n", maxq);
	free(tone);
	vm_scheduler_free(s);
	vm_analyser_free(a);
	vm_model_unref(m);
}

/* Higher pitch and intensity under a fixed profile: stronger vowels. */
static void test_arousal(void **state)
{
	float *w = calloc(MAXF * VM_MAX_VISEMES, sizeof(float));
	float peaks[2];
	const double f0[2] = {100, 170}, amp[2] = {0.02, 0.3};
	for (int i = 0; i < 2; i++) {
		struct vm_model *m = model();
		int male;
		vm_model_profile(m, "male", &male);
		vm_model_unref(m);
		struct rig r = rig_new(0.8, f0[i], amp[i], -1, male, -1);
		hello(&r);
		size_t n = rig_run(&r, w, MAXF);
		peaks[i] = peak(&r, w, n, "AHH") + peak(&r, w, n, "OHH");
		rig_free(&r);
	}
	print_message("# vowel peaks: calm %.3f, aroused %.3f\n", peaks[0], peaks[1]);
	assert_true(peaks[1] > peaks[0] + 0.2);
	free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_weight_map),
		cmocka_unit_test(test_weight_by_class),
		cmocka_unit_test(test_refstats),
		cmocka_unit_test(test_envelope),
		cmocka_unit_test(test_frame_combination),
		cmocka_unit_test(test_default_model),
		cmocka_unit_test(test_model_errors),
		cmocka_unit_test(test_figure1),
		cmocka_unit_test(test_lead_and_tail),
		cmocka_unit_test(test_deletion),
		cmocka_unit_test(test_diphthong_split),
		cmocka_unit_test(test_bounds_and_smoothness),
		cmocka_unit_test(test_emotions_differ),
		cmocka_unit_test(test_emotion_change_at_time),
		cmocka_unit_test(test_incremental_equals_batch),
		cmocka_unit_test(test_audio_ahead_changes_nothing),
		cmocka_unit_test(test_event_errors),
		cmocka_unit_test(test_bounded_memory_and_no_alloc),
		cmocka_unit_test(test_arousal),
	};
	return cmocka_run_group_tests_name("model", tests, NULL, NULL);
}
