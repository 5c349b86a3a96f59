"""visemed analyse on real files, and its answers to bad input."""
import os
import struct
import subprocess
import sys
import tempfile
import wave

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

VISEMED = os.environ["VISEMED"]
TMP = tempfile.mkdtemp(prefix="visemed-test-")


def run(*args):
    return subprocess.run([VISEMED, *args], capture_output=True, text=True, timeout=60)


def write_wav(path, rate, samples, channels=1, width=2):
    with wave.open(path, "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        if width == 2:
            w.writeframes(struct.pack(f"<{len(samples)}h", *samples))
        else:
            w.writeframes(bytes(len(samples) * width))


def expect_error(args, words):
    r = run(*args)
    assert r.returncode != 0, f"exit 0 for {args}"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, f"want one line of error, got {lines!r}"
    assert lines[0].startswith("visemed analyse: "), lines[0]
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    assert r.stdout == "", "nothing on stdout after an error"


def test_help():
    r = run("analyse", "--help")
    assert r.returncode == 0 and "time_s,f0_hz,voiced,intensity_db" in r.stdout
    r = run("--help")
    assert r.returncode == 0 and "analyse" in r.stdout


def test_real_voice_prompt():
    # A real human voice recording shipped by alsa-utils.
    src = "/usr/share/sounds/alsa/Front_Center.wav"
    r = run("analyse", src)
    assert r.returncode == 0, r.stderr
    rows = r.stdout.strip().splitlines()
    assert rows[0] == "time_s,f0_hz,voiced,intensity_db"
    with wave.open(src) as w:
        dur = w.getnframes() / w.getframerate()
    assert abs(len(rows) - 1 - round(dur * 100)) <= 1, (len(rows), dur)
    voiced = [float(x.split(",")[1]) for x in rows[1:] if x.split(",")[2] == "1"]
    assert len(voiced) > 20, "a spoken word has voiced frames"
    assert all(60 < f < 600 for f in voiced)
    times = [float(x.split(",")[0]) for x in rows[1:]]
    assert abs(times[0] - 0.005) < 1e-9 and all(
        abs(b - a - 0.01) < 1e-6 for a, b in zip(times, times[1:]))


def test_output_file_and_options():
    path = os.path.join(TMP, "tone.wav")
    import math
    write_wav(path, 16000, [int(8000 * math.sin(2 * math.pi * 100 * i / 16000))
                            for i in range(16000)])
    out = os.path.join(TMP, "tone.csv")
    r = run("analyse", "--f0-min", "60", "--f0-max", "400", "-o", out, path)
    assert r.returncode == 0 and r.stdout == "", r.stderr
    rows = open(out).read().strip().splitlines()[1:]
    mid = [float(x.split(",")[1]) for x in rows[10:90]]
    assert all(abs(f - 100) < 1 for f in mid), mid[:5]


def test_missing_file():
    expect_error(["analyse", os.path.join(TMP, "nope.wav")], ["nope.wav", "No such file"])


def test_not_a_wav():
    path = os.path.join(TMP, "text.wav")
    with open(path, "w") as f:
        f.write("this is not audio\n" * 10)
    expect_error(["analyse", path], ["text.wav", "not"])


def expect_warning(args, words):
    r = run(*args)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("visemed analyse: warning: "), lines
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    return r.stdout


def test_stereo():
    """Several channels are averaged to one, with a warning."""
    path = os.path.join(TMP, "stereo.wav")
    write_wav(path, 16000, [0] * 3200, channels=2)
    out = expect_warning(["analyse", path], ["2 channels averaged to mono"])
    assert out.count("\n") > 10


def test_other_encodings():
    """24-bit and 8-bit PCM are read as they are, without a note."""
    for name, width in (("pcm24.wav", 3), ("pcm8.wav", 1)):
        path = os.path.join(TMP, name)
        write_wav(path, 16000, [0] * 1600, width=width)
        r = run("analyse", path)
        assert r.returncode == 0 and r.stderr == "", r.stderr
        assert r.stdout.startswith("time_s,")


def test_rates_outside_the_pipeline():
    """96 kHz is resampled to 48 kHz and 4 kHz to 8 kHz, with a warning; a
    rate that is no speech audio is refused."""
    path = os.path.join(TMP, "r96k.wav")
    write_wav(path, 96000, [0] * 9600)
    expect_warning(["analyse", path], ["96000 Hz resampled to 48000 Hz"])
    path = os.path.join(TMP, "r4k.wav")
    write_wav(path, 4000, [0] * 4000)
    expect_warning(["analyse", path], ["4000 Hz resampled to 8000 Hz"])
    path = os.path.join(TMP, "r500.wav")
    write_wav(path, 500, [0] * 500)
    expect_error(["analyse", path], ["500 Hz", "not speech audio"])


def test_empty_files():
    path = os.path.join(TMP, "zero.wav")
    open(path, "wb").close()
    expect_error(["analyse", path], ["empty"])
    path = os.path.join(TMP, "header-only.wav")
    write_wav(path, 16000, [])
    expect_error(["analyse", path], ["no audio"])


def test_usage_errors():
    r = run("analyse")
    assert r.returncode == 2 and "AUDIO.wav" in r.stderr
    r = run("analyse", "--f0-min", "abc", "x.wav")
    assert r.returncode == 2 and "--f0-min" in r.stderr
    r = run("nonsense")
    assert r.returncode == 2 and "unknown command" in r.stderr


tap.run([test_help, test_real_voice_prompt, test_output_file_and_options, test_missing_file,
         test_not_a_wav, test_stereo, test_other_encodings, test_rates_outside_the_pipeline,
         test_empty_files, test_usage_errors])
