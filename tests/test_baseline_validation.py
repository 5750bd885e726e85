"""Early checkpoint choice on a validation set drawn from train: the held-out clouds are never
trained on, the network and centre weight kept are the best the validation saw, and a run
records the thread count and the environment that change its bytes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from click.testing import CliRunner  # noqa: E402

from baselines.graspcaps.config import load_preset  # noqa: E402
from baselines.graspcaps.train import train  # noqa: E402
from baselines.graspcaps.validation import Validation, held_out_rows  # noqa: E402
from grasp_bench.api import ConfigError, GraspDataset  # noqa: E402
from grasp_bench.cli import main  # noqa: E402

#: The tiny preset, shortened, with a validation of 4 clouds every 2 stage-2 epochs.
PRESET = """batch = 4
lr = 0.003
stage1_epochs = 3
stage2_epochs = 4
threads = 1
val_clouds = 4
val_every = 2
val_centre_weights = [0.0, 1.0]
[net]
k = 8
channels = [16, 16, 32, 32]
emb = 64
fc = 32
class_dim = 8
head_hidden = [64, 128]
"""


@pytest.fixture(scope="module")
def preset(tmp_path_factory):
    path = tmp_path_factory.mktemp("preset") / "validated.toml"
    path.write_text(PRESET)
    return path


def test_the_validation_set_is_train_clouds_the_same_for_every_seed(tiny_dataset, preset):
    path = tiny_dataset[0]
    cfg = load_preset(str(preset))
    train = GraspDataset(path, "train", as_torch=False).rows
    grasping = GraspDataset(path, "train", grasping_only=True, as_torch=False).rows
    rows = held_out_rows(path, cfg)
    # Train clouds the labelled stage 2 does not learn from: physics needs no labels.
    assert len(rows) == 4 and set(rows) <= set(train) - set(grasping)
    assert (held_out_rows(path, dataclasses.replace(cfg, seed=7)) == rows).all()
    assert not (held_out_rows(path, dataclasses.replace(cfg, val_seed=1)) == rows).all()
    assert len(held_out_rows(path, dataclasses.replace(cfg, val_clouds=0))) == 0
    with pytest.raises(ConfigError, match="hold out fewer"):
        held_out_rows(path, dataclasses.replace(cfg, val_clouds=len(train) - len(grasping) + 1))


def test_training_keeps_the_best_network_the_validation_saw(tiny_dataset, preset):
    path = tiny_dataset[0]
    cfg = load_preset(str(preset))
    net, record = train(path, cfg, "graspcaps-pointwise")
    recog = GraspDataset(path, "train", as_torch=False)
    grasping = GraspDataset(path, "train", grasping_only=True, as_torch=False)
    assert record["train_clouds"] == {"stage 1": len(recog) - 4, "stage 2": len(grasping)}
    chosen = record["validation"]
    assert [h["epoch"] for h in chosen["history"]] == [2, 4]
    every = [(h[f"{w:g}"], -h["epoch"]) for h in chosen["history"] for w in (0.0, 1.0)]
    assert chosen["success"] == max(every)[0]
    assert chosen["epoch"] in (2, 4) and chosen["centre_weight"] in (0.0, 1.0)
    # The network returned is the one chosen: validated again, it scores what it scored then.
    again = Validation(path, held_out_rows(path, cfg), cfg, "cpu")(net, 99)
    assert again[f"{chosen['centre_weight']:g}"] == chosen["success"]
    assert record["environment"]["torch_threads"] == 1
    assert {"torch", "numpy", "device", "cpu_count"} <= set(record["environment"])


@pytest.mark.heavy
def test_the_cli_records_threads_and_predicts_with_the_chosen_weight(tiny_dataset, preset,
                                                                     tmp_path):
    path = str(tiny_dataset[0])
    base = ["baseline", "graspcaps-pointwise", "--preset", str(preset), "--dataset", path,
            "--out-dir", str(tmp_path), "--split", "train"]
    r = CliRunner().invoke(main, [*base, "--threads", "2"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["environment"]["torch_threads"] == 2
    assert out["selection"]["centre_weight"] == out["validation"]["centre_weight"]
    assert (tmp_path / "graspcaps-pointwise-validated-seed0.pt").is_file()
    checkpoint = ["--checkpoint", out["checkpoint"]]
    again = json.loads(CliRunner().invoke(main, [*base, *checkpoint]).stdout)
    assert again["selection"]["centre_weight"] == out["validation"]["centre_weight"]
    told = json.loads(CliRunner().invoke(main, [*base, *checkpoint,
                                                "--select", "centre_weight=0.5"]).stdout)
    assert told["selection"]["centre_weight"] == 0.5
    bad = CliRunner().invoke(main, [*base, "--threads", "0"])
    assert bad.exit_code == 2 and "--threads" in bad.output


def test_a_preset_file_with_an_unknown_setting_is_one_line(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("batch = 4\nval_clouds = 2\nepochs = 3\n")
    with pytest.raises(ConfigError, match="unknown setting 'epochs'"):
        load_preset(str(path))
    with pytest.raises(ConfigError, match="no such preset file"):
        load_preset(str(tmp_path / "missing.toml"))
    assert np.isclose(load_preset("cpu").lr, 0.002)
