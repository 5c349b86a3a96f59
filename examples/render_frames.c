/* render_frames — libvisemed embedded as a game engine would embed it.
 *
 *     render_frames [--alphabet A] AUDIO.wav PHONEMES.jsonl > frames.csv
 *
 * An engine has the audio of a line of dialogue and its phoneme timings
 * (from its TTS or a forced aligner), and wants viseme weights once per
 * video frame.  This program does that for a mono WAV and a JSON-lines file
 * of {"p": "h", "start": 0.10, "end": 0.18}, and prints the weights as CSV.
 * It feeds the pipeline exactly as `visemed render` does, so for input that
 * render accepts without warnings the output is the same, byte for byte.
 *
 * Build it against an installed libvisemed (pkg-config name `visemed`):
 *
 *     meson setup build examples && meson compile -C build
 */
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <sndfile.h>
#include <visemed/visemed.h>

struct phoneme {
	char symbol[32];
	double start_s, end_s;
};

/* Reads the whole file: an engine has its line of dialogue in memory. */
static float *read_wav(const char *path, double *rate_hz, size_t *n)
{
	SF_INFO info = {0};
	SNDFILE *f = sf_open(path, SFM_READ, &info);
	if (!f) {
		fprintf(stderr, "render_frames: %s: %s\n", path, sf_strerror(NULL));
		return NULL;
	}
	float *x = NULL;
	if (info.channels != 1)
		fprintf(stderr, "render_frames: %s: %d channels; give a mono WAV\n", path,
			info.channels);
	else if (info.frames <= 0 || !(x = malloc((size_t)info.frames * sizeof *x)))
		fprintf(stderr, "render_frames: %s: no audio, or too long to hold\n", path);
	else
		*n = (size_t)sf_readf_float(f, x, info.frames);
	*rate_hz = info.samplerate;
	sf_close(f);
	return x;
}

/* One phoneme per line; blank lines are skipped.  The list is in the order
 * of the file, which must be the order in time (visemed render checks it). */
static struct phoneme *read_phonemes(const char *path, size_t *n)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		fprintf(stderr, "render_frames: %s: cannot open: %s\n", path, strerror(errno));
		return NULL;
	}
	struct phoneme *list = NULL;
	size_t cap = 0;
	char line[4096];
	int lineno = 0;
	*n = 0;
	while (fgets(line, sizeof line, f)) {
		lineno++;
		if (strspn(line, " \t\r\n") == strlen(line))
			continue;
		cJSON *o = cJSON_Parse(line);
		const cJSON *p = cJSON_GetObjectItemCaseSensitive(o, "p");
		const cJSON *start = cJSON_GetObjectItemCaseSensitive(o, "start");
		const cJSON *end = cJSON_GetObjectItemCaseSensitive(o, "end");
		if (!cJSON_IsString(p) || strlen(p->valuestring) >= sizeof list->symbol ||
		    !cJSON_IsNumber(start) || !cJSON_IsNumber(end)) {
			fprintf(stderr,
				"render_frames: %s line %d: want {\"p\": \"h\", \"start\": 0.1, "
				"\"end\": 0.2}\n",
				path, lineno);
			cJSON_Delete(o);
			free(list);
			fclose(f);
			return NULL;
		}
		if (*n == cap) {
			cap = cap ? 2 * cap : 64;
			struct phoneme *bigger = realloc(list, cap * sizeof *list);
			if (!bigger)
				abort();
			list = bigger;
		}
		struct phoneme *ph = &list[(*n)++];
		snprintf(ph->symbol, sizeof ph->symbol, "%s", p->valuestring);
		ph->start_s = start->valuedouble;
		ph->end_s = end->valuedouble;
		cJSON_Delete(o);
	}
	fclose(f);
	return list;
}

/* What an engine does each video frame k: hand the pipeline the audio and
 * the phonemes up to lookahead past the frame's time (the pipeline may look
 * that far ahead, and no farther), then ask for the frame. */
static int render(struct vm_pipeline *p, enum vm_alphabet alphabet, const float *audio,
		  size_t n_audio, const struct phoneme *ph, size_t n_ph)
{
	const struct vm_pipeline_config *c = vm_pipeline_config(p);
	double duration_s = (double)n_audio / c->sample_rate_hz;
	size_t pushed = 0, next = 0;
	bool finished = false;

	char header[1024];
	if (vm_encode_csv_header(header, sizeof header, vm_pipeline_model(p)) < 0)
		return -1;
	fputs(header, stdout);

	for (uint64_t k = 0; (double)k / c->fps < duration_s; k++) {
		double horizon_s = (double)k / c->fps + c->lookahead_s;

		size_t want = (size_t)ceil(horizon_s * c->sample_rate_hz);
		if (want > n_audio)
			want = n_audio;
		if (want > pushed) {
			vm_pipeline_push_f32(p, audio + pushed, want - pushed);
			pushed = want;
		}
		/* the end of the audio settles its last analysis frames */
		if (pushed == n_audio && !finished) {
			vm_pipeline_finish(p);
			finished = true;
		}

		for (; next < n_ph && ph[next].start_s <= horizon_s; next++) {
			/* a pause stamped at the very end of the audio shapes no frame */
			if (ph[next].start_s >= duration_s)
				continue;
			/* unknown symbols come back as VM_PHONE_UNKNOWN with the class
			 * they most likely belong to; the model's policy decides */
			enum vm_phone_class nearest = VM_PC_SILENCE;
			vm_phone phone = vm_phone_decode(alphabet, ph[next].symbol, &nearest);
			int e = vm_pipeline_phoneme(p, phone, nearest, ph[next].start_s,
						    ph[next].end_s, NULL);
			if (e < 0)
				fprintf(stderr, "render_frames: phoneme %zu ('%s'): %s; ignored\n",
					next + 1, ph[next].symbol, vm_scheduler_error_text(e));
		}

		const char *row;
		if (vm_pipeline_frame_csv(p, k, &row, NULL) < 0)
			return -1;
		fputs(row, stdout);
	}
	return fflush(stdout) == 0 ? 0 : -1;
}

int main(int argc, char **argv)
{
	enum vm_alphabet alphabet = VM_ALPHA_SAMPA;
	int i = 1;
	if (i + 1 < argc && !strcmp(argv[i], "--alphabet")) {
		if (vm_alphabet_from_name(argv[i + 1], &alphabet) < 0) {
			fprintf(stderr,
				"render_frames: --alphabet: '%s' is not sampa, xsampa, "
				"arpabet, ipa or espeak\n",
				argv[i + 1]);
			return 2;
		}
		i += 2;
	}
	if (argc - i != 2) {
		fprintf(stderr, "usage: render_frames [--alphabet A] AUDIO.wav PHONEMES.jsonl\n");
		return 2;
	}

	double rate_hz = 0;
	size_t n_audio = 0, n_ph = 0;
	float *audio = read_wav(argv[i], &rate_hz, &n_audio);
	struct phoneme *ph = audio ? read_phonemes(argv[i + 1], &n_ph) : NULL;
	if (!ph) {
		free(audio);
		return 1;
	}

	/* The built-in model with its defaults (60 fps, 120 ms lookahead,
	 * neutral emotion, voice profile learnt from the audio). */
	char why[256];
	struct vm_model *model;
	struct vm_pipeline *p = NULL;
	int rc = 1;
	if (vm_model_default(&model, why, sizeof why) == 0) {
		struct vm_pipeline_config c;
		vm_pipeline_config_init(&c, model, rate_hz);
		if (vm_pipeline_new(&c, &p, why, sizeof why) == 0)
			rc = render(p, alphabet, audio, n_audio, ph, n_ph) == 0 ? 0 : 1;
		vm_model_unref(model); /* the pipeline holds its own reference */
	}
	if (!p)
		fprintf(stderr, "render_frames: %s\n", why);
	else if (rc)
		fprintf(stderr, "render_frames: writing the frames failed\n");

	vm_pipeline_free(p);
	free(ph);
	free(audio);
	return rc;
}
