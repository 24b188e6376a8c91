"""The compiled training program: rollout -> GAE -> PPO/TRPO update -> schedules, as pure functions.

:class:`Program` is built once per *static* configuration. It exposes two pure functions,

* ``init(key, hparams, start=None) -> TrainState`` (networks, optimiser, normalisers, envs;
  behaviour cloning on FSM expert data first when ``bc_init``; with ``start``, a warm start's
  params dict, the networks and normaliser statistics are those instead), and
* ``run_segment(state, hparams) -> (state, metrics)``: ``lax.scan`` over training iterations,

both jit-able and vmappable over ``(key, hparams)``: :func:`walkerjax.train` calls them for one
job, :func:`walkerjax.sweep` vmaps them over a slice of a hyperparameter grid.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from walkerjax import normalization
from walkerjax.algos import bc as bc_lib
from walkerjax.algos.gae import gae
from walkerjax.algos.ppo import PPOBatch, ppo_loss, standardize, weighted_mean
from walkerjax.algos.trpo import trpo_step
from walkerjax.config import HParams, TrainConfig
from walkerjax.envs import make_env
from walkerjax.networks import GaussianPolicy, ValueNet


# What a run hands on (TrainResult.params, params/ of a run directory, a warm start's source).
PARAM_KEYS = ("policy", "value", "obs_stats", "reward_stats")


class TrainState(NamedTuple):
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


class Transition(NamedTuple):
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


def schedule(kind: str, start, end, progress):
    """Interpolates from ``start`` to ``end`` over training progress in [0, 1]."""
    if kind == "constant":
        return start
    if kind == "linear":
        return start + (end - start) * progress
    if kind == "cosine":
        return end + (start - end) * 0.5 * (1.0 + jnp.cos(jnp.pi * progress))
    raise ValueError(f"unknown schedule {kind!r}")


def imitation_weight(kind: str, beta0, decay, progress):
    """beta(t): linear reaches 0 at ``progress = decay``; exponential is beta0 * exp(-progress / decay)."""
    if kind == "linear":
        return beta0 * jnp.maximum(0.0, 1.0 - progress / decay)
    return beta0 * jnp.exp(-progress / decay)


def _adam(max_grad_norm, learning_rate):
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.scale_by_adam(),
                       optax.scale(-learning_rate))


def sgd_epoch(params, opt_state, tx, loss_fn, data, key, minibatches: int):
    """One epoch of minibatch gradient steps over ``data`` (a pytree with a leading sample axis).

    Samples are shuffled and split into ``minibatches`` equal minibatches (a remainder is dropped);
    ``loss_fn(params, minibatch, key) -> (loss, metrics)``. Returns the new params and optimiser
    state, the metrics stacked over minibatches and the number of skipped steps (a step whose
    gradient holds NaN or inf leaves params and optimiser state as they were, so neither can turn
    non-finite). PPO, TRPO's value regression and behaviour cloning all train through this loop.
    """
    n = jax.tree.leaves(data)[0].shape[0]
    size = n // minibatches
    k_perm, k_loss = jax.random.split(key)
    idx = jax.random.permutation(k_perm, n)[: minibatches * size].reshape(minibatches, size)

    def step(carry, inp):
        params, opt_state = carry
        i, k = inp
        mb = jax.tree.map(lambda x: x[i], data)
        (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, mb, k)
        updates, new_opt_state = tx.update(grads, opt_state, params)
        finite = jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grads)]).all()
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old)
        params = keep(optax.apply_updates(params, updates), params)
        return (params, keep(new_opt_state, opt_state)), (metrics, 1.0 - finite.astype(jnp.float32))

    (params, opt_state), (metrics, skipped) = jax.lax.scan(
        step, (params, opt_state), (idx, jax.random.split(k_loss, minibatches)))
    return params, opt_state, metrics, jnp.sum(skipped)


class Program:
    """Pure training functions for one static configuration (see module docstring)."""

    def __init__(self, config: TrainConfig):
        self.config = config.validate()
        c = self.config
        overrides = dict(c.env_overrides)
        if c.backend == "warp":
            overrides.setdefault("warp_worlds", c.num_envs)
        self.env = make_env(c.env, backend=c.backend, episode_seconds=c.episode_seconds, **overrides)
        self.has_expert = hasattr(self.env.unwrapped, "expert_action")
        if c.bc_init or c.algo == "bc":
            if not self.has_expert:
                raise ValueError(f"TrainConfig.bc_init/algo='bc' needs an env with an expert; "
                                 f"{c.env!r} has none")
        policy, value = self._make_networks(jax.random.PRNGKey(0))
        _, self._policy_static = eqx.partition(policy, eqx.is_array)
        _, self._value_static = eqx.partition(value, eqx.is_array)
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
    def init(self, key: jax.Array, hp: HParams, start: dict | None = None) -> tuple[TrainState, dict]:
        """Initial train state (and behaviour-cloning metrics, empty without BC).

        ``start`` (a params dict with :data:`PARAM_KEYS`, from :func:`walkerjax.train.load_warm_start`)
        is a warm start: its policy, value and normaliser statistics replace the fresh ones (and
        the statistics keep updating). The optimiser, the envs and the return accumulator start
        fresh either way; the env keys are those of a fresh run with the same seed."""
        c = self.config
        k_net, k_env, k_bc, key = jax.random.split(key, 4)
        if start is None:
            policy, value = (eqx.filter(m, eqx.is_array) for m in self._make_networks(k_net))
            obs_stats, reward_stats = normalization.init(self.env.observation_size), normalization.init(1)
        else:
            policy, value, obs_stats, reward_stats = (start[k] for k in PARAM_KEYS)
        bc_metrics = {}
        if c.bc_init or c.algo == "bc":
            policy, obs_stats, bc_metrics = self.behaviour_cloning(k_bc, policy, hp)
        if c.algo == "trpo":
            opt_state = _adam(hp.max_grad_norm, hp.learning_rate).init(value)
        else:
            opt_state = _adam(hp.max_grad_norm, hp.learning_rate).init((policy, value))
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, c.num_envs))
        nan = jnp.full((), jnp.nan)
        state = TrainState(policy, value, opt_state, obs_stats, reward_stats, jnp.zeros(c.num_envs),
                           env_state, key, jnp.zeros((), jnp.int32),
                           {"return": nan, "length": nan, "distance": nan})
        return state, bc_metrics

    @staticmethod
    def params(ts: TrainState) -> dict:
        """The :data:`PARAM_KEYS` entries of a train state."""
        return {k: getattr(ts, k) for k in PARAM_KEYS}

    # --- behaviour cloning -----------------------------------------------------------------------
    def collect_expert(self, key, num_steps: int):
        """(obs, expert_action) pairs from the FSM expert driving auto-reset envs.

        Envs run whole episodes (as many envs as ``num_steps`` fills, at most ``num_envs``), so the
        data covers the steady gait and not only the first moments after reset."""
        c = self.config
        n_envs = max(1, min(c.num_envs, num_steps // self.env.episode_length))
        length = -(-num_steps // n_envs)
        k_reset, _ = jax.random.split(key)
        state = jax.vmap(self.env.reset)(jax.random.split(k_reset, n_envs))
        expert = jax.vmap(self.env.unwrapped.expert_action)

        def body(s, _):
            a = expert(s)
            return jax.vmap(self.env.step)(s, a), (s.obs, a)

        _, (obs, act) = jax.lax.scan(body, state, None, length=length)
        obs = obs.reshape(-1, obs.shape[-1])[:num_steps]
        act = act.reshape(-1, act.shape[-1])[:num_steps]
        return obs, act

    def behaviour_cloning(self, key, policy_params, hp: HParams):
        """Fits the policy's deterministic action to FSM labels; returns (params, obs_stats, metrics)."""
        c = self.config
        k_data, k_perm, k_train = jax.random.split(key, 3)
        obs, act = self.collect_expert(k_data, c.bc_steps)
        perm = jax.random.permutation(k_perm, obs.shape[0])
        obs, act = obs[perm], act[perm]
        n_test = max(1, int(round(c.bc_holdout * obs.shape[0])))
        n_train = obs.shape[0] - n_test
        batch = min(c.bc_batch_size, n_train)
        n_batches = n_train // batch
        stats = normalization.update(normalization.init(obs.shape[-1]), obs[n_test:]) \
            if c.normalize_obs else normalization.init(obs.shape[-1])
        x_test, y_test = normalization.normalize(stats, obs[:n_test]), act[:n_test]
        x_train, y_train = normalization.normalize(stats, obs[n_test:]), act[n_test:]
        tx = optax.adam(hp.bc_learning_rate)

        def predict(params, x):
            return jax.vmap(self.policy(params))(x)

        def loss_fn(params, xy, _key):
            loss = bc_lib.bc_loss(predict(params, xy[0]), xy[1], c.bc_loss)
            return loss, loss

        def epoch(carry, k):
            params, opt_state, losses, _ = sgd_epoch(*carry, tx, loss_fn, (x_train, y_train), k,
                                                     n_batches)
            return (params, opt_state), (jnp.mean(losses), loss_fn(params, (x_test, y_test), k)[0])

        (params, _), (train_loss, test_loss) = jax.lax.scan(
            epoch, (policy_params, tx.init(policy_params)), jax.random.split(k_train, c.bc_epochs))
        metrics = {"bc_train_loss": train_loss, "bc_test_loss": test_loss,
                   "bc_test_r2": bc_lib.r2_per_dim(predict(params, x_test), y_test)}
        return params, stats, metrics

    # --- one training iteration --------------------------------------------------------------------
    def _rollout(self, ts: TrainState):
        c = self.config
        policy, value = self.policy(ts.policy), self.value(ts.value)
        expert = jax.vmap(self.env.unwrapped.expert_action) if self.has_expert else None

        def norm(o):
            return normalization.normalize(ts.obs_stats, o) if c.normalize_obs else o

        def body(carry, key):
            env_state = carry
            obs = norm(env_state.obs)
            dist = jax.vmap(policy.dist)(obs)
            raw = jax.vmap(lambda d, k: d.sample(k))(dist, jax.random.split(key, c.num_envs))
            logp = jax.vmap(lambda d, r: d.log_prob(r))(dist, raw)
            action = jax.vmap(lambda d, r: d.postprocess(r))(dist, raw)
            expert_action = expert(env_state) if expert is not None else jnp.zeros_like(action)
            nxt = jax.vmap(self.env.step)(env_state, action)
            trunc = nxt.info["truncation"]
            tr = Transition(
                obs=obs, raw_obs=env_state.obs, raw_action=raw, log_prob=logp,
                value=jax.vmap(value)(obs),
                next_value=jax.vmap(value)(norm(nxt.info["terminal_obs"])),
                reward=nxt.reward, termination=nxt.done * (1.0 - trunc), done=nxt.done,
                expert_action=expert_action, completed=nxt.info["completed"],
                nonfinite=nxt.info["nonfinite"])
            return nxt, tr

        key, k_roll = jax.random.split(ts.key)
        env_state, traj = jax.lax.scan(body, ts.env_state, jax.random.split(k_roll, c.rollout_length))
        return ts._replace(env_state=env_state, key=key), traj

    def _episode_stats(self, ts: TrainState, traj: Transition) -> dict:
        ended = traj.done * (1.0 - traj.nonfinite)      # a diverged episode has no statistics
        n = jnp.sum(ended)
        out = {}
        for k, prev in ts.episode.items():
            mean = jnp.sum(traj.completed[k] * ended) / jnp.maximum(n, 1.0)
            out[k] = jnp.where(n > 0, mean, prev)
        return out

    def iteration(self, ts: TrainState, hp: HParams):
        c = self.config
        progress = ts.iteration.astype(jnp.float32) / self.total_iterations
        ts, traj = self._rollout(ts)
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
        if c.algo == "trpo":
            ts, upd_metrics = self._trpo_update(ts, batch, hp, lr, k_upd)
        else:
            ts, upd_metrics = self._ppo_update(ts, batch, hp, lr, progress, k_upd)
        obs_stats = normalization.update(ts.obs_stats, traj.raw_obs) if c.normalize_obs else ts.obs_stats
        episode = self._episode_stats(ts, traj)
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
        return ts, metrics

    def with_env_steps(self, metrics: dict) -> dict:
        """Host (numpy) metrics with the program's int32 ``iteration`` count replaced, in place,
        by ``env_steps`` as int64: exact far beyond 2^31 steps (int32 inside the program would
        wrap there, float32 would round)."""
        return {("env_steps" if k == "iteration" else k):
                (np.asarray(v, np.int64) * self.config.batch_size if k == "iteration" else v)
                for k, v in metrics.items()}

    def _ppo_update(self, ts, batch: PPOBatch, hp, lr, progress, key):
        c = self.config
        ent = schedule(c.ent_schedule, hp.ent_coef, hp.ent_coef_final, progress)
        clip = schedule(c.clip_schedule, hp.clip_eps, hp.clip_eps_final, progress)
        beta = imitation_weight(c.beta_schedule, hp.beta0, hp.beta_decay, progress)
        tx = _adam(hp.max_grad_norm, lr)

        def loss_fn(params, mb, k):
            pol, val = params
            return ppo_loss(self.policy(pol), self.value(val), mb, k, clip_eps=clip,
                            vf_coef=hp.vf_coef, ent_coef=ent, imitation_coef=beta,
                            normalize_advantage=c.normalize_advantage)

        def epoch(carry, k):
            params, opt_state, m, skipped = sgd_epoch(*carry, tx, loss_fn, batch, k, c.minibatches)
            return (params, opt_state), (m, skipped)

        (params, opt_state), (m, skipped) = jax.lax.scan(
            epoch, ((ts.policy, ts.value), ts.opt_state), jax.random.split(key, c.epochs))
        metrics = jax.tree.map(jnp.mean, m)
        metrics.update(imitation_weight=beta, ent_coef=ent, clip_eps=clip,
                       skipped_updates=jnp.sum(skipped))
        return ts._replace(policy=params[0], value=params[1], opt_state=opt_state), metrics

    def _trpo_update(self, ts, batch: PPOBatch, hp, lr, key):
        c = self.config
        adv = batch.advantage
        if c.normalize_advantage:
            adv = standardize(adv, batch.weight)
        adv = adv * batch.weight            # a diverged step pushes the policy nowhere
        new_policy, tm = trpo_step(self.policy(ts.policy), batch.obs, batch.raw_action,
                                   batch.log_prob, adv, max_kl=hp.max_kl, damping=hp.cg_damping,
                                   cg_iters=c.cg_iters, backtrack_coef=hp.backtrack_coef,
                                   max_backtracks=c.max_backtracks)
        tx = _adam(hp.max_grad_norm, lr)

        def value_loss(params, mb, _key):
            obs, target, weight = mb
            loss = 0.5 * weighted_mean((jax.vmap(self.value(params))(obs) - target) ** 2, weight)
            return loss, loss

        def epoch(carry, k):
            params, opt_state, losses, skipped = sgd_epoch(
                *carry, tx, value_loss, (batch.obs, batch.target, batch.weight), k, c.minibatches)
            return (params, opt_state), (losses, skipped)

        (value, opt_state), (losses, skipped) = jax.lax.scan(
            epoch, (ts.value, ts.opt_state), jax.random.split(key, c.epochs))
        metrics = {k: tm[k] for k in ("kl", "accepted", "backtracks", "improvement", "cg_residual")}
        metrics.update(value_loss=jnp.mean(losses), skipped_updates=jnp.sum(skipped))
        return ts._replace(policy=eqx.filter(new_policy, eqx.is_array), value=value,
                           opt_state=opt_state), metrics

    # --- a segment ---------------------------------------------------------------------------------
    def run_segment(self, ts: TrainState, hp: HParams):
        """``iterations_per_segment`` training iterations; metrics have a leading iteration axis."""
        return jax.lax.scan(lambda s, _: self.iteration(s, hp), ts, None,
                            length=self.iterations_per_segment)

    # --- acting ------------------------------------------------------------------------------------
    def act(self, policy_params, obs_stats, obs):
        """Deterministic action for one (raw) observation."""
        if self.config.normalize_obs:
            obs = normalization.normalize(obs_stats, obs)
        return self.policy(policy_params)(obs)

    def _act_on_state(self, policy_params, obs_stats, state):
        return self.act(policy_params, obs_stats, state.obs)

    def policy_fn(self, params: dict):
        """``state -> action`` for :func:`walkerjax.evaluation.evaluate`; the parameters travel as
        pytree leaves (a ``Partial``), so new weights reuse the compiled evaluation program."""
        return jax.tree_util.Partial(self._act_on_state, params["policy"], params["obs_stats"])
