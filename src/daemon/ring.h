/* visemed — a lock-free single-producer single-consumer ring of samples.
 *
 * Between the audio thread (PortAudio's callback, the producer) and the main
 * thread (the consumer).  Free-running 32-bit indices with acquire/release
 * ordering, after PipeWire's spa/utils/ringbuffer.h: the writer publishes
 * with a release store of `write`, the reader with a release store of
 * `read`, each loads the other's index with acquire.  Capacity is a power of
 * two; when the ring is full the writer drops the new samples and counts an
 * overrun (the reader is behind; old audio is worth more than a torn
 * timeline).
 *
 * Header-only; every function is [RT]: no allocation, lock or system call.
 * vm_ring_init() is the only one that may not be called concurrently.
 */
#ifndef VISEMED_RING_H
#define VISEMED_RING_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

struct vm_ring {
	float *data;        /* capacity floats, owned by the caller */
	uint32_t mask;      /* capacity - 1 */
	_Atomic uint32_t write; /* samples written, free-running */
	_Atomic uint32_t read;  /* samples read, free-running */
	_Atomic uint64_t overruns; /* samples dropped because the ring was full */
};

/* capacity must be a power of two. */
static inline void vm_ring_init(struct vm_ring *r, float *data, uint32_t capacity)
{
	r->data = data;
	r->mask = capacity - 1;
	atomic_init(&r->write, 0);
	atomic_init(&r->read, 0);
	atomic_init(&r->overruns, 0);
}

/* Producer: appends up to n samples; returns how many fit. */
static inline uint32_t vm_ring_write(struct vm_ring *r, const float *x, uint32_t n)
{
	uint32_t w = atomic_load_explicit(&r->write, memory_order_relaxed);
	uint32_t rd = atomic_load_explicit(&r->read, memory_order_acquire);
	uint32_t room = r->mask + 1 - (w - rd);
	uint32_t k = n < room ? n : room;
	uint32_t at = w & r->mask, first = k < r->mask + 1 - at ? k : r->mask + 1 - at;
	memcpy(r->data + at, x, first * sizeof *x);
	memcpy(r->data, x + first, (k - first) * sizeof *x);
	atomic_store_explicit(&r->write, w + k, memory_order_release);
	if (k < n)
		atomic_fetch_add_explicit(&r->overruns, n - k, memory_order_relaxed);
	return k;
}

/* Consumer: takes up to n samples; returns how many. */
static inline uint32_t vm_ring_read(struct vm_ring *r, float *x, uint32_t n)
{
	uint32_t rd = atomic_load_explicit(&r->read, memory_order_relaxed);
	uint32_t w = atomic_load_explicit(&r->write, memory_order_acquire);
	uint32_t avail = w - rd, k = n < avail ? n : avail;
	uint32_t at = rd & r->mask, first = k < r->mask + 1 - at ? k : r->mask + 1 - at;
	memcpy(x, r->data + at, first * sizeof *x);
	memcpy(x + first, r->data, (k - first) * sizeof *x);
	atomic_store_explicit(&r->read, rd + k, memory_order_release);
	return k;
}

static inline uint64_t vm_ring_overruns(struct vm_ring *r)
{
	return atomic_load_explicit(&r->overruns, memory_order_relaxed);
}

#endif
