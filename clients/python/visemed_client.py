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
import struct
import urllib.parse
import wave

import websockets

PROTOCOL_VERSION = 1
_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
_PERMANENT = {"forbidden", "bad_path"}


def _check_id(session):
    if not isinstance(session, str) or not _ID.fullmatch(session):
        raise ValueError(f"session id {session!r}: 1-64 characters A-Za-z0-9_.-")


def _ws_url(base, path, q):
    u = urllib.parse.urlsplit(base)
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(u.scheme)
    if not scheme:
        raise ValueError(f"{base}: not a ws://, wss://, http:// or https:// address")
    return urllib.parse.urlunsplit((scheme, u.netloc, path, urllib.parse.urlencode(q), ""))


def session_url(base, session, token=None, output=None):
    """The WebSocket URL of a session; base is ws://, wss://, http:// or https://."""
    _check_id(session)
    q = {}
    if output:
        q["output"] = output
    if token:
        q["access_token"] = token
    return _ws_url(base, f"/v{PROTOCOL_VERSION}/sessions/{session}", q)


def mux_url(base, token=None, binary=False):
    """The WebSocket URL of /v1/mux (many sessions on one connection)."""
    q = {}
    if binary:
        q["frames"] = "binary"
    if token:
        q["access_token"] = token
    return _ws_url(base, f"/v{PROTOCOL_VERSION}/mux", q)


class VisemedError(Exception):
    """An error message of the daemon (code, fatal)."""

    def __init__(self, msg):
        super().__init__(f"{msg.get('code')}: {msg.get('message')}")
        self.code = msg.get("code")
        self.fatal = bool(msg.get("fatal"))


class _Connection:
    """A WebSocket that reconnects (with back-off) until closed: what
    VisemedClient and VisemedMux share.  Subclasses set url and implement
    _receive(raw); _lost(again) runs as a connection drops, _given_up() when
    it is closed while reconnecting, and _reopened() (a coroutine) before
    on_open(True)."""

    def __init__(self, url, reconnect, min_delay_s, max_delay_s):
        self.url = url
        self.reconnect = reconnect
        self.min_delay_s, self.max_delay_s = min_delay_s, max_delay_s
        self.ws = None
        self._closing = False
        self._permanent = None
        self._task = None
        self.on_open = self.on_close = None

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
            again = self.reconnect and not self._closing and not self._permanent
            self._lost(again)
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
                    break
                except (OSError, websockets.InvalidHandshake):
                    continue
            if self._closing:
                self._given_up()
                return
            await self._reopened()
            self._call(self.on_open, True)

    def _lost(self, again):
        pass

    def _given_up(self):
        pass

    async def _reopened(self):
        pass

    @staticmethod
    def _call(fn, *args):
        if fn:
            fn(*args)

    async def close(self):
        self._closing = True
        if self.ws:
            await self.ws.close()
        if self._task:
            try:
                await asyncio.wait_for(self._task, 5)
            except (asyncio.TimeoutError, asyncio.CancelledError):
                self._task.cancel()


class _Producer:
    """The messages of a session's producer, for VisemedClient and
    MuxSession (each has send() and the queue _ended)."""

    async def send_phonemes(self, items, alphabet="sampa"):
        await self.send({"type": "phonemes", "alphabet": alphabet, "items": list(items)})

    async def emotion(self, emotion, at=None):
        msg = {"type": "emotion", "emotion": emotion}
        if at is not None:
            msg["at"] = at
        await self.send(msg)

    async def speak(self, text, **fields):
        """The daemon speaks (where it has the speak message); its audio
        comes to on_audio (s16le bytes)."""
        await self.send({"type": "speak", "text": text, **fields})

    async def end(self):
        await self.send({"type": "end"})

    async def wait_ended(self, timeout=None):
        """The next ended message."""
        return await asyncio.wait_for(self._ended.get(), timeout)


class VisemedClient(_Producer, _Connection):
    def __init__(self, base, session="default", token=None, output=None, reconnect=False,
                 min_delay_s=0.25, max_delay_s=5.0):
        super().__init__(session_url(base, session, token, output), reconnect, min_delay_s,
                         max_delay_s)
        self.ready = None
        self.names = []
        self.gaps = 0
        self._last_seq = -1
        self._pending = []       # futures of start() waiting for ready
        self._ended = asyncio.Queue()
        self.on_ready = self.on_frame = self.on_ended = None
        self.on_error = self.on_audio = None

    def _lost(self, again):
        for f in self._pending:
            if not f.done():
                f.set_exception(ConnectionError("connection closed"))
        self._pending.clear()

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

    async def set_output(self, output):
        await self.send({"type": "output", "output": output})



# ---------------------------------------------------------------------------
# Many sessions on one connection (/v1/mux)

_WIDTH = {"s16le": 2, "f32le": 4, "mulaw": 1, "alaw": 1}
_JOIN_REFUSED = {"bad_field", "forbidden", "too_many_sessions", "too_many_clients", "limit",
                 "draining", "too_many_connections", "shutdown"}


def decode_binary_frames(data):
    """The records of a binary frames message (docs/PROTOCOL.md, "Binary
    frames"): a list of (sid, seq, f0_hz, intensity_db, [q, ...]); raises
    ValueError on a message that is not one."""
    if len(data) < 4 or data[0] != 0x46 or data[1] != 1:
        raise ValueError(f"not a binary frames message (version 1): {bytes(data[:4]).hex()}")
    (count,) = struct.unpack_from("<H", data, 2)
    out, at = [], 4
    for _ in range(count):
        if at + 18 > len(data):
            raise ValueError(f"binary frames: record at byte {at} cut short")
        sid, seq, f0, db, n = struct.unpack_from("<IIffH", data, at)
        at += 18
        if at + 2 * n > len(data):
            raise ValueError(f"binary frames: {n} weights at byte {at} cut short")
        out.append((sid, seq, f0, db, struct.unpack_from(f"<{n}H", data, at)))
        at += 2 * n
    return out


class MuxSession(_Producer):
    """One session of a VisemedMux connection (VisemedMux.join makes it):
    the calls of VisemedClient for its producer, and its own callbacks
    (on_joined, on_ready, on_frame, on_ended, on_error, on_left, on_audio:
    the speech audio of `speak`, s16le bytes), called
    from the connection's reading task.  Frames have the shape of JSON
    frames whichever way they came (binary ones also: seq, t = seq / fps,
    w from the ready's weight_offset and weight_scale, f0_hz, intensity_db).

    send_audio paces itself: it returns once the audio is sent, and sends
    no more of it than `audio_window_s` of media time ahead of the last
    frame received for this session (the daemon refuses what goes more than
    10 s ahead: too_early), so audio faster than real time may be given to
    it at once."""

    def __init__(self, mux, session, output=None):
        self.mux = mux
        self.session = session
        self.output = output
        self.audio_window_s = mux.audio_window_s  # None: send_audio does not pace itself
        self.sid = None
        self.joined = None       # the joined message
        self.ready = None
        self.names = []
        self.fps = 60
        self.gaps = 0
        self.left = False
        self.left_by = None      # what made it leave: left, a fatal error; None: closed
        self._last_seq = -1
        self._pending = []       # futures of start() waiting for ready
        self._ended = asyncio.Queue()
        self._join_fut = None
        self._leave_fut = None
        self._open = asyncio.Event()  # joined on the current connection
        self._ev = asyncio.Event()    # kicked on every frame, ready, ended, close
        self._epoch = 0               # connections seen: a send waits only on its own
        # the utterance's audio, for pacing
        self._running = False
        self._rate = None
        self._frames = True
        self._realtime = True
        self._lookahead_s = 0.12
        self._width = 2
        self._sent = 0           # samples sent in this utterance
        self._t_last = None      # t of the newest frame received in it
        self._t0 = None          # when its first audio went (loop time)
        self.on_joined = self.on_ready = self.on_frame = self.on_ended = None
        self.on_error = self.on_left = self.on_audio = None

    def __repr__(self):
        return f"<MuxSession {self.session} sid {self.sid}{' left' if self.left else ''}>"

    def _kick(self):
        ev, self._ev = self._ev, asyncio.Event()
        ev.set()

    # -- from the connection --

    def _on_joined(self, msg):
        self.joined, self.sid = msg, msg.get("sid")
        self._open.set()
        self._kick()
        if self._join_fut and not self._join_fut.done():
            self._join_fut.set_result(self)
        self.mux._call(self.on_joined, msg)

    def _on_ready(self, msg):
        self.ready, self.names, self._last_seq = msg, msg.get("names", []), -1
        self.fps = msg.get("fps") or 60
        if msg.get("sid") is not None:
            self.sid = msg["sid"]
        self._running, self._t_last = True, None
        if msg.get("sample_rate"):
            self._rate = msg["sample_rate"]
        self._lookahead_s = (msg.get("lookahead_ms") or 0) / 1000.0
        self._realtime = msg.get("pacing", "realtime") == "realtime"
        for f in self._pending:
            if not f.done():
                f.set_result(msg)
        self._pending.clear()
        self._kick()
        self.mux._call(self.on_ready, msg)

    def _on_frame(self, msg):
        seq = msg["seq"]
        if self._last_seq >= 0 and seq > self._last_seq + 1:
            self.gaps += seq - self._last_seq - 1
        self._last_seq = seq
        self._t_last = msg["t"]
        self._kick()
        self.mux._call(self.on_frame, msg)

    def _on_binary(self, seq, f0, db, q):
        r = self.ready or {}
        off, scale = r.get("weight_offset", -1.0), r.get("weight_scale", 2.0 / 65535.0)
        self._on_frame({"type": "frame", "session": self.session, "seq": seq,
                        "t": seq / self.fps, "w": [off + x * scale for x in q],
                        "f0_hz": f0, "intensity_db": db})

    def _on_ended(self, msg):
        self._running = False
        self._kick()
        self._ended.put_nowait(msg)
        self.mux._call(self.on_ended, msg)

    def _on_error(self, msg):
        if self._join_fut and not self._join_fut.done():
            if msg.get("code") in _JOIN_REFUSED:
                self._join_fut.set_exception(VisemedError(msg))
                self._gone(None, call=False)
                self.mux._call(self.on_error, msg)
                return
        if self._pending and msg.get("code") in ("unsupported", "bad_field", "limit",
                                                 "not_producer", "draining"):
            for f in self._pending:
                if not f.done():
                    f.set_exception(VisemedError(msg))
            self._pending.clear()
        self.mux._call(self.on_error, msg)
        if msg.get("fatal"):
            self._gone(msg)  # a fatal error of a session makes it leave

    def _closed(self):
        """The connection dropped (it may come back: then joined again)."""
        self._open.clear()
        self._epoch += 1
        self._running = False
        for f in self._pending:
            if not f.done():
                f.set_exception(ConnectionError("connection closed"))
        self._pending.clear()
        self._kick()

    def _gone(self, msg, call=True):
        """No longer on the connection: left, a fatal error, or closed for good."""
        if self.left:
            return
        self.left = True
        self.left_by = msg
        self._closed()
        self.mux._forget(self)
        for f in (self._join_fut, self._leave_fut):
            if f and not f.done():
                if msg is not None and msg.get("type") == "left":
                    f.set_result(msg)
                else:
                    f.set_exception(VisemedError(msg) if msg and msg.get("type") == "error"
                                    else ConnectionError("connection closed"))
        if call:
            self.mux._call(self.on_left, msg)

    # -- producer and consumer calls --

    def _check(self):
        if self.left:
            raise ConnectionError(f"session {self.session} is no longer on this connection")

    async def send(self, obj):
        """A text message of this session (its "session" is added)."""
        self._check()
        await self.mux.send(dict(obj, session=self.session))

    async def start(self, sample_rate=16000, encoding="s16le", **fields):
        """Starts an utterance; returns the ready that answers it (raises
        VisemedError on the error that refuses it)."""
        self._check()
        fut = asyncio.get_running_loop().create_future()
        self._pending.append(fut)
        self._running, self._t_last, self._t0, self._sent = False, None, None, 0
        self._rate, self._width = sample_rate, _WIDTH.get(encoding, 2)
        self._frames = fields.get("frames", True) is not False
        await self.send({"type": "start", "sample_rate": sample_rate, "encoding": encoding,
                         **fields})
        return await fut

    def _room(self, now):
        """Bytes of audio that may go now, or None when nothing paces it."""
        window = self.audio_window_s
        if window is None or not self._running or not self._rate:
            return None
        if self._frames:
            horizon = self._t_last if self._t_last is not None else 0.0
        elif self._realtime:
            # no frames to go by: the daemon's clock, from the first audio
            horizon = 0.0 if self._t0 is None else max(0.0, now - self._t0 - self._lookahead_s)
        else:
            return None
        return max(0, int((horizon + window) * self._rate) - self._sent) * self._width

    async def send_audio(self, pcm):
        """PCM bytes in the encoding of start, prefixed with this session's
        sid; waits while they would go more than audio_window_s ahead of
        the frames (raises ConnectionError if the connection drops)."""
        self._check()
        data = memoryview(bytes(pcm))
        loop = asyncio.get_running_loop()
        if not self._open.is_set():
            await self._wait_open()
        epoch = self._epoch
        while len(data):
            if self._epoch != epoch or self.left:
                raise ConnectionError(f"session {self.session}: the connection closed while "
                                      f"its audio was being sent")
            room = self._room(loop.time())
            if room is None:
                piece = len(data)
            else:
                most = self._rate * self._width  # pieces of 0.1 to 1 s
                least = min(len(data), max(1, self._rate // 10) * self._width)
                if room < least:
                    ev = self._ev
                    try:
                        await asyncio.wait_for(ev.wait(), None if self._frames else 0.05)
                    except asyncio.TimeoutError:
                        pass
                    continue
                piece = min(len(data), room, most)
            await self.mux.ws.send(struct.pack("<I", self.sid) + data[:piece])
            if self._t0 is None:
                self._t0 = loop.time()
            self._sent += piece // self._width
            data = data[piece:]

    async def _wait_open(self):
        """Until joined again (the connection came back) or gone."""
        while not self._open.is_set():
            ev = self._ev
            self._check()
            await ev.wait()

    async def set_output(self, output):
        """This session's output set on this connection (None: the
        session's); a reconnection joins with it."""
        self.output = output
        await self.send({"type": "output", "output": output})

    async def leave(self, timeout=10):
        """Leaves the session; returns the left message."""
        if self.left:
            return None
        self._leave_fut = asyncio.get_running_loop().create_future()
        await self.mux.send({"type": "leave", "session": self.session})
        return await asyncio.wait_for(self._leave_fut, timeout)


class VisemedMux(_Connection):
    """One /v1/mux connection carrying many sessions:

        async with VisemedMux("ws://127.0.0.1:7681", binary=True) as mux:
            npc = await mux.join("npc-7", output="arkit")
            npc.on_frame = lambda f: animate("npc-7", f)
            await npc.start(sample_rate=22050, pacing="realtime")
            await npc.send_phonemes(items, "espeak")
            await npc.send_audio(pcm)        # paced: at most 9 s ahead of the frames
            await npc.end()
            await npc.wait_ended()

    Connection-level callbacks: on_open(reconnected), on_error (errors that
    name no session of this connection), on_close(code, will_reconnect).
    `reconnect=True` reopens a dropped connection with back-off and joins
    its sessions again (a producer then starts again itself, on_open tells
    it when)."""

    def __init__(self, base, token=None, binary=False, reconnect=False, min_delay_s=0.25,
                 max_delay_s=5.0, audio_window_s=9.0):
        super().__init__(mux_url(base, token, binary), reconnect, min_delay_s, max_delay_s)
        self.binary = binary
        self.audio_window_s = audio_window_s
        self.sessions = {}       # id -> MuxSession, joined or joining
        self._by_sid = {}
        self.on_error = None

    def _lost(self, again):
        for s in list(self.sessions.values()):
            if again and not (s._leave_fut and not s._leave_fut.done()):
                s._closed()
            else:
                s._gone(None)  # closed for good, or it was leaving
        self._by_sid.clear()

    def _given_up(self):
        for s in list(self.sessions.values()):
            s._gone(None)

    async def _reopened(self):
        for s in list(self.sessions.values()):
            await self._send_join(s)

    def _forget(self, s):
        if self.sessions.get(s.session) is s:
            del self.sessions[s.session]
        if self._by_sid.get(s.sid) is s:
            del self._by_sid[s.sid]

    def _receive(self, raw):
        if isinstance(raw, bytes) and raw[:2] != b"F\x01":
            # speech audio of a session (speak): its sid, then s16le PCM
            if len(raw) >= 4:
                s = self._by_sid.get(struct.unpack_from("<I", raw)[0])
                if s:
                    self._call(s.on_audio, raw[4:])
            return
        if isinstance(raw, bytes):
            try:
                records = decode_binary_frames(raw)
            except ValueError as e:
                self._call(self.on_error, {"type": "error", "code": "bad_frames",
                                           "message": str(e), "fatal": False})
                return
            for sid, seq, f0, db, q in records:
                s = self._by_sid.get(sid)
                if s:
                    s._on_binary(seq, f0, db, q)
            return
        try:
            msg = json.loads(raw)
        except ValueError:
            return
        t = msg.get("type")
        if t == "frames":
            for f in msg.get("frames", ()):
                s = self.sessions.get(f.get("session"))
                if s:
                    s._on_frame(f)
            return
        s = self.sessions.get(msg.get("session"))
        if s is None:
            if t == "error":
                if msg.get("fatal") and msg.get("code") in _PERMANENT and not msg.get("session"):
                    self._permanent = msg["code"]
                self._call(self.on_error, msg)
            return
        if t == "joined":
            if s.sid is not None and self._by_sid.get(s.sid) is s:
                del self._by_sid[s.sid]
            s._on_joined(msg)
            self._by_sid[s.sid] = s
        elif t == "left":
            s._gone(msg)
        elif t == "ready":
            s._on_ready(msg)
            self._by_sid[s.sid] = s
        elif t == "frame":
            s._on_frame(msg)
        elif t == "ended":
            s._on_ended(msg)
        elif t == "error":
            s._on_error(msg)

    async def send(self, obj):
        await self.ws.send(json.dumps(obj))

    async def _send_join(self, s):
        msg = {"type": "join", "session": s.session}
        if s.output:
            msg["output"] = s.output
        await self.send(msg)

    async def join(self, session, output=None, **callbacks):
        """Joins a session on this connection; returns its MuxSession once
        the daemon said joined (raises VisemedError on the error that
        refuses it, ValueError for a bad id or one already joined).
        Callbacks (on_ready=..., on_frame=...) given here are set before
        the join goes: a session already speaking sends its ready and
        frames right behind joined."""
        _check_id(session)
        if session in self.sessions:
            raise ValueError(f"session {session} is already on this connection")
        s = MuxSession(self, session, output)
        for name, fn in callbacks.items():
            if not name.startswith("on_") or not hasattr(s, name):
                raise TypeError(f"join: no callback {name}")
            setattr(s, name, fn)
        s._join_fut = asyncio.get_running_loop().create_future()
        self.sessions[session] = s
        try:
            await self._send_join(s)
        except BaseException:
            self._forget(s)
            raise
        await s._join_fut
        if s.left and s.left_by and s.left_by.get("type") == "error":
            raise VisemedError(s.left_by)  # joined, then refused (too_many_clients)
        return s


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
