"""Counts test cases in meson's testlog.json: each TAP line of a TAP test,
or the test itself for the others.  Prints "N passed, N failed" last and
exits 1 if anything failed."""
import json
import re
import sys

passed = failed = skipped = 0
with open(sys.argv[1]) as f:
    for line in f:
        t = json.loads(line)
        out = t.get("stdout") or ""
        oks = len(re.findall(r"^ok \d+", out, re.M))
        bad = len(re.findall(r"^not ok \d+", out, re.M))
        skips = len(re.findall(r"^ok \d+.*# SKIP", out, re.M))
        if oks or bad:
            plan = re.search(r"^1\.\.(\d+)", out, re.M)
            missing = int(plan.group(1)) - oks - bad if plan else 0
            passed += oks - skips
            skipped += skips
            failed += bad + max(missing, 0)
            if t["result"] not in ("OK", "SKIP") and not bad and missing <= 0:
                failed += 1  # crashed or timed out after its last line
        elif t["result"] == "SKIP":
            skipped += 1
        elif t["result"] in ("OK", "EXPECTEDFAIL"):
            passed += 1
        else:
            failed += 1
        if t["result"] not in ("OK", "SKIP", "EXPECTEDFAIL"):
            print(f"FAILED: {t['name']} ({t['result']})")
print(f"{passed} passed, {failed} failed" + (f", {skipped} skipped" if skipped else ""))
sys.exit(1 if failed else 0)
