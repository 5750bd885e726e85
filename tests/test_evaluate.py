"""The scorer: oracle predictions at the ceiling, references made by one command each,
constants with no skill, every cloud answered, malformed files refused with one line."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from grasp_bench.cli import main
from grasp_bench.data.h5io import read
from grasp_bench.errors import SchemaError
from grasp_bench.files import file_sha256
from grasp_bench.scoring.evaluate import Evaluator
from grasp_bench.scoring.metrics import wilson
from grasp_bench.scoring.references import (
    oracle_predictions,
    random_predictions,
)


def test_wilson_interval():
    lo, hi = wilson(7, 10)
    assert lo < 0.7 < hi and round(lo, 3) == 0.397 and round(hi, 3) == 0.892
    assert wilson(0, 0) == (0.0, 1.0)


def _points(path, split):
    """The annealed points of a split's clouds (one fitness target each, however many grasps
    share the point)."""
    arrays, _ = read(path)
    cl, gr = arrays["clouds"], arrays["grasps"]
    out = 0
    for r in np.flatnonzero(cl["split"].astype(str) == split):
        s, n = int(cl["grasp_offset"][r]), int(cl["grasp_count"][r])
        out += len(np.unique(gr["point_index"][s:s + n]))
    return out


def test_oracle_scores_at_the_ceiling_and_random_near_chance(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    ev = Evaluator(path, "train")
    oracle = ev.score(oracle_predictions(path, "train", tmp_path / "o.h5"), physics=False)
    assert oracle["classification"]["rate"] == 1.0
    assert oracle["fitness_accuracy"] == 1.0 and oracle["fitness_points"] == _points(path, "train")
    assert oracle["rotation_error_deg"] < 0.1
    rand = ev.score(random_predictions(path, "train", tmp_path / "r.h5"), physics=False)
    assert rand["classification"]["rate"] <= 0.5
    assert rand["fitness_accuracy"] < 0.8 and rand["rotation_error_deg"] > 30
    assert rand["collision_free"]["rate"] <= oracle["collision_free"]["rate"]
    # Skills: 1 for the oracle; random fitness and rotations have none.
    assert oracle["fitness_skill"] == 1.0 and oracle["rotation_skill"] == pytest.approx(1.0)
    assert oracle["fitness_auc"] == 1.0
    assert rand["fitness_skill"] < 0 and rand["rotation_skill"] < 0.1


def test_oracle_on_the_labelled_test_clouds(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    r = Evaluator(path, "test").score(oracle_predictions(path, "test", tmp_path / "o.h5"),
                                      physics=False)
    assert r["classification"]["rate"] == 1.0
    assert r["fitness_accuracy"] == 1.0 and r["fitness_points"] == _points(path, "test")


def test_physics_of_oracle_top_grasps_equals_the_labels_own(tiny_dataset, tmp_path, catalogue):
    """The scorer executes the dataset's best labels (rank 0) with the labeller's code: where
    the dataset recorded a physics trial of that grasp, the outcome is the same."""
    path, _ = tiny_dataset
    arrays, _ = read(path)
    cl, gr = arrays["clouds"], arrays["grasps"]
    ev = Evaluator(path, "train")
    r = ev.score(oracle_predictions(path, "train", tmp_path / "o.h5"), catalogue=catalogue)
    assert r["physics_success"]["n"] == 16
    labelled = {}
    for g in np.flatnonzero(gr["physics"] >= 0):
        c = int(gr["cloud_index"][g])
        s, n = int(cl["grasp_offset"][c]), int(cl["grasp_count"][c])
        if cl["split"][c] == b"train" and g == s + int(np.argmin(gr["rank"][s:s + n])):
            labelled[c] = bool(gr["physics"][g])
    assert len(labelled) >= 4  # one trial per class where its train cloud kept a grasp
    scored = {t["cloud_index"]: t["physics"] for t in r["per_cloud"]}
    assert {c: scored[c] for c in labelled} == labelled
    per = r["per_class"]
    assert sum(v["physics"]["n"] for v in per.values()) == 16
    # Robust success: the nominal execution is one of K, so a cloud held at its pose has a
    # robust success of at least 1 / K, one dropped at most (K - 1) / K.
    k = r["execution"]["robust_k"]
    for t in r["per_cloud"]:
        assert (t["robust"] >= 1 / k - 1e-9) if t["physics"] else (t["robust"] <= 1 - 1 / k)
    # A kept grasp is collision-free on the cloud's mesh; the scorer checks it on the true
    # mesh: the two agree on the oracle's kept top grasps.
    def has_kept(c):
        s = int(cl["grasp_offset"][c])
        return bool(gr["kept"][s:s + int(cl["grasp_count"][c])].any())

    kept = [t for t in r["per_cloud"] if has_kept(t["cloud_index"])]
    assert len(kept) >= 4 and all(t["collision_free"] for t in kept)


def test_random_grasps_fail_in_physics(tiny_dataset, tmp_path, catalogue):
    path, _ = tiny_dataset
    r = Evaluator(path, "train").score(random_predictions(path, "train", tmp_path / "r.h5"),
                                       catalogue=catalogue)
    assert r["physics_success"]["rate"] <= 0.25
    # Most random poses put the gripper under the table: refused before any simulation.
    assert sum(t["infeasible"] == "table" for t in r["per_cloud"]) >= 4


def test_score_pictures_and_json(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    pred = oracle_predictions(path, "test", tmp_path / "o.h5")
    r = CliRunner().invoke(main, ["score", str(pred), "--dataset", str(path), "--no-physics",
                                  "--out", str(tmp_path / "s.json"), "--png",
                                  str(tmp_path / "png")])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "s.json").read_text())
    assert data["predictions_sha256"] == file_sha256(pred) and data["physics_success"] is None
    for name in ("confusion.png", "per_class.png"):
        with Image.open(tmp_path / "png" / name) as im:
            assert im.size[0] > 500 and im.size[1] > 400


def _edit(src, dst, fn):
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        fn(f)
    return dst


def _replace(name, value_fn):
    def fn(f):
        data = value_fn(f[name][()])
        del f[name]
        f[name] = data
    return fn


MALFORMED = {
    "nan_fitness": _replace("clouds/point_fitness", lambda a: np.where(a == a, np.nan, a)),
    "inf_position": _replace("grasps/position", lambda a: a + np.inf),
    "non_unit_quaternion": _replace("grasps/quaternion", lambda a: a * 2),
    "non_unit_point_quaternion": _replace("clouds/point_quaternion", lambda a: a * 0.5),
    "width_beyond_stroke": _replace("grasps/width", lambda a: a + 1.0),
    "negative_point_width": _replace("clouds/point_width", lambda a: a - 1.0),
    "duplicate_cloud_index": _replace("clouds/cloud_index", lambda a: np.full_like(a, a[0])),
    "cloud_index_out_of_split": _replace("clouds/cloud_index", lambda a: a + 1000),
    "missing_field": lambda f: f.__delitem__("clouds/class_scores"),
    "extra_field": lambda f: f.create_dataset("clouds/extra", data=np.zeros(16)),
    "missing_group": lambda f: f.__delitem__("grasps"),
    "wrong_dtype": _replace("clouds/predicted_class", lambda a: a.astype(np.float64)),
    "wrong_shape": _replace("clouds/class_scores", lambda a: a[:, :4]),
    "rows_disagree": _replace("clouds/class_scores", lambda a: a[:-1]),
    "class_out_of_range": _replace("clouds/predicted_class", lambda a: a + 20),
    "other_dataset_version": lambda f: f.attrs.__setitem__("dataset_content_hash", "0" * 64),
    "other_split": lambda f: f.attrs.__setitem__("split", "test"),
    "not_predictions": lambda f: f.attrs.__setitem__("format", "something-else"),
    "missing_attribute": lambda f: f.attrs.__delitem__("model"),
    "two_top_grasps": _replace("grasps/rank", lambda a: np.zeros_like(a)) ,
    "grasp_for_unknown_cloud": _replace("grasps/cloud_index", lambda a: a + 1000),
    "fitness_outside_0_1": _replace("clouds/point_fitness", lambda a: a - 5.0),
    "every_rank_1": _replace("grasps/rank", lambda a: np.ones_like(a)),
    "negative_rank": _replace("grasps/rank", lambda a: a - 1),
    # Structure the layout does not have, refused from the metadata before anything is read.
    "unknown_root_group": lambda f: f.create_group("extra"),
    "external_link_to_missing_file": lambda f: _relink(f, "grasps", h5py.ExternalLink(
        "/nonexistent/other.h5", "/grasps")),
    "external_link_to_dev_zero": lambda f: _relink(f, "clouds/point_width", h5py.ExternalLink(
        "/dev/zero", "/x")),
    "external_link_group": lambda f: _relink(f, "grasps", h5py.ExternalLink(f.filename,
                                                                              "/grasps")),
    "dangling_soft_link": lambda f: _relink(f, "clouds/point_width", h5py.SoftLink("/gone")),
    "group_where_a_dataset_belongs": lambda f: _relink(f, "clouds/point_width", None),
    "dataset_where_a_group_belongs": lambda f: _relink(f, "grasps", np.zeros(3)),
    "zero_d_dataset": lambda f: _relink(f, "clouds/point_width", np.float32(1)),
    "empty_dataspace": lambda f: _relink(f, "clouds/point_width", h5py.Empty("f4")),
    "variable_length_strings": lambda f: _relink(f, "clouds/predicted_class", np.array(
        ["a"] * len(f["clouds/cloud_index"]), dtype=h5py.string_dtype())),
    "format_attribute_an_array": lambda f: f.attrs.__setitem__(
        "format", np.array([b"grasp_bench-predictions"] * 2)),
    "declared_a_billion_rows": lambda f: _resize_group(f, "clouds", 10**9),
    "one_field_a_billion_rows": lambda f: _resize_group(f, "clouds", 10**9, ["cloud_index"]),
}


def _relink(f, name, target):
    """Put ``target`` (a link, an array, or None for an empty group) where ``name`` was."""
    del f[name]
    if target is None:
        f.create_group(name)
    else:
        f[name] = target


def _resize_group(f, group, rows, names=None):
    """Declare ``rows`` rows for the group's fields (all, or ``names``) while storing the
    same few: chunked, resizable datasets resized in place."""
    for name in names or list(f[group].keys()):
        a = f[f"{group}/{name}"][()]
        del f[f"{group}/{name}"]
        ds = f.create_dataset(f"{group}/{name}", data=a, maxshape=(None, *a.shape[1:]),
                              chunks=True)
        ds.resize(rows, axis=0)


@pytest.mark.parametrize("kind", sorted(MALFORMED))
def test_malformed_predictions_are_refused_in_one_line(tiny_dataset, tmp_path, kind):
    path, _ = tiny_dataset
    good = oracle_predictions(path, "train", tmp_path / "good.h5")
    if kind == "two_top_grasps":  # needs a second grasp per cloud to clash with
        def fn(f):
            for name in ("cloud_index", "rank", "position", "quaternion", "width", "score"):
                a = f[f"grasps/{name}"][()]
                del f[f"grasps/{name}"]
                f[f"grasps/{name}"] = np.concatenate([a, a])
        bad = _edit(good, tmp_path / "bad.h5", fn)
    else:
        bad = _edit(good, tmp_path / "bad.h5", MALFORMED[kind])
    with pytest.raises(SchemaError):
        Evaluator(path, "train").validate(bad)
    r = CliRunner().invoke(main, ["score", str(bad), "--dataset", str(path), "--split", "train",
                                  "--no-physics"])
    assert r.exit_code == 2, (kind, r.output)
    assert r.output.startswith("error: ") and r.output.count("\n") == 1, r.output


@pytest.mark.parametrize("kind", ["empty", "not_hdf5", "truncated", "absent"])
def test_unreadable_predictions_are_refused_in_one_line(tiny_dataset, tmp_path, kind):
    path, _ = tiny_dataset
    bad = tmp_path / "bad.h5"
    if kind == "empty":
        bad.write_bytes(b"")
    elif kind == "not_hdf5":
        bad.write_text("hello")
    elif kind == "truncated":
        good = oracle_predictions(path, "train", tmp_path / "good.h5")
        bad.write_bytes(good.read_bytes()[:2000])
    r = CliRunner().invoke(main, ["score", str(bad), "--dataset", str(path), "--split", "train",
                                  "--no-physics"])
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1, (
        kind, r.output)


def _constant_fitness_and_rotation(src, dst, fitness, quaternion):
    def fn(f):
        f["clouds/point_fitness"][...] = np.float32(fitness)
        f["clouds/point_quaternion"][...] = np.asarray(quaternion, np.float32)
    return _edit(src, dst, fn)


@pytest.mark.parametrize("fitness,quaternion", [
    (0.5, [1.0, 0.0, 0.0, 0.0]), (0.0, [0.0, 1.0, 0.0, 0.0]),
    (0.9, [0.5, 0.5, 0.5, 0.5])])
def test_no_constant_has_fitness_or_rotation_skill(tiny_dataset, tmp_path, fitness, quaternion):
    path, _ = tiny_dataset
    ev = Evaluator(path, "train")
    good = oracle_predictions(path, "train", tmp_path / "o.h5")
    const = _constant_fitness_and_rotation(good, tmp_path / "c.h5", fitness, quaternion)
    r = ev.score(const, physics=False)
    assert r["fitness_skill"] <= 0.0 and r["rotation_skill"] <= 0.0
    assert r["fitness_auc"] == 0.5  # a constant ranks nothing
    # The best constant is the reference itself: its accuracy is at least any constant's.
    assert r["fitness_constant_accuracy"] >= r["fitness_accuracy"]


def test_the_constant_reference_scores_no_skill(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    out = tmp_path / "const.h5"
    res = CliRunner().invoke(main, ["reference", "constant", "--dataset", str(path), "--split",
                                    "test", "--out", str(out)])
    assert res.exit_code == 0, res.output
    r = Evaluator(path, "test").score(out, physics=False)
    assert r["fitness_skill"] <= 0.0 and r["rotation_skill"] <= 0.0


@pytest.mark.parametrize("name", ["oracle", "heuristic", "random", "constant"])
def test_each_reference_is_one_command(tiny_dataset, tmp_path, name):
    path, _ = tiny_dataset
    out = tmp_path / f"{name}.h5"
    res = CliRunner().invoke(main, ["reference", name, "--dataset", str(path), "--out",
                                    str(out)])
    assert res.exit_code == 0 and res.output.startswith("wrote "), res.output
    arrays, attrs = Evaluator(path, "test").validate(out)
    assert attrs["model"] == name
    # Every cloud has its rank-0 grasp; the references rank more where they can.
    assert (arrays["grasps"]["rank"] == 0).sum() == len(arrays["clouds"]["cloud_index"])


def test_the_heuristic_grasps_from_above_clear_of_the_table(tiny_dataset):
    from grasp_bench.labelling.starts import TIP_CLEARANCE, top_down
    from grasp_bench.simulation.gripper import GripperConfig, box_corners, world_boxes
    from grasp_bench.transforms import quat_to_matrix

    path, _ = tiny_dataset
    arrays, _ = read(path)
    g = GripperConfig()
    for points in arrays["clouds"]["points"][:8]:
        pos, q, w = top_down(points.astype(np.float64))
        rot = quat_to_matrix(q)
        assert np.allclose(rot[:, 0], [0, 0, -1]) and abs(rot[2, 1]) < 1e-9
        corners = box_corners(*world_boxes(pos, q, w, g))
        assert corners[..., 2].min() >= TIP_CLEARANCE - 1e-9
        assert 0 < w <= 0.14


def test_a_file_without_a_top_grasp_for_some_cloud_is_refused(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    good = oracle_predictions(path, "train", tmp_path / "good.h5")

    def drop_first_cloud_top(f):
        keep = ~((f["grasps/cloud_index"][()] == f["grasps/cloud_index"][0])
                 & (f["grasps/rank"][()] == 0))
        for name in ("cloud_index", "rank", "position", "quaternion", "width", "score"):
            a = f[f"grasps/{name}"][()][keep]
            del f[f"grasps/{name}"]
            f[f"grasps/{name}"] = a
    bad = _edit(good, tmp_path / "bad.h5", drop_first_cloud_top)
    r = CliRunner().invoke(main, ["score", str(bad), "--dataset", str(path), "--split", "train",
                                  "--no-physics"])
    assert r.exit_code == 2 and r.output.count("\n") == 1, r.output
    assert "no top grasp (rank 0) for 1 of the 16 clouds" in r.output


def test_compare_two_files_on_the_same_clouds(tiny_dataset, tmp_path):
    path, _ = tiny_dataset
    a = oracle_predictions(path, "test", tmp_path / "o.h5")
    b = random_predictions(path, "test", tmp_path / "r.h5")
    ev = Evaluator(path, "test")
    for f, s in ((a, "a.json"), (b, "b.json")):
        (tmp_path / s).write_text(json.dumps(ev.score(f, physics=False)))
    r = CliRunner().invoke(main, ["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json"),
                                  "--out", str(tmp_path / "cmp.json")])
    assert r.exit_code == 0, r.output
    cmp = json.loads((tmp_path / "cmp.json").read_text())
    assert cmp["metrics"]["correct"]["difference"] > 0  # the oracle classifies better
    assert cmp["metrics"]["fitness_mae"]["difference"] < 0  # and errs less
    lo, hi = cmp["metrics"]["fitness_mae"]["ci95"]
    assert lo <= cmp["metrics"]["fitness_mae"]["difference"] <= hi
    # A predictions file without --dataset is one clear line.
    r = CliRunner().invoke(main, ["compare", str(a), str(b)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and "--dataset" in r.output


def _malformed_scores(good: dict) -> dict[str, object]:
    rows = good["per_cloud"]
    return {
        "a list": [good], "null": None, "per_cloud an object": {**good, "per_cloud": {}},
        "no model": {k: v for k, v in good.items() if k != "model"},
        "no dataset": {k: v for k, v in good.items() if k != "dataset"},
        "no cloud_index": {**good, "per_cloud": [{k: v for k, v in r.items()
                                                  if k != "cloud_index"} for r in rows]},
        "no clouds": {**good, "per_cloud": []},
        "physics 5": {**good, "per_cloud": [{**rows[0], "physics": 5.0}, *rows[1:]]},
        "robust -3": {**good, "per_cloud": [{**rows[0], "robust": -3.0}, *rows[1:]]},
        "a row a string": {**good, "per_cloud": ["x", *rows[1:]]},
        "a cloud twice": {**good, "per_cloud": [rows[0], rows[0], *rows[2:]]},
        "rotation NaN": {**good, "per_cloud": [{**rows[0], "rotation_deg": float("nan")},
                                               *rows[1:]]},
    }


def test_compare_refuses_malformed_score_json_in_one_line(tiny_dataset, tmp_path):
    """Each malformed score file (the wrong JSON type, a missing identity or cloud index, no
    clouds, a value out of its range): one line, exit 2, naming the file's side."""
    path, _ = tiny_dataset
    good = Evaluator(path, "test").score(oracle_predictions(path, "test", tmp_path / "o.h5"),
                                         physics=False)
    good["per_cloud"][0]["physics"] = 1  # a physics column to range-check
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps(good))
    for what, bad in _malformed_scores(good).items():
        f = tmp_path / "bad.json"
        f.write_text(json.dumps(bad))
        r = CliRunner().invoke(main, ["compare", str(ok), str(f)])
        assert r.exit_code == 2 and r.output.count("\n") == 1, (what, r.output)
        assert "score B" in r.output or "not a score JSON" in r.output, (what, r.output)
