"""The test watcher (tests/watched.py) calls a child hung when it goes silent, not when it is slow."""

from __future__ import annotations

import sys

from watched import run_watched

CHILD = """
import faulthandler, signal, sys, time
faulthandler.register(signal.SIGUSR1)
for i in range({lines}):
    print("step", i, flush=True)
    time.sleep({gap})
print("done", flush=True)
time.sleep({tail})
"""


def _child(lines, gap, tail):
    return [sys.executable, "-c", CHILD.format(lines=lines, gap=gap, tail=tail)]


def test_a_slow_child_that_keeps_printing_runs_to_the_end():
    got = run_watched(_child(lines=8, gap=0.4, tail=0), stall_s=1.5)
    assert not got.stalled and got.returncode == 0
    assert got.seconds > 3.0 > 1.5                   # longer than the stall limit in total
    assert got.stdout.splitlines()[-1] == "done"


def test_a_silent_child_is_stopped_with_its_stacks():
    got = run_watched(_child(lines=1, gap=0, tail=600), stall_s=1.5)
    assert got.stalled and got.returncode != 0 and got.seconds < 30
    assert "time.sleep" in got.stderr or "<string>" in got.stderr     # faulthandler's stack
    assert "hung" in got.report()
