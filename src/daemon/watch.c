/* visemed — watched descriptors (see watch.h). */
#include <errno.h>

#include "watch.h"

#define MAX_WATCHES 4

static struct watch {
	int fd;
	vm_watch_fn fn;
	void *arg;
} watches[MAX_WATCHES];
static int n_watches;

int vm_watch_fd(struct lws_vhost *vh, int fd, vm_watch_fn fn, void *arg)
{
	if (n_watches == MAX_WATCHES)
		return -ENOSPC;
	struct watch *w = &watches[n_watches];
	*w = (struct watch){.fd = fd, .fn = fn, .arg = arg};
	lws_sock_file_fd_type u = {.filefd = fd};
	struct lws *wsi = lws_adopt_descriptor_vhost(vh, LWS_ADOPT_RAW_FILE_DESC, u,
						     VM_WATCH_PROTOCOL_NAME, NULL);
	if (!wsi)
		return -EIO;
	lws_set_opaque_user_data(wsi, w);
	n_watches++;
	return 0;
}

int vm_watch_callback(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
		      size_t len)
{
	(void)user;
	(void)in;
	(void)len;
	struct watch *w = lws_get_opaque_user_data(wsi);
	if (reason == LWS_CALLBACK_RAW_RX_FILE && w)
		w->fn(w->fd, w->arg);
	else if (reason == LWS_CALLBACK_RAW_CLOSE_FILE && w)
		n_watches = 0; /* the context is going: every watch goes with it */
	return 0;
}
