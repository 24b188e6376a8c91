"""Best-on-eval: deterministic evaluations during training and the best policy so far.

With ``TrainConfig.eval_every = N > 0``, :func:`walkerjax.train` evaluates the policy at the
start (after behaviour cloning or the warm start), after every N-th segment and after the last:
``eval_episodes`` deterministic episodes from reset seed :data:`EVAL_SEED`. That is not the seed
of the final report (``walkerjax train``/``eval`` use 1), so the episodes that pick the best
policy do not also grade it. PPO fine-tuning of a chaotic gait can end worse than it passed
through (or than the cloned start); the kept policy is the best one evaluated.

The run directory gets ``evals.json`` (every evaluation and the best) and ``best_params/`` (the
layout of ``params/``), both rewritten as training goes, so a resumed run carries on from them.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

from walkerjax import checkpoint as ckpt
from walkerjax.reporting import write_json

EVAL_SEED = 1000
BEST_DIR = "best_params"
EVALS_FILE = "evals.json"
_KEYS = ("mean_return", "std_return", "mean_distance", "fall_rate")


def best_of(evals: list[dict]) -> dict | None:
    """The evaluation with the highest mean return (the earliest of equals), or None."""
    return max(evals, key=lambda e: e["mean_return"], default=None)


def write_evals(out: Path, episodes: int, evals: list[dict]) -> None:
    """``out/evals.json``: the evaluations (reset seed :data:`EVAL_SEED`) and the best of them."""
    write_json(Path(out) / EVALS_FILE, {"seed": EVAL_SEED, "episodes": episodes, "evals": evals,
                                        "best": best_of(evals)})


def eval_row(segment: int, env_steps: int, summary: dict) -> dict:
    """One entry of ``evals.json``: when (segments, env steps) and how well."""
    return {"segment": segment, "env_steps": int(env_steps),
            **{k: float(summary[k]) for k in _KEYS}}


class BestOnEval:
    """The evaluations of one run and its best params (``None`` until one is better than all
    before it in this process; :meth:`best_params` loads an earlier best from disk)."""

    def __init__(self, program, out: Path | None, log: Callable[[str], None] | None,
                 resume_segment: int = 0):
        self.program, self.out, self.log = program, out, log
        self.evals: list[dict] = []
        self._best_params = None
        path = out / EVALS_FILE if out else None
        if resume_segment and path is not None and path.is_file():
            self.evals = [e for e in json.loads(path.read_text())["evals"]
                          if e["segment"] <= resume_segment]

    @property
    def every(self) -> int:
        return self.program.config.eval_every

    def due(self, segment: int) -> bool:
        """Whether the policy after ``segment`` segments (0: before training) is evaluated."""
        done = {e["segment"] for e in self.evals}
        return (self.every > 0 and segment not in done
                and (segment % self.every == 0 or segment == self.program.config.num_segments))

    @property
    def best(self) -> dict | None:
        return best_of(self.evals)

    def __call__(self, segment: int, env_steps: int, params: dict) -> dict:
        c = self.program.config
        summary, _ = self.program.evaluate([params], [EVAL_SEED], c.eval_episodes)[0]
        row = eval_row(segment, env_steps, summary)
        better = self.best is None or row["mean_return"] > self.best["mean_return"]
        self.evals.append(row)
        if better:
            self._best_params = params
            if self.out:
                ckpt.save_params(self.out, params, BEST_DIR)
        if self.out:
            write_evals(self.out, c.eval_episodes, self.evals)
        if self.log:
            self.log(f"eval after segment {segment} ({env_steps:,d} env steps): return "
                     f"{row['mean_return']:.3f} +- {row['std_return']:.3f}, distance "
                     f"{row['mean_distance']:.2f} m, falls {row['fall_rate']:.0%}"
                     + (" (best so far)" if better else ""))
        return row

    def best_params(self, load: Callable[[str], dict]) -> dict | None:
        """The best params: kept from this process, else ``load(BEST_DIR)`` (a resumed run)."""
        if self.best is None:
            return None
        return self._best_params if self._best_params is not None else load(BEST_DIR)


class JobsOnEval:
    """Best-on-eval for the jobs of one sweep chunk (``TrainConfig.eval_every`` in a sweep): all
    jobs evaluated side by side in one compiled rollout (:meth:`walkerjax.training.Program.evaluate`),
    each on the same ``eval_episodes`` courses of reset seed :data:`EVAL_SEED`, and each job's best
    params kept (host arrays). ``seconds`` is what the last evaluation took."""

    def __init__(self, program, jobs: int):
        self.program = program
        self.evals: list[list[dict]] = [[] for _ in range(jobs)]
        self.best_params: list[dict | None] = [None] * jobs
        self.seconds = 0.0

    def __call__(self, segment: int, env_steps, params: list[dict]) -> None:
        """Evaluates job ``j``'s ``params[j]`` after ``segment`` segments (``env_steps[j]``)."""
        t = time.perf_counter()
        done = self.program.evaluate(params, [EVAL_SEED] * len(params),
                                     self.program.config.eval_episodes)
        for j, (summary, _) in enumerate(done):
            row = eval_row(segment, env_steps[j], summary)
            best = best_of(self.evals[j])
            if best is None or row["mean_return"] > best["mean_return"]:
                self.best_params[j] = params[j]
            self.evals[j].append(row)
        self.seconds = time.perf_counter() - t
