/* visemed — a TCP socket's output queue, as the kernel knows it.  Back
 * ends, one compiled: sockstat_linux.c (SIOCOUTQNSD and tcp_info) and
 * sockstat_none.c (portable builds: nothing known, and the server judges a
 * client by its own queues alone). */
#ifndef VISEMED_SOCKSTAT_H
#define VISEMED_SOCKSTAT_H

#include <stdint.h>

struct vm_sockstat {
	/* bytes written that the kernel could not send yet: the peer's
	 * receive window is closed (it does not read) or the path is slow */
	uint32_t unsent;
	uint64_t acked; /* bytes the peer has acknowledged so far (when unsent) */
};

/* 0, or a negative errno (-ENOSYS: this build cannot tell). */
int vm_sockstat(int fd, struct vm_sockstat *out);

/* What the back end reads, for the log: "SIOCOUTQNSD" or "none". */
extern const char vm_sockstat_name[];

#endif
