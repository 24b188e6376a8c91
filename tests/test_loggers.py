"""Experiment tracking (``TrainConfig.logger``, ``walkerjax train --logger``): the TensorBoard
event file read back by a real reader (TensorBoard's ``EventAccumulator`` when tensorboard is
installed; always protobuf's parser on the TFRecord framing, with its CRCs checked), metrics.csv
rows appended per segment, and the one-line errors.

The runs are the tiny config of ``tests/test_cli_train.py`` (``TINY``), so their programs come
from the persistent compilation cache.
"""

from __future__ import annotations

import csv
import importlib
import importlib.util
import json
import struct

import numpy as np
import pytest

from test_cli_train import SET, TINY
from walkerjax import loggers
from walkerjax.cli import main
from walkerjax.config import ConfigError, TrainConfig
from walkerjax.reporting import write_metrics_csv
from walkerjax.train import train

pytest.importorskip("tensorboardX")
train_module = importlib.import_module("walkerjax.train")     # walkerjax.train is also the function


@pytest.fixture(scope="module")
def tb_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tb") / "run"
    cfg = TrainConfig(**TINY, out_dir=str(out), logger="tensorboard", checkpoint=False)
    return train(cfg, progress=False), out


def _masked_crc(data: bytes) -> int:
    import google_crc32c
    crc = int.from_bytes(google_crc32c.Checksum(data).digest(), "big")
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _read_protobuf(logdir):
    """TFRecord framing (length, masked CRC-32C of it, the record, its masked CRC-32C) parsed
    here, each record parsed by protobuf as an ``Event`` message."""
    from tensorboardX.proto.event_pb2 import Event
    check_crc = importlib.util.find_spec("google_crc32c") is not None
    (path,) = logdir.glob("events.out.tfevents.*")
    data, pos = path.read_bytes(), 0
    scalars, texts = {}, {}
    while pos < len(data):
        header = data[pos:pos + 8]
        (n,), (len_crc,) = struct.unpack("<Q", header), struct.unpack("<I", data[pos + 8:pos + 12])
        record = data[pos + 12:pos + 12 + n]
        (rec_crc,) = struct.unpack("<I", data[pos + 12 + n:pos + 16 + n])
        if check_crc:
            assert len_crc == _masked_crc(header) and rec_crc == _masked_crc(record)
        pos += 16 + n
        event = Event.FromString(record)
        for v in event.summary.value:
            if v.HasField("simple_value"):
                scalars.setdefault(v.tag, []).append((event.step, v.simple_value))
            elif v.metadata.plugin_data.plugin_name == "text":
                texts[v.tag] = v.tensor.string_val[0].decode()
    assert pos == len(data)
    return scalars, texts


def _read_event_accumulator(logdir):
    ea_mod = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    ea = ea_mod.EventAccumulator(str(logdir), size_guidance={"scalars": 0, "tensors": 0})
    ea.Reload()
    scalars = {t: [(e.step, e.value) for e in ea.Scalars(t)] for t in ea.Tags()["scalars"]}
    texts = {t: ea.Tensors(t)[0].tensor_proto.string_val[0].decode()
             for t in ea.Tags()["tensors"]}
    return scalars, texts


@pytest.mark.parametrize("reader", [_read_protobuf, _read_event_accumulator])
def test_tensorboard_events_hold_train_metrics(tb_run, reader):
    result, out = tb_run
    scalars, texts = reader(out / "tensorboard")
    m = result.metrics
    curves = {k for k, v in m.items() if v.ndim == 1} - {"env_steps"}
    assert {"episode_return", "episode_distance", "learning_rate", "policy_loss"} <= curves
    assert set(scalars) == curves                        # tag = metric name
    steps = m["env_steps"].tolist()
    assert steps == list(range(64, 1025, 64))            # 16 iterations of 8 envs x 8 steps
    for tag, events in scalars.items():
        assert [s for s, _ in events] == steps, tag
        np.testing.assert_array_equal(np.float32([v for _, v in events]),
                                      m[tag].astype(np.float32), err_msg=tag)   # NaN == NaN
    by_name = {t.split("/")[0]: text for t, text in texts.items()}
    assert json.loads(by_name["config"]) == result.config.to_dict()
    assert json.loads(by_name["run_info"])["jax"] == json.loads(
        (out / "run_info.json").read_text())["jax"]


def test_csv_logger_appends_each_segment_and_train_does_not_rewrite(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(train_module, "write_metrics_csv",
                        lambda *a, **k: calls.append(a))       # train()'s end-of-run writer
    rows_seen = []

    def count_rows(info):            # the logger has written the segment before the callback
        with open(tmp_path / "metrics.csv") as f:
            rows_seen.append(len(list(csv.DictReader(f))))

    cfg = TrainConfig(**TINY, out_dir=str(tmp_path), logger="csv", checkpoint=False)
    result = train(cfg, progress=False, callback=count_rows)
    assert rows_seen == [8, 16] and calls == []
    write_metrics_csv(tmp_path / "whole.csv", result.metrics)  # what logger="none" writes at the end
    assert (tmp_path / "metrics.csv").read_text() == (tmp_path / "whole.csv").read_text()


def test_csv_logger_resumed_keeps_the_earlier_rows(tmp_path):
    m = {"env_steps": np.array([10, 20, 30]), "episode_return": np.array([1.0, np.nan, 3.0])}
    first = {k: v[:2] for k, v in m.items()}
    log = loggers.CSVLogger(tmp_path / "metrics.csv")
    (tmp_path / "metrics.csv").write_text("iteration,stale\n1,0\n2,0\n3,0\n9,9\n")
    log.start(TrainConfig(), {}, first)                        # resumed after 2 iterations
    log.log_segment({"metrics": {k: v[2:] for k, v in m.items()}})
    write_metrics_csv(tmp_path / "whole.csv", m)
    assert (tmp_path / "metrics.csv").read_text() == (tmp_path / "whole.csv").read_text()


# --- errors: one line, before anything compiles ------------------------------------------------
def test_logger_values_are_checked():
    with pytest.raises(ConfigError) as err:
        TrainConfig(logger="tb", out_dir="x").validate()
    assert str(err.value) == ("TrainConfig.logger='tb' is invalid: choose one of "
                              "('none', 'csv', 'tensorboard', 'wandb')")
    with pytest.raises(ConfigError, match=r"TrainConfig.logger='csv' is invalid: .*out_dir"):
        TrainConfig(logger="csv").validate()
    TrainConfig(logger="wandb").validate()                  # W&B needs no run directory
    assert TrainConfig(logger="tensorboard").static_key() == TrainConfig().static_key()


@pytest.mark.skipif(importlib.util.find_spec("wandb") is not None, reason="wandb is installed")
def test_wandb_without_the_package_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(ConfigError, match="needs the wandb package, which is not installed: "
                                          "pip install wandb"):
        loggers.make(TrainConfig(logger="wandb"))
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["train", "passive_walker", "--set", *SET, "--out", str(out), "--logger", "wandb"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == ("walkerjax: error: TrainConfig.logger='wandb' needs the wandb package, which "
                   "is not installed: pip install wandb")
    assert not out.exists()


def test_cli_logger_flag_sets_the_field(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "passive_walker", "--set", *SET, "--out", str(tmp_path / "r"),
              "--logger", "tb"])
    assert "TrainConfig.logger='tb' is invalid: choose one of" in capsys.readouterr().err


def test_cli_logger_flag_is_the_config_field(tmp_path):
    from walkerjax import cli
    args = cli.build_parser().parse_args(["train", "passive_walker", "--set", *SET, "--out",
                                          str(tmp_path / "r"), "--logger", "tensorboard"])
    cfg, _ = cli._load_train_config(args)
    assert cfg.logger == "tensorboard"
    assert cfg == TrainConfig(**TINY, out_dir=str(tmp_path / "r"), logger="tensorboard")
