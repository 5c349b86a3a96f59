/* visemed render: viseme weights for a WAV and its phonemes, offline. */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "render.h"
#include "visemed/pipeline.h"
#include "visemed/retarget.h"

static const char usage[] =
	"usage: visemed render [OPTIONS] AUDIO.wav [PHONEMES]\n"
	"\n"
	"Viseme weights for an audio file (any libsndfile reads: WAV, FLAC, Ogg,\n"
	"Opus, MP3; channels averaged, resampled to 8-48 kHz) and its phonemes,\n"
	"frame k at time k/fps,\n"
	"computed exactly as visemed serve would stream them.  PHONEMES is JSON\n"
	"lines {\"p\": \"h\", \"start\": 0.00, \"end\": 0.05} (seconds), a Praat\n"
	"TextGrid (the \"phones\" or \"SPEAKER - phones\" tier, as the Montreal\n"
	"Forced Aligner writes), Amazon Polly speech marks, Azure Speech viseme\n"
	"and word events, or word timings (Whisper's, ElevenLabs' alignments),\n"
	"told apart by their content (--input).\n"
	"Without PHONEMES they are recognised in the audio (English phones), as a\n"
	"recognising session of visemed serve would (default lookahead 175 ms,\n"
	"250 with --recogniser allphone), or,\n"
	"given the transcript, aligned to it (--text, --text-file).\n"
	"\n"
	"CSV columns: time_s, f0_hz and intensity_db of the analysis frame at that\n"
	"time, then one weight (0..1) per viseme, the rest viseme 'sil' included.\n"
	"\n"
	"options:\n"
	"  --input I         what PHONEMES is: auto (default: by its content),\n"
	"                    jsonl, textgrid, polly, azure or words\n"
	"  --tier NAME       the TextGrid tier to read (default: the phone tier)\n"
	"  --words-voice V   the espeak-ng voice that pronounces words (default\n"
	"                    en-us)\n"
	"  --alphabet A      sampa (default), xsampa, arpabet, ipa, espeak\n"
	"  --emotion E       neutral (default), happy, sad, angry, or the model's own\n"
	"  --voice V         auto (default: learnt from the audio), male, female\n"
	"  --lookahead MS    how far ahead of a frame it may look (default 120)\n"
	"  --fps N           frames per second (default 60)\n"
	"  --format F        csv (default), json (the protocol's messages, one per\n"
	"                    line) or cues (Rhubarb's {\"mouthCues\": [...]}, for a\n"
	"                    one-hot set: --output-set rhubarb)\n"
	"  --output-set SET  the names the frames carry: visemes (default), oculus,\n"
	"                    arkit, vrm, vrm0, live2d, rhubarb, or a set's JSON file\n"
	"                    (docs/OUTPUTS.md)\n"
	"  --clip-stats S    running (default, as live) or whole (the paper's\n"
	"                    whole-file statistics; offline only)\n"
	"  --text T          the transcript of the audio: its words' phonemes are\n"
	"                    aligned to it instead of read from PHONEMES\n"
	"  --text-file F     the same, from a file\n"
	"  --recogniser R    without PHONEMES or text: spectral (default) or\n"
	"                    allphone (PocketSphinx)\n"
	"  --model FILE      the model (default: the built-in config/model.json)\n"
	"  -o, --output FILE write to FILE instead of standard output\n"
	"  -q, --quiet       no warnings\n"
	"  -h, --help        this text\n";

int vm_cli_model_options(const char *cmd, const char *model_path, struct vm_model **out)
{
	char why[300];
	int e = model_path ? vm_model_load(model_path, out, why, sizeof why)
			   : vm_model_default(out, why, sizeof why);
	if (e < 0)
		vm_cli_error(cmd, "%s", why);
	return e;
}

int vm_cli_common_option(const char *cmd, int c, const char *arg, struct vm_cli_common *o)
{
	switch (c) {
	case OPT_ALPHABET:
		if (vm_alphabet_from_name(arg, &o->alphabet) < 0) {
			vm_cli_error(cmd, "--alphabet: '%s' is not sampa, xsampa, arpabet, ipa "
					  "or espeak", arg);
			return -1;
		}
		o->alphabet_set = true;
		return 1;
	case OPT_EMOTION:
		o->emotion = arg;
		return 1;
	case OPT_VOICE:
		o->voice = arg;
		return 1;
	case OPT_LOOKAHEAD:
		if (vm_cli_double(cmd, "--lookahead", arg, &o->lookahead_ms) < 0)
			return -1;
		if (o->lookahead_ms < 0 || o->lookahead_ms > 2000) {
			vm_cli_error(cmd, "--lookahead must be 0-2000 ms");
			return -1;
		}
		return 1;
	case OPT_FPS:
		if (vm_cli_double(cmd, "--fps", arg, &o->fps) < 0)
			return -1;
		if (o->fps < 1 || o->fps > 1000) {
			vm_cli_error(cmd, "--fps must be 1-1000");
			return -1;
		}
		return 1;
	case OPT_MODEL:
		o->model_path = arg;
		return 1;
	default:
		return 0;
	}
}

int vm_cli_common_apply(const char *cmd, const struct vm_cli_common *c, const struct vm_model *m,
			struct vm_render_opts *o)
{
	if (c->alphabet_set)
		o->alphabet = c->alphabet;
	if (c->emotion && (o->emotion = vm_model_emotion(m, c->emotion)) < 0) {
		vm_cli_error(cmd, "--emotion: the model has no emotion '%s'", c->emotion);
		return -1;
	}
	if (c->voice && vm_model_profile(m, c->voice, &o->profile) < 0) {
		vm_cli_error(cmd, "--voice: '%s' is not auto or a profile of the model", c->voice);
		return -1;
	}
	if (c->lookahead_ms >= 0)
		o->lookahead_s = c->lookahead_ms / 1e3;
	if (c->fps > 0)
		o->fps = c->fps;
	return 0;
}

int vm_cmd_render(int argc, char **argv)
{
	static const struct option opts[] = {
		VM_CLI_COMMON_OPTIONS,
		{"format", required_argument, NULL, 'f'},
		{"input", required_argument, NULL, 'I'},
		{"tier", required_argument, NULL, 'G'},
		{"words-voice", required_argument, NULL, 'W'},
		{"output-set", required_argument, NULL, 'S'},
		{"text", required_argument, NULL, 't'},
		{"text-file", required_argument, NULL, 'T'},
		{"recogniser", required_argument, NULL, 'R'},
		{"clip-stats", required_argument, NULL, 'c'},
		{"output", required_argument, NULL, 'o'},
		{"quiet", no_argument, NULL, 'q'},
		{"help", no_argument, NULL, 'h'},
		{NULL, 0, NULL, 0},
	};
	struct vm_cli_common common = VM_CLI_COMMON_INIT;
	const char *output = NULL, *format = "csv", *stats = "running", *text = NULL,
		   *text_file = NULL, *set_name = NULL, *recogniser = NULL, *input = "auto",
		   *tier = NULL, *words_voice = NULL;
	bool quiet = false;
	int c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:qh", opts, NULL)) != -1) {
		int r = vm_cli_common_option("render", c, optarg, &common);
		if (r < 0)
			return 2;
		if (r > 0)
			continue;
		switch (c) {
		case 'f':
			format = optarg;
			break;
		case 'S':
			set_name = optarg;
			break;
		case 'I':
			input = optarg;
			break;
		case 'G':
			tier = optarg;
			break;
		case 'W':
			words_voice = optarg;
			break;
		case 'c':
			stats = optarg;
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
		case 'o':
			output = optarg;
			break;
		case 'q':
			quiet = true;
			break;
		case 'h':
			return vm_cli_usage(usage, true);
		default:
			return vm_cli_usage(usage, false);
		}
	}
	if (optind != argc - 2 && optind != argc - 1) {
		vm_cli_error("render", "expects AUDIO.wav and, unless they are to be recognised, "
				       "PHONEMES (see visemed render --help)");
		return 2;
	}
	const char *phonemes = optind == argc - 2 ? argv[optind + 1] : NULL;
	if (phonemes && (text || text_file)) {
		vm_cli_error("render", "PHONEMES and --text: the phonemes come from one of them");
		return 2;
	}

	if (strcmp(format, "csv") && strcmp(format, "json") && strcmp(format, "cues")) {
		vm_cli_error("render", "--format: want csv, json or cues, not '%s'", format);
		return 2;
	}
	static const char *const inputs[] = {"auto", "jsonl", "textgrid", "polly", "azure", "words"};
	int input_kind = -1;
	for (int i = 0; i < (int)(sizeof inputs / sizeof *inputs); i++)
		if (!strcmp(input, inputs[i]))
			input_kind = i;
	if (input_kind < 0) {
		vm_cli_error("render", "--input: want auto, jsonl, textgrid, polly, azure or words, "
				       "not '%s'", input);
		return 2;
	}
	if (strcmp(stats, "running") && strcmp(stats, "whole")) {
		vm_cli_error("render", "--clip-stats: want running or whole, not '%s'", stats);
		return 2;
	}
	char *transcript;
	if (vm_cli_transcript("render", text, text_file, &transcript) < 0)
		return 2;
	struct vm_model *m;
	if (vm_cli_model_options("render", common.model_path, &m) < 0) {
		free(transcript);
		return 1;
	}
	struct vm_retarget *set = NULL;
	char why[512];
	if (set_name && vm_retarget_load(set_name, m, &set, why, sizeof why) < 0) {
		vm_cli_error("render", "--output-set: %s", why);
		vm_model_unref(m);
		free(transcript);
		return 2;
	}
	if (!strcmp(format, "cues") && !(set && vm_retarget_one_hot(set))) {
		vm_cli_error("render", "--format cues: want a one-hot output set (--output-set "
				       "rhubarb)");
		vm_retarget_free(set);
		vm_model_unref(m);
		free(transcript);
		return 2;
	}
	struct vm_render_opts o;
	vm_render_opts_init(&o, m, "render");
	o.output = set;
	o.format = !strcmp(format, "json")   ? VM_RENDER_JSON
		   : !strcmp(format, "cues") ? VM_RENDER_CUES
					     : VM_RENDER_CSV;
	o.whole_clip_stats = !strcmp(stats, "whole");
	o.recogniser = recogniser;
	o.input = (enum vm_render_input)input_kind;
	o.tier = tier;
	o.words_voice = words_voice;
	if (quiet)
		o.warnings = NULL;
	o.text = transcript;
	if (!phonemes && !transcript)
		o.lookahead_s = vm_pipeline_recognise_lookahead_s(recogniser);
	if (vm_cli_common_apply("render", &common, m, &o) < 0) {
		vm_retarget_free(set);
		vm_model_unref(m);
		free(transcript);
		return 2;
	}
	FILE *out = stdout;
	if (output && !(out = fopen(output, "w"))) {
		vm_cli_error("render", "%s: cannot write: %s", output, strerror(errno));
		vm_retarget_free(set);
		vm_model_unref(m);
		free(transcript);
		return 1;
	}
	int rc = 0;
	if (vm_render(&o, argv[optind], phonemes, out, why, sizeof why) < 0) {
		vm_cli_error("render", "%s", why);
		rc = 1;
	}
	if (out != stdout && fclose(out) != 0 && rc == 0) {
		vm_cli_error("render", "%s: write failed", output);
		rc = 1;
	}
	vm_retarget_free(set);
	vm_model_unref(m);
	free(transcript);
	return rc;
}
