#!/usr/bin/python3
"""Soak of `visemed serve`: minutes of mixed load against one real daemon on
loopback, by hand (never a test; results in docs/BENCHMARKS.md, "Soak").

    VISEMED=build/src/visemed /usr/bin/python3 bench/soak.py --minutes 30

- Healthy sessions: --sessions workers, each in a loop: a new session id,
  0-2 watchers, a producer streaming TTS speech (visemed say, several texts,
  voices, speeds and pitches; some utterances recognised by the daemon when
  the build can) at real time in 20 ms chunks, end, ended; every consumer's
  frames are checked: seq consecutive from 0 to ended.frames - 1 but for
  frames the daemon itself counted as skipped (or replaced by a late tick)
  while the utterance ran, and every frame equal to `visemed render` of the
  same speech within 1e-6.
- Bad clients, --bad-rate a second: malformed JSON, unknown types, bad
  fields, bad phoneme times, NUL in a type, 1.1 MB text, 20k-item phoneme
  messages, audio and start from strangers in a healthy session, fragmented
  binary/continuation tricks on a raw socket, bursts of connections, held
  connections never started, consumers that never read.  Each must get an
  error or be closed.
- SIGHUP every --hup-every s, alternating two valid configs, every fifth a
  broken one (the daemon must say it keeps the running settings).
- Every 10 s a line: RSS, /metrics, what the clients did.
- At the end a RESULT line and a table; exit status 1 if a healthy session
  lost a frame (or got a different one), a bad client got no answer, a
  reload misbehaved, or the daemon died, exited nonzero on SIGTERM or wrote
  a sanitizer report.

The daemon and its clients are tests/serve_util.py's; the speech and the
frame checks are tests/test_serve.py's.
"""
import argparse
import asyncio
import collections
import concurrent.futures
import os
import random
import re
import resource
import shutil
import signal
import socket
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = os.path.join(os.path.dirname(HERE), "tests")


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--visemed", default=os.environ.get("VISEMED", "build/src/visemed"),
                   help="the binary (default: $VISEMED or build/src/visemed)")
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--sessions", type=int, default=16, help="healthy workers (default 16)")
    p.add_argument("--bad-rate", type=float, default=4.0,
                   help="bad clients started a second (default 4)")
    p.add_argument("--hup-every", type=float, default=60.0, help="seconds between SIGHUPs")
    p.add_argument("--recognize-share", type=float, default=0.1,
                   help="share of healthy utterances recognised by the daemon (default 0.1)")
    p.add_argument("--bad-kinds", help="only these kinds of bad client (comma-separated; "
                   "to find which one does something)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--log", help="copy the daemon's stderr here at the end")
    return p.parse_args()


ARGS = parse_args()
os.environ["VISEMED"] = os.path.abspath(ARGS.visemed)
sys.path.insert(0, TESTS)

import websockets  # noqa: E402  (Debian's python3-websockets)

from serve_util import Client, Daemon, start_msg  # noqa: E402
from test_serve import (TEXTS, Speech, assert_same_frames, have_recogniser,  # noqa: E402
                        parse_server_frames, raw_ws_connect, send_audio, utterance)

FPS = 60
SANITIZER = re.compile(r"Sanitizer|runtime error:|free\(\): ")

# Two valid configurations the SIGHUPs alternate between, and broken ones.
# Every client comes from 127.0.0.1: the per-address limits are raised so
# that the healthy sessions are never refused because of the bad clients.
CONFIG_A = {"limits": {"max_connections_per_address": 1024, "max_sessions_per_address": 512,
                       "client_max_lag_s": 2, "max_phonemes_queued": 256,
                       "session_start_timeout_s": 5},
            "log": {"lines_per_session_per_s": 5}}
CONFIG_B = {"limits": {"max_connections_per_address": 768, "max_sessions_per_address": 384,
                       "client_max_lag_s": 3, "max_phonemes_queued": 512,
                       "session_start_timeout_s": 8},
            "log": {"lines_per_session_per_s": 20}}
BROKEN = ['{"limits": {"max_sessions": 10,',               # not JSON
          '{"limits": {"max_sessions": "many"}}',          # a bad value
          '{"fps": 60, "lookahead_ms": -40}']              # out of range


# ---------------------------------------------------------------------------
# State shared by the tasks

class Soak:
    def __init__(self):
        self.t0 = time.monotonic()
        self.stop = False
        self.died = None
        self.samples = []          # (monotonic, metrics dict), every second
        self.live = {}             # session id -> (producer Client, ends at monotonic)
        self.utterances = 0
        self.recognised = 0
        self.frames_checked = 0    # frames received by healthy consumers and compared
        self.consumers_checked = 0
        self.skipped_seen = 0      # frames of render never produced (missed ticks)
        self.missing = 0           # frames produced but not received, all healthy consumers
        self.lost = 0              # of those, not explained by late ticks
        self.differ = 0            # frames different from render
        self.mismatch = 0          # of those, with the audio in time and the frame on time
        self.differ_client = 0     # of those, the client's audio or end left late
        self.differ_late_frame = 0  # of those, the frame arrived late
        self.max_late = 0.0        # the most an audio chunk left behind real time
        self.late_utterances = 0   # utterances with a chunk more than LATE_S behind
        self.late_ends = 0         # utterances whose end left after its last frame was due
        self.by_lookahead = collections.Counter()
        self.leads = collections.Counter()
        self.failures = []         # texts
        self.producer_errors = collections.Counter()
        self.bad_sent = 0
        self.bad_errors = 0        # error messages received by bad clients
        self.bad = collections.defaultdict(collections.Counter)  # kind -> outcome -> n
        self.bad_running = 0
        self.hups = collections.Counter()
        self.rss = []              # (s since start, KiB)
        self.lines = 0

    def el(self):
        return time.monotonic() - self.t0

    def fail(self, text):
        self.failures.append(f"[{self.el():6.0f}s] {text}")
        print(f"FAIL [{self.el():6.0f}s] {text}", flush=True)


S = Soak()


def counter(m, name):
    return m.get(name, 0.0)


def window(t0, t1):
    """Daemon-counted skipped frames and late ticks from before t0 to after t1."""
    before = [m for t, m in S.samples if t <= t0] or [S.samples[0][1]]
    after = [m for t, m in S.samples if t >= t1] or [S.samples[-1][1]]
    b, a = before[-1], after[0]
    return (counter(a, "visemed_frames_skipped_total") - counter(b, "visemed_frames_skipped_total"),
            counter(a, "visemed_ticks_late_total") - counter(b, "visemed_ticks_late_total"))


async def sample_after(t1, timeout=15.0):
    end = time.monotonic() + timeout
    while (not S.samples or S.samples[-1][0] < t1) and time.monotonic() < end:
        await asyncio.sleep(0.2)


# ---------------------------------------------------------------------------
# Material

VOICES = ["en-us", "en", "en-gb-scotland", "en-029", "en-gb-x-rp", "en-us-nyc"]
SPEEDS = [130, 160, 175, 200, 230]
PITCHES = [25, 40, 50, 65, 80]


LEADS = [0.0, 0.2]                    # s the audio leads real time
LOOKAHEADS = [None, None, 300]        # ms; None: the daemon's (120)
LOOKAHEADS_REC = [None, 500]           # None: a recognising session's (250)
TOL = 1e-6 + 1e-9                      # 1e-6, and the 6th decimal of both printed


def la_opts(la):
    return ("--lookahead", str(la)) if la else ()


def material(rng, n=12):
    names = [k for k in TEXTS if k != "longer"]
    out = []
    for i in range(n):
        text = names[i % len(names)]
        v, s, p = rng.choice(VOICES), rng.choice(SPEEDS), rng.choice(PITCHES)
        sp = Speech(f"soak{i}-{text}", TEXTS[text],
                    ("--tts-voice", v, "--speed", str(s), "--pitch", str(p)))
        sp.label = f"{text}/{v}/{s}wpm/p{p}"
        for la in set(LOOKAHEADS):
            sp.render(*la_opts(la))  # computed now, before the load
        out.append(sp)
    return out


# ---------------------------------------------------------------------------
# Healthy sessions

LATE_S = 0.04      # a chunk this much behind real time counts as a late client
MARGIN_S = 0.010   # audio must be in this long before a frame is due to count it
FRAME_LATE_S = 0.015  # a frame leaves up to 1/(4 fps) after it is due: beyond, late
CHUNK_S = 0.02


def record_sends(c):
    """Wraps c.send to note when each binary message (an audio chunk) left:
    c.sends."""
    orig = c.send
    c.sends = []

    c.end_at = None

    async def send(obj):
        await orig(obj)
        if isinstance(obj, bytes):
            c.sends.append(time.monotonic())
        elif isinstance(obj, dict) and obj.get("type") == "end":
            c.end_at = time.monotonic()
    c.send = send


def lateness(sends):
    """How far behind real time each audio chunk left (s), relative to the first."""
    return [t - (sends[0] + i * CHUNK_S) for i, t in enumerate(sends)] if sends else []


def arrival_prefix_max(sends):
    """For each chunk j: the latest a chunk 0..j left, in s after the first
    (the daemon's clock of the utterance starts when the first arrives)."""
    out, m = [], 0.0
    for t in sends:
        m = max(m, t - sends[0])
        out.append(m)
    return out


def audio_in_time(arrived, end_arr, duration, t, la_s):
    """Frame at media time t is due lookahead after t on the utterance's
    clock and may use the audio up to t + lookahead: did every chunk up to
    that (and the next) leave more than MARGIN_S before the frame was due,
    and, for a frame that looks at the end of the audio, the end message
    too (end_arr: when it left, on the same clock)?"""
    due = t + la_s - MARGIN_S
    if t + la_s + CHUNK_S >= duration and (end_arr is None or end_arr > due):
        return False
    j = int((t + la_s) / CHUNK_S) + 1
    if not arrived:
        return True
    return arrived[min(j, len(arrived) - 1)] <= due


async def stream_ahead(c, sp, lead_s, **start_extra):
    """An utterance whose audio leads real time by lead_s: start, ready,
    phonemes (40 a message), the first lead_s of audio at once, the rest in
    CHUNK_S chunks at real time, end (a TTS client that has its audio
    before it plays it)."""
    await c.send(start_msg(sp.rate, **start_extra))
    await c.next("ready")
    for i in range(0, len(sp.items), 40):
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items[i:i + 40]})
    step = int(sp.rate * CHUNK_S) * 2
    lead = int(round(lead_s / CHUNK_S))
    t0 = time.monotonic()
    for i, off in enumerate(range(0, len(sp.pcm), step)):
        delay = t0 + (i - lead) * CHUNK_S - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        await c.send(sp.pcm[off:off + step])
    await c.send({"type": "end"})


def check_consumer(c, ended, want, sends0, arrived, end_arr, duration, la_s, what, t0, t1):
    """Frames of one consumer of a healthy utterance.  The session's own
    skipped frames are len(want) - ended.frames (missed ticks produce
    nothing); what the consumer lost is ended.frames - received (at most one
    a late tick of the daemon may replace).  A frame that differs from
    render is explained when the producer's audio for it left too late
    (audio_in_time: the client's fault), or when the frame itself arrived
    more than FRAME_LATE_S after it was due (the daemon ran late, and may
    have made it before reading audio that was waiting in its socket; or
    this client read late: the two cannot be told apart here).
    Returns (checked, skipped here, lost, unexplained lost, differing,
    differing unexplained)."""
    frames = c.frames()
    seqs = [f["seq"] for f in frames]
    if any(b <= a for a, b in zip(seqs, seqs[1:])):
        S.fail(f"{what}: seq not rising")
    if seqs and seqs[-1] > len(want) - 1 and \
            audio_in_time(arrived, end_arr, duration, (len(want) - 1) / FPS, la_s):
        S.fail(f"{what}: seq {seqs[0]}..{seqs[-1]} beyond render's 0..{len(want) - 1} with "
               f"the end message in time")
    if seqs and seqs[0] < 0:
        S.fail(f"{what}: seq {seqs[0]}")
    by_seq = {f["seq"]: f for f in want}
    differ = unexplained_differ = 0
    first_bad = None
    for g, r in zip(frames, c.frame_times()):
        w = by_seq.get(g["seq"])
        if w is None:
            continue
        try:
            assert_same_frames([g], [w], what, tol=TOL)
        except AssertionError as e:
            differ += 1
            if not audio_in_time(arrived, end_arr, duration, g["t"], la_s):
                S.differ_client += 1
            elif r - (sends0 + g["t"] + la_s) > FRAME_LATE_S:
                S.differ_late_frame += 1
            else:
                unexplained_differ += 1
                first_bad = first_bad or str(e)
    if unexplained_differ:
        S.fail(f"{what}: {unexplained_differ} frames differ from render with the audio in "
               f"time (first: {first_bad})")
    skipped_here = max(0, len(want) - ended["frames"])
    lost = ended["frames"] - len(frames)
    skipped, late_ticks = window(t0, t1)
    if skipped_here > skipped:
        S.fail(f"{what}: {skipped_here} frames of render's {len(want)} never produced, the "
               f"daemon counted {skipped:.0f} skipped meanwhile")
    unexplained = max(0, lost - int(late_ticks)) if lost >= 0 else -lost
    if unexplained:
        gaps = [(a, b) for a, b in zip([-1] + seqs, seqs + [len(want)]) if b != a + 1]
        S.fail(f"{what}: ended says {ended['frames']} frames produced, {len(frames)} arrived "
               f"(gaps {gaps[:6]}); the daemon ran {late_ticks:.0f} ticks late meanwhile")
    return len(frames), skipped_here, lost, unexplained, differ, unexplained_differ


async def healthy_worker(d, i, speeches, rec):
    rng = random.Random(ARGS.seed * 1000 + i)
    n = 0
    while not S.stop:
        n += 1
        sid = f"h{i}-{n}"
        sp = rng.choice(speeches)
        recognise = rec and rng.random() < ARGS.recognize_share
        nwatch = rng.choice([0, 0, 1, 2])
        clients = []
        try:
            for k in range(nwatch):
                clients.append(await Client.open(d.url(sid), f"{sid}-w{k}"))
            prod = await Client.open(d.url(sid), sid)
            record_sends(prod)
            clients.insert(0, prod)
            t0 = time.monotonic()
            S.live[sid] = (prod, t0 + sp.duration)
            lead = 0.0
            if recognise:
                la = rng.choice(LOOKAHEADS_REC)
                want = sp.render_recognised(*la_opts(la))
                await prod.send(dict(start_msg(sp.rate), phonemes="recognize",
                                     **({"lookahead_ms": la} if la else {})))
                await prod.next("ready")
                await send_audio(prod, sp.pcm, sp.rate, stream=True)
                await prod.send({"type": "end"})
            else:
                la = rng.choice(LOOKAHEADS)
                want = sp.render(*la_opts(la))
                lead = rng.choice(LEADS)
                extra = {"lookahead_ms": la} if la else {}
                if lead:
                    await stream_ahead(prod, sp, lead, **extra)
                else:
                    await utterance(prod, sp, stream=True, **extra)
                S.leads[lead] += 1
            ended = [await c.next("ended", timeout=30) for c in clients]
            late = lateness(prod.sends)
            arrived = arrival_prefix_max(prod.sends)
            la_s = (la or (250 if recognise else 120)) / 1000.0
            end_arr = prod.end_at - prod.sends[0] if prod.end_at and prod.sends else None
            S.late_ends += end_arr is not None and end_arr > sp.duration + la_s - MARGIN_S
            S.live.pop(sid, None)
            t1 = time.monotonic()
            await sample_after(t1 + 0.5)
            for c, e in zip(clients, ended):
                what = f"{c.name} ({sp.label}{', recognised' if recognise else ''}, " \
                    f"lookahead {la_s * 1000:.0f} ms, lead {lead:g} s)"
                if e != ended[0]:
                    S.fail(f"{what}: ended {e} differs from the producer's {ended[0]}")
                checked, skipped, lost, unexplained, differ, bad = \
                    check_consumer(c, e, want, prod.sends[0], arrived, end_arr, sp.duration,
                                   la_s, what, t0, t1)
                S.frames_checked += checked
                S.skipped_seen += skipped
                S.missing += lost
                S.lost += unexplained
                S.differ += differ
                S.mismatch += bad
                S.consumers_checked += 1
            S.max_late = max(S.max_late, max(late, default=0.0))
            S.late_utterances += max(late, default=0.0) > LATE_S
            for e in prod.errors():
                S.producer_errors[e.get("code")] += 1
            S.utterances += 1
            S.by_lookahead[f"{'recognised, ' if recognise else ''}lookahead "
                           f"{la or ('250' if recognise else '120')} ms"] += 1
            S.recognised += recognise
        except (AssertionError, OSError, asyncio.TimeoutError,
                websockets.WebSocketException) as e:
            if not S.stop:
                S.fail(f"healthy session {sid} ({sp.label}): {type(e).__name__}: {e}")
        finally:
            S.live.pop(sid, None)
            for c in clients:
                try:
                    await c.close()
                except Exception:  # noqa: BLE001 (a close that fails loses nothing)
                    pass


# ---------------------------------------------------------------------------
# Bad clients

BAD_N = [0]


def fresh(prefix="bad"):
    BAD_N[0] += 1
    return f"{prefix}-{BAD_N[0]}"


def a_live_session(rng, min_left=0.0):
    now = time.monotonic()
    ids = [k for k, (_, end) in S.live.items() if end - now >= min_left]
    return rng.choice(ids) if ids else None


async def answer(c, timeout=15.0):
    """'error:CODE' for the next error, 'closed' if the daemon closed the
    connection first, 'none' if nothing came."""
    try:
        e = await c.next("error", timeout=timeout)
        S.bad_errors += 1
        return f"error:{e.get('code')}"
    except AssertionError:
        return "closed" if c.closed else "none"


async def send_bad(c, msg):
    S.bad_sent += 1
    await c.send(msg)


BAD_JSON = ['{"type":', 'not json', '[1, 2, 3]', '{"type": "start", "sample_rate": 16000',
            '"start"', '{"type": "start",, }', '{}}', '']
UNKNOWN = [{"type": "dance"}, {"no": "type"}, {"type": 5}, {"type": None}, {"type": "START"},
           {"type": ""}, {"type": ["start"]}]
BAD_FIELDS = [start_msg("16000"), start_msg(5), start_msg(10 ** 9), start_msg(16000, "warp"),
              dict(start_msg(16000), encoding="mp3"), dict(start_msg(16000), channels=2),
              dict(start_msg(16000), lookahead_ms=-5), dict(start_msg(16000), voice=7),
              dict(start_msg(16000), frames="yes"), dict(start_msg(16000), emotion="bored"),
              dict(start_msg(16000), phonemes="guess"), {"type": "start"}]
BAD_TIMES = [{"p": "a", "start": -1, "end": 0.1}, {"p": "a", "start": 0.5, "end": 0.2},
             {"p": "a", "start": 1e300, "end": 1e301}, {"p": "a", "start": "x", "end": 1},
             {"p": "a", "start": 0.1}, {"p": 7, "start": 0.1, "end": 0.2}]
FLOOD = None   # a 20k-item phonemes message, made once


async def bad_simple(d, rng, kind):
    c = await Client.open(d.url(fresh()), kind)
    try:
        if kind == "bad_json":
            await send_bad(c, rng.choice(BAD_JSON))
        elif kind == "unknown_type":
            await send_bad(c, rng.choice(UNKNOWN))
        elif kind == "bad_field":
            await send_bad(c, rng.choice(BAD_FIELDS))
        elif kind == "not_started":
            await send_bad(c, rng.choice([{"type": "end"}, {"type": "emotion", "emotion": "happy"},
                                          {"type": "phonemes", "items": []}, b"\x00\x01" * 320]))
        elif kind == "nul":
            await send_bad(c, '{"type": "start\\u0000x", "sample_rate": 16000, '
                           '"encoding": "s16le"}')
        elif kind == "big":
            await send_bad(c, '{"type": "start", "pad": "' + "a" * 1_100_000 + '"}')
        elif kind in ("bad_times", "flood"):
            await c.send(start_msg(16000, rng.choice(["asap", "realtime"])))
            await c.next("ready")
            if kind == "bad_times":
                await send_bad(c, {"type": "phonemes", "alphabet": "sampa",
                                   "items": rng.sample(BAD_TIMES, rng.randint(1, 4))})
            else:
                await send_bad(c, FLOOD)
        return await answer(c)
    finally:
        await c.close()


async def bad_stranger(d, rng, kind):
    """In a healthy session: a stranger's audio, or a takeover (start, and
    perhaps end, from someone who is not the producer)."""
    sid = a_live_session(rng, 1.0)
    if sid is None:
        return "skipped (no live session)"
    c = await Client.open(d.url(sid), f"{kind}@{sid}")
    try:
        if kind == "stranger_audio":
            await send_bad(c, os.urandom(640))
            return await answer(c)
        await send_bad(c, start_msg(16000))
        out = await answer(c)
        if c.of("ready") and any(m.get("session") == sid for m in c.of("ready")[1:]) \
                and sid in S.live:
            S.fail(f"takeover of {sid}: the stranger's start was answered with ready")
        if rng.random() < 0.5:
            await send_bad(c, {"type": "end"})
            out2 = await answer(c)
            out += "+" + out2
        return out
    finally:
        await c.close()


def ws_frame(op, payload, fin=True):
    """A masked client-to-server WebSocket frame."""
    n = len(payload)
    b0 = (0x80 if fin else 0) | op
    if n < 126:
        hdr = struct.pack("!BB", b0, 0x80 | n)
    elif n < 65536:
        hdr = struct.pack("!BBH", b0, 0x80 | 126, n)
    else:
        hdr = struct.pack("!BBQ", b0, 0x80 | 127, n)
    mask = os.urandom(4)
    return hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def raw_exchange(port, path, frames, timeout=10.0):
    """Sends the frames on a raw WebSocket and reads until an error message
    or the end of the stream: 'error:CODE', 'closed' or 'none'."""
    s = raw_ws_connect(port, path, rcvbuf=1 << 16, mss=1400)
    try:
        try:
            for f in frames:
                s.sendall(f)
        except OSError:  # the daemon closed it before the rest was sent
            return "closed"
        buf = b""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s.settimeout(max(0.05, end - time.monotonic()))
            try:
                chunk = s.recv(65536)
            except socket.timeout:
                break
            except OSError:
                return "closed"
            if not chunk:
                return "closed"
            buf += chunk
            errs = [m for m in parse_server_frames(buf) if m.get("type") == "error"]
            if errs:
                return f"error:{errs[0].get('code')}"
        return "none"
    finally:
        s.close()


async def bad_fragment(d, rng, kind):
    sid = a_live_session(rng, 1.0)
    if sid is None:
        return "skipped (no live session)"
    pcm = os.urandom(640)
    variant = rng.choice(["binary", "bare_continuation", "text"])
    if variant == "binary":      # binary FIN=0, then continuations (the injection trick)
        frames = [ws_frame(2, pcm, fin=False), ws_frame(0, pcm, fin=False), ws_frame(0, pcm)]
    elif variant == "bare_continuation":   # a continuation with nothing to continue
        frames = [ws_frame(0, pcm)]
    else:                        # a start in two fragments from a stranger
        txt = b'{"type": "start", "sample_rate": 16000, "encoding": "s16le"}'
        frames = [ws_frame(1, txt[:13], fin=False), ws_frame(0, txt[13:])]
    S.bad_sent += 1
    out = await asyncio.to_thread(raw_exchange, d.port, f"/v1/sessions/{sid}", frames)
    if out.startswith("error:"):
        S.bad_errors += 1
    return f"{variant}:{out}"


async def bad_burst(d, rng, kind):
    """20-40 connections opened at once, then all closed (half of them
    dropped without a close handshake)."""
    n = rng.randint(20, 40)
    res = await asyncio.gather(*[websockets.connect(d.url(fresh("burst")), compression=None,
                                                    ping_interval=None, open_timeout=15,
                                                    close_timeout=3) for _ in range(n)],
                               return_exceptions=True)
    ok = [w for w in res if not isinstance(w, BaseException)]
    for k, w in enumerate(ok):
        if k % 2:
            w.transport.abort()
    await asyncio.gather(*[w.close() for k, w in enumerate(ok) if not k % 2],
                         return_exceptions=True)
    S.bad_sent += n
    return "all opened" if len(ok) == n else f"{n - len(ok)} refused"


async def bad_hold(d, rng, kind):
    """A connection that never starts, held 6-12 s."""
    c = await Client.open(d.url(fresh("hold")), "hold")
    try:
        await asyncio.sleep(rng.uniform(6, 12))
        return "closed by the daemon" if c.closed else "held"
    finally:
        await c.close()


def no_read(port, path, hold_s):
    """A consumer with a tiny receive buffer that reads nothing for hold_s
    (past the end of the session's utterance), then drains what is there:
    'closed' if the stream ends (the daemon dropped it), else 'open'."""
    s = raw_ws_connect(port, path)
    try:
        time.sleep(hold_s)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            s.settimeout(max(0.05, end - time.monotonic()))
            try:
                if not s.recv(65536):
                    return "closed"
            except socket.timeout:
                return "open"
            except OSError:
                return "closed"
        return "open"
    finally:
        s.close()


async def bad_noread(d, rng, kind):
    sid = a_live_session(rng, 4.0)
    if sid is None:
        return "skipped (no live session)"
    S.bad_sent += 1
    _, ends = S.live.get(sid, (None, time.monotonic()))
    out = await asyncio.to_thread(no_read, d.port, f"/v1/sessions/{sid}",
                                  max(5.0, ends - time.monotonic() + 6.0))
    return out if out == "closed" else "open (the session ended before its socket filled)"


KINDS = {  # kind: (function, weight)
    "bad_json": (bad_simple, 3), "unknown_type": (bad_simple, 2), "bad_field": (bad_simple, 3),
    "not_started": (bad_simple, 2), "nul": (bad_simple, 2), "bad_times": (bad_simple, 2),
    "big": (bad_simple, 0.5), "flood": (bad_simple, 0.4),
    "stranger_audio": (bad_stranger, 2), "takeover": (bad_stranger, 2),
    "fragment": (bad_fragment, 2), "burst": (bad_burst, 0.2), "hold": (bad_hold, 0.5),
    "noread": (bad_noread, 0.4),
}


async def bad_one(d, rng, kind):
    S.bad_running += 1
    try:
        out = await KINDS[kind][0](d, rng, kind)
    except Exception as e:  # noqa: BLE001 (whatever it is, it is reported)
        out = f"client failed: {type(e).__name__}"
        if not S.stop and S.died is None:
            S.fail(f"bad client {kind}: {type(e).__name__}: {e}")
    finally:
        S.bad_running -= 1
    S.bad[kind][out] += 1
    if out == "none" or out.endswith(":none"):
        S.fail(f"bad client {kind}: neither an error nor closed")


async def bad_clients(d):
    global FLOOD
    import json
    FLOOD = json.dumps({"type": "phonemes", "alphabet": "espeak",
                        "items": [{"p": "a", "start": k * 0.01, "end": k * 0.01 + 0.01}
                                  for k in range(20000)]})
    rng = random.Random(ARGS.seed)
    kinds = ARGS.bad_kinds.split(",") if ARGS.bad_kinds else list(KINDS)
    if ARGS.bad_rate <= 0:
        return
    weights = [KINDS[k][1] for k in kinds]
    tasks = set()
    period = 1.0 / ARGS.bad_rate
    nxt = time.monotonic()
    while not S.stop:
        nxt += period
        await asyncio.sleep(max(0.0, nxt - time.monotonic()))
        if S.bad_running >= 24:
            continue
        t = asyncio.ensure_future(bad_one(d, rng, rng.choices(kinds, weights)[0]))
        tasks.add(t)
        t.add_done_callback(tasks.discard)
    if tasks:
        await asyncio.wait(tasks, timeout=30)


# ---------------------------------------------------------------------------
# SIGHUP, metrics, monitoring

async def wait_log(d, needles, after, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with open(d.err_path, errors="replace") as f:
            f.seek(after)
            text = f.read()
        for line in text.splitlines():
            for n in needles:
                if n in line:
                    return n, line
        await asyncio.sleep(0.1)
    return None, None


async def hups(d):
    k = 0
    while not S.stop:
        end = time.monotonic() + ARGS.hup_every
        while not S.stop and time.monotonic() < end:
            await asyncio.sleep(0.5)
        if S.stop:
            break
        broken = k % 5 == 4
        d.write_config(BROKEN[(k // 5) % len(BROKEN)] if broken else
                       (CONFIG_B if k % 2 == 0 else CONFIG_A))
        after = os.path.getsize(d.err_path)
        d.proc.send_signal(signal.SIGHUP)
        got, line = await wait_log(d, ["visemed: reloaded", "visemed: reload failed"], after)
        want = "visemed: reload failed" if broken else "visemed: reloaded"
        what = "broken" if broken else "valid"
        if got == want:
            S.hups[f"{what}: {'kept the running settings' if broken else 'reloaded'}"] += 1
        else:
            S.hups[f"{what}: WRONG"] += 1
            S.fail(f"SIGHUP with a {what} config: {line or 'no log line'}")
        k += 1
        if broken:  # the next valid one at once: the broken one must not stick
            d.write_config(CONFIG_A)
            after = os.path.getsize(d.err_path)
            d.proc.send_signal(signal.SIGHUP)
            got, line = await wait_log(d, ["visemed: reloaded", "visemed: reload failed"],
                                       after)
            S.hups["valid after broken: " + ("reloaded" if got == "visemed: reloaded"
                                             else "WRONG")] += 1
            if got != "visemed: reloaded":
                S.fail(f"SIGHUP with a valid config after a broken one: {line}")


async def sampler(d):
    while True:  # until cancelled, after the workers
        if not d.alive():
            S.died = d.proc.returncode
            S.fail(f"the daemon died (status {S.died})")
            S.stop = True
            return
        try:
            m = await asyncio.to_thread(d.metrics)
            S.samples.append((time.monotonic(), m))
        except (OSError, AssertionError) as e:
            S.fail(f"/metrics: {e}")
        await asyncio.sleep(1.0)


def cpu_self():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def cpu_of(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rejected(m):
    out = {}
    for k, v in m.items():
        r = re.fullmatch(r'visemed_rejected_messages_total\{reason="([a-z_]+)"\}', k)
        if r and v:
            out[r.group(1)] = int(v)
    return out


async def monitor(d):
    last = (time.monotonic(), cpu_self(), cpu_of(d.proc.pid))
    while not S.stop:
        await asyncio.sleep(10.0)
        if not d.alive() or not S.samples:
            continue
        now, cs, cd = time.monotonic(), cpu_self(), cpu_of(d.proc.pid)
        rss = d.rss_kb()
        S.rss.append((S.el(), rss))
        m = S.samples[-1][1]
        rej = " ".join(f"{k}={v}" for k, v in sorted(rejected(m).items()))
        print(f"[{S.el():5.0f}s] rss {rss} KiB | sessions {counter(m, 'visemed_sessions'):.0f} "
              f"clients {counter(m, 'visemed_clients'):.0f} | sent "
              f"{counter(m, 'visemed_frames_sent_total'):.0f} skipped "
              f"{counter(m, 'visemed_frames_skipped_total'):.0f} late "
              f"{counter(m, 'visemed_ticks_late_total'):.0f} dropped "
              f"{counter(m, 'visemed_frames_dropped_total'):.0f} | utterances {S.utterances} "
              f"frames {S.frames_checked} lost {S.lost} | bad {S.bad_sent} errors "
              f"{S.bad_errors} | cpu client {100 * (cs - last[1]) / (now - last[0]):.0f}% "
              f"daemon {100 * (cd - last[2]) / (now - last[0]):.0f}% | rejected {rej}",
              flush=True)
        last = (now, cs, cd)


# ---------------------------------------------------------------------------
# The run

def rss_at(s):
    """The RSS sample nearest to s seconds after the start."""
    if not S.rss:
        return None
    return min(S.rss, key=lambda x: abs(x[0] - s))[1]


def slope_kib_min(warm_s):
    pts = [(t / 60.0, r) for t, r in S.rss if t >= warm_s]
    if len(pts) < 3:
        return None
    mx = sum(t for t, _ in pts) / len(pts)
    my = sum(r for _, r in pts) / len(pts)
    den = sum((t - mx) ** 2 for t, _ in pts)
    return sum((t - mx) * (r - my) for t, r in pts) / den if den else None


async def run(d, speeches, rec):
    # Raw sockets block in threads (up to ~20 s each): more than the default 6.
    asyncio.get_running_loop().set_default_executor(
        concurrent.futures.ThreadPoolExecutor(max_workers=64))
    S.samples.append((time.monotonic(), d.metrics()))
    tasks = [asyncio.ensure_future(sampler(d)), asyncio.ensure_future(monitor(d)),
             asyncio.ensure_future(hups(d)), asyncio.ensure_future(bad_clients(d))]
    workers = [asyncio.ensure_future(healthy_worker(d, i, speeches, rec))
               for i in range(ARGS.sessions)]
    end = S.t0 + ARGS.minutes * 60
    while time.monotonic() < end and not S.stop:
        await asyncio.sleep(0.5)
    S.stop = True
    # The workers finish the utterance they are in (up to its end).
    await asyncio.wait(workers + tasks[2:], timeout=60)
    for t in workers + tasks:
        t.cancel()
    await asyncio.gather(*workers, *tasks, return_exceptions=True)
    if d.alive():
        S.rss.append((S.el(), d.rss_kb()))
        S.samples.append((time.monotonic(), d.metrics()))


def main():
    print(f"# soak: {ARGS.minutes:g} min, {ARGS.sessions} healthy workers, "
          f"{ARGS.bad_rate:g} bad clients/s, SIGHUP every {ARGS.hup_every:g} s; "
          f"{os.environ['VISEMED']}", flush=True)
    nproc, load0 = os.cpu_count(), os.getloadavg()
    rng = random.Random(ARGS.seed)
    t = time.monotonic()
    speeches = material(rng)
    rec = have_recogniser()
    if rec:
        for sp in speeches:
            for la in set(LOOKAHEADS_REC):
                sp.render_recognised(*la_opts(la))
    print(f"# material: {len(speeches)} utterances of {min(s.duration for s in speeches):.1f}-"
          f"{max(s.duration for s in speeches):.1f} s ({time.monotonic() - t:.0f} s to make); "
          f"recogniser: {'yes' if rec else 'no'}; nproc {nproc}; load average "
          f"{load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}", flush=True)
    for sp in speeches:
        print(f"#   {sp.label}: {sp.duration:.1f} s, {len(sp.items)} phonemes", flush=True)

    d = Daemon(CONFIG_A, name="soak")
    cpu0, dcpu0 = cpu_self(), cpu_of(d.proc.pid)
    S.t0 = time.monotonic()
    try:
        asyncio.run(run(d, speeches, rec))
    except KeyboardInterrupt:
        S.fail("interrupted")
    wall = time.monotonic() - S.t0
    client_cpu = (cpu_self() - cpu0) / wall
    alive = d.alive()
    daemon_cpu = (cpu_of(d.proc.pid) - dcpu0) / wall if alive else float("nan")
    healthz = None
    if alive:
        try:
            healthz = d.http("/healthz")[0]
        except OSError as e:
            healthz = str(e)
    status = d.stop()
    load1 = os.getloadavg()
    err = d.stderr()
    if ARGS.log:
        shutil.copyfile(d.err_path, ARGS.log)
    san = [x for x in err.splitlines() if SANITIZER.search(x)]
    if not alive and S.died is None:
        S.died = status
    if status != 0:
        S.fail(f"the daemon exited {status} on SIGTERM")
    if san:
        S.fail(f"sanitizer output: {san[:5]}")
    m = S.samples[-1][1]

    warm = 120.0
    r2, r10, rend = rss_at(120), rss_at(600), S.rss[-1][1] if S.rss else None
    rmax = max((r for _, r in S.rss), default=None)
    slope = slope_kib_min(warm)
    skipped = counter(m, "visemed_frames_skipped_total")
    late = counter(m, "visemed_ticks_late_total")
    ok = not S.failures
    print(f"RESULT {'ok' if ok else 'FAIL'}: {wall / 60:.1f} min, {S.utterances} healthy "
          f"utterances, {S.frames_checked} frames checked, {S.lost} lost, {S.mismatch} "
          f"different, {skipped:.0f} skipped {late:.0f} late, bad {S.bad_sent} sent "
          f"{S.bad_errors} errors, RSS {r2}/{r10}/{rend}/{rmax} KiB (2 min/10 min/end/max) "
          f"{slope if slope is None else round(slope, 1)} KiB/min after {warm:.0f} s, "
          f"exit {status}, sanitizer lines {len(san)}", flush=True)
    rows = [
        ("duration", f"{wall / 60:.1f} min"),
        ("healthy workers", f"{ARGS.sessions}"),
        ("healthy utterances completed", f"{S.utterances} ({S.recognised} recognised by the "
                                         "daemon)"),
        ("consumers checked (producers + watchers)", f"{S.consumers_checked}"),
        ("frames checked (seq and equal to render, 1e-6)", f"{S.frames_checked}"),
        ("utterances by audio lead (s ahead of real time)",
         ", ".join(f"{k:g} s: {v}" for k, v in sorted(S.leads.items()))),
        ("utterances by lookahead", ", ".join(f"{k}: {v}" for k, v in
                                              sorted(S.by_lookahead.items()))),
        ("frames never produced (the sessions' missed ticks)", f"{S.skipped_seen}"),
        ("frames produced but not received (healthy consumers)", f"{S.missing}"),
        ("  of those not explained by late ticks: LOST", f"{S.lost}"),
        ("frames different from render", f"{S.differ}"),
        ("  of those: the client's audio/end left late", f"{S.differ_client}"),
        ("  of those: the frame arrived > 15 ms after due", f"{S.differ_late_frame}"),
        ("  of those with all in time: WRONG", f"{S.mismatch}"),
        ("client audio: the latest chunk behind real time", f"{1000 * S.max_late:.0f} ms; "
                                                           f"{S.late_utterances} utterances "
                                                           f"with one > {1000 * LATE_S:.0f} ms; "
                                                           f"{S.late_ends} whose end message "
                                                           "left after their last frame was "
                                                           "due"),
        ("errors to healthy producers", ", ".join(f"{k} {v}" for k, v in
                                                 S.producer_errors.items()) or "none"),
        ("frames sent by the daemon", f"{counter(m, 'visemed_frames_sent_total'):.0f}"),
        ("skipped frames / late ticks (daemon)", f"{skipped:.0f} / {late:.0f}"),
        ("ticks over budget", f"{counter(m, 'visemed_ticks_over_budget_total'):.0f}"),
        ("frames dropped (slow consumers: the non-reading ones)",
         f"{counter(m, 'visemed_frames_dropped_total'):.0f}"),
        ("connections (daemon)", f"{counter(m, 'visemed_connections_total'):.0f}"),
        ("bad messages/connections sent", f"{S.bad_sent}"),
        ("errors received by bad clients", f"{S.bad_errors}"),
        ("rejected by the daemon", " ".join(f"{k}={v}" for k, v in
                                            sorted(rejected(m).items()))),
        ("SIGHUPs", ", ".join(f"{k} {v}" for k, v in sorted(S.hups.items())) or "none"),
        ("RSS at 2 min / 10 min / end / max", f"{r2} / {r10} / {rend} / {rmax} KiB"),
        ("RSS growth after 2 min", "n/a" if slope is None else f"{slope:.1f} KiB/min"),
        ("client CPU (this Python process)", f"{100 * client_cpu:.0f}% of a core"),
        ("daemon CPU", f"{100 * daemon_cpu:.0f}% of a core"),
        ("nproc; load average before -> after",
         f"{nproc}; {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} -> "
         f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}"),
        ("daemon alive at the end; /healthz", f"{alive}; {healthz}"),
        ("exit status on SIGTERM; sanitizer lines", f"{status}; {len(san)}"),
    ]
    w = max(len(a) for a, _ in rows)
    print("| " + "what".ljust(w) + " | figure |")
    print("|" + "-" * (w + 2) + "|--------|")
    for a, b in rows:
        print(f"| {a.ljust(w)} | {b} |")
    print("\nbad clients (kind: outcome count):")
    for kind in sorted(S.bad):
        print(f"  {kind}: " + ", ".join(f"{o} {n}" for o, n in S.bad[kind].most_common()))
    if S.failures:
        print(f"\n{len(S.failures)} failures (first 30):")
        for f in S.failures[:30]:
            print("  " + f)
    if san:
        print("\nsanitizer output:\n" + "\n".join(san[:20]))
    sys.stdout.flush()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
