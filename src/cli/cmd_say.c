/* visemed say: the built-in demo and a real TTS source.  Synthesises text
 * with espeak-ng, takes its phoneme events as the phoneme stream and renders
 * the viseme weights. */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "render.h"
#include "tts.h"
#include "wav.h"

static const char usage[] =
	"usage: visemed say [OPTIONS] \"TEXT\" -o DIR\n"
	"\n"
	"Speaks TEXT with espeak-ng and writes DIR/speech.wav (16-bit mono),\n"
	"DIR/phonemes.jsonl (espeak-ng's phoneme events as intervals, alphabet\n"
	"espeak) and DIR/frames.csv (what visemed render makes of the two).\n"
	"\n"
	"options:\n"
	"  --tts-voice V     espeak-ng voice (default en-us; espeak-ng --voices)\n"
	"  --pitch P         espeak-ng pitch 0-99 (default 50)\n"
	"  --range R         espeak-ng pitch range 0-99 (default 50)\n"
	"  --speed WPM       words per minute (default 175)\n"
	"  --amplitude A     espeak-ng amplitude 0-200 (default 100)\n"
	"  --voice V         voice profile: auto (default), male, female\n"
	"  --emotion E       neutral (default), happy, sad, angry\n"
	"  --lookahead MS    as for render (default 120)\n"
	"  --fps N           as for render (default 60)\n"
	"  --model FILE      the model (default: built in)\n"
	"  -o, --output DIR  where to write (created if missing)\n"
	"  -h, --help        this text\n";

static int write_phonemes(const char *path, const struct vm_tts_result *r)
{
	FILE *f = fopen(path, "w");
	if (!f)
		return -1;
	for (size_t i = 0; i < r->n_phonemes; i++) {
		fputs("{\"p\": \"", f);
		for (const char *c = r->phonemes[i].symbol; *c; c++) {
			if (*c == '"' || *c == '\\')
				fputc('\\', f);
			fputc(*c, f);
		}
		fprintf(f, "\", \"start\": %.6f, \"end\": %.6f}\n", r->phonemes[i].start_s,
			r->phonemes[i].end_s);
	}
	return fclose(f);
}

int vm_cmd_say(int argc, char **argv)
{
	enum { OPT_TTS_VOICE = 2000, OPT_PITCH, OPT_RANGE, OPT_SPEED, OPT_AMPLITUDE };
	static const struct option opts[] = {
		VM_CLI_COMMON_OPTIONS,
		{"tts-voice", required_argument, NULL, OPT_TTS_VOICE},
		{"pitch", required_argument, NULL, OPT_PITCH},
		{"range", required_argument, NULL, OPT_RANGE},
		{"speed", required_argument, NULL, OPT_SPEED},
		{"amplitude", required_argument, NULL, OPT_AMPLITUDE},
		{"output", required_argument, NULL, 'o'},
		{"help", no_argument, NULL, 'h'},
		{NULL, 0, NULL, 0},
	};
	struct vm_cli_common common = VM_CLI_COMMON_INIT;
	struct vm_tts_opts tts = {.voice = "en-us", .pitch = -1, .range = -1, .amplitude = -1};
	const char *dir = NULL;
	int c, *target;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
		int r = vm_cli_common_option("say", c, optarg, &common);
		if (r < 0)
			return 2;
		if (r > 0)
			continue;
		const char *name = NULL;
		int lo = 0, hi = 0;
		target = NULL;
		switch (c) {
		case OPT_TTS_VOICE:
			tts.voice = optarg;
			break;
		case OPT_PITCH:
			target = &tts.pitch, name = "--pitch", lo = 0, hi = 99;
			break;
		case OPT_RANGE:
			target = &tts.range, name = "--range", lo = 0, hi = 99;
			break;
		case OPT_SPEED:
			target = &tts.rate_wpm, name = "--speed", lo = 80, hi = 450;
			break;
		case OPT_AMPLITUDE:
			target = &tts.amplitude, name = "--amplitude", lo = 0, hi = 200;
			break;
		case 'o':
			dir = optarg;
			break;
		case 'h':
			return vm_cli_usage(usage, true);
		default:
			return vm_cli_usage(usage, false);
		}
		if (target) {
			if (vm_cli_int("say", name, optarg, target) < 0)
				return 2;
			if (*target < lo || *target > hi) {
				vm_cli_error("say", "%s must be %d-%d", name, lo, hi);
				return 2;
			}
		}
	}
	if (optind != argc - 1 || !dir) {
		vm_cli_error("say", "expects \"TEXT\" and -o DIR (see visemed say --help)");
		return 2;
	}
	if (common.alphabet_set) {
		vm_cli_error("say", "--alphabet does not apply: espeak-ng's events are read as "
				    "alphabet espeak");
		return 2;
	}
	struct vm_model *m;
	if (vm_cli_model_options("say", common.model_path, &m) < 0)
		return 1;
	struct vm_render_opts o;
	vm_render_opts_init(&o, m, "say");
	o.alphabet = VM_ALPHA_ESPEAK;
	int rc = 1;
	struct vm_tts_result r = {0};
	char why[300], wav[4096], ph[4096], csv[4096];
	if (vm_cli_common_apply("say", &common, m, &o) < 0) {
		rc = 2;
		goto out;
	}
	if (mkdir(dir, 0777) < 0 && errno != EEXIST) {
		vm_cli_error("say", "%s: cannot create: %s", dir, strerror(errno));
		goto out;
	}
	snprintf(wav, sizeof wav, "%s/speech.wav", dir);
	snprintf(ph, sizeof ph, "%s/phonemes.jsonl", dir);
	snprintf(csv, sizeof csv, "%s/frames.csv", dir);
	if (vm_tts_speak(argv[optind], &tts, &r, why, sizeof why) < 0) {
		vm_cli_error("say", "%s", why);
		goto out;
	}
	if (vm_wav_write_s16(wav, r.samples, r.n_samples, r.rate_hz, why, sizeof why) < 0) {
		vm_cli_error("say", "%s: %s", wav, why);
		goto out;
	}
	if (write_phonemes(ph, &r) != 0) {
		vm_cli_error("say", "%s: cannot write: %s", ph, strerror(errno));
		goto out;
	}
	FILE *f = fopen(csv, "w");
	if (!f) {
		vm_cli_error("say", "%s: cannot write: %s", csv, strerror(errno));
		goto out;
	}
	char rwhy[512];
	rc = 0;
	if (vm_render(&o, wav, ph, f, rwhy, sizeof rwhy) < 0) {
		vm_cli_error("say", "%s", rwhy);
		rc = 1;
	}
	if (fclose(f) != 0 && rc == 0) {
		vm_cli_error("say", "%s: write failed", csv);
		rc = 1;
	}
	if (rc == 0)
		printf("%s\n%s\n%s\n", wav, ph, csv);
out:
	vm_tts_result_free(&r);
	vm_model_unref(m);
	return rc;
}
