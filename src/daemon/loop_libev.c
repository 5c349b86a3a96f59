/* visemed — libwebsockets on a libev loop of ours (see loop.h). */
#include <errno.h>

#include <ev.h>

#include "loop.h"

static int create(struct vm_loop *l, struct lws_context_creation_info *info)
{
	struct ev_loop *loop = ev_loop_new(EVFLAG_AUTO | EVFLAG_NOSIGMASK);
	if (!loop)
		return -ENOMEM;
	static void *foreign[1];
	foreign[0] = loop;
	struct lws_context_creation_info mine = *info;
	mine.options |= LWS_SERVER_OPTION_LIBEV;
	mine.foreign_loops = foreign;
	l->ctx = lws_create_context(&mine);
	if (!l->ctx) {
		ev_loop_destroy(loop);
		return -EIO;
	}
	l->impl = loop;
	return 0;
}

static void run(struct vm_loop *l)
{
	ev_run(l->impl, 0);
}

static void stop(struct vm_loop *l)
{
	ev_break(l->impl, EVBREAK_ALL);
}

static void destroy(struct vm_loop *l)
{
	ev_loop_destroy(l->impl);
}

const struct vm_loop_ops vm_loop_libev_ops = {"libev", create, run, stop, destroy};
