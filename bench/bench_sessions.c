/* visemed benchmarks — the analyser as the daemon runs it: N analysers at
 * once (one per session), each fed the same 16 kHz voiced signal in 20 ms
 * pieces, round robin, so that every push finds the others' state evicted
 * from the caches as with N live sessions.  Prints seconds of audio analysed
 * per CPU second and per analyser (x real time), and the CPU cost of
 * creating one (vm_analyser_new, which runs on the daemon's event loop at
 * each session's first `start`).
 *
 *   bench-sessions [-n ANALYSERS] [-s SECONDS_EACH] [-r RATE]
 *
 * See docs/ANALYSER.md ("Analyser kernels").  The machine may be shared and
 * noisy: compare builds alternately in one run, never against a figure.
 */
#include <getopt.h>

#define BENCH_NAME "bench-sessions"
#include "bench_common.h"
#include "visemed/analyser.h"

/* 10 s of a voiced speech-like signal: 12 harmonics of an F0 gliding
 * between 120 and 200 Hz, amplitude-modulated at 3.5 Hz (as bench/loadgen). */
static int16_t *make_signal(double rate, size_t n)
{
	int16_t *x = malloc(n * sizeof *x);
	if (!x)
		return NULL;
	double phase = 0.0;
	for (size_t i = 0; i < n; i++) {
		double t = (double)i / rate;
		double f0 = 160.0 + 40.0 * sin(2.0 * M_PI * 0.5 * t);
		phase += 2.0 * M_PI * f0 / rate;
		double s = 0.0;
		for (int h = 1; h <= 12; h++)
			s += sin(h * phase) / h;
		x[i] = (int16_t)lrint(3000.0 * s * (0.6 + 0.4 * sin(2.0 * M_PI * 3.5 * t)));
	}
	return x;
}

int main(int argc, char **argv)
{
	int n = 1000;
	double secs = 4.0, rate = 16000.0;
	int opt;
	while ((opt = getopt(argc, argv, "n:s:r:h")) != -1) {
		switch (opt) {
		case 'n':
			n = atoi(optarg);
			break;
		case 's':
			secs = atof(optarg);
			break;
		case 'r':
			rate = atof(optarg);
			break;
		default:
			fprintf(stderr, "usage: bench-sessions [-n ANALYSERS] [-s SECONDS_EACH] "
					"[-r RATE]\n");
			return opt == 'h' ? 0 : 2;
		}
	}
	if (n < 1 || !(secs > 0.0)) {
		fprintf(stderr, "bench-sessions: -n and -s must be positive\n");
		return 2;
	}
	size_t piece = (size_t)lrint(rate * 0.02), total = (size_t)lrint(rate * 10.0);
	int16_t *sig = make_signal(rate, total);
	struct vm_analyser **a = calloc((size_t)n, sizeof *a);
	if (!sig || !a)
		return 1;
	struct vm_analyser_config c;
	vm_analyser_config_init(&c, rate);
	double t0 = cpu_now();
	for (int i = 0; i < n; i++)
		if (vm_analyser_new(&c, &a[i]) < 0) {
			fprintf(stderr, "bench-sessions: vm_analyser_new failed\n");
			return 1;
		}
	double t_new = cpu_now() - t0;

	size_t pieces = (size_t)(secs / 0.02), at = 0;
	t0 = cpu_now();
	for (size_t k = 0; k < pieces; k++) {
		if (at + piece > total)
			at = 0;
		for (int i = 0; i < n; i++)
			vm_analyser_push_s16(a[i], sig + at, piece);
		at += piece;
	}
	double t_push = cpu_now() - t0;
	double audio_s = (double)pieces * 0.02;
	printf("bench-sessions: %d analysers at %.0f Hz, %.2f s of audio each in 20 ms pieces\n",
	       n, rate, audio_s);
	printf("  analysis: %.3f CPU s, %.0f x real time per analyser, %.1f us per second "
	       "of audio\n",
	       t_push, audio_s * n / t_push, t_push / (audio_s * n) * 1e6);
	printf("  creation: %.1f us per vm_analyser_new (the first builds the shared tables)\n",
	       t_new / n * 1e6);
	for (int i = 0; i < n; i++)
		vm_analyser_free(a[i]);
	free(a);
	free(sig);
	return 0;
}
