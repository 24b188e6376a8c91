"""``backend="mujoco"``: native C MuJoCo for the physics, called from the compiled program.

The env code above the physics (observations, rewards, terminations, resets, experts) is the same
for every backend: it reads a small physics-state interface from ``State.pipeline_state``:

* the state: ``qpos``, ``qvel``, ``act``, ``time``, ``ctrl`` (and ``qacc_warmstart``, the
  solver's warm start, which MuJoCo carries from step to step), and the mocap bodies' poses
  ``mocap_pos`` / ``mocap_quat`` (inputs the env sets, e.g. BipedalWalker's contact slots);
* the derived quantities an env declares in ``MjxEnv.derived_fields`` (e.g. ``"xpos"``,
  ``"geom_xpos"``), as MJX leaves them after ``mjx.step``: computed by the forward pass at the
  start of the last physics step (before its integration);
* ``replace(**fields)`` and ``where(done, other)`` (``other`` where ``done``), as ``mjx.Data``.

This backend and MJX-JAX fill it with :class:`walkerjax.envs.base.PhysicsState`, a pytree of
exactly those arrays (MuJoCo Warp with its ``mjx.Data``). Reading another field raises
``AttributeError`` naming the fields there are.

One physics step of a control step is one :func:`jax.pure_callback` for the whole batch: under
``vmap`` (envs, and a sweep's jobs x envs) the callback is batched with
``vmap_method="broadcast_all"``, so it receives ``(..., nq)`` arrays whose leading axes it
flattens into one batch. The host side writes that state into the rows of a
``mujoco.batch.Batch`` (non-persistent: no MjData survives between calls, only the rows, which
are overwritten from the program's arrays at every call), steps ``n_substeps`` physics steps on
MuJoCo's thread pool, and returns the new state. The program's arrays are therefore the source
of truth: the callback is a pure function of its inputs, deterministic for any thread count
(every simulation runs on one thread from its own row). The state crosses the boundary in the
program's float dtype (float32 by default), so it is rounded to float32 once per control step
(MJX rounds every operation); MuJoCo integrates in float64 within the control step.

Per-step model values: an env that changes model fields per env and step (BipedalWalker's motor
torque caps and joint-limit ranges) lists them in ``MjxEnv.native_model_fields`` and passes the
changed MJX model to ``physics_step(model=...)`` as on the MJX backends; those fields travel in the
callback's packed input and are written into the batch's per-simulation copies
(``mujoco.batch.Batch.expand``). A change to any other field of ``model`` is refused when the
program is traced (the native physics would not see it).

Blow-ups: a simulation whose step MuJoCo flags as unstable (a bad position, velocity or
acceleration warning, after which C MuJoCo silently resets that simulation to the model's
reference pose) comes back as NaN, so the env's own non-finite check (or the auto-reset
wrapper's) sees it as it sees an MJX blow-up.

Per-substep hooks (``on_substep``, e.g. the passive walker's FSM expert, which must see every
physics step's foot heights): the host then records ``qpos``, ``qvel`` (``act``) and the derived
fields after every substep (``Batch.rollout``) and the hook runs in JAX over the recorded
substeps after the callback returns. That is exact because the control is held across the
substeps, so nothing the hook computes can act back on the physics within the control step. It
costs the recording ((n_substeps - 1) more copies of those fields) and a short ``lax.scan``.

Reset: ``make_data(qpos, qvel)`` computes the declared derived fields with ``mjx.kinematics``
(pure JAX, no callback): the auto-reset wrapper builds a fresh reset state at every control step,
and this keeps that to one callback per control step. Only the kinematics the env reads survive
XLA's dead-code elimination (go1 reads none at reset).

Threads: ``threads=0`` uses every CPU this process may run on (``os.sched_getaffinity``).
:func:`threads_in_use` lists the thread counts of the native envs built in this process; it is
recorded in ``run_info.json``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from typing import Any, Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from walkerjax.envs.base import STATE_FIELDS, PhysicsState, untracked_state_size

# the warnings after which mj_step resets a simulation (mj_checkPos / mj_checkVel / mj_checkAcc)
_RESET_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                   mujoco.mjtWarning.mjWARN_BADQACC)
_STEPPED = ("qpos", "qvel", "act", "time", "qacc_warmstart")   # what a physics step changes
DERIVED_FIELDS = ("xpos", "xquat", "geom_xpos", "site_xpos")   # what make_data can fill by kinematics
_THREADS_IN_USE: set[int] = set()


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not Linux
        return os.cpu_count() or 1


def cpu_name() -> str:
    """The CPU model (from /proc/cpuinfo), else ``platform.processor()``."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform
    return platform.processor() or "unknown"


def resolve_threads(threads: int) -> int:
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"mujoco_threads must be an integer >= 0 (0: all CPUs), got {threads!r}")
    return threads or available_cpus()


def threads_in_use() -> list[int]:
    """Thread counts of the native-MuJoCo physics built in this process (empty: none)."""
    return sorted(_THREADS_IN_USE)


class NativePhysics:
    """Host side and JAX side of the native physics for one model (see the module docstring)."""

    def __init__(self, mj_model: mujoco.MjModel, mjx_model: Any, n_substeps: int,
                 derived_fields: tuple[str, ...], threads: int = 0,
                 model_fields: tuple[str, ...] = ()):
        unknown = sorted(set(derived_fields) - set(DERIVED_FIELDS))
        if unknown:
            raise ValueError(f"derived fields {unknown} are not supported by backend='mujoco'; "
                             f"supported: {DERIVED_FIELDS}")
        m = mj_model
        # Everything the step depends on must travel with the program's state: refuse models
        # whose full physics state holds more than time, qpos, qvel and act (userdata, plugin
        # state, actuator history); mocap poses travel as inputs.
        extra = untracked_state_size(m)
        if extra:
            raise ValueError(f"backend='mujoco' carries time, qpos, qvel and act only; this model's "
                             f"physics state has {extra} more numbers (userdata, plugins, "
                             "history)")
        unknown = [f for f in model_fields if not isinstance(getattr(mj_model, f, None), np.ndarray)]
        if unknown:
            raise ValueError(f"model fields {unknown} are not array fields of MjModel")
        self.mj_model = m
        self.mjx_model = mjx_model
        self.n_substeps = int(n_substeps)
        self.derived_fields = tuple(derived_fields)
        self.model_fields = tuple(model_fields)
        self._model_shapes = {f: getattr(m, f).shape for f in self.model_fields}
        self.threads = resolve_threads(threads)
        _THREADS_IN_USE.add(self.threads)
        self._batches: dict[int, tuple] = {}
        self._lock = threading.Lock()
        d = mujoco.MjData(m)
        self._derived_shapes = {f: getattr(d, f).shape for f in self.derived_fields}
        self._state_shapes = {"qpos": (m.nq,), "qvel": (m.nv,), "act": (m.na,), "time": (),
                              "ctrl": (m.nu,), "qacc_warmstart": (m.nv,),
                              "mocap_pos": (m.nmocap, 3), "mocap_quat": (m.nmocap, 4)}
        self._mocap0 = (d.mocap_pos.copy(), d.mocap_quat.copy())
        # the packed callback input: the state, the control, then the per-step model values
        self._inputs = [(f, self._state_shapes[f]) for f in (*_STEPPED, "mocap_pos",
                                                            "mocap_quat", "ctrl")]
        self._inputs += list(self._model_shapes.items())

    # --- JAX side ------------------------------------------------------------------------------
    def make_data(self, qpos: jax.Array, qvel: jax.Array, forward: bool = True) -> PhysicsState:
        m = self.mj_model
        dtype = jnp.result_type(float)
        qpos, qvel = jnp.asarray(qpos, dtype), jnp.asarray(qvel, dtype)
        derived = {}
        if self.derived_fields:
            if forward:
                d = mjx.kinematics(self.mjx_model, mjx.make_data(self.mjx_model).replace(qpos=qpos))
                derived = {f: getattr(d, f).astype(dtype) for f in self.derived_fields}
            else:
                derived = {f: jnp.zeros(s, dtype) for f, s in self._derived_shapes.items()}
        return PhysicsState(qpos=qpos, qvel=qvel, act=jnp.zeros(m.na, dtype),
                            time=jnp.zeros((), dtype), ctrl=jnp.zeros(m.nu, dtype),
                            qacc_warmstart=jnp.zeros(m.nv, dtype),
                            mocap_pos=jnp.asarray(self._mocap0[0], dtype),
                            mocap_quat=jnp.asarray(self._mocap0[1], dtype), derived=derived)

    def _layout(self, record: bool) -> list[tuple[str, tuple[int, ...]]]:
        """(name, per-env shape) of the packed callback output, in order."""
        S = self.n_substeps
        out = [(f, self._state_shapes[f]) for f in _STEPPED]
        out += [(f, self._derived_shapes[f]) for f in self.derived_fields]
        if record:
            out += [("sub_" + f, (S, *self._state_shapes[f])) for f in ("qpos", "qvel", "act")]
            out += [("sub_" + f, (S, *self._derived_shapes[f])) for f in self.derived_fields]
        return out

    def step(self, data: PhysicsState, ctrl: jax.Array,
             on_substep: Callable[[Any, Any], Any] | None = None, carry: Any = None,
             model: Any = None):
        """``n_substeps`` physics steps with ``ctrl`` held: one callback (batched under vmap).

        ``model``: an MJX model whose ``model_fields`` hold this step's values (see the module
        docstring). The state goes in as one packed vector per env and comes back as one (a
        pure_callback pays per operand: about 40 us each on a 2-core CPU, against 100 us for the
        call)."""
        record = on_substep is not None
        dtype = data.qpos.dtype
        ctrl = jnp.asarray(ctrl, dtype)
        S = self.n_substeps
        values = dict(self._model_values(model), ctrl=ctrl)
        packed_in = jnp.concatenate([
            jnp.ravel(values[f] if f in values else getattr(data, f)).astype(dtype)
            for f, _ in self._inputs])
        layout = self._layout(record)
        size = sum(math.prod(shape) for _, shape in layout)
        flat = jax.pure_callback(lambda x: self._host_step(record, x),
                                 jax.ShapeDtypeStruct((size,), dtype), packed_in,
                                 vmap_method="broadcast_all")
        out, off = {}, 0
        for name, shape in layout:
            n = math.prod(shape)
            out[name] = flat[off:off + n].reshape(shape)
            off += n
        new = PhysicsState(qpos=out["qpos"], qvel=out["qvel"], act=out["act"], time=out["time"],
                           ctrl=ctrl, qacc_warmstart=out["qacc_warmstart"],
                           mocap_pos=data.mocap_pos, mocap_quat=data.mocap_quat,
                           derived={f: out[f] for f in self.derived_fields})
        if record:
            dt = jnp.asarray(self.mj_model.opt.timestep, dtype)

            def body(c, k):
                view = new.replace(qpos=out["sub_qpos"][k], qvel=out["sub_qvel"][k],
                                   act=out["sub_act"][k], time=data.time + (k + 1) * dt,
                                   derived={f: out["sub_" + f][k] for f in self.derived_fields})
                return on_substep(view, c), None

            carry, _ = jax.lax.scan(body, carry, jnp.arange(S))
        return new, carry

    def _model_values(self, model: Any) -> dict:
        """This step's values of ``model_fields`` from ``model`` (None: the env's own model),
        after checking that ``model`` changes no other field."""
        base = self.mjx_model
        if model is None:
            return {f: jnp.asarray(getattr(self.mj_model, f)) for f in self.model_fields}
        if not self.model_fields:
            raise ValueError("this env passes a per-step model to backend='mujoco' but lists no "
                             "MjxEnv.native_model_fields; list the fields it changes")
        for f in dataclasses.fields(base):
            if f.name in self.model_fields:
                continue
            mine, theirs = jax.tree.leaves(getattr(base, f.name)), jax.tree.leaves(getattr(model, f.name))
            if len(mine) != len(theirs) or any(a is not b for a, b in zip(mine, theirs)):
                raise ValueError(f"the per-step model changes {f.name!r}, which backend='mujoco' "
                                 f"does not pass on (it passes {list(self.model_fields)}); add it "
                                 "to the env's native_model_fields or use backend='jax'")
        return {f: getattr(model, f) for f in self.model_fields}

    # --- host side -----------------------------------------------------------------------------
    def _batch(self, n: int):
        entry = self._batches.get(n)
        if entry is None:
            import mujoco.batch as mjbatch
            b = mjbatch.Batch(self.mj_model, n, nthread=self.threads)
            views = {f: b.bind(f) for f in (*STATE_FIELDS, *self.derived_fields)}
            views.update({f: b.expand(f) for f in self.model_fields})
            entry = self._batches[n] = (b, views)
        return entry

    def _host_step(self, record: bool, packed):
        """Host side of :meth:`step`: ``packed`` is (..., the packed inputs of ``_inputs``)."""
        m = self.mj_model
        packed = np.asarray(packed)
        lead = packed.shape[:-1]
        n = math.prod(lead)
        x = packed.reshape(n, -1)
        layout = self._layout(record)
        out = np.empty((n, sum(math.prod(shape) for _, shape in layout)), packed.dtype)
        bad = [int(w) for w in _RESET_WARNINGS]
        with self._lock:
            b, v = self._batch(n)
            off = 0
            for f, shape in self._inputs:
                k = math.prod(shape)
                if k:
                    v[f][:] = x[:, off:off + k].reshape(v[f].shape)
                off += k
            warned = b.warning[:, bad, 1].copy()
            rec = {}
            if record:
                fields = ("qpos", "qvel", *(("act",) if m.na else ()), *self.derived_fields)
                rec = b.rollout(self.n_substeps, record=fields)
            else:
                b.step(nstep=self.n_substeps)
            off = 0
            for name, shape in layout:
                k = math.prod(shape)
                if k:
                    src = rec[name[4:]] if name.startswith("sub_") else v[name]
                    out[:, off:off + k] = src.reshape(n, k)
                off += k
            out[np.any(b.warning[:, bad, 1] != warned, axis=1)] = np.nan   # reset by MuJoCo: a blow-up
        return out.reshape(*lead, out.shape[-1])
