"""Brax-style functional environment API on MuJoCo MJX.

An environment is a pair of pure functions ``reset(key) -> State`` and ``step(state, action) -> State``
acting on ONE environment; batch them with ``jax.vmap`` (see :class:`walkerjax.envs.wrappers.VmapWrapper`).
Field names follow Brax (``pipeline_state``, ``obs``, ``reward``, ``done``, ``metrics``, ``info``) so
code written against Brax / MuJoCo Playground environments reads the same here.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

BACKENDS = ("jax", "warp")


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
    """Interface every walkerjax environment (and wrapper) implements."""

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


class MjxEnv(Env):
    """Base class: holds the MuJoCo model, its MJX copy and the physics backend.

    ``n_substeps`` physics steps run per control step (control decimation); the control is held
    constant across them. ``backend`` selects MJX's implementation: ``"jax"`` (pure JAX, any
    device, differentiable) or ``"warp"`` (MuJoCo Warp through MJX's FFI; CUDA or the Warp CPU device).
    """

    def __init__(self, mj_model: mujoco.MjModel, n_substeps: int, backend: str = "jax",
                 naconmax_per_env: int | None = None, njmax: int | None = None,
                 warp_worlds: int = 1024):
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} is not supported; choose one of {BACKENDS}")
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
        self.mjx_model = mjx.put_model(mj_model, impl=backend, device=jax.local_devices()[0])
        if backend == "warp":
            # Warp's printf on solver-iteration overflow is noise for our deliberately few iterations.
            self.mjx_model = self.mjx_model.tree_replace({"opt._impl.warn_overflow": 0})

    # --- physics -----------------------------------------------------------------------------
    def make_data(self, qpos: jax.Array, qvel: jax.Array, forward: bool = True) -> Any:
        """Fresh MJX data at (qpos, qvel); with ``forward`` its derived quantities are computed
        (``mjx.forward``), else they are left for the next ``mjx.step`` to compute."""
        if self.backend == "warp":
            kw = {}
            if self._naconmax_per_env is not None:
                kw["naconmax"] = self._naconmax_per_env * self.warp_worlds
            if self._njmax is not None:
                kw["njmax"] = self._njmax
            data = mjx.make_data(self.mj_model, impl="warp", **kw)
        else:
            data = mjx.make_data(self.mjx_model)
        data = data.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros(self.mj_model.nu))
        return mjx.forward(self.mjx_model, data) if forward else data

    def physics_step(self, data: Any, ctrl: jax.Array,
                     on_substep: Callable[[Any, Any], Any] | None = None, carry: Any = None,
                     model: Any = None):
        """Run ``n_substeps`` physics steps with ``ctrl`` held.

        ``on_substep(data, carry) -> carry`` is evaluated after every physics step (e.g. to track
        an event-driven controller's state). ``model`` replaces the env's MJX model for this step
        (per-env, per-step model values such as motor torque caps).
        """
        model = self.mjx_model if model is None else model
        data = data.replace(ctrl=ctrl)

        def body(c, _):
            d, cc = c
            d = mjx.step(model, d)
            if on_substep is not None:
                cc = on_substep(d, cc)
            return (d, cc), None

        (data, carry), _ = jax.lax.scan(body, (data, carry), None, length=self.n_substeps)
        return data, carry

    @property
    def dt(self) -> float:
        return float(self.mj_model.opt.timestep) * self.n_substeps
