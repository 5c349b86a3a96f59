/* visemed — live audio capture from a PortAudio input.
 *
 * PortAudio runs in a capture process of its own (capture.c says why):
 * its callback only copies samples into a lock-free SPSC ring
 * (ring.h), the process passes them on through a pipe, and the main
 * thread reads that pipe without blocking in vm_capture_poll().  A missing
 * device, one that fails to open, or one that stops delivering is logged
 * once and retried every retry_s; the rest of the daemon never waits for
 * it.
 */
#ifndef VISEMED_CAPTURE_H
#define VISEMED_CAPTURE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

struct vm_capture;

/* device: a (part of a) device name from vm_capture_list, or "" for the
 * default input.  Returns 0, -ENOMEM, or -ENOSYS in a build without
 * PortAudio (capture_none.c), with the reason. */
int vm_capture_new(const char *device, double rate_hz, double retry_s, struct vm_capture **out,
		   char *why, size_t why_len);
void vm_capture_free(struct vm_capture *c);

/* Main thread, every tick: (re)opens the device when due, detects a stream
 * that died, and moves captured samples to out[0..cap).  Returns how many;
 * *up tells whether the device is delivering. */
size_t vm_capture_poll(struct vm_capture *c, int64_t now_ns, float *out, size_t cap, bool *up);

/* Samples dropped because the main thread fell behind. */
uint64_t vm_capture_overruns(struct vm_capture *c);

/* Prints the input devices, one per line; returns how many, or a negative
 * errno with the reason printed. */
int vm_capture_list(FILE *out);

#endif
