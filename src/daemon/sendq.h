/* visemed — the frames of one tick, written to their sockets in one system
 * call (Linux io_uring).
 *
 * A paced frame is one small write to one socket; at 60 Hz and hundreds of
 * sessions the daemon spends more on entering the kernel than on the frames
 * (a send() is ~1 µs of entry and exit on a virtual machine, before any TCP
 * work).  The tick queues each frame here and submits them all together;
 * every send is non-blocking (MSG_DONTWAIT), so it completes inside the
 * submission and its result is known before the tick goes on.
 *
 * Back ends, one compiled: sendq_uring.c (liburing) and sendq_none.c.  In a
 * build without liburing, or when the kernel refuses io_uring
 * (kernel.io_uring_disabled, a seccomp filter), vm_sendq_new() fails and the
 * caller writes each frame itself.
 */
#ifndef VISEMED_SENDQ_H
#define VISEMED_SENDQ_H

#include <stdbool.h>
#include <stddef.h>

struct vm_sendq;

/* The result of one queued send: bytes written (possibly fewer than asked),
 * or -errno (-EAGAIN: the socket took nothing). */
typedef void (*vm_sendq_done_fn)(void *tag, int result, void *arg);

/* A queue of up to `entries` sends whose results go to done(tag, result,
 * arg).  -ENOSYS (or the kernel's error) when io_uring is unavailable, with
 * the reason for the log. */
int vm_sendq_new(unsigned entries, vm_sendq_done_fn done, void *arg, struct vm_sendq **out,
		 char *why, size_t why_len);
void vm_sendq_free(struct vm_sendq *q);

/* Queues len bytes at buf for socket fd.  buf must stay unchanged until its
 * result is reported: at the next vm_sendq_flush(), or in this call when the
 * queue was full (it is flushed first). */
void vm_sendq_add(struct vm_sendq *q, int fd, const void *buf, size_t len, void *tag);

/* Submits every queued send and reports each result to done() (in no
 * particular order). */
void vm_sendq_flush(struct vm_sendq *q);

/* The io_uring_enter() calls the sends have taken so far, for /metrics. */
unsigned long long vm_sendq_syscalls(const struct vm_sendq *q);

#endif
