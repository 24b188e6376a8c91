"""Brax-style functional environment API on MuJoCo MJX (and native MuJoCo).

An environment is a pair of pure functions ``reset(key) -> State`` and ``step(state, action) -> State``
acting on ONE environment; batch them with ``jax.vmap`` (see :class:`walkerjax.envs.wrappers.VmapWrapper`).
Field names follow Brax (``pipeline_state``, ``obs``, ``reward``, ``done``, ``metrics``, ``info``), so
Brax's trainers run walkerjax envs; Brax and MuJoCo Playground envs (Playground's state holds
``data``) run in walkerjax through :mod:`walkerjax.envs.foreign`.

Physics backends (``BACKENDS``): ``"jax"`` and ``"warp"`` are MJX's implementations;
``"mujoco"`` is native C MuJoCo on a CPU thread pool, called from the compiled program.
``pipeline_state`` is a :class:`PhysicsState` on "jax" and "mujoco" and an ``mjx.Data`` on
"warp". Env code reads only the interface all provide
(see :mod:`walkerjax.envs.native`): qpos, qvel, act, time, ctrl, the derived fields the env
lists in ``derived_fields``, ``replace`` and ``where``.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

BACKENDS = ("jax", "warp", "mujoco")


# What a physics step starts from: MuJoCo's state, its solver warm start, the inputs the env sets.
STATE_FIELDS = ("qpos", "qvel", "act", "time", "ctrl", "qacc_warmstart", "mocap_pos", "mocap_quat")
# Inputs that MJX-JAX carries too (in PhysicsState.derived): applied forces an env may set.
APPLIED_FIELDS = ("qfrc_applied", "xfrc_applied")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PhysicsState:
    """The physics state of one env (or a batch, with leading axes) that ``State.pipeline_state``
    holds under ``backend="jax"`` and ``"mujoco"``: what the next physics step starts from
    (:data:`STATE_FIELDS`) and the env's ``MjxEnv.derived_fields`` (on MJX-JAX also
    :data:`APPLIED_FIELDS`), nothing else.

    ``derived`` maps the env's declared derived fields to arrays; they read as attributes
    (``state.xpos``) like the state fields."""

    qpos: jax.Array
    qvel: jax.Array
    act: jax.Array
    time: jax.Array
    ctrl: jax.Array
    qacc_warmstart: jax.Array
    mocap_pos: jax.Array
    mocap_quat: jax.Array
    derived: dict = dataclasses.field(default_factory=dict)

    def __getattr__(self, name):   # only reached when normal attribute lookup fails
        derived = self.__dict__.get("derived", {})
        if name in derived:
            return derived[name]
        raise AttributeError(
            f"{name!r} is not part of the physics state an env carries between steps; it has "
            f"{', '.join(STATE_FIELDS + tuple(derived))} (an env lists the derived fields it "
            f"reads in MjxEnv.derived_fields)")

    def replace(self, **changes) -> "PhysicsState":
        derived = dict(self.derived)
        own = {}
        for k, v in changes.items():
            if k in STATE_FIELDS or k == "derived":
                own[k] = v
            elif k in derived:
                derived[k] = v
            else:
                raise AttributeError(f"cannot replace {k!r}: not a field of the physics state")
        return dataclasses.replace(self, **{"derived": derived, **own})

    def where(self, done: jax.Array, other: "PhysicsState") -> "PhysicsState":
        """``other`` where ``done`` (a scalar inside vmap), else ``self`` (as ``mjx.Data.where``)."""
        return jax.tree.map(lambda x, y: jnp.where(done, x, y), other, self)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """Environment state pytree.

    ``pipeline_state`` is the MJX ``Data``; ``done`` is 1.0 when the episode ended at this step
    (termination or truncation); ``info["truncation"]`` is 1.0 when it ended by the time limit only.
    """

    pipeline_state: Any
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)

    def replace(self, **changes) -> "State":
        return dataclasses.replace(self, **changes)


class Env:
    """The env protocol that training and evaluation rely on (Brax's ``reset``/``step`` on a
    :class:`State` pytree), implemented by every walkerjax env and wrapper.

    Required: :meth:`reset`, :meth:`step`, :attr:`observation_size`, :attr:`action_size`,
    :attr:`dt`, :attr:`unwrapped`, and :attr:`metric_names`, the ``State.metrics`` keys that
    reset and step report (``x_position`` at least: distances). ``step`` returns every key of
    ``state.metrics`` and ``state.info`` it was given (it updates them, as Brax's envs do), so
    wrappers, walkerjax's or Brax's, may add their own. The capabilities named in
    :data:`CAPABILITIES` are optional: each is ``None`` (absent) here, for an env to define;
    wrappers read them from the raw env. :func:`check_protocol` checks an env against all of it
    before anything compiles.
    """

    metric_names: tuple[str, ...] = ("x_position", "forward_velocity")
    # State.info keys holding one number per env whose mean over the envs is a training metric,
    # shown on the progress lines too (e.g. a per-env curriculum's level).
    info_metrics: tuple[str, ...] = ()
    expert_action: Callable[[State], jax.Array] | None = None
    foot_heights: Callable[[Any], jax.Array] | None = None
    foot_contact: Callable[[Any], jax.Array] | None = None
    foot_contact_height: float | None = None
    state_foot_contact: Callable[[State], jax.Array] | None = None
    # (key, the State its last episode ended in) -> the next episode's first State, for an env
    # whose episodes depend on the ones before (a per-env terrain curriculum); the auto-reset
    # wrapper uses it in place of reset (wrappers.reset_after).
    reset_after: Callable[[jax.Array, State], State] | None = None
    # True where reset costs about as much as a step: the auto-reset wrapper then builds fresh
    # episodes only at steps where one ended (AutoResetWrapper.step_batch), at some compile time.
    costly_reset: bool = False

    def reset(self, key: jax.Array) -> State:
        raise NotImplementedError

    def step(self, state: State, action: jax.Array) -> State:
        raise NotImplementedError

    @property
    def observation_size(self) -> int:
        raise NotImplementedError

    @property
    def action_size(self) -> int:
        raise NotImplementedError

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        raise NotImplementedError

    @property
    def unwrapped(self) -> "Env":
        return self


# What any env, walkerjax's or a foreign one (walkerjax.envs.foreign), must have to be stepped.
STEPPING_MEMBERS = ("reset", "step", "observation_size", "action_size", "dt")

# Optional capabilities of a raw env, and what each must be when present (not None):
CAPABILITIES = {
    "expert_action": "a method State -> action (a built-in expert: behaviour cloning, imitation, "
                     "'walkerjax expert')",
    "foot_heights": "a method physics data -> (F,) foot heights [m] (gait figures, contacts)",
    "foot_contact": "a method physics data -> (F,) foot-ground contact, nonzero = contact",
    "foot_contact_height": "a number: foot height [m] below which a foot touches the ground "
                           "(contacts from foot_heights when there is no foot_contact)",
    "state_foot_contact": "a method State -> (F,) contact (from the whole State, e.g. the obs)",
    "reset_after": "a method (key, State) -> State: the first state of the episode after the one "
                   "that ended in State (a curriculum that follows each env's episodes)",
}


def check_protocol(env: Env) -> Env:
    """Raises ``TypeError`` naming what ``env`` lacks of the :class:`Env` protocol (required
    members, :data:`CAPABILITIES` of the wrong kind, ``metric_names`` or ``info_metrics`` that
    are not tuples of strings);
    returns ``env``."""
    raw = getattr(env, "unwrapped", None)
    name = type(raw if raw is not None else env).__name__
    missing = [m for m in (*STEPPING_MEMBERS, "unwrapped") if not hasattr(env, m)]
    if missing or not isinstance(raw, Env):
        raise TypeError(f"env {name} does not implement walkerjax.envs.base.Env: "
                        f"{'missing ' + ', '.join(missing) if missing else 'unwrapped is not an Env'}")
    for size in ("observation_size", "action_size"):
        if not (isinstance(getattr(env, size), int) and getattr(env, size) >= 1):
            raise TypeError(f"env {name}: {size} must be a positive int, got {getattr(env, size)!r}")
    if not float(env.dt) > 0:
        raise TypeError(f"env {name}: dt must be > 0 s, got {env.dt!r}")
    for cap, what in CAPABILITIES.items():
        v = getattr(raw, cap, None)
        if cap == "foot_contact_height":
            ok = v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)
        else:
            ok = v is None or callable(v)
        if not ok:
            raise TypeError(f"env {name}: {cap}={v!r} must be None (absent) or {what}")
    for attr, what in (("metric_names", "State.metrics"), ("info_metrics", "State.info")):
        names = getattr(raw, attr, ())
        if not (isinstance(names, tuple) and all(isinstance(n, str) for n in names)):
            raise TypeError(f"env {name}: {attr} must be a tuple of {what} keys, got {names!r}")
    return env


def untracked_state_size(m: mujoco.MjModel) -> int:
    """Numbers in ``m``'s full physics state beyond time, qpos, qvel and act (userdata, plugin
    state, actuator history), which :class:`PhysicsState` does not carry."""
    return mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS) - (1 + m.nq + m.nv + m.na)


WARP_GRAPH_MODE_VAR = "WALKERJAX_WARP_GRAPH_MODE"


def warp_graph_mode_name() -> str:
    """``$WALKERJAX_WARP_GRAPH_MODE`` as a mode name (stripped, upper case; "" when unset)."""
    return os.environ.get(WARP_GRAPH_MODE_VAR, "").strip().upper()


def warp_graph_mode():
    """MuJoCo Warp's CUDA-graph mode from ``$WALKERJAX_WARP_GRAPH_MODE`` (a
    ``warp.JaxCallableGraphMode`` name: NONE, JAX, WARP, WARP_STAGED, WARP_STAGED_EX), or None
    for MJX's default (WARP on CUDA, JAX on the CPU). NONE is what lets several jobs share the
    worlds on CUDA (``walkerjax.sweep``); also ``benchmarks/warp_gpu_check.py --graph-mode``."""
    name = warp_graph_mode_name()
    if not name:
        return None
    from mujoco.mjx.warp import types as warp_types
    modes = list(warp_types.GraphMode.__members__)
    if name not in modes:
        raise ValueError(f"{WARP_GRAPH_MODE_VAR}={name!r} is not a Warp graph mode; use one of "
                         f"{', '.join(modes)}, or unset it for MJX's default")
    return getattr(warp_types.GraphMode, name)


class MjxEnv(Env):
    """Base class: holds the MuJoCo model, its MJX copy and the physics backend.

    ``n_substeps`` physics steps run per control step (control decimation); the control is held
    constant across them. ``backend`` selects the physics: MJX's ``"jax"`` (pure JAX, any
    device, differentiable) or ``"warp"`` (MuJoCo Warp through MJX's FFI; CUDA or the Warp CPU
    device), or ``"mujoco"`` (native C MuJoCo on ``mujoco_threads`` CPU threads, 0: all; for
    subclasses that set ``supports_native``).

    ``derived_fields``: the MJX data fields beyond the state (qpos, qvel, act, time, ctrl, mocap
    poses) that the env reads from ``pipeline_state``. On ``"jax"`` and ``"mujoco"``,
    ``pipeline_state`` is a :class:`PhysicsState` of the state and those fields only (on
    MJX-JAX also the applied forces, :data:`APPLIED_FIELDS`, which an env may set): carrying
    the whole ``mjx.Data`` from step to step would make XLA compute and copy every field of it at
    every physics step (on MJX-JAX the passive walker's physics loop ran 1.36x faster without
    them on a 2-core CPU, on the same trajectory bit for bit; ``benchmarks/carried_state.py``).
    MuJoCo Warp keeps its ``mjx.Data``.
    ``native_model_fields``: the model fields an env changes per env and step through
    ``physics_step(model=...)``; the native backend passes exactly those on.
    """

    derived_fields: tuple[str, ...] = ()
    supports_native = False
    native_model_fields: tuple[str, ...] = ()   # model fields changed per step (model=...)
    mjx_only_options: tuple[str, ...] = ()      # options that, when set, rule out "mujoco"

    def __init__(self, mj_model: mujoco.MjModel, n_substeps: int, backend: str = "jax",
                 naconmax_per_env: int | None = None, njmax: int | None = None,
                 warp_worlds: int = 1024, mujoco_threads: int = 0):
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} is not supported; choose one of {BACKENDS}")
        if backend == "mujoco" and not self.supports_native:
            raise ValueError(f"backend='mujoco' is not implemented for {type(self).__name__}; "
                             "use 'jax' or 'warp'")
        if n_substeps < 1:
            raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
        self.mj_model = mj_model
        self.backend = backend
        self.n_substeps = int(n_substeps)
        self._naconmax_per_env = naconmax_per_env
        self._njmax = njmax
        if warp_worlds < 1:
            raise ValueError(f"warp_worlds must be >= 1, got {warp_worlds}")
        self.warp_worlds = int(warp_worlds)
        # On this process's first device: with several hosts, jax.devices()[0] may belong to another.
        impl = "jax" if backend == "mujoco" else backend   # mujoco: kinematics at reset only
        mode = warp_graph_mode() if backend == "warp" else None
        kw = {} if mode is None else {"graph_mode": mode}   # (NONE is 0)
        self.mjx_model = mjx.put_model(mj_model, impl=impl, device=jax.local_devices()[0], **kw)
        from walkerjax.envs.native import NativePhysics, resolve_threads
        resolve_threads(mujoco_threads)   # checked on every backend, used on "mujoco"
        self.native = None
        if backend == "mujoco":
            self.native = NativePhysics(mj_model, self.mjx_model, self.n_substeps,
                                        self.derived_fields, mujoco_threads,
                                        self.native_model_fields)
        if backend == "warp":
            # Warp's printf on solver-iteration overflow is noise for our deliberately few iterations.
            self.mjx_model = self.mjx_model.tree_replace({"opt._impl.warn_overflow": 0})
        # MJX-JAX: the data a physics step starts from, all but STATE_FIELDS as make_data leaves
        # them; a model whose physics state holds more (userdata, plugins, history) keeps mjx.Data.
        self._blank = (mjx.make_data(self.mjx_model)
                       if backend == "jax" and not untracked_state_size(mj_model) else None)

    # --- physics -----------------------------------------------------------------------------
    def make_data(self, qpos: jax.Array, qvel: jax.Array, forward: bool = True) -> Any:
        """Fresh physics state at (qpos, qvel) (a :class:`PhysicsState`, on Warp an ``mjx.Data``);
        with ``forward`` its derived quantities are computed (``mjx.forward``; native backend:
        ``mjx.kinematics``), else they are left for the next ``mjx.step`` to compute."""
        if self.native is not None:
            return self.native.make_data(qpos, qvel, forward)
        if self.backend == "warp":
            kw = {}
            if self._naconmax_per_env is not None:
                kw["naconmax"] = self._naconmax_per_env * self.warp_worlds
            if self._njmax is not None:
                kw["njmax"] = self._njmax
            data = mjx.make_data(self.mj_model, impl="warp", **kw)
        else:
            data = mjx.make_data(self.mjx_model) if self._blank is None else self._blank
        data = data.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros(self.mj_model.nu))
        return self._carried(mjx.forward(self.mjx_model, data) if forward else data)

    def _carried(self, data: Any) -> Any:
        """What ``pipeline_state`` holds of an ``mjx.Data`` (see the class docstring)."""
        if self._blank is None:
            return data
        return PhysicsState(**{f: getattr(data, f) for f in STATE_FIELDS},
                            derived={f: getattr(data, f)
                                     for f in APPLIED_FIELDS + tuple(self.derived_fields)})

    def physics_step(self, data: Any, ctrl: jax.Array,
                     on_substep: Callable[[Any, Any], Any] | None = None, carry: Any = None,
                     model: Any = None):
        """Run ``n_substeps`` physics steps with ``ctrl`` held.

        ``on_substep(data, carry) -> carry`` is evaluated after every physics step (e.g. to track
        an event-driven controller's state). ``model`` replaces the env's MJX model for this step
        (per-env, per-step model values such as motor torque caps; on the native backend only
        its ``native_model_fields`` may differ from the env's model).
        Native backend: one batched host callback for all substeps (see
        :mod:`walkerjax.envs.native`); ``on_substep`` then runs over the recorded substeps.
        """
        if self.native is not None:
            return self.native.step(data, ctrl, on_substep, carry, model)
        model = self.mjx_model if model is None else model
        if self._blank is not None:
            data = self._blank.replace(**{f: getattr(data, f) for f in STATE_FIELDS + APPLIED_FIELDS})
        data = data.replace(ctrl=ctrl)

        def body(c, _):
            d, cc = c
            d = mjx.step(model, d)
            if on_substep is not None:
                cc = on_substep(d, cc)
            return (d, cc), None

        (data, carry), _ = jax.lax.scan(body, (data, carry), None, length=self.n_substeps)
        return self._carried(data), carry

    @property
    def dt(self) -> float:
        return float(self.mj_model.opt.timestep) * self.n_substeps

    @property
    def sys(self) -> Any:
        """The MJX model under Brax's name (``mjx_model``). Brax's domain randomisation
        (``ppo.train(randomization_fn=...)``) reads ``env.sys`` and swaps in a batched model
        while it traces ``reset`` and ``step``; setting ``sys`` sets ``mjx_model``, which the
        physics reads (MJX backends only: native MuJoCo steps ``mj_model``)."""
        return self.mjx_model

    @sys.setter
    def sys(self, model: Any) -> None:
        if self.native is not None:
            raise NotImplementedError("backend='mujoco' steps the native MuJoCo model, so a "
                                      "replaced env.sys (Brax's randomization_fn) would not "
                                      "reach the physics; use backend='jax'")
        self.mjx_model = model

    # Defined here, not on Env, so that Wrapper.__getattr__ forwards them to the raw env.
    @property
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 arrays of shape (observation_size,): unbounded unless an env
        overrides it."""
        high = np.full(self.observation_size, np.inf, np.float32)
        return -high, high

    @property
    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 arrays of shape (action_size,): walkerjax envs take actions in
        [-1, 1], mapped onto their actuators (values beyond are clipped)."""
        high = np.ones(self.action_size, np.float32)
        return -high, high

    @property
    def mujoco_threads(self) -> int | None:
        """Threads of the native backend's pool (None on the MJX backends)."""
        return None if self.native is None else self.native.threads
