/* visemed — a socket's output queue where the system cannot tell it (see
 * sockstat.h). */
#include <errno.h>

#include "sockstat.h"

const char vm_sockstat_name[] = "none";

int vm_sockstat(int fd, struct vm_sockstat *out)
{
	(void)fd, (void)out;
	return -ENOSYS;
}
