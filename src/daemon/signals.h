/* visemed — SIGTERM, SIGINT, SIGQUIT and SIGHUP delivered to the event loop, as
 * calls on the main thread (never from a signal handler).
 *
 * Back ends, one compiled (src/daemon/meson.build): signals_fd.c (Linux: the
 * signals blocked in every thread and read from a signalfd) and
 * signals_pipe.c (POSIX: a handler writes the signal's number into a
 * non-blocking pipe the loop watches).
 */
#ifndef VISEMED_SIGNALS_H
#define VISEMED_SIGNALS_H

#include <libwebsockets.h>

struct vm_signals;

typedef void (*vm_signal_fn)(int signo, void *arg);

/* Before any thread exists (PortAudio's, libwebsockets'), so that threads
 * inherit what the back end needs of the signal mask. */
void vm_signals_prepare(void);

/* From now on the signals come to fn through the loop of vh.  Returns 0 or
 * a negative errno. */
int vm_signals_start(struct lws_vhost *vh, vm_signal_fn fn, void *arg, struct vm_signals **out);
/* After lws_context_destroy(). */
void vm_signals_free(struct vm_signals *s);

extern const char vm_signals_name[];

#endif
