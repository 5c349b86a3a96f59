/* visemed — the offline renderer: a WAV and a phoneme file through the same
 * analyser and scheduler as the daemon, fed as the daemon would be fed, so
 * that the output is a faithful preview of the live stream. */
#ifndef VISEMED_RENDER_H
#define VISEMED_RENDER_H

#include <stdbool.h>
#include <stdio.h>

#include "visemed/model.h"
#include "visemed/phoneme.h"

enum vm_render_format { VM_RENDER_CSV, VM_RENDER_JSON };

struct vm_render_opts {
	const struct vm_model *model; /* borrowed */
	const char *cmd;              /* for messages: "render", "say" */
	enum vm_alphabet alphabet;
	int emotion;
	int profile; /* -1 auto */
	double lookahead_s;
	double fps;
	enum vm_render_format format;
	bool whole_clip_stats; /* the paper's whole-file statistics (offline only) */
	bool quiet;            /* no warnings on stderr */
};

/* Fills defaults from the model. */
void vm_render_opts_init(struct vm_render_opts *o, const struct vm_model *model,
			 const char *cmd);

/* Renders to `out`.  Returns the exit status: 0, or 1 after printing a
 * one-line error.  Warnings (unknown symbols, clipped intervals) go to
 * stderr, one line each, and do not fail the run. */
int vm_render_files(const struct vm_render_opts *o, const char *wav_path,
		    const char *phonemes_path, FILE *out);

#endif
