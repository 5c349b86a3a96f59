/* visemed — fuzzing the model's JSON (vm_model_parse).  A refused model must
 * have a reason; an accepted one must answer every query in range, and a
 * pipeline under it must render a short utterance ("hello", 0.6 s of a
 * voiced tone) into frames that are JSON. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_check.h"
#include "visemed/encode.h"
#include "visemed/model.h"
#include "visemed/pipeline.h"

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define RATE 16000
#define SAMPLES (RATE * 6 / 10)
static int16_t tone[SAMPLES];

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	for (int i = 0; i < SAMPLES; i++) /* 140 Hz with two harmonics */
		tone[i] = (int16_t)(6000 * sin(2 * M_PI * 140 * i / RATE) +
				    3000 * sin(2 * M_PI * 280 * i / RATE) +
				    1500 * sin(2 * M_PI * 420 * i / RATE));
	return 0;
}

static void check_queries(const struct vm_model *m)
{
	if (m->n_visemes < 1 || m->n_visemes > VM_MAX_VISEMES || m->rest < 0 ||
	    m->rest >= m->n_visemes || m->n_emotions < 1 || m->n_emotions > VM_MAX_EMOTIONS ||
	    m->default_emotion < 0 || m->default_emotion >= m->n_emotions)
		abort();
	for (size_t p = 0; p < vm_phone_count(); p++)
		for (int c = 0; c < VM_PC_COUNT; c++) {
			int out[2] = {-7, -7};
			int n = vm_model_visemes_of(m, (vm_phone)p, (enum vm_phone_class)c, out);
			if (n < 0 || n > 2)
				abort();
			for (int k = 0; k < n; k++)
				if (out[k] < 0 || out[k] >= m->n_visemes)
					abort();
		}
	for (int c = 0; c < VM_PC_COUNT; c++) {
		int out[2];
		int n = vm_model_visemes_of(m, VM_PHONE_UNKNOWN, (enum vm_phone_class)c, out);
		if (n < 0 || n > 2)
			abort();
		for (int k = 0; k < n; k++)
			if (out[k] < 0 || out[k] >= m->n_visemes)
				abort();
	}
	for (int v = 0; v < m->n_visemes; v++)
		if (vm_model_viseme(m, m->visemes[v].name) < 0)
			abort();
	for (int e = 0; e < m->n_emotions; e++)
		if (vm_model_emotion(m, m->emotions[e].name) < 0)
			abort();
}

static void render(struct vm_model *m)
{
	static const struct {
		const char *p;
		double start_s, end_s;
	} hello[] = {{"h", 0.10, 0.18}, {"@", 0.18, 0.26}, {"l", 0.26, 0.34}, {"@U", 0.34, 0.55}};
	struct vm_pipeline_config pc;
	struct vm_pipeline *pl;
	char why[256] = "";
	vm_pipeline_config_init(&pc, m, RATE);
	if (vm_pipeline_new(&pc, &pl, why, sizeof why) < 0) {
		if (!why[0])
			abort();
		return;
	}
	char ready[8192];
	int n = vm_pipeline_ready_json(pl, "fuzz", "realtime", ready, sizeof ready);
	if (n > 0)
		fuzz_check_json("ready", ready, (size_t)n, true);
	for (int e = 0; e < m->n_emotions; e++)
		vm_pipeline_emotion(pl, 0.1 * e, e);
	for (size_t i = 0; i < sizeof hello / sizeof *hello; i++) {
		bool late;
		vm_pipeline_phoneme(pl, vm_phone_find(hello[i].p), VM_PC_SILENCE, hello[i].start_s,
				    hello[i].end_s, &late);
	}
	vm_pipeline_push_s16(pl, tone, SAMPLES);
	vm_pipeline_finish(pl);
	double fps = vm_pipeline_config(pl)->fps;
	uint64_t frames = (uint64_t)(0.6 * fps) + 2;
	for (uint64_t k = 0; k < frames; k++) {
		const char *text;
		const struct vm_frame_out *f;
		n = vm_pipeline_frame_json(pl, k, &text, &f);
		if (n < 0)
			abort();
		fuzz_check_json("frame", text, (size_t)n, true);
	}
	vm_pipeline_free(pl);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct vm_model *m = NULL;
	char why[512] = "";
	if (vm_model_parse((const char *)data, size, &m, why, sizeof why) < 0) {
		if (!why[0]) {
			fprintf(stderr, "fuzz: a model refused without a reason\n");
			abort();
		}
		return 0;
	}
	check_queries(m);
	render(m);
	vm_model_unref(m);
	return 0;
}
