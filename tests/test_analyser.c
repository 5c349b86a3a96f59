/* Tests of the pitch/intensity analyser (include/visemed/analyser.h). */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "alloc_count.h"
#include "signal.h"
#include "visemed/analyser.h"

struct track {
	size_t n;
	struct vm_track_frame *f;
};

static struct vm_analyser *make(double rate)
{
	struct vm_analyser_config c;
	vm_analyser_config_init(&c, rate);
	c.history_s = 30.0;
	struct vm_analyser *a = NULL;
	assert_int_equal(vm_analyser_new(&c, &a), 0);
	assert_non_null(a);
	return a;
}

/* Pushes x in chunks of `chunk` samples (0 = all at once) and collects the
 * whole track. */
static struct track analyse(double rate, const float *x, size_t n, size_t chunk)
{
	struct vm_analyser *a = make(rate);
	if (chunk == 0)
		chunk = n;
	for (size_t i = 0; i < n; i += chunk)
		assert_int_equal(vm_analyser_push_f32(a, x + i, n - i < chunk ? n - i : chunk), 0);
	vm_analyser_finish(a);
	struct track t = {.n = vm_analyser_frames_ready(a)};
	t.f = calloc(t.n ? t.n : 1, sizeof *t.f);
	for (size_t i = 0; i < t.n; i++)
		assert_int_equal(vm_analyser_frame(a, i, &t.f[i]), 0);
	vm_analyser_free(a);
	return t;
}

/* Every frame whose centre lies in [t0, t1) is voiced and within pct % of f0. */
static void expect_pitch(const struct track *t, double t0, double t1, double f0, double pct)
{
	size_t checked = 0;
	for (size_t i = 0; i < t->n; i++) {
		const struct vm_track_frame *f = &t->f[i];
		if (f->time_s < t0 || f->time_s >= t1)
			continue;
		checked++;
		if (!f->voiced || fabs(f->f0_hz - f0) > f0 * pct / 100.0)
			fail_msg("frame at %.3f s: f0 %.2f Hz (voiced %d), expected %.2f +- %.1f %%",
				 f->time_s, f->f0_hz, f->voiced, f0, pct);
	}
	assert_true(checked > 0);
}

static void test_frame_count_and_times(void **state)
{
	float *x = sig_sine(16000, 1.0, 220, 0.5);
	struct track t = analyse(16000, x, 16000, 0);
	assert_int_equal(t.n, 100);
	assert_float_equal(t.f[0].time_s, 0.005, 1e-9);
	assert_float_equal(t.f[99].time_s, 0.995, 1e-9);
	free(t.f);
	free(x);
}

static void test_sines_80_to_400(void **state)
{
	const double f0s[] = {80, 100, 123.4, 150, 200, 250, 300, 350, 400};
	for (size_t k = 0; k < sizeof f0s / sizeof *f0s; k++) {
		float *x = sig_sine(16000, 1.0, f0s[k], 0.5);
		struct track t = analyse(16000, x, 16000, 0);
		expect_pitch(&t, 0.05, 0.95, f0s[k], 1.0);
		free(t.f);
		free(x);
	}
}

static void test_harmonic_tones(void **state)
{
	const double f0s[] = {80, 110, 160, 220, 310, 400};
	for (size_t k = 0; k < sizeof f0s / sizeof *f0s; k++) {
		float *saw = sig_sawtooth(16000, 0.8, f0s[k], 0.5);
		struct track t = analyse(16000, saw, 12800, 0);
		expect_pitch(&t, 0.05, 0.75, f0s[k], 1.0);
		free(t.f);
		free(saw);
		float *pul = sig_pulses(16000, 0.8, f0s[k], 0.5);
		t = analyse(16000, pul, 12800, 0);
		expect_pitch(&t, 0.05, 0.75, f0s[k], 1.0);
		free(t.f);
		free(pul);
	}
}

static void test_silence_and_noise_unvoiced(void **state)
{
	float *z = sig_alloc(16000);
	struct track t = analyse(16000, z, 16000, 0);
	assert_int_equal(t.n, 100);
	for (size_t i = 0; i < t.n; i++) {
		assert_false(t.f[i].voiced);
		assert_float_equal(t.f[i].f0_hz, 0.0, 0.0);
		assert_float_equal(t.f[i].intensity_db, -300.0, 0.0);
	}
	free(t.f);
	free(z);

	const double amps[] = {0.01, 0.3};
	for (int k = 0; k < 2; k++) {
		float *n = sig_noise(16000, 2.0, amps[k], 12345u + (uint32_t)k);
		t = analyse(16000, n, 32000, 0);
		size_t voiced = 0;
		for (size_t i = 0; i < t.n; i++)
			voiced += t.f[i].voiced;
		if (voiced)
			fail_msg("white noise amplitude %.2f: %zu of %zu frames voiced", amps[k],
				 voiced, t.n);
		free(t.f);
		free(n);
	}
}

static void test_sine_intensity(void **state)
{
	const double amps[] = {1.0, 0.5, 0.1, 0.01};
	const double rate = 16000, seconds = 1.0, edge = 0.05;
	/* a frame every 10 ms between the edges: an empty or short track must
	 * not pass for a right one */
	const double want = (seconds - 2 * edge) / 0.01;
	for (int k = 0; k < 4; k++) {
		float *x = sig_sine(rate, seconds, 440, amps[k]);
		struct track t = analyse(rate, x, (size_t)(rate * seconds), 0);
		double expect = 10.0 * log10(amps[k] * amps[k] / 2.0 / 4e-10);
		size_t checked = 0;
		for (size_t i = 0; i < t.n; i++) {
			/* frames whose 85 ms window lies inside the tone */
			if (t.f[i].time_s < edge || t.f[i].time_s > seconds - edge)
				continue;
			checked++;
			if (fabs(t.f[i].intensity_db - expect) > 0.5)
				fail_msg("amp %.2f at %.3f s: %.3f dB, expected %.3f", amps[k],
					 t.f[i].time_s, t.f[i].intensity_db, expect);
		}
		if (fabs((double)checked - want) > 1.0)
			fail_msg("amp %.2f: %zu frames between %.2f and %.2f s, expected %.0f",
				 amps[k], checked, edge, seconds - edge, want);
		free(t.f);
		free(x);
	}
}

static void test_sweep(void **state)
{
	const double T = 2.0;
	float *x = sig_sweep(16000, T, 100, 400, 0.5);
	struct track t = analyse(16000, x, (size_t)(16000 * T), 0);
	size_t checked = 0;
	for (size_t i = 0; i < t.n; i++) {
		double tc = t.f[i].time_s;
		if (tc < 0.05 || tc > T - 0.05)
			continue;
		double f = sweep_freq(T, 100, 400, tc);
		checked++;
		if (!t.f[i].voiced || fabs(t.f[i].f0_hz - f) > 0.02 * f)
			fail_msg("sweep at %.3f s: %.2f Hz, expected %.2f", tc, t.f[i].f0_hz, f);
	}
	assert_true(checked > 150);
	free(t.f);
	free(x);
}

static void test_chunk_invariance(void **state)
{
	/* speech-like: tone, gap, noise, tone */
	const double rate = 16000;
	size_t n = 24000;
	float *x = sig_alloc(n);
	float *a = sig_sawtooth(rate, 0.5, 140, 0.4), *b = sig_noise(rate, 0.25, 0.05, 7);
	float *c = sig_sweep(rate, 0.5, 200, 300, 0.3);
	memcpy(x, a, 8000 * sizeof *x);
	memcpy(x + 10000, b, 4000 * sizeof *x);
	memcpy(x + 15000, c, 8000 * sizeof *x);
	const size_t chunks[] = {0, 1, 160, 7, 1000, 4097};
	struct track ref = analyse(rate, x, n, 0);
	for (size_t k = 1; k < sizeof chunks / sizeof *chunks; k++) {
		struct track t = analyse(rate, x, n, chunks[k]);
		assert_int_equal(t.n, ref.n);
		for (size_t i = 0; i < t.n; i++) {
			assert_true(t.f[i].f0_hz == ref.f[i].f0_hz);
			assert_true(t.f[i].voiced == ref.f[i].voiced);
			assert_true(t.f[i].intensity_db == ref.f[i].intensity_db);
			assert_true(t.f[i].time_s == ref.f[i].time_s);
		}
		free(t.f);
	}
	free(ref.f);
	free(x);
	free(a);
	free(b);
	free(c);
}

static void test_sample_rates(void **state)
{
	const double rates[] = {8000, 11025, 16000, 22050, 44100, 48000};
	for (size_t k = 0; k < sizeof rates / sizeof *rates; k++) {
		size_t n = (size_t)rates[k];
		float *x = sig_sawtooth(rates[k], 1.0, 180, 0.5);
		struct track t = analyse(rates[k], x, n, 0);
		assert_int_equal(t.n, 100);
		expect_pitch(&t, 0.05, 0.95, 180, 1.0);
		free(t.f);
		free(x);
		x = sig_sine(rates[k], 1.0, 300, 0.25);
		t = analyse(rates[k], x, n, 0);
		expect_pitch(&t, 0.05, 0.95, 300, 1.0);
		double expect = 10.0 * log10(0.25 * 0.25 / 2.0 / 4e-10);
		for (size_t i = 10; i < 90; i++)
			assert_float_equal(t.f[i].intensity_db, expect, 0.5);
		free(t.f);
		free(x);
	}
}

static void test_s16_matches_f32(void **state)
{
	float *x = sig_sawtooth(16000, 0.5, 200, 0.5);
	int16_t *s = calloc(8000, sizeof *s);
	for (size_t i = 0; i < 8000; i++) {
		s[i] = (int16_t)lrintf(x[i] * 32767.0f);
		x[i] = s[i] / 32768.0f;
	}
	struct vm_analyser *a = make(16000), *b = make(16000);
	vm_analyser_push_s16(a, s, 8000);
	vm_analyser_push_f32(b, x, 8000);
	vm_analyser_finish(a);
	vm_analyser_finish(b);
	assert_int_equal(vm_analyser_frames_ready(a), vm_analyser_frames_ready(b));
	for (size_t i = 0; i < vm_analyser_frames_ready(a); i++) {
		struct vm_track_frame fa, fb;
		vm_analyser_frame(a, i, &fa);
		vm_analyser_frame(b, i, &fb);
		assert_true(fa.f0_hz == fb.f0_hz && fa.intensity_db == fb.intensity_db);
	}
	assert_int_equal(vm_analyser_push_s16(a, s, 10), -EPIPE);
	vm_analyser_free(a);
	vm_analyser_free(b);
	free(s);
	free(x);
}

static void test_realtime_no_alloc(void **state)
{
	float *x = sig_sawtooth(48000, 2.0, 150, 0.5);
	struct vm_analyser *a = make(48000);
	alloc_count_start();
	for (size_t i = 0; i < 96000; i += 480)
		vm_analyser_push_f32(a, x + i, 480);
	struct vm_interval_stats is;
	vm_analyser_interval(a, 0.2, 0.8, &is);
	vm_analyser_finish(a);
	vm_analyser_reset(a);
	vm_analyser_push_f32(a, x, 4800);
	struct alloc_counts c = alloc_count_stop();
	assert_int_equal(c.allocs, 0);
	assert_int_equal(c.locks, 0);
	assert_true(vm_analyser_frames_ready(a) > 0);
	vm_analyser_free(a);
	free(x);
}

static void test_latency_and_streaming(void **state)
{
	/* While streaming, frame n is final once audio reaches its centre plus
	 * the declared latency, never earlier than the audio allows. */
	float *x = sig_sawtooth(16000, 1.0, 200, 0.5);
	struct vm_analyser *a = make(16000);
	double lat = vm_analyser_latency_s(a);
	assert_true(lat > 0.04 && lat < 0.12);
	for (size_t i = 0; i < 16000; i += 160) {
		vm_analyser_push_f32(a, x + i, 160);
		double now = (double)(i + 160) / 16000.0;
		size_t ready = vm_analyser_frames_ready(a);
		if (ready > 0) {
			double last = vm_analyser_frame_time_s(a, ready - 1);
			assert_true(last + lat <= now + 0.0105);
		}
		if (now > lat + 0.02)
			assert_true(ready > 0 && vm_analyser_frame_time_s(a, ready - 1) >=
							 now - lat - 0.0105);
	}
	vm_analyser_free(a);
	free(x);
}

static void test_interval_and_stats(void **state)
{
	/* 150 Hz at amplitude 0.1 for 1 s, 0.2 s of silence, then 300 Hz at 0.4
	 * for 1 s.  (Without the pause the fixed-lag path finder would follow
	 * a perfectly periodic 300 Hz sawtooth at 150 Hz for a while: its
	 * autocorrelation peaks as high at two periods as at one, see
	 * docs/ANALYSER.md.) */
	const double rate = 16000;
	float *x = sig_alloc(35200);
	float *lo = sig_sawtooth(rate, 1.0, 150, 0.1), *hi = sig_sawtooth(rate, 1.0, 300, 0.4);
	memcpy(x, lo, 16000 * sizeof *x);
	memcpy(x + 19200, hi, 16000 * sizeof *x);
	struct vm_analyser *a = make(rate);
	vm_analyser_push_f32(a, x, 35200);
	vm_analyser_finish(a);

	struct vm_interval_stats s;
	vm_analyser_interval(a, 0.2, 0.8, &s);
	assert_int_equal(s.n_frames, 60);
	assert_int_equal(s.n_voiced, 60);
	assert_float_equal(s.f0_mean_hz, 150.0, 1.5);
	vm_analyser_interval(a, 1.4, 2.0, &s);
	assert_int_equal(s.n_voiced, 60);
	assert_float_equal(s.f0_mean_hz, 300.0, 3.0);
	double lo_db, hi_db;
	vm_analyser_interval(a, 0.2, 0.8, &s);
	lo_db = s.intensity_db;
	vm_analyser_interval(a, 1.4, 2.0, &s);
	hi_db = s.intensity_db;
	assert_float_equal(hi_db - lo_db, 20.0 * log10(4.0), 0.5);
	/* the pause: frames but no voiced one */
	vm_analyser_interval(a, 1.06, 1.14, &s);
	assert_int_equal(s.n_frames, 8);
	assert_int_equal(s.n_voiced, 0);
	/* an empty interval */
	vm_analyser_interval(a, 5.0, 6.0, &s);
	assert_int_equal(s.n_frames, 0);
	assert_float_equal(s.f0_mean_hz, 0.0, 0.0);
	assert_float_equal(s.intensity_db, -300.0, 0.0);

	vm_analyser_free(a);
	free(x);
	free(lo);
	free(hi);
}

static void test_config_errors(void **state)
{
	struct vm_analyser_config c;
	char why[160] = "";
	vm_analyser_config_init(&c, 16000);
	assert_int_equal(vm_analyser_config_check(&c, why, sizeof why), 0);
	assert_string_equal(why, "");
	c.sample_rate_hz = 96000;
	assert_int_equal(vm_analyser_config_check(&c, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "sample rate"));
	vm_analyser_config_init(&c, 16000);
	c.f0_min_hz = 500;
	c.f0_max_hz = 400;
	assert_int_equal(vm_analyser_config_check(&c, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "pitch floor"));
	struct vm_analyser *a = NULL;
	assert_int_equal(vm_analyser_new(&c, &a), -EINVAL);
	assert_null(a);
	/* a custom pitch range is honoured: a 70 Hz tone with a 60 Hz floor */
	vm_analyser_config_init(&c, 16000);
	c.f0_min_hz = 60;
	c.f0_max_hz = 300;
	assert_int_equal(vm_analyser_new(&c, &a), 0);
	float *x = sig_sawtooth(16000, 1.0, 70, 0.5);
	vm_analyser_push_f32(a, x, 16000);
	vm_analyser_finish(a);
	struct vm_interval_stats s;
	vm_analyser_interval(a, 0.1, 0.9, &s);
	assert_int_equal(s.n_voiced, s.n_frames);
	assert_float_equal(s.f0_mean_hz, 70.0, 0.7);
	vm_analyser_free(a);
	free(x);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_frame_count_and_times),
		cmocka_unit_test(test_sines_80_to_400),
		cmocka_unit_test(test_harmonic_tones),
		cmocka_unit_test(test_silence_and_noise_unvoiced),
		cmocka_unit_test(test_sine_intensity),
		cmocka_unit_test(test_sweep),
		cmocka_unit_test(test_chunk_invariance),
		cmocka_unit_test(test_sample_rates),
		cmocka_unit_test(test_s16_matches_f32),
		cmocka_unit_test(test_realtime_no_alloc),
		cmocka_unit_test(test_latency_and_streaming),
		cmocka_unit_test(test_interval_and_stats),
		cmocka_unit_test(test_config_errors),
	};
	return cmocka_run_group_tests_name("analyser", tests, NULL, NULL);
}
