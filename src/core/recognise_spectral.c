/* The spectral recogniser: the viseme class of every 10 ms of audio from a
 * small neural network over MFCC frames, as runs of phonemes (one ARPAbet
 * phone per class).  The weights and the front end's settings are
 * config/spectral.json, made by scripts/train-spectral.py, whose docstring
 * is the specification this file follows step for step (so that what the
 * network was trained on is what it is given here).
 *
 * Streaming.  Samples are pre-emphasised and framed as they come; frame k
 * (window at k * hop) is made once its window is complete, normalised by
 * the running cepstral mean of frames 0 .. k, and classified once frame
 * k + context exists; its class is decided once frame k + smooth has been
 * classified (the probabilities are averaged over 2 * smooth + 1 frames).
 * A run of one class ends when the class changes; a run shorter than
 * min_segment_s joins the phoneme before, so a phoneme is final when the
 * next run has lasted min_segment_s.  Every step is a function of the
 * samples alone, never of how they were cut into pushes.  At the end the
 * missing right context repeats the last frame, as in training.
 *
 * Latency: (context + smooth) frames of look-ahead, half a window, and the
 * 30 ms a run needs: a phoneme is final about 80 ms after its end.
 *
 * Memory: everything is allocated by make; pushing allocates only when more
 * final phonemes wait untaken than the queue holds (its owner takes them
 * after every push).  Cost: one 25 ms FFT and 12k multiply-adds per 10 ms.
 */
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "fft.h"
#include "recognise_backend.h"

extern const char vm_spectral_json[]; /* config/spectral.json, embedded */

#define MAX_CEP 32
#define MAX_CTX 8
#define MAX_SMOOTH 8
#define MAX_CLASSES 32
#define CEP_RING (2 * MAX_CTX + 2)
#define PROB_RING (2 * MAX_SMOOTH + 2)
#define QUEUE0 64
/* A frame this quiet (its window's mean square, dB full scale) is the rest
 * class whatever the network says: a microphone's noise floor or a faint
 * hiss, which alone would look like a sibilant to it; speech at a sane
 * level is 20-40 dB above. */
#define GATE_DB (-55.0)
#define PIECE_S 0.05 /* a long run is final in pieces at least this long
		      * (above the model's deletion of short consonants,
		      * 20-40 ms) */

/* ---- the weights, parsed once per process ---- */

struct spectral_model {
	double hop_s, win_s, preemph, low_hz, high_hz, cmn_frames, min_segment_s;
	int n_mel, n_cep, ctx, smooth, n_in, n_hid, n_out;
	float *prior, *mean, *std, *w1, *b1, *w2, *b2;
	char classes[MAX_CLASSES][8];
};

static struct spectral_model model;
static int model_err;
static char model_why[160];
static pthread_once_t model_once = PTHREAD_ONCE_INIT;

static int floats(const cJSON *root, const char *key, int n, float **out)
{
	const cJSON *a = cJSON_GetObjectItemCaseSensitive(root, key);
	if (!cJSON_IsArray(a) || cJSON_GetArraySize(a) != n)
		return -1;
	float *v = malloc((size_t)n * sizeof *v);
	if (!v)
		return -1;
	int i = 0;
	const cJSON *x;
	cJSON_ArrayForEach(x, a)
	{
		if (!cJSON_IsNumber(x)) {
			free(v);
			return -1;
		}
		v[i++] = (float)x->valuedouble;
	}
	*out = v;
	return 0;
}

static double number(const cJSON *o, const char *key, double lo, double hi, bool *ok)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(o, key);
	if (!cJSON_IsNumber(j) || !(j->valuedouble >= lo && j->valuedouble <= hi)) {
		*ok = false;
		return 0;
	}
	return j->valuedouble;
}

static void load_model(void)
{
	struct spectral_model *m = &model;
	cJSON *root = cJSON_Parse(vm_spectral_json);
	const cJSON *fe = cJSON_GetObjectItemCaseSensitive(root, "front_end");
	const cJSON *de = cJSON_GetObjectItemCaseSensitive(root, "decisions");
	const cJSON *cl = cJSON_GetObjectItemCaseSensitive(root, "classes");
	bool ok = root && fe && de && cJSON_IsArray(cl);
	if (ok) {
		m->hop_s = number(fe, "hop_s", 0.001, 0.1, &ok);
		m->win_s = number(fe, "window_s", 0.005, 0.2, &ok);
		m->preemph = number(fe, "preemphasis", 0, 1, &ok);
		m->n_mel = (int)number(fe, "mel_filters", 2, 128, &ok);
		m->low_hz = number(fe, "low_hz", 0, 20000, &ok);
		m->high_hz = number(fe, "high_hz", 100, 24000, &ok);
		m->n_cep = (int)number(fe, "cepstra", 1, MAX_CEP, &ok);
		m->ctx = (int)number(fe, "context", 0, MAX_CTX, &ok);
		m->cmn_frames = number(fe, "cmn_prior_frames", 0, 1e6, &ok);
		m->smooth = (int)number(de, "smooth_frames", 0, MAX_SMOOTH, &ok);
		m->min_segment_s = number(de, "min_segment_s", 0, 1, &ok);
		m->n_hid = (int)number(root, "hidden", 1, 4096, &ok);
		m->n_out = cJSON_GetArraySize(cl);
		ok = ok && m->n_out >= 2 && m->n_out <= MAX_CLASSES && m->n_cep <= m->n_mel;
	}
	if (ok) {
		m->n_in = (2 * m->ctx + 2) * m->n_cep;
		int i = 0;
		const cJSON *c;
		cJSON_ArrayForEach(c, cl)
		{
			ok = ok && cJSON_IsString(c) && strlen(c->valuestring) < sizeof m->classes[0];
			if (ok)
				snprintf(m->classes[i++], sizeof m->classes[0], "%s", c->valuestring);
		}
		ok = ok && !floats(root, "cmn_prior", m->n_cep, &m->prior) &&
		     !floats(root, "mean", m->n_in, &m->mean) &&
		     !floats(root, "std", m->n_in, &m->std) &&
		     !floats(root, "w1", m->n_in * m->n_hid, &m->w1) &&
		     !floats(root, "b1", m->n_hid, &m->b1) &&
		     !floats(root, "w2", m->n_hid * m->n_out, &m->w2) &&
		     !floats(root, "b2", m->n_out, &m->b2);
	}
	cJSON_Delete(root);
	if (!ok) {
		model_err = -EINVAL;
		snprintf(model_why, sizeof model_why,
			 "the spectral recogniser's weights (config/spectral.json, built in) do not "
			 "read: run scripts/train-spectral.py again");
	}
}

/* ---- one stream ---- */

struct spectral {
	const struct spectral_model *m;
	double rate;
	int hop, win, nfft, bins;
	struct vm_fft *fft;
	float *frame;               /* nfft, from vm_fft_array_alloc */
	struct vm_fft_cpx *spec;    /* bins */
	float *window, *bank, *dct; /* win; n_mel x bins; n_cep x n_mel */
	float *power, *logmel;      /* bins; n_mel */
	float *x;                   /* pre-emphasised samples of the next frames */
	float *raw;                 /* the same samples as they came (the gate's) */
	int x_n;
	float last_in;              /* the sample before x's first, for pre-emphasis */
	uint64_t pushed;
	bool finished;

	/* frames: made, classified, decided */
	int64_t made, classified, decided;
	double cep_sum[MAX_CEP];
	float cep[CEP_RING][MAX_CEP];   /* normalised cepstra by frame % CEP_RING */
	bool quiet[CEP_RING];           /* the frame is below GATE_DB */
	float prob[PROB_RING][MAX_CLASSES];
	float *in, *hid;                /* n_in, n_hid */

	/* runs and the phoneme not yet final */
	bool have_run, have_out;
	int run_class, out_class;
	double run_s, run_e, out_s, out_e;

	struct vm_recognised *q;
	size_t q_head, q_n, q_cap;
};

static double mel(double f)
{
	return 2595.0 * log10(1.0 + f / 700.0);
}

static double mel_inv(double m)
{
	return 700.0 * (pow(10.0, m / 2595.0) - 1.0);
}

static void sp_destroy(void *impl)
{
	struct spectral *r = impl;
	if (!r)
		return;
	vm_fft_free(r->fft);
	vm_fft_array_free(r->frame);
	vm_fft_array_free(r->spec);
	free(r->window);
	free(r->bank);
	free(r->dct);
	free(r->power);
	free(r->logmel);
	free(r->x);
	free(r->raw);
	free(r->in);
	free(r->hid);
	free(r->q);
	free(r);
}

static void clear_stream(struct spectral *r)
{
	r->x_n = 0;
	r->last_in = 0;
	r->pushed = 0;
	r->finished = false;
	r->made = r->classified = r->decided = 0;
	memset(r->cep_sum, 0, sizeof r->cep_sum);
	r->have_run = r->have_out = false;
	r->q_head = r->q_n = 0;
}

static int sp_make(const struct vm_recogniser_config *c, void **out, char *why, size_t why_len)
{
	pthread_once(&model_once, load_model);
	if (model_err) {
		if (why && why_len)
			snprintf(why, why_len, "%s", model_why);
		return model_err;
	}
	const struct spectral_model *m = &model;
	struct spectral *r = calloc(1, sizeof *r);
	if (!r)
		return -ENOMEM;
	r->m = m;
	r->rate = c->sample_rate_hz;
	r->hop = (int)lround(r->rate * m->hop_s);
	r->win = (int)lround(r->rate * m->win_s);
	for (r->nfft = 2; r->nfft < r->win; r->nfft *= 2)
		;
	r->bins = r->nfft / 2 + 1;
	int e = vm_fft_new(r->nfft, &r->fft);
	r->frame = vm_fft_array_alloc((size_t)r->nfft * sizeof *r->frame);
	r->spec = vm_fft_array_alloc((size_t)r->bins * sizeof *r->spec);
	r->window = malloc((size_t)r->win * sizeof *r->window);
	r->bank = calloc((size_t)m->n_mel * (size_t)r->bins, sizeof *r->bank);
	r->dct = malloc((size_t)m->n_cep * (size_t)m->n_mel * sizeof *r->dct);
	r->power = malloc((size_t)r->bins * sizeof *r->power);
	r->logmel = malloc((size_t)m->n_mel * sizeof *r->logmel);
	r->x = malloc((size_t)(r->win + r->hop) * sizeof *r->x);
	r->raw = malloc((size_t)(r->win + r->hop) * sizeof *r->raw);
	r->in = malloc((size_t)m->n_in * sizeof *r->in);
	r->hid = malloc((size_t)m->n_hid * sizeof *r->hid);
	r->q_cap = QUEUE0;
	r->q = malloc(r->q_cap * sizeof *r->q);
	if (e < 0 || !r->frame || !r->spec || !r->window || !r->bank || !r->dct || !r->power ||
	    !r->logmel || !r->x || !r->raw ||
	    !r->in || !r->hid || !r->q) {
		sp_destroy(r);
		return -ENOMEM;
	}
	for (int i = 0; i < r->win; i++) /* numpy's hamming() */
		r->window[i] = (float)(0.54 - 0.46 * cos(2.0 * M_PI * i / (r->win - 1)));
	double lo = mel(m->low_hz), hi = mel(m->high_hz);
	for (int f = 0; f < m->n_mel; f++) {
		double a = mel_inv(lo + (hi - lo) * f / (m->n_mel + 1));
		double b = mel_inv(lo + (hi - lo) * (f + 1) / (m->n_mel + 1));
		double d = mel_inv(lo + (hi - lo) * (f + 2) / (m->n_mel + 1));
		for (int k = 0; k < r->bins; k++) {
			double hz = k * r->rate / r->nfft;
			double w = fmin((hz - a) / (b - a), (d - hz) / (d - b));
			r->bank[f * r->bins + k] = w > 0 ? (float)w : 0.0f;
		}
	}
	for (int k = 0; k < m->n_cep; k++)
		for (int i = 0; i < m->n_mel; i++)
			r->dct[k * m->n_mel + i] = (float)cos(M_PI * k * (i + 0.5) / m->n_mel);
	clear_stream(r);
	*out = r;
	return 0;
}

static int sp_reset(void *impl)
{
	struct spectral *r = impl;
	if (!r)
		return -EINVAL;
	clear_stream(r);
	return 0;
}

/* The cepstra of the window at x[0 .. win): normalised into frame r->made. */
static void make_frame(struct spectral *r)
{
	const struct spectral_model *m = r->m;
	double energy = 0;
	for (int i = 0; i < r->win; i++) {
		energy += (double)r->raw[i] * r->raw[i];
		r->frame[i] = r->x[i] * r->window[i];
	}
	r->quiet[r->made % CEP_RING] = 10.0 * log10(energy / r->win + 1e-30) < GATE_DB;
	for (int i = r->win; i < r->nfft; i++)
		r->frame[i] = 0.0f;
	vm_fft_forward(r->fft, r->frame, r->spec);
	float *power = r->power, *logmel = r->logmel;
	for (int k = 0; k < r->bins; k++)
		power[k] = r->spec[k].re * r->spec[k].re + r->spec[k].im * r->spec[k].im;
	for (int f = 0; f < m->n_mel; f++) {
		double e = 0;
		const float *w = r->bank + f * r->bins;
		for (int k = 0; k < r->bins; k++)
			e += (double)w[k] * power[k];
		logmel[f] = (float)log(e + 1e-10);
	}
	float *out = r->cep[r->made % CEP_RING];
	double n = (double)(r->made + 1);
	for (int k = 0; k < m->n_cep; k++) {
		double c = 0;
		for (int i = 0; i < m->n_mel; i++)
			c += (double)r->dct[k * m->n_mel + i] * logmel[i];
		r->cep_sum[k] += c;
		double mean = (r->cep_sum[k] + m->cmn_frames * m->prior[k]) / (n + m->cmn_frames);
		out[k] = (float)(c - mean);
	}
	r->made++;
}

/* The normalised cepstra of frame j, the stream's edges repeated. */
static const float *cep_at(const struct spectral *r, int64_t j)
{
	if (j < 0)
		j = 0;
	if (j > r->made - 1)
		j = r->made - 1;
	return r->cep[j % CEP_RING];
}

/* The class probabilities of frame r->classified. */
static void classify(struct spectral *r)
{
	const struct spectral_model *m = r->m;
	int64_t k = r->classified;
	float *in = r->in;
	int n = 0;
	for (int d = -m->ctx; d <= m->ctx; d++) {
		const float *c = cep_at(r, k + d);
		for (int i = 0; i < m->n_cep; i++)
			in[n++] = c[i];
	}
	const float *next = cep_at(r, k + 1), *prev = cep_at(r, k - 1);
	for (int i = 0; i < m->n_cep; i++)
		in[n++] = (next[i] - prev[i]) / 2.0f;
	for (int i = 0; i < m->n_in; i++)
		in[i] = (in[i] - m->mean[i]) / m->std[i];
	for (int h = 0; h < m->n_hid; h++)
		r->hid[h] = m->b1[h];
	for (int i = 0; i < m->n_in; i++) {
		const float *w = m->w1 + (size_t)i * m->n_hid;
		for (int h = 0; h < m->n_hid; h++)
			r->hid[h] += in[i] * w[h];
	}
	float z[MAX_CLASSES], top = -INFINITY;
	for (int o = 0; o < m->n_out; o++)
		z[o] = m->b2[o];
	for (int h = 0; h < m->n_hid; h++) {
		float a = r->hid[h] > 0 ? r->hid[h] : 0.0f;
		const float *w = m->w2 + (size_t)h * m->n_out;
		for (int o = 0; o < m->n_out; o++)
			z[o] += a * w[o];
	}
	for (int o = 0; o < m->n_out; o++)
		top = z[o] > top ? z[o] : top;
	float *p = r->prob[k % PROB_RING], sum = 0;
	for (int o = 0; o < m->n_out; o++)
		sum += p[o] = expf(z[o] - top);
	for (int o = 0; o < m->n_out; o++)
		p[o] = r->quiet[k % CEP_RING] ? (o == 0) : p[o] / sum;
	r->classified++;
}

static int queue(struct spectral *r, int cls, double s, double e)
{
	if (r->q_head == r->q_n)
		r->q_head = r->q_n = 0;
	if (r->q_n == r->q_cap) {
		if (r->q_head > 0) {
			memmove(r->q, r->q + r->q_head, (r->q_n - r->q_head) * sizeof *r->q);
			r->q_n -= r->q_head;
			r->q_head = 0;
		} else {
			struct vm_recognised *q = realloc(r->q, 2 * r->q_cap * sizeof *q);
			if (!q)
				return -ENOMEM;
			r->q = q;
			r->q_cap *= 2;
		}
	}
	struct vm_recognised *v = &r->q[r->q_n++];
	memset(v, 0, sizeof *v);
	snprintf(v->symbol, sizeof v->symbol, "%s", r->m->classes[cls]);
	v->start_s = s;
	v->end_s = e;
	v->known_s = (double)r->pushed / r->rate;
	return 0;
}

/* A run is over: it joins the phoneme before (too short, or the same
 * class), or it is the phoneme not yet final. */
static void end_run(struct spectral *r)
{
	if (!r->have_run)
		return;
	r->have_run = false;
	if (r->have_out && (r->run_e - r->run_s < r->m->min_segment_s ||
			    r->run_class == r->out_class)) {
		r->out_e = r->run_e;
		return;
	}
	r->have_out = true;
	r->out_class = r->run_class;
	r->out_s = r->run_s;
	r->out_e = r->run_e;
}

/* A run that has lasted min_segment_s will not join the phoneme before:
 * that one is final.  Its class known, a long run is final as it goes, in
 * pieces of PIECE_S or more up to min_segment_s behind its decided end, so
 * that a frame sees a long vowel from its start, not once it has ended;
 * and so is the phoneme before while short runs make it longer. */
static int settle(struct spectral *r)
{
	double keep = r->m->min_segment_s;
	int e = 0;
	if (r->have_out && r->out_e - r->out_s >= PIECE_S + keep) {
		e = queue(r, r->out_class, r->out_s, r->out_e - keep);
		r->out_s = r->out_e - keep;
	}
	if (e || !r->have_run || r->run_e - r->run_s < keep)
		return e;
	if (r->have_out) {
		r->have_out = false;
		e = queue(r, r->out_class, r->out_s, r->run_s);
	}
	if (!e && r->run_e - r->run_s >= PIECE_S + keep) {
		e = queue(r, r->run_class, r->run_s, r->run_e - keep);
		r->run_s = r->run_e - keep;
	}
	return e;
}

/* Frame r->decided's class, from the probabilities around it. */
static int decide(struct spectral *r)
{
	const struct spectral_model *m = r->m;
	int64_t k = r->decided;
	float avg[MAX_CLASSES] = {0};
	for (int d = -m->smooth; d <= m->smooth; d++) {
		int64_t j = k + d;
		if (j < 0)
			j = 0;
		if (j > r->classified - 1)
			j = r->classified - 1;
		const float *p = r->prob[j % PROB_RING];
		for (int o = 0; o < m->n_out; o++)
			avg[o] += p[o];
	}
	int best = 0;
	for (int o = 1; o < m->n_out; o++)
		if (avg[o] > avg[best])
			best = o;
	/* frame k stands for hop_s around its window's centre */
	double centre = ((double)k * r->hop + r->win / 2.0) / r->rate, half = r->hop / 2.0 / r->rate;
	if (r->have_run && best == r->run_class) {
		r->run_e = centre + half;
	} else {
		double s = r->have_run ? r->run_e : 0.0; /* the first from the start */
		end_run(r);
		r->have_run = true;
		r->run_class = best;
		r->run_s = s;
		r->run_e = centre + half;
	}
	r->decided++;
	return settle(r);
}

/* Classifies and decides what the frames made so far allow, one frame at
 * a time (the rings hold a few frames: called after every frame made). */
static int advance(struct spectral *r)
{
	const struct spectral_model *m = r->m;
	for (;;) {
		while (r->decided < r->classified &&
		       (r->finished || r->decided + m->smooth < r->classified)) {
			int e = decide(r);
			if (e < 0)
				return e;
		}
		if (!(r->classified < r->made && (r->finished || r->classified + m->ctx < r->made)))
			return 0;
		classify(r);
	}
}

static int sp_push(void *impl, const float *f, const int16_t *s, size_t n)
{
	struct spectral *r = impl;
	int cap = r->win + r->hop;
	for (size_t i = 0; i < n;) {
		while (i < n && r->x_n < cap) {
			float v = f ? f[i] : (float)s[i] / 32768.0f;
			if (!isfinite(v)) /* NaN and infinities are silence */
				v = 0.0f;
			r->raw[r->x_n] = v;
			r->x[r->x_n++] = r->pushed == 0 ? v : v - (float)r->m->preemph * r->last_in;
			r->last_in = v;
			r->pushed++;
			i++;
			if (r->x_n >= r->win)
				break;
		}
		while (r->x_n >= r->win) {
			make_frame(r);
			r->x_n -= r->hop;
			memmove(r->x, r->x + r->hop, (size_t)r->x_n * sizeof *r->x);
			memmove(r->raw, r->raw + r->hop, (size_t)r->x_n * sizeof *r->raw);
			int e = advance(r);
			if (e < 0)
				return e;
		}
	}
	return 0;
}

static int sp_finish(void *impl)
{
	struct spectral *r = impl;
	r->finished = true; /* advance() takes the frames without right context */
	int e = advance(r);
	end_run(r);
	double end = (double)r->pushed / r->rate;
	if (!e && r->have_out) {
		e = queue(r, r->out_class, r->out_s, end > r->out_s ? end : r->out_e);
		r->have_out = false;
	} else if (!e && r->decided == 0 && end > 0) {
		e = queue(r, 0, 0.0, end); /* shorter than a window: the rest class */
	}
	return e;
}

static int sp_next(void *impl, struct vm_recognised *out)
{
	struct spectral *r = impl;
	if (!r || r->q_head == r->q_n)
		return 0;
	*out = r->q[r->q_head++];
	return 1;
}

static double sp_delay_s(const void *impl)
{
	const struct spectral *r = impl;
	if (!r)
		return 0.0;
	const struct spectral_model *m = r->m;
	/* A phoneme (or a piece) ends less than min_segment_s and a hop before
	 * the end of the frame that makes it final, which is decided once the
	 * audio reaches (ctx + smooth) hops and half a window past its centre,
	 * half a hop before its end. */
	double hop = r->hop / r->rate;
	return m->min_segment_s + (m->ctx + m->smooth + 0.5) * hop + r->win / 2.0 / r->rate;
}

const struct vm_recogniser_ops vm_recogniser_spectral_ops = {
	.name = "spectral",
	.make = sp_make,
	.destroy = sp_destroy,
	.reset = sp_reset,
	.push = sp_push,
	.finish = sp_finish,
	.next = sp_next,
	.delay_s = sp_delay_s,
};
