/* visemed — the daemon's counters and their Prometheus text form.
 * Main thread only (the capture thread's overruns are read from its ring). */
#ifndef VISEMED_METRICS_H
#define VISEMED_METRICS_H

#include <stddef.h>
#include <stdint.h>

#include "protocol.h"

struct vm_metrics {
	size_t sessions, clients;
	uint64_t connections_total;
	uint64_t frames_sent;
	uint64_t frames_skipped; /* frames of missed ticks, never sent */
	uint64_t frames_early;   /* made before the audio to their horizon had come */
	uint64_t frames_dropped; /* overwritten before a slow consumer took them */
	uint64_t mux_batches;    /* WebSocket messages of frames on /v1/mux connections */
	size_t mux_connections;
	uint64_t frames_batched; /* written through the io_uring batch (sendq.h) */
	uint64_t batch_syscalls; /* the system calls those took */
	uint64_t frames_partial; /* batched frames a socket took only part of */
	uint64_t ticks, ticks_late;
	uint64_t ticks_over_budget; /* frames made before all audio was analysed */
	uint64_t producers_paused;  /* times a producer's reading was paused */
	uint64_t audio_refused_samples; /* a mux session's audio beyond its horizon */
	uint64_t ring_overruns;
	uint64_t rejected[VM_ERR_COUNT];
	size_t rx_buffer_bytes; /* held by connections for text messages */
	uint64_t refused_unauthorized, refused_forbidden; /* at the upgrade: 401, 403 */
	uint64_t log_suppressed;
	double tick_seconds_sum, tick_seconds_max;
	int capture_up; /* -1: no capture configured */
	int draining;   /* 1 from SIGQUIT or POST /drain on */
	const char *instance; /* the daemon's name (A-Za-z0-9._-); NULL: untold */
	/* sinks (src/daemon/sink.h) */
	uint64_t vmc_bundles_sent, vmc_refused, vmc_send_errors;
	uint64_t vts_connects, vts_disconnects, vts_frames_sent, vts_frames_dropped;
	uint64_t vts_api_errors;
};

extern struct vm_metrics vm_metrics;

/* Writes the Prometheus text exposition into buf; returns its length, or -1
 * when it does not fit. */
int vm_metrics_render(const struct vm_metrics *m, char *buf, size_t cap);

#endif
