"""Subprocesses watched for progress: a hang is a child that prints nothing for ``stall_s`` seconds,
not one that runs longer than a fixed budget (which a loaded machine or a cold compilation cache
can exceed with no hang at all).

The child should print a line at each step of its work (walkerjax's progress lines do). On a stall
the watcher asks the child for its Python stacks (``SIGUSR1``: the child registers
``faulthandler.register(signal.SIGUSR1)``, or is started with ``-X faulthandler``, which does not
register it), then kills it, and the result says so (``stalled``), with both streams.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass

# With no output for this long a child is hung; a slow compile on a loaded 2-core machine prints
# nothing for at most a few minutes.
STALL_S = float(os.environ.get("WALKERJAX_TEST_STALL_S", 300))


@dataclass
class Watched:
    returncode: int
    stdout: str
    stderr: str
    stalled: bool            # killed after STALL_S seconds without output
    seconds: float

    def report(self) -> str:
        what = f"no output for {STALL_S:.0f} s (hung)" if self.stalled else f"rc {self.returncode}"
        return f"subprocess {what}\nstdout:\n{self.stdout[-4000:]}\nstderr:\n{self.stderr[-8000:]}"


def run_watched(args: list[str], stall_s: float = STALL_S, **popen_kw) -> Watched:
    """Runs ``args`` to the end, killing it only when neither stream has printed a line for
    ``stall_s`` seconds."""
    t0 = time.monotonic()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **popen_kw)
    last = [time.monotonic()]
    streams = {"stdout": [], "stderr": []}

    def pump(stream, lines):
        for line in stream:
            lines.append(line)
            last[0] = time.monotonic()

    pumps = [threading.Thread(target=pump, args=(getattr(proc, n), lines), daemon=True)
             for n, lines in streams.items()]
    for t in pumps:
        t.start()
    stalled = False
    while proc.poll() is None:
        if time.monotonic() - last[0] > stall_s:
            stalled = True
            proc.send_signal(signal.SIGUSR1)        # faulthandler: the child's stacks to stderr
            time.sleep(2.0)
            proc.kill()
            break
        time.sleep(0.2)
    proc.wait()
    for t in pumps:
        t.join(timeout=5)
    return Watched(proc.returncode, "".join(streams["stdout"]), "".join(streams["stderr"]),
                   stalled, time.monotonic() - t0)
