#!/bin/sh
# tests/capture-env.sh RAW COMMAND [ARG...]
#
# Runs COMMAND with a capture device that needs no sound card: its default
# ALSA input plays RAW (raw signed 16-bit little-endian mono samples at
# 16 kHz) in real time, then silence.  The same environment as
# tests/test_capture.py (docs/OPERATIONS.md, "Capture without a sound card"):
#   - a JACK server of its own, `jackd -d dummy`, without realtime
#     scheduling: the clock;
#   - a private ALSA configuration (ALSA_CONFIG_PATH) whose default PCM is a
#     `type file` PCM reading RAW, on a `type jack` slave that paces it.
# The server stops when COMMAND ends; the exit status is COMMAND's.
#
#   build/src/visemed say "Hello there." -o /tmp/say
#   sox /tmp/say/speech.wav -t raw -r 16000 -e signed -b 16 -c 1 -L /tmp/speech.s16
#   tests/capture-env.sh /tmp/speech.s16 build/src/visemed devices
#   tests/capture-env.sh /tmp/speech.s16 build/src/visemed serve --capture
set -eu

if [ $# -lt 2 ] || [ ! -r "$1" ]; then
	echo "usage: $0 RAW COMMAND [ARG...]  (RAW: s16le mono 16 kHz samples)" >&2
	exit 2
fi
raw=$(realpath "$1")
shift
for p in jackd jack_lsp; do
	command -v "$p" >/dev/null || { echo "capture-env: $p not found (Debian: jackd2)" >&2; exit 1; }
done

name="visemed-env-$$"
dir=$(mktemp -d "${TMPDIR:-/tmp}/visemed-capture-env.XXXXXX")
jpid=
cleanup() {
	if [ -n "$jpid" ]; then
		kill "$jpid" 2>/dev/null || true
		wait "$jpid" 2>/dev/null || true
	fi
	rm -rf "$dir"
	rm -f /dev/shm/jack_sem.*_"$name"_* 2>/dev/null || true
}
trap cleanup EXIT
trap 'exit 143' INT TERM

cat >"$dir/asound.conf" <<EOF
pcm.vmjack {
  type jack
  capture_ports { 0 system:capture_1 }
  playback_ports { 0 system:playback_1 }
}
pcm.vmfile {
  type file
  slave.pcm { type plug slave.pcm "vmjack" }
  file "/dev/null"
  infile "$raw"
  format "raw"
}
pcm.!default {
  type plug
  slave { pcm "vmfile" format S16_LE rate 16000 channels 1 }
}
EOF

ALSA_CONFIG_PATH="$dir/asound.conf"
JACK_DEFAULT_SERVER="$name"
JACK_NO_START_SERVER=1
JACK_NO_AUDIO_RESERVATION=1
export ALSA_CONFIG_PATH JACK_DEFAULT_SERVER JACK_NO_START_SERVER JACK_NO_AUDIO_RESERVATION

jackd -n "$name" -r -d dummy -r 16000 -p 256 -C 1 -P 1 >"$dir/jackd.log" 2>&1 &
jpid=$!
i=0
until jack_lsp 2>/dev/null | grep -q '^system:capture_1$'; do
	i=$((i + 1))
	if [ "$i" -ge 50 ] || ! kill -0 "$jpid" 2>/dev/null; then
		echo "capture-env: jackd did not start:" >&2
		cat "$dir/jackd.log" >&2
		exit 1
	fi
	sleep 0.2
done

rc=0
"$@" || rc=$?
exit "$rc"
