"""Audio over WebSocket in the telephony encodings, and speech from text
(`speak`): the real daemon on loopback, real WebSocket clients, real
espeak-ng (through visemed say for the references).

G.711: espeak-ng speech made 8 kHz mu-law / A-law with sox, sent as such;
the frames equal visemed render of the same bytes decoded by sox to 16-bit
(within 1e-6, as s16le does in test_serve)."""
import json
import os
import subprocess
import sys
import time
import wave

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import (  # noqa: E402
    TMP, VISEMED, Client, Daemon, arun, note, start_msg)

TEXT = "Bob may pop the bubble, mum bought a map."


def run(*args, timeout=60):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout)


HAVE_SAY = "\n  say " in run(VISEMED, "--help").stdout


def say(name, text, *opts):
    """visemed say TEXT -o DIR: (dir, wav bytes, rate)."""
    if not HAVE_SAY:
        raise tap.Skip("this build has no espeak-ng (visemed say)")
    d = os.path.join(TMP, "say-" + name)
    if not os.path.exists(os.path.join(d, "frames.csv")):
        r = run(VISEMED, "say", text, "-o", d, *opts)
        assert r.returncode == 0, r.stderr
    return d


def render_json(wav, jsonl, *opts):
    r = run(VISEMED, "render", wav, jsonl, "--alphabet", "espeak", "--format", "json", *opts)
    assert r.returncode == 0, r.stderr
    return [m for m in map(json.loads, r.stdout.splitlines()) if m["type"] == "frame"]


def same_frames(got, want, what, tol=1e-6):
    assert len(got) == len(want), f"{what}: {len(got)} frames, render {len(want)}"
    for g, w in zip(got, want):
        assert g["seq"] == w["seq"] and abs(g["t"] - w["t"]) <= 1e-9, (what, g["seq"])
        bad = [(i, x, y) for i, (x, y) in enumerate(zip(g["w"], w["w"])) if abs(x - y) > tol]
        assert not bad, f"{what}: frame {g['seq']} differs (index, daemon, render): {bad[:4]}"


def test_g711_equals_render_of_the_decoded_audio():
    d = say("bob", TEXT)
    wav, jsonl = os.path.join(d, "speech.wav"), os.path.join(d, "phonemes.jsonl")
    items = [json.loads(x) for x in open(jsonl) if x.strip()]
    cases = []
    for enc, sox_type in (("mulaw", "ul"), ("alaw", "al")):
        raw = os.path.join(TMP, f"bob.{sox_type}")
        dec = os.path.join(TMP, f"bob-{enc}.wav")
        r = run("sox", wav, "-r", "8000", "-t", sox_type, raw)
        assert r.returncode == 0, r.stderr
        r = run("sox", "-t", sox_type, "-r", "8000", "-c", "1", raw, "-b", "16", dec)
        assert r.returncode == 0, r.stderr
        with open(raw, "rb") as f:
            cases.append((enc, f.read(), render_json(dec, jsonl)))

    async def main(dm):
        for enc, audio, want in cases:
            for pacing in ("asap", "realtime"):
                c = await Client.open(dm.url(f"{enc}-{pacing}"))
                await c.send(start_msg(8000, pacing, encoding=enc))
                await c.next("ready")
                await c.send({"type": "phonemes", "alphabet": "espeak", "items": items})
                # odd-sized messages: a byte a sample, nothing is split
                for i in range(0, len(audio), 333):
                    await c.send(audio[i:i + 333])
                await c.send({"type": "end"})
                ended = await c.next("ended", timeout=30)
                frames = c.frames()
                if pacing == "asap":
                    same_frames(frames, want, f"{enc} {pacing}")
                else:  # realtime may skip ticks a loaded machine missed
                    by = {f["seq"]: f for f in want}
                    same_frames(frames, [by[f["seq"]] for f in frames], f"{enc} {pacing}")
                    assert len(frames) >= len(want) // 2
                assert abs(ended["duration_s"] - len(audio) / 8000) < 1e-6, ended
                note(f"{enc} {pacing}: {len(frames)} frames equal render of the decoded "
                     f"audio ({len(want)})")
                await c.close()

    with Daemon() as dm:
        arun(main(dm))


def test_encodings_and_rates_refused():
    async def main(dm):
        c = await Client.open(dm.url("bad-enc"))
        await c.send(start_msg(8000, encoding="g722"))
        m = await c.error("unsupported")
        assert "mulaw" in m["message"] and "alaw" in m["message"], m
        for rate in (7999, 48001, 16000.5):
            await c.send(start_msg(rate, encoding="mulaw"))
            m = await c.error("unsupported")
            assert "8000-48000" in m["message"], m
        # any integer rate of the range is taken
        await c.send(start_msg(11025, encoding="alaw"))
        ready = await c.next("ready")
        assert ready["sample_rate"] == 11025, ready
        await c.close()

    with Daemon() as dm:
        arun(main(dm))


TESTS = [test_g711_equals_render_of_the_decoded_audio, test_encodings_and_rates_refused]

if __name__ == "__main__":
    tap.run(TESTS)
