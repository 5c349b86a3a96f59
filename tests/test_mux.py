"""/v1/mux end to end (docs/PROTOCOL.md "Many sessions on one connection"):
the real daemon, real WebSocket clients, speech from visemed say, each
session's frames compared with its own `visemed render`."""
import asyncio
import json
import os
import struct
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402

from serve_util import Daemon, arun, note, start_msg  # noqa: E402
from mux_util import W_SCALE, Mux, produce  # noqa: E402
from test_serve import assert_same_frames, speech  # noqa: E402

def test_sessions_equal_render():
    """Four sessions, asap and realtime, on one connection: each session's
    frames equal its own render; ready gives each its sid."""
    plan = [("mx-fox", "fox", "asap"), ("mx-bob", "bob", "realtime"),
            ("mx-sea", "sea", "asap"), ("mx-rain", "rain", "realtime")]

    async def main(d):
        mx = await Mux.open(d)
        for sess, _, _ in plan:
            await mx.join(sess)
        await asyncio.gather(*(produce(mx, s, speech(t), p) for s, t, p in plan))
        await mx.wait(lambda: all(mx.of(s, "ended") for s, _, _ in plan), timeout=60,
                      what="every ended")
        for sess, text, pacing in plan:
            sp = speech(text)
            ready = mx.of(sess, "ready")[0]
            assert ready["sid"] == mx.sid[sess] and ready["session"] == sess, ready
            frames = mx.of(sess, "frame")
            want = sp.render()
            assert all(f["session"] == sess for f in frames)
            assert_same_frames(frames, want, f"{sess} ({pacing})", daemon=d)
            if pacing == "asap":
                assert [f["seq"] for f in frames] == list(range(len(want))), sess
            else:
                assert len(frames) >= len(want) - d.loss_ok() - 2, (len(frames), len(want))
            assert mx.of(sess, "ended")[0]["reason"] == "end"
            note(f"{sess} {pacing}: {len(frames)} of {len(want)} frames equal to render")
        assert d.counter("visemed_mux_batches_total") > 0
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_bad_input_stays_in_its_session():
    """Bad JSON fields, an unknown type, odd-length audio and a bad start on
    one session: errors name it, the other session equals render."""
    async def main(d):
        mx = await Mux.open(d)
        await mx.join("good")
        await mx.join("bad")
        sp = speech("fox")
        await mx.send({"type": "start", "session": "bad", "sample_rate": -5})
        await mx.send({"type": "nonsense", "session": "bad"})
        await mx.send(start_msg(sp.rate, "asap", session="bad"))
        await mx.send({"type": "phonemes", "session": "bad", "alphabet": "espeak",
                       "items": [{"p": "a", "start": 5.0, "end": 1.0}]})
        await mx.ws.send(struct.pack("<I", mx.sid["bad"]) + b"\x01\x02\x03")
        await produce(mx, "good", sp, "asap")
        await mx.wait(lambda: mx.of("good", "ended"), what="good's ended")
        errs = mx.of("bad", "error")
        assert len(errs) >= 3, errs
        assert not mx.of("good", "error"), mx.of("good", "error")
        assert_same_frames(mx.of("good", "frame"), sp.render(), "good", daemon=d)
        assert len(mx.of("good", "frame")) == len(sp.render())
        note(f"bad session's errors: {[e['code'] for e in errs]}")
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_connection_errors():
    """A session joined twice, an unknown sid, a truncated header, a message
    without session, one for a session not joined: clear errors, and the
    connection goes on."""
    async def main(d):
        mx = await Mux.open(d)
        await mx.join("twice")
        await mx.send({"type": "join", "session": "twice"})
        await mx.ws.send(struct.pack("<I", 987654) + b"\0\0")
        await mx.ws.send(b"\x01\x00")
        await mx.send({"type": "start", "sample_rate": 16000})
        await mx.send({"type": "end", "session": "never"})
        await mx.send("{not json")
        await mx.wait(lambda: len([m for _, m in mx.msgs if m["type"] == "error"]) >= 6,
                      what="six errors")
        errs = [m for _, m in mx.msgs if m["type"] == "error"]
        text = " | ".join(e["message"] for e in errs)
        assert "already on this connection" in text, text
        assert "sid 987654" in text, text
        assert "2 bytes" in text and "4 bytes little-endian" in text, text
        assert "names its session" in text, text
        assert "not on this connection" in text, text
        assert not any(e["fatal"] for e in errs if "already" in e["message"]), errs
        await mx.join("after")  # still usable
        note(text)
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_binary_frames_decode_to_json():
    """A binary consumer and a JSON consumer of the same sessions (the
    default set and live2d, whose ParamMouthForm is signed): the same
    values within the encoding's resolution."""
    async def main(d):
        prod = await Mux.open(d)
        js = await Mux.open(d)
        bn = await Mux.open(d, "?frames=binary")
        sp = speech("bob")
        for sess, out in (("b-vis", None), ("b-l2d", "live2d")):
            await prod.join(sess)
            extra = {"output": out} if out else {}
            await js.join(sess, **extra)
            await bn.join(sess, **extra)
        await asyncio.gather(produce(prod, "b-vis", sp, "asap"),
                             produce(prod, "b-l2d", sp, "asap"))
        for c in (js, bn):
            await c.wait(lambda c=c: c.of("b-vis", "ended") and c.of("b-l2d", "ended"),
                         what="ended")
        ready = bn.of("b-l2d", "ready")[0]
        assert ready["frames"] == "binary" and ready["weight_offset"] == -1.0, ready
        assert abs(ready["weight_scale"] - W_SCALE) < 1e-12, ready
        worst, signed = 0.0, False
        for sess in ("b-vis", "b-l2d"):
            sid = bn.sid[sess]
            got = {f["seq"]: f for f in bn.binary if f["sid"] == sid}
            want = js.of(sess, "frame")
            assert len(got) == len(want) == len(sp.render()), (sess, len(got), len(want))
            for f in want:
                g = got[f["seq"]]
                assert len(g["w"]) == len(f["w"])
                for a, b in zip(g["w"], f["w"]):
                    worst = max(worst, abs(a - b))
                    signed = signed or b < -0.01
                assert abs(g["f0_hz"] - f["f0_hz"]) < 1e-3
                assert abs(g["intensity_db"] - f["intensity_db"]) < 1e-3
        assert worst <= W_SCALE / 2 + 1e-6, worst
        assert signed, "live2d's ParamMouthForm went below 0"
        note(f"binary vs JSON: largest weight difference {worst:.2e} (resolution {W_SCALE:.2e})")
        for c in (prod, js, bn):
            await c.close()

    with Daemon() as d:
        arun(main(d))


def test_flood_refused_not_held():
    """A session that sends 15 s of audio at once (realtime) on a mux
    connection is refused beyond its horizon with one too_early, and the
    connection is never held back for it: another realtime session on it
    equals render, its frames on time.  (Before, the whole connection was
    paused until the flooder's audio had been analysed.)"""
    async def main(d):
        mx = await Mux.open(d)
        await mx.join("flood")
        await mx.join("calm")
        sp = speech("rain")
        await mx.send(dict(start_msg(16000, "realtime"), session="flood"))
        await mx.wait(lambda: mx.of("flood", "ready"), what="flood's ready")
        await mx.audio("flood", bytes(2 * 16000 * 15), chunk=32000)
        await mx.wait(lambda: mx.of("flood", "error"), what="flood's too_early")
        await produce(mx, "calm", sp, "realtime")
        await mx.wait(lambda: mx.of("calm", "ended"), timeout=60, what="calm's ended")
        errs = mx.of("flood", "error")
        assert [e["code"] for e in errs] == ["too_early"], errs
        assert not errs[0]["fatal"] and "samples refused" in errs[0]["message"], errs
        refused = d.counter("visemed_audio_refused_samples_total")
        # 15 s sent, 10 s of horizon and 8192 samples of buffer taken, less
        # what the frames moved on meanwhile
        assert 4.0 * 16000 <= refused <= 15 * 16000 - 10 * 16000 - 8192, refused
        assert d.counter("visemed_producers_paused_total") == 0
        assert not mx.of("calm", "error"), mx.of("calm", "error")
        frames, want = mx.of("calm", "frame"), sp.render()
        assert_same_frames(frames, want, "calm", daemon=d)
        assert len(frames) >= len(want) - d.loss_ok() - 2, (len(frames), len(want))
        note(f"flood: {refused:.0f} samples refused; calm: {len(frames)} frames equal to render")
        await mx.send({"type": "end", "session": "flood"})
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_ownership_across_mux_and_plain():
    """A session a mux connection started cannot be started by a plain
    connection (not_producer), which may still watch it."""
    async def main(d):
        mx = await Mux.open(d)
        await mx.join("owned")
        sp = speech("sea")
        await mx.send(dict(start_msg(sp.rate, "realtime"), session="owned"))
        await mx.wait(lambda: mx.of("owned", "ready"), what="ready")
        plain = await websockets.connect(d.url("owned"))
        await plain.send(json.dumps(start_msg(sp.rate, "asap")))
        while True:
            o = json.loads(await asyncio.wait_for(plain.recv(), 10))
            if o["type"] == "error":
                break
        assert o["code"] == "not_producer", o
        await mx.send({"type": "end", "session": "owned"})
        await mx.wait(lambda: mx.of("owned", "ended"), what="ended")
        await plain.close()
        await mx.close()

    with Daemon() as d:
        arun(main(d))


if __name__ == "__main__":
    tap.run([test_sessions_equal_render, test_bad_input_stays_in_its_session,
             test_connection_errors, test_binary_frames_decode_to_json,
             test_flood_refused_not_held, test_ownership_across_mux_and_plain])
