"""Attacks on /v1/mux (docs/PROTOCOL.md "Many sessions on one connection"),
each a regression test: the real daemon on loopback, hostile clients on
real sockets (python3-websockets), the victim a real producer whose frames
and `ended` are compared with render or with a run nobody attacked.  Also
the mux's control queues under an error flood, and `speak` over mux (its
audio equals a plain connection's, byte for byte).

Each test's docstring names the bug it fails on.
"""
import asyncio
import json
import os
import socket
import struct
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402

from serve_util import Client, Daemon, arun, bearer, note, refused, start_msg  # noqa: E402
from mux_util import Mux, produce  # noqa: E402
from test_serve import assert_same_frames, speech  # noqa: E402

# The tokens of test_security.py (which runs its tests when imported).
PRODUCER = "3f1d6c0a9b8e7d2c5a4f3e2d1c0b9a8f7e6d5c4b3a291807f6e5d4c3b2a19080"
WATCHER = "watch-only-0123456789abcdef0123456789abcdef"
NPC = "npc-only-00112233445566778899aabbccddeeff"
TOKENS = [
    {"token": PRODUCER, "roles": ["produce", "watch", "metrics"]},
    {"token": WATCHER, "roles": ["watch"]},
    {"token": NPC, "roles": ["produce", "watch"], "sessions": ["npc-*", "boss"]},
]


def told(msgs):
    """Errors received plus the messages said to have been dropped (the
    "dropped" of a later message)."""
    return sum(1 for m in msgs if m["type"] == "error") + sum(m.get("dropped", 0) for m in msgs)


async def plain_run(d, session, sp, token=None, hold=None):
    """A plain producer: start (asap), phonemes, audio; `hold` (an awaitable)
    before `end`.  Returns (ended, frames)."""
    c = await Client.open(d.url(session), session, extra_headers=bearer(token) if token else None)
    await c.send(start_msg(sp.rate, "asap"))
    await c.next("ready")
    await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
    for i in range(0, len(sp.pcm), 3200):
        await c.send(sp.pcm[i:i + 3200])
    if hold is not None:
        await hold
    await c.send({"type": "end"})
    e = await c.next("ended", timeout=30)
    frames = c.frames()
    assert not c.errors(), c.errors()
    await c.close()
    return e, frames


async def mux_run(mx, session, sp):
    """start (asap), phonemes, audio, end of a joined session; its ended."""
    await produce(mx, session, sp, "asap")
    await mx.wait(lambda: mx.of(session, "ended"), what=f"{session}'s ended")
    return mx.of(session, "ended")[0]


def same_run(got, want, what):
    (ge, gf), (we, wf) = got, want
    assert ge["duration_s"] == we["duration_s"] and ge["frames"] == we["frames"], (ge, we)
    assert len(gf) == len(wf), (what, len(gf), len(wf))
    for g, w in zip(gf, wf):
        assert g["seq"] == w["seq"] and g["w"] == w["w"] and g["t"] == w["t"], (what, g["seq"])


# ---------------------------------------------------------------------------

def test_upgrade_needs_a_token():
    """With tokens configured, /v1/mux without a token, with a wrong one or
    a cut one is refused at the upgrade with 401 (fails on a daemon that
    lets /v1/mux through unauthenticated and checks only per session)."""
    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        async def go():
            url = d.url(None, "/v1/mux")
            assert await refused(url) == 401
            assert await refused(url, extra_headers=bearer("not-a-token")) == 401
            assert await refused(url + "?access_token=" + PRODUCER[:-1]) == 401
            mx = await Mux.open(d, token=PRODUCER)
            await mx.join("s1")
            await mx.close()
        arun(go())
        assert d.counter("visemed_upgrades_refused_unauthorized_total") == 3
        assert d.alive()


def test_watcher_cannot_produce():
    """A watch-only token joins and receives the frames of a session someone
    else produces; its start (before the owner's), phonemes, speak and audio (the
    sid's binary message) get `forbidden` naming the session, fatal, and the
    session leaves its connection (joined again: a new sid).  The victim's
    ended and frames equal a run nobody attacked.  Fails on a daemon whose
    mux skips the role check: the watcher's start would take the session
    (the victim gets not_producer) and its phonemes and audio get
    not_producer, not forbidden."""
    sp = speech("fox")

    async def main(d):
        base = await plain_run(d, "quiet", sp, PRODUCER)
        w = await Mux.open(d, token=WATCHER)
        await w.join("show")
        await w.send(dict(start_msg(sp.rate, "asap"), session="show"))
        await w.wait(lambda: w.errors("show"), what="forbidden")
        attacked = asyncio.Event()

        async def attack():
            e = w.errors("show")[-1]
            assert e["code"] == "forbidden" and e["fatal"] is True, e
            for msg in ({"type": "phonemes", "session": "show", "alphabet": "espeak",
                         "items": [{"p": "a", "start": 0.1, "end": 0.3}]},
                        {"type": "speak", "session": "show", "text": "Not mine to say."},
                        struct.pack("<I", 0) + b"\x10\x10" * 8000):
                sid = await w.join("show")
                if isinstance(msg, bytes):
                    msg = struct.pack("<I", sid) + msg[4:]
                n = len(w.errors("show"))
                await w.send(msg)
                await w.wait(lambda: len(w.errors("show")) > n, what="forbidden")
                e = w.errors("show")[-1]
                assert e["code"] == "forbidden" and e["fatal"] is True, e
            await w.join("show")  # and it watches on
            attacked.set()

        async def victim():
            await asyncio.sleep(0.2)  # the watcher's start came first
            return await plain_run(d, "show", sp, PRODUCER, hold=attacked.wait())

        got, _ = await asyncio.gather(victim(), attack())
        same_run(got, base, "victim")
        await w.wait(lambda: w.of("show", "ended"), what="the watcher's ended")
        assert w.of("show", "frame"), "the watcher received no frame"
        assert [m["code"] for m in w.errors("show")] == ["forbidden"] * 4, w.errors("show")
        note(f"watcher: 3 x forbidden, {len(w.of('show', 'frame'))} frames watched; the "
             f"victim's {got[0]['frames']} frames equal the unattacked run's")
        await w.close()

    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        arun(main(d))


def test_session_glob_on_join():
    """A token whose sessions (npc-*, boss) do not cover an id: its join
    gets `forbidden` naming the id (no joined, nothing created), its other
    session on the same connection goes on and equals render.  Fails on a
    daemon whose join does not check the token's session globs."""
    sp = speech("bob")

    async def main(d):
        mx = await Mux.open(d, token=NPC)
        await mx.join("npc-1")
        for bad in ("villain", "npc", "boss2"):
            await mx.send({"type": "join", "session": bad})
            await mx.wait(lambda b=bad: mx.of(b, "error"), what=f"{bad}'s error")
            e = mx.of(bad, "error")[0]
            assert e["code"] == "forbidden" and "may not use session" in e["message"], e
            assert not mx.of(bad, "joined")
        await mx.join("boss")
        ended = await mux_run(mx, "npc-1", sp)
        frames = mx.of("npc-1", "frame")
        assert ended["frames"] == len(frames) == len(sp.render()), (ended, len(frames))
        assert_same_frames(frames, sp.render(), "npc-1", daemon=d)
        assert not mx.errors("npc-1") and not mx.errors("boss")
        assert d.metrics()["visemed_sessions"] == 2, "a refused join made a session"
        await mx.close()

    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        arun(main(d))


def test_mux_cannot_take_another_clients_session():
    """A session a plain client owns: a mux connection that joined it gets
    not_producer for start, speak, phonemes and audio, during the utterance
    and after its `ended`; the owner's ended counts only its own audio, and
    its next start works.  Fails on a daemon that lets a vconn start or feed
    a session it does not own."""
    sp = speech("sea")

    async def main(d):
        base = await plain_run(d, "calm", sp)
        mx = await Mux.open(d)
        await mx.join("owned")
        released = asyncio.Event()

        async def attack(phase):
            n = len(mx.errors("owned"))
            await mx.send(dict(start_msg(sp.rate, "asap"), session="owned"))
            await mx.send({"type": "speak", "session": "owned", "text": "Mine now."})
            await mx.send({"type": "phonemes", "session": "owned", "alphabet": "espeak",
                           "items": [{"p": "a", "start": 0.1, "end": 0.3}]})
            await mx.ws.send(struct.pack("<I", mx.sid["owned"]) + b"\x10\x10" * 8000)
            await mx.wait(lambda: len(mx.errors("owned")) >= n + 4, what=f"4 errors {phase}")
            codes = [e["code"] for e in mx.errors("owned")[n:]]
            # after ended nothing runs: phonemes and audio have nothing to feed
            want = ["not_producer"] * 4 if phase == "during" else \
                ["not_producer"] * 2 + ["not_started"] * 2
            assert codes == want, (phase, mx.errors("owned")[n:])

        async def during():
            await mx.wait(lambda: mx.of("owned", "ready"), what="the owner's ready")
            await attack("during")
            released.set()

        owner = await Client.open(d.url("owned"), "owner")
        await owner.send(start_msg(sp.rate, "asap"))
        await owner.next("ready")
        await owner.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        for i in range(0, len(sp.pcm), 3200):
            await owner.send(sp.pcm[i:i + 3200])
        await during()
        await owner.send({"type": "end"})
        e = await owner.next("ended", timeout=30)
        same_run((e, owner.frames()), base, "owner")
        await mx.wait(lambda: mx.of("owned", "ended"), what="ended on the mux")
        await attack("after ended")
        n = len(owner.frames())
        await owner.send(start_msg(sp.rate, "asap"))
        await owner.next("ready")  # still the owner's
        await owner.send({"type": "end"})
        await owner.next("ended", timeout=30)
        assert not owner.errors(), owner.errors()
        note(f"mux stranger: 6 x not_producer, 2 x not_started after ended; the owner's {n} "
             f"frames equal the calm run's")
        await owner.close()
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_join_flood():
    """One mux connection joins 3000 sessions against max_sessions 40 (a
    plain victim holds one): 39 joined, every other join answered (errors,
    or counted in a "dropped"), the limit holds; starts beyond
    max_sessions_per_address get `limit`; the victim's run equals an
    unattacked one; when the connection leaves, visemed_sessions is back to
    0.  Fails on a daemon that lets a mux connection past max_sessions or
    max_sessions_per_address, drops the refusals silently (fewer answers
    than joins), or keeps the sessions after the connection."""
    sp = speech("hello")
    n_join = 3000

    async def main(d):
        base = await plain_run(d, "calm", sp)
        flood_done = asyncio.Event()

        async def victim():
            return await plain_run(d, "victim", sp, hold=flood_done.wait())

        async def flood():
            await asyncio.sleep(0.3)
            mx = await Mux.open(d)
            for i in range(n_join):
                await mx.send({"type": "join", "session": f"f-{i}"})
            await mx.wait(lambda: sum(1 for _, m in mx.msgs if m["type"] == "joined") +
                          told([m for _, m in mx.msgs]) >= n_join, timeout=60,
                          what="an answer to every join")
            joined = [s for s, m in mx.msgs if m["type"] == "joined"]
            assert d.metrics()["visemed_sessions"] == 40, d.metrics()["visemed_sessions"]
            assert len(joined) == 39, len(joined)
            conn = [m for _, m in mx.msgs if m["type"] != "joined"]
            codes = {m["code"] for m in conn if m["type"] == "error"}
            assert codes == {"too_many_sessions"}, codes
            dropped = sum(m.get("dropped", 0) for m in conn)
            # starts on the joined sessions: the address owns "victim" already
            for s in joined[:6]:
                await mx.send(dict(start_msg(16000, "realtime"), session=s))
            await mx.wait(lambda: sum(len(mx.of(s, "ready")) + len(mx.of(s, "error"))
                                      for s in joined[:6]) >= 6, what="6 answers")
            readies = sum(len(mx.of(s, "ready")) for s in joined[:6])
            limits = [e for s in joined[:6] for e in mx.of(s, "error")]
            assert readies == 3 and [e["code"] for e in limits] == ["limit"] * 3, \
                (readies, limits)
            note(f"{n_join} joins: {len(joined)} joined, {len(conn)} errors told of "
                 f"{dropped} more dropped; starts: 3 ready, 3 limit")
            await mx.close()
            flood_done.set()

        got, _ = await asyncio.gather(victim(), flood())
        same_run(got, base, "victim")
        for _ in range(100):
            if d.metrics()["visemed_sessions"] == 0:
                break
            await asyncio.sleep(0.05)
        assert d.metrics()["visemed_sessions"] == 0, d.metrics()["visemed_sessions"]

    with Daemon({"limits": {"max_sessions": 40, "max_sessions_per_address": 4}}) as d:
        arun(main(d))


def test_binary_junk_flood():
    """4000 binary messages on a mux connection: unknown sids and headers
    cut to 1-3 bytes, in bursts; every one is answered (an error, or counted
    in the "dropped" of one), the daemon stays up, and the connection's own
    session, produced meanwhile, equals render.  Fails on a daemon that
    drops the connection's errors silently once its queue is full (fewer
    answers than messages) or mistakes a junk message for a session's
    audio."""
    sp = speech("fox")

    async def main(d):
        mx = await Mux.open(d)
        await mx.join("mine")
        n = 0
        for burst in range(20):
            for k in range(100):
                await mx.ws.send(struct.pack("<I", 7777 + k) + b"\x01\x02" * 10)
                await mx.ws.send(b"\x03\x04\x05"[:1 + k % 3])
                n += 2
            if burst == 10:
                ended = asyncio.ensure_future(mux_run(mx, "mine", sp))
        await ended
        await mx.wait(lambda: told([m for s, m in mx.msgs if s is None]) >= n, timeout=30,
                      what=f"an answer to each of {n} messages")
        conn = [m for s, m in mx.msgs if s is None]
        assert told(conn) == n, (told(conn), n)
        dropped = sum(m.get("dropped", 0) for m in conn)
        frames = mx.of("mine", "frame")
        assert len(frames) == len(sp.render()) and not mx.errors("mine"), mx.errors("mine")
        assert_same_frames(frames, sp.render(), "mine", daemon=d)
        errs = [m for m in conn if m["type"] == "error"]
        note(f"{n} junk binary messages: {len(errs)} errors, {dropped} more counted as dropped")
        assert d.alive()
        await mx.close()

    with Daemon() as d:
        arun(main(d))


def test_join_leave_churn():
    """20000 join and leave of one id from a client that reads nothing
    meanwhile (a small receive buffer): every join is answered (joined and
    left, or a `limit` when too many left sessions wait unread, or counted
    as dropped), the daemon stays up and holds no session afterwards.  A
    daemon that keeps every left session until its messages are written
    grows with the churn: the `limit` (MUX_MAX_LEAVING) guards that, but
    shows here only when the daemon's writes block (the socket buffers hold
    a few MB); see the note's count."""
    n = 20000

    async def main(d):
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect(("127.0.0.1", d.port))
        ws = await websockets.connect(d.url(None, "/v1/mux"), sock=sock, max_size=None,
                                      compression=None, ping_interval=None, max_queue=1,
                                      read_limit=4096)
        rss0 = d.rss_kb()
        for i in range(n):
            await ws.send('{"type":"join","session":"churn"}')
            await ws.send('{"type":"leave","session":"churn"}')
        peak = d.rss_kb() - rss0
        mx = Mux(ws)
        await mx.wait(lambda: len(mx.of("churn", "joined")) + told([m for _, m in mx.msgs]) >= n,
                      timeout=60, what="an answer to every join")
        await mx.wait(lambda: len(mx.of("churn", "left")) == len(mx.of("churn", "joined")),
                      what="a left for every joined")
        joined, left = len(mx.of("churn", "joined")), len(mx.of("churn", "left"))
        limits = [m for _, m in mx.msgs if m["type"] == "error" and m["code"] == "limit"]
        # a join refused: its leave finds no session (not_started)
        await mx.wait(lambda: joined + left + told([m for _, m in mx.msgs]) >= 2 * n,
                      what="an answer to every message")
        assert joined + left + told([m for _, m in mx.msgs]) == 2 * n
        errs = [m for _, m in mx.msgs if m["type"] == "error"]
        assert {e["code"] for e in errs} <= {"limit", "not_started"}, {e["code"] for e in errs}
        note(f"{n} join/leave unread: {joined} joined and left, {len(limits)} limit errors "
             f"(+{sum(m.get('dropped', 0) for _, m in mx.msgs)} dropped); RSS "
             f"{peak / 1024:+.1f} MiB at the end of the churn")
        await mx.close()
        await asyncio.sleep(0.2)
        assert d.metrics()["visemed_sessions"] == 0

    with Daemon() as d:
        d.drops_expected = True
        arun(main(d))


def test_frames_stay_on_their_connection():
    """Three mux connections: A produces session a-only; B (JSON) and C
    (binary frames, its sids a generation on from A's) joined other
    sessions, one of which B produces.  B and C receive no frame of a-only
    (by name, by A's sid), A none of B's session.  Fails on a daemon that
    batches frames across connections or sends a session's frames to a
    connection that did not join it."""
    sp = speech("bob")

    async def main(d):
        a = await Mux.open(d)
        b = await Mux.open(d)
        c = await Mux.open(d, "?frames=binary")
        await c.join("dummy")
        await c.send({"type": "leave", "session": "dummy"})
        await c.wait(lambda: c.of("dummy", "left"), what="left")
        a_sid = await a.join("a-only")
        await b.join("b-only")
        c_sid = await c.join("c-only")
        assert c_sid != a_sid, (c_sid, a_sid)
        await asyncio.gather(mux_run(a, "a-only", sp), mux_run(b, "b-only", sp))
        assert len(a.of("a-only", "frame")) == len(sp.render())
        assert len(b.of("b-only", "frame")) == len(sp.render())
        assert not [m for s, m in b.msgs if s == "a-only"], "a-only's messages reached B"
        assert not [m for s, m in a.msgs if s == "b-only"], "b-only's messages reached A"
        assert not [f for f in c.binary if f["sid"] != c_sid], "foreign frames reached C"
        assert not [m for s, m in c.msgs if s in ("a-only", "b-only")], "foreign messages at C"
        for x in (a, b, c):
            await x.close()

    with Daemon() as d:
        arun(main(d))


def test_error_flood_keeps_ended():
    """A session of a mux connection sends 1000 bad messages and its end in
    one burst: its control queue (8 places) cannot hold 1000 errors; the
    errors beyond it are dropped and counted ("dropped" on a later message),
    ready and ended always get through, the counts add up to 1000, and a
    quiet session on the same connection equals render.  Fails on a daemon
    whose full control queue drops `ended` (or the errors) silently."""
    sp = speech("sea")
    n = 1000

    async def main(d):
        mx = await Mux.open(d)
        await mx.join("noisy")
        await mx.join("quiet")
        await mx.send(dict(start_msg(sp.rate, "asap"), session="noisy"))
        await mx.wait(lambda: mx.of("noisy", "ready"), what="ready")
        await mx.send({"type": "phonemes", "session": "noisy", "alphabet": "espeak",
                       "items": sp.items})
        await mx.audio("noisy", sp.pcm)
        quiet = asyncio.ensure_future(mux_run(mx, "quiet", sp))
        bad = json.dumps({"type": "nonsense", "session": "noisy"})
        for _ in range(n):
            await mx.send(bad)
        await mx.send({"type": "end", "session": "noisy"})
        await mx.wait(lambda: mx.of("noisy", "ended"), what="noisy's ended")
        await quiet
        await mx.wait(lambda: told([m for s, m in mx.msgs if s == "noisy"]) >= n,
                      what="every error told")
        mine = [m for s, m in mx.msgs if s == "noisy"]
        dropped = sum(m.get("dropped", 0) for m in mine)
        errs = [m for m in mine if m["type"] == "error"]
        assert told(mine) == n, (told(mine), len(errs), dropped)
        assert {e["code"] for e in errs} == {"unknown_type"}, {e["code"] for e in errs}
        e = mx.of("noisy", "ended")[0]
        assert e["reason"] == "end" and e["frames"] == len(sp.render()), e
        assert len(mx.of("noisy", "frame")) == e["frames"]
        qf = mx.of("quiet", "frame")
        assert len(qf) == len(sp.render()) and not mx.errors("quiet")
        assert_same_frames(qf, sp.render(), "quiet", daemon=d)
        note(f"{n} bad messages: {len(errs)} errors arrived, {dropped} counted as dropped; "
             f"ended arrived ({e['frames']} frames)")
        await mx.close()

    with Daemon() as d:
        arun(main(d))


TEXTS = ("The quick brown fox jumps over the lazy dog.",
         "Bob may pop the bubble, mum bought a map.")


def test_speak_audio_over_mux():
    """speak on two sessions of one mux connection: each session's audio
    (binary messages: its sid, then s16le) equals byte for byte what the
    same speaks return on plain connections of a daemon that synthesised
    the same texts in the same order (espeak-ng carries state from one
    text to the next), both sessions' frames are equal too, the audio of media time t
    leaves before the frame at t, and ended after the last audio.  Fails on
    a daemon that sends no speech audio over mux (before this change), mixes
    two sessions' audio, or sends it out of order."""
    if "\n  say " not in os.popen(f"{os.environ['VISEMED']} --help").read():
        raise tap.Skip("this build has no espeak-ng")

    async def plain(d):
        cs = [await Client.open(d.url(f"p{i}"), f"p{i}") for i in range(2)]
        readies = []
        for c, text in zip(cs, TEXTS):
            # in this order: the engine synthesises the texts as they came,
            # and two sockets' messages may be read in either order
            await c.send({"type": "speak", "text": text, "pacing": "asap"})
            readies.append(await c.next("ready", 60))
        out = []
        for c, ready in zip(cs, readies):
            await c.next("ended", 60)
            out.append((ready["sample_rate"], b"".join(m for m in c.msgs if isinstance(m, bytes)),
                        c.frames()))
            await c.close()
        return out

    async def mux(d):
        mx = await Mux.open(d)
        for i in range(2):
            await mx.join(f"m{i}")
        for i, text in enumerate(TEXTS):
            await mx.send({"type": "speak", "session": f"m{i}", "text": text, "pacing": "asap"})
        await mx.wait(lambda: all(mx.of(f"m{i}", "ended") for i in range(2)), timeout=60,
                      what="both ended")
        out = []
        for i in range(2):
            s = f"m{i}"
            rate = mx.of(s, "ready")[0]["sample_rate"]
            seq = [m for x, m in mx.msgs if x == s]
            sent = 0
            for m in seq:
                if m["type"] == "audio":
                    sent += m["bytes"] // 2
                elif m["type"] == "frame":
                    assert sent >= min(m["t"] * rate, len(mx.speech[mx.sid[s]]) // 2) - 1, \
                        (s, m["seq"], sent)
            assert seq[-1]["type"] == "ended" and seq[-1]["reason"] == "end", seq[-1]
            assert all(m["bytes"] <= 2048 for m in seq if m["type"] == "audio")
            out.append((rate, mx.speech[mx.sid[s]], mx.of(s, "frame")))
        await mx.close()
        return out

    with Daemon() as d:
        want = arun(plain(d))
    with Daemon() as d:
        got = arun(mux(d))
    for i, ((gr, ga, gf), (wr, wa, wf)) in enumerate(zip(got, want)):
        assert gr == wr, (gr, wr)
        assert ga and ga == wa, f"session {i}: {len(ga)} bytes of audio, plain {len(wa)}"
        assert len(gf) == len(wf), (i, len(gf), len(wf))
        bad = [(g["seq"], g["w"][:3], w["w"][:3]) for g, w in zip(gf, wf)
               if g["w"] != w["w"] or g["seq"] != w["seq"]]
        # (The second text's last frames differed now and then: its
        # synthesis could end between the session's taking of phonemes and
        # its look at whether it had ended, so its last phoneme was never
        # taken; fixed in speak_feed.)
        assert not bad, (i, len(bad), bad[:3])
        note(f"mux session {i}: {len(ga)} bytes of speech equal the plain connection's, "
             f"{len(gf) - len(bad)} of {len(gf)} frames equal")


TESTS = [test_upgrade_needs_a_token, test_watcher_cannot_produce, test_session_glob_on_join,
         test_mux_cannot_take_another_clients_session, test_join_flood, test_binary_junk_flood,
         test_join_leave_churn, test_frames_stay_on_their_connection,
         test_error_flood_keeps_ended, test_speak_audio_over_mux]

if __name__ == "__main__":
    only = os.environ.get("VISEMED_MUX_ATTACK_TESTS")
    tap.run([t for t in TESTS if not only or t.__name__ in only.split(",")])
