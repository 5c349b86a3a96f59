/* visemed — forced alignment: the phonemes of a known transcript placed in
 * its audio, for recorded lines that come with their text but without
 * timings (a voice actor's take, a TTS engine that gives no events).
 *
 * What vm_align() does with one whole utterance:
 *   1. the text becomes words (letters, digits and apostrophes; case is
 *      ignored; a hyphenated word the dictionary lacks is tried part by
 *      part), each word its pronunciations in the CMU dictionary of the
 *      model, every alternative the dictionary lists;
 *   2. a word the dictionary lacks gets espeak-ng's pronunciation (en-us,
 *      mapped to ARPAbet) when the library is built with espeak-ng, or is
 *      skipped; either way with a warning that names it;
 *   3. the audio, brought to the model's 16 kHz, is searched with a grammar
 *      that allows exactly those phonemes in that order, each pronunciation
 *      of a word, and optional silence between words (PocketSphinx's
 *      grammar search, with a phone per grammar word and very wide beams);
 *   4. if that search finds no path through the whole grammar (audio of
 *      40 s or more with pauses skips it and goes piece by piece at once,
 *      which costs less on long audio and aligns as well):
 *      - audio of 20 s or more (a whole take) that has pauses of 0.3 s or
 *        more is cut in the middle of its pauses into pieces of 3 s or
 *        more, and the words are aligned piece after piece, in order: each
 *        piece's words start where the previous piece's ended and end
 *        where the search finds them best, within a window around the
 *        share of the text its speech predicts; a piece that fits badly or
 *        not at all is searched again with its start free as well (words
 *        the audio lacks are skipped, with a warning), then without
 *        pruning, and only a piece that still fails has its phonemes
 *        recognised instead, with a warning that names its time span;
 *      - shorter audio, or audio without pauses, is searched again without
 *        any pruning (the exact Viterbi path; only while phonemes x frames
 *        stay within a budget, some 40 s of speech), and if that fails too,
 *        the phonemes are recognised instead (PocketSphinx's phone loop
 *        over the whole utterance);
 *      never an error, but a warning each, and vm_aligner_stats() says
 *      which one gave the result.  A text with more phonemes than the audio
 *      can hold (one per 30 ms) goes to recognition directly, so that the
 *      cost stays bounded by the audio's length, not the text's;
 *   5. a text that does not match the audio aligns anyway (badly): when
 *      the alignment puts silence over more than a tenth of the loud audio,
 *      a warning says the text may not match.
 *
 * The result covers the audio from 0 to its end without gap or overlap, in
 * time order: ARPAbet phonemes without stress ("AA", "P"), "SIL" for the
 * silence before, between and after words (and for the noise the model
 * knows).  struct vm_recognised is the recogniser's (visemed/recognise.h);
 * known_s is the end of the audio, when every phoneme became known.
 *
 * The result is a function of the audio and the text alone (not of the
 * calls before).
 *
 * Accuracy and cost, measured by tests/test_align.c on espeak-ng speech (13
 * utterances, 65 s, voices en-us, en, en+f3, en+m3 at 130-260 words a
 * minute): against espeak-ng's own phoneme events, a median boundary error
 * of 9 ms and a 90th percentile of 25 ms; 0.02-0.03 x real time on one
 * core (0.06 for 96 s in one call; a 62 s take piece by piece 0.027,
 * docs/BENCHMARKS.md "Long takes"); the same at 8-48 kHz.  The model and
 * the dictionary take about 0.3 s and 40 MB to load.  Allocation and I/O
 * happen everywhere here: nothing is [RT].
 *
 * Threads: one aligner is used by one thread at a time; aligners share
 * nothing.  espeak-ng, however, is one per process: vm_align() uses it (for
 * words out of the dictionary only) under a lock of its own, so a program
 * that also uses espeak-ng must not do so while vm_align() runs on another
 * thread, and sets its voice again before its own synthesis (vm_align()
 * selects en-us).  If espeak-ng is not initialised yet, vm_align()
 * initialises it for synchronous synthesis with phoneme events, as such a
 * program would.
 *
 * Back ends: align_pocketsphinx.c (PocketSphinx with Debian's
 * pocketsphinx-en-us model: US English; other languages come out as the
 * nearest English phonemes, and words out of the dictionary get US English
 * pronunciations), or, in a build without PocketSphinx and libsoxr,
 * align_none.c, whose vm_aligner_new() fails with -ENOSYS.
 *
 * Errors follow the convention of visemed/visemed.h.
 */
#ifndef VISEMED_ALIGN_H
#define VISEMED_ALIGN_H

#include <stddef.h>

#include "visemed/recognise.h"

#ifdef __cplusplus
extern "C" {
#endif

struct vm_aligner_config {
	double sample_rate_hz; /* of the audio aligned, 8000 ... 48000 */
	/* NULL: Debian's pocketsphinx-en-us, in /usr/share/pocketsphinx/model/en-us:
	 * model_dir the acoustic model (en-us/), dict the pronunciation
	 * dictionary (cmudict-en-us.dict), phone_lm the phone language model
	 * of the recognition fallback (en-us-phone.lm.bin). */
	const char *model_dir;
	const char *dict;
	const char *phone_lm;
};

/* Fills in the defaults; change what you need afterwards, so that new
 * fields keep theirs. */
void vm_aligner_config_init(struct vm_aligner_config *c, double sample_rate_hz);

struct vm_aligner;

/* Loads the model and the dictionary (about 0.25 s).  -EINVAL for a
 * bad configuration, -ENOENT when a model file is missing (the reason names
 * the path and `apt-get install pocketsphinx-en-us`), -ENOSYS in a build
 * without an aligner, -EIO when PocketSphinx refuses the model, -ENOMEM. */
int vm_aligner_new(const struct vm_aligner_config *c, struct vm_aligner **out, char *why,
		   size_t why_len);
void vm_aligner_free(struct vm_aligner *a);

/* Receives each warning, one line without a newline: a word out of the
 * dictionary (and what was done with it; 20 words named, then a count), a
 * search that failed and what came instead, a text that seems not to match
 * the audio, audio with nothing in it.  `line` is valid during the call
 * only. */
typedef void (*vm_align_warn_fn)(const char *line, void *arg);

/* Aligns `text` to the n samples of x (mono, float, full scale 1, at the
 * configured rate).  Returns 0 with *out a malloc'd array of *n_out
 * phonemes that the caller frees with free(); warn may be NULL.  Errors
 * (with *out untouched): -EINVAL for no audio, NULL arguments, an empty
 * text or a text with no usable word (the reason names the words), -ENOMEM,
 * -EIO when PocketSphinx fails outright. */
int vm_align(struct vm_aligner *a, const float *x, size_t n, const char *text,
	     struct vm_recognised **out, size_t *n_out, vm_align_warn_fn warn, void *arg, char *why,
	     size_t why_len);

/* How the last successful vm_align() came to its result. */
enum vm_align_method {
	VM_ALIGN_GRAMMAR,      /* the grammar search with very wide beams */
	VM_ALIGN_GRAMMAR_WIDE, /* its retry without pruning */
	VM_ALIGN_RECOGNISED,   /* phone recognition: not aligned to the text */
	VM_ALIGN_PIECES,       /* piece by piece between pauses (see 4. above) */
};

struct vm_align_stats {
	enum vm_align_method method;
	size_t words;	      /* words of the text */
	size_t words_guessed; /* of them, pronounced by espeak-ng */
	size_t words_skipped; /* of them, left out */
	size_t phones;	      /* phonemes of the grammar (its shortest path) */
	double audio_s;	      /* length of the audio */
	/* The share of the audio's loud frames that the alignment calls
	 * silence: about 0 when the text matches the audio, much more when not
	 * (a warning above 0.1); 0 for recognised phonemes. */
	double silence_in_speech;
	/* VM_ALIGN_PIECES: the pieces, those whose phonemes were recognised,
	 * and the words of the text that no piece's audio held */
	size_t pieces, pieces_recognised, words_left_out;
};

/* The figures of the last successful vm_align(); all zero before one. */
void vm_aligner_stats(const struct vm_aligner *a, struct vm_align_stats *out);

#ifdef __cplusplus
}
#endif

#endif
