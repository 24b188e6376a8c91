"""``walkerjax bench``: one command measures the table (physics, training, sweep, native MuJoCo),
and its JSON, Markdown and plot agree with each other and with the env's time steps."""

from __future__ import annotations

import importlib.util
import json

import pytest

from walkerjax import bench
from walkerjax.cli import main

ARGS = ["bench", "--envs", "passive_walker", "--backends", "mujoco", "warp", "--batches", "8",
        "--jobs", "2", "--iterations", "2", "--rollout-length", "8", "--physics-steps", "100",
        "--no-cached-run", "--set", "epochs=2", "minibatches=2",
        "policy_hidden=[16,16]", "value_hidden=[16,16]"]


@pytest.fixture(scope="module")
def bench_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    real = importlib.util.find_spec
    # A machine without MuJoCo Warp, and with a Brax that is found but fails to import.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(importlib.util, "find_spec",
                   lambda name, *a: None if name == "mujoco_warp" else
                   object() if name == "brax" else real(name, *a))

        def broken_brax(*_):
            raise ModuleNotFoundError("No module named 'flax'")
        mp.setattr(bench, "brax_ppo_rate", broken_brax)
        assert main(ARGS + ["--out", str(out)]) == 0
    return out


def test_bench_rows(bench_out):
    rows = json.loads((bench_out / "bench.json").read_text())["rows"]
    by_kind = {(r["backend"], r["kind"]): r for r in rows}
    assert sorted(by_kind) == [("mujoco", "brax ppo"), ("mujoco", "physics"), ("mujoco", "sweep"),
                               ("mujoco", "train"), ("native", "native"), ("warp", "physics")]
    assert "mujoco_warp is not installed" in by_kind["warp", "physics"]["unavailable"]
    assert by_kind["mujoco", "brax ppo"]["unavailable"] == (
        "ModuleNotFoundError: No module named 'flax'")     # the rows after it still ran
    phys, trained, swept = (by_kind["mujoco", k] for k in ("physics", "train", "sweep"))
    native = by_kind["native", "native"]
    for r in (phys, native):     # 5 ms control steps of 1 ms physics steps
        assert r["physics_steps_per_s"] == pytest.approx(5 * r["env_steps_per_s"], rel=1e-12)
    for r in (phys, trained, swept, native):
        assert r["env_steps_per_s"] > 0 and r["batch"] == 8
    for r in (phys, trained, swept):
        assert r["compile_s"] > 0
    assert "compile_cached_s" not in trained                    # --no-cached-run
    assert trained["learner_share"] == pytest.approx(
        1 - trained["env_steps_per_s"] / phys["env_steps_per_s"], rel=1e-12)
    assert 0 < trained["learner_share"] < 1                      # learning costs time
    assert swept["jobs"] == 2
    assert swept["vs_one_job"] == pytest.approx(
        swept["env_steps_per_s"] / trained["env_steps_per_s"], rel=1e-12)
    assert native["threads"] >= 1


def test_bench_markdown_and_plot_match_the_json(bench_out):
    result = json.loads((bench_out / "bench.json").read_text())
    lines = (bench_out / "bench.md").read_text().splitlines()
    assert lines[0].startswith("walkerjax bench, ") and result["run_info"]["device"] in lines[0]
    table = [ln for ln in lines if ln.startswith("| ")][1:]     # without the header row
    assert len(table) == len(result["rows"])
    for line, row in zip(table, result["rows"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:3] == [row["env"], row["backend"], str(row["batch"])]
        if "env_steps_per_s" in row:
            assert cells[4] == f"{row['env_steps_per_s']:,.0f}"
        else:
            assert cells[4] == "" and cells[-1] == row["unavailable"]
    assert (bench_out / "bench.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (bench_out / "bench.partial.jsonl").exists()


@pytest.mark.parametrize("extra, message", [
    (["--iterations", "1"], "--iterations must be >= 2"),
    (["--batches", "0"], "--batches must be >= 1"),
    (["--envs", "nope"], "unknown env 'nope'"),
    (["--set", "no_such_field=1"], "no_such_field"),
])
def test_bench_rejects_bad_arguments(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["bench", "--out", str(tmp_path / "b"), *extra])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
