#!/usr/bin/python3
"""Writes the generated part of the fuzz seed corpus, tests/fuzz/corpus/:
phoneme symbols of every alphabet, TextGrids (long and short, as the
Montreal Forced Aligner writes them) and session message sequences in the
operation format of fuzz_session.c.  The real files beside them
(config/visemed.json, config/model.json, espeak-ng's phoneme lines) are
copied by hand; crashing inputs the fuzzers found are kept as found-*."""
import math
import os
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from textgrid import textgrid_long, textgrid_short  # noqa: E402  (tests/textgrid.py)

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def write(harness, name, data):
    d = os.path.join(HERE, harness)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


# phoneme: first byte the alphabet (sampa, xsampa, arpabet, ipa, espeak)
SYMBOLS = {0: ["h", "@", "@U", "tS", "_", "aI"], 1: ["r\\", "{", "3`", "@`"],
           2: ["HH", "AH0", "OW1", "sil", "spn"], 3: ["ə", "ˈəʊ", "tʃ", "ɹ", "aː"],
           4: ["h", "@", "l", "oU", "'a", "_:", "3:"]}
for a, syms in SYMBOLS.items():
    for i, s in enumerate(syms):
        write("phoneme", f"a{a}-{i}", bytes([a]) + s.encode())
write("phoneme", "name-arpabet", b"\x00arpabet")
write("phoneme", "name-diphthong", b"\x00diphthong")

FIG1 = [("", 0.0, 0.1), ("h", 0.1, 0.18), ("@", 0.18, 0.26), ("l", 0.26, 0.34),
        ("@U", 0.34, 0.6), ("", 0.6, 0.8)]
WORDS = [("", 0.0, 0.1), ("hello", 0.1, 0.6), ("", 0.6, 0.8)]


mfa = [("words", WORDS, False), ("phones", FIG1, False)]
write("phoneme-file", "mfa-long.TextGrid", textgrid_long(mfa, 0.8))
write("phoneme-file", "mfa-short.TextGrid", textgrid_short(mfa, 0.8))
write("phoneme-file", "points.TextGrid",
      textgrid_long([("marks", [(0.2, "a"), (0.5, "b")], True), ("segments", FIG1, False)], 0.8))
write("phoneme-file", "fig1.jsonl", "".join(
    f'{{"p": "{s or "_"}", "start": {a}, "end": {b}}}\n' for s, a, b in FIG1))


# session: operations of fuzz_session.c
def text(conn, msg):
    return ("A" if conn == 0 else "B").encode() + msg.encode() + b"\n"


def audio(conn, pcm, first=True, last=True):
    return ((b"a" if conn == 0 else b"b") + bytes([first | last << 1]) +
            struct.pack("<H", len(pcm)) + pcm)


def ticks(n, step=8):  # step * 2 ms each
    return b"".join(b"t" + bytes([step]) for _ in range(n))


def tone(n, rate=16000, f0=140.0, fmt="<h"):
    v = [5000 * math.sin(2 * math.pi * f0 * i / rate) for i in range(n)]
    return b"".join(struct.pack(fmt, int(x) if fmt == "<h" else x / 32768) for x in v)


HELLO = ('{"type":"phonemes","alphabet":"sampa","items":[{"p":"h","start":0.10,"end":0.18},'
         '{"p":"@","start":0.18,"end":0.26},{"p":"l","start":0.26,"end":0.34},'
         '{"p":"@U","start":0.34,"end":0.60}]}')
START = '{"type":"start","sample_rate":16000,"encoding":"s16le","phonemes":"client"}'
pcm = tone(1600)
write("session", "hello-realtime",
      text(0, START) + text(0, HELLO) + audio(0, pcm[:1600], True, False) +
      audio(0, pcm[1600:], False, True) + ticks(20) + text(0, '{"type":"end"}') + ticks(10))
write("session", "asap-two-conns",
      text(1, '{"type":"hello"}') +
      text(0, '{"type":"start","sample_rate":8000,"encoding":"f32le","pacing":"asap",'
              '"lookahead_ms":40,"voice":"female","emotion":"happy","frames":false}') +
      text(0, HELLO.replace('"sampa"', '"xsampa"')) + b"p" + audio(0, tone(800, 8000, 200, "<f")) +
      b"x" + b"q" + b"x" + text(0, '{"type":"emotion","emotion":"sad","at":0.2}') +
      text(0, '{"type":"end"}') + ticks(4))
write("session", "errors",
      text(0, "not json") + text(0, "{}") + text(0, '{"type":"end"}') + audio(0, b"\x01\x02\x03") +
      text(0, '{"type":"start","sample_rate":4000,"encoding":"s16le"}') +
      text(0, '{"type":"start","sample_rate":16000,"encoding":"s16le","phonemes":"recognize"}') +
      text(0, START) + text(1, HELLO) +
      text(0, '{"type":"phonemes","alphabet":"ipa","items":[{"p":"ə","start":-1,"end":0.2},'
              '{"p":"zzz","start":0.3,"end":0.4},{"p":"a","start":0.35,"end":0.38},'
              '{"p":"ˈəʊ","start":0.5,"end":0.4},{"p":"k","start":99,"end":100}]}') +
      audio(0, b"\x01\x02\x03") + b"E" + b"d" + ticks(3) + b"T\x40" + b"T\xff")
write("session", "arpabet-restart",
      text(0, START) + text(0, '{"type":"phonemes","alphabet":"arpabet","items":['
                               '{"p":"HH","start":0.0,"end":0.05},{"p":"AH0","start":0.05,'
                               '"end":0.1},{"p":"L","start":0.1,"end":0.15},'
                               '{"p":"OW1","start":0.15,"end":0.3}]}') +
      audio(0, pcm) + ticks(6) + b"u\x08" + text(1, START) + text(0, START) + audio(0, pcm) +
      b"d" + ticks(5) + b"e")
