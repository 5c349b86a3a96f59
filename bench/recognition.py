#!/usr/bin/python3
"""How well visemed animates speech that comes without phonemes (issue 10).

`visemed render AUDIO.wav` (no PHONEMES) renders frames from phonemes
recognised in the audio; `visemed render AUDIO.wav --text "TRANSCRIPT"` from
a forced alignment of the transcript.  This tool compares their frames with
the frames of the true phonemes, on the corpus that
bench/recognition_corpus.sh makes:

    bench/recognition_corpus.sh /tmp/recog
    /usr/bin/python3 bench/recognition.py --corpus /tmp/recog \
        [--visemed build/src/visemed] [--mode recognise|align|both] \
        [--json [FILE]] [--keep DIR] [--only SUBSTRING] [--repeat N] \
        [--truth-lookahead MS] [--test-lookahead MS]

For each item of corpus.tsv it renders the truth frames

    visemed render WAV TRUTH.jsonl --alphabet espeak

(espeak-ng's own phoneme events, spoken by `visemed say`) and the test frames

    visemed render WAV                  (--mode recognise)
    visemed render WAV --text TEXT      (--mode align)

A test command that fails is reported on its item's line, and the item is
left out of the totals; the other items go on.

The truth is rendered with render's default lookahead (120 ms), the ideal
output of a source with timed phonemes; a recognising render may choose its
own (250 ms in the work under way).  That alone moves about 1 % of the frames
to another class (0.986-0.990 on three utterances of this corpus: more audio
is visible when a phoneme's weight is measured), so the ceiling of the class
figure is a little below 1.0.  --truth-lookahead MS renders the truth with
the test's lookahead instead, to take that out.

The figures (issue 10's definitions; where they left a choice, the choice
made here is said):

class   The share of 60 Hz frames whose dominant viseme falls in the same
        coarse class in the truth and in the test frames.  Classes, by the
        viseme names of the CSV header:
            rest         sil
            open vowel   AHH EHH
            front vowel  IEE
            rounded      OHH UUU W
            bilabial     MBP
            labiodental  FV
            sibilant     SZ SHCH
            other        every other viseme (TH TD GK L R, and any name
                         that a future model adds)
        The dominant viseme of a frame is the one with the largest weight,
        the rest viseme sil included (sil is 1 when the mouth is at rest and
        is what is left over, the product of 1 - w over the others); on a
        tie the first in CSV order.  A frame whose every other weight is
        below 0.1 counts as rest whatever sil says: a mouth opened by less
        than a tenth is at rest to the eye (with the model's rule for sil
        it changes nothing in practice: 0 of the 65781 truth frames of this
        corpus; it matters only for a model whose rest weight is not
        the product rule).  Frames are paired by
        index (both renders of the same WAV at the same fps give frame k at
        k / fps); if the counts differ, the shorter decides and the item
        says so.

p/b/m   Lips that close for p, b and m: for each p, b or m of the truth
        phonemes (espeak-ng's symbols p, b and m, and its variants p- ph m-
        that visemed decodes to the same phones), whether some test frame
        whose time lies within 40 ms of the phoneme's interval, in
        [start - 0.04, end + 0.04], has MBP dominant (as above) with a
        weight of at least 0.3.  The figure is the share of such phonemes.
        The same test on the truth frames is printed as the reference: a
        bilabial that the model itself does not show cannot be asked of the
        recogniser either (on this corpus the truth shows all of them).

bound   Median boundary error, --mode align only, when `visemed align WAV
        --text TEXT` exists (it prints JSON lines {"p", "start", "end"} in
        ARPAbet; until it exists the figure is skipped).  The boundaries of
        a phoneme sequence are where one segment gives way to the next over
        the whole file: gaps between phonemes and the stretches before the
        first and after the last are pauses, adjacent pauses (espeak-ng's
        "_:" followed by "_", an aligner's "sil" and "sp") merge into one,
        and the boundaries are the starts of every segment but the first.
        Matching goes through the truth boundaries in order of time; each
        takes the nearest aligned boundary within 100 ms that comes after
        the one the previous truth boundary took (one to one, in order).
        The figure is the median |error| in ms over the matched boundaries;
        the share of truth boundaries matched is printed beside it.  In the
        totals the median is over all matched boundaries of the items.

cost    The CPU time (user + system, resource.getrusage of the child) of the
        test render over the audio's duration, x real time, minus the same
        for the render with the truth phonemes, so that the recogniser's or
        the aligner's own cost shows.  Items without truth subtract a render
        with one pause over the whole file (the pipeline without phonemes).
        Each render runs --repeat N times (default 3) and the least CPU
        time counts: a render of the truth costs about 0.007 x real time
        here and a stray disturbance can add 0.02 x to one run.  The totals
        are sum(CPU) / sum(duration).

open|v  Recorded-voice check 1: of the voiced frames (f0_hz > 0 in the CSV),
        the share where the mouth is open (sil < 0.5).
rest|q  Recorded-voice check 2: of the quiet frames, the share where the
        mouth rests (sil > 0.9).  Quiet: intensity_db below 40 dB (51 dB
        under a full-scale sine, well below speech, which the model expects
        at 58-78 dB).  A file with under 1 % of its frames below 40 dB has
        a noise floor above it (the noise20 items): its quiet frames are
        its quietest 10 % instead (intensity at or below its 10th
        percentile).  Not the quietest 10 % everywhere: in clean speech
        that takes in closures and fricatives, where the mouth moves.
        These two are the only figures for recorded speech (no truth);
        they are computed for every item, and the truth frames' own values
        are printed as the reference for the synthetic ones.  The truth
        does not reach 1.0 for rest|q: co-articulation starts a viseme up to
        120 ms before its sound and ends it up to 120 ms after, so the
        mouth never comes to rest in a pause shorter than about 0.25 s.

Totals are frame-weighted: sums of frames (class), of phonemes (p/b/m), of
CPU time and duration (cost) over the items, not means of the items'
figures.  They are printed per condition of corpus.tsv (orig, 8k, 48k,
noise20, recorded) and for all synthetic items, which the targets apply to:

    recognise: class >= 0.60, p/b/m >= 60 %, cost <= 0.05 x real time
    align:     class >= 0.75, p/b/m >= 95 %, bound <= 20 ms, cost <= 0.05 x

--json prints the figures as one JSON object too, as the last line of the
output, or writes it to FILE.  The exit status is 0 when the tool ran (even
if every test command failed or a target was missed), 2 on bad arguments or
a corpus it cannot read.

Testing the tool itself (hidden option --self-check MODE): the test frames
are rendered from a transformation of the truth phonemes instead of running
the recogniser or the aligner (and the aligned boundaries are those of the
same phonemes):
    truth      the truth itself: class 1.0, p/b/m 100 %, bound 0 ms, cost ~0;
    shift:MS   every phoneme MS milliseconds later;
    vowel:SYM  every phoneme but the pauses replaced by SYM (espeak alphabet,
               e.g. vowel:a, the open vowel AHH);
    rest       one pause over the whole file (a mouth that never moves).
Items without truth are always rendered as in "rest".
"""
import argparse
import csv
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import wave

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_VISEMED = os.path.join(HERE, "..", "build", "src", "visemed")

REST = "sil"
COARSE_CLASS = {
    "sil": "rest",
    "AHH": "open vowel", "EHH": "open vowel",
    "IEE": "front vowel",
    "OHH": "rounded", "UUU": "rounded", "W": "rounded",
    "MBP": "bilabial",
    "FV": "labiodental",
    "SZ": "sibilant", "SHCH": "sibilant",
}
OTHER_CLASS = "other"
REST_BELOW = 0.1          # every non-rest weight below this: the frame is rest

BILABIALS = {"p", "b", "m", "p-", "ph", "m-"}   # espeak-ng mnemonics
LIPS_WINDOW_S = 0.040
LIPS_MIN_WEIGHT = 0.3

BOUNDARY_WINDOW_S = 0.100
GAP_S = 0.001             # a gap between phonemes shorter than this is none
# Pause labels of espeak-ng (anything starting with "_") and of aligners.
PAUSE_LABELS = {"", "sil", "sp", "spn", "pau", "pause", "silence", "#", "##",
                "<p:>", "<sil>", "<s>", "</s>", "h#", "||"}

OPEN_BELOW_SIL = 0.5      # mouth open: sil < 0.5
REST_ABOVE_SIL = 0.9      # mouth at rest: sil > 0.9
QUIET_DB = 40.0
QUIET_MIN_SHARE = 0.01   # fewer frames below QUIET_DB: use the percentile
QUIET_PERCENTILE = 10

TARGETS = {
    "recognise": {"class": 0.60, "lips": 0.60, "bound_ms": None, "cost_x": 0.05},
    "align": {"class": 0.75, "lips": 0.95, "bound_ms": 20.0, "cost_x": 0.05},
}
SYNTHETIC = "synthetic"


# --------------------------------------------------------------------------
# Input: corpus.tsv, phoneme files, frame CSVs, WAVs
# --------------------------------------------------------------------------

def read_corpus(corpus_dir):
    """corpus.tsv as a list of dicts, wav and truth made absolute."""
    path = os.path.join(corpus_dir, "corpus.tsv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t", quoting=csv.QUOTE_NONE))
    for row in rows:
        row["wav"] = os.path.join(corpus_dir, row["wav"])
        if row["truth"] != "-":
            row["truth"] = os.path.join(corpus_dir, row["truth"])
    return rows


def read_phonemes(path):
    """JSON lines {"p", "start", "end"} as a list of (symbol, start, end)."""
    out = []
    with open(path) as f:
        for line in f:
            if line.strip():
                d = json.loads(line)
                out.append((d["p"], float(d["start"]), float(d["end"])))
    return out


def write_phonemes(path, phonemes):
    with open(path, "w") as f:
        for p, start, end in phonemes:
            f.write(json.dumps({"p": p, "start": round(start, 6), "end": round(end, 6)}) + "\n")


def wav_duration(path):
    with wave.open(path, "rb") as w:
        return w.getnframes() / w.getframerate()


class Frames:
    """A frames CSV of visemed render: time_s, f0_hz, intensity_db, weights."""

    def __init__(self, path):
        with open(path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader)
            rows = [[float(v) for v in row] for row in reader if row]
        if header[:3] != ["time_s", "f0_hz", "intensity_db"] or REST not in header:
            raise ValueError(f"{path}: not a frames CSV (header {','.join(header[:5])}...)")
        self.visemes = header[3:]
        self.time = [r[0] for r in rows]
        self.f0 = [r[1] for r in rows]
        self.db = [r[2] for r in rows]
        self.weights = [r[3:] for r in rows]
        self.rest = self.visemes.index(REST)
        self.classes = [COARSE_CLASS.get(v, OTHER_CLASS) for v in self.visemes]

    def __len__(self):
        return len(self.time)

    def dominant(self, k):
        """Index of the dominant viseme of frame k (see the docstring)."""
        w = self.weights[k]
        if all(x < REST_BELOW for i, x in enumerate(w) if i != self.rest):
            return self.rest
        return max(range(len(w)), key=lambda i: (w[i], -i))

    def dominant_class(self, k):
        return self.classes[self.dominant(k)]

    def sil(self, k):
        return self.weights[k][self.rest]


# --------------------------------------------------------------------------
# The figures
# --------------------------------------------------------------------------

def class_agreement(truth, test):
    """(frames in the same coarse class, frames compared)."""
    n = min(len(truth), len(test))
    same = sum(truth.dominant_class(k) == test.dominant_class(k) for k in range(n))
    return same, n


def lips_closed(phonemes, frames):
    """(p/b/m with MBP dominant at >= 0.3 within 40 ms, p/b/m in the truth)."""
    if "MBP" not in frames.visemes:
        return 0, 0
    mbp = frames.visemes.index("MBP")
    hits = total = 0
    for symbol, start, end in phonemes:
        if strip_stress(symbol) not in BILABIALS:
            continue
        total += 1
        lo, hi = start - LIPS_WINDOW_S, end + LIPS_WINDOW_S
        hits += any(lo <= t <= hi and frames.dominant(k) == mbp
                    and frames.weights[k][mbp] >= LIPS_MIN_WEIGHT
                    for k, t in enumerate(frames.time))
    return hits, total


def strip_stress(symbol):
    return "".join(c for c in symbol if c not in "',%=!")


def is_pause(symbol):
    s = strip_stress(symbol).strip()
    return s.startswith("_") or s.lower() in PAUSE_LABELS


def boundaries(phonemes, duration):
    """Segment boundaries over [0, duration], pauses merged (docstring)."""
    segments = []          # [is_pause, start, end]

    def add(pause, start, end):
        if end - start <= 0:
            return
        if segments and pause and segments[-1][0]:
            segments[-1][2] = max(segments[-1][2], end)
        else:
            segments.append([pause, start, end])

    t = 0.0
    for symbol, start, end in sorted(phonemes, key=lambda p: p[1]):
        if start - t > GAP_S:
            add(True, t, start)
        add(is_pause(symbol), max(start, t), end)
        t = max(t, end)
    if duration - t > GAP_S:
        add(True, t, duration)
    return [s[1] for s in segments[1:]]


def match_boundaries(truth, test):
    """|error| in seconds of each truth boundary that found a partner."""
    errors = []
    j = 0
    for b in truth:
        while j < len(test) and test[j] < b - BOUNDARY_WINDOW_S:
            j += 1
        best = None
        k = j
        while k < len(test) and test[k] <= b + BOUNDARY_WINDOW_S:
            if best is None or abs(test[k] - b) < abs(test[best] - b):
                best = k
            k += 1
        if best is not None:
            errors.append(abs(test[best] - b))
            j = best + 1
    return errors


def percentile(values, q):
    """Nearest-rank percentile (q in 0..100) of a non-empty list."""
    s = sorted(values)
    return s[max(0, math.ceil(q / 100 * len(s)) - 1)]


def median(values):
    s = sorted(values)
    n = len(s)
    return (s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2) if n else None


def recorded_checks(frames):
    """(voiced frames open, voiced frames, quiet frames at rest, quiet frames)."""
    n = len(frames)
    if n == 0:
        return 0, 0, 0, 0
    voiced = [k for k in range(n) if frames.f0[k] > 0]
    quiet = [k for k in range(n) if frames.db[k] < QUIET_DB]
    if len(quiet) < QUIET_MIN_SHARE * n:
        floor = percentile(frames.db, QUIET_PERCENTILE)
        quiet = [k for k in range(n) if frames.db[k] <= floor]
    return (sum(frames.sil(k) < OPEN_BELOW_SIL for k in voiced), len(voiced),
            sum(frames.sil(k) > REST_ABOVE_SIL for k in quiet), len(quiet))


# --------------------------------------------------------------------------
# Running visemed
# --------------------------------------------------------------------------

def run(cmd, repeat=1, capture=False):
    """Runs cmd `repeat` times: (returncode, stdout, stderr, least CPU s)."""
    best = None
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        p = subprocess.run(cmd, stdout=subprocess.PIPE if capture else subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = cpu if best is None else min(best, cpu)
        if p.returncode != 0:
            break
    return p.returncode, p.stdout or "", p.stderr, best


def first_line(text):
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[0] if lines else "(no message)"


def self_check_phonemes(mode, truth, duration):
    """The test phonemes of --self-check MODE (see the docstring)."""
    rest = [("_", 0.0, duration)]
    if truth is None or mode == "rest":
        return rest
    if mode == "truth":
        return truth
    kind, _, arg = mode.partition(":")
    if kind == "shift":
        d = float(arg) / 1e3
        return [(p, s + d, e + d) for p, s, e in truth]
    if kind == "vowel":
        return [(p if is_pause(p) else (arg or "a"), s, e) for p, s, e in truth]
    raise ValueError(f"--self-check: unknown mode '{mode}'")


class Bench:
    def __init__(self, args, work):
        self.visemed = args.visemed
        self.repeat = args.repeat
        self.self_check = args.self_check
        self.work = work
        self.align_note = None       # why there is no boundary figure
        self.aligner = False
        self.truth_options = []
        if args.truth_lookahead is not None:
            self.truth_options = ["--lookahead", str(args.truth_lookahead)]
        self.test_options = []
        if args.test_lookahead is not None:
            self.test_options = ["--lookahead", str(args.test_lookahead)]
        self.recogniser = ["--recogniser", args.recogniser] if args.recogniser else []

    def render(self, out, wav, *rest):
        cmd = [self.visemed, "render", wav, *rest, "-q", "-o", out]
        return run(cmd, self.repeat)

    def check_aligner(self):
        if self.self_check:
            self.aligner = True
            return
        rc, _, err, _ = run([self.visemed, "align", "--help"], capture=True)
        self.aligner = rc == 0
        if not self.aligner:
            self.align_note = f"no boundary figure: `visemed align` is not there yet ({first_line(err)})"

    def aligned_phonemes(self, wav, text):
        """ARPAbet phonemes from `visemed align`, or (None, reason)."""
        rc, out, err, _ = run([self.visemed, "align", wav, "--text", text], capture=True)
        if rc != 0:
            return None, f"align failed: {first_line(err)}"
        try:
            return [(d["p"], float(d["start"]), float(d["end"]))
                    for d in map(json.loads, filter(str.strip, out.splitlines()))], None
        except (ValueError, KeyError, TypeError) as e:
            return None, f"align printed no JSON lines of phonemes ({e})"

    def item(self, it, mode):
        """Renders and measures one item in one mode: a dict of figures."""
        name = it["id"]
        wav = it["wav"]
        duration = wav_duration(wav)
        r = {"id": name, "condition": it["condition"], "rate": int(it["rate"]),
             "duration_s": duration, "notes": []}
        truth = read_phonemes(it["truth"]) if it["truth"] != "-" else None

        # The reference: the truth's frames, or for recorded speech a render
        # with one pause (no frames to compare, only the cost to subtract).
        ref_csv = os.path.join(self.work, f"{name}.truth.csv")
        ref_phonemes = it["truth"]
        if truth is None:
            ref_phonemes = os.path.join(self.work, f"{name}.rest.jsonl")
            write_phonemes(ref_phonemes, [("_", 0.0, duration)])
        rc, _, err, ref_cpu = self.render(ref_csv, wav, ref_phonemes, "--alphabet", "espeak",
                                          *self.truth_options)
        if rc != 0:
            r["error"] = f"truth render failed: {first_line(err)}"
            return r

        # The test frames.
        test_csv = os.path.join(self.work, f"{name}.{mode}.csv")
        aligned = None
        if self.self_check:
            test = self_check_phonemes(self.self_check, truth, duration)
            test_jsonl = os.path.join(self.work, f"{name}.selfcheck.jsonl")
            write_phonemes(test_jsonl, test)
            rc, _, err, test_cpu = self.render(test_csv, wav, test_jsonl, "--alphabet", "espeak")
            aligned = test
        elif mode == "recognise":
            rc, _, err, test_cpu = self.render(test_csv, wav, *self.test_options,
                                               *self.recogniser)
        else:
            rc, _, err, test_cpu = self.render(test_csv, wav, "--text", it["text"],
                                               *self.test_options)
        if rc != 0:
            r["error"] = f"{mode} render failed: {first_line(err)}"
            return r

        try:
            ref, frames = Frames(ref_csv), Frames(test_csv)
        except (OSError, ValueError, IndexError, StopIteration) as e:
            r["error"] = f"{mode} render wrote no frames CSV: {e}"
            return r
        if len(ref) != len(frames):
            r["notes"].append(f"frames: truth {len(ref)}, test {len(frames)}")
        r["frames"] = len(frames)
        r["cpu_s"], r["ref_cpu_s"] = test_cpu, ref_cpu
        r["cost_x"] = (test_cpu - ref_cpu) / duration
        r["open_voiced"], r["voiced"], r["rest_quiet"], r["quiet"] = recorded_checks(frames)

        if truth is not None:
            r["class_same"], r["class_frames"] = class_agreement(ref, frames)
            r["lips_hit"], r["lips"] = lips_closed(truth, frames)
            r["truth_lips_hit"], _ = lips_closed(truth, ref)
            (r["truth_open_voiced"], r["truth_voiced"],
             r["truth_rest_quiet"], r["truth_quiet"]) = recorded_checks(ref)

        if mode == "align" and truth is not None and self.aligner:
            if aligned is None:
                aligned, why = self.aligned_phonemes(wav, it["text"])
                if why:
                    r["notes"].append(why)
            if aligned is not None:
                tb = boundaries(truth, duration)
                errors = match_boundaries(tb, boundaries(aligned, duration))
                r["bound_errors_ms"] = [e * 1e3 for e in errors]
                r["bound_truth"] = len(tb)
        return r


# --------------------------------------------------------------------------
# Totals and the report
# --------------------------------------------------------------------------

def share(a, b):
    return a / b if b else None


def totals(items):
    """Frame-weighted totals over the items that ran."""
    ok = [r for r in items if "error" not in r]
    s = lambda key: sum(r.get(key, 0) for r in ok)
    errors = [e for r in ok for e in r.get("bound_errors_ms", [])]
    duration = s("duration_s")
    t = {
        "items": len(items), "failed": len(items) - len(ok),
        "frames": s("frames"), "duration_s": duration,
        "class": share(s("class_same"), s("class_frames")),
        "lips": share(s("lips_hit"), s("lips")), "lips_n": s("lips"),
        "truth_lips": share(s("truth_lips_hit"), s("lips")),
        "bound_ms": median(errors),
        "bound_matched": share(len(errors), s("bound_truth")) if s("bound_truth") else None,
        "cost_x": share(s("cpu_s") - s("ref_cpu_s"), duration),
        "open_voiced": share(s("open_voiced"), s("voiced")),
        "rest_quiet": share(s("rest_quiet"), s("quiet")),
        "truth_open_voiced": share(s("truth_open_voiced"), s("truth_voiced")),
        "truth_rest_quiet": share(s("truth_rest_quiet"), s("truth_quiet")),
    }
    return t


# The figures with targets: name in the report, format, whether the target
# is a ceiling (at most) rather than a floor (at least).
FIGURES = {
    "class": ("class", "share", False),
    "lips": ("p/b/m", "pct", False),
    "bound_ms": ("bound_ms", "ms", True),
    "cost_x": ("cost_x", "x", True),
}


def verdict(t, targets):
    """Each target whose figure exists: its value, the target, met or not."""
    out = {}
    for key, target in targets.items():
        value = t.get(key)
        if target is None or value is None:
            continue
        ceiling = FIGURES[key][2]
        out[key] = {"value": value, "target": target,
                    "met": value <= target if ceiling else value >= target}
    return out


def target_text(key, target):
    if target is None:
        return "-"
    name, kind, ceiling = FIGURES[key]
    return ("<=" if ceiling else ">=") + fmt(target, kind)


def fmt(value, kind):
    if value is None:
        return "-"
    if kind == "share":
        return f"{value:.3f}"
    if kind == "pct":
        return f"{100 * value:.1f}%" if value < 1 or value != round(value, 3) else "100%"
    if kind == "ms":
        return f"{value:.1f}"
    if kind == "x":
        return f"{value:.4f}"
    return str(value)


ROW = "{:<22} {:>6} {:>6} {:>6} {:>7} {:>9} {:>13} {:>8} {:>7} {:>7}"


def item_line(r):
    if "error" in r:
        return f"{r['id']:<22} {r['rate']:>6} {r['duration_s']:>6.2f}  FAILED: {r['error']}"
    lips = f"{r['lips_hit']}/{r['lips']}" if "lips" in r else "-"
    if "bound_errors_ms" in r:
        e = r["bound_errors_ms"]
        bound = f"{fmt(median(e), 'ms')} ({len(e)}/{r['bound_truth']})"
    else:
        bound = "-"
    line = ROW.format(r["id"], r["rate"], f"{r['duration_s']:.2f}", r["frames"],
                      fmt(share(r.get("class_same", 0), r.get("class_frames", 0)), "share"),
                      lips, bound, fmt(r["cost_x"], "x"),
                      fmt(share(r["open_voiced"], r["voiced"]), "share"),
                      fmt(share(r["rest_quiet"], r["quiet"]), "share"))
    return line + ("  " + "; ".join(r["notes"]) if r["notes"] else "")


def total_line(label, t):
    bound = "-"
    if t["bound_matched"] is not None:
        bound = f"{fmt(t['bound_ms'], 'ms')} ({fmt(t['bound_matched'], 'pct')})"
    line = ROW.format(label, "", "", t["frames"], fmt(t["class"], "share"),
                      fmt(t["lips"], "pct"), bound, fmt(t["cost_x"], "x"),
                      fmt(t["open_voiced"], "share"), fmt(t["rest_quiet"], "share"))
    if t["failed"]:
        line += f"  ({t['failed']} of {t['items']} items failed)"
    return line


def report_mode(mode, results, self_check):
    what = {"recognise": "visemed render WAV", "align": "visemed render WAV --text TEXT"}[mode]
    if self_check:
        what = f"self-check '{self_check}': visemed render WAV TEST.jsonl --alphabet espeak"
    print(f"\n== {mode}: {what} ==\n")
    print(ROW.format("item", "rate", "dur_s", "frames", "class", "p/b/m", "bound_ms",
                     "cost_x", "open|v", "rest|q"))
    for r in results:
        print(item_line(r))

    groups = {}
    for r in results:
        groups.setdefault(r["condition"], []).append(r)
    tot = {c: totals(rs) for c, rs in groups.items()}
    tot[SYNTHETIC] = totals([r for r in results if r["condition"] != "recorded"])
    print("\ntotals (frame-weighted)")
    for c in list(groups) + [SYNTHETIC]:
        n = len(groups.get(c, [])) if c != SYNTHETIC else tot[c]["items"]
        print(total_line(f"  {c} ({n})", tot[c]))
    t, targets = tot[SYNTHETIC], TARGETS[mode]
    print(ROW.format("  target", "", "", "", *(target_text(k, targets[k]) for k in FIGURES),
                     "", ""))
    if t["frames"]:
        print(ROW.format("  truth (reference)", "", "", "", "1.000", fmt(t["truth_lips"], "pct"),
                         "0.0", "-", fmt(t["truth_open_voiced"], "share"),
                         fmt(t["truth_rest_quiet"], "share")))
    v = verdict(t, targets)
    if v:
        print(f"\n{mode}, all synthetic items: " + "; ".join(
            f"{FIGURES[k][0]} {fmt(x['value'], FIGURES[k][1])} "
            f"(target {target_text(k, x['target'])}) {'met' if x['met'] else 'MISSED'}"
            for k, x in v.items()))
    else:
        print(f"\n{mode}: no figures (every test render failed)")
    return tot, v


def machine():
    u = os.uname()
    model = "?"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"os": f"{u.sysname} {u.release} {u.version}", "arch": u.machine,
            "cpu": model, "cpus": os.cpu_count()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--visemed", default=DEFAULT_VISEMED, help="the visemed program")
    ap.add_argument("--corpus", required=True, help="the folder of bench/recognition_corpus.sh")
    ap.add_argument("--mode", choices=["recognise", "align", "both"], default="both")
    ap.add_argument("--json", nargs="?", const="-", metavar="FILE",
                    help="the figures as one JSON object too (to FILE, or as the last line)")
    ap.add_argument("--keep", metavar="DIR", help="keep the rendered frames in DIR")
    ap.add_argument("--only", metavar="SUBSTRING", help="only the items whose id contains it")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each render, the least CPU time kept (default 3)")
    ap.add_argument("--test-lookahead", type=float, metavar="MS",
                    help="render the recognised/aligned frames with this lookahead "
                         "(default: the command's own)")
    ap.add_argument("--truth-lookahead", type=float, metavar="MS",
                    help="render the truth with this lookahead (default: render's own)")
    ap.add_argument("--recogniser", metavar="METHOD",
                    help="recognise mode: render's --recogniser (spectral, allphone)")
    ap.add_argument("--self-check", metavar="MODE", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    if args.self_check:
        try:
            self_check_phonemes(args.self_check, [], 1.0)
        except ValueError as e:
            ap.error(str(e))

    try:
        items = read_corpus(args.corpus)
    except (OSError, KeyError, csv.Error) as e:
        print(f"recognition.py: cannot read the corpus: {e}", file=sys.stderr)
        return 2
    if args.only:
        items = [it for it in items if args.only in it["id"]]
    rc, version, err, _ = run([args.visemed, "--version"], capture=True)
    if rc != 0:
        print(f"recognition.py: {args.visemed}: {first_line(err)}", file=sys.stderr)
        return 2

    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
        work = args.keep
    else:
        work = tempfile.mkdtemp(prefix="visemed-recognition.")
    try:
        m = machine()
        print("visemed recognition benchmark (issue 10)")
        print(f"machine: {m['os']}, {m['arch']}, {m['cpu']}, {m['cpus']} CPUs")
        print(f"visemed: {os.path.abspath(args.visemed)} ({version.strip()})")
        print(f"corpus:  {os.path.abspath(args.corpus)}, {len(items)} items")

        bench = Bench(args, work)
        modes = ["recognise", "align"] if args.mode == "both" else [args.mode]
        if "align" in modes:
            bench.check_aligner()
        doc = {"machine": m, "visemed": os.path.abspath(args.visemed),
               "version": version.strip(), "corpus": os.path.abspath(args.corpus),
               "self_check": args.self_check, "modes": {}}
        for mode in modes:
            results = [bench.item(it, mode) for it in items]
            tot, v = report_mode(mode, results, args.self_check)
            if mode == "align" and bench.align_note:
                print(bench.align_note)
            doc["modes"][mode] = {"items": results, "totals": tot,
                                  "targets": TARGETS[mode], "verdict": v,
                                  "note": bench.align_note if mode == "align" else None}
        if args.json == "-":
            print(json.dumps(doc))
        elif args.json:
            with open(args.json, "w") as f:
                json.dump(doc, f, indent=1)
                f.write("\n")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
