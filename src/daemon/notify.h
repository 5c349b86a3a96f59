/* visemed — telling systemd how the daemon is doing (Type=notify):
 * READY=1 once listening, WATCHDOG=1 from the pacing tick (so a stalled
 * loop gets the daemon restarted), STOPPING=1 on shutdown.  Built on
 * libsystemd's sd_notify when available; without it, or when not started
 * by systemd, these calls do nothing. */
#ifndef VISEMED_NOTIFY_H
#define VISEMED_NOTIFY_H

#include <stdint.h>

struct vm_notify;

struct vm_notify *vm_notify_new(void);
void vm_notify_ready(struct vm_notify *n);
void vm_notify_stopping(struct vm_notify *n);
/* Pings the watchdog at half its interval. */
void vm_notify_watchdog(struct vm_notify *n, int64_t now_ns);
void vm_notify_free(struct vm_notify *n);

#endif
