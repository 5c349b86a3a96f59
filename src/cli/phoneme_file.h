/* visemed — phoneme files: JSON lines and Praat TextGrids, read as a stream
 * (command-line programs; the daemon gets phonemes over WebSocket).
 *
 * JSON lines: one object per line, {"p": "h", "start": 0.00, "end": 0.05},
 * times in seconds; blank lines are skipped.
 * TextGrid: Praat's text format, long or short; the intervals of the tier
 * named "phones" (Montreal Forced Aligner), "SPEAKER - phones" (its
 * multi-speaker corpora), "phone", "phonemes" or "segments", else of the
 * last interval tier; or of the tier the caller names.
 *
 * The timings of TTS engines and aligners (Polly, Azure, word timings) are
 * read whole by visemed/timing.h, not here.
 */
#ifndef VISEMED_PHONEME_FILE_H
#define VISEMED_PHONEME_FILE_H

#include <stddef.h>

struct vm_phoneme_file;

struct vm_phoneme_item {
	char symbol[64];
	double start_s, end_s;
	int line; /* where the item ends in the file, for messages */
};

/* Opens a phoneme file.  Returns 0, or a negative errno with a one-line
 * reason (without the path). */
int vm_phoneme_file_open(const char *path, struct vm_phoneme_file **out, char *why, size_t why_len);
/* Reads the next interval: returns 1 with *item, 0 at the end, or -EINVAL
 * with a reason naming the line. */
int vm_phoneme_file_next(struct vm_phoneme_file *s, struct vm_phoneme_item *item, char *why,
		   size_t why_len);
/* Starts again from the first interval: 0 or -EINVAL. */
int vm_phoneme_file_rewind(struct vm_phoneme_file *s);
enum vm_phoneme_file_kind {
	VM_PHONEME_FILE_AUTO, /* a TextGrid by its header, else JSON lines */
	VM_PHONEME_FILE_JSONL,
	VM_PHONEME_FILE_TEXTGRID,
};
/* The same with the kind given and, for a TextGrid, the tier to read by
 * name (case-insensitive; NULL: the phone tier as above; borrowed: it must
 * outlive the file).  A named tier that is not there is an error that lists
 * the tiers there are. */
int vm_phoneme_file_open_as(const char *path, enum vm_phoneme_file_kind kind, const char *tier,
			    struct vm_phoneme_file **out, char *why, size_t why_len);
void vm_phoneme_file_close(struct vm_phoneme_file *s);

#endif
