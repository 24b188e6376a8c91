"""Experiment tracking: ``TrainConfig.logger`` as a consumer of :func:`walkerjax.train`'s progress.

``train()`` builds one :class:`Logger` from the config (:func:`make`), calls
``start(config, run_info, history)`` once before the first segment it runs, ``log_segment(info)``
after each finished segment (the same info dict the ``callback`` gets; ``info["metrics"]`` holds
that segment's per-iteration arrays) and ``close()`` at the end. Values of ``logger``:

* ``"none"`` (default): nothing; ``metrics.csv`` is written once, when the run ends.
* ``"csv"``: ``metrics.csv`` in the run directory gets each segment's rows as the segment ends,
  so a running job can be watched (``tail -f``); train() then does not rewrite it at the end.
* ``"tensorboard"``: TensorBoard event files in ``OUT/tensorboard/`` (``tensorboard --logdir
  runs``), written with ``tensorboardX`` (no TensorFlow; ``pip install 'walkerjax[tracking]'``):
  one scalar per metric and iteration, tag = metric name (as in metrics.csv), step = env steps;
  the config and run_info as text at step 0.
* ``"wandb"``: Weights & Biases (``pip install wandb``; project ``$WANDB_PROJECT`` or
  ``walkerjax``, run name = the run directory's name, files under ``OUT/wandb/``): config and
  run_info as the run's config, then the same scalars as TensorBoard, step = env steps.

A resumed run (``resume=True``) rewrites metrics.csv with the rows of the segments done before
(``history``) and tells TensorBoard to drop events past the resumed step (``purge_step``); W&B
starts a new run. Sweeps take no logger (they write sweep.csv and sweep.json).
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np

from walkerjax.config import LOGGERS, ConfigError, TrainConfig
from walkerjax.reporting import write_metrics_csv

# logger -> (module it needs, install hint)
_NEEDS = {"tensorboard": ("tensorboardX", "pip install tensorboardX (or pip install "
                                          "'walkerjax[tracking]')"),
          "wandb": ("wandb", "pip install wandb")}


def check(config: TrainConfig) -> None:
    """Raises :class:`ConfigError` when ``config.logger`` needs a package that is not installed
    (without importing it)."""
    need = _NEEDS.get(config.logger)
    if need and importlib.util.find_spec(need[0]) is None:
        raise ConfigError(f"TrainConfig.logger={config.logger!r} needs the {need[0]} package, "
                          f"which is not installed: {need[1]}")


def scalars(metrics: dict) -> dict[str, np.ndarray]:
    """The per-iteration curves a logger records: the 1-D metrics (the columns of metrics.csv)
    except ``env_steps``, which is their step."""
    return {k: np.asarray(v) for k, v in metrics.items() if np.ndim(v) == 1 and k != "env_steps"}


class Logger:
    """The ``"none"`` logger, and the interface the others implement."""

    writes_metrics_csv = False       # True: train() leaves metrics.csv to this logger

    def start(self, config: TrainConfig, run_info: dict, history: dict) -> None:
        """Before the first segment this process runs; ``history`` holds the per-iteration
        metrics of the segments a resumed run did before (empty otherwise)."""

    def log_segment(self, info: dict) -> None:
        """After each finished segment: train()'s progress dict, ``info["metrics"]`` the
        segment's per-iteration arrays (``env_steps`` among them)."""

    def close(self) -> None:
        """At the end of the run (also when it fails)."""


class CSVLogger(Logger):
    writes_metrics_csv = True

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows = 0

    def start(self, config, run_info, history):
        self.path.unlink(missing_ok=True)         # a resumed run: only the rows it keeps
        if history:
            write_metrics_csv(self.path, history)
            self.rows = len(history["env_steps"])

    def log_segment(self, info):
        m = info["metrics"]
        write_metrics_csv(self.path, m, first_iteration=self.rows + 1, append=self.rows > 0)
        self.rows += len(m["env_steps"])


class TensorBoardLogger(Logger):
    def __init__(self, logdir: Path):
        self.logdir = Path(logdir)
        self.writer = None

    def start(self, config, run_info, history):
        import logging

        from tensorboardX import SummaryWriter
        # NaN (an iteration in which no episode ended) is logged as NaN, without a warning each
        logging.getLogger("tensorboardX.x2num").setLevel(logging.ERROR)
        done = int(history["env_steps"][-1]) if history else 0
        # purge_step: TensorBoard drops events at or past it written before (a resumed run
        # re-logs the steps after its checkpoint)
        self.writer = SummaryWriter(logdir=str(self.logdir), purge_step=done + 1, flush_secs=10)
        for tag, obj in (("config", config.to_dict()), ("run_info", run_info)):
            text = json.dumps(obj, indent=2, default=str)
            self.writer.add_text(tag, "    " + text.replace("\n", "\n    "), global_step=0)
        self.writer.flush()

    def log_segment(self, info):
        m = info["metrics"]
        steps = [int(s) for s in m["env_steps"]]
        for tag, values in scalars(m).items():
            for step, v in zip(steps, values):
                self.writer.add_scalar(tag, float(v), global_step=step)
        self.writer.flush()

    def close(self):
        if self.writer is not None:
            self.writer.close()


class WandbLogger(Logger):
    def __init__(self, out: Path | None):
        self.out = out
        self.run = None

    def start(self, config, run_info, history):
        import wandb
        kwargs = dict(project=os.environ.get("WANDB_PROJECT", "walkerjax"),
                      config={**config.to_dict(), "run_info": run_info})
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            kwargs.update(name=self.out.name, dir=str(self.out))
        self.run = wandb.init(**kwargs)

    def log_segment(self, info):
        m = info["metrics"]
        curves = scalars(m)
        for i, step in enumerate(m["env_steps"]):
            self.run.log({k: float(v[i]) for k, v in curves.items()}, step=int(step))

    def close(self):
        if self.run is not None:
            self.run.finish()


def make(config: TrainConfig) -> Logger:
    """The logger ``config.logger`` names (:class:`ConfigError` when its package is missing)."""
    check(config)
    out = Path(config.out_dir) if config.out_dir else None
    if config.logger == "csv":
        return CSVLogger(out / "metrics.csv")
    if config.logger == "tensorboard":
        return TensorBoardLogger(out / "tensorboard")
    if config.logger == "wandb":
        return WandbLogger(out)
    if config.logger != "none":
        raise ConfigError(f"TrainConfig.logger={config.logger!r} is invalid: choose one of "
                          f"{LOGGERS}")
    return Logger()
