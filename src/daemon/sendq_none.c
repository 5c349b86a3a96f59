/* visemed — batched frame writes in a build without io_uring (see
 * sendq.h): there is no queue, and the server writes each frame itself. */
#include <errno.h>
#include <stdio.h>

#include "sendq.h"

int vm_sendq_new(unsigned entries, vm_sendq_done_fn done, void *arg, struct vm_sendq **out,
		 char *why, size_t why_len)
{
	(void)entries, (void)done, (void)arg, (void)out;
	snprintf(why, why_len, "built without liburing");
	return -ENOSYS;
}

void vm_sendq_free(struct vm_sendq *q)
{
	(void)q;
}

void vm_sendq_add(struct vm_sendq *q, int fd, const void *buf, size_t len, void *tag)
{
	(void)q, (void)fd, (void)buf, (void)len, (void)tag;
}

void vm_sendq_flush(struct vm_sendq *q)
{
	(void)q;
}

unsigned long long vm_sendq_syscalls(const struct vm_sendq *q)
{
	(void)q;
	return 0;
}
