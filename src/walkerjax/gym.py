"""Gymnasium adapters: walkerjax envs as a ``gymnasium.Env`` and a ``gymnasium.vector.VectorEnv``.

Importing this module registers ``walkerjax/PassiveWalker-v0``, ``walkerjax/BipedalWalker-v0``,
``walkerjax/BipedalWalkerHardcore-v0`` and ``walkerjax/Go1-v0`` (``gymnasium.make`` and
``gymnasium.make_vec``; keyword arguments go to :func:`walkerjax.make_env`). Gymnasium stays an
optional dependency: only this module imports it.

- :class:`GymEnv`: one env. Its state stays on the device; ``reset`` and ``step`` are jitted
  walkerjax calls, numpy in and out.
- :class:`GymVectorEnv`: ``num_envs`` envs batched with ``jax.vmap`` in one jitted call per step,
  with Gymnasium's default next-step autoreset (an env that ended at one step is reset by the
  next ``step``, which ignores its action and returns its first observation, reward 0 and both
  flags False); ``metadata["autoreset_mode"]`` says so.

Episode ends map walkerjax's ``done`` and ``info["truncation"]`` (the time limit of
:class:`~walkerjax.envs.wrappers.EpisodeWrapper`, set only when no termination ended the step):
``terminated = done and not truncation``, ``truncated = truncation``. The time limit is the
walkerjax env's own (BipedalWalker 1600 steps, hardcore 2000, as Gymnasium's); the specs carry no
``max_episode_steps``, so Gymnasium adds no ``TimeLimit`` on top. Change it with
``max_episode_steps`` (``make_vec``, direct construction; ``gymnasium.make`` takes that keyword
itself for a ``TimeLimit``, which can only end episodes sooner) or ``episode_seconds``.

``info`` holds the walkerjax env's metrics (``x_position``, ``forward_velocity``, ...); in the
vector env each with its all-True ``_name`` mask, as Gymnasium's vector infos have.

Seeding: ``reset(seed=s)`` starts from walkerjax's ``env.reset(jax.random.PRNGKey(s))``; env ``i``
of the vector env from ``PRNGKey(s + i)``, as ``SyncVectorEnv`` seeds its sub-envs ``s, s + 1,
...``. Resets without a seed and the vector env's autoresets draw their seeds from ``np_random``,
which ``reset(seed=...)`` seeds.
"""

from __future__ import annotations

import functools
import os
import tempfile
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from walkerjax.envs import make_env
from walkerjax.envs.base import Env, State
from walkerjax.envs.wrappers import EpisodeWrapper

# Gymnasium id (in the "walkerjax" namespace) -> walkerjax env name
ENV_IDS = {
    "walkerjax/PassiveWalker-v0": "passive_walker",
    "walkerjax/BipedalWalker-v0": "bipedal_walker",
    "walkerjax/BipedalWalkerHardcore-v0": "bipedal_walker_hardcore",
    "walkerjax/Go1-v0": "go1",
}
RENDER_MODES = ["rgb_array"]
_SEED_LIMIT = 2 ** 32    # jax.random.PRNGKey keeps the low 32 bits of a seed (without x64)


# --- pure helpers --------------------------------------------------------------------------------
def _build_env(env_name: str, max_episode_steps: int | None = None, **options) -> Env:
    """The walkerjax env behind the adapters: ``make_env`` without auto-reset (the adapters reset),
    its episode limit replaced by ``max_episode_steps`` control steps when given."""
    if max_episode_steps is not None:
        if (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer))
                or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer, got {max_episode_steps!r}")
        if "episode_seconds" in options:
            raise ValueError("give max_episode_steps or episode_seconds, not both")
    env = make_env(env_name, auto_reset=False, **options)
    return env if max_episode_steps is None else EpisodeWrapper(env.unwrapped, max_episode_steps)


def _spaces(env: Env) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one env, from its ``observation_bounds`` and
    ``action_bounds``."""
    return (spaces.Box(*env.observation_bounds, dtype=np.float32),
            spaces.Box(*env.action_bounds, dtype=np.float32))


def _check_reset(seed: Any, options: dict | None, count: int) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                             or not 0 <= seed <= _SEED_LIMIT - count):
        raise ValueError(f"seed must be None or an integer in [0, 2**32 - {count}] (JAX's PRNGKey "
                         f"takes 32 bits; {count} env(s) take seed, seed + 1, ...), got {seed!r}")
    if options:
        raise ValueError(f"walkerjax envs take no reset options, got {options!r}")


def _reset_seeds(seed: int | None, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count,) uint32 PRNGKey seeds: ``seed, seed + 1, ...``, or drawn from ``rng``."""
    if seed is None:
        return rng.integers(_SEED_LIMIT, size=count, dtype=np.uint32)
    return np.arange(seed, seed + count, dtype=np.uint32)


def _check_action(action: Any, shape: tuple[int, ...]) -> jax.Array:
    a = np.asarray(action, np.float32)
    if a.shape != shape:
        raise ValueError(f"expected an action array of shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"the action has NaN or inf entries: {a}")
    return jnp.asarray(a)


def _transition(state: State):
    """(obs, reward, terminated, truncated, metrics) of ``state`` as numpy arrays (one transfer)."""
    obs, reward, done, trunc, metrics = jax.device_get(
        (state.obs, state.reward, state.done, state.info["truncation"], state.metrics))
    truncated = np.asarray(trunc) > 0
    return (np.array(obs, np.float32), np.asarray(reward, np.float64),
            (np.asarray(done) > 0) & ~truncated, truncated, metrics)


def _frame(env: Env, qpos: np.ndarray, terrain: Any) -> np.ndarray:
    """HxWx3 uint8 image of one env at ``qpos``, drawn by :mod:`walkerjax.viz`: the BipedalWalker
    side view with the episode's ``terrain``, else the model's matplotlib stick figure. That
    renderer writes only files, so its frame makes a trip through a one-frame GIF (256 colours)."""
    from PIL import Image

    from walkerjax import viz   # matplotlib: imported on the first render only
    qpos = np.asarray(qpos, np.float64)[None]
    if viz.is_bipedal(env):
        return viz.render_bipedal_frames(qpos, terrain, env.dt)[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = viz.render_video(env, qpos, os.path.join(tmp, "frame.gif"), method="stick")
        with Image.open(path) as image:
            return np.asarray(image.convert("RGB"))


def _next_step_autoreset(env: Env, states: State, actions: jax.Array, reset_mask: jax.Array,
                         seeds: jax.Array) -> State:
    """One batched step in next-step autoreset mode: the envs in ``reset_mask`` (they ended at the
    previous step) restart from ``env.reset(PRNGKey(seed))`` instead of stepping."""
    stepped = jax.vmap(env.step)(states, actions)

    def restart(stepped):
        fresh = jax.vmap(lambda seed: env.reset(jax.random.PRNGKey(seed)))(seeds)
        return jax.vmap(_select)(reset_mask, fresh, stepped)

    return jax.lax.cond(jnp.any(reset_mask), restart, lambda s: s, stepped)


def _select(pick: jax.Array, a: State, b: State) -> State:
    """``a`` where ``pick`` else ``b``, for one env (``pipeline_state.where`` keeps the Warp
    backend's unbatched buffers)."""
    rest = jax.tree.map(lambda x, y: jnp.where(pick, x, y),
                        (a.obs, a.reward, a.done, a.metrics, a.info),
                        (b.obs, b.reward, b.done, b.metrics, b.info))
    return State(b.pipeline_state.where(pick, a.pipeline_state), *rest)


def _check_render_mode(render_mode: str | None) -> str | None:
    if render_mode not in (None, *RENDER_MODES):
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
    return render_mode


def _can_render(render_mode: str | None, state: State | None) -> bool:
    """False, with Gymnasium's warning, without a render mode; raises before the first reset."""
    if render_mode is None:
        gymnasium.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
        return False
    if state is None:
        raise RuntimeError("call reset() before render()")
    return True


# --- the adapters --------------------------------------------------------------------------------
class GymEnv(gymnasium.Env):
    """One walkerjax env as a ``gymnasium.Env`` (see the module docstring).

    ``env_name``: a :func:`walkerjax.envs.available` name; ``options``: its ``make_env`` keyword
    arguments. ``jax_env`` is the walkerjax env (episode limit, no auto-reset).
    """

    metadata = {"render_modes": RENDER_MODES}

    def __init__(self, env_name: str, *, render_mode: str | None = None,
                 max_episode_steps: int | None = None, **options):
        self.render_mode = _check_render_mode(render_mode)
        self.jax_env = _build_env(env_name, max_episode_steps, **options)
        self.observation_space, self.action_space = _spaces(self.jax_env)
        self.metadata = dict(self.metadata, render_fps=1.0 / self.jax_env.dt)
        self._reset = jax.jit(self.jax_env.reset)
        self._step = jax.jit(self.jax_env.step)
        self._state: State | None = None
        self._ended = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        _check_reset(seed, options, 1)
        super().reset(seed=seed)
        self._state = self._reset(jax.random.PRNGKey(_reset_seeds(seed, 1, self.np_random)[0]))
        self._ended = False
        obs, _, _, _, metrics = _transition(self._state)
        return obs, {k: float(v) for k, v in metrics.items()}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset()")
        self._state = self._step(self._state, _check_action(action, self.action_space.shape))
        obs, reward, terminated, truncated, metrics = _transition(self._state)
        self._ended = bool(terminated or truncated)
        return (obs, float(reward), bool(terminated), bool(truncated),
                {k: float(v) for k, v in metrics.items()})

    def render(self) -> np.ndarray | None:
        if not _can_render(self.render_mode, self._state):
            return None
        return _frame(self.jax_env, self._state.pipeline_state.qpos, self._state.info.get("terrain"))


class GymVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` walkerjax envs batched on the device as a ``gymnasium.vector.VectorEnv`` with
    next-step autoreset (see the module docstring). ``render()`` returns one frame per env."""

    metadata = {"render_modes": RENDER_MODES, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, env_name: str, num_envs: int, *, render_mode: str | None = None,
                 max_episode_steps: int | None = None, **options):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.render_mode = _check_render_mode(render_mode)
        self.jax_env = _build_env(env_name, max_episode_steps, **options)
        self.single_observation_space, self.single_action_space = _spaces(self.jax_env)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=1.0 / self.jax_env.dt)
        env = self.jax_env
        self._reset = jax.jit(jax.vmap(lambda seed: env.reset(jax.random.PRNGKey(seed))))
        self._step = jax.jit(functools.partial(_next_step_autoreset, env))
        self._no_seeds = np.zeros(self.num_envs, np.uint32)
        self._state: State | None = None
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        _check_reset(seed, options, self.num_envs)
        super().reset(seed=seed)
        self._state = self._reset(_reset_seeds(seed, self.num_envs, self.np_random))
        self._autoreset = np.zeros(self.num_envs, bool)
        obs, _, _, _, metrics = _transition(self._state)
        return obs, self._info(metrics)

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = _check_action(actions, self.action_space.shape)
        seeds = (_reset_seeds(None, self.num_envs, self.np_random) if self._autoreset.any()
                 else self._no_seeds)
        self._state = self._step(self._state, actions, self._autoreset, seeds)
        obs, rewards, terminated, truncated, metrics = _transition(self._state)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, self._info(metrics)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if not _can_render(self.render_mode, self._state):
            return None
        qpos, terrain = jax.device_get((self._state.pipeline_state.qpos,
                                        self._state.info.get("terrain")))
        return tuple(_frame(self.jax_env, qpos[i], jax.tree.map(lambda x: x[i], terrain))
                     for i in range(self.num_envs))

    def _info(self, metrics: dict) -> dict:
        """Gymnasium's vector info: each metric (num_envs,) with its all-True ``_name`` mask."""
        masks = {f"_{k}": np.ones(self.num_envs, bool) for k in metrics}
        return {**{k: np.array(v) for k, v in metrics.items()}, **masks}


for _id, _name in ENV_IDS.items():
    gymnasium.register(_id, entry_point=f"{__name__}:GymEnv",
                       vector_entry_point=f"{__name__}:GymVectorEnv", kwargs={"env_name": _name})
