/* visemed — PortAudio capture (see capture.h). */
#include <portaudio.h>
#include <stdlib.h>
#include <string.h>

#include "capture.h"
#include "visemed/ring.h"

#define NS 1000000000LL
/* A stream that delivered nothing for this long is taken as gone. */
#define STALL_NS (2 * NS)

struct vm_capture {
	char device[256];
	double rate;
	int64_t retry_ns;
	PaStream *stream;
	bool pa_up;
	int64_t next_try_ns;
	int64_t last_data_ns;
	bool logged_down;
	struct vm_ring ring;
	float *ring_data;
};

/* Runs on PortAudio's thread: copy, count, nothing else.  [RT] */
static int on_audio(const void *input, void *output, unsigned long frames,
		    const PaStreamCallbackTimeInfo *time, PaStreamCallbackFlags flags, void *user)
{
	(void)output;
	(void)time;
	(void)flags;
	struct vm_capture *c = user;
	if (input)
		vm_ring_write(&c->ring, input, (uint32_t)frames);
	return paContinue;
}

struct vm_capture *vm_capture_new(const char *device, double rate_hz, double retry_s, char *why,
				  size_t why_len)
{
	struct vm_capture *c = calloc(1, sizeof *c);
	if (!c) {
		snprintf(why, why_len, "out of memory");
		return NULL;
	}
	snprintf(c->device, sizeof c->device, "%s", device ? device : "");
	c->rate = rate_hz;
	c->retry_ns = (int64_t)(retry_s * NS);
	uint32_t cap = 1;
	while (cap < 2 * (uint32_t)rate_hz)
		cap <<= 1;
	c->ring_data = calloc(cap, sizeof(float));
	if (!c->ring_data) {
		free(c);
		snprintf(why, why_len, "out of memory");
		return NULL;
	}
	vm_ring_init(&c->ring, c->ring_data, cap);
	return c;
}

static void close_stream(struct vm_capture *c)
{
	if (c->stream) {
		Pa_AbortStream(c->stream);
		Pa_CloseStream(c->stream);
		c->stream = NULL;
	}
	if (c->pa_up) {
		/* Terminate so that the next Pa_Initialize rescans the devices. */
		Pa_Terminate();
		c->pa_up = false;
	}
}

void vm_capture_free(struct vm_capture *c)
{
	if (!c)
		return;
	close_stream(c);
	free(c->ring_data);
	free(c);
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

static void down(struct vm_capture *c, const char *what, const char *detail)
{
	if (!c->logged_down)
		fprintf(stderr, "visemed: capture: %s%s%s; retrying every %g s\n", what,
			detail ? ": " : "", detail ? detail : "", (double)c->retry_ns / NS);
	c->logged_down = true;
	close_stream(c);
}

static void try_open(struct vm_capture *c, int64_t now)
{
	c->next_try_ns = now + c->retry_ns;
	PaError e = Pa_Initialize();
	if (e != paNoError) {
		down(c, "PortAudio failed to initialise", Pa_GetErrorText(e));
		return;
	}
	c->pa_up = true;
	PaDeviceIndex dev = find_device(c->device);
	if (dev == paNoDevice) {
		down(c, c->device[0] ? "no input device matches" : "no default input device",
		     c->device[0] ? c->device : NULL);
		return;
	}
	const PaDeviceInfo *info = Pa_GetDeviceInfo(dev);
	PaStreamParameters in = {
		.device = dev,
		.channelCount = 1,
		.sampleFormat = paFloat32,
		.suggestedLatency = info ? info->defaultLowInputLatency : 0.02,
	};
	e = Pa_OpenStream(&c->stream, &in, NULL, c->rate, paFramesPerBufferUnspecified, paNoFlag,
			  on_audio, c);
	if (e == paNoError)
		e = Pa_StartStream(c->stream);
	if (e != paNoError) {
		down(c, "cannot open the input device", Pa_GetErrorText(e));
		return;
	}
	fprintf(stderr, "visemed: capture: recording from '%s' at %g Hz\n",
		info ? info->name : "?", c->rate);
	c->logged_down = false;
	c->last_data_ns = now;
}

size_t vm_capture_poll(struct vm_capture *c, int64_t now, float *out, size_t cap, bool *up)
{
	if (!c->stream && now >= c->next_try_ns)
		try_open(c, now);
	size_t n = 0;
	if (c->stream) {
		n = vm_ring_read(&c->ring, out, (uint32_t)cap);
		if (n)
			c->last_data_ns = now;
		if (Pa_IsStreamActive(c->stream) != 1)
			down(c, "the input stream stopped", NULL);
		else if (now - c->last_data_ns > STALL_NS)
			down(c, "the input device delivers nothing", NULL);
	}
	*up = c->stream != NULL;
	return n;
}

uint64_t vm_capture_overruns(struct vm_capture *c)
{
	return vm_ring_overruns(&c->ring);
}

int vm_capture_list(FILE *out)
{
	PaError e = Pa_Initialize();
	if (e != paNoError) {
		fprintf(stderr, "visemed devices: PortAudio: %s\n", Pa_GetErrorText(e));
		return -1;
	}
	int n = Pa_GetDeviceCount(), shown = 0;
	PaDeviceIndex def = Pa_GetDefaultInputDevice();
	for (int i = 0; i < n; i++) {
		const PaDeviceInfo *d = Pa_GetDeviceInfo(i);
		if (!d || d->maxInputChannels <= 0)
			continue;
		const PaHostApiInfo *h = Pa_GetHostApiInfo(d->hostApi);
		fprintf(out, "%s%d\t%s\t%s\t%d ch\t%g Hz\n", i == def ? "*" : " ", i, d->name,
			h ? h->name : "?", d->maxInputChannels, d->defaultSampleRate);
		shown++;
	}
	if (!shown)
		fprintf(out, "no input devices\n");
	Pa_Terminate();
	return shown;
}
