/* visemed — the VMC protocol sink (sink.h): each frame one OSC bundle,
 *   /VMC/Ext/Blend/Val ,sf NAME VALUE    for every target of the output set
 *   /VMC/Ext/Blend/Apply                 once, last
 * sent over UDP to a VMC "Marionette" (VSeeFace, VNyan, Warudo ... listen
 * on 39539 by default), which applies the values it has received when the
 * Apply arrives.
 *
 * liblo builds the bundle once, when the set is bound: its messages' float
 * arguments are then rewritten in place through lo_message_get_argv(), and
 * the bundle is serialised into a buffer sized at bind time, so that a frame
 * allocates nothing.  The datagram goes out on a socket of our own, not
 * liblo's: non-blocking and connected, so that a receiver that is not
 * running costs one failed send() (ECONNREFUSED, from the ICMP reply to an
 * earlier datagram) and a full socket buffer drops the frame instead of
 * waiting.  Both are counted in /metrics and never logged per frame.
 */
#include <errno.h>
#include <netdb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <lo/lo.h>

#include "metrics.h"
#include "sink.h"

struct vmc {
	int fd;
	char where[32];
	lo_bundle bundle;
	int n;                             /* values per frame */
	float *val[VM_RETARGET_MAX_TARGETS]; /* each message's float argument */
	unsigned char *buf;
	size_t cap;
	bool refused_said;
	unsigned delivered; /* sends in a row without a refusal */
};

static int vmc_sets(const struct vm_sink_config *c, const char **names)
{
	names[0] = c->output[0] ? c->output : "vrm0";
	return 1;
}

static int vmc_open(const struct vm_sink_config *c, const char *where,
		    const struct vm_sink_env *env, void **impl, char *why, size_t why_len)
{
	(void)env;
	char port[16];
	snprintf(port, sizeof port, "%d", c->port);
	struct addrinfo hints = {.ai_socktype = SOCK_DGRAM, .ai_flags = AI_NUMERICSERV}, *ai;
	int e = getaddrinfo(c->address, port, &hints, &ai);
	if (e) {
		snprintf(why, why_len, "%s.address: cannot resolve \"%s\": %s", where, c->address,
			 gai_strerror(e));
		return -EINVAL;
	}
	struct vmc *v = calloc(1, sizeof *v);
	if (!v) {
		freeaddrinfo(ai);
		snprintf(why, why_len, "%s: out of memory", where);
		return -ENOMEM;
	}
	snprintf(v->where, sizeof v->where, "%s", where);
	v->fd = socket(ai->ai_family, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	if (v->fd < 0 || connect(v->fd, ai->ai_addr, ai->ai_addrlen) < 0) {
		e = -errno;
		snprintf(why, why_len, "%s: cannot address %s port %d: %s", where, c->address, c->port,
			 strerror(errno));
		freeaddrinfo(ai);
		if (v->fd >= 0)
			close(v->fd);
		free(v);
		return e;
	}
	freeaddrinfo(ai);
	fprintf(stderr, "visemed: %s: VMC to %s:%d (set %s) for session %s\n", where, c->address,
		c->port, c->output[0] ? c->output : "vrm0", c->session);
	*impl = v;
	return 0;
}

static int vmc_bind(void *impl, const struct vm_retarget *const *sets, int n_sets, char *why,
		    size_t why_len)
{
	struct vmc *v = impl;
	const struct vm_retarget *r = sets[0];
	(void)n_sets;
	lo_bundle_free_recursive(v->bundle);
	free(v->buf);
	v->buf = NULL;
	v->n = 0;
	v->bundle = lo_bundle_new(LO_TT_IMMEDIATE);
	if (!v->bundle)
		goto oom;
	int n = vm_retarget_count(r);
	for (int i = 0; i < n; i++) {
		lo_message m = lo_message_new();
		if (!m || lo_message_add_string(m, vm_retarget_name(r, i)) < 0 ||
		    lo_message_add_float(m, 0.0f) < 0 ||
		    lo_bundle_add_message(v->bundle, "/VMC/Ext/Blend/Val", m) < 0) {
			lo_message_free(m);
			goto oom;
		}
		/* after the last add: argv points into the message's data */
		lo_arg **argv = lo_message_get_argv(m);
		if (!argv)
			goto oom;
		/* the float itself, not through the union: OSC aligns arguments
		 * to 4 bytes, lo_arg wants 8 (UBSan) */
		v->val[i] = (float *)(void *)argv[1];
	}
	lo_message apply = lo_message_new();
	if (!apply || lo_bundle_add_message(v->bundle, "/VMC/Ext/Blend/Apply", apply) < 0) {
		lo_message_free(apply);
		goto oom;
	}
	v->cap = lo_bundle_length(v->bundle);
	v->buf = malloc(v->cap);
	if (!v->buf)
		goto oom;
	v->n = n;
	return 0;
oom:
	snprintf(why, why_len, "%s: out of memory", v->where);
	return -ENOMEM;
}

static void vmc_frame(void *impl, const float *const *values, uint64_t k)
{
	struct vmc *v = impl;
	(void)k;
	if (!v->buf)
		return;
	for (int i = 0; i < v->n; i++)
		*v->val[i] = values[0][i];
	size_t len = v->cap;
	if (!lo_bundle_serialise(v->bundle, v->buf, &len) || len > v->cap)
		return;
	if (send(v->fd, v->buf, len, MSG_DONTWAIT | MSG_NOSIGNAL) == (ssize_t)len) {
		vm_metrics.vmc_bundles_sent++;
		/* While nobody listens every other send succeeds (the refusal is
		 * reported at the next one): an outage ends after a second of
		 * frames without one, and the next is said again. */
		if (++v->delivered >= 60)
			v->refused_said = false;
		return;
	}
	v->delivered = 0;
	if (errno == ECONNREFUSED) {
		vm_metrics.vmc_refused++; /* nobody listens there (yet) */
		if (!v->refused_said) {
			v->refused_said = true;
			fprintf(stderr, "visemed: %s: no VMC receiver is listening; frames are "
					"dropped until one is (visemed_vmc_refused_total)\n",
				v->where);
		}
	} else {
		vm_metrics.vmc_send_errors++; /* EAGAIN: the socket buffer is full */
	}
}

static void vmc_close(void *impl)
{
	struct vmc *v = impl;
	lo_bundle_free_recursive(v->bundle);
	free(v->buf);
	close(v->fd);
	free(v);
}

const struct vm_sink_backend vm_sink_vmc = {
	.type = "vmc",
	.sets = vmc_sets,
	.open = vmc_open,
	.bind = vmc_bind,
	.frame = vmc_frame,
	.close = vmc_close,
};
