"""``walkerjax train / eval / sweep`` end to end, and their one-line usage errors (exit code 2).

The ``--set`` fields are the tiny static config of ``tests/test_train.py`` (``TINY``), so the
training programs come from the persistent compilation cache when both files run; the CLI sweep
(2 seeds) is the same 2-job vmapped program as that file's sweep chunks.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from walkerjax.cli import main
from walkerjax.config import TrainConfig, from_dict

# Keep in sync with TINY in tests/test_train.py.
TINY = dict(env="passive_walker", algo="ppo", total_steps=1024, num_envs=8, rollout_length=8,
            epochs=2, minibatches=2, segments=2, policy_hidden=(16, 16), value_hidden=(16, 16),
            episode_seconds=1.0, env_overrides={"ctrl_hz": 50}, lr_schedule="cosine",
            beta0=0.5, beta_decay=0.5, bc_steps=2048, bc_epochs=3, bc_batch_size=64,
            bc_learning_rate=1e-2)
SET = ["algo=ppo", "total_steps=1024", "num_envs=8", "rollout_length=8", "epochs=2",
       "minibatches=2", "segments=2", "policy_hidden=(16, 16)", "value_hidden=[16,16]",
       "episode_seconds=1", "env.ctrl_hz=50", "lr_schedule=cosine", "beta0=0.5", "beta_decay=0.5",
       "bc_steps=2048", "bc_epochs=3", "bc_batch_size=64", "bc_learning_rate=1e-2"]
EVAL_KEYS = ("episodes", "mean_distance", "std_distance", "mean_speed", "fall_rate",
             "mean_return", "mean_length_s")


def _train_argv(out, *extra):
    return ["train", "passive_walker", "--set", *SET, "--out", str(out), "--eval-episodes", "1",
            "--video", "none", *extra]


def _usage_error(capsys, argv) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("walkerjax: error: ")
    return err


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    assert main(_train_argv(out)) == 0
    return out


def test_set_fields_are_the_shared_tiny_config(train_dir):
    cfg = from_dict(json.loads((train_dir / "config.json").read_text()))
    assert cfg == TrainConfig(**TINY, out_dir=str(train_dir))
    assert cfg.static_key() == TrainConfig(**TINY).static_key()


def test_train_writes_the_run_and_its_evaluation(train_dir):
    for name in ("config.json", "run_info.json", "metrics.csv", "learning_curve.png",
                 "result.json", "eval.json", "eval_gait.png"):
        assert (train_dir / name).is_file() and (train_dir / name).stat().st_size > 0, name
    assert (train_dir / "params").is_dir()
    assert (train_dir / "checkpoints" / "segment_00002").is_dir()
    assert not list(train_dir.glob("eval_episode.*"))          # --video none
    result = json.loads((train_dir / "result.json").read_text())
    assert result["env_steps"] == 1024
    with open(train_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 16 and float(rows[-1]["env_steps"]) == 1024
    assert float(rows[-1]["episode_return"]) == result["final_return"]
    ev = json.loads((train_dir / "eval.json").read_text())
    assert set(EVAL_KEYS) <= set(ev) and ev["episodes"] == 1
    assert 0 < ev["mean_length_s"] <= 1.0 + 1e-9                  # episode_seconds=1
    assert ev["fall_rate"] in (0.0, 1.0)


def test_eval_reloads_the_run_and_reproduces_its_evaluation(train_dir):
    before = json.loads((train_dir / "eval.json").read_text())
    (train_dir / "eval.json").unlink()
    (train_dir / "eval_gait.png").unlink()
    assert main(["eval", str(train_dir), "--episodes", "1", "--video", "none"]) == 0
    after = json.loads((train_dir / "eval.json").read_text())
    assert (train_dir / "eval_gait.png").is_file()
    for k in EVAL_KEYS:                     # same params, same seed (1): the same episode
        assert math.isclose(after[k], before[k], rel_tol=1e-6, abs_tol=1e-9), k


def test_train_resume_of_a_finished_run(train_dir):
    before = json.loads((train_dir / "result.json").read_text())
    argv = ["train", "passive_walker", "--set", *SET, "--out", str(train_dir), "--resume",
            "--eval-episodes", "0"]
    assert main(argv) == 0                  # nothing left to run: reports the restored run
    after = json.loads((train_dir / "result.json").read_text())
    assert after["env_steps"] == before["env_steps"] == 1024
    assert after["final_return"] == before["final_return"]
    with open(train_dir / "metrics.csv") as f:
        assert len(list(csv.DictReader(f))) == 16


def test_sweep_writes_rows_table_and_plot(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "passive_walker", "--set", *SET, "--grid", "seed=0,1",
                 "--out", str(out)]) == 0
    progress = [ln for ln in capsys.readouterr().err.splitlines() if "steps/s" in ln]
    assert len(progress) == 2                                   # one line per segment
    assert all(len(ln.split("by job:")[1].split()) == 2 for ln in progress)   # both jobs' returns
    for name in ("sweep.csv", "sweep.json", "sweep.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["seed"]) for r in rows] == [0, 1]
    assert all(int(r["env_steps"]) == 1024 for r in rows)
    meta = json.loads((out / "sweep.json").read_text())
    assert len(meta["rows"]) == 2 and meta["programs"] == 1
    assert meta["grid"] == {"seed": [0, 1]}
    for r, j in zip(rows, meta["rows"]):
        assert float(r["final_return"]) == j["final_return"]
    assert from_dict({k: v for k, v in meta["base_config"].items()}).static_key() == \
        TrainConfig(**TINY).static_key()


# --- usage errors: one line, exit code 2, nothing compiled -------------------------------------
def test_bad_minibatches_is_a_one_line_usage_error(tmp_path, capsys):
    out = tmp_path / "bad"
    err = _usage_error(capsys, _train_argv(out, "--set", "minibatches=7"))
    assert "minibatches=7" in err and "must divide" in err and "64" in err, err
    assert not out.exists()


def test_unknown_field_and_env_are_usage_errors(tmp_path, capsys):
    err = _usage_error(capsys, _train_argv(tmp_path / "x", "--set", "learning_rat=1"))
    assert "learning_rat" in err and "learning_rate" in err
    err = _usage_error(capsys, ["train", "cartpole", "--out", str(tmp_path / "y")])
    assert "cartpole" in err and "passive_walker" in err
    err = _usage_error(capsys, ["sweep", "passive_walker", "--set", *SET,
                                "--out", str(tmp_path / "z")])
    assert "grid" in err
    err = _usage_error(capsys, ["sweep", "passive_walker", "--set", *SET, "--grid",
                                "gamma=0.9,1.5", "--out", str(tmp_path / "z")])
    assert "gamma=1.5" in err


def test_warm_start_without_a_run_is_a_usage_error(tmp_path, capsys):
    for cmd in (_train_argv(tmp_path / "x", "--set", f"init_from={tmp_path}"),
                ["sweep", "passive_walker", "--set", *SET, f"init_from={tmp_path}", "--grid",
                 "seed=0,1", "--out", str(tmp_path / "y")]):
        err = _usage_error(capsys, cmd)
        assert f"TrainConfig.init_from={str(tmp_path)!r} is invalid" in err
        assert "no finished run" in err


def test_eval_without_a_run_is_a_usage_error(tmp_path, capsys):
    err = _usage_error(capsys, ["eval", str(tmp_path), "--episodes", "1", "--video", "none"])
    assert str(tmp_path) in err and "no finished run" in err
