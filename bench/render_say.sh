#!/bin/sh
# bench-render on real TTS speech: a ~60 s clip spoken by espeak-ng through
# `visemed say` (speech.wav at 22.05 kHz, phonemes.jsonl in the espeak
# alphabet), at its own rate and resampled by sox to 16 kHz.
#
#   bench/render_say.sh [BUILD_DIR [CLIP_DIR [bench-render options...]]]
#
# BUILD_DIR defaults to build/ beside this script's directory, CLIP_DIR to
# /tmp/visemed-say60 (kept, so that the clip can be looked at or reused).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../build}
dir=${2:-/tmp/visemed-say60}
[ $# -gt 0 ] && shift
[ $# -gt 0 ] && shift

text="It was a bright cold morning in early spring, and the market square was \
already full of people. Farmers had driven in from the villages before dawn \
with carts of potatoes, cabbages, onions and apples that had kept through the \
winter in cellars and barns. A baker was selling warm bread from a long wooden \
table, and the smell of it drifted across to the fish stalls, where two \
brothers shouted the prices of herring and cod to anyone who would listen. \
Children ran between the stalls, chasing a small brown dog that had stolen a \
sausage. Near the fountain an old man played the violin, slowly and rather \
badly, while his wife collected coins in a hat. Nobody seemed to mind. The \
church clock struck nine, then ten, and the crowd grew thicker. By noon the \
sun had warmed the stones, the carts were nearly empty, and the traders began \
to count their money and talk about the weather, the price of grain, and the \
wedding that was to be held on Saturday at the mill by the river. Then, one \
by one, they packed up their tables and went home. In the evening it began to \
rain, softly at first and then harder."

mkdir -p "$dir"
"$build/src/visemed" say "$text" -o "$dir" >/dev/null
sox -q "$dir/speech.wav" -r 16000 -b 16 "$dir/speech_16000.wav"
printf 'clip: %s (%s samples at %s Hz), %s phonemes\n\n' "$dir/speech.wav" \
    "$(soxi -s "$dir/speech.wav")" "$(soxi -r "$dir/speech.wav")" \
    "$(wc -l < "$dir/phonemes.jsonl")"

"$build/bench/bench-render" -a espeak "$@" "$dir/speech.wav" "$dir/phonemes.jsonl"
echo
"$build/bench/bench-render" -a espeak "$@" "$dir/speech_16000.wav" "$dir/phonemes.jsonl"
