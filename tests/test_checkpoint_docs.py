"""docs/checkpoints.md says what it does: its numpy loader gives ``Program.act``'s action for a
committed BipedalWalker run (squashed, state-dependent std, normalised observations) and for a
fresh policy of the other kind; its CheckpointManager snippet lists and restores ``checkpoints/``."""

from __future__ import annotations

import re
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax import checkpoint as ckpt
from walkerjax import normalization
from walkerjax.config import TrainConfig
from walkerjax.train import load_run, save_run
from walkerjax.training import Program

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "checkpoints.md").read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", DOC, re.S)


def _loader():
    code = next(b for b in BLOCKS if "def load_policy" in b)
    scope: dict = {}
    exec(code, scope)
    return scope["load_policy"]


def _compare(program, params, run, obs):
    numpy_act = _loader()(str(run))
    want = jax.vmap(lambda o: program.act(params["policy"], params["obs_stats"], o))(obs)
    got = np.stack([numpy_act(np.asarray(o)) for o in obs])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_numpy_loader_matches_act_on_a_committed_bipedal_run():
    run = ROOT / "examples" / "results" / "bw_normal_cpu_seed1"
    program, params = load_run(run)
    assert program.config.squash and program.config.state_dependent_std
    stats = params["obs_stats"]
    obs = stats.mean + jnp.sqrt(stats.var) * jax.random.normal(jax.random.PRNGKey(0), (16, 24)) * 3
    _compare(program, params, run, obs)


@pytest.mark.parametrize("normalize_obs", [True, False])
def test_numpy_loader_matches_act_without_squash_or_state_dependent_std(tmp_path, normalize_obs):
    cfg = TrainConfig(env="passive_walker", squash=False, state_dependent_std=False,
                      normalize_obs=normalize_obs, policy_hidden=(16, 8), value_hidden=(8,))
    program = Program(cfg)
    policy, value = program._make_networks(jax.random.PRNGKey(1))
    # Non-trivial weights in the last layer and statistics, so every term shows.
    policy = eqx.tree_at(lambda p: p.mlp.weights[-1], policy, policy.mlp.weights[-1] * 50)
    k = jax.random.split(jax.random.PRNGKey(2), 3)
    stats = normalization.RunningStats(jax.random.normal(k[0], (11,)),
                                       jnp.exp(jax.random.normal(k[1], (11,))), jnp.asarray(100.0))
    params = {"policy": eqx.filter(policy, eqx.is_array), "value": eqx.filter(value, eqx.is_array),
              "obs_stats": stats, "reward_stats": normalization.init(1)}
    save_run(cfg, params, tmp_path)
    _compare(program, params, tmp_path, jax.random.normal(k[2], (16, 11)) * 2)


def test_checkpoint_manager_snippet_lists_and_restores_the_segments(tmp_path):
    for segment in (1, 2, 3):
        ckpt.save(tmp_path, segment, {"a": np.arange(4) * segment}, keep=2)
    code = next(b for b in BLOCKS if "CheckpointManager" in b)
    scope: dict = {}
    exec(code.replace("RUN/checkpoints", str(tmp_path / "checkpoints")), scope)
    assert scope["manager"].all_steps() == [2, 3]
    np.testing.assert_array_equal(scope["state"]["a"], np.arange(4) * 3)
