/* Tests of the phoneme inventory and decoders (include/visemed/phoneme.h). */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "visemed/phoneme.h"

#define N_OF(t) (sizeof(t) / sizeof((t)[0]))

/* The phone whose canonical name is `sampa`; fails the test if none. */
static vm_phone ph(const char *sampa)
{
	vm_phone p = vm_phone_find(sampa);
	if (p == VM_PHONE_UNKNOWN)
		fail_msg("\"%s\" is not in the inventory", sampa);
	return p;
}

static const char *name_of(vm_phone p)
{
	const struct vm_phone_info *i = vm_phone_get(p);
	return i ? i->name : "(unknown)";
}

/* `symbol` in alphabet `a` decodes to the phone named `sampa`, and the
 * class reported is that phone's. */
static void expect_decode(enum vm_alphabet a, const char *symbol, const char *sampa)
{
	vm_phone want = ph(sampa);
	enum vm_phone_class c = VM_PC_COUNT;
	vm_phone got = vm_phone_decode(a, symbol, &c);
	if (got != want)
		fail_msg("%s \"%s\": got %s, want %s", vm_alphabet_name(a), symbol, name_of(got),
			 sampa);
	assert_int_equal(c, vm_phone_get(want)->cls);
	/* nearest is optional */
	assert_int_equal(vm_phone_decode(a, symbol, NULL), want);
}

static void expect_unknown(enum vm_alphabet a, const char *symbol, enum vm_phone_class nearest)
{
	enum vm_phone_class c = VM_PC_COUNT;
	vm_phone got = vm_phone_decode(a, symbol, &c);
	if (got != VM_PHONE_UNKNOWN)
		fail_msg("%s \"%s\": got %s, want unknown", vm_alphabet_name(a), symbol,
			 name_of(got));
	if (c != nearest)
		fail_msg("%s \"%s\": nearest %s, want %s", vm_alphabet_name(a), symbol,
			 vm_phone_class_name(c), vm_phone_class_name(nearest));
	assert_int_equal(vm_phone_decode(a, symbol, NULL), VM_PHONE_UNKNOWN);
}

/* Copies the next space-separated token of *s into tok (at most n bytes with
 * its NUL) and advances *s; false at the end. */
static bool next_token(const char **s, char *tok, size_t n)
{
	while (**s == ' ')
		(*s)++;
	if (!**s)
		return false;
	size_t k = 0;
	for (; **s && **s != ' '; (*s)++)
		if (k + 1 < n)
			tok[k++] = **s;
	tok[k] = '\0';
	return true;
}

/* A space-separated transcription decodes to the space-separated SAMPA
 * phones `want`. */
static void expect_word(enum vm_alphabet a, const char *transcription, const char *want)
{
	char x[64], y[64];
	const char *t = transcription, *w = want;
	size_t n = 0;
	bool more_t, more_w;
	while ((more_t = next_token(&t, x, sizeof x)) & (more_w = next_token(&w, y, sizeof y))) {
		expect_decode(a, x, y);
		n++;
	}
	if (more_t || more_w)
		fail_msg("%s \"%s\": %zu symbols, \"%s\" has a different number", vm_alphabet_name(a),
			 transcription, n, want);
	assert_true(n > 0);
}

/* ------------------------------------------------------------------------
 * Inventory
 * ------------------------------------------------------------------------ */

/* Every phone the inventory must have, with its class. */
static const struct {
	const char *name;
	enum vm_phone_class cls;
} required[] = {
	{"_", VM_PC_SILENCE},
	{"i:", VM_PC_VOWEL}, {"I", VM_PC_VOWEL}, {"e", VM_PC_VOWEL}, {"E", VM_PC_VOWEL},
	{"{", VM_PC_VOWEL}, {"a", VM_PC_VOWEL}, {"A:", VM_PC_VOWEL}, {"Q", VM_PC_VOWEL},
	{"V", VM_PC_VOWEL}, {"O:", VM_PC_VOWEL}, {"U", VM_PC_VOWEL}, {"u:", VM_PC_VOWEL},
	{"3:", VM_PC_VOWEL}, {"@", VM_PC_VOWEL}, {"i", VM_PC_VOWEL}, {"u", VM_PC_VOWEL},
	{"o", VM_PC_VOWEL}, {"o:", VM_PC_VOWEL}, {"e:", VM_PC_VOWEL}, {"E:", VM_PC_VOWEL},
	{"a:", VM_PC_VOWEL}, {"O", VM_PC_VOWEL}, {"y", VM_PC_VOWEL}, {"y:", VM_PC_VOWEL},
	{"Y", VM_PC_VOWEL}, {"2:", VM_PC_VOWEL}, {"9", VM_PC_VOWEL}, {"1", VM_PC_VOWEL},
	{"}", VM_PC_VOWEL}, {"6", VM_PC_VOWEL}, {"@`", VM_PC_VOWEL}, {"3`", VM_PC_VOWEL},
	{"eI", VM_PC_DIPHTHONG}, {"aI", VM_PC_DIPHTHONG}, {"OI", VM_PC_DIPHTHONG},
	{"@U", VM_PC_DIPHTHONG}, {"oU", VM_PC_DIPHTHONG}, {"aU", VM_PC_DIPHTHONG},
	{"I@", VM_PC_DIPHTHONG}, {"e@", VM_PC_DIPHTHONG}, {"U@", VM_PC_DIPHTHONG},
	{"p", VM_PC_PLOSIVE}, {"b", VM_PC_PLOSIVE}, {"t", VM_PC_PLOSIVE}, {"d", VM_PC_PLOSIVE},
	{"k", VM_PC_PLOSIVE}, {"g", VM_PC_PLOSIVE}, {"?", VM_PC_PLOSIVE}, {"4", VM_PC_PLOSIVE},
	{"tS", VM_PC_AFFRICATE}, {"dZ", VM_PC_AFFRICATE}, {"ts", VM_PC_AFFRICATE},
	{"dz", VM_PC_AFFRICATE}, {"pf", VM_PC_AFFRICATE},
	{"f", VM_PC_FRICATIVE}, {"v", VM_PC_FRICATIVE}, {"T", VM_PC_FRICATIVE},
	{"D", VM_PC_FRICATIVE}, {"s", VM_PC_FRICATIVE}, {"z", VM_PC_FRICATIVE},
	{"S", VM_PC_FRICATIVE}, {"Z", VM_PC_FRICATIVE}, {"h", VM_PC_FRICATIVE},
	{"x", VM_PC_FRICATIVE}, {"C", VM_PC_FRICATIVE}, {"G", VM_PC_FRICATIVE},
	{"X", VM_PC_FRICATIVE}, {"R", VM_PC_FRICATIVE},
	{"m", VM_PC_NASAL}, {"n", VM_PC_NASAL}, {"N", VM_PC_NASAL}, {"J", VM_PC_NASAL},
	{"l", VM_PC_APPROXIMANT}, {"r", VM_PC_APPROXIMANT}, {"w", VM_PC_APPROXIMANT},
	{"j", VM_PC_APPROXIMANT}, {"5", VM_PC_APPROXIMANT},
};

static void test_inventory_required(void **state)
{
	(void)state;
	for (size_t i = 0; i < N_OF(required); i++) {
		vm_phone p = ph(required[i].name);
		if (vm_phone_get(p)->cls != required[i].cls)
			fail_msg("%s: class %s, want %s", required[i].name,
				 vm_phone_class_name(vm_phone_get(p)->cls),
				 vm_phone_class_name(required[i].cls));
	}
	/* exactly these phones: the viseme tables (config/model.json) rely on it */
	assert_int_equal(vm_phone_count(), N_OF(required));
}

static void test_inventory_entries(void **state)
{
	(void)state;
	size_t n = vm_phone_count();
	assert_true(n > 0 && n <= 192); /* VM_MAX_PHONES of visemed/model.h */
	for (size_t i = 0; i < n; i++) {
		const struct vm_phone_info *a = vm_phone_get((vm_phone)i);
		assert_non_null(a);
		assert_non_null(a->name);
		assert_non_null(a->ipa);
		assert_true(a->name[0] != '\0');
		assert_true((unsigned)a->cls < VM_PC_COUNT);
		/* only "_" is silence, and only it has no IPA */
		assert_int_equal(a->cls == VM_PC_SILENCE, !strcmp(a->name, "_"));
		assert_int_equal(a->ipa[0] == '\0', a->cls == VM_PC_SILENCE);
		/* the canonical name round-trips */
		assert_int_equal(vm_phone_find(a->name), (vm_phone)i);
		for (size_t j = 0; j < i; j++) {
			const struct vm_phone_info *b = vm_phone_get((vm_phone)j);
			if (!strcmp(a->name, b->name))
				fail_msg("name \"%s\" twice (%zu, %zu)", a->name, j, i);
			if (!strcmp(a->ipa, b->ipa))
				fail_msg("IPA \"%s\" twice (%s, %s)", a->ipa, b->name, a->name);
		}
	}
	assert_null(vm_phone_get(-1));
	assert_null(vm_phone_get(VM_PHONE_UNKNOWN));
	assert_null(vm_phone_get((vm_phone)n));
	assert_null(vm_phone_get(INT16_MAX));
	assert_null(vm_phone_get(INT16_MIN));

	vm_phone sil = vm_phone_silence();
	assert_int_equal(sil, vm_phone_find("_"));
	assert_string_equal(vm_phone_get(sil)->name, "_");
	assert_int_equal(vm_phone_get(sil)->cls, VM_PC_SILENCE);

	assert_int_equal(vm_phone_find(NULL), VM_PHONE_UNKNOWN);
	assert_int_equal(vm_phone_find(""), VM_PHONE_UNKNOWN);
	assert_int_equal(vm_phone_find("@u"), VM_PHONE_UNKNOWN); /* exact, case matters */
	assert_int_equal(vm_phone_find("AH0"), VM_PHONE_UNKNOWN);
	assert_int_equal(vm_phone_find("i"), ph("i"));
	assert_true(vm_phone_find("i") != vm_phone_find("i:"));
	assert_string_equal(vm_phone_get(ph("@U"))->ipa, "əʊ");
	assert_string_equal(vm_phone_get(ph("r"))->ipa, "ɹ");
	assert_string_equal(vm_phone_get(ph("5"))->ipa, "ɫ");
}

/* Each phone's canonical name decodes to it as SAMPA and X-SAMPA, and its
 * IPA decodes to it as IPA. */
static void test_inventory_round_trip(void **state)
{
	(void)state;
	for (size_t i = 0; i < vm_phone_count(); i++) {
		const struct vm_phone_info *a = vm_phone_get((vm_phone)i);
		expect_decode(VM_ALPHA_SAMPA, a->name, a->name);
		expect_decode(VM_ALPHA_XSAMPA, a->name, a->name);
		expect_decode(VM_ALPHA_IPA, a->ipa, a->name);
	}
}

static void test_classes(void **state)
{
	(void)state;
	static const struct {
		enum vm_alphabet a;
		const char *sym;
		enum vm_phone_class cls;
	} t[] = {
		{VM_ALPHA_SAMPA, "{", VM_PC_VOWEL},       {VM_ALPHA_SAMPA, "@U", VM_PC_DIPHTHONG},
		{VM_ALPHA_SAMPA, "h", VM_PC_FRICATIVE},   {VM_ALPHA_SAMPA, "4", VM_PC_PLOSIVE},
		{VM_ALPHA_SAMPA, "?", VM_PC_PLOSIVE},     {VM_ALPHA_SAMPA, "dZ", VM_PC_AFFRICATE},
		{VM_ALPHA_SAMPA, "N", VM_PC_NASAL},       {VM_ALPHA_SAMPA, "r", VM_PC_APPROXIMANT},
		{VM_ALPHA_ARPABET, "AY1", VM_PC_DIPHTHONG}, {VM_ALPHA_ARPABET, "CH", VM_PC_AFFRICATE},
		{VM_ALPHA_ARPABET, "HH", VM_PC_FRICATIVE}, {VM_ALPHA_ARPABET, "DX", VM_PC_PLOSIVE},
		{VM_ALPHA_ARPABET, "EM", VM_PC_NASAL},   {VM_ALPHA_ARPABET, "Y", VM_PC_APPROXIMANT},
		{VM_ALPHA_IPA, "ʔ", VM_PC_PLOSIVE},       {VM_ALPHA_IPA, "ɾ", VM_PC_PLOSIVE},
		{VM_ALPHA_IPA, "ʃ", VM_PC_FRICATIVE},     {VM_ALPHA_IPA, "ɲ", VM_PC_NASAL},
		{VM_ALPHA_IPA, "ɔɪ", VM_PC_DIPHTHONG},    {VM_ALPHA_IPA, "ɚ", VM_PC_VOWEL},
		{VM_ALPHA_ESPEAK, "aI@", VM_PC_DIPHTHONG}, {VM_ALPHA_ESPEAK, "@L", VM_PC_APPROXIMANT},
		{VM_ALPHA_ESPEAK, "t#", VM_PC_PLOSIVE},  {VM_ALPHA_ESPEAK, "_:", VM_PC_SILENCE},
	};
	for (size_t i = 0; i < N_OF(t); i++) {
		enum vm_phone_class c = VM_PC_COUNT;
		vm_phone p = vm_phone_decode(t[i].a, t[i].sym, &c);
		if (p == VM_PHONE_UNKNOWN || vm_phone_get(p)->cls != t[i].cls || c != t[i].cls)
			fail_msg("%s \"%s\": %s of class %s, want class %s", vm_alphabet_name(t[i].a),
				 t[i].sym, name_of(p), vm_phone_class_name(c),
				 vm_phone_class_name(t[i].cls));
	}
	assert_true(vm_phone_class_is_vowel(VM_PC_VOWEL));
	assert_true(vm_phone_class_is_vowel(VM_PC_DIPHTHONG));
	assert_false(vm_phone_class_is_vowel(VM_PC_SILENCE));
	assert_false(vm_phone_class_is_vowel(VM_PC_APPROXIMANT));
}

/* ------------------------------------------------------------------------
 * Words across alphabets
 * ------------------------------------------------------------------------ */

/* "hello" = h @ l @U in every alphabet.  The espeak-ng form is what
 * libespeak-ng 1.51 reports in its phoneme events for "hello" in en, en-gb
 * and en-us alike: h @ l oU (followed by the pauses _: _).  espeak-ng's "oU"
 * is the GOAT phoneme of every English voice, which en-gb speaks [əʊ] and
 * en-us [oʊ]; it decodes to @U. */
static void test_hello(void **state)
{
	(void)state;
	const char *want = "h @ l @U";
	expect_word(VM_ALPHA_SAMPA, "h @ l @U", want);
	expect_word(VM_ALPHA_XSAMPA, "h @ l @U", want);
	expect_word(VM_ALPHA_ARPABET, "HH AH0 L OW1", want);
	expect_word(VM_ALPHA_ARPABET, "hh ah0 l ow1", want);
	expect_word(VM_ALPHA_ARPABET, "HH AX L OW", want);
	expect_word(VM_ALPHA_IPA, "h ə l əʊ", want);
	expect_word(VM_ALPHA_IPA, "h ə ˈl ˈəʊ", want);
	expect_word(VM_ALPHA_ESPEAK, "h @ l oU", want);
	expect_word(VM_ALPHA_ESPEAK, "h @ l 'oU _: _", "h @ l @U _ _");
	/* espeak-ng's IPA for en-us (h ə l oʊ) is the other diphthong, with the
	 * same class and the same rounded back offglide */
	expect_word(VM_ALPHA_IPA, "h ə l oʊ", "h @ l oU");
	assert_int_equal(vm_phone_get(ph("oU"))->cls, vm_phone_get(ph("@U"))->cls);
}

static void test_words(void **state)
{
	(void)state;
	static const struct {
		const char *sampa, *xsampa, *arpabet, *ipa, *espeak; /* espeak-ng en-gb events */
	} w[] = {
		/* beat */
		{"b i: t", "b i: t", "B IY1 T", "b iː t", "b i: t"},
		/* judge */
		{"dZ V dZ", "dZ V dZ", "JH AH1 JH", "dʒ ʌ dʒ", "dZ V dZ"},
		/* thing */
		{"T I N", "T I N", "TH IH1 NG", "θ ɪ ŋ", "T I N"},
		/* mouth */
		{"m aU T", "m aU T", "M AW1 TH", "m aʊ θ", "m aU T"},
		/* boy */
		{"b OI", "b OI", "B OY1", "b ɔɪ", "b OI"},
		/* church */
		{"tS 3: tS", "tS 3: tS", "CH ER1 CH", "tʃ ɜː tʃ", "tS 3: tS"},
		/* vision */
		{"v I Z @ n", "v I Z @ n", "V IH1 ZH AH0 N", "v ɪ ʒ ə n", "v I Z @ n"},
		/* yes */
		{"j E s", "j E s", "Y EH1 S", "j ɛ s", "j E s"},
		/* father */
		{"f A: D @", "f A: D @", "F AA1 DH AH0", "f ɑː ð ə", "f A: D 3"},
		/* thought */
		{"T O: t", "T O: t", "TH AO1 T", "θ ɔː t", "T O: t"},
		/* bait */
		{"b eI t", "b eI t", "B EY1 T", "b eɪ t", "b eI t"},
		/* bite */
		{"b aI t", "b aI t", "B AY1 T", "b aɪ t", "b aI t"},
		/* cat */
		{"k { t", "k { t", "K AE1 T", "k æ t", "k a t"},
		/* book */
		{"b U k", "b U k", "B UH1 K", "b ʊ k", "b U k"},
		/* food */
		{"f u: d", "f u: d", "F UW1 D", "f uː d", "f u: d"},
		/* wet */
		{"w E t", "w E t", "W EH1 T", "w ɛ t", "w E t"},
		/* zoo */
		{"z u:", "z u:", "Z UW1", "z uː", "z u:"},
		/* pen */
		{"p E n", "p E n", "P EH1 N", "p ɛ n", "p E n"},
		/* go */
		{"g @U", "g @U", "G OW1", "ɡ əʊ", "g oU"},
	};
	for (size_t i = 0; i < N_OF(w); i++) {
		expect_word(VM_ALPHA_SAMPA, w[i].sampa, w[i].sampa);
		expect_word(VM_ALPHA_XSAMPA, w[i].xsampa, w[i].sampa);
		expect_word(VM_ALPHA_ARPABET, w[i].arpabet, w[i].sampa);
		expect_word(VM_ALPHA_IPA, w[i].ipa, w[i].sampa);
		expect_word(VM_ALPHA_ESPEAK, w[i].espeak, w[i].sampa);
	}
	/* "lot": LOT is ɒ; espeak-ng says 0 in every voice (en-us speaks [ɑː]) */
	expect_word(VM_ALPHA_SAMPA, "l Q t", "l Q t");
	expect_word(VM_ALPHA_IPA, "l ɒ t", "l Q t");
	expect_word(VM_ALPHA_ESPEAK, "l 0 t", "l Q t");
	expect_word(VM_ALPHA_ARPABET, "L AA1 T", "l A: t"); /* CMUdict is American */
	/* "butter" in espeak-ng en-gb (b V t 3) and en-us (b V t# 3), CMUdict
	 * (B AH1 T ER0) and IPA en-us */
	expect_word(VM_ALPHA_ESPEAK, "b V t 3", "b V t @");
	expect_word(VM_ALPHA_ESPEAK, "b V t# 3", "b V 4 @");
	expect_word(VM_ALPHA_ARPABET, "B AH1 T ER0", "b V t @`");
	expect_word(VM_ALPHA_ARPABET, "B AH1 DX AXR", "b V 4 @`");
	expect_word(VM_ALPHA_IPA, "b ʌ ɾ ɚ", "b V 4 @`");
	/* "bird" with and without r-colouring */
	expect_word(VM_ALPHA_ARPABET, "B ER1 D", "b 3: d");
	expect_word(VM_ALPHA_IPA, "b ɝ d", "b 3` d");
	expect_word(VM_ALPHA_XSAMPA, "b 3` d", "b 3` d");
	expect_word(VM_ALPHA_XSAMPA, "b r\\ I N", "b r I N"); /* bring */
	/* "near square cure" as diphthongs */
	expect_word(VM_ALPHA_SAMPA, "n I@ s k w e@ k j U@", "n I@ s k w e@ k j U@");
	expect_word(VM_ALPHA_IPA, "n ɪə s k w eə k j ʊə", "n I@ s k w e@ k j U@");
	expect_word(VM_ALPHA_ESPEAK, "n i@3 s k w e@ k j U@", "n I@ s k w e@ k j U@");
	/* "fire", "hour": triphthongs are their diphthong; espeak-ng en-gb
	 * says f aI@ and aU 3, en-us f aI3 */
	expect_word(VM_ALPHA_ESPEAK, "f aI@", "f aI");
	expect_word(VM_ALPHA_ESPEAK, "f aI3", "f aI");
	expect_word(VM_ALPHA_ESPEAK, "aU 3", "aU @");
	expect_word(VM_ALPHA_ESPEAK, "aU@", "aU");
	expect_word(VM_ALPHA_IPA, "f aɪə aʊə aɪɚ", "f aI aU aI");
	expect_word(VM_ALPHA_SAMPA, "f aI@", "f aI");
	/* "little", "button": syllabic consonants (espeak-ng en-gb l I t @L,
	 * en-us l I t# @L and b V ? n-) */
	expect_word(VM_ALPHA_ESPEAK, "l I t @L", "l I t l");
	expect_word(VM_ALPHA_ESPEAK, "l I t# @L", "l I 4 l");
	expect_word(VM_ALPHA_ESPEAK, "b V ? n-", "b V ? n");
	expect_word(VM_ALPHA_ARPABET, "L IH1 T EL", "l I t l");
	expect_word(VM_ALPHA_ARPABET, "B AH1 Q EN", "b V ? n");
	expect_word(VM_ALPHA_IPA, "b ʌ ʔ n̩", "b V ? n");
	expect_word(VM_ALPHA_IPA, "l ɪ t əl", "l I t l");
	expect_word(VM_ALPHA_SAMPA, "b V t n=", "b V t n");
	/* "which" with a voiceless w */
	expect_word(VM_ALPHA_ARPABET, "WH IH1 CH", "w I tS");
	expect_word(VM_ALPHA_IPA, "ʍ ɪ tʃ", "w I tS");
	expect_word(VM_ALPHA_ESPEAK, "w# I tS", "w I tS"); /* en-gb-scotland */
	/* German "Pfennig", "Zug", "ich", "Buch" */
	expect_word(VM_ALPHA_SAMPA, "pf E n I C", "pf E n I C");
	expect_word(VM_ALPHA_IPA, "p͡f ɛ n ɪ ç", "pf E n I C");
	expect_word(VM_ALPHA_IPA, "t͡s uː k", "ts u: k");
	expect_word(VM_ALPHA_XSAMPA, "b u: x", "b u: x");
	/* French "rue", "peu", "peur" */
	expect_word(VM_ALPHA_IPA, "ʁ y", "R y");
	expect_word(VM_ALPHA_XSAMPA, "p 2", "p 2:");
	expect_word(VM_ALPHA_IPA, "p ø", "p 2:");
	expect_word(VM_ALPHA_IPA, "p œ ʁ", "p 9 R");
}

/* ------------------------------------------------------------------------
 * Per-alphabet details
 * ------------------------------------------------------------------------ */

static void test_arpabet(void **state)
{
	(void)state;
	static const struct {
		const char *sym, *sampa;
	} t[] = {
		{"AA1", "A:"}, {"AE1", "{"},  {"AH0", "@"},  {"AH1", "V"},   {"AH2", "V"},
		{"AH", "V"},   {"AO1", "O:"}, {"AW1", "aU"}, {"AY1", "aI"},  {"B", "b"},
		{"CH", "tS"},  {"D", "d"},    {"DH", "D"},   {"EH1", "E"},   {"ER0", "@`"},
		{"ER1", "3:"}, {"ER", "3:"},  {"EY1", "eI"}, {"F", "f"},     {"G", "g"},
		{"HH", "h"},   {"IH1", "I"},  {"IY1", "i:"}, {"IY", "i:"},   {"IY0", "i"},
		{"JH", "dZ"},  {"K", "k"},    {"L", "l"},    {"M", "m"},     {"N", "n"},
		{"NG", "N"},   {"OW0", "@U"}, {"OW1", "@U"}, {"OW2", "@U"},  {"OY1", "OI"},
		{"P", "p"},    {"R", "r"},    {"S", "s"},    {"SH", "S"},    {"T", "t"},
		{"TH", "T"},   {"UH1", "U"},  {"UW1", "u:"}, {"UW0", "u"},   {"V", "v"},
		{"W", "w"},    {"Y", "j"},    {"Z", "z"},    {"ZH", "Z"},    {"AX", "@"},
		{"AX0", "@"},  {"AXR", "@`"}, {"IX", "I"},   {"UX", "u:"},   {"DX", "4"},
		{"EL", "l"},   {"EM", "m"},   {"EN", "n"},   {"NX", "n"},    {"Q", "?"},
		{"WH", "w"},   {"aa1", "A:"}, {"Ah0", "@"},  {"oW1", "@U"},  {"zh", "Z"},
		{" OW1 ", "@U"}, {"ENG", "N"}, {"TCL", "t"}, {"HV", "h"},
	};
	for (size_t i = 0; i < N_OF(t); i++)
		expect_decode(VM_ALPHA_ARPABET, t[i].sym, t[i].sampa);
	/* only 0, 1, 2 are stress digits */
	expect_unknown(VM_ALPHA_ARPABET, "AH3", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_ARPABET, "AH12", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_ARPABET, "1", VM_PC_SILENCE);
}

static void test_sampa_xsampa(void **state)
{
	(void)state;
	static const struct {
		enum vm_alphabet a;
		const char *sym, *sampa;
	} t[] = {
		/* stress and syllable marks */
		{VM_ALPHA_SAMPA, "'aI", "aI"},
		{VM_ALPHA_SAMPA, "\"aI", "aI"},
		{VM_ALPHA_SAMPA, "%aI", "aI"},
		{VM_ALPHA_SAMPA, ",aI", "aI"},
		{VM_ALPHA_XSAMPA, "\"{", "{"},
		{VM_ALPHA_XSAMPA, "%@U", "@U"},
		{VM_ALPHA_SAMPA, "l=", "l"},
		{VM_ALPHA_XSAMPA, "n=", "n"},
		{VM_ALPHA_XSAMPA, "n_=", "n"},
		/* length */
		{VM_ALPHA_SAMPA, "A", "A:"},
		{VM_ALPHA_SAMPA, "3", "3:"},
		{VM_ALPHA_XSAMPA, "I:", "I"},
		{VM_ALPHA_XSAMPA, "Q:", "Q"},
		{VM_ALPHA_XSAMPA, "y:", "y:"},
		{VM_ALPHA_XSAMPA, "2", "2:"},
		{VM_ALPHA_XSAMPA, "9:", "9"},
		/* X-SAMPA symbols */
		{VM_ALPHA_XSAMPA, "r\\", "r"},
		{VM_ALPHA_XSAMPA, "r", "r"},
		{VM_ALPHA_XSAMPA, "R", "R"},
		{VM_ALPHA_XSAMPA, "R\\", "R"},
		{VM_ALPHA_XSAMPA, "?", "?"},
		{VM_ALPHA_XSAMPA, "@`", "@`"},
		{VM_ALPHA_XSAMPA, "3`", "3`"},
		{VM_ALPHA_XSAMPA, "{", "{"},
		{VM_ALPHA_XSAMPA, "6", "6"},
		{VM_ALPHA_XSAMPA, "4", "4"},
		{VM_ALPHA_XSAMPA, "5", "5"},
		{VM_ALPHA_XSAMPA, "1", "1"},
		{VM_ALPHA_XSAMPA, "}", "}"},
		{VM_ALPHA_XSAMPA, "W", "w"},
		{VM_ALPHA_XSAMPA, "h\\", "h"},
		{VM_ALPHA_XSAMPA, "F", "m"},
		/* ties and diacritics */
		{VM_ALPHA_XSAMPA, "t_S", "tS"},
		{VM_ALPHA_XSAMPA, "d_Z", "dZ"},
		{VM_ALPHA_XSAMPA, "t_h", "t"},
		{VM_ALPHA_XSAMPA, "t_d", "t"},
		{VM_ALPHA_XSAMPA, "e_o", "e"},
		{VM_ALPHA_XSAMPA, "@_^", "@"},
		{VM_ALPHA_XSAMPA, "A~", "A:"},
		{VM_ALPHA_XSAMPA, "O~", "O"},
		{VM_ALPHA_XSAMPA, "t`", "t"},
		{VM_ALPHA_XSAMPA, "s`", "S"},
		/* case matters */
		{VM_ALPHA_SAMPA, "e", "e"},
		{VM_ALPHA_SAMPA, "E", "E"},
		{VM_ALPHA_SAMPA, "s", "s"},
		{VM_ALPHA_SAMPA, "S", "S"},
		{VM_ALPHA_SAMPA, "n", "n"},
		{VM_ALPHA_SAMPA, "N", "N"},
	};
	for (size_t i = 0; i < N_OF(t); i++)
		expect_decode(t[i].a, t[i].sym, t[i].sampa);
}

static void test_ipa(void **state)
{
	(void)state;
	static const struct {
		const char *sym, *sampa;
	} t[] = {
		/* stress ignored, length kept */
		{"ˈaɪ", "aI"}, {"ˌaɪ", "aI"}, {"ˈiː", "i:"}, {"i:", "i:"}, {"iˑ", "i"},
		{"i", "i"}, {"ɪ", "I"}, {"ɑ", "A:"}, {"ɑː", "A:"}, {"ɒ", "Q"}, {"ɒː", "Q"},
		{"ʌ", "V"}, {"ɔ", "O"}, {"ɔː", "O:"}, {"ʊ", "U"}, {"u", "u"}, {"uː", "u:"},
		{"ɜ", "3:"}, {"ɜː", "3:"}, {"ə", "@"}, {"ɚ", "@`"}, {"ɝ", "3`"}, {"ə˞", "@`"},
		{"ɜ˞", "3`"}, {"o", "o"}, {"oː", "o:"}, {"e", "e"}, {"eː", "e:"}, {"ɛ", "E"},
		{"ɛː", "E:"}, {"æ", "{"}, {"a", "a"}, {"aː", "a:"}, {"y", "y"}, {"yː", "y:"},
		{"ʏ", "Y"}, {"ø", "2:"}, {"øː", "2:"}, {"œ", "9"}, {"ɨ", "1"}, {"ʉ", "}"},
		{"ɐ", "6"},
		/* diphthongs, with tie bars and non-syllabic marks */
		{"eɪ", "eI"}, {"aɪ", "aI"}, {"ɔɪ", "OI"}, {"əʊ", "@U"}, {"oʊ", "oU"},
		{"aʊ", "aU"}, {"ɪə", "I@"}, {"eə", "e@"}, {"ʊə", "U@"}, {"a͡ɪ", "aI"},
		{"aɪ̯", "aI"}, {"e͡ɪ", "eI"}, {"ɔ͜ɪ", "OI"}, {"ʊ̯ə", "U@"}, {"ˈe͡ɪ", "eI"},
		/* consonants */
		{"p", "p"}, {"b", "b"}, {"t", "t"}, {"d", "d"}, {"k", "k"}, {"ɡ", "g"},
		{"g", "g"}, {"ʔ", "?"}, {"ɾ", "4"}, {"f", "f"}, {"v", "v"}, {"θ", "T"},
		{"ð", "D"}, {"s", "s"}, {"z", "z"}, {"ʃ", "S"}, {"ʒ", "Z"}, {"h", "h"},
		{"x", "x"}, {"ç", "C"}, {"ɣ", "G"}, {"χ", "X"}, {"ʁ", "R"}, {"tʃ", "tS"},
		{"dʒ", "dZ"}, {"t͡ʃ", "tS"}, {"d͡ʒ", "dZ"}, {"ʧ", "tS"}, {"ʤ", "dZ"},
		{"ts", "ts"}, {"pf", "pf"}, {"m", "m"}, {"n", "n"}, {"ŋ", "N"}, {"ɲ", "J"},
		{"l", "l"}, {"ɫ", "5"}, {"ɹ", "r"}, {"r", "r"}, {"w", "w"}, {"j", "j"},
		{"ʍ", "w"},
		/* syllabic, aspirated, dental, nasalised */
		{"n̩", "n"}, {"l̩", "l"}, {"m̩", "m"}, {"tʰ", "t"}, {"t̪", "t"}, {"ɑ̃", "A:"},
		{"kʷ", "k"},
	};
	for (size_t i = 0; i < N_OF(t); i++)
		expect_decode(VM_ALPHA_IPA, t[i].sym, t[i].sampa);
}

static void test_espeak(void **state)
{
	(void)state;
	/* decisions documented in src/phoneme.c */
	static const struct {
		const char *sym, *sampa;
	} t[] = {
		{"0", "Q"},      {"oU", "@U"},   {"3", "@"},     {"3:", "3:"},   {"a", "{"},
		{"aa", "{"},     {"a#", "6"},    {"A:", "A:"},   {"A@", "A:"},   {"O@", "O:"},
		{"o@", "O:"},    {"O:", "O:"},   {"O", "O"},     {"O2", "O"},    {"i@", "I@"},
		{"i@3", "I@"},   {"e@", "e@"},   {"U@", "U@"},   {"aI@", "aI"},  {"aI3", "aI"},
		{"aU@", "aU"},   {"@L", "l"},    {"@-", "@"},    {"@2", "@"},    {"@5", "@"},
		{"I2", "I"},     {"I#", "I"},    {"i", "i"},     {"i:", "i:"},   {"t#", "4"},
		{"t2", "t"},     {"d#", "d"},    {"z/", "z"},    {"n-", "n"},    {"m-", "m"},
		{"l/", "l"},     {"l/2", "5"},   {"r-", "r"},    {"r", "r"},     {"R", "r"},
		{";", "j"},      {"w#", "w"},    {"Q", "G"},     {"J", "g"},     {"n^", "J"},
		{"x", "x"},      {"C", "C"},     {"?", "?"},
		/* stress marks */
		{"'aI", "aI"},   {",I2", "I"},   {"%@", "@"},    {"''oU", "@U"}, {"'!a", "{"},
		{"=n", "n"},
		/* pauses */
		{"_", "_"},      {"_:", "_"},    {"_!", "_"},    {"_^_", "_"},   {"||", "_"},
		{"_|", "_"},     {"_::", "_"},   {"_;_", "_"},   {"'", "_"},     {"%%", "_"},
		{"'!", "_"},
		/* mnemonics of other languages' tables, via SAMPA */
		{"y", "y"},      {"y:", "y:"},   {"Y", "Y"},     {"2:", "2:"},   {"9", "9"},
		{"pf", "pf"},    {"e2", "e"},
	};
	for (size_t i = 0; i < N_OF(t); i++)
		expect_decode(VM_ALPHA_ESPEAK, t[i].sym, t[i].sampa);
}

/* ------------------------------------------------------------------------
 * Mnemonics reported by the real libespeak-ng
 *
 * Collected from libespeak-ng 1.51 (Debian espeak-ng 1.51): a program
 * initialised with espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL,
 * espeakINITIALIZE_PHONEME_EVENTS) and a synth callback recorded the
 * distinct id.string of every espeakEVENT_PHONEME event while synthesising
 * 30 lines of varied English (pangrams, minimal pairs over all lexical sets,
 * r-coloured vowels and triphthongs, syllabic consonants, numbers, dates,
 * money, e-mail addresses, contractions, loanwords such as genre, croissant,
 * Zürich, Dvořák, Loch, Bach) with the voices en, en-gb and en-us, then
 * en-gb-scotland, en-gb-x-rp, en-gb-x-gbclan, en-gb-x-gbcwmd, en-029 and
 * en-us-nyc.  The events carry no stress marks.  en and en-gb gave the same
 * set.  The IPA list is the same text with espeakINITIALIZE_PHONEME_IPA.
 * ------------------------------------------------------------------------ */

static const char *const espeak_en_gb[] = {
	"0",  "3",  "3:", ";",   "@",   "@-", "@L",  "A:", "A@",  "A~", "D",  "E",  "I",
	"I2", "N",  "O",  "O:",  "O@",  "OI", "S",   "T",  "U",   "U@", "V",  "Z",  "_",
	"_!", "_:", "a",  "a#",  "aI",  "aI@", "aU", "aa", "b",   "d",  "dZ", "e@", "eI",
	"f",  "g",  "h",  "i",   "i:",  "i@", "i@3", "j",  "k",   "l",  "m",  "n",  "n-",
	"o@", "oU", "p",  "r",   "r-",  "s",  "t",   "tS", "u:",  "v",  "w",  "x",  "z",
};

static const char *const espeak_en_us[] = {
	"0",  "3",  "3:",  ";",  "?",  "@",   "@-", "@2",  "@L", "A:", "A@", "A~", "D",
	"E",  "I",  "I#",  "I2", "N",  "O2",  "O:", "O@",  "OI", "S",  "T",  "U",  "U@",
	"V",  "Z",  "_",   "_!", "_:", "a",   "a#", "aI",  "aI3", "aI@", "aU", "aa", "b",
	"d",  "dZ", "e@",  "eI", "f",  "g",   "h",  "i",   "i:", "i@", "i@3", "j", "k",
	"l",  "m",  "n",   "n-", "o@", "oU",  "p",  "r",   "r-", "s",  "t",  "t#", "t2",
	"tS", "u:", "v",   "w",  "x",  "z",
};

/* reported by the other English voices only */
static const char *const espeak_en_variants[] = {"@5", "IR", "VR", "_|", "aI2", "t[", "w#"};

/* IPA of the same events (all the voices above) */
static const char *const espeak_ipa[] = {
	"",    "a:",  "a",   "aa",  "aɪ",  "aɪə", "aɪɚ", "aʊ",  "aː",  "b",   "d",   "dʒ",
	"e",   "ei",  "eə",  "eɪ",  "eː",  "f",   "h",   "i",   "iə",  "iː",  "j",   "k",
	"l",   "m",   "n",   "n̩",   "o",   "oə",  "oɪ",  "oʊ",  "oː",  "oːɹ", "p",   "r",
	"s",   "t",   "tʃ",  "t̪",   "uː",  "v",   "w",   "x",   "z",   "æ",   "æʊ",  "ð",
	"ŋ",   "ɐ",   "ɑə",  "ɑː",  "ɑːɹ", "ɑ̃",   "ɒ",   "ɔ",   "ɔə",  "ɔɪ",  "ɔː",  "ɔːɹ",
	"ə",   "əl",  "əu",  "əɪ",  "əɹ",  "əʊ",  "ɚ",   "ɛ",   "ɛə",  "ɛɹ",  "ɜ",   "ɜː",
	"ɡ",   "ɪ",   "ɪɹ",  "ɹ",   "ɾ",   "ʃ",   "ʉ",   "ʉɹ",  "ʉː",  "ʊ",   "ʊə",  "ʊɹ",
	"ʌ",   "ʌɹ",  "ʌʉ",  "ʌʊ",  "ʍ",   "ʒ",   "ʔ",   "ʲ",   "θ",   "ᵻ",
};

/* Every non-virtual mnemonic of espeak-ng 1.51's English phoneme tables (en,
 * en-us, en-n, en-rp, en-sc, en-us-nyc, en-wi, en-wm) and of the tables they
 * inherit (base, base1, consonants), as listed in its compiled phontab. */
static const char *const espeak_tables[] = {
	"#X1", "%",   "%%",  "'",   "'!",   "''",  "*",   "**",  ",",   ",,",  "0",   "0#",
	"02",  "1",   "3",   "3:",  ";",    "=",   "?",   "@",   "@#",  "@-",  "@2",  "@5",
	"@L",  "A#",  "A:",  "A@",  "A~",   "B",   "C",   "D",   "E",   "E#",  "E2",  "I",
	"I#",  "I2",  "I2#", "IR",  "J",    "J^",  "L",   "L/",  "N",   "N-",  "O",   "O2",
	"O:",  "O@",  "OI",  "O~",  "Q",    "Q\"", "Q^",  "R",   "R2",  "R3",  "S",   "S;",
	"T",   "U",   "U@",  "V",   "VR",   "X",   "Z",   "Z;",  "_",   "_!",  "_:",  "_::",
	"_;_", "_X1", "_^_", "_|",  "a",    "a#",  "a#2", "a/",  "a2",  "aI",  "aI2", "aI3",
	"aI@", "aU",  "aU@", "aa",  "b",    "c",   "c2",  "d",   "d#",  "dZ",  "dZ;", "d[",
	"dz",  "e",   "e#",  "e:",  "e@",   "eI",  "f",   "g",   "h",   "i",   "i:",  "i@",
	"i@3", "j",   "k",   "k#",  "k-",   "kh",  "l",   "l#",  "l-",  "l.",  "l/",  "l/2",
	"l/3", "l^",  "m",   "m-",  "n",    "n-",  "n.",  "n^",  "o",   "o:",  "o@",  "oU",
	"oU#", "p",   "p-",  "ph",  "q",    "r",   "r\"", "r-",  "r.",  "r/",  "s",   "s.",
	"s2",  "s;",  "t",   "t#",  "t-",   "t2",  "tS",  "tS;", "t[",  "ts",  "u",   "u:",
	"v",   "v#",  "w",   "w#",  "x",    "z",   "z#",  "z.",  "z/2", "z;",  "||",
};

static void expect_known(enum vm_alphabet a, const char *const *list, size_t n, size_t *sil)
{
	for (size_t i = 0; i < n; i++) {
		enum vm_phone_class c = VM_PC_COUNT;
		vm_phone p = vm_phone_decode(a, list[i], &c);
		if (p == VM_PHONE_UNKNOWN)
			fail_msg("%s \"%s\" does not decode", vm_alphabet_name(a), list[i]);
		assert_int_equal(c, vm_phone_get(p)->cls);
		if (p == vm_phone_silence())
			(*sil)++;
	}
}

static void test_espeak_reported(void **state)
{
	(void)state;
	size_t sil = 0;
	expect_known(VM_ALPHA_ESPEAK, espeak_en_gb, N_OF(espeak_en_gb), &sil);
	assert_int_equal(sil, 3); /* _ _! _: */
	sil = 0;
	expect_known(VM_ALPHA_ESPEAK, espeak_en_us, N_OF(espeak_en_us), &sil);
	assert_int_equal(sil, 3);
	sil = 0;
	expect_known(VM_ALPHA_ESPEAK, espeak_en_variants, N_OF(espeak_en_variants), &sil);
	assert_int_equal(sil, 1); /* _| */
	sil = 0;
	expect_known(VM_ALPHA_IPA, espeak_ipa, N_OF(espeak_ipa), &sil);
	assert_int_equal(sil, 1); /* "" */
	sil = 0;
	expect_known(VM_ALPHA_ESPEAK, espeak_tables, N_OF(espeak_tables), &sil);
	/* 9 pauses (_ _! _: _:: _;_ _X1 _^_ _| ||), 8 stress marks
	 * (% %% ' '! '' , ,, =), the capital-letter click #X1 and the tone 1 */
	assert_int_equal(sil, 19);

	/* the IPA of an espeak-ng event and its mnemonic agree where the voice
	 * is en-gb */
	static const char *const pairs[][2] = {
		{"oU", "əʊ"}, {"0", "ɒ"},  {"3", "ə"},   {"A@", "ɑː"}, {"O@", "ɔː"}, {"i@", "iə"},
		{"aI@", "aɪə"}, {"@L", "əl"}, {"n-", "n̩"}, {"a#", "ɐ"},  {"3:", "ɜː"}, {"U@", "ʊə"},
	};
	for (size_t i = 0; i < N_OF(pairs); i++) {
		vm_phone m = vm_phone_decode(VM_ALPHA_ESPEAK, pairs[i][0], NULL);
		vm_phone p = vm_phone_decode(VM_ALPHA_IPA, pairs[i][1], NULL);
		if (m != p || m == VM_PHONE_UNKNOWN)
			fail_msg("espeak \"%s\" = %s but IPA \"%s\" = %s", pairs[i][0], name_of(m),
				 pairs[i][1], name_of(p));
	}
}

/* ------------------------------------------------------------------------
 * Silence, unknowns, robustness
 * ------------------------------------------------------------------------ */

static void test_silence(void **state)
{
	(void)state;
	static const char *const labels[] = {
		"",    "sil",  "SIL", "Sil", "sp",   "SP",    "spn",  "SPN", "pau", "PAU",
		"_",   "#",    "<p:>", "<P:>", " sil ", "\tsp\n", "   ", "h#", "<sil>", "silence",
	};
	for (int a = 0; a < VM_ALPHA_COUNT; a++)
		for (size_t i = 0; i < N_OF(labels); i++)
			expect_decode((enum vm_alphabet)a, labels[i], "_");
	expect_decode(VM_ALPHA_IPA, "|", "_");
	expect_decode(VM_ALPHA_IPA, "‖", "_");
	expect_decode(VM_ALPHA_IPA, "ˈ", "_");
	expect_decode(VM_ALPHA_SAMPA, "\"", "_");
	expect_decode(VM_ALPHA_ESPEAK, "_:_:", "_");
}

static void test_unknown(void **state)
{
	(void)state;
	expect_unknown(VM_ALPHA_SAMPA, "aeo", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_SAMPA, "@@", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_SAMPA, "mnm", VM_PC_NASAL);
	expect_unknown(VM_ALPHA_SAMPA, "ptk", VM_PC_PLOSIVE);
	expect_unknown(VM_ALPHA_SAMPA, "tsS", VM_PC_AFFRICATE);
	expect_unknown(VM_ALPHA_SAMPA, "fsh", VM_PC_FRICATIVE);
	expect_unknown(VM_ALPHA_SAMPA, "lrw", VM_PC_APPROXIMANT);
	expect_unknown(VM_ALPHA_SAMPA, "!!", VM_PC_SILENCE);
	expect_unknown(VM_ALPHA_XSAMPA, "tsx", VM_PC_AFFRICATE);
	expect_decode(VM_ALPHA_XSAMPA, "k_x_x", "k"); /* diacritics dropped */
	expect_unknown(VM_ALPHA_ARPABET, "AHX", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_ARPABET, "MM", VM_PC_NASAL);
	expect_unknown(VM_ALPHA_ARPABET, "ZZ1", VM_PC_FRICATIVE);
	expect_unknown(VM_ALPHA_ARPABET, "YW", VM_PC_APPROXIMANT);
	expect_unknown(VM_ALPHA_ARPABET, "BK", VM_PC_PLOSIVE);
	expect_unknown(VM_ALPHA_ARPABET, "HH AH0", VM_PC_VOWEL); /* one symbol a call */
	expect_unknown(VM_ALPHA_IPA, "ɯɯ", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_IPA, "ŋŋ", VM_PC_NASAL);
	expect_unknown(VM_ALPHA_IPA, "ʃʒ", VM_PC_FRICATIVE);
	expect_unknown(VM_ALPHA_IPA, "ʔʔ", VM_PC_PLOSIVE);
	expect_unknown(VM_ALPHA_IPA, "ʧʧ", VM_PC_AFFRICATE);
	expect_unknown(VM_ALPHA_IPA, "ɫɫ", VM_PC_APPROXIMANT);
	expect_unknown(VM_ALPHA_IPA, "ʘ", VM_PC_SILENCE); /* a click */
	expect_unknown(VM_ALPHA_IPA, "ãã", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_ESPEAK, "#a", VM_PC_VOWEL);
	expect_unknown(VM_ALPHA_ESPEAK, ":", VM_PC_SILENCE);
	expect_unknown(VM_ALPHA_ESPEAK, "ZZ", VM_PC_FRICATIVE);
	expect_unknown(VM_ALPHA_ESPEAK, "ui@", VM_PC_VOWEL);
	expect_decode(VM_ALPHA_ESPEAK, "00", "Q"); /* variant suffix dropped */
	/* an alphabet out of range: unknown, guessed all the same */
	expect_unknown((enum vm_alphabet)VM_ALPHA_COUNT, "mm", VM_PC_NASAL);
	expect_unknown((enum vm_alphabet)-1, "aa", VM_PC_VOWEL);
	/* NULL */
	for (int a = 0; a < VM_ALPHA_COUNT; a++) {
		enum vm_phone_class c = VM_PC_VOWEL;
		assert_int_equal(vm_phone_decode((enum vm_alphabet)a, NULL, &c), VM_PHONE_UNKNOWN);
		assert_int_equal(c, VM_PC_SILENCE);
		assert_int_equal(vm_phone_decode((enum vm_alphabet)a, NULL, NULL), VM_PHONE_UNKNOWN);
	}
}

/* Decodes s in every alphabet: the result is a phone or unknown, the class
 * a class. */
static void decode_any(const char *s)
{
	for (int a = 0; a < VM_ALPHA_COUNT; a++) {
		enum vm_phone_class c = VM_PC_COUNT;
		vm_phone p = vm_phone_decode((enum vm_alphabet)a, s, &c);
		assert_true(p == VM_PHONE_UNKNOWN || vm_phone_get(p) != NULL);
		assert_true((unsigned)c < VM_PC_COUNT);
		vm_phone_decode((enum vm_alphabet)a, s, NULL);
	}
}

static void test_garbage(void **state)
{
	(void)state;
	/* invalid and truncated UTF-8 */
	static const char *const bad[] = {
		"\xff",         "\xfe\xfe",     "\xc3",          "\xc3(",       "\xe2\x82",
		"\xed\xa0\x80", "\xf4\x90\x80\x80", "\xc0\xaf",  "a\xff\x62",      "\xcb",
		"\xcb\x90",     "\xcc",         "\xcd",          "\xcc\x80\xcc", "\xc9\x99\xcb",
		"\xe2\x80",     "\x80\x80\x80", "\xf0\x9f\x98",  "ə\xcc",       "\xca",
	};
	for (size_t i = 0; i < N_OF(bad); i++) {
		decode_any(bad[i]);
		for (int a = 0; a < VM_ALPHA_COUNT; a++)
			assert_int_equal(vm_phone_decode((enum vm_alphabet)a, bad[i], NULL),
					 VM_PHONE_UNKNOWN);
	}
	/* the invalid byte is skipped by the guess, the letters still count */
	expect_unknown(VM_ALPHA_IPA, "\xff" "ɑ\xff", VM_PC_VOWEL);

	/* 10 KB strings: random bytes, one letter, stress marks, length marks,
	 * combining marks, spaces around a phone */
	enum { BIG = 10 * 1024 };
	char *s = malloc(BIG + 8);
	assert_non_null(s);
	uint32_t x = 12345;
	for (int round = 0; round < 8; round++) {
		for (size_t i = 0; i < BIG; i++) {
			x = x * 1664525u + 1013904223u;
			s[i] = (char)(1 + (x >> 24) % 255);
		}
		s[BIG] = '\0';
		decode_any(s);
	}
	static const char *const units[] = {"a", "ˈ", "ː", "\xcd\xa1", "'", ":", "_", " ", "5"};
	for (size_t u = 0; u < N_OF(units); u++) {
		size_t k = strlen(units[u]), n = 0;
		while (n + k <= BIG) {
			memcpy(s + n, units[u], k);
			n += k;
		}
		s[n] = '\0';
		decode_any(s);
		/* far too long to be a symbol, even one of spaces or stress marks */
		for (int a = 0; a < VM_ALPHA_COUNT; a++)
			assert_int_equal(vm_phone_decode((enum vm_alphabet)a, s, NULL),
					 VM_PHONE_UNKNOWN);
	}
	/* every length around the decoders' buffer sizes */
	for (size_t n = 0; n < 300; n++) {
		for (size_t u = 0; u < N_OF(units); u++) {
			size_t k = strlen(units[u]), m = 0;
			while (m + k <= n) {
				memcpy(s + m, units[u], k);
				m += k;
			}
			s[m] = '\0';
			decode_any(s);
		}
		/* a phone after n spaces: inputs of 256 bytes and more are unknown */
		static const char *const aI[VM_ALPHA_COUNT] = {"aI", "aI", "AY1", "aɪ", "aI"};
		for (int a = 0; a < VM_ALPHA_COUNT; a++) {
			memset(s, ' ', n);
			memcpy(s + n, aI[a], strlen(aI[a]) + 1);
			vm_phone p = vm_phone_decode((enum vm_alphabet)a, s, NULL);
			assert_int_equal(p, n + strlen(aI[a]) < 256 ? ph("aI") : VM_PHONE_UNKNOWN);
		}
	}
	free(s);
}

static void test_names(void **state)
{
	(void)state;
	static const struct {
		const char *name;
		enum vm_alphabet a;
	} t[] = {
		{"sampa", VM_ALPHA_SAMPA},     {"SAMPA", VM_ALPHA_SAMPA},
		{"xsampa", VM_ALPHA_XSAMPA},   {"x-sampa", VM_ALPHA_XSAMPA},
		{"X-SAMPA", VM_ALPHA_XSAMPA},  {"XSampa", VM_ALPHA_XSAMPA},
		{"arpabet", VM_ALPHA_ARPABET}, {"ARPAbet", VM_ALPHA_ARPABET},
		{"ipa", VM_ALPHA_IPA},         {"IPA", VM_ALPHA_IPA},
		{"espeak", VM_ALPHA_ESPEAK},   {"eSpeak", VM_ALPHA_ESPEAK},
	};
	for (size_t i = 0; i < N_OF(t); i++) {
		enum vm_alphabet a = VM_ALPHA_COUNT;
		assert_int_equal(vm_alphabet_from_name(t[i].name, &a), 0);
		assert_int_equal(a, t[i].a);
	}
	static const char *const bad[] = {"", "sampa ", "x_sampa", "arpa", "espeak-ng", "ipa2", "s"};
	for (size_t i = 0; i < N_OF(bad); i++) {
		enum vm_alphabet a = VM_ALPHA_IPA;
		assert_int_equal(vm_alphabet_from_name(bad[i], &a), -EINVAL);
		assert_int_equal(a, VM_ALPHA_IPA); /* untouched */
	}
	enum vm_alphabet a;
	assert_int_equal(vm_alphabet_from_name(NULL, &a), -EINVAL);
	assert_int_equal(vm_alphabet_from_name("ipa", NULL), -EINVAL);

	static const char *const alpha_names[] = {"sampa", "xsampa", "arpabet", "ipa", "espeak"};
	assert_int_equal(N_OF(alpha_names), VM_ALPHA_COUNT);
	for (int i = 0; i < VM_ALPHA_COUNT; i++) {
		assert_string_equal(vm_alphabet_name((enum vm_alphabet)i), alpha_names[i]);
		assert_int_equal(vm_alphabet_from_name(alpha_names[i], &a), 0);
		assert_int_equal(a, i);
	}
	assert_null(vm_alphabet_name(VM_ALPHA_COUNT));
	assert_null(vm_alphabet_name((enum vm_alphabet)-1));

	static const char *const class_names[] = {"silence",   "vowel",     "diphthong", "plosive",
						  "fricative", "affricate", "nasal",     "approximant"};
	assert_int_equal(N_OF(class_names), VM_PC_COUNT);
	for (int i = 0; i < VM_PC_COUNT; i++) {
		enum vm_phone_class c = VM_PC_COUNT;
		assert_string_equal(vm_phone_class_name((enum vm_phone_class)i), class_names[i]);
		assert_int_equal(vm_phone_class_from_name(class_names[i], &c), 0);
		assert_int_equal(c, i);
	}
	enum vm_phone_class c = VM_PC_NASAL;
	assert_int_equal(vm_phone_class_from_name("Vowel", &c), 0);
	assert_int_equal(c, VM_PC_VOWEL);
	assert_int_equal(vm_phone_class_from_name("vowels", &c), -EINVAL);
	assert_int_equal(vm_phone_class_from_name("", &c), -EINVAL);
	assert_int_equal(vm_phone_class_from_name(NULL, &c), -EINVAL);
	assert_int_equal(vm_phone_class_from_name("nasal", NULL), -EINVAL);
	assert_int_equal(c, VM_PC_VOWEL);
	assert_null(vm_phone_class_name(VM_PC_COUNT));
	assert_null(vm_phone_class_name((enum vm_phone_class)-1));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_inventory_required),
		cmocka_unit_test(test_inventory_entries),
		cmocka_unit_test(test_inventory_round_trip),
		cmocka_unit_test(test_classes),
		cmocka_unit_test(test_hello),
		cmocka_unit_test(test_words),
		cmocka_unit_test(test_arpabet),
		cmocka_unit_test(test_sampa_xsampa),
		cmocka_unit_test(test_ipa),
		cmocka_unit_test(test_espeak),
		cmocka_unit_test(test_espeak_reported),
		cmocka_unit_test(test_silence),
		cmocka_unit_test(test_unknown),
		cmocka_unit_test(test_garbage),
		cmocka_unit_test(test_names),
	};
	return cmocka_run_group_tests_name("phoneme", tests, NULL, NULL);
}
