/* visemed — sample history: a power-of-two ring of float samples indexed by
 * absolute sample number.  Internal to the analyser (single thread); the
 * lock-free ring between threads is include/visemed/ring.h.
 *
 * Index i is stored at buf[i & mask]; samples older than n - (mask + 1) are
 * overwritten.  The ring starts zeroed, so reading a little before index 0
 * yields silence.
 */
#ifndef VISEMED_HISTORY_H
#define VISEMED_HISTORY_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

struct vm_history {
	float *buf;
	size_t mask; /* capacity - 1 */
	int64_t n;   /* samples written so far (absolute index of the next) */
};

/* Smallest power of two >= n. */
static inline size_t vm_pow2_ceil(size_t n)
{
	size_t p = 1;
	while (p < n)
		p <<= 1;
	return p;
}

/* [RT] */
static inline void vm_history_write(struct vm_history *h, const float *x, size_t count)
{
	size_t cap = h->mask + 1;
	size_t at = (size_t)h->n & h->mask;
	size_t first = count < cap - at ? count : cap - at;
	memcpy(h->buf + at, x, first * sizeof *x);
	memcpy(h->buf, x + first, (count - first) * sizeof *x);
	h->n += (int64_t)count;
}

/* Appends 16-bit samples, converted to float full scale = 1.  [RT] */
static inline void vm_history_write_s16(struct vm_history *h, const int16_t *x, size_t count)
{
	size_t cap = h->mask + 1;
	size_t at = (size_t)h->n & h->mask;
	size_t first = count < cap - at ? count : cap - at;
	float *d = h->buf + at;
	for (size_t i = 0; i < first; i++)
		d[i] = (float)x[i] * (1.0f / 32768.0f);
	for (size_t i = first; i < count; i++)
		h->buf[i - first] = (float)x[i] * (1.0f / 32768.0f);
	h->n += (int64_t)count;
}

/* Copies samples [start, start + count) into dst.  The caller guarantees they
 * are still in the ring.  [RT] */
static inline void vm_history_read(const struct vm_history *h, int64_t start, float *dst,
				   size_t count)
{
	size_t cap = h->mask + 1;
	size_t at = (size_t)start & h->mask;
	size_t first = count < cap - at ? count : cap - at;
	memcpy(dst, h->buf + at, first * sizeof *dst);
	memcpy(dst + first, h->buf, (count - first) * sizeof *dst);
}

static inline float vm_history_at(const struct vm_history *h, int64_t i)
{
	return h->buf[(size_t)i & h->mask];
}

#endif
