/* visemed — systemd notification (see notify.h). */
#include <stdlib.h>

#include "notify.h"

#ifdef VM_HAVE_SYSTEMD
#include <systemd/sd-daemon.h>
#endif

struct vm_notify {
	int64_t interval_ns; /* 0: no watchdog */
	int64_t next_ns;
};

struct vm_notify *vm_notify_new(void)
{
	struct vm_notify *n = calloc(1, sizeof *n);
#ifdef VM_HAVE_SYSTEMD
	uint64_t usec = 0;
	if (n && sd_watchdog_enabled(0, &usec) > 0)
		n->interval_ns = (int64_t)usec * 1000 / 2;
#endif
	return n;
}

void vm_notify_ready(struct vm_notify *n)
{
	(void)n;
#ifdef VM_HAVE_SYSTEMD
	sd_notify(0, "READY=1\nSTATUS=serving");
#endif
}

void vm_notify_stopping(struct vm_notify *n)
{
	(void)n;
#ifdef VM_HAVE_SYSTEMD
	sd_notify(0, "STOPPING=1");
#endif
}

void vm_notify_watchdog(struct vm_notify *n, int64_t now_ns)
{
	if (!n || !n->interval_ns || now_ns < n->next_ns)
		return;
	n->next_ns = now_ns + n->interval_ns;
#ifdef VM_HAVE_SYSTEMD
	sd_notify(0, "WATCHDOG=1");
#endif
}

void vm_notify_free(struct vm_notify *n)
{
	free(n);
}
