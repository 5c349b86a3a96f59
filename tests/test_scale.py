"""Many daemons behind HAProxy: examples/scale-out/run.sh started as it
ships (three daemons d1-d3 and HAProxy, all on loopback), real WebSocket
clients through the balancer.  Sessions spread over the three (the instance
in `ready` tells where each lives), a session id always lands on the same
daemon, and a drained daemon finishes its running utterance (ended `end`,
every frame) while new sessions go to the other two, then exits 0.
Skipped where HAProxy is not installed (Debian: haproxy)."""
import asyncio
import http.client
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import TMP, VISEMED, Client, arun, note, parse_metrics, start_msg  # noqa: E402
from test_serve import assert_seq, main, tone_pcm  # noqa: E402

RATE = 16000
RUN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "scale-out",
                   "run.sh")
STARTUP_S = 30.0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Deployment:
    """run.sh 3 in a directory of its own, stopped (SIGTERM) at the end."""

    def __init__(self, n=3):
        if not shutil.which("haproxy"):
            raise tap.Skip("haproxy is not installed (Debian: apt install haproxy)")
        self.n = n
        self.dir = tempfile.mkdtemp(prefix="scale-", dir=TMP)
        self.port = free_port()
        env = dict(os.environ, VISEMED=VISEMED, DIR=self.dir, VISEMED_LB_PORT=str(self.port))
        self.log = open(os.path.join(self.dir, "run.log"), "w")
        self.proc = subprocess.Popen(["sh", RUN, str(n)], env=env, stdin=subprocess.DEVNULL,
                                     stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + STARTUP_S
        while not os.path.exists(os.path.join(self.dir, "ready")):
            assert self.proc.poll() is None, f"run.sh exited {self.proc.returncode}: " \
                f"{self.file('run.log')}"
            assert time.monotonic() < deadline, f"run.sh not ready: {self.file('run.log')}"
            time.sleep(0.05)
        while set(self.servers().values()) != {"UP"}:
            assert time.monotonic() < deadline, self.servers()
            time.sleep(0.1)

    def file(self, name):
        try:
            with open(os.path.join(self.dir, name), errors="replace") as f:
                return f.read()
        except FileNotFoundError:
            return None

    def url(self, session):
        return f"ws://127.0.0.1:{self.port}/v1/sessions/{session}"

    def pid(self, i):
        return int(self.file(f"d{i}.pid"))

    def daemon_port(self, i):
        return int(self.file(f"d{i}.port"))

    def servers(self):
        """{name: status} of the backend's servers, from HAProxy's admin
        socket (show stat)."""
        with socket.socket(socket.AF_UNIX) as s:
            s.connect(os.path.join(self.dir, "haproxy.sock"))
            s.sendall(b"show stat\n")
            data = b""
            while chunk := s.recv(65536):
                data += chunk
        lines = data.decode().splitlines()
        head = lines[0].lstrip("# ").split(",")
        out = {}
        for line in lines[1:]:
            row = dict(zip(head, line.split(",")))
            if row.get("pxname") == "daemons" and row.get("svname") not in ("BACKEND", None):
                out[row["svname"]] = row["status"]
        return out

    async def wait_status(self, name, status, timeout=20):
        deadline = time.monotonic() + timeout
        while (st := self.servers().get(name)) != status:
            assert time.monotonic() < deadline, f"{name} still {st}, not {status}"
            await asyncio.sleep(0.1)

    def close(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        for i in range(1, self.n + 1):
            err = self.file(f"d{i}.log") or ""
            bad = [x for x in err.splitlines() if "Sanitizer" in x or "runtime error:" in x]
            assert not bad, f"d{i}: {bad[:5]}"

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            for name in ["run.log", "haproxy.log"] + [f"d{i}.log" for i in range(1, 4)]:
                for line in (self.file(name) or "").strip().splitlines()[-5:]:
                    note(f"{name}: {line}")
        self.close()
        return False


async def where(dep, session):
    """The instance that serves a session: start, ready, close."""
    c = await Client.open(dep.url(session), session)
    await c.send(start_msg(RATE))
    ready = await c.next("ready")
    await c.close()
    return ready["instance"]


def test_sessions_spread_and_stay():
    async def run(dep):
        ids = [f"npc-{k}" for k in range(30)]
        placed = {s: await where(dep, s) for s in ids}
        count = {i: sum(1 for v in placed.values() if v == i) for i in ("d1", "d2", "d3")}
        note(f"30 sessions over three daemons: {count}")
        assert set(placed.values()) == {"d1", "d2", "d3"}, count
        # the same id lands on the same daemon, every time
        for s in ids[:6]:
            for _ in range(3):
                assert await where(dep, s) == placed[s], s
        # every connection of one session: producer and watcher together
        s = ids[7]
        w = await Client.open(dep.url(s), "watcher")
        p = await Client.open(dep.url(s) + "?output=arkit", "producer")
        await p.send(start_msg(RATE))
        rp, rw = await p.next("ready"), await w.next("ready")
        assert rp["instance"] == rw["instance"] == placed[s], (rp, rw, placed[s])
        await p.close()
        await w.close()

    with Deployment() as dep:
        arun(run(dep))


class Loss:
    """Frames a consumer may miss (ticks the daemon skipped or ran late),
    read from daemon i's own /metrics every 50 ms until it has gone."""

    def __init__(self, port):
        self.port, self.value = port, 0.0
        self.task = asyncio.ensure_future(self._poll())

    def _read(self):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=5)
        try:
            c.request("GET", "/metrics")
            m = parse_metrics(c.getresponse().read().decode())
        finally:
            c.close()
        return m.get("visemed_frames_skipped_total", 0) + m.get("visemed_ticks_late_total", 0)

    async def _poll(self):
        loop = asyncio.get_running_loop()
        while True:
            try:
                self.value = await loop.run_in_executor(None, self._read)
            except OSError:
                return
            await asyncio.sleep(0.05)


def test_drained_daemon_finishes_and_leaves():
    async def run(dep):
        # a session that lives on d2
        k = 0
        while await where(dep, f"talk-{k}") != "d2":
            k += 1
            assert k < 100
        s = f"talk-{k}"
        loss = Loss(dep.daemon_port(2))
        p = await Client.open(dep.url(s), "producer")
        w = await Client.open(dep.url(s), "watcher")
        await p.send(start_msg(RATE))
        ready = await p.next("ready")
        assert ready["instance"] == "d2", ready
        await p.send(tone_pcm(RATE, 8.0))  # realtime: its frames take 8 s
        await p.send({"type": "end"})
        await w.wait_frames(10, timeout=15)
        os.kill(dep.pid(2), signal.SIGQUIT)
        t0 = time.monotonic()
        await dep.wait_status("d2", "DOWN")
        note(f"HAProxy took d2 out after {time.monotonic() - t0:.1f} s (inter 1s fall 2)")
        assert not p.of("ended"), "d2's utterance ended before the test could go on"
        # new sessions go to the other two, while d2 still speaks
        elsewhere = {await where(dep, f"new-{j}") for j in range(12)}
        assert elsewhere <= {"d1", "d3"} and elsewhere, elsewhere
        assert not p.of("ended"), "d2's utterance ended before the new sessions were placed"
        for c in (p, w):
            ended = await c.next("ended", timeout=30)
            assert ended["reason"] == "end", ended
            # every frame of the 8 s (but those of ticks d2 itself missed);
            # ended counts those made
            assert_seq(c.frames(), c.name, skipped=loss.value, count=8 * 60)
            assert len(c.frames()) <= ended["frames"] <= 8 * 60, (ended, len(c.frames()))
            await c.wait_closed(10)
            assert c.close_code == 1001, (c.name, c.close_code, c.ws.close_reason)
        deadline = time.monotonic() + 15
        while dep.file("d2.exit") is None:
            assert time.monotonic() < deadline, "d2 did not exit"
            await asyncio.sleep(0.05)
        assert dep.file("d2.exit").strip() == "0", dep.file("d2.exit")
        note(f"d2 drained: {ended['frames']} frames to producer and watcher, ended end, "
             f"close 1001, exit 0; new sessions went to {sorted(elsewhere)}")
        assert dep.servers()["d1"] == dep.servers()["d3"] == "UP"

    with Deployment() as dep:
        arun(run(dep))


TESTS = [test_sessions_spread_and_stay, test_drained_daemon_finishes_and_leaves]

if __name__ == "__main__":
    main(TESTS)
