/* visemed — the VTube Studio sink (sink.h): a WebSocket client of VTube
 * Studio's public plugin API (github.com/DenchiSoft/VTubeStudio, README
 * "API Details"), on the daemon's own libwebsockets context.
 *
 * On every connection:
 *   AuthenticationTokenRequest  only while no token is kept: VTube Studio
 *                               asks its user to allow "visemed", and
 *                               answers with a token, kept in the state
 *                               directory (mode 0600) for every later
 *                               connection and daemon;
 *   AuthenticationRequest       with the token (one refused, revoked by the
 *                               user, is dropped and a new one asked for);
 *   ParameterCreationRequest    one per vowel: custom parameters VisemedA,
 *                               VisemedI, VisemedU, VisemedE, VisemedO (the
 *                               vrm0 set's presets, 0 to 1), which a model
 *                               maps in VTube Studio like any other input;
 * then, every frame of the session, one InjectParameterDataRequest with the
 * default parameters MouthOpen (the live2d set's ParamMouthOpenY) and
 * MouthSmile (its ParamMouthForm, -1 to 1, as 0 to 1) and the vowels.
 *
 * The tick only formats the frame into the connection's one frame slot and
 * asks for a writable callback: a slow VTube Studio gets the latest frame
 * when its socket takes one (the ones it missed are counted), a closed one
 * none.  A connection that fails or closes is tried again after 0.5 s,
 * doubling up to 10 s, until one gets as far as injecting.
 */
#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "metrics.h"
#include "sink.h"
#include "sink_vtubestudio.h"

#define API "\"apiName\":\"VTubeStudioPublicAPI\",\"apiVersion\":\"1.0\""
#define PLUGIN "\"pluginName\":\"visemed\",\"pluginDeveloper\":\"visemed\""
#define MSG_MAX 1024
#define CTRL_SLOTS 8
#define RX_MAX 8192
#define TOKEN_MAX 128
#define VOWELS 5
#define BACKOFF_MIN_US 500000
#define BACKOFF_MAX_US 10000000

enum state { DOWN, CONNECTING, AUTHENTICATING, CREATING, READY };

struct vts {
	lws_sorted_usec_list_t sul; /* first: the retry timer gets its address */
	struct lws_context *ctx;
	struct lws_vhost *vh;
	struct lws *wsi;
	char where[32];
	char url[512], host[256], path[256];
	int port;
	bool tls;
	char token_path[1400];
	char token[TOKEN_MAX];
	enum state state;
	bool asked_token; /* on this connection */
	int created;      /* custom parameters VTube Studio confirmed */
	bool errors_said; /* an APIError of this connection was logged */
	bool down_said;   /* the outage was logged */
	int64_t backoff_us;
	/* the values: indices into the live2d and vrm0 sets */
	int open_i, form_i, n_vowels, vowel_i[VOWELS];
	char vowel_name[VOWELS][40];
	/* outgoing: control messages in order, then the latest frame */
	unsigned char ctrl[CTRL_SLOTS][LWS_PRE + MSG_MAX];
	size_t ctrl_len[CTRL_SLOTS];
	int ctrl_head, ctrl_n;
	unsigned char frame[LWS_PRE + MSG_MAX];
	size_t frame_len;
	bool frame_pending;
	/* incoming */
	char rx[RX_MAX + 1];
	size_t rx_len;
	bool rx_over;
};

static void connect_now(struct vts *v);

static void retry_due(lws_sorted_usec_list_t *sul)
{
	connect_now((struct vts *)sul);
}

/* The connection is gone (or never came): everything queued for it goes,
 * and another is tried after the back-off. */
static void lost(struct vts *v, const char *why)
{
	if (!v->down_said) {
		v->down_said = true;
		fprintf(stderr, "visemed: %s: VTube Studio at %s: %s; trying again every %g s at "
				"most\n",
			v->where, v->url, why, BACKOFF_MAX_US / 1e6);
	}
	if (v->state != DOWN)
		vm_metrics.vts_disconnects++;
	v->wsi = NULL;
	v->state = DOWN;
	v->ctrl_n = 0;
	v->frame_pending = false;
	lws_sul_schedule(v->ctx, 0, &v->sul, retry_due, v->backoff_us);
	v->backoff_us = v->backoff_us * 2 > BACKOFF_MAX_US ? BACKOFF_MAX_US : v->backoff_us * 2;
}

static void connect_now(struct vts *v)
{
	struct lws_client_connect_info i;
	memset(&i, 0, sizeof i);
	i.context = v->ctx;
	i.vhost = v->vh;
	i.address = v->host;
	i.port = v->port;
	i.path = v->path;
	i.host = v->host;
	i.origin = v->host;
	i.ssl_connection = v->tls ? LCCSCF_USE_SSL : 0;
	i.local_protocol_name = VM_SINK_VTS_PROTOCOL;
	i.opaque_user_data = v;
	i.pwsi = &v->wsi;
	v->state = CONNECTING;
	vm_metrics.vts_connects++;
	if (!lws_client_connect_via_info(&i) && v->state == CONNECTING)
		lost(v, "cannot connect");
}

/* Queues a control message (formatted by the caller into the slot). */
static char *ctrl_slot(struct vts *v)
{
	if (v->ctrl_n == CTRL_SLOTS)
		return NULL;
	return (char *)v->ctrl[(v->ctrl_head + v->ctrl_n) % CTRL_SLOTS] + LWS_PRE;
}

static void ctrl_push(struct vts *v, int n)
{
	if (n <= 0 || n >= MSG_MAX)
		return;
	v->ctrl_len[(v->ctrl_head + v->ctrl_n) % CTRL_SLOTS] = (size_t)n;
	v->ctrl_n++;
	lws_callback_on_writable(v->wsi);
}

static void ask_token(struct vts *v)
{
	char *p = ctrl_slot(v);
	if (!p)
		return;
	v->asked_token = true;
	fprintf(stderr, "visemed: %s: asking VTube Studio for a token: click Allow in its "
			"\"visemed\" pop-up\n",
		v->where);
	ctrl_push(v, snprintf(p, MSG_MAX,
			      "{" API ",\"requestID\":\"visemed-token\","
			      "\"messageType\":\"AuthenticationTokenRequest\",\"data\":{" PLUGIN "}}"));
}

static void authenticate(struct vts *v)
{
	char *p = ctrl_slot(v);
	if (p)
		ctrl_push(v, snprintf(p, MSG_MAX,
				      "{" API ",\"requestID\":\"visemed-auth\","
				      "\"messageType\":\"AuthenticationRequest\",\"data\":{" PLUGIN
				      ",\"authenticationToken\":\"%s\"}}",
				      v->token));
}

static void create_parameters(struct vts *v)
{
	v->state = CREATING;
	v->created = 0;
	for (int i = 0; i < v->n_vowels; i++) {
		char *p = ctrl_slot(v);
		if (!p)
			return;
		ctrl_push(v, snprintf(p, MSG_MAX,
				      "{" API ",\"requestID\":\"visemed-param\","
				      "\"messageType\":\"ParameterCreationRequest\",\"data\":{"
				      "\"parameterName\":\"%s\",\"explanation\":\"visemed: how much "
				      "the mouth shows this vowel, 0 to 1\",\"min\":0,\"max\":1,"
				      "\"defaultValue\":0}}",
				      v->vowel_name[i]));
	}
}

/* ---- the token, kept in the state directory ---- */

static int mkdir_p(const char *dir)
{
	char p[1024];
	snprintf(p, sizeof p, "%s", dir);
	for (char *s = p + 1; *s; s++) {
		if (*s != '/')
			continue;
		*s = '\0';
		if (mkdir(p, 0700) < 0 && errno != EEXIST)
			return -errno;
		*s = '/';
	}
	return mkdir(p, 0700) < 0 && errno != EEXIST ? -errno : 0;
}

static void load_token(struct vts *v)
{
	v->token[0] = '\0';
	if (!v->token_path[0])
		return;
	FILE *f = fopen(v->token_path, "r");
	if (!f)
		return;
	if (fgets(v->token, sizeof v->token, f))
		v->token[strcspn(v->token, "\r\n")] = '\0';
	fclose(f);
}

static void save_token(struct vts *v)
{
	if (!v->token_path[0]) {
		fprintf(stderr, "visemed: %s: no state_directory: the token is kept only until "
				"the daemon stops\n",
			v->where);
		return;
	}
	char dir[1024], tmp[1500];
	snprintf(dir, sizeof dir, "%.*s", (int)(strrchr(v->token_path, '/') - v->token_path),
		 v->token_path);
	snprintf(tmp, sizeof tmp, "%s.new", v->token_path);
	int e = mkdir_p(dir), fd = -1;
	if (e == 0 && (fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC,
				 0600)) < 0)
		e = -errno;
	if (fd >= 0) {
		size_t n = strlen(v->token);
		if (fchmod(fd, 0600) < 0 || write(fd, v->token, n) != (ssize_t)n ||
		    write(fd, "\n", 1) != 1)
			e = -errno;
		if (close(fd) < 0 && !e)
			e = -errno;
		if (!e && rename(tmp, v->token_path) < 0)
			e = -errno;
	}
	if (e)
		fprintf(stderr, "visemed: %s: cannot keep VTube Studio's token in %s: %s (it "
				"will ask again after a restart)\n",
			v->where, v->token_path, strerror(-e));
	else
		fprintf(stderr, "visemed: %s: VTube Studio's token kept in %s\n", v->where,
			v->token_path);
}

static void forget_token(struct vts *v)
{
	v->token[0] = '\0';
	if (v->token_path[0])
		unlink(v->token_path);
}

/* ---- the connection ---- */

static void on_established(struct vts *v)
{
	fprintf(stderr, "visemed: %s: connected to VTube Studio at %s\n", v->where, v->url);
	v->down_said = false;
	v->asked_token = false;
	v->errors_said = false;
	v->state = AUTHENTICATING;
	if (v->token[0])
		authenticate(v);
	else
		ask_token(v);
}

static bool api_token(const char *t)
{
	size_t n = strlen(t);
	if (n == 0 || n >= TOKEN_MAX)
		return false;
	for (; *t; t++)
		if (!isprint((unsigned char)*t) || *t == '"' || *t == '\\')
			return false;
	return true;
}

/* One whole message from VTube Studio.  Returns -1 to close the
 * connection. */
static int on_message(struct vts *v, char *msg, size_t len)
{
	/* The answer to each frame, 60 a second: passed over unparsed. */
	if (v->state == READY && strstr(msg, "\"InjectParameterDataResponse\""))
		return 0;
	cJSON *root = cJSON_ParseWithLength(msg, len);
	const cJSON *type = cJSON_GetObjectItemCaseSensitive(root, "messageType");
	const cJSON *data = cJSON_GetObjectItemCaseSensitive(root, "data");
	const char *t = cJSON_IsString(type) ? type->valuestring : "";
	int rc = 0;
	if (!strcmp(t, "AuthenticationTokenResponse")) {
		const cJSON *tok = cJSON_GetObjectItemCaseSensitive(data, "authenticationToken");
		if (cJSON_IsString(tok) && api_token(tok->valuestring)) {
			snprintf(v->token, sizeof v->token, "%s", tok->valuestring);
			save_token(v);
			authenticate(v);
		} else {
			fprintf(stderr, "visemed: %s: VTube Studio's token is not one (want ASCII, "
					"at most %d characters)\n",
				v->where, TOKEN_MAX - 1);
			rc = -1;
		}
	} else if (!strcmp(t, "AuthenticationResponse")) {
		const cJSON *ok = cJSON_GetObjectItemCaseSensitive(data, "authenticated");
		if (cJSON_IsTrue(ok)) {
			create_parameters(v);
		} else if (!v->asked_token) {
			fprintf(stderr, "visemed: %s: VTube Studio refused the kept token (revoked?); "
					"asking for a new one\n",
				v->where);
			forget_token(v);
			ask_token(v);
		} else {
			fprintf(stderr, "visemed: %s: VTube Studio refused its own new token\n",
				v->where);
			rc = -1;
		}
	} else if (!strcmp(t, "ParameterCreationResponse")) {
		if (++v->created == v->n_vowels && v->state == CREATING) {
			v->state = READY;
			v->backoff_us = BACKOFF_MIN_US;
			fprintf(stderr, "visemed: %s: authenticated; injecting MouthOpen, MouthSmile "
					"and %d vowels every frame\n",
				v->where, v->n_vowels);
		}
	} else if (!strcmp(t, "APIError")) {
		const cJSON *id = cJSON_GetObjectItemCaseSensitive(data, "errorID");
		const cJSON *m = cJSON_GetObjectItemCaseSensitive(data, "message");
		vm_metrics.vts_api_errors++;
		if (!v->errors_said || v->state != READY)
			fprintf(stderr, "visemed: %s: VTube Studio: error %d: %s\n", v->where,
				cJSON_IsNumber(id) ? id->valueint : -1,
				cJSON_IsString(m) ? m->valuestring : "(no message)");
		v->errors_said = true;
		if (v->state != READY) /* the flow failed (access denied ...): later */
			rc = -1;
	}
	cJSON_Delete(root);
	return rc;
}

static int on_receive(struct vts *v, struct lws *wsi, const void *in, size_t len)
{
	if (v->rx_len + len > RX_MAX)
		v->rx_over = true;
	else {
		memcpy(v->rx + v->rx_len, in, len);
		v->rx_len += len;
	}
	if (!lws_is_final_fragment(wsi) || lws_remaining_packet_payload(wsi))
		return 0;
	int rc = 0;
	if (!v->rx_over) {
		v->rx[v->rx_len] = '\0';
		rc = on_message(v, v->rx, v->rx_len);
	}
	v->rx_len = 0;
	v->rx_over = false;
	return rc;
}

static int on_writable(struct vts *v, struct lws *wsi)
{
	unsigned char *p;
	size_t n;
	if (v->ctrl_n) {
		p = v->ctrl[v->ctrl_head] + LWS_PRE;
		n = v->ctrl_len[v->ctrl_head];
		v->ctrl_head = (v->ctrl_head + 1) % CTRL_SLOTS;
		v->ctrl_n--;
	} else if (v->frame_pending && v->state == READY) {
		p = v->frame + LWS_PRE;
		n = v->frame_len;
		v->frame_pending = false;
		vm_metrics.vts_frames_sent++;
	} else {
		return 0;
	}
	if (lws_write(wsi, p, n, LWS_WRITE_TEXT) < (int)n)
		return -1;
	if (v->ctrl_n || v->frame_pending)
		lws_callback_on_writable(wsi);
	return 0;
}

int vm_sink_vts_callback(struct lws *wsi, enum lws_callback_reasons reason, void *user,
			 void *in, size_t len)
{
	(void)user;
	if (reason == LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION)
		return -1; /* a client protocol: nobody may connect to the daemon with it */
	struct vts *v = wsi ? lws_get_opaque_user_data(wsi) : NULL;
	if (!v)
		return 0;
	switch (reason) {
	case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
		lost(v, in && len ? (const char *)in : "cannot connect");
		break;
	case LWS_CALLBACK_CLIENT_ESTABLISHED:
		on_established(v);
		break;
	case LWS_CALLBACK_CLIENT_RECEIVE:
		return on_receive(v, wsi, in, len);
	case LWS_CALLBACK_CLIENT_WRITEABLE:
		return on_writable(v, wsi);
	case LWS_CALLBACK_CLIENT_CLOSED:
		lost(v, "the connection closed");
		break;
	default:
		break;
	}
	return 0;
}

/* ---- the back end ---- */

static int vts_sets(const struct vm_sink_config *c, const char **names)
{
	(void)c;
	names[0] = "live2d";
	names[1] = "vrm0";
	return 2;
}

static int vts_open(const struct vm_sink_config *c, const char *where,
		    const struct vm_sink_env *env, void **impl, char *why, size_t why_len)
{
	char url[sizeof c->url];
	const char *prot, *host, *path;
	int port;
	snprintf(url, sizeof url, "%s", c->url);
	if (lws_parse_uri(url, &prot, &host, &port, &path) || !host[0] ||
	    (strcmp(prot, "ws") && strcmp(prot, "wss"))) {
		snprintf(why, why_len, "%s.url: want ws://HOST:PORT (VTube Studio's API, "
				       "ws://127.0.0.1:8001 by default), not \"%s\"",
			 where, c->url);
		return -EINVAL;
	}
	struct vts *v = calloc(1, sizeof *v);
	if (!v) {
		snprintf(why, why_len, "%s: out of memory", where);
		return -ENOMEM;
	}
	v->ctx = env->ctx;
	v->vh = env->vhost;
	v->tls = !strcmp(prot, "wss");
	v->port = port;
	snprintf(v->where, sizeof v->where, "%s", where);
	snprintf(v->url, sizeof v->url, "%s", c->url);
	snprintf(v->host, sizeof v->host, "%s", host);
	snprintf(v->path, sizeof v->path, "/%s", path);
	v->backoff_us = BACKOFF_MIN_US;
	if (env->state_dir && env->state_dir[0]) {
		/* one token per VTube Studio instance: by host and port */
		char name[300];
		int n = snprintf(name, sizeof name, "vtubestudio-%s-%d.token", v->host, v->port);
		for (int i = 0; i < n; i++)
			if (!isalnum((unsigned char)name[i]) && !strchr(".-_", name[i]))
				name[i] = '_';
		snprintf(v->token_path, sizeof v->token_path, "%s/%s", env->state_dir, name);
	}
	load_token(v);
	fprintf(stderr, "visemed: %s: VTube Studio at %s for session %s (%s)\n", where, v->url,
		c->session, v->token[0] ? "token kept" : "will ask for a token");
	*impl = v;
	return 0;
}

static int find(const struct vm_retarget *r, const char *name)
{
	for (int i = 0; i < vm_retarget_count(r); i++)
		if (!strcmp(vm_retarget_name(r, i), name))
			return i;
	return -1;
}

static int vts_bind(void *impl, const struct vm_retarget *const *sets, int n, char *why,
		    size_t why_len)
{
	struct vts *v = impl;
	(void)n;
	v->open_i = find(sets[0], "ParamMouthOpenY");
	v->form_i = find(sets[0], "ParamMouthForm");
	if (v->open_i < 0 || v->form_i < 0) {
		snprintf(why, why_len, "%s: the live2d set has no ParamMouthOpenY or ParamMouthForm",
			 v->where);
		return -EINVAL;
	}
	v->n_vowels = 0;
	for (int i = 0; i < vm_retarget_count(sets[1]) && v->n_vowels < VOWELS; i++) {
		const char *t = vm_retarget_name(sets[1], i);
		char *d = v->vowel_name[v->n_vowels];
		int k = snprintf(d, sizeof v->vowel_name[0], "Visemed");
		for (; *t && k < 32; t++)
			if (isalnum((unsigned char)*t))
				d[k++] = *t;
		d[k] = '\0';
		v->vowel_i[v->n_vowels++] = i;
	}
	if (!v->n_vowels) {
		snprintf(why, why_len, "%s: the vrm0 set has no targets", v->where);
		return -EINVAL;
	}
	if (v->state >= CREATING && v->wsi) /* names may differ: create them again */
		create_parameters(v);
	return 0;
}

static float clamp01(float x)
{
	return x < 0.0f ? 0.0f : x > 1.0f ? 1.0f : x;
}

static void vts_frame(void *impl, const float *const *values, uint64_t k)
{
	struct vts *v = impl;
	(void)k;
	if (v->state != READY)
		return;
	char *p = (char *)v->frame + LWS_PRE;
	int n = snprintf(p, MSG_MAX,
			 "{" API ",\"requestID\":\"visemed-frame\","
			 "\"messageType\":\"InjectParameterDataRequest\",\"data\":{\"mode\":\"set\","
			 "\"parameterValues\":[{\"id\":\"MouthOpen\",\"value\":%.4f},"
			 "{\"id\":\"MouthSmile\",\"value\":%.4f}",
			 clamp01(values[0][v->open_i]), clamp01((values[0][v->form_i] + 1.0f) / 2.0f));
	for (int i = 0; i < v->n_vowels && n > 0 && n < MSG_MAX; i++)
		n += snprintf(p + n, MSG_MAX - (size_t)n, ",{\"id\":\"%s\",\"value\":%.4f}",
			      v->vowel_name[i], clamp01(values[1][v->vowel_i[i]]));
	if (n > 0 && n < MSG_MAX)
		n += snprintf(p + n, MSG_MAX - (size_t)n, "]}}");
	if (n <= 0 || n >= MSG_MAX)
		return;
	if (v->frame_pending)
		vm_metrics.vts_frames_dropped++; /* it has not taken the last one: latest wins */
	v->frame_len = (size_t)n;
	v->frame_pending = true;
	lws_callback_on_writable(v->wsi);
}

static void vts_close(void *impl)
{
	struct vts *v = impl;
	lws_sul_cancel(&v->sul);
	if (v->wsi) {
		lws_set_opaque_user_data(v->wsi, NULL);
		lws_set_timeout(v->wsi, PENDING_TIMEOUT_USER_OK, LWS_TO_KILL_ASYNC);
	}
	free(v);
}

/* The first connection is tried at once; the open above has no wsi yet so
 * that a configuration error never leaves one behind. */
static int vts_start(void *impl)
{
	connect_now(impl);
	return 0;
}

const struct vm_sink_backend vm_sink_vtubestudio = {
	.type = "vtubestudio",
	.sets = vts_sets,
	.open = vts_open,
	.bind = vts_bind,
	.frame = vts_frame,
	.start = vts_start,
	.close = vts_close,
};
