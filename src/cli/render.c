/* visemed — the offline renderer (see render.h).
 *
 * Frame k stands for media time k / fps.  Before evaluating it the renderer
 * pushes the audio up to k / fps + lookahead and hands over every phoneme
 * starting by then, exactly what the daemon has received at that frame's
 * deadline when its client keeps up.  Audio and phonemes are both read as a
 * stream, so memory does not grow with the length of the input.
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "phoneme_file.h"
#include "render.h"
#include "visemed/retarget.h"
#include "visemed/encode.h"
#include "visemed/pipeline.h"
#include "visemed/timing.h"

#define CHUNK 1024
#define READ_BLOCK 16384

void vm_render_opts_init(struct vm_render_opts *o, struct vm_model *model, const char *cmd)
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
		.warnings = stderr,
	};
}

/* One render: its inputs, where it has got to, and the first error. */
struct render {
	const struct vm_render_opts *o;
	const char *phonemes_path;
	struct vm_wav *wav;
	struct vm_phoneme_file *src;
	struct vm_pipeline *p;
	double rate, duration_s;
	char *why;
	size_t why_len;
	/* audio: read in large blocks (libsndfile does not buffer) */
	float block[READ_BLOCK];
	size_t block_len, block_pos;
	uint64_t pushed, total;
	bool finished;
	/* phonemes */
	struct vm_phoneme_item item;
	bool have_item, src_done;
	double prev_end;
	/* or decoded from a TTS engine's or aligner's timings (timing.h) */
	struct vm_timed_phone *timed;
	size_t n_timed, next_timed;
	/* or aligned from a transcript, all before the first frame */
	struct vm_recognised *aligned;
	size_t n_aligned, next_aligned;
};

static int fail(struct render *r, int err, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(struct render *r, int err, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(r->why, r->why_len, fmt, ap);
	va_end(ap);
	return err;
}

static void warn(const struct render *r, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void warn(const struct render *r, const char *fmt, ...)
{
	if (!r->o->warnings)
		return;
	va_list ap;
	fprintf(r->o->warnings, "visemed %s: warning: ", r->o->cmd);
	va_start(ap, fmt);
	vfprintf(r->o->warnings, fmt, ap);
	va_end(ap);
	fputc('\n', r->o->warnings);
}

/* Checks one interval against the previous one and the audio's length.
 * Returns 1 to use it (possibly clipped), 0 to skip it (warned when `warns`),
 * or a negative errno with the reason. */
static int check_item(struct render *r, struct vm_phoneme_item *it, double prev_end, bool warns)
{
	const char *path = r->phonemes_path;
	double duration = r->duration_s;
	if (!isfinite(it->start_s) || !isfinite(it->end_s) || it->start_s < 0.0)
		return fail(r, -EINVAL, "%s line %d: start must be a time >= 0 s", path, it->line);
	if (it->end_s < it->start_s)
		return fail(r, -EINVAL, "%s line %d: ends (%.3f s) before it starts (%.3f s)", path,
			    it->line, it->end_s, it->start_s);
	/* overlaps and gaps under 1 ms are the rounding of times written
	 * with few decimals (TextGrids of some tools): mended */
	if (fabs(it->start_s - prev_end) < 1e-3 && it->start_s != prev_end) {
		it->start_s = prev_end;
		if (it->end_s <= it->start_s)
			return 0;
	}
	if (it->start_s < prev_end - 1e-6)
		return fail(r, -EINVAL,
			    "%s line %d: starts at %.3f s, before the previous phoneme ends "
			    "(%.3f s); intervals must be in order and must not overlap",
			    path, it->line, it->start_s, prev_end);
	if (it->start_s >= duration) {
		/* a pause stamped at the very end (TTS engines do) is no news */
		if (warns && it->start_s > duration + 1e-3)
			warn(r, "%s line %d: starts at %.3f s, after the audio ends (%.3f s); ignored",
			     path, it->line, it->start_s, duration);
		return 0;
	}
	if (it->end_s > duration + 1e-3) {
		if (warns)
			warn(r, "%s line %d: ends at %.3f s, after the audio (%.3f s); clipped", path,
			     it->line, it->end_s, duration);
		it->end_s = duration;
	}
	return 1;
}

/* One pass over the phonemes, from the first. */
static int validate_pass(struct render *r, bool warns)
{
	struct vm_phoneme_item it;
	char inner[256];
	double prev_end = 0.0;
	int n = 0, got;
	while ((got = vm_phoneme_file_next(r->src, &it, inner, sizeof inner)) == 1) {
		int c = check_item(r, &it, prev_end, warns);
		if (c < 0)
			return c;
		prev_end = it.end_s;
		n += c;
	}
	if (got < 0)
		return fail(r, got, "%s: %s", r->phonemes_path, inner);
	if (n == 0)
		return fail(r, -EINVAL, "%s: no phonemes within the audio", r->phonemes_path);
	return vm_phoneme_file_rewind(r->src);
}

/* Errors first (so that a failing file prints one line), then warnings. */
static int validate(struct render *r)
{
	int e = validate_pass(r, false);
	return e < 0 ? e : validate_pass(r, true);
}

/* The whole of a timing file (such files are small: some bytes a phoneme). */
#define MAX_TIMING_BYTES (256u << 20)
static int read_whole(const char *path, char **out, size_t *len, char *why, size_t why_len)
{
	FILE *f = fopen(path, "rb");
	if (!f) {
		int e = errno;
		snprintf(why, why_len, "cannot open: %s", strerror(e));
		return -e;
	}
	size_t cap = 1 << 16, n = 0, got;
	char *buf = malloc(cap + 1);
	while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
		n += got;
		if (n == cap) {
			char *b = cap < MAX_TIMING_BYTES ? realloc(buf, 2 * cap + 1) : NULL;
			if (!b) {
				free(buf);
				buf = NULL;
				break;
			}
			buf = b;
			cap *= 2;
		}
	}
	bool bad = ferror(f);
	fclose(f);
	if (!buf || bad) {
		free(buf);
		snprintf(why, why_len, "%s", bad ? "read failed" : "too big or out of memory");
		return bad ? -EIO : -ENOMEM;
	}
	buf[n] = '\0';
	*out = buf;
	*len = n;
	return 0;
}

/* The kind of a phoneme file by its content: a TextGrid by its header, else
 * the timing format of its first record, else visemed's JSON lines (whose
 * reader then says what is wrong). */
static enum vm_render_input sniff(const char *text, size_t len)
{
	size_t head = len < 512 ? len : 512;
	if (memmem(text, head, "ooTextFile", 10))
		return VM_RENDER_INPUT_TEXTGRID;
	enum vm_timing_format f;
	if (vm_timing_detect(text, len, &f) < 0)
		return VM_RENDER_INPUT_JSONL;
	switch (f) {
	case VM_TIMING_POLLY:
		return VM_RENDER_INPUT_POLLY;
	case VM_TIMING_AZURE:
		return VM_RENDER_INPUT_AZURE;
	case VM_TIMING_WORDS:
		return VM_RENDER_INPUT_WORDS;
	default:
		return VM_RENDER_INPUT_JSONL;
	}
}

static void timing_warning(int record, int err, const char *line, void *arg)
{
	const struct render *r = arg;
	warn(r, "%s record %d: %s", r->phonemes_path, record, line);
}

/* A TTS engine's or an aligner's timings, decoded whole; bad records are
 * warned about and left out. */
static int decode_timing(struct render *r, enum vm_render_input in, const char *text, size_t len)
{
	struct vm_timing_config c;
	vm_timing_config_init(&c, in == VM_RENDER_INPUT_POLLY	? VM_TIMING_POLLY
				  : in == VM_RENDER_INPUT_AZURE ? VM_TIMING_AZURE
								: VM_TIMING_WORDS);
	c.voice = r->o->words_voice;
	struct vm_timing *t;
	char inner[300];
	int e = vm_timing_new(&c, &t, inner, sizeof inner);
	if (e < 0)
		return fail(r, e, "%s", inner);
	if ((e = vm_timing_push(t, text, len, timing_warning, r, inner, sizeof inner)) >= 0)
		e = vm_timing_finish(t, r->duration_s);
	if (e < 0) {
		vm_timing_free(t);
		return fail(r, e, "%s: %s", r->phonemes_path, inner);
	}
	const struct vm_timed_phone *ph;
	size_t n = vm_timing_take(t, &ph), kept = 0;
	r->timed = malloc((n ? n : 1) * sizeof *r->timed);
	if (!r->timed) {
		vm_timing_free(t);
		return fail(r, -ENOMEM, "out of memory");
	}
	for (size_t i = 0; i < n; i++) {
		struct vm_timed_phone p = ph[i];
		if (p.start_s >= r->duration_s) {
			if (p.start_s > r->duration_s + 1e-3)
				warn(r, "%s record %d: starts at %.3f s, after the audio ends (%.3f s); "
					"ignored", r->phonemes_path, p.record, p.start_s, r->duration_s);
			continue;
		}
		if (p.end_s > r->duration_s)
			p.end_s = r->duration_s;
		r->timed[kept++] = p;
	}
	r->n_timed = kept;
	vm_timing_free(t);
	if (kept == 0)
		return fail(r, -EINVAL, "%s: no phonemes within the audio", r->phonemes_path);
	return 0;
}

static int open_inputs(struct render *r, const char *wav_path)
{
	char inner[256];
	int e = vm_wav_open(wav_path, &r->wav, inner, sizeof inner);
	if (e < 0)
		return fail(r, e, "%s: %s", wav_path, inner);
	if (vm_wav_note(r->wav))
		warn(r, "%s: %s", wav_path, vm_wav_note(r->wav));
	r->rate = vm_wav_rate_hz(r->wav);
	r->total = vm_wav_frames(r->wav);
	r->duration_s = (double)r->total / r->rate;
	if (!r->phonemes_path)
		return 0; /* aligned (align_text) or recognised by the pipeline */
	enum vm_render_input in = r->o->input;
	char *text = NULL;
	size_t len = 0;
	if (in != VM_RENDER_INPUT_TEXTGRID && in != VM_RENDER_INPUT_JSONL) {
		if ((e = read_whole(r->phonemes_path, &text, &len, inner, sizeof inner)) < 0)
			return fail(r, e, "%s: %s", r->phonemes_path, inner);
		if (in == VM_RENDER_INPUT_AUTO)
			in = sniff(text, len);
	}
	if (text && len == 0) {
		free(text);
		return fail(r, -EINVAL, "%s: the file is empty (0 bytes): want phonemes or timings",
			    r->phonemes_path);
	}
	if (in == VM_RENDER_INPUT_POLLY || in == VM_RENDER_INPUT_AZURE ||
	    in == VM_RENDER_INPUT_WORDS) {
		e = decode_timing(r, in, text, len);
		free(text);
		return e;
	}
	free(text);
	enum vm_phoneme_file_kind kind = in == VM_RENDER_INPUT_TEXTGRID ? VM_PHONEME_FILE_TEXTGRID
									: VM_PHONEME_FILE_JSONL;
	if ((e = vm_phoneme_file_open_as(r->phonemes_path, kind, r->o->tier, &r->src, inner,
					 sizeof inner)) < 0)
		return fail(r, e, "%s: %s", r->phonemes_path, inner);
	return validate(r);
}

/* The paper's reference: min, mean, max of the voiced frames of the whole
 * file, as a profile of its own in a copy of the model (*out, one
 * reference). */
static int whole_clip_model(struct render *r, const char *wav_path, struct vm_model **out,
			    int *profile)
{
	struct vm_wav *w;
	char inner[256];
	int e = vm_wav_open(wav_path, &w, inner, sizeof inner);
	if (e < 0)
		return fail(r, e, "%s: %s", wav_path, inner);
	struct vm_analyser_config cfg;
	vm_analyser_config_init(&cfg, vm_wav_rate_hz(w));
	struct vm_analyser *a;
	if ((e = vm_analyser_new(&cfg, &a)) < 0) {
		vm_wav_close(w);
		return fail(r, e, "out of memory");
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
	if (nv == 0)
		return fail(r, -EINVAL, "%s: --clip-stats whole: the audio has no voiced frame",
			    wav_path);
	struct vm_model *m = malloc(sizeof *m);
	if (!m)
		return fail(r, -ENOMEM, "out of memory");
	*m = *r->o->model;
	m->refs = 1;
	if (m->n_profiles == VM_MAX_PROFILES)
		m->n_profiles--;
	struct vm_voice_profile *p = &m->profiles[m->n_profiles];
	snprintf(p->name, sizeof p->name, "whole");
	p->f0_hz = (struct vm_ref_range){f0[0], f0[1] / (double)nv, f0[2]};
	p->intensity_db = (struct vm_ref_range){db[0], db[1] / (double)nv, db[2]};
	*profile = m->n_profiles++;
	*out = m;
	return 0;
}

static void align_warning(const char *line, void *arg)
{
	warn(arg, "%s", line);
}

int vm_align_wav(struct vm_wav *w, const char *text, vm_align_warn_fn warn_fn, void *arg,
		 struct vm_recognised **out, size_t *n_out, char *why, size_t why_len)
{
	uint64_t total = vm_wav_frames(w);
	float *x = malloc((total ? total : 1) * sizeof *x);
	if (!x) {
		snprintf(why, why_len, "out of memory (%llu samples)", (unsigned long long)total);
		return -ENOMEM;
	}
	size_t got = 0, n;
	while (got < total && (n = vm_wav_read(w, x + got, total - got)) > 0)
		got += n;
	struct vm_aligner_config c;
	vm_aligner_config_init(&c, vm_wav_rate_hz(w));
	struct vm_aligner *a = NULL;
	int e = vm_aligner_new(&c, &a, why, why_len);
	if (e == 0)
		e = vm_align(a, x, got, text, out, n_out, warn_fn, arg, why, why_len);
	vm_aligner_free(a);
	free(x);
	return e;
}

/* The transcript's phonemes placed in the whole file (the audio is read
 * once for it, then again for the frames). */
static int align_text(struct render *r, const char *wav_path)
{
	char inner[400];
	int e = vm_align_wav(r->wav, r->o->text, align_warning, r, &r->aligned, &r->n_aligned,
			     inner, sizeof inner);
	if (e < 0)
		return fail(r, e, "%s: %s", wav_path, inner);
	/* the frames read the file again from its start */
	vm_wav_close(r->wav);
	r->wav = NULL;
	if ((e = vm_wav_open(wav_path, &r->wav, inner, sizeof inner)) < 0)
		return fail(r, e, "%s: %s", wav_path, inner);
	return 0;
}

/* Every aligned phoneme starting by media time t_s. */
static void feed_aligned(struct render *r, double t_s)
{
	for (; r->next_aligned < r->n_aligned && r->aligned[r->next_aligned].start_s <= t_s;
	     r->next_aligned++) {
		const struct vm_recognised *a = &r->aligned[r->next_aligned];
		enum vm_phone_class nearest = VM_PC_SILENCE;
		vm_phone p = vm_phone_decode(VM_ALPHA_ARPABET, a->symbol, &nearest);
		vm_pipeline_phoneme(r->p, p, nearest, a->start_s, a->end_s, NULL);
	}
}

/* Every decoded phoneme starting by media time t_s. */
static void feed_timed(struct render *r, double t_s)
{
	const struct vm_model *m = vm_pipeline_model(r->p);
	for (; r->next_timed < r->n_timed && r->timed[r->next_timed].start_s <= t_s;
	     r->next_timed++) {
		const struct vm_timed_phone *a = &r->timed[r->next_timed];
		enum vm_phone_class nearest = VM_PC_SILENCE;
		vm_phone p = vm_phone_decode(a->alphabet, a->symbol, &nearest);
		if (p == VM_PHONE_UNKNOWN)
			warn(r, "%s record %d: unknown %s phoneme '%s'; %s", r->phonemes_path,
			     a->record, vm_alphabet_name(a->alphabet), a->symbol,
			     m->unknown == VM_UNKNOWN_REST ? "treated as a pause"
							   : vm_phone_class_name(nearest));
		int e = vm_pipeline_phoneme(r->p, p, nearest, a->start_s, a->end_s, NULL);
		if (e < 0)
			warn(r, "%s record %d: %s; ignored", r->phonemes_path, a->record,
			     vm_scheduler_error_text(e));
	}
}

static int make_pipeline(struct render *r, const char *wav_path)
{
	const struct vm_render_opts *o = r->o;
	struct vm_model *m = o->model;
	int profile = o->profile, e;
	if (o->whole_clip_stats && (e = whole_clip_model(r, wav_path, &m, &profile)) < 0)
		return e;
	struct vm_pipeline_config c;
	vm_pipeline_config_init(&c, m, r->rate);
	c.fps = o->fps;
	c.lookahead_s = o->lookahead_s;
	c.emotion = o->emotion;
	c.profile = profile;
	c.recognise = !r->phonemes_path && !o->text;
	c.recognise_method = o->recogniser;
	char inner[300];
	e = vm_pipeline_new(&c, &r->p, inner, sizeof inner);
	if (m != o->model)
		vm_model_unref(m); /* the pipeline holds it */
	if (e < 0)
		return fail(r, e, c.recognise && e != -EINVAL ? "%s" : "bad settings (%s)", inner);
	return 0;
}

/* The audio up to media time t_s, then the end of the stream once the file
 * is read. */
static void feed_audio(struct render *r, double t_s)
{
	uint64_t want = (uint64_t)ceil(t_s * r->rate);
	while (!r->finished && r->pushed < want) {
		if (r->block_pos == r->block_len) {
			r->block_len = r->pushed < r->total ? vm_wav_read(r->wav, r->block, READ_BLOCK)
							    : 0;
			r->block_pos = 0;
		}
		if (r->block_len == 0) {
			vm_pipeline_finish(r->p);
			r->finished = true;
			break;
		}
		size_t n = r->block_len - r->block_pos;
		if (n > want - r->pushed)
			n = (size_t)(want - r->pushed);
		vm_pipeline_push_f32(r->p, r->block + r->block_pos, n);
		r->block_pos += n;
		r->pushed += n;
	}
	if (!r->finished && r->pushed >= r->total) {
		vm_pipeline_finish(r->p);
		r->finished = true;
	}
}

/* Every phoneme starting by media time t_s (the file has been validated:
 * what it still refuses is warned about and skipped). */
static void feed_phonemes(struct render *r, double t_s)
{
	const struct vm_render_opts *o = r->o;
	const struct vm_model *m = vm_pipeline_model(r->p);
	char inner[256];
	for (;;) {
		if (!r->have_item && !r->src_done) {
			if (vm_phoneme_file_next(r->src, &r->item, inner, sizeof inner) <= 0)
				r->src_done = true;
			else
				r->have_item = true;
		}
		struct vm_phoneme_item *it = &r->item;
		if (!r->have_item || it->start_s > t_s)
			break;
		r->have_item = false;
		if (check_item(r, it, r->prev_end, false) <= 0)
			continue;
		r->prev_end = it->end_s;
		enum vm_phone_class nearest = VM_PC_SILENCE;
		vm_phone p = vm_phone_decode(o->alphabet, it->symbol, &nearest);
		if (p == VM_PHONE_UNKNOWN)
			warn(r, "%s line %d: unknown %s phoneme '%s'; %s", r->phonemes_path, it->line,
			     vm_alphabet_name(o->alphabet), it->symbol,
			     m->unknown == VM_UNKNOWN_REST ? "treated as a pause"
							   : vm_phone_class_name(nearest));
		int e = vm_pipeline_phoneme(r->p, p, nearest, it->start_s, it->end_s, NULL);
		if (e < 0)
			warn(r, "%s line %d: %s; ignored", r->phonemes_path, it->line,
			     vm_scheduler_error_text(e));
	}
}

/* Rhubarb's cues: one per run of frames showing the same shape, from the
 * first frame's time to the next run's. */
struct cues {
	int shape; /* of the open run, -1 before the first frame */
	uint64_t start_k;
	int n;
};

static void cue_close(const struct render *r, struct cues *c, uint64_t end_k, FILE *out)
{
	if (c->shape < 0)
		return;
	double fps = r->o->fps;
	double end_s = (double)end_k / fps;
	if (end_s > r->duration_s)
		end_s = r->duration_s;
	fprintf(out, "%s\n    {\"start\": %.6f, \"end\": %.6f, \"value\": \"%s\"}",
		c->n ? "," : "", (double)c->start_k / fps, end_s, vm_retarget_name(r->o->output, c->shape));
	c->n++;
}

static void json_string(FILE *out, const char *s)
{
	fputc('"', out);
	for (; *s; s++) {
		if (*s == '"' || *s == '\\')
			fprintf(out, "\\%c", *s);
		else if ((unsigned char)*s < 0x20)
			fprintf(out, "\\u%04x", (unsigned char)*s);
		else
			fputc(*s, out);
	}
	fputc('"', out);
}

static int write_frames(struct render *r, FILE *out, const char *wav_path)
{
	const struct vm_render_opts *o = r->o;
	const struct vm_retarget *set = o->output;
	bool json = o->format == VM_RENDER_JSON, cues = o->format == VM_RENDER_CUES;
	/* the model's visemes as they are: the pipeline's own text */
	bool retarget = set && !vm_retarget_identity(set);
	struct vm_retarget_state *state = NULL;
	float values[VM_RETARGET_MAX_TARGETS];
	char head[4096], line[4096];
	int len = 0;
	if (cues && !(set && vm_retarget_one_hot(set)))
		return fail(r, -EINVAL, "--format cues: want a one-hot output set (--output-set rhubarb)");
	if (set && vm_retarget_has_state(set) && vm_retarget_state_new(set, o->fps, &state) < 0)
		return fail(r, -ENOMEM, "out of memory");
	if (cues) {
		fputs("{\n  \"metadata\": {\"soundFile\": ", out);
		json_string(out, o->sound_file ? o->sound_file : wav_path);
		fprintf(out, ", \"duration\": %.6f},\n  \"mouthCues\": [", r->duration_s);
	} else {
		len = json ? vm_pipeline_ready_json_output(r->p, NULL, NULL, set, head, sizeof head)
		      : set ? vm_encode_csv_header_output(head, sizeof head, set)
			    : vm_encode_csv_header(head, sizeof head, vm_pipeline_model(r->p));
		if (len < 0) {
			vm_retarget_state_free(state);
			return fail(r, len, "internal error: header too long");
		}
		fputs(head, out);
		if (json)
			fputc('\n', out);
	}
	struct cues cue = {.shape = -1};
	uint64_t k;
	for (k = 0;; k++) {
		double t = (double)k / o->fps;
		if (t >= r->duration_s)
			break;
		feed_audio(r, t + o->lookahead_s);
		if (r->src)
			feed_phonemes(r, t + o->lookahead_s);
		else if (r->timed)
			feed_timed(r, t + o->lookahead_s);
		else if (r->aligned)
			feed_aligned(r, t + o->lookahead_s);
		const char *text;
		const struct vm_frame_out *f = NULL;
		len = json || cues ? vm_pipeline_frame_json(r->p, k, &text, &f)
				   : vm_pipeline_frame_csv(r->p, k, &text, &f);
		if (len >= 0 && retarget) {
			vm_retarget_apply(set, state, f->weights, values);
			struct vm_frame_out g = *f;
			g.weights = values;
			int n = vm_retarget_count(set);
			len = json ? vm_encode_frame_json(line, sizeof line, k, &g, n, true)
			      : cues ? 0 : vm_encode_frame_csv(line, sizeof line, &g, n);
			text = line;
		}
		if (len < 0) {
			vm_retarget_state_free(state);
			return fail(r, len, "internal error: frame too long");
		}
		if (cues) {
			int shape = vm_retarget_shape(state);
			if (shape != cue.shape) {
				cue_close(r, &cue, k, out);
				cue.shape = shape;
				cue.start_k = k;
			}
			continue;
		}
		fputs(text, out);
		if (json)
			fputc('\n', out);
	}
	vm_retarget_state_free(state);
	if (cues) {
		cue_close(r, &cue, k, out);
		fputs("\n  ]\n}\n", out);
	} else if (json) {
		len = vm_encode_ended(head, sizeof head, 0, 0.0, NULL);
		fputs(head, out);
		fputc('\n', out);
	}
	if (fflush(out) != 0 || ferror(out))
		return fail(r, -EIO, "write failed: %s", strerror(errno));
	return 0;
}

int vm_render(const struct vm_render_opts *o, const char *wav_path, const char *phonemes_path,
	      FILE *out, char *why, size_t why_len)
{
	struct render *r = calloc(1, sizeof *r);
	if (!r) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	*r = (struct render){.o = o, .phonemes_path = phonemes_path, .why = why,
			     .why_len = why_len};
	int e;
	if (!(o->fps >= 1.0 && o->fps <= 1000.0))
		e = fail(r, -EINVAL, "--fps must be between 1 and 1000");
	else if ((e = open_inputs(r, wav_path)) == 0 &&
		 (!o->text || (e = align_text(r, wav_path)) == 0) &&
		 (e = make_pipeline(r, wav_path)) == 0)
		e = write_frames(r, out, wav_path);
	free(r->aligned);
	free(r->timed);
	vm_pipeline_free(r->p);
	vm_phoneme_file_close(r->src);
	vm_wav_close(r->wav);
	free(r);
	return e;
}
