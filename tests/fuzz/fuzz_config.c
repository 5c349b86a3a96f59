/* visemed — fuzzing the daemon's settings (vm_server_config_parse, which
 * vm_server_config_load runs on a file's text).  A refused file must have a
 * reason naming it; an accepted one must leave every value in its range
 * and every string terminated. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void terminated(const char *s, size_t cap)
{
	if (!memchr(s, '\0', cap))
		abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct vm_server_config c;
	char why[512] = "";
	vm_server_config_init(&c);
	if (vm_server_config_parse((const char *)data, size, "fuzz.json", &c, why, sizeof why) < 0) {
		if (strncmp(why, "fuzz.json: ", 11) || !why[11]) {
			fprintf(stderr, "fuzz: a reason that does not name the file: %s\n", why);
			abort();
		}
		vm_server_config_destroy(&c); /* a refusal keeps nothing: a no-op */
		return 0;
	}
	terminated(c.address, sizeof c.address);
	terminated(c.model_path, sizeof c.model_path);
	terminated(c.capture.device, sizeof c.capture.device);
	terminated(c.capture.session, sizeof c.capture.session);
	terminated(c.event_loop, sizeof c.event_loop);
	terminated(c.frame_writes, sizeof c.frame_writes);
	if (c.port < 0 || c.port > 65535 || !(c.fps >= 1 && c.fps <= 240) ||
	    !(c.lookahead_s >= 0 && c.lookahead_s <= 2) || c.max_sessions < 1 ||
	    c.max_clients_per_session < 1 || c.max_message_bytes < 1024 || c.max_phonemes < 8 ||
	    !(c.session_idle_timeout_s >= 0.1) || !(c.client_max_lag_s >= 0.05) ||
	    c.log_lines_per_s < 0 || !(c.capture.sample_rate >= 8000 && c.capture.sample_rate <= 48000) ||
	    !(c.capture.retry_s >= 0.1)) {
		fprintf(stderr, "fuzz: a value out of range was accepted\n");
		abort();
	}
	vm_server_config_destroy(&c); /* the auth object an accepted file made */
	return 0;
}
