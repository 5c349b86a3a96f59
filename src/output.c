/* visemed — frame encoding (see output.h).  Hand-written rather than through
 * cJSON: it runs for every frame of every session at 60 Hz, and this way it
 * neither allocates nor depends on cJSON's number formatting. */
#include <stdarg.h>
#include <stdio.h>

#include "visemed/output.h"

size_t vm_output_frame_max(int n_weights)
{
	return 160 + (size_t)n_weights * 12;
}

/* Appends with snprintf, tracking overflow. */
struct out {
	char *p;
	size_t cap, n;
	bool overflow;
};

static void put(struct out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static void put(struct out *o, const char *fmt, ...)
{
	if (o->overflow)
		return;
	va_list ap;
	va_start(ap, fmt);
	int k = vsnprintf(o->p + o->n, o->cap - o->n, fmt, ap);
	va_end(ap);
	if (k < 0 || (size_t)k >= o->cap - o->n)
		o->overflow = true;
	else
		o->n += (size_t)k;
}

/* Weights are in [0, 1]; clamping also turns a NaN (which cannot happen,
 * but must never reach a client as invalid JSON) into 0. */
static double clamp01(float w)
{
	return w > 0.0f ? (w < 1.0f ? w : 1.0) : 0.0;
}

int vm_output_frame_json(char *buf, size_t cap, uint64_t seq, const struct vm_frame_out *f,
			 int n, bool with_audio)
{
	struct out o = {.p = buf, .cap = cap};
	put(&o, "{\"type\":\"frame\",\"seq\":%llu,\"t\":%.*f,\"w\":[", (unsigned long long)seq,
	    VM_OUTPUT_DECIMALS, f->t_s);
	for (int i = 0; i < n; i++)
		put(&o, i ? ",%.*f" : "%.*f", VM_OUTPUT_DECIMALS, clamp01(f->weights[i]));
	put(&o, "]");
	if (with_audio)
		put(&o, ",\"f0_hz\":%.2f,\"intensity_db\":%.2f", f->f0_hz, f->intensity_db);
	put(&o, "}");
	return o.overflow ? -1 : (int)o.n;
}

int vm_output_frame_csv(char *buf, size_t cap, const struct vm_frame_out *f, int n)
{
	struct out o = {.p = buf, .cap = cap};
	put(&o, "%.*f,%.3f,%.3f", VM_OUTPUT_DECIMALS, f->t_s, f->f0_hz, f->intensity_db);
	for (int i = 0; i < n; i++)
		put(&o, ",%.*f", VM_OUTPUT_DECIMALS, clamp01(f->weights[i]));
	put(&o, "\n");
	return o.overflow ? -1 : (int)o.n;
}
