"""Clutter datasets: the same bytes with one or two workers and on Dask, resumable after
kill -9, verifiable, readable with GraspDataset's scene counterpart, and bad recipes refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.data.h5io import read_scenes
from grasp_bench.data.runner import Runner
from grasp_bench.data.scene_recipe import load_scene_generate_config
from grasp_bench.data.scenes import generate_scenes, scenes_output_path

TINY = load_scene_generate_config("clutter-tiny")
ROOT = Path(__file__).resolve().parents[1]


def _hash(path: Path) -> str:
    with h5py.File(path, "r") as f:
        return str(f.attrs["content_hash"])


@pytest.fixture()
def clutter_tiny(clutter_tiny_dataset):
    return clutter_tiny_dataset


@pytest.mark.heavy
def test_same_hash_with_one_and_two_workers_and_on_dask(catalogue, clutter_tiny, tmp_path):
    from distributed import Client, LocalCluster

    first, summary = clutter_tiny
    assert summary["scenes"] == {"train/pile": 2, "train/packed": 2, "test/pile": 1,
                                 "test/packed": 1}
    two, _ = generate_scenes(catalogue, TINY, tmp_path / "two", runner=Runner(workers=2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask, _ = generate_scenes(catalogue, TINY, tmp_path / "dask",
                                  runner=Runner(client=client))
    assert _hash(first) == _hash(two) == _hash(dask)


def test_a_scene_file_holds_consistent_scenes(catalogue, clutter_tiny):
    arrays, attrs = read_scenes(clutter_tiny[0], verify=True)
    sc, so, gr = arrays["scenes"], arrays["scene_objects"], arrays["grasps"]
    assert attrs["format"] == "grasp_bench-scenes"
    names = arrays["objects"]["name"].astype(str)
    for r in range(len(sc["kind"])):
        o0, n = int(sc["object_offset"][r]), int(sc["object_count"][r])
        inst = sc["instance"][r]
        assert inst.max() < n and np.all(so["scene_index"][o0:o0 + n] == r)
        classes = so["class_id"][o0:o0 + n]
        assert np.array_equal(sc["point_class"][r][inst >= 0], classes[inst[inst >= 0]])
        assert sc["target_class"][r] in set(classes.tolist())
        g0, ng = int(sc["grasp_offset"][r]), int(sc["grasp_count"][r])
        assert np.all(gr["scene_index"][g0:g0 + ng] == r)
        # Each grasp lies on the object it names.
        assert np.all(inst[gr["point_index"][g0:g0 + ng]] == gr["instance"][g0:g0 + ng])
        for i in range(n):
            name = names[so["object_id"][o0 + i]]
            assert catalogue.entry(name).class_id == classes[i]
    # Scored scenes are verified in physics; train scenes are not (verify_train false).
    scored = np.isin(gr["scene_index"], np.flatnonzero(sc["split"] != b"train"))
    assert (gr["physics_robust"][scored] >= 0).any()
    assert np.all(gr["physics_robust"][~scored] == -1)
    assert np.all(gr["kept"][(gr["physics_robust"] >= 1) & gr["collision_free"]])


@pytest.mark.heavy
def test_kill_minus_nine_then_resume_gives_the_same_bytes(clutter_tiny, tmp_path):
    cmd = [sys.executable, "-m", "grasp_bench.cli", "generate", "--preset", "clutter-tiny",
           "--out-dir", str(tmp_path)]
    env = {**os.environ, "GRASP_BENCH_NO_PROGRESS": "1"}
    out = scenes_output_path(tmp_path, TINY)
    jobs = out.with_name(out.name.replace(".h5", ".work")) / "jobs"
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and (not jobs.exists() or len(list(jobs.glob("*.npz"))) < 2):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list(jobs.glob("*.npz")))
    assert 2 <= done < 6 and not out.exists()  # stopped part-way, no half-written file
    subprocess.run(cmd, env=env, cwd=ROOT, check=True, capture_output=True)
    assert _hash(out) == _hash(clutter_tiny[0])


def test_verify_and_info_of_a_scene_file(clutter_tiny):
    runner = CliRunner()
    r = runner.invoke(main, ["verify", str(clutter_tiny[0]), "--samples", "2"])
    assert r.exit_code == 0 and "all 2 sampled scenes regenerate identically" in r.output
    r = runner.invoke(main, ["info", str(clutter_tiny[0])])
    assert r.exit_code == 0 and "test/pile: 1 scenes" in r.output


def test_verify_finds_a_changed_scene(catalogue, clutter_tiny, tmp_path):
    from grasp_bench.data.h5io import write_scenes
    from grasp_bench.data.scenes import verify_scenes

    arrays, attrs = read_scenes(clutter_tiny[0])
    arrays["scenes"]["points"][1, 0, 0] += np.float32(0.001)
    changed = tmp_path / "changed.h5"
    keep = {k: v for k, v in attrs.items() if k not in ("format", "schema_version",
                                                       "content_hash")}
    write_scenes(changed, arrays, keep)
    r = verify_scenes(catalogue, changed, samples=6)
    assert list(r["mismatches"]) == ["train/pile/1"]
    assert r["mismatches"]["train/pile/1"] == ["points"]


@pytest.mark.parametrize("text, message", [
    ("train_pile = 0\ntrain_packed = 0\ntest_pile = 0\ntest_packed = 0\n", "at least one scene"),
    ("scored_objects = 9\n", "objects a scene"),
    ("train_piles = 3\n", "train_piles"),
])
def test_bad_clutter_recipes_are_refused_in_one_line(tmp_path, text, message):
    recipe = tmp_path / "clutter.toml"
    recipe.write_text(f'name = "x"\nversion = "0.1.0"\ntest_pile = 1\n{text}'
                      if "test_pile" not in text else f'name = "x"\nversion = "0.1.0"\n{text}')
    r = CliRunner().invoke(main, ["generate", "--preset", str(recipe), "--out-dir",
                                  str(tmp_path / "out")])
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1


def test_an_unknown_clutter_preset_lists_the_shipped_ones(tmp_path):
    r = CliRunner().invoke(main, ["generate", "--preset", "clutter-huge", "--out-dir",
                                  str(tmp_path)])
    assert r.exit_code == 2 and "valid presets are:" in r.output and "tiny" in r.output


def test_scene_dataset_items_carry_instances_and_grasp_targets(clutter_tiny):
    from grasp_bench.api import SceneDataset

    train = SceneDataset(clutter_tiny[0], "train", as_torch=False)
    test = SceneDataset(clutter_tiny[0], "test", kind="pile", as_torch=False)
    assert len(train) == 4 and len(test) == 1
    arrays, _ = read_scenes(clutter_tiny[0])
    gr = arrays["grasps"]
    for ds in (train, test):
        for i in range(len(ds)):
            item = ds[i]
            assert item["points"].shape == (2048, 3) and np.abs(item["points"]).max() <= 1.0
            assert item["instance"].shape == (2048,) and item["target_class"] >= 0
            r = int(item["index"])
            rows = np.flatnonzero(gr["scene_index"] == r)
            assert item["annealed"].sum() == len(np.unique(gr["point_index"][rows]))
            kept = rows[gr["kept"][rows]]
            assert set(np.flatnonzero(item["labelled"])) == set(gr["point_index"][kept])
            world = ds.world_cloud(i)
            back = item["points"].astype(np.float64) * world["scale"] + world["centre"]
            assert np.allclose(back, world["points"], atol=1e-5)
    torch_item = SceneDataset(clutter_tiny[0], "test")[0]
    assert tuple(torch_item["points"].shape) == (2048, 3)
    with pytest.raises(Exception, match="unknown scene kind"):
        SceneDataset(clutter_tiny[0], "test", kind="heap")


def test_a_discarded_scene_is_replaced_by_the_next_of_its_split(catalogue, tmp_path,
                                                               monkeypatch):
    import dataclasses

    from grasp_bench.data import scene_jobs

    real = scene_jobs.make_scene

    def make(cat, res, split, kind, index):  # the chain discards test/pile 0's capture
        data = real(cat, res, split, kind, index)
        if (split, kind, index) == ("test", "pile", 0):
            data["discarded"] = np.asarray("only 10 scene points, fewer than 1024")
        return data

    monkeypatch.setattr(scene_jobs, "make_scene", make)
    cfg = dataclasses.replace(TINY, train_pile=0, train_packed=1, test_packed=0)
    path, summary = generate_scenes(catalogue, cfg, tmp_path)
    assert summary["discarded"] == [["test", "pile", 0, "only 10 scene points, fewer than 1024"]]
    arrays, _ = read_scenes(path)
    sc = arrays["scenes"]
    rows = [(s.decode(), k.decode(), int(i)) for s, k, i in
            zip(sc["split"], sc["kind"], sc["scene_index"], strict=True)]
    assert rows == [("train", "packed", 0), ("test", "pile", 1)]


@pytest.mark.heavy
def test_a_scene_job_gives_its_bytes_whatever_its_worker_ran_before(catalogue):
    """`clutter`'s test/packed scene 57 once came out with another robust fraction after
    scene 56 in the same worker (a kept trial world's history): every job now starts from
    reset worlds (data/runner)."""
    from grasp_bench.data.scene_jobs import make_scene
    from grasp_bench.data.scene_recipe import resolve_scenes
    from grasp_bench.simulation.rig import clear_worlds

    res = resolve_scenes(load_scene_generate_config("clutter"))
    clear_worlds()
    alone = make_scene(catalogue, res, "test", "packed", 57)
    after = Runner().map(lambda index: make_scene(catalogue, res, "test", "packed", index),
                         [56, 57], "scenes")[1]
    for key in ("robust", "physics", "poses", "points"):
        assert np.asarray(after[key]).tobytes() == np.asarray(alone[key]).tobytes(), key
