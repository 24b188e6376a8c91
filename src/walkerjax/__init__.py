"""walkerjax: GPU-first legged-locomotion RL on MuJoCo MJX, compiled end to end in JAX."""

from walkerjax.config import HParams, TrainConfig
from walkerjax.config_io import load_config
from walkerjax.envs import make_env
from walkerjax.sweep import SweepResult, sweep
from walkerjax.train import TrainResult, train

__version__ = "0.1.0"

__all__ = ["TrainConfig", "HParams", "load_config", "make_env", "train", "TrainResult", "sweep", "SweepResult",
           "__version__"]
