/* visemed — PortAudio capture (see capture.h).
 *
 * PortAudio runs in a child process of its own.  Opening a device can take
 * a few hundred milliseconds, and PortAudio 19.6 aborts (pa_jack.c) or hangs
 * when the sound server behind a device goes away; neither may stop the
 * daemon's 60 Hz clock.  So the daemon forks a capture process that:
 *   - opens the device; PortAudio's callback only copies samples into a
 *     lock-free SPSC ring (visemed/ring.h) and counts overruns;
 *   - drains the ring every 10 ms into a pipe, as records;
 *   - exits, without touching PortAudio again, when the stream stops or
 *     delivers nothing for 2 s.
 * The main thread reads the pipe without blocking in vm_capture_poll(); when
 * the child is gone it waits retry_s and forks another.  The child closes
 * every descriptor but the pipe, so it holds no client connection open.
 */
#include <errno.h>
#include <fcntl.h>
#include <portaudio.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#ifdef VM_LINUX_INTERFACES
#include <sys/prctl.h>
#endif
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "capture.h"
#include "ring.h"

#define NS 1000000000LL
/* A stream that delivered nothing for this long is taken as gone. */
#define STALL_NS (2 * NS)
#define DRAIN_NS (10 * 1000000LL)
#define MAX_PAYLOAD 8192

enum record { REC_UP, REC_SAMPLES, REC_OVERRUNS, REC_DOWN };

struct header {
	uint32_t kind, len; /* len bytes of payload follow */
};

struct vm_capture {
	char device[256];
	double rate;
	int64_t retry_ns;
	pid_t child;
	int fd; /* read end of the pipe, -1 without a child */
	int64_t next_try_ns;
	bool up, logged_down;
	char down_why[200];
	uint64_t overruns;
	/* records being parsed */
	unsigned char buf[sizeof(struct header) + MAX_PAYLOAD];
	size_t have;
	size_t sample_pos; /* samples of the current record already handed out */
};

/* ---- the child ---- */

struct child {
	struct vm_ring ring;
	float *data;
	int fd;
};

/* Runs on PortAudio's thread: copy, count, nothing else.  [RT] */
static int on_audio(const void *input, void *output, unsigned long frames,
		    const PaStreamCallbackTimeInfo *time, PaStreamCallbackFlags flags, void *user)
{
	(void)output;
	(void)time;
	(void)flags;
	struct child *c = user;
	if (input)
		vm_ring_write(&c->ring, input, (uint32_t)frames);
	return paContinue;
}

static void put_record(int fd, enum record kind, const void *p, size_t len)
{
	struct header h = {.kind = kind, .len = (uint32_t)len};
	unsigned char buf[sizeof h + MAX_PAYLOAD];
	memcpy(buf, &h, sizeof h);
	memcpy(buf + sizeof h, p, len);
	size_t n = sizeof h + len, off = 0;
	while (off < n) {
		ssize_t k = write(fd, buf + off, n - off);
		if (k < 0 && errno == EINTR)
			continue;
		if (k <= 0)
			_exit(1); /* the daemon is gone */
		off += (size_t)k;
	}
}

static void __attribute__((noreturn)) child_down(int fd, const char *what, const char *detail)
{
	char msg[200];
	snprintf(msg, sizeof msg, "%s%s%s", what, detail ? ": " : "", detail ? detail : "");
	put_record(fd, REC_DOWN, msg, strlen(msg));
	/* No Pa_Terminate: with its server gone it aborts or hangs. */
	_exit(0);
}

static PaDeviceIndex find_device(const char *name)
{
	if (!name[0])
		return Pa_GetDefaultInputDevice();
	int n = Pa_GetDeviceCount();
	for (int i = 0; i < n; i++) {
		const PaDeviceInfo *d = Pa_GetDeviceInfo(i);
		if (d && d->maxInputChannels > 0 && strstr(d->name, name))
			return i;
	}
	return paNoDevice;
}

static int64_t mono_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static void __attribute__((noreturn)) child_main(int fd, const char *device, double rate,
						 pid_t parent)
{
	/* Only the pipe stays open: no client socket lives on in here. */
	if (dup2(fd, 3) < 0)
		_exit(1);
	fd = 3;
#ifdef VM_LINUX_INTERFACES
	close_range(4, ~0U, 0);
#else
	long max = sysconf(_SC_OPEN_MAX);
	for (long i = 4; i < (max > 0 && max < 65536 ? max : 65536); i++)
		close((int)i);
#endif
	int null = open("/dev/null", O_RDWR);
	if (null >= 0) { /* ALSA and JACK talk a lot while scanning */
		dup2(null, 1);
		dup2(null, 2);
	}
	sigset_t all;
	sigfillset(&all);
	sigprocmask(SIG_UNBLOCK, &all, NULL);
	signal(SIGPIPE, SIG_DFL);
#ifdef VM_LINUX_INTERFACES
	prctl(PR_SET_PDEATHSIG, SIGKILL); /* at once, rather than at the next check */
#endif

	struct child c = {.fd = fd};
	uint32_t cap = 1;
	while (cap < 2 * (uint32_t)rate)
		cap <<= 1;
	c.data = calloc(cap, sizeof(float));
	if (!c.data)
		child_down(fd, "out of memory", NULL);
	vm_ring_init(&c.ring, c.data, cap);

	PaError e = Pa_Initialize();
	if (e != paNoError)
		child_down(fd, "PortAudio failed to initialise", Pa_GetErrorText(e));
	PaDeviceIndex dev = find_device(device);
	if (dev == paNoDevice)
		child_down(fd, device[0] ? "no input device matches" : "no default input device",
			   device[0] ? device : NULL);
	const PaDeviceInfo *info = Pa_GetDeviceInfo(dev);
	PaStreamParameters in = {
		.device = dev,
		.channelCount = 1,
		.sampleFormat = paFloat32,
		.suggestedLatency = info ? info->defaultLowInputLatency : 0.02,
	};
	PaStream *stream;
	e = Pa_OpenStream(&stream, &in, NULL, rate, paFramesPerBufferUnspecified, paNoFlag,
			  on_audio, &c);
	if (e == paNoError)
		e = Pa_StartStream(stream);
	if (e != paNoError)
		child_down(fd, "cannot open the input device", Pa_GetErrorText(e));
	const char *name = info ? info->name : "?";
	put_record(fd, REC_UP, name, strlen(name));

	float block[MAX_PAYLOAD / sizeof(float)];
	int64_t last_data = mono_ns();
	uint64_t overruns = 0;
	for (;;) {
		struct timespec nap = {0, DRAIN_NS};
		nanosleep(&nap, NULL);
		if (getppid() != parent)
			_exit(0); /* the daemon is gone */
		uint32_t n;
		while ((n = vm_ring_read(&c.ring, block, sizeof block / sizeof *block)) > 0) {
			put_record(fd, REC_SAMPLES, block, n * sizeof(float));
			last_data = mono_ns();
		}
		if (vm_ring_overruns(&c.ring) != overruns) {
			overruns = vm_ring_overruns(&c.ring);
			put_record(fd, REC_OVERRUNS, &overruns, sizeof overruns);
		}
		if (Pa_IsStreamActive(stream) != 1)
			child_down(fd, "the input stream stopped", NULL);
		if (mono_ns() - last_data > STALL_NS)
			child_down(fd, "the input device delivers nothing", NULL);
	}
}

/* ---- the daemon's side ---- */

int vm_capture_new(const char *device, double rate_hz, double retry_s, struct vm_capture **out,
		   char *why, size_t why_len)
{
	struct vm_capture *c = calloc(1, sizeof *c);
	if (!c) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	snprintf(c->device, sizeof c->device, "%s", device ? device : "");
	c->rate = rate_hz;
	c->retry_ns = (int64_t)(retry_s * NS);
	c->fd = -1;
	*out = c;
	return 0;
}

static void reap(struct vm_capture *c)
{
	if (c->child > 0) {
		kill(c->child, SIGKILL);
		waitpid(c->child, NULL, 0);
	}
	c->child = 0;
	if (c->fd >= 0)
		close(c->fd);
	c->fd = -1;
	c->have = c->sample_pos = 0;
}

void vm_capture_free(struct vm_capture *c)
{
	if (!c)
		return;
	reap(c);
	free(c);
}

static void spawn(struct vm_capture *c, int64_t now)
{
	c->next_try_ns = now + c->retry_ns;
	int p[2];
	if (pipe(p) < 0)
		return;
	fcntl(p[0], F_SETFD, FD_CLOEXEC);
	fcntl(p[1], F_SETFD, FD_CLOEXEC);
	pid_t parent = getpid(), pid = fork();
	if (pid < 0) {
		close(p[0]);
		close(p[1]);
		return;
	}
	if (pid == 0) {
		close(p[0]);
		child_main(p[1], c->device, c->rate, parent);
	}
	close(p[1]);
	fcntl(p[0], F_SETFL, O_NONBLOCK);
	c->child = pid;
	c->fd = p[0];
	c->down_why[0] = '\0';
}

/* The child is gone (or said why it goes): log once per outage. */
static void went_down(struct vm_capture *c)
{
	if (c->child > 0 && !c->down_why[0]) {
		int status = 0;
		kill(c->child, SIGKILL);
		waitpid(c->child, &status, 0);
		c->child = 0;
		if (WIFSIGNALED(status) && WTERMSIG(status) != SIGKILL)
			snprintf(c->down_why, sizeof c->down_why,
				 "the capture process died (signal %d)", WTERMSIG(status));
		else
			snprintf(c->down_why, sizeof c->down_why, "the capture process ended");
	}
	if (!c->logged_down)
		fprintf(stderr, "visemed: capture: %s; retrying every %g s\n", c->down_why,
			(double)c->retry_ns / NS);
	c->logged_down = true;
	c->up = false;
	reap(c);
}

/* Reads what the pipe holds; false at its end (the child exited). */
static bool read_more(struct vm_capture *c)
{
	ssize_t k = read(c->fd, c->buf + c->have, sizeof c->buf - c->have);
	if (k > 0) {
		c->have += (size_t)k;
		return true;
	}
	if (k < 0 && (errno == EAGAIN || errno == EINTR))
		return true;
	return false; /* end of file: the child exited */
}

size_t vm_capture_poll(struct vm_capture *c, int64_t now, float *out, size_t cap, bool *up)
{
	size_t n = 0;
	if (c->fd < 0 && now >= c->next_try_ns)
		spawn(c, now);
	while (c->fd >= 0 && n < cap) {
		struct header h = {0};
		if (c->have >= sizeof h)
			memcpy(&h, c->buf, sizeof h);
		if (h.len > MAX_PAYLOAD) {
			snprintf(c->down_why, sizeof c->down_why, "the capture process is confused");
			went_down(c);
			break;
		}
		if (c->have < sizeof h || c->have < sizeof h + h.len) {
			size_t before = c->have;
			if (!read_more(c)) {
				went_down(c);
				break;
			}
			if (c->have == before)
				break; /* nothing more for now */
			continue;
		}
		unsigned char *p = c->buf + sizeof h;
		bool done = true;
		switch (h.kind) {
		case REC_UP:
			fprintf(stderr, "visemed: capture: recording from '%.*s' at %g Hz\n",
				(int)h.len, (const char *)p, c->rate);
			c->up = true;
			c->logged_down = false;
			break;
		case REC_SAMPLES: {
			size_t total = h.len / sizeof(float), k = total - c->sample_pos;
			if (k > cap - n) {
				k = cap - n;
				done = false;
			}
			memcpy(out + n, p + c->sample_pos * sizeof(float), k * sizeof(float));
			n += k;
			c->sample_pos += k;
			break;
		}
		case REC_OVERRUNS:
			if (h.len == sizeof c->overruns)
				memcpy(&c->overruns, p, sizeof c->overruns);
			break;
		case REC_DOWN:
			snprintf(c->down_why, sizeof c->down_why, "%.*s", (int)h.len, (const char *)p);
			went_down(c);
			*up = false;
			return n;
		default:
			break;
		}
		if (done) {
			size_t used = sizeof h + h.len;
			memmove(c->buf, c->buf + used, c->have - used);
			c->have -= used;
			c->sample_pos = 0;
		}
	}
	*up = c->up;
	return n;
}

uint64_t vm_capture_overruns(struct vm_capture *c)
{
	return c->overruns;
}

int vm_capture_list(FILE *out)
{
	/* ALSA and JACK print pages while PortAudio scans: keep them out. */
	fflush(stderr);
	int saved = dup(2), null = open("/dev/null", O_WRONLY);
	if (null >= 0) {
		dup2(null, 2);
		close(null);
	}
	PaError e = Pa_Initialize();
	int n = e == paNoError ? Pa_GetDeviceCount() : 0, shown = 0;
	PaDeviceIndex def = e == paNoError ? Pa_GetDefaultInputDevice() : paNoDevice;
	for (int i = 0; i < n; i++) {
		const PaDeviceInfo *d = Pa_GetDeviceInfo(i);
		if (!d || d->maxInputChannels <= 0)
			continue;
		const PaHostApiInfo *h = Pa_GetHostApiInfo(d->hostApi);
		fprintf(out, "%s%d\t%s\t%s\t%d ch\t%g Hz\n", i == def ? "*" : " ", i, d->name,
			h ? h->name : "?", d->maxInputChannels, d->defaultSampleRate);
		shown++;
	}
	if (e == paNoError)
		Pa_Terminate();
	fflush(stderr);
	if (saved >= 0) {
		dup2(saved, 2);
		close(saved);
	}
	if (e != paNoError) {
		fprintf(stderr, "visemed devices: PortAudio: %s\n", Pa_GetErrorText(e));
		return -EIO;
	}
	if (!shown)
		fprintf(out, "no input devices\n");
	return shown;
}
