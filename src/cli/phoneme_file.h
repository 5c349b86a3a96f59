/* visemed — phoneme files: JSON lines and Praat TextGrids, read as a stream
 * (command-line programs; the daemon gets phonemes over WebSocket).
 *
 * JSON lines: one object per line, {"p": "h", "start": 0.00, "end": 0.05},
 * times in seconds; blank lines are skipped.
 * TextGrid: Praat's text format, long or short; the intervals of the tier
 * named "phones" (Montreal Forced Aligner), "phone", "phonemes" or
 * "segments", else of the last interval tier.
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
void vm_phoneme_file_close(struct vm_phoneme_file *s);

#endif
