/* visemed — the real FFT on FFTW 3 (single precision), the default back end
 * (see fft.h).
 *
 * Exactly the calls pitch.c made before the interface existed, so that its
 * results stay bit-identical: FFTW_ESTIMATE r2c and c2r plans, executed on
 * the caller's arrays with the new-array execute functions, arrays from
 * fftwf_malloc.
 */
#include <errno.h>
#include <fftw3.h>
#include <pthread.h>
#include <stdlib.h>

#include "fft.h"

_Static_assert(sizeof(struct vm_fft_cpx) == sizeof(fftwf_complex),
	       "struct vm_fft_cpx must have fftwf_complex's layout");

struct vm_fft {
	fftwf_plan fwd, inv;
};

/* FFTW's planner is not thread-safe: every plan of the library (the pitch
 * stage's, the spectral recogniser's) is made and destroyed under this. */
static pthread_mutex_t planner = PTHREAD_MUTEX_INITIALIZER;

int vm_fft_new(int n, struct vm_fft **out)
{
	if (n <= 0 || n % 2)
		return -EINVAL;
	struct vm_fft *f = calloc(1, sizeof *f);
	/* FFTW plans for the alignment of the arrays it is shown, and the
	 * new-array execute calls need the same alignment: arrays from
	 * fftwf_malloc, as the callers' are.  FFTW_ESTIMATE does not touch
	 * their contents, so they need no values and are freed at once. */
	float *in = fftwf_malloc(sizeof(float) * (size_t)n);
	float *res = fftwf_malloc(sizeof(float) * (size_t)n);
	fftwf_complex *spec = fftwf_malloc(sizeof(fftwf_complex) * ((size_t)n / 2 + 1));
	int rc = -ENOMEM;
	if (f && in && res && spec) {
		pthread_mutex_lock(&planner);
		f->fwd = fftwf_plan_dft_r2c_1d(n, in, spec, FFTW_ESTIMATE);
		f->inv = fftwf_plan_dft_c2r_1d(n, spec, res, FFTW_ESTIMATE);
		pthread_mutex_unlock(&planner);
		if (f->fwd && f->inv) {
			*out = f;
			f = NULL;
			rc = 0;
		}
	}
	vm_fft_free(f);
	fftwf_free(in);
	fftwf_free(res);
	fftwf_free(spec);
	return rc;
}

void vm_fft_free(struct vm_fft *f)
{
	if (!f)
		return;
	pthread_mutex_lock(&planner);
	if (f->fwd)
		fftwf_destroy_plan(f->fwd);
	if (f->inv)
		fftwf_destroy_plan(f->inv);
	pthread_mutex_unlock(&planner);
	free(f);
}

void vm_fft_forward(struct vm_fft *f, const float *in, struct vm_fft_cpx *out)
{
	/* FFTW's r2c takes a non-const input but, out of place and in one
	 * dimension, preserves it (FFTW_PRESERVE_INPUT is its default there). */
	fftwf_execute_dft_r2c(f->fwd, (float *)in, (fftwf_complex *)out);
}

void vm_fft_inverse(struct vm_fft *f, struct vm_fft_cpx *in, float *out)
{
	fftwf_execute_dft_c2r(f->inv, (fftwf_complex *)in, out);
}

void *vm_fft_array_alloc(size_t bytes)
{
	return fftwf_malloc(bytes);
}

void vm_fft_array_free(void *p)
{
	fftwf_free(p);
}
