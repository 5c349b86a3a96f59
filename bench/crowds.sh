#!/bin/sh
# visemed benchmarks — crowds (issue 15): the same N streaming sessions over
# one socket each and over M /v1/mux connections, side by side in one run.
#
#   bench/crowds.sh [--out DIR] [--configs "sockets mux1 mux4 mux16 mux16b"]
#                   [run_load.sh options ...] N...
#
# For each N, each configuration in turn (so that the machine's drift falls
# on all of them alike): bench/run_load.sh with that N and
#   sockets   one WebSocket per session (/v1/sessions/load-<i>)
#   muxM      M /v1/mux connections, JSON frames
#   muxMb     M /v1/mux connections, binary frames (?frames=binary)
# Every other option goes to run_load.sh (--quiet 30, --nice -20,
# --duration 15, --malloc --mode upfront, ...).  Each run's outputs are kept
# in OUT/CONFIG/; the last thing printed is one table of every run, the
# configuration in its first column.
set -eu

here=$(dirname "$0")
out=
configs="sockets mux1 mux4 mux16"
pass=
ns=
while [ $# -gt 0 ]; do
	case "$1" in
	--out) out=$2; shift 2 ;;
	--configs) configs=$2; shift 2 ;;
	--malloc|--rt|--binary) pass="$pass $1"; shift ;;
	--*) pass="$pass $1 $2"; shift 2 ;;
	*) ns="$ns $1"; shift ;;
	esac
done
[ -n "$ns" ] || { sed -n '2,/^set -eu/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
[ -n "$out" ] || out=$(mktemp -d /tmp/visemed-crowds.XXXXXX)
mkdir -p "$out"
all=$out/results.txt
: >"$all"
for n in $ns; do
	for c in $configs; do
		case "$c" in
		sockets) opts= ;;
		mux*b) m=${c#mux}; opts="--mux ${m%b} --binary" ;;
		mux*) opts="--mux ${c#mux}" ;;
		*) echo "crowds.sh: unknown configuration $c" >&2; exit 2 ;;
		esac
		# shellcheck disable=SC2086
		"$here/run_load.sh" --out "$out/$c" $pass $opts "$n" >"$out/$c-$n.log" 2>&1 || true
		grep '^RESULT' "$out/$c/results.txt" | tail -n 1 | sed "s/^RESULT /RESULT config=$c /" >>"$all" ||
			echo "RESULT config=$c n=$n failed=1" >>"$all"
		tail -n 1 "$out/$c-$n.log" | sed "s/^/$c: /" >&2
	done
done

awk '
function v(k,   i, a) { for (i = 2; i <= NF; i++) { split($i, a, "="); if (a[1] == k) return a[2] } return "?" }
BEGIN {
	print "| transport | N | frames % | seq gaps | abs(interval - 16.667) p50 / p99 / max ms | wire p99 ms | latency p50 / p99 ms | daemon CPU % | % of a core per session | client CPU % | other CPU % | KiB / session | ticks late | frames skipped | frames dropped | tick mean us | allocs / tick |"
	print "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
}
/^RESULT/ {
	pct = v("expected") > 0 ? sprintf("%.2f", 100 * v("frames") / v("expected")) : "?"
	per = v("n") > 0 && v("daemon_cpu") != "?" ? sprintf("%.3f", v("daemon_cpu") / v("n")) : "?"
	printf "| %s | %s | %s | %s | %s / %s / %s | %s | %s / %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n",
		v("config"), v("n"), pct, v("gaps"), v("dev_p50"), v("dev_p99"), v("dev_max"),
		v("wdev_p99"), v("lat_p50"), v("lat_p99"), v("daemon_cpu"), per, v("client_cpu"),
		v("other_cpu"), v("kib_per_session"), v("ticks_late"), v("skipped"), v("dropped"),
		v("tick_mean_us"), v("allocs_per_tick")
}' "$all" | tee "$out/table.md"
