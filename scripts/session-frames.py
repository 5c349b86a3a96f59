"""Prints every message of one asap session of a fresh `visemed serve`:
audio (s16le, from a mono 16-bit WAV) and espeak-alphabet phonemes from a JSON
lines file sent as a producer would, in 20 ms messages.  For
scripts/compare-builds: the bytes of the frames must not change.

    /usr/bin/python3 scripts/session-frames.py VISEMED SPEECH.wav PHONEMES.jsonl
"""
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
import wave

import websockets


async def session(port, wav, phonemes):
    with wave.open(wav) as w:
        rate, pcm = w.getframerate(), w.readframes(w.getnframes())
    items = [json.loads(line) for line in open(phonemes) if line.strip()]
    out = []
    async with websockets.connect(f"ws://127.0.0.1:{port}/v1/sessions/cmp") as ws:
        await ws.send(json.dumps({"type": "start", "sample_rate": rate, "encoding": "s16le",
                                  "pacing": "asap"}))
        await ws.send(json.dumps({"type": "phonemes", "alphabet": "espeak", "items": items}))
        step = rate // 50 * 2
        for i in range(0, len(pcm), step):
            await ws.send(pcm[i:i + step])
        await ws.send(json.dumps({"type": "end"}))
        async for msg in ws:
            out.append(msg)
            if json.loads(msg).get("type") == "ended":
                break
    return out


def main():
    visemed, wav, phonemes = sys.argv[1:4]
    with tempfile.TemporaryDirectory() as d:
        port_file = os.path.join(d, "port")
        proc = subprocess.Popen([visemed, "serve", "--port", "0", "--port-file", port_file],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            for _ in range(100):
                if os.path.exists(port_file) and open(port_file).read().strip():
                    break
                time.sleep(0.05)
            port = int(open(port_file).read())
            for msg in asyncio.run(session(port, wav, phonemes)):
                print(msg)
        finally:
            proc.terminate()
            proc.wait(10)


main()
