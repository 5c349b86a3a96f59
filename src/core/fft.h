/* visemed — the real FFT under the pitch stage's autocorrelation (internal
 * to the analyser).
 *
 * One interface, two back ends, exactly one compiled (meson option `fft`):
 * fft_fftw.c (FFTW 3, GPL-2+, the default) and fft_kiss.c (KissFFT,
 * BSD-3-Clause), so that a program embedding libvisemed can choose a
 * permissive licence without pitch.c knowing which it got.
 *
 * Conventions, the same for both back ends (FFTW's):
 * - forward: X[k] = sum_j x[j] exp(-2 pi i j k / n), k = 0 .. n/2, unscaled;
 * - inverse: x[j] = sum_k X[k] exp(+2 pi i j k / n) over all n bins, the
 *   upper half taken as the conjugate of the lower, unscaled; the imaginary
 *   parts of X[0] and X[n/2] are ignored.
 * So inverse(forward(x)) = n x.  pitch.c divides every autocorrelation by
 * its own lag 0, which cancels the factor; a back end that scaled by 1/n in
 * either direction would still have to keep the two transforms consistent.
 *
 * The arrays are the caller's, from vm_fft_alloc(): FFTW's SIMD code needs
 * the alignment its planner saw, which its own allocator guarantees.  Input
 * and output are distinct arrays.  The forward transform leaves its input
 * unchanged (pitch.c relies on that: the zero padding of a frame is written
 * once); the inverse may overwrite its input.
 *
 * A plan carries scratch space (KissFFT's), so it runs on one thread at a
 * time; pitch.c shares plans only among the analysers of one thread.
 * Making and freeing plans may happen on any thread (fft_fftw.c serialises
 * FFTW's planner).
 */
#ifndef VISEMED_FFT_H
#define VISEMED_FFT_H

#include <stddef.h>

/* One complex bin: two floats, the layout of fftwf_complex and of
 * kiss_fft_cpx, so the back ends pass it through without copying. */
struct vm_fft_cpx {
	float re, im;
};

/* A real transform of one size in both directions. */
struct vm_fft;

/* Makes the plan for size n (even, > 0; a power of two is fastest in both
 * back ends).  Returns 0 and stores it in *out, or -EINVAL (bad n) or
 * -ENOMEM, leaving *out untouched.  Allocates everything the transforms
 * will need. */
int vm_fft_new(int n, struct vm_fft **out);
/* NULL is allowed. */
void vm_fft_free(struct vm_fft *f);

/* out[0 .. n/2] = forward transform of in[0 .. n-1].  [RT] */
void vm_fft_forward(struct vm_fft *f, const float *in, struct vm_fft_cpx *out);
/* out[0 .. n-1] = inverse transform of in[0 .. n/2]; in may be overwritten.
 * [RT] */
void vm_fft_inverse(struct vm_fft *f, struct vm_fft_cpx *in, float *out);

/* An array for the transforms, aligned as the back end needs; NULL on
 * ENOMEM.  Free it with vm_fft_array_free() (NULL allowed). */
void *vm_fft_array_alloc(size_t bytes);
void vm_fft_array_free(void *p);

#endif
