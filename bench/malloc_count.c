/* visemed benchmarks — an LD_PRELOAD shim that counts heap allocations
 * (issue 4: "zero allocations per tick").
 *
 *   MALLOC_COUNT_FILE=/tmp/counts LD_PRELOAD=build/bench/libmalloc_count.so \
 *       build/src/visemed serve ...
 *
 * Every malloc, calloc, realloc, memalign, posix_memalign, aligned_alloc,
 * valloc, pvalloc and free of the process is counted (glibc's own
 * __libc_* entry points do the work, so no dlsym bootstrap is needed).  The
 * counters live in a shared mapping of MALLOC_COUNT_FILE (created,
 * 4096 bytes; without the variable they are kept in the process only), so
 * that another process — bench/loadgen.c --malloc-file — reads them without
 * disturbing the measured one: no signal, no I/O, no allocation.
 *
 * Tracing: when another process sets `trace_left` in the mapping to K > 0,
 * the next K allocations each write a backtrace (backtrace_symbols_fd) to
 * stderr, to find where they come from (addresses of static functions
 * resolve with addr2line -f -e PROGRAM OFFSET).
 *
 * The layout below is shared with bench/loadgen.c (struct mc_counters
 * there); change both together.
 */
#include <execinfo.h>
#include <fcntl.h>
#include <malloc.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define MC_MAGIC 0x31746e636f6c6c61ULL /* "allocnt1" */

struct mc_counters {
	uint64_t magic;
	uint64_t malloc_calls, calloc_calls, realloc_calls, memalign_calls, free_calls;
	uint64_t bytes;      /* requested bytes of the allocating calls */
	int64_t trace_left;  /* set by the reader: backtraces of the next K allocations */
	uint64_t traced;     /* backtraces written */
};

extern void *__libc_malloc(size_t n);
extern void *__libc_calloc(size_t n, size_t size);
extern void *__libc_realloc(void *p, size_t n);
extern void __libc_free(void *p);
extern void *__libc_memalign(size_t align, size_t n);
extern void *__libc_valloc(size_t n);
extern void *__libc_pvalloc(size_t n);

static struct mc_counters local = {.magic = MC_MAGIC};
static struct mc_counters *C = &local;
static int in_trace; /* the daemon is single-threaded; a plain guard will do */

static void add(uint64_t *counter, size_t bytes)
{
	__atomic_fetch_add(counter, 1, __ATOMIC_RELAXED);
	__atomic_fetch_add(&C->bytes, (uint64_t)bytes, __ATOMIC_RELAXED);
	if (__atomic_load_n(&C->trace_left, __ATOMIC_RELAXED) > 0 && !in_trace) {
		in_trace = 1;
		__atomic_fetch_sub(&C->trace_left, 1, __ATOMIC_RELAXED);
		__atomic_fetch_add(&C->traced, 1, __ATOMIC_RELAXED);
		void *bt[32];
		int n = backtrace(bt, 32);
		static const char head[] = "malloc_count: allocation backtrace:\n";
		ssize_t w = write(2, head, sizeof head - 1);
		(void)w;
		backtrace_symbols_fd(bt, n, 2);
		in_trace = 0;
	}
}

__attribute__((constructor)) static void mc_init(void)
{
	/* load libgcc_s for backtrace() now, not inside a traced malloc */
	void *bt[2];
	in_trace = 1;
	backtrace(bt, 2);
	in_trace = 0;
	const char *path = getenv("MALLOC_COUNT_FILE");
	if (!path || !*path)
		return;
	int fd = open(path, O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (fd < 0)
		return;
	if (ftruncate(fd, 4096) == 0) {
		void *m = mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
		if (m != MAP_FAILED) {
			struct mc_counters *shared = m;
			memcpy(shared, &local, sizeof local);
			C = shared;
		}
	}
	close(fd);
}

void *malloc(size_t n)
{
	add(&C->malloc_calls, n);
	return __libc_malloc(n);
}

void *calloc(size_t n, size_t size)
{
	add(&C->calloc_calls, n * size);
	return __libc_calloc(n, size);
}

void *realloc(void *p, size_t n)
{
	add(&C->realloc_calls, n);
	return __libc_realloc(p, n);
}

void free(void *p)
{
	if (p)
		__atomic_fetch_add(&C->free_calls, 1, __ATOMIC_RELAXED);
	__libc_free(p);
}

void *memalign(size_t align, size_t n)
{
	add(&C->memalign_calls, n);
	return __libc_memalign(align, n);
}

void *aligned_alloc(size_t align, size_t n)
{
	add(&C->memalign_calls, n);
	return __libc_memalign(align, n);
}

int posix_memalign(void **out, size_t align, size_t n)
{
	if (align < sizeof(void *) || (align & (align - 1)))
		return 22; /* EINVAL */
	add(&C->memalign_calls, n);
	void *p = __libc_memalign(align, n);
	if (!p)
		return 12; /* ENOMEM */
	*out = p;
	return 0;
}

void *valloc(size_t n)
{
	add(&C->memalign_calls, n);
	return __libc_valloc(n);
}

void *pvalloc(size_t n)
{
	add(&C->memalign_calls, n);
	return __libc_pvalloc(n);
}
