"""The normal -> hardcore warm start on the BipedalWalker envs (CPU smoke test of the transfer path
that examples/bipedal_transfer.py runs at scale): a sweep job's params become a run directory,
and a hardcore run started from it begins exactly at those params with its own hyperparameters.

Both runs step native C MuJoCo (``backend="mujoco"``, what CPU runs of examples/bipedal_transfer.py
set): the test takes about half the time it takes on MJX (most of it compiling), and the warm
start under test (the policy and the normaliser statistics carried over) is the same on every
physics backend."""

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

    warm = wj.TrainConfig(env="bipedal_walker_hardcore", init_from=str(src), learning_rate=1e-4,
                          clip_eps=0.3, **SMALL)
    run = wj.train(warm, progress=False)
    assert run.metrics["clip_eps"][0] == np.float32(0.3)
    # one update from the normal policy, not from a fresh initialisation
    moved = [float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) for a, b in
             zip(jax.tree.leaves(run.params["policy"]), jax.tree.leaves(loaded["policy"]))]
    assert 0 < max(moved) < 0.05
    # the normalisers continue from the normal run's statistics
    assert float(run.params["obs_stats"].count) > float(loaded["obs_stats"].count)
    assert float(run.params["reward_stats"].count) > float(loaded["reward_stats"].count)
