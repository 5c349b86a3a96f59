/* visemed — the offline renderer: a WAV and a phoneme file through the
 * pipeline (visemed/pipeline.h) the daemon's sessions run, fed as the daemon
 * is fed when its client keeps up, so that the output is a faithful preview
 * of the live stream. */
#ifndef VISEMED_RENDER_H
#define VISEMED_RENDER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "visemed/align.h"
#include "visemed/model.h"
#include "visemed/phoneme.h"
#include "wav.h"

/* cues: Rhubarb Lip Sync's JSON {"mouthCues": [{"start", "end", "value"}]},
 * for a one-hot output set only. */
enum vm_render_format { VM_RENDER_CSV, VM_RENDER_JSON, VM_RENDER_CUES };

struct vm_retarget;

struct vm_render_opts {
	struct vm_model *model; /* borrowed: referenced while rendering */
	const char *cmd;        /* names the command in warnings: "render", "say" */
	enum vm_alphabet alphabet;
	int emotion;
	int profile; /* -1 auto */
	double lookahead_s;
	double fps;
	enum vm_render_format format;
	bool whole_clip_stats; /* the paper's whole-file statistics (offline only) */
	FILE *warnings;        /* one line per warning; NULL: none */
	/* A transcript to align to the audio (visemed/align.h) instead of a
	 * phoneme file; NULL: none. */
	const char *text;
	/* Without phonemes or text: the recogniser's method (visemed/recognise.h;
	 * NULL: the default). */
	const char *recogniser;
	/* The output set the frames are retargeted to (visemed/retarget.h;
	 * borrowed, loaded against `model`); NULL: the model's visemes. */
	const struct vm_retarget *output;
	/* Named in the cues' metadata ("soundFile"); NULL: the WAV's path. */
	const char *sound_file;
	/* What the phoneme file is (VM_RENDER_INPUT_AUTO: by its content), the
	 * TextGrid tier to read (NULL: the phone tier) and the espeak-ng voice
	 * that pronounces words (NULL: en-us); both borrowed. */
	enum vm_render_input {
		VM_RENDER_INPUT_AUTO,
		VM_RENDER_INPUT_JSONL,
		VM_RENDER_INPUT_TEXTGRID,
		VM_RENDER_INPUT_POLLY,
		VM_RENDER_INPUT_AZURE,
		VM_RENDER_INPUT_WORDS,
	} input;
	const char *tier;
	const char *words_voice;
};

/* Fills defaults from the model; warnings to stderr. */
void vm_render_opts_init(struct vm_render_opts *o, struct vm_model *model, const char *cmd);

/* Renders to `out`: every error in the phoneme file is found before any
 * output (in the timings of TTS engines and aligners, visemed/timing.h, a
 * bad record is a warning and the rest is used), then warnings (unknown symbols, intervals clipped to the audio)
 * are written, and then the frames.  With phonemes_path NULL the phonemes
 * are aligned from o->text (visemed/align.h) or, without a text, recognised
 * in the audio (visemed/recognise.h).  Returns 0, or a
 * negative errno with a one-line reason that names the file (and line) at
 * fault. */
int vm_render(const struct vm_render_opts *o, const char *wav_path, const char *phonemes_path,
	      FILE *out, char *why, size_t why_len);

/* A transcript's phonemes placed in the rest of an open WAV (read to its
 * end, all at once: alignment needs the whole utterance).  0 and a malloc'd
 * array in *out, or a negative errno with the reason (without the path). */
int vm_align_wav(struct vm_wav *w, const char *text, vm_align_warn_fn warn_fn, void *arg,
		 struct vm_recognised **out, size_t *n_out, char *why, size_t why_len);

#endif
