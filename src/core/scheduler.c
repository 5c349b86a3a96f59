/* visemed — the incremental co-articulation scheduler (see the header for the
 * visibility rule that ties offline and live output together).
 *
 * Per frame at media time t:
 *   1. phonemes whose audio has become complete get their final weight, in
 *      the order they end, each against the "auto" reference as it stood at
 *      its end; then the reference takes in the rest of the visible
 *      analysis frames (centre below the audio horizon);
 *   2. every visible, undeleted event yields one instance (two for a
 *      diphthong: its first and second half), timed by co-articulation
 *      against its visible neighbours and weighted by the expressive model
 *      on the part of its audio that is visible;
 *   3. the instances combine into the frame (src/coart.c).
 * An event's weight is cached once all of its audio is visible.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "visemed/coart.h"
#include "visemed/scheduler.h"
#include "visemed/weights.h"

/* A gap longer than this between two phonemes counts as a pause. */
#define PAUSE_GAP_S 0.1
/* Tolerance for touching intervals (sources round to whole milliseconds). */
#define EPS_S 1e-6
#define MAX_EMOTION_CHANGES 32

/* 48 bytes, not 64 with enum and int fields in the order they were: the
 * queue holds max_events of them in every session. */
struct event {
	double start, end;
	double w[2];
	int vis[2];
	vm_phone phone;
	uint8_t cls; /* enum vm_phone_class */
	int8_t nvis;
	bool w_final[2];
};

struct emotion_change {
	double from_s;
	int emotion;
};

struct vm_scheduler {
	const struct vm_model *m;
	struct vm_analyser *a;
	double dt; /* analysis hop */
	double lookahead, latency, max_ahead, max_phoneme, tail_bound;
	int profile;

	struct event *ev;
	size_t cap, n;

	struct emotion_change emo[MAX_EMOTION_CHANGES];
	size_t n_emo;

	struct vm_refstats ref;
	size_t ref_next; /* next analysis frame for the reference */
	struct vm_ref_range f0_ref, db_ref; /* this frame's reference */
	uint64_t ref_version;               /* ref.version they were taken at */
	bool ref_taken;                     /* (auto profile) */

	double last_t;
	bool started;
	double *acc;
	struct vm_scheduler_stats st;
};

void vm_scheduler_config_init(struct vm_scheduler_config *c, const struct vm_model *model)
{
	*c = (struct vm_scheduler_config){
		.model = model,
		.lookahead_s = model ? model->lookahead_s : 0.12,
		.emotion = model ? model->default_emotion : 0,
		.profile = model ? model->default_profile : -1,
		.max_events = 256,
		.max_ahead_s = 30.0,
		.max_phoneme_s = 10.0,
	};
}

const char *vm_scheduler_error_text(int err)
{
	switch (err) {
	case 0:
		return "ok";
	case -EINVAL:
		return "bad time: start and end must be finite, 0 <= start <= end, and not too long";
	case -EEXIST:
		return "overlaps a phoneme already received";
	case -ETIME:
		return "too late: its viseme would already be over";
	case -ERANGE:
		return "too far ahead of the audio";
	case -ENOSPC:
		return "too many phonemes queued ahead";
	}
	return "?";
}

int vm_scheduler_new(const struct vm_scheduler_config *c, struct vm_analyser *analyser,
		     struct vm_scheduler **out)
{
	const struct vm_model *m = c->model;
	if (!m || !analyser || !(c->lookahead_s >= 0.0 && c->lookahead_s <= 2.0) ||
	    c->emotion < 0 || c->emotion >= m->n_emotions || c->profile < -1 ||
	    c->profile >= m->n_profiles || c->max_events < 2 || !(c->max_ahead_s > 0.0) ||
	    !(c->max_phoneme_s > 0.0))
		return -EINVAL;
	struct vm_scheduler *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	s->m = m;
	s->a = analyser;
	s->lookahead = c->lookahead_s;
	s->latency = vm_analyser_latency_s(analyser);
	s->max_ahead = c->max_ahead_s;
	s->max_phoneme = c->max_phoneme_s;
	s->profile = c->profile;
	s->cap = c->max_events;
	s->ev = calloc(s->cap, sizeof *s->ev);
	s->acc = calloc((size_t)m->n_visemes, sizeof *s->acc);
	s->dt = vm_analyser_time_step_s(analyser);
	size_t window = (size_t)ceil(m->auto_window_s / s->dt);
	if (!s->ev || !s->acc || vm_refstats_init(&s->ref, window) < 0) {
		vm_scheduler_free(s);
		return -ENOMEM;
	}
	for (int e = 0; e < m->n_emotions; e++) {
		const struct vm_emotion *em = &m->emotions[e];
		double cmax = em->c_pause;
		for (int i = 0; i < 2; i++)
			for (int j = 0; j < 2; j++)
				cmax = fmax(cmax, em->c[i][j]);
		s->tail_bound = fmax(s->tail_bound, cmax * em->offset_s);
	}
	s->emo[0] = (struct emotion_change){.from_s = -INFINITY, .emotion = c->emotion};
	s->n_emo = 1;
	vm_scheduler_reset(s);
	*out = s;
	return 0;
}

void vm_scheduler_free(struct vm_scheduler *s)
{
	if (!s)
		return;
	vm_refstats_destroy(&s->ref);
	free(s->ev);
	free(s->acc);
	free(s);
}

void vm_scheduler_reset(struct vm_scheduler *s)
{
	s->n = 0;
	s->n_emo = 1;
	s->emo[0].from_s = -INFINITY;
	vm_refstats_clear(&s->ref);
	s->ref_next = 0;
	s->last_t = 0.0;
	s->started = false;
	memset(&s->st, 0, sizeof s->st);
}

double vm_scheduler_lookahead_s(const struct vm_scheduler *s)
{
	return s->lookahead;
}

void vm_scheduler_stats(const struct vm_scheduler *s, struct vm_scheduler_stats *out)
{
	*out = s->st;
	out->queued = s->n;
}

static const struct vm_emotion *emotion_at(const struct vm_scheduler *s, double t)
{
	size_t k = 0;
	while (k + 1 < s->n_emo && s->emo[k + 1].from_s <= t)
		k++;
	return &s->m->emotions[s->emo[k].emotion];
}

int vm_scheduler_set_emotion(struct vm_scheduler *s, double from_s, int emotion)
{
	if (emotion < 0 || emotion >= s->m->n_emotions || !isfinite(from_s) || from_s < 0.0)
		return -EINVAL;
	/* Forget changes superseded before the oldest queued phoneme. */
	double oldest = s->n ? s->ev[0].start : s->last_t;
	while (s->n_emo > 1 && s->emo[1].from_s <= oldest) {
		memmove(&s->emo[0], &s->emo[1], (s->n_emo - 1) * sizeof *s->emo);
		s->n_emo--;
	}
	size_t k = 0;
	while (k < s->n_emo && s->emo[k].from_s < from_s)
		k++;
	if (k < s->n_emo && s->emo[k].from_s == from_s) {
		s->emo[k].emotion = emotion;
		return 0;
	}
	if (s->n_emo == MAX_EMOTION_CHANGES)
		return -ENOSPC;
	memmove(&s->emo[k + 1], &s->emo[k], (s->n_emo - k) * sizeof *s->emo);
	s->emo[k] = (struct emotion_change){.from_s = from_s, .emotion = emotion};
	s->n_emo++;
	return 0;
}

static bool is_deleted(const struct vm_scheduler *s, const struct event *e);

static void count_rejected(struct vm_scheduler_stats *st, int err)
{
	switch (err) {
	case -EINVAL:
		st->rejected.bad_time++;
		break;
	case -EEXIST:
		st->rejected.overlap++;
		break;
	case -ETIME:
		st->rejected.too_late++;
		break;
	case -ERANGE:
		st->rejected.too_early++;
		break;
	default:
		st->rejected.queue_full++;
		break;
	}
}

int vm_scheduler_add(struct vm_scheduler *s, vm_phone phone, enum vm_phone_class nearest,
		     double start_s, double end_s, bool *late)
{
	int err = 0;
	if (late)
		*late = false;
	if (!isfinite(start_s) || !isfinite(end_s) || start_s < 0.0 || end_s < start_s ||
	    end_s - start_s > s->max_phoneme)
		err = -EINVAL;
	else if (s->started && end_s + s->tail_bound < s->last_t)
		err = -ETIME;
	else if (start_s > (s->started ? s->last_t : 0.0) + s->max_ahead)
		err = -ERANGE;
	else if (s->n == s->cap)
		err = -ENOSPC;
	size_t k = 0;
	if (!err) {
		/* insertion point: after every event starting at or before start */
		size_t lo = 0, hi = s->n;
		while (lo < hi) {
			size_t mid = (lo + hi) / 2;
			if (s->ev[mid].start <= start_s)
				lo = mid + 1;
			else
				hi = mid;
		}
		k = lo;
		if ((k > 0 && s->ev[k - 1].end > start_s + EPS_S) ||
		    (k < s->n && s->ev[k].start < end_s - EPS_S))
			err = -EEXIST;
	}
	if (err) {
		count_rejected(&s->st, err);
		return err;
	}
	struct event e = {.phone = phone, .start = start_s, .end = end_s};
	const struct vm_phone_info *info = vm_phone_get(phone);
	e.cls = (uint8_t)(info ? info->cls : nearest);
	if (!info) {
		s->st.unknown++;
		if (s->m->unknown == VM_UNKNOWN_REST)
			e.cls = VM_PC_SILENCE;
	}
	e.nvis = (int8_t)vm_model_visemes_of(s->m, phone, nearest, e.vis);
	memmove(&s->ev[k + 1], &s->ev[k], (s->n - k) * sizeof *s->ev);
	s->ev[k] = e;
	s->n++;
	s->st.accepted++;
	if (is_deleted(s, &s->ev[k]))
		s->st.deleted++;
	if (s->started && start_s <= s->last_t + s->lookahead) {
		s->st.late++;
		if (late)
			*late = true;
	}
	return 0;
}

static bool is_deleted(const struct vm_scheduler *s, const struct event *e)
{
	return vm_coart_deleted(emotion_at(s, e->start), e->phone, e->end - e->start);
}

/* Kind of the visible undeleted event before ev[i], or a pause. */
static enum vm_coart_kind prev_kind(const struct vm_scheduler *s, size_t i, double *prev_dur)
{
	*prev_dur = -1.0;
	for (size_t j = i; j-- > 0;) {
		const struct event *p = &s->ev[j];
		if (is_deleted(s, p))
			continue;
		if (p->end < s->ev[i].start - PAUSE_GAP_S)
			return VM_KIND_PAUSE;
		enum vm_coart_kind k = vm_coart_kind_of(p->cls);
		if (k != VM_KIND_PAUSE)
			*prev_dur = p->end - p->start;
		return k;
	}
	return VM_KIND_PAUSE;
}

/* Kind of the undeleted event after ev[i] that is visible at time `when`. */
static enum vm_coart_kind next_kind(const struct vm_scheduler *s, size_t i, double when)
{
	for (size_t j = i + 1; j < s->n; j++) {
		const struct event *q = &s->ev[j];
		if (q->start > when + s->lookahead)
			return VM_KIND_PAUSE;
		if (is_deleted(s, q))
			continue;
		if (q->start > s->ev[i].end + PAUSE_GAP_S)
			return VM_KIND_PAUSE;
		return vm_coart_kind_of(q->cls);
	}
	return VM_KIND_PAUSE;
}

/* Expressive weight of [t0, t1) of event e as viseme v, with the audio
 * visible up to `horizon`; cached once final. */
static double weight_of(struct vm_scheduler *s, struct event *e, int half, int v, double t0,
			double t1, double horizon, const struct vm_emotion *em)
{
	if (e->w_final[half])
		return e->w[half];
	struct vm_weight_range w = s->m->visemes[v].weight;
	w.min = fmin(1.0, w.min * em->weight_scale);
	w.mean = fmin(1.0, w.mean * em->weight_scale);
	w.max = fmin(1.0, w.max * em->weight_scale);
	struct vm_interval_stats ph;
	bool final = t1 <= horizon;
	vm_analyser_interval(s->a, t0, final ? t1 : horizon, &ph);
	/* A phoneme shorter than a hop may hold no frame centre: use the
	 * frame nearest its middle. */
	double mid = 0.5 * (t0 + t1), hd = 0.5 * s->dt;
	if (ph.n_frames == 0 && t1 - t0 < s->dt && mid + hd <= horizon)
		vm_analyser_interval(s->a, mid - hd, mid + hd, &ph);
	double W = vm_expressive_weight(e->cls, &w, &ph, &s->f0_ref, &s->db_ref);
	if (final) {
		e->w[half] = W;
		e->w_final[half] = true;
	}
	return W;
}

/* The "auto" reference takes in the analysis frames centred before `until`
 * (it only moves forward). */
static void advance_reference(struct vm_scheduler *s, double until)
{
	size_t ready = vm_analyser_frames_ready(s->a);
	struct vm_track_frame f;
	while (s->ref_next < ready && vm_analyser_frame_time_s(s->a, s->ref_next) < until) {
		if (vm_analyser_frame(s->a, s->ref_next, &f) == 0)
			vm_refstats_add(&s->ref, &f);
		s->ref_next++;
	}
}

/* s->f0_ref and s->db_ref: the profile's, or the auto statistics so far. */
static void current_reference(struct vm_scheduler *s)
{
	const struct vm_model *m = s->m;
	if (s->profile >= 0) {
		s->f0_ref = m->profiles[s->profile].f0_hz;
		s->db_ref = m->profiles[s->profile].intensity_db;
		return;
	}
	/* Called for every phoneme half not yet final and every frame: the
	 * percentiles are taken again only when a frame has come in since. */
	if (s->ref_taken && s->ref_version == s->ref.version)
		return;
	s->ref_taken = true;
	s->ref_version = s->ref.version;
	size_t min_voiced = (size_t)ceil(m->auto_min_voiced_s / s->dt);
	vm_refstats_range(&s->ref, m->auto_lo_pct, m->auto_hi_pct, min_voiced,
			  &m->profiles[m->auto_seed], &s->f0_ref, &s->db_ref);
}

/* Fixes the weight of every phoneme (half) whose audio has become complete,
 * in the order they end, each against the reference as it stood at its
 * end: so a weight does not depend on which frames happened to be
 * evaluated (a missed tick), only on the input. */
static void finalize_weights(struct vm_scheduler *s, double horizon, double audio_horizon)
{
	for (size_t i = 0; i < s->n && s->ev[i].start <= horizon; i++) {
		struct event *e = &s->ev[i];
		if (e->nvis == 0 || e->end > audio_horizon)
			continue;
		const struct vm_emotion *em = emotion_at(s, e->start);
		if (vm_coart_deleted(em, e->phone, e->end - e->start))
			continue;
		double mid = e->nvis == 2 ? 0.5 * (e->start + e->end) : e->end;
		for (int h = 0; h < e->nvis; h++) {
			if (e->w_final[h])
				continue;
			double t0 = h == 0 ? e->start : mid, t1 = h == 0 ? mid : e->end;
			if (s->profile < 0) {
				advance_reference(s, t1);
				current_reference(s);
			}
			weight_of(s, e, h, e->vis[h], t0, t1, audio_horizon, em);
		}
	}
	if (s->profile < 0)
		advance_reference(s, audio_horizon);
	current_reference(s);
}

/* Drops events whose visemes are over, keeping one as the neighbour of the
 * next. */
static void purge(struct vm_scheduler *s, double t)
{
	size_t drop = 0;
	while (drop + 1 < s->n && s->ev[drop + 1].end + s->tail_bound < t)
		drop++;
	if (drop) {
		memmove(&s->ev[0], &s->ev[drop], (s->n - drop) * sizeof *s->ev);
		s->n -= drop;
	}
}

int vm_scheduler_frame(struct vm_scheduler *s, double t, struct vm_frame_out *out)
{
	if (!isfinite(t) || (s->started && t < s->last_t))
		return -EINVAL;
	s->started = true;
	s->last_t = t;
	purge(s, t);

	const struct vm_model *m = s->m;
	double horizon = t + s->lookahead;           /* events */
	double audio_horizon = horizon - s->latency; /* analysis frames */
	finalize_weights(s, horizon, audio_horizon);
	vm_coart_frame_begin(m, s->acc);

	for (size_t i = 0; i < s->n && s->ev[i].start <= horizon; i++) {
		struct event *e = &s->ev[i];
		if (e->nvis == 0 || e->end + s->tail_bound < t)
			continue;
		const struct vm_emotion *em = emotion_at(s, e->start);
		if (vm_coart_deleted(em, e->phone, e->end - e->start))
			continue;
		double prev_dur;
		enum vm_coart_kind pk = prev_kind(s, i, &prev_dur);
		enum vm_coart_kind self = vm_coart_kind_of(e->cls);
		double rate = vm_coart_rate(em, prev_dur, e->end - e->start);
		double mid = e->nvis == 2 ? 0.5 * (e->start + e->end) : e->end;
		for (int h = 0; h < e->nvis; h++) {
			double t0 = h == 0 ? e->start : mid, t1 = h == 0 ? mid : e->end;
			struct vm_instance in;
			/* the fall starts no earlier than end - ramp, and the next
			 * event is the one visible then */
			double fall_from =
				t1 - fmin(fmin(em->ramp_s, 0.5 * (t1 - t0)), s->lookahead);
			enum vm_coart_kind before = h == 0 ? pk : self;
			enum vm_coart_kind after =
				(h + 1 < e->nvis) ? self : next_kind(s, i, fall_from);
			vm_coart_timing(em, t0, t1, before, self, after, rate, s->lookahead,
					s->lookahead, &in);
			if (t <= in.rise_from_s || t >= in.fall_to_s)
				continue;
			double W = weight_of(s, e, h, e->vis[h], t0, t1, audio_horizon, em);
			vm_coart_frame_add(s->acc, e->vis[h], W * vm_coart_envelope(&in, t));
		}
	}
	vm_coart_frame_end(m, s->acc, out->weights);

	out->t_s = t;
	out->f0_hz = 0.0f;
	out->intensity_db = -300.0f;
	out->audio_known = false;
	double dt = s->dt;
	double idx = floor(t / dt);
	struct vm_track_frame f;
	if (idx >= 0.0 && (idx + 0.5) * dt < audio_horizon &&
	    vm_analyser_frame(s->a, (size_t)idx, &f) == 0) {
		out->f0_hz = f.f0_hz;
		out->intensity_db = f.intensity_db;
		out->audio_known = true;
	}
	return 0;
}
