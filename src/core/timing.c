/* visemed — TTS and aligner timings as timed phonemes (see timing.h).
 *
 * A push collects its records first (the lines of JSON lines, the elements
 * of an array, the words inside a Whisper or ElevenLabs document), then
 * decodes them in two passes: the first only looks for viseme marks, so
 * that the word marks of a text that has visemes are skipped whatever their
 * order in it.
 */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <cjson/cJSON.h>

#include "g2p.h"
#include "visemed/timing.h"

/* A held mark with no next one and no audio after it. */
#define LAST_MARK_S 0.1
/* Words longer than their phones can fill end early (paper-independent: a
 * slow stressed vowel lasts some 0.25 s). */
#define MAX_PHONE_S 0.25
/* Overlaps smaller than this are rounding and are mended. */
#define MEND_S 1e-3

/* Polly's visemes (its phoneme and viseme tables for en-US) and the SAMPA
 * phone standing for each: one the model maps to the viseme of the class
 * Polly means (Polly "p" = p b m: MBP; "a" = æ aɪ aʊ ɑ: AHH; "E" = ɛ ɝ ʌ:
 * EHH; "u" = u ʊ w: UUU; "l" appears in the en-US table although the
 * viseme list omits it). */
static const struct {
	const char *viseme, *sampa;
} polly_visemes[] = {
	{"p", "p"}, {"t", "t"}, {"S", "S"}, {"T", "T"},   {"f", "f"},   {"k", "k"},
	{"i", "i:"}, {"r", "r"}, {"s", "s"}, {"u", "u:"}, {"@", "@"},   {"a", "A:"},
	{"e", "e"}, {"E", "E"}, {"o", "o"}, {"O", "O:"},  {"l", "l"},   {"sil", "_"},
};

/* Azure Speech's viseme ids (its en-US phoneme-to-viseme table, the 22
 * visemes of SAPI's set) and a SAMPA phone of each: 1 æ ə ʌ, 2 ɑ, 3 ɔ,
 * 4 eɪ ɛ ʊ, 5 ɝ, 6 i ɪ j, 7 u w, 8 oʊ, 9 aʊ, 10 ɔɪ, 11 aɪ, 12 h, 13 ɹ,
 * 14 l, 15 s z, 16 ʃ tʃ dʒ ʒ, 17 θ ð, 18 f v, 19 t d n, 20 k g ŋ,
 * 21 p b m. */
static const char *const azure_visemes[22] = {
	"_", "V", "A:", "O:", "E", "3:", "i:", "u:", "o", "aU", "OI",
	"aI", "h", "r", "l", "s", "S", "T", "f", "t", "k", "p",
};

struct held {
	bool on;
	double start_s;
	int record;
	char text[256]; /* a viseme's SAMPA, or a word */
	bool word;
};

struct vm_timing {
	struct vm_timing_config c;
	struct vm_timed_phone *ready;
	size_t n_ready, cap_ready;
	bool taken;
	double last_s;	  /* the latest mark or word start accepted */
	double last_end;  /* the end of the latest phoneme out */
	bool have_visemes;
	bool voice_set;
	struct held held;
	int fatal; /* an error of the whole call (no espeak-ng, no voice) */
	char *why;
	size_t why_len;
};

static const char *const names[VM_TIMING_COUNT] = {"items", "polly", "azure", "words"};

int vm_timing_format_from_name(const char *name, enum vm_timing_format *out)
{
	for (int i = 0; i < VM_TIMING_COUNT; i++)
		if (name && !strcasecmp(name, names[i])) {
			*out = (enum vm_timing_format)i;
			return 0;
		}
	return -EINVAL;
}

const char *vm_timing_format_name(enum vm_timing_format f)
{
	return f >= 0 && f < VM_TIMING_COUNT ? names[f] : "?";
}

void vm_timing_config_init(struct vm_timing_config *c, enum vm_timing_format f)
{
	*c = (struct vm_timing_config){.format = f, .voice = NULL};
}

int vm_timing_new(const struct vm_timing_config *c, struct vm_timing **out, char *why,
		  size_t why_len)
{
	if (!c || c->format == VM_TIMING_ITEMS || c->format < 0 || c->format >= VM_TIMING_COUNT) {
		snprintf(why, why_len, "timing: format must be polly, azure or words");
		return -EINVAL;
	}
	struct vm_timing *t = calloc(1, sizeof *t);
	if (!t) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	t->c = *c;
	t->last_end = 0.0;
	*out = t;
	return 0;
}

void vm_timing_free(struct vm_timing *t)
{
	if (!t)
		return;
	free(t->ready);
	free(t);
}

static void reject(vm_timing_error_fn err, void *arg, int record, int code, const char *fmt, ...)
	__attribute__((format(printf, 5, 6)));
static void reject(vm_timing_error_fn err, void *arg, int record, int code, const char *fmt, ...)
{
	if (!err)
		return;
	char line[320];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(line, sizeof line, fmt, ap);
	va_end(ap);
	err(record, code, line, arg);
}

/* Appends one phoneme, clipped to start after the previous one. */
static int emit(struct vm_timing *t, const char *symbol, enum vm_alphabet a, double start_s,
		double end_s, int record)
{
	if (start_s < t->last_end)
		start_s = t->last_end;
	if (!(end_s > start_s))
		return 0;
	if (t->n_ready == t->cap_ready) {
		size_t cap = t->cap_ready ? 2 * t->cap_ready : 64;
		struct vm_timed_phone *p = realloc(t->ready, cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		t->ready = p;
		t->cap_ready = cap;
	}
	struct vm_timed_phone *p = &t->ready[t->n_ready++];
	snprintf(p->symbol, sizeof p->symbol, "%s", symbol);
	p->alphabet = a;
	p->start_s = start_s;
	p->end_s = end_s;
	p->record = record;
	t->last_end = end_s;
	return 0;
}

/* Duration weights of the rules in timing.h. */
static double class_weight(enum vm_phone_class c)
{
	switch (c) {
	case VM_PC_SILENCE:
		return 0.0;
	case VM_PC_VOWEL:
		return 2.0;
	case VM_PC_DIPHTHONG:
		return 2.5;
	default:
		return 1.0;
	}
}

/* A word's phonemes by espeak-ng, spread over [start_s, end_s]. */
static int place_word(struct vm_timing *t, const char *word, double start_s, double end_s,
		      int record, vm_timing_error_fn err, void *arg)
{
	char mn[1024];
	int n = vm_g2p_espeak(word, t->c.voice, &t->voice_set, mn, sizeof mn);
	if (n == -ENOSYS || n == -ENOENT || n == -EIO) {
		snprintf(t->why, t->why_len, "%s",
			 n == -ENOSYS ? "words need espeak-ng's pronunciations: this build has "
					"no espeak-ng (apt-get install libespeak-ng-dev, rebuild)"
			 : n == -ENOENT ? "espeak-ng has no such voice for the words "
					  "(espeak-ng --voices lists them)"
					: "espeak-ng failed to initialise (is espeak-ng-data installed?)");
		t->fatal = n;
		return n;
	}
	/* the phones: pauses and language switches such as "(en)" are not */
	const char *sym[64];
	size_t len[64];
	double w[64], sum = 0.0;
	size_t k = 0;
	for (char *s = mn; *s && k < 64;) {
		while (*s == ' ')
			s++;
		size_t l = strcspn(s, " ");
		if (!l)
			break;
		char save = s[l];
		s[l] = '\0';
		enum vm_phone_class cls = VM_PC_SILENCE;
		vm_phone p = vm_phone_decode(VM_ALPHA_ESPEAK, s, &cls);
		if (p != VM_PHONE_UNKNOWN)
			cls = vm_phone_get(p)->cls;
		s[l] = save;
		if (s[0] != '_' && s[0] != '(' && class_weight(cls) > 0) {
			sym[k] = s;
			len[k] = l;
			w[k] = class_weight(cls);
			sum += w[k];
			k++;
		}
		s += l;
	}
	if (k == 0) {
		reject(err, arg, record, -EINVAL, "word '%.60s' has no pronunciation; skipped", word);
		return 0;
	}
	double dur = end_s - start_s;
	if (dur > MAX_PHONE_S * (double)k)
		dur = MAX_PHONE_S * (double)k;
	double at = start_s;
	for (size_t i = 0; i < k; i++) {
		char one[24];
		size_t l = len[i] < sizeof one - 1 ? len[i] : sizeof one - 1;
		memcpy(one, sym[i], l);
		one[l] = '\0';
		double next = i + 1 == k ? start_s + dur : at + dur * w[i] / sum;
		int e = emit(t, one, VM_ALPHA_ESPEAK, at, next, record);
		if (e < 0)
			return e;
		at = next;
	}
	return 0;
}

/* A word with its interval: checked, then placed. */
static int add_word(struct vm_timing *t, const char *word, double start_s, double end_s,
		    int record, vm_timing_error_fn err, void *arg)
{
	while (isspace((unsigned char)*word))
		word++;
	size_t n = strlen(word);
	while (n && isspace((unsigned char)word[n - 1]))
		n--;
	char w[256];
	if (n >= sizeof w)
		n = sizeof w - 1;
	memcpy(w, word, n);
	w[n] = '\0';
	if (!n) {
		reject(err, arg, record, -EINVAL, "empty word; skipped");
		return 0;
	}
	if (!isfinite(start_s) || !isfinite(end_s) || start_s < 0) {
		reject(err, arg, record, -ERANGE, "word '%.60s': start must be a time >= 0 s; skipped", w);
		return 0;
	}
	if (end_s < start_s) {
		reject(err, arg, record, -ERANGE, "word '%.60s' ends (%.3f s) before it starts (%.3f s); "
					 "skipped", w, end_s, start_s);
		return 0;
	}
	if (start_s < t->last_s - MEND_S) {
		reject(err, arg, record, -ERANGE, "word '%.60s' starts at %.3f s, before the previous one "
					 "(%.3f s): out of order; skipped", w, start_s, t->last_s);
		return 0;
	}
	t->last_s = start_s;
	return place_word(t, w, start_s, end_s, record, err, arg);
}

/* The held mark ends at end_s. */
static int release(struct vm_timing *t, double end_s, vm_timing_error_fn err, void *arg)
{
	struct held *h = &t->held;
	if (!h->on)
		return 0;
	h->on = false;
	if (!(end_s > h->start_s))
		end_s = h->start_s + LAST_MARK_S;
	if (h->word)
		return place_word(t, h->text, h->start_s, end_s, h->record, err, arg);
	return emit(t, h->text, VM_ALPHA_SAMPA, h->start_s, end_s, h->record);
}

/* A mark starting at start_s (checked for order), held until the next. */
static int add_mark(struct vm_timing *t, const char *text, bool word, double start_s, int record,
		    const char *unit, vm_timing_error_fn err, void *arg)
{
	if (!isfinite(start_s) || start_s < 0) {
		reject(err, arg, record, -ERANGE, "%s must be a time >= 0; skipped", unit);
		return 0;
	}
	if (start_s < t->last_s) {
		reject(err, arg, record, -ERANGE, "mark at %.3f s comes before the previous one (%.3f s): "
					 "marks must be in time order; skipped", start_s, t->last_s);
		return 0;
	}
	if (word) {
		const char *p = text;
		while (isspace((unsigned char)*p))
			p++;
		if (!*p) {
			reject(err, arg, record, -EINVAL, "empty word; skipped");
			return 0;
		}
	}
	int e = release(t, start_s, err, arg);
	if (e < 0)
		return e;
	t->last_s = start_s;
	t->held = (struct held){.on = true, .start_s = start_s, .record = record, .word = word};
	snprintf(t->held.text, sizeof t->held.text, "%s", text);
	return 0;
}

/* ---- the formats' records ---- */

static bool polly_is_viseme(const cJSON *o)
{
	const cJSON *type = cJSON_GetObjectItemCaseSensitive(o, "type");
	return cJSON_IsString(type) && !strcmp(type->valuestring, "viseme");
}

static int polly_record(struct vm_timing *t, const cJSON *o, int record, vm_timing_error_fn err,
			void *arg)
{
	const cJSON *type = cJSON_GetObjectItemCaseSensitive(o, "type");
	const cJSON *time = cJSON_GetObjectItemCaseSensitive(o, "time");
	const cJSON *value = cJSON_GetObjectItemCaseSensitive(o, "value");
	if (!cJSON_IsObject(o) || !cJSON_IsString(type)) {
		reject(err, arg, record, -EINVAL, "want a speech mark {\"time\", \"type\", \"value\"}; skipped");
		return 0;
	}
	const char *ty = type->valuestring;
	if (!strcmp(ty, "sentence") || !strcmp(ty, "ssml"))
		return 0;
	bool word = !strcmp(ty, "word");
	if (!word && strcmp(ty, "viseme")) {
		reject(err, arg, record, -EINVAL, "unknown speech mark type '%.40s' (want viseme or word); "
					 "skipped", ty);
		return 0;
	}
	if (word && t->have_visemes)
		return 0;
	if (!cJSON_IsNumber(time) || !cJSON_IsString(value)) {
		reject(err, arg, record, -EINVAL, "\"time\" must be a number (ms) and \"value\" a string; "
					 "skipped");
		return 0;
	}
	const char *sampa = NULL;
	if (!word) {
		for (size_t i = 0; i < sizeof polly_visemes / sizeof *polly_visemes; i++)
			if (!strcmp(polly_visemes[i].viseme, value->valuestring))
				sampa = polly_visemes[i].sampa;
		if (!sampa) {
			reject(err, arg, record, -EINVAL, "unknown Polly viseme '%.40s' (want one of p t S T f "
						 "k i r s u @ a e E o O sil); skipped",
			       value->valuestring);
			return 0;
		}
	}
	return add_mark(t, word ? value->valuestring : sampa, word, time->valuedouble / 1e3,
			record, "\"time\"", err, arg);
}

/* A TimeSpan as the .NET SDK writes it: "hh:mm:ss.fffffff"; -1 otherwise. */
static double timespan_s(const char *s)
{
	int h, m;
	double sec;
	char rest;
	if (sscanf(s, "%d:%d:%lf%c", &h, &m, &sec, &rest) != 3 || h < 0 || m < 0 || sec < 0)
		return -1;
	return h * 3600.0 + m * 60.0 + sec;
}

static bool azure_is_viseme(const cJSON *o)
{
	return cJSON_GetObjectItem(o, "VisemeId") != NULL;
}

static int azure_record(struct vm_timing *t, const cJSON *o, int record, vm_timing_error_fn err,
			void *arg)
{
	/* the SDKs spell them VisemeId (C#, C++, Python: viseme_id) or
	 * visemeId (JavaScript): matched without case */
	const cJSON *id = cJSON_GetObjectItem(o, "VisemeId");
	const cJSON *off = cJSON_GetObjectItem(o, "AudioOffset");
	const cJSON *text = cJSON_GetObjectItem(o, "Text");
	if (!cJSON_IsObject(o) || (!id && !text)) {
		reject(err, arg, record, -EINVAL, "want a viseme event {\"VisemeId\", \"AudioOffset\"} or a word "
					 "boundary {\"AudioOffset\", \"Duration\", \"Text\"}; skipped");
		return 0;
	}
	if (!cJSON_IsNumber(off)) {
		reject(err, arg, record, -EINVAL, "\"AudioOffset\" must be a number (100 ns ticks); skipped");
		return 0;
	}
	double start_s = off->valuedouble * 1e-7;
	if (id) {
		double v = cJSON_IsNumber(id) ? id->valuedouble : -1;
		if (!(v >= 0 && v <= 21 && v == floor(v))) {
			if (cJSON_IsNumber(id))
				reject(err, arg, record, -EINVAL,
				       "unknown Azure viseme id %g (want 0-21); skipped", v);
			else
				reject(err, arg, record, -EINVAL,
				       "\"VisemeId\" must be a number (0-21); skipped");
			return 0;
		}
		return add_mark(t, azure_visemes[(int)v], false, start_s, record,
				"\"AudioOffset\"", err, arg);
	}
	if (t->have_visemes)
		return 0;
	const cJSON *bt = cJSON_GetObjectItem(o, "BoundaryType");
	if (cJSON_IsString(bt) && !strstr(bt->valuestring, "Word"))
		return 0; /* punctuation, sentence */
	const cJSON *dur = cJSON_GetObjectItem(o, "Duration");
	double d = cJSON_IsNumber(dur)	 ? dur->valuedouble * 1e-7
		   : cJSON_IsString(dur) ? timespan_s(dur->valuestring)
					 : -1;
	if (!cJSON_IsString(text) || !(d >= 0)) {
		reject(err, arg, record, -EINVAL, "a word boundary wants \"Text\" (a string) and \"Duration\" "
					 "(100 ns ticks); skipped");
		return 0;
	}
	return add_word(t, text->valuestring, start_s, start_s + d, record, err, arg);
}

/* ElevenLabs: characters with their times; words are the runs between
 * white space, from their first character's start to their last's end. */
static int elevenlabs_record(struct vm_timing *t, const cJSON *o, int record,
			     vm_timing_error_fn err, void *arg)
{
	const cJSON *ch = cJSON_GetObjectItemCaseSensitive(o, "characters");
	const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "character_start_times_seconds");
	const cJSON *en = cJSON_GetObjectItemCaseSensitive(o, "character_end_times_seconds");
	int n = cJSON_GetArraySize(ch);
	if (!cJSON_IsArray(ch) || !cJSON_IsArray(st) || !cJSON_IsArray(en) ||
	    cJSON_GetArraySize(st) != n || cJSON_GetArraySize(en) != n) {
		reject(err, arg, record, -EINVAL, "an alignment wants \"characters\", "
					 "\"character_start_times_seconds\" and "
					 "\"character_end_times_seconds\" of one length; skipped");
		return 0;
	}
	char word[256];
	size_t wl = 0;
	double ws = 0, we = 0;
	bool bad = false;
	const cJSON *c = ch->child, *s = st->child, *e = en->child;
	for (int i = 0; i <= n; i++) {
		bool space = true;
		if (i < n) {
			if (!cJSON_IsString(c) || !cJSON_IsNumber(s) || !cJSON_IsNumber(e))
				bad = true;
			else
				space = !c->valuestring[0] || isspace((unsigned char)c->valuestring[0]);
		}
		if (space && wl) {
			word[wl] = '\0';
			int r = add_word(t, word, ws, we, record, err, arg);
			if (r < 0)
				return r;
			wl = 0;
		} else if (!space) {
			if (!wl)
				ws = s->valuedouble;
			we = e->valuedouble;
			size_t l = strlen(c->valuestring);
			if (wl + l < sizeof word) {
				memcpy(word + wl, c->valuestring, l);
				wl += l;
			}
		}
		if (i < n) {
			c = c->next;
			s = s->next;
			e = e->next;
		}
	}
	if (bad)
		reject(err, arg, record, -EINVAL, "some characters are not strings with number times; "
					 "they were left out");
	return 0;
}

static int words_record(struct vm_timing *t, const cJSON *o, int record, vm_timing_error_fn err,
			void *arg)
{
	if (cJSON_IsObject(o) && cJSON_GetObjectItemCaseSensitive(o, "characters"))
		return elevenlabs_record(t, o, record, err, arg);
	const cJSON *w = cJSON_GetObjectItemCaseSensitive(o, "word");
	if (!w)
		w = cJSON_GetObjectItemCaseSensitive(o, "text");
	const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "start");
	const cJSON *en = cJSON_GetObjectItemCaseSensitive(o, "end");
	if (!cJSON_IsObject(o) || !cJSON_IsString(w)) {
		reject(err, arg, record, -EINVAL, "want a word {\"word\", \"start\", \"end\"} (seconds); "
					 "skipped");
		return 0;
	}
	if (!cJSON_IsNumber(st) || !cJSON_IsNumber(en)) {
		/* WhisperX leaves out the times of words it cannot align */
		reject(err, arg, record, -EINVAL, "word '%.60s': \"start\" and \"end\" must be numbers "
					 "(seconds); skipped", w->valuestring);
		return 0;
	}
	return add_word(t, w->valuestring, st->valuedouble, en->valuedouble, record, err, arg);
}

/* ---- collecting the records of a text ---- */

struct records {
	cJSON **roots; /* owned */
	size_t n_roots, cap_roots;
	const cJSON **item;
	int *num;
	size_t n, cap;
	bool oom;
};

static void add_root(struct records *r, cJSON *root)
{
	if (r->n_roots == r->cap_roots) {
		size_t cap = r->cap_roots ? 2 * r->cap_roots : 16;
		cJSON **p = realloc(r->roots, cap * sizeof *p);
		if (!p) {
			r->oom = true;
			cJSON_Delete(root);
			return;
		}
		r->roots = p;
		r->cap_roots = cap;
	}
	r->roots[r->n_roots++] = root;
}

static void add_item(struct records *r, const cJSON *item, int num)
{
	if (r->n == r->cap) {
		size_t cap = r->cap ? 2 * r->cap : 64;
		const cJSON **p = realloc(r->item, cap * sizeof *p);
		int *q = realloc(r->num, cap * sizeof *q);
		if (p)
			r->item = p;
		if (q)
			r->num = q;
		if (!p || !q) {
			r->oom = true;
			return;
		}
		r->cap = cap;
	}
	r->item[r->n] = item;
	r->num[r->n++] = num;
}

static void free_records(struct records *r)
{
	for (size_t i = 0; i < r->n_roots; i++)
		cJSON_Delete(r->roots[i]);
	free(r->roots);
	free(r->item);
	free(r->num);
}

/* The word lists a document may hold: Whisper's segments[].words,
 * WhisperX's word_segments, "words", an ElevenLabs alignment. */
static bool unwrap(struct records *r, const cJSON *doc, int base)
{
	static const char *const lists[] = {"words", "word_segments"};
	static const char *const aligns[] = {"alignment", "normalized_alignment"};
	int k = 0;
	for (size_t i = 0; i < sizeof aligns / sizeof *aligns; i++) {
		const cJSON *a = cJSON_GetObjectItemCaseSensitive(doc, aligns[i]);
		if (cJSON_IsObject(a)) {
			add_item(r, a, base + 1);
			return true;
		}
	}
	const cJSON *segs = cJSON_GetObjectItemCaseSensitive(doc, "segments"), *s, *w;
	if (cJSON_IsArray(segs)) {
		cJSON_ArrayForEach(s, segs)
		{
			const cJSON *ws = cJSON_GetObjectItemCaseSensitive(s, "words");
			cJSON_ArrayForEach(w, ws) add_item(r, w, base + ++k);
		}
		if (k)
			return true;
	}
	for (size_t i = 0; i < sizeof lists / sizeof *lists; i++) {
		const cJSON *l = cJSON_GetObjectItemCaseSensitive(doc, lists[i]);
		if (cJSON_IsArray(l)) {
			cJSON_ArrayForEach(w, l) add_item(r, w, base + ++k);
			return true;
		}
	}
	return false;
}

static bool blank(const char *p, const char *end)
{
	for (; p < end; p++)
		if (!isspace((unsigned char)*p))
			return false;
	return true;
}

/* Returns the number of record numbers used, or -1 for a text that is no
 * JSON at all (no line of it parses). */
static int collect(struct records *r, const char *text, size_t len, int base,
		   vm_timing_error_fn err, void *arg)
{
	const char *p = text, *end = text + len;
	if (len >= 3 && !memcmp(p, "\xef\xbb\xbf", 3))
		p += 3;
	const char *parse_end = NULL;
	cJSON *doc = cJSON_ParseWithLengthOpts(p, (size_t)(end - p), &parse_end, 0);
	if (doc && parse_end && blank(parse_end, end)) {
		/* one document */
		add_root(r, doc);
		if (r->oom)
			return -1;
		if (cJSON_IsArray(doc)) {
			int k = 0;
			const cJSON *it;
			cJSON_ArrayForEach(it, doc) add_item(r, it, base + ++k);
			return k;
		}
		if (cJSON_IsObject(doc) && unwrap(r, doc, base))
			return r->n ? r->num[r->n - 1] - base : 1;
		add_item(r, doc, base + 1);
		return 1;
	}
	cJSON_Delete(doc);
	/* JSON lines */
	int line = 0, parsed = 0, bad = 0;
	while (p < end) {
		const char *nl = memchr(p, '\n', (size_t)(end - p));
		const char *e = nl ? nl : end;
		line++;
		if (!blank(p, e)) {
			cJSON *o = cJSON_ParseWithLengthOpts(p, (size_t)(e - p), &parse_end, 0);
			if (!o || !blank(parse_end, e)) {
				cJSON_Delete(o);
				bad++;
				reject(err, arg, base + line, -EINVAL, "not valid JSON; skipped");
			} else {
				add_root(r, o);
				add_item(r, o, base + line);
				parsed++;
			}
		}
		p = nl ? nl + 1 : end;
	}
	return parsed || !bad ? line : -1;
}

int vm_timing_push(struct vm_timing *t, const char *text, size_t len, vm_timing_error_fn err,
		   void *arg, char *why, size_t why_len)
{
	if (t->taken) {
		t->n_ready = 0;
		t->taken = false;
	}
	t->why = why;
	t->why_len = why_len;
	struct records r = {0};
	int used = collect(&r, text, len, 0, err, arg);
	int e = 0;
	if (r.oom) {
		snprintf(why, why_len, "out of memory");
		e = -ENOMEM;
		goto out;
	}
	if (used < 0) {
		snprintf(why, why_len, "not JSON: want %s records", vm_timing_format_name(t->c.format));
		e = -EINVAL;
		goto out;
	}
	if (r.n == 0) {
		snprintf(why, why_len, "no %s records: the text is empty",
			 vm_timing_format_name(t->c.format));
		e = -EINVAL;
		goto out;
	}
	for (size_t i = 0; i < r.n && !t->have_visemes; i++)
		t->have_visemes = t->c.format == VM_TIMING_POLLY   ? polly_is_viseme(r.item[i])
				  : t->c.format == VM_TIMING_AZURE ? azure_is_viseme(r.item[i])
								   : false;
	/* a held word mark of an earlier push gives way to visemes */
	if (t->have_visemes && t->held.on && t->held.word)
		t->held.on = false;
	for (size_t i = 0; i < r.n && e == 0; i++) {
		switch (t->c.format) {
		case VM_TIMING_POLLY:
			e = polly_record(t, r.item[i], r.num[i], err, arg);
			break;
		case VM_TIMING_AZURE:
			e = azure_record(t, r.item[i], r.num[i], err, arg);
			break;
		default:
			e = words_record(t, r.item[i], r.num[i], err, arg);
			break;
		}
	}
	if (e == -ENOMEM)
		snprintf(why, why_len, "out of memory");
out:
	free_records(&r);
	t->why = NULL;
	return e < 0 ? e : (int)t->n_ready;
}

int vm_timing_finish(struct vm_timing *t, double end_s)
{
	if (t->taken) {
		t->n_ready = 0;
		t->taken = false;
	}
	char why[8];
	t->why = why;
	t->why_len = sizeof why;
	int e = release(t, end_s, NULL, NULL);
	t->why = NULL;
	return e < 0 ? e : (int)t->n_ready;
}

size_t vm_timing_take(struct vm_timing *t, const struct vm_timed_phone **out)
{
	*out = t->ready;
	t->taken = true;
	return t->n_ready;
}

int vm_timing_detect(const char *text, size_t len, enum vm_timing_format *out)
{
	const char *p = text, *end = text + len;
	if (len >= 3 && !memcmp(p, "\xef\xbb\xbf", 3))
		p += 3;
	while (p < end && isspace((unsigned char)*p))
		p++;
	if (p == end)
		return -EINVAL;
	cJSON *doc = cJSON_ParseWithLengthOpts(p, (size_t)(end - p), NULL, 0);
	if (!doc) {
		/* a first line of JSON lines that is cut or bad: its line only */
		const char *nl = memchr(p, '\n', (size_t)(end - p));
		doc = cJSON_ParseWithLengthOpts(p, (size_t)((nl ? nl : end) - p), NULL, 0);
	}
	const cJSON *o = cJSON_IsArray(doc) ? doc->child : doc;
	int e = -EINVAL;
	if (cJSON_IsObject(o)) {
		e = 0;
		if (cJSON_GetObjectItemCaseSensitive(o, "p"))
			*out = VM_TIMING_ITEMS;
		else if (cJSON_GetObjectItem(o, "VisemeId") || cJSON_GetObjectItem(o, "AudioOffset"))
			*out = VM_TIMING_AZURE;
		else if (cJSON_GetObjectItemCaseSensitive(o, "type") &&
			 cJSON_GetObjectItemCaseSensitive(o, "time"))
			*out = VM_TIMING_POLLY;
		else if (cJSON_GetObjectItemCaseSensitive(o, "word") ||
			 cJSON_GetObjectItemCaseSensitive(o, "characters") ||
			 cJSON_GetObjectItemCaseSensitive(o, "alignment") ||
			 cJSON_GetObjectItemCaseSensitive(o, "normalized_alignment") ||
			 cJSON_GetObjectItemCaseSensitive(o, "segments") ||
			 cJSON_GetObjectItemCaseSensitive(o, "words") ||
			 cJSON_GetObjectItemCaseSensitive(o, "word_segments") ||
			 (cJSON_GetObjectItemCaseSensitive(o, "text") &&
			  cJSON_GetObjectItemCaseSensitive(o, "start")))
			*out = VM_TIMING_WORDS;
		else
			e = -EINVAL;
	}
	cJSON_Delete(doc);
	return e;
}
