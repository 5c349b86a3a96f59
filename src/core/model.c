/* visemed — the model's queries: names to indices, phones to visemes
 * (the model itself is read by model_json.c). */
#include <errno.h>
#include <string.h>
#include <strings.h>

#include "visemed/model.h"

int vm_model_viseme(const struct vm_model *m, const char *name)
{
	for (int v = 0; v < m->n_visemes; v++)
		if (!strcmp(m->visemes[v].name, name))
			return v;
	return -ENOENT;
}

int vm_model_emotion(const struct vm_model *m, const char *name)
{
	for (int e = 0; e < m->n_emotions; e++)
		if (!strcasecmp(m->emotions[e].name, name))
			return e;
	return -ENOENT;
}

int vm_model_profile(const struct vm_model *m, const char *name, int *index)
{
	if (!strcasecmp(name, "auto")) {
		*index = -1;
		return 0;
	}
	for (int p = 0; p < m->n_profiles; p++)
		if (!strcasecmp(m->profiles[p].name, name)) {
			*index = p;
			return 0;
		}
	return -ENOENT;
}

int vm_model_visemes_of(const struct vm_model *m, vm_phone p, enum vm_phone_class nearest,
			int out[2])
{
	int a, b;
	if (p >= 0 && p < VM_MAX_PHONES && vm_phone_get(p)) {
		a = m->map[p][0];
		b = m->map[p][1];
	} else if (m->unknown == VM_UNKNOWN_NEAREST && nearest >= 0 && nearest < VM_PC_COUNT) {
		a = m->class_viseme[nearest];
		b = -1;
	} else {
		return 0;
	}
	if (a < 0 || a == m->rest)
		return 0;
	out[0] = a;
	if (b < 0 || b == m->rest)
		return 1;
	out[1] = b;
	return 2;
}
