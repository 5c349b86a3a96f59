/* visemed — reading the model from JSON (cJSON).  docs/MODEL.md documents
 * every key; every error names the key at fault. */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "config.h"
#include "visemed/model.h"

struct ctx {
	char *why;
	size_t len;
	bool failed;
};

static void fail(struct ctx *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void fail(struct ctx *c, const char *fmt, ...)
{
	if (c->failed)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(c->why, c->len, fmt, ap);
	va_end(ap);
	c->failed = true;
}

char *vm_config_read_file(const char *path, size_t *len, char *why, size_t why_len)
{
	FILE *f = fopen(path, "rb");
	if (!f) {
		snprintf(why, why_len, "%s: cannot open: %s", path, strerror(errno));
		return NULL;
	}
	size_t cap = 4096, n = 0;
	char *buf = malloc(cap);
	while (buf) {
		size_t k = fread(buf + n, 1, cap - n - 1, f);
		n += k;
		if (k == 0)
			break;
		if (n + 1 == cap) {
			if (cap >= (16u << 20)) {
				snprintf(why, why_len, "%s: larger than 16 MiB", path);
				free(buf);
				fclose(f);
				return NULL;
			}
			char *nb = realloc(buf, cap * 2);
			if (!nb) {
				free(buf);
				buf = NULL;
				break;
			}
			buf = nb;
			cap *= 2;
		}
	}
	bool err = ferror(f);
	fclose(f);
	if (!buf || err) {
		snprintf(why, why_len, "%s: %s", path, buf ? "read error" : "out of memory");
		free(buf);
		return NULL;
	}
	buf[n] = '\0';
	*len = n;
	return buf;
}

cJSON *vm_config_parse_json(const char *text, size_t len, char *why, size_t why_len)
{
	/* cJSON_Minify strips // and block comments in place. */
	char *copy = malloc(len + 1);
	if (!copy) {
		snprintf(why, why_len, "out of memory");
		return NULL;
	}
	memcpy(copy, text, len);
	copy[len] = '\0';
	cJSON_Minify(copy);
	const char *end = NULL;
	cJSON *root = cJSON_ParseWithOpts(copy, &end, 1);
	if (!root) {
		const char *at = end ? end : cJSON_GetErrorPtr();
		if (at && *at)
			snprintf(why, why_len, "invalid JSON near '%.20s'", at);
		else
			snprintf(why, why_len, "invalid JSON: it ends too early (unclosed { or [?)");
	}
	free(copy);
	return root;
}

/* [a, b, c] of numbers with lo <= a <= b <= c <= hi. */
static bool triple(struct ctx *c, const cJSON *j, const char *key, double lo, double hi,
		   double out[3])
{
	if (!cJSON_IsArray(j) || cJSON_GetArraySize(j) != 3) {
		fail(c, "%s: want [min, mean, max]", key);
		return false;
	}
	for (int i = 0; i < 3; i++) {
		const cJSON *x = cJSON_GetArrayItem(j, i);
		if (!cJSON_IsNumber(x) || !isfinite(x->valuedouble)) {
			fail(c, "%s: want three numbers", key);
			return false;
		}
		out[i] = x->valuedouble;
	}
	if (!(lo <= out[0] && out[0] <= out[1] && out[1] <= out[2] && out[2] <= hi)) {
		fail(c, "%s: want %g <= min <= mean <= max <= %g", key, lo, hi);
		return false;
	}
	return true;
}

static double number(struct ctx *c, const cJSON *obj, const char *key, const char *where,
		     double lo, double hi, double fallback)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(obj, key);
	if (!j)
		return fallback;
	if (!cJSON_IsNumber(j) || !(j->valuedouble >= lo && j->valuedouble <= hi)) {
		fail(c, "%s.%s: want a number from %g to %g", where, key, lo, hi);
		return fallback;
	}
	return j->valuedouble;
}

static void copy_name(char *dst, const char *src)
{
	snprintf(dst, VM_NAME_MAX, "%s", src);
}

static void parse_visemes(struct ctx *c, const cJSON *arr, struct vm_model *m)
{
	if (!cJSON_IsArray(arr) || cJSON_GetArraySize(arr) < 2 ||
	    cJSON_GetArraySize(arr) > VM_MAX_VISEMES) {
		fail(c, "visemes: want an array of 2 to %d visemes", VM_MAX_VISEMES);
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
			fail(c, "%s.name: want a name of 1 to %d characters", where,
			     VM_NAME_MAX - 1);
			return;
		}
		if (vm_model_viseme(m, name->valuestring) >= 0) {
			fail(c, "%s: viseme '%s' defined twice", where, name->valuestring);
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
			fail(c, "%s: '%s' needs a weight [min, mean, max]", where, vis->name);
			return;
		}
		vis->weight = (struct vm_weight_range){t[0], t[1], t[2]};
		if (rest) {
			if (m->rest >= 0) {
				fail(c, "%s: only one viseme may be the rest", where);
				return;
			}
			m->rest = i;
		}
		m->n_visemes++;
	}
	if (m->rest < 0)
		fail(c, "visemes: one viseme must have \"rest\": true");
}

static int viseme_ref(struct ctx *c, const struct vm_model *m, const cJSON *j, const char *key)
{
	if (!cJSON_IsString(j)) {
		fail(c, "%s: want a viseme name", key);
		return -1;
	}
	int v = vm_model_viseme(m, j->valuestring);
	if (v < 0)
		fail(c, "%s: no viseme named '%s'", key, j->valuestring);
	return v;
}

static void parse_unknown(struct ctx *c, const cJSON *u, struct vm_model *m)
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
			fail(c, "unknown.policy: want \"nearest\" or \"rest\"");
	}
	const cJSON *cls = cJSON_GetObjectItemCaseSensitive(u, "classes"), *e;
	cJSON_ArrayForEach(e, cls)
	{
		enum vm_phone_class k;
		char key[80];
		snprintf(key, sizeof key, "unknown.classes.%s", e->string);
		if (vm_phone_class_from_name(e->string, &k) < 0) {
			fail(c, "%s: not a phoneme class", key);
			return;
		}
		m->class_viseme[k] = viseme_ref(c, m, e, key);
	}
}

static void parse_phonemes(struct ctx *c, const cJSON *ph, struct vm_model *m)
{
	size_t n = vm_phone_count();
	if (n > VM_MAX_PHONES) {
		fail(c, "phoneme inventory larger than VM_MAX_PHONES");
		return;
	}
	for (size_t p = 0; p < VM_MAX_PHONES; p++)
		m->map[p][0] = m->map[p][1] = -1;
	if (!cJSON_IsObject(ph)) {
		fail(c, "phonemes: want an object of SAMPA phone -> viseme");
		return;
	}
	const cJSON *e;
	cJSON_ArrayForEach(e, ph)
	{
		char key[80];
		snprintf(key, sizeof key, "phonemes.%s", e->string);
		vm_phone p = vm_phone_find(e->string);
		if (p == VM_PHONE_UNKNOWN) {
			fail(c, "%s: not a SAMPA phone of the inventory (docs/MODEL.md)", key);
			return;
		}
		if (cJSON_IsArray(e)) {
			if (cJSON_GetArraySize(e) != 2) {
				fail(c, "%s: want a viseme or [first half, second half]", key);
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

static void parse_profiles(struct ctx *c, const cJSON *pr, struct vm_model *m)
{
	const cJSON *e;
	if (!cJSON_IsObject(pr) || cJSON_GetArraySize(pr) < 1) {
		fail(c, "profiles: want at least one voice profile");
		return;
	}
	cJSON_ArrayForEach(e, pr)
	{
		if (m->n_profiles == VM_MAX_PROFILES) {
			fail(c, "profiles: at most %d", VM_MAX_PROFILES);
			return;
		}
		if (!strcmp(e->string, "auto") || strlen(e->string) >= VM_NAME_MAX) {
			fail(c, "profiles.%s: reserved or too long a name", e->string);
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

static void parse_auto(struct ctx *c, const cJSON *a, struct vm_model *m)
{
	m->auto_window_s = number(c, a, "window_s", "auto", 0.5, 600, 10.0);
	m->auto_min_voiced_s = number(c, a, "min_voiced_s", "auto", 0.0, 600, 1.5);
	m->auto_lo_pct = 5;
	m->auto_hi_pct = 95;
	const cJSON *pct = cJSON_GetObjectItemCaseSensitive(a, "percentiles");
	if (pct) {
		const cJSON *lo = cJSON_GetArrayItem(pct, 0), *hi = cJSON_GetArrayItem(pct, 1);
		if (!cJSON_IsArray(pct) || cJSON_GetArraySize(pct) != 2 || !cJSON_IsNumber(lo) ||
		    !cJSON_IsNumber(hi) || !(0 <= lo->valuedouble && lo->valuedouble < 50) ||
		    !(50 < hi->valuedouble && hi->valuedouble <= 100)) {
			fail(c, "auto.percentiles: want [low, high], 0 <= low < 50 < high <= 100");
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
			fail(c, "auto.seed: want the name of a profile");
		else
			m->auto_seed = idx;
	}
}

static void parse_emotion(struct ctx *c, const cJSON *e, const char *name,
			  struct vm_emotion *em)
{
	char where[64];
	snprintf(where, sizeof where, "emotions.%s", name);
	copy_name(em->name, name);
	em->onset_s = number(c, e, "onset_ms", where, 0, 1000, em->onset_s * 1e3) / 1e3;
	em->offset_s = number(c, e, "offset_ms", where, 0, 1000, em->offset_s * 1e3) / 1e3;
	em->ramp_s = number(c, e, "ramp_ms", where, 1, 1000, em->ramp_s * 1e3) / 1e3;
	em->weight_scale = number(c, e, "weight_scale", where, 0, 2, em->weight_scale);
	const cJSON *inf = cJSON_GetObjectItemCaseSensitive(e, "influence");
	if (inf) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.influence", where);
		em->c[0][0] = number(c, inf, "CC", w2, 0, 3, em->c[0][0]);
		em->c[0][1] = number(c, inf, "CV", w2, 0, 3, em->c[0][1]);
		em->c[1][0] = number(c, inf, "VC", w2, 0, 3, em->c[1][0]);
		em->c[1][1] = number(c, inf, "VV", w2, 0, 3, em->c[1][1]);
		em->c_pause = number(c, inf, "pause", w2, 0, 3, em->c_pause);
	}
	const cJSON *rate = cJSON_GetObjectItemCaseSensitive(e, "rate");
	if (rate) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.rate", where);
		em->rate_ref_s = number(c, rate, "reference_ms", w2, 0, 1000,
					em->rate_ref_s * 1e3) / 1e3;
		em->rate_min = number(c, rate, "min", w2, 0.05, 1, em->rate_min);
	}
	const cJSON *del = cJSON_GetObjectItemCaseSensitive(e, "deletion");
	if (del) {
		char w2[96];
		snprintf(w2, sizeof w2, "%s.deletion", where);
		em->delete_below_s = number(c, del, "below_ms", w2, 0, 500,
					    em->delete_below_s * 1e3) / 1e3;
		const cJSON *list = cJSON_GetObjectItemCaseSensitive(del, "phonemes"), *p;
		if (list) {
			if (!cJSON_IsArray(list)) {
				fail(c, "%s.phonemes: want an array of SAMPA phones", w2);
				return;
			}
			memset(em->deletable, 0, sizeof em->deletable);
			cJSON_ArrayForEach(p, list)
			{
				vm_phone ph = cJSON_IsString(p) ? vm_phone_find(p->valuestring)
								: VM_PHONE_UNKNOWN;
				if (ph == VM_PHONE_UNKNOWN) {
					fail(c, "%s.phonemes: '%s' is not a SAMPA phone", w2,
					     cJSON_IsString(p) ? p->valuestring : "?");
					return;
				}
				em->deletable[ph] = true;
			}
		}
	}
}

static void parse_emotions(struct ctx *c, const cJSON *em, struct vm_model *m)
{
	if (!cJSON_IsObject(em)) {
		fail(c, "emotions: want an object of emotion -> parameters");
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
			fail(c, "emotions: at most %d", VM_MAX_EMOTIONS);
			return;
		}
		if (strlen(e->string) >= VM_NAME_MAX) {
			fail(c, "emotions.%s: name too long", e->string);
			return;
		}
		struct vm_emotion *x = &m->emotions[m->n_emotions++];
		*x = base;
		if (e != neutral)
			parse_emotion(c, e, e->string, x);
		copy_name(x->name, e->string);
	}
	if (m->n_emotions == 0)
		fail(c, "emotions: want at least one");
}

static void parse_defaults(struct ctx *c, const cJSON *d, struct vm_model *m)
{
	m->default_emotion = vm_model_emotion(m, "neutral");
	if (m->default_emotion < 0)
		m->default_emotion = 0;
	m->default_profile = -1;
	m->lookahead_s = number(c, d, "lookahead_ms", "defaults", 0, 2000, 120) / 1e3;
	m->fps = number(c, d, "fps", "defaults", 1, 1000, 60);
	const cJSON *e = cJSON_GetObjectItemCaseSensitive(d, "emotion");
	if (e) {
		int idx = cJSON_IsString(e) ? vm_model_emotion(m, e->valuestring) : -1;
		if (idx < 0)
			fail(c, "defaults.emotion: want the name of an emotion");
		else
			m->default_emotion = idx;
	}
	const cJSON *v = cJSON_GetObjectItemCaseSensitive(d, "voice");
	if (v && (!cJSON_IsString(v) ||
		  vm_model_profile(m, v->valuestring, &m->default_profile) < 0))
		fail(c, "defaults.voice: want \"auto\" or the name of a profile");
}

struct vm_model *vm_model_from_json(const cJSON *root, char *why, size_t why_len)
{
	struct ctx c = {.why = why, .len = why_len};
	struct vm_model *m = calloc(1, sizeof *m);
	if (!m) {
		snprintf(why, why_len, "out of memory");
		return NULL;
	}
	if (!cJSON_IsObject(root))
		fail(&c, "the model must be a JSON object");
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
		return NULL;
	}
	return m;
}

struct vm_model *vm_model_parse(const char *json, size_t len, char *why, size_t why_len)
{
	cJSON *root = vm_config_parse_json(json, len, why, why_len);
	if (!root)
		return NULL;
	const cJSON *model = cJSON_GetObjectItemCaseSensitive(root, "model");
	struct vm_model *m = vm_model_from_json(model ? model : root, why, why_len);
	cJSON_Delete(root);
	return m;
}

struct vm_model *vm_model_load(const char *path, char *why, size_t why_len)
{
	size_t len;
	char *text = vm_config_read_file(path, &len, why, why_len);
	if (!text)
		return NULL;
	char inner[200];
	struct vm_model *m = vm_model_parse(text, len, inner, sizeof inner);
	if (!m)
		snprintf(why, why_len, "%s: %s", path, inner);
	free(text);
	return m;
}

struct vm_model *vm_model_default(char *why, size_t why_len)
{
	return vm_model_parse(vm_default_model_json, strlen(vm_default_model_json), why, why_len);
}

void vm_model_free(struct vm_model *m)
{
	free(m);
}

/* ---- the daemon's own settings ---- */

#include "server.h"

void vm_server_config_init(struct vm_server_config *c)
{
	memset(c, 0, sizeof *c);
	snprintf(c->address, sizeof c->address, "127.0.0.1");
	c->port = 7681;
	c->fps = 60;
	c->lookahead_s = 0.12;
	c->max_sessions = 2000;
	c->max_clients_per_session = 8;
	c->max_message_bytes = 1 << 20;
	c->max_phonemes = 256;
	c->session_idle_timeout_s = 30;
	c->client_max_lag_s = 2;
	c->log_lines_per_s = 5;
	snprintf(c->capture.session, sizeof c->capture.session, "mic");
	c->capture.sample_rate = 16000;
	c->capture.retry_s = 2;
}

static void string_field(struct ctx *c, const cJSON *obj, const char *key, const char *where,
			 char *dst, size_t cap)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(obj, key);
	if (!j || cJSON_IsNull(j))
		return;
	if (!cJSON_IsString(j) || strlen(j->valuestring) >= cap) {
		fail(c, "%s.%s: want a string of at most %zu characters", where, key, cap - 1);
		return;
	}
	snprintf(dst, cap, "%s", j->valuestring);
}

int vm_server_config_load(const char *path, struct vm_server_config *sc, char *why,
			  size_t why_len)
{
	size_t len;
	char inner[256];
	char *text = vm_config_read_file(path, &len, why, why_len);
	if (!text)
		return -1;
	cJSON *root = vm_config_parse_json(text, len, inner, sizeof inner);
	free(text);
	if (!root) {
		snprintf(why, why_len, "%s: %s", path, inner);
		return -1;
	}
	struct ctx c = {.why = inner, .len = sizeof inner};
	if (!cJSON_IsObject(root))
		fail(&c, "want a JSON object");
	const cJSON *l = cJSON_GetObjectItemCaseSensitive(root, "listen");
	string_field(&c, l, "address", "listen", sc->address, sizeof sc->address);
	sc->port = (int)number(&c, l, "port", "listen", 0, 65535, sc->port);
	string_field(&c, root, "model", "", sc->model_path, sizeof sc->model_path);
	sc->fps = number(&c, root, "fps", "", 1, 240, sc->fps);
	sc->lookahead_s = number(&c, root, "lookahead_ms", "", 0, 2000, sc->lookahead_s * 1e3) / 1e3;
	const cJSON *lim = cJSON_GetObjectItemCaseSensitive(root, "limits");
	sc->max_sessions = (size_t)number(&c, lim, "max_sessions", "limits", 1, 1e6,
					  (double)sc->max_sessions);
	sc->max_clients_per_session = (size_t)number(&c, lim, "max_clients_per_session", "limits",
						     1, 1024, (double)sc->max_clients_per_session);
	sc->max_message_bytes = (size_t)number(&c, lim, "max_message_bytes", "limits", 1024,
					       64 << 20, (double)sc->max_message_bytes);
	sc->max_phonemes = (size_t)number(&c, lim, "max_phonemes_queued", "limits", 8, 65536,
					  (double)sc->max_phonemes);
	sc->session_idle_timeout_s = number(&c, lim, "session_idle_timeout_s", "limits", 0.1,
					    86400, sc->session_idle_timeout_s);
	sc->client_max_lag_s = number(&c, lim, "client_max_lag_s", "limits", 0.05, 3600,
				      sc->client_max_lag_s);
	const cJSON *lg = cJSON_GetObjectItemCaseSensitive(root, "log");
	sc->log_lines_per_s = (int)number(&c, lg, "lines_per_session_per_s", "log", 0, 1000,
					  sc->log_lines_per_s);
	const cJSON *cap = cJSON_GetObjectItemCaseSensitive(root, "capture");
	const cJSON *en = cJSON_GetObjectItemCaseSensitive(cap, "enabled");
	if (en && !cJSON_IsBool(en))
		fail(&c, "capture.enabled: want true or false");
	else if (en)
		sc->capture.enabled = cJSON_IsTrue(en);
	string_field(&c, cap, "device", "capture", sc->capture.device, sizeof sc->capture.device);
	string_field(&c, cap, "session", "capture", sc->capture.session,
		     sizeof sc->capture.session);
	sc->capture.sample_rate = number(&c, cap, "sample_rate", "capture", 8000, 48000,
					 sc->capture.sample_rate);
	sc->capture.retry_s = number(&c, cap, "retry_s", "capture", 0.1, 3600, sc->capture.retry_s);
	cJSON_Delete(root);
	if (c.failed) {
		snprintf(why, why_len, "%s: %s", path, inner);
		return -1;
	}
	return 0;
}
