"""visemed capture through the real PortAudio path, headless.

A machine without a sound card has no PortAudio input at all, so the test
builds one (docs/OPERATIONS.md, "Capture without a sound card"):

  - `jackd -d dummy` at 16 kHz, under a server name of its own, without
    realtime scheduling: a sound card that keeps real time and hears silence;
  - a private ALSA configuration (ALSA_CONFIG_PATH) whose default PCM is a
    `type file` PCM on a `type jack` slave: the slave paces the capture, the
    samples come from `infile`, raw 16-bit 16 kHz mono speech that
    `visemed say` spoke and sox converted.

The daemon then records real speech at real speed from the ALSA default
device, exactly as from a microphone.  A second environment (an ALSA
configuration with no usable default, no JACK server) is a machine without
any input.  If jackd cannot run here, the tests that need it are reported
as skipped with jackd's own words, never as passed.
"""
import asyncio
import atexit
import ctypes
import glob
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402  (Debian: python3-websockets, /usr/bin/python3)

VISEMED = os.environ["VISEMED"]
TMP = tempfile.mkdtemp(prefix="visemed-capture-")
RATE = 16000
FPS = 60
LEAD_S = 1.0  # silence at the start of the input
GAP_S = 0.6  # silence after each repetition of the speech
REPEATS = 16
TEXT = "Hello world, this is visemed, speaking through a dummy sound card."
# JACK servers register in a table of 8 (/dev/shm/jack-shm-registry) that
# frees the entry of a dead server only for a server of the same name: so
# the names come from a small set, and a run takes the first one free.
JACK_NAMES = [f"visemed-test-{i}" for i in range(1, 5)]
BOGUS_DEVICE = "nonexistent-device"

_libc = ctypes.CDLL(None, use_errno=True)
_procs = []


def _die_with_parent():
    # PR_SET_PDEATHSIG: a child outlives no test run, however that ends.
    _libc.prctl(1, signal.SIGTERM)


def spawn(args, env, log):
    p = subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                         preexec_fn=_die_with_parent)
    _procs.append(p)
    return p


def stop(p, timeout=10.0):
    """SIGTERM, then the exit status (SIGKILL and an error after timeout)."""
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            raise AssertionError(f"{p.args[0]} did not stop within {timeout} s of SIGTERM")
    return p.returncode


@atexit.register
def _cleanup():
    for p in _procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
    shutil.rmtree(TMP, ignore_errors=True)
    # The semaphores a JACK server leaves of clients that died before it.
    for f in glob.glob(f"/dev/shm/jack_sem.*_{_jack['name']}_*") if _jack["name"] else []:
        try:
            os.unlink(f)
        except OSError:
            pass


signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))


# ---- the two environments ----

def base_env():
    env = dict(os.environ)
    for k in list(env):
        if k.startswith(("JACK_", "ALSA_", "PULSE_")):
            del env[k]
    env["JACK_NO_START_SERVER"] = "1"  # libjack must never start a server itself
    env["JACK_NO_AUDIO_RESERVATION"] = "1"  # no D-Bus device reservation
    return env


def write_no_device_env():
    """No usable ALSA default, no card definitions, no JACK server."""
    conf = os.path.join(TMP, "asound-none.conf")
    with open(conf, "w") as f:
        # Not empty: PortAudio 19.6 aborts (pa_linux_alsa.c:1454,
        # `devIdx < numDeviceNames') when the configuration has no PCM at all.
        f.write("pcm.!default { type hw card 99 }\n")
    env = base_env()
    env["ALSA_CONFIG_PATH"] = conf
    env["JACK_DEFAULT_SERVER"] = f"visemed-test-absent-{os.getpid()}"
    return env


def write_capture_env(raw, jack_name):
    conf = os.path.join(TMP, "asound-capture.conf")
    with open(conf, "w") as f:
        f.write(f"""\
# The capture device of the headless tests (docs/OPERATIONS.md).
# The JACK dummy driver paces the stream; the samples come from infile.
pcm.vmjack {{
  type jack
  capture_ports {{ 0 system:capture_1 }}
  playback_ports {{ 0 system:playback_1 }}
}}
pcm.vmfile {{
  type file
  slave.pcm {{ type plug slave.pcm "vmjack" }}
  file "/dev/null"
  infile "{raw}"
  format "raw"
}}
pcm.!default {{
  type plug
  slave {{ pcm "vmfile" format S16_LE rate {RATE} channels 1 }}
}}
""")
    env = base_env()
    env["ALSA_CONFIG_PATH"] = conf
    env["JACK_DEFAULT_SERVER"] = jack_name
    return env


# ---- the JACK server ----

JACKD = shutil.which("jackd")
JACK_LSP = shutil.which("jack_lsp")
JACKD_ATTEMPTS = [
    ["-r"],  # no realtime scheduling: works as root or not, in containers
    ["-R"],
    [],
]
_jack = {"proc": None, "flags": None, "name": None}


def jack_ports(env):
    """The ports of the JACK server env names ("" when none runs)."""
    r = subprocess.run([JACK_LSP], env=env, capture_output=True, text=True, timeout=10)
    return r.stdout if r.returncode == 0 else ""


def start_jackd(env=None):
    """Starts jackd -d dummy; returns None, or why it cannot run.  The first
    success fixes the name and flags of later starts."""
    if not JACKD or not JACK_LSP:
        return "jackd or jack_lsp not installed (Debian: jackd2)"
    errors, in_use = [], set()
    if _jack["name"]:
        tries = [(_jack["name"], _jack["flags"])]
    else:
        tries = [(n, f) for f in JACKD_ATTEMPTS for n in JACK_NAMES]
    failed_flags = set()
    for name, flags in tries:
        if name in in_use or tuple(flags) in failed_flags:
            continue
        e = dict(env or base_env(), JACK_DEFAULT_SERVER=name)
        if jack_ports(e):  # another run's server: the next name
            in_use.add(name)
            continue
        log_path = os.path.join(TMP, "jackd.log")
        with open(log_path, "w") as log:
            p = spawn([JACKD, "-n", name, *flags, "-d", "dummy", "-r", str(RATE),
                       "-p", "256", "-C", "1", "-P", "1"], e, log)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and p.poll() is None:
            if "system:capture_1" in jack_ports(e) and p.poll() is None:
                _jack.update(proc=p, flags=flags, name=name)
                return None
            time.sleep(0.2)
        if p.poll() is None:
            p.kill()
            p.wait()
        out = open(log_path).read()
        if "already active" in out:  # another run's server: the next name
            in_use.add(name)
            continue
        failed_flags.add(tuple(flags))
        tail = " / ".join(out.strip().splitlines()[-3:])
        errors.append(f"jackd -n {name} {' '.join(flags)}: exit {p.returncode}: {tail}")
    if in_use == set(JACK_NAMES):
        errors.append(f"every server name is in use: {', '.join(JACK_NAMES)}")
    return "; ".join(errors)


def stop_jackd():
    p = _jack["proc"]
    _jack["proc"] = None
    if p:
        stop(p)


# ---- the input: real speech ----

def make_input():
    d = os.path.join(TMP, "say")
    r = subprocess.run([VISEMED, "say", TEXT, "-o", d], capture_output=True, text=True,
                       timeout=60)
    if r.returncode != 0:
        raise RuntimeError(f"visemed say failed: {r.stderr.strip()}")
    one = os.path.join(TMP, "speech.s16")
    r = subprocess.run(["sox", os.path.join(d, "speech.wav"), "-t", "raw", "-r", str(RATE),
                        "-e", "signed", "-b", "16", "-c", "1", "-L", one],
                       capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        raise RuntimeError(f"sox failed: {r.stderr.strip()}")
    speech = open(one, "rb").read()
    lead = bytes(2 * int(LEAD_S * RATE))
    gap = bytes(2 * int(GAP_S * RATE))
    raw = os.path.join(TMP, "input.s16")
    with open(raw, "wb") as f:
        f.write(lead + (speech + gap) * REPEATS)
    with open(os.path.join(d, "phonemes.jsonl")) as f:
        phonemes = [json.loads(line) for line in f if line.strip()]
    dur = len(speech) / 2 / RATE
    return raw, speech, dur, phonemes


RAW, SPEECH, SPEECH_S, PHONEMES = make_input()
PERIOD_S = SPEECH_S + GAP_S
NO_DEVICE_ENV = write_no_device_env()
JACK_PROBLEM = start_jackd()
CAPTURE_ENV = write_capture_env(RAW, _jack["name"] or JACK_NAMES[0])


def rep_start(r):
    """Media time at which repetition r of the speech starts."""
    return LEAD_S + r * PERIOD_S


def in_speech(t, before=0.05, after=0.12):
    """Whether media time t lies in (or just around) a repetition."""
    if t < LEAD_S - before:
        return False
    x = (t - LEAD_S) % PERIOD_S
    return x < SPEECH_S + after or x > PERIOD_S - before


def in_silence(t, margin=0.15):
    """Whether media time t lies well inside a silence of the input."""
    if t < LEAD_S - margin:
        return True
    x = (t - LEAD_S) % PERIOD_S
    return SPEECH_S + margin < x < PERIOD_S - margin


# ---- the daemon ----

class Daemon:
    def __init__(self, env, *args, config=None):
        n = len(_procs)
        self.port_file = os.path.join(TMP, f"port-{n}")
        self.log_path = os.path.join(TMP, f"serve-{n}.log")
        cmd = [VISEMED, "serve", "--port", "0", "--port-file", self.port_file, *args]
        # clients send the phonemes unless a test asks for recognition
        # ("phonemes": None: the key left out, the daemon's default)
        config = dict(config or {})
        config["capture"] = dict({"phonemes": "client"}, **config.get("capture", {}))
        if config["capture"]["phonemes"] is None:
            del config["capture"]["phonemes"]
        path = os.path.join(TMP, f"serve-{n}.json")
        with open(path, "w") as f:
            json.dump(config, f)
        cmd += ["--config", path]
        with open(self.log_path, "w") as log:
            self.proc = spawn(cmd, env, log)
        deadline = time.monotonic() + 10
        self.port = None
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                self.port = int(open(self.port_file).read())
                break
            except (OSError, ValueError):
                time.sleep(0.05)
        assert self.port, f"no port file; exit {self.proc.poll()}; log: {self.log()[-800:]}"

    def log(self):
        return open(self.log_path, errors="replace").read()

    def our_lines(self):
        """The daemon's own lines (not ALSA's or libjack's chatter)."""
        return [x for x in self.log().splitlines() if x.startswith("visemed")]

    def http(self, path):
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.port}{path}", timeout=5) as r:
                return r.status, r.read().decode()
        except urllib.error.HTTPError as e:
            return e.code, e.read().decode()

    def metric(self, name):
        status, body = self.http("/metrics")
        assert status == 200, status
        m = re.search(rf"^{name} (\S+)$", body, re.M)
        assert m, f"{name} not in /metrics"
        return float(m.group(1))

    def wait_metric(self, name, value, timeout):
        deadline = time.monotonic() + timeout
        while True:
            v = self.metric(name)
            if v == value or time.monotonic() > deadline:
                return v
            time.sleep(0.1)

    def stop(self):
        rc = stop(self.proc)
        assert rc == 0, f"exit status {rc} after SIGTERM; log: {self.log()[-800:]}"


async def recv_json(ws, timeout):
    return json.loads(await asyncio.wait_for(ws.recv(), timeout))


async def recv_until(ws, want, timeout):
    """Messages up to and including the first of type want."""
    got = []
    deadline = time.monotonic() + timeout
    while True:
        m = await recv_json(ws, max(0.01, deadline - time.monotonic()))
        got.append(m)
        if m["type"] == want:
            return got


def check_frame_run(frames, what, missed_allowed=0):
    """Frames at 60 Hz with consecutive seq.  A frame the daemon skipped (a
    missed tick: a starved CPU) or dropped (a consumer too slow: latest frame
    wins) is a gap; missed_allowed is how many /metrics counted."""
    seqs = [f["seq"] for f in frames]
    assert all(b > a for a, b in zip(seqs, seqs[1:])), f"{what}: seq not increasing"
    missing = seqs[-1] - seqs[0] + 1 - len(seqs)
    gaps = [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
    # A starved CPU (a loaded CI machine, ASan) may cost a few frames; each
    # must be one the daemon counted, and they stay few.
    assert missing <= missed_allowed and missing <= len(seqs) // 20, \
        f"{what}: seq not consecutive at {gaps[:5]}: {missing} frames missing, " \
        f"{missed_allowed} skipped or dropped in /metrics"
    if gaps:
        print(f"# {what}: {missing} frames skipped or dropped (a loaded machine?): {gaps[:5]}")
    for f in frames:
        assert abs(f["t"] - f["seq"] / FPS) < 1e-5, f"{what}: t {f['t']} for seq {f['seq']}"
        assert len(f["w"]) == 16 and all(0 <= w <= 1 for w in f["w"]), f
    span = frames[-1]["recv"] - frames[0]["recv"]
    rate = (seqs[-1] - seqs[0]) / span
    assert 58 <= rate <= 62, f"{what}: frames {seqs[0]}-{seqs[-1]} in {span:.3f} s: {rate:.2f} Hz"
    late = max(b["recv"] - a["recv"] for a, b in zip(frames, frames[1:]))
    assert late < 0.5, f"{what}: {late:.3f} s between two frames"
    return rate


# ---- tests ----

def needs_jack(fn):
    if not JACK_PROBLEM:
        return fn

    def skipped():
        pass
    skipped.__name__ = f"{fn.__name__} # SKIP jackd cannot run here: {JACK_PROBLEM}"
    return skipped


def test_devices_without_any_input():
    r = subprocess.run([VISEMED, "devices"], env=NO_DEVICE_ENV, capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, (r.returncode, r.stderr[-500:])
    assert r.stdout == "no input devices\n", repr(r.stdout)


@needs_jack
def test_devices_lists_the_input():
    r = subprocess.run([VISEMED, "devices"], env=CAPTURE_ENV, capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, (r.returncode, r.stderr[-500:])
    rows = [x.split("\t") for x in r.stdout.splitlines()]
    assert rows and all(len(x) == 5 for x in rows), r.stdout
    default = [x for x in rows if x[0].startswith("*")]
    assert len(default) == 1, f"one default input: {r.stdout}"
    idx, name, api, ch, rate = default[0]
    assert name == "default" and api == "ALSA", default[0]
    assert int(ch.split()[0]) >= 1 and rate.endswith(" Hz"), default[0]
    assert any(x[2].startswith("JACK") for x in rows), f"the JACK system device: {r.stdout}"


def retry_device_lost(d, measure, attempts=3):
    """measure(), again when it failed on a device_lost: a starved machine
    makes the JACK server drop its client (xruns), the daemon says so and
    reopens the device (test_capture_survives_the_sound_server_restarting
    checks that); the measurement is made again once it is back."""
    for attempt in range(attempts):
        try:
            return measure()
        except AssertionError as e:
            if "device_lost" not in str(e) or attempt == attempts - 1:
                raise
            print(f"# the device was lost (a busy machine?), attempt {attempt + 1}: {e}")
            assert d.wait_metric("visemed_capture_up", 1, 10) == 1, d.log()[-800:]


@needs_jack
def test_capture_frames_from_real_speech():
    d = Daemon(CAPTURE_ENV, "--capture")
    try:
        assert d.wait_metric("visemed_capture_up", 1, 5) == 1, d.log()[-800:]
        assert "visemed: capture: recording from 'default' at 16000 Hz" in d.our_lines(), \
            d.our_lines()
        result = retry_device_lost(d, lambda: asyncio.run(mic_consumer(d.port)))
        missed = d.metric("visemed_frames_skipped_total") + \
            d.metric("visemed_frames_dropped_total")
        assert d.metric("visemed_capture_up") == 1
        assert d.metric("visemed_frames_sent_total") >= len(result["frames"])
        assert d.http("/healthz") == (200, "ok\n")
    finally:
        d.stop()
    ready, frames, errors = result["ready"], result["frames"], result["errors"]
    assert ready["session"] == "mic" and ready["sample_rate"] == RATE, ready
    assert ready["fps"] == FPS and ready["names"][0] == "sil", ready
    check_frame_run(frames, "mic", missed)

    # The voiced audio was analysed: f0 soon, in the range of espeak-ng's
    # en-us voice, and only where the input file holds speech.
    voiced = [f for f in frames if f["f0_hz"] > 0]
    assert voiced, "no frame with f0_hz > 0"
    first = voiced[0]["recv"] - result["connected"]
    assert first < 5, f"first voiced frame {first:.2f} s after connecting"
    f0 = [f["f0_hz"] for f in voiced]
    assert all(60 <= x <= 500 for x in f0), (min(f0), max(f0))
    assert 80 <= statistics.median(f0) <= 250, statistics.median(f0)
    aligned = sum(in_speech(f["t"]) for f in voiced) / len(voiced)
    assert aligned >= 0.95, f"only {aligned:.0%} of the voiced frames fall on the speech"
    silent = [f for f in frames if in_silence(f["t"])]
    assert len(silent) > 20, len(silent)
    assert all(f["f0_hz"] == 0 and f["intensity_db"] <= -299 for f in silent), \
        "the silences of the input are digital silence"

    # The phonemes, shifted onto the repetition they were sent for, move the
    # mouth during that repetition and let it rest in the silence after it.
    assert not errors, f"errors for the phonemes: {errors}"
    off = result["offset"]
    talk = [f for f in frames if off + 0.1 <= f["t"] <= off + SPEECH_S - 0.2]
    rest = [f for f in frames if off + SPEECH_S + 0.25 <= f["t"] <= off + PERIOD_S - 0.05]
    assert len(talk) > 100 and rest, (len(talk), len(rest))
    sil_talk = statistics.mean(f["w"][0] for f in talk)
    assert sil_talk < 0.5, f"mean sil weight {sil_talk:.2f} while the phonemes play"
    assert all(f["w"][0] > 0.99 for f in rest), "the mouth rests after the speech"
    names = ready["names"]
    open_vowel = max(talk, key=lambda f: f["w"][names.index("AHH")])
    assert open_vowel["w"][names.index("AHH")] > 0.5, "an open vowel opens the mouth"

    # Frame for frame, the live stream agrees with what `visemed say` made
    # offline of the same speech and phonemes (say/frames.csv): the capture
    # path delivered the samples unchanged and in time.
    with open(os.path.join(TMP, "say", "frames.csv")) as f:
        header = f.readline().strip().split(",")
        offline = [[float(x) for x in line.split(",")] for line in f]
    assert header[3:] == names, header
    same_shape = max_diff = 0
    f0_diff, n = [], 0
    for fr in frames:
        j = round((fr["t"] - off) * FPS)
        if not (0 <= j < len(offline) and off <= fr["t"] <= off + SPEECH_S):
            continue
        row, w = offline[j], fr["w"]
        n += 1
        same_shape += w.index(max(w)) == row[3:].index(max(row[3:]))
        max_diff += max(abs(a - b) for a, b in zip(w, row[3:]))
        if fr["f0_hz"] > 0 and row[1] > 0:
            f0_diff.append(abs(fr["f0_hz"] - row[1]))
    assert n > 200, n
    assert same_shape / n >= 0.75, f"strongest viseme as offline in {same_shape}/{n} frames"
    assert max_diff / n < 0.15, f"mean largest weight difference {max_diff / n:.3f}"
    assert len(f0_diff) > 100 and statistics.median(f0_diff) < 3, \
        f"f0 vs offline: {len(f0_diff)} frames voiced in both, median difference " \
        f"{statistics.median(f0_diff):.2f} Hz; {n} frames; " \
        f"{sum(1 for fr in frames if off <= fr['t'] <= off + SPEECH_S and fr['f0_hz'] > 0)} " \
        f"voiced live, {sum(1 for r in offline if r[1] > 0)} offline"


def collect(out, m):
    """A frame (with its arrival time) or an error of a capture session into
    out["frames"] or out["errors"]; anything else is unexpected."""
    if m["type"] == "frame":
        m["recv"] = time.monotonic()
        out["frames"].append(m)
    elif m["type"] == "error":
        out["errors"].append(m)
    else:
        raise AssertionError(f"unexpected message {m}")


async def mic_consumer(port):
    out = {"frames": [], "errors": []}
    async with websockets.connect(f"ws://127.0.0.1:{port}/v1/sessions/mic",
                                  max_size=None) as ws:
        out["connected"] = time.monotonic()
        got = await recv_until(ws, "ready", 5)
        assert [m["type"] for m in got] == ["ready"], got
        out["ready"] = got[0]
        # The current media time, from the first frame.
        m = await recv_json(ws, 5)
        assert m["type"] == "frame", m
        m["recv"] = time.monotonic()
        out["frames"].append(m)
        r = 0
        while rep_start(r) + PHONEMES[0]["start"] < m["t"] + 0.7:
            r += 1
        off = out["offset"] = rep_start(r)
        items = [{"p": p["p"], "start": round(p["start"] + off, 6),
                  "end": round(p["end"] + off, 6)} for p in PHONEMES]
        await ws.send(json.dumps({"type": "phonemes", "alphabet": "espeak", "items": items}))
        while out["frames"][-1]["t"] < off + PERIOD_S:
            collect(out, await recv_json(ws, 2))
    return out


def has_recogniser():
    """Whether this build recognises phonemes (visemed align says so when
    it cannot: a build without PocketSphinx)."""
    r = subprocess.run([VISEMED, "align", os.path.join(TMP, "say", "speech.wav")],
                       capture_output=True, text=True, timeout=60)
    if r.returncode == 0:
        return True
    assert "no phone recogniser" in r.stderr, f"visemed align failed: {r.stderr[-800:]}"
    return False


@needs_jack
def test_capture_recognises_by_default():
    """Without capture.phonemes the capture session finds the phonemes in
    the speech it records: its watcher's ready says "phonemes": "recognize",
    a phonemes message gets an unsupported error (and the frames go on), and
    the mouth opens while the speech plays and rests in its pauses.  A build
    without a recogniser falls back to client phonemes, says so once in the
    log, and its ready has no phonemes field."""
    recognises = has_recogniser()
    d = Daemon(CAPTURE_ENV, "--capture", config={"capture": {"phonemes": None}})
    try:
        assert d.wait_metric("visemed_capture_up", 1, 5) == 1, d.log()[-800:]
        result = retry_device_lost(d, lambda: asyncio.run(
            recognising_watcher(d.port, 2 * PERIOD_S + 0.5)))
        missed = d.metric("visemed_frames_skipped_total") + \
            d.metric("visemed_frames_dropped_total")
        assert d.http("/healthz") == (200, "ok\n")
    finally:
        d.stop()
    ready, frames, errors = result["ready"], result["frames"], result["errors"]
    fallback = [x for x in d.our_lines() if "cannot be recognised" in x]
    if not recognises:
        assert "phonemes" not in ready, ready
        assert not errors, errors
        assert len(fallback) == 1 and "its clients may send them" in fallback[0], fallback
        raise tap.Skip("this build has no phone recogniser: the fallback to client "
                       "phonemes checked, the recognition not")
    assert not fallback, fallback
    assert ready.get("phonemes") == "recognize" and ready["lookahead_ms"] == 175, ready
    assert len(errors) == 1 and errors[0]["code"] == "unsupported" and \
        "recognises" in errors[0]["message"], errors
    check_frame_run(frames, "mic", missed)
    after = [f for f in frames if f["recv"] > result["error_at"]]
    assert len(after) > 2 * FPS, f"{len(after)} frames after the error: the session goes on"

    # The mouth opens in the speech: sil < 0.5 in a good share of the loud
    # frames (bench/recognition.py's quiet floor, 40 dB), and it rests in
    # the input's pauses.
    loud = [f for f in frames if f["intensity_db"] > 40.0]
    quiet = [f for f in frames if in_silence(f["t"], margin=0.3)]
    assert len(loud) > 3 * FPS and len(quiet) > 20, (len(loud), len(quiet))
    opened = sum(f["w"][0] < 0.5 for f in loud) / len(loud)
    rested = sum(f["w"][0] > 0.9 for f in quiet) / len(quiet)
    print(f"# recognised capture: mouth open (sil < 0.5) in {opened:.0%} of {len(loud)} loud "
          f"frames, at rest (sil > 0.9) in {rested:.0%} of {len(quiet)} frames of the pauses")
    assert opened >= 0.30, f"the mouth opens in only {opened:.0%} of the loud frames"
    assert rested >= 0.80, f"the mouth rests in only {rested:.0%} of the pauses' frames"
    names = ready["names"]
    assert max(max(f["w"][1:]) for f in loud) > 0.5, "no viseme above 0.5"
    # more than one shape: a recogniser stuck on one phoneme is no recogniser
    shapes = {max(range(1, len(names)), key=lambda i: f["w"][i]) for f in loud
              if f["w"][0] < 0.5}
    assert len(shapes) >= 4, [names[i] for i in shapes]


async def recognising_watcher(port, seconds):
    """A watcher of the capture session: its ready, a phonemes message it
    sends (and the error for it), then `seconds` of frames."""
    out = {"frames": [], "errors": []}
    async with websockets.connect(f"ws://127.0.0.1:{port}/v1/sessions/mic",
                                  max_size=None) as ws:
        got = await recv_until(ws, "ready", 5)
        assert [m["type"] for m in got] == ["ready"], got
        out["ready"] = got[0]
        await ws.send(json.dumps({"type": "phonemes", "alphabet": "arpabet",
                                  "items": [{"p": "AA", "start": 0.0, "end": 0.1}]}))
        out["error_at"] = time.monotonic()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            collect(out, await recv_json(ws, 2))
    return out


def run_other_session(port):
    """An ordinary producer session, while capture is down."""
    async def go():
        async with websockets.connect(f"ws://127.0.0.1:{port}/v1/sessions/other") as ws:
            await ws.send(json.dumps({"type": "start", "sample_rate": RATE,
                                      "encoding": "s16le", "pacing": "asap"}))
            ready = await recv_json(ws, 5)
            assert ready["type"] == "ready" and ready["session"] == "other", ready
            items = [p for p in PHONEMES if p["end"] <= 1.0]
            await ws.send(json.dumps({"type": "phonemes", "alphabet": "espeak",
                                      "items": items}))
            pcm = SPEECH[:2 * RATE]
            for i in range(0, len(pcm), 3200):
                await ws.send(pcm[i:i + 3200])
            await ws.send(json.dumps({"type": "end"}))
            got = await recv_until(ws, "ended", 20)
            frames = [m for m in got if m["type"] == "frame"]
            assert got[-1]["reason"] == "end", got[-1]
            assert [f["seq"] for f in frames] == list(range(len(frames)))
            assert abs(len(frames) - FPS) <= 1, len(frames)
            assert any(f["f0_hz"] > 0 for f in frames)
            return got
    return asyncio.run(go())


def check_capture_missing(args, env, line, retry_s=0.5):
    d = Daemon(env, *args, config={"capture": {"retry_s": retry_s}})
    try:
        assert d.http("/healthz") == (200, "ok\n")
        run_other_session(d.port)
        time.sleep(2.2 * retry_s / 0.5)  # four retries and more
        assert d.metric("visemed_capture_up") == 0
        assert d.http("/healthz") == (200, "ok\n")
        assert d.proc.poll() is None, "the daemon keeps serving"
    finally:
        d.stop()
    lines = d.our_lines()
    capture = [x for x in lines if x.startswith("visemed: capture:")]
    assert capture == [line], f"want only {line!r} (once, not per retry): {capture}"


def test_capture_device_missing():
    check_capture_missing(
        [f"--capture={BOGUS_DEVICE}"], NO_DEVICE_ENV,
        f"visemed: capture: no input device matches: {BOGUS_DEVICE}; retrying every 0.5 s")


@needs_jack
def test_capture_device_missing_among_others():
    # At the default retry interval: each retry costs the main loop a while
    # here (see test_capture_retries_do_not_delay_sessions).
    check_capture_missing(
        [f"--capture={BOGUS_DEVICE}"], CAPTURE_ENV,
        f"visemed: capture: no input device matches: {BOGUS_DEVICE}; retrying every 1 s",
        retry_s=1)


@needs_jack
def test_capture_retries_do_not_delay_sessions():
    d = Daemon(CAPTURE_ENV, f"--capture={BOGUS_DEVICE}", config={"capture": {"retry_s": 0.5}})
    try:
        frames = asyncio.run(realtime_session(d.port, 3.0))
        tick_max = d.metric("visemed_tick_duration_seconds_max")
        skipped = d.metric("visemed_frames_skipped_total")
        dropped = d.metric("visemed_frames_dropped_total")
    finally:
        d.stop()
    # The retries run in the capture process: no tick of the main loop may
    # wait for them (before, each retry held a tick for 115-300 ms).  Frames
    # skipped because the machine itself was busy are counted and few.
    assert tick_max < 0.05, f"a tick took {tick_max * 1e3:.0f} ms (the frame period is 16.7 ms)"
    assert skipped <= len(frames) // 20, f"{skipped:g} frames skipped of {len(frames)}"
    check_frame_run(frames, "realtime", skipped + dropped)


async def realtime_session(port, seconds):
    """A realtime producer of `seconds` of speech; its frames."""
    async with websockets.connect(f"ws://127.0.0.1:{port}/v1/sessions/rt") as ws:
        await ws.send(json.dumps({"type": "start", "sample_rate": RATE, "encoding": "s16le"}))
        assert (await recv_json(ws, 5))["type"] == "ready"
        await ws.send(SPEECH[:2 * int(seconds * RATE)])
        await ws.send(json.dumps({"type": "end"}))
        frames = []
        while True:
            m = await recv_json(ws, 5)
            if m["type"] == "ended":
                return frames
            assert m["type"] == "frame", m
            m["recv"] = time.monotonic()
            frames.append(m)


def test_capture_no_default_input():
    check_capture_missing(
        ["--capture"], NO_DEVICE_ENV,
        "visemed: capture: no default input device; retrying every 0.5 s")


@needs_jack
def test_capture_survives_the_sound_server_restarting():
    """The device goes away (its JACK server stops) and comes back."""
    d = Daemon(CAPTURE_ENV, "--capture", config={"capture": {"retry_s": 0.5}})
    done = False
    try:
        assert d.wait_metric("visemed_capture_up", 1, 5) == 1, d.log()[-800:]
        try:
            gone = asyncio.run(device_goes_and_comes_back(d))
        except Exception:
            try:
                d.proc.wait(2)
            except subprocess.TimeoutExpired:
                pass
            if d.proc.poll() is not None:
                mine = "\n".join(d.our_lines()[-4:])
                raise AssertionError(f"the daemon died (exit {d.proc.returncode}) when its "
                                     f"device went away:\n{mine}") from None
            raise
        assert d.metric("visemed_capture_up") == 1
        missed = d.metric("visemed_frames_skipped_total") + \
            d.metric("visemed_frames_dropped_total")
        done = True
    finally:
        if _jack["proc"] is None:
            start_jackd(CAPTURE_ENV)
        if not done and d.proc.poll() is None:
            d.proc.kill()
            d.proc.wait()
    d.stop()
    before, ended, after = gone
    assert ended["reason"] == "device_lost", ended
    assert ended["frames"] == len(before) + before[0]["seq"], (ended, before[0]["seq"])
    check_frame_run(before, "before", missed)
    check_frame_run(after, "after", missed)
    assert after[0]["seq"] == 0, "a new utterance starts at frame 0"
    caps = [x for x in d.our_lines() if x.startswith("visemed: capture:")]
    assert caps[0] == "visemed: capture: recording from 'default' at 16000 Hz", caps
    assert re.fullmatch(r"visemed: capture: the input (stream stopped|device delivers nothing);"
                        r" retrying every 0\.5 s", caps[1]), caps
    assert caps[2:] == [caps[0]], caps


async def device_goes_and_comes_back(d):
    async with websockets.connect(f"ws://127.0.0.1:{d.port}/v1/sessions/mic") as ws:
        assert (await recv_json(ws, 5))["type"] == "ready"
        before, after = [], []
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            m = await recv_json(ws, 2)
            m["recv"] = time.monotonic()
            before.append(m)
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, stop_jackd)
        deadline = time.monotonic() + 6  # STALL_NS, then the frames up to the audio's end
        while True:
            m = await recv_json(ws, max(0.01, deadline - time.monotonic()))
            if m["type"] == "ended":
                ended = m
                break
            m["recv"] = time.monotonic()
            before.append(m)
        assert d.metric("visemed_capture_up") == 0
        assert d.http("/healthz") == (200, "ok\n")
        why = await loop.run_in_executor(None, start_jackd, CAPTURE_ENV)
        assert why is None, why
        m = await recv_json(ws, 5)
        assert m["type"] == "ready", m
        while len(after) < 120:
            m = await recv_json(ws, 3)
            m["recv"] = time.monotonic()
            after.append(m)
        return before, ended, after


if __name__ == "__main__":
    tests = [
        test_devices_without_any_input,
        test_devices_lists_the_input,
        test_capture_frames_from_real_speech,
        test_capture_recognises_by_default,
        test_capture_device_missing,
        test_capture_device_missing_among_others,
        test_capture_no_default_input,
        test_capture_retries_do_not_delay_sessions,
        test_capture_survives_the_sound_server_restarting,
    ]
    try:
        tap.run(tests)
    finally:
        stop_jackd()
