/* visemed — reading the model from JSON (cJSON).  docs/MODEL.md documents
 * every key; every error names the key at fault. */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "jsonc.h"
#include "visemed/model.h"

/* [a, b, c] of numbers with lo <= a <= b <= c <= hi. */
static bool triple(struct vm_jsonc_ctx *c, const cJSON *j, const char *key, double lo, double hi,
		   double out[3])
{
	if (!cJSON_IsArray(j) || cJSON_GetArraySize(j) != 3) {
		vm_jsonc_fail(c, "%s: want [min, mean, max]", key);
		return false;
	}
	for (int i = 0; i < 3; i++) {
		const cJSON *x = cJSON_GetArrayItem(j, i);
		if (!cJSON_IsNumber(x) || !isfinite(x->valuedouble)) {
			vm_jsonc_fail(c, "%s: want three numbers", key);
			return false;
		}
		out[i] = x->valuedouble;
	}
	if (!(lo <= out[0] && out[0] <= out[1] && out[1] <= out[2] && out[2] <= hi)) {
		vm_jsonc_fail(c, "%s: want %g <= min <= mean <= max <= %g", key, lo, hi);
		return false;
	}
	return true;
}

static void copy_name(char *dst, const char *src)
{
	snprintf(dst, VM_NAME_MAX, "%s", src);
}

static void parse_visemes(struct vm_jsonc_ctx *c, const cJSON *arr, struct vm_model *m)
{
	if (!cJSON_IsArray(arr) || cJSON_GetArraySize(arr) < 2 ||
	    cJSON_GetArraySize(arr) > VM_MAX_VISEMES) {
		vm_jsonc_fail(c, "visemes: want an array of 2 to %d visemes", VM_MAX_VISEMES);
		return;
	}
	m->rest = -1;
	const cJSON *v;
	cJSON_ArrayForEach(v, arr)
	{
		int i = m->n_visemes;
		char where[48];
		snprintf(where, sizeof where, "visemes[%d]", i);
		const cJSON *name = cJSON_GetObjectItemCaseSensitive(v, "name");
		if (!cJSON_IsString(name) || !name->valuestring[0] ||
		    strlen(name->valuestring) >= VM_NAME_MAX) {
			vm_jsonc_fail(c, "%s.name: want a name of 1 to %d characters", where,
			     VM_NAME_MAX - 1);
			return;
		}
		if (vm_model_viseme(m, name->valuestring) >= 0) {
			vm_jsonc_fail(c, "%s: viseme '%s' defined twice", where, name->valuestring);
			return;
		}
		struct vm_viseme *vis = &m->visemes[i];
		copy_name(vis->name, name->valuestring);
		bool rest = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(v, "rest"));
		vis->dominant = cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(v, "dominant"));
		const cJSON *w = cJSON_GetObjectItemCaseSensitive(v, "weight");
		double t[3] = {0, 0, 0};
		if (w) {
			char key[64];
			snprintf(key, sizeof key, "%s.weight", where);
			if (!triple(c, w, key, 0.0, 1.0, t))
				return;
		} else if (!rest) {
			vm_jsonc_fail(c, "%s: '%s' needs a weight [min, mean, max]", where, vis->name);
			return;
		}
		vis->weight = (struct vm_weight_range){t[0], t[1], t[2]};
		if (rest) {
			if (m->rest >= 0) {
				vm_jsonc_fail(c, "%s: only one viseme may be the rest", where);
				return;
			}
			m->rest = i;
		}
		m->n_visemes++;
	}
	if (m->rest < 0)
		vm_jsonc_fail(c, "visemes: one viseme must have \"rest\": true");
}

static int viseme_ref(struct vm_jsonc_ctx *c, const struct vm_model *m, const cJSON *j, const char *key)
{
	if (!cJSON_IsString(j)) {
		vm_jsonc_fail(c, "%s: want a viseme name", key);
		return -1;
	}
	int v = vm_model_viseme(m, j->valuestring);
	if (v < 0)
		vm_jsonc_fail(c, "%s: no viseme named '%s'", key, j->valuestring);
	return v;
}

static void parse_unknown(struct vm_jsonc_ctx *c, const cJSON *u, struct vm_model *m)
{
	m->unknown = VM_UNKNOWN_NEAREST;
	for (int k = 0; k < VM_PC_COUNT; k++)
		m->class_viseme[k] = m->rest;
	if (!u)
		return;
	const cJSON *pol = cJSON_GetObjectItemCaseSensitive(u, "policy");
	if (pol) {
		if (cJSON_IsString(pol) && !strcmp(pol->valuestring, "nearest"))
			m->unknown = VM_UNKNOWN_NEAREST;
		else if (cJSON_IsString(pol) && !strcmp(pol->valuestring, "rest"))
			m->unknown = VM_UNKNOWN_REST;
		else
			vm_jsonc_fail(c, "unknown.policy: want \"nearest\" or \"rest\"");
	}
	const cJSON *cls = cJSON_GetObjectItemCaseSensitive(u, "classes"), *e;
	cJSON_ArrayForEach(e, cls)
	{
		enum vm_phone_class k;
		char key[80];
		snprintf(key, sizeof key, "unknown.classes.%s", e->string);
		if (vm_phone_class_from_name(e->string, &k) < 0) {
			vm_jsonc_fail(c, "%s: not a phoneme class", key);
			return;
		}
		m->class_viseme[k] = viseme_ref(c, m, e, key);
	}
}

static void parse_phonemes(struct vm_jsonc_ctx *c, const cJSON *ph, struct vm_model *m)
{
	size_t n = vm_phone_count();
	if (n > VM_MAX_PHONES) {
		vm_jsonc_fail(c, "phoneme inventory larger than VM_MAX_PHONES");
		return;
	}
	for (size_t p = 0; p < VM_MAX_PHONES; p++)
		m->map[p][0] = m->map[p][1] = -1;
	if (!cJSON_IsObject(ph)) {
		vm_jsonc_fail(c, "phonemes: want an object of SAMPA phone -> viseme");
		return;
	}
	const cJSON *e;
	cJSON_ArrayForEach(e, ph)
	{
		char key[80];
		snprintf(key, sizeof key, "phonemes.%s", e->string);
		vm_phone p = vm_phone_find(e->string);
		if (p == VM_PHONE_UNKNOWN) {
			vm_jsonc_fail(c, "%s: not a SAMPA phone of the inventory (docs/MODEL.md)", key);
			return;
		}
		if (cJSON_IsArray(e)) {
			if (cJSON_GetArraySize(e) != 2) {
				vm_jsonc_fail(c, "%s: want a viseme or [first half, second half]", key);
				return;
			}
			m->map[p][0] = viseme_ref(c, m, cJSON_GetArrayItem(e, 0), key);
			m->map[p][1] = viseme_ref(c, m, cJSON_GetArrayItem(e, 1), key);
		} else {
			m->map[p][0] = viseme_ref(c, m, e, key);
		}
	}
	/* Phones left out take their class's viseme. */
	for (size_t p = 0; p < n; p++)
		if (m->map[p][0] < 0)
			m->map[p][0] = m->class_viseme[vm_phone_get((vm_phone)p)->cls];
}

static void parse_profiles(struct vm_jsonc_ctx *c, const cJSON *pr, struct vm_model *m)
{
	const cJSON *e;
	if (!cJSON_IsObject(pr) || cJSON_GetArraySize(pr) < 1) {
		vm_jsonc_fail(c, "profiles: want at least one voice profile");
		return;
	}
	cJSON_ArrayForEach(e, pr)
	{
		if (m->n_profiles == VM_MAX_PROFILES) {
			vm_jsonc_fail(c, "profiles: at most %d", VM_MAX_PROFILES);
			return;
		}
		if (!strcmp(e->string, "auto") || strlen(e->string) >= VM_NAME_MAX) {
			vm_jsonc_fail(c, "profiles.%s: reserved or too long a name", e->string);
			return;
		}
		struct vm_voice_profile *p = &m->profiles[m->n_profiles];
		copy_name(p->name, e->string);
		char key[80];
		double t[3];
		snprintf(key, sizeof key, "profiles.%s.f0_hz", e->string);
		if (!triple(c, cJSON_GetObjectItemCaseSensitive(e, "f0_hz"), key, 20, 2000, t))
			return;
		p->f0_hz = (struct vm_ref_range){t[0], t[1], t[2]};
		snprintf(key, sizeof key, "profiles.%s.intensity_db", e->string);
		if (!triple(c, cJSON_GetObjectItemCaseSensitive(e, "intensity_db"), key, 0, 120,
			    t))
			return;
		p->intensity_db = (struct vm_ref_range){t[0], t[1], t[2]};
		m->n_profiles++;
	}
}

static void parse_auto(struct vm_jsonc_ctx *c, const cJSON *a, struct vm_model *m)
{
	m->auto_window_s = vm_jsonc_number(c, a, "window_s", "auto", 0.5, 600, 10.0);
	m->auto_min_voiced_s = vm_jsonc_number(c, a, "min_voiced_s", "auto", 0.0, 600, 1.5);
	m->auto_lo_pct = 5;
	m->auto_hi_pct = 95;
	const cJSON *pct = cJSON_GetObjectItemCaseSensitive(a, "percentiles");
	if (pct) {
		const cJSON *lo = cJSON_GetArrayItem(pct, 0), *hi = cJSON_GetArrayItem(pct, 1);
		if (!cJSON_IsArray(pct) || cJSON_GetArraySize(pct) != 2 || !cJSON_IsNumber(lo) ||
		    !cJSON_IsNumber(hi) || !(0 <= lo->valuedouble && lo->valuedouble < 50) ||
		    !(50 < hi->valuedouble && hi->valuedouble <= 100)) {
			vm_jsonc_fail(c, "auto.percentiles: want [low, high], 0 <= low < 50 < high <= 100");
			return;
		}
		m->auto_lo_pct = lo->valuedouble;
		m->auto_hi_pct = hi->valuedouble;
	}
	m->auto_seed = 0;
	const cJSON *seed = cJSON_GetObjectItemCaseSensitive(a, "seed");
	if (seed) {
		int idx;
		if (!cJSON_IsString(seed) || vm_model_profile(m, seed->valuestring, &idx) < 0 ||
		    idx < 0)
			vm_jsonc_fail(c, "auto.seed: want the name of a profile");
		else
			m->auto_seed = idx;
	}
}

static void parse_emotion(struct vm_jsonc_ctx *c, const cJSON *e, const char *name,
			  struct vm_emotion *em)
{
	char where[64];
	snprintf(where, sizeof where, "emotions.%s", name);
	copy_name(em->name, name);
	em->onset_s = vm_jsonc_number(c, e, "onset_ms", where, 0, 1000, em->onset_s * 1e3) / 1e3;
	em->offset_s = vm_jsonc_number(c, e, "offset_ms", where, 0, 1000, em->offset_s * 1e3) / 1e3;
	em->ramp_s = vm_jsonc_number(c, e, "ramp_ms", where, 1, 1000, em->ramp_s * 1e3) / 1e3;
	em->weight_scale = vm_jsonc_number(c, e, "weight_scale", where, 0, 2, em->weight_scale);
	const cJSON *inf = cJSON_GetObjectItemCaseSensitive(e, "influence");
	if (inf) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.influence", where);
		em->c[0][0] = vm_jsonc_number(c, inf, "CC", w2, 0, 3, em->c[0][0]);
		em->c[0][1] = vm_jsonc_number(c, inf, "CV", w2, 0, 3, em->c[0][1]);
		em->c[1][0] = vm_jsonc_number(c, inf, "VC", w2, 0, 3, em->c[1][0]);
		em->c[1][1] = vm_jsonc_number(c, inf, "VV", w2, 0, 3, em->c[1][1]);
		em->c_pause = vm_jsonc_number(c, inf, "pause", w2, 0, 3, em->c_pause);
	}
	const cJSON *rate = cJSON_GetObjectItemCaseSensitive(e, "rate");
	if (rate) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.rate", where);
		em->rate_ref_s = vm_jsonc_number(c, rate, "reference_ms", w2, 0, 1000,
					em->rate_ref_s * 1e3) / 1e3;
		em->rate_min = vm_jsonc_number(c, rate, "min", w2, 0.05, 1, em->rate_min);
	}
	const cJSON *del = cJSON_GetObjectItemCaseSensitive(e, "deletion");
	if (del) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.deletion", where);
		em->delete_below_s = vm_jsonc_number(c, del, "below_ms", w2, 0, 500,
					    em->delete_below_s * 1e3) / 1e3;
		const cJSON *list = cJSON_GetObjectItemCaseSensitive(del, "phonemes"), *p;
		if (list) {
			if (!cJSON_IsArray(list)) {
				vm_jsonc_fail(c, "%s.phonemes: want an array of SAMPA phones", w2);
				return;
			}
			memset(em->deletable, 0, sizeof em->deletable);
			cJSON_ArrayForEach(p, list)
			{
				vm_phone ph = cJSON_IsString(p) ? vm_phone_find(p->valuestring)
								: VM_PHONE_UNKNOWN;
				if (ph == VM_PHONE_UNKNOWN) {
					vm_jsonc_fail(c, "%s.phonemes: '%s' is not a SAMPA phone", w2,
					     cJSON_IsString(p) ? p->valuestring : "?");
					return;
				}
				em->deletable[ph] = true;
			}
		}
	}
}

static void parse_emotions(struct vm_jsonc_ctx *c, const cJSON *em, struct vm_model *m)
{
	if (!cJSON_IsObject(em)) {
		vm_jsonc_fail(c, "emotions: want an object of emotion -> parameters");
		return;
	}
	/* The base every emotion starts from: "neutral" if given. */
	struct vm_emotion base = {
		.onset_s = 0.12, .offset_s = 0.12, .ramp_s = 0.06,
		.c = {{0.5, 1.0}, {0.7, 0.8}}, .c_pause = 1.0,
		.rate_ref_s = 0.1, .rate_min = 0.4, .delete_below_s = 0.03, .weight_scale = 1.0,
	};
	const cJSON *neutral = cJSON_GetObjectItemCaseSensitive(em, "neutral");
	if (neutral)
		parse_emotion(c, neutral, "neutral", &base);
	const cJSON *e;
	cJSON_ArrayForEach(e, em)
	{
		if (m->n_emotions == VM_MAX_EMOTIONS) {
			vm_jsonc_fail(c, "emotions: at most %d", VM_MAX_EMOTIONS);
			return;
		}
		if (strlen(e->string) >= VM_NAME_MAX) {
			vm_jsonc_fail(c, "emotions.%s: name too long", e->string);
			return;
		}
		struct vm_emotion *x = &m->emotions[m->n_emotions++];
		*x = base;
		if (e != neutral)
			parse_emotion(c, e, e->string, x);
		copy_name(x->name, e->string);
	}
	if (m->n_emotions == 0)
		vm_jsonc_fail(c, "emotions: want at least one");
}

static void parse_defaults(struct vm_jsonc_ctx *c, const cJSON *d, struct vm_model *m)
{
	m->default_emotion = vm_model_emotion(m, "neutral");
	if (m->default_emotion < 0)
		m->default_emotion = 0;
	m->default_profile = -1;
	m->lookahead_s = vm_jsonc_number(c, d, "lookahead_ms", "defaults", 0, 2000, 120) / 1e3;
	m->fps = vm_jsonc_number(c, d, "fps", "defaults", 1, 1000, 60);
	const cJSON *e = cJSON_GetObjectItemCaseSensitive(d, "emotion");
	if (e) {
		int idx = cJSON_IsString(e) ? vm_model_emotion(m, e->valuestring) : -1;
		if (idx < 0)
			vm_jsonc_fail(c, "defaults.emotion: want the name of an emotion");
		else
			m->default_emotion = idx;
	}
	const cJSON *v = cJSON_GetObjectItemCaseSensitive(d, "voice");
	if (v && (!cJSON_IsString(v) ||
		  vm_model_profile(m, v->valuestring, &m->default_profile) < 0))
		vm_jsonc_fail(c, "defaults.voice: want \"auto\" or the name of a profile");
}

static int model_from_json(const cJSON *root, struct vm_model **out, char *why, size_t why_len)
{
	struct vm_jsonc_ctx c = {.why = why, .why_len = why_len};
	struct vm_model *m = calloc(1, sizeof *m);
	if (!m) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	if (!cJSON_IsObject(root))
		vm_jsonc_fail(&c, "the model must be a JSON object");
	if (!c.failed)
		parse_visemes(&c, cJSON_GetObjectItemCaseSensitive(root, "visemes"), m);
	if (!c.failed)
		parse_unknown(&c, cJSON_GetObjectItemCaseSensitive(root, "unknown"), m);
	if (!c.failed)
		parse_phonemes(&c, cJSON_GetObjectItemCaseSensitive(root, "phonemes"), m);
	if (!c.failed)
		parse_profiles(&c, cJSON_GetObjectItemCaseSensitive(root, "profiles"), m);
	if (!c.failed)
		parse_auto(&c, cJSON_GetObjectItemCaseSensitive(root, "auto"), m);
	if (!c.failed)
		parse_emotions(&c, cJSON_GetObjectItemCaseSensitive(root, "emotions"), m);
	if (!c.failed)
		parse_defaults(&c, cJSON_GetObjectItemCaseSensitive(root, "defaults"), m);
	if (c.failed) {
		free(m);
		return -EINVAL;
	}
	m->refs = 1;
	*out = m;
	return 0;
}

int vm_model_parse(const char *json, size_t len, struct vm_model **out, char *why,
		   size_t why_len)
{
	cJSON *root;
	int r = vm_jsonc_parse(json, len, &root, why, why_len);
	if (r < 0)
		return r;
	const cJSON *model = cJSON_GetObjectItemCaseSensitive(root, "model");
	r = model_from_json(model ? model : root, out, why, why_len);
	cJSON_Delete(root);
	return r;
}

int vm_model_load(const char *path, struct vm_model **out, char *why, size_t why_len)
{
	size_t len;
	char *text;
	int r = vm_jsonc_read_file(path, &text, &len, why, why_len);
	if (r < 0)
		return r;
	char inner[200];
	r = vm_model_parse(text, len, out, inner, sizeof inner);
	if (r < 0)
		snprintf(why, why_len, "%s: %s", path, inner);
	free(text);
	return r;
}

int vm_model_default(struct vm_model **out, char *why, size_t why_len)
{
	return vm_model_parse(vm_default_model_json, strlen(vm_default_model_json), out, why,
			      why_len);
}

struct vm_model *vm_model_ref(struct vm_model *m)
{
	if (m)
		__atomic_fetch_add(&m->refs, 1, __ATOMIC_RELAXED);
	return m;
}

void vm_model_unref(struct vm_model *m)
{
	if (m && __atomic_sub_fetch(&m->refs, 1, __ATOMIC_ACQ_REL) == 0)
		free(m);
}
