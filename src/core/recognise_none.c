/* The phone recogniser of a build without PocketSphinx (meson option
 * recognise disabled, or libpocketsphinx-dev / libsoxr-dev missing): the
 * constructor says what to install, so that `visemed align` and a session
 * asking for recognition fail with a reason instead of at link time.  The
 * other functions are safe on anything a caller could hold (NULL only, as
 * no recogniser is ever made). */
#include <errno.h>
#include <stdio.h>

#include "visemed/recognise.h"

int vm_recogniser_new(const struct vm_recogniser_config *c, struct vm_recogniser **out, char *why,
		      size_t why_len)
{
	if (why && why_len)
		snprintf(why, why_len,
			 "this build has no phone recogniser (build with libpocketsphinx-dev)");
	return -ENOSYS;
}

void vm_recogniser_free(struct vm_recogniser *r)
{
}

int vm_recogniser_reset(struct vm_recogniser *r)
{
	return -ENOSYS;
}

int vm_recogniser_push_f32(struct vm_recogniser *r, const float *x, size_t n)
{
	return -ENOSYS;
}

int vm_recogniser_push_s16(struct vm_recogniser *r, const int16_t *x, size_t n)
{
	return -ENOSYS;
}

int vm_recogniser_finish(struct vm_recogniser *r)
{
	return -ENOSYS;
}

int vm_recogniser_next(struct vm_recogniser *r, struct vm_recognised *out)
{
	return 0;
}

double vm_recogniser_delay_s(const struct vm_recogniser *r)
{
	return 0.0;
}
