/* visemed — signals through a self-pipe (see signals.h): the POSIX way,
 * for systems without signalfd.  The handler only writes the signal's
 * number (write() is async-signal-safe); a full pipe drops it, which loses
 * nothing, as a signal already waits there. */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "signals.h"
#include "watch.h"

struct vm_signals {
	int fds[2]; /* read, write */
	vm_signal_fn fn;
	void *arg;
};

const char vm_signals_name[] = "self-pipe";

static volatile sig_atomic_t pipe_w = -1;

static void handler(int signo)
{
	int saved = errno;
	unsigned char b = (unsigned char)signo;
	if (pipe_w >= 0 && write(pipe_w, &b, 1) < 0) {
		/* full: a signal already waits to be read */
	}
	errno = saved;
}

void vm_signals_prepare(void)
{
	/* nothing to block: the handler runs on whichever thread it lands */
}

static void readable(int fd, void *arg)
{
	struct vm_signals *s = arg;
	unsigned char b[16];
	ssize_t n;
	while ((n = read(fd, b, sizeof b)) > 0)
		for (ssize_t i = 0; i < n; i++)
			s->fn(b[i], s->arg);
}

static int nonblocking(int fd)
{
	int fl = fcntl(fd, F_GETFL);
	return fl < 0 || fcntl(fd, F_SETFL, fl | O_NONBLOCK) < 0 ||
			       fcntl(fd, F_SETFD, FD_CLOEXEC) < 0
		       ? -errno
		       : 0;
}

int vm_signals_start(struct lws_vhost *vh, vm_signal_fn fn, void *arg, struct vm_signals **out)
{
	struct vm_signals *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	*s = (struct vm_signals){.fds = {-1, -1}, .fn = fn, .arg = arg};
	int e = pipe(s->fds) < 0 ? -errno : 0;
	if (!e)
		e = nonblocking(s->fds[0]);
	if (!e)
		e = nonblocking(s->fds[1]);
	if (!e)
		e = vm_watch_fd(vh, s->fds[0], readable, s);
	if (e) {
		vm_signals_free(s);
		return e;
	}
	pipe_w = s->fds[1];
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = handler;
	sigemptyset(&sa.sa_mask);
	sa.sa_flags = SA_RESTART;
	sigaction(SIGTERM, &sa, NULL);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGHUP, &sa, NULL);
	sigaction(SIGQUIT, &sa, NULL);
	*out = s;
	return 0;
}

void vm_signals_free(struct vm_signals *s)
{
	if (!s)
		return;
	pipe_w = -1;
	signal(SIGTERM, SIG_DFL);
	signal(SIGINT, SIG_DFL);
	signal(SIGHUP, SIG_DFL);
	signal(SIGQUIT, SIG_DFL);
	for (int i = 0; i < 2; i++)
		if (s->fds[i] >= 0)
			close(s->fds[i]);
	free(s);
}
