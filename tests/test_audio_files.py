"""The audio files render, analyse and align read (src/cli/wav.c): espeak-ng
speech from `visemed say`, converted with sox (and lame, opusenc for MP3
and Opus), renders the same frames as the WAV it came from.

Tolerances.  Lossless conversions (FLAC, 24-bit and 32-bit integer, float,
a stereo file whose channels are the same) decode to the same samples at
the same rate, so the frames agree to 1e-6.  A lossy codec (MP3, Ogg
Vorbis, Opus) or a resampling (a 96 kHz file read at 48 kHz) changes the
spectrum the pitch and intensity stages see, by a fraction of a dB, and
the expressive weights with them: the weights must agree within 0.05
(the frames here differ by at most about 0.011), the vowel and lip
visemes stay where the speech is, and the frame count is the same."""
import csv
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

VISEMED = os.environ["VISEMED"]
TMP = tempfile.mkdtemp(prefix="visemed-audio-test-")
TEXT = "Hello world, this is a test of the audio formats. Bob makes maps."
LOSSLESS = 1e-6
LOSSY = 0.05


def run(*args, **kw):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=120, **kw)


def path(name):
    return os.path.join(TMP, name)


HAVE_SAY = "\n  say " in run(VISEMED, "--help").stdout


def speech():
    """say's WAV and phonemes (made once)."""
    if not HAVE_SAY:
        raise tap.Skip("this build has no espeak-ng (visemed say)")
    d = path("say")
    if not os.path.exists(os.path.join(d, "speech.wav")):
        r = run(VISEMED, "say", TEXT, "-o", d)
        assert r.returncode == 0, r.stderr
    return os.path.join(d, "speech.wav"), os.path.join(d, "phonemes.jsonl")


def render(audio, phonemes):
    r = run(VISEMED, "render", "--alphabet", "espeak", audio, phonemes)
    assert r.returncode == 0, f"{audio}: {r.stderr}"
    rows = list(csv.reader(r.stdout.splitlines()))
    return rows[0], [[float(x) for x in row] for row in rows[1:]], r.stderr


def convert(tool, out, *args):
    if not shutil.which(tool):
        raise tap.Skip(f"{tool} is not installed (scripts/packages)")
    wav, _ = speech()
    argv = {"sox": ["sox", wav, *args, out], "lame": ["lame", "--quiet", *args, wav, out],
            "opusenc": ["opusenc", "--quiet", *args, wav, out]}[tool]
    r = run(*argv)
    assert r.returncode == 0, r.stderr
    return out


def compare(name, tol, note=None):
    """Renders path(name) and the WAV; the weights agree within tol."""
    wav, ph = speech()
    head, ref, _ = render(wav, ph)
    head2, got, err = render(path(name), ph)
    assert head == head2
    assert len(got) == len(ref), f"{name}: {len(got)} frames, the WAV {len(ref)}"
    worst = max(abs(a - b) for r1, r2 in zip(ref, got) for a, b in zip(r1[3:], r2[3:]))
    print(f"# {name}: {len(got)} frames, weights differ by at most {worst:.6f}")
    assert worst <= tol, f"{name}: weights differ by {worst} > {tol}"
    if note:
        assert f"warning: {path(name)}: {note}" in err, err
    else:
        assert "warning: " + path(name) not in err, err
    # the mouth closes for "Bob makes maps" in both
    mbp = head.index("MBP")
    assert max(r[mbp] for r in got) > 0.5


def test_flac():
    convert("sox", path("a.flac"))
    compare("a.flac", LOSSLESS)


def test_24_bit():
    convert("sox", path("s24.wav"), "-b", "24")
    compare("s24.wav", LOSSLESS)


def test_32_bit_integer_and_float():
    convert("sox", path("s32.wav"), "-b", "32", "-e", "signed-integer")
    compare("s32.wav", LOSSLESS)
    convert("sox", path("f32.wav"), "-b", "32", "-e", "floating-point")
    compare("f32.wav", LOSSLESS)


def test_8_bit():
    # 8-bit PCM keeps 48 dB of range: quantisation noise, a lossy case
    convert("sox", path("u8.wav"), "-b", "8")
    compare("u8.wav", LOSSY)


def test_stereo_is_downmixed_with_a_warning():
    convert("sox", path("st.wav"), "-c", "2")
    compare("st.wav", LOSSLESS, "2 channels averaged to mono")


def test_96_khz_is_resampled():
    convert("sox", path("r96.wav"), "-r", "96000")
    compare("r96.wav", LOSSY, "96000 Hz resampled to 48000 Hz")


def test_ogg_vorbis():
    convert("sox", path("a.ogg"))
    compare("a.ogg", LOSSY)


def test_mp3():
    convert("lame", path("a.mp3"), "-b", "128")
    compare("a.mp3", LOSSY)


def test_opus():
    convert("opusenc", path("a.opus"))
    # Opus decodes at 48 kHz: no resampling note (48 kHz is taken as is)
    compare("a.opus", LOSSY)


def test_analyse_and_align_read_flac():
    convert("sox", path("b.flac"))
    wav, _ = speech()
    a = run(VISEMED, "analyse", wav)
    b = run(VISEMED, "analyse", path("b.flac"))
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert a.stdout == b.stdout
    al = run(VISEMED, "align", path("b.flac"))
    if al.returncode != 0 and "PocketSphinx" in al.stderr:
        raise tap.Skip("this build has no recogniser: " + al.stderr.strip())
    assert al.returncode == 0, al.stderr
    assert al.stdout.count('"p"') > 10


def test_analyse_warns_for_stereo():
    convert("sox", path("st2.wav"), "-c", "2")
    r = run(VISEMED, "analyse", path("st2.wav"))
    assert r.returncode == 0, r.stderr
    assert "visemed analyse: warning: " in r.stderr and "averaged to mono" in r.stderr


def test_corrupt_mp3():
    _, ph = speech()
    with open(path("bad.mp3"), "wb") as f:
        f.write(bytes((i * 7919 + 13) % 251 for i in range(6000)))
    r = run(VISEMED, "render", "--alphabet", "espeak", path("bad.mp3"), ph)
    assert r.returncode == 1, r
    last = r.stderr.strip().splitlines()[-1]
    assert last == f"visemed render: {path('bad.mp3')}: not a readable MP3 file (corrupt, " \
                  "or not MPEG audio)", r.stderr


def test_zero_byte_file():
    _, ph = speech()
    open(path("empty.wav"), "wb").close()
    for cmd in (["render", "--alphabet", "espeak", path("empty.wav"), ph],
                ["analyse", path("empty.wav")]):
        r = run(VISEMED, *cmd)
        assert r.returncode == 1, r
        assert r.stderr.strip().endswith(f"{path('empty.wav')}: empty file (0 bytes, no audio)"), \
            r.stderr


def test_text_is_not_audio():
    _, ph = speech()
    with open(path("notes.flac"), "w") as f:
        f.write("these are not samples\n" * 20)
    r = run(VISEMED, "render", "--alphabet", "espeak", path("notes.flac"), ph)
    assert r.returncode == 1
    assert "not an audio file libsndfile can read" in r.stderr, r.stderr


tap.run([test_flac, test_24_bit, test_32_bit_integer_and_float, test_8_bit,
         test_stereo_is_downmixed_with_a_warning, test_96_khz_is_resampled, test_ogg_vorbis,
         test_mp3, test_opus, test_analyse_and_align_read_flac, test_analyse_warns_for_stereo,
         test_corrupt_mp3, test_zero_byte_file, test_text_is_not_audio])
