/* visemed — render benchmark (issue 3).
 *
 *   bench-render [OPTIONS] [AUDIO.wav PHONEMES.jsonl]
 *
 * (a) The offline pipeline of `visemed render`, analyser included, on one
 *     clip (default: a built-in 60 s synthetic speech-like clip at 16 kHz
 *     with a matching SAMPA phoneme stream, ~13 phonemes/s).  The loop of
 *     src/render.c is reproduced call for call: create the analyser (history
 *     as render sizes it) and the scheduler; for frame k at t = k / fps push
 *     the audio up to t + lookahead in pieces of at most 1024 samples,
 *     vm_analyser_finish() at the end of the audio, hand over every phoneme
 *     starting by t + lookahead (vm_phone_decode + vm_scheduler_add),
 *     vm_scheduler_frame(), vm_encode_frame_csv() into a line buffer; free
 *     everything.  The audio is in memory and the phonemes are parsed in
 *     advance (file reading and parsing are left to the binary's figure).
 *     Each render is timed in CPU time (CLOCK_PROCESS_CPUTIME_ID, one
 *     thread) together with variants that stop after the analyser, after
 *     the scheduler, or format JSON instead of CSV.
 *     Then the real program: `visemed render AUDIO PHONEMES -q -o /dev/null`
 *     run as a child process, CPU time (user + system) from wait4(); its
 *     CSV output is first compared byte for byte with the in-process loop's.
 * (b) vm_scheduler_frame() cost per frame with 10 viseme instances active:
 *     a dense stream of short phonemes cycling through 12 distinct
 *     non-dominant visemes (consonant, vowel, ...), the phoneme length the
 *     longest (searched in 0.01 ms steps) at which at least 10 visemes have a
 *     nonzero weight at every evaluated frame; the
 *     audio fully analysed beforehand; phonemes queued 1 s ahead in untimed
 *     batches.  Also vm_encode_frame_json() and vm_encode_frame_csv() per
 *     frame, on the frames just computed.
 */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "visemed/analyser.h"
#include "visemed/model.h"
#include "visemed/encode.h"
#include "visemed/phoneme.h"
#include "visemed/scheduler.h"

#define BENCH_NAME "bench-render"
#include "bench_common.h"

/* Set by bench/meson.build. */
#ifndef BENCH_BUILD
#define BENCH_BUILD "unknown build"
#endif
#ifndef BENCH_VISEMED
#define BENCH_VISEMED "visemed"
#endif

#define CHUNK 1024 /* src/render.c */
#define MAX_TRIALS 31

static volatile double sink;

/* ---- phonemes ---- */

struct phon {
	char sym[64];
	double start, end;
};

struct phons {
	struct phon *v;
	size_t n, cap;
};

static void phons_push(struct phons *p, const char *sym, double start, double end)
{
	if (p->n == p->cap) {
		p->cap = p->cap ? 2 * p->cap : 1024;
		p->v = realloc(p->v, p->cap * sizeof *p->v);
		if (!p->v) {
			fprintf(stderr, BENCH_NAME ": out of memory\n");
			exit(1);
		}
	}
	struct phon *q = &p->v[p->n++];
	snprintf(q->sym, sizeof q->sym, "%s", sym);
	q->start = start;
	q->end = end;
}

/* One JSON line {"p": "h", "start": 0.0, "end": 0.05}, parsed with cJSON as
 * src/source.c does.  Returns 1, 0 for a blank line, -1 on an error. */
static int parse_line(const char *line, struct phons *p)
{
	const char *c = line;
	while (*c == ' ' || *c == '\t' || *c == '\r' || *c == '\n')
		c++;
	if (!*c)
		return 0;
	cJSON *o = cJSON_Parse(line);
	if (!o)
		return -1;
	const cJSON *sym = cJSON_GetObjectItemCaseSensitive(o, "p");
	const cJSON *s = cJSON_GetObjectItemCaseSensitive(o, "start");
	const cJSON *e = cJSON_GetObjectItemCaseSensitive(o, "end");
	int rc = -1;
	if (cJSON_IsString(sym) && cJSON_IsNumber(s) && cJSON_IsNumber(e)) {
		phons_push(p, sym->valuestring, s->valuedouble, e->valuedouble);
		rc = 1;
	}
	cJSON_Delete(o);
	return rc;
}

static int read_jsonl(const char *path, struct phons *p)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		fprintf(stderr, BENCH_NAME ": %s: %s\n", path, strerror(errno));
		return -1;
	}
	char *line = NULL;
	size_t cap = 0;
	int no = 0;
	while (getline(&line, &cap, f) > 0) {
		no++;
		if (parse_line(line, p) < 0) {
			fprintf(stderr, BENCH_NAME ": %s line %d: not a phoneme object\n", path, no);
			free(line);
			fclose(f);
			return -1;
		}
	}
	free(line);
	fclose(f);
	return 0;
}

/* Rules of src/render.c's check_item, minus the messages: in order, not
 * overlapping, clipped to the audio; phonemes starting after it skipped. */
static int check_phons(const struct phons *p, double duration)
{
	double prev_end = 0.0;
	for (size_t i = 0; i < p->n; i++) {
		const struct phon *q = &p->v[i];
		if (!isfinite(q->start) || !isfinite(q->end) || q->start < 0.0 || q->end < q->start ||
		    q->start < prev_end - 1e-6) {
			fprintf(stderr, BENCH_NAME ": phoneme %zu: bad or overlapping interval\n", i + 1);
			return -1;
		}
		prev_end = q->end;
	}
	(void)duration;
	return 0;
}

/* ---- built-in clip ---- */

/* SAMPA phonemes for the synthetic signal's segments: a voiced segment is
 * onset consonant + vowel (+ coda consonant when long enough), a fricative
 * segment one fricative, a pause "_". */
static void builtin_phonemes(const struct segments *sg, double duration, struct phons *p)
{
	static const char *onset[] = {"b", "d", "g", "m", "n", "l", "r", "w", "j", "k", "p", "t"};
	static const char *coda[] = {"n", "t", "l", "k", "m", "d", "N", "p", "s", "z"};
	static const char *vow[] = {"A:", "i:", "u:", "e", "O:"};
	static const char *diph[] = {"aI", "eI", "@U", "aU", "OI"};
	static const char *fric[] = {"s", "f", "S", "T", "z", "v", "h", "D"};
	uint64_t h = 0x2545F4914F6CDD1Dull;
	char text[160];
	struct phons tmp = {0};
	for (size_t i = 0; i < sg->n; i++) {
		const struct segment *s = &sg->v[i];
		double t0 = s->start_s, t1 = s->end_s, L = t1 - t0;
		h = h * 6364136223846793005ull + 1442695040888963407ull;
		unsigned r = (unsigned)(h >> 33);
		if (L <= 0.0)
			continue;
		switch (s->kind) {
		case SEG_PAUSE:
			phons_push(&tmp, "_", t0, t1);
			break;
		case SEG_FRICATIVE:
			phons_push(&tmp, fric[r % 8], t0, t1);
			break;
		case SEG_VOICED: {
			const char *v = r % 4 == 0 ? diph[(r / 4) % 5] : vow[s->vowel];
			if (L >= 0.2) {
				double a = t0 + 0.22 * L, b = t1 - 0.22 * L;
				phons_push(&tmp, onset[(r / 32) % 12], t0, a);
				phons_push(&tmp, v, a, b);
				phons_push(&tmp, coda[(r / 512) % 10], b, t1);
			} else {
				double a = t0 + 0.3 * L;
				phons_push(&tmp, onset[(r / 32) % 12], t0, a);
				phons_push(&tmp, v, a, t1);
			}
			break;
		}
		}
	}
	/* Through the JSONL text form, so that the times are exactly those the
	 * program reads from the file written for it. */
	for (size_t i = 0; i < tmp.n; i++) {
		if (tmp.v[i].start >= duration)
			break;
		snprintf(text, sizeof text, "{\"p\": \"%s\", \"start\": %.6f, \"end\": %.6f}",
			 tmp.v[i].sym, tmp.v[i].start, fmin(tmp.v[i].end, duration));
		parse_line(text, p);
	}
	free(tmp.v);
}

/* 16-bit samples, as `visemed say` writes and as the program reads them. */
static void quantise(struct audio *a, int16_t **s16)
{
	*s16 = xmalloc(a->n * sizeof **s16);
	for (size_t i = 0; i < a->n; i++) {
		double v = lrint((double)a->x[i] * 32768.0);
		if (v > 32767.0)
			v = 32767.0;
		if (v < -32768.0)
			v = -32768.0;
		(*s16)[i] = (int16_t)v;
		a->x[i] = (float)v / 32768.0f;
	}
}

static int write_clip(const char *dir, const struct audio *a, const int16_t *s16,
		      const struct phons *p, char *wav, char *jsonl, size_t cap)
{
	snprintf(wav, cap, "%s/clip.wav", dir);
	snprintf(jsonl, cap, "%s/clip.jsonl", dir);
	SF_INFO info = {.samplerate = (int)a->rate, .channels = 1,
			.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16};
	SNDFILE *f = sf_open(wav, SFM_WRITE, &info);
	if (!f || sf_write_short(f, s16, (sf_count_t)a->n) != (sf_count_t)a->n) {
		fprintf(stderr, BENCH_NAME ": %s: cannot write: %s\n", wav, sf_strerror(f));
		return -1;
	}
	sf_close(f);
	FILE *j = fopen(jsonl, "w");
	if (!j)
		return -1;
	for (size_t i = 0; i < p->n; i++)
		fprintf(j, "{\"p\": \"%s\", \"start\": %.6f, \"end\": %.6f}\n", p->v[i].sym,
			p->v[i].start, p->v[i].end);
	return fclose(j);
}

/* ---- (a) the render loop of src/render.c ---- */

enum mode { M_ANALYSER, M_SCHEDULER, M_CSV, M_JSON, M_COUNT };
static const char *mode_name[M_COUNT] = {
	"analyser only (audio pushes)",
	"+ phonemes + vm_scheduler_frame",
	"+ vm_encode_frame_csv (= render)",
	"  the same with JSON (--format json)",
};

struct clip {
	struct audio au;
	struct phons ph;
	enum vm_alphabet alphabet;
	double duration;
};

struct collect {
	char *p;
	size_t n, cap;
};

static void collect_put(struct collect *c, const char *s, size_t n)
{
	if (!c)
		return;
	if (c->n + n + 1 > c->cap) {
		c->cap = 2 * (c->n + n + 1);
		c->p = realloc(c->p, c->cap);
		if (!c->p) {
			fprintf(stderr, BENCH_NAME ": out of memory\n");
			exit(1);
		}
	}
	memcpy(c->p + c->n, s, n);
	c->n += n;
	c->p[c->n] = '\0';
}

struct render_count {
	size_t frames, phonemes, refused;
};

/* One render of the clip.  Returns 0, or -1 on a setup failure. */
static int render_once(const struct clip *c, const struct vm_model *m, enum mode mode,
		       struct collect *out, struct render_count *cnt)
{
	const double fps = m->fps, lookahead = m->lookahead_s, rate = c->au.rate;
	const double duration = c->duration;
	struct vm_analyser_config acfg;
	vm_analyser_config_init(&acfg, rate);
	acfg.history_s = fmax(acfg.history_s, m->auto_window_s + 2.0 * lookahead + 1.0);
	struct vm_analyser *a;
	if (vm_analyser_new(&acfg, &a) < 0)
		return -1;
	struct vm_scheduler_config scfg;
	vm_scheduler_config_init(&scfg, m);
	scfg.lookahead_s = lookahead;
	scfg.emotion = m->default_emotion;
	scfg.profile = m->default_profile;
	struct vm_scheduler *s;
	if (vm_scheduler_new(&scfg, a, &s) < 0) {
		vm_analyser_free(a);
		return -1;
	}
	float *weights = calloc((size_t)m->n_visemes, sizeof *weights);
	size_t line_cap = vm_encode_frame_max(m->n_visemes);
	char *line = malloc(line_cap);
	if (!weights || !line)
		return -1;
	size_t bytes = 0;
	if (mode == M_CSV) {
		int k = snprintf(line, line_cap, "time_s,f0_hz,intensity_db");
		collect_put(out, line, (size_t)k);
		for (int v = 0; v < m->n_visemes; v++) {
			k = snprintf(line, line_cap, ",%s", m->visemes[v].name);
			collect_put(out, line, (size_t)k);
		}
		collect_put(out, "\n", 1);
	}

	const float *x = c->au.x;
	uint64_t pushed = 0, total = c->au.n;
	bool finished = false;
	size_t next = 0, frames = 0, refused = 0;
	double prev_end = 0.0;
	for (uint64_t k = 0;; k++) {
		double t = (double)k / fps;
		if (t >= duration)
			break;
		uint64_t want = (uint64_t)ceil((t + lookahead) * rate);
		while (!finished && pushed < want) {
			size_t n = want - pushed < CHUNK ? (size_t)(want - pushed) : CHUNK;
			size_t got = pushed < total ? (total - pushed < n ? (size_t)(total - pushed) : n)
						    : 0;
			if (got == 0) {
				vm_analyser_finish(a);
				finished = true;
				break;
			}
			vm_analyser_push_f32(a, x + pushed, got);
			pushed += got;
		}
		if (!finished && pushed >= total) {
			vm_analyser_finish(a);
			finished = true;
		}
		if (mode == M_ANALYSER)
			continue;
		while (next < c->ph.n && c->ph.v[next].start <= t + lookahead) {
			struct phon it = c->ph.v[next++];
			if (it.start >= duration) /* check_item: ignored */
				continue;
			if (it.end > duration + 1e-3)
				it.end = duration;
			prev_end = it.end;
			enum vm_phone_class nearest = VM_PC_SILENCE;
			vm_phone p = vm_phone_decode(c->alphabet, it.sym, &nearest);
			if (vm_scheduler_add(s, p, nearest, it.start, it.end, NULL) != 0)
				refused++;
		}
		struct vm_frame_out f = {.weights = weights};
		vm_scheduler_frame(s, t, &f);
		frames++;
		int len = 0;
		if (mode == M_CSV)
			len = vm_encode_frame_csv(line, line_cap, &f, m->n_visemes);
		else if (mode == M_JSON)
			len = vm_encode_frame_json(line, line_cap, k, &f, m->n_visemes, true);
		if (len < 0)
			return -1;
		collect_put(out, line, (size_t)len);
		bytes += (size_t)len;
	}
	(void)prev_end;
	if (cnt)
		*cnt = (struct render_count){frames, next, refused};
	sink += (double)bytes + weights[0];
	free(line);
	free(weights);
	vm_scheduler_free(s);
	vm_analyser_free(a);
	return 0;
}

/* CPU ms per render, over at least min_cpu CPU seconds. */
static double measure_render(const struct clip *c, const struct vm_model *m, enum mode mode,
			     double min_cpu)
{
	long reps = 0;
	double t0 = cpu_now(), t;
	do {
		if (render_once(c, m, mode, NULL, NULL) < 0) {
			fprintf(stderr, BENCH_NAME ": render setup failed\n");
			exit(1);
		}
		reps++;
		t = cpu_now() - t0;
	} while (t < min_cpu);
	return 1e3 * t / (double)reps;
}

/* ---- the program as a child process ---- */

struct child_time {
	double cpu_s, user_s, sys_s, wall_s;
	int status;
};

static int run_child(char *const argv[], const char *stdout_path, struct child_time *ct)
{
	double w0 = wall_now();
	pid_t pid = fork();
	if (pid < 0)
		return -1;
	if (pid == 0) {
		int fd = open(stdout_path ? stdout_path : "/dev/null", O_WRONLY | O_CREAT | O_TRUNC,
			      0644);
		int nul = open("/dev/null", O_WRONLY);
		if (fd >= 0)
			dup2(fd, 1);
		if (nul >= 0)
			dup2(nul, 2);
		execv(argv[0], argv);
		_exit(127);
	}
	int status;
	struct rusage ru;
	if (wait4(pid, &status, 0, &ru) != pid)
		return -1;
	ct->wall_s = wall_now() - w0;
	ct->user_s = (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec;
	ct->sys_s = (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
	ct->cpu_s = ct->user_s + ct->sys_s;
	ct->status = status;
	return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : -1;
}

static char *slurp(const char *path, size_t *n)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return NULL;
	size_t cap = 1 << 20, len = 0;
	char *b = xmalloc(cap);
	size_t k;
	while ((k = fread(b + len, 1, cap - len, f)) > 0) {
		len += k;
		if (len == cap) {
			cap *= 2;
			b = realloc(b, cap);
			if (!b)
				exit(1);
		}
	}
	fclose(f);
	*n = len;
	return b;
}

/* ---- (b) the scheduler with 10 active visemes ---- */

/* 12 phones of 12 distinct non-dominant visemes, consonant and vowel
 * alternating, so that every instance has the same lead + tail (C: lead VC,
 * tail CV; V: lead CV, tail VC) and any 11 consecutive instances are of
 * different visemes. */
static const char *dense_cycle[] = {"T", "A:", "s", "e", "S", "i:",
				    "k", "O:", "l", "u:", "w", "@`"};
#define DENSE_N 12

struct sched_run {
	const struct vm_model *m;
	struct vm_analyser *a; /* the clip, fully analysed */
	struct vm_scheduler *s;
	double duration, d; /* media time; phoneme length of the dense stream */
	bool dense;
	const struct phons *ph; /* when !dense */
	enum vm_alphabet alphabet;
	float *w;               /* frames * n_visemes, the last pass's weights */
	struct vm_frame_out *fo;
	size_t frames;
	size_t hist[VM_MAX_VISEMES + 1]; /* frames by count of nonzero weights */
	size_t min_active, max_active;
};

static void dense_phone(size_t i, double d, vm_phone *p, enum vm_phone_class *nearest, double *t0,
			double *t1)
{
	*p = vm_phone_decode(VM_ALPHA_SAMPA, dense_cycle[i % DENSE_N], nearest);
	*t0 = (double)i * d;
	*t1 = (double)(i + 1) * d;
}

/* One pass over the clip: evaluates every frame; between batches of fps
 * frames (1 s), untimed, queues the phonemes starting up to 1 s + lookahead
 * ahead.  Returns the CPU seconds spent in vm_scheduler_frame calls. */
static double sched_pass(struct sched_run *r, bool count)
{
	const struct vm_model *m = r->m;
	vm_scheduler_reset(r->s);
	const double fps = m->fps, la = vm_scheduler_lookahead_s(r->s);
	size_t next = 0, k = 0;
	double spent = 0.0;
	if (count) {
		memset(r->hist, 0, sizeof r->hist);
		r->min_active = SIZE_MAX;
		r->max_active = 0;
	}
	size_t n_frames = (size_t)ceil(r->duration * fps);
	while (k < n_frames) {
		size_t batch_end = k + (size_t)fps < n_frames ? k + (size_t)fps : n_frames;
		double until = (double)batch_end / fps + la;
		for (;;) {
			vm_phone p;
			enum vm_phone_class nearest = VM_PC_SILENCE;
			double t0, t1;
			if (r->dense) {
				dense_phone(next, r->d, &p, &nearest, &t0, &t1);
				if (t0 >= r->duration || t0 > until)
					break;
			} else {
				if (next >= r->ph->n || r->ph->v[next].start > until)
					break;
				t0 = r->ph->v[next].start;
				t1 = r->ph->v[next].end;
				p = vm_phone_decode(r->alphabet, r->ph->v[next].sym, &nearest);
			}
			vm_scheduler_add(r->s, p, nearest, t0, t1, NULL);
			next++;
		}
		double c0 = cpu_now();
		for (; k < batch_end; k++) {
			struct vm_frame_out *f = &r->fo[k];
			f->weights = r->w + k * (size_t)m->n_visemes;
			vm_scheduler_frame(r->s, (double)k / fps, f);
		}
		spent += cpu_now() - c0;
	}
	r->frames = n_frames;
	if (count) {
		/* the first and last lookahead + tail have fewer instances */
		for (size_t i = 0; i < n_frames; i++) {
			double t = (double)i / fps;
			if (r->dense && (t < 0.5 || t > r->duration - 0.5))
				continue;
			size_t nz = 0;
			for (int v = 0; v < m->n_visemes; v++)
				nz += v != m->rest && r->fo[i].weights[v] > 0.0f;
			r->hist[nz]++;
			if (nz < r->min_active)
				r->min_active = nz;
			if (nz > r->max_active)
				r->max_active = nz;
		}
	}
	return spent;
}

/* ns per vm_scheduler_frame, median over trials of >= min_cpu each. */
static double min_of(const double *v, int n)
{
	double m = v[0];
	for (int i = 1; i < n; i++)
		m = v[i] < m ? v[i] : m;
	return m;
}

static void measure_sched(struct sched_run *r, double min_cpu, int trials, double *med,
			  double *spread, double *least)
{
	double v[MAX_TRIALS];
	sched_pass(r, true); /* warm-up and the activity count */
	for (int i = 0; i < trials; i++) {
		double spent = 0.0;
		size_t frames = 0;
		while (spent < min_cpu) {
			spent += sched_pass(r, false);
			frames += r->frames;
		}
		v[i] = 1e9 * spent / (double)frames;
	}
	median_spread(v, trials, med, spread);
	*least = min_of(v, trials);
}

/* ns per formatted frame over the frames of the last pass. */
static void measure_format(struct sched_run *r, bool json, double min_cpu, int trials,
			   double *med, double *spread, double *least, double *bytes)
{
	size_t cap = vm_encode_frame_max(r->m->n_visemes);
	char *line = xmalloc(cap);
	double v[MAX_TRIALS];
	size_t total = 0;
	for (int i = 0; i < trials; i++) {
		size_t frames = 0;
		double t0 = cpu_now(), t;
		total = 0;
		do {
			for (size_t k = 0; k < r->frames; k++) {
				int n = json ? vm_encode_frame_json(line, cap, k, &r->fo[k],
								    r->m->n_visemes, true)
					     : vm_encode_frame_csv(line, cap, &r->fo[k],
								   r->m->n_visemes);
				total += (size_t)n;
			}
			frames += r->frames;
			t = cpu_now() - t0;
		} while (t < min_cpu);
		v[i] = 1e9 * t / (double)frames;
		*bytes = (double)total / (double)frames;
	}
	sink += (double)total;
	free(line);
	median_spread(v, trials, med, spread);
	*least = min_of(v, trials);
}

static int sched_setup(struct sched_run *r, const struct vm_model *m, const struct audio *au,
		       int profile)
{
	struct vm_analyser_config acfg;
	vm_analyser_config_init(&acfg, au->rate);
	acfg.history_s = (double)au->n / au->rate + 5.0;
	if (vm_analyser_new(&acfg, &r->a) < 0)
		return -1;
	vm_analyser_push_f32(r->a, au->x, au->n);
	vm_analyser_finish(r->a);
	struct vm_scheduler_config scfg;
	vm_scheduler_config_init(&scfg, m);
	scfg.profile = profile;
	scfg.max_events = 4096;
	if (vm_scheduler_new(&scfg, r->a, &r->s) < 0)
		return -1;
	r->m = m;
	r->duration = (double)au->n / au->rate;
	size_t n_frames = (size_t)ceil(r->duration * m->fps) + 1;
	r->w = calloc(n_frames * (size_t)m->n_visemes, sizeof *r->w);
	r->fo = calloc(n_frames, sizeof *r->fo);
	return r->w && r->fo ? 0 : -1;
}

static void sched_teardown(struct sched_run *r)
{
	vm_scheduler_free(r->s);
	vm_analyser_free(r->a);
	free(r->w);
	free(r->fo);
}

/* The longest phoneme length (0.01 ms steps) at which every frame away from
 * the ends of the clip has at least `want` visemes with a nonzero weight. */
static double find_dense_d(struct sched_run *r, size_t want)
{
	for (int hundredth = 1500; hundredth >= 200; hundredth--) {
		r->d = hundredth * 1e-5;
		sched_pass(r, true);
		if (r->min_active >= want)
			return r->d;
	}
	return 0.0;
}

static void print_hist(const struct sched_run *r)
{
	size_t tot = 0;
	for (int i = 0; i <= VM_MAX_VISEMES; i++)
		tot += r->hist[i];
	printf("    frames by number of visemes with weight > 0 (sil excluded):");
	for (int i = 0; i <= VM_MAX_VISEMES; i++)
		if (r->hist[i])
			printf("  %d: %.1f%%", i, 100.0 * (double)r->hist[i] / (double)tot);
	printf("\n");
}

/* ---- main ---- */

static const char usage[] =
	"usage: bench-render [OPTIONS] [AUDIO.wav PHONEMES.jsonl]\n"
	"  -t SECONDS     minimum CPU time per measurement (default 1)\n"
	"  -n TRIALS      measurements of each kind; median reported (default 5)\n"
	"  -r RATE        sample rate of the built-in clip (default 16000)\n"
	"  -d SECONDS     length of the built-in clip (default 60)\n"
	"  -a ALPHABET    alphabet of PHONEMES (default sampa; `visemed say` writes espeak)\n"
	"  -p RUNS        runs of the program as a child process (default 20; 0: none)\n"
	"  -x PATH        the visemed program (default: this build's)\n"
	"  -k DIR         keep the built-in clip's clip.wav and clip.jsonl in DIR\n"
	"  -s PARTS       a: the render pipeline, b: the scheduler (default ab)\n"
	"Without files a built-in synthetic clip with SAMPA phonemes is used.\n";

int main(int argc, char **argv)
{
	double min_cpu = 1.0, rate = 16000.0, dur = 60.0;
	int trials = 5, runs = 20, c;
	const char *visemed = BENCH_VISEMED, *keep = NULL, *alpha = "sampa", *parts = "ab";
	while ((c = getopt(argc, argv, "t:n:r:d:a:p:x:k:s:h")) != -1) {
		switch (c) {
		case 't':
			min_cpu = atof(optarg);
			break;
		case 'n':
			trials = atoi(optarg);
			break;
		case 'r':
			rate = atof(optarg);
			break;
		case 'd':
			dur = atof(optarg);
			break;
		case 'a':
			alpha = optarg;
			break;
		case 'p':
			runs = atoi(optarg);
			break;
		case 'x':
			visemed = optarg;
			break;
		case 'k':
			keep = optarg;
			break;
		case 's':
			parts = optarg;
			break;
		case 'h':
			fputs(usage, stdout);
			return 0;
		default:
			fputs(usage, stderr);
			return 2;
		}
	}
	int nfiles = argc - optind;
	if (!(min_cpu > 0.0) || trials < 1 || trials > MAX_TRIALS || runs < 0 || runs > 1000 ||
	    !(rate >= 8000.0 && rate <= 48000.0) || !(dur >= 2.0 && dur <= 3600.0) ||
	    (nfiles != 0 && nfiles != 2)) {
		fputs(usage, stderr);
		return 2;
	}
	char why[300];
	struct vm_model *m = NULL;
	vm_model_default(&m, why, sizeof why);
	if (!m) {
		fprintf(stderr, BENCH_NAME ": default model: %s\n", why);
		return 1;
	}

	struct clip clip = {0};
	char wav_path[4096], jsonl_path[4096], dir[4096] = "";
	int16_t *s16 = NULL;
	if (vm_alphabet_from_name(alpha, &clip.alphabet) < 0) {
		fprintf(stderr, BENCH_NAME ": unknown alphabet '%s'\n", alpha);
		return 2;
	}
	if (nfiles == 2) {
		if (read_wav(argv[optind], &clip.au) < 0 || read_jsonl(argv[optind + 1], &clip.ph) < 0)
			return 1;
		snprintf(wav_path, sizeof wav_path, "%s", argv[optind]);
		snprintf(jsonl_path, sizeof jsonl_path, "%s", argv[optind + 1]);
		clip.duration = (double)clip.au.n / clip.au.rate;
	} else {
		struct segments sg = {0};
		char name[64];
		snprintf(name, sizeof name, "built-in synthetic %.0f s", dur);
		synth_speech_segs(&clip.au, name, rate, dur, 85.0, 260.0, 0x5eed1234ull, &sg);
		quantise(&clip.au, &s16);
		clip.duration = (double)clip.au.n / clip.au.rate;
		builtin_phonemes(&sg, clip.duration, &clip.ph);
		free(sg.v);
		clip.alphabet = VM_ALPHA_SAMPA;
		if (keep) {
			snprintf(dir, sizeof dir, "%s", keep);
			mkdir(dir, 0755);
		} else {
			snprintf(dir, sizeof dir, "/tmp/bench-render-XXXXXX");
			if (!mkdtemp(dir)) {
				fprintf(stderr, BENCH_NAME ": mkdtemp: %s\n", strerror(errno));
				return 1;
			}
		}
		if (write_clip(dir, &clip.au, s16, &clip.ph, wav_path, jsonl_path, sizeof wav_path) <
		    0)
			return 1;
	}
	if (check_phons(&clip.ph, clip.duration) < 0)
		return 1;
	double speech_s = 0.0;
	for (size_t i = 0; i < clip.ph.n; i++)
		if (strcmp(clip.ph.v[i].sym, "_"))
			speech_s += clip.ph.v[i].end - clip.ph.v[i].start;

	printf("visemed render benchmark (CLOCK_PROCESS_CPUTIME_ID, 1 thread; %s)\n", BENCH_BUILD);
	printf("clip: %s, %.0f Hz, %.2f s, %zu phonemes (%.1f per s of audio, alphabet %s)\n",
	       clip.au.name, clip.au.rate, clip.duration, clip.ph.n,
	       (double)clip.ph.n / clip.duration, vm_alphabet_name(clip.alphabet));
	printf("model: built-in default, %d visemes, %.0f fps, lookahead %.0f ms, emotion %s, "
	       "voice %s\n",
	       m->n_visemes, m->fps, m->lookahead_s * 1e3, m->emotions[m->default_emotion].name,
	       m->default_profile < 0 ? "auto" : m->profiles[m->default_profile].name);
	printf("min %.2f CPU s per measurement, median of %d\n\n", min_cpu, trials);

	bool part_a = strchr(parts, 'a') != NULL, part_b = strchr(parts, 'b') != NULL;
	struct collect csv = {0};
	if (!part_a)
		goto part_b;

	/* (a) in process */
	struct render_count cnt;
	if (render_once(&clip, m, M_CSV, &csv, &cnt) < 0) {
		fprintf(stderr, BENCH_NAME ": render failed\n");
		return 1;
	}
	printf("(a) the render pipeline in process: %zu frames, %zu phonemes handed over "
	       "(%zu refused), %zu bytes of CSV\n",
	       cnt.frames, cnt.phonemes, cnt.refused, csv.n);
	for (int mo = 0; mo < M_COUNT; mo++) /* warm-up */
		render_once(&clip, m, (enum mode)mo, NULL, NULL);
	double v[M_COUNT][MAX_TRIALS];
	for (int i = 0; i < trials; i++)
		for (int mo = 0; mo < M_COUNT; mo++)
			v[mo][i] = measure_render(&clip, m, (enum mode)mo, min_cpu);
	double med[M_COUNT], spr[M_COUNT];
	for (int mo = 0; mo < M_COUNT; mo++)
		median_spread(v[mo], trials, &med[mo], &spr[mo]);
	double per60 = 60.0 / clip.duration;
	printf("%-38s %12s %6s %12s %10s %8s\n", "stage (cumulative)", "ms/render", "+-%",
	       "ms per 60 s", "x realtime", "us/frame");
	for (int mo = 0; mo < M_COUNT; mo++)
		printf("%-38s %12.2f %6.1f %12.2f %10.0f %8.2f\n", mode_name[mo], med[mo],
		       100.0 * spr[mo], med[mo] * per60, clip.duration * 1e3 / med[mo],
		       1e3 * med[mo] / (double)cnt.frames);
	printf("%-38s %12.2f %6s %12.2f %10s %8.2f\n", "  of which scheduler", med[M_SCHEDULER] - med[M_ANALYSER],
	       "", (med[M_SCHEDULER] - med[M_ANALYSER]) * per60, "",
	       1e3 * (med[M_SCHEDULER] - med[M_ANALYSER]) / (double)cnt.frames);
	printf("%-38s %12.2f %6s %12.2f %10s %8.2f\n", "  of which CSV formatting", med[M_CSV] - med[M_SCHEDULER],
	       "", (med[M_CSV] - med[M_SCHEDULER]) * per60, "",
	       1e3 * (med[M_CSV] - med[M_SCHEDULER]) / (double)cnt.frames);
	{
		/* creation and freeing of the analyser + scheduler render makes */
		long reps = 0;
		double t0 = cpu_now(), t;
		do {
			struct vm_analyser_config acfg;
			vm_analyser_config_init(&acfg, clip.au.rate);
			acfg.history_s = fmax(acfg.history_s, m->auto_window_s + 2.0 * m->lookahead_s + 1.0);
			struct vm_analyser *a;
			struct vm_scheduler *s;
			struct vm_scheduler_config scfg;
			vm_scheduler_config_init(&scfg, m);
			if (vm_analyser_new(&acfg, &a) < 0 || vm_scheduler_new(&scfg, a, &s) < 0)
				return 1;
			vm_scheduler_free(s);
			vm_analyser_free(a);
			reps++;
			t = cpu_now() - t0;
		} while (t < 0.3);
		double setup_ms = 1e3 * t / (double)reps;
		reps = 0;
		t0 = cpu_now();
		do {
			struct vm_model *mm = NULL;
	vm_model_default(&mm, why, sizeof why);
			vm_model_unref(mm);
			reps++;
			t = cpu_now() - t0;
		} while (t < 0.3);
		printf("(included above) analyser + scheduler new/free: %.3f ms per render; "
		       "(not included) parsing the built-in model: %.3f ms\n",
		       setup_ms, 1e3 * t / (double)reps);
	}
	printf("target: at most 50 ms per 60 s clip on one core: %s (%.1f ms)\n\n",
	       med[M_CSV] * per60 <= 50.0 ? "met" : "MISSED", med[M_CSV] * per60);
	fflush(stdout);

	/* (a) the program */
	if (runs > 0) {
		char out_path[4200];
		char tmpdir[] = "/tmp/bench-render-out-XXXXXX";
		if (!mkdtemp(tmpdir)) {
			fprintf(stderr, BENCH_NAME ": mkdtemp: %s\n", strerror(errno));
			return 1;
		}
		snprintf(out_path, sizeof out_path, "%s/frames.csv", tmpdir);
		char *args_file[] = {(char *)visemed, "render", "--alphabet",
				     (char *)vm_alphabet_name(clip.alphabet), wav_path, jsonl_path,
				     "-q", "-o", out_path, NULL};
		struct child_time ct;
		if (run_child(args_file, NULL, &ct) < 0) {
			fprintf(stderr, BENCH_NAME ": %s render failed (status %d)\n", visemed,
				ct.status);
			return 1;
		}
		size_t n = 0;
		char *got = slurp(out_path, &n);
		bool same = got && n == csv.n && !memcmp(got, csv.p, n);
		printf("(a) the program: %s render --alphabet %s %s %s -q -o /dev/null\n", visemed,
		       vm_alphabet_name(clip.alphabet), wav_path, jsonl_path);
		printf("    its CSV equals the in-process loop's byte for byte: %s (%zu bytes)\n",
		       same ? "yes" : "NO", n);
		free(got);
		unlink(out_path);
		rmdir(tmpdir);

		char *args_null[] = {(char *)visemed, "render", "--alphabet",
				     (char *)vm_alphabet_name(clip.alphabet), wav_path, jsonl_path,
				     "-q", "-o", "/dev/null", NULL};
		char *args_json[] = {(char *)visemed, "render", "--alphabet",
				     (char *)vm_alphabet_name(clip.alphabet), "--format", "json",
				     wav_path, jsonl_path, "-q", "-o", "/dev/null", NULL};
		char *args_help[] = {(char *)visemed, "render", "--help", NULL};
		char *args_true[] = {"/bin/true", NULL};
		struct {
			const char *name;
			char **argv;
		} kinds[] = {
			{"render -o /dev/null (CSV)", args_null},
			{"render --format json -o /dev/null", args_json},
			{"render --help (process start only)", args_help},
			{"/bin/true (fork + exec baseline)", args_true},
		};
		printf("%-38s %10s %10s %10s %10s %10s\n", "child process, median of runs",
		       "cpu ms", "min ms", "user ms", "sys ms", "wall ms");
		for (size_t kk = 0; kk < sizeof kinds / sizeof *kinds; kk++) {
			double cpu[1000], user[1000], sys[1000], wall[1000];
			run_child(kinds[kk].argv, NULL, &ct); /* warm-up */
			for (int i = 0; i < runs; i++) {
				if (run_child(kinds[kk].argv, NULL, &ct) < 0) {
					fprintf(stderr, BENCH_NAME ": %s failed\n", kinds[kk].name);
					return 1;
				}
				cpu[i] = ct.cpu_s;
				user[i] = ct.user_s;
				sys[i] = ct.sys_s;
				wall[i] = ct.wall_s;
			}
			double mc, mu, ms, mw, sp;
			qsort(cpu, (size_t)runs, sizeof *cpu, cmp_double);
			double minc = cpu[0];
			mc = runs % 2 ? cpu[runs / 2] : 0.5 * (cpu[runs / 2 - 1] + cpu[runs / 2]);
			median_spread(user, runs < 64 ? runs : 64, &mu, &sp);
			median_spread(sys, runs < 64 ? runs : 64, &ms, &sp);
			median_spread(wall, runs < 64 ? runs : 64, &mw, &sp);
			printf("%-38s %10.1f %10.1f %10.1f %10.1f %10.1f\n", kinds[kk].name, 1e3 * mc,
			       1e3 * minc, 1e3 * mu, 1e3 * ms, 1e3 * mw);
		}
		printf("    (%d runs each; rusage of the child has 1 ms to 4 ms granularity "
		       "on some kernels: see min)\n\n",
		       runs);
		fflush(stdout);
	}

part_b:
	if (!part_b)
		goto done;
	/* (b) the scheduler */
	printf("(b) vm_scheduler_frame per frame, audio analysed in advance, phonemes queued "
	       "1 s ahead (untimed)\n");
	printf("%-46s %8s %9s %6s %8s %7s %7s\n", "stream", "phon ms", "ns/frame", "+-%",
	       "min ns", "active", "(min)");
	struct {
		const char *name;
		bool dense;
		int profile;
	} cases[] = {
		{"dense, 10 active, voice auto (default)", true, -1},
		{"dense, 10 active, voice male (fixed)", true, 0},
		{"the clip's phonemes, voice auto", false, -1},
		{"the clip's phonemes, voice male", false, 0},
	};
	struct sched_run keep_run = {0};
	double dense_d = 0.0;
	for (size_t ci = 0; ci < sizeof cases / sizeof *cases; ci++) {
		struct sched_run r = {0};
		if (sched_setup(&r, m, &clip.au, cases[ci].profile) < 0) {
			fprintf(stderr, BENCH_NAME ": scheduler setup failed\n");
			return 1;
		}
		r.dense = cases[ci].dense;
		r.ph = &clip.ph;
		r.alphabet = clip.alphabet;
		if (r.dense) {
			if (dense_d == 0.0)
				dense_d = find_dense_d(&r, 10);
			r.d = dense_d;
		}
		double med_ns, spread, least, mean_active = 0.0;
		measure_sched(&r, min_cpu, trials, &med_ns, &spread, &least);
		size_t tot = 0;
		for (int i = 0; i <= VM_MAX_VISEMES; i++) {
			mean_active += (double)i * (double)r.hist[i];
			tot += r.hist[i];
		}
		mean_active /= (double)tot;
		printf("%-46s %8.2f %9.0f %6.1f %8.0f %7.2f %7zu\n", cases[ci].name,
		       r.dense ? r.d * 1e3 : 1e3 * speech_s / (double)clip.ph.n, med_ns,
		       100.0 * spread, least, mean_active, r.min_active);
		if (ci == 0) {
			print_hist(&r);
			keep_run = r;
		} else {
			sched_teardown(&r);
		}
		fflush(stdout);
	}
	printf("    active = mean number of visemes with weight > 0 per frame (sil excluded); "
	       "phon ms = phoneme length (dense) or mean speech phoneme length\n\n");

	printf("frame encoding, on the dense run's %zu frames of %d weights\n", keep_run.frames,
	       m->n_visemes);
	printf("%-46s %9s %6s %8s %9s\n", "function", "ns/frame", "+-%", "min ns", "bytes");
	for (int json = 1; json >= 0; json--) {
		double mf, sf, lf, bytes;
		measure_format(&keep_run, json, min_cpu, trials, &mf, &sf, &lf, &bytes);
		printf("%-46s %9.0f %6.1f %8.0f %9.1f\n",
		       json ? "vm_encode_frame_json (with f0, intensity)" : "vm_encode_frame_csv", mf,
		       100.0 * sf, lf, bytes);
	}
	sched_teardown(&keep_run);

done:
	if (nfiles == 0 && !keep) {
		unlink(wav_path);
		unlink(jsonl_path);
		rmdir(dir);
	}
	free(csv.p);
	free(clip.au.x);
	free(clip.ph.v);
	free(s16);
	vm_model_unref(m);
	return sink == 12345.678 ? 3 : 0;
}
