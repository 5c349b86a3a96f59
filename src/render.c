/* visemed — the offline renderer.
 *
 * Frame k stands for media time k / fps.  Before evaluating it the renderer
 * pushes the audio up to k / fps + lookahead and hands over every phoneme
 * starting by then, exactly what the daemon has received at that frame's
 * deadline when its client keeps up.  Audio and phonemes are both read as a
 * stream, so memory does not grow with the length of the input.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "render.h"
#include "source.h"
#include "visemed/analyser.h"
#include "visemed/output.h"
#include "visemed/scheduler.h"
#include "wavio.h"

#define CHUNK 1024
#define READ_BLOCK 16384

void vm_render_opts_init(struct vm_render_opts *o, const struct vm_model *model, const char *cmd)
{
	*o = (struct vm_render_opts){
		.model = model,
		.cmd = cmd,
		.alphabet = VM_ALPHA_SAMPA,
		.emotion = model->default_emotion,
		.profile = model->default_profile,
		.lookahead_s = model->lookahead_s,
		.fps = model->fps,
		.format = VM_RENDER_CSV,
	};
}

/* Checks one interval against the previous one and the audio's length.
 * Returns 1 to use it (possibly clipped), 0 to skip it (warned), -1 on an
 * error (message printed). */
static int check_item(const struct vm_render_opts *o, const char *path,
		      struct vm_source_item *it, double prev_end, double duration, bool warn)
{
	if (!isfinite(it->start_s) || !isfinite(it->end_s) || it->start_s < 0.0) {
		vm_cli_error(o->cmd, "%s line %d: start must be a time >= 0 s", path, it->line);
		return -1;
	}
	if (it->end_s < it->start_s) {
		vm_cli_error(o->cmd, "%s line %d: ends (%.3f s) before it starts (%.3f s)", path,
			     it->line, it->end_s, it->start_s);
		return -1;
	}
	if (it->start_s < prev_end - 1e-6) {
		vm_cli_error(o->cmd,
			     "%s line %d: starts at %.3f s, before the previous phoneme ends "
			     "(%.3f s); intervals must be in order and must not overlap",
			     path, it->line, it->start_s, prev_end);
		return -1;
	}
	if (it->start_s >= duration) {
		/* a pause stamped at the very end (TTS engines do) is no news */
		if (warn && !o->quiet && it->start_s > duration + 1e-3)
			fprintf(stderr,
				"visemed %s: warning: %s line %d: starts at %.3f s, after the "
				"audio ends (%.3f s); ignored\n",
				o->cmd, path, it->line, it->start_s, duration);
		return 0;
	}
	if (it->end_s > duration + 1e-3) {
		if (warn && !o->quiet)
			fprintf(stderr,
				"visemed %s: warning: %s line %d: ends at %.3f s, after the audio "
				"(%.3f s); clipped\n",
				o->cmd, path, it->line, it->end_s, duration);
		it->end_s = duration;
	}
	return 1;
}

/* First pass over the phonemes: every error before any output. */
static int validate_pass(const struct vm_render_opts *o, const char *path,
			 struct vm_source *src, double duration, bool warn)
{
	struct vm_source_item it;
	char why[256];
	double prev_end = 0.0;
	int n = 0, r;
	while ((r = vm_source_next(src, &it, why, sizeof why)) == 1) {
		int c = check_item(o, path, &it, prev_end, duration, warn);
		if (c < 0)
			return -1;
		prev_end = it.end_s;
		n += c;
	}
	if (r < 0) {
		vm_cli_error(o->cmd, "%s: %s", path, why);
		return -1;
	}
	if (n == 0) {
		vm_cli_error(o->cmd, "%s: no phonemes within the audio", path);
		return -1;
	}
	return vm_source_rewind(src);
}

/* Errors first (so that a failing file prints one line), then warnings. */
static int validate(const struct vm_render_opts *o, const char *path, struct vm_source *src,
		    double duration)
{
	if (validate_pass(o, path, src, duration, false) < 0)
		return -1;
	return validate_pass(o, path, src, duration, true);
}

/* The paper's reference: min, mean, max of the voiced frames of the whole
 * file. */
static int whole_clip_profile(const char *wav_path, struct vm_voice_profile *p, char *why,
			      size_t why_len)
{
	struct vm_wav *w;
	if (vm_wav_open(wav_path, &w, why, why_len) < 0)
		return -1;
	struct vm_analyser_config cfg;
	vm_analyser_config_init(&cfg, vm_wav_rate_hz(w));
	struct vm_analyser *a;
	if (vm_analyser_new(&cfg, &a) < 0) {
		vm_wav_close(w);
		snprintf(why, why_len, "out of memory");
		return -1;
	}
	float buf[CHUNK];
	size_t got, seen = 0, nv = 0;
	double f0[3] = {INFINITY, 0, -INFINITY}, db[3] = {INFINITY, 0, -INFINITY};
	bool done = false;
	while (!done) {
		if ((got = vm_wav_read(w, buf, CHUNK)) > 0) {
			vm_analyser_push_f32(a, buf, got);
		} else {
			vm_analyser_finish(a);
			done = true;
		}
		struct vm_track_frame f;
		for (; seen < vm_analyser_frames_ready(a); seen++) {
			if (vm_analyser_frame(a, seen, &f) < 0 || !f.voiced)
				continue;
			nv++;
			f0[0] = fmin(f0[0], f.f0_hz);
			f0[1] += f.f0_hz;
			f0[2] = fmax(f0[2], f.f0_hz);
			db[0] = fmin(db[0], f.intensity_db);
			db[1] += f.intensity_db;
			db[2] = fmax(db[2], f.intensity_db);
		}
	}
	vm_analyser_free(a);
	vm_wav_close(w);
	if (nv == 0) {
		snprintf(why, why_len, "--clip-stats whole: the audio has no voiced frame");
		return -1;
	}
	snprintf(p->name, sizeof p->name, "whole");
	p->f0_hz = (struct vm_ref_range){f0[0], f0[1] / (double)nv, f0[2]};
	p->intensity_db = (struct vm_ref_range){db[0], db[1] / (double)nv, db[2]};
	return 0;
}

static void write_ready(FILE *out, const struct vm_model *m, const struct vm_render_opts *o)
{
	fprintf(out, "{\"type\":\"ready\",\"names\":[");
	for (int v = 0; v < m->n_visemes; v++)
		fprintf(out, v ? ",\"%s\"" : "\"%s\"", m->visemes[v].name);
	fprintf(out, "],\"fps\":%g,\"lookahead_ms\":%g}\n", o->fps, o->lookahead_s * 1e3);
}

int vm_render_files(const struct vm_render_opts *o, const char *wav_path,
		    const char *phonemes_path, FILE *out)
{
	char why[256];
	int rc = 1;
	struct vm_wav *wav = NULL;
	struct vm_source *src = NULL;
	struct vm_analyser *a = NULL;
	struct vm_scheduler *s = NULL;
	struct vm_model *local = NULL;
	float *weights = NULL;
	char *line = NULL;
	const struct vm_model *m = o->model;
	int profile = o->profile;

	if (!(o->fps >= 1.0 && o->fps <= 1000.0)) {
		vm_cli_error(o->cmd, "--fps must be between 1 and 1000");
		return 1;
	}
	if (vm_wav_open(wav_path, &wav, why, sizeof why) < 0) {
		vm_cli_error(o->cmd, "%s: %s", wav_path, why);
		goto out;
	}
	double rate = vm_wav_rate_hz(wav);
	double duration = (double)vm_wav_frames(wav) / rate;
	if (vm_source_open(phonemes_path, &src, why, sizeof why) < 0) {
		vm_cli_error(o->cmd, "%s: %s", phonemes_path, why);
		goto out;
	}
	if (validate(o, phonemes_path, src, duration) < 0)
		goto out;

	if (o->whole_clip_stats) {
		local = malloc(sizeof *local);
		if (!local) {
			vm_cli_error(o->cmd, "out of memory");
			goto out;
		}
		*local = *m;
		if (local->n_profiles == VM_MAX_PROFILES)
			local->n_profiles--;
		if (whole_clip_profile(wav_path, &local->profiles[local->n_profiles], why,
				       sizeof why) < 0) {
			vm_cli_error(o->cmd, "%s: %s", wav_path, why);
			goto out;
		}
		profile = local->n_profiles++;
		m = local;
	}

	struct vm_analyser_config acfg;
	vm_analyser_config_init(&acfg, rate);
	acfg.history_s = fmax(acfg.history_s, m->auto_window_s + 2.0 * o->lookahead_s + 1.0);
	if (vm_analyser_new(&acfg, &a) < 0) {
		vm_cli_error(o->cmd, "out of memory");
		goto out;
	}
	struct vm_scheduler_config scfg;
	vm_scheduler_config_init(&scfg, m);
	scfg.lookahead_s = o->lookahead_s;
	scfg.emotion = o->emotion;
	scfg.profile = profile;
	if (vm_scheduler_new(&scfg, a, &s) < 0) {
		vm_cli_error(o->cmd, "bad settings (lookahead must be 0-2000 ms)");
		goto out;
	}
	weights = calloc((size_t)m->n_visemes, sizeof *weights);
	size_t line_cap = vm_output_frame_max(m->n_visemes);
	line = malloc(line_cap);
	if (!weights || !line) {
		vm_cli_error(o->cmd, "out of memory");
		goto out;
	}

	if (o->format == VM_RENDER_CSV) {
		fputs("time_s,f0_hz,intensity_db", out);
		for (int v = 0; v < m->n_visemes; v++)
			fprintf(out, ",%s", m->visemes[v].name);
		fputc('\n', out);
	} else {
		write_ready(out, m, o);
	}

	/* The file is read in large blocks (libsndfile does not buffer) and
	 * handed to the analyser frame by frame. */
	float block[READ_BLOCK];
	size_t block_len = 0, block_pos = 0;
	uint64_t pushed = 0, total = vm_wav_frames(wav);
	bool finished = false, have_item = false, src_done = false;
	struct vm_source_item it;
	double prev_end = 0.0;
	for (uint64_t k = 0;; k++) {
		double t = (double)k / o->fps;
		if (t >= duration)
			break;
		/* audio up to t + lookahead */
		uint64_t want = (uint64_t)ceil((t + o->lookahead_s) * rate);
		while (!finished && pushed < want) {
			if (block_pos == block_len) {
				block_len = pushed < total ? vm_wav_read(wav, block, READ_BLOCK) : 0;
				block_pos = 0;
			}
			if (block_len == 0) {
				vm_analyser_finish(a);
				finished = true;
				break;
			}
			size_t n = block_len - block_pos;
			if (n > want - pushed)
				n = (size_t)(want - pushed);
			vm_analyser_push_f32(a, block + block_pos, n);
			block_pos += n;
			pushed += n;
		}
		if (!finished && pushed >= total) {
			vm_analyser_finish(a);
			finished = true;
		}
		/* phonemes starting by t + lookahead */
		for (;;) {
			if (!have_item && !src_done) {
				int r = vm_source_next(src, &it, why, sizeof why);
				if (r <= 0)
					src_done = true;
				else
					have_item = true;
			}
			if (!have_item || it.start_s > t + o->lookahead_s)
				break;
			have_item = false;
			if (check_item(o, phonemes_path, &it, prev_end, duration, false) <= 0)
				continue;
			prev_end = it.end_s;
			enum vm_phone_class nearest = VM_PC_SILENCE;
			vm_phone p = vm_phone_decode(o->alphabet, it.symbol, &nearest);
			if (p == VM_PHONE_UNKNOWN && !o->quiet)
				fprintf(stderr,
					"visemed %s: warning: %s line %d: unknown %s phoneme '%s'; "
					"%s\n",
					o->cmd, phonemes_path, it.line, vm_alphabet_name(o->alphabet),
					it.symbol,
					m->unknown == VM_UNKNOWN_REST
						? "treated as a pause"
						: vm_phone_class_name(nearest));
			enum vm_event_error e =
				vm_scheduler_add(s, p, nearest, it.start_s, it.end_s, NULL);
			if (e != VM_EVENT_OK && !o->quiet)
				fprintf(stderr, "visemed %s: warning: %s line %d: %s; ignored\n",
					o->cmd, phonemes_path, it.line, vm_event_error_text(e));
		}
		struct vm_frame_out f = {.weights = weights};
		vm_scheduler_frame(s, t, &f);
		int len = o->format == VM_RENDER_CSV
				  ? vm_output_frame_csv(line, line_cap, &f, m->n_visemes)
				  : vm_output_frame_json(line, line_cap, k, &f, m->n_visemes, true);
		if (len < 0) {
			vm_cli_error(o->cmd, "internal error: frame too long");
			goto out;
		}
		fputs(line, out);
		if (o->format == VM_RENDER_JSON)
			fputc('\n', out);
	}
	if (o->format == VM_RENDER_JSON)
		fputs("{\"type\":\"ended\"}\n", out);
	if (fflush(out) != 0 || ferror(out)) {
		vm_cli_error(o->cmd, "write failed: %s", strerror(errno));
		goto out;
	}
	rc = 0;
out:
	free(line);
	free(weights);
	vm_scheduler_free(s);
	vm_analyser_free(a);
	free(local);
	vm_source_close(src);
	vm_wav_close(wav);
	return rc;
}
