"""The normal -> hardcore warm start on the BipedalWalker envs (CPU smoke test of the transfer path
that examples/bipedal_transfer.py runs at scale): a sweep job's params become a run directory,
and a hardcore run started from it begins exactly at those params with its own hyperparameters.

Both runs step native C MuJoCo (``backend="mujoco"``, what CPU runs of examples/bipedal_transfer.py
set): the test takes about half the time it takes on MJX (most of it compiling), and the warm
start under test (the policy and the normaliser statistics carried over) is the same on every
physics backend."""

import argparse
import importlib.util
from pathlib import Path

import jax
import numpy as np

import walkerjax as wj
from walkerjax.train import load_run, save_run

SMALL = dict(num_envs=8, rollout_length=16, total_steps=128, segments=1, epochs=1, minibatches=2,
             policy_hidden=(16, 16), value_hidden=(16, 16), checkpoint=False,
             normalize_reward=True, backend="mujoco")


def test_hardcore_warm_starts_from_a_normal_sweep_job(tmp_path):
    normal = wj.TrainConfig(env="bipedal_walker", **SMALL)
    result = wj.sweep(normal, {"seed": [0]}, keep_params=True, progress=False)
    src = save_run(result.configs[0], result.params[0], tmp_path / "normal_seed0")
    _, loaded = load_run(src)
    for k in ("policy", "obs_stats", "reward_stats"):
        for a, b in zip(jax.tree.leaves(loaded[k]), jax.tree.leaves(result.params[0][k])):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    # (with a per-env terrain curriculum: all envs start on level 0, its mean a training metric)
    warm = wj.TrainConfig(env="bipedal_walker_hardcore", init_from=str(src), learning_rate=1e-4,
                          clip_eps=0.3, env_overrides={"terrain_levels": 4}, **SMALL)
    run = wj.train(warm, progress=False)
    assert run.metrics["clip_eps"][0] == np.float32(0.3)
    assert run.metrics["terrain_level"].tolist() == [0.0]     # no episode ended in 16 steps
    # one update from the normal policy, not from a fresh initialisation
    moved = [float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) for a, b in
             zip(jax.tree.leaves(run.params["policy"]), jax.tree.leaves(loaded["policy"]))]
    assert 0 < max(moved) < 0.05
    # the normalisers continue from the normal run's statistics
    assert float(run.params["obs_stats"].count) > float(loaded["obs_stats"].count)
    assert float(run.params["reward_stats"].count) > float(loaded["reward_stats"].count)


def test_scratch_curriculum_chains_its_stages(tmp_path):
    """examples/bipedal_transfer.py --phases scratch --curriculum: a fresh policy on the first
    stage's easier courses, then each job continues its own stage-0 job on Gymnasium's hardcore."""
    path = Path(__file__).resolve().parents[1] / "examples" / "bipedal_transfer.py"
    spec = importlib.util.spec_from_file_location("bipedal_transfer", path)
    transfer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(transfer)
    shape = {k: v for k, v in SMALL.items() if k not in ("checkpoint",)}
    args = argparse.Namespace(
        out=str(tmp_path), seeds=[0, 1], num_envs=None, rollout_length=None, segments=None,
        normal_steps=None, hardcore_steps=128, transfer_lrs=[1e-4], transfer_clips=[0.3],
        eval_episodes=1, curriculum=[transfer._stage("obstacle_prob=0.1:128")],
        stage_eval_episodes=1, time_limit=None, eval_reserve=0.0, phases=["scratch"],
        normal_grid={}, transfer_from=[],
        overrides=[f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in shape.items()])
    logs = []
    rows = transfer.run(args, log=logs.append)["rows"]
    assert [r["phase"] for r in rows] == ["scratch_curriculum0"] * 2 + ["hardcore_scratch"] * 2
    assert [r["seed"] for r in rows] == [0, 1, 0, 1]
    for seed in (0, 1):     # the final stage of seed s starts from stage 0's job of seed s
        start = wj.load_config(Path(rows[2 + seed]["init_from"]) / "config.json")
        assert start.seed == seed and start.init_from is None
        assert start.env_overrides["obstacle_prob"] == 0.1
        assert rows[2 + seed]["steps_before"] == 128   # its curve continues stage 0's
    assert "curriculum stage 0: {'obstacle_prob': 0.1}" in logs
    final = wj.load_config(tmp_path / "hardcore_scratch" / "job1" / "config.json")
    assert final.seed == 1 and "obstacle_prob" not in final.env_overrides   # Gymnasium's courses
    assert final.init_from == rows[3]["init_from"]
    assert (tmp_path / "curves_scratch.png").exists()
