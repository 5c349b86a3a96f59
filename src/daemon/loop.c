/* visemed — choosing the event loop (see loop.h). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "loop.h"

static int create(struct vm_loop *l, const struct vm_loop_ops *ops,
		  struct lws_context_creation_info *info)
{
	l->ops = ops;
	return ops->create(l, info);
}

int vm_loop_new(const char *kind, struct lws_context_creation_info *info, struct vm_loop **out,
		char *why, size_t why_len)
{
	struct vm_loop *l = calloc(1, sizeof *l);
	if (!l) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	int e = -ENOSYS;
	bool is_auto = !strcmp(kind, "auto");
#ifdef VM_HAVE_LIBEV
	if (is_auto || !strcmp(kind, "libev")) {
		e = create(l, &vm_loop_libev_ops, info);
		if (e < 0 && is_auto)
			fprintf(stderr, "visemed: starting on libev failed (no "
					"libwebsockets-evlib-ev, or the address); trying poll()\n");
	}
#endif
	if (e < 0 && (is_auto || !strcmp(kind, "poll")))
		e = create(l, &vm_loop_poll_ops, info);
	if (e < 0) {
		if (e == -ENOSYS)
			snprintf(why, why_len, "event_loop \"%s\": not in this build (poll%s)", kind,
#ifdef VM_HAVE_LIBEV
				 ", libev"
#else
				 ""
#endif
			);
		else
			snprintf(why, why_len, "cannot listen on %s:%d (in use, or not an address "
					       "of this machine?)",
				 info->iface ? info->iface : "*", info->port);
		free(l);
		return e;
	}
	*out = l;
	return 0;
}

void vm_loop_run(struct vm_loop *l)
{
	l->ops->run(l);
}

void vm_loop_stop(struct vm_loop *l)
{
	l->stopped = true;
	l->ops->stop(l);
}

void vm_loop_free(struct vm_loop *l)
{
	if (!l)
		return;
	if (l->ctx)
		lws_context_destroy(l->ctx);
	l->ops->destroy(l);
	free(l);
}
