#!/bin/sh
# visemed benchmarks — the daemon under load (issue 4); see docs/BENCHMARKS.md.
#
#   bench/run_load.sh [options] N...
#
# For each N: starts `visemed serve` pinned to one core (taskset -c DCPU),
# with a temporary configuration whose limits admit N sessions, and runs
# build/bench/loadgen with N sessions pinned to another core (taskset -c
# LCPU); then stops the daemon (SIGTERM to its pid).  Each run's output is
# kept in OUT/run-N.txt, the daemon's log in OUT/daemon-N.log, and a table of
# the RESULT lines is printed at the end.
#
# options:
#   --build DIR       meson build directory (default: build)
#   --visemed BIN     the daemon to measure (default: DIR/src/visemed)
#   --out DIR         where to keep the outputs (default: a new /tmp/visemed-load.*)
#   --daemon-cpu C    core of the daemon (default 0; on the benchmark VM core 0
#                     also takes every device interrupt and the kdamond kernel
#                     thread, which delay an idle daemon's wake-ups: with one
#                     session try --daemon-cpu 1 --loadgen-cpu 0, see
#                     docs/BENCHMARKS.md "With one session")
#   --loadgen-cpu C   core of the load generator (default 1)
#   --malloc          preload DIR/bench/libmalloc_count.so into the daemon and
#                     count its allocations in the window
#   --trace K         with --malloc: backtraces of the first K allocations of
#                     the window, in OUT/daemon-N.log
#   --quiet S         before each run, wait up to S seconds for the machine to
#                     be idle (all CPUs together busy < 10 % of one core over
#                     2 s; the machine may be shared); default 0
#   --nice N          run both at niceness N.  With autogroup scheduling
#                     (/proc/sys/kernel/sched_autogroup_enabled = 1) a
#                     niceness only ranks processes of one session: add
#   --group-nice N    set the niceness of this session's autogroup
#                     (/proc/self/autogroup) for the runs, so that other
#                     sessions' processes on the same cores get little of them
#   --rt              run both under SCHED_FIFO (chrt -f 10), as a real-time
#                     daemon would be deployed; note that the kernel's RT
#                     throttling (sched_rt_runtime_us, 95 %) stops a task that
#                     needs more than 95 % of its core for 50 ms a second
#   --reps R          run each N R times (outputs OUT/run-N-R.txt ...)
#   --perf S          record `perf record -g` of the daemon for S seconds in the
#                     middle of the window (OUT/perf-N.data)
#   --mux M           (passed to loadgen) the N sessions over M /v1/mux
#                     connections instead of one socket each
#   --binary          (passed to loadgen) with --mux: binary frames
#   anything else starting with -- is passed to loadgen (--mode upfront,
#   --duration 20, --warmup 5, --stagger 2, --utterance 25, --evlib ev, ...)
set -eu

build=build
visemed=
out=
dcpu=0
lcpu=1
malloc=0
trace=0
perf_s=0
quiet=0
reps=1
group_nice=
rt=
lg_args=
ns=

while [ $# -gt 0 ]; do
	case "$1" in
	--build) build=$2; shift 2 ;;
	--visemed) visemed=$2; shift 2 ;;
	--out) out=$2; shift 2 ;;
	--daemon-cpu) dcpu=$2; shift 2 ;;
	--loadgen-cpu) lcpu=$2; shift 2 ;;
	--malloc) malloc=1; shift ;;
	--trace) trace=$2; shift 2 ;;
	--perf) perf_s=$2; shift 2 ;;
	--quiet) quiet=$2; shift 2 ;;
	--reps) reps=$2; shift 2 ;;
	--nice) rt="nice -n $2"; shift 2 ;;
	--group-nice) group_nice=$2; shift 2 ;;
	--rt) rt="chrt -f 10"; shift ;;
	--binary) lg_args="$lg_args --binary"; shift ;;
	--*) lg_args="$lg_args $1 $2"; shift 2 ;;
	*) ns="$ns $1"; shift ;;
	esac
done
[ -n "$ns" ] || { sed -n '2,/^set -eu/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
[ -n "$visemed" ] || visemed=$build/src/visemed
loadgen=$build/bench/loadgen
shim=$(realpath "$build/bench/libmalloc_count.so")
[ -x "$visemed" ] && [ -x "$loadgen" ] || { echo "run_load.sh: build first (ninja -C $build)" >&2; exit 1; }
[ -n "$out" ] || out=$(mktemp -d /tmp/visemed-load.XXXXXX)
mkdir -p "$out"

# 2 file descriptors a session on the loadgen side, 1 on the daemon's, plus slack
max=0
for n in $ns; do [ "$n" -gt "$max" ] && max=$n; done
want=$((max * 2 + 256))
if [ "$(ulimit -n)" != unlimited ] && [ "$(ulimit -n)" -lt "$want" ]; then
	ulimit -n "$want" 2>/dev/null || ulimit -n "$(ulimit -H -n)"
fi
echo "run_load.sh: ulimit -n $(ulimit -n); outputs in $out" >&2

# The defaults of config/visemed.json but for max_sessions; upfront mode
# queues a whole utterance of phonemes and is silent after it.
phonemes=256
idle=30
case "$lg_args" in *upfront*) phonemes=1024; idle=120 ;; esac
cfg=$out/visemed-load.json
cat >"$cfg" <<EOF
{
  "listen": {"address": "127.0.0.1", "port": 0},
  "limits": {
    "max_sessions": $((max + 16)),
    "max_sessions_per_address": $((max + 16)),
    "max_connections_per_address": $((max + 16)),
    "max_phonemes_queued": $phonemes,
    "session_idle_timeout_s": $idle
  }
}
EOF

# busy CPU (all CPUs, % of one core) over 2 s, from /proc/stat
busy2s() {
	a=$(awk '/^cpu /{print $2+$3+$4+$7+$8+$9, $5+$6}' /proc/stat)
	sleep 2
	b=$(awk '/^cpu /{print $2+$3+$4+$7+$8+$9, $5+$6}' /proc/stat)
	echo "$a $b" | awk '{busy=$3-$1; idle=$4-$2; n='"$(nproc)"'; print ((busy+idle) > 0 ? int(100*n*busy/(busy+idle)) : 0)}'
}
wait_quiet() {
	[ "$quiet" != 0 ] || return 0
	t=0
	while :; do
		b=$(busy2s)
		if [ "$b" -lt 10 ] || [ "$t" -ge "$quiet" ]; then
			echo "run_load.sh: machine busy $b % of one core before the run (waited ${t} s)" >&2
			return 0
		fi
		t=$((t + 2))
	done
}

if [ -n "$group_nice" ]; then
	old=$(awk '{print $3}' /proc/self/autogroup)
	echo "$group_nice" >/proc/self/autogroup
	trap 'echo "$old" >/proc/self/autogroup' EXIT
	echo "run_load.sh: $(cat /proc/self/autogroup)" >&2
fi

results=$out/results.txt
: >"$results"
for n in $ns; do
for r in $(seq 1 "$reps"); do
	tag=$n-$r
	wait_quiet
	port=$out/port-$tag
	log=$out/daemon-$tag.log
	rm -f "$port"
	mc=
	if [ "$malloc" = 1 ]; then
		mc=$out/malloc-$tag.counts
		MALLOC_COUNT_FILE=$mc LD_PRELOAD=$shim $rt taskset -c "$dcpu" \
			"$visemed" serve --port 0 --port-file "$port" --config "$cfg" 2>"$log" &
	else
		$rt taskset -c "$dcpu" "$visemed" serve --port 0 --port-file "$port" --config "$cfg" 2>"$log" &
	fi
	dpid=$!
	i=0
	while [ ! -s "$port" ] && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
	[ -s "$port" ] || { echo "run_load.sh: the daemon did not start (see $log)" >&2; kill "$dpid"; exit 1; }
	extra="--pid $dpid --label n$n-r$r"
	[ -n "$mc" ] && extra="$extra --malloc-file $mc --trace $trace"
	perf_pid=
	if [ "$perf_s" != 0 ]; then
		# the window opens after stagger + warm-up: start perf a second into it
		delay=$(echo "$lg_args" | awk '{s=2; w=5; for (i=1;i<=NF;i++) {if ($i=="--stagger") s=$(i+1); if ($i=="--warmup") w=$(i+1)} print s+w+1.6}')
		(sleep "$delay"; exec perf record ${PERF_ARGS:--g} -p "$dpid" -o "$out/perf-$tag.data" -- sleep "$perf_s") \
			>"$out/perf-$tag.log" 2>&1 &
		perf_pid=$!
	fi
	# shellcheck disable=SC2086
	$rt taskset -c "$lcpu" "$loadgen" -n "$n" --port-file "$port" $extra $lg_args \
		>"$out/run-$tag.txt" 2>"$out/loadgen-$tag.log" || true
	[ -n "$perf_pid" ] && wait "$perf_pid" || true
	kill -TERM "$dpid" 2>/dev/null || true
	wait "$dpid" 2>/dev/null || true
	cat "$out/run-$tag.txt"
	grep '^RESULT' "$out/run-$tag.txt" >>"$results" || echo "RESULT label=n$tag n=$n failed=1" >>"$results"
done
done

# The table: one row per run.
awk '
function v(k,   i, a) { for (i = 2; i <= NF; i++) { split($i, a, "="); if (a[1] == k) return a[2] } return "?" }
BEGIN {
	print "| run | N | frames % | seq gaps | interval p50 / p99 / max ms | abs(interval - 16.667) p50 / p99 / max ms | same, wire p99 ms | latency p50 / p99 / max ms | daemon CPU % | client CPU % | other CPU % | KiB / session | ticks_late | frames skipped | frames dropped | tick mean us | allocs / tick |"
	print "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
}
/^RESULT/ {
	pct = v("expected") > 0 ? sprintf("%.2f", 100 * v("frames") / v("expected")) : "?"
	printf "| %s | %s | %s | %s | %s / %s / %s | %s / %s / %s | %s | %s / %s / %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n",
		v("label"), v("n"), pct, v("gaps"), v("int_p50"), v("int_p99"), v("int_max"),
		v("dev_p50"), v("dev_p99"), v("dev_max"), v("wdev_p99"), v("lat_p50"), v("lat_p99"), v("lat_max"),
		v("daemon_cpu"), v("client_cpu"), v("other_cpu"), v("kib_per_session"), v("ticks_late"),
		v("skipped"), v("dropped"), v("tick_mean_us"), v("allocs_per_tick")
}' "$results" | tee "$out/table.md"
