"""The preview page (web/, GET /) in a real browser: headless Chromium driven
over the DevTools protocol (a small client on python3-websockets), against
the real daemon, with a session playing espeak-ng speech from visemed say.
The page joins by /?session=ID before the session starts, its frame counter
advances at the stream's rate, the mouth it draws is shut on p/b/m and open
on open vowels (the drawn geometry, from the SVG), and its console shows no
error.  Skipped where Chromium is not installed."""
import asyncio
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402
from serve_util import TMP, Client, Daemon, arun, note, start_msg  # noqa: E402
from test_serve import speech  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """chromium --headless=new with a DevTools port, and one page's session."""

    def __init__(self):
        self.profile = os.path.join(TMP, "chromium-profile")
        os.makedirs(self.profile, exist_ok=True)
        self.log = open(os.path.join(TMP, "chromium.log"), "w")
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--remote-debugging-port=0", "--user-data-dir=" + self.profile,
             "--no-first-run", "--no-default-browser-check", "--disable-extensions",
             "--window-size=1280,720", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log)
        port_file = os.path.join(self.profile, "DevToolsActivePort")
        deadline = time.monotonic() + 30
        while True:
            assert self.proc.poll() is None, f"chromium exited {self.proc.returncode}"
            try:
                with open(port_file) as f:
                    self.port = int(f.readline())
                break
            except (FileNotFoundError, ValueError):
                assert time.monotonic() < deadline, "chromium wrote no DevToolsActivePort"
                time.sleep(0.05)
        with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list", timeout=10) as r:
            pages = [t for t in json.load(r) if t["type"] == "page"]
        assert pages, "chromium has no page"
        self.ws_url = pages[0]["webSocketDebuggerUrl"]
        self.ws = None
        self.next_id = 0
        self.waiting = {}
        self.problems = []  # console errors and exceptions

    async def connect(self):
        self.ws = await websockets.connect(self.ws_url, max_size=None)
        self.reader = asyncio.ensure_future(self._read())
        await self.call("Runtime.enable")
        await self.call("Log.enable")
        await self.call("Page.enable")

    async def _read(self):
        async for raw in self.ws:
            msg = json.loads(raw)
            if "id" in msg:
                fut = self.waiting.pop(msg["id"], None)
                if fut and not fut.done():
                    fut.set_result(msg)
                continue
            method, p = msg.get("method"), msg.get("params", {})
            if method == "Runtime.exceptionThrown":
                self.problems.append(("exception", p["exceptionDetails"].get("exception", {})
                                      .get("description") or p["exceptionDetails"].get("text")))
            elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                self.problems.append(("console." + p["type"],
                                      " ".join(str(a.get("value", a.get("description")))
                                               for a in p.get("args", []))))
            elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
                self.problems.append(("log", p["entry"].get("text")))

    async def call(self, method, **params):
        self.next_id += 1
        fut = asyncio.get_running_loop().create_future()
        self.waiting[self.next_id] = fut
        await self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        msg = await asyncio.wait_for(fut, 20)
        assert "error" not in msg, (method, msg["error"])
        return msg["result"]

    async def eval(self, expr):
        r = await self.call("Runtime.evaluate", expression=expr, returnByValue=True)
        assert "exceptionDetails" not in r, (expr, r["exceptionDetails"])
        return r["result"].get("value")

    async def close(self):
        if self.ws:
            self.reader.cancel()
            await self.ws.close()

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


SAMPLE = """JSON.stringify((() => {
  const s = window.visemedPreview, svg = document.querySelector('#face svg');
  return s && {frames: s.frames, connected: s.connected, names: s.names,
               shown: s.shown && s.shown.w, seq: s.last && s.last.seq,
               opening: svg && Number(svg.dataset.opening), now: performance.now()};
})())"""


def test_page_in_chromium():
    if not CHROMIUM:
        raise tap.Skip("chromium is not installed")
    sp = speech("bob")      # "Bob may pop the bubble, mum bought a map."
    with Daemon() as d:
        browser = Browser()
        try:
            arun(_drive(d, browser, sp), timeout=120)
        finally:
            browser.stop()


async def _drive(d, browser, sp):
    await browser.connect()
    try:
        await browser.call("Page.navigate", url=f"http://127.0.0.1:{d.port}/?session=preview")
        deadline = time.monotonic() + 30
        while True:  # joins at once, before the session has started
            s = json.loads(await browser.eval(SAMPLE) or "null")
            if s and s["connected"]:
                break
            assert time.monotonic() < deadline, f"the page never connected: {browser.problems}"
            await asyncio.sleep(0.05)
        assert s["frames"] == 0
        status = await browser.eval("document.getElementById('status').textContent")
        assert "waiting" in status, status
        producer = await Client.open(d.url("preview"), "producer")
        await producer.send(start_msg(sp.rate))
        await producer.next("ready")
        await producer.send({"type": "phonemes", "alphabet": "espeak", "items": sp.items})
        for i in range(0, len(sp.pcm), 640):
            await producer.ws.send(sp.pcm[i:i + 640])
        await producer.send({"type": "end"})
        samples = []
        t_end = time.monotonic() + sp.duration + 10
        while time.monotonic() < t_end and not producer.of("ended"):
            samples.append(json.loads(await browser.eval(SAMPLE)))
            await asyncio.sleep(0.02)
        await producer.next("ended")
        await asyncio.sleep(0.3)
        final = json.loads(await browser.eval(SAMPLE))
        await producer.close()
    finally:
        await browser.close()

    sent = len(producer.frames())
    assert final["frames"] == sent, (final["frames"], sent)
    names = final["names"]
    assert names[7] == "MBP" and names[1] == "AHH", names
    # the counter's rate while the stream ran (frames leave on the daemon's clock)
    running = [x for x in samples if x["frames"] > 0]
    a = next(x for x in running if x["now"] - running[0]["now"] >= 300)
    b = running[-1]
    rate = (b["frames"] - a["frames"]) / ((b["now"] - a["now"]) / 1000)
    note(f"the page counted {final['frames']} frames ({sent} sent); {rate:.1f} frames/s "
         f"over {(b['now'] - a['now']) / 1000:.2f} s")
    assert 45 <= rate <= 75, rate
    # the drawn mouth: shut on p/b/m, open on open vowels
    shown = [x for x in samples if x["shown"]]
    closed = [x["opening"] for x in shown if x["shown"][7] >= 0.6]
    opened = [x["opening"] for x in shown if x["shown"][1] >= 0.6]
    note(f"{len(shown)} drawings sampled: opening {min(closed or [0]):.2f}-{max(closed or [0]):.2f} "
         f"on MBP, {min(opened or [0]):.2f}-{max(opened or [0]):.2f} on AHH")
    assert closed and opened, (len(closed), len(opened))
    assert max(closed) < min(opened), (closed, opened)
    assert not browser.problems, browser.problems


if __name__ == "__main__":
    tap.run([test_page_in_chromium])
