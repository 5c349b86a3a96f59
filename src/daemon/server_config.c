/* visemed — the daemon's settings from JSON (config/visemed.json documents
 * every key; every error names it). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "auth.h"
#include "jsonc.h"
#include "server.h"

static bool instance_name_ok(const char *n)
{
	size_t len = strlen(n);
	if (len == 0 || len > 63)
		return false;
	for (; *n; n++)
		if (!((*n >= 'a' && *n <= 'z') || (*n >= 'A' && *n <= 'Z') ||
		      (*n >= '0' && *n <= '9') || *n == '.' || *n == '_' || *n == '-'))
			return false;
	return true;
}

/* The host name, which names a daemon in most deployments (a Kubernetes
 * pod's host name is the pod's name); "visemed" when it cannot be had or
 * is not a valid instance name. */
static void default_instance(char *dst, size_t cap)
{
	char host[256];
	if (gethostname(host, sizeof host) < 0 || (host[sizeof host - 1] = '\0', !instance_name_ok(host)))
		snprintf(host, sizeof host, "visemed");
	snprintf(dst, cap, "%s", host);
}

void vm_server_config_init(struct vm_server_config *c)
{
	memset(c, 0, sizeof *c);
	snprintf(c->address, sizeof c->address, "127.0.0.1");
	c->port = 7681;
	c->fps = 60;
	c->lookahead_s = 0.12;
	c->max_sessions = 2000;
	c->max_clients_per_session = 8;
	c->max_message_bytes = 1 << 20;
	c->max_phonemes = 256;
	c->session_idle_timeout_s = 30;
	c->client_max_lag_s = 2;
	c->log_lines_per_s = 5;
	c->max_connections_per_address = 256;
	c->max_sessions_per_address = 128;
	c->max_connections_per_token = 256;
	c->max_sessions_per_token = 128;
	c->max_recognising_sessions = 32;
	c->max_speaking_sessions = 4;
	c->session_start_timeout_s = 5;
	snprintf(c->capture.session, sizeof c->capture.session, "mic");
	c->capture.sample_rate = 16000;
	c->capture.retry_s = 2;
	c->capture.recognise = true;
	snprintf(c->recogniser, sizeof c->recogniser, "spectral");
	snprintf(c->event_loop, sizeof c->event_loop, "auto");
	snprintf(c->frame_writes, sizeof c->frame_writes, "auto");
	default_instance(c->instance, sizeof c->instance);
	c->drain_timeout_s = 30;
}

void vm_server_config_destroy(struct vm_server_config *c)
{
	vm_auth_unref(c->auth);
	c->auth = NULL;
}

/* obj.key as one of the names in `allowed` (NULL-terminated). */
static void choice(struct vm_jsonc_ctx *c, const cJSON *obj, const char *key, const char *where,
		   const char *const *allowed, char *dst, size_t cap)
{
	const cJSON *j = cJSON_GetObjectItemCaseSensitive(obj, key);
	if (!j || cJSON_IsNull(j))
		return;
	for (int i = 0; cJSON_IsString(j) && allowed[i]; i++)
		if (!strcmp(j->valuestring, allowed[i])) {
			snprintf(dst, cap, "%s", allowed[i]);
			return;
		}
	char list[128] = "";
	for (int i = 0; allowed[i]; i++)
		snprintf(list + strlen(list), sizeof list - strlen(list), "%s\"%s\"",
			 i == 0 ? "" : allowed[i + 1] ? ", " : " or ", allowed[i]);
	vm_jsonc_fail(c, "%s.%s: want %s", where, key, list);
}

/* "sinks": [{"type": "vmc", ...}, {"type": "vtubestudio", ...}] (sink.h). */
static void load_sinks(struct vm_jsonc_ctx *c, const cJSON *arr, struct vm_server_config *sc)
{
	if (!arr || cJSON_IsNull(arr))
		return;
	if (!cJSON_IsArray(arr)) {
		vm_jsonc_fail(c, "sinks: want a list of objects ({\"type\": \"vmc\", ...})");
		return;
	}
	if (cJSON_GetArraySize(arr) > VM_SINK_MAX) {
		vm_jsonc_fail(c, "sinks: at most %d", VM_SINK_MAX);
		return;
	}
	sc->n_sinks = 0;
	int i = 0;
	const cJSON *o;
	cJSON_ArrayForEach(o, arr) {
		char where[32];
		snprintf(where, sizeof where, "sinks[%d]", i++);
		struct vm_sink_config *k = &sc->sinks[sc->n_sinks];
		memset(k, 0, sizeof *k);
		if (!cJSON_IsObject(o)) {
			vm_jsonc_fail(c, "%s: want an object ({\"type\": \"vmc\", ...})", where);
			return;
		}
		const cJSON *t = cJSON_GetObjectItemCaseSensitive(o, "type");
		if (cJSON_IsString(t) && !strcmp(t->valuestring, "vmc"))
			k->type = VM_SINK_VMC;
		else if (cJSON_IsString(t) && !strcmp(t->valuestring, "vtubestudio"))
			k->type = VM_SINK_VTUBESTUDIO;
		else {
			vm_jsonc_fail(c, "%s.type: want \"vmc\" or \"vtubestudio\"", where);
			return;
		}
		snprintf(k->session, sizeof k->session, "mic");
		vm_jsonc_string(c, o, "session", where, k->session, sizeof k->session);
		if (!c->failed && !k->session[0])
			vm_jsonc_fail(c, "%s.session: want a session id (\"mic\")", where);
		static const char *const vmc_keys[] = {"type", "session", "address", "port",
						       "output", NULL};
		static const char *const vts_keys[] = {"type", "session", "url", NULL};
		const char *const *keys = k->type == VM_SINK_VMC ? vmc_keys : vts_keys;
		const cJSON *kv;
		cJSON_ArrayForEach(kv, o) {
			int j = 0;
			while (keys[j] && strcmp(keys[j], kv->string))
				j++;
			if (!keys[j] && !c->failed)
				vm_jsonc_fail(c, "%s.%s: not a key of a %s sink", where, kv->string,
					      t->valuestring);
		}
		if (k->type == VM_SINK_VMC) {
			snprintf(k->address, sizeof k->address, "127.0.0.1");
			vm_jsonc_string(c, o, "address", where, k->address, sizeof k->address);
			if (!cJSON_GetObjectItemCaseSensitive(o, "port"))
				vm_jsonc_fail(c, "%s.port: missing (the receiver's UDP port; VSeeFace "
						 "and most VMC receivers listen on 39539)",
					      where);
			k->port = (int)vm_jsonc_number(c, o, "port", where, 1, 65535, 39539);
			snprintf(k->output, sizeof k->output, "vrm0");
			vm_jsonc_string(c, o, "output", where, k->output, sizeof k->output);
		} else {
			snprintf(k->url, sizeof k->url, "ws://127.0.0.1:8001");
			vm_jsonc_string(c, o, "url", where, k->url, sizeof k->url);
		}
		if (c->failed)
			return;
		sc->n_sinks++;
	}
}

int vm_server_config_load(const char *path, struct vm_server_config *sc, char *why,
			  size_t why_len)
{
	size_t len;
	char *text;
	int e = vm_jsonc_read_file(path, &text, &len, why, why_len);
	if (e < 0)
		return e;
	e = vm_server_config_parse(text, len, path, sc, why, why_len);
	free(text);
	return e;
}

int vm_server_config_parse(const char *text, size_t len, const char *path,
			   struct vm_server_config *sc, char *why, size_t why_len)
{
	char inner[256];
	cJSON *root;
	int e = vm_jsonc_parse(text, len, &root, inner, sizeof inner);
	if (e < 0) {
		snprintf(why, why_len, "%s: %s", path, inner);
		return e;
	}
	struct vm_jsonc_ctx c = {.why = inner, .why_len = sizeof inner};
	if (!cJSON_IsObject(root))
		vm_jsonc_fail(&c, "want a JSON object");
	const cJSON *l = cJSON_GetObjectItemCaseSensitive(root, "listen");
	vm_jsonc_string(&c, l, "address", "listen", sc->address, sizeof sc->address);
	sc->port = (int)vm_jsonc_number(&c, l, "port", "listen", 0, 65535, sc->port);
	vm_jsonc_string(&c, root, "model", "", sc->model_path, sizeof sc->model_path);
	sc->fps = vm_jsonc_number(&c, root, "fps", "", 1, 240, sc->fps);
	sc->lookahead_s = vm_jsonc_number(&c, root, "lookahead_ms", "", 0, 2000, sc->lookahead_s * 1e3) / 1e3;
	vm_jsonc_string(&c, root, "instance", "", sc->instance, sizeof sc->instance);
	if (!c.failed && !instance_name_ok(sc->instance))
		vm_jsonc_fail(&c, "instance: want 1-63 characters of A-Za-z0-9._- (a host name)");
	sc->drain_timeout_s = vm_jsonc_number(&c, root, "drain_timeout_s", "", 0, 86400,
					      sc->drain_timeout_s);
	const cJSON *lim = cJSON_GetObjectItemCaseSensitive(root, "limits");
	sc->max_sessions = (size_t)vm_jsonc_number(&c, lim, "max_sessions", "limits", 1, 1e6,
					  (double)sc->max_sessions);
	sc->max_clients_per_session = (size_t)vm_jsonc_number(&c, lim, "max_clients_per_session", "limits",
						     1, 1024, (double)sc->max_clients_per_session);
	sc->max_message_bytes = (size_t)vm_jsonc_number(&c, lim, "max_message_bytes", "limits", 1024,
					       64 << 20, (double)sc->max_message_bytes);
	sc->max_phonemes = (size_t)vm_jsonc_number(&c, lim, "max_phonemes_queued", "limits", 8, 65536,
					  (double)sc->max_phonemes);
	sc->session_idle_timeout_s = vm_jsonc_number(&c, lim, "session_idle_timeout_s", "limits", 0.1,
					    86400, sc->session_idle_timeout_s);
	sc->client_max_lag_s = vm_jsonc_number(&c, lim, "client_max_lag_s", "limits", 0.05, 3600,
				      sc->client_max_lag_s);
	sc->max_connections_per_address = (size_t)vm_jsonc_number(
		&c, lim, "max_connections_per_address", "limits", 1, 1e6,
		(double)sc->max_connections_per_address);
	sc->max_sessions_per_address = (size_t)vm_jsonc_number(
		&c, lim, "max_sessions_per_address", "limits", 1, 1e6,
		(double)sc->max_sessions_per_address);
	sc->max_connections_per_token = (size_t)vm_jsonc_number(
		&c, lim, "max_connections_per_token", "limits", 1, 1e6,
		(double)sc->max_connections_per_token);
	sc->max_sessions_per_token = (size_t)vm_jsonc_number(
		&c, lim, "max_sessions_per_token", "limits", 1, 1e6,
		(double)sc->max_sessions_per_token);
	sc->max_recognising_sessions = (size_t)vm_jsonc_number(
		&c, lim, "max_recognising_sessions", "limits", 0, 1e6,
		(double)sc->max_recognising_sessions);
	sc->max_speaking_sessions = (size_t)vm_jsonc_number(
		&c, lim, "max_speaking_sessions", "limits", 0, 1024,
		(double)sc->max_speaking_sessions);
	sc->session_start_timeout_s = vm_jsonc_number(&c, lim, "session_start_timeout_s", "limits",
						      0.1, 3600, sc->session_start_timeout_s);
	const cJSON *lg = cJSON_GetObjectItemCaseSensitive(root, "log");
	sc->log_lines_per_s = (int)vm_jsonc_number(&c, lg, "lines_per_session_per_s", "log", 0, 1000,
					  sc->log_lines_per_s);
	const cJSON *cap = cJSON_GetObjectItemCaseSensitive(root, "capture");
	const cJSON *en = cJSON_GetObjectItemCaseSensitive(cap, "enabled");
	if (en && !cJSON_IsBool(en))
		vm_jsonc_fail(&c, "capture.enabled: want true or false");
	else if (en)
		sc->capture.enabled = cJSON_IsTrue(en);
	vm_jsonc_string(&c, cap, "device", "capture", sc->capture.device, sizeof sc->capture.device);
	vm_jsonc_string(&c, cap, "session", "capture", sc->capture.session,
		     sizeof sc->capture.session);
	sc->capture.sample_rate = vm_jsonc_number(&c, cap, "sample_rate", "capture", 8000, 48000,
					 sc->capture.sample_rate);
	sc->capture.retry_s = vm_jsonc_number(&c, cap, "retry_s", "capture", 0.1, 3600, sc->capture.retry_s);
	const cJSON *ph = cJSON_GetObjectItemCaseSensitive(cap, "phonemes");
	if (ph && !(cJSON_IsString(ph) && (!strcmp(ph->valuestring, "recognize") ||
					   !strcmp(ph->valuestring, "client"))))
		vm_jsonc_fail(&c, "capture.phonemes: want \"recognize\" or \"client\"");
	else if (ph)
		sc->capture.recognise = !strcmp(ph->valuestring, "recognize");
	static const char *const methods[] = {"spectral", "allphone", NULL};
	choice(&c, cJSON_GetObjectItemCaseSensitive(root, "recognition"), "method", "recognition",
	       methods, sc->recogniser, sizeof sc->recogniser);
	const cJSON *be = cJSON_GetObjectItemCaseSensitive(root, "backends");
	static const char *const loops[] = {"auto", "libev", "poll", NULL};
	static const char *const writes[] = {"auto", "io_uring", "send", NULL};
	choice(&c, be, "event_loop", "backends", loops, sc->event_loop, sizeof sc->event_loop);
	choice(&c, be, "frame_writes", "backends", writes, sc->frame_writes,
	       sizeof sc->frame_writes);
	const cJSON *tls = cJSON_GetObjectItemCaseSensitive(root, "tls");
	vm_jsonc_string(&c, tls, "cert", "tls", sc->tls.cert, sizeof sc->tls.cert);
	vm_jsonc_string(&c, tls, "key", "tls", sc->tls.key, sizeof sc->tls.key);
	if (!c.failed && !sc->tls.cert[0] != !sc->tls.key[0])
		vm_jsonc_fail(&c, "tls: want both \"cert\" and \"key\" (PEM files), or neither");
	load_sinks(&c, cJSON_GetObjectItemCaseSensitive(root, "sinks"), sc);
	vm_jsonc_string(&c, root, "state_directory", "", sc->state_directory,
			sizeof sc->state_directory);
	struct vm_auth *auth = NULL;
	if (!c.failed) {
		e = vm_auth_load(cJSON_GetObjectItemCaseSensitive(root, "auth"),
				 cJSON_GetObjectItemCaseSensitive(root, "allowed_origins"), &auth,
				 inner, sizeof inner);
		if (e < 0)
			c.failed = true;
	}
	cJSON_Delete(root);
	if (c.failed) {
		snprintf(why, why_len, "%s: %s", path, inner);
		return e < 0 ? e : -EINVAL;
	}
	vm_auth_unref(sc->auth);
	sc->auth = auth;
	return 0;
}
