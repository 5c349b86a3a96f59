/* visemed — the io_uring back end of batched frame writes (see sendq.h). */
#include <errno.h>
#include <stdio.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

#include "sendq.h"

#include <liburing.h>

struct vm_sendq {
	struct io_uring ring;
	unsigned queued; /* prepared, not yet submitted */
	vm_sendq_done_fn done;
	void *arg;
	unsigned long long syscalls;
};

int vm_sendq_new(unsigned entries, vm_sendq_done_fn done, void *arg, struct vm_sendq **out,
		 char *why, size_t why_len)
{
	struct vm_sendq *q = calloc(1, sizeof *q);
	if (!q) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	int rc = io_uring_queue_init(entries, &q->ring, 0);
	if (rc < 0) {
		snprintf(why, why_len, "io_uring: %s", strerror(-rc));
		free(q);
		return rc;
	}
	struct io_uring_probe *p = io_uring_get_probe_ring(&q->ring);
	bool can_send = p && io_uring_opcode_supported(p, IORING_OP_SEND);
	io_uring_free_probe(p);
	if (!can_send) {
		snprintf(why, why_len, "io_uring: this kernel has no IORING_OP_SEND");
		io_uring_queue_exit(&q->ring);
		free(q);
		return -ENOSYS;
	}
	q->done = done;
	q->arg = arg;
	*out = q;
	return 0;
}

void vm_sendq_free(struct vm_sendq *q)
{
	if (!q)
		return;
	vm_sendq_flush(q);
	io_uring_queue_exit(&q->ring);
	free(q);
}

void vm_sendq_add(struct vm_sendq *q, int fd, const void *buf, size_t len, void *tag)
{
	struct io_uring_sqe *sqe = io_uring_get_sqe(&q->ring);
	if (!sqe) {
		vm_sendq_flush(q);
		sqe = io_uring_get_sqe(&q->ring); /* the ring is empty now */
	}
	/* MSG_DONTWAIT: a full socket answers -EAGAIN at once instead of
	 * waiting inside io_uring, so every result is known when the
	 * submission returns. */
	io_uring_prep_send(sqe, fd, buf, len, MSG_DONTWAIT | MSG_NOSIGNAL);
	io_uring_sqe_set_data(sqe, tag);
	q->queued++;
}

/* Reports what has completed; returns how many sends that was. */
static unsigned reap(struct vm_sendq *q)
{
	struct io_uring_cqe *cqe;
	unsigned head, seen = 0, n = 0;
	io_uring_for_each_cqe(&q->ring, head, cqe)
	{
		void *tag = io_uring_cqe_get_data(cqe);
		if (tag) { /* NULL: a no-op left by give_back() */
			q->done(tag, cqe->res, q->arg);
			n++;
		}
		seen++;
	}
	io_uring_cq_advance(&q->ring, seen);
	return n;
}

/* The submission failed (the kernel short of memory): the sends it did not
 * take are reported as not sent (-EAGAIN: their frames wait like any
 * other), and become no-ops so that a later submission cannot send them. */
static void give_back(struct vm_sendq *q)
{
	struct io_uring_sq *sq = &q->ring.sq;
	for (unsigned p = *sq->khead; p != *sq->ktail; p++) {
		struct io_uring_sqe *sqe = &sq->sqes[sq->array[p & sq->ring_mask]];
		void *tag = (void *)(uintptr_t)sqe->user_data;
		io_uring_prep_nop(sqe);
		io_uring_sqe_set_data(sqe, NULL);
		if (tag)
			q->done(tag, -EAGAIN, q->arg);
	}
}

void vm_sendq_flush(struct vm_sendq *q)
{
	unsigned want = q->queued;
	if (!want)
		return;
	q->queued = 0;
	/* One call submits them all; the sends being non-blocking, their
	 * completions are posted before it returns.  Waiting is only for a
	 * kernel that hands some to a worker all the same. */
	q->syscalls++;
	int rc = io_uring_submit(&q->ring);
	unsigned submitted = rc > 0 ? (unsigned)rc : 0;
	if (submitted < want)
		give_back(q);
	unsigned got = reap(q);
	while (got < submitted) {
		struct io_uring_cqe *cqe;
		q->syscalls++;
		int w = io_uring_wait_cqe(&q->ring, &cqe);
		if (w < 0 && w != -EINTR)
			break;
		got += reap(q);
	}
}

unsigned long long vm_sendq_syscalls(const struct vm_sendq *q)
{
	return q->syscalls;
}
