/* visemed — the phoneme inventory and the decoders of the alphabets phonemes
 * arrive in (include/visemed/phoneme.h).
 *
 * Sources.  The tables below were written for this file from these
 * references (no code or table was copied):
 *  - the inventory and its canonical names: SAMPA for English as published
 *    by UCL (J. C. Wells, https://www.phon.ucl.ac.uk/home/sampa/english.htm),
 *    extended with the symbols of the other SAMPA national tables
 *    (https://www.phon.ucl.ac.uk/home/sampa/) for common non-English vowels
 *    and consonants;
 *  - X-SAMPA: J. C. Wells, "Computer-coding the IPA: a proposed extension of
 *    SAMPA" (https://www.phon.ucl.ac.uk/home/sampa/x-sampa.htm);
 *  - ARPAbet: the phone set of the CMU Pronouncing Dictionary
 *    (http://www.speech.cs.cmu.edu/cgi-bin/cmudict) and the TIMIT extensions
 *    (AX AXR IX UX DX EL EM EN NX Q WH, closures, pauses);
 *  - IPA: the IPA chart (International Phonetic Association, 2015) and the
 *    Unicode code charts for IPA Extensions and Combining Diacritics;
 *  - espeak-ng: its phoneme definition files phsource/phonemes,
 *    phsource/ph_english and phsource/ph_english_us (espeak-ng 1.51), and the
 *    mnemonics that libespeak-ng 1.51 really reports in espeakEVENT_PHONEME
 *    events for English text in the en, en-us, en-gb voices and the other
 *    English variants (see tests/test_phoneme.c, which embeds that list).
 *
 * Mapping decisions a user should know:
 *  - ARPAbet OW is the GOAT diphthong @U (UCL SAMPA, as in the paper's
 *    "hello" = h @ l @U), not oU; AH0 and AX are @, AH1/AH2 and a bare AH are
 *    V; ER1/ER2 and a bare ER are 3:, ER0 and AXR are @`; IY0 is the happY
 *    vowel i and UW0 the weak u (UCL conventions), other IY/UW are i: and u:;
 *    IX is I and UX is u: (English allophones, not the central 1 and }).
 *  - espeak-ng mnemonics name one phoneme for every English voice; where the
 *    voices realise it differently the decoder follows the English lexical
 *    set as UCL SAMPA writes it, as the default voice (en = en-gb) speaks it:
 *    "0" (LOT: en-gb [ɒ], en-us [ɑː]) is Q; "oU" (GOAT: en-gb [əʊ], en-us
 *    [oʊ]) is @U; "3" (lettER: en-gb [ə], en-us [ɚ]) is @; "a" and "aa"
 *    (TRAP and BATH as en-gb and en-us speak them, [a] and [æ]) are {;
 *    "A@" "O@" "o@" (START NORTH FORCE) are the long vowels A: O: O:;
 *    "i@" "i@3" are I@; the triphthongs "aI@" "aI3" "aU@" are the diphthongs
 *    aI and aU; "@L" (syllabic l) is l, "n-" "m-" are n and m; "t#" (the
 *    en-us tap) is 4; "l/2" (dark l) is 5; ";" (espeak's palatal glide) is j.
 *    espeak's "R" is a trill (r), its "Q" is ɣ (G) and its "J" is ɟ (g): they
 *    differ from the SAMPA symbols of the same spelling.
 *  - Dark l: 5 (ɫ) is a phone of its own, class approximant; only the symbols
 *    that say "dark" (X-SAMPA 5, IPA ɫ, espeak l/2) decode to it.
 *  - r is the English r (ɹ); trills and taps written as such (X-SAMPA r,
 *    IPA r, ɻ) decode to it too, the flap ɾ is the plosive 4.
 *  - The SAMPA decoder accepts the X-SAMPA extensions as well (no X-SAMPA
 *    symbol means something else in English SAMPA).
 *
 * Everything is static const data and linear scans over a few hundred short
 * strings at most; nothing allocates and nothing writes shared state.
 */
#include <errno.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "visemed/phoneme.h"

/* ------------------------------------------------------------------------
 * The inventory
 * ------------------------------------------------------------------------ */

/* Internal names of the phones (indices into `inventory`).  The SAMPA name
 * is in the comment where the identifier cannot spell it. */
enum {
	PH_SIL, /* _ */
	/* vowels */
	PH_i_long,  /* i: */
	PH_I,       /* I */
	PH_e,       /* e */
	PH_E,       /* E */
	PH_ae,      /* { */
	PH_a,       /* a */
	PH_A_long,  /* A: */
	PH_Q,       /* Q */
	PH_V,       /* V */
	PH_O_long,  /* O: */
	PH_U,       /* U */
	PH_u_long,  /* u: */
	PH_3_long,  /* 3: */
	PH_schwa,   /* @ */
	PH_i,       /* i */
	PH_u,       /* u */
	PH_o,       /* o */
	PH_o_long,  /* o: */
	PH_e_long,  /* e: */
	PH_E_long,  /* E: */
	PH_a_long,  /* a: */
	PH_O,       /* O */
	PH_y,       /* y */
	PH_y_long,  /* y: */
	PH_Y,       /* Y */
	PH_2_long,  /* 2: */
	PH_9,       /* 9 */
	PH_1,       /* 1 */
	PH_ubar,    /* } */
	PH_6,       /* 6 */
	PH_schwa_r, /* @` */
	PH_3_r,     /* 3` */
	/* diphthongs */
	PH_eI,
	PH_aI,
	PH_OI,
	PH_schwaU, /* @U */
	PH_oU,
	PH_aU,
	PH_Ischwa, /* I@ */
	PH_eschwa, /* e@ */
	PH_Uschwa, /* U@ */
	/* plosives */
	PH_p,
	PH_b,
	PH_t,
	PH_d,
	PH_k,
	PH_g,
	PH_glottal, /* ? */
	PH_flap,    /* 4 */
	/* affricates */
	PH_tS,
	PH_dZ,
	PH_ts,
	PH_dz,
	PH_pf,
	/* fricatives */
	PH_f,
	PH_v,
	PH_T,
	PH_D,
	PH_s,
	PH_z,
	PH_S,
	PH_Z,
	PH_h,
	PH_x,
	PH_C,
	PH_G,
	PH_X,
	PH_R,
	/* nasals */
	PH_m,
	PH_n,
	PH_N,
	PH_J,
	/* approximants */
	PH_l,
	PH_r,
	PH_w,
	PH_j,
	PH_darkl, /* 5 */
	PH_COUNT
};

#define V VM_PC_VOWEL
#define DI VM_PC_DIPHTHONG
#define PL VM_PC_PLOSIVE
#define FR VM_PC_FRICATIVE
#define AF VM_PC_AFFRICATE
#define NA VM_PC_NASAL
#define AP VM_PC_APPROXIMANT

/* Canonical SAMPA name (UCL English SAMPA where English has the phone,
 * X-SAMPA otherwise), IPA, class. */
static const struct vm_phone_info inventory[PH_COUNT] = {
	[PH_SIL] = {"_", "", VM_PC_SILENCE},

	[PH_i_long] = {"i:", "iː", V},
	[PH_I] = {"I", "ɪ", V},
	[PH_e] = {"e", "e", V},
	[PH_E] = {"E", "ɛ", V},
	[PH_ae] = {"{", "æ", V},
	[PH_a] = {"a", "a", V},
	[PH_A_long] = {"A:", "ɑː", V},
	[PH_Q] = {"Q", "ɒ", V},
	[PH_V] = {"V", "ʌ", V},
	[PH_O_long] = {"O:", "ɔː", V},
	[PH_U] = {"U", "ʊ", V},
	[PH_u_long] = {"u:", "uː", V},
	[PH_3_long] = {"3:", "ɜː", V},
	[PH_schwa] = {"@", "ə", V},
	[PH_i] = {"i", "i", V},
	[PH_u] = {"u", "u", V},
	[PH_o] = {"o", "o", V},
	[PH_o_long] = {"o:", "oː", V},
	[PH_e_long] = {"e:", "eː", V},
	[PH_E_long] = {"E:", "ɛː", V},
	[PH_a_long] = {"a:", "aː", V},
	[PH_O] = {"O", "ɔ", V},
	[PH_y] = {"y", "y", V},
	[PH_y_long] = {"y:", "yː", V},
	[PH_Y] = {"Y", "ʏ", V},
	[PH_2_long] = {"2:", "øː", V},
	[PH_9] = {"9", "œ", V},
	[PH_1] = {"1", "ɨ", V},
	[PH_ubar] = {"}", "ʉ", V},
	[PH_6] = {"6", "ɐ", V},
	[PH_schwa_r] = {"@`", "ɚ", V},
	[PH_3_r] = {"3`", "ɝ", V},

	[PH_eI] = {"eI", "eɪ", DI},
	[PH_aI] = {"aI", "aɪ", DI},
	[PH_OI] = {"OI", "ɔɪ", DI},
	[PH_schwaU] = {"@U", "əʊ", DI},
	[PH_oU] = {"oU", "oʊ", DI},
	[PH_aU] = {"aU", "aʊ", DI},
	[PH_Ischwa] = {"I@", "ɪə", DI},
	[PH_eschwa] = {"e@", "eə", DI},
	[PH_Uschwa] = {"U@", "ʊə", DI},

	[PH_p] = {"p", "p", PL},
	[PH_b] = {"b", "b", PL},
	[PH_t] = {"t", "t", PL},
	[PH_d] = {"d", "d", PL},
	[PH_k] = {"k", "k", PL},
	[PH_g] = {"g", "ɡ", PL},
	[PH_glottal] = {"?", "ʔ", PL},
	[PH_flap] = {"4", "ɾ", PL},

	[PH_tS] = {"tS", "tʃ", AF},
	[PH_dZ] = {"dZ", "dʒ", AF},
	[PH_ts] = {"ts", "ts", AF},
	[PH_dz] = {"dz", "dz", AF},
	[PH_pf] = {"pf", "pf", AF},

	[PH_f] = {"f", "f", FR},
	[PH_v] = {"v", "v", FR},
	[PH_T] = {"T", "θ", FR},
	[PH_D] = {"D", "ð", FR},
	[PH_s] = {"s", "s", FR},
	[PH_z] = {"z", "z", FR},
	[PH_S] = {"S", "ʃ", FR},
	[PH_Z] = {"Z", "ʒ", FR},
	[PH_h] = {"h", "h", FR},
	[PH_x] = {"x", "x", FR},
	[PH_C] = {"C", "ç", FR},
	[PH_G] = {"G", "ɣ", FR},
	[PH_X] = {"X", "χ", FR},
	[PH_R] = {"R", "ʁ", FR},

	[PH_m] = {"m", "m", NA},
	[PH_n] = {"n", "n", NA},
	[PH_N] = {"N", "ŋ", NA},
	[PH_J] = {"J", "ɲ", NA},

	[PH_l] = {"l", "l", AP},
	[PH_r] = {"r", "ɹ", AP},
	[PH_w] = {"w", "w", AP},
	[PH_j] = {"j", "j", AP},
	[PH_darkl] = {"5", "ɫ", AP},
};

#undef V
#undef DI
#undef PL
#undef FR
#undef AF
#undef NA
#undef AP

size_t vm_phone_count(void)
{
	return PH_COUNT;
}

const struct vm_phone_info *vm_phone_get(vm_phone p)
{
	if (p < 0 || p >= PH_COUNT)
		return NULL;
	return &inventory[p];
}

vm_phone vm_phone_find(const char *sampa)
{
	if (!sampa)
		return VM_PHONE_UNKNOWN;
	for (int i = 0; i < PH_COUNT; i++)
		if (!strcmp(inventory[i].name, sampa))
			return (vm_phone)i;
	return VM_PHONE_UNKNOWN;
}

vm_phone vm_phone_silence(void)
{
	return PH_SIL;
}

/* ------------------------------------------------------------------------
 * Alias tables: symbol -> phone, one per alphabet.  Symbols are stored as the
 * decoders normalise them (stress, tie bars and diacritics already gone).
 * ------------------------------------------------------------------------ */

struct alias {
	const char *sym;
	uint8_t ph;
};

#define N_OF(t) (sizeof(t) / sizeof((t)[0]))

/* SAMPA and X-SAMPA symbols other than the canonical names (those are looked
 * up in the inventory first).  English SAMPA (UCL) variants, then X-SAMPA
 * symbols without a phone of their own, mapped to the nearest phone. */
static const struct alias sampa_aliases[] = {
	/* unlengthened / variant spellings of inventory vowels */
	{"A", PH_A_long},
	{"3", PH_3_long},
	{"@:", PH_3_long},
	{"2", PH_2_long},
	{"E@", PH_eschwa},
	{"i@", PH_Ischwa},
	{"O@", PH_O_long},
	/* English SAMPA triphthongs (UCL lists them as sequences) */
	{"aI@", PH_aI},
	{"aU@", PH_aU},
	{"eI@", PH_eI},
	{"OI@", PH_OI},
	{"@U@", PH_schwaU},
	/* X-SAMPA vowels */
	{"M", PH_u},         /* ɯ */
	{"7", PH_o},         /* ɤ */
	{"8", PH_2_long},    /* ɵ */
	{"&", PH_9},         /* ɶ */
	{"@\\", PH_schwa},   /* ɘ */
	{"3\\", PH_3_long},  /* ɞ */
	{"I\\", PH_I},       /* ᵻ */
	{"U\\", PH_U},       /* ᵿ */
	/* X-SAMPA consonants */
	{"r\\", PH_r},       /* ɹ */
	{"r\\`", PH_r},      /* ɻ */
	{"r`", PH_flap},     /* ɽ */
	{"4`", PH_flap},
	{"R\\", PH_R},       /* ʀ */
	{"h\\", PH_h},       /* ɦ */
	{"X\\", PH_h},       /* ħ */
	{"?\\", PH_h},       /* ʕ */
	{"j\\", PH_C},       /* ʝ */
	{"J\\", PH_g},       /* ɟ */
	{"G\\", PH_g},       /* ɢ */
	{"c", PH_k},
	{"q", PH_k},
	{"N\\", PH_N},       /* ɴ */
	{"F", PH_m},         /* ɱ */
	{"n`", PH_n},        /* ɳ */
	{"B", PH_v},         /* β */
	{"p\\", PH_f},       /* ɸ */
	{"P", PH_v},         /* ʋ */
	{"v\\", PH_v},       /* ʋ */
	{"s\\", PH_S},       /* ɕ */
	{"z\\", PH_Z},       /* ʑ */
	{"s`", PH_S},        /* ʂ */
	{"z`", PH_Z},        /* ʐ */
	{"x\\", PH_S},       /* ɧ */
	{"ts\\", PH_tS},     /* tɕ */
	{"dz\\", PH_dZ},     /* dʑ */
	{"ts`", PH_tS},
	{"dz`", PH_dZ},
	{"L", PH_l},         /* ʎ */
	{"l`", PH_l},        /* ɭ */
	{"L\\", PH_l},       /* ʟ */
	{"l\\", PH_l},       /* ɺ */
	{"K", PH_l},         /* ɬ */
	{"K\\", PH_l},       /* ɮ */
	{"W", PH_w},         /* ʍ */
	{"H", PH_w},         /* ɥ */
	{"M\\", PH_w},       /* ɰ */
};

/* ARPAbet, upper case, stress digit removed.  AH ER IY UW depend on the
 * stress digit and are handled in decode_arpabet(). */
static const struct alias arpabet_aliases[] = {
	{"AA", PH_A_long},
	{"AE", PH_ae},
	{"AO", PH_O_long},
	{"AW", PH_aU},
	{"AY", PH_aI},
	{"B", PH_b},
	{"CH", PH_tS},
	{"D", PH_d},
	{"DH", PH_D},
	{"EH", PH_E},
	{"EY", PH_eI},
	{"F", PH_f},
	{"G", PH_g},
	{"HH", PH_h},
	{"IH", PH_I},
	{"JH", PH_dZ},
	{"K", PH_k},
	{"L", PH_l},
	{"M", PH_m},
	{"N", PH_n},
	{"NG", PH_N},
	{"OW", PH_schwaU},
	{"OY", PH_OI},
	{"P", PH_p},
	{"R", PH_r},
	{"S", PH_s},
	{"SH", PH_S},
	{"T", PH_t},
	{"TH", PH_T},
	{"UH", PH_U},
	{"V", PH_v},
	{"W", PH_w},
	{"Y", PH_j},
	{"Z", PH_z},
	{"ZH", PH_Z},
	/* TIMIT and other extensions */
	{"AX", PH_schwa},
	{"AX-H", PH_schwa},
	{"AXH", PH_schwa},
	{"AXR", PH_schwa_r},
	{"IX", PH_I},
	{"UX", PH_u_long},
	{"DX", PH_flap},
	{"EL", PH_l},
	{"EM", PH_m},
	{"EN", PH_n},
	{"ENG", PH_N},
	{"NX", PH_n},
	{"Q", PH_glottal},
	{"WH", PH_w},
	{"H", PH_h},
	{"HV", PH_h},
	{"BCL", PH_b},
	{"DCL", PH_d},
	{"GCL", PH_g},
	{"PCL", PH_p},
	{"TCL", PH_t},
	{"KCL", PH_k},
};

/* IPA (UTF-8) other than the inventory's own IPA strings, after the
 * normalisation of normalize_ipa(): no stress, no combining diacritics (tie
 * bars, syllabic and non-syllabic marks, nasalisation...), no aspiration or
 * palatalisation superscripts after a base letter, ASCII ':' written as ː. */
static const struct alias ipa_aliases[] = {
	/* vowels */
	{"ɑ", PH_A_long},
	{"aa", PH_a_long},
	{"ɒː", PH_Q},
	{"ɜ", PH_3_long},
	{"əː", PH_3_long},
	{"ø", PH_2_long},
	{"ɵ", PH_2_long},
	{"ɯ", PH_u},
	{"ɤ", PH_o},
	{"ɶ", PH_9},
	{"ɞ", PH_3_long},
	{"ɘ", PH_schwa},
	{"ᵻ", PH_I},
	{"ᵿ", PH_U},
	{"ə˞", PH_schwa_r},
	{"ɜ˞", PH_3_r},
	{"ɑə", PH_A_long},
	{"ɔə", PH_O_long},
	{"oə", PH_O_long},
	/* diphthongs */
	{"ei", PH_eI},
	{"ɛɪ", PH_eI},
	{"ai", PH_aI},
	{"ɑɪ", PH_aI},
	{"ʌɪ", PH_aI},
	{"ɐɪ", PH_aI},
	{"əɪ", PH_aI},
	{"oɪ", PH_OI},
	{"ɔi", PH_OI},
	{"oi", PH_OI},
	{"əu", PH_schwaU},
	{"ɘʊ", PH_schwaU},
	{"ɜʊ", PH_schwaU},
	{"ʌʊ", PH_schwaU},
	{"əʉ", PH_schwaU},
	{"ou", PH_oU},
	{"ɔʊ", PH_oU},
	{"au", PH_aU},
	{"ɑʊ", PH_aU},
	{"æʊ", PH_aU},
	{"ʌʉ", PH_aU},
	{"iə", PH_Ischwa},
	{"ɪɚ", PH_Ischwa},
	{"ɛə", PH_eschwa},
	{"ɛɚ", PH_eschwa},
	{"uə", PH_Uschwa},
	{"ʊɚ", PH_Uschwa},
	/* triphthongs: their diphthong */
	{"aɪə", PH_aI},
	{"aɪɚ", PH_aI},
	{"aʊə", PH_aU},
	{"aʊɚ", PH_aU},
	{"eɪə", PH_eI},
	{"ɔɪə", PH_OI},
	{"əʊə", PH_schwaU},
	/* consonants */
	{"g", PH_g},
	{"ʧ", PH_tS},
	{"ʤ", PH_dZ},
	{"ʦ", PH_ts},
	{"ʣ", PH_dz},
	{"tɕ", PH_tS},
	{"dʑ", PH_dZ},
	{"ʨ", PH_tS},
	{"ʥ", PH_dZ},
	{"tʂ", PH_tS},
	{"dʐ", PH_dZ},
	{"c", PH_k},
	{"ɟ", PH_g},
	{"q", PH_k},
	{"ɢ", PH_g},
	{"ʈ", PH_t},
	{"ɖ", PH_d},
	{"ɽ", PH_flap},
	{"ɸ", PH_f},
	{"β", PH_v},
	{"ʋ", PH_v},
	{"ɕ", PH_S},
	{"ʑ", PH_Z},
	{"ʂ", PH_S},
	{"ʐ", PH_Z},
	{"ɧ", PH_S},
	{"ʝ", PH_C},
	{"ɦ", PH_h},
	{"ħ", PH_h},
	{"ʕ", PH_h},
	{"ʀ", PH_R},
	{"ɱ", PH_m},
	{"ɳ", PH_n},
	{"ɴ", PH_N},
	{"r", PH_r},
	{"ɻ", PH_r},
	{"ɭ", PH_l},
	{"ʎ", PH_l},
	{"ʟ", PH_l},
	{"ɬ", PH_l},
	{"ɮ", PH_l},
	{"ɺ", PH_l},
	{"ʍ", PH_w},
	{"ɥ", PH_w},
	{"ɰ", PH_w},
	/* syllabic consonants written with a schwa (espeak-ng's IPA for @L) */
	{"əl", PH_l},
	{"əɹ", PH_schwa_r}, /* espeak-ng en-sc IR */
	{"ən", PH_n},
	{"əm", PH_m},
	/* a lone modifier letter: the glide or breath it stands for */
	{"ʲ", PH_j},
	{"ʷ", PH_w},
	{"ʰ", PH_h},
};

/* espeak-ng phoneme mnemonics (stress marks removed).  English tables
 * (phsource/ph_english, ph_english_us and the other en-* tables) first, then
 * the consonants and utility phonemes of the base tables (phsource/phonemes)
 * that English voices inherit.  Decisions: see the top of the file. */
static const struct alias espeak_aliases[] = {
	/* English vowels */
	{"@", PH_schwa},
	{"@-", PH_schwa},
	{"@2", PH_schwa},
	{"@5", PH_schwa},
	{"@#", PH_schwa},
	{"3", PH_schwa},
	{"@L", PH_l},
	{"a", PH_ae},
	{"a2", PH_ae},
	{"aa", PH_ae},
	{"A#", PH_ae},
	{"a/", PH_ae},
	{"a#", PH_6},
	{"a#2", PH_6},
	{"A:", PH_A_long},
	{"A@", PH_A_long},
	{"A~", PH_A_long},
	{"E", PH_E},
	{"E#", PH_E},
	{"E2", PH_E},
	{"e#", PH_E},
	{"e", PH_e},
	{"e:", PH_e_long},
	{"I", PH_I},
	{"I2", PH_I},
	{"I#", PH_I},
	{"I2#", PH_I},
	{"i", PH_i},
	{"i:", PH_i_long},
	{"0", PH_Q},
	{"0#", PH_Q},
	{"02", PH_Q},
	{"O2", PH_O},
	{"O", PH_O},
	{"O:", PH_O_long},
	{"O@", PH_O_long},
	{"o@", PH_O_long},
	{"O~", PH_O_long},
	{"o", PH_o},
	{"o:", PH_o_long},
	{"V", PH_V},
	{"VR", PH_V},
	{"IR", PH_schwa_r},
	{"U", PH_U},
	{"u", PH_u},
	{"u:", PH_u_long},
	{"3:", PH_3_long},
	/* English diphthongs and triphthongs */
	{"aU", PH_aU},
	{"aU@", PH_aU},
	{"oU", PH_schwaU},
	{"oU#", PH_schwaU},
	{"aI", PH_aI},
	{"aI@", PH_aI},
	{"aI3", PH_aI},
	{"aI2", PH_aI},
	{"eI", PH_eI},
	{"OI", PH_OI},
	{"e@", PH_eschwa},
	{"i@", PH_Ischwa},
	{"i@3", PH_Ischwa},
	{"U@", PH_Uschwa},
	/* plosives */
	{"p", PH_p},
	{"b", PH_b},
	{"t", PH_t},
	{"d", PH_d},
	{"k", PH_k},
	{"g", PH_g},
	{"?", PH_glottal},
	{"t2", PH_t},
	{"t#", PH_flap},
	{"d#", PH_d},
	{"t[", PH_t},
	{"d[", PH_d},
	{"p-", PH_p},
	{"ph", PH_p},
	{"t-", PH_t},
	{"k-", PH_k},
	{"kh", PH_k},
	{"k#", PH_k},
	{"c", PH_k},
	{"c2", PH_k},
	{"q", PH_k},
	{"J", PH_g},
	{"g-", PH_g},
	{"*", PH_flap},
	{"**", PH_flap},
	/* affricates */
	{"tS", PH_tS},
	{"dZ", PH_dZ},
	{"ts", PH_ts},
	{"dz", PH_dz},
	{"tS;", PH_tS},
	{"dZ;", PH_dZ},
	{"ts;", PH_tS},
	{"dz;", PH_dZ},
	/* fricatives */
	{"f", PH_f},
	{"v", PH_v},
	{"v#", PH_v},
	{"B", PH_v},
	{"T", PH_T},
	{"D", PH_D},
	{"s", PH_s},
	{"s2", PH_s},
	{"z", PH_z},
	{"z#", PH_z},
	{"z/", PH_z},
	{"z/2", PH_z},
	{"S", PH_S},
	{"Z", PH_Z},
	{"s;", PH_S},
	{"z;", PH_Z},
	{"S;", PH_S},
	{"Z;", PH_Z},
	{"s.", PH_S},
	{"z.", PH_Z},
	{"h", PH_h},
	{"x", PH_x},
	{"C", PH_C},
	{"J^", PH_C},
	{"Q", PH_G},
	{"Q^", PH_G},
	{"Q\"", PH_G},
	{"X", PH_X},
	/* nasals */
	{"m", PH_m},
	{"m-", PH_m},
	{"n", PH_n},
	{"n-", PH_n},
	{"n.", PH_n},
	{"N", PH_N},
	{"N-", PH_N},
	{"n^", PH_J},
	/* approximants */
	{"l", PH_l},
	{"l/", PH_l},
	{"l/2", PH_darkl},
	{"l/3", PH_l},
	{"l-", PH_l},
	{"l.", PH_l},
	{"l^", PH_l},
	{"l#", PH_l},
	{"L", PH_l},
	{"L/", PH_l},
	{"r", PH_r},
	{"r-", PH_r},
	{"r/", PH_r},
	{"r.", PH_r},
	{"r\"", PH_r},
	{"R", PH_r},
	{"R2", PH_r},
	{"R3", PH_r},
	{"w", PH_w},
	{"w/", PH_w},
	{"w#", PH_w},
	{"j", PH_j},
	{"j/", PH_j},
	{";", PH_j},
	/* the click espeak plays for capital letters: nothing to articulate */
	{"#X1", PH_SIL},
	{"1", PH_SIL}, /* the default tone of tone languages */
	{"(X1)", PH_SIL},
};

/* Silence and pause labels, compared case-insensitively in every alphabet.
 * "" is handled before the table. */
static const char *const silence_labels[] = {
	"sil", "sp", "spn", "pau", "pause", "silence", "_", "#", "##", "<p:>",
	"<p>", "<sil>", "<s>", "</s>", "h#", "epi", "|", "||", "‖",
};

/* ------------------------------------------------------------------------
 * Helpers
 * ------------------------------------------------------------------------ */

/* Longest symbol the decoders look up, in bytes after normalisation.  The
 * longest alias is far shorter; anything longer is unknown. */
#define SYM_MAX 32
/* Bytes of the input looked at at all (longer inputs are unknown; their
 * class is guessed from the first GUESS_MAX bytes). */
#define INPUT_MAX 256
#define GUESS_MAX 256

static char ascii_lower(char c)
{
	return c >= 'A' && c <= 'Z' ? (char)(c - 'A' + 'a') : c;
}

static char ascii_upper(char c)
{
	return c >= 'a' && c <= 'z' ? (char)(c - 'a' + 'A') : c;
}

static bool ascii_space(char c)
{
	return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

/* a[0..n) equals the NUL-terminated b, ASCII case-insensitively. */
static bool eq_nocase(const char *a, size_t n, const char *b)
{
	size_t i = 0;
	for (; i < n && b[i]; i++)
		if (ascii_lower(a[i]) != ascii_lower(b[i]))
			return false;
	return i == n && !b[i];
}

static bool is_silence_label(const char *s, size_t n)
{
	for (size_t i = 0; i < N_OF(silence_labels); i++)
		if (eq_nocase(s, n, silence_labels[i]))
			return true;
	return false;
}

static int find_alias(const struct alias *t, size_t n, const char *sym)
{
	for (size_t i = 0; i < n; i++)
		if (!strcmp(t[i].sym, sym))
			return t[i].ph;
	return VM_PHONE_UNKNOWN;
}

/* Canonical SAMPA name, then the SAMPA/X-SAMPA aliases. */
static int lookup_sampa_exact(const char *sym)
{
	int p = vm_phone_find(sym);
	if (p == VM_PHONE_UNKNOWN)
		p = find_alias(sampa_aliases, N_OF(sampa_aliases), sym);
	return p;
}

/* ... also without a length mark, or with one added ("I:" -> I,
 * "u" -> u when present, else "u:"). */
static int lookup_sampa(char *buf, size_t n)
{
	int p = lookup_sampa_exact(buf);
	if (p != VM_PHONE_UNKNOWN || n == 0)
		return p;
	if (buf[n - 1] == ':') {
		size_t m = n;
		while (m > 0 && buf[m - 1] == ':')
			m--;
		if (m == 0)
			return VM_PHONE_UNKNOWN;
		char c = buf[m];
		buf[m] = '\0';
		p = lookup_sampa_exact(buf);
		buf[m] = c;
		return p;
	}
	if (n + 1 < SYM_MAX) {
		buf[n] = ':';
		buf[n + 1] = '\0';
		p = lookup_sampa_exact(buf);
		buf[n] = '\0';
	}
	return p;
}

/* ------------------------------------------------------------------------
 * Decoders.  Each gets the trimmed symbol s[0..n), n < INPUT_MAX, not a
 * silence label, and returns a phone or VM_PHONE_UNKNOWN.
 * ------------------------------------------------------------------------ */

/* SAMPA and X-SAMPA: stress ' " % , and syllable marks . = - are dropped;
 * the half-long mark :\ is dropped; X-SAMPA "_" is a tie (t_S = tS) or
 * starts a diacritic (t_h, n_d, e_o...) that is dropped; nasalisation ~ is
 * dropped; a retroflex ` that no symbol knows is dropped. */
static int decode_sampa(const char *s, size_t n)
{
	char buf[SYM_MAX + 2];
	size_t m = 0;
	for (size_t i = 0; i < n; i++) {
		char c = s[i];
		if (c == '\'' || c == '"' || c == '%' || c == ',' || c == '.' || c == '=' ||
		    c == '-' || c == '~')
			continue;
		if (c == ':' && i + 1 < n && s[i + 1] == '\\') {
			i++; /* half long */
			continue;
		}
		if (m >= SYM_MAX)
			return VM_PHONE_UNKNOWN;
		buf[m++] = c;
	}
	buf[m] = '\0';
	if (m == 0)
		return PH_SIL; /* nothing but stress or syllable marks */

	int p = lookup_sampa(buf, m);
	if (p != VM_PHONE_UNKNOWN)
		return p;

	char *us = strchr(buf + 1, '_');
	if (us) {
		/* a tie: the symbols joined */
		char joined[SYM_MAX + 2];
		size_t k = 0;
		for (size_t i = 0; i < m; i++)
			if (buf[i] != '_')
				joined[k++] = buf[i];
		joined[k] = '\0';
		p = lookup_sampa(joined, k);
		if (p != VM_PHONE_UNKNOWN)
			return p;
		/* a diacritic: the base symbol */
		*us = '\0';
		m = (size_t)(us - buf);
		p = lookup_sampa(buf, m);
		if (p != VM_PHONE_UNKNOWN)
			return p;
	}
	if (m > 1 && buf[m - 1] == '`') {
		buf[--m] = '\0';
		p = lookup_sampa(buf, m);
	}
	return p;
}

/* ARPAbet: case-insensitive, one trailing stress digit 0, 1 or 2. */
static int decode_arpabet(const char *s, size_t n)
{
	char buf[SYM_MAX + 1];
	if (n > SYM_MAX)
		return VM_PHONE_UNKNOWN;
	for (size_t i = 0; i < n; i++)
		buf[i] = ascii_upper(s[i]);
	int stress = -1;
	if (n > 1 && buf[n - 1] >= '0' && buf[n - 1] <= '2') {
		stress = buf[n - 1] - '0';
		n--;
	}
	buf[n] = '\0';
	if (!strcmp(buf, "AH"))
		return stress == 0 ? PH_schwa : PH_V;
	if (!strcmp(buf, "ER"))
		return stress == 0 ? PH_schwa_r : PH_3_long;
	if (!strcmp(buf, "IY"))
		return stress == 0 ? PH_i : PH_i_long;
	if (!strcmp(buf, "UW"))
		return stress == 0 ? PH_u : PH_u_long;
	return find_alias(arpabet_aliases, N_OF(arpabet_aliases), buf);
}

/* UTF-8 sequences the IPA decoder drops or rewrites. */
static bool utf8_at(const char *s, size_t n, size_t i, const char *seq, size_t len)
{
	return i + len <= n && !memcmp(s + i, seq, len);
}

/* Normalises an IPA symbol into buf (NUL-terminated); returns its length, or
 * SIZE_MAX when it does not fit. */
static size_t normalize_ipa(const char *s, size_t n, char *buf)
{
	size_t m = 0;
	for (size_t i = 0; i < n;) {
		unsigned char c = (unsigned char)s[i];
		size_t skip = 0;
		if (c == '\'' || c == ',' || c == '.' || c == '|' || c == '-')
			skip = 1; /* ASCII stress, syllable and boundary marks */
		else if (utf8_at(s, n, i, "ˈ", 2) || utf8_at(s, n, i, "ˌ", 2) ||
			 utf8_at(s, n, i, "ˑ", 2))
			skip = 2; /* stress, half-long */
		else if (utf8_at(s, n, i, "‿", 3))
			skip = 3; /* linking */
		else if (c == 0xCC && i + 1 < n && (unsigned char)s[i + 1] >= 0x80 &&
			 (unsigned char)s[i + 1] <= 0xBF)
			skip = 2; /* U+0300..U+033F combining diacritics */
		else if (c == 0xCD && i + 1 < n && (unsigned char)s[i + 1] >= 0x80 &&
			 (unsigned char)s[i + 1] <= 0xAF)
			skip = 2; /* U+0340..U+036F, tie bars included */
		else if (m > 0 && (utf8_at(s, n, i, "ʰ", 2) || utf8_at(s, n, i, "ʷ", 2) ||
				   utf8_at(s, n, i, "ʲ", 2) || utf8_at(s, n, i, "ˠ", 2) ||
				   utf8_at(s, n, i, "ˤ", 2) || utf8_at(s, n, i, "ʼ", 2)))
			skip = 2; /* secondary articulation after a base letter */
		if (skip) {
			i += skip;
			continue;
		}
		if (c == ':') {
			/* ASCII length mark */
			if (m + 2 > SYM_MAX)
				return SIZE_MAX;
			memcpy(buf + m, "ː", 2);
			m += 2;
			i++;
			continue;
		}
		if (m + 1 > SYM_MAX)
			return SIZE_MAX;
		buf[m++] = s[i++];
	}
	buf[m] = '\0';
	return m;
}

static int lookup_ipa_exact(const char *sym)
{
	for (int i = 1; i < PH_COUNT; i++)
		if (!strcmp(inventory[i].ipa, sym))
			return i;
	return find_alias(ipa_aliases, N_OF(ipa_aliases), sym);
}

static bool ends_with(const char *buf, size_t n, const char *suf)
{
	size_t k = strlen(suf);
	return n > k && !memcmp(buf + n - k, suf, k);
}

/* ... also without or with a length mark. */
static int lookup_ipa(char *buf, size_t n)
{
	int p = lookup_ipa_exact(buf);
	if (p != VM_PHONE_UNKNOWN)
		return p;
	if (ends_with(buf, n, "ː")) {
		size_t m = n;
		while (ends_with(buf, m, "ː"))
			m -= 2;
		char c = buf[m];
		buf[m] = '\0';
		p = lookup_ipa_exact(buf);
		buf[m] = c;
		return p;
	}
	if (n + 2 < SYM_MAX) {
		memcpy(buf + n, "ː", 3); /* with its NUL */
		p = lookup_ipa_exact(buf);
		buf[n] = '\0';
	}
	return p;
}

/* IPA: stress ˈ ˌ and ASCII ' , dropped; combining diacritics (tie bars,
 * syllabic, non-syllabic, nasal, dental...) dropped; a vowel followed by
 * rhotic ˞ or ɹ/r that no symbol knows ("ɪɹ", "ɑːɹ") is the vowel. */
static int decode_ipa(const char *s, size_t n)
{
	char buf[SYM_MAX + 4];
	size_t m = normalize_ipa(s, n, buf);
	if (m == SIZE_MAX)
		return VM_PHONE_UNKNOWN;
	if (m == 0)
		return PH_SIL; /* nothing but stress or boundary marks */
	int p = lookup_ipa(buf, m);
	if (p != VM_PHONE_UNKNOWN)
		return p;
	static const char *const rhotic[] = {"˞", "ɹ", "r"};
	for (size_t i = 0; i < N_OF(rhotic); i++) {
		if (!ends_with(buf, m, rhotic[i]))
			continue;
		size_t k = m - strlen(rhotic[i]);
		buf[k] = '\0';
		p = lookup_ipa(buf, k);
		if (p != VM_PHONE_UNKNOWN && vm_phone_class_is_vowel(inventory[p].cls))
			return p;
		return VM_PHONE_UNKNOWN;
	}
	return VM_PHONE_UNKNOWN;
}

/* espeak-ng: stress marks ' , % = and '! are dropped; every
 * mnemonic that starts with "_" is a pause.  A mnemonic of another language
 * that the English tables do not list is tried as SAMPA (espeak-ng's
 * mnemonics follow Kirshenbaum / SAMPA), then without espeak's variant
 * suffixes (digits, # / - ; .). */
static int decode_espeak(const char *s, size_t n)
{
	char buf[SYM_MAX + 2];
	size_t m = 0;
	for (size_t i = 0; i < n; i++) {
		char c = s[i];
		if (c == '\'' || c == ',' || c == '%' || c == '=')
			continue;
		if (c == '!' && i > 0 && s[i - 1] == '\'')
			continue; /* '! emphatic stress */
		if (m >= SYM_MAX)
			return VM_PHONE_UNKNOWN;
		buf[m++] = c;
	}
	buf[m] = '\0';
	if (m == 0 || buf[0] == '_' || !strcmp(buf, "||"))
		return PH_SIL;
	int p = find_alias(espeak_aliases, N_OF(espeak_aliases), buf);
	if (p != VM_PHONE_UNKNOWN)
		return p;
	p = decode_sampa(buf, m);
	if (p != VM_PHONE_UNKNOWN && p != PH_SIL)
		return p;
	while (m > 1 && strchr("#/-;.0123456789", buf[m - 1]))
		buf[--m] = '\0';
	p = find_alias(espeak_aliases, N_OF(espeak_aliases), buf);
	if (p == VM_PHONE_UNKNOWN)
		p = lookup_sampa(buf, m);
	return p;
}

/* ------------------------------------------------------------------------
 * The class of an unknown symbol, guessed from its letters.
 * ------------------------------------------------------------------------ */

/* Next code point of s[*i..n); an invalid byte yields -1 and is skipped. */
static long next_cp(const char *s, size_t n, size_t *i)
{
	const unsigned char *u = (const unsigned char *)s;
	unsigned char c = u[*i];
	size_t len;
	long cp;
	if (c < 0x80) {
		(*i)++;
		return c;
	} else if (c >= 0xC2 && c <= 0xDF) {
		len = 2;
		cp = c & 0x1F;
	} else if (c >= 0xE0 && c <= 0xEF) {
		len = 3;
		cp = c & 0x0F;
	} else if (c >= 0xF0 && c <= 0xF4) {
		len = 4;
		cp = c & 0x07;
	} else {
		(*i)++;
		return -1;
	}
	if (*i + len > n) {
		(*i)++;
		return -1;
	}
	for (size_t k = 1; k < len; k++) {
		if ((u[*i + k] & 0xC0) != 0x80) {
			(*i)++;
			return -1;
		}
		cp = (cp << 6) | (u[*i + k] & 0x3F);
	}
	*i += len;
	return cp;
}

/* IPA code points by class, for the guess (IPA Extensions and a few Greek
 * and Latin letters the IPA uses). */
static const uint16_t cp_vowels[] = {
	0x0152, 0x0153, 0x0250, 0x0251, 0x0252, 0x0254, 0x0258, 0x0259, 0x025A, 0x025B,
	0x025C, 0x025D, 0x025E, 0x0264, 0x0268, 0x026A, 0x026F, 0x0275, 0x0276, 0x0289,
	0x028A, 0x028C, 0x028F, 0x1D7B, 0x1D7F,
};
static const uint16_t cp_nasals[] = {0x014B, 0x0271, 0x0272, 0x0273, 0x0274};
static const uint16_t cp_plosives[] = {
	0x0256, 0x025F, 0x0261, 0x0262, 0x027D, 0x027E, 0x0288, 0x0294, 0x02A1,
};
static const uint16_t cp_fricatives[] = {
	0x00E7, 0x00F0, 0x0127, 0x0255, 0x0263, 0x0266, 0x0267, 0x026C, 0x026E, 0x0278,
	0x0281, 0x0282, 0x0283, 0x0290, 0x0291, 0x0292, 0x0295, 0x029D, 0x03B2, 0x03B8,
	0x03C7,
};
static const uint16_t cp_approximants[] = {
	0x0265, 0x026B, 0x026D, 0x0270, 0x0279, 0x027A, 0x027B, 0x0280, 0x028B, 0x028D,
	0x028E, 0x029F,
};
static const uint16_t cp_affricates[] = {0x02A3, 0x02A4, 0x02A5, 0x02A6, 0x02A7, 0x02A8};

static bool cp_in(long cp, const uint16_t *t, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (t[i] == cp)
			return true;
	return false;
}

/* Latin-1 letters with diacritics that are vowels (à..å æ è..ï ò..ö ø..ý ÿ
 * and capitals). */
static bool latin1_vowel(long cp)
{
	return (cp >= 0xC0 && cp <= 0xC6) || (cp >= 0xC8 && cp <= 0xCF) ||
	       (cp >= 0xD2 && cp <= 0xD6) || (cp >= 0xD8 && cp <= 0xDD) ||
	       (cp >= 0xE0 && cp <= 0xE6) || (cp >= 0xE8 && cp <= 0xEF) ||
	       (cp >= 0xF2 && cp <= 0xF6) || (cp >= 0xF8 && cp <= 0xFD) || cp == 0xFF;
}

/* The class a code point suggests; VM_PC_SILENCE when it says nothing.
 * Digits are SAMPA vowels (1 2 3 6 7 8 9) except in ARPAbet, where they are
 * stress; 4 and 5 are X-SAMPA's flap and dark l; 0 is espeak's LOT vowel. */
static enum vm_phone_class cp_class(long cp, enum vm_alphabet a)
{
	if (cp <= 0)
		return VM_PC_SILENCE;
	if (cp < 0x80) {
		char c = ascii_lower((char)cp);
		bool arpa = a == VM_ALPHA_ARPABET;
		if (strchr("aeiou@{}&", c))
			return VM_PC_VOWEL;
		if (c == 'y')
			return arpa ? VM_PC_APPROXIMANT : VM_PC_VOWEL;
		if (c == '4')
			return arpa ? VM_PC_SILENCE : VM_PC_PLOSIVE;
		if (c == '5')
			return arpa ? VM_PC_SILENCE : VM_PC_APPROXIMANT;
		if (c == '0')
			return a == VM_ALPHA_ESPEAK ? VM_PC_VOWEL : VM_PC_SILENCE;
		if (c >= '1' && c <= '9')
			return arpa ? VM_PC_SILENCE : VM_PC_VOWEL;
		if (c == 'm' || c == 'n')
			return VM_PC_NASAL;
		if (strchr("pbtdkgqc?", c))
			return VM_PC_PLOSIVE;
		if (strchr("fvszhx", c))
			return VM_PC_FRICATIVE;
		if (strchr("lrwj", c))
			return VM_PC_APPROXIMANT;
		return VM_PC_SILENCE;
	}
	if (latin1_vowel(cp) || cp_in(cp, cp_vowels, N_OF(cp_vowels)))
		return VM_PC_VOWEL;
	if (cp_in(cp, cp_nasals, N_OF(cp_nasals)))
		return VM_PC_NASAL;
	if (cp_in(cp, cp_plosives, N_OF(cp_plosives)))
		return VM_PC_PLOSIVE;
	if (cp_in(cp, cp_fricatives, N_OF(cp_fricatives)))
		return VM_PC_FRICATIVE;
	if (cp_in(cp, cp_approximants, N_OF(cp_approximants)))
		return VM_PC_APPROXIMANT;
	if (cp_in(cp, cp_affricates, N_OF(cp_affricates)))
		return VM_PC_AFFRICATE;
	return VM_PC_SILENCE;
}

/* A sibilant or back fricative after a plosive makes an affricate. */
static bool affricating(long cp)
{
	if (cp > 0 && cp < 0x80)
		return strchr("szSZfxX", (int)cp) != NULL;
	return cp == 0x283 || cp == 0x292 || cp == 0x255 || cp == 0x291 || cp == 0x282 ||
	       cp == 0x290 || cp == 0x3C7;
}

static enum vm_phone_class guess_class(enum vm_alphabet a, const char *s)
{
	size_t n = 0;
	while (n < GUESS_MAX && s[n])
		n++;
	enum vm_phone_class first = VM_PC_SILENCE;
	bool affricate = false;
	bool after_plosive = false;
	for (size_t i = 0; i < n;) {
		long cp = next_cp(s, n, &i);
		enum vm_phone_class c = cp_class(cp, a);
		if (c == VM_PC_VOWEL)
			return VM_PC_VOWEL;
		if (c == VM_PC_SILENCE)
			continue;
		if (first == VM_PC_SILENCE) {
			first = c;
			after_plosive = c == VM_PC_PLOSIVE;
			continue;
		}
		if (after_plosive && affricating(cp))
			affricate = true;
		after_plosive = false;
	}
	return affricate ? VM_PC_AFFRICATE : first;
}

/* ------------------------------------------------------------------------
 * Public entry points
 * ------------------------------------------------------------------------ */

static vm_phone found(int p, enum vm_phone_class *nearest)
{
	if (nearest)
		*nearest = inventory[p].cls;
	return (vm_phone)p;
}

vm_phone vm_phone_decode(enum vm_alphabet a, const char *symbol, enum vm_phone_class *nearest)
{
	if (!symbol) {
		if (nearest)
			*nearest = VM_PC_SILENCE;
		return VM_PHONE_UNKNOWN;
	}
	size_t len = 0;
	while (len < INPUT_MAX && symbol[len])
		len++;
	int p = VM_PHONE_UNKNOWN;
	if (len < INPUT_MAX) {
		const char *s = symbol;
		size_t n = len;
		while (n > 0 && ascii_space(*s)) {
			s++;
			n--;
		}
		while (n > 0 && ascii_space(s[n - 1]))
			n--;
		if (n == 0 || is_silence_label(s, n))
			return found(PH_SIL, nearest);
		switch (a) {
		case VM_ALPHA_SAMPA:
		case VM_ALPHA_XSAMPA:
			p = decode_sampa(s, n);
			break;
		case VM_ALPHA_ARPABET:
			p = decode_arpabet(s, n);
			break;
		case VM_ALPHA_IPA:
			p = decode_ipa(s, n);
			break;
		case VM_ALPHA_ESPEAK:
			p = decode_espeak(s, n);
			break;
		default:
			break;
		}
	}
	if (p != VM_PHONE_UNKNOWN)
		return found(p, nearest);
	if (nearest)
		*nearest = guess_class(a, symbol);
	return VM_PHONE_UNKNOWN;
}

static const char *const alphabet_names[VM_ALPHA_COUNT] = {
	[VM_ALPHA_SAMPA] = "sampa",
	[VM_ALPHA_XSAMPA] = "xsampa",
	[VM_ALPHA_ARPABET] = "arpabet",
	[VM_ALPHA_IPA] = "ipa",
	[VM_ALPHA_ESPEAK] = "espeak",
};

static bool streq_nocase(const char *a, const char *b)
{
	return eq_nocase(a, strlen(a), b);
}

int vm_alphabet_from_name(const char *name, enum vm_alphabet *out)
{
	if (!name || !out)
		return -EINVAL;
	for (int i = 0; i < VM_ALPHA_COUNT; i++) {
		if (streq_nocase(name, alphabet_names[i])) {
			*out = (enum vm_alphabet)i;
			return 0;
		}
	}
	if (streq_nocase(name, "x-sampa")) {
		*out = VM_ALPHA_XSAMPA;
		return 0;
	}
	return -EINVAL;
}

const char *vm_alphabet_name(enum vm_alphabet a)
{
	if ((int)a < 0 || a >= VM_ALPHA_COUNT)
		return NULL;
	return alphabet_names[a];
}

static const char *const class_names[VM_PC_COUNT] = {
	[VM_PC_SILENCE] = "silence",     [VM_PC_VOWEL] = "vowel",
	[VM_PC_DIPHTHONG] = "diphthong", [VM_PC_PLOSIVE] = "plosive",
	[VM_PC_FRICATIVE] = "fricative", [VM_PC_AFFRICATE] = "affricate",
	[VM_PC_NASAL] = "nasal",         [VM_PC_APPROXIMANT] = "approximant",
};

const char *vm_phone_class_name(enum vm_phone_class c)
{
	if ((int)c < 0 || c >= VM_PC_COUNT)
		return NULL;
	return class_names[c];
}

int vm_phone_class_from_name(const char *name, enum vm_phone_class *out)
{
	if (!name || !out)
		return -EINVAL;
	for (int i = 0; i < VM_PC_COUNT; i++) {
		if (streq_nocase(name, class_names[i])) {
			*out = (enum vm_phone_class)i;
			return 0;
		}
	}
	return -EINVAL;
}
