"""What auto-resetting costs: ``AutoResetWrapper.step_batch`` (fresh episodes built only at control
steps where an env ended) against ``jax.vmap(env.step)`` (a fresh episode built for every env at
every step, then picked), in one process, the two programs timed in alternation (``--rounds``) so
that a noisy machine shifts both alike; medians and their ratio.

    python benchmarks/auto_reset_cost.py --envs bipedal_walker passive_walker --backend mujoco

Actions are uniform random (episodes end often, as early in training) or the env's expert
(``--policies``). The condition is on for every env here (``lazy_reset=True``); by default only
envs that declare ``costly_reset`` (BipedalWalker) get it. Writes auto_reset_cost.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax

from common import table, write

import walkerjax as wj
from walkerjax.envs import AutoResetWrapper, step_batch


def program(env, batched: bool, policy: str, n: int, steps: int):
    def run(keys):
        def body(s, k):
            a = (jax.vmap(env.unwrapped.expert_action)(s) if policy == "expert"
                 else jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0))
            s = step_batch(env, s, a) if batched else jax.vmap(env.step)(s, a)
            return s, s.done.max()
        s, ended = jax.lax.scan(body, jax.vmap(env.reset)(keys), jax.random.split(keys[0], steps))
        return s.obs, ended.mean()
    return jax.jit(run)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", nargs="+", default=["bipedal_walker", "passive_walker"])
    p.add_argument("--backend", default="mujoco")
    p.add_argument("--policies", nargs="+", default=["random", "expert"])
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    rows = []
    for name in args.envs:
        # lazy_reset forced on: step_batch's condition whether or not the env declares
        # costly_reset (the passive walker does not)
        env = AutoResetWrapper(wj.make_env(name, backend=args.backend, auto_reset=False),
                               lazy_reset=True)
        keys = jax.random.split(jax.random.PRNGKey(0), args.num_envs)
        for policy in args.policies:
            progs = {b: program(env, b, policy, args.num_envs, args.steps) for b in (False, True)}
            ended = float(jax.block_until_ready(progs[False](keys))[1])
            jax.block_until_ready(progs[True](keys))
            rates = {False: [], True: []}
            for _ in range(args.rounds):
                for b, f in progs.items():
                    t = time.perf_counter()
                    jax.block_until_ready(f(keys))
                    rates[b].append(args.num_envs * args.steps / (time.perf_counter() - t))
            every, batched = statistics.median(rates[False]), statistics.median(rates[True])
            rows.append(dict(env=name, backend=args.backend, policy=policy, num_envs=args.num_envs,
                             steps_with_an_ending=ended, vmap_step_env_steps_per_s=every,
                             step_batch_env_steps_per_s=batched, ratio=batched / every,
                             rounds_vmap_step=rates[False], rounds_step_batch=rates[True]))
    table("auto-reset: env steps/s, medians of alternating rounds",
          ["env", "backend", "policy", "envs", "steps with an ending", "vmap(step)", "step_batch",
           "ratio"],
          [[r["env"], r["backend"], r["policy"], r["num_envs"], round(r["steps_with_an_ending"], 2),
            r["vmap_step_env_steps_per_s"], r["step_batch_env_steps_per_s"], round(r["ratio"], 2)]
           for r in rows])
    write("auto_reset_cost", {"command": "python benchmarks/auto_reset_cost.py " + " ".join(
        f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in vars(args).items()), "results": rows})


if __name__ == "__main__":
    main()
