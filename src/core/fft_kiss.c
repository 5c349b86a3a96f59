/* visemed — the real FFT on KissFFT (float build, BSD-3-Clause), the back
 * end of `meson setup -Dfft=kissfft` (see fft.h).
 *
 * kiss_fftr() and kiss_fftri() follow FFTW's conventions (unscaled, the
 * half spectrum of n/2 + 1 bins), so pitch.c needs no change of scale.
 * Each direction has its own configuration, which holds the twiddles and a
 * scratch buffer of n/2 bins (the inner complex FFT of n/2 points always
 * runs between that buffer and the caller's array, never in place, which in
 * KissFFT would mean a temporary buffer); nothing is allocated while
 * transforming, provided that n/2 has no prime factor above 5 (see
 * vm_fft_new()).
 */
#include <errno.h>
#include <stdlib.h>

#include <kiss_fftr.h>

#include "fft.h"

_Static_assert(sizeof(struct vm_fft_cpx) == sizeof(kiss_fft_cpx),
	       "struct vm_fft_cpx must have kiss_fft_cpx's layout");

struct vm_fft {
	kiss_fftr_cfg fwd, inv;
};

/* A configuration in memory of our own: asked for its size first, so that
 * the allocation is this library's malloc and its free, whatever
 * KISS_FFT_MALLOC the shared library was built with.  NULL on ENOMEM. */
static kiss_fftr_cfg cfg_new(int n, int inverse)
{
	size_t len = 0;
	kiss_fftr_alloc(n, inverse, NULL, &len);
	if (!len)
		return NULL;
	void *mem = malloc(len);
	if (!mem)
		return NULL;
	kiss_fftr_cfg c = kiss_fftr_alloc(n, inverse, mem, &len);
	if (!c)
		free(mem);
	return c;
}

int vm_fft_new(int n, struct vm_fft **out)
{
	if (n <= 0 || n % 2)
		return -EINVAL;
	/* KissFFT's butterflies for radices other than 2, 3, 4 and 5 take
	 * scratch from the heap on every call, which an [RT] transform must
	 * not: refuse those sizes rather than allocate later. */
	int m = n / 2;
	for (int q = 2; q <= 5; q++)
		while (m % q == 0)
			m /= q;
	if (m != 1)
		return -EINVAL;
	struct vm_fft *f = calloc(1, sizeof *f);
	if (!f)
		return -ENOMEM;
	f->fwd = cfg_new(n, 0);
	f->inv = cfg_new(n, 1);
	if (!f->fwd || !f->inv) {
		vm_fft_free(f);
		return -ENOMEM;
	}
	*out = f;
	return 0;
}

void vm_fft_free(struct vm_fft *f)
{
	if (!f)
		return;
	free(f->fwd);
	free(f->inv);
	free(f);
}

void vm_fft_forward(struct vm_fft *f, const float *in, struct vm_fft_cpx *out)
{
	kiss_fftr(f->fwd, in, (kiss_fft_cpx *)out);
}

void vm_fft_inverse(struct vm_fft *f, struct vm_fft_cpx *in, float *out)
{
	kiss_fftri(f->inv, (const kiss_fft_cpx *)in, out);
}

/* KissFFT needs only a float's alignment, which malloc gives. */
void *vm_fft_array_alloc(size_t bytes)
{
	return malloc(bytes ? bytes : 1);
}

void vm_fft_array_free(void *p)
{
	free(p);
}
