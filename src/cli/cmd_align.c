/* visemed align: the phonemes found in a WAV, as JSON lines or a TextGrid
 * that `visemed render --alphabet arpabet` reads back. */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "render.h"
#include "visemed/recognise.h"

#define BLOCK 16384

static const char usage[] =
	"usage: visemed align [OPTIONS] AUDIO.wav\n"
	"\n"
	"The phonemes recognised in an audio file (English phones; WAV, FLAC,\n"
	"Ogg, Opus, MP3 ...),\n"
	"or with --text its transcript's phonemes aligned to it, in ARPAbet with\n"
	"their times: JSON lines {\"p\": \"AA\", \"start\": 0.12, \"end\": 0.19}\n"
	"(seconds), or a Praat TextGrid with one tier \"phones\".\n"
	"`visemed render AUDIO.wav FILE --alphabet arpabet` renders them.\n"
	"\n"
	"options:\n"
	"  --text T           the transcript: its words (CMU dictionary, else\n"
	"                     espeak-ng's pronunciation) aligned to the audio\n"
	"  --text-file F      the same, from a file\n"
	"  --format F         jsonl (default) or textgrid\n"
	"  --recogniser R     without --text: spectral (default; the viseme class\n"
	"                     of each 10 ms, as one phone of it) or allphone\n"
	"                     (PocketSphinx's phone search)\n"
	"  -o, --output FILE  write to FILE instead of standard output\n"
	"  -h, --help         this text\n";

struct phones {
	struct vm_recognised *v;
	size_t n, cap;
};

/* A recogniser may report a long phoneme in pieces as it goes: one here. */
static int keep(struct phones *ph, const struct vm_recognised *r)
{
	struct vm_recognised *last = ph->n ? &ph->v[ph->n - 1] : NULL;
	if (last && !strcmp(last->symbol, r->symbol) && last->end_s == r->start_s) {
		last->end_s = r->end_s;
		last->known_s = r->known_s;
		return 0;
	}
	if (ph->n == ph->cap) {
		size_t cap = ph->cap ? 2 * ph->cap : 256;
		struct vm_recognised *v = realloc(ph->v, cap * sizeof *v);
		if (!v)
			return -ENOMEM;
		ph->v = v;
		ph->cap = cap;
	}
	ph->v[ph->n++] = *r;
	return 0;
}

static void align_warning(const char *line, void *arg)
{
	(void)arg;
	fprintf(stderr, "visemed align: warning: %s\n", line);
}

/* Every phoneme of the file, in time order: recognised, or aligned from a
 * transcript. */
static int recognise_file(const char *path, const char *text, const char *method,
			  struct phones *ph, double *duration_s)
{
	char why[300];
	struct vm_wav *w;
	int e = vm_wav_open(path, &w, why, sizeof why);
	if (e < 0) {
		vm_cli_error("align", "%s: %s", path, why);
		return e;
	}
	if (vm_wav_note(w))
		fprintf(stderr, "visemed align: warning: %s: %s\n", path, vm_wav_note(w));
	*duration_s = (double)vm_wav_frames(w) / vm_wav_rate_hz(w);
	if (text) {
		e = vm_align_wav(w, text, align_warning, NULL, &ph->v, &ph->n, why, sizeof why);
		if (e < 0)
			vm_cli_error("align", "%s: %s", path, why);
		vm_wav_close(w);
		return e;
	}
	struct vm_recogniser_config c;
	vm_recogniser_config_init(&c, vm_wav_rate_hz(w));
	c.method = method;
	struct vm_recogniser *r = NULL;
	float *x = malloc(BLOCK * sizeof *x);
	if (!x)
		e = -ENOMEM;
	else if ((e = vm_recogniser_new(&c, &r, why, sizeof why)) < 0)
		vm_cli_error("align", "%s", why);
	size_t n;
	struct vm_recognised one;
	while (e == 0 && (n = vm_wav_read(w, x, BLOCK)) > 0) {
		e = vm_recogniser_push_f32(r, x, n);
		while (e == 0 && vm_recogniser_next(r, &one) == 1)
			e = keep(ph, &one);
	}
	if (e == 0)
		e = vm_recogniser_finish(r);
	while (e == 0 && vm_recogniser_next(r, &one) == 1)
		e = keep(ph, &one);
	if (e == -ENOMEM)
		vm_cli_error("align", "out of memory");
	vm_recogniser_free(r);
	free(x);
	vm_wav_close(w);
	return e;
}

static void write_jsonl(FILE *out, const struct phones *ph)
{
	for (size_t i = 0; i < ph->n; i++)
		fprintf(out, "{\"p\": \"%s\", \"start\": %.6f, \"end\": %.6f}\n", ph->v[i].symbol,
			ph->v[i].start_s, ph->v[i].end_s);
}

/* Praat's long text format: one interval tier covering the whole file, the
 * gaps between phonemes as empty intervals (Praat wants no holes). */
static void write_textgrid(FILE *out, const struct phones *ph, double duration_s)
{
	size_t n = 0;
	double at = 0.0;
	for (size_t i = 0; i < ph->n; i++) {
		n += ph->v[i].start_s > at + 1e-9 ? 2 : 1;
		at = ph->v[i].end_s;
	}
	bool tail = duration_s > at + 1e-9;
	if (duration_s < at)
		duration_s = at;
	fprintf(out, "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n"
		     "xmin = 0\nxmax = %.6f\ntiers? <exists>\nsize = 1\nitem []:\n"
		     "    item [1]:\n        class = \"IntervalTier\"\n        name = \"phones\"\n"
		     "        xmin = 0\n        xmax = %.6f\n        intervals: size = %zu\n",
		duration_s, duration_s, n + tail);
	size_t k = 0;
	at = 0.0;
	for (size_t i = 0; i <= ph->n; i++) {
		double start = i < ph->n ? ph->v[i].start_s : duration_s;
		if (start > at + 1e-9)
			fprintf(out, "        intervals [%zu]:\n            xmin = %.6f\n"
				     "            xmax = %.6f\n            text = \"\"\n",
				++k, at, start);
		if (i == ph->n)
			break;
		fprintf(out, "        intervals [%zu]:\n            xmin = %.6f\n"
			     "            xmax = %.6f\n            text = \"%s\"\n",
			++k, start, ph->v[i].end_s, ph->v[i].symbol);
		at = ph->v[i].end_s;
	}
}

int vm_cmd_align(int argc, char **argv)
{
	static const struct option opts[] = {
		{"format", required_argument, NULL, 'f'},
		{"output", required_argument, NULL, 'o'},
		{"text", required_argument, NULL, 't'},
		{"text-file", required_argument, NULL, 'T'},
		{"recogniser", required_argument, NULL, 'R'},
		{"help", no_argument, NULL, 'h'},
		{NULL, 0, NULL, 0},
	};
	const char *format = "jsonl", *output = NULL, *text = NULL, *text_file = NULL,
		   *recogniser = NULL;
	int c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
		switch (c) {
		case 'f':
			format = optarg;
			break;
		case 'o':
			output = optarg;
			break;
		case 't':
			text = optarg;
			break;
		case 'T':
			text_file = optarg;
			break;
		case 'R':
			recogniser = optarg;
			break;
		case 'h':
			return vm_cli_usage(usage, true);
		default:
			return vm_cli_usage(usage, false);
		}
	}
	if (optind != argc - 1) {
		vm_cli_error("align", "expects AUDIO.wav (see visemed align --help)");
		return 2;
	}
	if (strcmp(format, "jsonl") && strcmp(format, "textgrid")) {
		vm_cli_error("align", "--format: want jsonl or textgrid, not '%s'", format);
		return 2;
	}
	char *transcript;
	if (vm_cli_transcript("align", text, text_file, &transcript) < 0)
		return 2;
	struct phones ph = {0};
	double duration_s = 0.0;
	int e = recognise_file(argv[optind], transcript, recogniser, &ph, &duration_s);
	free(transcript);
	if (e < 0) {
		free(ph.v);
		return 1;
	}
	FILE *out = stdout;
	if (output && !(out = fopen(output, "w"))) {
		vm_cli_error("align", "%s: cannot write: %s", output, strerror(errno));
		free(ph.v);
		return 1;
	}
	if (!strcmp(format, "jsonl"))
		write_jsonl(out, &ph);
	else
		write_textgrid(out, &ph, duration_s);
	int rc = 0;
	if (fflush(out) != 0 || ferror(out)) {
		vm_cli_error("align", "%s: write failed", output ? output : "standard output");
		rc = 1;
	}
	if (out != stdout)
		fclose(out);
	free(ph.v);
	return rc;
}
