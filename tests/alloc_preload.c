/* The allocation and lock counter of the real-time tests, LD_PRELOADed into
 * the test programs by tests/meson.build; the tests use it through
 * alloc_count.h.
 *
 * Why a preloaded library rather than -Wl,--wrap=malloc: --wrap rewrites only
 * the references of the objects linked into the test, so an allocation made
 * inside libc (strdup, fopen, a printf that needs a buffer) or inside another
 * shared library went uncounted and a real-time path could allocate with its
 * test green.  A malloc defined by a preloaded library is the one the dynamic
 * linker binds every reference of the process to, libc's own included (glibc
 * calls malloc through its PLT so that malloc can be replaced); the self-test
 * test_alloc_count.c checks that with strdup, fopen and others.
 *
 * Counted: malloc, calloc, realloc, memalign, aligned_alloc, posix_memalign,
 * valloc, pvalloc and fftwf_malloc as allocations (a call each, so an
 * fftwf_malloc counts twice: itself and the memalign FFTW makes under it),
 * pthread_mutex_lock as locks.  free is not counted: releasing memory is not
 * what makes a real-time path wait.  Calls from every thread count while a
 * window is open, since a real-time path must not hand its allocation to
 * another thread either.
 *
 * Under AddressSanitizer the process must keep ASan's malloc (two definitions
 * of one symbol cannot both be first), so there this library defines no
 * allocator: ASan's allocator calls the hook installed with
 * __sanitizer_install_malloc_and_free_hooks for every block it hands out,
 * whoever asked for it, libc included, and that hook counts.  Only
 * pthread_mutex_lock and fftwf_malloc are interposed, which ASan does not
 * need to own; tests/meson.build sets verify_asan_link_order=0 so that ASan
 * accepts a library loaded ahead of its runtime.
 */
#include <dlfcn.h>
#include <errno.h>
#include <malloc.h>
#include <pthread.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "alloc_count.h"

#if defined(__SANITIZE_ADDRESS__)
#define UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define UNDER_ASAN 1
#endif
#endif

#ifdef UNDER_ASAN
/* sanitizer/allocator_interface.h, which GCC does not install */
int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void *, size_t),
					      void (*free_hook)(const volatile void *));
#endif

/* The entry points alloc_count.c looks up with dlsym; exported, so declared
 * here for -Wmissing-prototypes. */
void alloc_preload_start(void);
struct alloc_counts alloc_preload_stop(void);
void alloc_preload_pause(int paused);
const char *alloc_preload_how(void);

static int window_open; /* between start and stop */
static int counting;	/* window_open and not paused: read on every call */
static size_t n_allocs, n_locks;

static void count(size_t *n)
{
	if (__atomic_load_n(&counting, __ATOMIC_RELAXED))
		__atomic_fetch_add(n, 1, __ATOMIC_RELAXED);
}

void alloc_preload_start(void)
{
	__atomic_store_n(&n_allocs, 0, __ATOMIC_RELAXED);
	__atomic_store_n(&n_locks, 0, __ATOMIC_RELAXED);
	window_open = 1;
	__atomic_store_n(&counting, 1, __ATOMIC_SEQ_CST);
}

struct alloc_counts alloc_preload_stop(void)
{
	__atomic_store_n(&counting, 0, __ATOMIC_SEQ_CST);
	window_open = 0;
	return (struct alloc_counts){
		.allocs = __atomic_load_n(&n_allocs, __ATOMIC_RELAXED),
		.locks = __atomic_load_n(&n_locks, __ATOMIC_RELAXED),
	};
}

void alloc_preload_pause(int paused)
{
	__atomic_store_n(&counting, window_open && !paused, __ATOMIC_SEQ_CST);
}

/* The next definition of a symbol after this library's (libc's, libfftw3f's,
 * or ASan's interceptor, which forwards to libc).  Nothing can be counted
 * without it, so a missing one ends the process with a message. */
static void next_symbol(const char *name, void *fn_out)
{
	void *p = dlsym(RTLD_NEXT, name);
	if (!p) {
		static const char msg[] = "alloc_preload: no next definition of a symbol\n";
		ssize_t w = write(2, msg, sizeof msg - 1);
		(void)w;
		abort();
	}
	memcpy(fn_out, &p, sizeof p); /* a function pointer, without the cast ISO C lacks */
}

static int (*real_mutex_lock)(pthread_mutex_t *m);
static void *(*real_fftwf_malloc)(size_t n);

int pthread_mutex_lock(pthread_mutex_t *m)
{
	count(&n_locks);
	/* A lock may be taken before the constructor has run (another
	 * library's initialiser): look the real one up then.  dlsym takes the
	 * dynamic linker's own lock, not this function, so this cannot recurse. */
	if (!real_mutex_lock)
		next_symbol("pthread_mutex_lock", &real_mutex_lock);
	return real_mutex_lock(m);
}

void *fftwf_malloc(size_t n);

void *fftwf_malloc(size_t n)
{
	count(&n_allocs);
	if (!real_fftwf_malloc)
		next_symbol("fftwf_malloc", &real_fftwf_malloc);
	return real_fftwf_malloc(n);
}

#ifdef UNDER_ASAN

static void on_malloc(const volatile void *p, size_t n)
{
	count(&n_allocs);
}

static void on_free(const volatile void *p)
{
}

static int hooked;

__attribute__((constructor)) static void init(void)
{
	next_symbol("pthread_mutex_lock", &real_mutex_lock);
	hooked = __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free) != 0;
}

const char *alloc_preload_how(void)
{
	/* NULL: ASan refused the hook (it keeps a few), nothing would be seen */
	return hooked ? "ASan's malloc hook, pthread_mutex_lock and fftwf_malloc interposed" : NULL;
}

#else

/* glibc's allocator under its internal names: no dlsym needed to reach it,
 * so malloc works before anything is initialised. */
extern void *__libc_malloc(size_t n);
extern void *__libc_calloc(size_t n, size_t size);
extern void *__libc_realloc(void *p, size_t n);
extern void *__libc_memalign(size_t align, size_t n);
extern void *__libc_valloc(size_t n);
extern void *__libc_pvalloc(size_t n);

__attribute__((constructor)) static void init(void)
{
	next_symbol("pthread_mutex_lock", &real_mutex_lock);
}

const char *alloc_preload_how(void)
{
	return "LD_PRELOAD interposer of the allocator, pthread_mutex_lock and fftwf_malloc";
}

void *malloc(size_t n)
{
	count(&n_allocs);
	return __libc_malloc(n);
}

void *calloc(size_t n, size_t size)
{
	count(&n_allocs);
	return __libc_calloc(n, size);
}

void *realloc(void *p, size_t n)
{
	count(&n_allocs);
	return __libc_realloc(p, n);
}

void *memalign(size_t align, size_t n)
{
	count(&n_allocs);
	return __libc_memalign(align, n);
}

void *aligned_alloc(size_t align, size_t n)
{
	count(&n_allocs);
	return __libc_memalign(align, n);
}

int posix_memalign(void **out, size_t align, size_t n)
{
	count(&n_allocs);
	/* what glibc's own posix_memalign checks before it allocates */
	if (align % sizeof(void *) != 0 || (align & (align - 1)) != 0 || align == 0)
		return EINVAL;
	void *p = __libc_memalign(align, n);
	if (!p)
		return ENOMEM;
	*out = p;
	return 0;
}

void *valloc(size_t n)
{
	count(&n_allocs);
	return __libc_valloc(n);
}

void *pvalloc(size_t n)
{
	count(&n_allocs);
	return __libc_pvalloc(n);
}

#endif
