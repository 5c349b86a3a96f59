#!/usr/bin/python3
"""Trains the spectral recogniser (src/core/recognise_spectral.c) and writes
its weights, config/spectral.json.

    scripts/train-spectral.py [--work DIR] [--out config/spectral.json]

Needs espeak-ng (through `visemed say`), sox and python3-numpy.  The
material: sentences of the licence texts every Debian system has
(/usr/share/common-licenses), spoken by espeak-ng voices that the
recognition benchmark does NOT use (bench/recognition_corpus.sh speaks with
en-us, en, en+f3, en+m3, en-us+f2; those stay unseen), at random rates and
pitches, each also at 8 kHz and with white noise.  The labels: the class of
the model's viseme (config/model.json) that espeak-ng's own phoneme events
give each 10 ms frame.

The front end, here and in C alike (the C code follows this file):
pre-emphasis 0.97; a 25 ms Hamming window every 10 ms at the audio's own
rate, zero-padded to a power of two; power spectrum; 26 triangular mel
filters from 130 to 6800 Hz (above a low rate's Nyquist frequency they see
nothing, as in training); log (+1e-10); DCT-II to 13 cepstra; a causal
running mean subtracted, seeded with the training mean as 100 frames; the
frames k-3 .. k+3 and the delta (c[k+1] - c[k-1]) / 2 side by side (104
values, the edges repeated); standardised.  The network: 104 -> 96 ReLU ->
16 softmax.  Decisions: the probabilities averaged over 5 frames, the most
likely class per frame, runs shorter than 30 ms merged into the one before.
Deterministic: seeds are fixed, so the same packages give the same file.
"""
import argparse
import glob
import json
import os
import random
import re
import subprocess
import sys
import wave

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

TRAIN_VOICES = ["en-gb-scotland", "en-us-nyc", "en+f4", "en+m7", "en-gb-x-rp", "en-029",
                "en+klatt", "en-us+m2", "en+f2", "en-gb-x-gbclan", "en+m1", "en-us+f5"]
SENTENCES = 150
HOP_S, WIN_S, PREEMPH = 0.01, 0.025, 0.97
N_MEL, LOW_HZ, HIGH_HZ, N_CEP = 26, 130.0, 6800.0, 13
CONTEXT, CMN_PRIOR_FRAMES = 3, 100.0
HIDDEN, EPOCHS, BATCH, LR, L2 = 96, 12, 256, 1e-3, 1e-4
SMOOTH_FRAMES, MIN_SEGMENT_S = 2, 0.03

# The output classes: the default model's visemes, each named by an
# ARPAbet phone the pipeline maps back to it.
ARPABET = {"sil": "SIL", "AHH": "AA", "EHH": "EH", "IEE": "IY", "OHH": "AO", "UUU": "UW",
           "W": "W", "MBP": "M", "FV": "F", "TH": "TH", "TD": "T", "SZ": "S", "SHCH": "SH",
           "GK": "K", "L": "L", "R": "R"}


def read_model():
    text = open(os.path.join(ROOT, "config", "model.json")).read()
    m = json.loads(re.sub(r"//[^\n]*", "", text))
    return [v["name"] for v in m["visemes"]], m["phonemes"]


VISEMES, PHONEMES = read_model()


def viseme_of(symbol, frac):
    """The model's viseme for an espeak-ng phoneme (second half of a
    diphthong past its middle); what the model lacks, by its first letter."""
    p = symbol.strip("',%=!")
    if not p or p.startswith("_"):
        return "sil"
    for cand in (p, p.rstrip(":"), p[:2], p[:1]):
        if cand in PHONEMES:
            v = PHONEMES[cand]
            return (v[0] if frac < 0.5 else v[1]) if isinstance(v, list) else v
    for letters, v in (("aAV@{6", "AHH"), ("eE3", "EHH"), ("iIj1", "IEE"), ("oO0Q", "OHH"),
                       ("uUy", "UUU")):
        if p[0] in letters:
            return v
    return "TD"


# ---- the front end ----

def read_wav(path):
    with wave.open(path) as w:
        assert w.getsampwidth() == 2 and w.getnchannels() == 1, path
        rate = w.getframerate()
        x = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(np.float64)
    return x / 32768.0, rate


def mel(f):
    return 2595.0 * np.log10(1.0 + f / 700.0)


def mel_inv(m):
    return 700.0 * (10.0 ** (m / 2595.0) - 1.0)


def cepstra(x, rate):
    """(frames x 13 cepstra, frame centre times)."""
    hop, win = int(round(rate * HOP_S)), int(round(rate * WIN_S))
    nfft = 1 << (win - 1).bit_length()
    y = np.append(x[:1], x[1:] - PREEMPH * x[:-1])
    n = max(0, (len(y) - win) // hop + 1)
    frames = y[np.arange(win)[None, :] + hop * np.arange(n)[:, None]] * np.hamming(win)
    power = np.abs(np.fft.rfft(frames, nfft)) ** 2
    edges = mel_inv(np.linspace(mel(LOW_HZ), mel(HIGH_HZ), N_MEL + 2))
    f = np.fft.rfftfreq(nfft, 1.0 / rate)
    bank = np.stack([np.clip(np.minimum((f - edges[i]) / (edges[i + 1] - edges[i]),
                                        (edges[i + 2] - f) / (edges[i + 2] - edges[i + 1])),
                             0.0, None) for i in range(N_MEL)])
    logmel = np.log(power @ bank.T + 1e-10)
    dct = np.cos(np.pi * np.arange(N_CEP)[:, None] * (np.arange(N_MEL)[None, :] + 0.5) / N_MEL)
    return logmel @ dct.T, (np.arange(n) * hop + win / 2.0) / rate


def normalise(c, prior):
    """The causal running mean, seeded with the prior as CMN_PRIOR_FRAMES."""
    k = np.arange(1, len(c) + 1)[:, None]
    return c - (np.cumsum(c, axis=0) + CMN_PRIOR_FRAMES * prior) / (k + CMN_PRIOR_FRAMES)


def stack(c):
    n = len(c)
    pad = np.pad(c, ((CONTEXT, CONTEXT), (0, 0)), mode="edge")
    parts = [pad[CONTEXT + d:CONTEXT + d + n] for d in range(-CONTEXT, CONTEXT + 1)]
    parts.append((pad[CONTEXT + 1:CONTEXT + 1 + n] - pad[CONTEXT - 1:CONTEXT - 1 + n]) / 2.0)
    return np.concatenate(parts, axis=1)


# ---- material ----

def sentences():
    text = " ".join(open(f, errors="replace").read()
                    for f in sorted(glob.glob("/usr/share/common-licenses/*")) if os.path.isfile(f))
    out = []
    for s in re.split(r"(?<=[.;:])\s+", text):
        s = re.sub(r"\s+", " ", s.strip())
        if 40 < len(s) < 160 and not re.search(r"[0-9<>()\"/@_=*#|\[\]{}]", s) and s not in out:
            out.append(s)
    return out


def make_material(work, visemed):
    rng = random.Random(7)
    texts = sentences()
    rng.shuffle(texts)
    items = []
    for i, text in enumerate(texts[:SENTENCES]):
        d = os.path.join(work, f"{i:03d}")
        voice = TRAIN_VOICES[i % len(TRAIN_VOICES)]
        speed, pitch = rng.choice([130, 150, 175, 200, 230, 260]), rng.randint(20, 85)
        if not os.path.exists(os.path.join(d, "phonemes.jsonl")):
            os.makedirs(d, exist_ok=True)
            subprocess.run([visemed, "say", "--tts-voice", voice, "--speed", str(speed),
                            "--pitch", str(pitch), text, "-o", d], check=True,
                           capture_output=True)
            wav = os.path.join(d, "speech.wav")
            subprocess.run(["sox", "-q", wav, "-r", "8000", os.path.join(d, "speech-8000.wav")],
                           check=True)
            noise = subprocess.run(["sox", "-q", "-R", wav, "-p", "synth", "whitenoise", "vol",
                                    "0.02"], check=True, capture_output=True).stdout
            subprocess.run(["sox", "-q", "-m", wav, "-", os.path.join(d, "speech-noise.wav")],
                           input=noise, check=True)
        items.append(d)
    return items


def labelled(d):
    """(cepstra, labels) of each version of item d."""
    phonemes = [json.loads(x) for x in open(os.path.join(d, "phonemes.jsonl")) if x.strip()]
    for name in ("speech.wav", "speech-8000.wav", "speech-noise.wav"):
        x, rate = read_wav(os.path.join(d, name))
        c, t = cepstra(x, rate)
        lab = np.zeros(len(t), dtype=int)
        j = 0
        for k, tk in enumerate(t):
            while j < len(phonemes) - 1 and phonemes[j]["end"] <= tk:
                j += 1
            p = phonemes[j]
            if p["start"] <= tk < p["end"]:
                frac = (tk - p["start"]) / max(1e-6, p["end"] - p["start"])
                lab[k] = VISEMES.index(viseme_of(p["p"], frac))
        yield c, lab


# ---- training ----

def train(x, y, n_out):
    rng = np.random.RandomState(1)
    w1 = rng.randn(x.shape[1], HIDDEN) * np.sqrt(2.0 / x.shape[1])
    b1 = np.zeros(HIDDEN)
    w2 = rng.randn(HIDDEN, n_out) * np.sqrt(1.0 / HIDDEN)
    b2 = np.zeros(n_out)
    params = [w1, b1, w2, b2]
    m = [np.zeros_like(p) for p in params]
    v = [np.zeros_like(p) for p in params]
    step = 0
    for epoch in range(EPOCHS):
        order = rng.permutation(len(x))
        loss = 0.0
        for i in range(0, len(x), BATCH):
            b = order[i:i + BATCH]
            xb, yb = x[b], y[b]
            h = np.maximum(0.0, xb @ w1 + b1)
            z = h @ w2 + b2
            z -= z.max(axis=1, keepdims=True)
            p = np.exp(z)
            p /= p.sum(axis=1, keepdims=True)
            loss -= np.log(p[np.arange(len(yb)), yb] + 1e-12).sum()
            g = p
            g[np.arange(len(yb)), yb] -= 1.0
            g /= len(yb)
            gh = g @ w2.T
            gh[h <= 0] = 0.0
            grads = [xb.T @ gh + L2 * w1, gh.sum(axis=0), h.T @ g + L2 * w2, g.sum(axis=0)]
            step += 1
            for k, (par, gr) in enumerate(zip(params, grads)):
                m[k] = 0.9 * m[k] + 0.1 * gr
                v[k] = 0.999 * v[k] + 0.001 * gr * gr
                par -= LR * (m[k] / (1 - 0.9 ** step)) / (np.sqrt(v[k] / (1 - 0.999 ** step)) + 1e-8)
        print(f"epoch {epoch + 1}/{EPOCHS}: loss {loss / len(x):.4f}", file=sys.stderr)
    return params


def rounded(a, digits=7):
    return [float(f"{v:.{digits}g}") for v in np.asarray(a).ravel()]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="/tmp/visemed-train-spectral")
    ap.add_argument("--out", default=os.path.join(ROOT, "config", "spectral.json"))
    ap.add_argument("--visemed", default=os.path.join(ROOT, "build", "src", "visemed"))
    args = ap.parse_args()
    items = make_material(args.work, args.visemed)
    ceps, labels = [], []
    for d in items:
        for c, lab in labelled(d):
            ceps.append(c)
            labels.append(lab)
    prior = np.concatenate(ceps).mean(axis=0)
    x = np.concatenate([stack(normalise(c, prior)) for c in ceps])
    y = np.concatenate(labels)
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-6
    print(f"{len(items)} utterances x 3 versions, {len(x)} frames of {x.shape[1]} values",
          file=sys.stderr)
    w1, b1, w2, b2 = train((x - mean) / std, y, len(VISEMES))
    out = {
        "about": "weights of visemed's spectral recogniser, made by scripts/train-spectral.py "
                 "(do not edit; run the script again)",
        "voices": TRAIN_VOICES,
        "front_end": {"hop_s": HOP_S, "window_s": WIN_S, "preemphasis": PREEMPH,
                      "mel_filters": N_MEL, "low_hz": LOW_HZ, "high_hz": HIGH_HZ,
                      "cepstra": N_CEP, "context": CONTEXT,
                      "cmn_prior_frames": CMN_PRIOR_FRAMES},
        "decisions": {"smooth_frames": SMOOTH_FRAMES, "min_segment_s": MIN_SEGMENT_S},
        "classes": [ARPABET[v] for v in VISEMES],
        "cmn_prior": rounded(prior),
        "mean": rounded(mean),
        "std": rounded(std),
        "hidden": HIDDEN,
        "w1": rounded(w1), "b1": rounded(b1), "w2": rounded(w2), "b2": rounded(b2),
    }
    with open(args.out, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
