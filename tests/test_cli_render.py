"""visemed render and visemed say end to end: the paper's Figure 1 through
the command line, every input alphabet and format, the co-articulation
rules as the frames show them, expressive weights on real TTS audio
(espeak-ng through visemed say), the JSON protocol output, and the answers
to bad input."""
import csv
import io
import json
import math
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import wave

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402
import timing_shapes  # noqa: E402
from textgrid import textgrid_long, textgrid_short  # noqa: E402

VISEMED = os.environ["VISEMED"]
TMP = tempfile.mkdtemp(prefix="visemed-render-test-")
FPS = 60.0
VOWEL_VISEMES = ["AHH", "EHH", "IEE", "OHH", "UUU"]

# Every CSV rendered at 60 fps in this file, for the range and smoothness
# test: (what it was, header, rows).
ALL_OUTPUTS = []


def run(*args):
    return subprocess.run([VISEMED, *args], capture_output=True, text=True, timeout=60)


# `visemed say` exists in builds with espeak-ng (meson feature espeak)
HAVE_SAY = "\n  say " in run("--help").stdout


def path(name):
    return os.path.join(TMP, name)


def write_wav(p, rate, samples):
    with wave.open(p, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(struct.pack(f"<{len(samples)}h", *samples))


def tone_wav(name, dur_s, rate=16000, f0=130.0):
    """A voiced, steady harmonic tone (a crude vowel): 7 harmonics, 1/h."""
    p = path(name)
    if not os.path.exists(p):
        n = int(round(dur_s * rate))
        s = [int(5000 * sum(math.sin(2 * math.pi * f0 * h * i / rate) / h
                            for h in range(1, 8))) for i in range(n)]
        write_wav(p, rate, s)
    return p


def write_jsonl(name, intervals):
    p = path(name)
    with open(p, "w") as f:
        for sym, a, b in intervals:
            f.write(json.dumps({"p": sym, "start": a, "end": b}) + "\n")
    return p


def parse_csv(text):
    rows = list(csv.reader(io.StringIO(text)))
    header = rows[0]
    data = [[float(x) for x in r] for r in rows[1:]]
    for r in data:
        assert len(r) == len(header), (len(r), len(header))
    return header, data


def render(wav, phonemes, *opts, what=None):
    """Runs visemed render (CSV on stdout) and returns (header, rows, stdout)."""
    r = run("render", *opts, wav, phonemes)
    assert r.returncode == 0, f"render {opts} exit {r.returncode}: {r.stderr}"
    header, rows = parse_csv(r.stdout)
    assert header[:3] == ["time_s", "f0_hz", "intensity_db"], header
    fps = float(opts[opts.index("--fps") + 1]) if "--fps" in opts else FPS
    for k, row in enumerate(rows):
        assert abs(row[0] - k / fps) < 2e-6, ("frame time", k, row[0])
    if fps == FPS:
        ALL_OUTPUTS.append((what or f"render {os.path.basename(phonemes)} {' '.join(opts)}",
                            header, rows))
    return header, rows, r.stdout


def say(text, name, *opts):
    """Runs visemed say into a fresh directory; returns (phonemes, header,
    rows, dir)."""
    d = path(name)
    shutil.rmtree(d, ignore_errors=True)
    if not HAVE_SAY:
        raise tap.Skip("this build has no visemed say (no espeak-ng)")
    r = run("say", text, "-o", d, *opts)
    assert r.returncode == 0, f"say {opts} exit {r.returncode}: {r.stderr}"
    with open(os.path.join(d, "phonemes.jsonl")) as f:
        ph = [json.loads(line) for line in f if line.strip()]
    with open(os.path.join(d, "frames.csv")) as f:
        header, rows = parse_csv(f.read())
    ALL_OUTPUTS.append((f"say {text!r} {' '.join(opts)}", header, rows))
    return ph, header, rows, d


def col(header, rows, name):
    i = header.index(name)
    return [r[i] for r in rows]


def dominant_nonsil(header, row):
    """(name, weight) of the largest viseme weight of a row, sil excluded."""
    best = max(range(4, len(header)), key=lambda i: row[i])
    assert header[3] == "sil", header
    return header[best], row[best]


# Figure 1 of the paper: "hello" = h @ l @U, between pauses.
FIG1 = [("_", 0.0, 0.1), ("h", 0.1, 0.18), ("@", 0.18, 0.26), ("l", 0.26, 0.34),
        ("@U", 0.34, 0.60), ("_", 0.6, 0.8)]


def fig1():
    return tone_wav("tone08.wav", 0.8), write_jsonl("fig1.jsonl", FIG1)


def test_figure1_sequence():
    header, rows, _ = render(*fig1())
    assert header[3:] == ["sil", "AHH", "EHH", "IEE", "OHH", "UUU", "W", "MBP", "FV", "TH",
                          "TD", "SZ", "SHCH", "GK", "L", "R"], header
    assert len(rows) == 48, len(rows)  # 0.8 s at 60 fps, frames k/60 < 0.8
    seq = []
    for row in rows:
        name, w = dominant_nonsil(header, row)
        if w > 0.3 and (not seq or seq[-1] != name):
            seq.append(name)
    assert seq == ["GK", "AHH", "L", "OHH", "UUU"], seq
    # each viseme peaks inside (or right at the edge of) its own phoneme
    for name, a, b in [("GK", 0.1, 0.18), ("AHH", 0.18, 0.26), ("L", 0.26, 0.34),
                       ("OHH", 0.34, 0.47), ("UUU", 0.47, 0.6)]:
        c = col(header, rows, name)
        k = max(range(len(c)), key=lambda i: c[i])
        assert a - 1 / FPS <= rows[k][0] <= b + 1 / FPS, (name, rows[k][0], a, b)
        assert c[k] > 0.5, (name, c[k])
    # the audio columns: the tone is voiced at 130 Hz throughout
    f0 = col(header, rows, "f0_hz")
    assert all(abs(f - 130) < 1 for f in f0[2:-2]), f0


ALPHABETS = {
    "sampa": ["_", "h", "@", "l", "@U", "_"],
    "xsampa": ["_", "h", "@", "l", "@U", "_"],
    "arpabet": ["sil", "HH", "AH0", "L", "OW1", "sp"],
    "ipa": ["", "h", "ə", "l", "əʊ", ""],
    # espeak-ng speaks "hello" as h @ l oU; src/phoneme.c: oU is @U (GOAT)
    "espeak": ["_", "h", "@", "l", "oU", "_:"],
}


def test_every_alphabet_same_visemes():
    wav, _ = fig1()
    outputs = {}
    for alpha, syms in ALPHABETS.items():
        ph = write_jsonl(f"fig1-{alpha}.jsonl",
                         [(s, a, b) for s, (_, a, b) in zip(syms, FIG1)])
        r = run("render", "--alphabet", alpha, wav, ph)
        assert r.returncode == 0, (alpha, r.stderr)
        assert r.stderr == "", (alpha, r.stderr)  # no unknown-symbol warning
        outputs[alpha] = r.stdout
    ref = outputs["sampa"]
    for alpha, out in outputs.items():
        assert out == ref, f"{alpha} differs from sampa"
    # and a stressed ARPAbet spelling without digits, IPA with stress marks
    ph = write_jsonl("fig1-arpa-nodigit.jsonl",
                     [(s, a, b) for s, (_, a, b) in
                      zip(["SIL", "HH", "AH", "L", "OW", "SIL"], FIG1)])
    r = run("render", "--alphabet", "arpabet", wav, ph)
    assert r.returncode == 0, r.stderr
    h2, rows2 = parse_csv(r.stdout)
    # bare AH is V (STRUT) in this decoder, still AHH: the same visemes
    seq = []
    for row in rows2:
        name, w = dominant_nonsil(h2, row)
        if w > 0.3 and (not seq or seq[-1] != name):
            seq.append(name)
    assert seq == ["GK", "AHH", "L", "OHH", "UUU"], seq
    ph = write_jsonl("fig1-ipa-stress.jsonl",
                     [(s, a, b) for s, (_, a, b) in
                      zip(["", "h", "ə", "l", "ˈəʊ", ""], FIG1)])
    r = run("render", "--alphabet", "ipa", wav, ph)
    assert r.returncode == 0 and r.stdout == ref, r.stderr


def test_textgrid_equals_jsonl():
    wav, ph = fig1()
    _, _, ref = render(wav, ph)
    # as the Montreal Forced Aligner writes: words first, phones second,
    # empty labels for silence
    words = [("", 0.0, 0.1), ("hello", 0.1, 0.6), ("", 0.6, 0.8)]
    phones = [("" if s == "_" else s, a, b) for s, a, b in FIG1]
    variants = {
        "long-mfa.TextGrid": textgrid_long([("words", words, False),
                                            ("phones", phones, False)], 0.8),
        "short-mfa.TextGrid": textgrid_short([("words", words, False),
                                              ("phones", phones, False)], 0.8),
        # the tier named phones wins over position
        "short-phones-first.TextGrid": textgrid_short([("phones", phones, False),
                                                       ("words", words, False)], 0.8),
        # no tier named phones: the last interval tier (a point tier after it
        # does not count)
        "long-last-tier.TextGrid": textgrid_long([("words", words, False),
                                                  ("segs", phones, False),
                                                  ("events", [(0.3, "x")], True)], 0.8),
    }
    for name, text in variants.items():
        p = path(name)
        with open(p, "w") as f:
            f.write(text)
        r = run("render", wav, p)
        assert r.returncode == 0, (name, r.stderr)
        assert r.stdout == ref, f"{name}: output differs from the JSON lines input"


BILABIAL_TEXT = "Bob may pop the bubble, mum bought a map."


def test_bilabials_close_lips_on_tts():
    ph, header, rows, d = say(BILABIAL_TEXT, "say-bilabial")
    # the files say writes
    with wave.open(os.path.join(d, "speech.wav")) as w:
        assert (w.getframerate(), w.getsampwidth(), w.getnchannels()) == (22050, 2, 1)
        dur = w.getnframes() / w.getframerate()
    assert abs(len(rows) - math.ceil(dur * FPS)) <= 1, (len(rows), dur)
    bil = [it for it in ph if it["p"] in ("p", "b", "m")]
    assert len(bil) >= 12, [it["p"] for it in ph]
    assert any(it["end"] - it["start"] < 0.04 for it in bil), "a short bilabial is included"
    failures = []
    for it in bil:
        win = [r for r in rows if it["start"] - 0.05 <= r[0] <= it["end"] + 0.05]
        if not any(dominant_nonsil(header, r)[0] == "MBP" for r in win):
            failures.append((it, [round(max(r[4:]), 3) for r in win]))
    assert not failures, f"MBP not dominant near: {failures}"
    # the voiceless stops of phonemes.jsonl had their closure moved in:
    # intervals stay contiguous and in order
    for a, b in zip(ph, ph[1:]):
        assert abs(a["end"] - b["start"]) < 1e-6 and a["start"] <= a["end"], (a, b)
    # say's frames are exactly what render makes of its two files
    _, _, out = render(os.path.join(d, "speech.wav"), os.path.join(d, "phonemes.jsonl"),
                       "--alphabet", "espeak")
    with open(os.path.join(d, "frames.csv")) as f:
        assert f.read() == out, "say's frames.csv differs from render of its files"


AROUSAL_TEXT = "I cannot believe we actually won the whole game today"


def is_vowel_mnemonic(p):
    """An espeak-ng vowel or diphthong mnemonic: after dropping the stress
    marks ' , %% =, it is not a pause (leading '_'), it contains one of
    a e i o u A E I O U 0 3 @ and it is not the syllabic consonant @L
    (decoded to l, viseme L)."""
    s = "".join(c for c in p if c not in "',%=")
    if not s or s.startswith("_") or s == "@L":
        return False
    return any(c in "aeiouAEIOU03@" for c in s)


def mean_vowel_peak(ph, header, rows):
    idx = [header.index(v) for v in VOWEL_VISEMES]
    peaks = []
    for it in ph:
        if not is_vowel_mnemonic(it["p"]):
            continue
        inside = [r for r in rows if it["start"] <= r[0] < it["end"]]
        if inside:
            peaks.append(max(max(r[i] for i in idx) for r in inside))
    assert len(peaks) >= 10, peaks
    return sum(peaks) / len(peaks), len(peaks)


def test_arousal_monotonic_on_tts():
    lo = say(AROUSAL_TEXT, "say-low", "--voice", "male", "--pitch", "25", "--amplitude", "60",
             "--range", "20")
    hi = say(AROUSAL_TEXT, "say-high", "--voice", "male", "--pitch", "85", "--amplitude",
             "180", "--range", "80")
    assert [it["p"] for it in lo[0]] == [it["p"] for it in hi[0]], "same phonemes"
    m_lo, n = mean_vowel_peak(*lo[:3])
    m_hi, _ = mean_vowel_peak(*hi[:3])
    print(f"# arousal: mean vowel peak over {n} vowels: low {m_lo:.4f}, high {m_hi:.4f}")
    # measured 0.668 vs 0.873; the weight ranges span 0.45 (AHH 0.55-1.00)
    assert m_hi - m_lo >= 0.10, (m_lo, m_hi)
    # and the audio really differs the way it was asked to
    f_lo = [r[1] for r in lo[2] if r[1] > 0]
    f_hi = [r[1] for r in hi[2] if r[1] > 0]
    assert sum(f_hi) / len(f_hi) > 1.3 * sum(f_lo) / len(f_lo)


def test_onset_lead_and_tail():
    wav, ph = fig1()
    header, rows, _ = render(wav, ph)
    t = col(header, rows, "time_s")
    ahh = col(header, rows, "AHH")
    uuu = col(header, rows, "UUU")
    gk = col(header, rows, "GK")
    # lead: AHH (phoneme from 0.18) is already rising by 0.18 - 0.05
    before = [a for a, tt in zip(ahh, t) if tt <= 0.13 + 1e-9]
    assert max(before) > 0.05, before
    # ... but not before lead = c(C,V) * onset * rate = 1.0 * 120 ms * 0.8
    assert all(a == 0 for a, tt in zip(ahh, t) if tt <= 0.18 - 0.096 - 1e-9)
    # GK (h from 0.1, after a pause) rises before 0.1 too
    assert max(g for g, tt in zip(gk, t) if tt < 0.1 - 1e-9) > 0.1
    # tail: UUU (phoneme ends 0.6) is still there 50 ms later, and gone
    # after offset = c(V,pause) * 120 ms
    after = [u for u, tt in zip(uuu, t) if 0.6 + 0.05 - 1e-9 <= tt]
    assert after[0] > 0.1, after
    for row in rows:
        if row[0] >= 0.72 + 1e-9:
            assert all(w < 1e-6 for w in row[4:]), row
            assert row[3] > 1 - 1e-6, row
    # no lookahead: nothing rises before its phoneme is known
    header0, rows0, _ = render(wav, ph, "--lookahead", "0")
    ahh0 = col(header0, rows0, "AHH")
    gk0 = col(header0, rows0, "GK")
    assert all(a == 0 for a, tt in zip(ahh0, t) if tt < 0.18 - 1 / FPS + 1e-9), ahh0
    assert all(g == 0 for g, tt in zip(gk0, t) if tt < 0.1 - 1e-9), gk0
    assert max(ahh0) > 0.5
    # the tail needs no lookahead: still there
    uuu0 = col(header0, rows0, "UUU")
    assert [u for u, tt in zip(uuu0, t) if tt >= 0.65 - 1e-9][0] > 0.1


def test_short_consonants_deleted():
    wav = tone_wav("tone05.wav", 0.5)
    short = write_jsonl("h20.jsonl", [("_", 0, 0.1), ("h", 0.1, 0.12), ("@", 0.12, 0.3),
                                      ("_", 0.3, 0.5)])
    long = write_jsonl("h80.jsonl", [("_", 0, 0.1), ("h", 0.1, 0.18), ("@", 0.18, 0.3),
                                     ("_", 0.3, 0.5)])
    h, rows, _ = render(wav, short)
    assert all(g == 0 for g in col(h, rows, "GK")), col(h, rows, "GK")
    assert max(col(h, rows, "AHH")) > 0.5
    h, rows, _ = render(wav, long)
    assert max(col(h, rows, "GK")) > 0.3, col(h, rows, "GK")
    # d is not deletable under neutral, so a 20 ms d stays; sad deletes d
    # below 40 ms
    d20 = write_jsonl("d20.jsonl", [("_", 0, 0.1), ("d", 0.1, 0.12), ("@", 0.12, 0.3),
                                    ("_", 0.3, 0.5)])
    h, rows, _ = render(wav, d20)
    assert max(col(h, rows, "TD")) > 0.1, col(h, rows, "TD")
    h, rows, _ = render(wav, d20, "--emotion", "sad")
    assert all(x == 0 for x in col(h, rows, "TD"))


def test_diphthong_split():
    wav = tone_wav("tone07.wav", 0.7)
    ph = write_jsonl("oU.jsonl", [("_", 0, 0.2), ("@U", 0.2, 0.5), ("_", 0.5, 0.7)])
    h, rows, _ = render(wav, ph)
    first = [r for r in rows if 0.2 <= r[0] < 0.35 - 1 / FPS]
    second = [r for r in rows if 0.35 + 1 / FPS < r[0] <= 0.5]
    assert len(first) >= 7 and len(second) >= 7
    for r in first:
        assert dominant_nonsil(h, r)[0] == "OHH", r
    for r in second:
        assert dominant_nonsil(h, r)[0] == "UUU", r
    assert max(col(h, rows, "OHH")) > 0.5 and max(col(h, rows, "UUU")) > 0.5
    # nothing but the two halves
    for name in h[4:]:
        if name not in ("OHH", "UUU"):
            assert max(col(h, rows, name)) == 0, name


def test_emotions_differ():
    wav, ph = fig1()
    h, sad, _ = render(wav, ph, "--emotion", "sad")
    _, angry, _ = render(wav, ph, "--emotion", "angry")
    diff = max(abs(a - b) for ra, rb in zip(sad, angry) for a, b in zip(ra[3:], rb[3:]))
    assert diff > 0.05, diff
    idx = [h.index(v) for v in VOWEL_VISEMES]
    peak_sad = max(r[i] for r in sad for i in idx)
    peak_angry = max(r[i] for r in angry for i in idx)
    print(f"# emotions: max |sad - angry| {diff:.4f}; vowel peak sad {peak_sad:.4f}, "
          f"angry {peak_angry:.4f}")
    assert peak_angry > peak_sad + 0.05, (peak_sad, peak_angry)
    # sad lingers longer: it leads earlier (onset 150 ms against 90 ms)
    ahh = h.index("AHH")
    first = lambda rows: next(r[0] for r in rows if r[ahh] > 0)  # noqa: E731
    assert first(sad) < first(angry), (first(sad), first(angry))


def test_json_format_matches_csv():
    wav, ph = fig1()
    header, rows, _ = render(wav, ph, "--lookahead", "50")
    r = run("render", "--format", "json", "--lookahead", "50", wav, ph)
    assert r.returncode == 0, r.stderr
    msgs = [json.loads(line) for line in r.stdout.splitlines()]
    assert msgs[0]["type"] == "ready", msgs[0]
    assert msgs[0]["names"] == header[3:], msgs[0]
    assert msgs[0]["fps"] == 60 and msgs[0]["lookahead_ms"] == 50, msgs[0]
    assert msgs[-1] == {"type": "ended"}, msgs[-1]
    frames = msgs[1:-1]
    assert len(frames) == len(rows), (len(frames), len(rows))
    for k, (f, row) in enumerate(zip(frames, rows)):
        assert f["type"] == "frame" and f["seq"] == k, f
        assert abs(f["t"] - row[0]) < 1e-6, (f["t"], row[0])
        assert len(f["w"]) == len(header) - 3
        assert all(abs(a - b) <= 1e-6 for a, b in zip(f["w"], row[3:])), (k, f["w"], row)
        assert abs(f["f0_hz"] - row[1]) <= 1e-3 and abs(f["intensity_db"] - row[2]) <= 1e-3
    # -o FILE writes the same bytes, nothing on stdout
    out = path("fig1.jsonl.out")
    r2 = run("render", "--format", "json", "--lookahead", "50", "-o", out, wav, ph)
    assert r2.returncode == 0 and r2.stdout == "", r2.stderr
    with open(out) as f:
        assert f.read() == r.stdout


def test_clip_stats_and_voice_profiles_on_tts():
    ph, header, rows, d = say(AROUSAL_TEXT, "say-default")
    wav, jl = os.path.join(d, "speech.wav"), os.path.join(d, "phonemes.jsonl")

    def maxdiff(a, b):
        assert len(a) == len(b)
        return max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra[3:], rb[3:]))

    _, running, _ = render(wav, jl, "--alphabet", "espeak")
    _, whole, _ = render(wav, jl, "--alphabet", "espeak", "--clip-stats", "whole")
    d_clip = maxdiff(running, whole)
    h, male, _ = render(wav, jl, "--alphabet", "espeak", "--voice", "male")
    _, female, _ = render(wav, jl, "--alphabet", "espeak", "--voice", "female")
    d_voice = maxdiff(male, female)
    print(f"# max |running - whole| {d_clip:.4f}; max |male - female| {d_voice:.4f}")
    assert d_clip > 0.01, d_clip
    assert d_voice > 0.01, d_voice
    # espeak-ng's en-us voice is male-pitched: measured against the female
    # range its F0 sits at the bottom, so its vowels open less
    f0 = [r[1] for r in rows if r[1] > 0]
    assert sum(f0) / len(f0) < 165, sum(f0) / len(f0)
    m_male, _ = mean_vowel_peak(ph, h, male)
    m_female, _ = mean_vowel_peak(ph, h, female)
    print(f"# mean vowel peak: --voice male {m_male:.4f}, female {m_female:.4f}")
    assert m_male > m_female, (m_male, m_female)
    # say --voice male gives what render --voice male gives
    _, _, _, d2 = say(AROUSAL_TEXT, "say-male", "--voice", "male")
    _, _, out = render(wav, jl, "--alphabet", "espeak", "--voice", "male")
    with open(os.path.join(d2, "frames.csv")) as f:
        assert f.read() == out


def test_weights_in_range_and_smooth():
    assert len(ALL_OUTPUTS) >= (20 if HAVE_SAY else 10), len(ALL_OUTPUTS)
    worst = {}  # lookahead 0 or not -> (change, where)
    for what, header, rows in ALL_OUTPUTS:
        for row in rows:
            for name, w in zip(header[3:], row[3:]):
                assert 0.0 <= w <= 1.0, (what, row[0], name, w)
        key = "--lookahead 0" in what
        for a, b in zip(rows, rows[1:]):
            for i in range(3, len(header)):
                d = abs(b[i] - a[i])
                if d > worst.get(key, (0.0,))[0]:
                    worst[key] = (d, what, header[i], a[0])
    for key, w in sorted(worst.items()):
        print(f"# largest frame-to-frame change at 60 Hz, "
              f"{'--lookahead 0' if key else 'default lookahead'}: {w[0]:.4f} "
              f"({w[2]} at {w[3]:.4f} s, {w[1]})")
    # Bound: the smoothstep envelope moves at most 1.5 * apex * (1/60 s) /
    # rise per frame, rise = lead + min(ramp, duration / 2).  The quickest
    # rises here are TTS consonants of 23-26 ms: g after l (lead = CC 0.5 *
    # 120 ms * rate 0.4 = 24 ms, ramp 12 ms, apex <= 0.75: 0.53) and a
    # bilabial after a vowel (lead 0.7 * 120 * 0.4 = 34 ms, ramp 13 ms, apex
    # <= 1: 0.53); where a short phoneme follows one of the same viseme (b
    # after m) the combination 1 - prod(1 - w) hides its rise.  So 0.55; a
    # viseme switched on within one frame (a step to its apex, 0.55-1)
    # breaks it.  The rise inside a phoneme needs nothing past the
    # phoneme's start, so the bound holds for --lookahead 0 too (coart.h:
    # "no step and no kink").
    for key, w in worst.items():
        assert w[0] < 0.55, w


def expect_error(args, words, prefix="visemed render: "):
    """Asserts a clean failure: non-zero exit, one line on stderr starting
    with prefix and naming every word, nothing on stdout."""
    r = run(*args)
    assert r.returncode != 0, f"exit 0 for {args}"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, f"{args}: want one line of error, got {lines!r}"
    assert lines[0].startswith(prefix), lines[0]
    assert "warning" not in lines[0], lines[0]
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    assert r.stdout == "", f"{args}: nothing on stdout after an error, got {r.stdout[:200]!r}"
    return r


def test_bad_input():
    failures = []

    def expect(args, words):  # every case runs; the failures are reported together
        try:
            expect_error(args, words)
        except AssertionError as e:
            failures.append(str(e))

    def lines(name, text):
        p = path(name)
        with open(p, "w") as f:
            f.write(text)
        return p

    wav = tone_wav("tone05.wav", 0.5)
    good = write_jsonl("good.jsonl", [("_", 0, 0.1), ("@", 0.1, 0.3), ("_", 0.3, 0.5)])
    g1 = '{"p": "_", "start": 0, "end": 0.1}\n'
    g2 = '{"p": "@", "start": 0.1, "end": 0.3}\n'
    expect(["render", path("nope.wav"), good], ["nope.wav"])
    expect(["render", wav, path("nope.jsonl")], ["nope.jsonl", "No such file"])
    expect(["render", wav, lines("malformed.jsonl", g1 + g2 + '{"p": "_", "start": 0.3,\n')],
           ["malformed.jsonl", "line 3"])
    expect(["render", wav, lines("noend.jsonl", g1 + '{"p": "@", "start": 0.1}\n')],
           ["line 2", "end"])
    expect(["render", wav, lines("negative.jsonl",
                                 '{"p": "_", "start": -0.1, "end": 0.1}\n' + g2)], ["line 1"])
    expect(["render", wav, lines("backwards.jsonl",
                                 g1 + '{"p": "@", "start": 0.3, "end": 0.2}\n')], ["line 2"])
    expect(["render", wav, lines("overlap.jsonl",
                                 g1 + g2 + '{"p": "l", "start": 0.25, "end": 0.4}\n')],
           ["line 3", "overlap"])
    expect(["render", wav, lines("empty.jsonl", "")], ["empty (0 bytes)"])
    expect(["render", wav, lines("blank.jsonl", "\n  \n")], ["no phonemes"])
    expect(["render", wav, lines("late.jsonl", '{"p": "@", "start": 0.7, "end": 0.9}\n')],
           ["no phonemes"])
    expect(["render", lines("text.wav", "this is not audio\n" * 10), good], ["text.wav"])
    expect(["render", "--alphabet", "klingon", wav, good], ["klingon"])
    expect(["render", "--emotion", "bored", wav, good], ["bored"])
    expect(["render", "--voice", "robot", wav, good], ["robot"])
    expect(["render", "--format", "xml", wav, good], ["xml"])
    expect(["render", "--clip-stats", "sometimes", wav, good], ["sometimes"])
    expect(["render", "--lookahead", "-5", wav, good], ["--lookahead"])
    expect(["render"], ["PHONEMES"])
    expect(["render", wav, good, good], ["PHONEMES"])
    # a TextGrid cut short in its last interval
    expect(["render", wav, lines("cut.TextGrid",
                                 'File type = "ooTextFile"\nObject class = "TextGrid"\n\n'
                                 '0\n0.5\n<exists>\n1\n"IntervalTier"\n"phones"\n'
                                 '0\n0.5\n2\n0\n0.2\n"@"\n0.2\n')],
           ["cut.TextGrid", "TextGrid"])
    # counts that no long holds (converting them was undefined behaviour):
    # refused with the count named, not with an empty reason
    tg_head = 'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n0.5\n<exists>\n'
    expect(["render", wav, lines("huge-tiers.TextGrid", tg_head + "7.8e62\n")],
           ["huge-tiers.TextGrid", "line 7", "tier count 7.8e+62"])
    expect(["render", wav, lines("huge-intervals.TextGrid",
                                 tg_head + '1\n"IntervalTier"\n"phones"\n0\n0.5\n7.8e62\n'
                                 '0\n0.2\n"@"\n')],
           ["huge-intervals.TextGrid", "interval count 7.8e+62"])
    expect(["render", wav, lines("negative-intervals.TextGrid",
                                 tg_head + '1\n"IntervalTier"\n"phones"\n0\n0.5\n-3\n')],
           ["interval count -3"])
    expect(["render", wav, lines("fraction-tiers.TextGrid", tg_head + "1.5\n")],
           ["tier count 1.5"])
    assert not failures, "\n".join(failures)


def test_warnings():
    wav = tone_wav("tone05.wav", 0.5)
    # the last interval runs past the audio: clipped, with a warning
    p = write_jsonl("past-end.jsonl", [("_", 0, 0.1), ("@", 0.1, 0.3), ("l", 0.3, 0.9)])
    r = run("render", wav, p)
    assert r.returncode == 0, r.stderr
    warn = r.stderr.strip().splitlines()
    assert len(warn) == 1 and warn[0].startswith("visemed render: warning: "), warn
    assert "line 3" in warn[0] and "clipped" in warn[0], warn
    h, rows = parse_csv(r.stdout)
    assert len(rows) == 30 and max(col(h, rows, "L")) > 0.5
    rq = run("render", "-q", wav, p)
    assert rq.returncode == 0 and rq.stderr == "" and rq.stdout == r.stdout
    # an unknown symbol: warned, named, output still there
    p = write_jsonl("unknown.jsonl", [("_", 0, 0.1), ("h", 0.1, 0.18), ("@", 0.18, 0.3),
                                      ("QQQ", 0.3, 0.4), ("_", 0.4, 0.5)])
    r = run("render", wav, p)
    assert r.returncode == 0, r.stderr
    warn = r.stderr.strip().splitlines()
    assert len(warn) == 1 and warn[0].startswith("visemed render: warning: "), warn
    assert "QQQ" in warn[0] and "line 4" in warn[0], warn
    h, rows = parse_csv(r.stdout)
    assert len(rows) == 30 and max(col(h, rows, "GK")) > 0.3


def test_say_cli():
    if not HAVE_SAY:
        raise tap.Skip("this build has no visemed say (no espeak-ng)")
    failures = []

    def check(ok, what):
        if not ok:
            failures.append(what)

    r = run("say", "--help")
    check(r.returncode == 0 and "-o DIR" in r.stdout, f"say --help: {r}")
    r = run("say", "hello")
    check(r.returncode == 2 and "-o DIR" in r.stderr, f"say without -o: {r}")
    d = path("say-cli")
    r = run("say", "hello", "-o", d, "--pitch", "150")
    check(r.returncode == 2 and "--pitch" in r.stderr, f"--pitch 150: {r}")
    r = run("say", "hello", "-o", d, "--alphabet", "ipa")
    check(r.returncode == 2 and "--alphabet" in r.stderr, f"--alphabet: {r}")
    r = run("say", "hello", "-o", d, "--tts-voice", "no-such-voice")
    check(r.returncode != 0 and r.stderr.startswith("visemed say: ") and
          len(r.stderr.strip().splitlines()) == 1, f"--tts-voice no-such-voice: {r}")
    # a plain success prints the three paths; hello is h @ l oU
    r = run("say", "hello", "-o", d)
    check(r.returncode == 0 and r.stdout.split() ==
          [os.path.join(d, n) for n in ("speech.wav", "phonemes.jsonl", "frames.csv")],
          f"say hello: {r}")
    if r.returncode == 0:
        with open(os.path.join(d, "phonemes.jsonl")) as f:
            ph = [json.loads(x)["p"] for x in f]
        check([x for x in ph if not x.startswith("_")] == ["h", "@", "l", "oU"], f"{ph}")
    # empty text: nothing to say, a clean one-line failure and no frames
    d = path("say-empty")
    r = run("say", "", "-o", d)
    lines = r.stderr.strip().splitlines()
    check(r.returncode != 0 and len(lines) == 1 and lines[0].startswith("visemed say: ") and
          not os.path.exists(os.path.join(d, "frames.csv")),
          f"say \"\": want a one-line error, got exit {r.returncode}, stderr {lines!r}, "
          f"stdout {r.stdout!r}")
    assert not failures, "\n".join(failures)


def test_phonemes_from_the_audio():
    """render without PHONEMES (recognised), render --text (aligned to the
    transcript) and align (both ways, JSON lines and TextGrid): real speech,
    real PocketSphinx; what align prints renders back to the same frames as
    render itself makes; the lips close on the bilabials of the aligned
    render; bad transcripts get a clear error or a warning."""
    ph, header, rows, d = say(BILABIAL_TEXT, "say-recognise")
    wav = os.path.join(d, "speech.wav")
    probe = run("align", wav)
    if probe.returncode != 0 and "no phone recogniser" in probe.stderr:
        raise tap.Skip("this build has no phone recogniser")
    assert probe.returncode == 0, probe.stderr
    mbp = header.index("MBP")
    for how, opts in (("recognised", ()), ("aligned", ("--text", BILABIAL_TEXT))):
        r = run("render", wav, *opts)
        assert r.returncode == 0, f"render {how}: {r.stderr}"
        h, got = parse_csv(r.stdout)
        assert h == header and abs(len(got) - len(rows)) <= 1, (how, len(got), len(rows))
        for row in got:
            assert all(0.0 <= w <= 1.0 for w in row[3:]), (how, row)
        opened = max(max(row[4:]) for row in got)
        assert opened > 0.5, f"{how}: the mouth never opens ({opened})"
        # what align prints, rendered, gives the same frames (aligned only:
        # recognised phonemes arrive as the audio goes, JSON lines at once)
        if how == "aligned":
            for fmt in ("jsonl", "textgrid"):
                out = os.path.join(d, f"aligned.{fmt}")
                a = run("align", wav, "--text", BILABIAL_TEXT, "--format", fmt, "-o", out)
                assert a.returncode == 0, a.stderr
                back = run("render", wav, out, "--alphabet", "arpabet")
                assert back.returncode == 0, back.stderr
                _, again = parse_csv(back.stdout)
                worst = max(abs(x - y) for ra, rb in zip(again, got) for x, y in zip(ra, rb))
                assert len(again) == len(got) and worst < 1e-4, \
                    f"align --format {fmt} renders differently (by {worst})"
            # lips close for most bilabials of the truth
            closed = total = 0
            for item in ph:
                if item["p"] not in ("p", "b", "m"):
                    continue
                total += 1
                closed += any(item["start"] - 0.04 <= row[0] <= item["end"] + 0.04 and
                              row[mbp] >= 0.3 for row in got)
            print(f"# aligned: lips close for {closed} of {total} bilabials")
            assert total >= 8 and closed >= total * 0.8, (closed, total)
    lines = [json.loads(x) for x in probe.stdout.splitlines()]
    assert lines and all(a["end"] > a["start"] for a in lines), lines[:3]
    assert all(b["start"] >= a["end"] - 1e-9 for a, b in zip(lines, lines[1:]))
    # bad transcripts: an error for nothing to align, a warning for a mismatch
    r = run("render", wav, "--text", "   ")
    assert r.returncode == 1 and "no word" in r.stderr, r.stderr
    r = run("align", wav, "--text", "The weather is fine and the sea is calm today.")
    assert r.returncode == 0 and "warning" in r.stderr, r.stderr
    r = run("render", wav, os.path.join(d, "phonemes.jsonl"), "--text", "x")
    assert r.returncode == 2 and "PHONEMES and --text" in r.stderr, r.stderr


def test_align_bad_transcripts_and_audio():
    """render --text and align --text on what a user may hand them: no word
    at all (an error), words no dictionary has (espeak-ng's guesses, with a
    warning each), a transcript of other words (a warning, still frames), a
    5000-word transcript for 5 s of speech (recognised instead, with a
    warning), and 5 s of silence or of white noise with a transcript
    (frames, and for silence a warning that there is nothing to align)."""
    text = BILABIAL_TEXT + " Five fine fish for a fair price, friend."
    ph, header, rows, d = say(text, "say-align-bad")
    wav = os.path.join(d, "speech.wav")
    probe = run("align", wav, "--text", text)
    if probe.returncode != 0 and "no phone recogniser" in probe.stderr:
        raise tap.Skip("this build has no phone recogniser")
    assert probe.returncode == 0 and "warning" not in probe.stderr, probe.stderr
    with wave.open(wav) as w:
        rate, dur = w.getframerate(), w.getnframes() / w.getframerate()
    n_frames = len(rows)

    def frames_of(r, what):
        assert r.returncode == 0, f"{what}: exit {r.returncode}: {r.stderr}"
        h, got = parse_csv(r.stdout)
        assert h == header and abs(len(got) - n_frames) <= 1, (what, len(got), n_frames)
        assert all(0.0 <= x <= 1.0 for row in got for x in row[3:]), what
        return got

    # nothing to align: an error naming the cause, for both commands
    for t in ("", "!!! ??? ...", "-- ' --"):
        for cmd in ("render", "align"):
            r = run(cmd, wav, "--text", t)
            assert r.returncode == 1 and "no word" in r.stderr and not r.stdout, (cmd, t, r)
    # words out of the dictionary: pronounced by espeak-ng (warned), or an
    # error naming them in a build without it
    r = run("render", wav, "--text", "xqzv qwrtp")
    if r.returncode == 0:
        frames_of(r, "unknown words")
        assert r.stderr.count("is not in the dictionary") == 2, r.stderr
    else:
        assert r.returncode == 1 and "xqzv" in r.stderr, r.stderr
    # another transcript: a warning, frames all the same
    r = run("render", wav, "--text", "The weather is fine and the sea is calm today.")
    frames_of(r, "another transcript")
    assert "may not match" in r.stderr, r.stderr
    # 5000 words for 5 s: recognised instead, said so; through --text-file
    long_text = path("5000-words.txt")
    with open(long_text, "w") as f:
        f.write(" ".join(["hello", "world"] * 2500) + "\n")
    for cmd in ("render", "align"):
        r = run(cmd, wav, "--text-file", long_text)
        assert r.returncode == 0 and "recognised instead of aligned" in r.stderr, (cmd, r.stderr)
        if cmd == "render":
            frames_of(r, "5000 words")
        else:
            lines = [json.loads(x) for x in r.stdout.splitlines()]
            assert lines and abs(lines[-1]["end"] - dur) < 1e-3, lines[-1:]
    # silence and noise with a transcript
    n = int(5 * rate)
    write_wav(path("silence5.wav"), rate, [0] * n)
    rng = random.Random(3)
    noise = [rng.randint(-6000, 6000) for _ in range(n)]
    write_wav(path("noise5.wav"), rate, noise)
    for name in ("silence5.wav", "noise5.wav"):
        r = run("render", path(name), "--text", text)
        assert r.returncode == 0, (name, r.stderr)
        h, got = parse_csv(r.stdout)
        assert h == header and len(got) == math.ceil(5 * FPS), (name, len(got))
        assert all(0.0 <= x <= 1.0 for row in got for x in row[3:]), name
        a = run("align", path(name), "--text", text)
        assert a.returncode == 0, (name, a.stderr)
        lines = [json.loads(x) for x in a.stdout.splitlines()]
        assert lines and lines[0]["start"] == 0 and abs(lines[-1]["end"] - 5.0) < 1e-3, name
        assert all(b["start"] >= x["end"] - 1e-9 for x, b in zip(lines, lines[1:])), name
        if name == "silence5.wav":
            # (the phonemes are placed in it all the same, as align.h says)
            assert "nothing louder than -60 dBFS" in r.stderr, r.stderr
        print(f"# {name} with a transcript: {len(lines)} phonemes; "
              f"{r.stderr.count('warning')} warnings")


# ---------------------------------------------------------------------------
# Timings of TTS engines and aligners (tests/timing_shapes.py): files of the
# engines' published shapes made from espeak-ng speech, each through render,
# with the lips closing at every p, b, m of the speech.

def formats_speech():
    """visemed say's speech.wav and phoneme events for timing_shapes.TEXT."""
    d = path("formats-say")
    if not os.path.exists(os.path.join(d, "speech.wav")):
        r = run("say", "--tts-voice", "en-us", "-o", d, timing_shapes.TEXT)
        assert r.returncode == 0, r.stderr
    ph = timing_shapes.read_phonemes(os.path.join(d, "phonemes.jsonl"))
    with wave.open(os.path.join(d, "speech.wav")) as w:
        dur = w.getnframes() / w.getframerate()
    return os.path.join(d, "speech.wav"), ph, dur


def lips_close_at_bilabials(rows, ph, what):
    """At each p, b, m the lips close (MBP the strongest viseme, >= 0.5) in a
    frame within 40 ms of its interval, and between them the mouth opens
    (some frame of each vowel with MBP under 0.5)."""
    names = [k for k in rows[0] if k not in ("time_s", "f0_hz", "intensity_db")]
    bad = []
    for a, b in timing_shapes.bilabial_marks(ph):
        win = [r for r in rows if a - 0.04 <= float(r["time_s"]) <= b + 0.04]
        if not any(float(r["MBP"]) >= 0.5 and max(names, key=lambda k: float(r[k])) == "MBP"
                   for r in win):
            bad.append(f"no closure at {a:.3f}-{b:.3f} s "
                       f"(max MBP {max(float(r['MBP']) for r in win):.2f})")
    for x in ph:
        if x["p"] in ("0", "E", "a", "aI") and x["end"] - x["start"] > 0.05:
            win = [r for r in rows if x["start"] <= float(r["time_s"]) <= x["end"]]
            if win and min(float(r["MBP"]) for r in win) >= 0.5:
                bad.append(f"lips stay closed over the vowel {x['p']} at {x['start']:.3f} s")
    assert not bad, f"{what}: {bad}"


def test_timing_formats_render():
    if not HAVE_SAY:
        raise tap.Skip("this build has no visemed say (no espeak-ng)")
    wav, ph, dur = formats_speech()
    shapes = {
        "polly.jsonl": (timing_shapes.polly(ph), "polly"),
        "polly-words.jsonl": (timing_shapes.polly_words(ph), "polly"),
        "azure.jsonl": (timing_shapes.azure(ph), "azure"),
        "azure-words.jsonl": (timing_shapes.azure_words(ph), "azure"),
        "whisper.json": (timing_shapes.whisper(ph), "words"),
        "words.jsonl": (timing_shapes.word_lines(ph), "words"),
        "elevenlabs.json": (timing_shapes.elevenlabs(ph), "words"),
        "mfa.TextGrid": (timing_shapes.mfa_textgrid(ph, dur), "textgrid"),
    }
    failures = []
    for name, (text, kind) in shapes.items():
        p = path(name)
        with open(p, "w") as f:
            f.write(text)
        # by content (auto) and named: the same frames
        args = ["--alphabet", "espeak"] if kind == "textgrid" else []
        r = run("render", *args, wav, p)
        r2 = run("render", *args, "--input", kind, wav, p)
        if r.returncode != 0 or r.stderr:
            failures.append(f"{name}: {r.returncode} {r.stderr.strip()}")
            continue
        if r2.stdout != r.stdout:
            failures.append(f"{name}: --input {kind} differs from auto")
        rows = list(csv.DictReader(io.StringIO(r.stdout)))
        try:
            lips_close_at_bilabials(rows, ph, name)
        except AssertionError as e:
            failures.append(str(e))
    # another speaker's tier by name; a tier that is not there
    r = run("render", "--alphabet", "espeak", "--tier", "speaker2 - phones", wav,
            path("mfa.TextGrid"))
    rows = list(csv.DictReader(io.StringIO(r.stdout))) if r.returncode == 0 else []
    if not rows or max(float(x["MBP"]) for x in rows) > 0.01:
        failures.append(f"--tier 'speaker2 - phones' (all silence): {r.returncode} "
                        f"{r.stderr.strip()}")
    r = run("render", "--tier", "speaker3 - phones", wav, path("mfa.TextGrid"))
    if r.returncode != 1 or "no interval tier 'speaker3 - phones'" not in r.stderr or \
            "speaker1 - phones" not in r.stderr:
        failures.append(f"--tier missing: {r.returncode} {r.stderr.strip()}")
    assert not failures, failures


def test_timing_formats_bad_input():
    if not HAVE_SAY:
        raise tap.Skip("this build has no visemed say (no espeak-ng)")
    wav, ph, dur = formats_speech()
    failures = []

    def case(name, text, want_stderr, input_=None, code=0):
        p = path(name)
        with open(p, "w") as f:
            f.write(text)
        r = run("render", *(["--input", input_] if input_ else []), wav, p)
        miss = [w for w in want_stderr if w not in r.stderr]
        if r.returncode != code or miss:
            failures.append(f"{name}: status {r.returncode} (want {code}), missing {miss} in "
                            f"{r.stderr.strip()!r}")
        return r

    good = timing_shapes.polly(ph, with_words=False).splitlines(True)
    # a mark out of order, one with a negative time, an unknown viseme:
    # each named, the rest used (the lips still close at the bilabials)
    swapped = good[:5] + [good[6], good[5]] + good[7:]
    r = case("polly-order.jsonl", "".join(swapped), ["record 7", "time order"])
    neg = good[:3] + ['{"time": -20, "type": "viseme", "value": "p"}\n'] + good[3:]
    case("polly-negative.jsonl", "".join(neg), ["record 4", ">= 0"])
    unk = good[:3] + ['{"time": 200, "type": "viseme", "value": "Q"}\n'] + good[3:]
    r = case("polly-unknown.jsonl", "".join(unk), ["record 4", "unknown Polly viseme 'Q'"])
    if r.returncode == 0:
        try:
            lips_close_at_bilabials(list(csv.DictReader(io.StringIO(r.stdout))), ph,
                                    "polly with an unknown viseme")
        except AssertionError as e:
            failures.append(str(e))
    az = timing_shapes.azure(ph).splitlines(True)
    case("azure-id.jsonl", "".join(az[:2] + ['{"VisemeId": 22, "AudioOffset": 100}\n'] + az[2:]),
         ["record 3", "unknown Azure viseme id 22"])
    case("azure-negative.jsonl",
         "".join(az[:2] + ['{"VisemeId": 21, "AudioOffset": -5}\n'] + az[2:]),
         ["record 3", ">= 0"])
    wl = timing_shapes.word_lines(ph).splitlines(True)
    case("words-empty.jsonl", "".join(wl[:2] + ['{"word": " ", "start": 0.5, "end": 0.6}\n']
                                      + wl[2:]), ["record 3", "empty word"])
    case("words-order.jsonl", "".join([wl[1], wl[0]] + wl[2:]), ["record 2", "out of order"])
    case("empty.jsonl", "", ["empty (0 bytes)"], code=1)
    case("empty-polly.jsonl", "", ["empty (0 bytes)"], input_="polly", code=1)
    case("notjson.jsonl", "hello\n", ["not JSON"], input_="azure", code=1)
    case("all-bad.jsonl", '{"time": 5, "type": "viseme", "value": "Q"}\n',
         ["unknown Polly viseme", "no phonemes"], code=1)
    r = run("render", "--input", "mp3", wav, path("empty.jsonl"))
    if r.returncode != 2 or "--input" not in r.stderr:
        failures.append(f"--input mp3: {r.returncode} {r.stderr}")
    assert not failures, failures


def test_say_drops_language_switches():
    """espeak-ng's cmn voice reads Latin words as English, marking the
    switches "(en)" and "(cmn)": none of them is a phoneme of the output."""
    if not HAVE_SAY:
        raise tap.Skip("this build has no visemed say (no espeak-ng)")
    d = path("say-cmn")
    r = run("say", "--tts-voice", "cmn", "-o", d, "hello 你好 world")
    assert r.returncode == 0, r.stderr
    ph = timing_shapes.read_phonemes(os.path.join(d, "phonemes.jsonl"))
    bad = [x for x in ph if x["p"].startswith("(") or not x["p"].strip("',:=%|\"")]
    assert not bad, f"non-phonemes passed through: {bad}"
    assert len(speech := timing_shapes.speech(ph)) >= 6, ph
    assert "unknown" not in r.stderr, r.stderr


tap.run([test_phonemes_from_the_audio, test_align_bad_transcripts_and_audio, test_figure1_sequence,
         test_every_alphabet_same_visemes, test_textgrid_equals_jsonl,
         test_bilabials_close_lips_on_tts, test_arousal_monotonic_on_tts,
         test_onset_lead_and_tail, test_short_consonants_deleted, test_diphthong_split,
         test_emotions_differ, test_json_format_matches_csv,
         test_clip_stats_and_voice_profiles_on_tts, test_weights_in_range_and_smooth,
         test_bad_input, test_warnings, test_say_cli, test_timing_formats_render,
         test_timing_formats_bad_input, test_say_drops_language_switches])
