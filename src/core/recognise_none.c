/* The allphone recogniser of a build without PocketSphinx (meson option
 * recognise disabled, or libpocketsphinx-dev missing): the constructor says
 * what to install, so that asking for "allphone" fails with a reason
 * instead of at link time.  Nothing else is ever called (no recogniser is
 * made). */
#include <errno.h>
#include <stdio.h>

#include "recognise_backend.h"

static int none_make(const struct vm_recogniser_config *c, void **out, char *why, size_t why_len)
{
	(void)c;
	(void)out;
	if (why && why_len)
		snprintf(why, why_len, "this build has no allphone recogniser (build with "
				       "libpocketsphinx-dev, or use the spectral one)");
	return -ENOSYS;
}

const struct vm_recogniser_ops vm_recogniser_allphone_ops = {
	.name = "allphone",
	.make = none_make,
};
