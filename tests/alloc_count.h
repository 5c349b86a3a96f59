/* Counts the allocations and pthread_mutex_lock calls of the whole process
 * between alloc_count_start() and alloc_count_stop(), libc's and other
 * libraries' own included: tests/alloc_preload.c, which meson test preloads.
 * Used to prove that a real-time path neither allocates nor locks.
 * Without the preload, alloc_count_start() fails the test. */
#ifndef VISEMED_TEST_ALLOC_COUNT_H
#define VISEMED_TEST_ALLOC_COUNT_H

#include <stddef.h>

struct alloc_counts {
	size_t allocs; /* malloc, calloc, realloc, the aligned ones, fftwf_malloc */
	size_t locks;  /* pthread_mutex_lock */
};

void alloc_count_start(void);
struct alloc_counts alloc_count_stop(void);

/* Leaves the test's own scaffolding out of an open window (a fake transport
 * keeping a copy of what it is sent): nothing between the two is counted. */
void alloc_count_suspend(void);
void alloc_count_resume(void);

/* How the counting is done (for a TAP comment). */
const char *alloc_count_how(void);

#endif
