/* Tests of the pipeline (include/visemed/pipeline.h) and the encoder
 * (include/visemed/encode.h): what render and every session run, through
 * the public API only, as a program embedding libvisemed would. */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <cjson/cJSON.h>

#include "alloc_count.h"
#include "visemed/visemed.h"

#define RATE 16000

static struct vm_model *model;

static int setup(void **state)
{
	char why[200];
	return vm_model_default(&model, why, sizeof why);
}

static int teardown(void **state)
{
	vm_model_unref(model);
	return 0;
}

static struct vm_pipeline *make(struct vm_model *m, double rate)
{
	struct vm_pipeline_config c;
	vm_pipeline_config_init(&c, m, rate);
	struct vm_pipeline *p = NULL;
	char why[200];
	assert_int_equal(vm_pipeline_new(&c, &p, why, sizeof why), 0);
	return p;
}

/* A vowel-like buzz: a 140 Hz sawtooth, amplitude a. */
static void buzz(float *x, size_t n, double rate, double a)
{
	for (size_t i = 0; i < n; i++) {
		double ph = fmod((double)i * 140.0 / rate, 1.0);
		x[i] = (float)(a * (2.0 * ph - 1.0));
	}
}

static int viseme(const char *name)
{
	int v = vm_model_viseme(model, name);
	assert_true(v >= 0);
	return v;
}

static void test_config_and_errors(void **state)
{
	struct vm_pipeline_config c;
	vm_pipeline_config_init(&c, model, RATE);
	assert_true(c.fps == model->fps && c.lookahead_s == model->lookahead_s);
	assert_int_equal(c.emotion, model->default_emotion);
	assert_int_equal(c.profile, model->default_profile);

	struct vm_pipeline *p = NULL;
	char why[200] = "";
	c.lookahead_s = 3.0;
	assert_int_equal(vm_pipeline_new(&c, &p, why, sizeof why), -EINVAL);
	assert_null(p);
	assert_non_null(strstr(why, "lookahead"));
	vm_pipeline_config_init(&c, model, 96000);
	assert_int_equal(vm_pipeline_new(&c, &p, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "sample rate"));
	vm_pipeline_config_init(&c, model, RATE);
	c.emotion = model->n_emotions;
	assert_int_equal(vm_pipeline_new(&c, &p, why, sizeof why), -EINVAL);
	assert_non_null(strstr(why, "emotion"));
	vm_pipeline_config_init(&c, model, RATE);
	c.fps = 0;
	assert_int_equal(vm_pipeline_new(&c, &p, why, sizeof why), -EINVAL);
	assert_null(p);
	vm_pipeline_free(NULL);
}

/* The model lives as long as a pipeline holds it, whatever its owner does. */
static void test_model_references(void **state)
{
	struct vm_model *m = NULL;
	char why[200];
	assert_int_equal(vm_model_default(&m, why, sizeof why), 0);
	assert_int_equal(m->refs, 1);
	struct vm_pipeline *p = make(m, RATE);
	assert_int_equal(m->refs, 2);
	vm_model_unref(m); /* the owner lets go (a reload); the pipeline still has it */
	assert_int_equal(m->refs, 1);
	assert_ptr_equal(vm_pipeline_model(p), m);

	/* a restart on another model moves the reference */
	struct vm_pipeline_config c;
	vm_pipeline_config_init(&c, model, RATE);
	int before = model->refs;
	assert_int_equal(vm_pipeline_restart(p, &c, why, sizeof why), 0);
	assert_int_equal(model->refs, before + 1);
	assert_ptr_equal(vm_pipeline_model(p), model);
	vm_pipeline_free(p);
	assert_int_equal(model->refs, before);
}

/* Restart keeps the analyser at the same rate, makes a new one at another,
 * and a refused restart leaves the pipeline as it was. */
static void test_restart(void **state)
{
	struct vm_pipeline *p = make(model, RATE);
	struct vm_analyser *a = vm_pipeline_analyser(p);
	struct vm_pipeline_config c = *vm_pipeline_config(p);
	char why[200];
	c.lookahead_s = 0.05;
	assert_int_equal(vm_pipeline_restart(p, &c, why, sizeof why), 0);
	assert_ptr_equal(vm_pipeline_analyser(p), a);
	assert_true(vm_scheduler_lookahead_s(vm_pipeline_scheduler(p)) == 0.05);
	c.lookahead_s = 5.0;
	assert_int_equal(vm_pipeline_restart(p, &c, why, sizeof why), -EINVAL);
	assert_true(vm_pipeline_config(p)->lookahead_s == 0.05);
	c.lookahead_s = 0.1;
	c.sample_rate_hz = 48000;
	assert_int_equal(vm_pipeline_restart(p, &c, why, sizeof why), 0);
	assert_true(vm_pipeline_config(p)->sample_rate_hz == 48000);
	/* the new analyser runs at 48 kHz: a second of audio gives ~100 frames */
	float *x = malloc(48000 * sizeof *x);
	buzz(x, 48000, 48000, 0.3);
	assert_int_equal(vm_pipeline_push_f32(p, x, 48000), 0);
	size_t ready = vm_analyser_frames_ready(vm_pipeline_analyser(p));
	assert_true(ready > 90 && ready <= 100);
	vm_pipeline_finish(p);
	assert_int_equal(vm_pipeline_push_f32(p, x, 10), -EPIPE);
	free(x);
	vm_pipeline_free(p);
}

/* A vowel between pauses: the mouth is at rest, opens on AHH, rests again;
 * the JSON and CSV forms carry the same numbers. */
static void test_frames(void **state)
{
	struct vm_pipeline *p = make(model, RATE);
	size_t n = RATE; /* 1 s: silence, 0.3-0.7 s buzz, silence */
	float *x = calloc(n, sizeof *x);
	buzz(x + RATE * 3 / 10, RATE * 4 / 10, RATE, 0.3);
	enum vm_phone_class nearest;
	vm_phone a = vm_phone_decode(VM_ALPHA_SAMPA, "A:", &nearest);
	assert_true(a != VM_PHONE_UNKNOWN);
	assert_int_equal(vm_pipeline_phoneme(p, a, nearest, 0.3, 0.7, NULL), 0);
	/* refused: overlapping, and with a bad time */
	assert_int_equal(vm_pipeline_phoneme(p, a, nearest, 0.5, 0.6, NULL), -EEXIST);
	assert_int_equal(vm_pipeline_phoneme(p, a, nearest, 0.9, 0.8, NULL), -EINVAL);
	assert_int_equal(vm_pipeline_push_f32(p, x, n), 0);
	vm_pipeline_finish(p);

	int ahh = viseme("AHH"), sil = model->rest;
	double peak = 0.0;
	int frames = 0;
	for (uint64_t k = 0; k < 60; k++) {
		const char *text;
		const struct vm_frame_out *f;
		int len = vm_pipeline_frame_json(p, k, &text, &f);
		assert_true(len > 0 && (size_t)len == strlen(text));
		cJSON *o = cJSON_Parse(text);
		assert_non_null(o);
		assert_int_equal((int)cJSON_GetObjectItem(o, "seq")->valuedouble, (int)k);
		const cJSON *w = cJSON_GetObjectItem(o, "w");
		assert_int_equal(cJSON_GetArraySize(w), model->n_visemes);
		assert_float_equal(cJSON_GetArrayItem(w, ahh)->valuedouble, f->weights[ahh], 1e-6);
		cJSON_Delete(o);
		if (k < 6) /* 0-0.1 s: at rest */
			assert_float_equal(f->weights[sil], 1.0, 1e-6);
		if (k == 30) /* 0.5 s, the vowel's middle: open */
			assert_true(f->weights[ahh] > 0.5 && f->weights[sil] < 0.5);
		if (k > 54) /* 0.9 s on: at rest again */
			assert_float_equal(f->weights[sil], 1.0, 1e-6);
		peak = fmax(peak, f->weights[ahh]);
		frames++;
	}
	assert_int_equal(frames, 60);
	assert_true(peak > 0.5);
	const char *text;
	assert_true(vm_pipeline_frame_csv(p, 59, &text, NULL) > 0); /* the same frame again */
	assert_true(!strncmp(text, "0.983333,", 9));
	assert_int_equal(vm_pipeline_frame_csv(p, 10, &text, NULL), -EINVAL); /* backwards */
	free(x);
	vm_pipeline_free(p);
}

/* Pushing audio, adding phonemes and making frames never allocate. */
static void test_realtime_no_alloc(void **state)
{
	struct vm_pipeline *p = make(model, RATE);
	float *x = malloc(2 * RATE * sizeof *x);
	buzz(x, 2 * RATE, RATE, 0.3);
	enum vm_phone_class nearest;
	vm_phone a = vm_phone_decode(VM_ALPHA_SAMPA, "a", &nearest);
	alloc_count_start();
	uint64_t k = 0;
	for (size_t i = 0; i < 2 * RATE; i += 320) { /* 20 ms pushes, frames as they come */
		vm_pipeline_push_f32(p, x + i, 320);
		if (i % 3200 == 0)
			vm_pipeline_phoneme(p, a, nearest, (double)i / RATE + 0.05,
					    (double)i / RATE + 0.15, NULL);
		for (; (double)k / 60.0 + 0.12 < (double)(i + 320) / RATE; k++) {
			const char *text;
			vm_pipeline_frame_json(p, k, &text, NULL);
		}
	}
	struct alloc_counts c = alloc_count_stop();
	assert_true(k > 100);
	assert_int_equal(c.allocs, 0);
	assert_int_equal(c.locks, 0);
	free(x);
	vm_pipeline_free(p);
}

static void test_encode_messages(void **state)
{
	char buf[2048];
	struct vm_ready_info r = {.model = model, .fps = 60, .lookahead_s = 0.12};
	int n = vm_encode_ready(buf, sizeof buf, &r);
	assert_true(n > 0 && (size_t)n == strlen(buf));
	assert_true(!strncmp(buf, "{\"type\":\"ready\",\"names\":[\"", 26));
	assert_non_null(strstr(buf, "],\"fps\":60,\"lookahead_ms\":120}"));
	assert_null(strstr(buf, "session"));
	r.session = "a\"b";
	r.pacing = "asap";
	r.sample_rate_hz = 16000;
	n = vm_encode_ready(buf, sizeof buf, &r);
	assert_true(n > 0);
	assert_true(!strncmp(buf, "{\"type\":\"ready\",\"session\":\"a\\\"b\",", 33));
	assert_non_null(strstr(buf, ",\"pacing\":\"asap\",\"sample_rate\":16000}"));
	cJSON *o = cJSON_Parse(buf);
	assert_non_null(o);
	assert_int_equal(cJSON_GetArraySize(cJSON_GetObjectItem(o, "names")), model->n_visemes);
	cJSON_Delete(o);
	assert_int_equal(vm_encode_ready(buf, 40, &r), -ENOSPC);

	assert_int_equal(vm_encode_ended(buf, sizeof buf, 0, 0, NULL), 16);
	assert_string_equal(buf, "{\"type\":\"ended\"}");
	vm_encode_ended(buf, sizeof buf, 12, 1.5, "end");
	assert_string_equal(buf,
			    "{\"type\":\"ended\",\"frames\":12,\"duration_s\":1.500000,\"reason\":\"end\"}");

	vm_encode_error(buf, sizeof buf, "bad_json", "line\n\"x\"", false);
	assert_string_equal(
		buf,
		"{\"type\":\"error\",\"code\":\"bad_json\",\"message\":\"line\\u000a\\\"x\\\"\",\"fatal\":false}");
	/* a long message is cut, the message stays valid JSON */
	char longmsg[600];
	memset(longmsg, 'x', sizeof longmsg - 1);
	longmsg[sizeof longmsg - 1] = '\0';
	n = vm_encode_error(buf, 512, "too_big", longmsg, true);
	assert_true(n > 0 && n < 512);
	o = cJSON_Parse(buf);
	assert_non_null(o);
	assert_true(cJSON_IsTrue(cJSON_GetObjectItem(o, "fatal")));
	cJSON_Delete(o);

	/* JSON is UTF-8: bytes of a client's text that are not well-formed
	 * UTF-8 (stray, cut, overlong, surrogate) come out as U+FFFD, valid
	 * characters as they are */
	vm_encode_error(buf, sizeof buf, "unknown_type", "a\xff\xc3 \xc0\xaf \xed\xa0\x80 \xc3\xa9\xe2\x82",
			false);
	assert_string_equal(buf, "{\"type\":\"error\",\"code\":\"unknown_type\",\"message\":"
				 "\"a\\ufffd\\ufffd \\ufffd\\ufffd \\ufffd\\ufffd\\ufffd \xc3\xa9\\ufffd\\ufffd\","
				 "\"fatal\":false}");
	/* a long message of two-byte characters is cut between characters */
	for (size_t i = 0; i + 2 < sizeof longmsg; i += 2)
		memcpy(longmsg + i, "\xc3\xa9", 2);
	longmsg[sizeof longmsg - 1 - (sizeof longmsg - 1) % 2] = '\0';
	n = vm_encode_error(buf, 512, "too_big", longmsg, true);
	assert_true(n > 0 && n < 512);
	o = cJSON_Parse(buf);
	assert_non_null(o);
	const char *cut = cJSON_GetObjectItem(o, "message")->valuestring;
	assert_true(strlen(cut) > 200 && strlen(cut) % 2 == 0);
	for (size_t i = 0; cut[i]; i += 2)
		assert_memory_equal(cut + i, "\xc3\xa9", 2);
	cJSON_Delete(o);

	n = vm_encode_csv_header(buf, sizeof buf, model);
	assert_true(n > 0 && buf[n - 1] == '\n');
	assert_true(!strncmp(buf, "time_s,f0_hz,intensity_db,", 26));
	assert_int_equal(vm_encode_csv_header(buf, 10, model), -ENOSPC);
	assert_string_equal(vm_version(), VM_TEST_VERSION);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_config_and_errors),
		cmocka_unit_test(test_model_references),
		cmocka_unit_test(test_restart),
		cmocka_unit_test(test_frames),
		cmocka_unit_test(test_realtime_no_alloc),
		cmocka_unit_test(test_encode_messages),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
