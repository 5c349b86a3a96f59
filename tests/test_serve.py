"""visemed serve end to end: the daemon started as a process on a free port,
real WebSocket clients (python3-websockets) and raw sockets talking the
protocol of docs/PROTOCOL.md to it, real TTS speech from visemed say as the
producers' audio and phonemes.  Every test starts its own daemon.

Timing: performance is measured by the benchmarks, not here.  Frame pacing
is checked by structure (seq consecutive, t = seq / fps exactly) and by the
median inter-arrival time with a generous bound, so that the file passes
under AddressSanitizer on a loaded 2-core machine too: a consumer may miss
only the frames the daemon itself accounts for in /metrics (ticks skipped
or late), and test_missed_ticks_keep_render_frames makes such gaps on
purpose (SIGSTOP).

Debugging: VISEMED_SERVE_TESTS=test_a,test_b runs only those; a failing
test prints the daemon's sanitizer report and last log lines as comments.
"""
import asyncio
import base64
import fcntl
import json
import math
import os
import random
import signal
import socket
import statistics
import struct
import subprocess
import sys
import termios
import time
import wave

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402  (Debian's python3-websockets, 10.x)

from serve_util import (  # noqa: E402  (the daemon and clients, shared with test_security)
    TMP, VISEMED, Client, Daemon, arun, note, parse_metrics, start_msg)

FPS = 60
LOOKAHEAD_MS = 120


# ---------------------------------------------------------------------------
# Material: speech and phonemes from visemed say, frames from visemed render

def run(*args, timeout=60):
    return subprocess.run([VISEMED, *args], capture_output=True, text=True, timeout=timeout)


class Speech:
    """visemed say [SAY_OPTS] TEXT -o DIR: the PCM bytes, the phoneme items
    and the frames render makes of them.  say_opts: e.g. ("--tts-voice",
    "en-gb", "--speed", "140") (bench/soak.py varies the material)."""

    def __init__(self, name, text, say_opts=()):
        self.dir = os.path.join(TMP, "say-" + name)
        r = run("say", *say_opts, text, "-o", self.dir)
        assert r.returncode == 0, f"say {text!r}: {r.stderr}"
        self.wav = os.path.join(self.dir, "speech.wav")
        self.jsonl = os.path.join(self.dir, "phonemes.jsonl")
        with wave.open(self.wav) as w:
            assert (w.getsampwidth(), w.getnchannels()) == (2, 1)
            self.rate = w.getframerate()
            self.pcm = w.readframes(w.getnframes())
        self.duration = len(self.pcm) / 2 / self.rate
        with open(self.jsonl) as f:
            self.items = [json.loads(x) for x in f if x.strip()]
        with open(os.path.join(self.dir, "frames.csv")) as f:
            self.csv_header = f.readline().strip().split(",")
        self.names = self.csv_header[3:]
        self._renders = {}

    def render_recognised(self, *opts):
        """The frames of visemed render --format json without phonemes: what
        a recognising session makes of the same audio."""
        key = ("recognised",) + opts
        if key not in self._renders:
            r = run("render", self.wav, "--format", "json", *opts)
            assert r.returncode == 0, r.stderr
            msgs = [json.loads(x) for x in r.stdout.splitlines()]
            self._renders[key] = [m for m in msgs if m["type"] == "frame"]
        return self._renders[key]

    def render(self, *opts):
        """The frames of visemed render --format json (the daemon's defaults)."""
        if opts not in self._renders:
            r = run("render", self.wav, self.jsonl, "--alphabet", "espeak", "--format", "json",
                    *opts)
            assert r.returncode == 0, r.stderr
            msgs = [json.loads(x) for x in r.stdout.splitlines()]
            self._renders[opts] = [m for m in msgs if m["type"] == "frame"]
        return self._renders[opts]


SPEECH = {}
TEXTS = {
    "hello": "Hello world, this is visemed.",
    "fox": "The quick brown fox jumps over the lazy dog.",
    "bob": "Bob may pop the bubble, mum bought a map.",
    "sea": "She sells sea shells by the sea shore.",
    "rain": "Rain in the north, sunshine everywhere else tomorrow.",
    "game": "I cannot believe we actually won the whole game today.",
    "train": "On Monday the little red train carried seven sleepy passengers over the "
             "hills to the sea.",
    "long": "Every morning the old fisherman walked down to the harbour, checked his "
            "nets, and talked with the seagulls about the weather, the tides and the "
            "price of bread.",
}
TEXTS["longer"] = TEXTS["long"] + " " + TEXTS["long"]  # 16.6 s: time for a socket to fill


def speech(name):
    if name not in SPEECH:
        SPEECH[name] = Speech(name, TEXTS[name])
    return SPEECH[name]


def tone_pcm(rate, dur_s, f0=130.0, amp=5000):
    """A voiced harmonic tone (a crude vowel), s16le bytes."""
    n = int(round(rate * dur_s))
    return struct.pack(f"<{n}h", *(int(amp * sum(math.sin(2 * math.pi * f0 * h * i / rate) / h
                                                  for h in range(1, 6))) for i in range(n)))


def frame_diff(got, want):
    """Largest |w| difference between frames and the frames of the same seq
    in want (every seq of got must be in want)."""
    by_seq = {f["seq"]: f for f in want}
    worst = 0.0
    for g in got:
        w = by_seq.get(g["seq"])
        assert w is not None, f"frame {g['seq']} is not in the reference"
        assert len(g["w"]) == len(w["w"])
        worst = max(worst, max(abs(x - y) for x, y in zip(g["w"], w["w"])))
    return worst


def assert_same_frames(got, want, what, tol=1e-6, daemon=None):
    """Every frame received equals the reference frame of the same seq:
    time, weights (within tol), f0 and intensity.  (How many arrived is
    assert_seq's business.)  With `daemon`: a daemon that had to make frames
    before their audio had come or been analysed (visemed_frames_early_total:
    a producer the busy machine starved; visemed_ticks_over_budget_total: a
    tick too slow for its period; OPERATIONS.md) keeps its clock and may
    differ from render there, which is noted instead."""
    by_seq = {f["seq"]: f for f in want}
    bad_frames = []
    for g in got:
        w = by_seq.get(g["seq"])
        assert w is not None, f"{what}: frame {g['seq']} is not in render's {len(want)}"
        assert abs(g["t"] - w["t"]) <= 1e-6, (what, g["seq"], g["t"], w["t"])
        assert len(g["w"]) == len(w["w"]), (what, g["seq"], len(g["w"]), len(w["w"]))
        bad = [(i, x, y) for i, (x, y) in enumerate(zip(g["w"], w["w"])) if abs(x - y) > tol]
        if bad or abs(g["f0_hz"] - w["f0_hz"]) > 1e-6 or \
                abs(g["intensity_db"] - w["intensity_db"]) > 1e-6:
            bad_frames.append((g["seq"], bad[:4], g["f0_hz"], w["f0_hz"]))
    if not bad_frames:
        return
    m = daemon.metrics() if daemon else {}
    over = m.get("visemed_ticks_over_budget_total", 0)
    early = m.get("visemed_frames_early_total", 0)
    if over > 0 or early > 0:
        note(f"{what}: {len(bad_frames)} frames differ from render; the daemon made frames over "
             f"budget in {over:.0f} ticks and {early:.0f} frames before their audio had come "
             f"(a busy machine): first {bad_frames[0]}")
        return
    seq, bad, f0, f0w = bad_frames[0]
    raise AssertionError(f"{what}: frame {seq} differs from render (index, daemon, render): "
                         f"{bad}, f0 {f0} / {f0w}")


def assert_seq(frames, what, skipped=0, first=0, count=None, fps=FPS):
    """seq rising from `first` (to first + count - 1), t = seq / fps exactly,
    and no frame missing but those of ticks the daemon itself counted as
    missed (`skipped`: visemed_frames_skipped_total over the test; a loaded
    2-core machine may cause some, a consumer must never lose one).
    Returns the number missing."""
    seqs = [f["seq"] for f in frames]
    assert seqs, f"{what}: no frames"
    back = [(a, b) for a, b in zip(seqs, seqs[1:]) if b <= a]
    assert not back, f"{what}: seq not rising: {back[:5]}"
    for f in frames:
        assert abs(f["t"] - f["seq"] / fps) <= 1e-6, (what, f["seq"], f["t"])
    assert seqs[0] >= first, (what, seqs[0], first)
    if count is not None:
        assert seqs[-1] <= first + count - 1, (what, seqs[-1], first + count - 1)
        span = count
    else:
        span = seqs[-1] - first + 1
    missing = span - len(seqs)
    gaps = ([(first - 1, seqs[0])] if seqs[0] != first else []) + \
        [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    if count is not None and seqs[-1] != first + count - 1:
        gaps.append((seqs[-1], first + count))
    assert missing <= skipped, \
        f"{what}: {missing} frames missing (gaps {gaps[:5]}), the daemon counted " \
        f"{skipped:.0f} skipped"
    return missing


def assert_ended(ended, frames, d, what):
    """ended counts the frames produced: those received, plus any that a
    late tick of the daemon replaced before it could write them (at most
    one a late tick)."""
    lost = ended["frames"] - len(frames)
    late = d.late()
    assert 0 <= lost <= late, \
        f"{what}: ended says {ended['frames']} frames, {len(frames)} arrived; the daemon " \
        f"ran {late:.0f} ticks late"


def assert_same_seqs(a, b, what):
    """Two consumers of one session: the frames both received are the same."""
    bs = {f["seq"]: f for f in b}
    common = [f for f in a if f["seq"] in bs]
    assert len(common) >= 0.9 * max(len(a), len(b)), (what, len(common), len(a), len(b))
    for f in common:
        assert f == bs[f["seq"]], f"{what}: frame {f['seq']} differs"


def intervals_ms(times):
    return [(b - a) * 1e3 for a, b in zip(times, times[1:])]


async def send_audio(c, pcm, rate, stream=False, chunk_s=0.02, stop=None):
    """All the audio in one message, or in chunks of chunk_s at real time
    (chunk i leaves chunk_s * i after the first) until the asyncio.Event
    stop is set.  Returns the number of bytes sent."""
    if not stream:
        await c.send(pcm)
        return len(pcm)
    step = int(rate * chunk_s) * 2
    t0 = time.monotonic()
    sent = 0
    for i, off in enumerate(range(0, len(pcm), step)):
        if stop is not None and stop.is_set():
            break
        delay = t0 + i * chunk_s - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        await c.send(pcm[off:off + step])
        sent += len(pcm[off:off + step])
    return sent


async def utterance(c, sp, pacing="realtime", stream=False, end=True, stop=None,
                    **start_extra):
    """A producer's whole utterance of Speech sp: start, wait for ready,
    phonemes (in messages of 40 items, under 4 kB), audio (streamed: until
    stop is set; c.sent_s is the audio sent, in seconds), end.  Returns the
    ready message."""
    await c.send(start_msg(sp.rate, pacing, **start_extra))
    ready = await c.next("ready")
    for i in range(0, len(sp.items), 40):
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items[i:i + 40]})
    c.sent_s = await send_audio(c, sp.pcm, sp.rate, stream, stop=stop) / 2 / sp.rate
    if end:
        await c.send({"type": "end"})
    return ready


# ---------------------------------------------------------------------------
# 1. HTTP

def test_http_healthz_metrics_404():
    with Daemon() as d:
        status, body, ctype = d.http("/healthz")
        assert (status, body) == (200, "ok\n"), (status, body)
        status, body, ctype = d.http("/metrics")
        assert status == 200, status
        assert ctype.startswith("text/plain") and "version=0.0.4" in ctype, ctype
        m = parse_metrics(body)
        for name in ["visemed_sessions", "visemed_clients", "visemed_frames_sent_total",
                     "visemed_ticks_late_total", "visemed_frames_skipped_total",
                     "visemed_frames_dropped_total", "visemed_ring_overruns_total",
                     "visemed_tick_duration_seconds_sum",
                     "visemed_tick_duration_seconds_count"]:
            assert name in m, f"{name} not in /metrics"
            if not name.startswith("visemed_tick_duration"):
                assert f"# TYPE {name} " in body, f"no TYPE line for {name}"
        assert "# TYPE visemed_tick_duration_seconds summary" in body
        codes = ["bad_json", "unknown_type", "bad_field", "bad_time", "overlap", "too_late",
                 "too_early", "queue_full", "unknown_phoneme", "not_started", "not_producer",
                 "odd_length", "unsupported", "too_big", "too_many_sessions",
                 "too_many_clients", "bad_path", "too_slow", "shutdown", "limit",
                 "too_many_connections", "forbidden", "draining"]
        rej = d.rejected(m)
        assert sorted(rej) == sorted(codes), sorted(rej)
        assert all(v == 0 for v in rej.values()), rej
        assert m["visemed_sessions"] == 0 and m["visemed_clients"] == 0, m
        # the pacing clock runs: ticks at 4 x fps
        t1 = m.get("visemed_ticks_total", 0)
        time.sleep(0.5)
        t2 = d.metrics().get("visemed_ticks_total", 0)
        note(f"pacing ticks in 0.5 s: {t2 - t1:.0f} (4 x 60 Hz = 120)")
        assert t2 - t1 > 30, (t1, t2)
        # (/ is the preview page: docs/CLIENTS.md, tests/js/client.test.mjs)
        for path in ["/nope", "/v1/sessions/x", "/healthz/more", "/metricsx", "/preview.jsx"]:
            status, body, _ = d.http(path)
            assert status == 404, (path, status)
            assert body.strip(), path


# ---------------------------------------------------------------------------
# 2. Frame rate and ordering

def test_realtime_frame_rate_and_order():
    sp = speech("hello")

    async def main(d):
        before = d.metrics()
        c = await Client.open(d.url("rate"))
        t_send = time.monotonic()
        ready = await utterance(c, sp, "realtime", stream=True)
        ended = await c.next("ended", timeout=30)
        frames, times = c.frames(), c.frame_times()
        assert ready["names"] == sp.names, ready
        assert ready["fps"] == FPS and ready["lookahead_ms"] == LOOKAHEAD_MS, ready
        assert ready["session"] == "rate" and ready["pacing"] == "realtime", ready
        assert ready["sample_rate"] == sp.rate, ready
        n_want = math.ceil(sp.duration * FPS - 1e-9)
        assert n_want == len(sp.render()), (n_want, len(sp.render()))
        missing = assert_seq(frames, "realtime", d.loss_ok(), count=n_want)
        assert_ended(ended, frames, d, "realtime")
        assert ended["reason"] == "end", ended
        assert abs(ended["duration_s"] - sp.duration) < 1e-5, (ended, sp.duration)
        assert c.msgs.index(ended) == len(c.msgs) - 1, "ended is the last message"
        for f in frames:
            assert len(f["w"]) == len(sp.names) and all(0 <= w <= 1 for w in f["w"]), f
        iv = intervals_ms(times)
        med = statistics.median(iv)
        span = times[-1] - times[0]
        first = times[0] - t_send
        note(f"realtime: {len(frames)} frames, median interval {med:.2f} ms, "
             f"p10 {sorted(iv)[len(iv) // 10]:.2f} p90 {sorted(iv)[len(iv) * 9 // 10]:.2f} "
             f"max {max(iv):.2f} ms; span {span:.3f} s for {(len(frames) - 1) / FPS:.3f} s; "
             f"first frame {first * 1e3:.0f} ms after start; {missing} missed ticks")
        assert abs(med - 1000 / FPS) <= 3.0, med
        assert 0.75 * (len(frames) - 1) / FPS <= span <= 1.5 * (len(frames) - 1) / FPS, span
        # frame 0 leaves lookahead after the first audio, which follows the start
        assert LOOKAHEAD_MS / 1e3 - 0.005 <= first < 1.5, first
        # audio streamed at real time arrives in time: render's frames
        diff = frame_diff(frames, sp.render())
        note(f"realtime streamed audio vs render: max |dw| {diff:.2g}")
        after = d.metrics()
        sent = after["visemed_frames_sent_total"] - before["visemed_frames_sent_total"]
        assert sent == ended["frames"], (sent, ended)
        assert after["visemed_sessions"] == 1 and after["visemed_clients"] == 1, after
        await c.close()

    with Daemon() as d:
        arun(main(d))


def test_utterance_right_after_start():
    """A client that starts an utterance as soon as the daemon answers
    /healthz (as a supervisor or a test does) gets its frames from seq 0:
    the daemon missed no tick, there is nothing to skip.  (The daemon is
    spawned just after a whole second of CLOCK_MONOTONIC, Python's
    time.monotonic on Linux, so that the result does not depend on luck.)"""
    sp = speech("hello")

    async def main(d, ticks_at_healthz):
        c = await Client.open(d.url("early"))
        t_start = time.monotonic()
        await utterance(c, sp, "realtime")
        ended = await c.next("ended", timeout=30)
        frames = c.frames()
        assert frames, "no frames"
        first_ms = (c.frame_times()[0] - t_start) * 1e3
        note(f"utterance begun {t_start - d.started:.2f} s after the daemon was spawned "
             f"(ticks run when /healthz said ok: {ticks_at_healthz:.0f}): first frame seq "
             f"{frames[0]['seq']} after {first_ms:.0f} ms, {len(frames)} "
             f"frames of {len(sp.render())}; visemed_frames_skipped_total {d.skipped():.0f}")
        # a loaded machine may make the daemon miss a tick or two; not dozens
        assert frames[0]["seq"] <= 5, \
            f"the first {frames[0]['seq']} frames were skipped: the pacing clock was not " \
            f"running yet"
        assert_seq(frames, "right after start-up", d.loss_ok(), count=len(sp.render()))
        assert_ended(ended, frames, d, "right after start-up")
        await c.close()

    while time.monotonic() % 1.0 > 0.02:
        time.sleep(0.002)
    with Daemon(wait_clock=False) as d:
        ticks = d.counter("visemed_ticks_total")
        arun(main(d, ticks))


STOP_AT = [20, 45, 70, 95, 120, 140]  # frames
STOP_S = 0.06


def test_missed_ticks_keep_render_frames():
    """The daemon stopped six times for 60 ms (SIGSTOP, as a loaded machine would)
    during realtime utterances whose audio and phonemes are all in: it
    skips the frames it missed (never a burst) and the frames after the gap
    are still render's frames of the same seq.  Voice auto (the running
    statistics) and male (a fixed profile)."""
    sp = speech("fox")

    async def one(d, voice):
        c = await Client.open(d.url("gap-" + voice), voice)
        await c.send(start_msg(sp.rate, voice=voice))
        await c.next("ready")
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        await c.send(sp.pcm)
        await c.send({"type": "end"})
        return c

    async def main(d):
        cs = [await one(d, v) for v in ("auto", "male")]
        for k in STOP_AT:
            await cs[0].wait_frames(k, timeout=15)
            os.kill(d.proc.pid, signal.SIGSTOP)
            await asyncio.sleep(STOP_S)
            os.kill(d.proc.pid, signal.SIGCONT)
        for c in cs:
            await c.next("ended", timeout=20)
        res = []
        for c, opts in zip(cs, [(), ("--voice", "male")]):
            want = sp.render(*opts)
            fr = c.frames()
            missing = assert_seq(fr, c.name, d.loss_ok(), count=len(want))
            gap = [(a["seq"], b["seq"]) for a, b in zip(fr, fr[1:]) if b["seq"] != a["seq"] + 1]
            after = [f for f in fr if gap and f["seq"] > gap[0][0]]
            res.append((c.name, missing, gap, frame_diff(fr[:STOP_AT[0]], want),
                        frame_diff(after, want) if after else None))
        note(f"SIGSTOP {len(STOP_AT)} x {STOP_S * 1e3:.0f} ms: skipped {d.skipped():.0f}, "
             f"late ticks {d.late():.0f}; (voice, missing, gaps, max |dw| vs render before, "
             f"after the first gap): {res}")
        for name, missing, gap, before, after in res:
            assert missing >= 5 and gap, f"{name}: the stop made no gap ({missing} missing)"
            assert before == 0, (name, before)
            assert after == 0, \
                f"voice {name}: after the skipped frames, the frames differ from render's " \
                f"of the same seq by up to {after:.4f}"
        for c in cs:
            await c.close()

    with Daemon() as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 3. The same frames as visemed render, through a real socket

def test_render_equality_both_pacings():
    sp = speech("fox")
    n = len(sp.pcm) // 2
    f32 = struct.pack(f"<{n}f", *(x / 32768.0 for x in struct.unpack(f"<{n}h", sp.pcm)))
    variants = [  # (name, start fields, render options, audio)
        ("realtime", {"pacing": "realtime"}, (), sp.pcm),
        ("asap", {"pacing": "asap"}, (), sp.pcm),
        ("asap, lookahead 50 ms, voice male", {"pacing": "asap", "lookahead_ms": 50,
                                               "voice": "male"},
         ("--lookahead", "50", "--voice", "male"), sp.pcm),
        ("asap, f32le", {"pacing": "asap", "encoding": "f32le"}, (), f32)]

    async def main(d):
        for i, (what, fields, opts, audio) in enumerate(variants):
            want = sp.render(*opts)
            c = await Client.open(d.url(f"eq-{i}"), what)
            t0 = time.monotonic()
            await c.send(dict(start_msg(sp.rate), **fields))
            ready = await c.next("ready")
            assert ready["pacing"] == fields["pacing"], ready
            assert ready["lookahead_ms"] == fields.get("lookahead_ms", LOOKAHEAD_MS), ready
            await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
            await c.send(audio)
            await c.send({"type": "end"})
            ended = await c.next("ended", timeout=30)
            dt = time.monotonic() - t0
            frames = c.frames()
            missing = assert_seq(frames, what, d.loss_ok(), count=len(want))
            assert_same_frames(frames, want, what, daemon=d)
            assert fields["pacing"] == "realtime" or missing == 0, "asap never skips"
            assert_ended(ended, frames, d, what)
            assert ended["reason"] == "end", ended
            assert abs(ended["duration_s"] - sp.duration) < 1e-5, ended
            note(f"{what}: {len(frames)} of {len(want)} frames, equal to render "
                 f"{' '.join(opts)}, in {dt:.2f} s (audio {sp.duration:.2f} s)")
            if fields["pacing"] == "asap":
                assert dt < sp.duration, "asap is faster than real time"
            else:
                assert dt > sp.duration, "realtime takes the audio's time"
            await c.close()
        assert frame_diff(sp.render(), sp.render("--lookahead", "50", "--voice", "male")) > 0.01

    with Daemon() as d:
        arun(main(d))


def test_whole_file_in_one_message():
    """A producer that sends all of a 16.6 s utterance in one message, further
    ahead of the frames than the track keeps (audio_ahead_s, 10 s): the
    daemon takes what the frames allow, holds the rest back (pausing the
    producer) and every frame still equals render, in both pacings."""
    sp = speech("longer")
    want = sp.render()
    assert sp.duration > 15.0, sp.duration

    async def main(d):
        m0 = d.metrics()
        for pacing in ("asap", "realtime"):
            c = await Client.open(d.url(f"whole-{pacing}"), pacing)
            await c.send(dict(start_msg(sp.rate), pacing=pacing))
            await c.next("ready")
            await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items[:200]})
            await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items[200:]})
            await c.send(sp.pcm)
            await c.send({"type": "end"})
            ended = await c.next("ended", timeout=40)
            frames = c.frames()
            missing = assert_seq(frames, pacing, d.loss_ok(), count=len(want))
            assert pacing == "realtime" or missing == 0, "asap never skips"
            assert_same_frames(frames, want, pacing, daemon=d)
            assert abs(ended["duration_s"] - sp.duration) < 1e-5, ended
            note(f"whole file, {pacing}: {len(frames)} of {len(want)} frames equal to render "
                 f"({sp.duration:.1f} s of audio in one message of {len(sp.pcm)} bytes)")
            await c.close()
        paused = d.metrics()["visemed_producers_paused_total"] - \
            m0["visemed_producers_paused_total"]
        assert paused > 0, "the producers were never held back"

    with Daemon() as d:
        arun(main(d), timeout=120)


def have_recogniser():
    """This build recognises phonemes; False only when it says it has no
    recogniser (any other failure of `align` fails the test)."""
    r = run("align", speech("hello").wav)
    if r.returncode == 0:
        return True
    assert "no phone recogniser" in r.stderr, f"visemed align failed: {r.stderr[-2000:]}"
    return False


def test_recognising_session_equals_render():
    """A session started with "phonemes": "recognize" finds the phonemes in
    the audio itself: its frames equal `visemed render AUDIO.wav` (no
    phonemes) within 1e-6, streamed in real time or sent at once; the mouth
    moves; a phonemes message is refused.  For each recogniser of the build
    (recognition.method; render --recogniser)."""
    if not have_recogniser():
        raise tap.Skip("this build has no phone recogniser: " +
                       run("align", speech("hello").wav).stderr.strip())
    sp = speech("bob")
    methods = ["spectral"]
    if run("align", sp.wav, "--recogniser", "allphone").returncode == 0:
        methods.append("allphone")

    async def main(d, method, want):
        for pacing, stream in (("asap", False), ("realtime", True)):
            c = await Client.open(d.url(f"rec-{pacing}"), pacing)
            await c.send(dict(start_msg(sp.rate), pacing=pacing, phonemes="recognize"))
            ready = await c.next("ready")
            assert ready.get("phonemes") == "recognize", ready
            assert ready["lookahead_ms"] == (250 if method == "allphone" else 175), ready
            await c.send({"type": "phonemes", "items": [{"p": "a", "start": 0, "end": 0.1}]})
            err = await c.next("error")
            assert err["code"] == "unsupported" and "recognises" in err["message"], err
            await send_audio(c, sp.pcm, sp.rate, stream)
            await c.send({"type": "end"})
            await c.next("ended", timeout=30)
            frames = c.frames()
            assert_seq(frames, pacing, d.loss_ok(), count=len(want))
            assert_same_frames(frames, want, pacing, daemon=d)
            note(f"recognising ({method}), {pacing}: {len(frames)} of {len(want)} frames "
                 "equal to render without phonemes")
            await c.close()

    for method in methods:
        want = sp.render_recognised("--recogniser", method)
        assert max(max(f["w"][1:]) for f in want) > 0.3, \
            f"the recognised render ({method}) never opens the mouth"
        with Daemon({"recognition": {"method": method}}) as d:
            arun(main(d, method, want), timeout=60)


def write_wav(path, pcm, rate):
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm)


def render_frames(wav):
    """The frames of visemed render WAV --format json (recognised phonemes)."""
    r = run("render", wav, "--format", "json", timeout=120)
    assert r.returncode == 0, r.stderr
    return [m for m in map(json.loads, r.stdout.splitlines()) if m["type"] == "frame"]


def test_recognising_bad_input():
    """Recognising sessions fed what a microphone or a careless client may
    send, each an utterance on one connection, in turn: silence, white noise,
    a 1-sample message, an odd-length message, speech at 8 and 48 kHz, 66 s
    of speech sent faster than real time, a second start in the middle of an
    utterance, a phonemes message in the middle of one.  Each gives frames
    (equal to `visemed render` of the same audio where it is speech) or a
    clear error, the connection stays usable, and a realtime session of
    another client meanwhile keeps its 60 Hz."""
    if not have_recogniser():
        raise tap.Skip("this build has no phone recogniser")
    bob, longer = speech("bob"), speech("longer")
    wavs = {}
    for rate in (8000, 48000):
        path = os.path.join(TMP, f"bob-{rate}.wav")
        r = subprocess.run(["sox", bob.wav, "-r", str(rate), path], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        with wave.open(path) as w:
            wavs[rate] = (path, w.readframes(w.getnframes()))
    long_pcm = longer.pcm * 4  # 66 s, over 60
    long_wav = os.path.join(TMP, "longer-x4.wav")
    write_wav(long_wav, long_pcm, longer.rate)
    # the renders first: a subprocess in the coroutine would hold up the
    # healthy client's reading
    want_rate = {rate: render_frames(path) for rate, (path, _) in wavs.items()}
    want_long = render_frames(long_wav)
    want_bob = bob.render_recognised()
    rng = random.Random(7)
    noise = struct.pack("<32000h", *(rng.randint(-8000, 8000) for _ in range(32000)))

    async def healthy(d, stop):
        """A realtime producer of speech (its 16.6 s over and over) until
        stop is set: the battery's pace depends on the machine's load."""
        c = await Client.open(d.url("healthy-rt"), "healthy")
        await c.send(start_msg(longer.rate, "realtime"))
        await c.next("ready")
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": longer.items[:40]})
        c.sent_s = await send_audio(c, longer.pcm * 12, longer.rate, True, stop=stop) / 2 / \
            longer.rate
        await c.send({"type": "end"})
        await c.next("ended", timeout=40)
        return c

    async def utt(c, pcm, rate, chunk=3200, mid=None, end=True):
        """One recognising asap utterance; its ready and frames (and ended)."""
        await c.send(start_msg(rate, "asap", phonemes="recognize"))
        ready = await c.next("ready")
        first = c._cursor  # this utterance's messages follow its ready
        assert ready.get("phonemes") == "recognize", ready
        for i in range(0, len(pcm), chunk):
            if mid and i >= len(pcm) // 2 and not mid.get("sent"):
                mid["sent"] = True
                await c.send(mid["msg"])
            await c.send(pcm[i:i + chunk])
        if not end:
            return ready, None, None
        await c.send({"type": "end"})
        ended = await c.next("ended", timeout=120)
        frames = [m for m in c.msgs[first:] if isinstance(m, dict) and m.get("type") == "frame"]
        return ready, frames, ended

    async def main(d):
        h_stop = asyncio.Event()
        h_task = asyncio.ensure_future(healthy(d, h_stop))
        c = await Client.open(d.url("rec-bad"), "rec-bad")
        notes = []

        # silence: frames, and the mouth at rest
        _, fr, ended = await utt(c, bytes(2 * 32000), 16000)
        assert ended["reason"] == "end" and len(fr) == 120, (ended, len(fr))
        opened = max(max(f["w"][1:]) for f in fr)
        assert opened < 0.1, f"silence opens the mouth to {opened}"
        # white noise: frames in range, whatever they show
        _, fr, ended = await utt(c, noise, 16000)
        assert len(fr) == 120 and all(0 <= w <= 1 for f in fr for w in f["w"]), len(fr)
        notes.append(f"noise: {sum(max(f['w'][1:]) > 0.3 for f in fr)} of 120 frames open")
        # one sample
        _, fr, ended = await utt(c, b"\x10\x00", 16000)
        assert abs(ended["duration_s"] - 1 / 16000) <= 1e-6 and len(fr) == 1, (ended, fr)
        # an odd length: the whole samples kept, the frames as render's
        # (the next message starts at the sample after the partial one)
        first = len(c.msgs)
        await c.send(start_msg(bob.rate, "asap", phonemes="recognize"))
        await c.next("ready")
        await c.send(bob.pcm[:1001])
        await c.error("odd_length")
        for i in range(1000, len(bob.pcm), 3200):
            await c.send(bob.pcm[i:i + 3200])
        await c.send({"type": "end"})
        await c.next("ended", timeout=60)
        fr = [m for m in c.msgs[first:] if isinstance(m, dict) and m.get("type") == "frame"]
        assert len(fr) == len(want_bob), (len(fr), len(want_bob))
        assert_same_frames(fr, want_bob, "odd length")
        # 8 and 48 kHz, a phonemes message in the middle of the 48 kHz one:
        # refused, nothing of the audio lost
        for rate in (8000, 48000):
            path, pcm = wavs[rate]
            mid = {"msg": {"type": "phonemes", "items": [{"p": "a", "start": 0.5,
                                                          "end": 0.6}]}} if rate == 48000 else None
            _, fr, ended = await utt(c, pcm, rate, chunk=2 * rate // 10, mid=mid)
            want = want_rate[rate]
            assert len(fr) == len(want), (rate, len(fr), len(want))
            assert_same_frames(fr, want, f"{rate} Hz")
            assert max(max(f["w"][1:]) for f in fr) > 0.3, f"{rate} Hz: the mouth never opens"
        # 66 s, sent as fast as the socket takes it
        _, fr, ended = await utt(c, long_pcm, longer.rate, chunk=longer.rate)
        want = want_long
        assert len(fr) == len(want) and ended["reason"] == "end", (len(fr), len(want), ended)
        assert_same_frames(fr, want, "66 s")
        late = [f for f in fr if f["t"] > 60]
        assert late and max(max(f["w"][1:]) for f in late) > 0.3, "the mouth after 60 s"
        notes.append(f"66 s: {len(fr)} frames as render's")
        # a second start in the middle: the first utterance ends (restart),
        # the second is whole
        first = len(c.msgs)
        await utt(c, bob.pcm[:len(bob.pcm) // 4 * 2], bob.rate, end=False)
        _, fr, ended = await utt(c, bob.pcm, bob.rate)
        reasons = [m["reason"] for m in c.msgs[first:] if isinstance(m, dict) and
                   m.get("type") == "ended"]
        assert reasons == ["restart", "end"], reasons
        assert_same_frames(fr, want_bob, "after a restart")
        assert len(fr) == len(want_bob), (len(fr), len(want_bob))
        errors = c.errors()
        assert [e["code"] for e in errors] == ["odd_length", "unsupported"], errors
        assert "recognises" in errors[1]["message"] and not errors[1]["fatal"], errors
        assert not c.closed
        await c.close()

        h_stop.set()
        h = await h_task
        fh = h.frames()
        assert h.sent_s < 12 * longer.duration, "the healthy session was over before the rest"
        missing = assert_seq(fh, "the healthy session", d.loss_ok(),
                             count=math.ceil(h.sent_s * FPS - 1e-9))
        assert not h.errors(), h.errors()
        gaps = intervals_ms(h.frame_times())
        hmed = statistics.median(gaps)
        assert abs(hmed - 1000 / FPS) <= 3.0, hmed
        notes.append(f"the healthy session: {len(fh)} frames in order, {missing} missed "
                     f"ticks, median interval {hmed:.2f} ms, longest {max(gaps):.0f} ms")
        note("recognising bad input: " + "; ".join(notes))
        await h.close()

    with Daemon() as d:
        arun(main(d), timeout=300)


def test_burst_of_small_messages_loses_nothing():
    """Realtime audio sent far faster than real time, in 20 ms messages: it
    waits in the session's pending buffer, the producer is paused while
    that is full (TCP holds the rest) and resumed as the tick analyses it;
    every frame still equals render.  Once on the daemon's libev loop, once
    on libwebsockets' poll() loop (backends.event_loop "poll")."""
    sp = speech("fox")
    want = sp.render()
    chunks = [sp.pcm[i:i + 640] for i in range(0, len(sp.pcm), 640)]

    async def main(d, loop):
        m0 = d.metrics()
        c = await Client.open(d.url("burst-" + loop), loop)
        await c.send(dict(start_msg(sp.rate), pacing="realtime"))
        await c.next("ready")
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        for b in chunks:
            await c.send(b)
        await c.send({"type": "end"})
        ended = await c.next("ended", timeout=30)
        frames = c.frames()
        assert_seq(frames, loop, d.loss_ok(), count=len(want))
        assert_same_frames(frames, want, loop, daemon=d)
        assert_ended(ended, frames, d, loop)
        m1 = d.metrics()
        paused = d.counter("visemed_producers_paused_total", m1) - \
            d.counter("visemed_producers_paused_total", m0)
        over = d.counter("visemed_ticks_over_budget_total", m1)
        note(f"{loop}: {len(chunks)} messages of 20 ms at once; producer paused {paused:.0f} "
             f"times; {len(frames)} of {len(want)} frames, equal to render; ticks over "
             f"budget {over:.0f}; errors {len(c.errors())}")
        assert paused >= 1, "a burst larger than the pending buffer pauses the producer"
        assert not c.errors(), c.errors()
        await c.close()

    for loop in ("auto", "poll"):  # auto: libev where the build and the plugin have it
        with Daemon({"backends": {"event_loop": loop}}) as d:
            arun(main(d, loop))


# ---------------------------------------------------------------------------
# 4. Several sessions at once

def test_concurrent_sessions_no_crosstalk():
    names = ["hello", "fox", "bob", "sea", "rain"]
    sps = [speech(n) for n in names]
    renders = [sp.render() for sp in sps]
    for i in range(len(renders)):
        for j in range(i + 1, len(renders)):
            assert len(renders[i]) != len(renders[j]) or \
                frame_diff(renders[i], renders[j]) > 0.05, (names[i], names[j])

    async def one(d, i, name, sp):
        pacing = "asap" if i == 4 else "realtime"
        c = await Client.open(d.url(f"npc-{i}"))
        ready = await utterance(c, sp, pacing, stream=(i % 2 == 1))
        assert ready["session"] == f"npc-{i}", ready
        ended = await c.next("ended", timeout=40)
        frames = c.frames()
        assert_ended(ended, frames, d, name)
        await c.close()
        return frames, c.frame_times()

    async def main(d):
        res = await asyncio.gather(*(one(d, i, n, sp) for i, (n, sp) in
                                     enumerate(zip(names, sps))))
        worst = 0.0
        skipped = d.skipped()
        for (frames, times), name, want, i in zip(res, names, renders, range(5)):
            assert_seq(frames, name, d.loss_ok(), count=len(want))
            worst = max(worst, frame_diff(frames, want))
            if i % 2 == 0:  # audio all at once: render's frames exactly
                assert_same_frames(frames, want, name, daemon=d)
            # audio streamed at real time: in time unless the machine is loaded
        meds = [statistics.median(intervals_ms(t)) for (_, t), i in zip(res, range(5)) if i != 4]
        note(f"5 sessions at once ({sum(len(f) for f, _ in res)} frames, {skipped:.0f} "
             f"skipped): max |dw| vs own "
             f"render {worst:.2g}; median intervals (realtime) "
             f"{', '.join(f'{m:.2f}' for m in meds)} ms")
        for m in meds:
            assert abs(m - 1000 / FPS) <= 3.0, meds

    with Daemon() as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 5. Several consumers of one session

def test_watchers_of_one_session():
    sp = speech("train")

    async def main(d):
        url = d.url("stage")
        p = await Client.open(url, "producer")
        w1 = await Client.open(url, "watcher1")
        w2 = await Client.open(url, "watcher2")
        await asyncio.sleep(0.2)
        assert not w1.msgs and not w2.msgs, "nothing before start"
        sender = asyncio.ensure_future(utterance(p, sp, "realtime", stream=True))
        r1, r2 = await w1.next("ready"), await w2.next("ready")
        assert r1["names"] == sp.names and r1 == r2, (r1, r2)
        await p.wait_frames(60, timeout=15)
        joined = time.monotonic()
        w3 = await Client.open(url, "late watcher")
        r3 = await w3.next("ready", timeout=5)
        ready_ms = (w3.times[0] - joined) * 1e3
        assert w3.msgs[0] == r3, "ready comes first"
        assert r3 == r1, (r3, r1)
        await sender
        ends = [await c.next("ended", timeout=30) for c in (p, w1, w2, w3)]
        assert all(e == ends[0] for e in ends), ends
        fp = p.frames()
        for c in (p, w1, w2):
            assert_seq(c.frames(), c.name, d.loss_ok(), count=len(sp.render()))
            assert_ended(ends[0], c.frames(), d, c.name)
        for w in (w1, w2):
            assert_same_seqs(w.frames(), fp, w.name)
        f3 = w3.frames()
        k0 = f3[0]["seq"]
        assert k0 >= 60, k0
        assert_seq(f3, w3.name, d.loss_ok(), first=k0, count=len(sp.render()) - k0)
        assert_same_seqs(f3, [f for f in fp if f["seq"] >= k0], w3.name)
        note(f"late watcher: ready {ready_ms:.1f} ms after connecting, frames from seq {k0} "
             f"of {len(fp)}; 3 consumers got {len(fp)} identical frames")

        # frames: false: the producer gets ready and ended, no frame
        n1 = len(w1.frames())
        short = speech("hello")
        await utterance(p, short, "realtime", frames=False)
        ended = await p.next("ended", timeout=20)
        for w in (w1, w2, w3):
            assert await w.next("ended", timeout=20) == ended
        assert len(p.frames()) == len(fp), "frames: false still sent frames to the producer"
        assert len(p.of("ready")) == 2
        got = w1.frames()[n1:]
        assert_seq(got, "watcher, frames false producer", d.loss_ok(),
                   count=len(short.render()))
        assert_ended(ended, got, d, "watcher, frames false producer")
        assert_same_seqs(w2.frames()[n1:], got, "watcher 2, frames false producer")
        note(f"frames:false producer: ready and ended, 0 of {len(got)} frames; watchers "
             f"got all")

        # the session is the producer's while it is there: a watcher's start
        # is refused; once the producer has left, the watcher may produce
        await w1.send(start_msg(short.rate))
        await w1.error("not_producer")
        await p.close()
        # a new start during an utterance ends it (restart) and begins the next
        await w1.send(start_msg(short.rate))
        await w1.next("ready")
        await w1.send(short.pcm[:short.rate])  # 0.5 s
        await w1.wait_frames(len(w1.frames()) + 10)
        await w1.send(start_msg(short.rate, "asap"))
        for c in (w1, w2, w3):
            e = await c.next("ended", timeout=10)
            assert e["reason"] == "restart", (c.name, e)
            assert (await c.next("ready"))["pacing"] == "asap"
        # the producer leaves mid-utterance: the others get the frames of the audio it
        # sent, then ended with producer_left
        n2 = len(w2.frames())
        await w1.send(short.pcm[:short.rate])  # 0.5 s
        await w1.close()
        for c in (w2, w3):
            e = await c.next("ended", timeout=10)
            assert e["reason"] == "producer_left", (c.name, e)
            assert abs(e["duration_s"] - 0.5) < 1e-6, e
        left = w2.frames()[n2:]
        assert_seq(left, "after producer_left", d.loss_ok(), count=30)
        note(f"restart and producer_left: ended reasons right; {len(left)} frames of the "
             f"0.5 s the producer sent before it left")
        for c in (w2, w3):
            await c.close()

    with Daemon() as d:
        arun(main(d))


def test_frames_false_is_per_utterance():
    """"frames": false belongs to the producer's start (PROTOCOL.md): the
    same producer's next utterance without it brings it frames again; a
    watcher gets every frame of both."""
    sp = speech("hello")

    async def main(d):
        url = d.url("turns")
        a = await Client.open(url, "a")
        b = await Client.open(url, "b")
        await utterance(a, sp, "asap", frames=False)
        e1 = await a.next("ended", timeout=20)
        await b.next("ended", timeout=20)
        assert not a.frames() and len(b.frames()) == e1["frames"]
        # a produces again without frames: false: it gets its frames
        await utterance(a, sp, "asap")
        e2 = await a.next("ended", timeout=20)
        await b.next("ended", timeout=20)
        note(f"after its frames:false utterance, a got {len(a.frames())} of "
             f"{e2['frames']} frames of its next one")
        assert len(a.frames()) == e2["frames"], \
            f"a got {len(a.frames())} of {e2['frames']} frames"
        assert len(b.frames()) == e1["frames"] + e2["frames"]
        await a.close()
        await b.close()

    with Daemon() as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 6. Bad input

def mbp_near(frames, names, t_lo, t_hi):
    """True if MBP is the strongest non-rest viseme in some frame of [t_lo, t_hi]."""
    i_mbp = names.index("MBP")
    for f in frames:
        if t_lo <= f["t"] <= t_hi:
            w = f["w"]
            best = max(range(1, len(w)), key=lambda i: w[i])
            if best == i_mbp and w[i_mbp] > 0.3:
                return True
    return False


def test_bad_input():
    long_sp = speech("long")
    cfg = {"limits": {"max_message_bytes": 4096}}

    async def healthy(d, stop):
        c = await Client.open(d.url("healthy"), "healthy")
        await utterance(c, long_sp, "realtime", stream=True, stop=stop)
        await c.next("ended", timeout=40)
        return c

    async def main(d):
        rej0 = d.rejected()
        expect = {}

        def count(code, n=1):
            expect[code] = expect.get(code, 0) + n

        h_stop = asyncio.Event()
        h_task = asyncio.ensure_future(healthy(d, h_stop))
        url = d.url("bad")
        x = await Client.open(url, "x")
        rate = 16000

        # before start
        await x.send(tone_pcm(rate, 0.1))
        await x.error("not_started"); count("not_started")
        await x.send({"type": "phonemes", "items": [{"p": "a", "start": 0, "end": 0.1}]})
        await x.error("not_started"); count("not_started")
        await x.send({"type": "emotion", "emotion": "happy"})
        await x.error("not_started"); count("not_started")
        await x.send({"type": "end"})
        await x.error("not_started"); count("not_started")
        # not JSON objects, no type, unknown type
        for text in ['{"type": "start", "sample_rate": 16000', "[1, 2, 3]", '"start"', "42",
                     "null", "", "NaN"]:
            await x.send(text)
            await x.error("bad_json"); count("bad_json")
        for obj in [{"sample_rate": 16000}, {"type": "dance"}, {"type": 5},
                    {"type": None}, {"type": "START"}]:
            await x.send(obj)
            await x.error("unknown_type"); count("unknown_type")
        # bad starts
        for obj, code in [
                ({"type": "start", "sample_rate": "16000", "encoding": "s16le"}, "bad_field"),
                ({"type": "start", "encoding": "s16le"}, "bad_field"),
                ({"type": "start", "sample_rate": 16000, "encoding": 16}, "bad_field"),
                ({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                  "lookahead_ms": 5000}, "bad_field"),
                ({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                  "pacing": "fast"}, "bad_field"),
                ({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                  "voice": "robot"}, "bad_field"),
                ({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                  "frames": "no"}, "bad_field"),
                ({"type": "start", "sample_rate": 96000, "encoding": "s16le"}, "unsupported"),
                ({"type": "start", "sample_rate": 4000, "encoding": "s16le"}, "unsupported"),
                ({"type": "start", "sample_rate": 16000.5, "encoding": "s16le"},
                 "unsupported"),
                ({"type": "start", "sample_rate": 16000, "encoding": "mp3"}, "unsupported"),
                ({"type": "start", "sample_rate": 16000, "encoding": "s16le", "channels": 2},
                 "unsupported")]:
            await x.send(obj)
            await x.error(code); count(code)
        assert not x.of("ready"), "a bad start started nothing"
        # too big: a text message above max_message_bytes, discarded
        big = json.dumps({"type": "start", "sample_rate": 16000, "encoding": "s16le",
                          "pad": "x" * 5000})
        await x.send(big)
        await x.error("too_big"); count("too_big")
        assert not x.of("ready"), "the too_big start was discarded"

        # a valid start on the same connection: it stayed open
        await x.send(start_msg(rate, "realtime"))
        await x.next("ready")
        samples = 0
        audio = tone_pcm(rate, 3.0)
        await x.send({"type": "phonemes", "alphabet": "sampa", "items": [
            {"p": "_", "start": 0.0, "end": 0.1}, {"p": "@", "start": 0.2, "end": 0.4},
            {"p": "_", "start": 2.5, "end": 3.0}]})
        for items, code in [
                ([{"p": "@", "start": -0.1, "end": 0.1}], "bad_time"),
                ([{"p": "@", "start": 0.5, "end": 0.45}], "bad_time"),
                ([{"p": "@", "start": 0.5, "end": 1e300}], "bad_time"),
                ('[{"p": "@", "start": 0.5, "end": 1e999}]', "bad_time"),  # infinity
                ([{"p": "@", "start": "0.5", "end": 0.6}], "bad_time"),
                ([{"p": "@", "start": 0.5}], "bad_time"),
                ([{"p": 7, "start": 0.5, "end": 0.6}], "bad_field"),
                ([{"p": "@", "start": 0.3, "end": 0.5}], "overlap"),
                ([{"p": "@", "start": 1e5, "end": 1e5 + 0.1}], "too_early")]:
            if isinstance(items, str):  # JSON text as is: json.dumps has no 1e999
                await x.send('{"type": "phonemes", "alphabet": "sampa", "items": %s}' % items)
            else:
                await x.send({"type": "phonemes", "alphabet": "sampa", "items": items})
            await x.error(code); count(code)
        await x.send({"type": "phonemes", "alphabet": "klingon", "items": []})
        await x.error("bad_field"); count("bad_field")
        await x.send({"type": "phonemes", "items": {"p": "a"}})
        await x.error("bad_field"); count("bad_field")
        # an unknown symbol: a warning, used with the nearest class (a vowel)
        await x.send({"type": "phonemes", "alphabet": "sampa",
                      "items": [{"p": "aaaa", "start": 2.2, "end": 2.5}]})
        e = await x.error("unknown_phoneme"); count("unknown_phoneme")
        assert "aaaa" in e["message"] and "used as" in e["message"], e
        # good and bad items in one message: one error each, the good kept
        await x.send({"type": "phonemes", "alphabet": "sampa", "items": [
            {"p": "_", "start": 0.5, "end": 0.9},
            {"p": "@", "start": -1, "end": 0.2},            # bad_time
            {"p": "m", "start": 0.9, "end": 1.1},
            {"p": "@", "start": 1.0, "end": 1.05},           # overlap with m
            {"p": "a", "start": 1.1, "end": 1.3},
            {"p": "m", "start": 1.3, "end": 1.5},
            {"p": "@", "start": 2e5, "end": 2e5 + 1},        # too_early
            {"p": "_", "start": 1.5, "end": 2.2}]})
        for code in ("bad_time", "overlap", "too_early"):
            await x.error(code); count(code)
        # audio: an odd byte count keeps the whole samples
        odd = audio[:1001]
        await x.send(odd)
        samples += 500
        await x.error("odd_length"); count("odd_length")
        # the rest in real time (the first frames go out meanwhile)
        rest = audio[1000:]
        sender = asyncio.ensure_future(send_audio(x, rest, rate, stream=True))
        samples += len(rest) // 2
        # a second connection may not produce
        y = await Client.open(url, "y")
        await y.next("ready")
        await y.send(start_msg(rate))
        await y.error("not_producer"); count("not_producer")
        await y.send(tone_pcm(rate, 0.05))
        await y.error("not_producer"); count("not_producer")
        await y.send({"type": "phonemes", "items": [{"p": "a", "start": 2.5, "end": 2.6}]})
        await y.error("not_producer"); count("not_producer")
        await y.send({"type": "end"})
        await y.error("not_producer"); count("not_producer")
        # too late: a phoneme whose viseme is long over
        await x.wait_frames(70, timeout=15)
        await x.send({"type": "phonemes", "items": [{"p": "a", "start": 0.1, "end": 0.15}]})
        await x.error("too_late"); count("too_late")
        # too big during the utterance: discarded, the connection stays
        await x.send(json.dumps({"type": "phonemes", "items": [
            {"p": "a", "start": 2.0 + i * 0.001, "end": 2.0 + i * 0.001} for i in range(200)]}))
        await x.error("too_big"); count("too_big")
        await sender
        await x.send({"type": "end"})
        ended = await x.next("ended", timeout=20)
        ey = await y.next("ended", timeout=20)
        assert ended == ey
        assert ended["reason"] == "end", ended
        assert abs(ended["duration_s"] - samples / rate) < 1e-5, \
            f"odd_length: duration {ended['duration_s']} s, want {samples / rate} s " \
            f"({samples} whole samples)"
        fx = x.frames()
        assert_seq(fx, "bad-input session", d.loss_ok(), count=math.ceil(samples / rate * FPS))
        assert_ended(ended, fx, d, "bad-input session")
        names = x.of("ready")[0]["names"]
        # the good items of the mixed message are there: m at 0.9-1.1 and 1.3-1.5
        assert mbp_near(fx, names, 0.9, 1.15) and mbp_near(fx, names, 1.3, 1.55), \
            "the good m items of the mixed message are not in the frames"
        # the unknown symbol was used, as a vowel: a vowel viseme opens in 2.2-2.5
        vowels = [names.index(v) for v in ("AHH", "EHH", "IEE", "OHH", "UUU")]
        peak = max((max(f["w"][i] for i in vowels) for f in fx if 2.25 <= f["t"] <= 2.45),
                   default=0)
        assert peak > 0.3, f"the unknown vowel-like symbol is not in the frames ({peak})"
        assert all(e["fatal"] is False for e in x.errors() + y.errors())
        assert not x.closed and not y.closed

        h_stop.set()
        h = await h_task
        fh = h.frames()
        assert h.sent_s < long_sp.duration, "the healthy session was over before the bad input"
        missing = assert_seq(fh, "the healthy session", d.loss_ok(),
                             count=math.ceil(h.sent_s * FPS - 1e-9))
        assert_ended(h.of("ended")[0], fh, d, "the healthy session")
        assert not h.errors(), h.errors()
        hmed = statistics.median(intervals_ms(h.frame_times()))
        assert abs(hmed - 1000 / FPS) <= 3.0, hmed
        # every error counted in /metrics, by code, exactly
        rej1 = d.rejected()
        delta = {k: rej1[k] - rej0[k] for k in rej1 if rej1[k] != rej0[k]}
        note(f"bad input: {sum(expect.values())} errors of {len(expect)} codes, the healthy "
             f"session meanwhile {len(fh)} frames in order, {missing} missed ticks "
             f"(median interval {hmed:.2f} ms)")
        assert delta == expect, f"/metrics rejected deltas {delta}, want {expect}"
        for c in (x, y, h):
            await c.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_error_burst_every_message_answered():
    """Bad input sent back to back, without waiting for the answers: each
    bad message and each bad item (up to 8, then one summary) is answered,
    and the answers do not push out the session's own messages
    (PROTOCOL.md: bad items are answered with one error each; session.h:
    other messages are never dropped silently)."""

    async def main(d):
        # one phonemes message with 12 bad items: 8 errors and a summary
        x = await Client.open(d.url("items"), "items")
        await x.send(start_msg(16000, "asap"))
        await x.next("ready")
        await x.send({"type": "phonemes", "items": [
            {"p": "a", "start": -1 - i, "end": 0} for i in range(12)]})
        await x.send(tone_pcm(16000, 0.2))
        await x.send({"type": "end"})
        got_ended = True
        try:
            await x.next("ended", timeout=5)
        except AssertionError:
            got_ended = False
        item_errs = [e["code"] for e in x.errors()]
        # 12 malformed messages at once, then a valid start
        y = await Client.open(d.url("burst"), "burst")
        for i in range(12):
            await y.send("{not json %d" % i)
        await y.send(start_msg(16000))
        got_ready = True
        try:
            await y.next("ready", timeout=5)
        except AssertionError:
            got_ready = False
        await asyncio.sleep(0.3)
        n_json = len([e for e in y.errors() if e["code"] == "bad_json"])
        rej = d.rejected()
        note(f"burst: a 12-bad-item phonemes message got {len(item_errs)} errors "
             f"({item_errs.count('bad_time')} bad_time: 8 items and the summary, "
             f"want 9), ended {'received' if got_ended else 'LOST'}; "
             f"12 back-to-back bad messages got {n_json} bad_json answers, the start after "
             f"them {'its ready' if got_ready else 'NO ready'}; /metrics bad_json "
             f"{rej['bad_json']:.0f} bad_time {rej['bad_time']:.0f} bad_field {rej['bad_field']:.0f}")
        assert rej["bad_json"] == 12 and rej["bad_time"] == 12, rej
        assert rej["bad_field"] == 0, rej
        # eight items one by one, then a summary under their own code; the
        # metrics count each refused item once (12), not the summary
        assert item_errs == ["bad_time"] * 9, item_errs
        assert "4 more" in x.errors()[-1]["message"], x.errors()[-1]
        assert got_ended, "ended lost after a burst of errors"
        assert n_json == 12, f"{n_json} of 12 back-to-back bad messages answered"
        assert got_ready, "ready lost after a burst of errors"
        await x.close()
        await y.close()

    with Daemon() as d:
        arun(main(d))


def test_limits_sessions_clients_paths():
    cfg = {"limits": {"max_sessions": 2, "max_clients_per_session": 2}}

    async def main(d):
        a = await Client.open(d.url("s1"), "a")
        b = await Client.open(d.url("s2"), "b")
        await asyncio.sleep(0.1)
        # a third session: refused, fatal, closed
        c = await Client.open(d.url("s3"), "c")
        e = await c.error("too_many_sessions", fatal=True)
        await c.wait_closed(5)
        note(f"too_many_sessions: {e['message']!r}, closed with code {c.close_code}")
        # a third client of s1: refused
        a2 = await Client.open(d.url("s1"), "a2")
        a3 = await Client.open(d.url("s1"), "a3")
        await a3.error("too_many_clients", fatal=True)
        await a3.wait_closed(5)
        # bad paths
        n_bad = 0
        for path in ["/nope", "/v1/sessions/", "/v1/sessions/a%20b", "/v1/session/x",
                     "/v1/sessions/" + "x" * 65, "/v1/sessions/a/b"]:
            p = await Client.open(d.url(None, path), path)
            await p.error("bad_path", fatal=True)
            await p.wait_closed(5)
            n_bad += 1
        # the subprotocol visemed.v1 is accepted (a2 above asked for none)
        sub = await Client.open(d.url("s2"), "subprotocol", subprotocols=["visemed.v1"])
        assert sub.ws.subprotocol == "visemed.v1", sub.ws.subprotocol
        await sub.close()
        # 64 characters is a valid id (but the daemon is full)
        p = await Client.open(d.url("y" * 64), "64")
        await p.error("too_many_sessions", fatal=True)
        await p.wait_closed(5)
        # the others are untouched
        sp = speech("hello")
        await utterance(a, sp, "asap")
        ea = await a.next("ended", timeout=20)
        await a2.next("ended", timeout=20)
        assert len(a.frames()) == len(a2.frames()) == ea["frames"] == len(sp.render())
        assert not b.msgs and not b.closed, b.msgs
        m = d.metrics()
        rej = d.rejected(m)
        assert rej["too_many_sessions"] == 2 and rej["too_many_clients"] == 1 and \
            rej["bad_path"] == n_bad, rej
        assert m["visemed_sessions"] == 2 and m["visemed_clients"] == 3, \
            (m["visemed_sessions"], m["visemed_clients"])
        # a session nobody started is freed as its last client leaves: its place
        # is free at once (a started one waits session_idle_timeout_s)
        await b.close()
        c2 = await Client.open(d.url("s4"), "c2")
        await asyncio.sleep(0.2)
        assert not c2.msgs and not c2.closed, c2.msgs
        for x in (a, a2, c2):
            await x.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_phoneme_queue_limit():
    """max_phonemes_queued bounds the phonemes queued ahead of the frames
    (queue_full, one error an item, the others kept); those whose visemes
    are over leave the queue, so a long utterance is no problem."""
    cfg = {"limits": {"max_phonemes_queued": 8}}

    async def main(d):
        rate = 16000
        c = await Client.open(d.url("q"), "q")
        await c.send(start_msg(rate, "asap"))
        await c.next("ready")
        await c.send({"type": "phonemes", "alphabet": "sampa", "items": [
            {"p": "a" if i % 2 else "m", "start": 0.1 * i, "end": 0.1 * (i + 1)}
            for i in range(12)]})
        for _ in range(4):
            await c.error("queue_full")
        # the frames move on: the first items leave the queue, more fit
        await c.send(tone_pcm(rate, 1.5))
        await c.wait_frames(70)
        await c.send({"type": "phonemes", "alphabet": "sampa", "items": [
            {"p": "a" if i % 2 else "m", "start": 1.2 + 0.1 * i, "end": 1.3 + 0.1 * i}
            for i in range(6)]})
        await c.send(tone_pcm(rate, 0.6))
        await c.send({"type": "end"})
        e = await c.next("ended", timeout=10)
        errs = [x["code"] for x in c.errors()]
        note(f"max_phonemes_queued 8: 12 items ahead got {errs.count('queue_full')} "
             f"queue_full; 6 more after 70 frames: {len(errs) - 4} errors")
        assert errs == ["queue_full"] * 4, errs
        fr = c.frames()
        assert len(fr) == e["frames"] == math.ceil(2.1 * FPS - 1e-9), (len(fr), e)
        names = c.of("ready")[0]["names"]
        # the kept items and the later ones are in the frames: m at 0.6-0.7, 1.6-1.7
        assert mbp_near(fr, names, 0.55, 0.75) and mbp_near(fr, names, 1.55, 1.75)
        # the refused ones are not: nothing but tails after 0.8 s until 1.15 s
        assert not mbp_near(fr, names, 0.85, 1.1)
        assert d.rejected()["queue_full"] == 4
        await c.close()

    with Daemon(cfg) as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 7. A stalled client

def raw_ws_connect(port, path, rcvbuf=4096, mss=536):
    """A WebSocket handshake by hand on a socket with a tiny receive buffer
    and a small MSS (so that the daemon's kernel send buffer stays small:
    on loopback, with the 64 kB MSS, it takes minutes of frames); returns
    the socket, which the caller then never reads."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_MAXSEG, mss)
    s.settimeout(10)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
               f"Sec-WebSocket-Version: 13\r\n\r\n").encode())
    resp = b""
    while b"\r\n\r\n" not in resp:
        chunk = s.recv(1)  # byte by byte: nothing of the stream after the headers is taken
        assert chunk, "closed during the handshake"
        resp += chunk
    assert resp.startswith(b"HTTP/1.1 101"), resp
    return s


def parse_server_frames(raw):
    """The text messages of an unmasked server-to-client WebSocket stream
    (a truncated last one is left out)."""
    out, i = [], 0
    while i + 2 <= len(raw):
        op, n = raw[i] & 0x0F, raw[i + 1] & 0x7F
        j = i + 2
        if n == 126:
            if j + 2 > len(raw):
                break
            n = struct.unpack(">H", raw[j:j + 2])[0]
            j += 2
        elif n == 127:
            if j + 8 > len(raw):
                break
            n = struct.unpack(">Q", raw[j:j + 8])[0]
            j += 8
        if j + n > len(raw):
            break
        if op == 1:
            out.append(json.loads(raw[j:j + n]))
        i = j + n
    return out


def test_stalled_client():
    cfg = {"limits": {"client_max_lag_s": 0.5}}
    sp = speech("long")

    async def main(d):
        d.drops_expected = True
        w = await Client.open(d.url("busy"), "watcher")
        p = await Client.open(d.url("busy"), "producer")
        q = await Client.open(d.url("other"), "other producer")
        s = raw_ws_connect(d.port, "/v1/sessions/busy")
        m0 = d.metrics()
        rss0 = None
        t_start = time.monotonic()
        stop = asyncio.Event()
        prod = asyncio.ensure_future(utterance(p, sp, "realtime", stream=True, stop=stop))
        other = asyncio.ensure_future(utterance(q, sp, "realtime", stream=True, stop=stop))
        # wait for the daemon to give up on the stalled one
        rss_max = 0
        closed_after = None
        # when the stalled socket last took data into its receive queue: the
        # daemon writes frames straight into its own socket, so the frames
        # that reach the client in the end (the daemon's queue is flushed
        # after the close) do not tell when it stopped taking them
        inq, grew_at = 0, time.monotonic() - t_start
        while time.monotonic() - t_start < 7.5:
            await asyncio.sleep(0.1)
            n = struct.unpack("i", fcntl.ioctl(s.fileno(), termios.FIONREAD, b"\0" * 4))[0]
            if n > inq and closed_after is None:
                inq, grew_at = n, time.monotonic() - t_start
            if rss0 is None and time.monotonic() - t_start > 1.0:
                rss0 = d.rss_kb()  # both utterances set up, the stalled one still taking
            rss_max = max(rss_max, d.rss_kb())
            if closed_after is None and \
                    d.rejected().get("too_slow", 0) > d.rejected(m0).get("too_slow", 0):
                closed_after = time.monotonic() - t_start
            if closed_after is not None and time.monotonic() - t_start > closed_after + 1.0:
                break
        stop.set()
        await prod
        await other
        for c in (p, w, q):
            await c.next("ended", timeout=30)
        rss1 = d.rss_kb()
        m1 = d.metrics()
        # the stalled socket: what the daemon had sent, then the end
        s.settimeout(5)
        got, eof, raw = 0, False, b""
        try:
            while True:
                b = s.recv(65536)
                if not b:
                    eof = True
                    break
                got += len(b)
                raw += b
        except ConnectionResetError:
            eof = True
        except socket.timeout:
            pass
        s.close()
        rmsgs = parse_server_frames(raw)
        assert rmsgs and rmsgs[0]["type"] == "ready", rmsgs[:1]
        rframes = [m for m in rmsgs if m["type"] == "frame"]
        rseq = [m["seq"] for m in rframes]
        # frame k is handed over at 0.12 + k / 60 s after the first audio; the daemon
        # could write nothing more after the last one the stalled socket has
        stuck_at = grew_at
        dropped = m1["visemed_frames_dropped_total"] - m0["visemed_frames_dropped_total"]
        skipped = m1["visemed_frames_skipped_total"] - m0["visemed_frames_skipped_total"]
        late = m1["visemed_ticks_late_total"] - m0["visemed_ticks_late_total"]
        too_slow = d.rejected(m1)["too_slow"] - d.rejected(m0)["too_slow"]
        gaps = {c.name: max(intervals_ms(c.frame_times())) for c in (w, p, q)}
        if closed_after is None and "socket queues none" in d.stderr():
            # a portable build cannot read the kernel's queue: a client that
            # stopped reading is seen only once the socket buffers are full
            note("stalled client: not closed within 7.5 s; this build cannot read a "
                 "socket's queue (portable), so it closes one only when the socket is full")
            return
        assert closed_after is not None, "the stalled client was never closed"
        note(f"stalled client: {got} bytes ({len(rseq)} frames, up to seq {rseq[-1]}) had "
             f"reached it in the end; its receive queue last grew ({inq} bytes) at "
             f"{stuck_at:.2f} s; closed at {closed_after:.2f} s, {closed_after - stuck_at:.2f} s later "
             f"(client_max_lag_s 0.5); frames dropped {dropped:.0f}, too_slow "
             f"{too_slow:.0f}; RSS {rss0} kB -> max {rss_max} kB -> {rss1} kB; the others: "
             f"{skipped:.0f} frames of missed ticks, {late:.0f} late ticks, longest gap "
             f"{', '.join(f'{k} {v:.1f} ms' for k, v in gaps.items())}")
        assert 0.3 <= closed_after - stuck_at <= 2.5, (stuck_at, closed_after)
        # until its buffers were full it lost nothing (but missed ticks)
        assert_seq(rframes, "the stalled one, before it stalled", skipped + late)
        assert too_slow == 1, too_slow
        # frames go straight into the socket: the slot (latest frame wins)
        # only fills once the daemon's socket buffer is full, which may take
        # longer than the lag (tests/test_session.c covers the slot itself)
        assert dropped >= 0, dropped
        assert eof, "the stalled connection was not closed"
        assert d.wait_log("took nothing for 0.5 s", timeout=1)
        assert m1["visemed_clients"] == 3, m1["visemed_clients"]
        # everyone else: every frame, in order, on time
        for c in (w, p, q):
            fr = c.frames()
            sent_s = q.sent_s if c is q else p.sent_s
            assert_seq(fr, c.name, skipped + late, count=math.ceil(sent_s * FPS - 1e-9))
            assert_ended(c.of("ended")[0], fr, d, c.name)
            med = statistics.median(intervals_ms(c.frame_times()))
            assert abs(med - 1000 / FPS) <= 3.0, (c.name, med)
            assert gaps[c.name] < 500, (c.name, gaps[c.name])
        assert_same_seqs(w.frames(), p.frames(), "watcher vs producer")
        # memory: bounded (no queue grows for the stalled one)
        assert rss_max - rss0 < 16 * 1024, (rss0, rss_max)
        assert rss1 - rss0 < 16 * 1024, (rss0, rss1)
        for c in (p, w, q):
            await c.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_slow_reader_gets_a_whole_stream():
    """A consumer that reads, but slower than the frames come: the daemon's
    socket fills, frames then meet a full or nearly full socket (a write of
    part of a frame, whose rest must leave before anything else, or none),
    the slot drops older frames, and what reaches the client is still a
    valid WebSocket stream of whole messages in order.  On the io_uring
    batch and on one send() per frame."""
    cfg = {"limits": {"client_max_lag_s": 5}}
    sp = speech("longer")

    async def main(d, how, batching):
        d.drops_expected = True
        p = await Client.open(d.url("slow"), "producer")
        s = raw_ws_connect(d.port, "/v1/sessions/slow", rcvbuf=2048)
        m0 = d.metrics()
        stop = asyncio.Event()
        prod = asyncio.ensure_future(utterance(p, sp, "realtime", stream=True, stop=stop))
        raw = b""
        s.setblocking(False)
        t0 = time.monotonic()
        # taking 600 bytes every 0.2 s (the frames come at ~20 kB/s) until
        # the daemon has dropped frames for a second: its socket buffer, as
        # the kernel sizes it, fills after 3.5 to more than 7 s ...
        first_drop = None
        while time.monotonic() - t0 < 15.0:
            await asyncio.sleep(0.2)
            try:
                raw += s.recv(600)
            except BlockingIOError:
                pass
            if first_drop is None:
                m_slow = d.metrics()
                if m_slow["visemed_frames_dropped_total"] > m0["visemed_frames_dropped_total"]:
                    first_drop = time.monotonic()
            elif time.monotonic() - first_drop >= 1.0:
                break
        m_slow = d.metrics()
        stop.set()  # the utterance ends here
        # ... then everything, until "ended"
        while b'"type":"ended"' not in raw and time.monotonic() - t0 < 60:
            await asyncio.sleep(0.01)
            try:
                b = s.recv(65536)
                if not b:
                    break
                raw += b
            except BlockingIOError:
                pass
        await prod
        await p.next("ended", timeout=30)
        s.close()
        m1 = d.metrics()
        msgs = parse_server_frames(raw)  # raises on a message cut or spliced
        assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "ended", (msgs[0], msgs[-1])
        frames = [m for m in msgs if m["type"] == "frame"]
        seqs = [m["seq"] for m in frames]
        assert all(b > a for a, b in zip(seqs, seqs[1:])), "frames out of order"
        for m in frames:
            assert abs(m["t"] - m["seq"] / FPS) < 1e-5, m
        assert seqs[-1] == p.frames()[-1]["seq"], (seqs[-1], p.frames()[-1]["seq"])
        dropped = m_slow["visemed_frames_dropped_total"] - m0["visemed_frames_dropped_total"]
        partial = m1["visemed_frames_partial_total"] - m0["visemed_frames_partial_total"]
        batched = m1["visemed_frames_batched_total"] - m0["visemed_frames_batched_total"]
        note(f"slow reader ({how}): {len(frames)} of {len(p.frames())} frames reached it, "
             f"{dropped:.0f} dropped while it was slow, {partial:.0f} written in part, "
             f"{batched:.0f} batched")
        assert dropped > 0, "the socket never filled: the test did not test anything"
        assert d.rejected(m1).get("too_slow", 0) == d.rejected(m0).get("too_slow", 0)
        assert (batched > 0) == batching, batched
        assert_seq(p.frames(), "the producer", d.loss_ok())  # a healthy consumer
        await p.close()

    for how, writes in (("io_uring", "auto"), ("send", "send")):
        with Daemon(dict(cfg, backends={"frame_writes": writes})) as d:
            batching = how == "io_uring" and "one system call each" not in d.stderr()
            if how == "io_uring" and not batching:
                note("io_uring unavailable here: " + d.stderr().strip())
            arun(main(d, how, batching))


# ---------------------------------------------------------------------------
# 8. SIGTERM

def test_sigterm_closes_clients_and_exits():
    sp = speech("long")

    async def main(d):
        p = await Client.open(d.url("run"), "producer")
        w = await Client.open(d.url("run"), "watcher")
        idle = await Client.open(d.url("idle"), "idle")
        sender = asyncio.ensure_future(utterance(p, sp, "realtime", stream=True, end=False))
        await w.wait_frames(20, timeout=15)
        t0 = time.monotonic()
        d.exit_expected = True
        d.proc.send_signal(signal.SIGTERM)
        clients = (p, w, idle)
        for c in clients:
            await c.wait_closed(5)
        sender.cancel()
        try:
            await sender
        except (asyncio.CancelledError, websockets.ConnectionClosed):
            pass
        rc = await asyncio.get_running_loop().run_in_executor(None, d.proc.wait, 5)
        dt = time.monotonic() - t0
        closes = {c.name: (c.close_code, c.ws.close_reason, round((c.closed_at - t0) * 1e3))
                  for c in clients}
        note(f"SIGTERM: exit {rc} after {dt * 1e3:.0f} ms; clients closed "
             f"(code, reason, ms): {closes}")
        for c in clients:
            assert c.close_code == 1001, (c.name, c.close_code, c.ws.close_reason)
        assert rc == 0, rc
        assert dt < 1.5, dt
        log = d.stderr()
        assert "visemed: stopping" in log and "visemed: stopped" in log, log

    with Daemon() as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 9. SIGHUP

def test_sighup_reload():
    sp = speech("train")
    cfg = {"limits": {"max_sessions": 4}}

    async def main(d):
        p = await Client.open(d.url("a"), "producer")
        b = await Client.open(d.url("b"), "b")
        sender = asyncio.ensure_future(utterance(p, sp, "realtime", stream=True))
        await p.wait_frames(20, timeout=15)
        # lower max_sessions to 2 and reload
        d.write_config({"limits": {"max_sessions": 2, "max_message_bytes": 2048}})
        off = len(d.stderr())
        d.proc.send_signal(signal.SIGHUP)
        line = await d.await_log("reloaded", after=off, timeout=5)
        note(f"SIGHUP: {line.strip()!r}")
        c = await Client.open(d.url("c"), "c")
        await c.error("too_many_sessions", fatal=True)
        await c.wait_closed(5)
        await b.send(json.dumps({"type": "nothing", "pad": "x" * 3000}))
        await b.error("too_big")
        # a broken file: logged, the running settings kept
        d.write_config('{"limits": {"max_sessions": ')
        off = len(d.stderr())
        d.proc.send_signal(signal.SIGHUP)
        line = await d.await_log("reload failed", after=off, timeout=5)
        note(f"SIGHUP, broken config: {line.strip()!r}")
        # a value out of range is an error too
        d.write_config({"limits": {"max_sessions": 0}})
        off = len(d.stderr())
        d.proc.send_signal(signal.SIGHUP)
        await d.await_log("reload failed", after=off, timeout=5)
        e = await Client.open(d.url("e"), "e")
        await e.error("too_many_sessions", fatal=True)
        await b.send(json.dumps({"type": "nothing", "pad": "x" * 3000}))
        await b.error("too_big")
        assert d.http("/healthz")[0] == 200
        await sender
        ended = await p.next("ended", timeout=30)
        fp = p.frames()
        missing = assert_seq(fp, "the session across the reloads", d.loss_ok(),
                             count=len(sp.render()))
        assert_ended(ended, fp, d, "the session across the reloads")
        note(f"the running session across 3 reloads: {len(fp)} frames in order, {missing} "
             f"missed ticks")
        assert not b.closed and len(b.msgs) == 2, b.msgs
        for x in (p, b):
            await x.close()

    with Daemon(cfg) as d:
        arun(main(d))


def test_sighup_raise_max_sessions():
    """max_sessions raised by SIGHUP: the new limit applies (more sessions
    than at start-up are served) and the daemon stays sound."""
    sp = speech("hello")

    async def main(d):
        first = [await Client.open(d.url(f"s{i}"), f"s{i}") for i in range(2)]
        x = await Client.open(d.url("s2"), "s2")
        await x.error("too_many_sessions", fatal=True)
        d.write_config({"limits": {"max_sessions": 6}})
        off = len(d.stderr())
        d.proc.send_signal(signal.SIGHUP)
        await d.await_log("reloaded", after=off, timeout=5)
        more = [await Client.open(d.url(f"t{i}"), f"t{i}") for i in range(4)]
        clients = first + more
        await asyncio.gather(*(utterance(c, sp, "asap") for c in clients))
        for c in clients:
            e = await c.next("ended", timeout=20)
            assert len(c.frames()) == e["frames"] == len(sp.render()), (c.name, e)
        m = d.metrics()
        assert m["visemed_sessions"] == 6, m["visemed_sessions"]
        y = await Client.open(d.url("t9"), "t9")
        await y.error("too_many_sessions", fatal=True)
        for c in clients:
            await c.close()
        note("max_sessions 2 -> 6 by SIGHUP: 6 sessions served, the 7th refused")

    with Daemon({"limits": {"max_sessions": 2}}) as d:
        arun(main(d))


async def reload_with(d, config):
    """Writes the config, sends SIGHUP and waits for the daemon to say it
    reloaded (not merely that it got the signal: "reload failed" is not
    "reloaded")."""
    d.write_config(config)
    off = len(d.stderr())
    d.proc.send_signal(signal.SIGHUP)
    return await d.await_log("visemed: reloaded", after=off, timeout=5)


def test_sighup_twenty_reloads():
    """Twenty SIGHUPs in a row, each after a new lookahead_ms: every one is
    applied (the ready of a session started after it reports it), and an
    utterance started before them keeps its lookahead to its end (its frames
    are render's at the old lookahead, in order)."""
    sp = speech("long")  # 8.3 s: the reloads take well under a second
    want = sp.render()
    news = [200 + k for k in range(20)]
    # the lookahead shows in the frames: had it changed under the utterance,
    # the comparison with render below would see it
    assert frame_diff(want, sp.render("--lookahead", str(news[-1]))) > 0.01

    async def main(d):
        p = await Client.open(d.url("before"), "before")
        # all the audio at once: render's frames exactly (audio streamed at
        # real time may come late on a loaded machine; more than the
        # analyser's history ahead, "longer", would not be render's either)
        ready = await utterance(p, sp, "realtime")
        assert ready["lookahead_ms"] == LOOKAHEAD_MS, ready
        await p.wait_frames(10, timeout=15)
        frames_before = len(p.frames())
        t0 = time.monotonic()
        got = []
        for k, ms in enumerate(news):
            await reload_with(d, {"lookahead_ms": ms})
            c = await Client.open(d.url(f"after-{k}"), f"after-{k}")
            await c.send(start_msg(sp.rate, "asap"))
            got.append((await c.next("ready"))["lookahead_ms"])
            await c.send({"type": "end"})
            e = await c.next("ended")
            assert e["frames"] == 0 and e["reason"] == "end", e
            await c.close()
        dt = time.monotonic() - t0
        assert got == news, f"lookahead_ms after each reload {got}, written {news}"
        assert d.stderr().count("visemed: reloaded") == len(news), d.stderr()[-2000:]
        # the old utterance ran on throughout
        assert not p.of("ended"), f"the utterance ended within the {dt:.1f} s of reloads"
        during = len(p.frames()) - frames_before
        assert during >= 0.5 * dt * FPS, (during, dt)
        ended = await p.next("ended", timeout=40)
        fp = p.frames()
        missing = assert_seq(fp, "the utterance across the reloads", d.loss_ok(),
                             count=len(want))
        assert_same_frames(fp, want, "the utterance across the reloads", daemon=d)
        assert_ended(ended, fp, d, "the utterance across the reloads")
        note(f"20 reloads in {dt:.2f} s, all applied (lookahead_ms {got[0]}..{got[-1]}); the "
             f"utterance started before them: ready {ready['lookahead_ms']} ms, {during} "
             f"frames during the reloads, {len(fp)} of {len(want)} in all ({missing} missed "
             f"ticks), equal to render at {LOOKAHEAD_MS} ms")
        await p.close()

    with Daemon({}) as d:
        arun(main(d))


def test_sighup_limit_below_open_sessions():
    """max_sessions lowered below the number of sessions open, raised but
    still below it, then above it, each by SIGHUP: every session keeps
    working, new ones open only once there is room.  (The session array
    once followed the limit down: raised again to fewer places than open
    sessions, it was reallocated too small, a heap overflow.)"""
    sp, hello = speech("train"), speech("hello")
    want, want_hello = sp.render(), hello.render()

    async def asap_utterance(c):
        await utterance(c, hello, "asap")
        e = await c.next("ended", timeout=20)
        assert e["frames"] == len(want_hello), (c.name, e)
        return e

    async def refused(d, name):
        x = await Client.open(d.url(name), name)
        await x.error("too_many_sessions", fatal=True)
        await x.wait_closed(5)

    async def main(d):
        p = await Client.open(d.url("s0"), "s0")
        idle = [await Client.open(d.url(f"s{i}"), f"s{i}") for i in range(1, 4)]
        await utterance(p, sp, "realtime")
        await p.wait_frames(10, timeout=15)
        assert d.metrics()["visemed_sessions"] == 4
        watchers = []
        for limit in (1, 2):
            line = await reload_with(d, {"limits": {"max_sessions": limit}})
            note(f"4 sessions open, max_sessions {limit}: {line.strip()!r}")
            assert d.alive()
            await refused(d, f"new-{limit}")
            # the sessions above the limit: a client joins one, each speaks
            w = await Client.open(d.url("s0"), f"s0-watcher-{limit}")
            watchers.append(w)
            n = len(p.frames())
            await p.wait_frames(n + 20, timeout=10)
            await w.wait_frames(10, timeout=10)
            await asyncio.gather(*(asap_utterance(c) for c in idle))

        await reload_with(d, {"limits": {"max_sessions": 8}})
        assert d.alive()
        new = [await Client.open(d.url(f"n{i}"), f"n{i}") for i in range(4)]
        await asyncio.gather(*(asap_utterance(c) for c in idle + new))
        await refused(d, "new-8")
        m = d.metrics()
        assert m["visemed_sessions"] == 8, m["visemed_sessions"]

        ended = await p.next("ended", timeout=30)
        fp = p.frames()
        assert_seq(fp, "s0 across the limits", d.loss_ok(), count=len(want))
        assert_same_frames(fp, want, "s0 across the limits", daemon=d)
        assert_ended(ended, fp, d, "s0 across the limits")
        for w in watchers:
            await w.next("ended", timeout=10)
            wf = w.frames()
            first = wf[0]["seq"]
            assert_seq(wf, w.name, d.loss_ok(), first=first, count=len(want) - first)
            assert_same_frames(wf, want, w.name, daemon=d)
        assert d.http("/healthz")[0] == 200
        note(f"max_sessions 4 -> 1 -> 2 -> 8 with 4 open: s0 {len(fp)} of {len(want)} frames, "
             f"watchers joined over the limit {[len(w.frames()) for w in watchers]}, "
             f"{3 * 3 + 4} asap utterances whole, 4 new sessions, the 9th refused")
        for c in [p] + watchers + idle + new:
            await c.close()

    with Daemon({"limits": {"max_sessions": 4}}) as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 10. Idle timeout

def test_idle_timeout():
    cfg = {"limits": {"session_idle_timeout_s": 1}}

    async def main(d):
        rate = 16000
        c = await Client.open(d.url("quiet"), "quiet")
        await c.send(start_msg(rate))
        await c.next("ready")
        await c.send({"type": "phonemes", "alphabet": "sampa", "items": [
            {"p": "_", "start": 0, "end": 0.1}, {"p": "a", "start": 0.1, "end": 0.3}]})
        await c.send(tone_pcm(rate, 0.3))
        t_last = time.monotonic()
        ended = await c.next("ended", timeout=10)
        dt = c.times[c.msgs.index(ended)] - t_last
        note(f"idle: ended {dt:.2f} s after the last input (timeout 1 s): {ended}")
        assert ended["reason"] == "idle", ended
        assert 0.9 <= dt <= 4.0, dt
        assert abs(ended["duration_s"] - 0.3) < 1e-6, ended
        fr = c.frames()
        assert_seq(fr, "idle", d.loss_ok())
        # realtime pacing sends frames on the clock while the utterance runs, past
        # the audio too (f0 0, -300 dB): until the idle timeout ended it
        assert_ended(ended, fr, d, "idle")
        assert 18 <= len(fr) <= 18 + 4 * FPS, len(fr)
        # the session takes the next utterance
        await c.send(start_msg(rate, "asap"))
        await c.next("ready")
        await c.send(tone_pcm(rate, 0.2))
        await c.send({"type": "end"})
        e2 = await c.next("ended", timeout=10)
        assert e2["reason"] == "end" and e2["frames"] == 12, e2
        # nobody attached: the session is freed after the timeout
        await c.close()
        deadline = time.monotonic() + 5
        while d.metrics()["visemed_sessions"] != 0:
            assert time.monotonic() < deadline, "the empty session was never freed"
            await asyncio.sleep(0.1)

    with Daemon(cfg) as d:
        arun(main(d))


# ---------------------------------------------------------------------------
# 11. Emotion

def test_emotion_changes_later_frames():
    sp = speech("game")
    neutral, happy = sp.render(), sp.render("--emotion", "happy")
    assert frame_diff(neutral, happy) > 0.02

    async def session(d, sid, before_audio=(), start_extra=None):
        c = await Client.open(d.url(sid), sid)
        await c.send(start_msg(sp.rate, "asap", **(start_extra or {})))
        await c.next("ready")
        for m in before_audio:
            await c.send(m)
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        await c.send(sp.pcm)
        await c.send({"type": "end"})
        await c.next("ended", timeout=20)
        await c.close()
        assert not c.errors(), c.errors()
        return c.frames()

    async def main(d):
        at = round(sp.duration / 2, 3)
        plain = await session(d, "plain")
        assert_same_frames(plain, neutral, "neutral", daemon=d)
        started = await session(d, "started-happy", start_extra={"emotion": "happy"})
        assert_same_frames(started, happy, "start emotion happy", daemon=d)
        at0 = await session(d, "happy-at-0",
                            [{"type": "emotion", "emotion": "happy", "at": 0}])
        assert_same_frames(at0, happy, "emotion happy at 0", daemon=d)
        mid = await session(d, "happy-mid",
                            [{"type": "emotion", "emotion": "happy", "at": at}])
        early = [k for k, f in enumerate(mid) if f["t"] < at - 0.3]
        late = [k for k, f in enumerate(mid) if f["t"] > at + 0.3]
        d_early = max(max(abs(a - b) for a, b in zip(mid[k]["w"], plain[k]["w"]))
                      for k in early)
        d_late = max(max(abs(a - b) for a, b in zip(mid[k]["w"], plain[k]["w"]))
                     for k in late)
        d_late_happy = max(max(abs(a - b) for a, b in zip(mid[k]["w"], happy[k]["w"]))
                           for k in late)
        note(f"emotion happy at {at} s: max |dw| vs neutral before {d_early:.2g}, after "
             f"{d_late:.3f}; after, vs happy throughout {d_late_happy:.3f}")
        assert d_early == 0, d_early
        assert d_late > 0.02, d_late
        assert d_late_happy < d_late, (d_late_happy, d_late)
        # unknown emotion: bad_field, the session goes on
        c = await Client.open(d.url("bored"), "bored")
        await c.send(start_msg(sp.rate, "asap", emotion="bored"))
        await c.error("bad_field")
        await c.send(start_msg(sp.rate, "asap"))
        await c.next("ready")
        for bad, code in [({"type": "emotion", "emotion": "bored"}, "bad_field"),
                          ({"type": "emotion"}, "bad_field"),
                          ({"type": "emotion", "emotion": 3}, "bad_field"),
                          ({"type": "emotion", "emotion": "sad", "at": -1}, "bad_time"),
                          ({"type": "emotion", "emotion": "sad", "at": "soon"}, "bad_time")]:
            await c.send(bad)
            await c.error(code)
        await c.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        await c.send(sp.pcm)
        await c.send({"type": "end"})
        await c.next("ended", timeout=20)
        assert_same_frames(c.frames(), neutral, "after refused emotions", daemon=d)
        await c.close()

    with Daemon() as d:
        arun(main(d))


TESTS = [test_http_healthz_metrics_404, test_realtime_frame_rate_and_order,
         test_utterance_right_after_start, test_missed_ticks_keep_render_frames,
         test_render_equality_both_pacings, test_whole_file_in_one_message,
         test_recognising_session_equals_render,
         test_recognising_bad_input,
         test_burst_of_small_messages_loses_nothing,
         test_concurrent_sessions_no_crosstalk,
         test_watchers_of_one_session, test_frames_false_is_per_utterance, test_bad_input,
         test_error_burst_every_message_answered, test_limits_sessions_clients_paths,
         test_phoneme_queue_limit, test_stalled_client, test_slow_reader_gets_a_whole_stream,
         test_sigterm_closes_clients_and_exits,
         test_sighup_reload, test_sighup_raise_max_sessions, test_sighup_twenty_reloads,
         test_sighup_limit_below_open_sessions, test_idle_timeout,
         test_emotion_changes_later_frames]


def timed(t):
    def run_timed():
        t0 = time.monotonic()
        try:
            t()
        finally:
            note(f"{t.__name__}: {time.monotonic() - t0:.1f} s")
    run_timed.__name__ = t.__name__
    return run_timed


def main(tests):
    """Runs the tests, timed; VISEMED_SERVE_TESTS=name,name: only those (for
    debugging).  Other test files import this one for its daemon and
    clients and call main() with their own."""
    tests = [timed(t) for t in tests]
    if os.environ.get("VISEMED_SERVE_TESTS"):
        tests = [t for t in tests if t.__name__ in os.environ["VISEMED_SERVE_TESTS"].split(",")]
    tap.run(tests)


if __name__ == "__main__":
    main(TESTS)
