"""Signs of life while compiling: a start line, a heartbeat during a long compile, the time."""

from __future__ import annotations

import importlib
import time
import types

train_mod = importlib.import_module("walkerjax.train")     # the package exports train()


def test_compile_logs_start_heartbeat_and_time(monkeypatch):
    monkeypatch.setattr(train_mod, "_PROGRAMS", {})
    program = types.SimpleNamespace(config=types.SimpleNamespace(program_key=lambda: ("toy",),
                                                                 env="passive_walker"))

    class SlowJit:
        def __init__(self, fn):
            self.fn = fn

        def lower(self, *args):
            return types.SimpleNamespace(compile=lambda: time.sleep(0.35) or "compiled")

    monkeypatch.setattr(train_mod.jax, "jit", SlowJit)
    lines = []
    compiled, seconds = train_mod.compile_once(program, lambda x: x, 1.0, name="toy program",
                                           log=lines.append, heartbeat_s=0.1)
    assert compiled == "compiled" and seconds >= 0.35
    assert lines[0] == "compiling the toy program..."
    assert any(ln.startswith("still compiling the toy program (") for ln in lines[1:-1]), lines
    assert lines[-1] == f"compiling the toy program: done in {seconds:.1f} s"
    n = len(lines)
    time.sleep(0.25)
    assert len(lines) == n                 # the heartbeat stopped with the compile
    # the same static key and argument types again: the compiled program, nothing compiled
    assert train_mod.compile_once(program, lambda x: x, 2.0, name="toy program",
                              log=lines.append) == ("compiled", 0.0)
    assert lines[-1] == "reusing the compiled toy program (same static configuration)"
    monkeypatch.setattr(train_mod.jax, "jit", None)   # a compile would now fail
    assert train_mod.compile_once(program, lambda x: x, 3.0, name="toy program")[0] == "compiled"


def test_a_name_registered_again_is_compiled_again(monkeypatch):
    """A program compiled for one registration of an env name never serves a later one."""
    import walkerjax.envs as we
    monkeypatch.setattr(train_mod, "_PROGRAMS", {})
    monkeypatch.setattr(we, "_REGISTRY", {})
    monkeypatch.setattr(we, "_GENERATION", {})
    compiles = []

    class CountingJit:
        def __init__(self, fn):
            self.fn = fn

        def lower(self, *args):
            compiles.append(self.fn)
            return types.SimpleNamespace(compile=lambda: f"compiled {len(compiles)}")

    monkeypatch.setattr(train_mod.jax, "jit", CountingJit)
    program = types.SimpleNamespace(config=types.SimpleNamespace(program_key=lambda: ("toy",),
                                                                 env="toy"))
    we.register("toy", object, 1.0)
    assert train_mod.compile_once(program, abs, 1.0)[0] == "compiled 1"
    assert train_mod.compile_once(program, abs, 1.0)[0] == "compiled 1"      # reused
    we.register("toy", object, 2.0)                                      # another env, same name
    assert train_mod.compile_once(program, abs, 1.0)[0] == "compiled 2"
    assert len(compiles) == 2


def test_the_init_program_and_the_training_step_trace_the_env_reset_once(monkeypatch):
    """The auto-reset wrapper jits the env's reset once, so a process that traces the first
    episodes (init program) and then the step's fresh episodes (training segment) traces MJX's
    reset once, not twice (about a fifth of a cached start's tracing)."""
    import jax

    from walkerjax.envs import make_env, step_batch
    from walkerjax.envs.passive_walker import PassiveWalker

    calls = []
    reset = PassiveWalker.reset
    monkeypatch.setattr(PassiveWalker, "reset", lambda self, key: calls.append(1) or reset(self, key))
    env = make_env("passive_walker", backend="jax")
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    states = jax.eval_shape(jax.vmap(env.reset), keys)               # the init program's trace
    actions = jax.numpy.zeros((4, env.action_size))
    jax.eval_shape(lambda s, a: step_batch(env, s, a), states, actions)   # the segment's
    assert len(calls) == 1
