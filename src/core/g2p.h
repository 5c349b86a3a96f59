/* visemed — words to phonemes with espeak-ng's text-to-phoneme, shared by
 * the forced aligner (words out of its dictionary) and the word-timing
 * decoder (visemed/timing.h).  Internal to libvisemed.
 *
 * espeak-ng is one per process: every use here is under one lock, and the
 * library is initialised (synchronous synthesis with phoneme events, as a
 * synthesising program would) only if nobody has yet.  Main thread or any
 * thread, one at a time; allocation-free but it reads files: not [RT]. */
#ifndef VISEMED_G2P_H
#define VISEMED_G2P_H

#include <stdbool.h>
#include <stddef.h>

/* espeak-ng's pronunciation of `text` in `voice` (NULL: "en-us") as its
 * phoneme mnemonics separated by single spaces, stress marks included, in
 * out[cap].  *voice_set says that the voice is already selected (selecting
 * reads the voice's files): pass false for the first word of a batch and
 * keep the same flag for the rest.  Returns the number of mnemonics (0 for
 * a text without pronounceable letters), -ENOSYS in a build without
 * espeak-ng, -ENOENT for an unknown voice, -EIO when espeak-ng cannot be
 * initialised. */
int vm_g2p_espeak(const char *text, const char *voice, bool *voice_set, char *out, size_t cap);

#endif
