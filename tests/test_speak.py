"""Audio over WebSocket in the telephony encodings, and speech from text
(`speak`): the real daemon on loopback, real WebSocket clients, real
espeak-ng (through visemed say for the references).

G.711: espeak-ng speech made 8 kHz mu-law / A-law with sox, sent as such;
the frames equal visemed render of the same bytes decoded by sox to 16-bit
(within 1e-6, as s16le does in test_serve)."""
import asyncio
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


async def speak(c, msg, timeout=60):
    """Sends a speak and collects until ended: (ready, audio bytes, frames,
    ended, seconds from the request to the first binary message)."""
    t0 = time.monotonic()
    n0 = len(c.msgs)
    await c.send(msg)
    ready = await c.next("ready", timeout)
    ended = await c.next("ended", timeout)
    msgs, times = c.msgs[n0:], c.times[n0:]
    audio = b"".join(m for m in msgs if isinstance(m, bytes))
    first = next(t for m, t in zip(msgs, times) if isinstance(m, bytes)) - t0
    # the audio of media time t leaves no later than the frame at t
    sent = 0
    for m in msgs:
        if isinstance(m, bytes):
            sent += len(m) // 2
        elif m.get("type") == "frame":
            assert sent >= min(m["t"] * ready["sample_rate"], len(audio) // 2) - 1, \
                (m["seq"], sent, m["t"])
    return ready, audio, [m for m in msgs if isinstance(m, dict) and m.get("type") == "frame"], \
        ended, first


def test_speak_equals_say():
    cases = [("speak-fox", "The quick brown fox jumps over the lazy dog.", {}, ()),
             ("speak-slow", TEXT, {"rate": 120, "pitch": 70}, ("--speed", "120", "--pitch", "70"))]

    # Each speak is the first synthesis of its own daemon, as say's is of
    # its process: espeak-ng carries some state from one text to the next
    # (a second text in one daemon was seen to differ from say's audio from
    # sample 328 on, 8 samples shorter: not asserted here).
    async def main(dm, name, text, extra, opts, pacing):
        if True:
            d = say(name, text, *opts)
            wav = os.path.join(d, "speech.wav")
            with wave.open(wav) as w:
                pcm, rate = w.readframes(w.getnframes()), w.getframerate()
            want = render_json(wav, os.path.join(d, "phonemes.jsonl"))
            if True:
                c = await Client.open(dm.url(f"{name}-{pacing}"))
                msg = dict({"type": "speak", "text": text, "voice": "en-us", "pacing": pacing},
                           **extra)
                ready, audio, frames, ended, first = await speak(c, msg)
                assert ready["sample_rate"] == rate, ready
                if audio != pcm:
                    cut = next((i for i in range(min(len(audio), len(pcm)))
                                if audio[i] != pcm[i]), None)
                    note(f"{name} {pacing}: audio {len(audio)} bytes, say {len(pcm)}; first "
                         f"difference at byte {cut}; prefix equal {pcm.startswith(audio)}; "
                         f"ended {ended}")
                assert audio == pcm, f"{name}: {len(audio)} bytes of audio, say {len(pcm)}"
                if pacing == "asap":
                    same_frames(frames, want, f"{name} {pacing}")
                else:
                    by = {f["seq"]: f for f in want}
                    same_frames(frames, [by[f["seq"]] for f in frames], f"{name} {pacing}")
                assert ended["reason"] == "end", ended
                note(f"{name} {pacing}: audio equals say's ({len(audio)} bytes), "
                     f"{len(frames)} frames equal render of say's ({len(want)}); first audio "
                     f"{first * 1000:.1f} ms after the request")
                assert first < 2.0, "first audio within a (generous) 2 s"
                await c.close()

    for name, text, extra, opts in cases:
        for pacing in ("asap", "realtime"):
            with Daemon() as dm:
                arun(main(dm, name, text, extra, opts, pacing))


def test_long_text_streams():
    text = ("Every morning the old fisherman walked down to the harbour, checked his nets, "
            "and talked with the seagulls about the weather. ") * 12

    async def main(dm):
        c = await Client.open(dm.url("long"))
        t0 = time.monotonic()
        await c.send({"type": "speak", "text": text})
        ready = await c.next("ready")
        while not any(isinstance(m, bytes) for m in c.msgs):
            await asyncio.sleep(0.002)
        first = next(t for m, t in zip(c.msgs, c.times) if isinstance(m, bytes)) - t0
        note(f"{len(text)} characters: first audio {first * 1000:.1f} ms after the request "
             f"(rate {ready['sample_rate']} Hz)")
        assert first < 2.0
        await c.close()

    with Daemon() as dm:
        arun(main(dm))


def test_speak_bad_input():
    async def main(dm):
        c = await Client.open(dm.url("bad-speak"))
        for msg, code, words in (
                ({"type": "speak", "text": ""}, "bad_field", "empty"),
                ({"type": "speak", "text": "  \n"}, "bad_field", "empty"),
                ({"type": "speak"}, "bad_field", "text"),
                ({"type": "speak", "text": 5}, "bad_field", "string"),
                ({"type": "speak", "text": "x" * 5000}, "too_big", "4000"),
                ({"type": "speak", "text": "hi", "voice": "no-such-voice"}, "bad_field", "no-such-voice"),
                ({"type": "speak", "text": "hi", "rate": 5}, "bad_field", "80 to 450"),
                ({"type": "speak", "text": "hi", "speed": 1000}, "bad_field", "80 to 450"),
                ({"type": "speak", "text": "hi", "pitch": 100}, "bad_field", "0 to 99"),
                ({"type": "speak", "text": "hi", "pacing": "fast"}, "bad_field", "pacing")):
            await c.send(msg)
            m = await c.error(code)
            assert words in m["message"], (msg, m)
        # nothing started: the session still takes a good one
        ready, audio, frames, ended, _ = await speak(c, {"type": "speak", "text": "Yes."})
        assert audio and frames and ended["reason"] == "end"
        await c.close()

    with Daemon() as dm:
        arun(main(dm))


def test_speak_from_another_client_is_not_producer():
    async def main(dm):
        a = await Client.open(dm.url("owned"))
        b = await Client.open(dm.url("owned"))
        await a.send({"type": "speak", "text": TEXT, "pacing": "realtime"})
        await a.next("ready")
        await b.send({"type": "speak", "text": "Mine now."})
        m = await b.error("not_producer")
        assert "speak" in m["message"], m
        await a.next("ended", timeout=30)
        await b.send({"type": "speak", "text": "Mine now."})
        await b.error("not_producer")  # the owner keeps the session
        await a.close()
        await b.close()

    with Daemon() as dm:
        arun(main(dm))


def test_max_speaking_sessions():
    async def main(dm):
        a = await Client.open(dm.url("sp-1"))
        b = await Client.open(dm.url("sp-2"))
        await a.send({"type": "speak", "text": TEXT})
        await a.next("ready")
        await b.send({"type": "speak", "text": TEXT})
        m = await b.error("limit")
        assert "limits.max_speaking_sessions" in m["message"], m
        await a.next("ended", timeout=30)
        ready, audio, _, _, _ = await speak(b, {"type": "speak", "text": "Now me.",
                                                "pacing": "asap"})
        assert audio
        await a.close()
        await b.close()

    with Daemon({"limits": {"max_speaking_sessions": 1}}) as dm:
        arun(main(dm))


TESTS = [test_g711_equals_render_of_the_decoded_audio, test_encodings_and_rates_refused,
         test_speak_equals_say, test_long_text_streams, test_speak_bad_input,
         test_speak_from_another_client_is_not_producer, test_max_speaking_sessions]

if __name__ == "__main__":
    tap.run(TESTS)
