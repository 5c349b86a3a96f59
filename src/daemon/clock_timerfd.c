/* visemed — the pacing clock on a Linux timerfd (see clock.h). */
#include <errno.h>
#include <stdlib.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "clock.h"
#include "watch.h"

#define NS 1000000000LL

struct vm_clock {
	int fd;
	vm_clock_fn fn;
	void *arg;
};

const char vm_clock_name[] = "timerfd";

int64_t vm_clock_now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static void readable(int fd, void *arg)
{
	struct vm_clock *c = arg;
	uint64_t periods = 0;
	if (read(fd, &periods, sizeof periods) == sizeof periods && periods > 0)
		c->fn(periods, c->arg);
}

int vm_clock_start(struct lws_context *ctx, struct lws_vhost *vh, int64_t first_ns,
		   int64_t period_ns, vm_clock_fn fn, void *arg, struct vm_clock **out)
{
	(void)ctx;
	struct vm_clock *c = calloc(1, sizeof *c);
	if (!c)
		return -ENOMEM;
	*c = (struct vm_clock){.fn = fn, .arg = arg};
	c->fd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
	int e = c->fd < 0 ? -errno : 0;
	struct itimerspec its = {
		.it_interval = {.tv_sec = period_ns / NS, .tv_nsec = period_ns % NS},
		.it_value = {.tv_sec = first_ns / NS, .tv_nsec = first_ns % NS},
	};
	if (!e && timerfd_settime(c->fd, TFD_TIMER_ABSTIME, &its, NULL) < 0)
		e = -errno;
	if (!e)
		e = vm_watch_fd(vh, c->fd, readable, c);
	if (e) {
		vm_clock_free(c);
		return e;
	}
	*out = c;
	return 0;
}

void vm_clock_free(struct vm_clock *c)
{
	if (!c)
		return;
	if (c->fd >= 0)
		close(c->fd);
	free(c);
}
