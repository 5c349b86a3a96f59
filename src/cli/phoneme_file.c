/* visemed — phoneme files (see source.h). */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <cjson/cJSON.h>

#include "phoneme_file.h"

#define MAX_LINE 65536

enum format { JSONL, TEXTGRID };

struct vm_phoneme_file {
	FILE *f;
	enum format format;
	int line;
	char *buf; /* MAX_LINE */
	/* TextGrid: the tier to read, and where we are */
	int tier;       /* 1-based index of the tier to read */
	int cur_tier;   /* tier being read */
	long remaining; /* intervals left in the current tier */
	bool in_tier;
	const char *tier_name; /* --tier: borrowed; NULL: a phone tier by name */
};

/* ---- TextGrid tokens ----
 * Praat's text formats are one token stream; the long format only adds
 * labels ("xmin =", "intervals [3]:").  Tokens here are numbers, quoted
 * strings and <flags>; labels, brackets and '!' comments are skipped. */
enum tok { TOK_END, TOK_NUMBER, TOK_STRING, TOK_FLAG, TOK_ERROR };

static enum tok token(struct vm_phoneme_file *s, double *num, char *str, size_t cap)
{
	int c;
	for (;;) {
		c = fgetc(s->f);
		if (c == EOF)
			return TOK_END;
		if (c == '\n') {
			s->line++;
			continue;
		}
		if (c == '!') { /* comment to end of line */
			while ((c = fgetc(s->f)) != EOF && c != '\n')
				;
			if (c == '\n')
				s->line++;
			continue;
		}
		if (c == '[') { /* "item [2]:" */
			while ((c = fgetc(s->f)) != EOF && c != ']')
				if (c == '\n')
					s->line++;
			continue;
		}
		if (c == '"') {
			size_t n = 0;
			for (;;) {
				c = fgetc(s->f);
				if (c == EOF)
					return TOK_ERROR;
				if (c == '"') {
					int d = fgetc(s->f);
					if (d != '"') {
						if (d != EOF)
							ungetc(d, s->f);
						break;
					}
				}
				if (c == '\n')
					s->line++;
				if (n + 1 < cap)
					str[n++] = (char)c;
			}
			str[n] = '\0';
			return TOK_STRING;
		}
		if (c == '<') {
			size_t n = 0;
			while ((c = fgetc(s->f)) != EOF && c != '>')
				if (n + 1 < cap)
					str[n++] = (char)c;
			str[n] = '\0';
			return TOK_FLAG;
		}
		if (isdigit(c) || c == '-' || c == '+' || c == '.') {
			char b[64];
			size_t n = 0;
			b[n++] = (char)c;
			while ((c = fgetc(s->f)) != EOF &&
			       (isdigit(c) || strchr("+-.eE", c)) && n + 1 < sizeof b)
				b[n++] = (char)c;
			if (c != EOF)
				ungetc(c, s->f);
			b[n] = '\0';
			char *end;
			*num = strtod(b, &end);
			if (*end)
				return TOK_ERROR;
			return TOK_NUMBER;
		}
		/* a label word, '=' or ':': skip */
	}
}

static int expect(struct vm_phoneme_file *s, enum tok want, double *num, char *str, size_t cap)
{
	double dummy;
	char sbuf[8];
	enum tok t = token(s, num ? num : &dummy, str ? str : sbuf, str ? cap : sizeof sbuf);
	return t == want ? 0 : -1;
}

/* The phone tier: one of these names, or "<speaker> - phones" as the
 * Montreal Forced Aligner names the tiers of a multi-speaker corpus. */
static bool tier_wanted(const char *name)
{
	static const char *names[] = {"phones", "phone", "phonemes", "segments"};
	static const char suffix[] = " - phones";
	for (size_t i = 0; i < sizeof names / sizeof *names; i++)
		if (!strcasecmp(name, names[i]))
			return true;
	size_t n = strlen(name), k = sizeof suffix - 1;
	return n > k && !strcasecmp(name + n - k, suffix);
}

/* A TextGrid's count (of tiers, intervals or points) as read: a whole
 * number from 0 to MAX_COUNT, else -1 with a reason naming it.  Checked
 * before the conversion, which is undefined for doubles out of long's
 * range. */
#define MAX_COUNT 100000000
static long count_of(const struct vm_phoneme_file *s, double x, const char *what, char *why,
		     size_t why_len)
{
	if (!(x >= 0 && x <= MAX_COUNT) || x != floor(x)) {
		snprintf(why, why_len, "line %d: %s count %g is not a whole number from 0 to %d",
			 s->line, what, x, MAX_COUNT);
		return -1;
	}
	return (long)x;
}

/* Reads the header up to the first tier; returns the tier count. */
static long textgrid_header(struct vm_phoneme_file *s, char *why, size_t why_len)
{
	char str[128];
	double x;
	rewind(s->f);
	s->line = 1;
	if (expect(s, TOK_STRING, NULL, str, sizeof str) || strcmp(str, "ooTextFile") ||
	    expect(s, TOK_STRING, NULL, str, sizeof str) || strcmp(str, "TextGrid")) {
		snprintf(why, why_len, "line %d: not a Praat TextGrid text file", s->line);
		return -1;
	}
	if (expect(s, TOK_NUMBER, &x, NULL, 0) || expect(s, TOK_NUMBER, &x, NULL, 0) ||
	    expect(s, TOK_FLAG, NULL, str, sizeof str) ||
	    expect(s, TOK_NUMBER, &x, NULL, 0)) {
		snprintf(why, why_len, "line %d: malformed TextGrid header", s->line);
		return -1;
	}
	return count_of(s, x, "TextGrid tier", why, why_len);
}

/* Reads a tier's header; returns its count of items (intervals, or points
 * when *points: the caller skips those), or -1 with the reason. */
static long tier_header(struct vm_phoneme_file *s, char *name, size_t cap, bool *points, char *why,
			size_t why_len)
{
	char cls[64];
	double x, n;
	if (expect(s, TOK_STRING, NULL, cls, sizeof cls) ||
	    expect(s, TOK_STRING, NULL, name, cap) || expect(s, TOK_NUMBER, &x, NULL, 0) ||
	    expect(s, TOK_NUMBER, &x, NULL, 0) || expect(s, TOK_NUMBER, &n, NULL, 0)) {
		snprintf(why, why_len, "line %d: malformed TextGrid tier", s->line);
		return -1;
	}
	*points = strcmp(cls, "IntervalTier") != 0;
	return count_of(s, n, *points ? "TextGrid point" : "TextGrid interval", why, why_len);
}

static int skip_items(struct vm_phoneme_file *s, long n, bool points)
{
	char str[8];
	double x;
	for (long i = 0; i < n; i++) {
		if (expect(s, TOK_NUMBER, &x, NULL, 0) ||
		    (!points && expect(s, TOK_NUMBER, &x, NULL, 0)))
			return -1;
		enum tok t = token(s, &x, str, sizeof str);
		if (t != TOK_STRING)
			return -1;
	}
	return 0;
}

/* Finds the tier to read: a phone tier by name, else the last interval tier. */
static int textgrid_choose(struct vm_phoneme_file *s, char *why, size_t why_len)
{
	long tiers = textgrid_header(s, why, why_len);
	if (tiers < 0)
		return -1;
	int chosen = 0, last_interval = 0;
	char seen[256] = "";
	for (int t = 1; t <= tiers; t++) {
		char name[128];
		bool points;
		long n = tier_header(s, name, sizeof name, &points, why, why_len);
		if (n < 0)
			return -1;
		if (!points) {
			last_interval = t;
			if (!chosen && (s->tier_name ? !strcasecmp(name, s->tier_name)
						     : tier_wanted(name)))
				chosen = t;
			size_t used = strlen(seen);
			snprintf(seen + used, sizeof seen - used, "%s'%s'", used ? ", " : "", name);
		}
		if (skip_items(s, n, points) < 0) {
			snprintf(why, why_len, "line %d: malformed TextGrid interval", s->line);
			return -1;
		}
	}
	if (s->tier_name && !chosen) {
		snprintf(why, why_len, "the TextGrid has no interval tier '%s' (it has %s)",
			 s->tier_name, seen[0] ? seen : "none");
		return -1;
	}
	s->tier = chosen ? chosen : last_interval;
	if (!s->tier) {
		snprintf(why, why_len, "the TextGrid has no interval tier");
		return -1;
	}
	return 0;
}

int vm_phoneme_file_rewind(struct vm_phoneme_file *s)
{
	char why[8];
	rewind(s->f);
	s->line = 0;
	if (s->format == TEXTGRID) {
		if (textgrid_header(s, why, sizeof why) < 0)
			return -EINVAL;
		s->cur_tier = 0;
		s->remaining = 0;
		s->in_tier = false;
	}
	return 0;
}

int vm_phoneme_file_open(const char *path, struct vm_phoneme_file **out, char *why, size_t why_len)
{
	return vm_phoneme_file_open_as(path, VM_PHONEME_FILE_AUTO, NULL, out, why, why_len);
}

int vm_phoneme_file_open_as(const char *path, enum vm_phoneme_file_kind kind, const char *tier,
			    struct vm_phoneme_file **out, char *why, size_t why_len)
{
	struct vm_phoneme_file *s = calloc(1, sizeof *s);
	if (!s) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	s->buf = malloc(MAX_LINE);
	s->f = fopen(path, "rb");
	if (!s->buf || !s->f) {
		int e = s->f ? ENOMEM : errno;
		snprintf(why, why_len, "cannot open: %s", strerror(e));
		vm_phoneme_file_close(s);
		return -e;
	}
	/* TextGrids start with File type = "ooTextFile" (maybe after a BOM). */
	size_t n = fread(s->buf, 1, 256, s->f);
	s->buf[n] = '\0';
	s->format = kind == VM_PHONEME_FILE_TEXTGRID ? TEXTGRID
		    : kind == VM_PHONEME_FILE_JSONL  ? JSONL
		    : strstr(s->buf, "ooTextFile")   ? TEXTGRID
						     : JSONL;
	s->tier_name = tier;
	if (s->format == TEXTGRID && textgrid_choose(s, why, why_len) < 0) {
		vm_phoneme_file_close(s);
		return -EINVAL;
	}
	vm_phoneme_file_rewind(s);
	*out = s;
	return 0;
}

static int next_jsonl(struct vm_phoneme_file *s, struct vm_phoneme_item *it, char *why, size_t len)
{
	for (;;) {
		if (!fgets(s->buf, MAX_LINE, s->f))
			return 0;
		s->line++;
		size_t n = strlen(s->buf);
		if (n == MAX_LINE - 1 && s->buf[n - 1] != '\n') {
			snprintf(why, len, "line %d: longer than %d bytes", s->line, MAX_LINE);
			return -1;
		}
		const char *p = s->buf;
		while (isspace((unsigned char)*p))
			p++;
		if (!*p)
			continue;
		cJSON *o = cJSON_ParseWithLength(p, strlen(p));
		if (!o) {
			snprintf(why, len, "line %d: not valid JSON", s->line);
			return -1;
		}
		const cJSON *ph = cJSON_GetObjectItemCaseSensitive(o, "p");
		const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "start");
		const cJSON *en = cJSON_GetObjectItemCaseSensitive(o, "end");
		const char *bad = NULL;
		if (!cJSON_IsObject(o))
			bad = "want an object {\"p\", \"start\", \"end\"}";
		else if (!cJSON_IsString(ph))
			bad = "\"p\" must be a string (the phoneme)";
		else if (strlen(ph->valuestring) >= sizeof it->symbol)
			bad = "\"p\" is too long";
		else if (!cJSON_IsNumber(st) || !cJSON_IsNumber(en))
			bad = "\"start\" and \"end\" must be numbers (seconds)";
		if (bad) {
			snprintf(why, len, "line %d: %s", s->line, bad);
			cJSON_Delete(o);
			return -1;
		}
		snprintf(it->symbol, sizeof it->symbol, "%s", ph->valuestring);
		it->start_s = st->valuedouble;
		it->end_s = en->valuedouble;
		it->line = s->line;
		cJSON_Delete(o);
		return 1;
	}
}

static int next_textgrid(struct vm_phoneme_file *s, struct vm_phoneme_item *it, char *why, size_t len)
{
	while (!s->in_tier || s->remaining == 0) {
		if (s->in_tier && s->cur_tier == s->tier)
			return 0;
		char name[128];
		bool points;
		s->cur_tier++;
		long n = tier_header(s, name, sizeof name, &points, why, len);
		if (n < 0)
			return -1;
		s->in_tier = true;
		s->remaining = n;
		if (s->cur_tier != s->tier) {
			if (skip_items(s, n, points) < 0) {
				snprintf(why, len, "line %d: malformed TextGrid interval", s->line);
				return -1;
			}
			s->remaining = 0;
		}
	}
	double a, b;
	if (expect(s, TOK_NUMBER, &a, NULL, 0) || expect(s, TOK_NUMBER, &b, NULL, 0) ||
	    expect(s, TOK_STRING, NULL, it->symbol, sizeof it->symbol)) {
		snprintf(why, len, "line %d: malformed TextGrid interval", s->line);
		return -1;
	}
	s->remaining--;
	it->start_s = a;
	it->end_s = b;
	it->line = s->line;
	/* trim blanks around the label */
	char *p = it->symbol;
	while (isspace((unsigned char)*p))
		p++;
	memmove(it->symbol, p, strlen(p) + 1);
	size_t n = strlen(it->symbol);
	while (n && isspace((unsigned char)it->symbol[n - 1]))
		it->symbol[--n] = '\0';
	return 1;
}

int vm_phoneme_file_next(struct vm_phoneme_file *s, struct vm_phoneme_item *it, char *why, size_t why_len)
{
	int r = s->format == TEXTGRID ? next_textgrid(s, it, why, why_len)
				      : next_jsonl(s, it, why, why_len);
	return r < 0 ? -EINVAL : r;
}

void vm_phoneme_file_close(struct vm_phoneme_file *s)
{
	if (!s)
		return;
	if (s->f)
		fclose(s->f);
	free(s->buf);
	free(s);
}
