"""Wrappers: episode limit with truncation, auto-reset with episode statistics, vmapped batches.

Compose as ``AutoResetWrapper(EpisodeWrapper(env, episode_length))`` and batch with
``VmapWrapper``; :func:`walkerjax.envs.make_env` does this for you.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from walkerjax.envs.base import Env

EPISODE_STATS = ("return", "length", "distance")
_TRANSITION_INFO = ("episode", "completed", "rng", "terminal_obs", "truncation", "nonfinite")

# The vmap axis walkerjax.sweep maps its jobs over. AutoResetWrapper.step_batch asks "did any env
# end?" across it when it is bound: a condition that differs between jobs is batched, and JAX then
# computes both branches, the resets included, at every step.
JOB_AXIS = "sweep_jobs"

# MuJoCo's divergence bound (mjMAXVAL): native MuJoCo resets a simulation whose qpos, qvel or qacc
# leaves [-1e10, 1e10]; walkerjax treats a state or reward past it, or NaN, the same way.
MAX_VALUE = 1e10


def diverged(state) -> jax.Array:
    """True when one env's qpos, qvel (where its physics state has them), observation or reward is
    NaN, inf or beyond ``MAX_VALUE``."""
    ps = state.pipeline_state
    arrays = [getattr(ps, f) for f in ("qpos", "qvel") if hasattr(ps, f)] + [state.obs, state.reward]
    ok = [jnp.all(jnp.abs(x) < MAX_VALUE) for x in arrays]
    return ~jnp.stack(ok).all()       # NaN compares False: it counts as diverged


def reset_after(env, key, previous, reset=None):
    """The first state of the episode after the one that ended in ``previous``: the env's
    ``reset_after`` (a wrapper's passes it down to the raw env's) where it has one, else
    ``reset(key)`` (default ``env.reset``)."""
    f = getattr(env, "reset_after", None)
    return f(key, previous) if callable(f) else (reset or env.reset)(key)


class Wrapper(Env):
    def __init__(self, env: Env):
        self.env = env

    def reset(self, key):
        return self.env.reset(key)

    @property
    def reset_after(self):
        """Present (not None) where the raw env has ``reset_after``: then this wrapper's
        ``_reset_after``, which adds to the fresh episode what the wrapper's ``reset`` adds."""
        return None if getattr(self.unwrapped, "reset_after", None) is None else self._reset_after

    def _reset_after(self, key, previous):
        return reset_after(self.env, key, previous)

    def step(self, state, action):
        return self.env.step(state, action)

    @property
    def observation_size(self):
        return self.env.observation_size

    @property
    def action_size(self):
        return self.env.action_size

    @property
    def dt(self):
        return self.env.dt

    @property
    def unwrapped(self):
        # A duck-typed env without ``unwrapped`` (e.g. a bare reset/step object) is its own raw env.
        return getattr(self.env, "unwrapped", self.env)

    def __getattr__(self, name):
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    # Env declares these None; a wrapper has the wrapped env's.
    metric_names = property(lambda self: self.env.metric_names)
    expert_action = property(lambda self: self.env.expert_action)
    foot_heights = property(lambda self: self.env.foot_heights)
    foot_contact = property(lambda self: self.env.foot_contact)
    foot_contact_height = property(lambda self: self.env.foot_contact_height)
    state_foot_contact = property(lambda self: self.env.state_foot_contact)


class EpisodeWrapper(Wrapper):
    """Ends episodes after ``episode_length`` control steps and flags it as truncation.

    ``info["steps"]`` counts control steps; ``info["truncation"]`` is 1.0 when the limit (and not a
    termination) ended the episode, so learners can bootstrap on time-outs.
    """

    def __init__(self, env: Env, episode_length: int):
        super().__init__(env)
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        self.episode_length = int(episode_length)

    def reset(self, key):
        return self._started(self.env.reset(key))

    def _reset_after(self, key, previous):
        return self._started(reset_after(self.env, key, previous))

    @staticmethod
    def _started(state):
        info = dict(state.info, steps=jnp.zeros((), jnp.int32), truncation=jnp.zeros(()))
        return state.replace(info=info)

    def step(self, state, action):
        state = self.env.step(state, action)
        steps = state.info["steps"] + 1
        time_up = steps >= self.episode_length
        truncation = jnp.where(state.done > 0, 0.0, time_up.astype(jnp.float32))
        done = jnp.maximum(state.done, time_up.astype(jnp.float32))
        info = dict(state.info, steps=steps, truncation=truncation)
        return state.replace(done=done, info=info)


class AutoResetWrapper(Wrapper):
    """Resets finished environments in place and keeps episode statistics.

    ``info["episode"]`` accumulates the running episode's return, length and forward distance
    (from the env's ``metrics["x_position"]``); ``info["completed"]`` holds the statistics of the
    episode that ended at this step (read it where ``done`` is 1). ``info["terminal_obs"]`` is the
    observation before the reset, for bootstrapping the value of truncated episodes. Each env
    carries its own PRNG key in ``info["rng"]`` so resets are independent and reproducible.

    A step whose physics diverged (:func:`diverged`: NaN, inf or a MuJoCo-sized blow-up, e.g. from a
    NaN or absurd action) ends the episode and resets the env in the same step: ``info["nonfinite"]``
    is 1.0, the reward 0, ``terminal_obs`` the fresh observation, and the episode is left out of
    ``completed`` (its statistics are 0 there), so nothing non-finite leaves the wrapper.
    """

    def __init__(self, env: Env, lazy_reset: bool | None = None):
        """``lazy_reset``: whether :meth:`step_batch` builds fresh episodes only at steps where
        one ended; default the raw env's ``costly_reset``."""
        super().__init__(env)
        self.lazy_reset = (bool(getattr(self.unwrapped, "costly_reset", False))
                           if lazy_reset is None else bool(lazy_reset))
        # One jitted reset for the first episodes and the fresh ones of every step: JAX traces it
        # once per process and signature, so the training segment reuses the trace of the init
        # program (MJX's forward pass: about a fifth of a cached start's tracing) instead of
        # tracing it again. XLA inlines it; the programs are the same.
        self._env_reset = jax.jit(self.env.reset)

    def reset(self, key):
        key, sub = jax.random.split(key)
        return self._with_stats(self._env_reset(sub), key)

    def _reset_after(self, key, previous):
        key, sub = jax.random.split(key)
        return self._with_stats(reset_after(self.env, sub, previous), key)

    def _with_stats(self, state, key):
        zero = jnp.zeros(())
        info = dict(state.info, rng=key, terminal_obs=state.obs,
                    episode={"return": zero, "length": zero, "x0": state.metrics["x_position"]},
                    completed={k: zero for k in EPISODE_STATS}, nonfinite=zero)
        return state.replace(info=info)

    def step(self, state, action):
        state = self._advance(state, action)
        return self._finish(state, self._fresh(state))

    def step_batch(self, states, actions):
        """``jax.vmap(self.step)`` over a leading env axis, with the same result, that builds the
        fresh episodes only at steps where some env ended (``lax.cond``). A reset can cost as
        much as the physics (BipedalWalker draws a course and casts its lidar), and on the CPU
        most control steps end no episode. Under a further ``vmap`` (sweep jobs) the condition
        is batched and JAX would compute both branches; under ``walkerjax.sweep`` (its vmap axis
        ``JOB_AXIS``) the condition is taken over all jobs' envs instead. Without ``lazy_reset``
        it is ``jax.vmap(self.step)``: the condition costs compile time (about 15 % of an MJX
        training program on the CPU), which a cheap reset does not pay back."""
        if not self.lazy_reset:
            return jax.vmap(self.step)(states, actions)
        states = jax.vmap(self._advance)(states, actions)
        # With no env done, _finish picks nothing from ``fresh``: the states stand in for it.
        fresh = jax.lax.cond(_any_over_jobs(jnp.any(states.done > 0)), jax.vmap(self._fresh),
                             lambda s: s, states)
        return jax.vmap(self._finish)(states, fresh)

    def _advance(self, state, action):
        """The wrapped env's step, a diverged one marked (``info["nonfinite"]``) and ended."""
        state = self.env.step(state, action)
        bad = diverged(state)
        return state.replace(reward=jnp.where(bad, 0.0, state.reward),
                             done=jnp.where(bad, 1.0, state.done),
                             info=dict(state.info, nonfinite=bad.astype(jnp.float32)))

    def _fresh(self, state):
        """The next episode's first state, from the env's own key (and, for an env with
        ``reset_after``, from the episode that ended)."""
        key, sub = jax.random.split(state.info["rng"])
        return self._with_stats(reset_after(self.env, sub, state, self._env_reset), key)

    def _finish(self, state, fresh):
        """Episode statistics updated, and ``fresh`` in place of the envs that ended."""
        bad = state.info["nonfinite"] > 0
        ep = state.info["episode"]
        ret = ep["return"] + state.reward
        length = ep["length"] + 1.0
        distance = state.metrics["x_position"] - ep["x0"]
        completed = {"return": ret, "length": length, "distance": distance}
        done = state.done > 0

        def pick(a, b):
            return jnp.where(done, a, b)

        # mjx.Data.where handles the Warp backend's unbatched contact buffers too; a foreign
        # physics state without it is picked leaf by leaf.
        where = getattr(state.pipeline_state, "where", None)
        pipeline = (where(done, fresh.pipeline_state) if where is not None
                    else jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state))
        # Per-episode info (step counter, controller modes, ...) restarts; what describes the
        # transition just taken (truncation, terminal obs, completed stats) is kept.
        carried = {k: v for k, v in state.info.items() if k not in _TRANSITION_INFO}
        info = dict(jax.tree.map(pick, {k: fresh.info[k] for k in carried}, carried),
                    truncation=jnp.where(bad, 0.0, state.info.get("truncation", jnp.zeros(()))),
                    rng=jax.random.split(state.info["rng"])[0],
                    terminal_obs=jnp.where(bad, fresh.obs, state.obs),
                    episode={"return": pick(0.0, ret), "length": pick(0.0, length),
                             "x0": pick(fresh.info["episode"]["x0"], ep["x0"])},
                    completed=jax.tree.map(lambda v: jnp.where(done & ~bad, v, 0.0), completed),
                    nonfinite=bad.astype(jnp.float32))
        return state.replace(pipeline_state=pipeline, obs=pick(fresh.obs, state.obs),
                             metrics=jax.tree.map(pick, fresh.metrics, state.metrics), info=info)


def _any_over_jobs(flag: jax.Array) -> jax.Array:
    """``flag`` or-ed over the sweep's job axis where that vmap axis is bound, else ``flag``."""
    try:
        return jax.lax.pmax(flag.astype(jnp.int32), JOB_AXIS) > 0
    except NameError:                 # not inside walkerjax.sweep's vmap
        return flag


def step_batch(env: Env, states, actions):
    """One step of a batch of envs: :meth:`AutoResetWrapper.step_batch` for an auto-reset env (not
    one wrapped further: an outer wrapper's step must run), else ``jax.vmap(env.step)``."""
    if isinstance(env, AutoResetWrapper):
        return env.step_batch(states, actions)
    return jax.vmap(env.step)(states, actions)


class VmapWrapper(Wrapper):
    """Batches ``reset``/``step`` over a leading env axis: ``reset(keys)`` takes one key per env."""

    def reset(self, keys):
        return jax.vmap(self.env.reset)(keys)

    def _reset_after(self, keys, previous):
        return jax.vmap(lambda k, p: reset_after(self.env, k, p))(keys, previous)

    def step(self, state, action):
        return step_batch(self.env, state, action)
