/* visemed — fuzzing the phoneme decoders (include/visemed/phoneme.h).
 *
 * The first byte picks the alphabet; the rest, up to 255 bytes, is the
 * symbol (bytes after a NUL are ignored, as a C string ends there).  Every
 * alphabet decodes it, and the name parsers read it; the answers must be in
 * range and the inventory entries they point at complete. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "visemed/phoneme.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_phone(vm_phone p, enum vm_phone_class nearest)
{
	if (p == VM_PHONE_UNKNOWN) {
		if ((unsigned)nearest >= VM_PC_COUNT)
			abort();
		return;
	}
	const struct vm_phone_info *info = vm_phone_get(p);
	if (p < 0 || (size_t)p >= vm_phone_count() || !info || !info->name || !info->ipa ||
	    (unsigned)info->cls >= VM_PC_COUNT || vm_phone_find(info->name) != p)
		abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char sym[256];
	if (size == 0)
		return 0;
	size_t n = size - 1 < sizeof sym - 1 ? size - 1 : sizeof sym - 1;
	memcpy(sym, data + 1, n);
	sym[n] = '\0';
	enum vm_alphabet first = (enum vm_alphabet)(data[0] % VM_ALPHA_COUNT);
	for (int k = 0; k < VM_ALPHA_COUNT; k++) {
		enum vm_alphabet a = (enum vm_alphabet)((first + k) % VM_ALPHA_COUNT);
		enum vm_phone_class nearest = (enum vm_phone_class)-1;
		check_phone(vm_phone_decode(a, sym, &nearest), nearest);
		vm_phone p = vm_phone_decode(a, sym, NULL);
		if (p != VM_PHONE_UNKNOWN)
			check_phone(p, VM_PC_SILENCE);
	}
	vm_phone f = vm_phone_find(sym);
	if (f != VM_PHONE_UNKNOWN)
		check_phone(f, VM_PC_SILENCE);
	enum vm_alphabet a;
	if (vm_alphabet_from_name(sym, &a) == 0 && ((unsigned)a >= VM_ALPHA_COUNT || !vm_alphabet_name(a)))
		abort();
	enum vm_phone_class c;
	if (vm_phone_class_from_name(sym, &c) == 0 &&
	    ((unsigned)c >= VM_PC_COUNT || !vm_phone_class_name(c)))
		abort();
	return 0;
}
