"""The attacks of an adversarial run against visemed serve, each a
regression test: the daemon started on loopback, hostile clients on real
sockets (python3-websockets), the victim a real producer.  The daemon and
its clients are serve_util.py's, the speech test_serve.py's.

Each test fails on the daemon before the fix it names: audio injection into
another session's message, takeover after `ended`, lock-out by connections
that never start, squatting every place of a session, invalid UTF-8 in error
texts, "start\\u0000x", a large message's buffer kept for the connection's
life, and floods that one client address or the recogniser make.
"""
import asyncio
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import test_serve as ts  # noqa: E402
from serve_util import Client, Daemon, arun, note, start_msg  # noqa: E402
from test_serve import speech, utterance  # noqa: E402


def test_no_audio_injection():
    """A stranger opens a binary message (refused: not_producer), waits until
    the producer has begun one, then sends continuation frames: they must
    not join the producer's audio (the victim's `ended` says what it sent)."""
    sp = speech("hello")
    second = len(sp.pcm) // 2

    async def main(d):
        url = d.url("victim")
        p = await Client.open(url, "producer")
        x = await Client.open(url, "stranger")
        await p.send(start_msg(sp.rate, "asap"))
        await p.next("ready")
        p_open, x_sent = asyncio.Event(), asyncio.Event()

        async def stranger():
            yield b"\0\0" * 160  # FIN=0: refused
            await p_open.wait()
            for _ in range(4):  # 2 s of continuation frames
                yield b"\x10\x10" * (sp.rate // 2)
            x_sent.set()

        async def producer():
            yield sp.pcm[:second]
            p_open.set()
            await x_sent.wait()
            await asyncio.sleep(0.1)
            yield sp.pcm[second:]

        xs = asyncio.ensure_future(x.ws.send(stranger()))
        await x.error("not_producer")
        await p.ws.send(producer())
        await xs
        await p.send({"type": "end"})
        e = await p.next("ended", timeout=20)
        want = len(sp.pcm) / 2 / sp.rate
        note(f"producer sent {want:.3f} s, the stranger 2 s of continuations: ended "
             f"{e['duration_s']:.3f} s")
        assert abs(e["duration_s"] - want) < 1e-6, e
        await p.close()
        await x.close()

    with Daemon() as d:
        arun(main(d))


def test_no_takeover_after_ended():
    """After `ended` the session is still its owner's: a stranger's start
    gets not_producer, the owner's next start works."""
    sp = speech("hello")

    async def main(d):
        url = d.url("npc-1")
        owner = await Client.open(url, "owner")
        x = await Client.open(url, "stranger")
        await utterance(owner, sp, "asap")
        await owner.next("ended", timeout=20)
        await x.send(start_msg(sp.rate, "asap"))
        e = await x.error("not_producer")
        note(f"stranger's start after ended: {e['message']!r}")
        await utterance(owner, sp, "asap")
        e2 = await owner.next("ended", timeout=20)
        assert e2["frames"] == len(sp.render()), e2
        assert not [m for m in owner.errors()], owner.errors()
        await owner.close()
        await x.close()

    with Daemon() as d:
        arun(main(d))


def test_no_lock_out_by_unstarted_sessions():
    """Connections opened and closed in a burst leave no session behind; held
    open without a start, the oldest gives its place up after
    session_start_timeout_s when a new session needs one."""
    cfg = {"limits": {"max_sessions": 20, "session_start_timeout_s": 1}}
    sp = speech("hello")

    async def main(d):
        # a burst: 60 connections to distinct sessions, opened and closed
        for i in range(0, 60, 20):
            cs = await asyncio.gather(*[Client.open(d.url(f"burst-{i + k}"), f"b{i + k}")
                                        for k in range(20)])
            await asyncio.gather(*[c.close() for c in cs])
        await asyncio.sleep(0.1)
        m = d.metrics()
        assert m["visemed_sessions"] == 0, m["visemed_sessions"]
        v = await Client.open(d.url("right-after"), "right after")
        await utterance(v, sp, "asap")
        await v.next("ended", timeout=20)
        await v.close()
        # held open: 20 sessions nobody starts fill max_sessions
        held = [await Client.open(d.url(f"held-{k}"), f"h{k}") for k in range(20)]
        late = await Client.open(d.url("late"), "late")
        await late.error("too_many_sessions", fatal=True)  # none is old enough yet
        await asyncio.sleep(1.2)
        v = await Client.open(d.url("after-timeout"), "after timeout")
        e = await held[0].error("too_many_sessions", fatal=True)
        note(f"the oldest unstarted session gave its place up: {e['message']!r}")
        await utterance(v, sp, "asap")
        await v.next("ended", timeout=20)
        assert all(not h.closed for h in held[1:])
        for c in held[1:] + [v]:
            await c.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_limits_per_address():
    """One client address: at most max_connections_per_address connections
    (then too_many_connections, fatal) and max_sessions_per_address sessions
    it owns (then a start gets limit, not fatal); the others go on."""
    cfg = {"limits": {"max_connections_per_address": 4, "max_sessions_per_address": 2}}
    sp = speech("hello")

    async def main(d):
        cs = [await Client.open(d.url(f"s{k}"), f"c{k}") for k in range(4)]
        extra = await Client.open(d.url("s9"), "fifth")
        e = await extra.error("too_many_connections", fatal=True)
        await extra.wait_closed(5)
        note(f"fifth connection: {e['message']!r}")
        for c in cs[:2]:
            await utterance(c, sp, "asap")
        await cs[2].send(start_msg(sp.rate, "asap"))
        e = await cs[2].error("limit")
        note(f"third session of one address: {e['message']!r}")
        for c in cs[:2]:
            e = await c.next("ended", timeout=20)
            assert e["frames"] == len(sp.render()), e
        # an owner leaves: its place is free
        await cs[0].close()
        await utterance(cs[2], sp, "asap")
        await cs[2].next("ended", timeout=20)
        for c in cs[1:]:
            await c.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_recognising_sessions_capped():
    """max_recognising_sessions: a start with "phonemes": "recognize" beyond
    it gets limit; client-phoneme sessions are not counted."""
    if not ts.have_recogniser():
        raise ts.tap.Skip("this build has no recogniser")
    cfg = {"limits": {"max_recognising_sessions": 1}}
    sp = speech("hello")

    async def main(d):
        a = await Client.open(d.url("r1"), "a")
        b = await Client.open(d.url("r2"), "b")
        c = await Client.open(d.url("r3"), "c")
        await a.send(start_msg(sp.rate, "realtime", phonemes="recognize"))
        assert (await a.next("ready"))["phonemes"] == "recognize"
        await b.send(start_msg(sp.rate, "asap", phonemes="recognize"))
        e = await b.error("limit")
        note(f"second recognising session: {e['message']!r}")
        await utterance(c, sp, "asap")
        ec = await c.next("ended", timeout=20)
        assert ec["frames"] == len(sp.render()), ec
        await a.send({"type": "end"})
        await a.next("ended", timeout=20)
        await b.send(start_msg(sp.rate, "asap", phonemes="recognize"))
        await b.next("ready")
        for x in (a, b, c):
            await x.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_error_texts_are_utf8_and_nul_refused():
    """Error texts quote what the client sent, cut to a length: a cut in the
    middle of a character must not reach the client (websockets closes with
    1007 on invalid UTF-8).  "start\\u0000x" is not start."""
    async def main(d):
        c = await Client.open(d.url("utf8"), "c")
        await c.send("")  # an empty first message: no buffer yet (UBSan found a NULL memcpy)
        await c.error("bad_json")
        await c.send('{"type": "' + "a" * 39 + '\u20ac\u20ac"}')
        e = await c.error("unknown_type")
        note(f"cut type: {e['message']!r}")
        await c.send('{"type": "start\\u0000x", "sample_rate": 16000, "encoding": "s16le"}')
        await c.error("bad_json")
        await c.send({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                      "voice": "\u00e9" * 60})
        e = await c.error("bad_field")
        assert not c.closed and not c.of("ready")
        await c.close()

    with Daemon() as d:
        arun(main(d))


def test_large_message_buffer_returned():
    """A connection that sent a message of nearly max_message_bytes keeps no
    buffer of that size: 40 such connections leave the daemon's memory where
    it was (before the fix: +40 MiB until they close)."""
    async def main(d):
        cs = [await Client.open(d.url(f"big{k}"), f"big{k}") for k in range(40)]
        await asyncio.sleep(0.2)
        before = d.rss_kb()
        big = json.dumps({"type": "emotion", "emotion": "x" * (1000 * 1000)})
        for c in cs:
            await c.send(big)
            await c.next("error")  # not_started: the message was read whole
        grown = d.rss_kb() - before
        held = d.counter("visemed_rx_buffer_bytes")
        note(f"40 connections after a 1 MB message each: {held / 1024:.0f} KiB of text buffers "
             f"held, RSS {grown / 1024:+.1f} MiB")
        assert held <= 40 * 16384, f"{held} bytes of text buffers held"
        if "address" not in os.environ.get("VISEMED_SANITIZERS", "") and \
                not os.environ.get("ASAN_OPTIONS"):  # ASan keeps what is freed a while
            assert grown < 12 * 1024, f"RSS grew by {grown} KiB"
        for c in cs:
            await c.close()

    with Daemon() as d:
        arun(main(d))


def test_huge_phoneme_message_refused_unread():
    """A phoneme message of 25k items: what fits in the queue is taken, the
    rest refused in one summary; the session goes on and so does another."""
    sp = speech("hello")

    async def main(d):
        x = await Client.open(d.url("flood"), "flood")
        v = await Client.open(d.url("victim"), "victim")
        await x.send(start_msg(16000, "realtime"))
        await x.next("ready")
        items = [{"p": "a", "start": round(0.5 + i * 1e-4, 4),
                  "end": round(0.5 + (i + 1) * 1e-4, 4)} for i in range(25000)]
        msg = json.dumps({"type": "phonemes", "items": items}, separators=(",", ":"))
        assert len(msg) < 1 << 20, len(msg)
        victim = asyncio.ensure_future(utterance(v, sp, "realtime", stream=True))
        for _ in range(3):
            await x.send(msg)
        await victim
        e = await v.next("ended", timeout=30)
        ts.assert_seq(v.frames(), "victim", d.loss_ok(), count=len(sp.render()))
        errs = x.errors()
        assert any("more items refused" in m["message"] for m in errs), errs[-3:]
        note(f"3 messages of 25000 items: {len(errs)} errors to the sender; the victim "
             f"{len(v.frames())} of {e['frames']} frames, skipped ticks {d.skipped():.0f}")
        await x.close()
        await v.close()

    with Daemon() as d:
        arun(main(d))


TESTS = [test_no_audio_injection, test_no_takeover_after_ended,
         test_no_lock_out_by_unstarted_sessions, test_limits_per_address,
         test_recognising_sessions_capped, test_error_texts_are_utf8_and_nul_refused,
         test_large_message_buffer_returned, test_huge_phoneme_message_refused_unread]

if __name__ == "__main__":
    ts.main(TESTS)
