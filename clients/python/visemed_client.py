"""A client of the visemed WebSocket protocol (docs/PROTOCOL.md) on asyncio
and the websockets package (Debian's python3-websockets, 10.x and later).

    async with VisemedClient("ws://127.0.0.1:7681", session="demo") as c:
        c.on_frame = print
        ready = await c.start(sample_rate=16000, encoding="s16le")
        await c.send_phonemes(items, alphabet="sampa")
        await c.send_audio(pcm_bytes)
        await c.end()
        ended = await c.wait_ended()

Callbacks (on_ready, on_frame, on_ended, on_error, on_audio) are plain
functions called from the reading task; `reconnect=True` reopens a dropped
connection with back-off (a producer then starts again itself, on_open
tells it when)."""
import asyncio
import json
import random
import re
import urllib.parse
import wave

import websockets

PROTOCOL_VERSION = 1
_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
_PERMANENT = {"forbidden", "bad_path"}


def session_url(base, session, token=None, output=None):
    """The WebSocket URL of a session; base is ws://, wss://, http:// or https://."""
    if not _ID.fullmatch(session):
        raise ValueError(f"session id {session!r}: 1-64 characters A-Za-z0-9_.-")
    u = urllib.parse.urlsplit(base)
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(u.scheme)
    if not scheme:
        raise ValueError(f"{base}: not a ws://, wss://, http:// or https:// address")
    q = {}
    if output:
        q["output"] = output
    if token:
        q["access_token"] = token
    return urllib.parse.urlunsplit((scheme, u.netloc, f"/v{PROTOCOL_VERSION}/sessions/{session}",
                                    urllib.parse.urlencode(q), ""))


class VisemedError(Exception):
    """An error message of the daemon (code, fatal)."""

    def __init__(self, msg):
        super().__init__(f"{msg.get('code')}: {msg.get('message')}")
        self.code = msg.get("code")
        self.fatal = bool(msg.get("fatal"))


class VisemedClient:
    def __init__(self, base, session="default", token=None, output=None, reconnect=False,
                 min_delay_s=0.25, max_delay_s=5.0):
        self.url = session_url(base, session, token, output)
        self.reconnect = reconnect
        self.min_delay_s, self.max_delay_s = min_delay_s, max_delay_s
        self.ws = None
        self.ready = None
        self.names = []
        self.gaps = 0
        self._last_seq = -1
        self._pending = []       # futures of start() waiting for ready
        self._ended = asyncio.Queue()
        self._closing = False
        self._permanent = None
        self._task = None
        self.on_open = self.on_ready = self.on_frame = self.on_ended = None
        self.on_error = self.on_audio = self.on_close = None

    async def __aenter__(self):
        await self.connect()
        return self

    async def __aexit__(self, *exc):
        await self.close()

    async def connect(self):
        """Opens the connection (raises if it cannot)."""
        self._closing = False
        self.ws = await websockets.connect(self.url, max_size=None)
        self._call(self.on_open, False)
        self._task = asyncio.ensure_future(self._run())
        return self

    async def _run(self):
        attempt = 0
        while True:
            try:
                async for raw in self.ws:
                    self._receive(raw)
            except websockets.ConnectionClosed:
                pass
            for f in self._pending:
                if not f.done():
                    f.set_exception(ConnectionError("connection closed"))
            self._pending.clear()
            again = self.reconnect and not self._closing and not self._permanent
            self._call(self.on_close, self.ws.close_code, again)
            if not again:
                return
            while not self._closing:
                attempt += 1
                delay = min(self.max_delay_s, self.min_delay_s * 2 ** (attempt - 1))
                await asyncio.sleep(delay * random.uniform(0.75, 1.25))
                try:
                    self.ws = await websockets.connect(self.url, max_size=None)
                    attempt = 0
                    self._call(self.on_open, True)
                    break
                except (OSError, websockets.InvalidHandshake):
                    continue
            if self._closing:
                return

    @staticmethod
    def _call(fn, *args):
        if fn:
            fn(*args)

    def _receive(self, raw):
        if isinstance(raw, bytes):
            self._call(self.on_audio, raw)
            return
        try:
            msg = json.loads(raw)
        except ValueError:
            return
        t = msg.get("type")
        if t == "ready":
            self.ready, self.names, self._last_seq = msg, msg.get("names", []), -1
            for f in self._pending:
                if not f.done():
                    f.set_result(msg)
            self._pending.clear()
            self._call(self.on_ready, msg)
        elif t == "frame":
            if self._last_seq >= 0 and msg["seq"] > self._last_seq + 1:
                self.gaps += msg["seq"] - self._last_seq - 1
            self._last_seq = msg["seq"]
            self._call(self.on_frame, msg)
        elif t == "ended":
            self._ended.put_nowait(msg)
            self._call(self.on_ended, msg)
        elif t == "error":
            if msg.get("fatal") and msg.get("code") in _PERMANENT:
                self._permanent = msg["code"]
            if self._pending and msg.get("code") in ("unsupported", "bad_field", "limit",
                                                     "not_producer"):
                for f in self._pending:
                    if not f.done():
                        f.set_exception(VisemedError(msg))
                self._pending.clear()
            self._call(self.on_error, msg)

    async def send(self, obj):
        await self.ws.send(json.dumps(obj))

    async def start(self, sample_rate=16000, encoding="s16le", **fields):
        """Starts an utterance; returns the ready that answers it (raises
        VisemedError on the error that refuses it)."""
        fut = asyncio.get_running_loop().create_future()
        self._pending.append(fut)
        await self.send({"type": "start", "sample_rate": sample_rate, "encoding": encoding,
                         **fields})
        return await fut

    async def send_audio(self, pcm):
        """PCM bytes in the encoding of start."""
        await self.ws.send(bytes(pcm))

    async def send_phonemes(self, items, alphabet="sampa"):
        await self.send({"type": "phonemes", "alphabet": alphabet, "items": list(items)})

    async def emotion(self, emotion, at=None):
        msg = {"type": "emotion", "emotion": emotion}
        if at is not None:
            msg["at"] = at
        await self.send(msg)

    async def set_output(self, output):
        await self.send({"type": "output", "output": output})

    async def speak(self, text, **fields):
        """The daemon speaks (where it has the speak message)."""
        await self.send({"type": "speak", "text": text, **fields})

    async def end(self):
        await self.send({"type": "end"})

    async def wait_ended(self, timeout=None):
        """The next ended message."""
        return await asyncio.wait_for(self._ended.get(), timeout)

    async def close(self):
        self._closing = True
        if self.ws:
            await self.ws.close()
        if self._task:
            try:
                await asyncio.wait_for(self._task, 5)
            except (asyncio.TimeoutError, asyncio.CancelledError):
                self._task.cancel()


def read_wav(path):
    """(sample_rate, s16le mono bytes) of a 16-bit WAV file (the first channel)."""
    with wave.open(path) as w:
        if w.getsampwidth() != 2:
            raise ValueError(f"{path}: {8 * w.getsampwidth()}-bit samples; 16-bit wanted")
        rate, ch, data = w.getframerate(), w.getnchannels(), w.readframes(w.getnframes())
    if ch > 1:
        data = b"".join(data[i:i + 2] for i in range(0, len(data), 2 * ch))
    return rate, data


async def stream_wav(client, path, phonemes=None, alphabet="sampa", realtime=True, chunk_s=0.02,
                     **start_fields):
    """Streams a WAV file into an utterance: with `phonemes` (items) sent
    first, else recognised by the daemon; in real time or as fast as the
    socket takes it.  Returns the ended message."""
    rate, pcm = read_wav(path)
    if phonemes is None:
        start_fields.setdefault("phonemes", "recognize")
    await client.start(sample_rate=rate, encoding="s16le", **start_fields)
    if phonemes is not None:
        await client.send_phonemes(phonemes, alphabet)
    step = max(2, int(rate * chunk_s) * 2)
    t0 = asyncio.get_running_loop().time()
    for i in range(0, len(pcm), step):
        await client.send_audio(pcm[i:i + step])
        if realtime:
            due = t0 + (i + step) / 2 / rate
            await asyncio.sleep(max(0.0, due - asyncio.get_running_loop().time()))
    await client.end()
    return await client.wait_ended()
