"""A test that this machine cannot run (its program is missing): one TAP
test skipped with the reason given in argv[1:], through tap.Skip."""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

REASON = " ".join(sys.argv[1:])


def test_needs_a_program():
    raise tap.Skip(REASON)


tap.run([test_needs_a_program])
