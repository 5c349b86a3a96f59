#!/bin/sh
# The test corpus of bench/recognition.py (issue 10: phone recognition and
# forced alignment), written to OUT_DIR:
#
#     bench/recognition_corpus.sh OUT_DIR [BUILD_DIR]
#
# BUILD_DIR defaults to build/ beside this script's directory; its
# src/visemed speaks the utterances (`visemed say`).
#
# Synthetic speech, with phoneme truth: 13 game/NPC lines written to be full
# of bilabials (p b m), labiodentals (f v), sibilants (s z sh) and rounded
# vowels (oo, oh, w), spoken by espeak-ng through `visemed say` with five
# voices (en-us, en = British, en+f3, en+m3, en-us+f2), speeds of 130-280
# words per minute and pitches of 20-85, each 4-15 s long.  For each one,
# in OUT_DIR/uNN/:
#
#     speech.wav        espeak-ng's own 22.05 kHz output     condition orig
#     phonemes.jsonl    its phoneme events (espeak alphabet): the truth
#     frames.csv        what visemed render makes of the two
#     speech-8000.wav   resampled by sox, without dither     condition 8k
#     speech-48000.wav  the same at 48 kHz                   condition 48k
#     speech-noise20.wav  white noise mixed in at 20 dB SNR  condition noise20
#
# The noise: sox's white noise (repeatable: sox -R seeds it), scaled so that
# its RMS is the speech's RMS over the whole file (pauses included) minus
# 20 dB, mixed in at unit gain.  The same phonemes.jsonl is the truth of
# all four conditions: resampling and noise do not move the phonemes.
#
# Recorded speech, without phoneme truth: Debian's speaker-test prompts
# (alsa-utils, /usr/share/sounds/alsa/*.wav, a human voice at 48 kHz),
# copied to OUT_DIR/recorded/; their text is their file name ("Front
# Center").  Noise.wav is not speech and is left out.
#
# OUT_DIR/corpus.tsv lists every item, one a line after a header:
#
#     id  condition  wav  truth  voice  speed  pitch  rate  text
#
# wav and truth are relative to OUT_DIR; truth, voice, speed and pitch are
# '-' where they do not apply (recorded speech).  rate is the WAV's sample
# rate in Hz.  Running the script twice gives the same files.
set -eu
[ $# -ge 1 ] || { echo "usage: bench/recognition_corpus.sh OUT_DIR [BUILD_DIR]" >&2; exit 2; }
out=$1
here=$(cd "$(dirname "$0")" && pwd)
build=${2:-$here/../build}
visemed=$build/src/visemed
[ -x "$visemed" ] || { echo "$visemed: not built" >&2; exit 2; }
command -v sox > /dev/null || { echo "sox is not installed (apt-get install sox)" >&2; exit 2; }

mkdir -p "$out"
tsv=$out/corpus.tsv
printf 'id\tcondition\twav\ttruth\tvoice\tspeed\tpitch\trate\ttext\n' > "$tsv"

# RMS amplitude of a WAV (full scale 1), as sox's stat prints it.
rms() {
	sox "$1" -n stat 2>&1 | awk '/^RMS +amplitude/ { print $3 }'
}

# One corpus.tsv line: id condition wav truth voice speed pitch text
item() {
	rate=$(soxi -r "$out/$3")
	printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$4" "$5" "$6" "$7" "$rate" "$8" >> "$tsv"
}

n=0
# voice|speed|pitch|text
while IFS='|' read -r voice speed pitch text; do
	n=$((n + 1))
	id=$(printf 'u%02d' "$n")
	d=$out/$id
	mkdir -p "$d"
	"$visemed" say --tts-voice "$voice" --speed "$speed" --pitch "$pitch" "$text" -o "$d" > /dev/null ||
		{ echo "$id: visemed say failed ($voice, $speed wpm, pitch $pitch)" >&2; exit 1; }
	dur=$(soxi -D "$d/speech.wav")
	if awk -v d="$dur" 'BEGIN { exit !(d < 4 || d > 15) }'; then
		echo "$id: warning: $dur s, outside 4-15 s" >&2
	fi

	sox -D -q "$d/speech.wav" -r 8000 "$d/speech-8000.wav"
	sox -D -q "$d/speech.wav" -r 48000 "$d/speech-48000.wav"

	# 20 dB SNR: noise RMS = speech RMS / 10.
	sox -R -q -n -r "$(soxi -r "$d/speech.wav")" -b 16 -c 1 "$d/noise.wav" synth "$dur" whitenoise
	gain=$(awk -v s="$(rms "$d/speech.wav")" -v n="$(rms "$d/noise.wav")" 'BEGIN { print s / 10 / n }')
	sox -R -D -q -m -v 1 "$d/speech.wav" -v "$gain" "$d/noise.wav" "$d/speech-noise20.wav"
	rm -f "$d/noise.wav"

	for cond in orig:speech.wav 8k:speech-8000.wav 48k:speech-48000.wav noise20:speech-noise20.wav; do
		item "$id-${cond%%:*}" "${cond%%:*}" "$id/${cond#*:}" "$id/phonemes.jsonl" \
			"$voice" "$speed" "$pitch" "$text"
	done
	printf '%s: %s, %s wpm, pitch %s: %.2f s, %s phonemes\n' "$id" "$voice" "$speed" "$pitch" \
		"$dur" "$(wc -l < "$d/phonemes.jsonl")"
done <<'EOF'
en-us|175|50|By my beard, the bandits broke the bridge by the mill, so bring me more planks, a big hammer and a bucket of pitch before the moon is up.
en|150|35|Five fine silver fish for a fair price, friend. Fresh from the river this very morning, and not a single one of them is spoiled.
en+f3|200|70|She says the sorceress sells shimmering shells and seven strange stones, but nobody has seen her shop since the storm last season.
en+m3|130|25|Move slowly through the woods, and you will soon find a pool of blue water, where the old owl watches over the ruined tower.
en-us+f2|240|80|Pick up the map, pay the boatman, and meet me by the pub when the bell booms at midnight. Bring the purple amulet, or we perish.
en-us|280|60|Vile wolves have been prowling the valley for weeks. If you find their den, burn it, and the village will pay you well for your bravery.
en|220|45|Shush! The guards of the palace change shifts at sunset. Slip past the fountain, push the marble panel and follow the passage beneath.
en+f3|160|85|Who goes there? Show yourself, stranger, or I shall summon the whole watch. Oh, it is you. Forgive me, my lord, the fog fools my old eyes.
en+m3|260|20|Buy a potion, brave one? Mushroom brew for the mind, bitter moss for the bones, and a bubbling vial of fire for your foes. Pick two for a bargain.
en-us+f2|140|65|Few people remember the famous voyage of the Blue Moon, when thirty sailors vanished beyond the misty shoals of the southern sea.
en-us|190|30|The blacksmith promised me a sword of polished steel, but all he gave me was a bent spoon, a broken shovel and a pile of muddy boots.
en|250|75|Whisper softly, the beast is sleeping. One false move and those sharp teeth will be snapping at our shoulders before we reach the cave mouth.
en+m3|170|55|Welcome to Moonbrook, weary wanderer. Sit by the warm fire, share some soup with us, and tell us what news you bring from the frozen north.
EOF

# One long recording, condition long: the first eight lines one after the
# other (their voices, speeds and pitches) with 0.8 s of silence after
# each, some 62 s; the truth is their phonemes moved to their place, the
# text theirs joined.  What an actor's whole take gives the aligner at once.
mkdir -p "$out/long"
pause=$out/long/pause.wav
sox -n -r 22050 -b 16 -c 1 "$pause" trim 0 0.8
set --
at=0
: > "$out/long/phonemes.jsonl"
text=
for k in 1 2 3 4 5 6 7 8; do
	d=$out/u0$k
	set -- "$@" "$d/speech.wav" "$pause"
	awk -v at="$at" '{
		match($0, /"start": [-0-9.e]+/); s = substr($0, RSTART + 9, RLENGTH - 9) + at
		match($0, /"end": [-0-9.e]+/); e = substr($0, RSTART + 7, RLENGTH - 7) + at
		match($0, /"p": "[^"]*"/); p = substr($0, RSTART, RLENGTH)
		printf "{%s, \"start\": %.6f, \"end\": %.6f}\n", p, s, e
	}' "$d/phonemes.jsonl" >> "$out/long/phonemes.jsonl"
	at=$(awk -v a="$at" -v d="$(soxi -D "$d/speech.wav")" 'BEGIN { printf "%.6f", a + d + 0.8 }')
	text="$text${text:+ }$(grep "^u0$k-orig	" "$tsv" | cut -f9)"
done
sox "$@" "$out/long/speech.wav"
rm -f "$pause"
item long long long/speech.wav long/phonemes.jsonl mixed - - "$text"
# The same take with a transcript that holds a line more than the take
# does: the tenth line, in the middle (after the fourth) and at the end
# (the whole-file search finds no path through either).
t4=
for k in 1 2 3 4; do t4="$t4${t4:+ }$(grep "^u0$k-orig	" "$tsv" | cut -f9)"; done
t10=$(grep "^u10-orig	" "$tsv" | cut -f9)
item long-extra-mid long-extra long/speech.wav long/phonemes.jsonl mixed - - \
	"$t4 $t10${text#"$t4"}"
item long-extra-end long-extra long/speech.wav long/phonemes.jsonl mixed - - "$text $t10"
# And with a transcript that lacks the take's fifth line.
t5=$(grep "^u05-orig	" "$tsv" | cut -f9)
item long-missing long-missing long/speech.wav long/phonemes.jsonl mixed - - \
	"$t4${text#"$t4 $t5"}"
printf 'long: %.2f s, %s phonemes\n' "$(soxi -D "$out/long/speech.wav")" \
	"$(wc -l < "$out/long/phonemes.jsonl")"

# Recorded speech: Front_Center.wav says "Front Center".
alsa=/usr/share/sounds/alsa
if [ -r "$alsa/Front_Center.wav" ]; then
	mkdir -p "$out/recorded"
	for f in "$alsa"/*.wav; do
		name=$(basename "$f" .wav)
		[ "$name" = Noise ] && continue
		cp "$f" "$out/recorded/$name.wav"
		item "rec-$name" recorded "recorded/$name.wav" - - - - "$(echo "$name" | tr _ ' ')"
	done
	echo "recorded: $(ls "$out/recorded" | wc -l) prompts from $alsa"
else
	echo "warning: $alsa/Front_Center.wav missing (apt-get install alsa-utils): no recorded speech" >&2
fi
echo "$(($(wc -l < "$tsv") - 1)) items: $tsv"
