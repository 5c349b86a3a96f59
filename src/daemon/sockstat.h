/* visemed — a TCP socket's output queue (Linux). */
#ifndef VISEMED_SOCKSTAT_H
#define VISEMED_SOCKSTAT_H

#include <stdint.h>

struct vm_sockstat {
	/* bytes written that the kernel could not send yet: the peer's
	 * receive window is closed (it does not read) or the path is slow */
	uint32_t unsent;
	uint64_t acked; /* bytes the peer has acknowledged so far (when unsent) */
};

/* 0, or -1 with errno (not a TCP socket). */
int vm_sockstat(int fd, struct vm_sockstat *out);

#endif
