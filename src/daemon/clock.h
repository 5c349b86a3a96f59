/* visemed — the pacing clock: a tick at every period of a CLOCK_MONOTONIC
 * grid, told how many periods have passed since the last one (more than one
 * when the loop woke late), so that frame deadlines keep the grid's time
 * however late a wake-up is.
 *
 * Back ends, one compiled (src/daemon/meson.build): clock_timerfd.c (Linux:
 * a timerfd on absolute expirations, which the kernel re-arms from its
 * previous expiry) and clock_lws.c (POSIX: a libwebsockets scheduled
 * callback re-armed on the grid).  Main thread only.
 */
#ifndef VISEMED_CLOCK_H
#define VISEMED_CLOCK_H

#include <stdint.h>

#include <libwebsockets.h>

struct vm_clock;

/* periods: how many grid points have passed since the last tick (>= 1). */
typedef void (*vm_clock_fn)(uint64_t periods, void *arg);

/* Ticks at first_ns + k * period_ns (CLOCK_MONOTONIC ns) from the event loop
 * of ctx (vh: its vhost).  Returns 0, or a negative errno. */
int vm_clock_start(struct lws_context *ctx, struct lws_vhost *vh, int64_t first_ns,
		   int64_t period_ns, vm_clock_fn fn, void *arg, struct vm_clock **out);
/* After lws_context_destroy(): the loop may hold the clock until then. */
void vm_clock_free(struct vm_clock *c);

/* The back end's name, for the log. */
extern const char vm_clock_name[];

/* CLOCK_MONOTONIC now, in ns. */
int64_t vm_clock_now_ns(void);

#endif
