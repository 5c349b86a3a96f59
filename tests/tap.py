"""A minimal TAP producer for the Python integration tests.

Each test is a function; a failing assertion or exception marks it
`not ok` with the reason as a TAP comment, and the run goes on.  A test that
cannot run in this build (a feature it needs was not built) raises Skip: it
is reported `ok ... # SKIP reason`, which the tally counts as skipped, never
as passed.
"""
import sys
import traceback


class Skip(Exception):
    """Raised by a test that this build cannot run; the message says why."""


def run(tests):
    """Runs the given functions in order; exits 1 if any failed."""
    print(f"1..{len(tests)}", flush=True)
    failed = 0
    for i, t in enumerate(tests, 1):
        try:
            t()
            print(f"ok {i} - {t.__name__}", flush=True)
        except Skip as e:
            print(f"ok {i} - {t.__name__} # SKIP {e}", flush=True)
        except Exception as e:  # noqa: BLE001 - every failure is reported
            failed += 1
            print(f"not ok {i} - {t.__name__}", flush=True)
            for line in (str(e) or type(e).__name__).splitlines():
                print(f"# {line}")
            for line in traceback.format_exc().splitlines()[-6:]:
                print(f"#   {line}")
            sys.stdout.flush()
    sys.exit(1 if failed else 0)
