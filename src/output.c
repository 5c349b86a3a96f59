/* visemed — frame encoding (see output.h).
 *
 * Hand-written rather than through cJSON or printf: it runs for every frame
 * of every session at 60 Hz.  Numbers are written in fixed point by integer
 * arithmetic (round half away from zero of value * 10^decimals), the same
 * for render and the daemon, so their bytes agree.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "visemed/output.h"

size_t vm_output_frame_max(int n_weights)
{
	return 160 + (size_t)n_weights * 12;
}

struct out {
	char *p, *end;
	bool overflow;
};

static void put_str(struct out *o, const char *s, size_t n)
{
	if (o->overflow || (size_t)(o->end - o->p) <= n) {
		o->overflow = true;
		return;
	}
	memcpy(o->p, s, n);
	o->p += n;
}

#define PUT(o, lit) put_str((o), (lit), sizeof(lit) - 1)

static void put_uint(struct out *o, uint64_t v)
{
	char digits[24];
	int n = 0;
	do {
		digits[n++] = (char)('0' + v % 10);
		v /= 10;
	} while (v);
	char buf[24];
	for (int i = 0; i < n; i++)
		buf[i] = digits[n - 1 - i];
	put_str(o, buf, (size_t)n);
}

/* v with `decimals` digits after the point; |v| < 1e12, NaN and infinities
 * write 0 (they cannot occur, but must never become invalid JSON). */
static void put_fixed(struct out *o, double v, int decimals)
{
	static const double scale[] = {1, 10, 100, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9};
	if (!isfinite(v) || fabs(v) >= 1e12)
		v = 0.0;
	if (v < 0.0) {
		PUT(o, "-");
		v = -v;
	}
	uint64_t s = (uint64_t)scale[decimals];
	uint64_t x = (uint64_t)llround(v * scale[decimals]);
	put_uint(o, x / s);
	if (decimals == 0)
		return;
	char frac[16];
	uint64_t f = x % s;
	for (int i = decimals - 1; i >= 0; i--) {
		frac[i] = (char)('0' + f % 10);
		f /= 10;
	}
	PUT(o, ".");
	put_str(o, frac, (size_t)decimals);
}

/* Weights are in [0, 1] by construction; clamping keeps it so on the wire. */
static double clamp01(float w)
{
	return w > 0.0f ? (w < 1.0f ? w : 1.0) : 0.0;
}

static int finish(struct out *o, char *buf)
{
	if (o->overflow || o->p >= o->end)
		return -1;
	*o->p = '\0';
	return (int)(o->p - buf);
}

int vm_output_frame_json(char *buf, size_t cap, uint64_t seq, const struct vm_frame_out *f,
			 int n, bool with_audio)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "{\"type\":\"frame\",\"seq\":");
	put_uint(&o, seq);
	PUT(&o, ",\"t\":");
	put_fixed(&o, f->t_s, VM_OUTPUT_DECIMALS);
	PUT(&o, ",\"w\":[");
	for (int i = 0; i < n; i++) {
		if (i)
			PUT(&o, ",");
		put_fixed(&o, clamp01(f->weights[i]), VM_OUTPUT_DECIMALS);
	}
	PUT(&o, "]");
	if (with_audio) {
		PUT(&o, ",\"f0_hz\":");
		put_fixed(&o, f->f0_hz, 2);
		PUT(&o, ",\"intensity_db\":");
		put_fixed(&o, f->intensity_db, 2);
	}
	PUT(&o, "}");
	return finish(&o, buf);
}

int vm_output_frame_csv(char *buf, size_t cap, const struct vm_frame_out *f, int n)
{
	struct out o = {.p = buf, .end = buf + cap};
	put_fixed(&o, f->t_s, VM_OUTPUT_DECIMALS);
	PUT(&o, ",");
	put_fixed(&o, f->f0_hz, 3);
	PUT(&o, ",");
	put_fixed(&o, f->intensity_db, 3);
	for (int i = 0; i < n; i++) {
		PUT(&o, ",");
		put_fixed(&o, clamp01(f->weights[i]), VM_OUTPUT_DECIMALS);
	}
	PUT(&o, "\n");
	return finish(&o, buf);
}
