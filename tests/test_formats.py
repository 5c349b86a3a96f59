"""Timings of TTS engines and aligners through a real socket: the
`phonemes` message's "format" (polly, azure, words) with the records of
tests/timing_shapes.py, made from espeak-ng speech.  Each utterance's
frames equal `visemed render --format json` of the same file and close the
lips at every p, b, m; bad records get one error each and the good ones
are kept."""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402
import timing_shapes  # noqa: E402

from serve_util import Client, Daemon, arun, note, start_msg  # noqa: E402
from test_serve import assert_same_frames, run, send_audio  # noqa: E402

# HAVE_SAY: a build with espeak-ng (visemed say, words' pronunciations)
HAVE_SAY = "\n  say " in run("--help").stdout
NAMES = ["sil", "AHH", "EHH", "IEE", "OHH", "UUU", "W", "MBP", "FV", "TH", "TD", "SZ",
         "SHCH", "GK", "L", "R"]


def records(fmt, text):
    """The records a file holds, as a `phonemes` message's items."""
    text = text.strip()
    if text.startswith("{") and "\n{" not in text:
        doc = json.loads(text)
        if "segments" in doc:
            return [w for s in doc["segments"] for w in s["words"]]
        if "alignment" in doc:
            return [doc["alignment"]]
        return [doc]
    return [json.loads(x) for x in text.splitlines() if x.strip()]


def rendered(sp, name, text):
    p = os.path.join(sp.dir, name)
    with open(p, "w") as f:
        f.write(text)
    r = run("render", "--format", "json", sp.wav, p)
    assert r.returncode == 0 and not r.stderr, (name, r.stderr)
    return [m for m in map(json.loads, r.stdout.splitlines()) if m["type"] == "frame"]


def lips_close(frames, ph, what):
    mbp = NAMES.index("MBP")
    bad = []
    for a, b in timing_shapes.bilabial_marks(ph):
        win = [f for f in frames if a - 0.04 <= f["t"] <= b + 0.04]
        if not any(f["w"][mbp] >= 0.5 and max(f["w"]) == f["w"][mbp] for f in win):
            bad.append(f"{a:.3f}-{b:.3f} s")
    assert not bad, f"{what}: the lips do not close at {bad}"


async def one_utterance(d, session, fmt, items, rate, pcm, chunks=1):
    c = await Client.open(d.url(session), session)
    await c.send(start_msg(rate, "asap"))
    await c.next("ready")
    step = max(1, -(-len(items) // chunks))
    for i in range(0, len(items), step):
        await c.send({"type": "phonemes", "format": fmt, "items": items[i:i + step]})
    await send_audio(c, pcm, rate)
    await c.send({"type": "end"})
    await c.next("ended", timeout=60)
    await c.close()
    return c


def test_formats_through_a_socket():
    if not HAVE_SAY:
        raise tap.Skip("this build has no espeak-ng")
    from test_serve import Speech
    sp = Speech("formats", timing_shapes.TEXT)
    ph = timing_shapes.read_phonemes(sp.jsonl)
    shapes = [
        ("polly", "polly.jsonl", timing_shapes.polly(ph), 1),
        ("polly", "polly-split.jsonl", timing_shapes.polly(ph, with_words=False), 3),
        ("polly", "polly-words.jsonl", timing_shapes.polly_words(ph), 1),
        ("azure", "azure.jsonl", timing_shapes.azure(ph), 2),
        ("azure", "azure-words.jsonl", timing_shapes.azure_words(ph), 1),
        ("words", "whisper.json", timing_shapes.whisper(ph), 1),
        ("words", "words.jsonl", timing_shapes.word_lines(ph), 2),
        ("words", "elevenlabs.json", timing_shapes.elevenlabs(ph), 1),
    ]

    async def main(d):
        for k, (fmt, name, text, chunks) in enumerate(shapes):
            want = rendered(sp, name, text)
            c = await one_utterance(d, f"fmt-{k}", fmt, records(fmt, text), sp.rate, sp.pcm,
                                    chunks)
            assert not c.errors(), (name, c.errors())
            fr = c.frames()
            assert len(fr) == len(want), (name, len(fr), len(want))
            assert_same_frames(fr, want, f"{name} in {chunks} message(s)")
            lips_close(fr, ph, name)
        note(f"{len(shapes)} timing files through a socket: frames equal render's, lips "
             f"closed at {len(timing_shapes.bilabial_marks(ph))} bilabials each")

    with Daemon() as d:
        arun(main(d), timeout=200)


def test_bad_records_through_a_socket():
    if not HAVE_SAY:
        raise tap.Skip("this build has no espeak-ng")
    from test_serve import Speech
    sp = Speech("formats-bad", timing_shapes.TEXT)
    ph = timing_shapes.read_phonemes(sp.jsonl)
    polly = records("polly", timing_shapes.polly(ph, with_words=False))
    azure = records("azure", timing_shapes.azure(ph))
    words = records("words", timing_shapes.word_lines(ph))

    async def main(d):
        # a mark out of order (item 6), a negative time (item 3), an
        # unknown viseme (item 9): one error each, the rest kept
        bad = list(polly)
        bad[5], bad[6] = bad[6], bad[5]
        bad.insert(3, {"time": -20, "type": "viseme", "value": "p"})
        bad.insert(9, {"time": bad[8]["time"], "type": "viseme", "value": "Q"})
        c = await one_utterance(d, "bad-polly", "polly", bad, sp.rate, sp.pcm)
        errs = [(e["code"], e["message"]) for e in c.errors()]
        assert len(errs) == 3, errs
        assert errs[0][0] == "bad_time" and "item 3" in errs[0][1], errs
        assert any(code == "bad_time" and "time order" in m for code, m in errs), errs
        assert any(code == "bad_field" and "unknown Polly viseme 'Q'" in m for code, m in errs), errs
        lips_close(c.frames(), [x for i, x in enumerate(ph) if i not in (5, 6)], "bad polly")
        # Azure: an unknown id and a negative offset
        bad = list(azure)
        bad.insert(2, {"VisemeId": 99, "AudioOffset": bad[1]["AudioOffset"]})
        bad.insert(4, {"VisemeId": 21, "AudioOffset": -1})
        c = await one_utterance(d, "bad-azure", "azure", bad, sp.rate, sp.pcm)
        errs = [(e["code"], e["message"]) for e in c.errors()]
        assert [x[0] for x in errs] == ["bad_field", "bad_time"], errs
        assert "item 2" in errs[0][1] and "99" in errs[0][1], errs
        lips_close(c.frames(), ph, "bad azure")
        # words: an empty word, one with no times, a format that is not one
        bad = list(words)
        bad.insert(1, {"word": "", "start": 0.2, "end": 0.3})
        bad.insert(3, {"word": "x"})
        c = await one_utterance(d, "bad-words", "words", bad, sp.rate, sp.pcm)
        errs = [(e["code"], e["message"]) for e in c.errors()]
        assert len(errs) == 2 and "item 1" in errs[0][1] and "empty word" in errs[0][1], errs
        assert "item 3" in errs[1][1] and "numbers" in errs[1][1], errs
        lips_close(c.frames(), ph, "bad words")
        c = await Client.open(d.url("bad-format"), "bad-format")
        await c.send(start_msg(sp.rate, "asap"))
        await c.next("ready")
        await c.send({"type": "phonemes", "format": "mp3", "items": []})
        e = await c.error("bad_field")
        assert "format 'mp3'" in e["message"], e
        await c.send({"type": "phonemes", "format": "polly", "items": {"time": 0}})
        e = await c.error("bad_field")
        await c.send({"type": "phonemes", "format": "polly", "items": ["hello", 5]})
        e = await c.error("bad_field")
        assert "item 0" in e["message"], e
        await c.close()
        note("bad records: one error each with its item and code; the frames still close "
             "the lips at the bilabials")

    with Daemon() as d:
        arun(main(d), timeout=200)


if __name__ == "__main__":
    tap.run([test_formats_through_a_socket, test_bad_records_through_a_socket])
