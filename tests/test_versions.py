"""``walkerjax --version``, ``--seed`` on train and sweep, and what run_info.json records about
versions and the git commit. Nothing here compiles."""

from __future__ import annotations

import shutil
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

from walkerjax import cli, reporting
from walkerjax.cli import main
from walkerjax.reporting import git_commit, git_modified, run_info

ROOT = Path(__file__).resolve().parents[1]
SET = ["total_steps=1024", "num_envs=8", "rollout_length=8", "minibatches=2"]


def test_version_flag_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"walkerjax {metadata.version('walkerjax')}\n"


def test_run_info_records_versions_and_the_commit():
    info = run_info()
    assert info["walkerjax"] == metadata.version("walkerjax")
    for key, dist in (("mujoco_mjx", "mujoco-mjx"), ("orbax_checkpoint", "orbax-checkpoint"),
                      ("warp_lang", "warp-lang")):
        assert info[key] == metadata.version(dist), key
    if shutil.which("git") and (ROOT / ".git").exists() and \
            Path(reporting.__file__).resolve().parent == ROOT / "src" / "walkerjax":
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                              text=True).stdout.strip()
        assert info["git_commit"] == head and len(head) == 40
        changed = subprocess.run(["git", "-C", str(ROOT), "diff", "HEAD", "--quiet"]).returncode
        assert info["git_modified"] is (changed == 1)
    else:
        assert info["git_commit"] is None and info["git_modified"] is None


def test_no_git_no_commit_and_no_failure(monkeypatch):
    def no_git(*a, **k):
        raise FileNotFoundError("git")
    monkeypatch.setattr(reporting.subprocess, "run", no_git)
    assert git_commit() is None and git_modified() is None
    assert run_info()["git_commit"] is None


def test_the_commit_of_another_repository_is_not_reported(monkeypatch):
    """walkerjax installed into a venv that lies inside some other git checkout."""
    done = subprocess.CompletedProcess([], 0, stdout=f"/elsewhere\n{'a' * 40}\n", stderr="")
    monkeypatch.setattr(reporting.subprocess, "run", lambda *a, **k: done)
    assert git_commit() is None and git_modified() is None


@pytest.mark.parametrize("status, modified", [("", False), (" M src/walkerjax/ppo.py\n", True)])
def test_a_checkout_whose_tracked_files_differ_from_its_commit_says_so(monkeypatch, status,
                                                                       modified):
    """A copy of the working tree whose git metadata is older than its files (or uncommitted
    edits) must not pass for the commit it names."""
    top = Path(reporting.__file__).resolve().parents[2]
    if not (top / "src" / "walkerjax").is_dir():
        pytest.skip("walkerjax is not imported from a src/ layout checkout")

    def fake_git(cmd, **k):
        out = f"{top}\n{'b' * 40}\n" if "rev-parse" in cmd else status
        return subprocess.CompletedProcess(cmd, 0, stdout=out, stderr="")
    monkeypatch.setattr(reporting.subprocess, "run", fake_git)
    assert git_commit() == "b" * 40
    assert git_modified() is modified


def _config(argv):
    return cli._load_train_config(cli.build_parser().parse_args(argv))


def test_seed_flag_is_the_config_field(tmp_path):
    out = ["--out", str(tmp_path / "r")]
    assert _config(["train", "passive_walker", "--set", *SET, "--seed", "7", *out])[0].seed == 7
    # the flag comes after --set: it wins
    assert _config(["train", "passive_walker", "--set", *SET, "seed=3", "--seed", "7",
                    *out])[0].seed == 7
    cfg, _ = _config(["sweep", "passive_walker", "--set", *SET, "--seed", "5", "--grid",
                      "learning_rate=1e-3,1e-4", *out])
    assert cfg.seed == 5


def test_bad_seed_flags_are_one_line_errors(tmp_path, capsys):
    for argv, expected in [
        (["train", "passive_walker", "--seed", "-1"],
         "TrainConfig.seed=-1 is invalid: must be an integer in [0, 2**32)"),
        (["train", "passive_walker", "--seed", "1.5"], "argument --seed: invalid int value"),
        (["sweep", "passive_walker", "--seed", "2", "--grid", "seed=0,1"],
         "--seed 2 and the grid axis seed=[0, 1] both set the seed; pass one of them"),
    ]:
        with pytest.raises(SystemExit) as exc:
            main([*argv, "--set", *SET, "--out", str(tmp_path / "x")])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("walkerjax: error: ") and expected in err, err
        assert len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()
