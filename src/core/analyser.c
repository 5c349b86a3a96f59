/* visemed — the analyser facade: sample history, frame clock, track and
 * queries.  Pitch and intensity are computed by src/pitch.c and
 * src/intensity.c on the same frame centres.
 *
 * Chunk invariance: a frame is computed from the samples of its windows only,
 * at the moment all of them are present, so how the stream was cut into
 * pushes cannot change any value.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "history.h"
#include "intensity.h"
#include "pitch.h"
#include "visemed/analyser.h"

/* Samples copied into the history between two rounds of analysis. */
#define PIECE 1024

/* A finished frame as kept: only what cannot be recomputed.  Its time is
 * vm_analyser_frame_time_s() of its index and it is voiced when f0_hz > 0,
 * so the ring holds 8 bytes a frame instead of vm_track_frame's 24 (10 s of
 * history: 20 kB a session instead of 60). */
struct kept_frame {
	float f0_hz;
	float intensity_db;
};

struct vm_analyser {
	struct vm_analyser_config cfg;
	double hop;        /* samples per frame (may be fractional) */
	int64_t preroll;   /* zero samples before the first real one */
	struct vm_history in;
	struct vm_pitch *pitch;
	struct vm_intensity *intensity;

	uint64_t samples;  /* real samples pushed */
	int64_t next;      /* next frame to analyse */
	int64_t limit;     /* frames that exist (set by finish) */
	bool finished;

	/* track of finished frames: ring of `cap` frames */
	struct kept_frame *track;
	int64_t cap;
	int64_t ready;     /* frames finished */

	struct vm_pitch_result *pending; /* lag + 1 */
};

void vm_analyser_config_init(struct vm_analyser_config *c, double sample_rate_hz)
{
	*c = (struct vm_analyser_config){
		.sample_rate_hz = sample_rate_hz,
		.time_step_s = 0.01,
		.f0_min_hz = 75.0,
		.f0_max_hz = 600.0,
		.silence_threshold = 0.03,
		.voicing_threshold = 0.45,
		.octave_cost = 0.01,
		.octave_jump_cost = 0.35,
		.voiced_unvoiced_cost = 0.14,
		.path_lag_frames = 5,
		.history_s = 10.0,
		.peak_window_s = 10.0,
	};
}

int vm_analyser_config_check(const struct vm_analyser_config *c, char *why, size_t why_len)
{
	const char *w = NULL;
	if (!(c->sample_rate_hz >= 8000.0 && c->sample_rate_hz <= 48000.0))
		w = "sample rate must be between 8000 and 48000 Hz";
	else if (!(c->time_step_s >= 0.001 && c->time_step_s <= 0.05))
		w = "time step must be between 0.001 and 0.05 s";
	else if (!(c->f0_min_hz >= 20.0 && c->f0_min_hz < c->f0_max_hz))
		w = "pitch floor must be at least 20 Hz and below the ceiling";
	else if (!(c->f0_max_hz <= 0.25 * c->sample_rate_hz && c->f0_max_hz <= 2000.0))
		w = "pitch ceiling must be at most 2000 Hz and a quarter of the sample rate";
	else if (!(c->voicing_threshold > 0.0 && c->voicing_threshold < 1.0))
		w = "voicing threshold must lie between 0 and 1";
	else if (!(c->silence_threshold >= 0.0 && c->silence_threshold < 1.0))
		w = "silence threshold must lie between 0 and 1";
	else if (!(c->octave_cost >= 0.0 && c->octave_jump_cost >= 0.0 &&
		   c->voiced_unvoiced_cost >= 0.0))
		w = "path-finder costs must not be negative";
	else if (c->path_lag_frames < 0 || c->path_lag_frames > 100)
		w = "path lag must be between 0 and 100 frames";
	else if (!(c->history_s >= 0.1 && c->history_s <= 3600.0))
		w = "history must be between 0.1 and 3600 s";
	else if (!(c->peak_window_s >= 0.01 && c->peak_window_s <= 3600.0))
		w = "peak window must be between 0.01 and 3600 s";
	if (!w)
		return 0;
	if (why && why_len)
		snprintf(why, why_len, "%s", w);
	return -EINVAL;
}

int vm_analyser_new(const struct vm_analyser_config *config, struct vm_analyser **out)
{
	if (vm_analyser_config_check(config, NULL, 0) < 0)
		return -EINVAL;
	struct vm_analyser *a = calloc(1, sizeof *a);
	if (!a)
		return -ENOMEM;
	a->cfg = *config;
	a->hop = config->sample_rate_hz * config->time_step_s;
	a->pitch = vm_pitch_new(config);
	a->intensity = vm_intensity_new(config->sample_rate_hz, config->f0_min_hz);
	if (!a->pitch || !a->intensity)
		goto fail;

	int64_t before = vm_pitch_reach_before(a->pitch);
	int64_t ih = vm_intensity_half_window(a->intensity);
	if (ih > before)
		before = ih;
	int64_t D = vm_pitch_decimation(a->pitch);
	a->preroll = (before + D) / D * D;
	int64_t after = vm_pitch_reach_after(a->pitch);
	if (ih > after)
		after = ih;
	/* The oldest sample still read lies at most before + after behind
	 * the newest (the next frame waits for its window's end), and a
	 * round of analysis follows each PIECE written: that, with a piece
	 * and two hops to spare. */
	size_t cap = vm_pow2_ceil((size_t)(a->preroll + after + 2 * PIECE + 2 * (int64_t)a->hop));
	a->in.buf = calloc(cap, sizeof(float));
	a->in.mask = cap - 1;

	/* History frames, plus the newest ones the path finder still holds. */
	a->cap = (int64_t)ceil(config->history_s / config->time_step_s) +
		 config->path_lag_frames + 2;
	a->track = calloc((size_t)a->cap, sizeof *a->track);
	a->pending = calloc((size_t)vm_pitch_lag(a->pitch) + 1, sizeof *a->pending);
	if (!a->in.buf || !a->track || !a->pending)
		goto fail;
	vm_analyser_reset(a);
	*out = a;
	return 0;
fail:
	vm_analyser_free(a);
	return -ENOMEM;
}

void vm_analyser_free(struct vm_analyser *a)
{
	if (!a)
		return;
	vm_pitch_free(a->pitch);
	vm_intensity_free(a->intensity);
	free(a->in.buf);
	free(a->track);
	free(a->pending);
	free(a);
}

void vm_analyser_reset(struct vm_analyser *a)
{
	memset(a->in.buf, 0, (a->in.mask + 1) * sizeof(float));
	a->in.n = a->preroll; /* the pre-roll reads as silence */
	vm_pitch_reset(a->pitch);
	vm_pitch_feed(a->pitch, &a->in);
	a->samples = 0;
	a->next = 0;
	a->limit = INT64_MAX;
	a->finished = false;
	a->ready = 0;
}

double vm_analyser_time_step_s(const struct vm_analyser *a)
{
	return a->cfg.time_step_s;
}

double vm_analyser_frame_time_s(const struct vm_analyser *a, size_t n)
{
	return ((double)n + 0.5) * a->cfg.time_step_s;
}

/* Input sample (absolute, pre-roll included) nearest to frame n's centre. */
static int64_t centre_of(const struct vm_analyser *a, int64_t n)
{
	return a->preroll + (int64_t)floor(((double)n + 0.5) * a->hop + 0.5);
}

static void store_pitch(struct vm_analyser *a, const struct vm_pitch_result *r)
{
	a->track[r->frame % a->cap].f0_hz = r->f0_hz;
	a->ready = r->frame + 1;
}

/* Analyses every frame whose windows are complete.  [RT] */
static void advance(struct vm_analyser *a)
{
	/* Ask for the next frame's scattered state before decimating, which
	 * takes long enough to hide the cache misses. */
	if (a->next < a->limit) {
		vm_pitch_prefetch(a->pitch);
		__builtin_prefetch(a->intensity, 0, 3);
		__builtin_prefetch(&a->track[a->next % a->cap], 1, 3);
	}
	vm_pitch_feed(a->pitch, &a->in);
	int64_t ih = vm_intensity_half_window(a->intensity);
	while (a->next < a->limit) {
		int64_t c = centre_of(a, a->next);
		if (c + ih >= a->in.n || !vm_pitch_can_analyse(a->pitch, c))
			break;
		struct kept_frame *t = &a->track[a->next % a->cap];
		t->intensity_db = vm_intensity_frame(a->intensity, &a->in, c);
		t->f0_hz = 0.0f; /* unvoiced unless the path finder says otherwise */
		struct vm_pitch_result r;
		if (vm_pitch_analyse(a->pitch, c, &r))
			store_pitch(a, &r);
		a->next++;
	}
}

/* Appends 16-bit samples to the history, converted to float full scale = 1
 * (the same values as vm_history_write_s16()), eight at a time so that gcc
 * vectorises the conversion.  [RT] */
static void write_s16(struct vm_history *h, const int16_t *restrict x, size_t count)
{
	const size_t cap = h->mask + 1;
	while (count > 0) {
		size_t at = (size_t)h->n & h->mask;
		size_t k = count < cap - at ? count : cap - at;
		float *restrict d = h->buf + at;
		size_t i = 0;
		for (; i + 8 <= k; i += 8)
#pragma GCC unroll 8
			for (int l = 0; l < 8; l++)
				d[i + l] = (float)x[i + l] * (1.0f / 32768.0f);
		for (; i < k; i++)
			d[i] = (float)x[i] * (1.0f / 32768.0f);
		h->n += (int64_t)k;
		x += k;
		count -= k;
	}
}

/* The silence vm_analyser_finish() pushes after the audio, shared by all. */
static const float zeros[PIECE];

static void push_piece(struct vm_analyser *a, const float *x, size_t n)
{
	vm_history_write(&a->in, x, n);
	advance(a);
}

int vm_analyser_push_f32(struct vm_analyser *a, const float *x, size_t n)
{
	if (a->finished)
		return -EPIPE;
	a->samples += n;
	while (n > 0) {
		size_t k = n < PIECE ? n : PIECE;
		push_piece(a, x, k);
		x += k;
		n -= k;
	}
	return 0;
}

int vm_analyser_push_s16(struct vm_analyser *a, const int16_t *x, size_t n)
{
	if (a->finished)
		return -EPIPE;
	a->samples += n;
	while (n > 0) {
		size_t k = n < PIECE ? n : PIECE;
		write_s16(&a->in, x, k); /* converted straight into the ring */
		advance(a);
		x += k;
		n -= k;
	}
	return 0;
}

void vm_analyser_finish(struct vm_analyser *a)
{
	if (a->finished)
		return;
	a->finished = true;
	/* Frames whose centre lies inside the audio. */
	double n = (double)a->samples / a->hop - 0.5;
	a->limit = n > 0.0 ? (int64_t)ceil(n) : 0;
	while (a->next < a->limit)
		push_piece(a, zeros, PIECE);
	int k = vm_pitch_finish(a->pitch, a->pending);
	for (int i = 0; i < k; i++)
		store_pitch(a, &a->pending[i]);
}

size_t vm_analyser_frames_ready(const struct vm_analyser *a)
{
	return (size_t)a->ready;
}

static int64_t oldest_kept(const struct vm_analyser *a)
{
	/* The newest `cap - lag - 1` finished frames are safe: the slots
	 * above `ready` may already hold frames still being decided. */
	int64_t keep = a->cap - vm_pitch_lag(a->pitch) - 1;
	int64_t o = a->ready - keep;
	return o > 0 ? o : 0;
}

int vm_analyser_frame(const struct vm_analyser *a, size_t index, struct vm_track_frame *out)
{
	int64_t i = (int64_t)index;
	if (i >= a->ready || i < oldest_kept(a))
		return -ERANGE;
	const struct kept_frame *t = &a->track[i % a->cap];
	*out = (struct vm_track_frame){
		.time_s = vm_analyser_frame_time_s(a, index),
		.f0_hz = t->f0_hz,
		.intensity_db = t->intensity_db,
		.voiced = t->f0_hz > 0.0f,
	};
	return 0;
}

double vm_analyser_latency_s(const struct vm_analyser *a)
{
	int64_t after = vm_pitch_reach_after(a->pitch);
	int64_t ih = vm_intensity_half_window(a->intensity);
	if (ih > after)
		after = ih;
	return (double)after / a->cfg.sample_rate_hz +
	       vm_pitch_lag(a->pitch) * a->cfg.time_step_s;
}

/* Frames whose centre lies in [t0, t1), clipped to what is kept. */
static void frame_range(const struct vm_analyser *a, double t0, double t1, int64_t *lo,
			int64_t *hi)
{
	double dt = a->cfg.time_step_s;
	double l = ceil(t0 / dt - 0.5), h = ceil(t1 / dt - 0.5);
	int64_t o = oldest_kept(a);
	*lo = l < (double)o ? o : (int64_t)l;
	*hi = h > (double)a->ready ? a->ready : (int64_t)h;
}

void vm_analyser_interval(const struct vm_analyser *a, double t0_s, double t1_s,
			  struct vm_interval_stats *out)
{
	int64_t lo, hi;
	frame_range(a, t0_s, t1_s, &lo, &hi);
	double f0 = 0.0, energy = 0.0;
	size_t nf = 0, nv = 0;
	for (int64_t i = lo; i < hi; i++) {
		const struct kept_frame *t = &a->track[i % a->cap];
		nf++;
		energy += t->intensity_db <= -300.0f ? 0.0 : pow(10.0, t->intensity_db / 10.0);
		if (t->f0_hz > 0.0f) {
			nv++;
			f0 += t->f0_hz;
		}
	}
	out->n_frames = nf;
	out->n_voiced = nv;
	out->f0_mean_hz = nv ? f0 / (double)nv : 0.0;
	out->intensity_db = nf && energy > 0.0 ? 10.0 * log10(energy / (double)nf) : -300.0;
}
