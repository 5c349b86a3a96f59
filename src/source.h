/* visemed — phoneme files: JSON lines and Praat TextGrids, read as a stream
 * (command-line programs; the daemon gets phonemes over WebSocket).
 *
 * JSON lines: one object per line, {"p": "h", "start": 0.00, "end": 0.05},
 * times in seconds; blank lines are skipped.
 * TextGrid: Praat's text format, long or short; the intervals of the tier
 * named "phones" (Montreal Forced Aligner), "phone", "phonemes" or
 * "segments", else of the last interval tier.
 */
#ifndef VISEMED_SOURCE_H
#define VISEMED_SOURCE_H

#include <stddef.h>

struct vm_source;

struct vm_source_item {
	char symbol[64];
	double start_s, end_s;
	int line; /* where the item ends in the file, for messages */
};

/* Opens a phoneme file.  Returns 0, or a negative errno with a one-line
 * reason (without the path). */
int vm_source_open(const char *path, struct vm_source **out, char *why, size_t why_len);
/* "jsonl" or "textgrid". */
const char *vm_source_format(const struct vm_source *s);
/* Reads the next interval: 1 and *item, 0 at the end, or -1 with a reason
 * naming the line. */
int vm_source_next(struct vm_source *s, struct vm_source_item *item, char *why,
		   size_t why_len);
/* Starts again from the first interval. */
int vm_source_rewind(struct vm_source *s);
void vm_source_close(struct vm_source *s);

#endif
