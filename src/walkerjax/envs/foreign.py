"""Brax and MuJoCo Playground envs as walkerjax envs: :func:`adapt`.

Brax's envs (``brax.envs.Env``: ``State.pipeline_state``) and Playground's (``MjxEnv``:
``State.data``) share walkerjax's ``reset(key)`` / ``step(state, action)`` on one env, so the
adapter only renames and adds what walkerjax's learners read:

* ``pipeline_state`` is the foreign physics state (Brax's ``pipeline_state``, Playground's
  ``data``), so ``qpos``, ``xpos``, ... read as on walkerjax's own envs;
* ``metrics["x_position"]`` (episode distances) is the env's own ``x_position`` metric when it
  reports one (Brax's Ant, Humanoid, ...), else the x of the first body after the world
  (``xpos[1, 0]``: the cart, the torso), else 0 (a physics state without ``xpos``: distances
  read 0); ``forward_velocity`` is its change per control step /
  ``dt``; the env's own metrics are kept under their names;
* the env's own ``info`` travels in ``info["foreign"]``, apart from the keys walkerjax's
  wrappers write (``steps``, ``truncation``, ``rng``, ...), which Brax's and Playground's
  wrappers also use; a dict observation (Playground's ``{"state": ..., "privileged_state":
  ...}``) is kept whole there too, and the learner sees its ``"state"`` entry, as Brax's PPO does
  by default (``obs_key="state"``).

The foreign env keeps its own physics implementation (Playground's ``impl`` config, Brax's
``backend``); walkerjax's ``backend`` option does not apply. The episode limit is walkerjax's
(``episode_seconds``, by default the env's ``episode_length`` config times ``dt``, or 1000 steps
as in Brax's trainers).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from walkerjax.envs.base import STEPPING_MEMBERS, Env, State

BRAX_EPISODE_STEPS = 1000   # brax.training.agents.ppo.train's default episode_length


def is_foreign(env: Any) -> bool:
    """Whether ``env`` is a Brax or Playground style env that is not a walkerjax :class:`Env`."""
    return not isinstance(env, Env) and all(hasattr(env, m) for m in STEPPING_MEMBERS)


class ForeignEnv(Env):
    """A Brax or Playground env behind walkerjax's :class:`Env` protocol (module docstring)."""

    metric_names = ("x_position", "forward_velocity")

    def __init__(self, env: Any):
        if not is_foreign(env):
            raise TypeError(f"{type(env).__name__} is not a Brax or Playground env (it needs "
                            f"{', '.join(STEPPING_MEMBERS)})")
        self.foreign = env
        self._dt = float(env.dt)   # read once: some envs derive it from their (traceable) model
        shape = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
        self._state_type = type(shape)
        self._data_field = next((f for f in ("data", "pipeline_state") if hasattr(shape, f)), None)
        name = type(env).__name__
        if self._data_field is None:
            raise TypeError(f"env {name}: its reset state has neither 'data' (Playground) nor "
                            "'pipeline_state' (Brax)")
        obs = shape.obs
        if isinstance(obs, dict):
            if "state" not in obs:
                raise TypeError(f"env {name}: a dict observation needs a 'state' entry for the "
                                f"learner (has {sorted(obs)})")
            obs = obs["state"]
        if len(obs.shape) != 1:
            raise TypeError(f"env {name}: the learner takes a 1-D observation, got shape {obs.shape}")
        self._obs_size = int(obs.shape[0])
        self._dict_obs = isinstance(shape.obs, dict)
        self._own_x = "x_position" in shape.metrics
        xpos = getattr(getattr(shape, self._data_field), "xpos", None)
        self._has_xpos = getattr(xpos, "ndim", 0) == 2 and xpos.shape[0] >= 2
        self._own_metrics = tuple(shape.metrics)
        self.metric_names = tuple(dict.fromkeys(("x_position", "forward_velocity", *shape.metrics)))
        cfg = getattr(env, "_config", None)
        steps = getattr(cfg, "episode_length", None) if cfg is not None else None
        self.episode_steps = int(steps) if steps else BRAX_EPISODE_STEPS
        self.mj_model = getattr(env, "mj_model", None) or getattr(getattr(env, "sys", None),
                                                                   "mj_model", None)

    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return int(self.foreign.action_size)

    @property
    def dt(self) -> float:
        return self._dt

    def _x(self, fs) -> jax.Array:
        if self._own_x:
            return jnp.asarray(fs.metrics["x_position"], jnp.float32)
        if self._has_xpos:
            return getattr(fs, self._data_field).xpos[1, 0].astype(jnp.float32)
        return jnp.zeros(())

    def _to_walkerjax(self, fs, info: dict, x_before: jax.Array | None) -> State:
        x = self._x(fs)
        velocity = jnp.zeros(()) if x_before is None else (x - x_before) / self.dt
        metrics = {"x_position": x, "forward_velocity": velocity, **fs.metrics}
        foreign_info = {"info": fs.info, **({"obs": fs.obs} if self._dict_obs else {})}
        obs = fs.obs["state"] if self._dict_obs else fs.obs
        return State(pipeline_state=getattr(fs, self._data_field), obs=obs,
                     reward=jnp.asarray(fs.reward, jnp.float32),
                     done=jnp.asarray(fs.done, jnp.float32),
                     metrics=metrics, info=dict(info, foreign=foreign_info))

    def reset(self, key: jax.Array) -> State:
        return self._to_walkerjax(self.foreign.reset(key), {}, None)

    def step(self, state: State, action: jax.Array) -> State:
        own = state.info["foreign"]
        fs = self._state_type(**{
            self._data_field: state.pipeline_state,
            "obs": own["obs"] if self._dict_obs else state.obs,
            "reward": state.reward, "done": state.done,
            "metrics": {k: state.metrics[k] for k in self._own_metrics},
            "info": own["info"]})
        new = self._to_walkerjax(self.foreign.step(fs, action), state.info,
                                 state.metrics["x_position"])
        return new.replace(metrics={**state.metrics, **new.metrics})


def adapt(env: Any) -> Env:
    """``env`` as a walkerjax :class:`Env`: a walkerjax env as it is, a Brax or Playground env
    through :class:`ForeignEnv`."""
    return env if isinstance(env, Env) else ForeignEnv(env)
