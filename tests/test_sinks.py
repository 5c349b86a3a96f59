"""Sinks of the daemon (src/daemon/sink.h): a session's frames over the VMC
protocol, received by liblo's own oscdump (Debian liblo-tools), and to VTube
Studio, played here by a test server.

The VTube Studio server below is a test server that follows the message
formats VTube Studio's public API publishes (github.com/DenchiSoft/VTubeStudio,
README "API Details": AuthenticationTokenRequest/Response,
AuthenticationRequest/Response, ParameterCreationRequest/Response,
InjectParameterDataRequest/Response, APIError); it is not VTube Studio, and
it grants every token request at once where VTube Studio waits for its user
to click Allow."""
import asyncio
import json
import os
import re
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402  (Debian's python3-websockets, 10.x)

from serve_util import TMP, VISEMED, Client, Daemon, arun, note  # noqa: E402
from test_serve import main, speech, utterance  # noqa: E402

OSCDUMP = shutil.which("oscdump")


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def has_vmc():
    """True when this build has the VMC sink (liblo)."""
    r = subprocess.run([VISEMED, "serve", "--help"], capture_output=True, text=True)
    return "--vmc" in r.stdout


class OscDump:
    """oscdump -L PORT as a process; a thread parses its lines into bundles:
    lists of (address, args) from the first /VMC/Ext/Blend/Val to the
    /VMC/Ext/Blend/Apply that ends them, with their arrival times."""

    LINE = re.compile(r'(/VMC/Ext/Blend/(?:Val|Apply))\s*(\S*)\s*(.*)$')

    def __init__(self, port):
        if not OSCDUMP:
            raise tap.Skip("no oscdump (Debian liblo-tools)")
        self.proc = subprocess.Popen([OSCDUMP, "-L", str(port)], stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        self.bundles, self.times, self.other = [], [], []
        self._cur = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()
        time.sleep(0.3)  # bound before anything is sent

    def _read(self):
        for line in self.proc.stdout:
            m = self.LINE.search(line)
            if not m:
                if line.strip():
                    self.other.append(line.strip())
                continue
            addr, types, rest = m.groups()
            if addr.endswith("/Val"):
                name, value = re.fullmatch(r'"(.*)"\s+(\S+)', rest.strip()).groups()
                self._cur.append((addr, types, name, float(value)))
            else:
                self.bundles.append(self._cur)
                self.times.append(time.monotonic())
                self._cur = []

    def stop(self):
        self.proc.terminate()
        self.proc.wait(5)
        self._t.join(5)


def vmc_config(session, port, output="vrm0"):
    return {"sinks": [{"type": "vmc", "session": session, "address": "127.0.0.1",
                       "port": port, "output": output}]}


# ---------------------------------------------------------------------------
# VMC

def test_vmc_bundles_equal_the_sessions_frames():
    """A producer on session "vmc-a" (any session id, not only mic): every
    frame becomes one bundle of /VMC/Ext/Blend/Val ,sf NAME VALUE per target
    of vrm0, in the set's order, then /VMC/Ext/Blend/Apply; one per frame
    of the utterance (60 per second of audio), each equal to render
    --output-set vrm0's frame of the same seq."""
    if not has_vmc():
        raise tap.Skip("this build has no VMC sink (liblo-dev)")
    sp = speech("bob")
    want = sp.render("--output-set", "vrm0")
    port = free_udp_port()
    dump = OscDump(port)
    try:
        with Daemon(vmc_config("vmc-a", port)) as d:
            async def run():
                c = await Client.open(d.url("vmc-a"))
                await utterance(c, sp, "realtime")
                await c.next("ended", timeout=30)
                return c.frames()
            frames = arun(run())
            deadline = time.monotonic() + 5
            while len(dump.bundles) < len(frames) and time.monotonic() < deadline:
                time.sleep(0.05)
            loss = d.loss_ok()
            m = d.metrics()
    finally:
        dump.stop()
    b = dump.bundles
    span = dump.times[-1] - dump.times[0] if len(b) > 1 else 0
    note(f"{len(b)} bundles for {len(frames)} frames of {sp.duration:.2f} s of audio "
         f"({len(want)} in render); {(len(b) - 1) / span if span else 0:.1f} a second; "
         f"visemed_vmc_bundles_sent_total {m.get('visemed_vmc_bundles_sent_total')}")
    assert not dump.other, dump.other[:3]
    assert len(frames) >= len(want) - loss, (len(frames), len(want), loss)
    assert len(b) == len(frames), (len(b), len(frames))
    assert m["visemed_vmc_bundles_sent_total"] == len(b), m["visemed_vmc_bundles_sent_total"]
    worst = 0.0
    by_seq = {f["seq"]: f for f in want}
    for f, bundle in zip(frames, b):
        assert [x[0] for x in bundle] == ["/VMC/Ext/Blend/Val"] * 5, bundle
        assert all(x[1] == "sf" for x in bundle), bundle
        assert [x[2] for x in bundle] == ["A", "I", "U", "E", "O"], bundle
        ref = by_seq[f["seq"]]["w"]
        worst = max(worst, max(abs(x[3] - y) for x, y in zip(bundle, ref)))
    note(f"max |value - render --output-set vrm0| {worst:.2g}")
    assert worst <= 2e-6, worst  # oscdump prints six decimals
    # the lips close on p/b/m: some frame has every vowel near 0 while speaking
    assert any(max(x[3] for x in bundle) > 0.3 for bundle in b)


def test_vmc_without_receiver_loses_nothing():
    """Nobody listens on the sink's port: the WebSocket consumers of the
    session get every frame, and /metrics counts the refused sends."""
    if not has_vmc():
        raise tap.Skip("this build has no VMC sink (liblo-dev)")
    sp = speech("hello")
    want = sp.render()
    with Daemon(vmc_config("vmc-b", free_udp_port())) as d:
        async def run():
            c = await Client.open(d.url("vmc-b"))
            w = await Client.open(d.url("vmc-b"))
            await utterance(c, sp, "realtime", stream=True)
            await c.next("ended", timeout=30)
            await w.next("ended", timeout=30)
            return c.frames(), w.frames()
        a, b = arun(run())
        loss = d.loss_ok()
        m = d.metrics()
        said = d.stderr().count("no VMC receiver is listening")
    note(f"producer {len(a)}, watcher {len(b)} of {len(want)} frames; refused "
         f"{m['visemed_vmc_refused_total']:.0f}, sent {m['visemed_vmc_bundles_sent_total']:.0f}")
    for got in (a, b):
        assert len(got) >= len(want) - loss, (len(got), len(want), loss)
        assert [f["seq"] for f in got] == sorted({f["seq"] for f in got})
    assert m["visemed_vmc_refused_total"] > 0, m
    assert said == 1, said  # once per outage, not per frame
    assert m["visemed_vmc_refused_total"] + m["visemed_vmc_bundles_sent_total"] + \
        m["visemed_vmc_send_errors_total"] >= len(want) - loss


def test_vmc_command_line_shortcut():
    """serve --vmc HOST:PORT follows the capture session, "mic" (here fed by
    a WebSocket producer), with the vrm0 set."""
    if not has_vmc():
        raise tap.Skip("this build has no VMC sink (liblo-dev)")
    sp = speech("bob")
    port = free_udp_port()
    dump = OscDump(port)
    try:
        with Daemon(args=["--vmc", f"127.0.0.1:{port}"]) as d:
            async def run():
                c = await Client.open(d.url("mic"))
                await utterance(c, sp, "realtime")
                await c.next("ended", timeout=30)
                return c.frames()
            frames = arun(run())
            deadline = time.monotonic() + 5
            while len(dump.bundles) < len(frames) and time.monotonic() < deadline:
                time.sleep(0.05)
    finally:
        dump.stop()
    note(f"--vmc: {len(dump.bundles)} bundles for {len(frames)} frames")
    assert len(dump.bundles) == len(frames) > 0
    assert [x[2] for x in dump.bundles[0]] == ["A", "I", "U", "E", "O"]
    r = subprocess.run([VISEMED, "serve", "--vmc", "host:"], capture_output=True, text=True)
    assert r.returncode == 2 and "--vmc" in r.stderr, (r.returncode, r.stderr)


# ---------------------------------------------------------------------------
# VTube Studio

class FakeVTS:
    """A test server following the VTube Studio API's published message
    formats (see the module's docstring), recording what it receives."""

    def __init__(self, port=0):
        self.port = port
        self.requests = []  # (connection number, messageType, data)
        self.tokens = set()
        self.params = set()
        self.connections = 0
        self.server = None

    async def start(self):
        self.server = await websockets.serve(self._conn, "127.0.0.1", self.port,
                                             compression=None, ping_interval=None)
        self.port = self.server.sockets[0].getsockname()[1]

    async def stop(self):
        self.server.close()
        await self.server.wait_closed()

    def of(self, type_, conn=None):
        return [d for n, t, d in self.requests if t == type_ and (conn is None or n == conn)]

    @staticmethod
    def reply(req, type_, data):
        return json.dumps({"apiName": "VTubeStudioPublicAPI", "apiVersion": "1.0",
                           "timestamp": int(time.time() * 1000), "messageType": type_,
                           "requestID": req.get("requestID", ""), "data": data})

    def error(self, req, code, message):
        return self.reply(req, "APIError", {"errorID": code, "message": message})

    async def _conn(self, ws, path=None):
        self.connections += 1
        try:
            await self._serve(ws, self.connections)
        except websockets.ConnectionClosed:
            pass  # the daemon stopped, or this server did

    async def _serve(self, ws, n):
        authed = False
        async for raw in ws:
            req = json.loads(raw)
            t, data = req.get("messageType"), req.get("data") or {}
            self.requests.append((n, t, data))
            assert req.get("apiName") == "VTubeStudioPublicAPI" and \
                req.get("apiVersion") == "1.0", req
            if t == "AuthenticationTokenRequest":
                tok = f"token-{len(self.tokens) + 1}-abcd"
                self.tokens.add(tok)
                await ws.send(self.reply(req, "AuthenticationTokenResponse",
                                         {"authenticationToken": tok}))
            elif t == "AuthenticationRequest":
                authed = data.get("authenticationToken") in self.tokens and \
                    data.get("pluginName") == "visemed"
                await ws.send(self.reply(req, "AuthenticationResponse", {
                    "authenticated": authed,
                    "reason": "Token valid." if authed else "Token invalid."}))
            elif not authed:
                await ws.send(self.error(req, 8, "Request requires authentication."))
            elif t == "ParameterCreationRequest":
                name = data.get("parameterName", "")
                if not (re.fullmatch(r"[A-Za-z0-9]{4,32}", name) and
                        -1e6 <= data.get("min", 0) < data.get("max", 0) <= 1e6):
                    await ws.send(self.error(req, 352, "Invalid parameter."))
                    continue
                self.params.add(name)
                await ws.send(self.reply(req, "ParameterCreationResponse",
                                         {"parameterName": name}))
            elif t == "InjectParameterDataRequest":
                values = data.get("parameterValues") or []
                if any(v.get("id") not in self.params | {"MouthOpen", "MouthSmile"} or
                       not -1e6 <= v.get("value", 0) <= 1e6 for v in values):
                    await ws.send(self.error(req, 453, "Parameter not found."))
                    continue
                await ws.send(self.reply(req, "InjectParameterDataResponse", {}))
            else:
                await ws.send(self.error(req, 3, f"Unknown message type {t}."))


def vts_config(session, port, state_dir):
    return {"sinks": [{"type": "vtubestudio", "session": session,
                       "url": f"ws://127.0.0.1:{port}"}],
            "state_directory": state_dir}


async def wait_for(cond, what, timeout=15):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        await asyncio.sleep(0.05)


def test_vtubestudio_flow():
    """Token requested once and kept (0600), authentication on every
    connection, the vowels created, one injection per frame; a daemon
    restart reuses the token; a VTube Studio restart is reconnected to."""
    sp = speech("bob")
    state = tempfile.mkdtemp(prefix="vts-state-", dir=TMP)

    async def main_(vts):
        await vts.start()
        cfg = vts_config("vts-a", vts.port, state)
        with Daemon(cfg, name="vts1") as d:
            await wait_for(lambda: vts.of("ParameterCreationRequest"), "parameter creation")
            await d.await_log("authenticated; injecting")
            c = await Client.open(d.url("vts-a"))
            await utterance(c, sp, "realtime")
            await c.next("ended", timeout=30)
            frames = len(c.frames())
            await asyncio.sleep(0.3)
            injected = vts.of("InjectParameterDataRequest")
            m = d.metrics()
            note(f"{frames} frames, {len(injected)} injections, dropped "
                 f"{m['visemed_vtubestudio_frames_dropped_total']:.0f}")
            assert len(vts.of("AuthenticationTokenRequest")) == 1
            tok = vts.of("AuthenticationTokenRequest")[0]
            assert tok["pluginName"] == "visemed" and tok["pluginDeveloper"], tok
            assert vts.params == {"VisemedA", "VisemedI", "VisemedU", "VisemedE", "VisemedO"}
            # one injection per frame, never more; a frame VTube Studio's
            # socket had not taken yet is replaced (counted), never queued
            assert len(injected) + m["visemed_vtubestudio_frames_dropped_total"] >= \
                frames - d.loss_ok() and len(injected) <= frames, (len(injected), frames)
            assert not vts.of("APIError")
            ids = [v["id"] for v in injected[0]["parameterValues"]]
            assert ids == ["MouthOpen", "MouthSmile", "VisemedA", "VisemedI", "VisemedU",
                           "VisemedE", "VisemedO"], ids
            vals = [v["value"] for inj in injected for v in inj["parameterValues"]]
            assert all(0 <= x <= 1 for x in vals)
            opens = [inj["parameterValues"][0]["value"] for inj in injected]
            assert max(opens) > 0.3 and min(opens) < 0.05, (max(opens), min(opens))
        files = os.listdir(state)
        assert len(files) == 1 and files[0].endswith(".token"), files
        path = os.path.join(state, files[0])
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600, oct(os.stat(path).st_mode)
        with open(path) as f:
            assert f.read().strip() in vts.tokens

        # a restart of the daemon: the kept token, no new request
        n0 = vts.connections
        with Daemon(cfg, name="vts2") as d:
            await d.await_log("authenticated; injecting")
            assert len(vts.of("AuthenticationTokenRequest")) == 1
            auths = vts.of("AuthenticationRequest", n0 + 1)
            assert auths and auths[0]["authenticationToken"] in vts.tokens, auths
            # VTube Studio closed and started again on the same port
            await vts.stop()
            await d.await_log("the connection closed")
            mark = len(d.stderr())
            await asyncio.sleep(1.0)  # down for a while: a few failed tries
            await vts.start()
            await d.await_log("authenticated; injecting", timeout=20, after=mark)
            c = await Client.open(d.url("vts-a"))
            await utterance(c, sp, "realtime")
            await c.next("ended", timeout=30)
            await asyncio.sleep(0.3)
            last = vts.connections
            after = vts.of("InjectParameterDataRequest", last)
            m = d.metrics()
            note(f"after the restart: connection {last}, {len(after)} injections; "
                 f"connects {m['visemed_vtubestudio_connects_total']:.0f}, disconnects "
                 f"{m['visemed_vtubestudio_disconnects_total']:.0f}")
            assert len(after) > len(c.frames()) // 2, (len(after), len(c.frames()))
            assert len(vts.of("AuthenticationTokenRequest")) == 1
            assert m["visemed_vtubestudio_disconnects_total"] >= 1
    port = free_tcp_port()
    arun(main_(FakeVTS(port)), timeout=150)


def test_vtubestudio_absent_costs_nothing():
    """No VTube Studio: the session's consumers get every frame; the sink
    keeps trying with back-off."""
    sp = speech("hello")
    want = sp.render()
    state = tempfile.mkdtemp(prefix="vts-state-", dir=TMP)
    with Daemon(vts_config("vts-b", free_tcp_port(), state)) as d:
        async def run():
            c = await Client.open(d.url("vts-b"))
            await utterance(c, sp, "realtime", stream=True)
            await c.next("ended", timeout=30)
            return c.frames()
        frames = arun(run())
        loss = d.loss_ok()
        m = d.metrics()
        log = d.stderr()
    note(f"{len(frames)} of {len(want)} frames; {m['visemed_vtubestudio_connects_total']:.0f}"
         f" connection attempts")
    assert len(frames) >= len(want) - loss
    assert m["visemed_vtubestudio_connects_total"] >= 2
    assert log.count("trying again") == 1, log  # said once per outage


# ---------------------------------------------------------------------------
# Bad configuration

def test_bad_sink_config_names_the_key():
    cases = [
        ({"sinks": [{"type": "vmc", "port": 39539, "output": "nope"}]}, "sinks[0].output"),
        ({"sinks": [{"type": "vmc", "session": "x"}]}, "sinks[0].port"),
        ({"sinks": [{"type": "osc", "port": 1}]}, "sinks[0].type"),
        ({"sinks": [{"type": "vtubestudio"}, {"type": "vmc", "port": 1, "url": "x"}]},
         "sinks[1].url"),
        ({"sinks": [{"type": "vtubestudio", "url": "http://x"}]}, "sinks[0].url"),
        ({"sinks": {"type": "vmc"}}, "sinks"),
    ]
    d = tempfile.mkdtemp(prefix="badsink-", dir=TMP)
    for i, (cfg, key) in enumerate(cases):
        path = os.path.join(d, f"{i}.json")
        with open(path, "w") as f:
            json.dump(cfg, f)
        r = subprocess.run([VISEMED, "serve", "--port", "0", "--config", path],
                           capture_output=True, text=True, timeout=20)
        line = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""
        note(f"{json.dumps(cfg)}: {line}")
        assert r.returncode == 1, (cfg, r.returncode, r.stderr)
        assert key + ":" in r.stderr or key + "." in r.stderr, (key, r.stderr)


TESTS = [test_vmc_bundles_equal_the_sessions_frames, test_vmc_without_receiver_loses_nothing,
         test_vmc_command_line_shortcut, test_vtubestudio_flow,
         test_vtubestudio_absent_costs_nothing, test_bad_sink_config_names_the_key]

if __name__ == "__main__":
    main(TESTS)
