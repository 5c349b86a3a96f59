/* The tests' side of the counter: finds tests/alloc_preload.c's entry points
 * in the process.  The test programs are not linked against that library (a
 * link would put it behind libc and ASan in the symbol search order, where
 * its malloc is never the one called), so they are looked up by name; a
 * test run without the preload fails here rather than counting nothing. */
#include <dlfcn.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "alloc_count.h"

static struct {
	bool found;
	void (*start)(void);
	struct alloc_counts (*stop)(void);
	void (*pause)(int paused);
	const char *(*how)(void);
} api;

static void *entry(const char *name)
{
	void *p = dlsym(RTLD_DEFAULT, name);
	if (!p)
		fail_msg("%s not found: the allocation counter is not loaded; run the test with "
			 "LD_PRELOAD=<build>/tests/liballoc-preload.so (meson test does)",
			 name);
	return p;
}

/* dlsym may allocate, so every look-up happens here, before a window opens. */
static void look_up(void)
{
	if (api.found)
		return;
	void *p = entry("alloc_preload_start");
	memcpy(&api.start, &p, sizeof p);
	p = entry("alloc_preload_stop");
	memcpy(&api.stop, &p, sizeof p);
	p = entry("alloc_preload_pause");
	memcpy(&api.pause, &p, sizeof p);
	p = entry("alloc_preload_how");
	memcpy(&api.how, &p, sizeof p);
	if (!api.how())
		fail_msg("the allocation counter cannot count in this process (ASan refused its "
			 "malloc hook)");
	api.found = true;
}

void alloc_count_start(void)
{
	look_up();
	api.start();
}

struct alloc_counts alloc_count_stop(void)
{
	if (!api.found)
		fail_msg("alloc_count_stop() without alloc_count_start()");
	return api.stop();
}

/* No window can be open before alloc_count_start() has found the counter:
 * until then these have nothing to do (and tests that count nothing run
 * without the preload too). */
void alloc_count_suspend(void)
{
	if (api.found)
		api.pause(1);
}

void alloc_count_resume(void)
{
	if (api.found)
		api.pause(0);
}

const char *alloc_count_how(void)
{
	look_up();
	return api.how();
}
