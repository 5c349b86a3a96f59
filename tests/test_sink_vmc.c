/* The VMC sink (src/daemon/sink_vmc.c) frame by frame: one datagram per
 * frame, an OSC bundle of /VMC/Ext/Blend/Val per target and the Apply, with
 * the values given, and no allocation or lock per frame, whether a receiver
 * listens or not (ECONNREFUSED counted). */
#include <arpa/inet.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmocka.h>

#include "alloc_count.h"
#include "metrics.h"
#include "sink.h"
#include "visemed/model.h"

#define FRAMES 600

static int udp_receiver(int *port)
{
	int fd = socket(AF_INET, SOCK_DGRAM, 0);
	struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
	socklen_t len = sizeof a;
	assert_int_equal(bind(fd, (struct sockaddr *)&a, sizeof a), 0);
	assert_int_equal(getsockname(fd, (struct sockaddr *)&a, &len), 0);
	int big = 4 << 20;
	setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
	*port = ntohs(a.sin_port);
	return fd;
}

static struct vm_sink *vmc_sink(const struct vm_model *m, int port, const char *set)
{
	struct vm_sink_config c = {.type = VM_SINK_VMC, .port = port};
	snprintf(c.session, sizeof c.session, "mic");
	snprintf(c.address, sizeof c.address, "127.0.0.1");
	snprintf(c.output, sizeof c.output, "%s", set);
	struct vm_sink_env env = {.fps = 60};
	struct vm_sink *s = NULL;
	char why[512] = "";
	int e = vm_sink_new(&c, 0, m, &env, &s, why, sizeof why);
	if (e < 0)
		fail_msg("%s", why);
	return s;
}

static void frames(struct vm_sink *s, const struct vm_model *m)
{
	float w[64] = {0};
	alloc_count_start();
	for (uint64_t k = 0; k < FRAMES; k++) {
		for (int i = 0; i < (int)m->n_visemes; i++)
			w[i] = (float)((k + i) % 10) / 10.0f;
		vm_sink_frame(s, m, k, w);
	}
	struct alloc_counts n = alloc_count_stop();
	printf("# %d frames: %zu allocations, %zu locks (%s)\n", FRAMES, n.allocs, n.locks,
	       alloc_count_how());
	assert_int_equal(n.allocs, 0);
	assert_int_equal(n.locks, 0);
}

static void test_bundles_and_no_allocation(void **state)
{
	(void)state;
	struct vm_model *m;
	char why[256];
	assert_int_equal(vm_model_default(&m, why, sizeof why), 0);
	int port, fd = udp_receiver(&port);
	struct vm_sink *s = vmc_sink(m, port, "vrm0");
	uint64_t sent0 = vm_metrics.vmc_bundles_sent;
	frames(s, m);
	assert_int_equal(vm_metrics.vmc_bundles_sent - sent0, FRAMES);
	unsigned char buf[4096];
	int got = 0;
	ssize_t n;
	while ((n = recv(fd, buf, sizeof buf, MSG_DONTWAIT)) > 0) {
		assert_memory_equal(buf, "#bundle", 8);
		/* five Val messages (name A I U E O) and the Apply, in order */
		const char *names[] = {"A", "I", "U", "E", "O"};
		size_t pos = 16;
		for (int i = 0; i < 6; i++) {
			uint32_t len;
			memcpy(&len, buf + pos, 4);
			len = ntohl(len);
			const char *addr = (const char *)buf + pos + 4;
			if (i < 5) {
				assert_string_equal(addr, "/VMC/Ext/Blend/Val");
				assert_string_equal(addr + 20, ",sf");
				assert_string_equal(addr + 24, names[i]);
			} else {
				assert_string_equal(addr, "/VMC/Ext/Blend/Apply");
			}
			pos += 4 + len;
		}
		assert_int_equal(pos, (size_t)n);
		got++;
	}
	assert_int_equal(got, FRAMES);
	vm_sink_free(s);
	close(fd);
	vm_model_unref(m);
}

static void test_no_receiver(void **state)
{
	(void)state;
	struct vm_model *m;
	char why[256];
	assert_int_equal(vm_model_default(&m, why, sizeof why), 0);
	int port, fd = udp_receiver(&port);
	close(fd); /* nobody listens there now */
	struct vm_sink *s = vmc_sink(m, port, "arkit");
	uint64_t refused0 = vm_metrics.vmc_refused;
	frames(s, m);
	printf("# no receiver: %llu of %d refused\n",
	       (unsigned long long)(vm_metrics.vmc_refused - refused0), FRAMES);
	assert_true(vm_metrics.vmc_refused > refused0);
	vm_sink_free(s);
	vm_model_unref(m);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_bundles_and_no_allocation),
		cmocka_unit_test(test_no_receiver),
	};
	return cmocka_run_group_tests_name("sink-vmc", tests, NULL, NULL);
}
