/* visemed — one voice's pipeline (see pipeline.h). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "visemed/encode.h"
#include "visemed/pipeline.h"
#include "visemed/recognise.h"
#include "table_cache.h"

#define CHUNK 1024
/* The longest lookahead a scheduler accepts (visemed/scheduler.h). */
#define MAX_LOOKAHEAD_S 2.0
/* How far past the next frame audio may be pushed (pipeline.h). */
#define AHEAD_S 10.0
/* How long after a phoneme's end the pipeline's recogniser calls it final,
 * unless the caller says otherwise: a frame sees a phoneme only once it is
 * final, so the delay eats into the lookahead.  Measured with
 * bench/recognition.py at the 250 ms lookahead (docs/BENCHMARKS.md
 * "Recognition"): coarse-class agreement 0.485 at 0.10 s, 0.475 at 0.15 s,
 * 0.365 at 0.20 s (the recogniser's own default, chosen for labels that do
 * not change: at 0.10 s about 65 % of phonemes are as a long wait would
 * have them, but a frame gets them in time). */
#define RECOGNISE_DELAY_S 0.10
/* Recognised phonemes final and not yet due: at most AHEAD_S of speech at
 * some 15 phonemes a second, with room to spare. */
#define HELD_MAX 512

/* The copy of float input that push_f32 cleans, used within one call: one
 * per thread, shared by its pipelines (as the analyser's scratch arrays),
 * not 4 kB in each.  The cache's key is unused. */
struct chunk {
	struct vm_shared shared; /* first: the cache's entry and key */
	float x[CHUNK];
};

static struct vm_shared *chunk_create(double sample_rate_hz, double f0_min_hz, const void *arg)
{
	(void)sample_rate_hz;
	(void)f0_min_hz;
	(void)arg;
	struct chunk *c = calloc(1, sizeof *c);
	return c ? &c->shared : NULL;
}

static void chunk_destroy(struct vm_shared *e)
{
	free(e);
}

static struct vm_shared_cache chunks = VM_SHARED_CACHE(chunk_create, chunk_destroy, 1);

struct vm_pipeline {
	struct vm_pipeline_config cfg;
	struct vm_analyser *a;
	struct vm_scheduler *s;
	float *weights; /* model->n_visemes */
	struct vm_frame_out frame;
	char *text; /* the last frame, encoded */
	size_t text_cap;
	struct chunk *scratch;
	float *chunk; /* CHUNK of float input with non-finite samples zeroed (scratch) */
	/* recognising: the recogniser, and its final phonemes until the
	 * frames reach their known_s (a ring, oldest first) */
	struct vm_recogniser *rec;
	char rec_method[16]; /* its method, when made from recognise_method */
	struct vm_recognised *held;
	size_t held_head, held_n;
	size_t recognised, dropped;
};

double vm_pipeline_recognise_lookahead_s(const char *method)
{
	return method && !strcmp(method, "allphone") ? 0.25 : 0.175;
}

void vm_pipeline_config_init(struct vm_pipeline_config *c, struct vm_model *model,
			     double sample_rate_hz)
{
	*c = (struct vm_pipeline_config){
		.model = model,
		.sample_rate_hz = sample_rate_hz,
		.fps = model->fps,
		.lookahead_s = model->lookahead_s,
		.emotion = model->default_emotion,
		.profile = model->default_profile,
		.max_events = 256,
	};
}

/* The sizing rule: the analyser keeps every frame the scheduler may still
 * read.  A phoneme's statistics are taken over its whole interval, up to the
 * scheduler's longest phoneme, when its frame is evaluated, up to the longest
 * lookahead later; a second covers the analyser's own latency and the
 * co-articulation tails; and audio may have been pushed up to AHEAD_S past
 * the next frame (vm_pipeline_audio_ahead_s). */
static double history_s(const struct vm_scheduler_config *sc)
{
	return sc->max_phoneme_s + 2.0 * MAX_LOOKAHEAD_S + 1.0 + AHEAD_S;
}

static int check(const struct vm_pipeline_config *c, char *why, size_t why_len)
{
	const struct vm_model *m = c->model;
	const char *bad = NULL;
	if (!m)
		bad = "no model";
	else if (!(c->fps >= 1.0 && c->fps <= 1000.0))
		bad = "fps must be between 1 and 1000";
	else if (!(c->lookahead_s >= 0.0 && c->lookahead_s <= MAX_LOOKAHEAD_S))
		bad = "lookahead must be 0-2000 ms";
	else if (c->emotion < 0 || c->emotion >= m->n_emotions)
		bad = "no such emotion in the model";
	else if (c->profile < -1 || c->profile >= m->n_profiles)
		bad = "no such voice profile in the model";
	else if (c->max_events < 2)
		bad = "the phoneme queue needs room for 2 at least";
	if (bad) {
		snprintf(why, why_len, "%s", bad);
		return -EINVAL;
	}
	return 0;
}

/* The parts for configuration c into *a (kept when given and of the same
 * rate) and *s. */
static int build(const struct vm_pipeline_config *c, struct vm_analyser **a,
		 struct vm_scheduler **s, char *why, size_t why_len)
{
	struct vm_scheduler_config sc;
	vm_scheduler_config_init(&sc, c->model);
	sc.lookahead_s = c->lookahead_s;
	sc.emotion = c->emotion;
	sc.profile = c->profile;
	sc.max_events = c->max_events;
	if (!*a) {
		struct vm_analyser_config ac;
		vm_analyser_config_init(&ac, c->sample_rate_hz);
		ac.history_s = history_s(&sc);
		int r = vm_analyser_config_check(&ac, why, why_len);
		if (r < 0)
			return r;
		if ((r = vm_analyser_new(&ac, a)) < 0) {
			snprintf(why, why_len, "out of memory");
			return r;
		}
	}
	int r = vm_scheduler_new(&sc, *a, s);
	if (r < 0)
		snprintf(why, why_len, r == -ENOMEM ? "out of memory" : "bad scheduler settings");
	return r;
}

static int size_buffers(struct vm_pipeline *p, const struct vm_model *m)
{
	size_t cap = vm_encode_frame_max(m->n_visemes);
	if (p->weights && p->text_cap >= cap && p->cfg.model &&
	    p->cfg.model->n_visemes >= m->n_visemes)
		return 0;
	float *w = calloc((size_t)m->n_visemes, sizeof *w);
	char *text = malloc(cap);
	if (!w || !text) {
		free(w);
		free(text);
		return -ENOMEM;
	}
	free(p->weights);
	free(p->text);
	p->weights = w;
	p->text = text;
	p->text_cap = cap;
	return 0;
}

/* The recogniser a configuration asks for: made, reset, or freed. */
static int set_recogniser(struct vm_pipeline *p, const struct vm_pipeline_config *c, char *why,
			  size_t why_len)
{
	if (!c->recognise) {
		vm_recogniser_free(p->rec);
		p->rec = NULL;
		return 0;
	}
	if (!p->held && !(p->held = calloc(HELD_MAX, sizeof *p->held))) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	p->held_head = p->held_n = 0;
	const char *method = c->recognise_method ? c->recognise_method : "spectral";
	if (p->rec && c->sample_rate_hz == p->cfg.sample_rate_hz && !c->recogniser &&
	    !p->cfg.recogniser && !strcmp(method, p->rec_method))
		return vm_recogniser_reset(p->rec);
	struct vm_recogniser_config rc;
	if (c->recogniser) {
		rc = *c->recogniser;
	} else {
		vm_recogniser_config_init(&rc, c->sample_rate_hz);
		rc.method = method;
		rc.delay_s = RECOGNISE_DELAY_S;
	}
	rc.sample_rate_hz = c->sample_rate_hz;
	struct vm_recogniser *r;
	int e = vm_recogniser_new(&rc, &r, why, why_len);
	if (e < 0)
		return e;
	vm_recogniser_free(p->rec);
	p->rec = r;
	/* a caller's own settings are never reused by a reset */
	snprintf(p->rec_method, sizeof p->rec_method, "%s", c->recogniser ? "" : method);
	return 0;
}

int vm_pipeline_new(const struct vm_pipeline_config *c, struct vm_pipeline **out, char *why,
		    size_t why_len)
{
	int r = check(c, why, why_len);
	if (r < 0)
		return r;
	struct vm_pipeline *p = calloc(1, sizeof *p);
	if (!p) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	p->scratch = (struct chunk *)vm_shared_get(&chunks, 0.0, 0.0, NULL);
	if (!p->scratch || (r = size_buffers(p, c->model)) < 0) {
		r = -ENOMEM;
		snprintf(why, why_len, "out of memory");
		goto fail;
	}
	p->chunk = p->scratch->x;
	if ((r = build(c, &p->a, &p->s, why, why_len)) < 0 ||
	    (r = set_recogniser(p, c, why, why_len)) < 0)
		goto fail;
	p->cfg = *c;
	p->cfg.recogniser = NULL; /* borrowed for the call only */
	p->cfg.recognise_method = NULL;
	vm_model_ref(c->model);
	*out = p;
	return 0;
fail:
	vm_pipeline_free(p);
	return r;
}

void vm_pipeline_free(struct vm_pipeline *p)
{
	if (!p)
		return;
	vm_scheduler_free(p->s);
	vm_analyser_free(p->a);
	vm_recogniser_free(p->rec);
	vm_model_unref(p->cfg.model);
	free(p->held);
	free(p->weights);
	free(p->text);
	vm_shared_put(&chunks, p->scratch ? &p->scratch->shared : NULL);
	free(p);
}

int vm_pipeline_restart(struct vm_pipeline *p, const struct vm_pipeline_config *c, char *why,
			size_t why_len)
{
	int r = check(c, why, why_len);
	if (r < 0)
		return r;
	if (size_buffers(p, c->model) < 0) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	struct vm_analyser *a = c->sample_rate_hz == p->cfg.sample_rate_hz ? p->a : NULL;
	struct vm_scheduler *s = NULL;
	if ((r = build(c, &a, &s, why, why_len)) < 0 || (r = set_recogniser(p, c, why, why_len)) < 0) {
		if (a != p->a)
			vm_analyser_free(a);
		vm_scheduler_free(s);
		return r;
	}
	if (a == p->a) {
		vm_analyser_reset(a);
	} else {
		vm_analyser_free(p->a);
		p->a = a;
	}
	vm_scheduler_free(p->s);
	p->s = s;
	vm_model_ref(c->model);
	vm_model_unref(p->cfg.model);
	p->cfg = *c;
	p->cfg.recogniser = NULL;
	p->cfg.recognise_method = NULL;
	p->recognised = p->dropped = 0;
	return 0;
}

/* The recogniser's final phonemes, held until the frames reach them. */
static void collect(struct vm_pipeline *p)
{
	struct vm_recognised r;
	while (vm_recogniser_next(p->rec, &r) == 1) {
		p->recognised++;
		if (p->held_n == HELD_MAX) {
			p->dropped++; /* audio pushed far beyond AHEAD_S */
			continue;
		}
		p->held[(p->held_head + p->held_n++) % HELD_MAX] = r;
	}
}

int vm_pipeline_push_s16(struct vm_pipeline *p, const int16_t *samples, size_t n)
{
	int e = vm_analyser_push_s16(p->a, samples, n);
	if (e == 0 && p->rec && (e = vm_recogniser_push_s16(p->rec, samples, n)) == 0)
		collect(p);
	return e;
}

int vm_pipeline_push_f32(struct vm_pipeline *p, const float *samples, size_t n)
{
	while (n) {
		size_t k = n < CHUNK ? n : CHUNK;
		for (size_t i = 0; i < k; i++) /* NaN/Inf would poison the track */
			p->chunk[i] = isfinite(samples[i]) ? samples[i] : 0.0f;
		int r = vm_analyser_push_f32(p->a, p->chunk, k);
		if (r == 0 && p->rec && (r = vm_recogniser_push_f32(p->rec, p->chunk, k)) == 0)
			collect(p);
		if (r < 0)
			return r;
		samples += k;
		n -= k;
	}
	return 0;
}

void vm_pipeline_finish(struct vm_pipeline *p)
{
	vm_analyser_finish(p->a);
	if (p->rec && vm_recogniser_finish(p->rec) == 0)
		collect(p);
}

int vm_pipeline_phoneme(struct vm_pipeline *p, vm_phone phone, enum vm_phone_class nearest,
			double start_s, double end_s, bool *late)
{
	if (p->rec)
		return -EPERM;
	return vm_scheduler_add(p->s, phone, nearest, start_s, end_s, late);
}

/* Recognised phonemes final by the frame's horizon go to the scheduler. */
static void release(struct vm_pipeline *p, double t_s)
{
	double horizon = t_s + p->cfg.lookahead_s;
	while (p->held_n && p->held[p->held_head].known_s <= horizon) {
		const struct vm_recognised *r = &p->held[p->held_head];
		enum vm_phone_class nearest = VM_PC_SILENCE;
		vm_phone ph = vm_phone_decode(VM_ALPHA_ARPABET, r->symbol, &nearest);
		vm_scheduler_add(p->s, ph, nearest, r->start_s, r->end_s, NULL);
		p->held_head = (p->held_head + 1) % HELD_MAX;
		p->held_n--;
	}
}

int vm_pipeline_emotion(struct vm_pipeline *p, double from_s, int emotion)
{
	return vm_scheduler_set_emotion(p->s, from_s, emotion);
}

static int evaluate(struct vm_pipeline *p, uint64_t k, const struct vm_frame_out **frame)
{
	p->frame = (struct vm_frame_out){.weights = p->weights};
	double t = (double)k / p->cfg.fps;
	if (p->rec)
		release(p, t);
	int r = vm_scheduler_frame(p->s, t, &p->frame);
	if (r == 0 && frame)
		*frame = &p->frame;
	return r;
}

int vm_pipeline_frame(struct vm_pipeline *p, uint64_t k, const struct vm_frame_out **frame)
{
	return evaluate(p, k, frame);
}

int vm_pipeline_frame_json(struct vm_pipeline *p, uint64_t k, const char **text,
			   const struct vm_frame_out **frame)
{
	int r = evaluate(p, k, frame);
	if (r < 0)
		return r;
	r = vm_encode_frame_json(p->text, p->text_cap, k, &p->frame, p->cfg.model->n_visemes, true);
	*text = p->text;
	return r;
}

int vm_pipeline_frame_csv(struct vm_pipeline *p, uint64_t k, const char **text,
			  const struct vm_frame_out **frame)
{
	int r = evaluate(p, k, frame);
	if (r < 0)
		return r;
	r = vm_encode_frame_csv(p->text, p->text_cap, &p->frame, p->cfg.model->n_visemes);
	*text = p->text;
	return r;
}

int vm_pipeline_ready_json(const struct vm_pipeline *p, const char *session, const char *pacing,
			   char *buf, size_t cap)
{
	return vm_pipeline_ready_json_output(p, session, pacing, NULL, buf, cap);
}

void vm_pipeline_ready_info(const struct vm_pipeline *p, const char *session, const char *pacing,
			    const struct vm_retarget *output, struct vm_ready_info *out)
{
	*out = (struct vm_ready_info){
		.model = p->cfg.model,
		.output = output,
		.fps = p->cfg.fps,
		.lookahead_s = p->cfg.lookahead_s,
		.session = session,
		.pacing = pacing,
		.sample_rate_hz = session ? p->cfg.sample_rate_hz : 0.0,
		.phonemes = p->cfg.recognise ? "recognize" : NULL,
	};
}

int vm_pipeline_ready_json_output(const struct vm_pipeline *p, const char *session,
				  const char *pacing, const struct vm_retarget *output, char *buf,
				  size_t cap)
{
	struct vm_ready_info r;
	vm_pipeline_ready_info(p, session, pacing, output, &r);
	return vm_encode_ready(buf, cap, &r);
}

double vm_pipeline_audio_ahead_s(const struct vm_pipeline *p)
{
	(void)p;
	return AHEAD_S;
}

const struct vm_pipeline_config *vm_pipeline_config(const struct vm_pipeline *p)
{
	return &p->cfg;
}

const struct vm_model *vm_pipeline_model(const struct vm_pipeline *p)
{
	return p->cfg.model;
}

struct vm_analyser *vm_pipeline_analyser(struct vm_pipeline *p)
{
	return p->a;
}

struct vm_scheduler *vm_pipeline_scheduler(struct vm_pipeline *p)
{
	return p->s;
}
