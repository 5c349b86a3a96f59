/* visemed — forced alignment with PocketSphinx (include/visemed/align.h).
 *
 * The search.  PocketSphinx's grammar (FSG) search, over a grammar whose
 * words are phonemes: every ARPAbet phone of the model is a dictionary word
 * of one phone ("/AA/" -> AA), and the grammar is a chain of states, one per
 * word boundary of the text, with each pronunciation of a word a path of
 * phone words from its boundary to the next and a silence self-loop at every
 * boundary (so that silence is optional between words, and before and after
 * them, but never inside a word).  The Viterbi path through it is the
 * alignment: the phone words' frames are the phonemes' times, at the
 * model's 10 ms frame step, and cross-word triphones still apply (a phone
 * word is a one-phone word, with its left and right context).  Whole-word
 * grammars would place only the words; PocketSphinx's segmentation has no
 * phone level below them.
 *
 * Why wide beams: the beam prunes against the best hypothesis of each
 * frame, and in a forced alignment that is often a wrong one: one that
 * lingers in a silence or a long phoneme while the audio goes on, and pays
 * for it only later, when it has to squeeze the rest of the text into too
 * few frames.  The right path was pruned, so that no path reached the
 * grammar's final state, in this many of the 13 espeak-ng utterances of
 * tests/test_align.c (without the dither below / with it): at
 * PocketSphinx's default beams (-beam 1e-48, -wbeam 7e-29) 11 / 5, at
 * 1e-80 7 / 2, at 1e-160 1 / 1, at 1e-300 none, at 0.024 x real time (a
 * grammar of one text has few states alive at a time; 0.06 for 96 s in one
 * call).  So the first search runs at 1e-300, and the retry without any
 * pruning at all (the exact Viterbi path, which found every one of them;
 * its cost grows with phonemes x frames, hence a budget).
 *
 * Options that matter: -remove_silence no (PocketSphinx's voice activity
 * detector would drop silent frames, and the frame numbers would no longer
 * be audio positions); -remove_noise no (its noise estimate carries over
 * from one utterance to the next, so that the same audio would align
 * differently after different calls); -bestpath no (the lattice's best
 * path may differ from the Viterbi path, and the grammar is the constraint
 * that matters here); -fsgusefiller no (its filler self-loops at every
 * state would allow silence inside words; the grammar adds its own at
 * boundaries); -allphone_ci yes for the fallback (context-dependent phone
 * loops keep some 24 000 HMMs alive a frame: 6 x real time instead of
 * 0.04).
 *
 * Dither: digital silence (exact zeros, as in espeak-ng's stop closures and
 * pauses, or any generated or gated audio) gives the front end's log
 * spectrum its floor, features nothing in the model's training looked
 * like; the silence model then wins those frames and swallows the phonemes
 * around them (on espeak-ng speech, 90th-percentile boundary errors of
 * 225 ms in one utterance, and failed searches).  A triangular dither of
 * +-16 LSB (about -74 dBFS RMS, below any microphone's noise floor) is added
 * to the 16-bit audio, from a fixed seed, so that the result stays a
 * function of the input alone.
 *
 * A text that does not match the audio still aligns (the grammar allows
 * nothing else), mostly badly: the search gives the audio's speech to the
 * silences between words.  The share of loud frames that came out as
 * silence measures that (on espeak-ng speech: at most 4.3 % with the right
 * text, 16-93 % with another sentence but one at 4.5 %), and above 10 % a
 * warning says so.
 *
 * Long audio, piece by piece: the search over a whole take fails when a
 * line of the text is missing from the audio (or the other way round),
 * and then the unpruned retry is too large and recognition would lose
 * the text everywhere.  The pieces (between pauses) are searched in
 * order, each with a grammar of its share of the words that may end at
 * any word boundary of a window, so that the next piece starts exactly
 * where this one's words ended, and that may also start later (skipping
 * words) where the previous piece failed or this one fits badly; which
 * words a result used is read back by parsing its phones as the
 * grammar's words.  On bench/recognition_corpus.sh's 62 s take with a
 * line too many in its text, every piece aligned and the extra line's 22
 * words were left out exactly (docs/BENCHMARKS.md).
 *
 * The fallback.  PocketSphinx's allphone search with the model's phone
 * language model, over the whole utterance: the phonemes heard, not the
 * text's, but timed, which is better for animation than nothing.
 *
 * Words out of the dictionary: espeak-ng's text-to-phoneme (en-us), mapped
 * from its mnemonics to ARPAbet by the table below, written for this file
 * from espeak-ng 1.51's phsource/ph_english_us and the mnemonics
 * espeak_TextToPhonemes() really returns for en-us (see tests/test_phoneme.c
 * for the list).
 */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <pocketsphinx.h>
#include <sphinxbase/ckd_alloc.h>
#include <sphinxbase/fsg_model.h>
#include <sphinxbase/glist.h>
#include <soxr.h>

#include "g2p.h"
#include "visemed/align.h"

#define MODEL_ROOT "/usr/share/pocketsphinx/model/en-us"
#define INSTALL_HINT "apt-get install pocketsphinx-en-us"
#define PS_RATE 16000.0
#define FRAME_S 0.01
/* Frame f's analysis window (25.625 ms) is centred 12.8 ms past f * 10 ms;
 * the boundary between frames f - 1 and f lies halfway between the two
 * centres, 7.8 ms past f * 10 ms. */
#define FRAME_OFFSET_S (0.5 * 410 / PS_RATE - 0.5 * FRAME_S)
/* The model's phone HMMs have three emitting states and no skip: a phoneme
 * lasts at least three frames. */
#define MIN_FRAMES 3
#define GRAMMAR "visemed-align"
#define PHONE_LOOP "visemed-phones"
/* Alternative pronunciations looked up per word: "word", "word(2)" ... */
#define MAX_ALT 16
/* Words out of the dictionary named one warning each, then counted. */
#define MAX_WORD_WARNINGS 20
/* The silence self-loop's probability at each word boundary.  The
 * decoder's -silprob (0.005) is for free speech; here the pause either is
 * there or is not, and the acoustics decide (0.001-0.5 made no difference
 * that mattered on espeak-ng speech). */
#define SILPROB 0.1
/* The probability of each word a piece's free start skips (see grammar()). */
#define SKIP_PROB 0.1
/* Peak of the triangular dither, in 16-bit steps (see the top). */
#define DITHER_LSB 16.0f
/* The exhaustive retry keeps a history entry per grammar arc and frame
 * (about 60 bytes each): at most this many, some 240 MB. */
#define EXHAUSTIVE_BUDGET 4000000.0
/* Loud frames: at most 30 dB below the 95th percentile of the frame
 * energies, above the middle between it and the 10th percentile (in noise,
 * the pauses are not loud), and above -60 dBFS (a full-scale sine's frames
 * are 87.3 dB re one 16-bit step).  Above this share of them as silence,
 * the text probably does not match the audio. */
#define LOUD_RANGE_DB 30.0
#define LOUD_MIN_DB 27.3
#define SILENT_SPEECH_WARN 0.10

/* The two searches (see the top): a beam of 0 is no pruning (PocketSphinx
 * takes log(0) as its most negative score), and a cap of -1 on active HMMs
 * none either. */
static const struct beams {
	double beam, pbeam, wbeam;
	int max_hmm;
} search_beams[2] = {
	{1e-300, 1e-300, 1e-300, 30000},
	{0, 0, 0, -1},
};

/* The model's phones (ARPAbet without stress) in the order of their ids
 * here; SIL is not one of them (it is the grammar's filler). */
static const char *const phones[] = {
	"AA", "AE", "AH", "AO", "AW", "AY", "B",  "CH", "D",  "DH", "EH", "ER", "EY",
	"F",  "G",  "HH", "IH", "IY", "JH", "K",  "L",  "M",  "N",  "NG", "OW", "OY",
	"P",  "R",  "S",  "SH", "T",  "TH", "UH", "UW", "V",  "W",  "Y",  "Z",  "ZH",
};
#define N_PHONES (sizeof phones / sizeof *phones)
#define PH_SIL ((int)N_PHONES)

struct vm_aligner {
	double rate;
	ps_decoder_t *ps;
	cmd_ln_t *config;
	float lw; /* the decoder's language weight, which FSG scores carry */
	struct vm_align_stats last;
};

/* A growing array of any element type. */
#define GROW(arr, n, cap) ((n) < (cap) ? 0 : grow_array((void **)&(arr), &(cap), sizeof *(arr)))

static int grow_array(void **p, size_t *cap, size_t size)
{
	size_t c = *cap ? 2 * *cap : 64;
	void *q = realloc(*p, c * size);
	if (!q)
		return -ENOMEM;
	*p = q;
	*cap = c;
	return 0;
}

static void say(char *why, size_t why_len, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void say(char *why, size_t why_len, const char *fmt, ...)
{
	if (!why || !why_len)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(why, why_len, fmt, ap);
	va_end(ap);
}

struct warner {
	vm_align_warn_fn fn;
	void *arg;
};

static void warn(const struct warner *w, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));
static void warn(const struct warner *w, const char *fmt, ...)
{
	if (!w->fn)
		return;
	char line[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(line, sizeof line, fmt, ap);
	va_end(ap);
	w->fn(line, w->arg);
}

static int phone_id(const char *s, size_t n)
{
	/* a dictionary may carry stress digits (AH0); the model has none */
	while (n > 1 && s[n - 1] >= '0' && s[n - 1] <= '9')
		n--;
	for (size_t i = 0; i < N_PHONES; i++)
		if (strlen(phones[i]) == n && !strncmp(phones[i], s, n))
			return (int)i;
	return -1;
}

/* ------------------------------------------------------------------------
 * Construction
 * ------------------------------------------------------------------------ */

void vm_aligner_config_init(struct vm_aligner_config *c, double sample_rate_hz)
{
	if (!c)
		return;
	*c = (struct vm_aligner_config){.sample_rate_hz = sample_rate_hz};
}

static bool is_file(const char *path)
{
	struct stat st;
	return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

int vm_aligner_new(const struct vm_aligner_config *c, struct vm_aligner **out, char *why,
		   size_t why_len)
{
	if (!c || !out) {
		say(why, why_len, "no configuration or no place for the aligner");
		return -EINVAL;
	}
	if (!isfinite(c->sample_rate_hz) || c->sample_rate_hz < 8000 || c->sample_rate_hz > 48000) {
		say(why, why_len, "sample rate %g Hz is outside 8000-48000 Hz", c->sample_rate_hz);
		return -EINVAL;
	}
	const char *dir = c->model_dir ? c->model_dir : MODEL_ROOT "/en-us";
	const char *dict = c->dict ? c->dict : MODEL_ROOT "/cmudict-en-us.dict";
	const char *lm = c->phone_lm ? c->phone_lm : MODEL_ROOT "/en-us-phone.lm.bin";
	/* PocketSphinx says only "failed" when a file is missing, and only in
	 * its log: look first, so that the reason can name the file. */
	char mdef[4096];
	snprintf(mdef, sizeof mdef, "%s/mdef", dir);
	const char *missing = !is_file(mdef)   ? mdef
			      : !is_file(dict) ? dict
			      : !is_file(lm)   ? lm
					       : NULL;
	if (missing) {
		bool ours = !c->model_dir && !c->dict && !c->phone_lm;
		say(why, why_len, "no speech model: %s is missing%s", missing,
		    ours ? " (" INSTALL_HINT ")" : "");
		return -ENOENT;
	}

	struct vm_aligner *a = calloc(1, sizeof *a);
	if (!a) {
		say(why, why_len, "out of memory");
		return -ENOMEM;
	}
	a->rate = c->sample_rate_hz;
	/* The log goes nowhere: PocketSphinx logs every utterance at length
	 * on stderr, which is the command line's own channel. */
	a->config =
	    cmd_ln_init(NULL, ps_args(), TRUE, "-hmm", dir, "-dict", dict, "-logfn", "/dev/null",
			"-remove_silence", "no", "-remove_noise", "no", "-bestpath", "no",
			"-fsgusefiller", "no", "-allphone_ci", "yes", "-samprate", "16000", NULL);
	if (a->config)
		a->ps = ps_init(a->config);
	if (!a->ps) {
		say(why, why_len, "PocketSphinx could not load the model %s with dictionary %s",
		    dir, dict);
		vm_aligner_free(a);
		return -EIO;
	}
	a->lw = cmd_ln_float32_r(a->config, "-lw");
	for (size_t i = 0; i < N_PHONES; i++) {
		char word[8];
		snprintf(word, sizeof word, "/%s/", phones[i]);
		if (ps_add_word(a->ps, word, phones[i], FALSE) < 0) {
			say(why, why_len, "the model %s lacks the phone %s", dir, phones[i]);
			vm_aligner_free(a);
			return -EIO;
		}
	}
	/* The fallback's search is made now, at the default beams (a search
	 * reads them when it is made). */
	if (ps_set_allphone_file(a->ps, PHONE_LOOP, lm) < 0) {
		say(why, why_len, "PocketSphinx could not load the phone language model %s", lm);
		vm_aligner_free(a);
		return -EIO;
	}
	*out = a;
	return 0;
}

void vm_aligner_free(struct vm_aligner *a)
{
	if (!a)
		return;
	if (a->ps)
		ps_free(a->ps);
	if (a->config)
		cmd_ln_free_r(a->config);
	free(a);
}

void vm_aligner_stats(const struct vm_aligner *a, struct vm_align_stats *out)
{
	if (!out)
		return;
	*out = a ? a->last : (struct vm_align_stats){0};
}

/* ------------------------------------------------------------------------
 * Text -> words -> pronunciations
 * ------------------------------------------------------------------------ */

struct span {
	size_t at, n;
};

/* Every pronunciation's phone ids one after the other; a pronunciation is a
 * span of ph, a word a span of pron. */
struct lexicon {
	uint8_t *ph;
	size_t n_ph, cap_ph;
	struct span *pron;
	size_t n_pron, cap_pron;
	struct span *word;
	size_t n_word, cap_word;
	size_t min_phones; /* the shortest path's */
	/* words out of the dictionary */
	size_t guessed, skipped, warned;
	char skipped_list[160];
	bool espeak_voice; /* en-us selected for this call */
	bool oom;
};

static void lexicon_free(struct lexicon *l)
{
	free(l->ph);
	free(l->pron);
	free(l->word);
}

/* Adds a pronunciation to the word being built (the last of l->word),
 * unless it repeats one it has. */
static void add_pron(struct lexicon *l, const uint8_t *ph, size_t n)
{
	struct span *w = &l->word[l->n_word - 1];
	for (size_t i = w->at; i < w->at + w->n; i++)
		if (l->pron[i].n == n && !memcmp(l->ph + l->pron[i].at, ph, n))
			return;
	if (GROW(l->pron, l->n_pron, l->cap_pron) < 0) {
		l->oom = true;
		return;
	}
	while (l->n_ph + n > l->cap_ph)
		if (grow_array((void **)&l->ph, &l->cap_ph, sizeof *l->ph) < 0) {
			l->oom = true;
			return;
		}
	/* ph is the caller's own buffer, never l->ph, which may have moved */
	memcpy(l->ph + l->n_ph, ph, n);
	l->pron[l->n_pron++] = (struct span){l->n_ph, n};
	l->n_ph += n;
	w->n++;
}

static bool begin_word(struct lexicon *l)
{
	if (GROW(l->word, l->n_word, l->cap_word) < 0) {
		l->oom = true;
		return false;
	}
	l->word[l->n_word++] = (struct span){l->n_pron, 0};
	return true;
}

/* Drops the word being built if it got no pronunciation. */
static bool end_word(struct lexicon *l)
{
	struct span *w = &l->word[l->n_word - 1];
	if (w->n)
		return true;
	l->n_word--;
	return false;
}

/* A dictionary entry "HH AH L OW" as phone ids; false when it names a phone
 * the model lacks. */
static bool parse_pron(const char *s, uint8_t *ph, size_t cap, size_t *n)
{
	*n = 0;
	while (*s) {
		while (*s == ' ' || *s == '\t')
			s++;
		if (!*s)
			break;
		size_t len = strcspn(s, " \t");
		int id = phone_id(s, len);
		if (id < 0 || *n == cap)
			return false;
		ph[(*n)++] = (uint8_t)id;
		s += len;
	}
	return *n > 0;
}

/* The dictionary's pronunciations of `w` (already lower case), every
 * alternative; false when it has none.  Dictionaries in upper case are
 * tried too. */
static bool lookup(struct vm_aligner *a, struct lexicon *l, const char *w)
{
	char key[256 + 8];
	char upper[256];
	size_t len = strlen(w);
	if (len >= sizeof upper)
		return false;
	for (size_t i = 0; i <= len; i++)
		upper[i] = (w[i] >= 'a' && w[i] <= 'z') ? (char)(w[i] - 'a' + 'A') : w[i];
	const char *forms[2] = {w, upper};
	for (int f = 0; f < (strcmp(w, upper) ? 2 : 1); f++) {
		if (!begin_word(l))
			return false;
		for (int alt = 1; alt <= MAX_ALT; alt++) {
			if (alt == 1)
				snprintf(key, sizeof key, "%s", forms[f]);
			else
				snprintf(key, sizeof key, "%s(%d)", forms[f], alt);
			char *p = ps_lookup_word(a->ps, key);
			if (!p)
				break;
			uint8_t ph[64];
			size_t n;
			if (parse_pron(p, ph, sizeof ph, &n))
				add_pron(l, ph, n);
			ckd_free(p);
		}
		if (end_word(l))
			return true;
	}
	return false;
}

#ifdef VM_ALIGN_ESPEAK
/* espeak-ng's en-us mnemonics (stress marks removed) and the ARPAbet
 * phonemes the US model knows them as, one or two.  Pauses give nothing.
 * The choices: the tap t# and the glottal stop ? are T (CMUdict writes T
 * where espeak-ng taps or glottalises); syllabic l and n are AH L and AH N
 * (CMUdict's "little" L IH T AH L, "button" B AH T AH N); the r-coloured
 * vowels and triphthongs are the vowel and R or ER as CMUdict writes them;
 * x (loch) is K, the nearest English phone. */
static const struct espeak_map {
	const char *mnemonic;
	const char *arpabet;
} espeak_arpabet[] = {
	{"0", "AA"},      {"3", "ER"},      {"3:", "ER"},     {";", "Y"},       {"?", "T"},
	{"@", "AH"},      {"@-", "AH"},     {"@2", "AH"},     {"@5", "AH L"},   {"@L", "AH L"},
	{"A:", "AA"},     {"A@", "AA R"},   {"A~", "AA"},     {"D", "DH"},      {"E", "EH"},
	{"I", "IH"},      {"I#", "IH"},     {"I2", "IH"},     {"IR", "IH R"},   {"N", "NG"},
	{"O", "AO"},      {"O2", "AO"},     {"O:", "AO"},     {"O@", "AO R"},   {"OI", "OY"},
	{"S", "SH"},      {"T", "TH"},      {"U", "UH"},      {"U@", "UH R"},   {"V", "AH"},
	{"VR", "AH R"},   {"Z", "ZH"},      {"a", "AE"},      {"a#", "AH"},     {"aI", "AY"},
	{"aI2", "AY"},    {"aI3", "AY ER"}, {"aI@", "AY ER"}, {"aU", "AW"},     {"aa", "AE"},
	{"b", "B"},       {"d", "D"},       {"dZ", "JH"},     {"e@", "EH R"},   {"eI", "EY"},
	{"f", "F"},       {"g", "G"},       {"h", "HH"},      {"i", "IY"},      {"i:", "IY"},
	{"i@", "IY AH"},  {"i@3", "IH R"},  {"j", "Y"},       {"k", "K"},       {"l", "L"},
	{"m", "M"},       {"n", "N"},       {"n-", "AH N"},   {"o@", "AO R"},   {"oU", "OW"},
	{"p", "P"},       {"r", "R"},       {"r-", "R"},      {"s", "S"},       {"t", "T"},
	{"t#", "T"},      {"t2", "T"},      {"t[", "T"},      {"tS", "CH"},     {"u:", "UW"},
	{"v", "V"},       {"w", "W"},       {"w#", "W"},      {"x", "K"},       {"z", "Z"},
};

/* Appends the ARPAbet of one mnemonic; false for one the table lacks. */
static bool espeak_to_arpabet(const char *m, size_t len, uint8_t *ph, size_t cap, size_t *n)
{
	/* stress and length marks that espeak-ng writes before or in a
	 * mnemonic */
	char buf[16];
	size_t k = 0;
	for (size_t i = 0; i < len && k + 1 < sizeof buf; i++)
		if (m[i] != '\'' && m[i] != ',' && m[i] != '%' && m[i] != '=')
			buf[k++] = m[i];
	buf[k] = '\0';
	if (!k || buf[0] == '_')
		return true; /* a pause */
	for (size_t i = 0; i < sizeof espeak_arpabet / sizeof *espeak_arpabet; i++) {
		if (strcmp(espeak_arpabet[i].mnemonic, buf))
			continue;
		const char *s = espeak_arpabet[i].arpabet;
		while (*s) {
			size_t l = strcspn(s, " ");
			int id = phone_id(s, l);
			/* r- after an r-coloured vowel adds nothing (aI3 r-) */
			bool repeat = id == phone_id("R", 1) && *n &&
				      (ph[*n - 1] == id || ph[*n - 1] == phone_id("ER", 2));
			if (id >= 0 && !repeat && *n < cap)
				ph[(*n)++] = (uint8_t)id;
			s += l;
			while (*s == ' ')
				s++;
		}
		return true;
	}
	return false;
}

/* espeak-ng's pronunciation of `w` (g2p.h) as phone ids, and its mnemonics
 * in `shown` for the warning; false when espeak-ng gives nothing usable.
 * *voice_set: en-us is selected (once a call: selecting reads the voice's
 * files). */
static bool espeak_pronounce(const char *w, uint8_t *ph, size_t cap, size_t *n, char *shown,
			     size_t shown_len, bool *voice_set)
{
	*n = 0;
	if (vm_g2p_espeak(w, "en-us", voice_set, shown, shown_len) <= 0)
		return false;
	for (const char *s = shown; *s;) {
		while (*s == ' ')
			s++;
		size_t len = strcspn(s, " ");
		if (len)
			espeak_to_arpabet(s, len, ph, cap, n);
		s += len;
	}
	return *n > 0;
}
#endif

static void note_skipped(struct lexicon *l, const char *w)
{
	l->skipped++;
	size_t used = strlen(l->skipped_list);
	if (used + strlen(w) + 6 < sizeof l->skipped_list)
		snprintf(l->skipped_list + used, sizeof l->skipped_list - used, "%s%s",
			 used ? ", " : "", w);
	else if (!strstr(l->skipped_list, "..."))
		snprintf(l->skipped_list + used, sizeof l->skipped_list - used, ", ...");
}

/* A word out of the dictionary: espeak-ng's pronunciation or nothing. */
static void guess(struct vm_aligner *a, struct lexicon *l, const char *w, const struct warner *wr)
{
#ifdef VM_ALIGN_ESPEAK
	uint8_t ph[128];
	size_t n;
	char shown[256];
	if (espeak_pronounce(w, ph, sizeof ph, &n, shown, sizeof shown, &l->espeak_voice) &&
	    begin_word(l)) {
		add_pron(l, ph, n);
		end_word(l);
		l->guessed++;
		if (l->warned++ < MAX_WORD_WARNINGS) {
			char arpa[512] = "";
			size_t used = 0;
			for (size_t i = 0; i < n && used + 4 < sizeof arpa; i++)
				used += (size_t)snprintf(arpa + used, sizeof arpa - used, "%s%s",
							 i ? " " : "", phones[ph[i]]);
			warn(wr,
			     "word '%s' is not in the dictionary: espeak-ng's pronunciation [%s] "
			     "as %s",
			     w, shown, arpa);
		}
		return;
	}
	note_skipped(l, w);
	if (l->warned++ < MAX_WORD_WARNINGS)
		warn(wr,
		     "word '%s' is not in the dictionary and espeak-ng has no pronunciation for "
		     "it: skipped",
		     w);
#else
	(void)a;
	note_skipped(l, w);
	if (l->warned++ < MAX_WORD_WARNINGS)
		warn(wr,
		     "word '%s' is not in the dictionary: skipped (this build has no espeak-ng "
		     "to pronounce it)",
		     w);
#endif
}

static void add_token(struct vm_aligner *a, struct lexicon *l, char *w, const struct warner *wr)
{
	if (lookup(a, l, w) || l->oom)
		return;
	/* "well-known" as one word if the dictionary has it, else its parts */
	if (strchr(w, '-')) {
		char *save = NULL;
		for (char *part = strtok_r(w, "-", &save); part; part = strtok_r(NULL, "-", &save))
			if (*part && !lookup(a, l, part) && !l->oom)
				guess(a, l, part, wr);
		return;
	}
	guess(a, l, w, wr);
}

static bool word_byte(unsigned char c)
{
	return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
	       c == '\'' || c == '-' || c >= 0x80;
}

/* Returns the number of words of the text (found or not). */
static size_t read_text(struct vm_aligner *a, const char *text, struct lexicon *l,
			const struct warner *wr)
{
	size_t words = 0;
	const unsigned char *p = (const unsigned char *)text;
	char w[256];
	while (*p && !l->oom) {
		while (*p && !word_byte(*p))
			p++;
		const unsigned char *start = p;
		while (*p && word_byte(*p))
			p++;
		/* apostrophes and hyphens only inside a word */
		const unsigned char *end = p;
		while (start < end && (*start == '\'' || *start == '-'))
			start++;
		while (end > start && (end[-1] == '\'' || end[-1] == '-'))
			end--;
		if (start == end)
			continue;
		size_t len = (size_t)(end - start);
		if (len >= sizeof w) {
			/* no dictionary has such a word; no pronunciation either */
			words++;
			note_skipped(l, "(a very long word)");
			if (l->warned++ < MAX_WORD_WARNINGS)
				warn(wr, "a word of %zu characters: skipped", len);
			continue;
		}
		for (size_t i = 0; i < len; i++)
			w[i] = (start[i] >= 'A' && start[i] <= 'Z') ? (char)(start[i] - 'A' + 'a')
								    : (char)start[i];
		w[len] = '\0';
		words++;
		add_token(a, l, w, wr);
	}
	if (l->warned > MAX_WORD_WARNINGS)
		warn(wr, "%zu more words not in the dictionary", l->warned - MAX_WORD_WARNINGS);
	/* the shortest path through the words */
	l->min_phones = 0;
	for (size_t i = 0; i < l->n_word; i++) {
		size_t m = SIZE_MAX;
		for (size_t k = l->word[i].at; k < l->word[i].at + l->word[i].n; k++)
			m = l->pron[k].n < m ? l->pron[k].n : m;
		l->min_phones += m;
	}
	return words;
}

/* ------------------------------------------------------------------------
 * Audio
 * ------------------------------------------------------------------------ */

/* The audio at 16 kHz, 16-bit, as the model wants it. */
static int to_model_rate(double rate, const float *x, size_t n, int16_t **out, size_t *n_out)
{
	float *y = NULL, *clean = NULL;
	const float *src = x;
	size_t m = n;
	/* NaN and infinities are no sound; through the resampler's filter a
	 * NaN would silence its neighbours too */
	for (size_t i = 0; i < n && !clean; i++)
		if (!isfinite(x[i])) {
			clean = malloc(n * sizeof *clean);
			if (!clean)
				return -ENOMEM;
			for (size_t k = 0; k < n; k++)
				clean[k] = isfinite(x[k]) ? x[k] : 0.0f;
			x = clean;
		}
	src = x;
	if (rate != PS_RATE) {
		m = (size_t)((double)n * PS_RATE / rate + 0.5);
		y = malloc((m ? m : 1) * sizeof *y);
		if (!y) {
			free(clean);
			return -ENOMEM;
		}
		soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
		soxr_quality_spec_t q = soxr_quality_spec(SOXR_HQ, 0);
		size_t done = 0;
		soxr_error_t e =
		    soxr_oneshot(rate, PS_RATE, 1, x, n, NULL, y, m, &done, &io, &q, NULL);
		if (e) {
			free(y);
			free(clean);
			return -ENOMEM;
		}
		m = done;
		src = y;
	}
	int16_t *s = malloc((m ? m : 1) * sizeof *s);
	if (!s) {
		free(y);
		free(clean);
		return -ENOMEM;
	}
	uint32_t seed = 0x9e3779b9u; /* the same dither for every call */
	const float scale = 32767.0f - DITHER_LSB;
	for (size_t i = 0; i < m; i++) {
		float v = src[i];
		v = v > 1.0f ? 1.0f : v < -1.0f ? -1.0f : v;
		/* triangular: the difference of two uniform numbers in [0, 1) */
		seed = seed * 1664525u + 1013904223u;
		float u1 = (float)(seed >> 8) / 16777216.0f;
		seed = seed * 1664525u + 1013904223u;
		float u2 = (float)(seed >> 8) / 16777216.0f;
		s[i] = (int16_t)lrintf(v * scale + DITHER_LSB * (u1 - u2));
	}
	free(y);
	free(clean);
	*out = s;
	*n_out = m;
	return 0;
}

/* ------------------------------------------------------------------------
 * Searches
 * ------------------------------------------------------------------------ */

/* Which words a grammar holds and where its paths may start and end: the
 * words [w0, w1) of the text, entered at any word boundary in
 * [w0, start_hi] and left at any in [end_lo, w1] (null transitions from
 * the start state and to the final state).  The whole text, from its first
 * word to its last: {0, n_word, 0, n_word}. */
struct range {
	size_t w0, w1, start_hi, end_lo;
};

/* The grammar of the words of r (see the top of the file). */
static fsg_model_t *grammar(struct vm_aligner *a, const struct lexicon *l, const struct range *r)
{
	/* states: one per word boundary, the inner states of every
	 * pronunciation's path, and a final state of its own when the path
	 * may end at more than one boundary */
	size_t n_bound = r->w1 - r->w0 + 1;
	bool free_end = r->end_lo < r->w1;
	size_t n_state = n_bound + free_end;
	for (size_t i = r->w0; i < r->w1; i++)
		for (size_t k = l->word[i].at; k < l->word[i].at + l->word[i].n; k++)
			n_state += l->pron[k].n - 1;
	if (n_state > INT32_MAX)
		return NULL;
	fsg_model_t *fsg = fsg_model_init(GRAMMAR, ps_get_logmath(a->ps), a->lw, (int32)n_state);
	if (!fsg)
		return NULL;
	int32 wid[N_PHONES];
	for (size_t i = 0; i < N_PHONES; i++) {
		char word[8];
		snprintf(word, sizeof word, "/%s/", phones[i]);
		wid[i] = fsg_model_word_add(fsg, word);
	}
	int32 next = (int32)(n_bound + free_end); /* the first inner state */
	for (size_t i = r->w0; i < r->w1; i++) {
		const struct span *w = &l->word[i];
		for (size_t k = w->at; k < w->at + w->n; k++) {
			const uint8_t *ph = l->ph + l->pron[k].at;
			size_t n = l->pron[k].n;
			int32 from = (int32)(i - r->w0);
			for (size_t j = 0; j < n; j++) {
				int32 to = j + 1 == n ? (int32)(i - r->w0) + 1 : next++;
				/* probability 1: the acoustics choose between
				 * pronunciations */
				fsg_model_trans_add(fsg, from, to, 0, wid[ph[j]]);
				from = to;
			}
		}
	}
	for (size_t i = 0; i < n_bound; i++)
		fsg_model_add_silence(fsg, "<sil>", (int32)i, SILPROB);
	fsg->start_state = 0;
	fsg->final_state = (int32)(n_bound - 1);
	if (r->start_hi > r->w0 || free_end) {
		/* where the words end is the acoustics' choice; skipping words
		 * at the start costs SKIP_PROB a word, so that only words the
		 * audio lacks are skipped, not one that merely fits badly */
		int32 skip = (int32)(logmath_log(ps_get_logmath(a->ps), SKIP_PROB) * a->lw);
		for (size_t j = r->w0 + 1; j <= r->start_hi && j <= r->w1; j++)
			fsg_model_null_trans_add(fsg, 0, (int32)(j - r->w0),
						 skip * (int32)(j - r->w0));
		if (free_end) {
			fsg->final_state = (int32)n_bound;
			for (size_t j = r->end_lo; j <= r->w1; j++)
				fsg_model_null_trans_add(fsg, (int32)(j - r->w0), (int32)n_bound, 0);
		}
		glist_free(fsg_model_null_trans_closure(fsg, NULL));
	}
	return fsg;
}

struct seg {
	int ph;	    /* phone id, or PH_SIL */
	int sf, ef; /* first and last frame, inclusive */
};

struct segs {
	struct seg *v;
	size_t n, cap;
};

/* A segment's word as a phone id: the grammar's "/AA/", the phone loop's
 * "AA"; silence and the model's noises are silence. */
static int seg_phone(const char *w)
{
	size_t len = strlen(w);
	if (len > 2 && w[0] == '/' && w[len - 1] == '/')
		return phone_id(w + 1, len - 2) >= 0 ? phone_id(w + 1, len - 2) : PH_SIL;
	int id = phone_id(w, len);
	return id >= 0 ? id : PH_SIL;
}

/* Decodes the whole utterance with the active search.  1 with the
 * segments, 0 when the search found no result, -EIO or -ENOMEM. */
static int decode(struct vm_aligner *a, const int16_t *pcm, size_t n, struct segs *s)
{
	s->n = 0;
	/* A new stream each time: the front end's noise statistics (for its
	 * voice activity decision, which decides whether the last, partial
	 * frame counts and so moves the cepstral mean) would otherwise carry
	 * over from the previous call. */
	ps_start_stream(a->ps);
	if (ps_start_utt(a->ps) < 0)
		return -EIO;
	/* full_utt: the whole utterance at once, so that the cepstral mean is
	 * the utterance's own, whatever came before */
	int r = ps_process_raw(a->ps, pcm, n, FALSE, TRUE);
	if (ps_end_utt(a->ps) < 0 || r < 0)
		return -EIO;
	for (ps_seg_t *it = ps_seg_iter(a->ps); it; it = ps_seg_next(it)) {
		if (GROW(s->v, s->n, s->cap) < 0) {
			ps_seg_free(it);
			return -ENOMEM;
		}
		struct seg *g = &s->v[s->n++];
		g->ph = seg_phone(ps_seg_word(it));
		ps_seg_frames(it, &g->sf, &g->ef);
	}
	return s->n > 0;
}

static int align_grammar(struct vm_aligner *a, const struct lexicon *l, const struct range *g,
			 const struct beams *b, const int16_t *pcm, size_t n, struct segs *s)
{
	fsg_model_t *fsg = grammar(a, l, g);
	if (!fsg)
		return -ENOMEM;
	cmd_ln_set_float_r(a->config, "-beam", b->beam);
	cmd_ln_set_float_r(a->config, "-pbeam", b->pbeam);
	cmd_ln_set_float_r(a->config, "-wbeam", b->wbeam);
	cmd_ln_set_int_r(a->config, "-maxhmmpf", b->max_hmm);
	/* The phone loop becomes active first: replacing the active search
	 * would leave the decoder pointing at the freed one. */
	ps_set_search(a->ps, PHONE_LOOP);
	int r = ps_set_fsg(a->ps, GRAMMAR, fsg);
	fsg_model_free(fsg); /* the search holds its own reference */
	if (r < 0 || ps_set_search(a->ps, GRAMMAR) < 0)
		return -EIO;
	r = decode(a, pcm, n, s);
	ps_set_search(a->ps, PHONE_LOOP);
	/* the grammar's search and its lextree go now, not at the next call */
	ps_unset_search(a->ps, GRAMMAR);
	return r;
}

static int recognise(struct vm_aligner *a, const int16_t *pcm, size_t n, struct segs *s)
{
	if (ps_set_search(a->ps, PHONE_LOOP) < 0)
		return -EIO;
	return decode(a, pcm, n, s);
}

/* The segments as the result: times in seconds, silences merged, no gap,
 * from 0 to the end of the audio. */
static int result(const struct segs *s, double dur, struct vm_recognised **out, size_t *n_out)
{
	struct vm_recognised *v = calloc(s->n + 1, sizeof *v);
	if (!v)
		return -ENOMEM;
	size_t m = 0;
	for (size_t i = 0; i < s->n; i++) {
		const struct seg *g = &s->v[i];
		double t0 = m ? v[m - 1].end_s : 0.0;
		double t1 = (g->ef + 1) * FRAME_S + FRAME_OFFSET_S;
		t1 = t1 < dur ? t1 : dur;
		if (i + 1 == s->n)
			t1 = dur; /* the frames stop short of the last samples */
		if (t1 <= t0)
			continue;
		if (m && g->ph == PH_SIL && !strcmp(v[m - 1].symbol, "SIL")) {
			v[m - 1].end_s = t1;
			continue;
		}
		struct vm_recognised *r = &v[m++];
		snprintf(r->symbol, sizeof r->symbol, "%s",
			 g->ph == PH_SIL ? "SIL" : phones[g->ph]);
		r->start_s = t0;
		r->end_s = t1;
		r->known_s = dur;
	}
	if (!m) {
		/* no segment at all (a search that gave only empty ones) */
		snprintf(v[0].symbol, sizeof v[0].symbol, "SIL");
		v[0].end_s = v[0].known_s = dur;
		m = 1;
	}
	*out = v;
	*n_out = m;
	return 0;
}

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

/* The energy of each 10 ms frame (dB re one 16-bit step) and the level
 * above which a frame is loud (see LOUD_RANGE_DB); no frames (db NULL)
 * for audio of less than 10.  -ENOMEM. */
struct loudness {
	float *db;
	size_t nf;
	float floor_db;
};

static int loudness_of(const int16_t *pcm, size_t m, struct loudness *L)
{
	*L = (struct loudness){0};
	size_t nf = m / 160;
	if (nf < 10)
		return 0;
	float *e = malloc(2 * nf * sizeof *e);
	if (!e)
		return -ENOMEM;
	float *sorted = e + nf;
	for (size_t f = 0; f < nf; f++) {
		double acc = 0.0;
		for (size_t k = 0; k < 160; k++)
			acc += (double)pcm[f * 160 + k] * pcm[f * 160 + k];
		e[f] = (float)(10.0 * log10(acc / 160.0 + 1.0));
		sorted[f] = e[f];
	}
	qsort(sorted, nf, sizeof *sorted, cmp_float);
	float hi = sorted[(size_t)(0.95 * (double)(nf - 1))];
	float lo = sorted[(size_t)(0.10 * (double)(nf - 1))];
	float floor_db = hi - (float)LOUD_RANGE_DB;
	floor_db = floor_db > 0.5f * (hi + lo) ? floor_db : 0.5f * (hi + lo);
	floor_db = floor_db > (float)LOUD_MIN_DB ? floor_db : (float)LOUD_MIN_DB;
	*L = (struct loudness){e, nf, floor_db};
	return 0;
}

/* The share of loud frames that the segments (their frames off frames
 * into the audio) call silence; 0 without frames, -1 when no frame is
 * loud. */
static double silent_speech(const struct loudness *L, const struct segs *s, int off)
{
	if (!L->db)
		return 0.0;
	size_t loud = 0, silent = 0;
	for (size_t i = 0; i < s->n; i++)
		for (int f = s->v[i].sf + off; f <= s->v[i].ef + off; f++)
			if (f >= 0 && (size_t)f < L->nf && L->db[f] > L->floor_db) {
				loud++;
				silent += s->v[i].ph == PH_SIL;
			}
	return loud ? (double)silent / (double)loud : -1.0;
}

/* ------------------------------------------------------------------------
 * Piece by piece (align.h, 4.)
 * ------------------------------------------------------------------------ */

/* Audio this long whose whole-file search failed is aligned piece by
 * piece, when it has pauses: shorter audio gets the unpruned retry, which
 * found every path on the short utterances of tests/test_align.c. */
#define PIECES_MIN_S 20.0
/* Audio this long with pauses goes piece by piece at once: the whole-file
 * search costs more the longer the text (0.046 x real time for 62 s of
 * bench/recognition_corpus.sh's long item, against 0.027 piece by piece,
 * whose frames agree as well with the truth: class 0.807 against 0.796),
 * and when it fails, both together cost 0.07-0.08 x. */
#define PIECES_FIRST_S 40.0
/* A pause: this many frames in a row not loud (0.3 s; a stop's closure is
 * at most some 0.15 s), cut in its middle, so that no word is cut. */
#define PAUSE_FRAMES 30
/* Pieces of at least 1.5 s: a few words each, enough speech for the
 * cepstral mean of the piece's own search, and short enough that a line
 * of a take is a piece of its own where it has a pause before and after
 * (a line the audio lacks then falls between two pieces, where a free
 * start skips it). */
#define PIECE_MIN_FRAMES 150
/* A piece whose alignment calls silence more than this share of its loud
 * frames may have the wrong words (the right ones stay below 0.09 on the
 * long takes of tests/test_align.c and bench/recognition_corpus.sh; the
 * take's fifth line given the next line's words came out at 0.18): its
 * start is freed too, and the better fit of the two kept. */
#define PIECE_POOR 0.10
/* Above this share even with a free start, the words found do not match
 * the piece's speech (it is speech the text lacks): its phonemes are
 * recognised, and its words left to the next piece. */
#define PIECE_BAD 0.5
/* A free start that skips words must fit well: below this share (on the
 * long take of tests/test_align.c, the right words fit at 0-0.08, the next
 * line's words skipped into a line the text lacks at 0.20). */
#define PIECE_SKIP_FIT 0.15
/* The window of word counts around a piece's share of the text (see
 * piece_range()). */
#define SLACK_WORDS 4
/* A piece's result that leaves more than 0.2 s of loud frames after its
 * last phoneme is searched again with more words, up to 4 times. */
#define TAIL_FRAMES 20
#define MAX_EXTEND 4

struct piece {
	size_t f0, f1; /* frames [f0, f1) of the audio */
	size_t loud;   /* its loud frames */
};

/* The audio cut in the middle of its pauses; the number of pieces or
 * -ENOMEM. */
static int find_pieces(const struct loudness *L, struct piece **out)
{
	*out = NULL;
	if (!L->db)
		return 0;
	size_t n = 0, cap = 0, last_cut = 0;
	struct piece *pc = NULL;
	for (size_t f = 0; f < L->nf;) {
		if (L->db[f] > L->floor_db) {
			f++;
			continue;
		}
		size_t run = f;
		while (f < L->nf && L->db[f] <= L->floor_db)
			f++;
		size_t cut = (run + f) / 2;
		if (f - run < PAUSE_FRAMES || cut - last_cut < PIECE_MIN_FRAMES ||
		    L->nf - cut < PIECE_MIN_FRAMES)
			continue;
		if (GROW(pc, n, cap) < 0) {
			free(pc);
			return -ENOMEM;
		}
		pc[n++] = (struct piece){last_cut, cut, 0};
		last_cut = cut;
	}
	if (GROW(pc, n, cap) < 0) {
		free(pc);
		return -ENOMEM;
	}
	pc[n++] = (struct piece){last_cut, L->nf, 0};
	for (size_t k = 0; k < n; k++)
		for (size_t f = pc[k].f0; f < pc[k].f1; f++)
			pc[k].loud += L->db[f] > L->floor_db;
	*out = pc;
	return n > INT32_MAX ? -ENOMEM : (int)n;
}

/* The words a search's segments spell: their phones (silence left out)
 * parsed as words of g, from a start in [w0, start_hi] to an end in
 * [end_lo, w1].  1 with the first such start and end, 0 when they spell
 * none, -ENOMEM. */
static int words_spelt(const struct lexicon *l, const struct range *g, const struct segs *s,
		       size_t *start, size_t *end)
{
	size_t np = 0;
	for (size_t i = 0; i < s->n; i++)
		np += s->v[i].ph != PH_SIL;
	size_t nb = g->w1 - g->w0 + 1, row = np + 1;
	uint8_t *ph = malloc(np ? np : 1);
	/* from[j * row + p]: 1 + the start of a parse of the phones [0, p) that
	 * ends at boundary w0 + j; 0 for none */
	size_t *from = calloc(nb * row, sizeof *from);
	if (!ph || !from) {
		free(ph);
		free(from);
		return -ENOMEM;
	}
	np = 0;
	for (size_t i = 0; i < s->n; i++)
		if (s->v[i].ph != PH_SIL)
			ph[np++] = (uint8_t)s->v[i].ph;
	for (size_t j = 0; g->w0 + j <= g->start_hi && j < nb; j++)
		from[j * row] = g->w0 + j + 1;
	for (size_t j = 0; j + 1 < nb; j++) {
		const struct span *w = &l->word[g->w0 + j];
		for (size_t p = 0; p <= np; p++) {
			if (!from[j * row + p])
				continue;
			for (size_t k = w->at; k < w->at + w->n; k++) {
				size_t len = l->pron[k].n;
				if (p + len > np || from[(j + 1) * row + p + len] ||
				    memcmp(ph + p, l->ph + l->pron[k].at, len))
					continue;
				from[(j + 1) * row + p + len] = from[j * row + p];
			}
		}
	}
	int r = 0;
	for (size_t j = g->end_lo - g->w0; j < nb && !r; j++)
		if (from[j * row + np]) {
			*start = from[j * row + np] - 1;
			*end = g->w0 + j;
			r = 1;
		}
	free(ph);
	free(from);
	return r;
}

/* The grammar of a piece whose words start in [s_lo, s_hi] and number
 * about `want`: from half as many to twice as many and SLACK_WORDS more
 * (speakers' rates differ by that much: espeak-ng's voices of the corpus
 * speak 130-280 words a minute); the last piece's end at the text's end
 * when fixed_end. */
static struct range piece_range(size_t s_lo, size_t s_hi, size_t want, size_t words, bool last,
				bool fixed_end)
{
	struct range g = {s_lo, 0, s_hi, 0};
	size_t lo = s_lo + (want / 2 ? want / 2 : 1);
	size_t hi = s_hi + 2 * want + SLACK_WORDS;
	g.w1 = last || hi > words ? words : hi;
	g.end_lo = fixed_end ? words : lo < g.w1 ? lo : g.w1;
	if (g.start_hi >= g.w1)
		g.start_hi = g.w1 - 1;
	return g;
}

static size_t range_phones(const struct lexicon *l, const struct range *g)
{
	size_t n = 0;
	for (size_t i = g->w0; i < g->w1; i++)
		for (size_t k = l->word[i].at; k < l->word[i].at + l->word[i].n; k++)
			n += l->pron[k].n;
	return n;
}

/* Appends src's segments, `off` frames later, to dst. */
static int append_segs(struct segs *dst, const struct segs *src, int off)
{
	for (size_t i = 0; i < src->n; i++) {
		if (GROW(dst->v, dst->n, dst->cap) < 0)
			return -ENOMEM;
		struct seg g = src->v[i];
		g.sf += off;
		g.ef += off;
		dst->v[dst->n++] = g;
	}
	return 0;
}

/* One search of a piece, frames [off, ...) of the audio: its segments in
 * *s, the words they spell, [*s0, *s1), the share of its loud frames they
 * call silence, and its loud frames after the last phoneme.  1, 0 for no
 * path (or one that spells no words of g), -EIO or -ENOMEM. */
static int search_piece(struct vm_aligner *a, const struct lexicon *l, const struct range *g,
			const struct beams *b, const int16_t *x, size_t nx, const struct loudness *L,
			int off, struct segs *s, size_t *s0, size_t *s1, double *sil, size_t *tail)
{
	int r = align_grammar(a, l, g, b, x, nx, s);
	if (r <= 0 || (r = words_spelt(l, g, s, s0, s1)) <= 0)
		return r;
	*sil = silent_speech(L, s, off);
	*sil = *sil < 0.0 ? 0.0 : *sil;
	int end = -1;
	for (size_t i = 0; i < s->n; i++)
		if (s->v[i].ph != PH_SIL)
			end = s->v[i].ef;
	*tail = 0;
	for (size_t f = (size_t)(off + end + 1); f < (size_t)off + nx / 160 && f < L->nf; f++)
		*tail += L->db[f] > L->floor_db;
	return 1;
}

/* Aligns the words of l piece after piece (align.h, 4.); the segments of
 * the whole audio in *out.  1, or -EIO / -ENOMEM. */
static int align_pieces(struct vm_aligner *a, const struct lexicon *l, const int16_t *pcm, size_t m,
			const struct loudness *L, const struct piece *pc, size_t n_pc,
			struct segs *out, struct vm_align_stats *st, const struct warner *wr)
{
	const size_t words = l->n_word;
	size_t loud_all = 0, last = 0;
	for (size_t k = 0; k < n_pc; k++) {
		loud_all += pc[k].loud;
		if (pc[k].loud)
			last = k;
	}
	struct segs cand[2] = {{0}}, ext = {0}, *best = NULL;
	size_t next = 0;    /* the first word no piece has placed */
	bool synced = true; /* the previous piece's words ended at next */
	size_t carry = 0;   /* the words of the failed pieces since then */
	int r = 0;
	out->n = 0;
	st->pieces = n_pc;
	for (size_t k = 0; k < n_pc; k++) {
		const int16_t *x = pcm + pc[k].f0 * 160;
		size_t nx = (k + 1 == n_pc ? m : pc[k].f1 * 160) - pc[k].f0 * 160;
		int off = (int)pc[k].f0;
		double t0 = (double)pc[k].f0 * FRAME_S, t1 = (double)nx / PS_RATE + t0;
		if (!pc[k].loud || k > last) {
			/* nothing loud: silence, and no word */
			struct seg sil = {PH_SIL, 0, (int)(pc[k].f1 - pc[k].f0) - 1};
			struct segs one = {&sil, 1, 1};
			if ((r = append_segs(out, &one, off)) < 0)
				goto done;
			continue;
		}
		double share = (double)words * (double)pc[k].loud / (double)loud_all;
		size_t want = (size_t)(share + 0.5);
		want = want ? want : 1;
		best = NULL;
		double best_sil = 2.0;
		size_t best_start = next, best_end = next;
		if (next < words) {
			/* 0: the start where the last piece ended; 1: a free start
			 * (words the audio lacks are skipped), in the unpruned
			 * search too if no search found a path */
			struct range tries[2] = {
			    piece_range(next, next, want, words, k == last, k == last),
			    piece_range(next, next + carry + 2 * want + SLACK_WORDS, want, words,
					k == last, false),
			};
			for (int t = synced ? 0 : 1; t < 2 && best_sil > PIECE_POOR; t++) {
				size_t s0, s1, tail;
				double sil;
				for (int b = 0; b < 2; b++) {
					if (b == 1 && (t == 0 || best ||
						       (double)range_phones(l, &tries[t]) *
							       (double)(nx / 160) >
							   EXHAUSTIVE_BUDGET))
						break; /* the free start's grammar holds the fixed */
					r = search_piece(a, l, &tries[t], &search_beams[b], x, nx, L, off,
							 &cand[t], &s0, &s1, &sil, &tail);
					if (r != 0)
						break;
				}
				if (r < 0)
					goto done;
				if (r == 0)
					continue;
				/* Loud frames after the last phoneme: the search
				 * ended early and called speech silence, which the
				 * model's silence may fit better than the words
				 * (0.87 s of "measure of its treasure" in
				 * tests/test_align.c's long take): at least as many
				 * more words as that speech holds, while it helps. */
				for (int e = 0; e < MAX_EXTEND && tail > TAIL_FRAMES &&
						tries[t].end_lo < tries[t].w1 && s1 < tries[t].w1;
				     e++) {
					struct range g = tries[t];
					size_t more = (size_t)((double)tail * (double)words /
								   (double)loud_all +
							       0.5);
					more = more ? more : 1;
					g.end_lo = s1 + more < g.w1 ? s1 + more : g.w1;
					size_t e0, e1, etail;
					double esil;
					r = search_piece(a, l, &g, &search_beams[0], x, nx, L, off, &ext,
							 &e0, &e1, &esil, &etail);
					if (r < 0)
						goto done;
					if (r == 0 || etail >= tail)
						break;
					struct segs swap = cand[t];
					cand[t] = ext;
					ext = swap;
					tries[t] = g;
					s0 = e0;
					s1 = e1;
					sil = esil;
					tail = etail;
				}
				if (s0 > next && sil > PIECE_SKIP_FIT)
					continue; /* a skip must earn its place */
				if (sil < best_sil) {
					best = &cand[t];
					best_sil = sil;
					best_start = s0;
					best_end = s1;
				}
			}
		}
		if (best && best_sil > PIECE_BAD)
			best = NULL; /* words that do not match: most likely not these */
		if (best) {
			if (best_start > next) {
				st->words_left_out += best_start - next;
				warn(wr,
				     "words %zu-%zu of the text (of %zu) are not in the audio before "
				     "%.2f s: left out",
				     next + 1, best_start, words, t0);
			}
			next = best_end;
			synced = true;
			carry = 0;
		} else {
			best = &cand[0];
			if ((r = recognise(a, x, nx, best)) < 0)
				goto done;
			if (r == 0) {
				best->n = 0;
				if ((r = GROW(best->v, best->n, best->cap)) < 0)
					goto done;
				best->v[best->n++] = (struct seg){PH_SIL, 0, (int)(nx / 160) - 1};
			}
			st->pieces_recognised++;
			warn(wr, "no alignment of the text for %.2f-%.2f s: phonemes recognised there "
				 "instead",
			     t0, t1);
			/* its words, if any, are skipped by the next piece's free
			 * start */
			carry += want;
			synced = false;
		}
		if ((r = append_segs(out, best, off)) < 0)
			goto done;
	}
	if (next < words) {
		st->words_left_out += words - next;
		warn(wr, "words %zu-%zu of the text (of %zu) are not in the audio: left out", next + 1,
		     words, words);
	}
	r = out->n > 0;
done:
	free(cand[0].v);
	free(cand[1].v);
	free(ext.v);
	return r;
}

/* ------------------------------------------------------------------------
 * vm_align
 * ------------------------------------------------------------------------ */

int vm_align(struct vm_aligner *a, const float *x, size_t n, const char *text,
	     struct vm_recognised **out, size_t *n_out, vm_align_warn_fn warn_fn, void *arg,
	     char *why, size_t why_len)
{
	if (!a || !out || !n_out || !text || (!x && n)) {
		say(why, why_len, "no aligner, audio, text or place for the result");
		return -EINVAL;
	}
	if (n == 0) {
		say(why, why_len, "no audio to align");
		return -EINVAL;
	}
	const struct warner wr = {warn_fn, arg};
	struct lexicon l = {0};
	size_t words = read_text(a, text, &l, &wr);
	if (l.oom) {
		lexicon_free(&l);
		say(why, why_len, "out of memory");
		return -ENOMEM;
	}
	if (words == 0) {
		lexicon_free(&l);
		say(why, why_len, "the text has no word to align");
		return -EINVAL;
	}
	if (l.n_word == 0) {
		say(why, why_len, "no word of the text is in the dictionary: %s", l.skipped_list);
		lexicon_free(&l);
		return -EINVAL;
	}

	int16_t *pcm = NULL;
	size_t m = 0;
	int r = to_model_rate(a->rate, x, n, &pcm, &m);
	if (r < 0) {
		lexicon_free(&l);
		say(why, why_len, "out of memory");
		return r;
	}
	double dur = (double)n / a->rate;
	struct vm_align_stats st = {
	    .words = words,
	    .words_guessed = l.guessed,
	    .words_skipped = l.skipped,
	    .phones = l.min_phones,
	    .audio_s = dur,
	};
	struct segs s = {0};
	struct loudness loud;
	struct piece *pc = NULL;
	int n_pc = 0;
	if ((r = loudness_of(pcm, m, &loud)) < 0) {
		free(pcm);
		lexicon_free(&l);
		say(why, why_len, "out of memory");
		return r;
	}
	/* the frames PocketSphinx makes of m samples (25.6 ms windows every
	 * 10 ms) */
	size_t frames = m >= 410 ? (m - 410) / 160 + 1 : 0;
	const struct range whole = {0, l.n_word, 0, l.n_word};
	r = 0;
	if (l.min_phones * MIN_FRAMES > frames) {
		warn(&wr,
		     "the text has %zu phonemes, more than %.2f s of audio can hold: phonemes "
		     "recognised instead of aligned",
		     l.min_phones, dur);
	} else {
		if (dur >= PIECES_MIN_S && (n_pc = find_pieces(&loud, &pc)) < 0)
			r = n_pc;
		bool pieces_first = dur >= PIECES_FIRST_S && n_pc >= 2;
		if (r == 0 && !pieces_first)
			r = align_grammar(a, &l, &whole, &search_beams[0], pcm, m, &s);
		st.method = VM_ALIGN_GRAMMAR;
		if (r == 0 && n_pc >= 2) {
			if (!pieces_first)
				warn(&wr,
				     "alignment found no path through the text (beam %g): aligning "
				     "it piece by piece, the audio cut at %d pauses",
				     search_beams[0].beam, n_pc - 1);
			st.method = VM_ALIGN_PIECES;
			r = align_pieces(a, &l, pcm, m, &loud, pc, (size_t)n_pc, &s, &st, &wr);
		} else if (r == 0 && (double)l.n_ph * (double)frames > EXHAUSTIVE_BUDGET) {
			warn(&wr,
			     "alignment found no path through the text (beam %g), and %zu "
			     "phonemes over %.1f s are too many to search without pruning: "
			     "phonemes recognised instead of aligned (cut the audio at pauses)",
			     search_beams[0].beam, l.n_ph, dur);
		} else if (r == 0) {
			warn(&wr,
			     "alignment found no path through the text (beam %g): retrying "
			     "without pruning",
			     search_beams[0].beam);
			r = align_grammar(a, &l, &whole, &search_beams[1], pcm, m, &s);
			st.method = VM_ALIGN_GRAMMAR_WIDE;
			if (r == 0)
				warn(&wr, "alignment found no path through the text even without "
					  "pruning: phonemes recognised instead of aligned");
		}
		if (r > 0) {
			st.silence_in_speech = silent_speech(&loud, &s, 0);
			if (st.silence_in_speech < 0.0) {
				st.silence_in_speech = 0.0;
				warn(&wr, "the audio has nothing louder than -60 dBFS: the "
					  "phonemes are placed in silence");
			} else if (st.silence_in_speech > SILENT_SPEECH_WARN)
				warn(&wr,
				     "the alignment puts silence over %.0f %% of the loud audio: "
				     "the text may not match the audio",
				     100.0 * st.silence_in_speech);
		}
	}
	if (r == 0) {
		st.method = VM_ALIGN_RECOGNISED;
		r = recognise(a, pcm, m, &s);
	}
	free(pcm);
	free(pc);
	free(loud.db);
	lexicon_free(&l);
	if (r < 0) {
		free(s.v);
		say(why, why_len, r == -ENOMEM ? "out of memory" : "PocketSphinx failed to decode");
		return r;
	}
	r = result(&s, dur, out, n_out);
	free(s.v);
	if (r < 0) {
		say(why, why_len, "out of memory");
		return r;
	}
	a->last = st;
	return 0;
}
