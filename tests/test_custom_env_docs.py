"""docs/custom_envs.md's example env (examples/custom_env.py, shown whole on the page) registers,
passes the protocol check, trains with PPO to push the sled forward, and evaluates; an env missing
part of the protocol is refused by make_env."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import jax.numpy as jnp
import pytest

from walkerjax import envs, evaluation

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "custom_env.py"


@pytest.fixture(scope="module")
def doc_run():
    saved = dict(envs._REGISTRY)                  # "sled" is registered for this file only
    yield runpy.run_path(str(EXAMPLE), run_name="__main__")
    envs._REGISTRY.clear()
    envs._REGISTRY.update(saved)


def test_the_page_shows_the_example_file_as_it_is():
    doc = (ROOT / "docs" / "custom_envs.md").read_text()
    assert re.findall(r"```python\n(.*?)```", doc, re.S) == [EXAMPLE.read_text()]


def test_the_documented_env_trains_and_evaluates(doc_run):
    result = doc_run["result"]
    assert "sled" in envs.available()
    ret = result.metrics["episode_return"]
    assert ret[-1] > 1.5, ret                      # metres pushed in 2 s; a random policy: ~0
    summary, traj = evaluation.evaluate("sled", result.policy_fn(), episodes=4)
    assert summary["mean_distance"] > 1.5 and summary["fall_rate"] == 0
    zero, _ = evaluation.evaluate("sled", lambda s: jnp.zeros(1), episodes=4)
    assert abs(zero["mean_distance"]) < 0.2        # the reset's velocity noise only


def test_make_env_refuses_an_env_that_breaks_the_protocol(doc_run):
    class NoSize(doc_run["Sled"]):
        observation_size = 0
    envs.register("no_size", NoSize, episode_seconds=1.0)
    with pytest.raises(TypeError, match="env NoSize: observation_size must be a positive int"):
        envs.make_env("no_size")
