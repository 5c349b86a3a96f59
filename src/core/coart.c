/* visemed — co-articulation envelopes and frame combination, paper §2.1.
 * The envelope shape, its plateau and the combination rules are ours: the
 * paper leaves them open (docs/MODEL.md, "Co-articulation"). */
#include <math.h>

#include "visemed/coart.h"

enum vm_coart_kind vm_coart_kind_of(enum vm_phone_class cls)
{
	if (cls == VM_PC_SILENCE)
		return VM_KIND_PAUSE;
	return vm_phone_class_is_vowel(cls) ? VM_KIND_VOWEL : VM_KIND_CONSONANT;
}

double vm_coart_influence(const struct vm_emotion *e, enum vm_coart_kind from,
			  enum vm_coart_kind to)
{
	if (from == VM_KIND_PAUSE || to == VM_KIND_PAUSE)
		return e->c_pause;
	return e->c[from][to];
}

double vm_coart_rate(const struct vm_emotion *e, double prev_dur_s, double dur_s)
{
	double d = prev_dur_s >= 0.0 ? 0.5 * (prev_dur_s + dur_s) : dur_s;
	double k = e->rate_ref_s > 0.0 ? d / e->rate_ref_s : 1.0;
	if (k > 1.0)
		k = 1.0;
	if (k < e->rate_min)
		k = e->rate_min;
	return k;
}

bool vm_coart_deleted(const struct vm_emotion *e, vm_phone p, double dur_s)
{
	return p >= 0 && p < VM_MAX_PHONES && e->deletable[p] && dur_s < e->delete_below_s;
}

void vm_coart_timing(const struct vm_emotion *e, double start_s, double end_s,
		     enum vm_coart_kind prev, enum vm_coart_kind self, enum vm_coart_kind next,
		     double rate, double max_lead_s, double max_fall_ramp_s, struct vm_instance *out)
{
	double lead = vm_coart_influence(e, prev, self) * e->onset_s * rate;
	double tail = vm_coart_influence(e, self, next) * e->offset_s * rate;
	if (lead > max_lead_s)
		lead = max_lead_s;
	if (lead < 0.0)
		lead = 0.0;
	if (tail < 0.0)
		tail = 0.0;
	double half = 0.5 * (end_s - start_s);
	double rise = e->ramp_s < half ? e->ramp_s : half;
	double fall = rise < max_fall_ramp_s ? rise : max_fall_ramp_s;
	out->start_s = start_s;
	out->end_s = end_s;
	out->rise_from_s = start_s - lead;
	out->rise_to_s = start_s + rise;
	out->fall_from_s = end_s - fall;
	out->fall_to_s = end_s + tail;
}

static double smoothstep(double u)
{
	return u * u * (3.0 - 2.0 * u);
}

double vm_coart_envelope(const struct vm_instance *in, double t)
{
	if (t <= in->rise_from_s || t >= in->fall_to_s)
		return 0.0;
	if (t < in->rise_to_s)
		return smoothstep((t - in->rise_from_s) / (in->rise_to_s - in->rise_from_s));
	if (t <= in->fall_from_s)
		return 1.0;
	return smoothstep((in->fall_to_s - t) / (in->fall_to_s - in->fall_from_s));
}

void vm_coart_frame_begin(const struct vm_model *m, double *acc)
{
	for (int v = 0; v < m->n_visemes; v++)
		acc[v] = 1.0;
}

void vm_coart_frame_add(double *acc, int viseme, double w)
{
	if (w <= 0.0)
		return;
	acc[viseme] *= 1.0 - (w > 1.0 ? 1.0 : w);
}

void vm_coart_frame_end(const struct vm_model *m, double *acc, float *weights)
{
	double keep = 1.0; /* prod over dominant visemes of (1 - w) */
	for (int v = 0; v < m->n_visemes; v++)
		if (m->visemes[v].dominant && v != m->rest)
			keep *= acc[v];
	double rest = 1.0;
	for (int v = 0; v < m->n_visemes; v++) {
		if (v == m->rest)
			continue;
		double w = 1.0 - acc[v];
		if (!m->visemes[v].dominant)
			w *= keep;
		weights[v] = (float)w;
		rest *= 1.0 - w;
	}
	if (m->rest >= 0)
		weights[m->rest] = (float)rest;
}
