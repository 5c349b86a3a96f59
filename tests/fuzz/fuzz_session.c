/* visemed — fuzzing the session protocol (src/session/session.h) with two
 * fake connections.
 *
 * The input is a sequence of operations, each starting with one byte:
 *   'A' / 'B'  a text message from connection 0 / 1: the bytes up to the
 *              next newline (or the end of the input)
 *   'a' / 'b'  a binary fragment from connection 0 / 1: a flags byte (bit 0
 *              first fragment, bit 1 last), a 16-bit little-endian length,
 *              then that many bytes
 *   't'        a tick after d * 2 ms (d the next byte); 'u' the same
 *              without analysing first (an overloaded server)
 *   'T'        a tick after d * 100 ms (idle timeouts, expiry)
 *   'w' / 'x'  connection 0 / 1 took its frame (vm_session_writable)
 *   'p' / 'q'  connection 0 / 1 toggles "still holds a frame"
 *   'd' / 'e'  connection 0 / 1 leaves (it comes back with its next message)
 *   'E'        a too_big error for connection 0 (the server's reassembly)
 * anything else is skipped.  Every message the session sends must be one
 * JSON object in valid UTF-8; a connection it closes is detached after the
 * operation, as the server does.
 *
 * "phonemes": "recognize" starts PocketSphinx, which costs a tenth of a
 * second per start: it is turned into an unknown value unless
 * VISEMED_FUZZ_RECOGNISE=1. */
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_check.h"
#include "session.h"

#define MS 1000000LL

struct conn {
	bool attached;
	bool closed;
	bool busy;
};

static struct conn conns[2];
static struct vm_model *model;
static bool recognise;

static void fake_send(void *c, const char *msg, size_t len, enum vm_send_kind kind)
{
	(void)c;
	fuzz_check_json(kind == VM_SEND_CONTROL ? "session control message" : "session frame",
			msg, len, true);
}

static void fake_close(void *c)
{
	((struct conn *)c)->closed = true;
}

static bool fake_pending(void *c)
{
	return ((struct conn *)c)->busy;
}

static void fake_pause(void *c, bool paused)
{
	(void)c;
	(void)paused;
}

static const struct vm_session_ops ops = {
	.send = fake_send, .close = fake_close, .frame_pending = fake_pending, .pause = fake_pause,
};

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	char why[256];
	(void)argc;
	(void)argv;
	const char *r = getenv("VISEMED_FUZZ_RECOGNISE");
	recognise = r && !strcmp(r, "1");
	if (vm_model_default(&model, why, sizeof why) < 0)
		abort();
	return 0;
}

static void ensure_attached(struct vm_session *s, struct conn *c, int64_t now)
{
	if (c->attached)
		return;
	c->closed = false;
	c->attached = vm_session_attach(s, c, NULL, now) == 0;
}

static void detach(struct vm_session *s, struct conn *c, int64_t now)
{
	if (c->attached)
		vm_session_detach(s, c, now);
	c->attached = false;
	c->busy = false;
}

static void text(struct vm_session *s, struct conn *c, const uint8_t *p, size_t n, int64_t now)
{
	char buf[4096];
	if (n >= sizeof buf)
		n = sizeof buf - 1;
	memcpy(buf, p, n);
	buf[n] = '\0';
	if (!recognise)
		for (char *r = buf; (r = strstr(r, "recognize")) != NULL; r++)
			r[8] = 'Z';
	vm_session_text(s, c, buf, n, now);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct vm_session_config cfg = {
		.model = model, .ops = &ops, .fps = 60, .lookahead_s = 0.12, .max_clients = 8,
		.max_events = 64, .idle_timeout_s = 5, .log_lines_per_s = 0,
	};
	struct vm_session *s = NULL;
	if (vm_session_new("fuzz", &cfg, &s) < 0)
		abort();
	memset(conns, 0, sizeof conns);
	int64_t now = 1000 * MS;
	size_t i = 0;
	while (i < size) {
		uint8_t op = data[i++];
		struct conn *c = &conns[op == 'B' || op == 'b' || op == 'x' || op == 'q' || op == 'e'];
		switch (op) {
		case 'A':
		case 'B': {
			const uint8_t *nl = memchr(data + i, '\n', size - i);
			size_t n = nl ? (size_t)(nl - (data + i)) : size - i;
			ensure_attached(s, c, now);
			if (c->attached)
				text(s, c, data + i, n, now);
			i += n + (nl != NULL);
			break;
		}
		case 'a':
		case 'b': {
			if (size - i < 3) {
				i = size;
				break;
			}
			uint8_t flags = data[i];
			size_t n = data[i + 1] | (size_t)data[i + 2] << 8;
			i += 3;
			if (n > size - i)
				n = size - i;
			ensure_attached(s, c, now);
			if (c->attached)
				vm_session_audio(s, c, data + i, n, flags & 1, flags & 2, now);
			i += n;
			break;
		}
		case 't':
		case 'u':
		case 'T': {
			int64_t d = i < size ? data[i++] : 1;
			now += op == 'T' ? d * 100 * MS : d * 2 * MS;
			vm_session_tick_ex(s, now, op != 'u');
			vm_session_analyse(s);
			(void)vm_session_expired(s, now);
			break;
		}
		case 'w':
		case 'x':
			c->busy = false;
			if (c->attached)
				vm_session_writable(s, c);
			break;
		case 'p':
		case 'q':
			c->busy = !c->busy;
			break;
		case 'd':
		case 'e':
			detach(s, c, now);
			break;
		case 'E':
			if (c->attached)
				vm_session_error(s, c, VM_ERR_TOO_BIG, "message larger than 1048576 bytes");
			break;
		default:
			break;
		}
		for (int k = 0; k < 2; k++)
			if (conns[k].closed)
				detach(s, &conns[k], now);
	}
	/* the end of an utterance's frames: a few more ticks, then everyone leaves */
	for (int k = 0; k < 4; k++) {
		now += 20 * MS;
		vm_session_tick(s, now);
	}
	detach(s, &conns[0], now);
	detach(s, &conns[1], now);
	vm_session_tick(s, now + 10000 * MS);
	vm_session_free(s);
	return 0;
}
