"""Acting in the training envs: the learner's rollout and the FSM expert's demonstrations.

Every function takes the :class:`walkerjax.training.Program` (its env, config and networks) and
is pure: jit-able and vmappable with it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from walkerjax.envs.wrappers import step_batch


class Transition(NamedTuple):
    """One rollout step of every env; the rollout stacks them to (rollout_length, num_envs, ...)."""

    obs: jax.Array                 # normalised observation the policy saw
    raw_obs: jax.Array
    raw_action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    next_value: jax.Array
    reward: jax.Array
    termination: jax.Array
    done: jax.Array
    expert_action: jax.Array
    completed: dict
    nonfinite: jax.Array           # 1 where the step diverged and the env was reset (no learning)


def sample_actions(program, policy, obs_stats, raw_obs, key, std_scale=1.0):
    """(normalised obs, raw pre-squash sample, its log-probability, env action) for a batch of
    raw observations: the policy's distribution with its std multiplied by ``std_scale``."""
    obs = program.observe(obs_stats, raw_obs)
    dist = jax.vmap(policy.dist)(obs).widened(std_scale)
    raw = jax.vmap(lambda d, k: d.sample(k))(dist, jax.random.split(key, program.config.num_envs))
    logp = jax.vmap(lambda d, r: d.log_prob(r))(dist, raw)
    return obs, raw, logp, jax.vmap(lambda d, r: d.postprocess(r))(dist, raw)


def rollout(program, ts, std_scale=1.0):
    """``rollout_length`` steps of the auto-reset envs, actions sampled from the policy with its
    std multiplied by ``std_scale`` (log-probabilities of that distribution).

    Returns the TrainState ``ts`` with the envs and key advanced, and the :class:`Transition`
    stack. ``next_value`` values the true next observation (before any auto-reset) so GAE
    bootstraps truncated episodes; ``expert_action`` is zeros for an env without an expert."""
    c = program.config
    policy, value = program.policy(ts.policy), program.value(ts.value)
    env = program.env
    expert = jax.vmap(env.unwrapped.expert_action) if program.has_expert else None

    def body(carry, key):
        env_state = carry
        obs, raw, logp, action = sample_actions(program, policy, ts.obs_stats, env_state.obs, key,
                                                std_scale)
        expert_action = expert(env_state) if expert is not None else jnp.zeros_like(action)
        nxt = step_batch(env, env_state, action)
        trunc = nxt.info["truncation"]
        tr = Transition(
            obs=obs, raw_obs=env_state.obs, raw_action=raw, log_prob=logp,
            value=None, next_value=None,
            reward=nxt.reward, termination=nxt.done * (1.0 - trunc), done=nxt.done,
            expert_action=expert_action, completed=nxt.info["completed"],
            nonfinite=nxt.info["nonfinite"])
        return nxt, (tr, program.observe(ts.obs_stats, nxt.info["terminal_obs"]))

    key, k_roll = jax.random.split(ts.key)
    env_state, (traj, next_obs) = jax.lax.scan(body, ts.env_state,
                                               jax.random.split(k_roll, c.rollout_length))
    # The value net needs no env step: one pass over every observation and next observation of
    # the rollout, after it, instead of two small ones inside each step.
    both = jnp.stack([traj.obs, next_obs])
    values = jax.vmap(value)(both.reshape(-1, both.shape[-1])).reshape(both.shape[:3])
    return ts._replace(env_state=env_state, key=key), traj._replace(value=values[0],
                                                                    next_value=values[1])


def episode_stats(previous: dict, traj: Transition) -> dict:
    """Mean return / length / distance of the episodes that ended in ``traj``; a statistic keeps
    its ``previous`` value when none ended. A diverged episode has no statistics."""
    ended = traj.done * (1.0 - traj.nonfinite)
    n = jnp.sum(ended)
    out = {}
    for k, prev in previous.items():
        mean = jnp.sum(traj.completed[k] * ended) / jnp.maximum(n, 1.0)
        out[k] = jnp.where(n > 0, mean, prev)
    return out


def collect_expert(program, key, num_steps: int, driver=None):
    """(obs, expert_action) pairs from auto-reset envs driven by the FSM expert, or by
    ``driver(obs batch) -> action batch`` (DAgger: the expert labels the states another
    controller visits).

    Envs run whole episodes (as many envs as ``num_steps`` fills, at most ``num_envs``), so the
    data covers the steady gait and not only the first moments after reset."""
    env = program.env
    n_envs = max(1, min(program.config.num_envs, num_steps // env.episode_length))
    length = -(-num_steps // n_envs)
    k_reset, _ = jax.random.split(key)
    state = jax.vmap(env.reset)(jax.random.split(k_reset, n_envs))
    expert = jax.vmap(env.unwrapped.expert_action)

    def body(s, _):
        a = expert(s)
        return step_batch(env, s, a if driver is None else driver(s.obs)), (s.obs, a)

    _, (obs, act) = jax.lax.scan(body, state, None, length=length)
    obs = obs.reshape(-1, obs.shape[-1])[:num_steps]
    act = act.reshape(-1, act.shape[-1])[:num_steps]
    return obs, act
