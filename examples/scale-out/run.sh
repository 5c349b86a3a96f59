#!/bin/sh
# N visemed daemons and HAProxy in front of them, all on loopback.
#
#   examples/scale-out/run.sh [N]            (N: 3 by default)
#
# Clients connect to ws://127.0.0.1:$VISEMED_LB_PORT/v1/sessions/{id}
# (7680 by default).  Daemon i is instance "d$i" on a free port; $DIR (a new
# temporary directory unless given) holds, for each, d$i.json, d$i.port,
# d$i.pid, d$i.log and, once it has exited, d$i.exit (its status); and
# haproxy.cfg, haproxy.sock (admin socket), haproxy.log, and "ready" once
# HAProxy listens.  Drain daemon i: kill -QUIT "$(cat "$DIR/d$i.pid")".
# Stops everything on SIGINT or SIGTERM.
#
# Environment: VISEMED (default: visemed), HAPROXY (default: haproxy),
# VISEMED_LB_PORT (7680), DIR, DRAIN_TIMEOUT_S (30).
set -eu
n=${1:-3}
here=$(cd "$(dirname "$0")" && pwd)
VISEMED=${VISEMED:-visemed}
HAPROXY=${HAPROXY:-haproxy}
VISEMED_LB_PORT=${VISEMED_LB_PORT:-7680}
DIR=${DIR:-$(mktemp -d "${TMPDIR:-/tmp}/visemed-scale-out.XXXXXX")}
VISEMED_LB_DIR=$DIR
export VISEMED_LB_PORT VISEMED_LB_DIR
mkdir -p "$DIR"

lb=""
stop() {
	trap - EXIT INT TERM
	[ -n "$lb" ] && kill "$lb" 2>/dev/null || true
	# the daemons themselves: their subshells then note the status
	for i in $(seq 1 "$n"); do
		[ -f "$DIR/d$i.pid" ] && kill "$(cat "$DIR/d$i.pid")" 2>/dev/null || true
	done
	wait
}
trap stop EXIT
trap 'exit 0' INT TERM

for i in $(seq 1 "$n"); do
	printf '{"instance": "d%s", "drain_timeout_s": %s}\n' "$i" "${DRAIN_TIMEOUT_S:-30}" \
		>"$DIR/d$i.json"
	rm -f "$DIR/d$i.port" "$DIR/d$i.exit"
	# a subshell per daemon keeps its pid and, when it leaves, its status
	(
		"$VISEMED" serve --config "$DIR/d$i.json" --port 0 --port-file "$DIR/d$i.port" \
			2>"$DIR/d$i.log" &
		echo $! >"$DIR/d$i.pid"
		st=0
		wait $! || st=$?
		echo "$st" >"$DIR/d$i.exit"
	) &
done
for i in $(seq 1 "$n"); do
	tries=0
	until [ -s "$DIR/d$i.port" ]; do
		if [ -f "$DIR/d$i.exit" ] || [ $tries -ge 400 ]; then
			echo "run.sh: daemon d$i did not start: $(tail -n 3 "$DIR/d$i.log")" >&2
			exit 1
		fi
		tries=$((tries + 1))
		sleep 0.05
	done
done

# the shipped configuration, its server lines replaced by the daemons'
{
	grep -v '^    server d[0-9]' "$here/haproxy.cfg"
	for i in $(seq 1 "$n"); do
		echo "    server d$i 127.0.0.1:$(cat "$DIR/d$i.port")"
	done
} >"$DIR/haproxy.cfg"
"$HAPROXY" -c -q -f "$DIR/haproxy.cfg"
"$HAPROXY" -db -f "$DIR/haproxy.cfg" 2>"$DIR/haproxy.log" &
lb=$!
tries=0
until [ -S "$DIR/haproxy.sock" ]; do
	if ! kill -0 "$lb" 2>/dev/null || [ $tries -ge 400 ]; then
		echo "run.sh: haproxy did not start: $(tail -n 3 "$DIR/haproxy.log")" >&2
		exit 1
	fi
	tries=$((tries + 1))
	sleep 0.05
done
touch "$DIR/ready"
echo "run.sh: $n daemons behind ws://127.0.0.1:$VISEMED_LB_PORT/v1/sessions/{id}; state in $DIR"
wait "$lb"
