"""clients/python: the visemed-client example streams visemed say's WAV
with its phonemes into the real daemon and prints frames equal to
`visemed render`, in order (realtime pacing with the audio sent at once,
and asap pacing); a bad session id is refused before connecting.  (Audio
sent in real time reaches the analysis later than render's, so its frames
may differ: docs/PROTOCOL.md, frame.)"""
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import Daemon, note  # noqa: E402
from test_serve import assert_same_frames, speech  # noqa: E402

CLIENT = os.path.join(os.path.dirname(__file__), "..", "clients", "python", "visemed-client")


def client(d, sp, *args):
    r = subprocess.run(["/usr/bin/python3", CLIENT, sp.wav, "--url", f"ws://127.0.0.1:{d.port}",
                        "--phonemes", sp.jsonl, "--alphabet", "espeak", *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return [json.loads(x) for x in r.stdout.splitlines()]


def test_example_prints_render_frames():
    sp = speech("bob")
    want = sp.render()
    with Daemon() as d:
        for pacing in (["--burst"], ["--asap"]):
            msgs = client(d, sp, "--session", "py" + pacing[0][1:], *pacing)
            assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "ended", (msgs[0], msgs[-1])
            frames = [m for m in msgs if m["type"] == "frame"]
            seqs = [f["seq"] for f in frames]
            assert seqs == sorted(set(seqs)), "seq not rising"
            missing = len(want) - len(frames)
            assert missing <= d.skipped(), (missing, d.skipped())
            assert_same_frames(frames, want, "visemed-client " + pacing[0])
            note(f"{pacing[0]}: {len(frames)} of {len(want)} frames equal to render")


def test_bad_session_id():
    sp = speech("bob")
    r = subprocess.run(["/usr/bin/python3", CLIENT, sp.wav, "--session", "no/slash"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and "session id" in r.stderr, (r.returncode, r.stderr)


if __name__ == "__main__":
    tap.run([test_example_prints_render_frames, test_bad_session_id])
