"""The declared public API: what it exports, the predictions builder (root attributes filled,
every cloud answered once, optional sets whole or absent), a grasps-only file scored on its
grasps with its per-point metrics not given, the docs' own-model example, and the baselines
importing nothing else of the package."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from grasp_bench import api
from grasp_bench.errors import SchemaError, SplitError

ROOT = Path(__file__).resolve().parents[1]


def test_every_declared_name_is_the_object_where_it_lives():
    assert len(set(api.__all__)) == len(api.__all__)
    tree = ast.parse((ROOT / "grasp_bench" / "api.py").read_text())
    where = {a.asname or a.name: node.module for node in tree.body
             if isinstance(node, ast.ImportFrom) and node.module != "__future__"
             for a in node.names}
    assert set(api.__all__) == set(where)  # re-exported, nothing defined here
    for name in api.__all__:
        assert getattr(api, name) is getattr(importlib.import_module(where[name]), name), name


def test_the_baselines_import_only_the_api():
    found = []
    for path in sorted((ROOT / "baselines").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom)
                     and not node.level else [])
            found += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}" for n in names
                      if n.startswith("grasp_bench.") and n != "grasp_bench.api"]
    assert not found, "\n".join(found)


def _answer(builder, per_point=False, classes=False, skip=(), twice=()):
    """Answer every cloud of ``builder`` with two grasps from above at its first point."""
    q = np.array([[0.7071068, 0.0, 0.7071068, 0.0]] * 2)
    for r in builder.clouds:
        if r in skip:
            continue
        extra = {}
        if classes:
            extra["class_scores"] = np.eye(8)[int(r) % 8]
        if per_point:
            extra.update(point_quaternion=np.tile(q[0], (1024, 1)),
                         point_width=np.full(1024, 0.05), point_fitness=np.full(1024, 0.5))
        for _ in range(2 if r in twice else 1):
            builder.add(r, [[0.0, 0.0, 0.05], [0.0, 0.0, 0.06]], q, [0.08, 0.07], [1.0, 0.5],
                        **extra)


def test_the_builder_fills_the_root_attributes_and_writes_what_it_was_given(tiny_dataset,
                                                                            tmp_path):
    path, _ = tiny_dataset
    b = api.PredictionsBuilder(path, "test", model="mine")
    _answer(b, classes=True)
    arrays, attrs = api.read_predictions(b.write(tmp_path / "p.h5"))
    ds = api.GraspDataset(path, "test", as_torch=False)
    assert attrs["dataset_content_hash"] == ds.attrs["content_hash"]
    assert (attrs["model"], attrs["split"]) == ("mine", "test")
    assert attrs["dataset_version"] == ds.attrs["dataset_version"]
    assert set(arrays["clouds"]) == {"cloud_index", "class_scores", "predicted_class"}
    assert arrays["clouds"]["cloud_index"].tolist() == ds.rows.tolist() == b.clouds.tolist()
    assert (arrays["clouds"]["predicted_class"] == ds.rows % 8).all()
    assert arrays["grasps"]["rank"].tolist() == [0, 1] * len(ds)
    assert not list(tmp_path.glob("*.part"))


def test_the_builder_refuses_a_cloud_twice_or_outside_the_split_and_a_split_left_open(
        tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    b = api.PredictionsBuilder(path, "test", model="mine")
    with pytest.raises(SplitError, match="answered twice"):
        _answer(b, twice=(int(b.clouds[2]),))
    train = api.GraspDataset(path, "train", as_torch=False).rows
    with pytest.raises(SplitError, match="not in split test"):
        b.add(int(train[0]), [[0, 0, 0.05]], [[1.0, 0, 0, 0]], [0.05], [1.0])
    b = api.PredictionsBuilder(path, "test", model="mine")
    _answer(b, skip=(int(b.clouds[0]), int(b.clouds[5])))
    with pytest.raises(SplitError, match=r"2 of the 8 clouds of split test unanswered") as e:
        b.write(tmp_path / "p.h5")
    assert "\n" not in str(e.value) and not (tmp_path / "p.h5").exists()
    with pytest.raises(SplitError, match="no clouds in split 'novel'"):
        api.PredictionsBuilder(path, "novel", model="mine")


def test_the_builder_takes_an_optional_set_whole_and_for_every_cloud(tiny_dataset):
    path, _ = tiny_dataset
    b = api.PredictionsBuilder(path, "test", model="mine")
    r0, r1 = (int(r) for r in b.clouds[:2])
    one = ([[0, 0, 0.05]], [[1.0, 0, 0, 0]], [0.05], [1.0])
    with pytest.raises(SchemaError, match="all or none"):
        b.add(r0, *one, point_fitness=np.zeros(1024))
    with pytest.raises(SchemaError, match=r"shaped \(4,\), not \(8,\)"):
        b.add(r0, *one, class_scores=np.zeros(4))
    with pytest.raises(SchemaError, match=r"position is shaped \(3,\), not \(1, 3\)"):
        b.add(r0, [0, 0, 0.05], *one[1:])
    b.add(r0, *one, class_scores=np.zeros(8))
    with pytest.raises(SchemaError, match="unlike the clouds before it"):
        b.add(r1, *one)


def _score(path, pred, physics=False):
    return api.Evaluator(path, "test").score(pred, physics=physics)


def test_a_grasps_only_file_is_scored_on_its_grasps_and_the_rest_not_given(tiny_dataset,
                                                                           tmp_path):
    path, _ = tiny_dataset
    b = api.PredictionsBuilder(path, "test", model="grasps-only")
    _answer(b)
    r = _score(path, b.write(tmp_path / "g.h5"))
    assert r["given"] == {"classes": False, "per_point": False}
    for key in ("classification", "classification_per_class", "confusion", "fitness_accuracy",
                "fitness_skill", "fitness_auc", "fitness_points", "rotation_error_deg",
                "rotation_skill", "rotation_points"):
        assert json.loads(api.score_json(r))[key] is None, key
    assert r["collision_free"]["n"] == 8 and r["label_agreement"]["n"] == 8
    assert all(c["correct"] is None for c in r["per_cloud"])
    table = api.score_table(r)
    assert "classification        not given" in table
    assert "fitness accuracy      not given" in table and "rotation error        not given" in table
    # The same grasps with per-point outputs: the grasp metrics do not change.
    b = api.PredictionsBuilder(path, "test", model="grasps-only")
    _answer(b, per_point=True, classes=True)
    full = _score(path, b.write(tmp_path / "f.h5"))
    assert full["fitness_accuracy"] is not None and full["classification"] is not None
    for key in ("collision_free", "label_agreement"):
        assert full[key] == r[key]


def test_a_grasps_only_score_goes_on_the_leaderboard_compares_and_draws(tiny_dataset, tmp_path):
    from grasp_bench.scoring.compare import compare, compare_table
    from grasp_bench.scoring.leaderboard import make_entry
    from grasp_bench.scoring.plots import score_plots

    path, _ = tiny_dataset
    b = api.PredictionsBuilder(path, "test", model="grasps-only")
    _answer(b)
    r = _score(path, b.write(tmp_path / "g.h5"))
    entry = make_entry([r], seeds=[0], parameters=1, command="python own_model.py")
    assert entry["metrics"]["classification"] is None
    assert entry["metrics"]["fitness_accuracy"] is None
    assert entry["metrics"]["collision_free"]["mean"] == r["collision_free"]["rate"]
    oracle = _score(path, api.reference_predictions("oracle", path, "test", tmp_path / "o.h5"))
    cmp = compare(oracle, r)
    assert "correct" not in cmp["metrics"] and "fitness_mae" not in cmp["metrics"]
    assert "collision_free" in cmp["metrics"] and "collision-free" in compare_table(cmp)
    assert [p.name for p in score_plots(r, tmp_path / "png")] == ["per_class.png"]


def test_a_file_with_part_of_an_optional_set_is_refused_in_one_line(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    good = api.reference_predictions("heuristic", path, "test", tmp_path / "h.h5")
    with h5py.File(good, "r+") as f:
        del f["clouds/point_width"]
    with pytest.raises(SchemaError, match="clouds/point_width missing: the optional fields") as e:
        api.Evaluator(path, "test").validate(good)
    assert "\n" not in str(e.value)


def test_the_docs_own_model_example_scores_classes_and_physics_but_no_per_point(
        tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    spec = importlib.util.spec_from_file_location(
        "own_model", ROOT / "docs" / "examples" / "own_model.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    r = module.main(path, tmp_path / "own.h5")
    assert r["given"] == {"classes": True, "per_point": False}
    assert r["classification"]["rate"] is not None and r["physics_success"]["rate"] is not None
    assert r["robust_success"]["mean"] is not None
    assert r["fitness_accuracy"] is None and r["rotation_error_deg"] is None
    assert "not given" in api.score_table(r)
    assert len((ROOT / "docs" / "examples" / "own_model.py").read_text().splitlines()) <= 45
