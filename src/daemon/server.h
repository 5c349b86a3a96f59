/* visemed — the daemon: WebSocket sessions, HTTP health and metrics, 60 Hz
 * pacing, capture, signals.  The only part of visemed that talks to
 * libwebsockets. */
#ifndef VISEMED_SERVER_H
#define VISEMED_SERVER_H

#include <stdbool.h>
#include <stddef.h>

#include "sink.h"

struct vm_auth;

struct vm_server_config {
	char address[64]; /* listen address; default 127.0.0.1 */
	int port;         /* default 7681; 0 = any free port */
	char model_path[1024]; /* empty: the built-in model */
	double fps;            /* 60 */
	double lookahead_s;    /* 0.12 */
	size_t max_sessions;            /* 2000 */
	size_t max_clients_per_session; /* 8 */
	size_t max_message_bytes;       /* 1 MiB */
	size_t max_phonemes;            /* queued per session, 256 */
	double session_idle_timeout_s;  /* 30 */
	double client_max_lag_s;        /* 2 */
	int log_lines_per_s;            /* per session, 5 */
	/* Per client: "address" counts the connections of one remote address
	 * and the sessions they own, "token" those of one token (auth). */
	size_t max_connections_per_address; /* 256 */
	size_t max_sessions_per_address;    /* 128 */
	size_t max_connections_per_token;   /* 256 */
	size_t max_sessions_per_token;      /* 128 */
	size_t max_recognising_sessions;    /* 32 (about 0.05 of a core each) */
	size_t max_speaking_sessions;       /* 4: `speak` utterances at once */
	double session_start_timeout_s;     /* 5: a session nobody started in this long
					     * gives its place to a new one */
	struct {
		bool enabled;
		char device[256]; /* empty: the default input */
		char session[65]; /* "mic" */
		double sample_rate; /* 16000 */
		double retry_s;     /* 2 */
		bool recognise;     /* phonemes from the audio (true), or from clients */
	} capture;
	char recogniser[16];  /* recognition.method: "spectral" or "allphone" */
	char port_file[1024]; /* if set, the bound port is written there */
	/* The daemon's name in `ready` and /metrics, 1-63 of A-Za-z0-9._-:
	 * where a session lives behind a balancer.  Default: the host name. */
	char instance[64];
	double drain_timeout_s; /* 30: SIGQUIT, POST /drain wait this long for
				 * running utterances */
	/* Back ends (src/daemon/loop.h, sendq.h): "auto" picks the best one
	 * this build and this kernel have. */
	char event_loop[8];   /* "auto", "libev", "poll" */
	char frame_writes[9]; /* "auto", "io_uring", "send" */
	/* Tokens and Origins (auth.h): NULL, or one reference the config
	 * owns (vm_server_config_destroy); copies of the struct share it. */
	struct vm_auth *auth;
	struct {
		char cert[1024], key[1024]; /* PEM files; both empty: no TLS */
	} tls;
	/* Sessions' frames sent elsewhere (sink.h): VMC, VTube Studio. */
	struct vm_sink_config sinks[VM_SINK_MAX];
	size_t n_sinks;
	char state_directory[1024]; /* empty: vm_sink_default_state_dir() */
};

void vm_server_config_init(struct vm_server_config *c);
/* Drops c->auth. */
void vm_server_config_destroy(struct vm_server_config *c);

/* Reads a daemon configuration (config/visemed.json documents every key)
 * over the values already in *c (the token file that "auth" names too; its
 * tokens replace c->auth).  Returns 0, or a negative errno with a
 * reason that names the file and key. */
int vm_server_config_load(const char *path, struct vm_server_config *c, char *why,
			  size_t why_len);
/* The same from JSON text (with comments) of `len` bytes; `path` names it
 * in the reason. */
int vm_server_config_parse(const char *text, size_t len, const char *path,
			   struct vm_server_config *c, char *why, size_t why_len);

/* Runs until SIGTERM or SIGINT (closes every connection at once), or
 * until a drain (SIGQUIT, POST /drain) has let the running utterances end.  `config_path` (may be NULL) is re-read on
 * SIGHUP, with `overrides` applied again on top (command-line options).
 * Takes a reference of its own to c->auth.  Returns the process exit
 * status. */
int vm_server_run(const struct vm_server_config *c, const char *config_path,
		  void (*overrides)(struct vm_server_config *c, void *arg), void *arg);

#endif
