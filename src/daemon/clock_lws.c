/* visemed — the pacing clock on a libwebsockets scheduled callback (see
 * clock.h): plain POSIX, for systems without timerfd.  Each callback counts
 * the grid points that have passed and schedules itself for the next one, so
 * that lateness never accumulates into drift. */
#include <errno.h>
#include <stdlib.h>
#include <time.h>

#include "clock.h"

#define NS 1000000000LL

struct vm_clock {
	lws_sorted_usec_list_t sul; /* first: the callback gets its address */
	struct lws_context *ctx;
	int64_t next_ns, period_ns;
	vm_clock_fn fn;
	void *arg;
};

const char vm_clock_name[] = "lws-timer";

int64_t vm_clock_now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static void arm(struct vm_clock *c, int64_t now);

static void due(lws_sorted_usec_list_t *sul)
{
	struct vm_clock *c = (struct vm_clock *)sul;
	int64_t now = vm_clock_now_ns();
	uint64_t periods = 0;
	while (c->next_ns <= now) {
		c->next_ns += c->period_ns;
		periods++;
	}
	arm(c, now);
	if (periods)
		c->fn(periods, c->arg);
}

static void arm(struct vm_clock *c, int64_t now)
{
	int64_t wait_us = (c->next_ns - now + 999) / 1000;
	lws_sul_schedule(c->ctx, 0, &c->sul, due, wait_us > 0 ? wait_us : 1);
}

int vm_clock_start(struct lws_context *ctx, struct lws_vhost *vh, int64_t first_ns,
		   int64_t period_ns, vm_clock_fn fn, void *arg, struct vm_clock **out)
{
	struct vm_clock *c = calloc(1, sizeof *c);
	if (!c)
		return -ENOMEM;
	(void)vh;
	c->ctx = ctx;
	c->next_ns = first_ns;
	c->period_ns = period_ns;
	c->fn = fn;
	c->arg = arg;
	arm(c, vm_clock_now_ns());
	*out = c;
	return 0;
}

void vm_clock_free(struct vm_clock *c)
{
	free(c); /* the context, destroyed, no longer lists it */
}
