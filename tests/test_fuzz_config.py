"""Fuzzed ``--set`` combinations: every one is either accepted, or refused before anything compiles
with a one-line :class:`ConfigError` naming the key it refuses. Accepted combinations of numeric
hyperparameters (traced values: one compiled program serves them all) each run a training segment.

The draws: 420 combinations of 1-3 ``key=value`` pairs over every TrainConfig field, Brax aliases,
``env.*`` options, misspelt and unknown keys, with values of every type and YAML oddities.
"""

from __future__ import annotations

import dataclasses
import random

import jax
import numpy as np
import pytest

from walkerjax.config import NUMERIC_FIELDS, ConfigError, TrainConfig
from walkerjax.config_io import ALIASES, apply_overrides, parse_value
from walkerjax.training import Program

# The tiny static configuration of tests/test_train.py (its compiled programs are cached).
BASE = TrainConfig(env="passive_walker", algo="ppo", total_steps=1024, num_envs=8,
                   rollout_length=8, epochs=2, minibatches=2, segments=2,
                   policy_hidden=(16, 16), value_hidden=(16, 16), episode_seconds=1.0,
                   env_overrides={"ctrl_hz": 50}, lr_schedule="cosine", beta0=0.5,
                   beta_decay=0.5, bc_steps=2048, bc_epochs=3, bc_batch_size=64,
                   bc_learning_rate=1e-2)
KEYS = ([f.name for f in dataclasses.fields(TrainConfig)] + list(NUMERIC_FIELDS) * 2
        + ["env.ctrl_hz", "env.reset_noise", "env.no_such_option", "learning_rat", "Gamma",
           "num_timesteps", "unroll_length", "discounting", "entropy_cost", "", "env.", "a.b"])
VALUES = ["0", "1", "-1", "2", "0.5", "2.5", "1e-3", "1e-5", "3e-4", "1e6", "1e30", "-0.0",
          "true", "no", "~", "null", "None", "nan", ".inf", "-.inf", "[1, 2]", "[]", "[8,",
          "{a: 1}", "'x'", '""', "", "0x10", "1_000", "3e", "ppo", "trpo", "cosine", "jax",
          "[16, 16]", "(16,)", "1:2", "é", "10**3", "runs/x", "passive_walker", "go1"]
DRAWS = 420


def _draws():
    rng = random.Random(1234)
    for _ in range(DRAWS):
        yield [f"{rng.choice(KEYS)}={rng.choice(VALUES)}" for _ in range(rng.randint(1, 3))]


def _outcomes():
    accepted, refused = [], []
    for pairs in _draws():
        try:
            cfg = apply_overrides(BASE, pairs).validate()
            if cfg.env != BASE.env or cfg.env_overrides != BASE.env_overrides:
                cfg.check_env()
        except ConfigError as e:
            refused.append((pairs, str(e)))
        else:
            accepted.append((pairs, cfg))
    return accepted, refused


@pytest.fixture(scope="module")
def outcomes():
    return _outcomes()


def test_every_refusal_is_one_line_naming_a_key_it_was_given(outcomes):
    accepted, refused = outcomes
    assert len(accepted) > 20 and len(refused) > 200          # the draws probe both sides
    for pairs, msg in refused:
        assert "\n" not in msg, (pairs, msg)
        keys = [p.split("=", 1)[0].strip() for p in pairs]
        # Brax's names are refused under the field they set (config_io.ALIASES).
        names = [ALIASES.get(k, k) for k in keys if k]
        assert any(n in msg for n in names) or "key before '='" in msg, (pairs, msg)


def test_accepted_combinations_hold_what_was_set(outcomes):
    accepted, _ = outcomes
    for pairs, cfg in accepted:
        keys = [p.split("=", 1)[0].strip() for p in pairs]
        for key, pair in zip(keys, pairs):
            if key in NUMERIC_FIELDS and keys.count(key) == 1:
                assert getattr(cfg, key) == parse_value(pair.split("=", 1)[1].strip()), pairs


def test_accepted_numeric_combinations_each_run_a_training_segment(outcomes):
    accepted, _ = outcomes
    numeric = [(pairs, cfg) for pairs, cfg in accepted
               if cfg.replace(**{f: getattr(BASE, f) for f in NUMERIC_FIELDS}) == BASE]
    assert len(numeric) >= 12
    program = Program(BASE)
    init, segment = jax.jit(program.init), jax.jit(program.run_segment)
    key = jax.random.PRNGKey(0)
    for pairs, cfg in numeric:
        hp = cfg.hparams()
        state, _ = init(key, hp)
        state, metrics = segment(state, hp)
        assert np.asarray(metrics["env_steps" if "env_steps" in metrics else "iteration"]).shape \
            == (program.iterations_per_segment,), pairs
        for leaf in jax.tree.leaves((state.policy, state.value, state.opt_state)):
            assert np.all(np.isfinite(np.asarray(leaf))), (pairs, "non-finite parameters")
