/* visemed — the phoneme inventory and the alphabets phonemes arrive in.
 *
 * Every phoneme source (TTS events, forced aligners, hand-written JSON) names
 * phonemes in its own alphabet.  The decoder turns each symbol into one phone
 * of a fixed inventory whose canonical names are SAMPA (as in the paper:
 * "hello" = h @ l @U).  The viseme mapping (visemed/viseme.h) and the
 * co-articulation rules work on these phones and their classes only.
 *
 * All functions are pure, allocation-free and thread-safe.  [RT]
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_PHONEME_H
#define VISEMED_PHONEME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Articulatory classes: they choose the expressive-weight rule (paper §2)
 * and the co-articulation influence (vowel/consonant transitions, §2.1). */
enum vm_phone_class {
	VM_PC_SILENCE,
	VM_PC_VOWEL,
	VM_PC_DIPHTHONG,
	VM_PC_PLOSIVE,
	VM_PC_FRICATIVE,
	VM_PC_AFFRICATE,
	VM_PC_NASAL,
	VM_PC_APPROXIMANT,
	VM_PC_COUNT
};

enum vm_alphabet {
	VM_ALPHA_SAMPA,   /* SAMPA as for English (UCL): h @ l @U */
	VM_ALPHA_XSAMPA,  /* X-SAMPA: also r\ { 3` @` ... */
	VM_ALPHA_ARPABET, /* CMUdict / forced aligners: HH AH0 L OW1; stress digits optional */
	VM_ALPHA_IPA,     /* UTF-8 IPA: h ə l əʊ; stress and length marks allowed */
	VM_ALPHA_ESPEAK,  /* espeak-ng's phoneme mnemonics, as in its phoneme events */
	VM_ALPHA_COUNT
};

/* A phone: index into the inventory, 0 .. vm_phone_count() - 1. */
typedef int16_t vm_phone;
#define VM_PHONE_UNKNOWN ((vm_phone)-1)

struct vm_phone_info {
	const char *name; /* canonical SAMPA, e.g. "@U"; the silence phone is "_" */
	const char *ipa;  /* e.g. "əʊ" */
	enum vm_phone_class cls;
};

/* Size of the inventory. */
size_t vm_phone_count(void);

/* Inventory entry of p; NULL when p is out of range. */
const struct vm_phone_info *vm_phone_get(vm_phone p);

/* The phone whose canonical name is exactly `sampa`, or VM_PHONE_UNKNOWN. */
vm_phone vm_phone_find(const char *sampa);

/* The silence phone ("_"). */
vm_phone vm_phone_silence(void);

/* Decodes one symbol as a source writes it in alphabet `a`: stress marks
 * (ARPAbet digits, IPA ˈ ˌ, SAMPA/espeak ' ,) are ignored, the common
 * silence and pause labels ("", "sil", "sp", "spn", "pau", "_", "#", ...)
 * give the silence phone.  On an unknown symbol returns VM_PHONE_UNKNOWN and,
 * when `nearest` is not NULL, stores the class the symbol most likely
 * belongs to (by its letters), or VM_PC_SILENCE when nothing can be guessed.
 * Never crashes on any input, including invalid UTF-8. */
vm_phone vm_phone_decode(enum vm_alphabet a, const char *symbol, enum vm_phone_class *nearest);

/* "sampa", "xsampa", "arpabet", "ipa", "espeak" (case-insensitive; "x-sampa"
 * too).  Returns 0, or -EINVAL for an unknown name. */
int vm_alphabet_from_name(const char *name, enum vm_alphabet *out);
const char *vm_alphabet_name(enum vm_alphabet a);

/* "silence", "vowel", "diphthong", "plosive", "fricative", "affricate",
 * "nasal", "approximant". */
const char *vm_phone_class_name(enum vm_phone_class c);
/* Returns 0 and the class for one of the names above, or -EINVAL. */
int vm_phone_class_from_name(const char *name, enum vm_phone_class *out);

/* Vowels and diphthongs are "V" for the co-articulation rules; every other
 * class but silence is "C". */
static inline bool vm_phone_class_is_vowel(enum vm_phone_class c)
{
	return c == VM_PC_VOWEL || c == VM_PC_DIPHTHONG;
}

#ifdef __cplusplus
}
#endif

#endif
