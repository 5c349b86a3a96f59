/* visemed — what every sink does (sink.h): its output sets, loaded against
 * the model of the frames it receives, applied once per frame into arrays
 * made at creation, and the values handed to its back end. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sink.h"

struct vm_sink {
	const struct vm_sink_backend *be;
	void *impl;
	char session[65];
	char where[32]; /* "sinks[0]", for the log */
	int n_sets;
	char set_names[VM_SINK_SETS][1024];
	const struct vm_model *model; /* the sets are bound to it */
	struct vm_retarget *sets[VM_SINK_SETS];
	struct vm_retarget_state *state[VM_SINK_SETS];
	float values[VM_SINK_SETS][VM_RETARGET_MAX_TARGETS];
	const float *rows[VM_SINK_SETS];
	double fps;
	bool broken; /* its sets failed to load for the current model */
};

static void drop_sets(struct vm_sink *s)
{
	for (int i = 0; i < VM_SINK_SETS; i++) {
		vm_retarget_state_free(s->state[i]);
		vm_retarget_free(s->sets[i]);
		s->state[i] = NULL;
		s->sets[i] = NULL;
	}
}

/* The sets again for model m (at creation, and when the utterances' model
 * changed), and the back end told of their names. */
static int load_sets(struct vm_sink *s, const struct vm_model *m, char *why, size_t why_len)
{
	char inner[400];
	drop_sets(s);
	s->model = m;
	for (int i = 0; i < s->n_sets; i++) {
		int e = vm_retarget_load(s->set_names[i], m, &s->sets[i], inner, sizeof inner);
		if (e < 0) {
			snprintf(why, why_len, "%s.output: %s", s->where, inner);
			return e;
		}
		if (vm_retarget_count(s->sets[i]) > VM_RETARGET_MAX_TARGETS) {
			snprintf(why, why_len, "%s.output: set %s has more than %d targets",
				 s->where, s->set_names[i], VM_RETARGET_MAX_TARGETS);
			return -EINVAL;
		}
		if (vm_retarget_has_state(s->sets[i]) &&
		    (e = vm_retarget_state_new(s->sets[i], s->fps, &s->state[i])) < 0) {
			snprintf(why, why_len, "%s: out of memory", s->where);
			return e;
		}
	}
	return s->be->bind(s->impl, (const struct vm_retarget *const *)s->sets, s->n_sets, why,
			   why_len);
}

int vm_sink_new(const struct vm_sink_config *c, int index, const struct vm_model *m,
		const struct vm_sink_env *env, struct vm_sink **out, char *why, size_t why_len)
{
	const struct vm_sink_backend *be =
		c->type == VM_SINK_VMC ? &vm_sink_vmc
		: c->type == VM_SINK_VTUBESTUDIO ? &vm_sink_vtubestudio : NULL;
	if (!be) {
		snprintf(why, why_len, "sinks[%d].type: want \"vmc\" or \"vtubestudio\"", index);
		return -EINVAL;
	}
	struct vm_sink *s = calloc(1, sizeof *s);
	if (!s) {
		snprintf(why, why_len, "sinks[%d]: out of memory", index);
		return -ENOMEM;
	}
	s->be = be;
	s->fps = env->fps;
	snprintf(s->session, sizeof s->session, "%s", c->session);
	snprintf(s->where, sizeof s->where, "sinks[%d]", index);
	const char *names[VM_SINK_SETS] = {0};
	s->n_sets = be->sets(c, names);
	for (int i = 0; i < s->n_sets; i++)
		snprintf(s->set_names[i], sizeof s->set_names[i], "%s", names[i]);
	for (int i = 0; i < VM_SINK_SETS; i++)
		s->rows[i] = s->values[i];
	int e = be->open(c, s->where, env, &s->impl, why, why_len);
	if (e < 0) {
		free(s);
		return e;
	}
	if ((e = load_sets(s, m, why, why_len)) < 0 ||
	    (be->start && (e = be->start(s->impl)) < 0)) {
		vm_sink_free(s);
		return e;
	}
	*out = s;
	return 0;
}

void vm_sink_free(struct vm_sink *s)
{
	if (!s)
		return;
	if (s->impl)
		s->be->close(s->impl);
	drop_sets(s);
	free(s);
}

const char *vm_sink_session(const struct vm_sink *s)
{
	return s->session;
}

void vm_sink_frame(struct vm_sink *s, const struct vm_model *m, uint64_t k, const float *weights)
{
	if (m != s->model) {
		/* Another model (a reload): the sets resolved its visemes by
		 * index, so they are loaded again, once, for it. */
		char why[512];
		s->broken = load_sets(s, m, why, sizeof why) < 0;
		if (s->broken)
			fprintf(stderr, "visemed: %s: sends nothing for this model: %s\n", s->where,
				why);
	}
	if (s->broken)
		return;
	for (int i = 0; i < s->n_sets; i++) {
		if (k == 0 && s->state[i])
			vm_retarget_state_reset(s->state[i]); /* a new utterance */
		vm_retarget_apply(s->sets[i], s->state[i], weights, s->values[i]);
	}
	s->be->frame(s->impl, s->rows, k);
}

void vm_sink_default_state_dir(char *dir, size_t cap)
{
	const char *sd = getenv("STATE_DIRECTORY"), *xdg = getenv("XDG_STATE_HOME"),
		   *home = getenv("HOME");
	dir[0] = '\0';
	if (sd && sd[0]) {
		size_t n = strcspn(sd, ":"); /* systemd lists one per StateDirectory= entry */
		snprintf(dir, cap, "%.*s", (int)n, sd);
	} else if (xdg && xdg[0] == '/') {
		snprintf(dir, cap, "%s/visemed", xdg);
	} else if (home && home[0]) {
		snprintf(dir, cap, "%s/.local/state/visemed", home);
	}
}
