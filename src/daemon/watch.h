/* visemed — file descriptors the event loop watches for input (the pacing
 * clock's timer, the signal pipe), whichever loop libwebsockets runs on:
 * each is adopted into it as a raw file and its handler runs when it is
 * readable.  Main thread only. */
#ifndef VISEMED_WATCH_H
#define VISEMED_WATCH_H

#include <libwebsockets.h>

typedef void (*vm_watch_fn)(int fd, void *arg);

/* Watches fd until the context is destroyed (fd stays the caller's).
 * Returns 0, -ENOSPC when four are watched already, or -EIO. */
int vm_watch_fd(struct lws_vhost *vh, int fd, vm_watch_fn fn, void *arg);

/* The protocol the watched descriptors are adopted under: list it in the
 * vhost's protocols. */
#define VM_WATCH_PROTOCOL_NAME "visemed-raw"
int vm_watch_callback(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
		      size_t len);

#endif
