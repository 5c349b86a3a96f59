/* Tests of a daemon session (src/session.c) driven directly, with a fake
 * transport: the protocol's rules, pacing on a synthetic clock, and the
 * equality of streamed frames with the offline pipeline. */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>
#include <cjson/cJSON.h>

#include "alloc_count.h"
#include "metrics.h"
#include "session.h"
#include "signal.h"
#include "visemed/encode.h"
#include "visemed/pipeline.h"
#include "visemed/scheduler.h"

#define NS 1000000000LL
#define MAXMSG 4096

/* A fake connection records what it is sent. */
struct fake {
	char *msgs[MAXMSG];
	bool is_frame[MAXMSG];
	int n;
	bool closed;
	bool busy; /* pretend the frame slot is still full */
	bool paused; /* the session asked to stop reading from it */
	bool shared; /* cannot be paused alone (a session of a mux connection) */
};

static void fake_send(void *conn, const char *msg, size_t len, enum vm_send_kind kind)
{
	struct fake *f = conn;
	bool is_frame = kind != VM_SEND_CONTROL;
	if (f->n == MAXMSG)
		return;
	/* The copy stands in for the transport's buffer, which is not the
	 * session's allocation: the real-time tests leave it out. */
	alloc_count_suspend();
	f->msgs[f->n] = strndup(msg, len);
	alloc_count_resume();
	f->is_frame[f->n++] = is_frame;
}

static void fake_close(void *conn)
{
	((struct fake *)conn)->closed = true;
}

static bool fake_pending(void *conn)
{
	return ((struct fake *)conn)->busy;
}

static bool fake_pause(void *conn, bool paused)
{
	struct fake *f = conn;
	if (f->shared)
		return false;
	f->paused = paused;
	return true;
}

static const struct vm_session_ops ops = {
	.send = fake_send, .close = fake_close, .frame_pending = fake_pending, .pause = fake_pause,
};

static void fake_clear(struct fake *f)
{
	for (int i = 0; i < f->n; i++)
		free(f->msgs[i]);
	memset(f, 0, sizeof *f);
}

static struct vm_model *model;

static int setup(void **state)
{
	char why[200];
	vm_model_default(&model, why, sizeof why);
	return model ? 0 : -1;
}

static int teardown(void **state)
{
	vm_model_unref(model);
	return 0;
}

static struct vm_session *session(size_t max_clients)
{
	struct vm_session_config c = {
		.model = model, .ops = &ops, .fps = 60, .lookahead_s = 0.12,
		.max_clients = max_clients, .max_events = 256, .idle_timeout_s = 5,
		.log_lines_per_s = 0,
	};
	struct vm_session *s = NULL;
	assert_int_equal(vm_session_new("test", &c, &s), 0);
	return s;
}

static void text(struct vm_session *s, struct fake *f, const char *msg, int64_t now)
{
	vm_session_text(s, f, msg, strlen(msg), now);
}

/* The type of message i, and for errors its code. */
static const char *type_of(const struct fake *f, int i, char *code, size_t cap)
{
	static char type[32];
	cJSON *o = cJSON_Parse(f->msgs[i]);
	assert_non_null(o);
	snprintf(type, sizeof type, "%s", cJSON_GetObjectItem(o, "type")->valuestring);
	if (code) {
		const cJSON *c = cJSON_GetObjectItem(o, "code");
		snprintf(code, cap, "%s", c ? c->valuestring : "");
	}
	cJSON_Delete(o);
	return type;
}

static void expect_error(struct fake *f, const char *code)
{
	char got[64] = "";
	for (int i = 0; i < f->n; i++)
		if (!strcmp(type_of(f, i, got, sizeof got), "error") && !strcmp(got, code))
			return;
	fail_msg("no error '%s' among %d messages (last: %s)", code, f->n,
		 f->n ? f->msgs[f->n - 1] : "none");
}

static int count_type(struct fake *f, const char *type)
{
	int n = 0;
	for (int i = 0; i < f->n; i++)
		n += !strcmp(type_of(f, i, NULL, 0), type);
	return n;
}

static void test_start_and_bad_starts(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	assert_int_equal(vm_session_attach(s, &a, NULL, 1), 0);
	int16_t pcm[10] = {0};
	vm_session_audio(s, &a, pcm, sizeof pcm, true, true, 1);
	expect_error(&a, "not_started");
	text(s, &a, "{\"type\":\"phonemes\",\"items\":[]}", 1);
	expect_error(&a, "not_started");
	text(s, &a, "{\"type\":\"end\"}", 1);
	text(s, &a, "[1,2]", 1);
	expect_error(&a, "bad_json");
	text(s, &a, "{\"type\":", 1);
	text(s, &a, "{\"no\":\"type\"}", 1);
	expect_error(&a, "unknown_type");
	text(s, &a, "{\"type\":\"dance\"}", 1);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":\"16000\",\"encoding\":\"s16le\"}", 1);
	expect_error(&a, "bad_field");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":96000,\"encoding\":\"s16le\"}", 1);
	expect_error(&a, "unsupported");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"mp3\"}", 1);
	expect_error(&a, "unsupported");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\",\"channels\":2}",
	     1);
	expect_error(&a, "unsupported");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\",\"voice\":"
		    "\"robot\"}", 1);
	expect_error(&a, "bad_field");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"lookahead_ms\":5000}", 1);
	expect_error(&a, "bad_field");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"phonemes\":\"guess\"}", 1);
	expect_error(&a, "bad_field");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"phonemes\":7}", 1);
	expect_error(&a, "bad_field");
	assert_int_equal(count_type(&a, "ready"), 0);
	assert_false(a.closed); /* none of these is fatal */
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", 1);
	assert_int_equal(a.n, 1);
	cJSON *o = cJSON_Parse(a.msgs[0]);
	assert_string_equal(cJSON_GetObjectItem(o, "type")->valuestring, "ready");
	assert_int_equal(cJSON_GetArraySize(cJSON_GetObjectItem(o, "names")), model->n_visemes);
	assert_float_equal(cJSON_GetObjectItem(o, "fps")->valuedouble, 60, 0);
	assert_float_equal(cJSON_GetObjectItem(o, "lookahead_ms")->valuedouble, 120, 1e-9);
	cJSON_Delete(o);
	/* a second connection cannot take over */
	struct fake b = {0};
	assert_int_equal(vm_session_attach(s, &b, NULL, 2), 0);
	assert_int_equal(count_type(&b, "ready"), 1); /* joined mid-utterance */
	text(s, &b, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", 2);
	expect_error(&b, "not_producer");
	vm_session_audio(s, &b, pcm, sizeof pcm, true, true, 2);
	text(s, &b, "{\"type\":\"end\"}", 2);
	assert_int_equal(count_type(&b, "error"), 3);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&b);
}

/* "phonemes": "recognize": the session finds them in the audio, says so in
 * `ready` with its own default lookahead, and refuses phonemes messages; a
 * build without a recogniser refuses the start and says why. */
static void test_recognising_start(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	assert_int_equal(vm_session_attach(s, &a, NULL, 1), 0);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"phonemes\":\"recognize\"}", 1);
	assert_int_equal(a.n, 1);
	cJSON *o = cJSON_Parse(a.msgs[0]);
	assert_non_null(o);
	const char *type = cJSON_GetObjectItem(o, "type")->valuestring;
	if (!strcmp(type, "error")) {
		assert_string_equal(cJSON_GetObjectItem(o, "code")->valuestring, "unsupported");
		assert_non_null(strstr(cJSON_GetObjectItem(o, "message")->valuestring, "recogni"));
		print_message("# no recogniser in this build: %s\n", a.msgs[0]);
	} else {
		assert_string_equal(type, "ready");
		assert_string_equal(cJSON_GetObjectItem(o, "phonemes")->valuestring, "recognize");
		assert_float_equal(cJSON_GetObjectItem(o, "lookahead_ms")->valuedouble,
				   vm_pipeline_recognise_lookahead_s(NULL) * 1e3, 1e-9);
		fake_clear(&a);
		text(s, &a, "{\"type\":\"phonemes\",\"items\":[{\"p\":\"a\",\"start\":0,"
			    "\"end\":0.1}]}", 2);
		expect_error(&a, "unsupported");
		/* an explicit lookahead wins; client phonemes again on the next start */
		fake_clear(&a);
		text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
			    "\"phonemes\":\"recognize\",\"lookahead_ms\":180}", 3);
		assert_non_null(strstr(a.msgs[a.n - 1], "\"lookahead_ms\":180"));
		fake_clear(&a);
		text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}",
		     4);
		assert_null(strstr(a.msgs[a.n - 1], "phonemes"));
		fake_clear(&a);
		text(s, &a, "{\"type\":\"phonemes\",\"items\":[{\"p\":\"a\",\"start\":0,"
			    "\"end\":0.1}]}", 5);
		assert_int_equal(count_type(&a, "error"), 0);
	}
	cJSON_Delete(o);
	vm_session_free(s);
	fake_clear(&a);
}

static void test_too_many_clients(void **state)
{
	struct vm_session *s = session(2);
	struct fake a = {0}, b = {0}, c = {0};
	assert_int_equal(vm_session_attach(s, &a, NULL, 1), 0);
	assert_int_equal(vm_session_attach(s, &b, NULL, 1), 0);
	assert_int_equal(vm_session_attach(s, &c, NULL, 1), -ENOSPC);
	expect_error(&c, "too_many_clients");
	assert_true(c.closed);
	assert_int_equal(vm_session_clients(s), 2);
	vm_session_detach(s, &b, 2);
	assert_int_equal(vm_session_clients(s), 1);
	assert_false(vm_session_expired(s, 10 * NS));
	vm_session_detach(s, &a, 3);
	/* nobody started it: nothing to keep */
	assert_true(vm_session_expired(s, 4));
	vm_session_free(s);
	/* a session a token started waits idle_timeout_s for its clients (one
	 * whose owner without a token left has nothing to keep) */
	s = session(2);
	struct vm_client token = {.principal = VM_PRINCIPAL_TOKEN | 1};
	vm_session_attach(s, &a, &token, 1);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", 1);
	text(s, &a, "{\"type\":\"end\"}", 2);
	vm_session_tick(s, 3);
	vm_session_detach(s, &a, 3);
	assert_false(vm_session_expired(s, 3 + 4 * NS));
	assert_true(vm_session_expired(s, 3 + 6 * NS));
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&b);
	fake_clear(&c);
}

static const char start_msg[] =
	"{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\",\"pacing\":\"asap\","
	"\"lookahead_ms\":0}";

/* The duration of the last `ended` f received. */
static double ended_duration(const struct fake *f)
{
	for (int i = f->n - 1; i >= 0; i--) {
		cJSON *o = cJSON_Parse(f->msgs[i]);
		const cJSON *t = cJSON_GetObjectItem(o, "type");
		if (t && !strcmp(t->valuestring, "ended")) {
			double d = cJSON_GetObjectItem(o, "duration_s")->valuedouble;
			cJSON_Delete(o);
			return d;
		}
		cJSON_Delete(o);
	}
	fail_msg("no ended");
	return -1;
}

/* Who started a session owns it: after `ended` too, a stranger's start is
 * refused and the owner may start again; a token's connections are one
 * owner, who keeps the session (and the last place) across reconnects; an
 * owner without a token frees it by leaving. */
static void test_ownership(void **state)
{
	struct vm_session *s = session(3);
	struct fake a = {0}, b = {0}, a2 = {0}, c = {0};
	struct vm_client token = {.principal = VM_PRINCIPAL_TOKEN | 7, .address = 1};
	struct vm_client stranger = {.principal = 42, .address = 2};
	vm_session_attach(s, &a, &token, 1);
	vm_session_attach(s, &b, &stranger, 1);
	assert_false(vm_session_owner(s, NULL));
	assert_false(vm_session_claimed(s));
	text(s, &a, start_msg, 1);
	text(s, &a, "{\"type\":\"end\"}", 1);
	assert_int_equal(count_type(&a, "ended"), 1);
	struct vm_client owner;
	assert_true(vm_session_owner(s, &owner));
	assert_true(owner.principal == token.principal);
	text(s, &b, start_msg, 2); /* after ended: still a's */
	expect_error(&b, "not_producer");
	assert_int_equal(count_type(&a, "ready"), 1);
	/* the last place is the owner's: a stranger cannot take it */
	vm_session_detach(s, &a, 3);
	assert_true(vm_session_owner(s, NULL));
	assert_int_equal(vm_session_attach(s, &c, &stranger, 3), 0);
	struct fake d = {0};
	assert_int_equal(vm_session_attach(s, &d, &stranger, 3), -ENOSPC);
	expect_error(&d, "too_many_clients");
	/* the token reconnects: its place, and its session */
	assert_int_equal(vm_session_attach(s, &a2, &token, 4), 0);
	text(s, &a2, start_msg, 4);
	assert_int_equal(count_type(&a2, "ready"), 1);
	text(s, &a2, "{\"type\":\"end\"}", 4);
	vm_session_free(s);

	/* without a token the connection is the owner: it leaves, the session
	 * is free */
	s = session(3);
	struct fake p = {0}, q = {0};
	vm_session_attach(s, &p, NULL, 1);
	vm_session_attach(s, &q, NULL, 1);
	text(s, &p, start_msg, 1);
	text(s, &p, "{\"type\":\"end\"}", 1);
	text(s, &q, start_msg, 2);
	expect_error(&q, "not_producer");
	int before = q.n;
	vm_session_detach(s, &p, 3);
	assert_false(vm_session_owner(s, NULL));
	text(s, &q, start_msg, 4);
	assert_int_equal(count_type(&q, "error"), 1);
	assert_true(q.n > before);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&a2);
	fake_clear(&b);
	fake_clear(&c);
	fake_clear(&d);
	fake_clear(&p);
	fake_clear(&q);
}

/* A stranger opens a binary message (refused) and sends its continuation
 * while the producer streams: none of it joins the producer's audio. */
static void test_no_audio_injection(void **state)
{
	struct vm_session *s = session(3);
	struct fake a = {0}, x = {0};
	vm_session_attach(s, &a, NULL, 1);
	vm_session_attach(s, &x, NULL, 1);
	text(s, &a, start_msg, 1);
	int16_t pcm[1600] = {0};
	vm_session_audio(s, &x, pcm, 100, true, false, 1); /* refused */
	expect_error(&x, "not_producer");
	vm_session_audio(s, &a, pcm, sizeof pcm, true, false, 2);
	vm_session_audio(s, &x, pcm, sizeof pcm, false, false, 2); /* its continuation */
	vm_session_audio(s, &a, pcm, sizeof pcm, false, true, 2);
	vm_session_audio(s, &x, pcm, sizeof pcm, false, true, 3);
	vm_session_audio(s, &x, pcm, sizeof pcm, true, true, 3);
	text(s, &a, "{\"type\":\"end\"}", 4);
	assert_float_equal(ended_duration(&a), 2 * 1600 / 16000.0, 1e-9);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&x);
}

/* cJSON ends strings at NUL: "start\u0000x" must not read as start. */
static void test_nul_in_message(void **state)
{
	struct vm_session *s = session(2);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	text(s, &a, "{\"type\":\"start\\u0000x\",\"sample_rate\":16000,\"encoding\":\"s16le\"}",
	     1);
	expect_error(&a, "bad_json");
	assert_int_equal(count_type(&a, "ready"), 0);
	/* an escaped backslash before u0000 is text, not NUL */
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"voice\":\"\\\\u0000\"}", 2);
	expect_error(&a, "bad_field");
	vm_session_free(s);
	fake_clear(&a);
}

static int refuse_all(void *conn, const struct vm_session *s, const struct vm_session_claim *c,
		      char *why, size_t why_len)
{
	(void)conn;
	(void)s;
	snprintf(why, why_len, "%s", c->recognise ? "no recogniser for you" : "you own enough");
	return -EUSERS;
}

/* The server's admission refuses a start: error "limit", nothing started. */
static void test_admit_refuses(void **state)
{
	struct vm_session_ops strict = ops;
	strict.admit = refuse_all;
	struct vm_session_config c = {
		.model = model, .ops = &strict, .fps = 60, .lookahead_s = 0.12,
		.max_clients = 2, .max_events = 256, .idle_timeout_s = 5,
	};
	struct vm_session *s = NULL;
	assert_int_equal(vm_session_new("test", &c, &s), 0);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	text(s, &a, start_msg, 1);
	expect_error(&a, "limit");
	assert_false(a.closed);
	assert_false(vm_session_claimed(s));
	assert_int_equal(count_type(&a, "ready"), 0);
	vm_session_free(s);
	fake_clear(&a);
}

/* 1 s of a 130 Hz tone at 16 kHz, as s16le, and the Figure-1 phonemes. */
static int16_t *tone_pcm(size_t *n)
{
	*n = 16000;
	float *x = sig_sawtooth(16000, 1.0, 130, 0.3);
	int16_t *p = calloc(*n, sizeof *p);
	for (size_t i = 0; i < *n; i++)
		p[i] = (int16_t)lrintf(x[i] * 32767.0f);
	free(x);
	return p;
}

static const char hello[] =
	"{\"type\":\"phonemes\",\"alphabet\":\"sampa\",\"items\":["
	"{\"p\":\"_\",\"start\":0,\"end\":0.1},{\"p\":\"h\",\"start\":0.1,\"end\":0.18},"
	"{\"p\":\"@\",\"start\":0.18,\"end\":0.26},{\"p\":\"l\",\"start\":0.26,\"end\":0.34},"
	"{\"p\":\"@U\",\"start\":0.34,\"end\":0.6},{\"p\":\"_\",\"start\":0.6,\"end\":1.0}]}";

/* The offline pipeline on the same input, as render runs it: frame k sees
 * audio up to k/60 + lookahead. */
static int reference(char ***out)
{
	size_t n;
	int16_t *pcm = tone_pcm(&n);
	struct vm_analyser_config ac;
	vm_analyser_config_init(&ac, 16000);
	ac.history_s = model->auto_window_s + 2.0;
	struct vm_analyser *a;
	assert_int_equal(vm_analyser_new(&ac, &a), 0);
	struct vm_scheduler_config sc;
	vm_scheduler_config_init(&sc, model);
	struct vm_scheduler *s;
	assert_int_equal(vm_scheduler_new(&sc, a, &s), 0);
	cJSON *o = cJSON_Parse(hello), *it;
	cJSON_ArrayForEach(it, cJSON_GetObjectItem(o, "items"))
	{
		vm_phone p = vm_phone_decode(VM_ALPHA_SAMPA, cJSON_GetObjectItem(it, "p")->valuestring,
					     NULL);
		vm_scheduler_add(s, p, VM_PC_SILENCE, cJSON_GetObjectItem(it, "start")->valuedouble,
				 cJSON_GetObjectItem(it, "end")->valuedouble, NULL);
	}
	cJSON_Delete(o);
	char **frames = calloc(64, sizeof *frames);
	size_t pushed = 0;
	bool finished = false;
	int k;
	float w[VM_MAX_VISEMES];
	for (k = 0; k / 60.0 < 1.0; k++) {
		size_t want = (size_t)ceil((k / 60.0 + 0.12) * 16000);
		if (want > n)
			want = n;
		if (want > pushed) {
			vm_analyser_push_s16(a, pcm + pushed, want - pushed);
			pushed = want;
		}
		if (pushed == n && !finished) {
			vm_analyser_finish(a);
			finished = true;
		}
		struct vm_frame_out f = {.weights = w};
		vm_scheduler_frame(s, k / 60.0, &f);
		char buf[600];
		vm_encode_frame_json(buf, sizeof buf, (uint64_t)k, &f, model->n_visemes, true);
		frames[k] = strdup(buf);
	}
	vm_scheduler_free(s);
	vm_analyser_free(a);
	free(pcm);
	*out = frames;
	return k;
}

static void stream_hello(struct vm_session *s, struct fake *f, const char *pacing,
			 size_t chunk_bytes, int64_t now)
{
	char start[200];
	snprintf(start, sizeof start,
		 "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		 "\"pacing\":\"%s\"}",
		 pacing);
	text(s, f, start, now);
	text(s, f, hello, now);
	size_t n;
	int16_t *pcm = tone_pcm(&n);
	const uint8_t *b = (const uint8_t *)pcm;
	size_t bytes = n * 2;
	for (size_t i = 0; i < bytes; i += chunk_bytes) {
		size_t k = bytes - i < chunk_bytes ? bytes - i : chunk_bytes;
		vm_session_audio(s, f, b + i, k, true, true, now);
	}
	free(pcm);
}

static void compare_frames(struct fake *f, char **ref, int nref)
{
	int k = 0;
	for (int i = 0; i < f->n; i++) {
		if (!f->is_frame[i])
			continue;
		assert_true(k < nref);
		if (strcmp(f->msgs[i], ref[k]))
			fail_msg("frame %d differs:\n  stream %s\n  render %s", k, f->msgs[i],
				 ref[k]);
		k++;
	}
	assert_int_equal(k, nref);
}

static void test_asap_equals_render(void **state)
{
	char **ref;
	int nref = reference(&ref);
	assert_int_equal(nref, 60);
	struct vm_session *s = session(4);
	struct fake a = {0}, watcher = {0};
	vm_session_attach(s, &a, NULL, 1);
	vm_session_attach(s, &watcher, NULL, 1);
	/* odd chunk sizes on purpose: samples split across messages is an
	 * error, so keep whole samples but vary the size */
	stream_hello(s, &a, "asap", 642, 1);
	text(s, &a, "{\"type\":\"end\"}", 1);
	compare_frames(&a, ref, nref);
	compare_frames(&watcher, ref, nref);
	/* ended comes last, after the last frame */
	assert_string_equal(type_of(&a, a.n - 1, NULL, 0), "ended");
	cJSON *o = cJSON_Parse(a.msgs[a.n - 1]);
	assert_int_equal(cJSON_GetObjectItem(o, "frames")->valueint, 60);
	assert_string_equal(cJSON_GetObjectItem(o, "reason")->valuestring, "end");
	cJSON_Delete(o);
	for (int i = 0; i < nref; i++)
		free(ref[i]);
	free(ref);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&watcher);
}

static void test_asap_waits_for_consumers(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0}, slow = {0};
	vm_session_attach(s, &a, NULL, 1);
	vm_session_attach(s, &slow, NULL, 1);
	slow.busy = true;
	stream_hello(s, &a, "asap", 3200, 1);
	/* nothing goes out while one consumer still holds a frame */
	assert_int_equal(count_type(&a, "frame"), 0);
	slow.busy = false;
	vm_session_writable(s, &slow);
	assert_true(count_type(&a, "frame") > 40);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&slow);
}

static void test_realtime_pacing(void **state)
{
	char **ref;
	int nref = reference(&ref);
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	int64_t t0 = 100 * NS;
	stream_hello(s, &a, "realtime", 32000, t0); /* all audio at once, at t0 */
	text(s, &a, "{\"type\":\"end\"}", t0);
	assert_int_equal(count_type(&a, "frame"), 0); /* nothing before its time */
	/* a tick every 1/240 s; frame k is due at t0 + 0.12 + k/60 */
	int produced = 0;
	alloc_count_start();
	for (int64_t tick = 0; tick < 240 * 2; tick++) {
		int64_t now = t0 + tick * NS / 240;
		int n = vm_session_tick(s, now);
		assert_true(n <= 1); /* never a burst */
		produced += n;
	}
	struct alloc_counts ac = alloc_count_stop();
	/* pacing and frames allocate nothing, inside libc neither (the fake
	 * transport's copies are left out: fake_send) */
	assert_int_equal(ac.allocs, 0);
	assert_int_equal(ac.locks, 0);
	assert_int_equal(produced, 60);
	compare_frames(&a, ref, nref);
	assert_string_equal(type_of(&a, a.n - 1, NULL, 0), "ended");
	for (int i = 0; i < nref; i++)
		free(ref[i]);
	free(ref);
	vm_session_free(s);
	fake_clear(&a);
}

/* Output sets: consumers on three sets (the session's, one from the
 * "URL", one by message) are paced without allocating; the visemes
 * consumer's frames are the reference's, the others carry their set's
 * number of weights; an unknown set is refused and the set kept. */
static int weights_of(const char *msg)
{
	cJSON *o = cJSON_Parse(msg);
	assert_non_null(o);
	int n = cJSON_GetArraySize(cJSON_GetObjectItem(o, "w"));
	cJSON_Delete(o);
	return n;
}

static void test_output_sets_paced_without_allocating(void **state)
{
	char **ref;
	int nref = reference(&ref);
	struct vm_session *s = session(4);
	struct fake a = {0}, ar = {0}, rh = {0}, bad = {0};
	vm_session_attach(s, &a, NULL, 1);
	assert_int_equal(vm_session_attach_output(s, &ar, NULL, "arkit", 1), 0);
	vm_session_attach(s, &rh, NULL, 1);
	text(s, &rh, "{\"type\":\"output\",\"output\":\"rhubarb\"}", 1);
	text(s, &rh, "{\"type\":\"output\",\"output\":\"../../etc/passwd\"}", 1);
	expect_error(&rh, "bad_field");
	fake_clear(&rh);
	assert_int_equal(vm_session_attach_output(s, &bad, NULL, "nope", 1), 0);
	expect_error(&bad, "bad_field");
	fake_clear(&bad);
	int64_t t0 = 100 * NS;
	stream_hello(s, &a, "realtime", 32000, t0);
	text(s, &a, "{\"type\":\"end\"}", t0);
	int produced = 0;
	alloc_count_start();
	for (int64_t tick = 0; tick < 240 * 2; tick++)
		produced += vm_session_tick(s, t0 + tick * NS / 240);
	struct alloc_counts ac = alloc_count_stop();
	assert_int_equal(ac.allocs, 0);
	assert_int_equal(ac.locks, 0);
	assert_int_equal(produced, 60);
	compare_frames(&a, ref, nref);
	compare_frames(&bad, ref, nref); /* an unknown set: the session's */
	struct {
		struct fake *f;
		const char *output;
		int n;
	} want[] = {{&ar, "\"output\":\"arkit\"", 19}, {&rh, "\"output\":\"rhubarb\"", 9}};
	for (int w = 0; w < 2; w++) {
		struct fake *f = want[w].f;
		assert_string_equal(type_of(f, 0, NULL, 0), "ready");
		assert_non_null(strstr(f->msgs[0], want[w].output));
		int frames = 0;
		for (int i = 0; i < f->n; i++)
			if (f->is_frame[i]) {
				assert_int_equal(weights_of(f->msgs[i]), want[w].n);
				frames++;
			}
		assert_int_equal(frames, 60);
	}
	for (int i = 0; i < nref; i++)
		free(ref[i]);
	free(ref);
	vm_session_free(s);
	fake_clear(&a);
	fake_clear(&ar);
	fake_clear(&rh);
	fake_clear(&bad);
}

/* Realtime audio in small messages waits for the tick; the producer is
 * paused when the pending buffer is nearly full and resumed once analysed;
 * streamed in 20 ms messages, paced ticks give the offline frames. */
static void test_realtime_audio_waits_for_the_tick(void **state)
{
	char **ref;
	int nref = reference(&ref);
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	int64_t t0 = 50 * NS;
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", t0);
	text(s, &a, hello, t0);
	size_t n;
	int16_t *pcm = tone_pcm(&n);
	/* 12 160 bytes: room for one more receive of 4 KiB, still reading */
	for (int i = 0; i < 19; i++)
		vm_session_audio(s, &a, pcm + 320 * i, 640, true, true, t0);
	assert_false(a.paused);
	vm_session_audio(s, &a, pcm + 320 * 19, 640, true, true, t0);
	assert_true(a.paused);
	assert_int_equal(vm_session_analyse(s), 20 * 320);
	assert_false(a.paused);
	assert_int_equal(vm_session_analyse(s), 0);
	/* the rest in real time, 20 ms a message, ticks at 240 Hz in between */
	size_t sent = 20 * 320;
	for (int64_t tick = 0; tick < 240 * 2; tick++) {
		int64_t now = t0 + tick * NS / 240;
		while (sent < n && (int64_t)sent * NS / 16000 <= now - t0) {
			vm_session_audio(s, &a, pcm + sent, 640, true, true, now);
			sent += 320;
		}
		if (sent >= n && tick == 240)
			text(s, &a, "{\"type\":\"end\"}", now);
		vm_session_tick(s, now);
		if (tick % 3 == 0)
			vm_session_analyse(s);
	}
	compare_frames(&a, ref, nref);
	for (int i = 0; i < nref; i++)
		free(ref[i]);
	free(ref);
	free(pcm);
	vm_session_free(s);
	fake_clear(&a);
}

/* A producer that cannot be held back (a mux connection's session) is
 * never paused: what lies within the frames' horizon (10 s) and the pending
 * buffer (8192 samples) is taken, the rest refused with one too_early, and
 * audio is taken again once the frames have moved on.  A producer that can
 * be paused is paused instead (TCP holds it back) and loses nothing. */
static void test_unpausable_producer_refused_beyond_horizon(void **state)
{
	int16_t pcm[1600] = {0};
	for (int shared = 0; shared < 2; shared++) {
		struct vm_session *s = session(4);
		struct fake a = {.shared = shared, .busy = true}; /* no frame leaves */
		vm_session_attach(s, &a, NULL, 1);
		text(s, &a, start_msg, 1);
		uint64_t refused0 = vm_metrics.audio_refused_samples;
		uint64_t paused0 = vm_metrics.producers_paused;
		for (int i = 0; i < 120; i++) /* 12 s at once */
			vm_session_audio(s, &a, pcm, sizeof pcm, true, true, 2);
		char code[64];
		int too_early = 0;
		for (int i = 0; i < a.n; i++)
			too_early += !strcmp(type_of(&a, i, code, sizeof code), "error") &&
				     !strcmp(code, "too_early");
		uint64_t refused = vm_metrics.audio_refused_samples - refused0;
		if (shared) {
			assert_false(a.paused);
			assert_int_equal(too_early, 1);
			assert_int_equal(refused, 12 * 16000 - 10 * 16000 - 8192);
			assert_int_equal(vm_metrics.producers_paused, paused0);
		} else {
			assert_true(vm_metrics.producers_paused > paused0);
			assert_int_equal(too_early, 0);
			assert_int_equal(refused, 0);
		}
		/* the frames move on; a second more is taken whole */
		a.busy = false;
		vm_session_writable(s, &a);
		vm_session_audio(s, &a, pcm, sizeof pcm, true, true, 3);
		assert_int_equal(vm_metrics.audio_refused_samples - refused0, refused);
		text(s, &a, "{\"type\":\"end\"}", 4);
		vm_session_writable(s, &a);
		double taken = shared ? (10 * 16000 + 8192 + 1600) / 16000.0 : 12.1;
		assert_float_equal(ended_duration(&a), taken, 1e-9);
		vm_session_free(s);
		fake_clear(&a);
	}
}

static void test_realtime_skips_missed_ticks(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	int64_t t0 = 10 * NS;
	stream_hello(s, &a, "realtime", 32000, t0);
	uint64_t skipped = vm_metrics.frames_skipped;
	int64_t base = t0 + (int64_t)(0.12 * NS);
	assert_int_equal(vm_session_tick(s, base + 1000), 1);             /* frame 0 */
	assert_int_equal(vm_session_tick(s, base + 5 * NS / 60 + 1000), 1); /* late by 4 */
	assert_int_equal(vm_metrics.frames_skipped - skipped, 4);
	int seqs[2], n = 0;
	for (int i = 0; i < a.n; i++)
		if (a.is_frame[i]) {
			cJSON *o = cJSON_Parse(a.msgs[i]);
			seqs[n++] = cJSON_GetObjectItem(o, "seq")->valueint;
			cJSON_Delete(o);
		}
	assert_int_equal(n, 2);
	assert_int_equal(seqs[0], 0);
	assert_int_equal(seqs[1], 5);
	vm_session_free(s);
	fake_clear(&a);
}

static void test_audio_fragments_and_odd_length(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"pacing\":\"asap\",\"lookahead_ms\":0}", 1);
	uint8_t bytes[7] = {1, 0, 2, 0, 3, 0, 4};
	/* one message in three fragments splitting samples: no error */
	vm_session_audio(s, &a, bytes, 1, true, false, 1);
	vm_session_audio(s, &a, bytes + 1, 2, false, false, 1);
	vm_session_audio(s, &a, bytes + 3, 3, false, true, 1);
	assert_int_equal(count_type(&a, "error"), 0);
	/* a message of 7 bytes: 3 samples kept, 1 byte refused */
	vm_session_audio(s, &a, bytes, 7, true, true, 1);
	expect_error(&a, "odd_length");
	text(s, &a, "{\"type\":\"end\"}", 1);
	cJSON *o = cJSON_Parse(a.msgs[a.n - 1]);
	assert_string_equal(cJSON_GetObjectItem(o, "type")->valuestring, "ended");
	/* 6 samples = 0.375 ms */
	assert_float_equal(cJSON_GetObjectItem(o, "duration_s")->valuedouble, 6 / 16000.0, 1e-9);
	cJSON_Delete(o);
	vm_session_free(s);
	fake_clear(&a);
}

/* True when s is well-formed UTF-8 (no overlong form, no surrogate). */
static bool utf8_ok(const char *str)
{
	const unsigned char *s = (const unsigned char *)str;
	while (*s) {
		int n = *s < 0x80 ? 0 : (*s & 0xe0) == 0xc0 ? 1 : (*s & 0xf0) == 0xe0 ? 2
			: (*s & 0xf8) == 0xf0 ? 3 : -1;
		if (n < 0)
			return false;
		unsigned cp = n == 0 ? *s : *s & (0x3f >> n);
		for (int k = 1; k <= n; k++) {
			if ((s[k] & 0xc0) != 0x80)
				return false;
			cp = cp << 6 | (s[k] & 0x3f);
		}
		static const unsigned min[] = {0, 0x80, 0x800, 0x10000};
		if (cp < min[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff))
			return false;
		s += n + 1;
	}
	return true;
}

/* The message of error i of f, decoded (static). */
static const char *error_message(const struct fake *f, int i)
{
	static char msg[600];
	cJSON *o = cJSON_Parse(f->msgs[i]);
	assert_non_null(o);
	assert_true(utf8_ok(f->msgs[i]));
	snprintf(msg, sizeof msg, "%s", cJSON_GetObjectItem(o, "message")->valuestring);
	cJSON_Delete(o);
	return msg;
}

/* Found by fuzzing (tests/fuzz): text that the session quotes back in an
 * error, from a client's invalid UTF-8 or cut inside a character, must not
 * make the message invalid UTF-8 (JSON is UTF-8; browsers close the
 * connection on such a text frame). */
static void test_error_messages_are_utf8(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	text(s, &a, "{\"type\":\"sta\xa4t\"}", 1);
	assert_int_equal(a.n, 1);
	assert_string_equal(error_message(&a, 0), "unknown message type 'sta\xef\xbf\xbdt'");
	fake_clear(&a);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"pacing\":\"asap\"}", 1);
	fake_clear(&a);
	/* "x" and 20 two-byte letters: the session quotes 32 bytes of it */
	text(s, &a, "{\"type\":\"phonemes\",\"items\":[{\"p\":\"x\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9"
		    "\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9"
		    "\xc3\xa9\xc3\xa9\xc3\xa9\xc3\xa9\",\"start\":0.2,\"end\":0.3}]}", 1);
	expect_error(&a, "unknown_phoneme");
	const char *m = error_message(&a, 0);
	assert_non_null(strstr(m, "x\xc3\xa9\xc3\xa9"));
	assert_non_null(strstr(m, "\xc3\xa9\xef\xbf\xbd'")); /* the cut half, replaced */
	fake_clear(&a);
	vm_session_free(s);
}

static void test_phoneme_errors_keep_the_good(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	text(s, &a, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\","
		    "\"pacing\":\"asap\"}", 1);
	text(s, &a, "{\"type\":\"phonemes\",\"alphabet\":\"klingon\",\"items\":[]}", 1);
	expect_error(&a, "bad_field");
	text(s, &a, "{\"type\":\"phonemes\",\"items\":{}}", 1);
	fake_clear(&a);
	text(s, &a, "{\"type\":\"phonemes\",\"items\":["
		    "{\"p\":\"m\",\"start\":0.2,\"end\":0.3},"   /* good */
		    "{\"p\":\"a\",\"start\":-1,\"end\":0.1},"    /* bad_time */
		    "{\"p\":\"a\",\"start\":0.5,\"end\":0.4},"   /* bad_time */
		    "{\"p\":\"a\",\"start\":1e300,\"end\":1e301},"/* bad_time */
		    "{\"p\":\"a\",\"start\":0.25,\"end\":0.35},"  /* overlap */
		    "{\"p\":\"a\",\"start\":1e5,\"end\":100000.1},"/* too_early */
		    "{\"p\":7,\"start\":0.5,\"end\":0.6},"      /* bad_field */
		    "{\"p\":\"a\",\"start\":\"x\",\"end\":0.6},"  /* bad_time */
		    "{\"p\":\"Qx\",\"start\":0.4,\"end\":0.5}]}", /* unknown, used */
	     1);
	expect_error(&a, "bad_time");
	expect_error(&a, "overlap");
	expect_error(&a, "too_early");
	expect_error(&a, "bad_field");
	expect_error(&a, "unknown_phoneme");
	assert_int_equal(count_type(&a, "error"), 8);
	text(s, &a, "{\"type\":\"emotion\",\"emotion\":\"bored\"}", 1);
	expect_error(&a, "bad_field");
	text(s, &a, "{\"type\":\"emotion\",\"emotion\":\"happy\",\"at\":-3}", 1);
	text(s, &a, "{\"type\":\"emotion\",\"emotion\":\"happy\",\"at\":0.5}", 1);
	assert_int_equal(count_type(&a, "error"), 10);
	fake_clear(&a);
	size_t n;
	int16_t *pcm = tone_pcm(&n);
	vm_session_audio(s, &a, pcm, n * 2, true, true, 1);
	text(s, &a, "{\"type\":\"end\"}", 1);
	/* the good /m/ closes the lips: MBP (index 7) dominates around 0.25 s */
	int mbp = vm_model_viseme(model, "MBP");
	double peak = 0.0;
	for (int i = 0; i < a.n; i++) {
		if (!a.is_frame[i])
			continue;
		cJSON *o = cJSON_Parse(a.msgs[i]);
		peak = fmax(peak, cJSON_GetArrayItem(cJSON_GetObjectItem(o, "w"), mbp)->valuedouble);
		cJSON_Delete(o);
	}
	assert_true(peak > 0.8);
	free(pcm);
	vm_session_free(s);
	fake_clear(&a);
}

static void test_late_phoneme(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	stream_hello(s, &a, "asap", 32000, 1);
	fake_clear(&a);
	text(s, &a, "{\"type\":\"phonemes\",\"items\":[{\"p\":\"a\",\"start\":0.01,\"end\":0.02}]}",
	     1);
	expect_error(&a, "too_late"); /* the frames up to 0.88 s are out */
	vm_session_free(s);
	fake_clear(&a);
}

/* More refused items than get a message each: one summary under the items'
 * own code, and every item counted once in the metrics. */
static void test_many_refused_items_counted_once(void **state)
{
	struct vm_session *s = session(4);
	struct fake a = {0};
	vm_session_attach(s, &a, NULL, 1);
	stream_hello(s, &a, "asap", 32000, 1);
	fake_clear(&a);
	uint64_t late = vm_metrics.rejected[VM_ERR_TOO_LATE];
	uint64_t bad = vm_metrics.rejected[VM_ERR_BAD_FIELD];
	char msg[2048] = "{\"type\":\"phonemes\",\"items\":[";
	for (int i = 0; i < 12; i++) {
		char item[64];
		snprintf(item, sizeof item, "%s{\"p\":\"a\",\"start\":%.2f,\"end\":%.2f}",
			 i ? "," : "", 0.01 + 0.02 * i, 0.02 + 0.02 * i);
		strcat(msg, item);
	}
	strcat(msg, "]}");
	text(s, &a, msg, 1);
	assert_int_equal(count_type(&a, "error"), 9); /* 8 items and the summary */
	char code[64];
	assert_string_equal(type_of(&a, a.n - 1, code, sizeof code), "error");
	assert_string_equal(code, "too_late");
	assert_non_null(strstr(a.msgs[a.n - 1], "4 more items refused"));
	assert_int_equal(vm_metrics.rejected[VM_ERR_TOO_LATE] - late, 12);
	assert_int_equal(vm_metrics.rejected[VM_ERR_BAD_FIELD] - bad, 0);
	vm_session_free(s);
	fake_clear(&a);
}

static void test_producer_leaves_and_idle(void **state)
{
	struct vm_session *s = session(4);
	struct fake p = {0}, w = {0};
	vm_session_attach(s, &p, NULL, 1);
	vm_session_attach(s, &w, NULL, 1);
	int64_t t0 = NS;
	stream_hello(s, &p, "realtime", 32000, t0);
	for (int64_t k = 0; k < 48; k++) /* 0.2 s of ticks */
		vm_session_tick(s, t0 + k * NS / 240);
	vm_session_detach(s, &p, t0 + NS / 5);
	for (int64_t k = 48; k < 400; k++)
		vm_session_tick(s, t0 + k * NS / 240);
	cJSON *o = cJSON_Parse(w.msgs[w.n - 1]);
	assert_string_equal(cJSON_GetObjectItem(o, "type")->valuestring, "ended");
	assert_string_equal(cJSON_GetObjectItem(o, "reason")->valuestring, "producer_left");
	assert_int_equal(cJSON_GetObjectItem(o, "frames")->valueint, 60); /* all of them */
	cJSON_Delete(o);
	fake_clear(&w);
	/* idle: a producer that goes silent */
	struct fake q = {0};
	vm_session_attach(s, &q, NULL, 10 * NS);
	text(s, &q, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", 10 * NS);
	int16_t pcm[1600] = {0};
	vm_session_audio(s, &q, pcm, sizeof pcm, true, true, 10 * NS);
	vm_session_tick(s, 14 * NS);
	assert_int_equal(count_type(&q, "ended"), 0);
	vm_session_tick(s, 16 * NS);
	o = cJSON_Parse(q.msgs[q.n - 1]);
	assert_string_equal(cJSON_GetObjectItem(o, "reason")->valuestring, "idle");
	cJSON_Delete(o);
	vm_session_free(s);
	fake_clear(&p);
	fake_clear(&q);
	fake_clear(&w);
}

static void test_capture_session(void **state)
{
	struct vm_session *s = session(4);
	struct fake c = {0};
	vm_session_attach(s, &c, NULL, 1);
	char why[200];
	assert_int_equal(vm_session_start_local(s, 16000, false, NS, why, sizeof why), 0);
	assert_int_equal(count_type(&c, "ready"), 1);
	text(s, &c, "{\"type\":\"start\",\"sample_rate\":16000,\"encoding\":\"s16le\"}", NS);
	expect_error(&c, "not_producer");
	text(s, &c, hello, NS); /* any client may annotate a capture session */
	assert_int_equal(count_type(&c, "error"), 1);
	float *x = sig_sawtooth(16000, 1.0, 130, 0.3);
	for (int i = 0; i < 50; i++) /* 20 ms blocks, as a device delivers */
		vm_session_local_audio(s, x + i * 320, 320, NS + i * NS / 50);
	for (int64_t k = 0; k < 240; k++)
		vm_session_tick(s, NS + k * NS / 240);
	assert_true(count_type(&c, "frame") > 40);
	vm_session_end_local(s, "device_lost");
	for (int64_t k = 240; k < 600; k++)
		vm_session_tick(s, NS + k * NS / 240);
	cJSON *o = cJSON_Parse(c.msgs[c.n - 1]);
	assert_string_equal(cJSON_GetObjectItem(o, "reason")->valuestring, "device_lost");
	cJSON_Delete(o);
	/* never expires, even without clients */
	vm_session_detach(s, &c, 100 * NS);
	assert_false(vm_session_expired(s, 1000 * NS));
	free(x);
	vm_session_free(s);
	fake_clear(&c);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_start_and_bad_starts),
		cmocka_unit_test(test_recognising_start),
		cmocka_unit_test(test_too_many_clients),
		cmocka_unit_test(test_ownership),
		cmocka_unit_test(test_no_audio_injection),
		cmocka_unit_test(test_nul_in_message),
		cmocka_unit_test(test_admit_refuses),
		cmocka_unit_test(test_asap_equals_render),
		cmocka_unit_test(test_asap_waits_for_consumers),
		cmocka_unit_test(test_realtime_pacing),
		cmocka_unit_test(test_realtime_audio_waits_for_the_tick),
		cmocka_unit_test(test_realtime_skips_missed_ticks),
		cmocka_unit_test(test_unpausable_producer_refused_beyond_horizon),
		cmocka_unit_test(test_audio_fragments_and_odd_length),
		cmocka_unit_test(test_phoneme_errors_keep_the_good),
		cmocka_unit_test(test_error_messages_are_utf8),
		cmocka_unit_test(test_late_phoneme),
		cmocka_unit_test(test_many_refused_items_counted_once),
		cmocka_unit_test(test_producer_leaves_and_idle),
		cmocka_unit_test(test_capture_session),
		cmocka_unit_test(test_output_sets_paced_without_allocating),
	};
	return cmocka_run_group_tests_name("session", tests, setup, teardown);
}
