"""Where one PPO training iteration spends its time: physics, acting, and the learner's update.

Four programs on the same env, backend, batch and recipe, each compiled apart and timed as the
median of ``repeats`` runs of ``iterations`` iterations:

* **physics**: ``rollout_length`` auto-reset env steps driven by the env's expert (no network);
* **sampled**: the same env steps under the policy's sampled actions
  (:func:`walkerjax.rollout.sample_actions`), without the value passes, log-probabilities
  (dropped by XLA: unused here) and expert labels;
* **rollout**: :func:`walkerjax.rollout.rollout` (policy sampling and the value passes on top of
  the physics), returning its trajectories;
* **iteration**: :meth:`walkerjax.training.Program.iteration` (rollout, reward normalisation, GAE,
  the ``epochs`` x ``minibatches`` update, observation statistics), returning the state and
  metrics, as :meth:`walkerjax.training.Program.run_segment` does.

The timed runs of the four alternate, so a slow spell of a shared machine hits all of them.

The differences are the acting cost (rollout - physics), split into the policy's sampling with
the physics under its actions (sampled - physics) and the value passes, log-probabilities and
expert labels (rollout - sampled), and the update cost (iteration - rollout) per iteration. The
physics row is driven by the expert, the rollout by the policy's sampled actions: on MJX, whose
vmapped constraint solver iterates until the batch's last env converges (up to its cap),
exploratory actions make the physics itself dearer, and "sampling" holds that too (the passive
walker's physics runs 52 % faster under the expert than under noise, and about as fast once the
solver's early exit is taken away: ``benchmarks/solver_iterations.py``). Prints a table and writes
``learner_profile.json`` under ``$OUT`` (default ``benchmarks/results``).

    python benchmarks/learner_profile.py --env passive_walker --backends mujoco jax --batches 256
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
from common import add_recipe_args, recipe, table, write

from walkerjax.envs import step_batch
from walkerjax.rollout import rollout, sample_actions
from walkerjax.training import Program


def breakdown(config, iterations: int, repeats: int) -> dict:
    """Seconds per iteration of the physics, the rollout and the whole iteration of ``config``."""
    program = Program(config)
    hp = config.hparams()
    ts, _ = jax.jit(program.init)(jax.random.PRNGKey(config.seed), hp)
    env = program.env
    expert = jax.vmap(env.unwrapped.expert_action)

    def drive(ts, action):
        """The env observations after ``iterations x rollout_length`` auto-reset steps under
        ``action(state, key)``."""
        def step(carry, _):
            s, key = carry
            key, k = jax.random.split(key)
            return (step_batch(env, s, action(s, k)), key), None
        return jax.lax.scan(step, (ts.env_state, ts.key), None,
                            length=iterations * config.rollout_length)[0][0].obs

    def physics(ts):
        return drive(ts, lambda s, _: expert(s))

    def sampled(ts):       # the policy's sampled actions; no value passes, no labels
        policy = program.policy(ts.policy)
        return drive(ts, lambda s, k: sample_actions(program, policy, ts.obs_stats, s.obs, k)[3])

    # The rollout and iteration programs return all they compute (state, trajectories, metrics),
    # as training does: returning a part would let XLA drop the rest (the value passes of an
    # unused trajectory, the last update of the value net) and time less than training pays.
    def acting(ts):
        return jax.lax.scan(lambda t, _: rollout(program, t), ts, None, length=iterations)

    def whole(ts):
        return jax.lax.scan(lambda t, _: program.iteration(t, hp), ts, None, length=iterations)

    programs, out = {}, {}
    for name, fn in (("physics", physics), ("sampled", sampled), ("rollout", acting),
                     ("iteration", whole)):
        t = time.perf_counter()
        programs[name] = jax.jit(fn).lower(ts).compile()
        out[name] = {"compile_s": time.perf_counter() - t, "runs_s": []}
        jax.block_until_ready(programs[name](ts))                  # warm-up
    for _ in range(repeats):        # interleaved, so a slow spell of the machine hits all of them
        for name, compiled in programs.items():
            t = time.perf_counter()
            jax.block_until_ready(compiled(ts))
            out[name]["runs_s"].append(time.perf_counter() - t)
    for v in out.values():
        v["s_per_iteration"] = statistics.median(v["runs_s"]) / iterations
    per = {k: v["s_per_iteration"] for k, v in out.items()}
    steps = config.num_envs * config.rollout_length
    out["acting_s"] = per["rollout"] - per["physics"]
    out["sampling_s"] = per["sampled"] - per["physics"]
    out["value_logprob_labels_s"] = per["rollout"] - per["sampled"]
    out["update_s"] = per["iteration"] - per["rollout"]
    out["train_env_steps_per_s"] = steps / per["iteration"]
    out["physics_env_steps_per_s"] = steps / per["physics"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_recipe_args(ap)
    ap.add_argument("--backends", nargs="+", default=["auto"])
    ap.add_argument("--batches", nargs="+", type=int, default=[256])
    ap.add_argument("--rollout-length", type=int, default=32)
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--name", default="learner_profile")
    args = ap.parse_args()
    base = recipe(args, rollout_length=args.rollout_length)
    rows, results = [], []
    for backend in args.backends:
        for batch in args.batches:
            cfg = base.replace(backend=backend, num_envs=batch, checkpoint=False)
            r = breakdown(cfg, args.iterations, args.repeats)
            per = {k: r[k]["s_per_iteration"] for k in ("physics", "rollout", "iteration")}
            results.append({"env": args.env, "backend": backend, "batch": batch, **r})
            rows.append([backend, batch, per["physics"] * 1e3, r["acting_s"] * 1e3,
                         r["sampling_s"] * 1e3, r["value_logprob_labels_s"] * 1e3,
                         r["update_s"] * 1e3, per["iteration"] * 1e3,
                         f"{r['update_s'] / per['iteration']:.0%}",
                         r["train_env_steps_per_s"], r["physics_env_steps_per_s"]])
            table(f"{args.env}: ms per training iteration ({base.rollout_length} steps x batch)",
                  ["backend", "batch", "physics", "acting", "of it: sampling",
                   "of it: value, log-prob, labels", "update", "iteration",
                   "update share", "train steps/s", "physics steps/s"], rows)
            write(args.name, {"settings": {"iterations": args.iterations,
                                           "recipe": base.to_dict()},
                              "rows": results})


if __name__ == "__main__":
    main()
