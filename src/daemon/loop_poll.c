/* visemed — libwebsockets' own poll() loop (see loop.h). */
#include <errno.h>

#include "loop.h"

static int create(struct vm_loop *l, struct lws_context_creation_info *info)
{
	l->ctx = lws_create_context(info);
	return l->ctx ? 0 : -EIO;
}

static void run(struct vm_loop *l)
{
	while (!l->stopped)
		if (lws_service(l->ctx, 0) < 0)
			break;
}

static void stop(struct vm_loop *l)
{
	lws_cancel_service(l->ctx); /* wake the poll() up to see `stopped` */
}

static void destroy(struct vm_loop *l)
{
	(void)l;
}

const struct vm_loop_ops vm_loop_poll_ops = {"poll", create, run, stop, destroy};
