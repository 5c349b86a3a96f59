/* visemed — the library's version (visemed/visemed.h). */
#include "visemed/visemed.h"

const char *vm_version(void)
{
	return VM_VERSION;
}
