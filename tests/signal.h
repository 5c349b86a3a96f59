/* Test signals: deterministic generators shared by the test programs. */
#ifndef VISEMED_TEST_SIGNAL_H
#define VISEMED_TEST_SIGNAL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

static inline float *sig_alloc(size_t n)
{
	float *x = calloc(n ? n : 1, sizeof *x);
	if (!x)
		abort();
	return x;
}

static inline float *sig_sine(double rate, double seconds, double f0, double amp)
{
	size_t n = (size_t)(rate * seconds);
	float *x = sig_alloc(n);
	for (size_t i = 0; i < n; i++)
		x[i] = (float)(amp * sin(2.0 * M_PI * f0 * (double)i / rate));
	return x;
}

/* Band-limited sawtooth: harmonics up to 0.45 * rate, amplitude 1/k. */
static inline float *sig_sawtooth(double rate, double seconds, double f0, double amp)
{
	size_t n = (size_t)(rate * seconds);
	float *x = sig_alloc(n);
	int kmax = (int)(0.45 * rate / f0);
	for (size_t i = 0; i < n; i++) {
		double t = (double)i / rate, s = 0.0;
		for (int k = 1; k <= kmax; k++)
			s += sin(2.0 * M_PI * k * f0 * t) / k;
		x[i] = (float)(amp * 0.55 * s);
	}
	return x;
}

/* Band-limited pulse train: equal-amplitude cosine harmonics. */
static inline float *sig_pulses(double rate, double seconds, double f0, double amp)
{
	size_t n = (size_t)(rate * seconds);
	float *x = sig_alloc(n);
	int kmax = (int)(0.45 * rate / f0);
	for (size_t i = 0; i < n; i++) {
		double t = (double)i / rate, s = 0.0;
		for (int k = 1; k <= kmax; k++)
			s += cos(2.0 * M_PI * k * f0 * t);
		x[i] = (float)(amp * s / kmax);
	}
	return x;
}

/* Uniform white noise from a fixed LCG (same on every machine). */
static inline float *sig_noise(double rate, double seconds, double amp, uint32_t seed)
{
	size_t n = (size_t)(rate * seconds);
	float *x = sig_alloc(n);
	uint32_t s = seed;
	for (size_t i = 0; i < n; i++) {
		s = s * 1664525u + 1013904223u;
		x[i] = (float)(amp * ((double)(s >> 8) / 8388608.0 - 1.0));
	}
	return x;
}

/* Exponential sweep from f0 to f1: instantaneous frequency f0 (f1/f0)^(t/T). */
static inline float *sig_sweep(double rate, double seconds, double f0, double f1, double amp)
{
	size_t n = (size_t)(rate * seconds);
	float *x = sig_alloc(n);
	double k = log(f1 / f0) / seconds;
	for (size_t i = 0; i < n; i++) {
		double t = (double)i / rate;
		double phase = 2.0 * M_PI * f0 * (exp(k * t) - 1.0) / k;
		x[i] = (float)(amp * sin(phase));
	}
	return x;
}

static inline double sweep_freq(double seconds, double f0, double f1, double t)
{
	return f0 * pow(f1 / f0, t / seconds);
}

#endif
