/* visemed — the timings TTS engines and aligners give, as timed phonemes.
 *
 * Formats (every one JSON: JSON lines, a JSON array of records, or one JSON
 * document holding them):
 *
 *   polly  Amazon Polly's speech marks, {"time": 125, "type": "viseme",
 *          "value": "p"} (time in ms from the start of the audio) and
 *          {"time", "type": "word", "start", "end", "value"}; "sentence" and
 *          "ssml" marks are skipped.  A mark lasts until the next one.
 *          Each viseme becomes a phone of its class (the table in timing.c:
 *          Polly's "p" is SAMPA p, "a" is A:, ...), so that the model's
 *          viseme mapping and the co-articulation rules apply as to any
 *          phoneme.  Word marks are used only while no viseme mark has come.
 *   azure  Azure Speech's events with the SDK's property names: visemes
 *          {"VisemeId": 21, "AudioOffset": 5000000} (id 0-21, the offset in
 *          100 ns ticks), each lasting until the next; word boundaries
 *          {"AudioOffset", "Duration", "Text"} (Duration in ticks, or
 *          "hh:mm:ss.fffffff"; "BoundaryType" other than "Word" skipped),
 *          used only while no viseme event has come.
 *   words  words with their times in seconds: {"word", "start", "end"}
 *          (Whisper, WhisperX, most aligners; also inside "segments"[].
 *          "words", "words" or "word_segments"), ElevenLabs' character
 *          alignments ("characters", "character_start_times_seconds",
 *          "character_end_times_seconds", at the top or under "alignment"
 *          or "normalized_alignment").
 *
 * Words (of all three formats) become phonemes through espeak-ng's
 * text-to-phoneme in the configured voice, placed inside the word's
 * interval by duration rules: each phone gets a share proportional to its
 * class's typical length (a vowel twice a consonant, a diphthong 2.5
 * times), a word longer than its phones could fill (0.25 s a phone) ends
 * early and silence fills the rest.  A build without espeak-ng refuses
 * words (-ENOSYS from vm_timing_push).
 *
 * Records are checked one by one: a bad one (times out of order, a negative
 * offset, an unknown viseme, an empty word, a field of the wrong type) is
 * reported to the caller's error function with its number and skipped; the
 * others are kept.  The phonemes come out in time order without overlap.
 *
 * Errors follow the convention of visemed/visemed.h.  Allocation happens
 * everywhere: nothing here is [RT].  One decoder per thread at a time.
 */
#ifndef VISEMED_TIMING_H
#define VISEMED_TIMING_H

#include <stdbool.h>
#include <stddef.h>

#include "visemed/phoneme.h"

#ifdef __cplusplus
extern "C" {
#endif

enum vm_timing_format {
	VM_TIMING_ITEMS, /* visemed's own {"p", "start", "end"}: not decoded here */
	VM_TIMING_POLLY,
	VM_TIMING_AZURE,
	VM_TIMING_WORDS,
	VM_TIMING_COUNT
};

/* "items", "polly", "azure", "words": 0, or -EINVAL for another name. */
int vm_timing_format_from_name(const char *name, enum vm_timing_format *out);
const char *vm_timing_format_name(enum vm_timing_format f);

/* The format of a text by its content (the first record): 0 and *out, or
 * -EINVAL when it is none of them (a TextGrid is not looked for here). */
int vm_timing_detect(const char *text, size_t len, enum vm_timing_format *out);

struct vm_timing_config {
	enum vm_timing_format format; /* POLLY, AZURE or WORDS */
	/* espeak-ng voice for the words' pronunciations; NULL: "en-us".
	 * Borrowed: must outlive the decoder. */
	const char *voice;
};

void vm_timing_config_init(struct vm_timing_config *c, enum vm_timing_format f);

/* One decoded phoneme: `symbol` in `alphabet` (vm_phone_decode), its
 * interval in media seconds, and the number of the record it came from
 * (1-based: the line of JSON lines, the position in an array). */
struct vm_timed_phone {
	char symbol[24];
	enum vm_alphabet alphabet;
	double start_s, end_s;
	int record;
};

struct vm_timing;

/* -EINVAL for a format this module does not decode, -ENOMEM. */
int vm_timing_new(const struct vm_timing_config *c, struct vm_timing **out, char *why,
		  size_t why_len);
void vm_timing_free(struct vm_timing *t);

/* Receives each refused record: its number, -ERANGE for a time (negative,
 * out of order, an end before the start) or -EINVAL for anything else (a
 * field missing or of the wrong type, an unknown viseme, an empty word, a
 * line that is not JSON), and a one-line reason. */
typedef void (*vm_timing_error_fn)(int record, int err, const char *why, void *arg);

/* Decodes the records of `text` (numbered from 1 in each call).
 * The last mark of a viseme format is held back until the next push or
 * vm_timing_finish() gives its end.  Returns the number of phonemes ready
 * (vm_timing_take), or -EINVAL for a text that is not JSON at all or holds
 * no record (the reason in why[]), -ENOSYS for words in a build without
 * espeak-ng, -ENOMEM.  Bad records go to err (may be NULL) and are not an
 * error of the call. */
int vm_timing_push(struct vm_timing *t, const char *text, size_t len, vm_timing_error_fn err,
		   void *arg, char *why, size_t why_len);

/* The held mark ends at end_s (the end of the audio; a time not after its
 * start gives it 0.1 s).  Returns the number of phonemes ready. */
int vm_timing_finish(struct vm_timing *t, double end_s);

/* The phonemes ready, in time order; they stay valid until the next call on
 * `t`, and are not returned again.  Returns their count. */
size_t vm_timing_take(struct vm_timing *t, const struct vm_timed_phone **out);

#ifdef __cplusplus
}
#endif

#endif
