/* visemed — the model: everything the paper's method is parameterised by.
 *
 * A model is the viseme set with each viseme's weight range, the mapping from
 * phones to visemes, the voice profiles (reference pitch and intensity ranges
 * for the expressive weights, paper §2) and one co-articulation parameter set
 * per emotion (paper §2.1).  It is read from JSON (config/model.json is the
 * default, compiled into the program; docs/MODEL.md explains every key) and
 * is immutable once loaded: pipelines share one model through its reference
 * count (vm_model_ref), so a daemon may load a new one at any time while
 * utterances finish on the old.
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_MODEL_H
#define VISEMED_MODEL_H

#include <stdbool.h>
#include <stddef.h>

#include "visemed/phoneme.h"

#ifdef __cplusplus
extern "C" {
#endif

#define VM_MAX_VISEMES 32
#define VM_MAX_EMOTIONS 16
#define VM_MAX_PROFILES 16
#define VM_NAME_MAX 24
#define VM_MAX_PHONES 192

/* Weight range of one viseme: Wmin, W̄ (mean) and Wmax of Eq. 1-2. */
struct vm_weight_range {
	double min, mean, max;
};

/* A reference range: the speaker's Fmin, F̄, Fmax (or Imin, Ī, Imax). */
struct vm_ref_range {
	double min, mean, max;
};

struct vm_viseme {
	char name[VM_NAME_MAX];
	struct vm_weight_range weight;
	/* A dominant viseme (lip closure: MBP, FV) holds its shape against its
	 * neighbours: every non-dominant weight is scaled by (1 - w) of the
	 * dominant ones, so a short /p/ still closes the lips. */
	bool dominant;
};

enum vm_unknown_policy {
	VM_UNKNOWN_NEAREST, /* use the viseme of the symbol's nearest class */
	VM_UNKNOWN_REST     /* treat the phoneme as a pause */
};

struct vm_voice_profile {
	char name[VM_NAME_MAX];
	struct vm_ref_range f0_hz;
	struct vm_ref_range intensity_db;
};

/* Co-articulation (paper §2.1) and weight rules of one emotion. */
struct vm_emotion {
	char name[VM_NAME_MAX];
	double onset_s;   /* t_onset: lead of a viseme before its phoneme */
	double offset_s;  /* t_offset: tail after it */
	double ramp_s;    /* longest rise/fall inside the phoneme (plateau between) */
	/* Influence parameter c by transition class, [from is vowel][to is
	 * vowel]: c[0][0] C->C, c[0][1] C->V, c[1][0] V->C, c[1][1] V->V.
	 * Onset uses (previous, this), offset (this, next).  From or to a
	 * pause uses c_pause. */
	double c[2][2];
	double c_pause;
	/* Speech rate: intervals scale by clamp(mean duration of this and the
	 * previous phoneme / rate_ref_s, rate_min, 1). */
	double rate_ref_s;
	double rate_min;
	/* Deletion (after Taylor & Theobald 2014): phones in `deletable`
	 * shorter than delete_below_s get no viseme. */
	double delete_below_s;
	bool deletable[VM_MAX_PHONES];
	/* Multiplies every viseme's Wmin, W̄, Wmax (then clipped to 1). */
	double weight_scale;
};

struct vm_model {
	int n_visemes;
	struct vm_viseme visemes[VM_MAX_VISEMES];
	int rest; /* index of the rest viseme ("sil") */
	/* Visemes of each phone: one, or two for a diphthong (first half,
	 * second half); -1 where unused.  A phone mapped to the rest viseme
	 * (pauses) makes no instance. */
	int map[VM_MAX_PHONES][2];
	int class_viseme[VM_PC_COUNT]; /* for unknown symbols, policy nearest */
	enum vm_unknown_policy unknown;

	int n_profiles;
	struct vm_voice_profile profiles[VM_MAX_PROFILES];
	/* "auto": the reference comes from the audio itself: percentiles of
	 * the voiced frames of the last auto_window_s, blended with the seed
	 * profile until auto_min_voiced_s of voicing has been heard. */
	double auto_window_s;
	double auto_lo_pct, auto_hi_pct;
	double auto_min_voiced_s;
	int auto_seed; /* profile index */

	int n_emotions;
	struct vm_emotion emotions[VM_MAX_EMOTIONS];
	int default_emotion;
	int default_profile; /* index, or -1 for auto */
	double lookahead_s;  /* default lookahead of render and serve */
	double fps;          /* default frame rate */

	int refs; /* vm_model_ref / vm_model_unref only */
};

/* Index of a viseme / emotion by name, or -ENOENT. */
int vm_model_viseme(const struct vm_model *m, const char *name);
int vm_model_emotion(const struct vm_model *m, const char *name);
/* Stores the profile index of `name` in *index (-1 for "auto") and returns
 * 0, or -ENOENT for an unknown name. */
int vm_model_profile(const struct vm_model *m, const char *name, int *index);

/* The visemes of phone p under the model: writes up to two indices to out
 * and returns how many (0 for a pause).  For VM_PHONE_UNKNOWN uses
 * `nearest` and the unknown policy. */
int vm_model_visemes_of(const struct vm_model *m, vm_phone p, enum vm_phone_class nearest,
			int out[2]);

/* Parses a model from JSON text (comments allowed) into a new model with one
 * reference, stored in *out.  The reason names the offending key. */
int vm_model_parse(const char *json, size_t len, struct vm_model **out, char *why,
		   size_t why_len);
/* Reads and parses a file; the reason names the path. */
int vm_model_load(const char *path, struct vm_model **out, char *why, size_t why_len);
/* The built-in default (config/model.json as compiled in). */
int vm_model_default(struct vm_model **out, char *why, size_t why_len);

/* Models are reference-counted: whoever keeps a model past the call that
 * gave it (a pipeline, a session's utterance) takes a reference and drops it
 * when done; the last unref frees it.  Both are thread-safe; NULL is
 * allowed.  vm_model_ref returns m. */
struct vm_model *vm_model_ref(struct vm_model *m);
void vm_model_unref(struct vm_model *m);

/* The JSON text of the built-in default model. */
extern const char vm_default_model_json[];

#ifdef __cplusplus
}
#endif

#endif
