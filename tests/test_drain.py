"""Graceful drain, readiness and the instance name, against the real daemon
(no balancer: tests/test_scale.py runs the HAProxy example).  SIGQUIT or
POST /drain: /healthz and /readyz say 503 draining at once, a new session or
a new start gets the fatal error draining, the running utterance goes on to
its ended with every frame, then close 1001 and exit 0; drain_timeout_s
cuts what still runs; SIGTERM during a drain stops at once, as always."""
import asyncio
import http.client
import os
import signal
import socket
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import VISEMED, Client, Daemon, arun, note, parse_metrics, start_msg  # noqa: E402
from test_serve import assert_seq, main, tone_pcm  # noqa: E402

RATE = 16000
METRICS = "metrics-only-fedcba9876543210fedcba9876543210"
WATCHER = "watch-only-0123456789abcdef0123456789abcdef"
PRODUCER = "3f1d6c0a9b8e7d2c5a4f3e2d1c0b9a8f7e6d5c4b3a291807f6e5d4c3b2a19080"
TOKENS = [{"token": PRODUCER, "roles": ["produce", "watch"]},
          {"token": WATCHER, "roles": ["watch"]},
          {"token": METRICS, "roles": ["metrics"]}]


def request(d, method, path, token=None):
    c = http.client.HTTPConnection("127.0.0.1", d.port, timeout=10)
    try:
        c.request(method, path, headers={"Authorization": f"Bearer {token}"} if token else {})
        r = c.getresponse()
        return r.status, r.read().decode()
    finally:
        c.close()


async def wait_exit(d, timeout=15):
    return await asyncio.get_running_loop().run_in_executor(None, d.proc.wait, timeout)


class Loss:
    """The frames a consumer may miss (ticks the daemon skipped or ran late,
    serve_util.Daemon.loss_ok), read every 50 ms until the daemon leaves:
    after a drain it cannot be asked."""

    def __init__(self, d):
        self.d, self.value = d, 0.0
        self.task = asyncio.ensure_future(self._poll())

    async def _poll(self):
        loop = asyncio.get_running_loop()
        while True:
            try:
                self.value = await loop.run_in_executor(None, self.d.loss_ok)
            except (OSError, AssertionError):
                return
            await asyncio.sleep(0.05)


async def start_utterance(p, seconds, end=True):
    """start, all of a tone's audio at once (realtime pacing spreads its
    frames over `seconds`), end; returns ready."""
    await p.send(start_msg(RATE))
    ready = await p.next("ready")
    await p.send(tone_pcm(RATE, seconds))
    if end:
        await p.send({"type": "end"})
    return ready


def test_sigquit_lets_the_running_utterance_finish():
    async def main_(d):
        p = await Client.open(d.url("run"), "producer")
        w = await Client.open(d.url("run"), "watcher")
        idle = await Client.open(d.url("idle"), "idle")
        loss = Loss(d)
        ready = await start_utterance(p, 2.0)
        assert ready["instance"] == "alpha", ready
        await w.wait_frames(10, timeout=15)
        d.exit_expected = True
        d.proc.send_signal(signal.SIGQUIT)
        await d.await_log("visemed: draining (SIGQUIT)")
        assert d.http("/healthz")[:2] == (503, "draining\n")
        assert d.http("/readyz")[:2] == (503, "draining\n")
        assert d.metrics()["visemed_draining"] == 1
        # a new session, and a start in a session that has none running
        late = await Client.open(d.url("new"), "late")
        m = await late.error("draining", fatal=True)
        note(f"new session: {m['message']}")
        await idle.send(start_msg(RATE))
        await idle.error("draining", fatal=True)
        # the running one goes on to its end, every frame
        for c in (p, w):
            ended = await c.next("ended", timeout=20)
            assert ended["reason"] == "end", ended
            # every frame of the 2 s (but those of ticks the daemon itself
            # missed); ended counts those made
            assert_seq(c.frames(), c.name, skipped=loss.value, count=2 * 60)
            assert len(c.frames()) <= ended["frames"] <= 2 * 60, (ended, len(c.frames()))
            await c.wait_closed(10)
            assert c.close_code == 1001, (c.name, c.close_code, c.ws.close_reason)
        rc = await wait_exit(d)
        assert rc == 0, rc
        assert "visemed: drained" in d.stderr() and "visemed: stopped" in d.stderr()
        note(f"producer and watcher: {ended['frames']} frames each, ended end, close 1001, "
             f"exit {rc}")

    with Daemon({"instance": "alpha"}) as d:
        arun(main_(d))


def test_post_drain_needs_the_metrics_role():
    with Daemon({"auth": {"tokens": TOKENS}}, token=METRICS) as d:
        assert request(d, "POST", "/drain")[0] == 401
        assert request(d, "POST", "/drain", WATCHER)[0] == 403
        assert request(d, "POST", "/drain", PRODUCER)[0] == 403
        assert request(d, "GET", "/drain", METRICS)[0] == 405
        assert d.http("/readyz")[:2] == (200, "ready\n")  # nothing of that drained it
        d.exit_expected = True
        assert request(d, "POST", "/drain", METRICS) == (202, "draining\n")
        assert d.proc.wait(15) == 0  # nothing ran: it leaves at once


def test_post_drain_without_tokens():
    with Daemon() as d:
        d.exit_expected = True
        assert request(d, "POST", "/drain") == (202, "draining\n")
        assert d.proc.wait(15) == 0
        assert "draining (POST /drain)" in d.stderr()


def test_drain_timeout_cuts_a_long_utterance():
    async def main_(d):
        p = await Client.open(d.url("long"), "producer")
        loss = Loss(d)
        await start_utterance(p, 30.0, end=False)
        await p.wait_frames(10, timeout=15)
        d.exit_expected = True
        assert request(d, "POST", "/drain") == (202, "draining\n")
        ended = await p.next("ended", timeout=20)
        assert ended["reason"] == "drain_timeout", ended
        assert_seq(p.frames(), "producer", skipped=loss.value)
        assert len(p.frames()) <= ended["frames"], (ended, len(p.frames()))
        await p.wait_closed(10)
        assert p.close_code == 1001, p.close_code
        assert await wait_exit(d) == 0
        note(f"cut after {ended['frames']} frames of 30 s")

    with Daemon({"drain_timeout_s": 0.5}) as d:
        arun(main_(d))


def test_sigterm_during_a_drain_stops_at_once():
    async def main_(d):
        p = await Client.open(d.url("long"), "producer")
        await start_utterance(p, 30.0, end=False)
        await p.wait_frames(10, timeout=15)
        d.exit_expected = True
        d.proc.send_signal(signal.SIGQUIT)
        await d.await_log("visemed: draining")
        d.proc.send_signal(signal.SIGTERM)
        await p.wait_closed(5)
        assert p.close_code == 1001, p.close_code
        assert not p.of("ended"), p.of("ended")  # closed, as SIGTERM does
        assert await wait_exit(d) == 0
        assert "visemed: stopping" in d.stderr()

    with Daemon({"drain_timeout_s": 60}) as d:
        arun(main_(d))


def test_readyz_and_instance():
    async def main_(d):
        assert d.http("/readyz")[:2] == (200, "ready\n")
        assert d.http("/healthz")[:2] == (200, "ok\n")
        a = await Client.open(d.url("a"), "a")
        b = await Client.open(d.url("b"), "b")
        ready = await start_utterance(a, 0.2)
        assert ready["instance"] == socket.gethostname(), ready  # the default
        await b.send(start_msg(RATE))
        await b.next("ready")
        status, body, _ = d.http("/readyz")
        assert status == 503 and body.startswith("full: 2 sessions"), (status, body)
        assert d.http("/healthz")[:2] == (200, "ok\n")  # full is not dead
        await b.close()
        for _ in range(200):  # the session without a client is freed
            if d.http("/readyz")[0] == 200:
                break
            await asyncio.sleep(0.05)
        assert d.http("/readyz")[:2] == (200, "ready\n")
        m = parse_metrics(d.http("/metrics")[1])
        assert m[f'visemed_info{{instance="{socket.gethostname()}"}}'] == 1, m
        assert m["visemed_draining"] == 0

    with Daemon({"limits": {"max_sessions": 2}}) as d:
        arun(main_(d))


def test_bad_instance_names():
    with tempfile.TemporaryDirectory() as t:
        for bad in ('""', '"has space"', '"' + "x" * 64 + '"', '"a/b"', "7"):
            path = os.path.join(t, "c.json")
            with open(path, "w") as f:
                f.write('{"instance": %s}' % bad)
            r = subprocess.run([VISEMED, "serve", "--config", path, "--port", "0"],
                               capture_output=True, text=True, timeout=20)
            assert r.returncode != 0 and "instance" in r.stderr, (bad, r.returncode, r.stderr)


TESTS = [test_sigquit_lets_the_running_utterance_finish, test_post_drain_needs_the_metrics_role,
         test_post_drain_without_tokens, test_drain_timeout_cuts_a_long_utterance,
         test_sigterm_during_a_drain_stops_at_once, test_readyz_and_instance,
         test_bad_instance_names]

if __name__ == "__main__":
    main(TESTS)
