"""A /v1/mux client for the tests (docs/PROTOCOL.md "Many sessions on one
connection"): every message it receives, by session; binary frames and
speech audio decoded."""
import asyncio
import json
import struct

import websockets

from serve_util import bearer, start_msg

W_SCALE = 2.0 / 65535.0


class Mux:
    """A /v1/mux connection recording every message: text by session,
    binary frames decoded (?frames=binary), other binary messages as speech
    audio by sid; `order` keeps each session's messages in arrival order,
    audio as {"type": "audio", "bytes": n}."""

    def __init__(self, ws, binary=False):
        self.ws = ws
        self.binary_frames = binary
        self.msgs = []  # (session or None, message)
        self.binary = []  # decoded binary frames (?frames=binary)
        self.speech = {}  # sid -> the speech audio of speak, bytes
        self.sid = {}
        self.task = asyncio.ensure_future(self._read())

    @classmethod
    async def open(cls, d, query="", token=None, **kw):
        ws = await websockets.connect(d.url(None, "/v1/mux" + query), max_size=None,
                                      compression=None, ping_interval=None, open_timeout=10,
                                      close_timeout=3,
                                      extra_headers=bearer(token) if token else None, **kw)
        return cls(ws, "frames=binary" in query)

    async def _read(self):
        try:
            async for m in self.ws:
                self.take(m)
        except websockets.ConnectionClosed:
            pass

    def take(self, m):
        if isinstance(m, bytes):
            if self.binary_frames and m[:2] == b"F\x01":
                self.binary.extend(decode_binary(m))
                return
            (sid,) = struct.unpack_from("<I", m)
            self.speech[sid] = self.speech.get(sid, b"") + m[4:]
            sess = next((s for s, v in self.sid.items() if v == sid), None)
            self.msgs.append((sess, {"type": "audio", "sid": sid, "bytes": len(m) - 4}))
            return
        o = json.loads(m)
        if o["type"] == "frames":
            for f in o["frames"]:
                self.msgs.append((f.get("session"), f))
        else:
            self.msgs.append((o.get("session"), o))

    async def send(self, o):
        await self.ws.send(json.dumps(o) if isinstance(o, dict) else o)

    async def audio(self, session, pcm, chunk=3200):
        for i in range(0, len(pcm), chunk):
            await self.ws.send(struct.pack("<I", self.sid[session]) + pcm[i:i + chunk])

    def of(self, session, type_):
        return [m for s, m in self.msgs if s == session and m["type"] == type_]

    def errors(self, session=None):
        return [m for s, m in self.msgs if s == session and m["type"] == "error"]

    async def wait(self, pred, timeout=30, what="a message"):
        t = 0.0
        while not pred():
            assert t < timeout, f"timed out waiting for {what}: {self.msgs[-5:]}"
            await asyncio.sleep(0.02)
            t += 0.02

    async def join(self, session, **extra):
        n = len(self.of(session, "joined")) + len(self.of(session, "error"))
        await self.send(dict({"type": "join", "session": session}, **extra))
        await self.wait(lambda: len(self.of(session, "joined")) + len(self.of(session, "error"))
                        > n, what=f"joined {session}")
        j = self.of(session, "joined")
        assert len(j) + len(self.of(session, "error")) > n and j, self.of(session, "error")
        self.sid[session] = j[-1]["sid"]
        return j[-1]["sid"]

    async def close(self):
        await self.ws.close()
        await self.task


def decode_binary(m):
    """The binary frames message: 'F', version 1, u16 count, then records
    (u32 sid, u32 seq, f32 f0_hz, f32 intensity_db, u16 n, n x u16)."""
    assert m[0:1] == b"F" and m[1] == 1, m[:4]
    (count,) = struct.unpack_from("<H", m, 2)
    out, at = [], 4
    for _ in range(count):
        sid, seq, f0, db, n = struct.unpack_from("<IIffH", m, at)
        at += 18
        w = struct.unpack_from(f"<{n}H", m, at)
        at += 2 * n
        out.append({"sid": sid, "seq": seq, "f0_hz": f0, "intensity_db": db,
                    "w": [-1.0 + q * W_SCALE for q in w]})
    assert at == len(m), (at, len(m))
    return out


async def produce(mx, session, sp, pacing, **extra):
    """start, phonemes (espeak), all the audio, end of joined session on mx."""
    await mx.send(dict(start_msg(sp.rate, pacing), session=session, **extra))
    await mx.wait(lambda: mx.of(session, "ready") or mx.of(session, "error"), what="ready")
    assert mx.of(session, "ready"), mx.of(session, "error")
    await mx.send({"type": "phonemes", "session": session, "alphabet": "espeak",
                   "items": sp.items})
    await mx.audio(session, sp.pcm)
    await mx.send({"type": "end", "session": session})
