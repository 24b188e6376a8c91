"""Signs of life while compiling: a start line, a heartbeat during a long compile, the time."""

from __future__ import annotations

import importlib
import time
import types

train_mod = importlib.import_module("walkerjax.train")     # the package exports train()


def test_compile_logs_start_heartbeat_and_time(monkeypatch):
    class SlowJit:
        def __init__(self, fn):
            self.fn = fn

        def lower(self, *args):
            return types.SimpleNamespace(compile=lambda: time.sleep(0.35) or "compiled")

    monkeypatch.setattr(train_mod.jax, "jit", SlowJit)
    lines = []
    compiled, seconds = train_mod._compile(lambda x: x, 1.0, name="toy program", log=lines.append,
                                           heartbeat_s=0.1)
    assert compiled == "compiled" and seconds >= 0.35
    assert lines[0] == "compiling the toy program..."
    assert any(ln.startswith("still compiling the toy program (") for ln in lines[1:-1]), lines
    assert lines[-1] == f"compiling the toy program: done in {seconds:.1f} s"
    n = len(lines)
    time.sleep(0.25)
    assert len(lines) == n                 # the heartbeat stopped with the compile
