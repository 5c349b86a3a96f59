#!/bin/sh
# Compares two builds that differ only in their FFT back end (meson -Dfft=):
# accuracy of the kissfft build against the fftw build, frame by frame, and
# their speed in alternating pairs.  docs/ANALYSER.md ("FFT back ends") has
# the figures.
#
#     meson setup build-fftw -Dfft=fftw && meson setup build-kiss -Dfft=kissfft
#     bench/fft_compare.sh build-fftw build-kiss [accuracy|speed|all]
#
# accuracy: espeak-ng speech (en-us, de, fr and en+f3 at several speeds and
#   pitches, from `visemed say` with its phoneme events), resampled with sox
#   to 8, 16, 22.05, 44.1 and 48 kHz (without dither, whose noise would
#   change the input from run to run), through `visemed analyse` and `visemed
#   render` of both builds.  Per rate and pooled: frames whose voicing
#   differs, max and mean |delta f0| in cents over the frames voiced in
#   both, max |delta intensity| in dB, and over the render frames max
#   |delta weight|.
# speed: PAIRS (default 3) alternating pairs of bench-sessions -n 1 -s 6,
#   -n 1 -s 300, -n 1000 -s 4, and of bench-analyser when it was built
#   (aubio), the order within a pair swapped every other pair so that a
#   drift of the machine's speed favours neither.  Prints each pair and the
#   ratio kissfft / fftw of x real time (above 1: KissFFT faster).
set -u
[ $# -ge 2 ] || { echo "usage: bench/fft_compare.sh FFTW_BUILD KISS_BUILD [accuracy|speed|all]" >&2; exit 2; }
a=$1 b=$2 what=${3:-all}
pairs=${PAIRS:-3}
for d in "$a" "$b"; do
	[ -x "$d/src/visemed" ] || { echo "$d/src/visemed: not built" >&2; exit 2; }
done
work=$(mktemp -d /tmp/visemed-fft.XXXXXX)
trap 'rm -rf "$work"' EXIT

accuracy() {
	n=0
	# voice speed pitch text: several speakers, speeds and pitch ranges
	while IFS='|' read -r voice speed pitch text; do
		n=$((n + 1))
		d=$work/s$n
		"$a/src/visemed" say --tts-voice "$voice" --speed "$speed" --pitch "$pitch" "$text" \
			-o "$d" > /dev/null 2>&1 || { echo "say failed: $voice" >&2; exit 1; }
		for rate in 8000 16000 22050 44100 48000; do
			sox -D -q "$d/speech.wav" -r $rate "$d/in-$rate.wav"
			for side in a b; do
				eval "build=\$$side"
				"$build/src/visemed" analyse "$d/in-$rate.wav" > "$d/analyse-$rate.$side" &&
				"$build/src/visemed" render "$d/in-$rate.wav" "$d/phonemes.jsonl" \
					--alphabet espeak -q > "$d/render-$rate.$side" ||
				{ echo "visemed failed on $d/in-$rate.wav" >&2; exit 1; }
			done
		done
	done <<-EOF
	en-us|175|50|The quick brown fox jumps over the lazy dog, and then it sleeps until noon.
	en-us|130|25|Would you like a cup of tea, or shall we walk along the river instead?
	en-us|230|80|Seven hundred and twenty people were waiting at the station in the rain.
	de|160|40|Der schnelle braune Fuchs springt über den faulen Hund und schläft dann ein.
	de|200|70|Morgen früh fahren wir mit dem Zug nach Hamburg, wenn das Wetter gut ist.
	fr|200|60|Le vif renard brun saute par-dessus le chien paresseux, puis il s'endort.
	fr|140|30|Nous irons au marché demain matin pour acheter du pain et des fromages.
	en+f3|170|70|She sells sea shells by the sea shore, and the shells she sells are real.
	en+f3|250|95|How much wood would a woodchuck chuck if a woodchuck could chuck wood?
	EOF
	echo "accuracy: $b (kissfft) against $a (fftw), $n utterances"
	/usr/bin/python3 - "$work" <<-'EOF'
	import csv, glob, math, os, sys
	work = sys.argv[1]

	def rows(path):
	    with open(path) as f:
	        r = csv.reader(f)
	        head = next(r)
	        return head, [[float(v) for v in row] for row in r]

	rates = [8000, 16000, 22050, 44100, 48000]
	acc = {}
	for rate in rates + ["all"]:
	    acc[rate] = dict(frames=0, vdiff=0, both=0, sum_c=0.0, max_c=0.0, max_i=0.0,
	                     rframes=0, max_w=0.0)
	for d in sorted(glob.glob(os.path.join(work, "s*"))):
	    for rate in rates:
	        _, fa = rows(f"{d}/analyse-{rate}.a")
	        _, fb = rows(f"{d}/analyse-{rate}.b")
	        if len(fa) != len(fb):
	            sys.exit(f"{d} {rate}: {len(fa)} against {len(fb)} frames")
	        ha, ra = rows(f"{d}/render-{rate}.a")
	        hb, rb = rows(f"{d}/render-{rate}.b")
	        if ha != hb or len(ra) != len(rb):
	            sys.exit(f"{d} {rate}: render outputs of different shape")
	        w0 = ha.index("intensity_db") + 1
	        for key in (rate, "all"):
	            s = acc[key]
	            for x, y in zip(fa, fb):
	                s["frames"] += 1
	                if x[2] != y[2]:
	                    s["vdiff"] += 1
	                elif x[2]:
	                    c = abs(1200.0 * math.log2(y[1] / x[1]))
	                    s["both"] += 1
	                    s["sum_c"] += c
	                    s["max_c"] = max(s["max_c"], c)
	                s["max_i"] = max(s["max_i"], abs(x[3] - y[3]))
	            for x, y in zip(ra, rb):
	                s["rframes"] += 1
	                for u, v in zip(x[w0:], y[w0:]):
	                    s["max_w"] = max(s["max_w"], abs(u - v))
	print("rate    frames  voicing differs  voiced in both  max |df0| c  mean |df0| c"
	      "  max |dI| dB  render frames  max |dw|")
	for rate in rates + ["all"]:
	    s = acc[rate]
	    print("%-6s %7d  %7d (%5.3f %%)  %14d  %11.4f  %12.6f  %11.2g  %13d  %8.3g" % (
	        rate, s["frames"], s["vdiff"], 100.0 * s["vdiff"] / s["frames"], s["both"],
	        s["max_c"], s["sum_c"] / max(s["both"], 1), s["max_i"], s["rframes"], s["max_w"]))
	EOF
}

# The figure of one run: x real time per analyser (bench-sessions) or the
# pooled x real time of ours at 16 and 48 kHz (bench-analyser).
sessions() { # build, args
	"$1/bench/bench-sessions" $2 | awk '/x real time/ { x = $5 } /creation:/ { c = $2 }
		END { printf "%s %s\n", x, c }'
}
analyser() { # build
	"$1/bench/bench-analyser" | awk '/ALL/ { printf "%s ", $9 } END { printf "\n" }'
}

pair_runs() { # label, command (sessions ARGS | analyser)
	label=$1
	shift
	echo "speed: $label ($pairs pairs; x real time, fftw then kissfft, ratio kissfft / fftw)"
	: > "$work/ratios"
	i=0
	while [ $i -lt $pairs ]; do
		i=$((i + 1))
		if [ $((i % 2)) = 1 ]; then
			ra=$("$@" "$a")
			rb=$("$@" "$b")
		else
			rb=$("$@" "$b")
			ra=$("$@" "$a")
		fi
		echo "$i $ra | $rb" | awk -v lab="$label" '{
			n = (NF - 2) / 2
			line = sprintf("  pair %d:", $1)
			for (k = 0; k < n; k++) {
				fa = $(2 + k); fb = $(2 + n + 1 + k)
				line = line sprintf("  %s -> %s (%.3f)", fa, fb, fb / fa)
				printf "%d %.3f\n", k, fb / fa >> ratios
			}
			print line }' ratios="$work/ratios"
	done
	# the median ratio of each column
	sort -k1,1n -k2,2n "$work/ratios" | awk '{ r[$1, c[$1]++] = $2 }
		END { line = "  median:"
			for (k = 0; k in c; k++) {
				n = c[k]
				m = n % 2 ? r[k, (n - 1) / 2] : (r[k, n / 2 - 1] + r[k, n / 2]) / 2
				line = line sprintf("  %.3f", m)
			}
			print line }'
}
sess() { sessions "$2" "$1"; }

speed() {
	echo "(bench-sessions columns: x real time per analyser, then creation us per analyser," \
		"whose ratio is kissfft / fftw as well: above 1, KissFFT slower)"
	pair_runs "bench-sessions -n 1 -s 6" sess "-n 1 -s 6"
	pair_runs "bench-sessions -n 1 -s 300" sess "-n 1 -s 300"
	pair_runs "bench-sessions -n 1000 -s 4" sess "-n 1000 -s 4"
	if [ -x "$a/bench/bench-analyser" ] && [ -x "$b/bench/bench-analyser" ]; then
		echo "(bench-analyser columns: ours x real time at 16 kHz, then at 48 kHz)"
		pair_runs "bench-analyser" analyser
	else
		echo "bench-analyser not built (no aubio): skipped"
	fi
}

case $what in
accuracy) accuracy ;;
speed) speed ;;
all) accuracy && speed ;;
*) echo "accuracy, speed or all" >&2; exit 2 ;;
esac
