"""generate: the same bytes with any workers (Dask too), resumable after kill -9, verifiable."""

from __future__ import annotations

import json
import os
import shutil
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
from grasp_bench.data.generate import generate
from grasp_bench.data.h5io import content_hash, read
from grasp_bench.data.recipe import load_generate_config, output_path
from grasp_bench.data.runner import Runner
from grasp_bench.data.schema import schema_markdown
from grasp_bench.data.verify import verify
from grasp_bench.errors import SchemaError

TINY = load_generate_config("tiny")
ROOT = Path(__file__).resolve().parents[1]


def _hash(path: Path) -> str:
    with h5py.File(path, "r") as f:
        return str(f.attrs["content_hash"])


@pytest.fixture()
def tiny(tiny_dataset):
    return tiny_dataset


@pytest.mark.heavy
def test_same_hash_twice_with_one_and_two_workers_and_on_dask(catalogue, tiny, tmp_path):
    from distributed import Client, LocalCluster

    first, summary = tiny
    assert summary["clouds"] == 24 and summary["grasping_clouds"] == 16  # 8 train, 8 test
    again, _ = generate(catalogue, TINY, tmp_path / "again")
    two, _ = generate(catalogue, TINY, tmp_path / "two", runner=Runner(workers=2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask, _ = generate(catalogue, TINY, tmp_path / "dask", runner=Runner(client=client))
    hashes = {_hash(p) for p in (first, again, two, dask)}
    assert len(hashes) == 1
    arrays, attrs = read(first)
    assert content_hash(arrays) == attrs["content_hash"]


def _start_tiny(out: Path) -> tuple[subprocess.Popen, Path, list[str], dict[str, str]]:
    """`grasp-bench generate --preset tiny --out-dir OUT` started in a subprocess: the process,
    its jobs folder, and the command and environment to run it again."""
    cmd = [sys.executable, "-m", "grasp_bench.cli", "generate", "--preset", "tiny",
           "--out-dir", str(out)]
    env = {**os.environ, "GRASP_BENCH_NO_PROGRESS": "1"}
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    return proc, output_path(out, TINY).with_name("grasp_bench-tiny-v0.6.0.work") / "jobs", cmd, env


def test_kill_minus_nine_then_resume_gives_the_same_bytes(tiny, tmp_path):
    proc, jobs, cmd, env = _start_tiny(tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline and (not jobs.exists() or len(list(jobs.glob("*.npz"))) < 6):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list(jobs.glob("*.npz")))
    assert 6 <= done < 32  # it was stopped part-way
    assert not output_path(tmp_path, TINY).exists()
    subprocess.run(cmd, env=env, cwd=ROOT, check=True, capture_output=True)
    assert _hash(output_path(tmp_path, TINY)) == _hash(tiny[0])


@pytest.mark.parametrize("stage", ["label", "verify"])  # tiny has no physics jobs: its
# physics sample is made of verified rows, whose outcomes are not run again
@pytest.mark.heavy
def test_kill_minus_nine_in_a_later_stage_then_resume_gives_the_same_bytes(tiny, tmp_path,
                                                                         stage):
    """Killed once the stage's first job file is written (every earlier stage done), then
    run again to the end."""
    proc, jobs, cmd, env = _start_tiny(tmp_path)
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None and not (
            jobs.exists() and any(jobs.glob(f"{stage}-*.npz"))):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert any(jobs.glob(f"{stage}-*.npz")) and not output_path(tmp_path, TINY).exists()
    subprocess.run(cmd, env=env, cwd=ROOT, check=True, capture_output=True)
    assert _hash(output_path(tmp_path, TINY)) == _hash(tiny[0])


@pytest.mark.heavy
def test_a_damaged_or_swapped_job_file_is_redone_to_the_same_bytes(catalogue, tiny, tmp_path,
                                                                   caplog):
    """A truncated capture, a label copied over another cloud's, a verification with a
    changed value and a job file from another config's work folder are each noticed, redone,
    and the dataset comes out the same."""
    import dataclasses

    out, _ = generate(catalogue, TINY, tmp_path / "a")
    jobs = out.with_name("grasp_bench-tiny-v0.6.0.work") / "jobs"
    captures = sorted(jobs.glob("capture-*.npz"))
    labels = sorted(jobs.glob("label-*.npz"))
    verified = sorted(jobs.glob("verify-*.npz"))
    captures[0].write_bytes(captures[0].read_bytes()[:300])
    shutil.copy(labels[0], labels[1])
    with np.load(verified[0]) as z:
        data = {k: z[k] for k in z.files}
    data["success"] = 1 - data["success"]
    np.savez(verified[0], **data)
    other = dataclasses.replace(TINY, master_seed=7, per_class=1)
    other_out, _ = generate(catalogue, dataclasses.replace(other, name="other"), tmp_path / "b")
    other_label = next(other_out.with_name("other-v0.6.0.work").joinpath("jobs").glob(
        "label-*.npz"))
    shutil.copy(other_label, jobs / other_label.name)
    with caplog.at_level("WARNING"):
        again, _ = generate(catalogue, TINY, tmp_path / "a")
    said = caplog.text
    assert "unreadable" in said and "not this one" in said and "checksum" in said, said
    assert said.count("doing the job again") >= 4, said
    assert _hash(again) == _hash(tiny[0])


def test_a_second_generation_into_the_same_output_is_refused_while_the_first_runs(tmp_path):
    first, lock, cmd, env = _start_tiny(tmp_path)  # the jobs folder: made under the lock
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not lock.exists():
            time.sleep(0.02)
        second = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
        assert second.returncode == 2, second.stderr
        assert second.stderr.strip().count("\n") == 0
        assert "another generation is writing" in second.stderr, second.stderr
    finally:
        first.kill()
        first.wait()


@pytest.mark.heavy
def test_generate_counts_the_clouds_whose_object_had_not_settled(catalogue, tmp_path):
    import dataclasses

    drop = tmp_path / "short-drop.toml"
    drop.write_text("[scene]\nsettle_time = 0.005\n")
    cfg = dataclasses.replace(TINY, per_class=1, grasping_per_class=0, label_scored="sample",
                              physics="none", verify_candidates=0, capture_preset=str(drop))
    _, summary = generate(catalogue, cfg, tmp_path / "short")
    assert summary["unsettled"] == summary["clouds"] > 0
    assert generate(catalogue, TINY, tmp_path / "usual")[1]["unsettled"] == 0


def test_bad_names_seeds_and_counts_are_refused_when_the_preset_is_loaded(tmp_path):
    for line, word in (('name = "../../escaped"', "plain file name"),
                       ('name = "/tmp/absolute"', "plain file name"),
                       ('name = ""', "plain file name"), ('version = "1/2"', "semantic"),
                       ("master_seed = -5", "master_seed"),
                       ("per_class = 1000000000000", "bound"),
                       ("robust_k = 100000", "bound")):
        preset = tmp_path / "bad.toml"
        preset.write_text(line + "\n")
        r = CliRunner().invoke(main, ["generate", "--preset", str(preset),
                                      "--out-dir", str(tmp_path / "out")])
        assert r.exit_code == 2 and r.output.count("\n") == 1 and word in r.output, (
            line, r.output)
        assert not (tmp_path / "out").exists() and not (tmp_path / "escaped").exists()


def test_verify_finds_exactly_the_changed_sample(catalogue, tiny, tmp_path):
    path = tiny[0]
    n = read(path)[0]["clouds"]["points"].shape[0]
    assert verify(catalogue, path, n)["mismatches"] == {}
    copy = tmp_path / "flipped.h5"
    shutil.copy(path, copy)
    with h5py.File(copy, "r+") as f:
        f["clouds/points"][5, 100, 2] += np.float32(0.001)
    # The recomputed content hash catches the change before any sample is regenerated ...
    with pytest.raises(SchemaError, match="do not match its content_hash"):
        verify(catalogue, copy, 3)
    # ... and a file whose hash was recomputed too is caught by regenerating its samples.
    with h5py.File(copy, "r+") as f:
        f.attrs["content_hash"] = content_hash(read(copy)[0])
    r = verify(catalogue, copy, n)
    assert list(r["mismatches"]) == [k for k in r["mismatches"] if "(row 5)" in k]
    assert len(r["mismatches"]) == 1 and r["mismatches"][next(iter(r["mismatches"]))] == ["points"]


def _finished_tiny(tiny, folder: Path) -> Path:
    """The shared `tiny` generation (dataset and work folder) copied into ``folder``: a
    finished generation there, as if `generate` had made it; returns the dataset's path."""
    path = tiny[0]
    work = path.with_name(path.name.replace(".h5", ".work"))
    shutil.copytree(work, folder / work.name)
    return Path(shutil.copy(path, folder / path.name))


def test_other_settings_on_the_same_output_are_refused(catalogue, tiny, tmp_path):
    import dataclasses

    from grasp_bench.errors import ConfigError

    _finished_tiny(tiny, tmp_path)
    with pytest.raises(ConfigError, match="per_class"):
        generate(catalogue, dataclasses.replace(TINY, per_class=2), tmp_path)


def test_a_work_folder_made_by_other_code_is_refused(catalogue, tiny, tmp_path):
    from grasp_bench.data.generate import CODE_MARKER, source_hash
    from grasp_bench.errors import ConfigError

    out = _finished_tiny(tiny, tmp_path)
    marker = out.with_name(out.name.replace(".h5", ".work")) / CODE_MARKER
    assert marker.read_text() == source_hash()
    assert _hash(generate(catalogue, TINY, tmp_path)[0]) == _hash(tiny[0])  # the same code resumes
    marker.write_text("0" * 64)
    with pytest.raises(ConfigError, match=r"jobs made by other grasp_bench code \(source 000000"):
        generate(catalogue, TINY, tmp_path)
    marker.unlink()
    with pytest.raises(ConfigError, match="none recorded"):
        generate(catalogue, TINY, tmp_path)


def test_schema_document_is_current():
    assert (ROOT / "docs" / "SCHEMA.md").read_text() == schema_markdown(), (
        "docs/SCHEMA.md is stale: run grasp-bench schema --out docs/SCHEMA.md")


def test_info_json_and_bad_presets(tiny):
    runner = CliRunner()
    r = runner.invoke(main, ["info", str(tiny[0]), "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["provenance"]["content_hash"] == _hash(tiny[0])
    assert data["clouds"] == 24 and data["per_class"]["ball"] == {"train": 2, "test": 1}
    r = runner.invoke(main, ["generate", "--preset", "huge", "--out-dir", "x"])
    assert r.exit_code == 2
    assert "valid presets are: kinect, novel, scans, small, thesis, tiny" in r.output
    r = runner.invoke(main, ["info", "/no/such.h5"])
    assert r.exit_code == 2 and "no such dataset file" in r.output


def test_real_captures_folder_becomes_a_dataset(catalogue, tmp_path):
    import open3d as o3d

    from grasp_bench.sensing.camera import depth_png_bytes
    from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config

    kinect = load_capture_config("kinect")
    folder = tmp_path / "lab"
    folder.mkdir()
    a = capture(catalogue, "can_02", kinect, capture_seed(5, "can_02", 0))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(a.raw.astype(np.float64)))
    assert o3d.io.write_point_cloud(str(folder / "can.pcd"), pcd)
    b = capture(catalogue, "ball_01", kinect, capture_seed(5, "ball_01", 0))
    (folder / "ball.png").write_bytes(depth_png_bytes(b.depth))
    cam = kinect.camera
    (folder / "k.json").write_text(json.dumps({"fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
                                               "cy": cam.cy, "width": cam.width,
                                               "height": cam.height, "depth_scale": 0.001}))
    (folder / "manifest.toml").write_text(
        'name = "lab-real"\n\n[[capture]]\nfile = "can.pcd"\nlabel = "vertical_cylinder"\n\n'
        '[[capture]]\nfile = "ball.png"\nlabel = "ball"\nintrinsics = "k.json"\n'
        'split = "train"\n')
    r = CliRunner().invoke(main, ["generate", "--real", str(folder), "--out-dir", str(tmp_path),
                                  "--json"])
    assert r.exit_code == 0, r.output
    arrays, attrs = read(tmp_path / "lab-real-v0.1.0.h5")
    assert arrays["clouds"]["points"].shape == (2, 1024, 3)
    assert arrays["clouds"]["split"].astype(str).tolist() == ["test", "train"]
    assert attrs["collision_mesh"] == "cloud"
    assert len(arrays["grasps"]["fitness"]) == 240 and (arrays["grasps"]["physics"] == -1).all()
    (folder / "manifest.toml").write_text('[[capture]]\nfile = "can.pcd"\nlabel = "mug"\n')
    bad = CliRunner().invoke(main, ["generate", "--real", str(folder), "--out-dir", str(tmp_path)])
    assert bad.exit_code == 2 and "is not one of" in bad.output


def test_unwritable_output_is_a_one_line_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    r = CliRunner().invoke(main, ["generate", "--preset", "tiny", "--out-dir", str(blocker / "d")])
    assert r.exit_code == 2
    assert r.output.startswith("error: cannot write under") and r.output.count("\n") == 1


def test_physics_picks_each_clouds_best_label(tiny):
    """Ranks are a permutation per cloud; labels come first; a verified label that held
    outranks every unverified one and every verified one that dropped; every executed grasp
    is collision-free, and one that held in every execution is a label."""
    from grasp_bench.data.assemble import label_order

    path, _ = tiny
    arrays, _ = read(path)
    gr, cl = arrays["grasps"], arrays["clouds"]
    verified_best = 0
    for r in np.flatnonzero(cl["grasping"]):
        s, n = int(cl["grasp_offset"][r]), int(cl["grasp_count"][r])
        rank, rob = gr["rank"][s:s + n], gr["physics_robust"][s:s + n]
        kept, free = gr["kept"][s:s + n], gr["collision_free"][s:s + n]
        assert sorted(rank.tolist()) == list(range(n))
        tried = np.flatnonzero(rob >= 0)
        assert free[tried].all()
        assert kept[rob >= 1].all()
        if not kept.any():
            continue
        assert len(tried) >= 1
        best = int(np.argmin(rank))
        assert kept[best] and rank[kept].max() < rank[~kept].min(initial=n)
        if (rob[kept] > 0).any():
            assert rob[best] == rob[kept].max() and rob[best] > 0
            verified_best += 1
    assert verified_best >= 3
    order = label_order(np.array([0.9, 0.8, 0.7, 0.6, 0.5]), np.array([0.0, -1, 0.4, 1.0, -1]))
    assert order.tolist() == [3, 2, 1, 4, 0]
    kept = np.array([True, True, False, False, True])
    order = label_order(np.array([0.9, 0.8, 0.7, 0.6, 0.5]), np.array([0.0, -1, 0.4, 1.0, -1]),
                        kept)
    assert order.tolist() == [1, 4, 0, 3, 2]


def test_verification_takes_random_and_person_starts_in_turn():
    """The fitter head of the two queues first; kept random-start grasps and collision-free
    person's starts (kept or not); never a colliding one; at most n."""
    from grasp_bench.data.jobs import verify_candidates

    lab = {"fitness": np.array([0.9, 0.8, 0.3, 0.7, 0.2, 0.1, 0.6]),
           "kept": np.array([True, True, False, True, False, False, True]),
           "colliding": np.array([False, False, False, False, True, False, False]),
           "seeded": np.array([False, False, True, False, True, True, False])}
    assert verify_candidates(lab, 10).tolist() == [0, 2, 1, 5, 3, 6]
    assert verify_candidates(lab, 3).tolist() == [0, 2, 1]
    lab["seeded"][:] = False
    assert verify_candidates(lab, 10).tolist() == [0, 1, 3, 6]


def test_an_unreachable_dask_scheduler_is_named_in_one_line(tmp_path, monkeypatch):
    """A scheduler that is not there is said to be unreachable (not "cannot write"), one line,
    exit 2, and no output file."""
    from click.testing import CliRunner

    from grasp_bench.cli import main
    from grasp_bench.data import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1)
    r = CliRunner().invoke(main, ["generate", "--preset", "tiny", "--out-dir",
                                  str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"])
    assert r.exit_code == 2, r.output
    assert "cannot connect to the Dask scheduler 'tcp://127.0.0.1:9'" in r.stderr, r.stderr
    assert "cannot write" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not list((tmp_path / "out").glob("*.h5"))
