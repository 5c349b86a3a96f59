/* visemed — capture in a build without PortAudio (see capture.h): there is
 * no device to open, and saying so is the whole job. */
#include <errno.h>
#include <stdio.h>

#include "capture.h"

static const char no_portaudio[] = "this build has no PortAudio (build with portaudio19-dev)";

int vm_capture_new(const char *device, double rate_hz, double retry_s, struct vm_capture **out,
		   char *why, size_t why_len)
{
	(void)device, (void)rate_hz, (void)retry_s, (void)out;
	snprintf(why, why_len, "%s", no_portaudio);
	return -ENOSYS;
}

void vm_capture_free(struct vm_capture *c)
{
	(void)c;
}

size_t vm_capture_poll(struct vm_capture *c, int64_t now_ns, float *out, size_t cap, bool *up)
{
	(void)c, (void)now_ns, (void)out, (void)cap;
	*up = false;
	return 0;
}

uint64_t vm_capture_overruns(struct vm_capture *c)
{
	(void)c;
	return 0;
}

int vm_capture_list(FILE *out)
{
	(void)out;
	fprintf(stderr, "visemed devices: %s\n", no_portaudio);
	return -ENOSYS;
}
