/* visemed — tables shared per configuration (see shared.h). */
#include <stddef.h>

#include "table_cache.h"

struct vm_shared *vm_shared_get(struct vm_shared_cache *c, double sample_rate_hz,
				double f0_min_hz, const void *arg)
{
	pthread_mutex_lock(&c->lock);
	pthread_t self = pthread_self();
	struct vm_shared *e = c->list;
	while (e && !(e->sample_rate_hz == sample_rate_hz && e->f0_min_hz == f0_min_hz &&
		      (!c->per_thread || pthread_equal(e->thread, self))))
		e = e->next;
	if (!e && (e = c->make(sample_rate_hz, f0_min_hz, arg))) {
		e->sample_rate_hz = sample_rate_hz;
		e->f0_min_hz = f0_min_hz;
		e->thread = self;
		e->refs = 0;
		e->next = c->list;
		c->list = e;
	}
	if (e)
		e->refs++;
	pthread_mutex_unlock(&c->lock);
	return e;
}

void vm_shared_put(struct vm_shared_cache *c, struct vm_shared *e)
{
	if (!e)
		return;
	pthread_mutex_lock(&c->lock);
	if (--e->refs == 0) {
		struct vm_shared **pp = &c->list;
		while (*pp != e)
			pp = &(*pp)->next;
		*pp = e->next;
		c->destroy(e);
	}
	pthread_mutex_unlock(&c->lock);
}
