"""Every bad input gives one line (``walkerjax: error: ...``, exit code 2) naming the field or
file, the bad value and what is allowed, before anything compiles; and a policy that outputs NaN
is evaluated as failing, never as walking.

The command-line table needs no trained run: the run directories it uses are fakes (a
``config.json`` and empty ``params/`` / ``checkpoints/`` directories), which is all the checks
look at before loading anything. ``tests/test_cli_train.py`` covers the cases that need a real
run (garbled params and checkpoints, ``--force``, ``eval`` into ``eval/NAME/``).
"""

from __future__ import annotations

import dataclasses
import importlib
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax import cli, evaluation, reports
from walkerjax.config import ConfigError, TrainConfig
from walkerjax.config_io import from_dict

PW = "passive_walker"
# The tiny run of tests/test_cli_train.py (SET there), as --set values.
SET = ["total_steps=1024", "num_envs=8", "rollout_length=8", "epochs=2", "minibatches=2",
       "segments=2", "policy_hidden=(16, 16)", "value_hidden=(16, 16)", "episode_seconds=1",
       "env.ctrl_hz=50"]
TINY = TrainConfig(total_steps=1024, num_envs=8, rollout_length=8, epochs=2, minibatches=2,
                   segments=2, policy_hidden=(16, 16), value_hidden=(16, 16), episode_seconds=1.0,
                   env_overrides={"ctrl_hz": 50})


def _train(*extra, out="{tmp}/new"):
    return ["train", PW, "--set", *SET, "--out", out, "--eval-episodes", "0", *extra]


def _sweep(*extra, out="{tmp}/sweep_new", grid="seed=0,1"):
    return ["sweep", PW, "--set", *SET, "--grid", grid, "--out", out, *extra]


CASES = {
    # config files: the file, its line and column
    "yaml syntax": (["train", PW, "--config", "{tmp}/bad.yaml", "--out", "{tmp}/new"],
                    "bad.yaml:3:9: invalid YAML: expected ',' or ']'"),
    "json syntax": (["train", PW, "--config", "{tmp}/bad.json", "--out", "{tmp}/new"],
                    "bad.json:2:22: invalid JSON: Expecting property name"),
    "yaml list": (["train", PW, "--config", "{tmp}/list.yaml", "--out", "{tmp}/new"],
                  "list.yaml: expected a mapping of config fields at the top level, got list"),
    "yaml typo field": (["train", PW, "--config", "{tmp}/typo.yaml", "--out", "{tmp}/new"],
                        "typo.yaml: unknown config field 'learning_rat'"),
    "yaml bool": (["train", PW, "--config", "{tmp}/ture.yaml", "--out", "{tmp}/new"],
                  "TrainConfig.bc_init='ture' is invalid: must be a boolean"),
    "missing config": (["train", PW, "--config", "{tmp}/nope.yaml", "--out", "{tmp}/new"],
                       "nope.yaml: no such file"),
    # envs of one's own: the name, and the code that registers it
    "unknown env": (["train", "sled", "--out", "{tmp}/new"],
                    "unknown env 'sled'; available envs: bipedal_walker, "),
    "import no file": (["train", "sled", "--import", "{tmp}/nope.py", "--out", "{tmp}/new"],
                       "--import {tmp}/nope.py: no such file"),
    "import no module": (["envs", "--import", "walkerjax_nope.envs"],
                         "--import walkerjax_nope.envs: no module 'walkerjax_nope' on the Python "
                         "path"),
    # strict types
    "seed=1.5": (_train("--set", "seed=1.5"), "TrainConfig.seed=1.5 is invalid: must be an integer"),
    "seed<0": (_train("--set", "seed=-1"), "TrainConfig.seed=-1 is invalid"),
    "gamma=0.99,": (_train("--set", "gamma=0.99,"),
                    "TrainConfig.gamma=(0.99,) is invalid: must be a number (a trailing comma"),
    "policy_hidden=abc": (_train("--set", "policy_hidden=abc"),
                          "TrainConfig.policy_hidden='abc' is invalid: must be a non-empty tuple"),
    "policy_hidden=(16, 1.5)": (_train("--set", "policy_hidden=(16, 1.5)"),
                                "TrainConfig.policy_hidden=(16, 1.5) is invalid"),
    "bc_init=ture": (_train("--set", "bc_init=ture"),
                     "TrainConfig.bc_init='ture' is invalid: must be a boolean: true or false"),
    "num_envs=8.5": (_train("--set", "num_envs=8.5"),
                     "TrainConfig.num_envs=8.5 is invalid: must be a positive integer"),
    "epochs=True": (_train("--set", "epochs=True"),
                    "TrainConfig.epochs=True is invalid: must be a positive integer"),
    "episode_seconds=abc": (_train("--set", "episode_seconds=abc"),
                            "TrainConfig.episode_seconds='abc' is invalid"),
    "learning_rate=nan": (_train("--set", "learning_rate=nan"),
                          "TrainConfig.learning_rate=nan is invalid: must be a number (not NaN)"),
    # env options
    "env option type": (_train("--set", "env.ctrl_hz=abc"),
                        "env.ctrl_hz='abc' is invalid for env 'passive_walker': must be an integer"),
    "env option float for int": (_train("--set", "env.ctrl_hz=100.0"),
                                 "env.ctrl_hz=100.0 is invalid for env 'passive_walker'"),
    "env option range": (_train("--set", "env.ctrl_hz=7"), "env.ctrl_hz=7 is invalid for env "
                                                          "'passive_walker': ctrl_hz=7 is out of range"),
    "env option number": (_train("--set", "env.ramp_angle=[1]"),
                          "env.ramp_angle=[1] is invalid for env 'passive_walker': must be a number"),
    "env option unknown": (_train("--set", "env.ctrl_hzz=50"),
                           "env.ctrl_hzz=50 is not an option of env 'passive_walker'"),
    "env option backend": (_train("--set", "env.backend=warp"),
                           "env.backend='warp' is set by TrainConfig"),
    "expert env option": (["expert", PW, "--set", "ctrl_hz=abc", "--out", "{tmp}/e"],
                          "env.ctrl_hz='abc' is invalid for env 'passive_walker'"),
    "sweep grid env option": (_sweep(grid="env.ctrl_hz=50,7"), "env.ctrl_hz=7 is invalid"),
    "sweep grid seed": (_sweep(grid="seed=0,1.5"), "TrainConfig.seed=1.5 is invalid"),
    "sweep grid without values": (_sweep(grid="seed"), "--grid: expected key=v1,v2,..., got 'seed'"),
    "sweep grid init_from wildcard": (_sweep(grid="init_from={tmp}/none/jobs/*"),
                                      "--grid: init_from={tmp}/none/jobs/* matches no directory"),
    "sweep grid init_from no run": (_sweep(grid="init_from={run},{tmp}/empty"),
                                    "TrainConfig.init_from='{tmp}/empty' is invalid"),
    # flags
    "eval --episodes 0": (["eval", "{run}", "--episodes", "0"], "--episodes must be >= 1, got 0"),
    "eval --episodes -3": (["eval", "{run}", "--episodes", "-3"], "--episodes must be >= 1, got -3"),
    "eval --seed -1": (["eval", "{run}", "--seed", "-1"], "--seed must be in [0, 2**32), got -1"),
    "eval --video-episode past the episodes": (["eval", "{run}", "--episodes", "2", "--video-episode", "2"],
                                               "--video-episode: video episode 2 must be an index in 0..1 (of 2 episodes)"),
    "eval --video-episode unknown": (["eval", "{run}", "--video-episode", "far"], "or one of longest, best"),
    "train --eval-episodes -1": (_train("--eval-episodes", "-1"), "--eval-episodes must be >= 0"),
    "sweep --chunk-size 0": (_sweep("--chunk-size", "0"), "--chunk-size must be >= 1, got 0"),
    "sweep --eval-episodes -2": (_sweep("--eval-episodes", "-2"), "--eval-episodes must be >= 0, got -2"),
    "expert --seconds 0": (["expert", PW, "--seconds", "0", "--out", "{tmp}/e"],
                           "--seconds must be > 0, got 0.0"),
    "--resume --force": (_train("--resume", "--force"), "--resume and --force exclude each other"),
    # output directories: of the right kind, and no run or sweep overwritten
    "train --out a file": (_train(out="{tmp}/afile"), "--out {tmp}/afile is a file, not a directory"),
    "train --out below a file": (_train(out="{tmp}/afile/run"),
                                 "{tmp}/afile is a file, so no directory can be made there"),
    "sweep --out a file": (_sweep(out="{tmp}/afile"), "--out {tmp}/afile is a file"),
    "expert --out a file": (["expert", PW, "--out", "{tmp}/afile"], "--out {tmp}/afile is a file"),
    "train --out a run": (_train(out="{run}"), "--out {run} already holds a run (config.json"),
    "train --out a sweep": (_train(out="{sweep}"), "--out {sweep} holds a sweep (sweep.json)"),
    "sweep --out a run": (_sweep(out="{run}"), "--out {run} holds a training run"),
    "sweep --out a sweep": (_sweep(out="{sweep}"), "--out {sweep} already holds a sweep"),
    "eval --name taken": (["eval", "{run}", "--name", "a"], "{run}/eval/a already holds an evaluation"),
    "eval --name path": (["eval", "{run}", "--name", "../x"], "must be a plain directory name"),
    # run directories
    "resume without --out": (["train", PW, "--set", *SET, "--resume"],
                             "--resume needs --out RUN, the run directory to continue"),
    "resume empty dir": (_train("--resume", out="{tmp}/empty"),
                         "--resume: {tmp}/empty holds no run (no config.json)"),
    "resume missing dir": (_train("--resume", out="{tmp}/missing"),
                           "--resume: {tmp}/missing does not exist"),
    "resume no checkpoint": (_train("--resume", out="{run}"),
                             "--resume: {run} holds no checkpoint (checkpoints/segment_*)"),
    "resume other config": (_train("--resume", "--set", "num_envs=16", out="{ckpt_run}"),
                            "--resume: this command's values differ from {ckpt_run}/config.json: "
                            "num_envs=16 (the run has 8)"),
    "eval no run": (["eval", "{tmp}/empty"], "{tmp}/empty holds no finished run"),
    "eval garbled config.json": (["eval", "{tmp}/badjson_run"],
                                 "{tmp}/badjson_run/config.json:1:2: invalid JSON"),
    "eval bad config.json field": (["eval", "{tmp}/badfield_run"],
                                   "{tmp}/badfield_run/config.json: TrainConfig.seed=1.5 is invalid"),
    "warm start from no run": (_train("--set", "init_from={tmp}/empty"),
                               "TrainConfig.init_from='{tmp}/empty' is invalid"),
}


def _fake_run(path, cfg=TINY, checkpoint=False, evals=()):
    path.mkdir()
    (path / "config.json").write_text(json.dumps(cfg.replace(out_dir=str(path)).to_dict()))
    (path / "params").mkdir()
    if checkpoint:                   # a committed save as orbax leaves it (its marker file)
        (path / "checkpoints" / "segment_00001").mkdir(parents=True)
        (path / "checkpoints" / "segment_00001" / "commit_success.txt").write_text("")
    for name in evals:
        (path / "eval" / name).mkdir(parents=True)
        (path / "eval" / name / "eval.json").write_text("{}")
    return path


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    (tmp / "bad.yaml").write_text("algo: ppo\ntotal_steps: [1, 2\nnum_envs: 8\n")
    (tmp / "bad.json").write_text('{"algo": "ppo",\n "total_steps": 1024,,\n}\n')
    (tmp / "list.yaml").write_text("- algo\n- ppo\n")
    (tmp / "typo.yaml").write_text("learning_rat: 0.1\n")
    (tmp / "ture.yaml").write_text("bc_init: ture\n")
    (tmp / "afile").write_text("not a directory\n")
    (tmp / "empty").mkdir()
    (tmp / "sweep").mkdir()
    (tmp / "sweep" / "sweep.json").write_text("{}")
    _fake_run(tmp / "run", evals=("a",))
    _fake_run(tmp / "ckpt_run", checkpoint=True)
    (tmp / "badjson_run").mkdir()
    (tmp / "badjson_run" / "config.json").write_text("{'single': 'quotes'}")
    (tmp / "badjson_run" / "params").mkdir()
    (tmp / "badfield_run").mkdir()
    (tmp / "badfield_run" / "config.json").write_text(json.dumps({**TINY.to_dict(), "seed": 1.5}))
    (tmp / "badfield_run" / "params").mkdir()
    return {"tmp": str(tmp), "run": str(tmp / "run"), "ckpt_run": str(tmp / "ckpt_run"),
            "sweep": str(tmp / "sweep")}


@pytest.fixture
def nothing_compiles(monkeypatch):
    """Any ahead-of-time compile, training, sweep, rollout or params load fails the test."""
    def forbidden(*a, **k):
        raise AssertionError("compute started before the input was rejected")
    train_mod = importlib.import_module("walkerjax.train")     # the package exports train()
    sweep_mod = importlib.import_module("walkerjax.sweep")
    monkeypatch.setattr(jax.stages.Lowered, "compile", forbidden)
    for mod, name in ((train_mod, "train"), (train_mod, "load_run"), (sweep_mod, "sweep"),
                      (evaluation, "rollout")):
        monkeypatch.setattr(mod, name, forbidden)


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_before_any_compute(case, places, nothing_compiles, capsys):
    argv, expected = CASES[case]
    argv = [a.format(**places) for a in argv]
    expected = expected.format(**places)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("walkerjax: error: "), err
    assert expected in err, err


def test_import_registers_an_env_of_ones_own_for_every_command(tmp_path, monkeypatch, capsys):
    """``--import FILE.py`` and ``--import MODULE`` run the code that registers an env before the
    command looks the name up; a module whose own import fails says what it lacks."""
    from pathlib import Path

    from walkerjax import envs
    monkeypatch.setattr(envs, "_REGISTRY", dict(envs._REGISTRY))   # the sled leaves with the test
    example = Path(__file__).resolve().parents[1] / "examples" / "custom_env.py"
    assert cli.main(["envs", "--import", str(example)]) == 0
    assert "sled\n" in capsys.readouterr().out
    (tmp_path / "my_envs.py").write_text(
        "from walkerjax.envs import register\nimport examples_sled\n"
        "register('sled2', examples_sled.Sled, 2.0)\n")
    (tmp_path / "examples_sled.py").write_text(example.read_text())
    (tmp_path / "broken_envs.py").write_text("import a_package_nobody_has\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert cli.main(["envs", "--import", "my_envs"]) == 0
    assert "sled2\n" in capsys.readouterr().out
    with pytest.raises(ModuleNotFoundError, match="a_package_nobody_has"):
        cli.main(["envs", "--import", "broken_envs"])


def test_refused_runs_and_sweeps_are_left_as_they_were(places, nothing_compiles, capsys):
    """The refusals above wrote nothing: the fake run, sweep and eval are unchanged."""
    from pathlib import Path
    tmp = Path(places["tmp"])
    for argv in (_train(out="{run}"), _sweep(out="{sweep}"), ["eval", "{run}", "--name", "a"]):
        with pytest.raises(SystemExit):
            cli.main([a.format(**places) for a in argv])
    assert sorted(p.name for p in (tmp / "run").iterdir()) == ["config.json", "eval", "params"]
    assert (tmp / "run" / "eval" / "a" / "eval.json").read_text() == "{}"
    assert [p.name for p in (tmp / "sweep").iterdir()] == ["sweep.json"]
    assert not (tmp / "new").exists() and not (tmp / "sweep_new").exists()


def test_a_grid_over_init_from_replaces_the_configs_own(places, nothing_compiles):
    """A config whose ``init_from`` names no run (e.g. the hardcore yaml's ``runs/bw_normal``)
    sweeps over other starts when a grid axis gives them: only the axis's runs are checked."""
    argv = _sweep("--set", "init_from={tmp}/empty", grid="init_from={run}")
    args = cli.build_parser().parse_args([a.format(**places) for a in argv])
    cfg, grid = cli._load_train_config(args)
    assert cfg.init_from == places["tmp"] + "/empty" and grid == {"init_from": [places["run"]]}


# --- every TrainConfig field is checked ----------------------------------------------------------
@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(TrainConfig)])
def test_every_field_rejects_a_wrong_value_naming_it(field):
    """The README's claim: an invalid value of any TrainConfig field fails in ``validate`` (pure
    Python, before anything compiles), naming the field and the value, on one line."""
    bad = 3 if field == "env_overrides" else {"not": "valid"}
    with pytest.raises(ConfigError) as err:
        from_dict({field: bad}).validate()
    msg = str(err.value)
    assert f"TrainConfig.{field}={bad!r} is invalid" in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("text, value", [("true", True), ("False", False), ("yes", True),
                                         ("off", False), ("1", True), ("0", False)])
def test_boolean_spellings(text, value):
    assert from_dict({"bc_init": text}).validate().bc_init is value


def test_integer_fields_take_exact_integers_only():
    assert from_dict({"total_steps": "1e6"}).validate().total_steps == 1_000_000   # YAML 1.1
    assert from_dict({"num_envs": 16.0}).validate().num_envs == 16
    for bad in (1.5, "1.5e0x", True, "16 envs"):
        with pytest.raises(ConfigError, match="num_envs"):
            from_dict({"num_envs": bad}).validate()


def test_example_configs_validate_with_their_env_options():
    from pathlib import Path

    from walkerjax.config_io import load_config
    root = Path(__file__).resolve().parents[1] / "examples"
    files = sorted(root.glob("*.yaml"))
    assert files
    for path in files:
        cfg, _ = load_config(path, with_grid=True)
        cfg.validate().check_env()


# --- a NaN policy output is a failure ------------------------------------------------------------
def test_episode_stats_count_nonfinite_actions_as_falls():
    T, N = 4, 3
    traj = {"alive": np.array([[1, 1, 1], [1, 1, 1], [1, 0, 1], [1, 0, 1]], float),
            "done": np.zeros((T, N)), "truncation": np.zeros((T, N)),
            "reward": np.ones((T, N)), "x_position": np.cumsum(np.ones((T, N)), 0),
            "x0": np.zeros(N), "nonfinite_action": np.zeros((T, N))}
    traj["done"][1, 1] = traj["nonfinite_action"][1, 1] = 1     # episode 1: NaN at step 1
    traj["done"][3, [0, 2]] = traj["truncation"][3, [0, 2]] = 1    # the others time out
    s = evaluation.summarize(traj, 0.1)
    assert s["fall_rate"] == pytest.approx(1 / 3) and s["nonfinite_rate"] == pytest.approx(1 / 3)


def test_policy_that_outputs_nan_falls_and_never_walks():
    """The env does not step on a NaN action: the episode ends there, as a fall, with finite
    distance; the same compiled program with a finite action walks on (no NaN, no fall)."""
    env = evaluation.get_eval_env(PW, 0.2, ctrl_hz=50)
    act = env.action_size

    def policy(scale, state):
        return jnp.zeros(act) * scale

    key = jax.random.key(0)
    runs = {}
    for name, scale in (("finite", 1.0), ("nan", jnp.nan)):
        pol = jax.tree_util.Partial(policy, jnp.float32(scale))
        traj = evaluation.rollout(env, pol, key, 2)
        runs[name] = evaluation.summarize(traj, env.dt)
    nan, ok = runs["nan"], runs["finite"]
    assert nan["fall_rate"] == 1.0 and nan["nonfinite_rate"] == 1.0
    assert nan["mean_length_s"] == pytest.approx(env.dt)       # ended at its first step
    assert np.isfinite(nan["mean_distance"]) and abs(nan["mean_distance"]) < 0.05
    assert nan["mean_return"] == 0.0
    assert ok["nonfinite_rate"] == 0.0 and ok["mean_length_s"] > env.dt


def test_train_that_diverges_exits_1_without_evaluating(tmp_path, monkeypatch, capsys):
    """Final params with NaN (a run that diverged) are one error line and exit code 1."""
    import types
    train_mod = importlib.import_module("walkerjax.train")

    def fake_train(cfg, **kw):
        return types.SimpleNamespace(compile_seconds=1.0, wall_seconds=2.0, metrics={},
                                     bc_metrics={}, params={"policy": {"w": np.full(3, np.nan)}})

    monkeypatch.setattr(train_mod, "train", fake_train)
    monkeypatch.setattr(reports, "evaluate_run", lambda *a, **k: pytest.fail("evaluated"))
    capsys.readouterr()
    assert cli.main(["train", PW, "--set", *SET, "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("walkerjax: error: training diverged: ['policy']['w'] holds 3 "
                              "non-finite value(s)"), err


def test_without_out_each_run_gets_a_new_stamped_directory(tmp_path, monkeypatch):
    import re
    from pathlib import Path
    monkeypatch.chdir(tmp_path)
    args = cli.build_parser().parse_args(["train", PW, "--set", *SET])
    first, _ = cli._load_train_config(args)
    assert re.fullmatch(r"runs/passive_walker-ppo-\d{8}-\d{6}", first.out_dir), first.out_dir
    Path(first.out_dir).mkdir(parents=True)
    second, _ = cli._load_train_config(args)
    assert second.out_dir != first.out_dir and second.out_dir.startswith("runs/passive_walker-ppo-")
