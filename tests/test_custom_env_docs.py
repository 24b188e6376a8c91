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


def test_sweep_result_evaluates_each_job_as_it_would_alone(doc_run):
    """SweepResult.evaluate groups jobs by static configuration (here two architectures) and
    gives every job the summary a separate evaluation of its params gives."""
    import jax
    import equinox as eqx

    from walkerjax import normalization
    from walkerjax.sweep import SweepResult
    from walkerjax.training import Program

    base = doc_run["wj"].TrainConfig(env="sled", num_envs=4, total_steps=64, rollout_length=16)
    configs = [base.replace(seed=0), base.replace(arch="small", seed=1), base.replace(seed=2)]
    params = []
    for i, cfg in enumerate(configs):
        policy, value = Program(cfg)._make_networks(jax.random.PRNGKey(i))
        params.append({"policy": eqx.filter(policy, eqx.is_array),
                       "value": eqx.filter(value, eqx.is_array),
                       "obs_stats": normalization.init(1), "reward_stats": normalization.init(1)})
    result = SweepResult(rows=[], metrics=[], configs=configs, compile_seconds=0.0,
                         wall_seconds=0.0, steps_per_second=0.0, programs=2, params=params)
    seeds = [7, 8, 9]
    got = result.evaluate(seeds, episodes=3)
    for cfg, p, seed, summary in zip(configs, params, seeds, got):
        alone, _ = evaluation.evaluate("sled", Program(cfg).policy_fn(p), episodes=3, seed=seed,
                                       env_overrides={"backend": "jax"})
        assert summary.keys() == alone.keys()
        for k in summary:    # batched matmuls may round differently from one job's
            assert summary[k] == pytest.approx(alone[k], rel=1e-5, abs=1e-6), k
    assert got[0]["mean_distance"] != got[2]["mean_distance"]    # own weights, own seed
    with pytest.raises(ValueError, match="one reset seed per job"):
        result.evaluate(seeds[:2])
