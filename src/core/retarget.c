/* visemed — output sets (visemed/retarget.h; docs/OUTPUTS.md documents every
 * key).  A set is resolved against one model when it is loaded: each target
 * becomes a short list of (viseme index, coefficient) terms, so that a frame
 * costs one multiply-add per term, plus the curve and the clamp. */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "jsonc.h"
#include "visemed/encode.h"
#include "visemed/retarget.h"

#define MAX_CURVE_POINTS 16

/* The shipped sets (config/outputs/NAME.json, compiled in by meson). */
extern const char vm_output_visemes_json[], vm_output_oculus_json[], vm_output_arkit_json[],
	vm_output_vrm_json[], vm_output_vrm0_json[], vm_output_live2d_json[],
	vm_output_rhubarb_json[];

static const struct {
	const char *name;
	const char *json;
} builtin[] = {
	{"visemes", vm_output_visemes_json}, {"oculus", vm_output_oculus_json},
	{"arkit", vm_output_arkit_json},     {"vrm", vm_output_vrm_json},
	{"vrm0", vm_output_vrm0_json},       {"live2d", vm_output_live2d_json},
	{"rhubarb", vm_output_rhubarb_json},
};
#define N_BUILTIN ((int)(sizeof builtin / sizeof builtin[0]))

struct term {
	int viseme;
	float coef;
};

struct target {
	char name[VM_RETARGET_NAME_MAX];
	float bias;
	float lo, hi; /* clamping range */
	int first_term, n_terms;
	int n_points; /* 0: no curve */
	float curve_x[MAX_CURVE_POINTS], curve_y[MAX_CURVE_POINTS];
	bool immediate; /* one-hot: shows at once, whatever the hold */
};

struct vm_retarget {
	char set_name[VM_RETARGET_NAME_MAX];
	bool identity; /* the model's visemes, unchanged */
	int n_visemes; /* of the model it was resolved against */
	int n_targets;
	int n_terms;
	struct term *terms;
	bool one_hot;
	double min_hold_s;
	/* parsed into room for VM_RETARGET_MAX_TARGETS, then cut to
	 * n_targets: every session holds its own set, and a full one is
	 * 12.6 kB where the default one is 3.2 (massif) */
	struct target targets[];
};

#define SET_SIZE(n) (offsetof(struct vm_retarget, targets) + (size_t)(n) * sizeof(struct target))

struct vm_retarget_state {
	const struct vm_retarget *r;
	int hold_frames; /* min_hold_s in frames */
	int shown;       /* target index, -1 before the first frame */
	int held;        /* frames it has been shown */
	float scores[VM_RETARGET_MAX_TARGETS];
};

static bool valid_name(const char *s)
{
	if (!s[0] || strlen(s) >= VM_RETARGET_NAME_MAX)
		return false;
	for (; *s; s++)
		if ((unsigned char)*s < 0x20 || *s == '"' || *s == '\\')
			return false;
	return true;
}

static int target_index(const struct vm_retarget *r, const char *name)
{
	for (int i = 0; i < r->n_targets; i++)
		if (!strcmp(r->targets[i].name, name))
			return i;
	return -1;
}

/* [lo, hi] of finite numbers, lo < hi. */
static bool range(struct vm_jsonc_ctx *c, const cJSON *j, const char *key, float *lo, float *hi)
{
	const cJSON *a = cJSON_GetArrayItem(j, 0), *b = cJSON_GetArrayItem(j, 1);
	if (!cJSON_IsArray(j) || cJSON_GetArraySize(j) != 2 || !cJSON_IsNumber(a) ||
	    !cJSON_IsNumber(b) || !isfinite(a->valuedouble) || !isfinite(b->valuedouble) ||
	    !(a->valuedouble < b->valuedouble) || fabs(a->valuedouble) > VM_ENCODE_WEIGHT_MAX ||
	    fabs(b->valuedouble) > VM_ENCODE_WEIGHT_MAX) {
		vm_jsonc_fail(c, "%s: want [min, max], two numbers with min < max, within +-%g", key,
			      (double)VM_ENCODE_WEIGHT_MAX);
		return false;
	}
	*lo = (float)a->valuedouble;
	*hi = (float)b->valuedouble;
	return true;
}

static bool parse_curve(struct vm_jsonc_ctx *c, const cJSON *j, const char *where,
			struct target *t)
{
	int n = cJSON_GetArraySize(j);
	if (!cJSON_IsArray(j) || n < 2 || n > MAX_CURVE_POINTS) {
		vm_jsonc_fail(c, "%s.curve: want 2 to %d points [x, y]", where, MAX_CURVE_POINTS);
		return false;
	}
	for (int i = 0; i < n; i++) {
		const cJSON *p = cJSON_GetArrayItem(j, i);
		const cJSON *x = cJSON_GetArrayItem(p, 0), *y = cJSON_GetArrayItem(p, 1);
		if (!cJSON_IsArray(p) || cJSON_GetArraySize(p) != 2 || !cJSON_IsNumber(x) ||
		    !cJSON_IsNumber(y) || !isfinite(x->valuedouble) || !isfinite(y->valuedouble) ||
		    fabs(x->valuedouble) > 1e6 || fabs(y->valuedouble) > 1e6) {
			vm_jsonc_fail(c, "%s.curve[%d]: want a point [x, y] of two numbers", where,
				      i);
			return false;
		}
		t->curve_x[i] = (float)x->valuedouble;
		t->curve_y[i] = (float)y->valuedouble;
		if (i && !(t->curve_x[i] > t->curve_x[i - 1])) {
			vm_jsonc_fail(c, "%s.curve[%d]: x must grow from point to point", where, i);
			return false;
		}
	}
	t->n_points = n;
	return true;
}

static void parse_targets(struct vm_jsonc_ctx *c, const cJSON *arr, const struct vm_model *m,
			  struct vm_retarget *r)
{
	int n = cJSON_GetArraySize(arr);
	if (!cJSON_IsArray(arr) || n < 1 || n > VM_RETARGET_MAX_TARGETS) {
		vm_jsonc_fail(c, "targets: want \"visemes\" or an array of 1 to %d targets",
			      VM_RETARGET_MAX_TARGETS);
		return;
	}
	int n_terms = 0;
	const cJSON *t, *f;
	cJSON_ArrayForEach(t, arr)
	{
		f = cJSON_GetObjectItemCaseSensitive(t, "from");
		n_terms += cJSON_IsObject(f) ? cJSON_GetArraySize(f) : 0;
	}
	r->terms = calloc(n_terms ? (size_t)n_terms : 1, sizeof *r->terms);
	if (!r->terms) {
		vm_jsonc_fail(c, "out of memory");
		return;
	}
	int i = 0;
	cJSON_ArrayForEach(t, arr)
	{
		char where[40];
		snprintf(where, sizeof where, "targets[%d]", i);
		if (!cJSON_IsObject(t)) {
			vm_jsonc_fail(c, "%s: want an object {\"name\", \"from\", ...}", where);
			return;
		}
		static const char *const keys[] = {"name", "from", "bias", "range", "curve",
						   "immediate", NULL};
		for (const cJSON *k = t->child; k; k = k->next) {
			int ok = 0;
			for (int q = 0; keys[q]; q++)
				ok |= !strcmp(k->string, keys[q]);
			if (!ok) {
				vm_jsonc_fail(c, "%s.%s: unknown key (name, from, bias, range, curve, "
						 "immediate)", where, k->string);
				return;
			}
		}
		struct target *tg = &r->targets[i];
		const cJSON *name = cJSON_GetObjectItemCaseSensitive(t, "name");
		if (!cJSON_IsString(name) || !valid_name(name->valuestring)) {
			vm_jsonc_fail(c, "%s.name: want a name of 1 to %d characters (no quotes, "
					 "backslashes or control characters)", where,
				      VM_RETARGET_NAME_MAX - 1);
			return;
		}
		if (target_index(r, name->valuestring) >= 0) {
			vm_jsonc_fail(c, "%s.name: target '%s' defined twice", where,
				      name->valuestring);
			return;
		}
		snprintf(tg->name, sizeof tg->name, "%s", name->valuestring);
		char key[96];
		snprintf(key, sizeof key, "%s (%s)", where, tg->name);
		tg->bias = (float)vm_jsonc_number(c, t, "bias", key, -1e6, 1e6, 0.0);
		tg->lo = 0.0f;
		tg->hi = 1.0f;
		const cJSON *rg = cJSON_GetObjectItemCaseSensitive(t, "range");
		char rkey[112];
		snprintf(rkey, sizeof rkey, "%s.range", key);
		if (rg && !range(c, rg, rkey, &tg->lo, &tg->hi))
			return;
		const cJSON *cv = cJSON_GetObjectItemCaseSensitive(t, "curve");
		if (cv && !parse_curve(c, cv, key, tg))
			return;
		const cJSON *im = cJSON_GetObjectItemCaseSensitive(t, "immediate");
		if (im && !cJSON_IsBool(im)) {
			vm_jsonc_fail(c, "%s.immediate: want true or false", key);
			return;
		}
		tg->immediate = cJSON_IsTrue(im);
		f = cJSON_GetObjectItemCaseSensitive(t, "from");
		if (f && !cJSON_IsObject(f)) {
			vm_jsonc_fail(c, "%s.from: want an object {\"VISEME\": coefficient, ...}",
				      key);
			return;
		}
		tg->first_term = r->n_terms;
		const cJSON *e;
		cJSON_ArrayForEach(e, f)
		{
			int v = vm_model_viseme(m, e->string);
			if (v < 0) {
				vm_jsonc_fail(c, "%s.from.%s: the model has no viseme '%s'", key,
					      e->string, e->string);
				return;
			}
			if (!cJSON_IsNumber(e) || !isfinite(e->valuedouble) ||
			    fabs(e->valuedouble) > 1e6) {
				vm_jsonc_fail(c, "%s.from.%s: want a number (the coefficient)", key,
					      e->string);
				return;
			}
			r->terms[r->n_terms++] = (struct term){v, (float)e->valuedouble};
		}
		tg->n_terms = r->n_terms - tg->first_term;
		r->n_targets = ++i;
		if (c->failed)
			return;
	}
}

static void parse_one_hot(struct vm_jsonc_ctx *c, const cJSON *j, struct vm_retarget *r)
{
	if (!j || cJSON_IsFalse(j))
		return;
	if (!cJSON_IsObject(j) && !cJSON_IsTrue(j)) {
		vm_jsonc_fail(c, "one_hot: want true, false or {\"min_hold_s\": SECONDS}");
		return;
	}
	r->one_hot = true;
	if (cJSON_IsTrue(j))
		return;
	for (const cJSON *k = j->child; k; k = k->next)
		if (strcmp(k->string, "min_hold_s")) {
			vm_jsonc_fail(c, "one_hot.%s: unknown key (min_hold_s)", k->string);
			return;
		}
	r->min_hold_s = vm_jsonc_number(c, j, "min_hold_s", "one_hot", 0.0, 10.0, 0.0);
}

static const char *const top_keys[] = {"name", "description", "targets", "one_hot", NULL};

int vm_retarget_parse(const char *json, size_t len, const char *source, const struct vm_model *m,
		      struct vm_retarget **out, char *why, size_t why_len)
{
	char inner[256] = "";
	struct vm_jsonc_ctx c = {.why = inner, .why_len = sizeof inner};
	cJSON *root = NULL;
	struct vm_retarget *r = NULL;
	int e = vm_jsonc_parse(json, len, &root, inner, sizeof inner);
	if (e < 0)
		goto fail;
	e = -EINVAL;
	if (!cJSON_IsObject(root)) {
		vm_jsonc_fail(&c, "want a JSON object {\"targets\": ...}");
		goto fail;
	}
	for (const cJSON *k = root->child; k; k = k->next) {
		int ok = 0;
		for (int q = 0; top_keys[q]; q++)
			ok |= !strcmp(k->string, top_keys[q]);
		if (!ok) {
			vm_jsonc_fail(&c, "%s: unknown key (name, description, targets, one_hot)",
				      k->string);
			goto fail;
		}
	}
	r = calloc(1, SET_SIZE(VM_RETARGET_MAX_TARGETS));
	if (!r) {
		e = -ENOMEM;
		goto fail;
	}
	r->n_visemes = m->n_visemes;
	/* the set's name: its own, else the source's base name */
	const char *base = strrchr(source, '/');
	base = base ? base + 1 : source;
	size_t blen = strlen(base);
	if (blen > 5 && !strcmp(base + blen - 5, ".json"))
		blen -= 5;
	if (blen >= VM_RETARGET_NAME_MAX)
		blen = VM_RETARGET_NAME_MAX - 1;
	memcpy(r->set_name, base, blen);
	r->set_name[blen] = '\0';
	const cJSON *name = cJSON_GetObjectItemCaseSensitive(root, "name");
	if (name && (!cJSON_IsString(name) || !valid_name(name->valuestring))) {
		vm_jsonc_fail(&c, "name: want a name of 1 to %d characters",
			      VM_RETARGET_NAME_MAX - 1);
		goto fail;
	}
	if (name)
		snprintf(r->set_name, sizeof r->set_name, "%s", name->valuestring);
	const cJSON *d = cJSON_GetObjectItemCaseSensitive(root, "description");
	if (d && !cJSON_IsString(d)) {
		vm_jsonc_fail(&c, "description: want a string");
		goto fail;
	}
	const cJSON *t = cJSON_GetObjectItemCaseSensitive(root, "targets");
	if (!t) {
		vm_jsonc_fail(&c, "targets: missing (\"visemes\" or an array of targets)");
		goto fail;
	}
	if (cJSON_IsString(t)) {
		if (strcmp(t->valuestring, "visemes")) {
			vm_jsonc_fail(&c, "targets: want \"visemes\" or an array of targets");
			goto fail;
		}
		r->identity = true;
		r->n_targets = m->n_visemes;
		for (int v = 0; v < m->n_visemes; v++) {
			snprintf(r->targets[v].name, sizeof r->targets[v].name, "%s",
				 m->visemes[v].name);
			r->targets[v].lo = 0.0f;
			r->targets[v].hi = 1.0f;
		}
		if (cJSON_GetObjectItemCaseSensitive(root, "one_hot")) {
			vm_jsonc_fail(&c, "one_hot: not with \"targets\": \"visemes\"");
			goto fail;
		}
	} else {
		parse_targets(&c, t, m, r);
		if (!c.failed)
			parse_one_hot(&c, cJSON_GetObjectItemCaseSensitive(root, "one_hot"), r);
	}
	if (c.failed)
		goto fail;
	cJSON_Delete(root);
	/* a copy, not realloc(), which may keep the whole block in place */
	struct vm_retarget *cut = malloc(SET_SIZE(r->n_targets));
	if (cut) {
		memcpy(cut, r, SET_SIZE(r->n_targets));
		free(r);
		r = cut;
	}
	*out = r; /* without memory for the copy, the whole block serves */
	return 0;
fail:
	snprintf(why, why_len, "output set %s: %s", source, inner);
	cJSON_Delete(root);
	vm_retarget_free(r);
	return e;
}

const char *vm_retarget_builtin_json(const char *name)
{
	for (int i = 0; i < N_BUILTIN; i++)
		if (!strcmp(builtin[i].name, name))
			return builtin[i].json;
	return NULL;
}

int vm_retarget_list(const char **names, int cap)
{
	for (int i = 0; i < N_BUILTIN && i < cap; i++)
		names[i] = builtin[i].name;
	return N_BUILTIN;
}

int vm_retarget_load(const char *name_or_path, const struct vm_model *m,
		     struct vm_retarget **out, char *why, size_t why_len)
{
	size_t n = strlen(name_or_path);
	bool path = strchr(name_or_path, '/') || (n > 5 && !strcmp(name_or_path + n - 5, ".json"));
	if (!path) {
		const char *json = vm_retarget_builtin_json(name_or_path);
		if (!json) {
			snprintf(why, why_len,
				 "no output set '%.60s' (visemes, oculus, arkit, vrm, vrm0, live2d, "
				 "rhubarb, or a file's path)", name_or_path);
			return -ENOENT;
		}
		return vm_retarget_parse(json, strlen(json), name_or_path, m, out, why, why_len);
	}
	char *text;
	size_t len;
	char inner[200];
	int r = vm_jsonc_read_file(name_or_path, &text, &len, inner, sizeof inner);
	if (r < 0) {
		snprintf(why, why_len, "output set: %s", inner);
		return r;
	}
	r = vm_retarget_parse(text, len, name_or_path, m, out, why, why_len);
	free(text);
	return r;
}

void vm_retarget_free(struct vm_retarget *r)
{
	if (!r)
		return;
	free(r->terms);
	free(r);
}

int vm_retarget_count(const struct vm_retarget *r)
{
	return r->n_targets;
}

const char *vm_retarget_name(const struct vm_retarget *r, int i)
{
	return i >= 0 && i < r->n_targets ? r->targets[i].name : NULL;
}

const char *vm_retarget_set_name(const struct vm_retarget *r)
{
	return r->set_name;
}

bool vm_retarget_has_state(const struct vm_retarget *r)
{
	return r->one_hot;
}

bool vm_retarget_one_hot(const struct vm_retarget *r)
{
	return r->one_hot;
}

bool vm_retarget_identity(const struct vm_retarget *r)
{
	return r->identity;
}

int vm_retarget_state_new(const struct vm_retarget *r, double fps, struct vm_retarget_state **out)
{
	if (!(fps > 0))
		return -EINVAL;
	struct vm_retarget_state *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	s->r = r;
	/* a shape shows for at least min_hold_s: ceil, less a hair so that
	 * 0.05 s at 60 fps is 3 frames */
	s->hold_frames = (int)ceil(r->min_hold_s * fps - 1e-6);
	vm_retarget_state_reset(s);
	*out = s;
	return 0;
}

void vm_retarget_state_free(struct vm_retarget_state *s)
{
	free(s);
}

void vm_retarget_state_reset(struct vm_retarget_state *s)
{
	s->shown = -1;
	s->held = 0;
}

int vm_retarget_shape(const struct vm_retarget_state *s)
{
	return s->shown;
}

static float curve(const struct target *t, float x)
{
	if (x <= t->curve_x[0])
		return t->curve_y[0];
	for (int i = 1; i < t->n_points; i++)
		if (x <= t->curve_x[i]) {
			float u = (x - t->curve_x[i - 1]) / (t->curve_x[i] - t->curve_x[i - 1]);
			return t->curve_y[i - 1] + u * (t->curve_y[i] - t->curve_y[i - 1]);
		}
	return t->curve_y[t->n_points - 1];
}

/* The value of each target: bias + sum of coefficient * weight, through the
 * curve, clamped to the range. */
static void evaluate(const struct vm_retarget *r, const float *w, float *out)
{
	for (int i = 0; i < r->n_targets; i++) {
		const struct target *t = &r->targets[i];
		float x = t->bias;
		for (int k = t->first_term; k < t->first_term + t->n_terms; k++)
			x += r->terms[k].coef * w[r->terms[k].viseme];
		if (t->n_points)
			x = curve(t, x);
		out[i] = x < t->lo ? t->lo : x > t->hi ? t->hi : x;
	}
}

/* One-hot: the dominant target shows, but a shape once shown stays for
 * min_hold_s unless an "immediate" one (the lips' closure) takes over: very
 * short shapes would only flicker.  Ties go to the first target. */
static void one_hot(const struct vm_retarget *r, struct vm_retarget_state *s, const float *w,
		    float *out)
{
	evaluate(r, w, s->scores);
	int best = 0;
	for (int i = 1; i < r->n_targets; i++)
		if (s->scores[i] > s->scores[best])
			best = i;
	if (s->shown < 0 ||
	    (best != s->shown && (s->held >= s->hold_frames || r->targets[best].immediate))) {
		s->shown = best;
		s->held = 0;
	}
	s->held++;
	for (int i = 0; i < r->n_targets; i++)
		out[i] = i == s->shown ? 1.0f : 0.0f;
}

void vm_retarget_apply(const struct vm_retarget *r, struct vm_retarget_state *s,
		       const float *viseme_weights, float *out)
{
	if (r->identity) {
		memcpy(out, viseme_weights, (size_t)r->n_targets * sizeof *out);
		return;
	}
	if (!r->one_hot) {
		evaluate(r, viseme_weights, out);
		return;
	}
	if (s) {
		one_hot(r, s, viseme_weights, out);
		return;
	}
	/* no state: the dominant target of this frame alone */
	evaluate(r, viseme_weights, out);
	int best = 0;
	for (int i = 1; i < r->n_targets; i++)
		if (out[i] > out[best])
			best = i;
	for (int i = 0; i < r->n_targets; i++)
		out[i] = i == best ? 1.0f : 0.0f;
}
