/* visemed — the event loop libwebsockets runs on.
 *
 * Back ends, each in its own file behind vm_loop_ops: loop_libev.c (a libev
 * loop of ours, epoll on Linux and kqueue on the BSDs, through libwebsockets'
 * event-lib plugin: the cost of a wake-up does not grow with the number of
 * connections) and loop_poll.c (libwebsockets' own poll() loop).  Which one
 * runs is chosen in vm_loop_new() only, from the `event_loop` setting.
 * Main thread only.
 */
#ifndef VISEMED_LOOP_H
#define VISEMED_LOOP_H

#include <stdbool.h>
#include <stddef.h>

#include <libwebsockets.h>

struct vm_loop;

struct vm_loop_ops {
	const char *name;
	/* Creates l->ctx on this loop from info.  0 or a negative errno. */
	int (*create)(struct vm_loop *l, struct lws_context_creation_info *info);
	void (*run)(struct vm_loop *l);  /* until stop */
	void (*stop)(struct vm_loop *l); /* from a callback of the loop */
	void (*destroy)(struct vm_loop *l); /* after lws_context_destroy() */
};

struct vm_loop {
	const struct vm_loop_ops *ops;
	struct lws_context *ctx;
	void *impl; /* the back end's */
	bool stopped;
};

extern const struct vm_loop_ops vm_loop_poll_ops;
#ifdef VM_HAVE_LIBEV
extern const struct vm_loop_ops vm_loop_libev_ops;
#endif

/* The context on the loop `kind` asks for: "libev", "poll", or "auto"
 * (libev when built and its plugin loads, else poll; the fall-back is
 * logged).  -ENOSYS for a loop this build lacks, -EIO when libwebsockets
 * cannot create the context (the address is in use, say), with a reason. */
int vm_loop_new(const char *kind, struct lws_context_creation_info *info, struct vm_loop **out,
		char *why, size_t why_len);
static inline struct lws_context *vm_loop_context(const struct vm_loop *l)
{
	return l->ctx;
}

static inline const char *vm_loop_name(const struct vm_loop *l)
{
	return l->ops->name;
}

void vm_loop_run(struct vm_loop *l);
void vm_loop_stop(struct vm_loop *l);
/* Destroys the context too.  NULL is allowed. */
void vm_loop_free(struct vm_loop *l);

#endif
