"""TrainConfig: validation, YAML/JSON/CLI-style loading, static keys, hyperparameter pytrees,
schedules and iteration rounding. Nothing here compiles a training program (one test traces the
PPO, TRPO and behaviour-cloning programs to see which hyperparameters they read)."""

from __future__ import annotations

import dataclasses
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax.config import ALGO_FIELDS, NUMERIC_FIELDS, ConfigError, HParams, TrainConfig
from walkerjax.config_io import apply_overrides, from_dict, load_config, parse_axis, parse_pairs
from walkerjax.sweep import _stack_jobs, expand_grid
from walkerjax import rollout
from walkerjax.algos import bc
from walkerjax.algos.base import adam, schedule
from walkerjax.algos.ppo import imitation_weight
from walkerjax.rollout import Transition
from walkerjax.training import Program


# --- validation ----------------------------------------------------------------------------------
def test_public_example_validates():
    cfg = TrainConfig(env="passive_walker", algo="ppo", total_steps=20_000, num_envs=16)
    assert cfg.validate() is cfg
    assert cfg.batch_size == 16 * 32


def test_defaults_validate():
    TrainConfig().validate()
    TrainConfig(algo="trpo").validate()
    TrainConfig(algo="bc", total_steps=1).validate()     # BC needs no PPO iteration


@pytest.mark.parametrize("changes, field, value_text, allowed", [
    # minibatches must divide num_envs * rollout_length = 16 * 32 = 512
    (dict(num_envs=16, minibatches=7), "minibatches", "7", "512"),
    (dict(learning_rate=-1e-3), "learning_rate", "-0.001", "> 0"),
    (dict(learning_rate=0.0), "learning_rate", "0.0", "> 0"),
    (dict(gamma=1.5), "gamma", "1.5", "[0, 1]"),
    (dict(gae_lambda=-0.1), "gae_lambda", "-0.1", "[0, 1]"),
    (dict(algo="sac"), "algo", "'sac'", "'ppo'"),
    (dict(arch="huge"), "arch", "'huge'", "'tiny'"),
    (dict(lr_schedule="step"), "lr_schedule", "'step'", "'cosine'"),
    (dict(ent_schedule="exp"), "ent_schedule", "'exp'", "'linear'"),
    (dict(beta_schedule="cosine"), "beta_schedule", "'cosine'", "'exponential'"),
    (dict(bc_loss="l3"), "bc_loss", "'l3'", "'huber'"),
    (dict(env="cartpole"), "env", "'cartpole'", "passive_walker"),
    (dict(backend="torch"), "backend", "'torch'", "'warp'"),
    (dict(num_envs=0), "num_envs", "0", "positive integer"),
    (dict(epochs=2.5), "epochs", "2.5", "positive integer"),
    (dict(total_steps=100, num_envs=16), "total_steps", "100", "512"),
    (dict(policy_hidden=(64, 0)), "policy_hidden", "(64, 0)", "positive layer widths"),
    (dict(value_hidden=()), "value_hidden", "()", "non-empty"),
    (dict(ent_coef=-0.1), "ent_coef", "-0.1", ">= 0"),
    (dict(backtrack_coef=1.0), "backtrack_coef", "1.0", "(0, 1)"),
    (dict(bc_holdout=0.0), "bc_holdout", "0.0", "(0, 1)"),
    (dict(episode_seconds=-1.0), "episode_seconds", "-1.0", "> 0"),
    (dict(max_kl=0.0), "max_kl", "0.0", "> 0"),
    (dict(learning_rate="fast"), "learning_rate", "'fast'", "number"),
    (dict(clip_schedule="step"), "clip_schedule", "'step'", "'cosine'"),
    (dict(clip_eps_final=-0.1), "clip_eps_final", "-0.1", ">= 0"),
    (dict(reward_clip=0.0), "reward_clip", "0.0", "> 0"),
    (dict(init_from=""), "init_from", "''", "run directory"),
    (dict(init_from=3), "init_from", "3", "run directory"),
    (dict(init_from="runs/a", bc_init=True), "init_from", "'runs/a'", "bc_init=True"),
    (dict(init_from="runs/a", algo="bc"), "init_from", "'runs/a'", "algo='bc'"),
    (dict(freeze_obs_stats=1), "freeze_obs_stats", "1", "boolean"),
    (dict(freeze_obs_stats=True, bc_init=True, normalize_obs=False), "freeze_obs_stats", "True",
     "normalize_obs=True"),
    (dict(freeze_obs_stats=True), "freeze_obs_stats", "True", "bc_init=True or init_from"),
    (dict(stagger_episodes=True), "stagger_episodes", "True", "'clock', 'expert'"),
    (dict(bc_dagger_rounds=-1, bc_init=True), "bc_dagger_rounds", "-1", "non-negative integer"),
    (dict(bc_dagger_rounds=2), "bc_dagger_rounds", "2", "bc_init=True"),
])
def test_invalid_values_name_field_value_and_allowed(changes, field, value_text, allowed):
    cfg = TrainConfig(**changes)
    with pytest.raises(ValueError) as err:
        cfg.validate()
    msg = str(err.value)
    assert f"TrainConfig.{field}={value_text} is invalid" in msg, msg
    assert allowed in msg, msg
    assert "\n" not in msg


def test_invalid_config_fails_before_compiling():
    """Program (used by train and sweep) validates first: no env is built, nothing compiles."""
    with pytest.raises(ValueError, match="minibatches=7"):
        Program(TrainConfig(num_envs=16, minibatches=7))
    with pytest.raises(ValueError, match="gamma=1.5"):
        expand_grid(TrainConfig(), {"gamma": [0.99, 1.5]})
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['bogus'\]"):
        Program(TrainConfig(env_overrides={"bogus": 1}, num_envs=16))


# --- files ---------------------------------------------------------------------------------------
def test_yaml_with_env_options_and_grid(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text(
        "algo: trpo\n"
        "num_envs: 32\n"
        "learning_rate: 1e-3        # YAML 1.1 reads this as a string; it must still be a float\n"
        "max_kl: 1                 # an int for a float field\n"
        "policy_hidden: [32, 16]\n"
        "normalize_obs: false\n"
        "env.ctrl_hz: 100\n"
        "env.alive_bonus: 0.5\n"
        "grid:\n"
        "  seed: [0, 1, 2]\n"
        "  learning_rate: [1.0e-3, 1.0e-4]\n")
    cfg, grid = load_config(path, with_grid=True)
    assert cfg.algo == "trpo" and cfg.num_envs == 32
    assert cfg.learning_rate == 1e-3 and isinstance(cfg.learning_rate, float)
    assert cfg.max_kl == 1.0 and isinstance(cfg.max_kl, float)
    assert cfg.policy_hidden == (32, 16)
    assert cfg.normalize_obs is False
    assert dict(cfg.env_overrides) == {"ctrl_hz": 100, "alive_bonus": 0.5}
    assert grid == {"seed": [0, 1, 2], "learning_rate": [1e-3, 1e-4]}
    cfg.validate()
    jobs = expand_grid(cfg, grid)
    assert len(jobs) == 6
    assert [c.seed for _, c in jobs] == [0, 0, 1, 1, 2, 2]
    assert [c.learning_rate for _, c in jobs[:2]] == [1e-3, 1e-4]
    assert all(c.static_key() == cfg.static_key() for _, c in jobs)
    # without with_grid a grid is an error that points to the sweep
    with pytest.raises(ValueError, match="grid"):
        load_config(path)


def test_a_zipped_grid_axis_pairs_its_fields_instead_of_crossing_them(tmp_path):
    from walkerjax.sweep import grid_axes, plot
    grid = {("init_from", "seed"): [("runs/a", 0), ("runs/b", 1), ("runs/c", 2)],
            "learning_rate": [1e-3, 1e-4]}
    jobs = expand_grid(TrainConfig(num_envs=16), grid)
    assert [(p["init_from"], p["seed"], p["learning_rate"]) for p, _ in jobs] == [
        ("runs/a", 0, 1e-3), ("runs/a", 0, 1e-4), ("runs/b", 1, 1e-3), ("runs/b", 1, 1e-4),
        ("runs/c", 2, 1e-3), ("runs/c", 2, 1e-4)]
    assert [(c.init_from, c.seed) for _, c in jobs[::2]] == [("runs/a", 0), ("runs/b", 1), ("runs/c", 2)]
    assert grid_axes(grid) == {"init_from": ["runs/a", "runs/b", "runs/c"], "seed": [0, 1, 2],
                               "learning_rate": [1e-3, 1e-4]}
    rows = [{**p, "final_return": float(i)} for i, (p, _) in enumerate(jobs)]
    plot(rows, grid, tmp_path / "sweep.png")       # one panel per field with several values
    assert (tmp_path / "sweep.png").stat().st_size > 0
    with pytest.raises(ValueError, match=r"zips 2 fields: each value must be a tuple of 2"):
        expand_grid(TrainConfig(), {("init_from", "seed"): [("runs/a", 0), ("runs/b",)]})


def test_yaml_without_grid_and_base(tmp_path):
    path = tmp_path / "cfg.yml"
    path.write_text("total_steps: 4096\n")
    base = TrainConfig(num_envs=16, env_overrides={"ctrl_hz": 100})
    cfg = load_config(path, base=base)
    assert isinstance(cfg, TrainConfig)
    assert (cfg.total_steps, cfg.num_envs, dict(cfg.env_overrides)) == (4096, 16, {"ctrl_hz": 100})
    cfg2, grid = load_config(path, with_grid=True)
    assert grid == {} and cfg2.num_envs == TrainConfig().num_envs


def test_json_with_env_options_and_grid(tmp_path):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps({
        "env": "go1", "algo": "ppo", "value_hidden": [64], "env.use_prior": False,
        "env_overrides": {"ctrl_hz": 20}, "beta0": 1, "grid": {"arch": ["tiny", "small"]}}))
    cfg, grid = load_config(path, with_grid=True)
    assert cfg.env == "go1" and cfg.value_hidden == (64,)
    assert dict(cfg.env_overrides) == {"use_prior": False, "ctrl_hz": 20}
    assert cfg.beta0 == 1.0 and isinstance(cfg.beta0, float)
    assert grid == {"arch": ["tiny", "small"]}
    with pytest.raises(ValueError, match="grid"):
        load_config(path)


def test_bad_files(tmp_path):
    listing = tmp_path / "list.json"
    listing.write_text("[1, 2]")
    with pytest.raises(ValueError, match="mapping"):
        load_config(listing)
    typo = tmp_path / "typo.yaml"
    typo.write_text("learning_rat: 0.1\n")
    with pytest.raises(ValueError, match="learning_rat"):
        load_config(typo)


def test_config_dict_round_trip():
    cfg = TrainConfig(policy_hidden=(8, 8), env_overrides={"ctrl_hz": 100}, episode_seconds=2.0,
                      out_dir="runs/x", init_from="runs/y", normalize_reward=True,
                      clip_schedule="cosine", clip_eps_final=0.05, reward_clip=5.0)
    back = from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert back.policy_hidden == (8, 8)


# --- key=value overrides ---------------------------------------------------------------------------
def test_apply_overrides_coerces_types():
    base = TrainConfig(env_overrides={"reset_noise": 0.01})
    cfg = apply_overrides(base, [
        "learning_rate=1", "gamma = 0.95", "num_envs=64", "rollout_length=16.0",
        "policy_hidden=32", "value_hidden=(64, 64)", "normalize_obs=False", "bc_init=true",
        "squash=0", "algo=ppo", "env.ctrl_hz=100", "out_dir=runs/a=b",
        "normalize_reward=yes", "clip_schedule=linear", "clip_eps_final=0"])
    assert cfg.learning_rate == 1.0 and isinstance(cfg.learning_rate, float)
    assert cfg.gamma == 0.95
    assert cfg.num_envs == 64 and cfg.rollout_length == 16 and isinstance(cfg.rollout_length, int)
    assert cfg.policy_hidden == (32,) and cfg.value_hidden == (64, 64)
    assert cfg.normalize_obs is False and cfg.bc_init is True and cfg.squash is False
    assert cfg.algo == "ppo"
    assert dict(cfg.env_overrides) == {"reset_noise": 0.01, "ctrl_hz": 100}
    assert cfg.out_dir == "runs/a=b"
    assert cfg.normalize_reward is True and cfg.clip_schedule == "linear"
    assert cfg.clip_eps_final == 0.0 and isinstance(cfg.clip_eps_final, float)
    assert base == TrainConfig(env_overrides={"reset_noise": 0.01})   # base unchanged
    cfg.validate()
    assert apply_overrides(base, ["policy_hidden=[16, 8]"]).policy_hidden == (16, 8)
    assert apply_overrides(base, ["policy_hidden=None"]).policy_hidden is None
    assert apply_overrides(base, ["bc_init=no"]).bc_init is False
    assert apply_overrides(base, ["init_from=runs/x"]).init_from == "runs/x"
    assert apply_overrides(base, ["init_from=None"]).init_from is None


def test_unknown_field_is_a_clear_error():
    with pytest.raises(ValueError) as err:
        apply_overrides(TrainConfig(), ["learning_rat=0.1"])
    msg = str(err.value)
    assert "unknown config field 'learning_rat'" in msg
    assert "learning_rate" in msg            # the hint
    assert "env." in msg                     # how to set env options
    with pytest.raises(ValueError, match="key=value"):
        apply_overrides(TrainConfig(), ["learning_rate"])
    with pytest.raises(ValueError, match="unknown config field 'nope'"):
        from_dict({"nope": 1})


def test_key_value_pairs_parse_as_literals_or_strings():
    assert parse_pairs(["a=1", "b=0.5", "c=True", "d=hello", "e=(1, 2)", "env.x = [3]", "f=a=b"]) \
        == {"a": 1, "b": 0.5, "c": True, "d": "hello", "e": (1, 2), "env.x": [3], "f": "a=b"}
    for bad, says in (("a", "expects key=value"), ("=1", "empty"), ("env.=1", "incomplete")):
        with pytest.raises(ConfigError, match=says) as err:
            parse_pairs([bad], flag="--set")
        assert repr(bad) in str(err.value)


def test_every_algorithm_name_has_a_learner_and_fields_of_known_algorithms():
    from walkerjax.config import ALGOS
    from walkerjax.training import ALGORITHMS
    assert set(ALGOS) == set(ALGORITHMS)
    assert set(ALGO_FIELDS) <= set(ALGOS)


def test_declared_rules_judge_every_field_and_roles_split_them():
    """Each field declares one role; the traced ones are HParams, the static ones the key. A
    wrong type in any field is refused by its declared rule, before cross-field rules run."""
    roles = {f.name: f.metadata["role"] for f in dataclasses.fields(TrainConfig)}
    assert set(roles.values()) == {"traced", "static", "run"}
    assert tuple(n for n, r in roles.items() if r == "traced") == HParams._fields == NUMERIC_FIELDS
    assert [k for k, _ in TrainConfig().static_key()] == [n for n, r in roles.items() if r == "static"]
    for f in dataclasses.fields(TrainConfig):
        with pytest.raises(ConfigError, match=rf"TrainConfig\.{f.name}=<object"):
            TrainConfig(**{f.name: object()}).validate()


def test_override_then_validate_names_the_field():
    cfg = apply_overrides(TrainConfig(num_envs=16), ["minibatches=7"])
    with pytest.raises(ValueError, match=r"TrainConfig\.minibatches=7 is invalid"):
        cfg.validate()


# --- static key and hparams ------------------------------------------------------------------------
def test_static_key_ignores_seed_numeric_and_output_fields():
    base = TrainConfig(env_overrides={"ctrl_hz": 100})
    same = base.replace(seed=3, learning_rate=1e-5, gamma=0.9, beta0=1.0, max_kl=0.05,
                        reward_scale=2.0, reward_clip=5.0, clip_eps_final=0.1,
                        out_dir="elsewhere", checkpoint=False)
    assert base.static_key() == same.static_key()
    assert hash(base.static_key()) == hash(same.static_key())
    assert len({base.static_key(), same.static_key()}) == 1


@pytest.mark.parametrize("changes", [
    dict(arch="small"), dict(policy_hidden=(16, 16)), dict(value_hidden=(16,)),
    dict(num_envs=128), dict(rollout_length=16), dict(algo="trpo"), dict(lr_schedule="cosine"),
    dict(env="go1"), dict(env_overrides={"ctrl_hz": 200}), dict(episode_seconds=1.0),
    dict(bc_init=True), dict(segments=5), dict(normalize_reward=True),
    dict(clip_schedule="linear"), dict(init_from="runs/a"),
    dict(bc_init=True, freeze_obs_stats=True), dict(stagger_episodes="clock"),
])
def test_static_key_differs_for_static_changes(changes):
    base = TrainConfig(env_overrides={"ctrl_hz": 100})
    assert base.static_key() != base.replace(**changes).static_key()


# Float fields that are static: they set the initial networks (init_std), how the BC data is split
# (bc_holdout) and the episode length in steps (episode_seconds), so they shape the program.
STATIC_FLOATS = ("init_std", "bc_holdout", "episode_seconds")
# A valid value other than the default, for each numeric field.
OTHER_VALUE = dict(learning_rate=1e-3, clip_eps=0.3, clip_eps_final=0.05, vf_coef=0.7,
                   ent_coef=0.02, ent_coef_final=0.004, gamma=0.97, gae_lambda=0.9,
                   max_grad_norm=2.0, reward_scale=3.0, reward_clip=4.0, beta0=0.7,
                   beta_decay=0.25, max_kl=0.02, cg_damping=0.3, backtrack_coef=0.6,
                   bc_learning_rate=3e-3, std_scale=0.5, std_scale_final=0.2, value_warmup=0.1,
                   obs_stats_count=1e4)


def test_every_float_hyperparameter_of_the_config_is_a_numeric_field():
    """A float field added to TrainConfig is either traced (in NUMERIC_FIELDS, so in HParams) or
    one of the known static floats; none is left out of both."""
    floats = {f.name for f in dataclasses.fields(TrainConfig)
              if isinstance(f.default, float) or f.name == "episode_seconds"}
    assert floats - set(STATIC_FLOATS) == set(NUMERIC_FIELDS)
    assert set(OTHER_VALUE) == set(NUMERIC_FIELDS)
    base = TrainConfig()                     # static floats (and e.g. num_envs) are in the key
    for f, v in dict(init_std=0.3, bc_holdout=0.2, episode_seconds=2.0, num_envs=32).items():
        assert base.replace(**{f: v}).static_key() != base.static_key(), f


@pytest.mark.parametrize("field", NUMERIC_FIELDS)
def test_a_numeric_field_changes_only_its_traced_value(field):
    """Changing one numeric field keeps the static key (the compiled program) and changes exactly
    that field's leaf of the HParams the program takes as an argument: in ``hparams()`` (train)
    and in the sweep's stacked job axis."""
    base = TrainConfig(num_envs=16, algo="trpo" if field in ALGO_FIELDS["trpo"] else "ppo",
                       bc_init=field == "obs_stats_count").validate()   # it caps a start's count
    other = base.replace(**{field: OTHER_VALUE[field]}).validate()
    assert OTHER_VALUE[field] != getattr(base, field)
    assert other.static_key() == base.static_key()
    hp, hp_other = base.hparams(), other.hparams()
    assert isinstance(hp_other, HParams)
    for f in NUMERIC_FIELDS:
        a, b = getattr(hp, f), getattr(hp_other, f)
        assert isinstance(b, jax.Array) and b.shape == () and b.dtype == jnp.float32, f
        assert float(a) == np.float32(getattr(base, f)), f
        if f == field:
            assert float(b) == np.float32(OTHER_VALUE[field])
        else:
            assert float(b) == float(a), f
    _, stacked = _stack_jobs([base, other], pad_to=3)      # the sweep's vmapped job axis
    for f in NUMERIC_FIELDS:
        want = [getattr(base, f), getattr(other, f), getattr(other, f)]
        np.testing.assert_array_equal(getattr(stacked, f), np.float32(want), err_msg=f)
    # a jitted function of the hparams takes both values without retracing: they are traced
    fn = jax.jit(lambda h: getattr(h, field) * 2.0)
    assert float(fn(hp_other)) == np.float32(OTHER_VALUE[field]) * 2
    assert float(fn(hp)) == np.float32(getattr(base, field)) * 2
    assert fn._cache_size() == 1


def _hparams_read_by(fn, *args) -> set:
    """The NUMERIC_FIELDS whose HParams leaf (``fn``'s last argument) some operation of ``fn``'s
    traced program takes as an input (an unused leaf appears in no equation)."""
    jaxpr = jax.make_jaxpr(fn)(*args).jaxpr
    hp_vars = jaxpr.invars[-len(NUMERIC_FIELDS):]
    read = {id(v) for eqn in jaxpr.eqns for v in eqn.invars} | {id(v) for v in jaxpr.outvars}
    return {f for f, v in zip(NUMERIC_FIELDS, hp_vars) if id(v) in read}


def test_every_numeric_field_reaches_the_training_program(monkeypatch):
    """Traces (does not compile) the PPO segment with every schedule and reward normalisation on,
    the TRPO segment and behaviour cloning: each numeric field is read by the program of the
    algorithm it belongs to, as a traced input (a field read from the static config instead
    would be a constant of the program: a sweep would give every job the first job's value).
    Stand-ins of the env reset, the rollout and the expert data (which read no hyperparameter
    but the rollout's std factor, an argument here) spare tracing MJX."""
    tiny = TrainConfig(env="passive_walker", num_envs=2, rollout_length=2, minibatches=1,
                       epochs=1, total_steps=4, segments=1, policy_hidden=(4,), value_hidden=(4,),
                       bc_steps=8, bc_batch_size=4, bc_epochs=1)
    key = jax.random.PRNGKey(0)
    ppo = Program(tiny.replace(lr_schedule="linear", ent_schedule="cosine",
                               clip_schedule="linear", std_schedule="linear",
                               normalize_reward=True))
    trpo = Program(tiny.replace(algo="trpo"))
    n_obs, n_act = ppo.env.observation_size, ppo.env.action_size
    z = lambda *shape: jnp.zeros((tiny.rollout_length, tiny.num_envs, *shape))  # noqa: E731
    traj = Transition(obs=z(n_obs), raw_obs=z(n_obs), raw_action=z(n_act), log_prob=z(),
                      value=z(), next_value=z(), reward=z(), termination=z(), done=z(),
                      expert_action=z(n_act), completed={k: z() for k in ("return", "length",
                                                                         "distance")},
                      nonfinite=z())
    monkeypatch.setattr(rollout, "rollout", lambda program, ts, std_scale: (ts, traj))
    for program in (ppo, trpo):
        monkeypatch.setattr(program.env, "reset", lambda k: jnp.zeros(()))   # the env state
    monkeypatch.setattr(rollout, "collect_expert",
                        lambda program, k, n: (jnp.zeros((n, n_obs)), jnp.zeros((n, n_act))))
    hp = ppo.config.hparams()
    state, _ = jax.eval_shape(ppo.init, key, hp)
    common = {"learning_rate", "max_grad_norm", "gamma", "gae_lambda", "reward_scale"}
    assert _hparams_read_by(ppo.run_segment, state, hp) == common | {
        "clip_eps", "clip_eps_final", "vf_coef", "ent_coef", "ent_coef_final", "reward_clip",
        "beta0", "beta_decay", "std_scale", "std_scale_final", "value_warmup"}
    # TRPO's state: the same but for the optimiser, which trains the value net only
    state = state._replace(opt_state=jax.eval_shape(adam(1.0, 1.0).init, state.value))
    assert _hparams_read_by(trpo.run_segment, state, hp) == common | {
        "max_kl", "cg_damping", "backtrack_coef"}
    policy = eqx.filter(ppo._make_networks(key)[0], eqx.is_array)
    assert _hparams_read_by(lambda k, p, h: bc.behaviour_cloning(ppo, k, p, h), key, policy, hp) \
        == {"bc_learning_rate"}


@pytest.mark.parametrize("changes, updates", [
    (dict(), True), (dict(bc_init=True), True), (dict(init_from="runs/a"), True),
    (dict(bc_init=True, freeze_obs_stats=True), False),
    (dict(init_from="runs/a", freeze_obs_stats=True), False),
    (dict(normalize_obs=False), False),
])
def test_which_runs_update_the_observation_statistics(changes, updates):
    assert TrainConfig(**changes).validate().updates_obs_stats is updates


def test_networks_and_arch_override():
    assert TrainConfig(arch="tiny").networks == ((64, 64), (128, 128, 128))
    assert TrainConfig(arch="tiny", policy_hidden=(8,)).networks == ((8,), (128, 128, 128))


# --- schedules -------------------------------------------------------------------------------------
@pytest.mark.parametrize("p", [0.0, 0.25, 0.5, 0.9, 1.0])
def test_schedule_closed_forms(p):
    start, end = 3.0, 1.0
    assert float(schedule("constant", start, end, p)) == start
    np.testing.assert_allclose(schedule("linear", start, end, p), start + (end - start) * p,
                               rtol=1e-6)
    np.testing.assert_allclose(schedule("cosine", start, end, jnp.float32(p)),
                               end + (start - end) * 0.5 * (1 + math.cos(math.pi * p)),
                               rtol=1e-6, atol=1e-6)


def test_schedule_endpoints_and_midpoint():
    for kind in ("linear", "cosine"):
        np.testing.assert_allclose(schedule(kind, 3e-4, 0.0, jnp.float32(0.0)), 3e-4, rtol=1e-6)
        np.testing.assert_allclose(schedule(kind, 3e-4, 0.0, jnp.float32(1.0)), 0.0, atol=1e-10)
        np.testing.assert_allclose(schedule(kind, 3e-4, 0.0, jnp.float32(0.5)), 1.5e-4, rtol=1e-6)
    # cosine is flatter than linear near the start: above it before the midpoint
    assert float(schedule("cosine", 1.0, 0.0, jnp.float32(0.25))) > 0.75
    with pytest.raises(ValueError, match="unknown schedule"):
        schedule("step", 1.0, 0.0, 0.5)


def test_imitation_weight_closed_forms():
    beta0, decay = 2.0, 0.4
    for p in (0.0, 0.1, 0.2, 0.39):
        np.testing.assert_allclose(imitation_weight("linear", beta0, decay, jnp.float32(p)),
                                   beta0 * (1 - p / decay), rtol=1e-5, atol=1e-7)
    for p in (0.4, 0.5, 1.0):                # zero at progress = decay and after, never negative
        assert float(imitation_weight("linear", beta0, decay, jnp.float32(p))) == 0.0
    for p in (0.0, 0.4, 0.8, 1.0):
        np.testing.assert_allclose(imitation_weight("exponential", beta0, decay, jnp.float32(p)),
                                   beta0 * math.exp(-p / decay), rtol=1e-6)
    assert float(imitation_weight("linear", 0.0, decay, 0.0)) == 0.0


# --- iteration / segment rounding -------------------------------------------------------------------
@pytest.mark.parametrize("total, envs, length, segments, per_seg, n_seg", [
    (20_000, 16, 32, 10, 4, 10),      # 39 wanted iterations -> 10 x 4 = 40
    (41 * 512, 16, 32, 10, 5, 9),     # 41 -> 9 x 5 = 45
    (1024, 8, 8, 2, 8, 2),            # 16 -> 2 x 8 (the tests' tiny run)
    (1000, 16, 32, 10, 1, 1),         # 1 whole iteration (1000 // 512), one segment
    (512 * 7, 16, 32, 3, 3, 3),       # 7 -> 3 x 3 = 9
    (512 * 100, 16, 32, 1, 100, 1),   # one segment holds everything
])
def test_iterations_and_segments_rounding(total, envs, length, segments, per_seg, n_seg):
    cfg = TrainConfig(total_steps=total, num_envs=envs, rollout_length=length, segments=segments)
    assert cfg.iterations_per_segment == per_seg
    assert cfg.num_segments == n_seg
    assert cfg.iterations == per_seg * n_seg


def test_iterations_cover_the_budget():
    for total in range(512, 512 * 60, 389):
        for segments in (1, 2, 3, 7, 10):
            cfg = TrainConfig(total_steps=total, num_envs=16, rollout_length=32, segments=segments)
            wanted = total // cfg.batch_size
            assert wanted <= cfg.iterations < wanted + cfg.iterations_per_segment
            assert 1 <= cfg.num_segments <= segments
            assert cfg.iterations == cfg.iterations_per_segment * cfg.num_segments


# --- Brax's names ----------------------------------------------------------------------------------
BRAX = dict(num_timesteps=("2e6", 2_000_000), unroll_length=("16", 16), discounting=("0.97", 0.97),
            entropy_cost=("1e-2", 0.01), num_minibatches=("4", 4), num_updates_per_batch=("8", 8),
            reward_scaling=("0.1", 0.1), clipping_epsilon=("0.3", 0.3),
            normalize_observations=("false", False))


def test_brax_names_set_their_fields(tmp_path):
    from walkerjax.config_io import ALIASES
    assert set(ALIASES) == set(BRAX) and set(ALIASES.values()) <= set(TrainConfig().to_dict())
    expected = {ALIASES[k]: v for k, (_, v) in BRAX.items()}
    by_set = apply_overrides(TrainConfig(), [f"{k}={text}" for k, (text, _) in BRAX.items()])
    path = tmp_path / "brax.yaml"                    # YAML 1.1 reads 2e6 and 1e-2 as strings
    path.write_text("".join(f"{k}: {text}\n" for k, (text, _) in BRAX.items()))
    by_file = load_config(path)
    for cfg in (by_set, by_file):
        assert {f: getattr(cfg, f) for f in expected} == expected
        assert cfg == TrainConfig(**expected)             # nothing else changed
        assert "discounting" not in cfg.to_dict()        # config.json keeps the field names
    jobs = expand_grid(TrainConfig(num_envs=16), {"discounting": [0.9, 0.99]})
    assert [c.gamma for _, c in jobs] == [0.9, 0.99]
    with pytest.raises(ValueError, match=r"TrainConfig\.gamma=1\.5 is invalid"):
        from_dict({"discounting": 1.5}).validate()       # validated as the field it sets


@pytest.mark.parametrize("alias, field", [("discounting", "gamma"), ("num_timesteps", "total_steps"),
                                          ("normalize_observations", "normalize_obs")])
def test_a_brax_name_and_its_field_together_is_an_error(alias, field, tmp_path):
    import re
    msg = f"config fields '{alias}' (Brax's name for '{field}') and '{field}' are both set"
    with pytest.raises(ValueError, match=re.escape(msg)):
        apply_overrides(TrainConfig(), [f"{field}=1", f"{alias}=1"])
    path = tmp_path / "both.yaml"
    path.write_text(f"{alias}: 1\n{field}: 1\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}: {msg}")):
        load_config(path)
    # a later source (--set over a file) replaces an earlier one: no clash
    path.write_text(f"{alias}: 1\n")
    assert getattr(apply_overrides(load_config(path), [f"{field}=0"]), field) == 0


@pytest.mark.parametrize("key, suggested", [
    ("num_minibatch", "minibatches"), ("discount", "gamma"), ("entropy", "ent_coef"),
    ("clipping_eps", "clip_eps"), ("learning_rat", "learning_rate"),
])
def test_unknown_field_suggests_field_names_not_brax_names(key, suggested):
    from walkerjax.config_io import ALIASES
    with pytest.raises(ValueError) as err:
        apply_overrides(TrainConfig(), [f"{key}=1"])
    msg = str(err.value)
    assert msg.startswith(f"unknown config field {key!r} (did you mean [") and suggested in msg
    assert not any(f"'{a}'" in msg for a in ALIASES), msg


@pytest.mark.parametrize("key, says", [
    ("episode_length", "episode_seconds"), ("batch_size", "minibatches"),
    ("n_steps", "rollout_length"), ("n_epochs", "epochs"), ("clip_range", "clip_eps"),
])
def test_names_that_are_not_aliases_say_what_to_set(key, says):
    with pytest.raises(ValueError, match=rf"unknown config field '{key}' \(.*{says}"):
        from_dict({key: 1})


@pytest.mark.parametrize("algo, field, value", [("trpo", "beta0", 1.0), ("trpo", "clip_eps", 0.3),
                                                ("trpo", "ent_schedule", "linear"),
                                                ("ppo", "max_kl", 0.02), ("ppo", "cg_iters", 20)])
def test_a_field_the_algorithm_ignores_is_refused(algo, field, value):
    """bc_init=True, beta0=1, algo=trpo would train without the imitation term and say nothing."""
    with pytest.raises(ConfigError) as err:
        TrainConfig(algo=algo, bc_init=True, **{field: value}).validate()
    other = "ppo" if algo == "trpo" else "trpo"
    assert f"TrainConfig.{field}={value!r} is invalid: only {other} uses it and algo={algo!r}" \
        in str(err.value)
    TrainConfig(algo=other, **{field: value}).validate()          # its own algorithm takes it


def test_init_from_wildcard_is_every_directory_it_matches(tmp_path):
    """``--grid init_from=runs/a/jobs/*``: an earlier sweep's saved jobs, sorted, files left out;
    values without a wildcard, and other keys, stay as written."""
    jobs = tmp_path / "jobs"
    for name in ("002_seed=2", "000_seed=0", "001_seed=1"):
        (jobs / name).mkdir(parents=True)
    (jobs / "003_notes.txt").write_text("not a run")
    assert parse_axis(f"init_from={jobs}/*") == ("init_from", [str(jobs / f"00{i}_seed={i}") for i in range(3)])
    assert parse_axis(f"init_from={jobs}/00[02]_*, runs/plain") == \
        ("init_from", [str(jobs / "000_seed=0"), str(jobs / "002_seed=2"), "runs/plain"])
    assert parse_axis("env.name=a*,b") == ("env.name", ["a*", "b"])
    with pytest.raises(ValueError, match=r"init_from=.*/nothing\* matches no directory"):
        parse_axis(f"init_from={jobs}/nothing*")


def test_saved_job_names_show_a_source_run_by_its_last_part():
    """``--save-jobs`` of a fine-tuning sweep: the source job's own name, not its whole path."""
    from walkerjax.cli import job_dir_name
    grid = {"init_from": [], "learning_rate": []}
    row = {"init_from": "/tmp/runs/a/jobs/001_seed=1", "learning_rate": 1e-4}
    assert job_dir_name(2, row, grid) == "002_init_from=001_seed=1_learning_rate=0.0001"
    assert job_dir_name(0, {"seed": 3}, {"seed": []}) == "000_seed=3"
