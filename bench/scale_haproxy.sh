#!/bin/sh
# visemed benchmarks — what HAProxy in front costs (issue 16); see
# docs/BENCHMARKS.md, "Through HAProxy".
#
#   bench/scale_haproxy.sh [--build DIR] [--duration S] [--reps R] N...
#
# One daemon (pinned to core 0) and, for each N, alternating R times: the
# load generator (build/bench/loadgen, core 1) straight to the daemon, then
# through HAProxy (core 1 too, examples/scale-out/haproxy.cfg with this one
# daemon as its only server).  Prints each run's RESULT line and, for the
# HAProxy runs, its CPU over the run (utime + stime from /proc, % of one
# core) and per session.  The machine may be shared: run it when it is quiet.
set -eu
build=build
duration=20
reps=1
while [ $# -gt 0 ]; do
	case $1 in
	--build) build=$2; shift 2 ;;
	--duration) duration=$2; shift 2 ;;
	--reps) reps=$2; shift 2 ;;
	*) break ;;
	esac
done
here=$(cd "$(dirname "$0")/.." && pwd)
dir=$(mktemp -d /tmp/visemed-lb-bench.XXXXXX)
printf '{"limits": {"max_sessions": 4000, "max_sessions_per_address": 4000,
  "max_connections_per_address": 4000}}\n' >"$dir/visemed.json"
taskset -c 0 "$build/src/visemed" serve --config "$dir/visemed.json" --port 0 \
	--port-file "$dir/port" 2>"$dir/daemon.log" &
dpid=$!
until [ -s "$dir/port" ]; do sleep 0.05; done
port=$(cat "$dir/port")
lbport=$((port + 1))
{
	grep -v '^    server d[0-9]' "$here/examples/scale-out/haproxy.cfg" | sed 's/maxconn 4000/maxconn 9000/'
	echo "    server d1 127.0.0.1:$port"
} >"$dir/haproxy.cfg"
VISEMED_LB_PORT=$lbport VISEMED_LB_DIR=$dir taskset -c 1 haproxy -db -f "$dir/haproxy.cfg" \
	2>"$dir/haproxy.log" &
hpid=$!
trap 'kill $hpid $dpid 2>/dev/null; wait' EXIT INT TERM
sleep 2
ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
hz=$(getconf CLK_TCK)
for n in "$@"; do
	r=1
	while [ "$r" -le "$reps" ]; do
		taskset -c 1 "$build/bench/loadgen" --port "$port" --pid "$dpid" -n "$n" \
			--duration "$duration" --label "direct-$n" | grep '^RESULT'
		t0=$(ticks $hpid)
		s0=$(date +%s.%N)
		taskset -c 1 "$build/bench/loadgen" --port "$lbport" --pid "$dpid" -n "$n" \
			--duration "$duration" --label "haproxy-$n" | grep '^RESULT'
		t1=$(ticks $hpid)
		s1=$(date +%s.%N)
		awk -v t="$((t1 - t0))" -v hz="$hz" -v a="$s0" -v b="$s1" -v n="$n" 'BEGIN {
			pct = 100 * t / hz / (b - a)
			printf "HAPROXY n=%d cpu_pct=%.1f per_session_pct=%.4f over_s=%.1f\n", n, pct, pct / n, b - a }'
		r=$((r + 1))
	done
done
