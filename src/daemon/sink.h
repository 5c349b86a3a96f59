/* visemed — sinks: a session's frames sent somewhere that is not a
 * WebSocket consumer of the daemon, in the protocol VTuber software listens
 * on.  Back ends, one file each:
 *   sink_vmc.c          VMC protocol (OSC over UDP, liblo) to VSeeFace,
 *                       VNyan, Warudo ...; sink_vmc_none.c without liblo
 *   sink_vtubestudio.c  VTube Studio's public plugin API (a WebSocket
 *                       client on the daemon's own libwebsockets context)
 *
 * A sink names the session it follows by id ("mic", or any session a
 * producer starts) and receives every frame of it: the server's
 * vm_session_ops.frame hook hands the model's viseme weights to
 * vm_sink_frame(), which retargets them to the sink's output sets
 * (visemed/retarget.h) and gives the values to the back end.  Nothing a
 * sink does can delay a frame or lose one for anybody else: a VMC datagram
 * that cannot be sent is dropped and counted, and VTube Studio gets the
 * latest frame whenever its socket can take one.
 *
 * Main thread only.  vm_sink_new() allocates; vm_sink_frame() does not,
 * but for the one frame after the utterances' model changed (a SIGHUP that
 * loaded another model), whose output sets are loaded again for it.
 */
#ifndef VISEMED_SINK_H
#define VISEMED_SINK_H

#include <stddef.h>
#include <stdint.h>

#include "visemed/model.h"
#include "visemed/retarget.h"

struct lws_context;
struct lws_vhost;

#define VM_SINK_MAX 8     /* sinks of one daemon */
#define VM_SINK_SETS 2    /* output sets of one sink */

enum vm_sink_type { VM_SINK_VMC = 1, VM_SINK_VTUBESTUDIO = 2 };

struct vm_sink_config {
	enum vm_sink_type type;
	char session[65];   /* the session followed */
	char output[1024];  /* vmc: the output set, a name or a path ("vrm0") */
	char address[256];  /* vmc: the receiver's host ("127.0.0.1") */
	int port;           /* vmc: its UDP port (39539 is VMC's usual) */
	char url[512];      /* vtubestudio: "ws://127.0.0.1:8001" */
};

/* What every sink shares: the event loop (VTube Studio's connection) and
 * where state is kept (VTube Studio's token). */
struct vm_sink_env {
	struct lws_context *ctx;
	struct lws_vhost *vhost;
	const char *state_dir;
	double fps;
};

struct vm_sink;

/* Makes sink number `index` of the configuration (errors name the key as
 * "sinks[index].KEY"), its output sets loaded against model m.  0, or a
 * negative errno with the reason. */
int vm_sink_new(const struct vm_sink_config *c, int index, const struct vm_model *m,
		const struct vm_sink_env *env, struct vm_sink **out, char *why, size_t why_len);
/* NULL is allowed. */
void vm_sink_free(struct vm_sink *s);

const char *vm_sink_session(const struct vm_sink *s);

/* Frame k of the followed session's utterance: the n_visemes weights of
 * model m.  [RT] (see the opening comment for the model change). */
void vm_sink_frame(struct vm_sink *s, const struct vm_model *m, uint64_t k, const float *weights);

/* ---- for the back ends ---- */

/* One back end: the output sets it wants for a configuration, and what it
 * does with their values.  `bind` is called with the sets loaded (again,
 * after a model change) before the frames that use them; `frame` gets one
 * array per set, vm_retarget_count() values each, and must not allocate. */
struct vm_sink_backend {
	const char *type; /* as in the configuration: "vmc" */
	/* The set names for c (up to VM_SINK_SETS); returns how many. */
	int (*sets)(const struct vm_sink_config *c, const char **names);
	int (*open)(const struct vm_sink_config *c, const char *where,
		    const struct vm_sink_env *env, void **impl, char *why, size_t why_len);
	int (*bind)(void *impl, const struct vm_retarget *const *sets, int n, char *why,
		    size_t why_len);
	void (*frame)(void *impl, const float *const *values, uint64_t k);
	/* Optional: the sink is complete (after the first bind). */
	int (*start)(void *impl);
	void (*close)(void *impl);
};

extern const struct vm_sink_backend vm_sink_vmc;
extern const struct vm_sink_backend vm_sink_vtubestudio;

/* VTube Studio's connections run under an lws protocol of their own
 * (sink_vtubestudio.h), which the server lists in its vhost. */

/* The state directory when none is configured: $STATE_DIRECTORY (systemd's
 * StateDirectory=, its first entry), else $XDG_STATE_HOME/visemed, else
 * ~/.local/state/visemed.  Empty when none can be found. */
void vm_sink_default_state_dir(char *dir, size_t cap);

#endif
