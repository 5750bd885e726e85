"""Datasets from real captures: a folder of depth images or clouds with a manifest, through
the same preprocessing and labeller as synthetic data."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES, class_id
from grasp_bench.config import canonical_json, require
from grasp_bench.data.assemble import add_grasps, dataset_attrs, empty_columns, to_arrays
from grasp_bench.data.generate import check_work, work_lock
from grasp_bench.data.jobs import finished, job_file, job_id, load_job, save_job, split_id
from grasp_bench.data.recipe import check_identity
from grasp_bench.data.runner import Runner
from grasp_bench.data.summary import summarise
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.seeds import name_key, seed_for

if TYPE_CHECKING:
    pass


#: The most captures a manifest may list.
MAX_CAPTURES = 100_000


@dataclass(frozen=True)
class RealCapture:
    """One entry of a real dataset's manifest: a PLY/PCD cloud or a 16-bit depth PNG."""

    file: str
    #: The class name (one of the 8).
    label: str
    #: Which physical object it shows (captures of one object share it); default: the file
    #: name without its suffix.
    object: str = ""
    #: World-from-camera pose JSON (for camera-frame clouds and depth images).
    pose: str = ""
    #: Intrinsics JSON (depth PNGs only).
    intrinsics: str = ""
    split: str = "test"


@dataclass(frozen=True)
class RealConfig:
    """``manifest.toml`` of a folder of real captures (paths relative to the folder)."""

    name: str = "grasp_bench-real"
    version: str = "0.1.0"
    master_seed: int = 2023
    capture_preset: str = "kinect"
    label_preset: str = "default"
    #: Label every capture with grasps (on a mesh carved from the cloud: there is no true
    #: mesh; physics is "not simulated", -1).
    label: bool = True
    capture: tuple[RealCapture, ...] = ()

    def __post_init__(self) -> None:
        check_identity(self.name, self.version, self.master_seed)
        require(1 <= len(self.capture) <= MAX_CAPTURES,
                f"the manifest must list 1 to {MAX_CAPTURES} [[capture]] entries, it lists "
                f"{len(self.capture)}")
        for c in self.capture:
            for f in (c.file, c.pose, c.intrinsics):
                p = PurePosixPath(f)
                require(not p.is_absolute() and ".." not in p.parts and "\\" not in f,
                        f"{f!r}: a manifest names files inside its folder, by relative paths "
                        "without '..'")
            require(bool(c.file), "a [[capture]] entry has no file")
            require(c.label in CLASSES, f"{c.file}: class {c.label!r} is not one of "
                                        f"{', '.join(CLASSES)}")
            require(c.split in ("train", "test"), f"{c.file}: split must be train or test")


def real_job(args: tuple[str, str, str, str]) -> tuple[str, int, bool]:
    """Read, preprocess and (optionally) label real capture number ``index``."""
    from grasp_bench.config import from_dict
    from grasp_bench.labelling.annealing import AnnealConfig, label_cloud
    from grasp_bench.sensing.capture import (
        CaptureConfig,
        process_real,
        read_cloud_file,
        read_depth_png,
        read_pose,
    )
    from grasp_bench.sensing.preprocess import normalise

    folder, work_dir, config_json, index_name = args
    _, index = split_id(index_name)
    data = json.loads(config_json)
    real = from_dict(RealConfig, data["real"])
    cap_cfg = from_dict(CaptureConfig, data["capture"])
    lab_cfg = dataclasses.replace(from_dict(AnnealConfig, data["label"]), collision_mesh="cloud")
    entry = real.capture[index]
    out = job_file(Path(work_dir), "real", "capture", index)
    if (done := finished(out)) is not None:
        return entry.file, index, bool(done["usable"])
    root = Path(folder)
    pose = read_pose(root / entry.pose) if entry.pose else None
    if entry.file.lower().endswith(".png"):
        if not entry.intrinsics:
            raise ConfigError(f"{entry.file}: a depth PNG needs intrinsics = 'FILE.json'")
        raw, _ = read_depth_png(root / entry.file, root / entry.intrinsics, cap_cfg.camera, pose)
    else:
        raw = read_cloud_file(root / entry.file, pose)
    seed = int(seed_for(real.master_seed, entry.file).generate_state(1)[0])
    processed = process_real(raw, cap_cfg, seed, pose)
    from grasp_bench.sensing.camera import camera_pose

    cam = pose if pose is not None else camera_pose(cap_cfg.camera)
    result: dict[str, Any] = {"usable": processed.points is not None, "n_raw": len(raw),
                              "reason": processed.discarded or "", "filled": processed.filled,
                              "object_pose": np.full((4, 4), np.nan), "camera_pose": cam}
    if processed.points is not None and processed.normals is not None:
        _, centre, scale = normalise(processed.points)
        result.update(points=processed.points, normals=processed.normals,
                      centre=centre.astype(np.float32), scale=np.float32(scale))
        if real.label:
            rng = np.random.default_rng(seed_for(real.master_seed, entry.file, "label"))
            lab = label_cloud(processed.points, processed.normals, lab_cfg, rng,
                              camera_position=cam[:3, 3])
            result.update({f"g_{k}": v for k, v in (
                ("index", lab.index), ("position", lab.position), ("quaternion", lab.quaternion),
                ("width", lab.width), ("factors", lab.factors), ("fitness", lab.fitness),
                ("colliding", lab.colliding), ("kept", lab.kept))})
    save_job(out, result)
    return entry.file, index, bool(result["usable"])


def load_manifest(folder: str | Path) -> RealConfig:
    """The ``manifest.toml`` of a folder of real captures, checked: every key and value
    (RealConfig), and every file it names present in the folder."""
    from grasp_bench.config import from_dict, load_toml

    folder = Path(folder)
    manifest = folder / "manifest.toml"
    if not manifest.is_file():
        raise ConfigError(f"{folder}: no manifest.toml (it lists each capture's file and class)")
    real = from_dict(RealConfig, load_toml(manifest), str(manifest))
    for c in real.capture:
        for f in (c.file, c.pose, c.intrinsics):
            if f and not (folder / f).is_file():
                raise ConfigError(f"{manifest}: {f} not found in {folder}")
    return real


def generate_real(folder: str | Path, out_dir: str | Path, *, runner: Runner | None = None
                  ) -> tuple[Path, dict[str, Any]]:
    """A dataset from a folder of real captures and its ``manifest.toml`` (see RealConfig),
    through the same preprocessing and labeller; resumable like ``generate``."""
    from grasp_bench.labelling.annealing import load_label_config
    from grasp_bench.sensing.capture import load_capture_config

    runner = runner or Runner()
    folder = Path(folder)
    real = load_manifest(folder)
    label = load_label_config(real.label_preset)
    config_json = canonical_json({"real": dataclasses.asdict(real),
                                  "capture": dataclasses.asdict(
                                      load_capture_config(real.capture_preset)),
                                  "label": dataclasses.asdict(label)})
    out = Path(out_dir) / f"{real.name}-v{real.version}.h5"
    work = out.with_name(out.name.replace(".h5", ".work"))
    try:
        with work_lock(work, out):
            return _build_real(folder, out, work, real, config_json, runner)
    except OSError as exc:
        raise GraspBenchError(f"cannot write under {out_dir}: {exc.strerror or exc}") from None


def _build_real(folder: Path, out: Path, work: Path, real: RealConfig, config_json: str,
                runner: Runner) -> tuple[Path, dict[str, Any]]:
    from grasp_bench.data.h5io import write

    t0 = time.perf_counter()
    try:
        check_work(work, config_json)
        jobs = [(str(folder), str(work), config_json, job_id("real", i))
                for i in range(len(real.capture))]
        results = runner.map(real_job, jobs, "real captures")
    finally:
        runner.close()
    objects = list(dict.fromkeys(c.object or Path(c.file).stem for c in real.capture))
    cols = empty_columns()
    for obj in objects:
        cls = next(c.label for c in real.capture if (c.object or Path(c.file).stem) == obj)
        for k, v in (("name", obj), ("class_id", class_id(cls)), ("source", "real capture"),
                     ("set", "real"), ("mesh_sha256", ""), ("mass", 0.0), ("friction", 0.0),
                     ("vertex_offset", 0), ("vertex_count", 0), ("face_offset", 0),
                     ("face_count", 0)):
            cols["objects"][k].append(v)
    cl, gr = cols["clouds"], cols["grasps"]
    discarded = []
    for i, c in enumerate(real.capture):
        r = load_job(job_file(work, "real", "capture", i))
        if not bool(r["usable"]):
            discarded.append(f"{c.file}: {r['reason']}")
            continue
        row = len(cl["points"])
        n = len(r["g_fitness"]) if "g_fitness" in r else 0
        fields: tuple[tuple[str, Any], ...] = (("points", r["points"]), ("normals", r["normals"]),
                     ("class_id", class_id(c.label)),
                     ("object_id", objects.index(c.object or Path(c.file).stem)),
                     ("capture_index", i), ("seed", name_key(c.file)),
                     ("object_pose", r["object_pose"]), ("camera_pose", r["camera_pose"]),
                     ("n_raw_points", int(r["n_raw"])), ("filled", bool(r["filled"])),
                     ("split", c.split), ("grasping", n > 0), ("centre", r["centre"]),
                     ("scale", r["scale"]), ("grasp_offset", len(gr["cloud_index"])),
                     ("grasp_count", n))
        for k, v in fields:
            cl[k].append(v)
        if n:
            # Physics -1, not simulated: there is no true object.
            add_grasps(gr, row, r, r["points"], np.full(n, -1, np.int8),
                       np.full(n, -1.0, np.float32), prefix="g_")
    arrays = to_arrays(cols)
    write(out, arrays, dataset_attrs(real.name, real.version, config_json, real.master_seed,
                                     "cloud"))
    summary = summarise(arrays, {(c.file, i): bool(res[2]) for i, (c, res) in
                                 enumerate(zip(real.capture, results, strict=True))},
                        time.perf_counter() - t0)
    summary.update(file=str(out), discarded=discarded)
    return out, summary
