/* visemed — VMC sinks in a build without liblo (sink.h): configuring one is
 * an error that says what to install. */
#include <errno.h>
#include <stdio.h>

#include "sink.h"

static int vmc_sets(const struct vm_sink_config *c, const char **names)
{
	names[0] = c->output[0] ? c->output : "vrm0";
	return 1;
}

static int vmc_open(const struct vm_sink_config *c, const char *where,
		    const struct vm_sink_env *env, void **impl, char *why, size_t why_len)
{
	(void)c, (void)env, (void)impl;
	snprintf(why, why_len, "%s.type: this build has no VMC protocol (build with liblo-dev)",
		 where);
	return -ENOSYS;
}

static int vmc_bind(void *impl, const struct vm_retarget *const *sets, int n, char *why,
		    size_t why_len)
{
	(void)impl, (void)sets, (void)n, (void)why, (void)why_len;
	return 0;
}

static void vmc_frame(void *impl, const float *const *values, uint64_t k)
{
	(void)impl, (void)values, (void)k;
}

static void vmc_close(void *impl)
{
	(void)impl;
}

const struct vm_sink_backend vm_sink_vmc = {
	.type = "vmc",
	.sets = vmc_sets,
	.open = vmc_open,
	.bind = vmc_bind,
	.frame = vmc_frame,
	.close = vmc_close,
};
