"""Single-shot scoring of clutter splits: the scorer agrees with the labels' physics, the
references answer every scene, the target task counts only the named class, bad files are
refused in one line, and two scores compare scene by scene."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.data.h5io import read_scenes
from grasp_bench.data.runner import Runner
from grasp_bench.errors import GraspBenchError
from grasp_bench.scoring.scene_references import (
    clusters,
    heuristic_grasps,
    scene_reference_predictions,
)
from grasp_bench.scoring.scene_scoring import score_scenes
from grasp_bench.scoring.trials import ScoreConfig

K1 = ScoreConfig(robust_k=1)


@pytest.fixture()
def tiny(clutter_tiny_dataset):
    return clutter_tiny_dataset[0]


@pytest.fixture()
def oracle(tiny, tmp_path):
    return scene_reference_predictions("oracle", tiny, "test", tmp_path / "oracle.h5")


def test_the_scorer_agrees_with_the_labels_physics(catalogue, tiny, oracle):
    arrays, _ = read_scenes(tiny)
    sc, gr = arrays["scenes"], arrays["grasps"]
    r = score_scenes(tiny, oracle, catalogue, K1, Runner())
    assert r["scenes"] == 2 and [p["cloud_index"] for p in r["per_cloud"]] == [4, 5]
    for p in r["per_cloud"]:
        rows = np.flatnonzero(gr["scene_index"] == p["cloud_index"])
        best = rows[(gr["rank"][rows] == 0) & gr["kept"][rows]]
        held = best[gr["physics"][best] == 1]
        # The oracle's top grasp is a label that held in the scene at its pose: the scorer's
        # trial of it, the same trial, holds too.
        if len(held):
            assert p["physics"] == 1
        assert p["target_class"] == int(sc["target_class"][p["cloud_index"]])


def test_the_target_oracle_aims_at_the_target_class(catalogue, tiny, tmp_path):
    path = scene_reference_predictions("oracle", tiny, "test", tmp_path / "t.h5", task="target")
    r = score_scenes(tiny, path, catalogue, K1, Runner())
    assert r["task"] == "target"
    for p in r["per_cloud"]:
        assert p["physics"] == p["target"]
        if p["physics"]:
            assert p["grasped_class"] == p["target_class"]


@pytest.mark.parametrize("name", ["heuristic", "constant", "random"])
def test_every_reference_answers_every_scene(catalogue, tiny, tmp_path, name):
    path = scene_reference_predictions(name, tiny, "test", tmp_path / f"{name}.h5", seed=1)
    r = score_scenes(tiny, path, catalogue, K1, Runner())
    assert r["all"]["success"]["n"] == 2 and set(r) >= {"pile", "packed", "per_class"}


def test_the_rule_splits_a_scene_into_its_objects(tiny):
    arrays, _ = read_scenes(tiny)
    sc = arrays["scenes"]
    for r in range(len(sc["kind"])):
        pts, inst = sc["points"][r].astype(np.float64), sc["instance"][r]
        parts = clusters(pts)
        # Every cluster lies mostly on one object (touching objects may join).
        purity = [np.bincount(inst[c] + 1).max() / len(c) for c in parts]
        assert np.median(purity) > 0.9
        grasps = heuristic_grasps(pts)
        assert 1 <= len(grasps) <= 5
        assert all(np.isclose(np.linalg.norm(q), 1.0) for _, q, _ in grasps)


def test_a_predictions_file_for_another_dataset_or_split_is_refused(catalogue, tiny, oracle,
                                                                     tmp_path):
    from grasp_bench.data.scene_predictions import ScenePredictionsBuilder

    with pytest.raises(GraspBenchError, match="no scenes in split 'novel'"):
        ScenePredictionsBuilder(tiny, "novel", "m")
    b = ScenePredictionsBuilder(tiny, "test", "m")
    b.add(int(b.scenes[0]), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), np.array([0.05]),
          np.array([1.0]))
    with pytest.raises(GraspBenchError, match="not answered"):
        b.write(tmp_path / "half.h5")
    assert not (tmp_path / "half.h5").exists()
    with pytest.raises(GraspBenchError, match="answered twice"):
        b.add(int(b.scenes[0]), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]),
              np.array([0.05]), np.array([1.0]))
    b.add(int(b.scenes[1]), np.zeros((1, 3)), np.array([[2.0, 0, 0, 0]]), np.array([0.05]),
          np.array([1.0]))
    bad = b.write(tmp_path / "bad.h5")
    with pytest.raises(GraspBenchError, match="unit quaternions"):
        score_scenes(tiny, bad, catalogue, K1, Runner())


def test_score_and_compare_on_the_command_line(tiny, oracle, tmp_path):
    runner = CliRunner()
    rule = tmp_path / "rule.h5"
    r = runner.invoke(main, ["reference", "heuristic", "--dataset", str(tiny), "--split",
                             "test", "--out", str(rule)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(main, ["score", str(rule), "--dataset", str(tiny), "--split", "test",
                             "--robust-k", "1", "--out", str(tmp_path / "rule.json")])
    assert r.exit_code == 0 and "task any, 2 scenes" in r.output
    r = runner.invoke(main, ["compare", str(oracle), str(tmp_path / "rule.json"), "--dataset",
                             str(tiny), "--split", "test"])
    assert r.exit_code == 0 and "McNemar" in r.output
    r = runner.invoke(main, ["score", str(tmp_path / "rule.json"), "--dataset", str(tiny)])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1


def test_a_scene_score_makes_a_leaderboard_entry(catalogue, tiny, oracle):
    from grasp_bench.scoring.leaderboard import make_entry

    r = score_scenes(tiny, oracle, catalogue, K1, Runner())
    entry = make_entry([r], seeds=[0], parameters=0, command="grasp-bench reference oracle")
    m = entry["metrics"]
    assert entry["reference"] and entry["clouds"] == 2
    assert m["pile_success"]["mean"] == r["pile"]["success"]["rate"]
    assert m["physics_success"]["mean"] == r["all"]["success"]["rate"]
    assert m["classification"] is None and m["fitness_accuracy"] is None
