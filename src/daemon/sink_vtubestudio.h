/* visemed — the lws protocol of VTube Studio sinks (sink.h): list it in the
 * vhost's protocols, so that their client connections run in the daemon's
 * own event loop. */
#ifndef VISEMED_SINK_VTUBESTUDIO_H
#define VISEMED_SINK_VTUBESTUDIO_H

#include <libwebsockets.h>

#define VM_SINK_VTS_PROTOCOL "visemed-vtubestudio"
int vm_sink_vts_callback(struct lws *wsi, enum lws_callback_reasons reason, void *user,
			 void *in, size_t len);

#endif
