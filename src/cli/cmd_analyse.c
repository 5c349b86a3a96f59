/* visemed analyse: the pitch and intensity track of a WAV file as CSV. */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "visemed/analyser.h"
#include "wav.h"

static const char usage[] =
	"usage: visemed analyse [OPTIONS] AUDIO.wav\n"
	"\n"
	"Prints the pitch and intensity track of an audio file (WAV, FLAC, Ogg,\n"
	"Opus, MP3 ...; channels averaged, resampled to 8-48 kHz) as CSV: time_s,f0_hz,voiced,intensity_db, one row per\n"
	"10 ms hop.  time_s is the centre of the analysis window; f0_hz is 0 when\n"
	"the frame is unvoiced; intensity_db is dB re 2e-5 with full scale as one\n"
	"unit of pressure (a full-scale sine reads 90.97 dB; silence -300).\n"
	"\n"
	"options:\n"
	"  --f0-min HZ      pitch floor (default 75)\n"
	"  --f0-max HZ      pitch ceiling (default 600)\n"
	"  --path-lag N     frames the pitch path finder looks ahead (default 5)\n"
	"  -o, --output F   write the CSV to F instead of standard output\n"
	"  -h, --help       this text\n";

int vm_cmd_analyse(int argc, char **argv)
{
	static const struct option opts[] = {
		{"f0-min", required_argument, NULL, 'f'}, {"f0-max", required_argument, NULL, 'F'},
		{"path-lag", required_argument, NULL, 'l'}, {"output", required_argument, NULL, 'o'},
		{"help", no_argument, NULL, 'h'},         {NULL, 0, NULL, 0},
	};
	double f0_min = 75.0, f0_max = 600.0;
	int lag = 5, c;
	const char *output = NULL;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
		switch (c) {
		case 'f':
			if (vm_cli_double("analyse", "--f0-min", optarg, &f0_min) < 0)
				return 2;
			break;
		case 'F':
			if (vm_cli_double("analyse", "--f0-max", optarg, &f0_max) < 0)
				return 2;
			break;
		case 'l':
			if (vm_cli_int("analyse", "--path-lag", optarg, &lag) < 0)
				return 2;
			break;
		case 'o':
			output = optarg;
			break;
		case 'h':
			return vm_cli_usage(usage, true);
		default:
			return vm_cli_usage(usage, false);
		}
	}
	if (optind != argc - 1) {
		vm_cli_error("analyse", "expects one AUDIO.wav (see visemed analyse --help)");
		return 2;
	}
	const char *path = argv[optind];
	char why[256];
	struct vm_wav *wav;
	if (vm_wav_open(path, &wav, why, sizeof why) < 0) {
		vm_cli_error("analyse", "%s: %s", path, why);
		return 1;
	}
	if (vm_wav_note(wav))
		fprintf(stderr, "visemed analyse: warning: %s: %s\n", path, vm_wav_note(wav));
	struct vm_analyser_config cfg;
	vm_analyser_config_init(&cfg, vm_wav_rate_hz(wav));
	cfg.f0_min_hz = f0_min;
	cfg.f0_max_hz = f0_max;
	cfg.path_lag_frames = lag;
	char bad[160];
	if (vm_analyser_config_check(&cfg, bad, sizeof bad) < 0) {
		vm_cli_error("analyse", "%s", bad);
		vm_wav_close(wav);
		return 2;
	}
	struct vm_analyser *a;
	if (vm_analyser_new(&cfg, &a) < 0) {
		vm_cli_error("analyse", "out of memory");
		vm_wav_close(wav);
		return 1;
	}
	FILE *out = stdout;
	if (output && !(out = fopen(output, "w"))) {
		vm_cli_error("analyse", "%s: cannot write: %s", output, strerror(errno));
		vm_analyser_free(a);
		vm_wav_close(wav);
		return 1;
	}

	fputs("time_s,f0_hz,voiced,intensity_db\n", out);
	float buf[4096];
	size_t printed = 0, n;
	bool done = false;
	while (!done) {
		n = vm_wav_read(wav, buf, sizeof buf / sizeof *buf);
		if (n > 0)
			vm_analyser_push_f32(a, buf, n);
		else {
			vm_analyser_finish(a);
			done = true;
		}
		struct vm_track_frame t;
		for (; printed < vm_analyser_frames_ready(a); printed++) {
			vm_analyser_frame(a, printed, &t);
			fprintf(out, "%.4f,%.3f,%d,%.3f\n", t.time_s, t.f0_hz, t.voiced ? 1 : 0,
				t.intensity_db);
		}
	}
	int rc = 0;
	if (out != stdout ? fclose(out) != 0 : fflush(out) != 0) {
		vm_cli_error("analyse", "%s: write failed", output ? output : "standard output");
		rc = 1;
	}
	vm_analyser_free(a);
	vm_wav_close(wav);
	return rc;
}
