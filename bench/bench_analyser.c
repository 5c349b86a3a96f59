/* visemed — analyser speed benchmark (issue 2).
 *
 * Measures how many seconds of audio are analysed per second of CPU time
 * (clock_gettime(CLOCK_PROCESS_CPUTIME_ID), one thread, so one core) by the
 * visemed analyser and, side by side on the same samples in the same run, by
 * aubio's "yinfft" pitch detector, at 16 kHz and 48 kHz.
 *
 *   bench-analyser [-t SECONDS] [-n TRIALS] [-r RATE,...] [-c MS] [FILE.wav ...]
 *
 * Each input is read with libsndfile (mixed down to mono if needed) and
 * converted to every benchmark rate with a windowed-sinc resampler, outside
 * the timed code.  Without files a built-in set of two synthetic speech-like
 * signals (harmonic source with gliding F0 through formant resonances,
 * fricative noise, pauses) is generated directly at each rate.
 *
 * Both analysers are fed the stream in 10 ms pieces, as a live capture would
 * (-c changes the piece size for ours):
 *   ours:  vm_analyser_reset(), vm_analyser_push_f32() per 10 ms,
 *          vm_analyser_frame() for every frame that became ready,
 *          vm_analyser_finish() and the remaining frames;
 *   aubio: aubio_pitch_do() per 10 ms hop (hop = 160 @ 16 kHz, 480 @ 48 kHz),
 *          aubio_pitch_get_confidence(); buffer 1024 samples @ 16 kHz
 *          (64 ms), 2048 @ 48 kHz (42.7 ms), i.e. the next power of two of
 *          at least 40 ms, the length of our pitch window (3 / 75 Hz);
 *          unit Hz, default tolerance and silence threshold.
 * aubio computes only pitch; ours also computes intensity.  Object creation
 * (vm_analyser_new + vm_analyser_free, new_aubio_pitch + del_aubio_pitch) is
 * timed on its own and not included in the per-audio figures.
 *
 * A measurement repeats its run until at least -t CPU seconds (default 1)
 * have been spent, after one untimed warm-up run; each one is done -n times
 * (default 3), alternating ours and aubio, and the median is reported with
 * the spread (max - min) / median.
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <aubio/aubio.h>
#include <sndfile.h>

#include "visemed/analyser.h"

#define BENCH_NAME "bench-analyser"
#include "bench_common.h"

/* Set by bench/meson.build. */
#ifndef BENCH_BUILD
#define BENCH_BUILD "unknown build"
#endif
#ifndef BENCH_AUBIO_VERSION
#define BENCH_AUBIO_VERSION "?"
#endif

#define MAX_RATES 8
#define MAX_TRIALS 15

static volatile double sink; /* keeps the results alive */

static double bessel_i0(double x)
{
	double sum = 1.0, term = 1.0, q = x * x / 4.0;
	for (int k = 1; k < 300; k++) {
		term *= q / ((double)k * k);
		sum += term;
		if (term < sum * 1e-17)
			break;
	}
	return sum;
}

/* Windowed-sinc (Kaiser, beta 9, 32 zero crossings each side) conversion of
 * in to rate `to`.  Not timed; quality well beyond what pitch needs. */
#define KAISER_TABLE 4096
static void resample(const struct audio *in, double to, struct audio *out)
{
	*out = (struct audio){0};
	snprintf(out->name, sizeof out->name, "%s", in->name);
	out->rate = to;
	if (to == in->rate) {
		out->n = in->n;
		out->x = xmalloc(in->n * sizeof *out->x);
		memcpy(out->x, in->x, in->n * sizeof *out->x);
		return;
	}
	double ratio = to / in->rate;
	double fc = (ratio < 1.0 ? ratio : 1.0) * 0.97; /* of the input Nyquist */
	const int zc = 32;
	double half = zc / fc; /* input samples on each side */
	const double beta = 9.0, i0b = bessel_i0(beta);
	static double kaiser[KAISER_TABLE + 2];
	for (int i = 0; i <= KAISER_TABLE + 1; i++) {
		double u = (double)i / KAISER_TABLE;
		kaiser[i] = bessel_i0(beta * sqrt(fmax(0.0, 1.0 - u * u))) / i0b;
	}
	out->n = (size_t)floor((double)in->n * ratio);
	out->x = xmalloc(out->n * sizeof *out->x);
	for (size_t j = 0; j < out->n; j++) {
		double t = (double)j / ratio;
		long k0 = (long)ceil(t - half), k1 = (long)floor(t + half);
		double acc = 0.0;
		for (long k = k0; k <= k1; k++) {
			if (k < 0 || (size_t)k >= in->n)
				continue;
			double d = t - (double)k, u = fabs(d) / half * KAISER_TABLE;
			int iu = (int)u;
			if (iu > KAISER_TABLE)
				continue;
			double w = kaiser[iu] + (u - iu) * (kaiser[iu + 1] - kaiser[iu]);
			double arg = M_PI * fc * d;
			double h = fabs(arg) < 1e-12 ? fc : fc * sin(arg) / arg;
			acc += in->x[k] * h * w;
		}
		out->x[j] = (float)acc;
	}
}

/* ---- the two analysers ---- */

struct ours_run {
	struct vm_analyser *a;
	size_t hop;
	size_t frames, voiced;
};

static void ours_once(struct ours_run *r, const struct audio *au)
{
	struct vm_analyser *a = r->a;
	struct vm_track_frame t;
	size_t done = 0, voiced = 0;
	double acc = 0.0;
	vm_analyser_reset(a);
	for (size_t i = 0; i < au->n; i += r->hop) {
		size_t k = au->n - i < r->hop ? au->n - i : r->hop;
		vm_analyser_push_f32(a, au->x + i, k);
		for (; done < vm_analyser_frames_ready(a); done++) {
			vm_analyser_frame(a, done, &t);
			acc += t.f0_hz + t.intensity_db;
			voiced += t.voiced;
		}
	}
	vm_analyser_finish(a);
	for (; done < vm_analyser_frames_ready(a); done++) {
		vm_analyser_frame(a, done, &t);
		acc += t.f0_hz + t.intensity_db;
		voiced += t.voiced;
	}
	r->frames = done;
	r->voiced = voiced;
	sink += acc;
}

struct aubio_run {
	aubio_pitch_t *p;
	fvec_t *in, *out;
	size_t hop, buf;
	size_t frames, voiced;
};

static void aubio_once(struct aubio_run *r, const struct audio *au)
{
	double acc = 0.0;
	size_t frames = 0, voiced = 0;
	smpl_t *d = fvec_get_data(r->in);
	for (size_t i = 0; i < au->n; i += r->hop) {
		size_t k = au->n - i < r->hop ? au->n - i : r->hop;
		memcpy(d, au->x + i, k * sizeof *d);
		if (k < r->hop)
			memset(d + k, 0, (r->hop - k) * sizeof *d);
		aubio_pitch_do(r->p, r->in, r->out);
		float f = fvec_get_sample(r->out, 0);
		float conf = aubio_pitch_get_confidence(r->p);
		acc += f + conf;
		voiced += f > 0.0f;
		frames++;
	}
	r->frames = frames;
	r->voiced = voiced;
	sink += acc;
}

static size_t aubio_buf_for(double rate)
{
	/* Next power of two of at least 40 ms: 1024 @ 16 kHz, 2048 @ 48 kHz. */
	size_t b = 256;
	while ((double)b < 0.04 * rate)
		b *= 2;
	return b;
}

/* ---- timing ---- */

enum which { OURS, AUBIO };

struct ctx {
	struct ours_run ours;
	struct aubio_run aub;
	const struct audio *au;
};

static void run_once(struct ctx *c, enum which w)
{
	if (w == OURS)
		ours_once(&c->ours, c->au);
	else
		aubio_once(&c->aub, c->au);
}

/* Audio seconds per CPU second, over at least min_cpu CPU seconds. */
static double measure(struct ctx *c, enum which w, double min_cpu)
{
	double dur = (double)c->au->n / c->au->rate;
	long reps = 0;
	double t0 = cpu_now(), t;
	do {
		run_once(c, w);
		reps++;
		t = cpu_now() - t0;
	} while (t < min_cpu);
	return dur * (double)reps / t;
}

struct stat {
	double median, spread;
};

static struct stat summarise(double *v, int n)
{
	double s[MAX_TRIALS];
	memcpy(s, v, (size_t)n * sizeof *s);
	qsort(s, (size_t)n, sizeof *s, cmp_double);
	struct stat st;
	st.median = n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
	st.spread = (s[n - 1] - s[0]) / st.median;
	return st;
}

/* Mean CPU microseconds for creating and freeing one analyser. */
static double creation_us(double rate, enum which w, double min_cpu)
{
	struct vm_analyser_config cfg;
	vm_analyser_config_init(&cfg, rate);
	size_t hop = (size_t)lround(0.01 * rate), buf = aubio_buf_for(rate);
	long reps = 0;
	double t0 = cpu_now(), t;
	do {
		if (w == OURS) {
			struct vm_analyser *a;
			if (vm_analyser_new(&cfg, &a) < 0) {
				fprintf(stderr, "bench-analyser: vm_analyser_new failed\n");
				exit(1);
			}
			vm_analyser_free(a);
		} else {
			aubio_pitch_t *p = new_aubio_pitch("yinfft", (uint_t)buf, (uint_t)hop,
							   (uint_t)rate);
			if (!p) {
				fprintf(stderr, "bench-analyser: new_aubio_pitch failed\n");
				exit(1);
			}
			del_aubio_pitch(p);
		}
		reps++;
		t = cpu_now() - t0;
	} while (t < min_cpu);
	return 1e6 * t / (double)reps;
}

static int parse_rates(const char *s, double *rates)
{
	int n = 0;
	char *copy = strdup(s), *save = NULL;
	for (char *tok = strtok_r(copy, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
		char *end;
		double r = strtod(tok, &end);
		if (*end || r < 8000.0 || r > 48000.0 || n == MAX_RATES) {
			free(copy);
			return -1;
		}
		rates[n++] = r;
	}
	free(copy);
	return n;
}

static const char usage[] =
	"usage: bench-analyser [-t SECONDS] [-n TRIALS] [-r RATE,...] [-c MS] [FILE.wav ...]\n"
	"  -t SECONDS   minimum CPU time per measurement (default 1)\n"
	"  -n TRIALS    measurements per analyser, file and rate; median reported\n"
	"               (default 3, at most 15)\n"
	"  -r RATES     comma-separated sample rates (default 16000,48000)\n"
	"  -c MS        size of the pieces pushed into our analyser (default 10;\n"
	"               aubio always takes 10 ms hops)\n"
	"Without files, two built-in synthetic speech-like signals are used.\n";

int main(int argc, char **argv)
{
	double min_cpu = 1.0, rates[MAX_RATES] = {16000.0, 48000.0}, push_ms = 10.0;
	int n_rates = 2, trials = 3, c;
	while ((c = getopt(argc, argv, "t:n:r:c:h")) != -1) {
		switch (c) {
		case 't':
			min_cpu = atof(optarg);
			break;
		case 'n':
			trials = atoi(optarg);
			break;
		case 'r':
			n_rates = parse_rates(optarg, rates);
			break;
		case 'c':
			push_ms = atof(optarg);
			break;
		case 'h':
			fputs(usage, stdout);
			return 0;
		default:
			fputs(usage, stderr);
			return 2;
		}
	}
	if (!(min_cpu > 0.0) || !(push_ms >= 0.1 && push_ms <= 10000.0) || trials < 1 || trials > MAX_TRIALS || n_rates < 1) {
		fputs(usage, stderr);
		return 2;
	}

	int n_src = argc - optind;
	int builtin = n_src == 0;
	if (builtin)
		n_src = 2;
	struct audio *src = calloc((size_t)n_src, sizeof *src);
	if (!src)
		return 1;
	if (!builtin) {
		for (int i = 0; i < n_src; i++)
			if (read_wav(argv[optind + i], &src[i]) < 0)
				return 1;
	}

	printf("visemed analyser vs aubio %s yinfft: seconds of audio per CPU second "
	       "(CLOCK_PROCESS_CPUTIME_ID, 1 thread; %s)\n",
	       BENCH_AUBIO_VERSION, BENCH_BUILD);
	printf("min %.2f CPU s per measurement, median of %d; ours: %g ms pushes; "
	       "aubio: buffer %zu @ 16 kHz, %zu @ 48 kHz, hop 10 ms\n",
	       min_cpu, trials, push_ms, aubio_buf_for(16000.0), aubio_buf_for(48000.0));
	printf("%s\n\n", builtin ? "input: built-in synthetic speech-like signals"
				 : "input: files, resampled in advance to each rate");

	printf("%-6s %-28s %7s %11s %6s %11s %6s %7s %7s %7s\n", "rate", "file", "dur_s",
	       "ours_xRT", "+-%", "aubio_xRT", "+-%", "ratio", "ours_v%", "aub_v%");
	for (int ri = 0; ri < n_rates; ri++) {
		double rate = rates[ri];
		struct vm_analyser_config cfg;
		vm_analyser_config_init(&cfg, rate);
		struct ctx cx = {0};
		cx.ours.hop = (size_t)lround(0.001 * push_ms * rate);
		if (vm_analyser_new(&cfg, &cx.ours.a) < 0) {
			fprintf(stderr, "bench-analyser: vm_analyser_new failed at %g Hz\n", rate);
			return 1;
		}
		cx.aub.hop = (size_t)lround(0.01 * rate);
		cx.aub.buf = aubio_buf_for(rate);
		cx.aub.p = new_aubio_pitch("yinfft", (uint_t)cx.aub.buf, (uint_t)cx.aub.hop,
					   (uint_t)rate);
		cx.aub.in = new_fvec((uint_t)cx.aub.hop);
		cx.aub.out = new_fvec(1);
		if (!cx.aub.p || !cx.aub.in || !cx.aub.out) {
			fprintf(stderr, "bench-analyser: aubio setup failed at %g Hz\n", rate);
			return 1;
		}
		aubio_pitch_set_unit(cx.aub.p, "Hz");

		double tot_dur = 0.0, tot_ours = 0.0, tot_aub = 0.0; /* CPU s per run */
		for (int si = 0; si < n_src; si++) {
			struct audio au;
			if (builtin) {
				if (si == 0)
					synth_speech(&au, "synth-low (F0 85-160)", rate, 6.0, 85.0,
						     160.0, 0x1234567ull);
				else
					synth_speech(&au, "synth-high (F0 170-330)", rate, 6.0,
						     170.0, 330.0, 0x7654321ull);
			} else {
				resample(&src[si], rate, &au);
			}
			cx.au = &au;
			double dur = (double)au.n / rate;
			run_once(&cx, OURS); /* warm-up */
			run_once(&cx, AUBIO);
			double vo[MAX_TRIALS], va[MAX_TRIALS];
			for (int k = 0; k < trials; k++) {
				vo[k] = measure(&cx, OURS, min_cpu);
				va[k] = measure(&cx, AUBIO, min_cpu);
			}
			struct stat so = summarise(vo, trials), sa = summarise(va, trials);
			printf("%-6.0f %-28.28s %7.2f %11.0f %6.1f %11.0f %6.1f %7.2f %7.1f %7.1f\n",
			       rate, au.name, dur, so.median, 100.0 * so.spread, sa.median,
			       100.0 * sa.spread, so.median / sa.median,
			       100.0 * (double)cx.ours.voiced / (double)cx.ours.frames,
			       100.0 * (double)cx.aub.voiced / (double)cx.aub.frames);
			fflush(stdout);
			tot_dur += dur;
			tot_ours += dur / so.median;
			tot_aub += dur / sa.median;
			free(au.x);
		}
		if (n_src > 1)
			printf("%-6.0f %-28s %7.2f %11.0f %6s %11.0f %6s %7.2f\n", rate,
			       "ALL (total audio / total CPU)", tot_dur, tot_dur / tot_ours, "",
			       tot_dur / tot_aub, "", tot_aub / tot_ours);
		printf("\n");
		vm_analyser_free(cx.ours.a);
		del_aubio_pitch(cx.aub.p);
		del_fvec(cx.aub.in);
		del_fvec(cx.aub.out);
	}

	printf("creation + free of one analyser, CPU microseconds (mean over >= %.2f s)\n",
	       min_cpu);
	printf("%-6s %14s %14s %7s\n", "rate", "ours new+free", "aubio new+del", "ratio");
	for (int ri = 0; ri < n_rates; ri++) {
		double o = creation_us(rates[ri], OURS, min_cpu);
		double a = creation_us(rates[ri], AUBIO, min_cpu);
		printf("%-6.0f %14.1f %14.1f %7.2f\n", rates[ri], o, a, o / a);
	}
	printf("\nxRT = seconds of audio per CPU second; ratio = ours_xRT / aubio_xRT;\n"
	       "+-%% = (max - min) / median over the trials; ours_v%% = frames voiced;\n"
	       "aub_v%% = aubio frames with pitch > 0 (for information; aubio 0.4.9\n"
	       "yinfft reports confidence 0).\n");
	for (int i = 0; i < (builtin ? 0 : n_src); i++)
		free(src[i].x);
	free(src);
	aubio_cleanup();
	return sink == 12345.678 ? 3 : 0;
}
