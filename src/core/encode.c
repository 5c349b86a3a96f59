/* visemed — messages and CSV rows (see encode.h).
 *
 * Hand-written rather than through cJSON or printf: it runs for every frame
 * of every session at 60 Hz.  Numbers are written in fixed point by integer
 * arithmetic (round half away from zero of value * 10^decimals), the same
 * for render and the daemon, so their bytes agree.
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "visemed/encode.h"
#include "visemed/retarget.h"

size_t vm_encode_frame_max(int n_weights)
{
	return 160 + (size_t)n_weights * 14; /* ",-1000.000000" */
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
static const double scale[] = {1, 10, 100, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9};

/* v, or 0 where put_fixed() writes 0: not finite, or 1e12 or more. */
static double writable(double v)
{
	return !isfinite(v) || fabs(v) >= 1e12 ? 0.0 : v;
}

double vm_encode_rounded(double v, int decimals)
{
	v = writable(v);
	return (double)llround(v * scale[decimals]) / scale[decimals];
}

static void put_fixed(struct out *o, double v, int decimals)
{
	v = writable(v);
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
/* A weight as written: the model's are in [0, 1], an output set's within
 * its range (at most +-VM_ENCODE_WEIGHT_MAX); what rounds to zero is
 * written 0, never -0. */
static double weight_out(float w)
{
	if (!(fabsf(w) >= 5e-7f))
		return 0.0; /* NaN too */
	return w < VM_ENCODE_WEIGHT_MAX ? (w > -VM_ENCODE_WEIGHT_MAX ? w : -VM_ENCODE_WEIGHT_MAX)
					: VM_ENCODE_WEIGHT_MAX;
}

static int finish(struct out *o, char *buf)
{
	if (o->overflow || o->p >= o->end)
		return -ENOSPC;
	*o->p = '\0';
	return (int)(o->p - buf);
}

int vm_encode_frame_json(char *buf, size_t cap, uint64_t seq, const struct vm_frame_out *f, int n,
			 bool with_audio)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "{\"type\":\"frame\",\"seq\":");
	put_uint(&o, seq);
	PUT(&o, ",\"t\":");
	put_fixed(&o, f->t_s, VM_ENCODE_DECIMALS);
	PUT(&o, ",\"w\":[");
	for (int i = 0; i < n; i++) {
		if (i)
			PUT(&o, ",");
		put_fixed(&o, weight_out(f->weights[i]), VM_ENCODE_DECIMALS);
	}
	PUT(&o, "]");
	if (with_audio) {
		PUT(&o, ",\"f0_hz\":");
		put_fixed(&o, f->f0_hz, VM_ENCODE_AUDIO_DECIMALS);
		PUT(&o, ",\"intensity_db\":");
		put_fixed(&o, f->intensity_db, VM_ENCODE_AUDIO_DECIMALS);
	}
	PUT(&o, "}");
	return finish(&o, buf);
}

int vm_encode_frame_csv(char *buf, size_t cap, const struct vm_frame_out *f, int n)
{
	struct out o = {.p = buf, .end = buf + cap};
	put_fixed(&o, f->t_s, VM_ENCODE_DECIMALS);
	PUT(&o, ",");
	put_fixed(&o, f->f0_hz, 3);
	PUT(&o, ",");
	put_fixed(&o, f->intensity_db, 3);
	for (int i = 0; i < n; i++) {
		PUT(&o, ",");
		put_fixed(&o, weight_out(f->weights[i]), VM_ENCODE_DECIMALS);
	}
	PUT(&o, "\n");
	return finish(&o, buf);
}

/* The length of the valid UTF-8 sequence at p (1-4), or 0: a stray or
 * truncated byte, an overlong form, a surrogate or a code point past
 * U+10FFFF. */
static int utf8_len(const unsigned char *p)
{
	if (p[0] < 0x80)
		return 1;
	int n = p[0] >= 0xf0 ? 4 : p[0] >= 0xe0 ? 3 : p[0] >= 0xc2 ? 2 : 0;
	if (!n || p[0] > 0xf4)
		return 0;
	for (int i = 1; i < n; i++)
		if ((p[i] & 0xc0) != 0x80)
			return 0; /* also stops at the terminating NUL */
	if ((p[0] == 0xe0 && p[1] < 0xa0) || (p[0] == 0xed && p[1] >= 0xa0) ||
	    (p[0] == 0xf0 && p[1] < 0x90) || (p[0] == 0xf4 && p[1] >= 0x90))
		return 0;
	return n;
}

/* A JSON string's contents: quotes, backslashes and control characters
 * escaped, what is not UTF-8 replaced by U+FFFD (a strict client closes on
 * invalid UTF-8, and messages quote what clients sent); cut before a
 * character or an escape that would pass the buffer's end or `limit`
 * bytes. */
static void put_escaped_max(struct out *o, const char *s, size_t limit)
{
	const char *start = o->p;
	for (const unsigned char *p = (const unsigned char *)s; *p && !o->overflow;) {
		char e[8];
		int n = 0, take = utf8_len(p);
		if (*p == '"' || *p == '\\') {
			e[n++] = '\\';
			e[n++] = (char)*p;
		} else if (*p < 0x20) {
			n = snprintf(e, sizeof e, "\\u%04x", *p);
		} else if (take == 0) {
			n = snprintf(e, sizeof e, "\\ufffd");
			take = 1;
		} else {
			memcpy(e, p, (size_t)take);
			n = take;
		}
		if ((size_t)(o->p - start) + (size_t)n > limit)
			break;
		put_str(o, e, (size_t)n);
		p += take;
	}
}

static void put_escaped(struct out *o, const char *s)
{
	put_escaped_max(o, s, SIZE_MAX);
}

/* Longest error message, escaped (a client shows it in one line). */
#define ERROR_MESSAGE_MAX 249

/* printf into the output (numbers as %g and the like). */
static void put_fmt(struct out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put_fmt(struct out *o, const char *fmt, ...)
{
	char tmp[64];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(tmp, sizeof tmp, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof tmp)
		o->overflow = true;
	else
		put_str(o, tmp, (size_t)n);
}

int vm_encode_csv_header(char *buf, size_t cap, const struct vm_model *m)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "time_s,f0_hz,intensity_db");
	for (int v = 0; v < m->n_visemes; v++) {
		PUT(&o, ",");
		put_str(&o, m->visemes[v].name, strlen(m->visemes[v].name));
	}
	PUT(&o, "\n");
	return finish(&o, buf);
}

int vm_encode_csv_header_output(char *buf, size_t cap, const struct vm_retarget *r)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "time_s,f0_hz,intensity_db");
	for (int i = 0; i < vm_retarget_count(r); i++) {
		const char *name = vm_retarget_name(r, i);
		PUT(&o, ",");
		put_str(&o, name, strlen(name));
	}
	PUT(&o, "\n");
	return finish(&o, buf);
}

int vm_encode_ready(char *buf, size_t cap, const struct vm_ready_info *r)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "{\"type\":\"ready\",");
	if (r->session) {
		PUT(&o, "\"session\":\"");
		put_escaped(&o, r->session);
		PUT(&o, "\",");
	}
	if (r->instance) {
		PUT(&o, "\"instance\":\"");
		put_escaped(&o, r->instance);
		PUT(&o, "\",");
	}
	/* the default set says nothing more than the model's names */
	const struct vm_retarget *out = r->output;
	if (out && !strcmp(vm_retarget_set_name(out), VM_RETARGET_DEFAULT))
		out = NULL;
	if (out) {
		PUT(&o, "\"output\":\"");
		put_escaped(&o, vm_retarget_set_name(out));
		PUT(&o, "\",");
	}
	PUT(&o, "\"names\":[");
	int n = out ? vm_retarget_count(out) : r->model->n_visemes;
	for (int v = 0; v < n; v++) {
		if (v)
			PUT(&o, ",");
		PUT(&o, "\"");
		put_escaped(&o, out ? vm_retarget_name(out, v) : r->model->visemes[v].name);
		PUT(&o, "\"");
	}
	put_fmt(&o, "],\"fps\":%g,\"lookahead_ms\":%g", r->fps, r->lookahead_s * 1e3);
	if (r->pacing) {
		PUT(&o, ",\"pacing\":\"");
		put_escaped(&o, r->pacing);
		PUT(&o, "\"");
	}
	if (r->sample_rate_hz > 0)
		put_fmt(&o, ",\"sample_rate\":%g", r->sample_rate_hz);
	if (r->phonemes) {
		PUT(&o, ",\"phonemes\":\"");
		put_escaped(&o, r->phonemes);
		PUT(&o, "\"");
	}
	PUT(&o, "}");
	return finish(&o, buf);
}

int vm_encode_ended(char *buf, size_t cap, uint64_t frames, double duration_s, const char *reason)
{
	struct out o = {.p = buf, .end = buf + cap};
	PUT(&o, "{\"type\":\"ended\"");
	if (reason) {
		PUT(&o, ",\"frames\":");
		put_uint(&o, frames);
		put_fmt(&o, ",\"duration_s\":%.6f,\"reason\":\"", duration_s);
		put_escaped(&o, reason);
		PUT(&o, "\"");
	}
	PUT(&o, "}");
	return finish(&o, buf);
}

int vm_encode_error(char *buf, size_t cap, const char *code, const char *message, bool fatal)
{
	/* the fixed parts first, so that a long message is cut, not the
	 * message's end */
	size_t tail = sizeof "\",\"fatal\":false}";
	if (cap < tail + 64)
		return -ENOSPC;
	struct out o = {.p = buf, .end = buf + cap - tail};
	PUT(&o, "{\"type\":\"error\",\"code\":\"");
	put_escaped(&o, code);
	PUT(&o, "\",\"message\":\"");
	put_escaped_max(&o, message, ERROR_MESSAGE_MAX);
	o.overflow = false; /* a cut message is still a message */
	o.end = buf + cap;
	PUT(&o, "\",\"fatal\":");
	if (fatal)
		PUT(&o, "true}");
	else
		PUT(&o, "false}");
	return finish(&o, buf);
}
