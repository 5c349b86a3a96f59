/* The forced aligner of a build without PocketSphinx or libsoxr (meson
 * option recognise disabled, or libpocketsphinx-dev / libsoxr-dev missing):
 * the constructor says what to install, so that a program asking for
 * alignment fails with a reason instead of at link time.  The other
 * functions are safe on anything a caller could hold (NULL only, as no
 * aligner is ever made). */
#include <errno.h>
#include <stdio.h>

#include "visemed/align.h"

void vm_aligner_config_init(struct vm_aligner_config *c, double sample_rate_hz)
{
	if (!c)
		return;
	/* the PocketSphinx back end's defaults, so that a configuration
	 * written against either build reads the same */
	*c = (struct vm_aligner_config){.sample_rate_hz = sample_rate_hz};
}

int vm_aligner_new(const struct vm_aligner_config *c, struct vm_aligner **out, char *why,
		   size_t why_len)
{
	if (why && why_len)
		snprintf(why, why_len,
			 "this build has no forced aligner (build with libpocketsphinx-dev and "
			 "libsoxr-dev, and install pocketsphinx-en-us)");
	return -ENOSYS;
}

void vm_aligner_free(struct vm_aligner *a)
{
}

int vm_align(struct vm_aligner *a, const float *x, size_t n, const char *text,
	     struct vm_recognised **out, size_t *n_out, vm_align_warn_fn warn, void *arg, char *why,
	     size_t why_len)
{
	if (why && why_len)
		snprintf(why, why_len, "this build has no forced aligner");
	return -ENOSYS;
}

void vm_aligner_stats(const struct vm_aligner *a, struct vm_align_stats *out)
{
	if (out)
		*out = (struct vm_align_stats){0};
}
