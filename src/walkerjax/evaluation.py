"""Policy evaluation: batched, jitted episode rollouts and their summary statistics.

:func:`rollout` runs ``num_envs`` environments side by side for ``num_steps`` control steps in ONE
jitted ``lax.scan``; each environment plays exactly one episode (the env must be built with
``make_env(..., auto_reset=False)``) and is frozen after its first ``done``, so nothing is counted
past the end of an episode. :func:`summarize` turns the trajectory into per-episode numbers
(distance, speed, falls, return) and :func:`evaluate` does both from an env name.
:func:`rollout_jobs` / :func:`evaluate_jobs` do the same for several policies (a sweep's jobs) in one
program.

Trajectory layout (numpy, time-major): ``traj[k][t, i]`` is step ``t`` of env ``i``.

=====================  ===========  ======================================================
key                    shape        meaning
=====================  ===========  ======================================================
``reward``             (T, N)       reward of step t (0 once the episode is over)
``done``               (T, N)       1 at the step the episode ended (termination or time)
``truncation``         (T, N)       1 where the episode ended by the time limit only
``alive``              (T, N)       1 where step t belongs to the episode (mask)
``x_position`` ...     (T, N)       every entry of the env's ``metrics`` after step t
``action``             (T, N, A)    action taken at step t
``obs``                (T, N, O)    observation the action was computed from (before step t)
``x0``                 (N,)         ``x_position`` at reset
``qpos``               (T, N, nq)   joint positions after step t (``record_qpos=True``)
``qvel``               (T, N, nv)   joint velocities after step t (``record_qpos=True``)
``qpos0``              (N, nq)      joint positions at reset (``record_qpos=True``)
``foot_heights``       (T, N, F)    foot heights, if the env has ``foot_heights(data)``
``foot_contact``       (T, N, F)    foot-ground contact (0/1), if the env provides it
``fell``               (T, N)       1 where the step ended the episode by a fall, if the env
                                    reports ``metrics["fell"]`` (else every termination is a fall)
``nonfinite_action``   (T, N)       1 where the policy's action held NaN or inf: the env did not
                                    step, the episode ended there and counts as a fall
``terrain``            pytree (N..) the episode's course, if the env keeps ``info["terrain"]``
=====================  ===========  ======================================================

Contact signal, from the env's declared capabilities (:data:`walkerjax.envs.base.CAPABILITIES`):
``state_foot_contact(state)`` (from the whole env State, e.g. its observation), else
``foot_contact(data)`` -> (F,) (any dtype, nonzero = contact), else, if the env has
``foot_heights(data)`` and ``foot_contact_height``, ``height < foot_contact_height``.

Compiled programs are cached per (env object, policy structure, shapes); a policy that is a pytree
(an ``equinox.Module`` or ``jax.tree_util.Partial`` holding its weights) has its arrays traced, so
evaluating new weights of the same network reuses the compiled program. Plain closures are static:
each new closure compiles anew.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from walkerjax.envs import make_env
from walkerjax.envs.base import Env, State, check_protocol
from walkerjax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, VmapWrapper

PolicyFn = Callable[[State], jax.Array]
SUMMARY_KEYS = ("episodes", "mean_distance", "std_distance", "mean_speed", "fall_rate",
                "mean_return", "std_return", "mean_length_s")
FINISH_KEYS = ("finish_rate", "finish_return", "finish_time_s")   # envs with a finish line
_RESERVED = {"reward", "done", "truncation", "alive", "action", "obs", "x0", "qpos", "qvel",
             "qpos0", "foot_heights", "foot_contact", "terrain", "nonfinite_action"}

_PROGRAMS: dict = {}
_MAX_PROGRAMS = 16
_ENVS: dict = {}


# --- helpers ---------------------------------------------------------------------------------
def _wrapper_chain(env: Env):
    e = env
    while True:
        yield e
        inner = e.__dict__.get("env") if hasattr(e, "__dict__") else None
        if inner is None:
            return
        e = inner


def _check_env(env: Env) -> None:
    check_protocol(env)
    for e in _wrapper_chain(env):
        if isinstance(e, AutoResetWrapper):
            raise ValueError("rollout needs an env without auto-reset: build it with "
                             "make_env(name, auto_reset=False)")
        if isinstance(e, VmapWrapper):
            raise ValueError("rollout batches the env itself: pass the unbatched env, not a "
                             "VmapWrapper")


def episode_length(env: Env) -> int | None:
    """The env's episode limit in control steps (from its ``EpisodeWrapper``), or None."""
    for e in _wrapper_chain(env):
        if isinstance(e, EpisodeWrapper):
            return e.episode_length
    return None


def _contact_fns(raw: Env):
    """(heights_fn, contact_fn) of a raw env (its declared capabilities), either None when the
    env does not have it; contact from heights below ``foot_contact_height`` when the env has
    heights and that threshold but no ``foot_contact``."""
    heights, contact, thr = raw.foot_heights, raw.foot_contact, raw.foot_contact_height
    if contact is None and heights is not None and thr is not None:
        contact = lambda data, _t=float(thr): heights(data) < _t  # noqa: E731
    return heights, contact


def _hashable(obj) -> Any:
    try:
        hash(obj)
        return obj
    except TypeError:
        return ("id", id(obj))


def where_state(keep: jax.Array, new: State, old: State) -> State:
    """``new`` where ``keep`` (a scalar: inside vmap), else ``old``; the Warp backend's
    unbatched buffers through ``mjx.Data.where``."""
    pick = lambda a, b: jnp.where(keep, a, b)  # noqa: E731
    data = new.pipeline_state
    if hasattr(data, "where"):   # mjx.Data: handles the Warp backend's unbatched buffers
        data = data.where(jnp.logical_not(keep), old.pipeline_state)
    else:
        data = jax.tree.map(pick, data, old.pipeline_state)
    return new.replace(pipeline_state=data, obs=pick(new.obs, old.obs),
                       reward=pick(new.reward, old.reward), done=pick(new.done, old.done),
                       metrics=jax.tree.map(pick, new.metrics, old.metrics),
                       info=jax.tree.map(pick, new.info, old.info))


def _build_program(env: Env, policy_static, num_envs: int, num_steps: int, record_qpos: bool,
                   jobs: bool):
    raw = env.unwrapped
    heights_fn, contact_fn = _contact_fns(raw)
    state_contact_fn = raw.state_foot_contact

    def one_step(policy, state: State, alive: jax.Array):
        action = policy(state)
        # A NaN / inf action ends the episode where it is, as a failure: the env does not step
        # (its state stays finite), the step earns nothing and counts as a fall.
        bad = jnp.logical_not(jnp.all(jnp.isfinite(action))).astype(alive.dtype)
        new = env.step(state, jnp.where(bad > 0, jnp.zeros_like(action), action))
        new = where_state((alive > 0) & (bad == 0), new, state)
        new = new.replace(done=jnp.maximum(new.done, bad).astype(new.done.dtype))
        data = new.pipeline_state
        trunc = new.info.get("truncation", jnp.zeros(()))
        out = {"reward": new.reward * alive * (1 - bad), "done": new.done * alive,
               "truncation": trunc * alive * (1 - bad), "nonfinite_action": bad * alive,
               "alive": alive, "action": action, "obs": state.obs}
        for k, v in new.metrics.items():
            if k not in _RESERVED:
                out[k] = v
        if record_qpos:
            out["qpos"] = data.qpos
            out["qvel"] = data.qvel
        if heights_fn is not None:
            out["foot_heights"] = heights_fn(data)
        if state_contact_fn is not None:
            out["foot_contact"] = jnp.asarray(state_contact_fn(new)).astype(jnp.float32)
        elif contact_fn is not None:
            out["foot_contact"] = jnp.asarray(contact_fn(data)).astype(jnp.float32)
        next_alive = alive * (1.0 - (new.done > 0).astype(alive.dtype))
        return new, next_alive, out

    def program(policy_dyn, key):
        policy = eqx.combine(policy_dyn, policy_static)
        keys = jax.random.split(key, num_envs)
        state0 = jax.vmap(env.reset)(keys)
        alive0 = jnp.ones((num_envs,), jnp.float32)

        def body(carry, _):
            state, alive = carry
            state, alive, out = jax.vmap(one_step, in_axes=(None, 0, 0))(policy, state, alive)
            return (state, alive), out

        _, traj = jax.lax.scan(body, (state0, alive0), None, length=num_steps)
        traj["x0"] = state0.metrics["x_position"]
        if "terrain" in state0.info:
            traj["terrain"] = state0.info["terrain"]
        if record_qpos:
            traj["qpos0"] = state0.pipeline_state.qpos
        return traj

    # jobs: policies stacked on a leading axis, one reset key each -> one program for them all
    return jax.jit(jax.vmap(program) if jobs else program)


# --- API -------------------------------------------------------------------------------------
def rollout(env: Env, policy_fn: PolicyFn, key: jax.Array, num_envs: int,
            num_steps: int | None = None, record_qpos: bool = False,
            log: Callable[[str], None] | None = None) -> dict[str, np.ndarray]:
    """Runs ``num_envs`` single episodes of ``env`` under ``policy_fn`` for ``num_steps`` steps.

    ``env`` is an unbatched env built with ``make_env(name, auto_reset=False)``;
    ``policy_fn(state)`` maps ONE env's State to its action (e.g. ``env.unwrapped.expert_action``).
    ``num_steps`` defaults to the env's episode limit. ``key`` seeds the resets (one split per
    env). ``record_qpos`` also records ``qpos``/``qvel`` (and ``qpos0``). ``log`` receives
    progress lines (compile / run times). Returns the numpy trajectory described in the module
    docstring.
    """
    return rollout_jobs(env, [policy_fn], [key], num_envs, num_steps, record_qpos, log)[0]


def rollout_jobs(env: Env, policy_fns: Sequence[PolicyFn], keys: Sequence[jax.Array],
                 num_envs: int, num_steps: int | None = None, record_qpos: bool = False,
                 log: Callable[[str], None] | None = None) -> list[dict[str, np.ndarray]]:
    """:func:`rollout` of several policies (e.g. a sweep's jobs), policy ``j`` from reset key
    ``keys[j]``: the trajectories are those of one :func:`rollout` each (up to the float rounding
    of a batched network evaluation, which a long chaotic episode can amplify), but policies of
    one structure (same network, different weights) run side by side in ONE compiled program, so
    the jobs share its compile and its step latency (on a GPU the short rollout is latency-bound).
    Returns one trajectory per policy, in order."""
    _check_env(env)
    if len(policy_fns) != len(keys) or not policy_fns:
        raise ValueError(f"rollout_jobs needs one reset key per policy, got {len(policy_fns)} "
                         f"policies and {len(keys)} keys")
    if num_steps is None:
        num_steps = episode_length(env)
        if num_steps is None:
            raise ValueError("num_steps is required for an env without an episode limit")
    num_envs, num_steps = int(num_envs), int(num_steps)
    if num_envs < 1 or num_steps < 1:
        raise ValueError(f"num_envs and num_steps must be >= 1, got {num_envs}, {num_steps}")
    groups: dict[tuple, list[int]] = {}       # policies of one static structure -> one program
    parts = [eqx.partition(fn, eqx.is_array) for fn in policy_fns]
    for j, (_, static) in enumerate(parts):
        leaves, treedef = jax.tree.flatten(static)
        groups.setdefault((treedef, tuple(_hashable(x) for x in leaves)), []).append(j)
    trajs: list = [None] * len(policy_fns)
    for structure, members in groups.items():
        jobs = len(members) > 1
        dyn = [parts[j][0] for j in members]
        dyn = jax.tree.map(lambda *x: jnp.stack(x), *dyn) if jobs else dyn[0]
        key = jnp.stack([keys[j] for j in members]) if jobs else keys[members[0]]
        compiled = _compiled(env, structure, parts[members[0]][1], dyn, key, num_envs, num_steps,
                             record_qpos, len(members) if jobs else None, log)
        t0 = time.perf_counter()
        if log:
            log(f"rolling out {len(members) * num_envs} episodes ({num_steps} steps, "
                f"{num_steps * env.dt:.1f} s of sim each"
                + (f"; {len(members)} policies x {num_envs}" if jobs else "") + ")...")
        traj = jax.device_get(compiled(dyn, key))
        traj = {k: jax.tree.map(np.asarray, v) for k, v in traj.items()}
        if log:
            log(f"rolled out in {time.perf_counter() - t0:.1f} s")
        for i, j in enumerate(members):
            trajs[j] = jax.tree.map(lambda a, i=i: a[i], traj) if jobs else traj
    return trajs


def _compiled(env: Env, structure: tuple, policy_static, dyn, key, num_envs: int,
              num_steps: int, record_qpos: bool, jobs: int | None, log):
    """The cached compiled rollout program for this env, policy structure and shapes."""
    cache_key = (id(env), *structure, num_envs, num_steps, bool(record_qpos), jobs)
    entry = _PROGRAMS.get(cache_key)
    if entry is None or entry[0] is not env:
        t0 = time.perf_counter()
        if log:
            log(f"compiling rollout program ({num_envs} envs x {num_steps} steps"
                + (f", {jobs} policies" if jobs else "") + ")...")
        jitted = _build_program(env, policy_static, num_envs, num_steps, record_qpos,
                                jobs is not None)
        compiled = jitted.lower(dyn, key).compile()
        if log:
            log(f"compiled in {time.perf_counter() - t0:.1f} s")
        if len(_PROGRAMS) >= _MAX_PROGRAMS:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        entry = (env, compiled)   # keeps env alive so its id cannot be reused
        _PROGRAMS[cache_key] = entry
    return entry[1]


def episode_stats(traj: dict[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
    """Per-episode arrays: ``length`` (steps), ``time`` [s], ``distance`` [m], ``speed`` [m/s],
    ``fell`` (bool), ``return``."""
    alive = np.asarray(traj["alive"], np.float64)
    T = alive.shape[0]
    length = alive.sum(0)
    n = alive.shape[1]
    last = np.clip(length.astype(int) - 1, 0, T - 1)
    x = np.asarray(traj["x_position"], np.float64)
    x_end = x[last, np.arange(n)]
    x0 = np.asarray(traj["x0"], np.float64) if "x0" in traj else x[0]
    distance = np.where(length > 0, x_end - x0, 0.0)
    time_s = length * dt
    speed = np.where(time_s > 0, distance / np.maximum(time_s, 1e-12), 0.0)
    done = np.asarray(traj["done"], np.float64) * alive
    if "fell" in traj:       # the env tells falls from other terminations (e.g. a finish line)
        fell = (np.asarray(traj["fell"], np.float64) * alive).sum(0) > 0
    elif "truncation" in traj:
        terminated = done * (1.0 - np.asarray(traj["truncation"], np.float64))
        fell = terminated.sum(0) > 0
    else:   # no truncation flag: an episode that ended before the last recorded step fell
        fell = (done.sum(0) > 0) & (length < T)
    if "nonfinite_action" in traj:    # a NaN / inf action is a failure, never walking
        fell = fell | _ever(traj, "nonfinite_action")
    ret = (np.asarray(traj["reward"], np.float64) * alive).sum(0)
    return {"length": length, "time": time_s, "distance": distance, "speed": speed,
            "fell": fell, "return": ret}


def summarize(traj: dict[str, np.ndarray], dt: float) -> dict[str, float]:
    """Episode statistics of a :func:`rollout` trajectory (control period ``dt`` seconds).

    ``mean_speed`` is each episode's distance over its survived time, averaged over episodes;
    ``fall_rate`` is the fraction of episodes terminated before the time limit; distances are
    torso ``x_position`` at the episode's last step minus at reset. An episode whose policy
    output NaN or inf ends at that step and counts as a fall; ``nonfinite_rate`` is the fraction
    of such episodes. Envs with a finish line add ``finish_rate`` and the mean return and time of
    the episodes that reached it (``finish_return``, ``finish_time_s``; None if none did).
    """
    s = episode_stats(traj, dt)
    summary = {"episodes": int(s["length"].shape[0]),
            "mean_distance": float(np.mean(s["distance"])),
            "std_distance": float(np.std(s["distance"])),
            "mean_speed": float(np.mean(s["speed"])),
            "fall_rate": float(np.mean(s["fell"])),
            "mean_return": float(np.mean(s["return"])),
            "std_return": float(np.std(s["return"])),
            "mean_length_s": float(np.mean(s["time"]))}
    if "nonfinite_action" in traj:
        summary["nonfinite_rate"] = float(np.mean(_ever(traj, "nonfinite_action")))
    if "finished" in traj:     # envs with a finish line (BipedalWalker)
        fin = _ever(traj, "finished")
        summary["finish_rate"] = float(np.mean(fin))
        # what the gait earns when nothing goes wrong: a return target above it needs a faster
        # or cheaper gait, not fewer falls (None when no episode finished)
        summary["finish_return"] = float(np.mean(s["return"][fin])) if fin.any() else None
        summary["finish_time_s"] = float(np.mean(s["time"][fin])) if fin.any() else None
    return summary


def _ever(traj: dict[str, np.ndarray], key: str) -> np.ndarray:
    """Per episode: whether ``traj[key]`` was set at some step while the episode was alive."""
    return (np.asarray(traj[key], np.float64) * np.asarray(traj["alive"], np.float64)).sum(0) > 0


def _overrides_key(overrides: dict) -> tuple:
    return tuple(sorted((k, _hashable(v)) for k, v in overrides.items()))


def get_eval_env(env_name: str, episode_seconds: float | None = None, **overrides) -> Env:
    """A memoised ``make_env(env_name, auto_reset=False, ...)``, so repeated evaluations of the
    same configuration in one process reuse the compiled rollout program."""
    key = (env_name, episode_seconds, _overrides_key(overrides))
    env = _ENVS.get(key)
    if env is None:
        env = make_env(env_name, episode_seconds=episode_seconds, auto_reset=False, **overrides)
        _ENVS[key] = env
    return env


def evaluate(env_name: str, policy_fn: PolicyFn | str = "expert", episodes: int = 100,
             seed: int = 0, env_overrides: dict | None = None, record_qpos: bool = False,
             episode_seconds: float | None = None,
             log: Callable[[str], None] | None = None) -> tuple[dict, dict]:
    """Evaluates ``policy_fn`` on ``episodes`` seeded episodes of ``env_name``.

    ``policy_fn`` is a callable of one env State, or ``"expert"`` for the env's built-in expert
    (``env.unwrapped.expert_action``). Returns ``(summary, traj)``: :func:`summarize`'s dict (plus
    ``dt``) and the :func:`rollout` trajectory.
    """
    return evaluate_jobs(env_name, [policy_fn], [seed], episodes, env_overrides, record_qpos,
                         episode_seconds, log)[0]


def evaluate_jobs(env_name: str, policy_fns: Sequence[PolicyFn | str], seeds: Sequence[int],
                  episodes: int = 100, env_overrides: dict | None = None,
                  record_qpos: bool = False, episode_seconds: float | None = None,
                  log: Callable[[str], None] | None = None) -> list[tuple[dict, dict]]:
    """:func:`evaluate` of several policies (a sweep's jobs), policy ``j`` on the episodes of
    reset seed ``seeds[j]``, as one compiled program for all policies of one network structure
    (:func:`rollout_jobs`). Returns ``(summary, traj)`` per policy, in order."""
    if len(policy_fns) != len(seeds):
        raise ValueError(f"evaluate_jobs needs one seed per policy, got {len(policy_fns)} "
                         f"policies and {len(seeds)} seeds")
    overrides = dict(env_overrides or {})
    if overrides.get("backend") == "warp":    # MuJoCo Warp's contact buffers: one per world
        overrides.setdefault("warp_worlds", len(policy_fns) * int(episodes))
    env = get_eval_env(env_name, episode_seconds, **overrides)
    fns = []
    for fn in policy_fns:
        if isinstance(fn, str):
            if fn != "expert":
                raise ValueError(f"unknown policy {fn!r}: pass a callable or 'expert'")
            if env.unwrapped.expert_action is None:
                raise ValueError(f"env {env_name!r} has no expert_action")
            fn = env.unwrapped.expert_action
        fns.append(fn)
    trajs = rollout_jobs(env, fns, [jax.random.key(int(s)) for s in seeds], episodes,
                         record_qpos=record_qpos, log=log)
    results = []
    for traj in trajs:
        summary = summarize(traj, env.dt)
        summary["dt"] = float(env.dt)
        results.append((summary, traj))
    return results
