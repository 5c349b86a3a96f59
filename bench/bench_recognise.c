/* visemed — phone recogniser benchmark (issue 10).
 *
 *   bench-recognise [-d DELAY,...] [-R DELAY] [-c SAMPLES] [-j] [-l N] [-w S] FILE.wav ...
 *
 * Runs include/visemed/recognise.h on each file (mono WAV, 8-48 kHz, pushed
 * as float in chunks of -c samples, default 480) and reports, for each delay
 * of -d (default 0.15):
 *
 *   cost        CPU time / audio time of one recogniser (CLOCK_PROCESS_CPUTIME_ID,
 *               one thread), creation excluded;
 *   finality    known_s - end_s of every phoneme made final before the end
 *               (vm_recogniser_finish makes the rest final): median, 90th,
 *               99th percentile and maximum;
 *   unchanged   the share of phonemes that a run with delay -R (default 30 s,
 *               longer than any utterance the recogniser keeps, so that every
 *               phoneme is final only once its utterance has ended) reports
 *               identically: same symbol, start and end;
 *   agreement   where a file has a phoneme file beside it (DIR/phonemes.jsonl,
 *               espeak-ng's phoneme events, as `visemed say` and
 *               bench/recognition_corpus.sh write them): the share of 10 ms
 *               frames whose recognised phone has the coarse class of the
 *               true one: vowel, bilabial (p b m), labiodental (f v), sibilant
 *               (s z S Z tS dZ), other consonant, silence.
 *
 * -j joins all files (one rate) into one stream, as a microphone would
 * deliver them; -l N repeats the joined stream N times and prints the CPU
 * time of every -w seconds (default 60) of it, which stays flat if the
 * decoder's cost does not grow with the stream.  The creation of a
 * recogniser (vm_recogniser_new, PocketSphinx's ps_init) and its reset are
 * timed on their own.
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include <cjson/cJSON.h>

#include "visemed/phoneme.h"
#include "visemed/recognise.h"

#define BENCH_NAME "bench-recognise"
#include "bench_common.h"

#define MAX_DELAYS 16

enum cls { C_SIL, C_VOWEL, C_BILABIAL, C_LABIODENTAL, C_SIBILANT, C_OTHER };

struct truth {
	enum cls c;
	double s, e;
};

struct item {
	struct audio a;
	struct truth *t;
	size_t nt;
};

struct result {
	struct vm_recognised *v;
	size_t n, cap;
	double cpu_s;
};

static enum cls classify(enum vm_alphabet alpha, const char *sym)
{
	enum vm_phone_class near = VM_PC_SILENCE;
	vm_phone p = vm_phone_decode(alpha, sym, &near);
	const struct vm_phone_info *i = vm_phone_get(p);
	enum vm_phone_class c = i ? i->cls : near;
	if (c == VM_PC_SILENCE)
		return C_SIL;
	if (vm_phone_class_is_vowel(c))
		return C_VOWEL;
	const char *n = i ? i->name : "";
	if (!strcmp(n, "p") || !strcmp(n, "b") || !strcmp(n, "m"))
		return C_BILABIAL;
	if (!strcmp(n, "f") || !strcmp(n, "v"))
		return C_LABIODENTAL;
	if (!strcmp(n, "s") || !strcmp(n, "z") || !strcmp(n, "S") || !strcmp(n, "Z") ||
	    !strcmp(n, "tS") || !strcmp(n, "dZ"))
		return C_SIBILANT;
	return C_OTHER;
}

/* DIR/phonemes.jsonl beside DIR/FILE.wav, if there is one. */
static void read_truth(const char *wav, struct item *it)
{
	char path[4096];
	const char *slash = strrchr(wav, '/');
	int len = slash ? (int)(slash - wav) : 1;
	snprintf(path, sizeof path, "%.*s/phonemes.jsonl", len, slash ? wav : ".");
	FILE *f = fopen(path, "r");
	if (!f)
		return;
	char *line = NULL;
	size_t cap = 0, tcap = 0;
	while (getline(&line, &cap, f) > 0) {
		cJSON *o = cJSON_Parse(line);
		const cJSON *p = cJSON_GetObjectItemCaseSensitive(o, "p");
		const cJSON *s = cJSON_GetObjectItemCaseSensitive(o, "start");
		const cJSON *e = cJSON_GetObjectItemCaseSensitive(o, "end");
		if (cJSON_IsString(p) && cJSON_IsNumber(s) && cJSON_IsNumber(e)) {
			if (it->nt == tcap) {
				tcap = tcap ? 2 * tcap : 256;
				struct truth *t = realloc(it->t, tcap * sizeof *t);
				if (!t)
					exit(1);
				it->t = t;
			}
			it->t[it->nt++] = (struct truth){classify(VM_ALPHA_ESPEAK, p->valuestring),
							 s->valuedouble, e->valuedouble};
		}
		cJSON_Delete(o);
	}
	free(line);
	fclose(f);
}

static void keep(struct result *r, const struct vm_recognised *v)
{
	if (r->n == r->cap) {
		r->cap = r->cap ? 2 * r->cap : 1024;
		r->v = realloc(r->v, r->cap * sizeof *r->v);
		if (!r->v)
			exit(1);
	}
	r->v[r->n++] = *v;
}

static struct vm_recogniser *make(double rate, double delay)
{
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, rate);
	c.delay_s = delay;
	struct vm_recogniser *r = NULL;
	char why[512];
	int e = vm_recogniser_new(&c, &r, why, sizeof why);
	if (e < 0) {
		fprintf(stderr, BENCH_NAME ": %s (%s)\n", why, strerror(-e));
		exit(1);
	}
	return r;
}

/* One stream through one recogniser; with a window, the CPU time of each
 * `window` seconds of audio is printed. */
static void run(const struct audio *a, double delay, size_t chunk, double window,
		struct result *out)
{
	struct vm_recogniser *r = make(a->rate, delay);
	struct vm_recognised v;
	size_t per = window > 0 ? (size_t)(window * a->rate) : 0, next = per;
	double t0 = cpu_now(), tw = t0;
	for (size_t i = 0; i < a->n; i += chunk) {
		size_t k = a->n - i < chunk ? a->n - i : chunk;
		if (vm_recogniser_push_f32(r, a->x + i, k) < 0)
			exit(1);
		while (vm_recogniser_next(r, &v) == 1)
			keep(out, &v);
		if (per && i + k >= next) {
			double t = cpu_now();
			printf("  %7.0f s of audio: %.4f x real time over the last %.0f s\n",
			       (double)next / a->rate, (t - tw) / window, window);
			tw = t;
			next += per;
		}
	}
	vm_recogniser_finish(r);
	while (vm_recogniser_next(r, &v) == 1)
		keep(out, &v);
	out->cpu_s += cpu_now() - t0;
	vm_recogniser_free(r);
}

static double pct(double *v, size_t n, double p)
{
	if (n == 0)
		return NAN;
	size_t k = (size_t)(p / 100.0 * (double)(n - 1) + 0.5);
	return v[k];
}

static enum cls class_at(const struct vm_recognised *v, size_t n, double t)
{
	size_t lo = 0, hi = n;
	while (lo < hi) {
		size_t mid = (lo + hi) / 2;
		if (v[mid].end_s <= t)
			lo = mid + 1;
		else
			hi = mid;
	}
	if (lo < n && v[lo].start_s <= t)
		return classify(VM_ALPHA_ARPABET, v[lo].symbol);
	return C_SIL;
}

static enum cls truth_at(const struct item *it, double t)
{
	for (size_t k = 0; k < it->nt; k++)
		if (it->t[k].s <= t && t < it->t[k].e)
			return it->t[k].c;
	return C_SIL;
}

/* Frames agreeing / frames, over one item's recognised phonemes. */
static void agree(const struct item *it, const struct vm_recognised *v, size_t n, size_t *same,
		  size_t *total)
{
	double dur = (double)it->a.n / it->a.rate;
	for (double t = 0.005; t < dur; t += 0.01) {
		*same += class_at(v, n, t) == truth_at(it, t);
		(*total)++;
	}
}

static bool same_phoneme(const struct vm_recognised *a, const struct vm_recognised *b, double tol)
{
	return !strcmp(a->symbol, b->symbol) && fabs(a->start_s - b->start_s) <= tol + 1e-9 &&
	       fabs(a->end_s - b->end_s) <= tol + 1e-9;
}

/* The share of r's phonemes that ref has too: the same symbol, start and
 * end within tol. */
static double unchanged(const struct result *r, const struct result *ref, double tol)
{
	size_t j = 0, same = 0;
	for (size_t i = 0; i < r->n; i++) {
		while (j < ref->n && ref->v[j].end_s <= r->v[i].start_s - tol)
			j++;
		for (size_t k = j; k < ref->n && ref->v[k].start_s < r->v[i].end_s + tol; k++)
			if (same_phoneme(&r->v[i], &ref->v[k], tol)) {
				same++;
				break;
			}
	}
	return r->n ? (double)same / (double)r->n : NAN;
}

static struct item join(struct item *it, size_t n)
{
	struct item j = {0};
	size_t total = 0, nt = 0;
	for (size_t i = 0; i < n; i++) {
		if (it[i].a.rate != it[0].a.rate) {
			fprintf(stderr,
				BENCH_NAME ": -j needs one rate (%s: %.0f Hz, %s: %.0f Hz)\n",
				it[0].a.name, it[0].a.rate, it[i].a.name, it[i].a.rate);
			exit(2);
		}
		total += it[i].a.n;
		nt += it[i].nt;
	}
	j.a.rate = it[0].a.rate;
	j.a.x = xmalloc(total * sizeof *j.a.x);
	j.t = xmalloc((nt ? nt : 1) * sizeof *j.t);
	snprintf(j.a.name, sizeof j.a.name, "%zu files joined", n);
	for (size_t i = 0; i < n; i++) {
		double off = (double)j.a.n / j.a.rate;
		memcpy(j.a.x + j.a.n, it[i].a.x, it[i].a.n * sizeof *j.a.x);
		j.a.n += it[i].a.n;
		for (size_t k = 0; k < it[i].nt; k++) {
			j.t[j.nt] = it[i].t[k];
			j.t[j.nt].s += off;
			j.t[j.nt++].e += off;
		}
	}
	return j;
}

static struct item repeat(const struct item *one, int times)
{
	struct item *v = xmalloc((size_t)times * sizeof *v);
	for (int i = 0; i < times; i++)
		v[i] = *one;
	struct item r = join(v, (size_t)times);
	free(v);
	return r;
}

static void time_creation(double rate)
{
	double c0 = cpu_now(), w0 = wall_now();
	const int n = 10;
	for (int i = 0; i < n; i++)
		vm_recogniser_free(make(rate, 0.15));
	double c1 = cpu_now(), w1 = wall_now();
	struct vm_recogniser *r = make(rate, 0.15);
	float z[480] = {0};
	double rc = 0;
	for (int i = 0; i < n; i++) {
		vm_recogniser_push_f32(r, z, 480);
		double t = cpu_now();
		vm_recogniser_reset(r);
		rc += cpu_now() - t;
	}
	vm_recogniser_free(r);
	printf(
	    "vm_recogniser_new + free at %.0f Hz: %.1f ms CPU, %.1f ms wall; reset: %.3f ms CPU\n",
	    rate, 1e3 * (c1 - c0) / n, 1e3 * (w1 - w0) / n, 1e3 * rc / n);
}

static void usage(void)
{
	fprintf(stderr,
		"usage: " BENCH_NAME
		" [-d DELAY,...] [-R DELAY] [-c SAMPLES] [-j] [-l N] [-w S] FILE.wav ...\n");
	exit(2);
}

int main(int argc, char **argv)
{
	double delays[MAX_DELAYS] = {0.15}, ref_delay = 30.0, window = 60.0;
	int nd = 1, loops = 0, opt;
	size_t chunk = 480;
	bool joined = false;
	while ((opt = getopt(argc, argv, "d:R:c:jl:w:")) != -1) {
		switch (opt) {
		case 'd': {
			nd = 0;
			for (char *s = optarg; *s && nd < MAX_DELAYS;) {
				delays[nd++] = strtod(s, &s);
				if (*s == ',')
					s++;
				else if (*s)
					usage();
			}
			break;
		}
		case 'R':
			ref_delay = atof(optarg);
			break;
		case 'c':
			chunk = (size_t)atol(optarg);
			break;
		case 'j':
			joined = true;
			break;
		case 'l':
			loops = atoi(optarg);
			joined = true;
			break;
		case 'w':
			window = atof(optarg);
			break;
		default:
			usage();
		}
	}
	if (optind >= argc || chunk == 0)
		usage();
	size_t n = (size_t)(argc - optind);
	struct item *it = calloc(n, sizeof *it);
	for (size_t i = 0; i < n; i++) {
		if (read_wav(argv[optind + (int)i], &it[i].a) < 0)
			return 1;
		read_truth(argv[optind + (int)i], &it[i]);
	}
	if (joined) {
		struct item j = join(it, n);
		it = realloc(it, sizeof *it);
		it[0] = j;
		n = 1;
	}
	double audio = 0;
	for (size_t i = 0; i < n; i++)
		audio += (double)it[i].a.n / it[i].a.rate;
	printf(BENCH_NAME ": %zu stream(s), %.1f s of audio at %.0f Hz, chunks of %zu samples\n", n,
	       audio, it[0].a.rate, chunk);
	time_creation(it[0].a.rate);

	if (loops > 0) {
		struct item big = repeat(&it[0], loops);
		struct result r = {0};
		printf("%d times the joined stream, %.0f s:\n", loops,
		       (double)big.a.n / big.a.rate);
		run(&big.a, delays[0], chunk, window, &r);
		struct rusage ru;
		getrusage(RUSAGE_SELF, &ru);
		printf("  whole: %.4f x real time, %zu phonemes, max RSS %ld KiB\n",
		       r.cpu_s / ((double)big.a.n / big.a.rate), r.n, ru.ru_maxrss);
		return 0;
	}

	struct result *ref = calloc(n, sizeof *ref);
	for (size_t i = 0; i < n; i++)
		run(&it[i].a, ref_delay, chunk, 0, &ref[i]);
	printf("%8s %9s %7s %7s %7s %7s %8s %10s %10s %9s\n", "delay_s", "xRT", "p50", "p90", "p99",
	       "max", ">d+20ms", "unchanged", "+-10ms", "agree");
	for (int d = 0; d < nd; d++) {
		double cpu = 0, *lat = NULL;
		size_t nl = 0, cap = 0, same = 0, total = 0, late = 0, phon = 0;
		double unch = 0, near = 0;
		for (size_t i = 0; i < n; i++) {
			struct result r = {0};
			run(&it[i].a, delays[d], chunk, 0, &r);
			cpu += r.cpu_s;
			double end = (double)it[i].a.n / it[i].a.rate;
			for (size_t k = 0; k < r.n; k++) {
				if (r.v[k].known_s >= end - 1e-9)
					continue;
				if (nl == cap) {
					cap = cap ? 2 * cap : 4096;
					lat = realloc(lat, cap * sizeof *lat);
				}
				double l = r.v[k].known_s - r.v[k].end_s;
				lat[nl++] = l;
				late += l > delays[d] + 0.02 + 1e-9;
			}
			unch += unchanged(&r, &ref[i], 0) * (double)r.n;
			near += unchanged(&r, &ref[i], 0.01) * (double)r.n;
			phon += r.n;
			if (it[i].nt)
				agree(&it[i], r.v, r.n, &same, &total);
			free(r.v);
		}
		qsort(lat, nl, sizeof *lat, cmp_double);
		printf("%8.3f %9.4f %7.3f %7.3f %7.3f %7.3f %7.2f%% %9.2f%% %9.2f%%", delays[d],
		       cpu / audio, pct(lat, nl, 50), pct(lat, nl, 90), pct(lat, nl, 99),
		       nl ? lat[nl - 1] : NAN, nl ? 100.0 * (double)late / (double)nl : NAN,
		       phon ? 100.0 * unch / (double)phon : NAN,
		       phon ? 100.0 * near / (double)phon : NAN);
		if (total)
			printf(" %8.2f%%", 100.0 * (double)same / (double)total);
		printf("\n");
		free(lat);
	}
	return 0;
}
