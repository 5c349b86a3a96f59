"""clients/python: the visemed-client example streams visemed say's WAV
with its phonemes into the real daemon and prints frames equal to
`visemed render`, in order (realtime pacing with the audio sent at once,
and asap pacing); a bad session id is refused before connecting.  (Audio
sent in real time reaches the analysis later than render's, so its frames
may differ: docs/PROTOCOL.md, frame.)

VisemedMux (/v1/mux): several sessions on one connection each equal their
own render, in JSON and in binary frames; a session's errors reach its
handle only; 20 s of audio given to send_audio at once on a realtime
session arrives whole, paced by the frames (and the same unpaced is
refused with too_early); leave and join again; a token's sessions."""
import asyncio
import json
import os
import subprocess
import sys
import wave

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import TMP, Daemon, arun, note  # noqa: E402
from test_serve import assert_same_frames, run, speech  # noqa: E402

CLIENTS = os.path.join(os.path.dirname(__file__), "..", "clients", "python")
CLIENT = os.path.join(CLIENTS, "visemed-client")
sys.path.insert(0, CLIENTS)
from visemed_client import VisemedError, VisemedMux, decode_binary_frames  # noqa: E402

W_SCALE = 2.0 / 65535.0


def client(d, sp, *args):
    r = subprocess.run(["/usr/bin/python3", CLIENT, sp.wav, "--url", f"ws://127.0.0.1:{d.port}",
                        "--phonemes", sp.jsonl, "--alphabet", "espeak", *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return [json.loads(x) for x in r.stdout.splitlines()]


def test_example_prints_render_frames():
    sp = speech("bob")
    want = sp.render()
    with Daemon() as d:
        for pacing in (["--burst"], ["--asap"]):
            msgs = client(d, sp, "--session", "py" + pacing[0][1:], *pacing)
            assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "ended", (msgs[0], msgs[-1])
            frames = [m for m in msgs if m["type"] == "frame"]
            seqs = [f["seq"] for f in frames]
            assert seqs == sorted(set(seqs)), "seq not rising"
            missing = len(want) - len(frames)
            assert missing <= d.skipped(), (missing, d.skipped())
            assert_same_frames(frames, want, "visemed-client " + pacing[0])
            note(f"{pacing[0]}: {len(frames)} of {len(want)} frames equal to render")


def test_example_over_mux():
    """visemed-client --mux (JSON frames) and --binary: the same frames as
    render, each message naming its session."""
    sp = speech("bob")
    want = sp.render()
    with Daemon() as d:
        for mode in ("--mux", "--binary"):
            msgs = client(d, sp, "--session", "py-mux" + mode[2:], mode, "--burst")
            assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "ended", (msgs[0], msgs[-1])
            assert all(m["session"] == "py-mux" + mode[2:] for m in msgs), msgs[0]
            frames = [m for m in msgs if m["type"] == "frame"]
            assert len(frames) >= len(want) - d.loss_ok() - 2, (len(frames), len(want))
            if mode == "--binary":
                assert msgs[0]["frames"] == "binary", msgs[0]
                assert_binary_frames(frames, want, "visemed-client --binary")
            else:
                assert_same_frames(frames, want, "visemed-client --mux", daemon=d)
            note(f"{mode}: {len(frames)} of {len(want)} frames equal to render")


def test_bad_session_id():
    sp = speech("bob")
    r = subprocess.run(["/usr/bin/python3", CLIENT, sp.wav, "--session", "no/slash"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and "session id" in r.stderr, (r.returncode, r.stderr)


def assert_binary_frames(got, want, what):
    """Binary frames decoded by the client equal render's within the
    encoding's resolution: weights within half a step (1.53e-5), f0 and
    intensity (f32 of render's 2 decimals) within 1e-3, t = seq / fps."""
    by_seq = {f["seq"]: f for f in want}
    worst = 0.0
    for g in got:
        w = by_seq.get(g["seq"])
        assert w is not None, f"{what}: frame {g['seq']} is not in render's {len(want)}"
        assert set(g) >= {"type", "session", "seq", "t", "w", "f0_hz", "intensity_db"}, g
        assert abs(g["t"] - w["t"]) <= 1e-6, (what, g["seq"], g["t"], w["t"])
        assert len(g["w"]) == len(w["w"]), (what, g["seq"])
        worst = max([worst] + [abs(x - y) for x, y in zip(g["w"], w["w"])])
        assert abs(g["f0_hz"] - w["f0_hz"]) < 1e-3, (what, g["seq"], g["f0_hz"], w["f0_hz"])
        assert abs(g["intensity_db"] - w["intensity_db"]) < 1e-3, (what, g["seq"])
    assert worst <= 1.6e-5, f"{what}: a weight {worst:.2e} from render's"
    return worst


async def voice(s, sp, pacing):
    """One utterance of sp on MuxSession s: start, phonemes, all the audio
    at once, end; returns (ready, ended)."""
    ready = await s.start(sample_rate=sp.rate, encoding="s16le", pacing=pacing)
    await s.send_phonemes(sp.items, "espeak")
    await s.send_audio(sp.pcm)
    await s.end()
    return ready, await s.wait_ended(60)


def test_mux_sessions_equal_render():
    """Three sessions (asap and realtime) on one VisemedMux, once with JSON
    frames and once with binary ones: each session's frames equal its own
    render, with their own names; nothing reaches the connection's
    on_error."""
    plan = [("crowd-fox", "fox", "asap"), ("crowd-bob", "bob", "realtime"),
            ("crowd-sea", "sea", "asap")]

    async def main(d, binary):
        conn_errors = []
        async with VisemedMux(f"ws://127.0.0.1:{d.port}", binary=binary) as mux:
            mux.on_error = conn_errors.append
            got = {}
            handles = []
            for sess, _, _ in plan:
                got[sess] = {"frame": [], "error": []}
                h = await mux.join(sess, on_frame=got[sess]["frame"].append,
                                   on_error=got[sess]["error"].append)
                assert h.sid == h.joined["sid"] and mux.sessions[sess] is h, h
                handles.append(h)
            assert len({h.sid for h in handles}) == len(handles)
            done = await asyncio.gather(*(voice(h, speech(t), p)
                                          for h, (_, t, p) in zip(handles, plan)))
            for h, (sess, text, pacing), (ready, ended) in zip(handles, plan, done):
                sp = speech(text)
                want = sp.render()
                frames = got[sess]["frame"]
                assert ready["sid"] == h.sid and ready["session"] == sess, ready
                assert h.names == ready["names"] == sp.names, h.names
                assert all(f["session"] == sess for f in frames)
                assert not got[sess]["error"], got[sess]["error"]
                assert ended["reason"] == "end", ended
                what = f"{sess} ({pacing}, {'binary' if binary else 'json'})"
                if binary:
                    assert ready["frames"] == "binary", ready
                    worst = assert_binary_frames(frames, want, what)
                else:
                    worst = 0.0
                    assert_same_frames(frames, want, what, daemon=d)
                if pacing == "asap":
                    assert [f["seq"] for f in frames] == list(range(len(want))), what
                else:
                    assert len(frames) >= len(want) - d.loss_ok() - 2, (len(frames), len(want))
                note(f"{what}: {len(frames)} of {len(want)} frames equal to render"
                     + (f" (largest weight difference {worst:.2e})" if binary else ""))
        assert not conn_errors, conn_errors

    with Daemon() as d:
        arun(main(d, False))
        arun(main(d, True))


def test_decode_binary_frames():
    """The example of docs/PROTOCOL.md, and a message cut short."""
    m = bytes.fromhex("46010100 00001000 07000000 0000f142 00808242 0300 0080 ffff ffbf")
    (sid, seq, f0, db, q), = decode_binary_frames(m)
    assert (sid, seq, f0, db) == (1048576, 7, 120.5, 65.25), (sid, seq, f0, db)
    assert [round(-1.0 + x * W_SCALE, 4) for x in q] == [0.0, 1.0, 0.5], q
    for bad in (m[:-1], b"F\x02\x00\x00", b"{}"):
        try:
            decode_binary_frames(bad)
        except ValueError:
            continue
        raise AssertionError(f"{bad!r} decoded")


def test_mux_errors_stay_in_their_session():
    """A bad start (refused: start raises), a phoneme out of order and
    odd-length audio on one session: its handle gets every error, the
    other session's handle none and equals render; a message for a
    session not joined reaches the connection's on_error only."""
    async def main(d):
        async with VisemedMux(f"ws://127.0.0.1:{d.port}") as mux:
            conn_errors, bad_errors, good_errors, frames = [], [], [], []
            mux.on_error = conn_errors.append
            good = await mux.join("good", on_error=good_errors.append, on_frame=frames.append)
            bad = await mux.join("bad", on_error=bad_errors.append)
            sp = speech("fox")
            try:
                await bad.start(sample_rate=-5)
                raise AssertionError("a start with sample_rate -5 was taken")
            except VisemedError as e:
                refused = e.code
            await bad.start(sample_rate=sp.rate, pacing="asap")
            await bad.send_phonemes([{"p": "a", "start": 5.0, "end": 1.0}], "espeak")
            await bad.send_audio(b"\x01\x02\x03")
            await mux.send({"type": "end", "session": "never-joined"})
            ready, ended = await voice(good, sp, "asap")
            await bad.end()
            await bad.wait_ended(10)
            codes = [e["code"] for e in bad_errors]
            assert refused in codes and "bad_time" in codes and "odd_length" in codes, codes
            assert all(e["session"] == "bad" for e in bad_errors), bad_errors
            assert not good_errors, good_errors
            assert [e.get("session") for e in conn_errors] == ["never-joined"], conn_errors
            assert_same_frames(frames, sp.render(), "good", daemon=d)
            assert len(frames) == len(sp.render()) == ended["frames"]
            note(f"bad's errors: {codes}; the connection's: {[e['code'] for e in conn_errors]}")

    with Daemon() as d:
        arun(main(d))


def write_wav(path, rate, pcm):
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm)


def test_mux_send_audio_paces_itself():
    """20 s of speech (and silence) given to send_audio at once on a
    realtime session goes no further ahead of the frames than the window:
    no too_early, nothing refused, ended after 20 s, frames equal render of
    the same file.  The same audio on a session that does not pace itself
    (audio_window_s None), on the same connection, is refused with one
    too_early: the pacing is what lets it through."""
    sp = speech("longer")
    total = 20 * sp.rate
    pcm = sp.pcm[:2 * total] + bytes(2 * total - min(len(sp.pcm), 2 * total))
    wav = os.path.join(TMP, "paced-20s.wav")
    write_wav(wav, sp.rate, pcm)
    r = run("render", wav, sp.jsonl, "--alphabet", "espeak", "--format", "json")
    assert r.returncode == 0, r.stderr
    want = [m for m in map(json.loads, r.stdout.splitlines()) if m["type"] == "frame"]

    async def main(d):
        async with VisemedMux(f"ws://127.0.0.1:{d.port}") as mux:
            paced_errors, flood_errors, frames, ahead = [], [], [], []
            paced = await mux.join("paced", on_error=paced_errors.append)
            flood = await mux.join("flood", on_error=flood_errors.append)
            flood.audio_window_s = None

            def on_frame(f):  # how far the audio went ahead of this frame
                frames.append(f)
                ahead.append(paced._sent / sp.rate - f["t"])
            paced.on_frame = on_frame
            await flood.start(sample_rate=sp.rate, pacing="realtime")
            await flood.send_audio(pcm)
            await paced.start(sample_rate=sp.rate, pacing="realtime")
            await paced.send_phonemes(sp.items, "espeak")
            loop = asyncio.get_running_loop()
            t0 = loop.time()
            await paced.send_audio(pcm)
            sent_s = loop.time() - t0
            await paced.end()
            await flood.end()
            ended = await paced.wait_ended(60)
            await flood.wait_ended(60)
            assert not paced_errors, paced_errors
            assert ended["reason"] == "end" and abs(ended["duration_s"] - 20.0) < 1e-6, ended
            assert [e["code"] for e in flood_errors] == ["too_early"], flood_errors
            refused = d.counter("visemed_audio_refused_samples_total")
            assert 0 < refused <= total - 10 * sp.rate, refused
            assert max(ahead) <= mux.audio_window_s + 1e-6, max(ahead)
            assert_same_frames(frames, want, "paced", daemon=d)
            assert len(frames) >= len(want) - d.loss_ok() - 2, (len(frames), len(want))
            note(f"paced: 20 s sent in {sent_s:.1f} s, at most {max(ahead):.2f} s ahead of a "
                 f"frame, {len(frames)} of {len(want)} frames equal to render; unpaced: "
                 f"{refused:.0f} samples refused ({refused / sp.rate:.1f} s)")

    with Daemon() as d:
        arun(main(d))


def test_mux_leave_and_join_again():
    """leave: left, the handle is gone (its calls raise), the session id is
    free on the connection; joining it again gives a new sid whose frames
    equal render.  Joining twice or a bad id: ValueError before sending."""
    async def main(d):
        async with VisemedMux(f"ws://127.0.0.1:{d.port}", binary=True) as mux:
            lefts = []
            h = await mux.join("again", on_left=lefts.append)
            for bad in ("again", "no/slash"):
                try:
                    await mux.join(bad)
                    raise AssertionError(f"joined {bad} twice")
                except ValueError:
                    pass
            first = h.sid
            left = await h.leave()
            assert left["type"] == "left" and h.left and lefts == [left], (left, lefts)
            assert "again" not in mux.sessions
            try:
                await h.start()
                raise AssertionError("a left session started")
            except ConnectionError:
                pass
            frames = []
            h2 = await mux.join("again", on_frame=frames.append)
            assert h2.sid != first, (h2.sid, first)
            sp = speech("bob")
            ready, ended = await voice(h2, sp, "asap")
            assert_binary_frames(frames, sp.render(), "joined again")
            assert len(frames) == len(sp.render()) == ended["frames"]
            note(f"sid {first} left, joined again as {h2.sid}: {len(frames)} frames")

    with Daemon() as d:
        arun(main(d))


def test_mux_token_sessions():
    """With tokens: a session the token may not use is refused at join
    (VisemedError forbidden) and the connection goes on with the others."""
    token = "npc-only-00112233445566778899aabbccddeeff"
    admin = "3f1d6c0a9b8e7d2c5a4f3e2d1c0b9a8f7e6d5c4b3a291807f6e5d4c3b2a19080"
    cfg = {"auth": {"tokens": [{"token": admin, "roles": ["produce", "watch", "metrics"]},
                               {"token": token, "roles": ["produce", "watch"],
                                "sessions": ["npc-*"]}]}}

    async def main(d):
        async with VisemedMux(f"ws://127.0.0.1:{d.port}", token=token) as mux:
            try:
                await mux.join("boss")
                raise AssertionError("joined a session the token may not use")
            except VisemedError as e:
                assert e.code == "forbidden", e
            assert "boss" not in mux.sessions
            frames = []
            h = await mux.join("npc-1", on_frame=frames.append)
            sp = speech("sea")
            await voice(h, sp, "asap")
            assert_same_frames(frames, sp.render(), "npc-1", daemon=d)
            assert len(frames) == len(sp.render())

    with Daemon(cfg, token=admin) as d:
        arun(main(d))


def test_mux_join_refused_after_joined():
    """A session at max_clients_per_session: the daemon refuses the join
    with too_many_clients (before, it said joined first): join raises it,
    on_error had it (on_left not: it never joined), and the connection goes
    on with another session."""
    async def main(d):
        base = f"ws://127.0.0.1:{d.port}"
        async with VisemedMux(base) as a, VisemedMux(base) as b:
            await a.join("full")
            lefts, errs = [], []
            try:
                await b.join("full", on_left=lefts.append, on_error=errs.append)
                raise AssertionError("joined a full session")
            except VisemedError as e:
                assert e.code == "too_many_clients" and e.fatal, e
            assert [m["code"] for m in errs] == ["too_many_clients"] and not lefts, (errs, lefts)
            assert "full" not in b.sessions
            frames = []
            h = await b.join("other", on_frame=frames.append)
            sp = speech("sea")
            await voice(h, sp, "asap")
            assert len(frames) == len(sp.render())

    with Daemon({"limits": {"max_clients_per_session": 1}}) as d:
        arun(main(d))


def test_mux_reconnects_and_joins_again():
    """reconnect=True: the daemon restarts on the same port, the connection
    comes back (on_open(True)), its session is joined again (a new
    joined) and an utterance after it equals render."""
    async def wait_for(pred, what, timeout=30):
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while not pred():
            assert loop.time() - t0 < timeout, f"timed out waiting for {what}"
            await asyncio.sleep(0.02)

    async def main(d1):
        port = d1.port
        opens, closes, frames, joined = [], [], [], []
        mux = VisemedMux(f"ws://127.0.0.1:{port}", reconnect=True, min_delay_s=0.1,
                         max_delay_s=0.4)
        mux.on_open = opens.append
        mux.on_close = lambda code, again: closes.append(again)
        await mux.connect()
        h = await mux.join("npc-again", on_frame=frames.append, on_joined=joined.append)
        assert await asyncio.to_thread(d1.stop) == 0
        await wait_for(lambda: closes, "on_close")
        assert closes == [True] and not h.left, (closes, h)
        d2 = await asyncio.to_thread(Daemon, args=("--port", str(port)))
        with d2:
            await wait_for(lambda: len(joined) == 2, "joined again")
            assert opens == [False, True], opens
            sp = speech("bob")
            await voice(h, sp, "asap")
            assert_same_frames(frames, sp.render(), "after reconnecting", daemon=d2)
            assert len(frames) == len(sp.render())
            await mux.close()
        note(f"joined as sid {joined[0]['sid']}, again as {joined[1]['sid']}")

    d1 = Daemon()
    try:
        arun(main(d1))
    finally:
        d1.stop()


def test_mux_speak_audio():
    """speak on a session of a VisemedMux, with binary frames: its speech
    reaches on_audio (the daemon's binary audio messages told apart from
    the frames batches), as many samples as ended's duration says, the
    same bytes as a plain VisemedClient's speak of the same text as a
    daemon's first (espeak-ng carries state from one text to the next);
    its frames decode."""
    from visemed_client import VisemedClient
    text = "Hello there, traveller."

    async def plain(d):
        got = bytearray()
        async with VisemedClient(f"ws://127.0.0.1:{d.port}", session="solo") as c:
            c.on_audio = got.extend
            await c.speak(text)
            await c.wait_ended(60)
        return bytes(got)

    async def mux(d):
        async with VisemedMux(f"ws://127.0.0.1:{d.port}", binary=True) as mux:
            audio, frames = bytearray(), []
            s = await mux.join("npc-talks", on_audio=audio.extend, on_frame=frames.append)
            await s.speak(text)
            ended = await s.wait_ended(60)
            return bytes(audio), frames, ended, s.ready["sample_rate"]

    with Daemon() as d:
        want = arun(plain(d))
    with Daemon() as d:
        audio, frames, ended, rate = arun(mux(d))
    assert audio and audio == want, (len(audio), len(want))
    assert abs(len(audio) / 2 / rate - ended["duration_s"]) < 0.01, (len(audio), ended)
    assert frames and [f["seq"] for f in frames] == list(range(len(frames)))
    note(f"speak over mux: {len(audio)} bytes of audio equal to the plain client's, "
         f"{len(frames)} binary frames")


if __name__ == "__main__":
    tap.run([test_example_prints_render_frames, test_example_over_mux, test_bad_session_id,
             test_decode_binary_frames,
             test_mux_sessions_equal_render, test_mux_errors_stay_in_their_session,
             test_mux_send_audio_paces_itself, test_mux_leave_and_join_again,
             test_mux_token_sessions, test_mux_join_refused_after_joined,
             test_mux_reconnects_and_joins_again, test_mux_speak_audio])
