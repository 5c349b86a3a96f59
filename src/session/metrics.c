/* visemed — metrics in the Prometheus text exposition format (version 0.0.4). */
#include <stdarg.h>
#include <stdio.h>

#include "metrics.h"

struct vm_metrics vm_metrics = {.capture_up = -1};

struct out {
	char *p;
	size_t cap, n;
	int bad;
};

static void put(struct out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(struct out *o, const char *fmt, ...)
{
	if (o->bad)
		return;
	va_list ap;
	va_start(ap, fmt);
	int k = vsnprintf(o->p + o->n, o->cap - o->n, fmt, ap);
	va_end(ap);
	if (k < 0 || (size_t)k >= o->cap - o->n)
		o->bad = 1;
	else
		o->n += (size_t)k;
}

static void metric(struct out *o, const char *name, const char *type, const char *help,
		   unsigned long long value)
{
	put(o, "# HELP %s %s\n# TYPE %s %s\n%s %llu\n", name, help, name, type, name, value);
}

int vm_metrics_render(const struct vm_metrics *m, char *buf, size_t cap)
{
	struct out o = {.p = buf, .cap = cap};
	if (m->instance) /* an instance name has no character a label must escape */
		put(&o, "# HELP visemed_info The daemon's instance name (config \"instance\").\n"
			"# TYPE visemed_info gauge\nvisemed_info{instance=\"%s\"} 1\n",
		    m->instance);
	metric(&o, "visemed_draining", "gauge",
	       "1 while the daemon drains (SIGQUIT, POST /drain): it takes no new session.",
	       (unsigned long long)m->draining);
	metric(&o, "visemed_sessions", "gauge", "Sessions open.", m->sessions);
	metric(&o, "visemed_clients", "gauge", "WebSocket connections attached to sessions.",
	       m->clients);
	metric(&o, "visemed_connections_total", "counter", "WebSocket connections accepted.",
	       m->connections_total);
	metric(&o, "visemed_frames_sent_total", "counter", "Frame messages queued to consumers.",
	       m->frames_sent);
	metric(&o, "visemed_ticks_total", "counter", "Pacing ticks run.", m->ticks);
	metric(&o, "visemed_ticks_late_total", "counter",
	       "Pacing ticks that ran after the next one was due.", m->ticks_late);
	metric(&o, "visemed_ticks_over_budget_total", "counter",
	       "Pacing ticks longer than their period, whose later frames used the audio "
	       "analysed so far (overload).",
	       m->ticks_over_budget);
	metric(&o, "visemed_producers_paused_total", "counter",
	       "Times the daemon stopped reading a producer until its audio was analysed.",
	       m->producers_paused);
	metric(&o, "visemed_audio_refused_samples_total", "counter",
	       "Samples of sessions on mux connections refused for running further ahead of "
	       "their frames than the daemon holds (too_early).",
	       m->audio_refused_samples);
	metric(&o, "visemed_frames_skipped_total", "counter",
	       "Frames of missed ticks, skipped rather than sent in a burst.",
	       m->frames_skipped);
	metric(&o, "visemed_frames_dropped_total", "counter",
	       "Frames replaced by a newer one before a slow consumer took them.",
	       m->frames_dropped);
	metric(&o, "visemed_frames_early_total", "counter",
	       "Frames made before the audio up to their horizon (t + lookahead) had been "
	       "analysed: a producer behind real time, or a tick over budget; they may differ "
	       "from visemed render's.",
	       m->frames_early);
	metric(&o, "visemed_mux_batches_total", "counter",
	       "WebSocket messages that carried the frames of /v1/mux connections",
	       m->mux_batches);
	metric(&o, "visemed_mux_connections", "gauge", "Open /v1/mux connections",
	       (uint64_t)m->mux_connections);
	metric(&o, "visemed_frames_batched_total", "counter",
	       "Frames written from the tick in batches (io_uring), many per system call.",
	       m->frames_batched);
	metric(&o, "visemed_frame_batch_syscalls_total", "counter",
	       "System calls that wrote the batched frames.", m->batch_syscalls);
	metric(&o, "visemed_frames_partial_total", "counter",
	       "Batched frames a socket took only part of; the rest went out before anything "
	       "else.",
	       m->frames_partial);
	metric(&o, "visemed_ring_overruns_total", "counter",
	       "Captured samples dropped because the capture ring was full.", m->ring_overruns);
	metric(&o, "visemed_rx_buffer_bytes", "gauge",
	       "Memory connections hold for the text messages they are receiving.",
	       (unsigned long long)m->rx_buffer_bytes);
	metric(&o, "visemed_upgrades_refused_unauthorized_total", "counter",
	       "Connections refused at the WebSocket upgrade with 401 (no or a wrong token).",
	       m->refused_unauthorized);
	metric(&o, "visemed_upgrades_refused_forbidden_total", "counter",
	       "Connections refused at the WebSocket upgrade with 403 (an Origin not allowed).",
	       m->refused_forbidden);
	metric(&o, "visemed_log_lines_suppressed_total", "counter",
	       "Log lines withheld by the per-session rate limit.", m->log_suppressed);
	metric(&o, "visemed_vmc_bundles_sent_total", "counter",
	       "OSC bundles (one per frame) sent by VMC sinks.", m->vmc_bundles_sent);
	metric(&o, "visemed_vmc_refused_total", "counter",
	       "VMC bundles not sent because no receiver listened (ECONNREFUSED).",
	       m->vmc_refused);
	metric(&o, "visemed_vmc_send_errors_total", "counter",
	       "VMC bundles not sent for another reason (a full socket buffer ...).",
	       m->vmc_send_errors);
	metric(&o, "visemed_vtubestudio_connects_total", "counter",
	       "Connections VTube Studio sinks tried.", m->vts_connects);
	metric(&o, "visemed_vtubestudio_disconnects_total", "counter",
	       "VTube Studio connections that failed or closed.", m->vts_disconnects);
	metric(&o, "visemed_vtubestudio_frames_sent_total", "counter",
	       "InjectParameterDataRequests sent to VTube Studio.", m->vts_frames_sent);
	metric(&o, "visemed_vtubestudio_frames_dropped_total", "counter",
	       "Frames replaced by a newer one before VTube Studio's socket took them.",
	       m->vts_frames_dropped);
	metric(&o, "visemed_vtubestudio_api_errors_total", "counter",
	       "APIError answers from VTube Studio.", m->vts_api_errors);
	put(&o, "# HELP visemed_rejected_messages_total Client messages answered with an error, "
		"by code.\n# TYPE visemed_rejected_messages_total counter\n");
	for (int e = 0; e < VM_ERR_COUNT; e++)
		put(&o, "visemed_rejected_messages_total{reason=\"%s\"} %llu\n",
		    vm_error_code_name((enum vm_error_code)e), (unsigned long long)m->rejected[e]);
	put(&o, "# HELP visemed_tick_duration_seconds Time spent in one pacing tick.\n"
		"# TYPE visemed_tick_duration_seconds summary\n"
		"visemed_tick_duration_seconds_sum %.9f\n"
		"visemed_tick_duration_seconds_count %llu\n"
		"# HELP visemed_tick_duration_seconds_max Longest pacing tick.\n"
		"# TYPE visemed_tick_duration_seconds_max gauge\n"
		"visemed_tick_duration_seconds_max %.9f\n",
	    m->tick_seconds_sum, (unsigned long long)m->ticks, m->tick_seconds_max);
	if (m->capture_up >= 0)
		metric(&o, "visemed_capture_up", "gauge", "1 while the capture device delivers audio.",
		       (unsigned long long)m->capture_up);
	return o.bad ? -1 : (int)o.n;
}
