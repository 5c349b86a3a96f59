#include <pthread.h>
#include <stdbool.h>
#include <stdlib.h>

#include "alloc_count.h"

static bool counting;
static struct alloc_counts counts;

void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t size);
void *__real_realloc(void *p, size_t n);
void *__real_fftwf_malloc(size_t n);
int __real_pthread_mutex_lock(pthread_mutex_t *m);
void *__wrap_malloc(size_t n);
void *__wrap_calloc(size_t n, size_t size);
void *__wrap_realloc(void *p, size_t n);
void *__wrap_fftwf_malloc(size_t n);
int __wrap_pthread_mutex_lock(pthread_mutex_t *m);

void *__wrap_malloc(size_t n)
{
	counts.allocs += counting;
	return __real_malloc(n);
}

void *__wrap_calloc(size_t n, size_t size)
{
	counts.allocs += counting;
	return __real_calloc(n, size);
}

void *__wrap_realloc(void *p, size_t n)
{
	counts.allocs += counting;
	return __real_realloc(p, n);
}

void *__wrap_fftwf_malloc(size_t n)
{
	counts.allocs += counting;
	return __real_fftwf_malloc(n);
}

int __wrap_pthread_mutex_lock(pthread_mutex_t *m)
{
	counts.locks += counting;
	return __real_pthread_mutex_lock(m);
}

void alloc_count_start(void)
{
	counts = (struct alloc_counts){0};
	counting = true;
}

struct alloc_counts alloc_count_stop(void)
{
	counting = false;
	return counts;
}
