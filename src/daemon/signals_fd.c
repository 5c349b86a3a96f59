/* visemed — signals from a Linux signalfd (see signals.h). */
#include <errno.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include "signals.h"
#include "watch.h"

struct vm_signals {
	int fd;
	vm_signal_fn fn;
	void *arg;
};

const char vm_signals_name[] = "signalfd";

static void wanted(sigset_t *set)
{
	sigemptyset(set);
	sigaddset(set, SIGTERM);
	sigaddset(set, SIGINT);
	sigaddset(set, SIGHUP);
	sigaddset(set, SIGQUIT);
}

void vm_signals_prepare(void)
{
	/* Blocked in every thread, they reach the signalfd only. */
	sigset_t set;
	wanted(&set);
	pthread_sigmask(SIG_BLOCK, &set, NULL);
}

static void readable(int fd, void *arg)
{
	struct vm_signals *s = arg;
	struct signalfd_siginfo si;
	while (read(fd, &si, sizeof si) == sizeof si)
		s->fn((int)si.ssi_signo, s->arg);
}

int vm_signals_start(struct lws_vhost *vh, vm_signal_fn fn, void *arg, struct vm_signals **out)
{
	struct vm_signals *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	*s = (struct vm_signals){.fn = fn, .arg = arg};
	sigset_t set;
	wanted(&set);
	s->fd = signalfd(-1, &set, SFD_NONBLOCK | SFD_CLOEXEC);
	int e = s->fd < 0 ? -errno : vm_watch_fd(vh, s->fd, readable, s);
	if (e) {
		vm_signals_free(s);
		return e;
	}
	*out = s;
	return 0;
}

void vm_signals_free(struct vm_signals *s)
{
	if (!s)
		return;
	if (s->fd >= 0)
		close(s->fd);
	free(s);
}
