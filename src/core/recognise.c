/* visemed — the recogniser's settings and its back ends behind one
 * interface (recognise.h, recognise_backend.h). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "recognise_backend.h"

#define MAX_DELAY_S 30.0

struct vm_recogniser {
	const struct vm_recogniser_ops *ops;
	void *impl;
	bool finished; /* vm_recogniser_finish() was called */
	int err;       /* a failure sticks until a reset */
};

void vm_recogniser_config_init(struct vm_recogniser_config *c, double sample_rate_hz)
{
	if (!c)
		return;
	c->sample_rate_hz = sample_rate_hz;
	c->method = NULL;
	c->model_dir = NULL;
	c->phone_lm = NULL;
	/* allphone: 98 % of espeak-ng's phonemes are final unchanged (the
	 * same as when the utterance has ended) after 0.21 s at 16 kHz and
	 * 0.22 s at 8, 22.05 and 48 kHz; at 0.2 s 97.3-97.7 % (98 % within 10
	 * ms), at 0.15 s 90-92 % (bench/bench_recognise.c, 13 utterances, 5
	 * voices).  0.2 s is the most asked for; a pipeline asks for less
	 * (pipeline.c).  The spectral back end's delay is its own. */
	c->delay_s = 0.2;
}

static const struct vm_recogniser_ops *const backends[] = {
	&vm_recogniser_spectral_ops,
	&vm_recogniser_allphone_ops,
};

int vm_recogniser_new(const struct vm_recogniser_config *c, struct vm_recogniser **out,
		      char *why, size_t why_len)
{
	if (!c || !out) {
		if (why && why_len)
			snprintf(why, why_len, "no configuration or no place for the recogniser");
		return -EINVAL;
	}
	if (!(c->sample_rate_hz >= 8000 && c->sample_rate_hz <= 48000)) {
		if (why && why_len)
			snprintf(why, why_len, "sample rate %g Hz: the recogniser takes 8000 to "
					       "48000 Hz", c->sample_rate_hz);
		return -EINVAL;
	}
	if (!(c->delay_s >= 0 && c->delay_s <= MAX_DELAY_S)) {
		if (why && why_len)
			snprintf(why, why_len, "delay %g s: the recogniser takes 0 to %g s",
				 c->delay_s, MAX_DELAY_S);
		return -EINVAL;
	}
	const char *method = c->method ? c->method : "spectral";
	const struct vm_recogniser_ops *ops = NULL;
	for (size_t i = 0; i < sizeof backends / sizeof *backends; i++)
		if (!strcmp(backends[i]->name, method))
			ops = backends[i];
	if (!ops) {
		if (why && why_len)
			snprintf(why, why_len, "no recogniser '%.40s' (spectral, allphone)", method);
		return -EINVAL;
	}
	struct vm_recogniser *r = calloc(1, sizeof *r);
	if (!r)
		return -ENOMEM;
	r->ops = ops;
	int e = ops->make(c, &r->impl, why, why_len);
	if (e < 0) {
		free(r);
		return e;
	}
	*out = r;
	return 0;
}

void vm_recogniser_free(struct vm_recogniser *r)
{
	if (!r)
		return;
	r->ops->destroy(r->impl);
	free(r);
}

int vm_recogniser_reset(struct vm_recogniser *r)
{
	if (!r)
		return -EINVAL;
	r->finished = false;
	int e = r->ops->reset(r->impl);
	r->err = e < 0 ? e : 0;
	return e;
}

static int push(struct vm_recogniser *r, const float *f, const int16_t *s, size_t n)
{
	if (!r || (n && !f && !s))
		return -EINVAL;
	if (r->finished)
		return -EPIPE;
	if (r->err)
		return r->err;
	int e = r->ops->push(r->impl, f, s, n);
	if (e < 0)
		r->err = e;
	return e;
}

int vm_recogniser_push_f32(struct vm_recogniser *r, const float *x, size_t n)
{
	return push(r, x, NULL, n);
}

int vm_recogniser_push_s16(struct vm_recogniser *r, const int16_t *x, size_t n)
{
	return push(r, NULL, x, n);
}

int vm_recogniser_finish(struct vm_recogniser *r)
{
	if (!r)
		return -EINVAL;
	if (r->finished)
		return 0;
	if (r->err)
		return r->err;
	r->finished = true;
	int e = r->ops->finish(r->impl);
	if (e < 0)
		r->err = e;
	return e;
}

int vm_recogniser_next(struct vm_recogniser *r, struct vm_recognised *out)
{
	return r && out ? r->ops->next(r->impl, out) : 0;
}

double vm_recogniser_delay_s(const struct vm_recogniser *r)
{
	return r ? r->ops->delay_s(r->impl) : 0.0;
}
