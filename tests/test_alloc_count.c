/* Tests of the counter behind the real-time tests (alloc_count.h): a window
 * counts what happens inside it, libc's own allocations included, and
 * nothing else.  If the counter went blind, the real-time tests would pass
 * on code that allocates; these fail instead. */
#include <malloc.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#ifdef VM_TEST_FFTW
#include <fftw3.h>
#endif

#include "alloc_count.h"

/* Stores a result where the compiler must assume it is read, so that it
 * cannot drop a malloc whose block is never used. */
static void *volatile sink;

static void test_empty_window_counts_nothing(void **state)
{
	print_message("# counting with: %s\n", alloc_count_how());
	alloc_count_start();
	struct alloc_counts c = alloc_count_stop();
	assert_int_equal(c.allocs, 0);
	assert_int_equal(c.locks, 0);
	/* what happens outside a window is not counted, and a new window
	 * starts from zero */
	sink = malloc(64);
	alloc_count_start();
	c = alloc_count_stop();
	free(sink);
	sink = strdup("outside");
	free(sink);
	assert_int_equal(c.allocs, 0);
	assert_int_equal(c.locks, 0);
}

/* Each allocator entry point, called by the test itself: one each. */
static void test_each_allocator_counts_once(void **state)
{
	struct alloc_counts c;
	void *p = NULL;

	alloc_count_start();
	sink = malloc(100);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	alloc_count_start();
	sink = realloc(sink, 100000); /* grows: a new block */
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	free(sink);

	alloc_count_start();
	sink = calloc(10, 10);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	free(sink);

	alloc_count_start();
	int e = posix_memalign(&p, 64, 256);
	c = alloc_count_stop();
	assert_int_equal(e, 0);
	assert_int_equal((uintptr_t)p % 64, 0);
	assert_int_equal(c.allocs, 1);
	free(p);

	alloc_count_start();
	sink = aligned_alloc(32, 320);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	free(sink);

	alloc_count_start();
	sink = memalign(128, 1000);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	free(sink);

	alloc_count_start();
	sink = valloc(100);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 1);
	free(sink);

	/* free is not an allocation */
	sink = malloc(10);
	alloc_count_start();
	free(sink);
	c = alloc_count_stop();
	assert_int_equal(c.allocs, 0);
}

/* Allocations libc makes on its own, which -Wl,--wrap=malloc never saw. */
static void test_libc_internal_allocations_counted(void **state)
{
	struct alloc_counts c;

	alloc_count_start();
	char *s = strdup("a real-time path must not do this");
	c = alloc_count_stop();
	print_message("# strdup: %zu allocations\n", c.allocs);
	assert_non_null(s);
	assert_true(c.allocs > 0);
	free(s);

	alloc_count_start();
	s = strndup("nor this", 3);
	c = alloc_count_stop();
	assert_string_equal(s, "nor");
	assert_true(c.allocs > 0);
	free(s);

	alloc_count_start();
	FILE *f = fopen("/dev/null", "r");
	assert_non_null(f);
	fclose(f);
	c = alloc_count_stop();
	print_message("# fopen + fclose: %zu allocations\n", c.allocs);
	assert_true(c.allocs > 0);

	alloc_count_start();
	s = NULL;
	int n = asprintf(&s, "%d frames", 60);
	c = alloc_count_stop();
	assert_int_equal(n, 9);
	print_message("# asprintf: %zu allocations\n", c.allocs);
	assert_true(c.allocs > 0);
	free(s);

#ifdef VM_TEST_FFTW
	/* a library other than libc: FFTW's allocator, by name and under it */
	alloc_count_start();
	float *x = fftwf_malloc(1024 * sizeof *x);
	c = alloc_count_stop();
	assert_non_null(x);
	print_message("# fftwf_malloc: %zu allocations\n", c.allocs);
	assert_true(c.allocs > 0);
	fftwf_free(x);
#endif
}

static void test_locks_counted(void **state)
{
	pthread_mutex_t m = PTHREAD_MUTEX_INITIALIZER;
	alloc_count_start();
	pthread_mutex_lock(&m);
	pthread_mutex_unlock(&m);
	pthread_mutex_lock(&m);
	pthread_mutex_unlock(&m);
	struct alloc_counts c = alloc_count_stop();
	assert_int_equal(c.locks, 2);
	assert_int_equal(c.allocs, 0);
}

static void test_suspend_leaves_out_only_its_span(void **state)
{
	alloc_count_start();
	sink = malloc(8);
	alloc_count_suspend();
	char *s = strdup("the test's own copy");
	free(s);
	sink = realloc(sink, 80000);
	alloc_count_resume();
	s = strdup("counted again");
	struct alloc_counts c = alloc_count_stop();
	free(s);
	free(sink);
	/* the malloc before and the strdup after, not the two in between */
	assert_int_equal(c.allocs, 2);
	alloc_count_start();
	alloc_count_suspend();
	sink = malloc(8);
	alloc_count_resume();
	c = alloc_count_stop();
	free(sink);
	assert_int_equal(c.allocs, 0);
	/* a suspension outside a window opens none */
	alloc_count_suspend();
	alloc_count_resume();
	sink = malloc(8);
	alloc_count_start();
	c = alloc_count_stop();
	free(sink);
	assert_int_equal(c.allocs, 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_empty_window_counts_nothing),
		cmocka_unit_test(test_each_allocator_counts_once),
		cmocka_unit_test(test_libc_internal_allocations_counted),
		cmocka_unit_test(test_locks_counted),
		cmocka_unit_test(test_suspend_leaves_out_only_its_span),
	};
	return cmocka_run_group_tests_name("alloc_count", tests, NULL, NULL);
}
