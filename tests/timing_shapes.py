"""Timing files in the published shapes of TTS engines and aligners, made
from espeak-ng's own phoneme events (visemed say's phonemes.jsonl), so that
the speech they describe is real: Amazon Polly speech marks, Azure Speech
viseme and word-boundary events, Whisper-style words, an ElevenLabs
character alignment and a Montreal Forced Aligner multi-speaker TextGrid.
Shared by test_cli_render.py and test_formats.py."""
import json

from textgrid import textgrid_long  # the same directory (tests/)

# The sentence the files describe and its words' phone counts in espeak-ng's
# en-us events (b 0 b | m E t | p a m | b aI | D @2 | m a p): words are
# rebuilt from the phoneme events by these counts.
TEXT = "Bob met Pam by the map"
WORD_PHONES = [3, 3, 3, 2, 2, 3]
BILABIALS = ("p", "b", "m")

# espeak-ng en-us mnemonics -> Polly's visemes (Polly's en-US table)
POLLY = {"b": "p", "p": "p", "m": "p", "t": "t", "d": "t", "n": "t", "S": "S", "Z": "S",
         "tS": "S", "dZ": "S", "T": "T", "D": "T", "f": "f", "v": "f", "k": "k", "g": "k",
         "N": "k", "h": "k", "i": "i", "i:": "i", "I": "i", "I2": "i", "j": "i", "r": "r",
         "s": "s", "z": "s", "u:": "u", "U": "u", "w": "u", "@": "@", "@2": "@", "3": "@",
         "a": "a", "aa": "a", "aI": "a", "aU": "a", "A:": "a", "0": "a", "eI": "e", "E": "E",
         "3:": "E", "V": "E", "oU": "o", "O:": "O", "O": "O", "OI": "O", "l": "l"}
# espeak-ng en-us mnemonics -> Azure's viseme ids (its en-US table)
AZURE = {"b": 21, "p": 21, "m": 21, "t": 19, "d": 19, "n": 19, "S": 16, "Z": 16, "tS": 16,
         "dZ": 16, "T": 17, "D": 17, "f": 18, "v": 18, "k": 20, "g": 20, "N": 20, "h": 12,
         "i": 6, "i:": 6, "I": 6, "I2": 6, "j": 6, "r": 13, "s": 15, "z": 15, "u:": 7,
         "U": 4, "w": 7, "@": 1, "@2": 1, "3": 1, "a": 1, "aa": 1, "V": 1, "aI": 11, "aU": 9,
         "A:": 2, "0": 2, "eI": 4, "E": 4, "3:": 5, "oU": 8, "O:": 3, "O": 3, "OI": 10,
         "l": 14}


def read_phonemes(p):
    with open(p) as f:
        return [json.loads(x) for x in f if x.strip()]


def speech(phonemes):
    """The phonemes that are not pauses."""
    return [x for x in phonemes if not x["p"].startswith("_")]


def words(phonemes):
    """[(word, start_s, end_s)] from the phoneme events by WORD_PHONES."""
    sp = speech(phonemes)
    assert len(sp) == sum(WORD_PHONES), \
        f"espeak-ng gave {[x['p'] for x in sp]}, not {sum(WORD_PHONES)} phones for {TEXT!r}"
    out, i = [], 0
    for w, n in zip(TEXT.split(), WORD_PHONES):
        out.append((w, sp[i]["start"], sp[i + n - 1]["end"]))
        i += n
    return out


def bilabial_marks(phonemes):
    """The (start_s, end_s) of each p, b, m: where the lips must close."""
    return [(x["start"], x["end"]) for x in phonemes if x["p"] in BILABIALS]


def polly(phonemes, with_words=True):
    """Polly speech marks (JSON lines): a sentence mark, word marks and
    viseme marks in time order, times in whole ms, as Polly writes them."""
    marks = [{"time": 0, "type": "sentence", "start": 0, "end": len(TEXT), "value": TEXT}]
    pos = 0
    if with_words:
        for w, s, _ in words(phonemes):
            b = TEXT.index(w, pos)
            pos = b + len(w)
            marks.append({"time": round(s * 1e3), "type": "word", "start": b, "end": pos,
                          "value": w})
    for x in phonemes:
        v = "sil" if x["p"].startswith("_") else POLLY[x["p"]]
        marks.append({"time": round(x["start"] * 1e3), "type": "viseme", "value": v})
    marks.sort(key=lambda m: (m["time"], m["type"] != "sentence", m["type"] != "word"))
    return "".join(json.dumps(m) + "\n" for m in marks)


def polly_words(phonemes):
    """Polly word marks only (speech marks requested as ["word"])."""
    out = []
    pos = 0
    for w, s, _ in words(phonemes):
        b = TEXT.index(w, pos)
        pos = b + len(w)
        out.append(json.dumps({"time": round(s * 1e3), "type": "word", "start": b, "end": pos,
                               "value": w}) + "\n")
    return "".join(out)


def azure(phonemes):
    """Azure viseme events as JSON lines (AudioOffset in 100 ns ticks),
    ending with viseme 0 as the service does."""
    ev = [{"VisemeId": 0 if x["p"].startswith("_") else AZURE[x["p"]],
           "AudioOffset": round(x["start"] * 1e7)} for x in phonemes]
    ev.append({"VisemeId": 0, "AudioOffset": round(phonemes[-1]["end"] * 1e7)})
    return "".join(json.dumps(e) + "\n" for e in ev)


def azure_words(phonemes):
    """Azure word-boundary events with the SDK's property names."""
    out, pos = [], 0
    for w, s, e in words(phonemes):
        b = TEXT.index(w, pos)
        pos = b + len(w)
        out.append(json.dumps({"AudioOffset": round(s * 1e7), "Duration": round((e - s) * 1e7),
                               "Text": w, "TextOffset": b, "WordLength": len(w),
                               "BoundaryType": "Word"}) + "\n")
    return "".join(out)


def whisper(phonemes):
    """openai-whisper's --word_timestamps JSON: segments with words."""
    ws = [{"word": " " + w, "start": round(s, 2), "end": round(e, 2), "probability": 0.9}
          for w, s, e in words(phonemes)]
    return json.dumps({"text": " " + TEXT, "language": "en",
                       "segments": [{"id": 0, "start": ws[0]["start"], "end": ws[-1]["end"],
                                     "text": " " + TEXT, "words": ws}]}, indent=2)


def word_lines(phonemes):
    """Plain {"word", "start", "end"} JSON lines (aligners)."""
    return "".join(json.dumps({"word": w, "start": round(s, 3), "end": round(e, 3)}) + "\n"
                   for w, s, e in words(phonemes))


def elevenlabs(phonemes):
    """ElevenLabs' with-timestamps response: characters spread over their
    words' intervals, spaces between words."""
    chars, st, en = [], [], []
    ws = words(phonemes)
    for i, (w, s, e) in enumerate(ws):
        d = (e - s) / len(w)
        for k, c in enumerate(w):
            chars.append(c)
            st.append(round(s + k * d, 3))
            en.append(round(s + (k + 1) * d, 3))
        if i + 1 < len(ws):
            chars.append(" ")
            st.append(round(e, 3))
            en.append(round(ws[i + 1][1], 3))
    return json.dumps({"audio_base64": "",
                       "alignment": {"characters": chars, "character_start_times_seconds": st,
                                     "character_end_times_seconds": en}})


def mfa_textgrid(phonemes, duration_s):
    """A Montreal Forced Aligner TextGrid of a two-speaker corpus (tiers
    "speaker1 - words", "speaker1 - phones", then speaker2's, empty),
    ARPAbet-free: the phones in espeak mnemonics, times to 3 decimals as
    some tools round them (so the intervals overlap or leave gaps under
    1 ms)."""
    ph = []
    for x in phonemes:
        if x["end"] <= x["start"]:
            continue
        # rounded independently, as a tool printing 3 decimals does
        ph.append(("" if x["p"].startswith("_") else x["p"], round(x["start"] + 0.0004, 3),
                   round(x["end"] - 0.0004, 3)))
    wd = [(w, round(s, 3), round(e, 3)) for w, s, e in words(phonemes)]
    empty = [("", 0, duration_s)]
    return textgrid_long([("speaker1 - words", wd, False), ("speaker1 - phones", ph, False),
                          ("speaker2 - words", empty, False),
                          ("speaker2 - phones", empty, False)], duration_s)
