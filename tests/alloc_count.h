/* Counts calls to the allocator and to pthread_mutex_lock made by the code
 * linked into a test (the link uses -Wl,--wrap=... for these symbols).
 * Used to prove that a real-time path neither allocates nor locks. */
#ifndef VISEMED_TEST_ALLOC_COUNT_H
#define VISEMED_TEST_ALLOC_COUNT_H

#include <stddef.h>

struct alloc_counts {
	size_t allocs; /* malloc, calloc, realloc, fftwf_malloc */
	size_t locks;  /* pthread_mutex_lock */
};

void alloc_count_start(void);
struct alloc_counts alloc_count_stop(void);

#endif
