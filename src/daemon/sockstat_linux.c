/* visemed — what the kernel knows of a TCP connection's output, for telling
 * a client that stopped reading from one that is merely behind.  Kept apart
 * from server.c: <linux/tcp.h> (tcpi_bytes_acked) and glibc's
 * <netinet/tcp.h>, which libwebsockets pulls in, cannot share a file.
 */
#include <errno.h>
#include <linux/sockios.h>
#include <linux/tcp.h>
#include <netinet/in.h>
#include <sys/ioctl.h>
#include <sys/socket.h>

#include "sockstat.h"

const char vm_sockstat_name[] = "SIOCOUTQNSD";

int vm_sockstat(int fd, struct vm_sockstat *out)
{
	int unsent = 0;
	if (ioctl(fd, SIOCOUTQNSD, &unsent) < 0)
		return -errno;
	out->unsent = (uint32_t)unsent;
	out->acked = 0;
	if (unsent == 0)
		return 0;
	struct tcp_info ti;
	socklen_t len = sizeof ti;
	if (getsockopt(fd, IPPROTO_TCP, TCP_INFO, &ti, &len) < 0)
		return -errno;
	out->acked = ti.tcpi_bytes_acked;
	return 0;
}
