/* visemed benchmarks — the machine's own timer wake-up jitter.
 *
 *   bench-wakeup [-s SECONDS] [-r HZ]
 *
 * A process that does nothing but wait on a periodic CLOCK_MONOTONIC timerfd
 * (absolute expirations, as the daemon's pacing clock: 240 Hz by default)
 * and notes how late each wake-up is against the expiry it waited for.  Its
 * percentiles are the floor under the daemon's frame jitter on this machine
 * when it is idle: an idle (virtual) CPU has to be woken for every tick.
 * Run it pinned to the daemon's core: `taskset -c 0 build/bench/bench-wakeup`.
 */
#include <getopt.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#define NS 1000000000LL

static int64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static int cmp_i64(const void *a, const void *b)
{
	int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
	return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
	double seconds = 20, hz = 240;
	int c;
	while ((c = getopt(argc, argv, "s:r:h")) != -1) {
		if (c == 's')
			seconds = atof(optarg);
		else if (c == 'r')
			hz = atof(optarg);
		else {
			fprintf(stderr, "usage: bench-wakeup [-s SECONDS] [-r HZ]\n");
			return c == 'h' ? 0 : 2;
		}
	}
	if (!(seconds > 0 && hz > 0 && hz <= 10000)) {
		fprintf(stderr, "bench-wakeup: -s and -r must be positive (-r up to 10000)\n");
		return 2;
	}
	size_t n = (size_t)(seconds * hz);
	if (n < 1)
		n = 1;
	int64_t period = (int64_t)(NS / hz);
	int64_t *late = malloc(n * sizeof *late);
	int fd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC);
	if (!late || fd < 0) {
		perror("bench-wakeup");
		return 1;
	}
	int64_t expiry = now_ns() + period;
	struct itimerspec its = {
		.it_interval = {.tv_sec = period / NS, .tv_nsec = period % NS},
		.it_value = {.tv_sec = expiry / NS, .tv_nsec = expiry % NS},
	};
	if (timerfd_settime(fd, TFD_TIMER_ABSTIME, &its, NULL) < 0) {
		perror("bench-wakeup: timerfd_settime");
		return 1;
	}
	uint64_t missed = 0;
	for (size_t i = 0; i < n; i++) {
		uint64_t e;
		if (read(fd, &e, sizeof e) != sizeof e) {
			perror("bench-wakeup: read");
			return 1;
		}
		expiry += (int64_t)(e - 1) * period; /* the last expiry it covers */
		missed += e - 1;
		late[i] = now_ns() - expiry;
		expiry += period;
	}
	qsort(late, n, sizeof *late, cmp_i64);
	printf("timerfd at %.0f Hz, %zu wake-ups: late p50 %.3f / p99 %.3f / p99.9 %.3f / max "
	       "%.3f ms; expiries missed %llu\n",
	       hz, n, late[n / 2] / 1e6, late[n * 99 / 100] / 1e6, late[n * 999 / 1000] / 1e6,
	       late[n - 1] / 1e6, (unsigned long long)missed);
	free(late);
	close(fd);
	return 0;
}
