#!/usr/bin/python3
"""Accuracy of `visemed analyse` against Praat (issue 2).

Compares the pitch and intensity track of visemed's analyser with Praat's
"Sound: To Pitch (ac)" and "Sound: To Intensity" on the same files, with the
same settings:

  To Pitch (ac): time step 0.01 s, floor 75 Hz, 15 candidates, very accurate
                 no, silence 0.03, voicing 0.45, octave cost 0.01, octave-jump
                 cost 0.35, voiced/unvoiced cost 0.14, ceiling 600 Hz
  To Intensity:  minimum pitch 75 Hz, time step 0.01 s, subtract mean yes

Material (generated in a temporary directory, or --keep DIR):
  * espeak-ng speech, several voices, pitch and speed settings, at espeak's
    native 22050 Hz and resampled with sox (no dither) to 16 and 48 kHz;
  * the recorded human voice prompts /usr/share/sounds/alsa/*.wav (48 kHz
    mono 16-bit) and 16 kHz copies; Noise.wav is reported on its own.

Frame alignment.  visemed's frame n is centred on (n + 0.5) * 0.01 s, sample
k standing for time k / fs.  Praat centres its frames in the file (the first
frame time depends on the duration and the window length) and puts sample k
at (k + 0.5) / fs.  So that both analyse the same instants, Praat is given a
copy of the file with q zero samples prepended and p appended, chosen
(separately for the 40 ms pitch window and the 85.3 ms intensity window) so
that Praat's frame grid falls on visemed's to within half a sample; visemed
reads silence before the first sample and completes its last frames "as if
silence followed", so the added silence changes nothing it sees.  Praat's
frame times, shifted back by q samples, are then matched to the nearest
visemed frame; the largest residual offset is printed.

Metrics, over the matched frames:
  GPE   gross pitch error: of the frames both call voiced, the percentage
        whose F0 differ by more than 20 % of Praat's;
  VDE   voicing disagreement: percentage of frames where one says voiced and
        the other unvoiced;
  fine  mean absolute F0 difference in cents over the both-voiced frames
        without a gross error;
  dI    mean absolute intensity difference in dB over the frames where
        Praat's intensity is above 30 dB (the rule used for the target;
        30 dB re 2e-5 with full scale = 1 is -61 dB below a full-scale sine
        and excludes digital silence, which both report as -300 dB);
  bias  mean of (visemed - Praat) in dB over the same frames;
  dIall mean absolute intensity difference over all frames (the -300 dB of
        digital silence included as is).
Targets: GPE <= 2 %, VDE <= 10 %, dI <= 1 dB.

Usage: /usr/bin/python3 bench/accuracy.py [--visemed PATH] [--keep DIR]
       [--dump DIR] [--make-corpus DIR]
"""
import argparse
import glob
import math
import os
import shutil
import subprocess
import sys
import tempfile
import wave

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_VISEMED = os.path.join(HERE, "..", "build", "src", "visemed")

TIME_STEP = 0.01
PITCH_WINDOW = 3.0 / 75.0       # Praat "ac", not very accurate: 3 periods
INTENSITY_WINDOW = 6.4 / 75.0   # Praat To Intensity: 6.4 / minimum pitch
INTENSITY_FLOOR_DB = 30.0
GPE_TARGET, VDE_TARGET, DI_TARGET = 2.0, 10.0, 1.0

TEXT_EN = ("The quick brown fox jumps over the lazy dog. "
           "Would you like a cup of tea, or shall we go for a walk along the river? "
           "Seven hundred and twenty people arrived on Monday morning.")
TEXT_DE = ("Der schnelle braune Fuchs springt über den faulen Hund. "
           "Möchtest du eine Tasse Tee, oder gehen wir am Fluss spazieren?")

# (name, espeak-ng arguments, text)
VOICES = [
    ("en", ["-v", "en"], TEXT_EN),
    ("en-p20", ["-v", "en", "-p", "20"], TEXT_EN),
    ("en-p80", ["-v", "en", "-p", "80"], TEXT_EN),
    ("en-us", ["-v", "en-us"], TEXT_EN),
    ("en+f3", ["-v", "en+f3"], TEXT_EN),
    ("en+f3-p80", ["-v", "en+f3", "-p", "80"], TEXT_EN),
    ("en+m3-p10", ["-v", "en+m3", "-p", "10"], TEXT_EN),
    ("de", ["-v", "de"], TEXT_DE),
    ("en-s120", ["-v", "en", "-s", "120"], TEXT_EN),
    ("en-s240", ["-v", "en", "-s", "240"], TEXT_EN),
]
ESPEAK_RATES = (22050, 16000, 48000)
ALSA_DIR = "/usr/share/sounds/alsa"
ALSA_RATES = (48000, 16000)

PRAAT_SCRIPT = r"""form Analyse
  sentence pitchfile p.wav
  sentence intensityfile i.wav
  sentence outfile out.txt
endform
s = Read from file: pitchfile$
fs = Get sampling frequency
p = To Pitch (ac): 0.01, 75, 15, "no", 0.03, 0.45, 0.01, 0.35, 0.14, 600
n = Get number of frames
out$ = "R " + fixed$(fs, 3) + newline$
for i to n
  t = Get time from frame number: i
  f = Get value in frame: i, "Hertz"
  if f = undefined
    f = 0
  endif
  out$ = out$ + "P " + fixed$(t, 9) + " " + fixed$(f, 4) + newline$
endfor
s2 = Read from file: intensityfile$
it = To Intensity: 75, 0.01, "yes"
n = Get number of frames
for i to n
  t = Get time from frame number: i
  v = Get value in frame: i
  if v = undefined
    v = -300
  endif
  out$ = out$ + "I " + fixed$(t, 9) + " " + fixed$(v, 4) + newline$
endfor
writeFile: outfile$, out$
"""


def run(cmd, **kw):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)
    if r.returncode != 0:
        sys.exit("accuracy.py: %s failed (%d): %s" %
                 (" ".join(cmd), r.returncode, r.stderr.decode(errors="replace").strip()))
    return r.stdout.decode()


# ---- material ----

def sox_convert(src, dst, rate):
    """Mono 16-bit copy at `rate`, without dither (silence stays zero)."""
    run(["sox", "-D", src, "-r", str(rate), "-b", "16", "-c", "1", "-e", "signed-integer", dst])


def make_corpus(d):
    """Writes the material into d; returns [(group, name, rate, path)]."""
    os.makedirs(d, exist_ok=True)
    files = []
    for name, args, text in VOICES:
        native = os.path.join(d, "espeak_%s_22050.wav" % name)
        run(["espeak-ng"] + args + ["-w", native, text])
        for rate in ESPEAK_RATES:
            path = os.path.join(d, "espeak_%s_%d.wav" % (name, rate))
            if rate != 22050:
                sox_convert(native, path, rate)
            files.append(("espeak", name, rate, path))
    for src in sorted(glob.glob(os.path.join(ALSA_DIR, "*.wav"))):
        base = os.path.splitext(os.path.basename(src))[0]
        group = "noise" if base == "Noise" else "alsa"
        for rate in ALSA_RATES:
            path = os.path.join(d, "alsa_%s_%d.wav" % (base, rate))
            sox_convert(src, path, rate)
            files.append((group, base, rate, path))
    return files


# ---- analyses ----

def read_wav(path):
    with wave.open(path, "rb") as w:
        if w.getnchannels() != 1 or w.getsampwidth() != 2:
            sys.exit("accuracy.py: %s: expected mono 16-bit" % path)
        return w.getframerate(), w.getnframes(), w.readframes(w.getnframes())


def write_padded(path, rate, frames, pad):
    before, after = pad
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(b"\0\0" * before + frames + b"\0\0" * after)


def praat_first_time(n_samples, rate, window, before=0):
    """Praat's first frame time (Sampled_shortTermAnalysis) for a file of
    n_samples with `before` of them prepended, in visemed's convention
    (original sample k at k / fs)."""
    dur = n_samples / rate
    n = int(math.floor((dur - window) / TIME_STEP)) + 1
    return 0.5 * dur - 0.5 * (n - 1) * TIME_STEP - (before + 0.5) / rate


def best_padding(n_samples, rate, window):
    """(prepend, append) zero samples so that Praat's frame grid falls on
    ours.  Appending moves Praat's grid by half a sample per sample within a
    5 ms range; prepending half a hop shifts that range."""
    best, best_err = (0, 0), 1.0
    for before in (0, int(round(0.5 * TIME_STEP * rate))):
        for after in range(0, int(math.ceil(2 * TIME_STEP * rate)) + 1):
            t1 = praat_first_time(n_samples + before + after, rate, window, before)
            x = (t1 - 0.5 * TIME_STEP) / TIME_STEP
            err = abs(x - round(x))
            if err < best_err - 1e-12:
                best, best_err = (before, after), err
    return best


def praat_analyse(path, work, script):
    rate, n, frames = read_wav(path)
    stem = os.path.join(work, "praat_" + os.path.basename(path)[:-4])
    pfile, ifile, out = stem + "_p.wav", stem + "_i.wav", stem + ".txt"
    ppad = best_padding(n, rate, PITCH_WINDOW)
    ipad = best_padding(n, rate, INTENSITY_WINDOW)
    write_padded(pfile, rate, frames, ppad)
    write_padded(ifile, rate, frames, ipad)
    run(["praat", "--run", script, pfile, ifile, out])
    pitch, inten = [], []
    with open(out) as f:
        for line in f:
            k = line.split()
            if k[0] == "P":
                pitch.append((float(k[1]) - (ppad[0] + 0.5) / rate, float(k[2])))
            elif k[0] == "I":
                inten.append((float(k[1]) - (ipad[0] + 0.5) / rate, float(k[2])))
    for name in (pfile, ifile, out):
        os.remove(name)
    return n / rate, pitch, inten


def visemed_analyse(visemed, path):
    rows = []
    lines = run([visemed, "analyse", path]).splitlines()
    if not lines or lines[0] != "time_s,f0_hz,voiced,intensity_db":
        sys.exit("accuracy.py: unexpected output from visemed analyse %s" % path)
    for line in lines[1:]:
        t, f0, v, db = line.split(",")
        rows.append((float(t), float(f0), v == "1", float(db)))
    return rows


# ---- comparison ----

class Stats:
    def __init__(self):
        self.frames = self.p_voiced = self.o_voiced = 0
        self.both = self.gross = self.up = self.down = self.vde = 0
        self.cents = 0.0
        self.fine_n = 0
        self.di_n = 0
        self.di_abs = self.di_sum = 0.0
        self.di_all_n = 0
        self.di_all = 0.0
        self.di_list = []
        self.max_offset = 0.0

    def add(self, o):
        for k, v in vars(o).items():
            if k == "max_offset":
                self.max_offset = max(self.max_offset, v)
            elif k == "di_list":
                self.di_list.extend(v)
            else:
                setattr(self, k, getattr(self, k) + v)

    def pct(self, a, b):
        return 100.0 * a / b if b else float("nan")

    def row(self):
        di = sorted(self.di_list)
        p95 = di[min(len(di) - 1, int(0.95 * len(di)))] if di else float("nan")
        return {
            "frames": self.frames,
            "pv": self.pct(self.p_voiced, self.frames),
            "ov": self.pct(self.o_voiced, self.frames),
            "gpe": self.pct(self.gross, self.both),
            "up": self.up, "down": self.down,
            "vde": self.pct(self.vde, self.frames),
            "fine": self.cents / self.fine_n if self.fine_n else float("nan"),
            "di": self.di_abs / self.di_n if self.di_n else float("nan"),
            "bias": self.di_sum / self.di_n if self.di_n else float("nan"),
            "p95": p95,
            "diall": self.di_all / self.di_all_n if self.di_all_n else float("nan"),
        }


def nearest(ours, t):
    n = int(round(t / TIME_STEP - 0.5))
    if 0 <= n < len(ours) and abs(ours[n][0] - t) <= 0.5 * TIME_STEP + 1e-6:
        return n
    return None


def compare(ours, pitch, inten, dump=None):
    s = Stats()
    for t, pf in pitch:
        n = nearest(ours, t)
        if n is None:
            continue
        s.max_offset = max(s.max_offset, abs(ours[n][0] - t))
        of, ov = ours[n][1], ours[n][2]
        pv = pf > 0.0
        s.frames += 1
        s.p_voiced += pv
        s.o_voiced += ov
        if pv != ov:
            s.vde += 1
        elif pv:
            s.both += 1
            if abs(of - pf) > 0.2 * pf:
                s.gross += 1
                if of > pf:
                    s.up += 1
                else:
                    s.down += 1
            else:
                s.cents += abs(1200.0 * math.log2(of / pf))
                s.fine_n += 1
        if dump is not None:
            dump.append("P %.5f %.3f %.3f\n" % (t, pf, of))
    for t, pdb in inten:
        n = nearest(ours, t)
        if n is None:
            continue
        s.max_offset = max(s.max_offset, abs(ours[n][0] - t))
        d = ours[n][3] - pdb
        s.di_all += abs(d)
        s.di_all_n += 1
        if pdb > INTENSITY_FLOOR_DB:
            s.di_n += 1
            s.di_abs += abs(d)
            s.di_sum += d
            s.di_list.append(abs(d))
        if dump is not None:
            dump.append("I %.5f %.3f %.3f\n" % (t, pdb, ours[n][3]))
    return s


HEADER = ("%-22s %5s %6s %6s %6s %6s %9s %6s %6s %6s %6s %6s %7s" %
          ("file", "rate", "frames", "Pv%", "Ov%", "GPE%", "(up/dn)", "VDE%", "fine c",
           "dI dB", "bias", "p95", "dIall"))


def fmt_row(label, rate, r):
    return ("%-22.22s %5s %6d %6.1f %6.1f %6.2f %9s %6.2f %6.1f %6.3f %+6.3f %6.3f %7.3f" %
            (label, rate, r["frames"], r["pv"], r["ov"], r["gpe"], "%d/%d" % (r["up"], r["down"]),
             r["vde"], r["fine"], r["di"], r["bias"], r["p95"], r["diall"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--visemed", default=DEFAULT_VISEMED, help="visemed binary")
    ap.add_argument("--keep", metavar="DIR", help="generate the material in DIR and keep it")
    ap.add_argument("--dump", metavar="DIR", help="write per-frame comparisons to DIR")
    ap.add_argument("--make-corpus", metavar="DIR",
                    help="only generate the material into DIR and exit")
    a = ap.parse_args()

    for tool in ("espeak-ng", "sox", "praat"):
        if not shutil.which(tool):
            sys.exit("accuracy.py: %s not found" % tool)
    if a.make_corpus:
        for f in make_corpus(a.make_corpus):
            print(f[3])
        return 0
    if not os.access(a.visemed, os.X_OK):
        sys.exit("accuracy.py: %s is not executable (build first: ninja -C build)" % a.visemed)

    tmp = tempfile.mkdtemp(prefix="visemed-accuracy-")
    try:
        work = a.keep or tmp
        files = make_corpus(work)
        script = os.path.join(tmp, "analyse.praat")
        with open(script, "w") as f:
            f.write(PRAAT_SCRIPT)
        if a.dump:
            os.makedirs(a.dump, exist_ok=True)

        print("visemed analyse vs Praat %s" % run(["praat", "--version"]).strip())
        print("To Pitch (ac) 0.01 75 15 no 0.03 0.45 0.01 0.35 0.14 600; "
              "To Intensity 75 0.01 yes")
        print("dI: frames with Praat intensity > %.0f dB; dIall: all frames\n" %
              INTENSITY_FLOOR_DB)
        print(HEADER)
        groups = {}
        max_offset = 0.0
        for group, name, rate, path in files:
            ours = visemed_analyse(a.visemed, path)
            _dur, pitch, inten = praat_analyse(path, tmp, script)
            dump = [] if a.dump else None
            s = compare(ours, pitch, inten, dump)
            if dump is not None:
                with open(os.path.join(a.dump, os.path.basename(path)[:-4] + ".txt"), "w") as f:
                    f.writelines(dump)
            max_offset = max(max_offset, s.max_offset)
            print(fmt_row("%s %s" % (group, name), str(rate), s.row()))
            sys.stdout.flush()
            for key in ((group, rate), (group, "all"), ("speech" if group != "noise" else
                                                         "noise", rate),
                        ("speech" if group != "noise" else "noise", "all")):
                groups.setdefault(key, Stats()).add(s)

        print("\npooled over files (frame-weighted):")
        print(HEADER)
        order = [("espeak", r) for r in ESPEAK_RATES] + [("espeak", "all")]
        order += [("alsa", r) for r in ALSA_RATES] + [("alsa", "all")]
        order += [("speech", r) for r in sorted(set(ESPEAK_RATES + ALSA_RATES))]
        order += [("speech", "all"), ("noise", "all")]
        for key in order:
            if key in groups:
                print(fmt_row("%s" % key[0], str(key[1]), groups[key].row()))
        print("\nlargest |Praat frame time - visemed frame time| over matched frames: %.2f us" %
              (1e6 * max_offset))

        tot = groups[("speech", "all")].row()
        print("\ntargets over all speech (espeak + alsa, all rates):")
        for label, val, target in (("GPE", tot["gpe"], GPE_TARGET),
                                   ("voicing disagreement", tot["vde"], VDE_TARGET),
                                   ("mean |dI| (Praat > 30 dB)", tot["di"], DI_TARGET)):
            unit = "dB" if "dI" in label else "%"
            print("  %-28s %6.2f %-2s (target <= %g %s): %s" %
                  (label, val, unit, target, unit, "met" if val <= target else "MISSED"))
        print("\nPv%/Ov%: frames voiced by Praat / visemed; GPE (up/dn): gross errors with "
              "visemed above / below Praat;\nfine c: mean |F0 difference| in cents without "
              "gross errors; p95: 95th percentile of |dI|; bias: visemed - Praat.")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
