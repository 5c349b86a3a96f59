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
 * out[cap].  *voice_set is set once the voice has been selected (the gate
 * below remembers the voice, so selecting it again costs nothing).  Returns the number of mnemonics (0 for
 * a text without pronounceable letters), -ENOSYS in a build without
 * espeak-ng, -ENOENT for an unknown voice, -EIO when espeak-ng cannot be
 * initialised. */
int vm_g2p_espeak(const char *text, const char *voice, bool *voice_set, char *out, size_t cap);

/* espeak-ng's one gate, for every user in libvisemed (this file, speech.c):
 * lock, initialise once (the sample rate, or -EIO), select a voice unless it
 * is the one selected (0, or -ENOENT), unlock.  The voice is remembered
 * here, so that a user who changed it is seen by the next. */
#define VM_ESPEAK_CHUNK_MS 20 /* synthesis reaches its callback in pieces this long */
void vm_espeak_lock(void);
void vm_espeak_unlock(void);
int vm_espeak_init_locked(void);
int vm_espeak_voice_locked(const char *voice);

#endif
