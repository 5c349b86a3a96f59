/* visemed — tables shared by every analyser of one configuration (sample
 * rate, pitch floor): computed by the first that needs them, freed with the
 * last.  A table struct embeds `struct vm_shared` as its first member; each
 * kind of table has a cache of its own.  A per-thread cache keeps one entry
 * per configuration and thread, for tables that hold scratch space the
 * analysers of one thread take turns with.  The cache's mutex is taken only
 * here, i.e. when an analyser is made or freed, never while it runs.
 * Internal to the analyser.
 */
#ifndef VISEMED_SHARED_H
#define VISEMED_SHARED_H

#include <pthread.h>

struct vm_shared {
	struct vm_shared *next;
	int refs;
	double sample_rate_hz, f0_min_hz; /* the key */
	pthread_t thread;                 /* also the key, in a per-thread cache */
};

struct vm_shared_cache {
	pthread_mutex_t lock;
	struct vm_shared *list;
	/* makes the tables of a key (NULL on ENOMEM); arg is vm_shared_get's */
	struct vm_shared *(*make)(double sample_rate_hz, double f0_min_hz, const void *arg);
	void (*destroy)(struct vm_shared *e);
	int per_thread; /* entries are per (configuration, calling thread) */
};

#define VM_SHARED_CACHE(make_fn, destroy_fn, per_thread) \
	{PTHREAD_MUTEX_INITIALIZER, NULL, (make_fn), (destroy_fn), (per_thread)}

/* The tables of the key, made if nobody holds them; NULL on ENOMEM. */
struct vm_shared *vm_shared_get(struct vm_shared_cache *c, double sample_rate_hz,
				double f0_min_hz, const void *arg);
/* Lets go of e (may be NULL); the last holder frees it. */
void vm_shared_put(struct vm_shared_cache *c, struct vm_shared *e);

#endif
