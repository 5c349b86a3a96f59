"""Output sets (docs/OUTPUTS.md) end to end: every shipped set on real
espeak-ng speech from visemed say (names and order, ranges, the lips closed
on every p/b/m, open and rounded vowels), `render --format cues`, the sets
of one session's consumers through a real socket (each equal to `render
--output-set` of its set within 1e-6), and bad sets, files and requests.
"""
import asyncio
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

from serve_util import TMP, Client, Daemon, arun, note, start_msg  # noqa: E402
from test_serve import (  # noqa: E402  (speech from visemed say, the producer's utterance)
    assert_same_frames, assert_seq, run, speech, utterance)

NAMES = {
    "visemes": ["sil", "AHH", "EHH", "IEE", "OHH", "UUU", "W", "MBP", "FV", "TH", "TD", "SZ",
                "SHCH", "GK", "L", "R"],
    "oculus": ["viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_DD", "viseme_kk",
               "viseme_CH", "viseme_SS", "viseme_nn", "viseme_RR", "viseme_aa", "viseme_E",
               "viseme_I", "viseme_O", "viseme_U"],
    "arkit": ["jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthSmileLeft",
              "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower",
              "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft",
              "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight",
              "mouthUpperUpLeft", "mouthUpperUpRight", "tongueOut"],
    "vrm": ["aa", "ih", "ou", "ee", "oh"],
    "vrm0": ["A", "I", "U", "E", "O"],
    "live2d": ["ParamMouthOpenY", "ParamMouthForm"],
    "rhubarb": ["A", "B", "C", "D", "E", "F", "G", "H", "X"],
}
RANGES = {"ParamMouthForm": (-1.0, 1.0)}
CLOSURE = ("p", "b", "m")
OPEN = ("a", "A:", "aI", "aU", "a#")     # espeak's open vowels


def render(sp, *opts):
    """All messages of render --format json (ready, frames, ended)."""
    r = run("render", sp.wav, sp.jsonl, "--alphabet", "espeak", "--format", "json", *opts)
    assert r.returncode == 0, r.stderr
    return [json.loads(x) for x in r.stdout.splitlines()]


def frames_of(sp, out_set):
    msgs = render(sp, "--output-set", out_set)
    assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "ended", (msgs[0], msgs[-1])
    return msgs[0], [m for m in msgs if m["type"] == "frame"]


def peak_frames(sp, visemes, symbols, viseme):
    """For each phoneme of `symbols`: the frame inside it where the model's
    `viseme` is strongest (its seq)."""
    vi = NAMES["visemes"].index(viseme)
    out = []
    for it in sp.items:
        if it["p"] not in symbols:
            continue
        inside = [f for f in visemes if it["start"] <= f["t"] <= it["end"]]
        if inside:
            out.append((it["p"], it["start"], max(inside, key=lambda f: f["w"][vi])["seq"]))
    return out


def test_every_set_on_speech():
    sp = speech("bob")        # "Bob may pop the bubble, mum bought a map."
    sp2 = speech("fox")
    for s in (sp, sp2):
        _, vis = frames_of(s, "visemes")
        closures = peak_frames(s, vis, CLOSURE, "MBP")
        # the vowels whose own viseme leads at their peak (a vowel between
        # consonants may never lead: co-articulation)
        def leading(peaks, viseme):
            vi = NAMES["visemes"].index(viseme)
            return [p for p in peaks if vis[p[2]]["w"][vi] == max(vis[p[2]]["w"]) and
                    vis[p[2]]["w"][vi] >= 0.5]
        opens = leading(peak_frames(s, vis, OPEN, "AHH"), "AHH")
        rounds = leading(peak_frames(s, vis, ("u:", "U", "oU"), "UUU"), "UUU") + \
            leading(peak_frames(s, vis, ("O:",), "OHH"), "OHH") + \
            leading(peak_frames(s, vis, ("w",), "W"), "W")
        assert len(closures) >= 3 and opens and rounds, (closures, opens, rounds)
        sets = {}
        for name, want in NAMES.items():
            ready, fr = frames_of(s, name)
            assert ready["names"] == want, (name, ready["names"])
            assert ready.get("output", "visemes") == name, ready
            assert len(fr) == len(vis) and all(len(f["w"]) == len(want) for f in fr), name
            for f in fr:
                for n, x in zip(want, f["w"]):
                    lo, hi = RANGES.get(n, (0.0, 1.0))
                    assert lo <= x <= hi, (name, f["seq"], n, x)
            sets[name] = fr
        assert sets["visemes"] == vis

        def w(name, seq, target):
            return sets[name][seq]["w"][NAMES[name].index(target)]

        def argmax(name, seq):
            ws = sets[name][seq]["w"]
            return NAMES[name][ws.index(max(ws))]

        for p, t, k in closures:
            what = f"{p} at {t:.2f} s (frame {k})"
            assert argmax("visemes", k) == "MBP", what
            assert argmax("oculus", k) == "viseme_PP", what
            assert w("arkit", k, "mouthClose") > 0.4 and w("arkit", k, "mouthPressLeft") > 0.5 \
                and w("arkit", k, "mouthPressRight") > 0.5, what
            assert w("arkit", k, "jawOpen") < 0.05, (what, w("arkit", k, "jawOpen"))
            for v in ("vrm", "vrm0"):
                assert max(sets[v][k]["w"]) < 0.05, (what, v, sets[v][k]["w"])
            assert w("live2d", k, "ParamMouthOpenY") < 0.05, what
            assert w("rhubarb", k, "A") == 1.0, (what, sets["rhubarb"][k]["w"])
        for p, t, k in opens:
            what = f"open vowel {p} at {t:.2f} s (frame {k})"
            assert w("arkit", k, "jawOpen") > 0.3, (what, sets["visemes"][k]["w"],
                                                    w("arkit", k, "jawOpen"))
            assert w("vrm", k, "aa") > 0.4 and w("vrm0", k, "A") > 0.4, what
            assert w("oculus", k, "viseme_aa") > 0.4, what
            assert w("live2d", k, "ParamMouthOpenY") > 0.4, what
            assert argmax("rhubarb", k) in ("C", "D"), (what, sets["rhubarb"][k]["w"])
        for p, t, k in rounds:
            what = f"rounded {p} at {t:.2f} s (frame {k})"
            assert w("arkit", k, "mouthPucker") > 0.3 or w("arkit", k, "mouthFunnel") > 0.3, \
                what
            assert w("vrm", k, "ou") > 0.3 or w("vrm", k, "oh") > 0.3, what
            assert w("live2d", k, "ParamMouthForm") < -0.3, (what,
                                                             w("live2d", k, "ParamMouthForm"))
            assert argmax("rhubarb", k) in ("E", "F"), (what, sets["rhubarb"][k]["w"])
        # one-hot, and no shape shorter than the hold but the closed mouth
        rh = [NAMES["rhubarb"][f["w"].index(1.0)] for f in sets["rhubarb"]]
        assert all(sorted(f["w"]) == [0.0] * 8 + [1.0] for f in sets["rhubarb"])
        runs, start = [], 0
        for i in range(1, len(rh) + 1):
            if i == len(rh) or rh[i] != rh[start]:
                runs.append((rh[start], i - start, i == len(rh)))
                start = i
        short = [r for r in runs if r[1] < 3 and r[0] != "A" and not r[2]]
        # a shape cut short is only ever cut by the closed mouth A
        for i, r in enumerate(runs[:-1]):
            if r[1] < 3 and r[0] != "A":
                assert runs[i + 1][0] == "A", (r, runs[i + 1])
        note(f"{len(s.items)} phonemes: {len(closures)} closures, {len(opens)} open and "
             f"{len(rounds)} rounded vowels right in 7 sets; rhubarb {len(runs)} shapes, "
             f"{len(short)} shorter than 50 ms (each cut by A)")


def test_rhubarb_cues():
    sp = speech("bob")
    r = run("render", sp.wav, sp.jsonl, "--alphabet", "espeak", "--output-set", "rhubarb",
            "--format", "cues")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    cues = doc["mouthCues"]
    assert abs(doc["metadata"]["duration"] - sp.duration) < 1e-5, doc["metadata"]
    assert cues[0]["start"] == 0 and abs(cues[-1]["end"] - sp.duration) < 1e-5, cues[-1]
    for a, b in zip(cues, cues[1:]):
        assert a["end"] == b["start"] and a["value"] != b["value"], (a, b)
    assert {c["value"] for c in cues} <= set("ABCDEFGHX")
    # the cues are the runs of the one-hot frames
    _, fr = frames_of(sp, "rhubarb")
    for c in cues:
        k = round(c["start"] * 60)
        assert fr[k]["w"][NAMES["rhubarb"].index(c["value"])] == 1.0, c
    # every p/b/m has an A cue inside it
    for it in sp.items:
        if it["p"] in CLOSURE:
            assert any(c["value"] == "A" and c["start"] < it["end"] and c["end"] > it["start"]
                       for c in cues), it
    note(f"{len(cues)} cues over {sp.duration:.2f} s")


def test_own_set_file_and_bad_sets():
    sp = speech("hello")
    d = os.path.join(TMP, "sets")
    os.makedirs(d, exist_ok=True)

    def write(name, text):
        p = os.path.join(d, name)
        with open(p, "w") as f:
            f.write(text)
        return p

    good = write("mine.json", """// two targets, one with a curve
    { "targets": [
        { "name": "open", "from": { "AHH": 1, "OHH": 0.5, "MBP": -1 },
          "curve": [[0, 0], [0.5, 0.8], [1, 1]] },
        { "name": "smile", "range": [-1, 1], "bias": 0.1, "from": { "IEE": 1, "UUU": -1 } }
    ] }""")
    ready, fr = frames_of(sp, good)
    assert ready["names"] == ["open", "smile"] and ready["output"] == "mine", ready
    _, vis = frames_of(sp, "visemes")
    for f, v in zip(fr, vis):
        x = v["w"][1] + 0.5 * v["w"][4] - v["w"][7]
        x = max(0.0, min(1.0, 0.8 * x / 0.5 if x <= 0.5 else 0.8 + 0.2 * (x - 0.5) / 0.5))
        assert abs(f["w"][0] - x) <= 2e-6, (f["seq"], f["w"][0], x)
        y = max(-1.0, min(1.0, 0.1 + v["w"][3] - v["w"][5]))
        assert abs(f["w"][1] - y) <= 2e-6, (f["seq"], f["w"][1], y)
    csv = run("render", sp.wav, sp.jsonl, "--alphabet", "espeak", "--output-set", good)
    assert csv.returncode == 0 and csv.stdout.splitlines()[0] == \
        "time_s,f0_hz,intensity_db,open,smile", csv.stdout[:200]

    cases = [
        ("nope", "no output set 'nope'"),
        (write("unknown-viseme.json", '{"targets": [{"name": "jawOpen", "from": {"AHX": 1}}]}'),
         "targets[0] (jawOpen).from.AHX: the model has no viseme 'AHX'"),
        (write("malformed.json", '{"targets": [{"name": "jawOpen", "from": {"AHH": 1}}'),
         "malformed.json"),
        (write("bad-range.json", '{"targets": [{"name": "x", "range": [1, 0]}]}'),
         "targets[0] (x).range"),
        (write("bad-key.json", '{"targets": [{"name": "x", "form": {"AHH": 1}}]}'),
         "targets[0].form: unknown key"),
        (write("dup.json", '{"targets": [{"name": "x"}, {"name": "x"}]}'),
         "targets[1].name: target 'x' defined twice"),
        (write("bad-coef.json", '{"targets": [{"name": "x", "from": {"AHH": "1"}}]}'),
         "from.AHH: want a number"),
        (os.path.join(d, "missing.json"), "missing.json"),
    ]
    for arg, want in cases:
        r = run("render", sp.wav, sp.jsonl, "--alphabet", "espeak", "--output-set", arg)
        assert r.returncode != 0 and not r.stdout, (arg, r.returncode, r.stdout[:100])
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and want in lines[0] and "--output-set" in lines[0], \
            (arg, r.stderr)
    r = run("render", sp.wav, sp.jsonl, "--alphabet", "espeak", "--format", "cues")
    assert r.returncode == 2 and "one-hot" in r.stderr, r.stderr
    note(f"own set with a curve equal to its formula; {len(cases)} bad sets refused in one "
         "line naming the key or file")


def test_consumers_with_their_own_sets():
    sp = speech("fox")
    want = {s: frames_of(sp, s) for s in ("vrm", "arkit", "rhubarb", "visemes", "live2d")}

    async def main(d):
        url = d.url("stage")
        prod = await Client.open(url, "producer")
        a = await Client.open(url + "?output=arkit", "arkit by URL")
        b = await Client.open(url, "rhubarb by message")
        c = await Client.open(url, "session's set")
        e = await Client.open(url + "?output=bogus", "unknown by URL")
        await b.send({"type": "output", "output": "rhubarb"})
        err = await e.error("bad_field")
        assert "bogus" in err["message"], err
        # an unknown set asked by message: an error, and b keeps rhubarb
        await b.send({"type": "output", "output": "arkti"})
        err = await b.error("bad_field")
        assert "arkti" in err["message"] and "rhubarb" in err["message"], err
        # a start with an unknown set is refused: nothing starts
        await prod.send(start_msg(sp.rate, "asap", output="nonesuch"))
        err = await prod.error("bad_field")
        assert "output" in err["message"] and "nonesuch" in err["message"], err
        await utterance(prod, sp, "asap", output="vrm")
        for cl, s in ((prod, "vrm"), (a, "arkit"), (b, "rhubarb"), (c, "vrm"), (e, "vrm")):
            ended = await cl.next("ended", timeout=60)
            assert ended["reason"] == "end", ended
            ready = cl.of("ready")
            assert len(ready) == 1 and ready[0]["names"] == want[s][0]["names"], \
                (cl.name, ready)
            assert ready[0]["output"] == s, ready
            fr = cl.frames()
            assert_seq(fr, cl.name, 0, count=len(want[s][1]))
            assert_same_frames(fr, want[s][1], f"{cl.name} ({s})", daemon=d)
        # switching mid-session: b takes live2d for the next utterance, a
        # goes back to the session's set
        await b.send({"type": "output", "output": "live2d"})
        await a.send({"type": "output", "output": None})
        await asyncio.sleep(0.2)
        assert not b.errors()[1:] and not a.errors(), (b.errors(), a.errors())
        n_a, n_b = len(a.frames()), len(b.frames())
        await utterance(prod, sp, "asap")
        for cl, s, n in ((a, "visemes", n_a), (b, "live2d", n_b)):
            await cl.next("ended", timeout=60)
            ready = cl.of("ready")[-1]
            assert ready["names"] == want[s][0]["names"], (cl.name, ready)
            fr = cl.frames()[n:]
            assert_seq(fr, cl.name, 0, count=len(want[s][1]))
            assert_same_frames(fr, want[s][1], f"{cl.name} ({s})", daemon=d)
        for cl in (prod, a, b, c, e):
            await cl.close()
        note(f"5 consumers of one session on vrm, arkit, rhubarb, then visemes and live2d: "
             f"{len(want['vrm'][1])} frames each, equal to render --output-set")

    with Daemon() as d:
        arun(main(d), timeout=200)


TESTS = [test_every_set_on_speech, test_rhubarb_cues, test_own_set_file_and_bad_sets,
         test_consumers_with_their_own_sets]

if __name__ == "__main__":
    tap.run(TESTS)
