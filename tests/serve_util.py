"""The daemon and its clients for the integration tests (test_serve.py,
test_security.py): visemed serve started as a process on a free port with a
configuration file, and WebSocket clients (Debian's python3-websockets) that
record every message.  Importing this module runs nothing."""
import asyncio
import atexit
import http.client
import json
import os
import re
import shutil
import signal
import ssl
import subprocess
import tempfile
import time

import websockets  # Debian's python3-websockets, 10.x

VISEMED = os.environ["VISEMED"]
TMP = tempfile.mkdtemp(prefix="visemed-serve-test-")
atexit.register(shutil.rmtree, TMP, ignore_errors=True)
STARTUP_S = 20.0  # a daemon under ASan on a busy machine starts slowly


def insecure_tls():
    """A client context that takes any certificate (the tests' own,
    self-signed)."""
    ctx = ssl.create_default_context()
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE
    return ctx


def note(msg):
    """A measured number, as a TAP comment."""
    print(f"# {msg}", flush=True)


def parse_metrics(text):
    out = {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r'([a-zA-Z_:][a-zA-Z0-9_:]*(?:\{[^}]*\})?) (\S+)', line)
        assert m, f"not a Prometheus sample line: {line!r}"
        out[m.group(1)] = float(m.group(2))
    return out


class Daemon:
    """visemed serve --port 0 --port-file F [--config C], stderr to a file.
    As a context manager it is always stopped at the end, and fails the test
    if it died on its own or a sanitizer reported something.  With `tls` it
    is reached over https:// and wss://; `token` is what its own requests
    (/metrics) present when the configuration asks for tokens."""

    def __init__(self, config=None, name="daemon", wait_clock=True, env=None, token=None,
                 tls=False, args=()):
        self.token = token
        self.tls = tls
        self.dir = tempfile.mkdtemp(prefix=name + "-", dir=TMP)
        self.port_file = os.path.join(self.dir, "port")
        self.err_path = os.path.join(self.dir, "stderr")
        self.config_path = None
        extra = args  # further options of visemed serve
        args = [VISEMED, "serve", "--port", "0", "--port-file", self.port_file]
        if config is not None:
            self.config_path = os.path.join(self.dir, "visemed.json")
            self.write_config(config)
            args += ["--config", self.config_path]
        args += list(extra)
        self._err = open(self.err_path, "w")
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=self._err,
                                     env=dict(os.environ, **env) if env else None)
        self.returncode = None
        self.started = time.monotonic()
        self.exit_expected = False  # the test stops it itself
        self.drops_expected = False  # a slow consumer: frames may be dropped
        try:
            self._wait_ready(wait_clock)
        except BaseException:
            self.proc.kill()
            self.proc.wait()
            self._err.close()
            raise

    def _wait_ready(self, wait_clock):
        deadline = time.monotonic() + STARTUP_S
        self.port = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"visemed serve exited {self.proc.returncode}: "
                                     f"{self.stderr()}")
            try:
                with open(self.port_file) as f:
                    txt = f.read().strip()
                if txt:
                    self.port = int(txt)
                    break
            except (FileNotFoundError, ValueError):
                pass
            time.sleep(0.02)
        assert self.port, f"no port file after {STARTUP_S} s: {self.stderr()}"
        while True:
            try:
                if self.http("/healthz")[0] == 200:
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, f"/healthz never answered: {self.stderr()}"
            time.sleep(0.05)
        # The pacing clock's first tick comes up to a second after start-up
        # (see test_utterance_right_after_start): wait for it, so that the
        # other tests measure the steady state.
        while wait_clock and self.metrics().get("visemed_ticks_total", 0) == 0:
            assert time.monotonic() < deadline, f"the pacing clock never ticked: {self.stderr()}"
            time.sleep(0.02)

    def write_config(self, config):
        text = config if isinstance(config, str) else json.dumps(config, indent=2)
        tmp = self.config_path + ".new"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, self.config_path)

    def url(self, session, path=None):
        return f"{'wss' if self.tls else 'ws'}://127.0.0.1:{self.port}" + \
            (path if path is not None else f"/v1/sessions/{session}")

    def http(self, path, timeout=10, headers=None, token=None):
        """GET path: (status, body, Content-Type); `token` goes in an
        Authorization header."""
        if self.tls:
            c = http.client.HTTPSConnection("127.0.0.1", self.port, timeout=timeout,
                                            context=insecure_tls())
        else:
            c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        headers = dict(headers or {})
        if token:
            headers["Authorization"] = f"Bearer {token}"
        try:
            c.request("GET", path, headers=headers)
            r = c.getresponse()
            return r.status, r.read().decode(), r.getheader("Content-Type")
        finally:
            c.close()

    def metrics(self):
        status, body, _ = self.http("/metrics", token=self.token)
        assert status == 200, status
        return parse_metrics(body)

    def counter(self, name, m=None):
        return (m or self.metrics()).get(name, 0.0)

    def skipped(self):
        """Frames of ticks the daemon missed, since it started."""
        return self.counter("visemed_frames_skipped_total")

    def late(self):
        """Pacing ticks that ran late (the machine was busy), since it started."""
        return self.counter("visemed_ticks_late_total")

    def loss_ok(self):
        """How many frames a healthy consumer may miss: those of ticks the
        daemon skipped, and one a late tick (which may replace a frame not
        yet written: latest frame wins)."""
        m = self.metrics()
        return self.counter("visemed_frames_skipped_total", m) + \
            self.counter("visemed_ticks_late_total", m)

    def rejected(self, m=None):
        """{code: count} of visemed_rejected_messages_total."""
        m = m or self.metrics()
        out = {}
        for k, v in m.items():
            r = re.fullmatch(r'visemed_rejected_messages_total\{reason="([a-z_]+)"\}', k)
            if r:
                out[r.group(1)] = v
        return out

    def stderr(self):
        with open(self.err_path, errors="replace") as f:
            return f.read()

    def _log_line(self, needle, deadline, after):
        """The first stderr line (from byte offset `after`) containing
        needle, or None; fails once the deadline has passed without one."""
        text = self.stderr()[after:]
        for line in text.splitlines():
            if needle in line:
                return line
        assert time.monotonic() < deadline, f"no {needle!r} in the log: {text[-2000:]}"
        return None

    def wait_log(self, needle, timeout=10.0, after=0):
        """Waits for a line containing needle in stderr (from byte offset
        `after`); returns the line."""
        deadline = time.monotonic() + timeout
        while (line := self._log_line(needle, deadline, after)) is None:
            time.sleep(0.05)
        return line

    async def await_log(self, needle, timeout=10.0, after=0):
        """wait_log without blocking the clients' event loop."""
        deadline = time.monotonic() + timeout
        while (line := self._log_line(needle, deadline, after)) is None:
            await asyncio.sleep(0.05)
        return line

    def rss_kb(self):
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0

    def alive(self):
        return self.proc.poll() is None

    def stop(self, timeout=10):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.returncode = self.proc.returncode
        self._err.close()
        return self.returncode

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        died = None if self.alive() else self.proc.returncode
        dropped = None
        if died is None and exc_type is None and not self.drops_expected:
            m = self.metrics()
            if self.counter("visemed_ticks_late_total", m) == 0:
                dropped = self.counter("visemed_frames_dropped_total", m)
        self.stop()
        err = self.stderr()
        sanitizer = [x for x in err.splitlines()
                     if "Sanitizer" in x or "runtime error:" in x or "free(): " in x]
        if exc_type is not None:
            lines = err.strip().splitlines()
            report = [x for x in lines if re.search(r"ERROR:|SUMMARY:|^\s+#\d+ ", x)][:14]
            for line in report + lines[-8:]:
                note(f"daemon: {line}")
            return False
        if died is not None and not self.exit_expected:
            raise AssertionError(f"the daemon died during the test (status {died}): "
                                 f"{err[-3000:]}")
        if dropped:
            raise AssertionError(f"visemed_frames_dropped_total {dropped:.0f}: frames were "
                                 f"dropped with no slow consumer and no late tick")
        if sanitizer or self.returncode != 0:
            raise AssertionError(f"the daemon exit status {self.returncode} on SIGTERM; "
                                 f"{sanitizer[:5]} {err[-3000:]}")
        return False


# ---------------------------------------------------------------------------
# Clients

class Client:
    """A WebSocket connection whose reader task records every message (text
    as parsed JSON) with its arrival time on the monotonic clock."""

    def __init__(self, ws, name):
        self.ws = ws
        self.name = name
        self.msgs = []
        self.times = []
        self.closed = False
        self.closed_at = None
        self._ev = asyncio.Event()
        self._cursor = 0
        self._task = asyncio.ensure_future(self._read())

    @classmethod
    async def open(cls, url, name=None, **kw):
        ws = await websockets.connect(url, compression=None, ping_interval=None, max_size=None,
                                      open_timeout=10, close_timeout=3, **kw)
        return cls(ws, name or url.rsplit("/", 1)[-1])

    async def _read(self):
        try:
            async for m in self.ws:
                self.times.append(time.monotonic())
                self.msgs.append(json.loads(m) if isinstance(m, str) else m)
                self._kick()
        except websockets.ConnectionClosed:
            pass
        finally:
            self.closed = True
            self.closed_at = time.monotonic()
            self._kick()

    def _kick(self):
        ev, self._ev = self._ev, asyncio.Event()
        ev.set()

    @property
    def close_code(self):
        return self.ws.close_code

    async def send(self, obj):
        await self.ws.send(obj if isinstance(obj, (str, bytes)) else json.dumps(obj))

    async def next(self, type_, timeout=10.0, code=None):
        """The next message (after the last one returned) of this type (and
        error code); frames and other messages before it are passed over."""
        deadline = time.monotonic() + timeout
        while True:
            while self._cursor < len(self.msgs):
                m = self.msgs[self._cursor]
                self._cursor += 1
                if isinstance(m, dict) and m.get("type") == type_ and \
                        (code is None or m.get("code") == code):
                    return m
            if self.closed:
                raise AssertionError(f"{self.name}: closed (code {self.close_code}) before a "
                                     f"{type_} {code or ''}; last messages: "
                                     f"{[x.get('type') for x in self.msgs[-5:]]}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{self.name}: no {type_} {code or ''} within {timeout} s;"
                                     f" last messages: {self.msgs[-3:]}")
            ev = self._ev
            try:
                await asyncio.wait_for(ev.wait(), left)
            except asyncio.TimeoutError:
                pass

    async def error(self, code, timeout=10.0, fatal=False):
        m = await self.next("error", timeout)
        assert m.get("code") == code, f"{self.name}: want error {code}, got {m}"
        assert m.get("fatal") is fatal, f"{self.name}: {code}: fatal should be {fatal}: {m}"
        assert isinstance(m.get("message"), str) and m["message"], m
        return m

    async def wait_closed(self, timeout=10.0):
        try:
            await asyncio.wait_for(asyncio.shield(self._task), timeout)
        except asyncio.TimeoutError:
            raise AssertionError(f"{self.name}: not closed within {timeout} s") from None

    async def wait_frames(self, n, timeout=10.0):
        """Waits until at least n frames arrived."""
        deadline = time.monotonic() + timeout
        while len(self.frames()) < n:
            assert not self.closed, f"{self.name}: closed with {len(self.frames())} frames"
            left = deadline - time.monotonic()
            assert left > 0, f"{self.name}: {len(self.frames())} of {n} frames in {timeout} s"
            try:
                await asyncio.wait_for(self._ev.wait(), left)
            except asyncio.TimeoutError:
                pass

    def of(self, type_):
        return [m for m in self.msgs if isinstance(m, dict) and m.get("type") == type_]

    def frames(self):
        return self.of("frame")

    def frame_times(self):
        return [t for m, t in zip(self.msgs, self.times)
                if isinstance(m, dict) and m.get("type") == "frame"]

    def errors(self):
        return self.of("error")

    async def close(self):
        await self.ws.close()
        await self.wait_closed()


def start_msg(rate, pacing="realtime", **extra):
    m = {"type": "start", "sample_rate": rate, "encoding": "s16le", "pacing": pacing}
    m.update(extra)
    return m


def arun(coro, timeout=100):
    async def guarded():
        return await asyncio.wait_for(coro, timeout)
    return asyncio.run(guarded())


def bearer(token):
    """The header of a request with token."""
    return {"Authorization": f"Bearer {token}"}


async def refused(url, **kw):
    """The HTTP status that refused the WebSocket upgrade (fails if it was
    accepted)."""
    try:
        ws = await websockets.connect(url, open_timeout=10, close_timeout=2, **kw)
    except websockets.exceptions.InvalidStatusCode as e:
        return e.status_code
    await ws.close()
    raise AssertionError(f"{url}: the upgrade was accepted")
