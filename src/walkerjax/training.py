"""The compiled training program: rollout -> reward normalisation -> GAE -> the algorithm's update.

:class:`Program` is built once per *static* configuration. It exposes two pure functions,

* ``init(key, hparams, start=None) -> TrainState`` (networks, optimiser, normalisers, envs;
  behaviour cloning on FSM expert data first when ``bc_init``; with ``start``, a warm start's
  params dict, the networks and normaliser statistics are those instead), and
* ``run_segment(state, hparams) -> (state, metrics)``: ``lax.scan`` over training iterations,

both jit-able and vmappable over ``(key, hparams)``: :func:`walkerjax.train` calls them for one
job, :func:`walkerjax.sweep` vmaps them over a slice of a hyperparameter grid.

One iteration reads top to bottom in :meth:`Program.iteration`, :func:`walkerjax.rollout.rollout`
and the algorithm's ``update`` (:data:`ALGORITHMS`: ``algos/ppo.py``, ``algos/trpo.py``). Adding
an algorithm is one module with an :class:`walkerjax.algos.base.Algorithm` and one entry there.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from walkerjax import evaluation, normalization, rollout
from walkerjax.algos import bc, ppo, trpo
from walkerjax.algos.base import Algorithm, schedule
from walkerjax.algos.gae import gae
from walkerjax.algos.ppo import PPOBatch
from walkerjax.config import HParams, TrainConfig
from walkerjax.envs import evaluation_options, make_env, resolve_backend
from walkerjax.envs.wrappers import step_batch
from walkerjax.networks import GaussianPolicy, ValueNet


# What a run hands on (TrainResult.params, params/ of a run directory, a warm start's source).
PARAM_KEYS = ("policy", "value", "obs_stats", "reward_stats")

# TrainConfig.algo -> its update. algo="bc" clones in init and trains no further (train and sweep
# stop after init); its state is laid out as PPO's.
ALGORITHMS: dict[str, Algorithm] = {"ppo": ppo.PPO, "trpo": trpo.TRPO, "bc": ppo.PPO}


class TrainState(NamedTuple):
    """Everything a training segment carries from one iteration to the next (and checkpoints)."""

    policy: Any                    # array leaves of the GaussianPolicy
    value: Any                     # array leaves of the ValueNet
    opt_state: Any
    obs_stats: normalization.RunningStats
    reward_stats: normalization.RunningStats   # of the discounted returns (size 1; normalize_reward)
    returns: jax.Array             # per-env discounted return accumulator (normalize_reward)
    env_state: Any                 # batched env State
    key: jax.Array
    iteration: jax.Array           # completed training iterations (int32; env steps: with_env_steps)
    episode: dict                  # latest mean return / length / distance of completed episodes


class Program:
    """Pure training functions for one static configuration (see module docstring)."""

    def __init__(self, config: TrainConfig, warp_worlds: int | None = None):
        """``warp_worlds``: worlds the Warp backend's shared contact buffers are sized for
        (default ``num_envs``; a sweep passes its jobs x envs)."""
        self.config = config.validate()
        c = self.config
        overrides = dict(c.env_overrides)
        self.backend = resolve_backend(c.env, c.backend, **overrides)   # "auto" resolved here
        if self.backend == "warp":
            overrides.setdefault("warp_worlds", warp_worlds or c.num_envs)
        self.env = make_env(c.env, backend=self.backend, episode_seconds=c.episode_seconds,
                            **overrides)
        self.has_expert = self.env.unwrapped.expert_action is not None
        self.clones = c.bc_init or c.algo == "bc"       # behaviour cloning in init
        if self.clones and not self.has_expert:
            raise ValueError(f"TrainConfig.bc_init/algo='bc' needs an env with an expert; "
                             f"{c.env!r} has none")
        policy, value = self._make_networks(jax.random.PRNGKey(0))
        _, self._policy_static = eqx.partition(policy, eqx.is_array)
        _, self._value_static = eqx.partition(value, eqx.is_array)
        self.episode_limit = evaluation.episode_length(self.env)
        if c.stagger_episodes != "off" and self.episode_limit is None:
            raise ValueError(f"TrainConfig.stagger_episodes={c.stagger_episodes!r} needs an env "
                             f"with an episode time limit; {c.env!r} has none: set "
                             "episode_seconds, or stagger_episodes='off'")
        if c.stagger_episodes == "expert" and not self.has_expert:
            raise ValueError(f"TrainConfig.stagger_episodes='expert' needs an env with an expert; "
                             f"{c.env!r} has none: use stagger_episodes='clock'")
        self.algorithm = ALGORITHMS[c.algo]
        self.iterations_per_segment = c.iterations_per_segment
        self.total_iterations = c.iterations

    # --- networks --------------------------------------------------------------------------------
    def policy(self, params) -> GaussianPolicy:
        return eqx.combine(params, self._policy_static)

    def value(self, params) -> ValueNet:
        return eqx.combine(params, self._value_static)

    def _make_networks(self, key) -> tuple[GaussianPolicy, ValueNet]:
        c = self.config
        kp, kv = jax.random.split(key)
        obs, act = self.env.observation_size, self.env.action_size
        pol_hidden, val_hidden = c.networks
        policy = GaussianPolicy(obs, act, pol_hidden, kp, c.state_dependent_std, c.squash, c.init_std)
        return policy, ValueNet(obs, val_hidden, kv)

    # --- init ------------------------------------------------------------------------------------
    def fresh_params(self, key: jax.Array) -> dict:
        """The params (:data:`PARAM_KEYS`) that :meth:`init` starts from without a warm start:
        networks initialised from the first of ``jax.random.split(key, 4)``, empty statistics."""
        policy, value = (eqx.filter(m, eqx.is_array)
                         for m in self._make_networks(jax.random.split(key, 4)[0]))
        return {"policy": policy, "value": value,
                "obs_stats": normalization.init(self.env.observation_size),
                "reward_stats": normalization.init(1)}

    def init(self, key: jax.Array, hp: HParams, start: dict | None = None) -> tuple[TrainState, dict]:
        """Initial train state (and behaviour-cloning metrics, empty without BC).

        ``start`` (a params dict with :data:`PARAM_KEYS`, from :func:`walkerjax.train.load_warm_start`)
        is a warm start: its policy, value and normaliser statistics replace the fresh ones (and
        the statistics keep updating, the observation ones unless ``freeze_obs_stats``, their
        sample count capped at ``obs_stats_count``). The
        optimiser, the envs and the return accumulator start fresh either way; the env keys are
        those of a fresh run with the same seed."""
        c = self.config
        if start is None:
            start = self.fresh_params(key)
        _, k_env, k_bc, key = jax.random.split(key, 4)
        policy, value, obs_stats, reward_stats = (start[k] for k in PARAM_KEYS)
        bc_metrics = {}
        if self.clones:
            policy, obs_stats, bc_metrics = bc.behaviour_cloning(self, k_bc, policy, hp)
        # a starting count of N samples: the next N new ones weigh as much as all the old
        obs_stats = obs_stats._replace(count=jnp.minimum(obs_stats.count, hp.obs_stats_count))
        opt_state = self.algorithm.init_opt_state(policy, value, hp)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, c.num_envs))
        if c.stagger_episodes != "off":
            env_state = self._staggered(env_state, jax.random.fold_in(k_env, 1))
        nan = jnp.full((), jnp.nan)
        state = TrainState(policy, value, opt_state, obs_stats, reward_stats, jnp.zeros(c.num_envs),
                           env_state, key, jnp.zeros((), jnp.int32),
                           {"return": nan, "length": nan, "distance": nan})
        return state, bc_metrics

    def _staggered(self, env_state, key):
        """Each env's first episode starts at its own step ``o`` of the time limit, uniform in
        ``[0, limit)``: at a large batch the envs would otherwise run in step, so the first
        ``limit / rollout_length`` iterations would see only the first moments of an episode
        (and their episode metrics only the episodes that ended early), and the envs would reach
        the limit together and start in step again. ``"clock"`` sets the envs' step counters to
        ``o`` (legged_gym's ``init_at_random_ep_len``: the first episode is truncated ``o`` steps
        early, from the usual reset state). ``"expert"`` runs each env ``o`` control steps under
        the env's expert (reference state initialisation, as in DeepMimic), so the first rollout
        already holds every phase of the gait; it costs ``limit x num_envs`` env steps, once."""
        c = self.config
        offsets = jax.random.randint(key, (c.num_envs,), 0, self.episode_limit).astype(jnp.int32)
        if c.stagger_episodes == "clock":
            return env_state.replace(info=dict(env_state.info, steps=offsets))
        expert = jax.vmap(self.env.unwrapped.expert_action)

        def advance(state, t):
            moved = step_batch(self.env, state, expert(state))
            return jax.vmap(evaluation.where_state)(t < offsets, moved, state), None

        env_state, _ = jax.lax.scan(advance, env_state, jnp.arange(self.episode_limit - 1))
        return env_state

    @staticmethod
    def params(ts: TrainState) -> dict:
        """The :data:`PARAM_KEYS` entries of a train state."""
        return {k: getattr(ts, k) for k in PARAM_KEYS}

    # --- one training iteration --------------------------------------------------------------------
    def iteration(self, ts: TrainState, hp: HParams):
        """One training iteration: rollout, (normalised) rewards, GAE, the algorithm's update, then
        the observation statistics and episode metrics of the rollout."""
        c = self.config
        progress = ts.iteration.astype(jnp.float32) / self.total_iterations
        ts, traj = rollout.rollout(self, ts, self.algorithm.std_scale(c, hp, progress))
        reward = traj.reward
        if c.normalize_reward:      # the training gamma, as RL-Zoo sets VecNormalize's
            reward_stats, returns, reward = normalization.normalize_rewards(
                ts.reward_stats, ts.returns, traj.reward, traj.done, hp.gamma, hp.reward_clip)
            ts = ts._replace(reward_stats=reward_stats, returns=returns)
        valid = 1.0 - traj.nonfinite
        adv, target = gae(reward * hp.reward_scale, traj.value, traj.next_value,
                          traj.termination, traj.done, hp.gamma, hp.gae_lambda, valid=valid)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])
        batch = PPOBatch(flat(traj.obs), flat(traj.raw_action), flat(traj.log_prob), flat(adv),
                         flat(target), flat(traj.expert_action), flat(valid))
        key, k_upd = jax.random.split(ts.key)
        lr = schedule(c.lr_schedule, hp.learning_rate, 0.0, progress)
        ts, upd_metrics = self.algorithm.update(self, ts, batch, hp, lr, progress, k_upd)
        obs_stats = normalization.update(ts.obs_stats, traj.raw_obs) if c.updates_obs_stats else ts.obs_stats
        episode = rollout.episode_stats(ts.episode, traj)
        ts = ts._replace(key=key, obs_stats=obs_stats, iteration=ts.iteration + 1, episode=episode)
        metrics = dict(upd_metrics,
                       iteration=ts.iteration,      # -> env_steps on the host (with_env_steps)
                       episode_return=episode["return"], episode_length=episode["length"],
                       episode_distance=episode["distance"],
                       rollout_reward=jnp.mean(traj.reward), learning_rate=lr,
                       episodes_completed=jnp.sum(traj.done),
                       nonfinite_resets=jnp.sum(traj.nonfinite))
        if c.normalize_reward:
            metrics["return_std"] = jnp.sqrt(ts.reward_stats.var[0])
        for k in self.env.unwrapped.info_metrics:   # e.g. a per-env curriculum's mean level
            metrics[k] = jnp.mean(ts.env_state.info[k].astype(jnp.float32))
        return ts, metrics

    def with_env_steps(self, metrics: dict) -> dict:
        """Host (numpy) metrics with the program's int32 ``iteration`` count replaced, in place,
        by ``env_steps`` as int64: exact far beyond 2^31 steps (int32 inside the program would
        wrap there, float32 would round)."""
        return {("env_steps" if k == "iteration" else k):
                (np.asarray(v, np.int64) * self.config.batch_size if k == "iteration" else v)
                for k, v in metrics.items()}

    # --- a segment ---------------------------------------------------------------------------------
    def run_segment(self, ts: TrainState, hp: HParams):
        """``iterations_per_segment`` training iterations; metrics have a leading iteration axis."""
        return jax.lax.scan(lambda s, _: self.iteration(s, hp), ts, None,
                            length=self.iterations_per_segment)

    # --- acting ------------------------------------------------------------------------------------
    def observe(self, obs_stats, raw_obs):
        """What the networks see of raw observations: normalised when ``normalize_obs``."""
        return normalization.normalize(obs_stats, raw_obs) if self.config.normalize_obs else raw_obs

    def act(self, policy_params, obs_stats, obs):
        """Deterministic action for one (raw) observation."""
        return self.policy(policy_params)(self.observe(obs_stats, obs))

    def _act_on_state(self, policy_params, obs_stats, state):
        return self.act(policy_params, obs_stats, state.obs)

    def policy_fn(self, params: dict):
        """``state -> action`` for :func:`walkerjax.evaluation.evaluate`; the parameters travel as
        pytree leaves (a ``Partial``), so new weights reuse the compiled evaluation program."""
        return jax.tree_util.Partial(self._act_on_state, params["policy"], params["obs_stats"])

    @property
    def eval_overrides(self) -> dict:
        """Env options an evaluation of this program's policies uses: the run's ``env_overrides``
        but those that only shape training (:func:`walkerjax.envs.evaluation_options`),
        on the physics backend it trained on (``"auto"`` resolved)."""
        return {**evaluation_options(self.config.env, self.config.env_overrides),
                "backend": self.backend}

    def evaluate(self, params: Sequence[dict], seeds: Sequence[int], episodes: int,
                 record_qpos: bool = False, log=None) -> list[tuple[dict, dict]]:
        """Deterministic evaluation of each params dict (e.g. a sweep's jobs of this static
        configuration) on ``episodes`` episodes from its reset seed, on the env and physics the
        program trains on; one compiled program for them all
        (:func:`walkerjax.evaluation.evaluate_jobs`). Returns ``(summary, traj)`` per params."""
        c = self.config
        return evaluation.evaluate_jobs(c.env, [self.policy_fn(p) for p in params], seeds,
                                        episodes, self.eval_overrides, record_qpos,
                                        c.episode_seconds, log)
