"""The job of a clutter generation: one scene, keyed by its identity (split, kind, index),
laid out, captured, labelled object by object and checked in physics, its result written to
the work folder (``NAME.work/jobs/scene-SPLIT-KIND-INDEX.npz``) as it finishes, so that a run
stopped and started again does only the scenes that are missing."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.data.jobs import catalogue_at, finished, job_file, save_job, verify_candidates
from grasp_bench.data.scene_recipe import SPLIT_SETS, SceneResolved, scene_resolved_from_json
from grasp_bench.seeds import seed_for

_RESOLVED: dict[str, SceneResolved] = {}

#: The per-grasp arrays of a scene job, concatenated over its objects.
GRASP_KEYS = ("grasp_instance", "index", "position", "quaternion", "width", "factors", "fitness",
              "colliding", "kept", "seeded", "physics", "robust")


def scene_id(split: str, kind: str, index: int) -> str:
    return f"{split}|{kind}|{index}"


def scene_file(work: Path, split: str, kind: str, index: int) -> Path:
    return job_file(work, "scene", f"{split}-{kind}", index)


def scene_seed(master_seed: int, split: str, kind: str, index: int, *more: str | int
               ) -> np.random.SeedSequence:
    """The seed of a scene (and of its parts, ``more``): keyed by identity, never by order."""
    return seed_for(master_seed, "scene", split, kind, index, *more)


def draw_objects(names: list[str], split: str, res: SceneResolved, rng: np.random.Generator
                 ) -> list[str]:
    """The objects a scene draws, without repeats: 1 + Poisson(train_objects_mean) (at most
    train_objects_max) for a train scene, scored_objects for a test or novel one."""
    cfg = res.cfg
    if split == "train":
        n = min(1 + int(rng.poisson(cfg.train_objects_mean)), cfg.train_objects_max)
    else:
        n = cfg.scored_objects
    n = min(n, len(names))
    return [names[int(i)] for i in rng.choice(len(names), n, replace=False)]


def split_names(cat: Any, split: str) -> list[str]:
    return sorted(e.name for e in cat.select([SPLIT_SETS[split]]))


def scene_job(args: tuple[str, str, str, str]) -> tuple[str, str, int, int, bool]:
    """Make one scene and store it; returns (split, kind, index, kept grasps, whether its
    capture was discarded)."""
    cat_dir, work_dir, config_json, ident = args
    split, kind, index_text = ident.split("|")
    index = int(index_text)
    out = scene_file(Path(work_dir), split, kind, index)
    if (done := finished(out)) is not None:
        return split, kind, index, int(done["kept"].sum()), bool(str(done["discarded"]))
    if config_json not in _RESOLVED:
        _RESOLVED[config_json] = scene_resolved_from_json(config_json)
    res = _RESOLVED[config_json]
    cat = catalogue_at(cat_dir)
    data = make_scene(cat, res, split, kind, index)
    save_job(out, data)
    return (split, kind, index, int(np.asarray(data["kept"]).sum()),
            bool(str(data["discarded"])))


def make_scene(cat: Any, res: SceneResolved, split: str, kind: str, index: int
               ) -> dict[str, Any]:
    """A scene's arrays: laid out, captured, labelled and checked in physics."""
    from grasp_bench.labelling.scene_labels import label_scene
    from grasp_bench.sensing.clutter import scene_meshes
    from grasp_bench.sensing.scene_capture import capture_scene

    cfg = res.cfg
    master = cfg.master_seed
    rng = np.random.default_rng(scene_seed(master, split, kind, index, "objects"))
    names = draw_objects(split_names(cat, split), split, res, rng)
    cap = capture_scene(cat, names, kind, res.capture, scene_seed(master, split, kind, index))
    scene, cloud = cap.scene, cap.cloud
    n_obj = len(scene.names)
    base: dict[str, Any] = {
        "names": np.asarray(scene.names, dtype="S64").reshape(-1),
        "poses": np.asarray(scene.poses, np.float64).reshape(-1, 4, 4),
        "removed": np.asarray(json.dumps([list(r) for r in scene.removed])),
        "camera_pose": cap.camera_pose, "n_raw": np.int32(cloud.counts.get("raw", 0)),
        "discarded": np.asarray(cloud.discarded or "")}
    if cloud.points is None or cloud.normals is None or cloud.instance is None or n_obj == 0:
        base["discarded"] = np.asarray(cloud.discarded or "no object stayed in the workspace")
        return {**base, **_no_grasps(), "target": np.int8(-1)}
    seen = np.bincount(cloud.instance[cloud.instance >= 0], minlength=n_obj)
    labs = label_scene(cloud.points, cloud.normals, cloud.instance, n_obj, res.label,
                       scene_seed(master, split, kind, index, "label"),
                       true_meshes=scene_meshes(cat, scene),
                       camera_position=cap.camera_pose[:3, 3],
                       min_points=cfg.min_object_points)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in GRASP_KEYS}
    verify = cfg.verify_candidates and (split != "train" or cfg.verify_train)
    model = _scene_model(cat, scene) if verify else None
    for i, lab in enumerate(labs.per_object):
        if lab is None:
            continue
        g = len(lab.fitness)
        physics = np.full(g, -1, np.int8)
        robust = np.full(g, -1.0, np.float32)
        if model is not None:
            _verify_object(model, res, lab, i, physics, robust,
                           (master, split, kind, index))
        for k, v in (("grasp_instance", np.full(g, i, np.int16)), ("index", lab.index),
                     ("position", lab.position), ("quaternion", lab.quaternion),
                     ("width", lab.width), ("factors", lab.factors), ("fitness", lab.fitness),
                     ("colliding", lab.colliding), ("kept", lab.kept), ("seeded", lab.seeded),
                     ("physics", physics), ("robust", robust)):
            cols[k].append(np.asarray(v))
    grasps = ({k: np.concatenate(v) for k, v in cols.items()} if cols["fitness"]
              else _no_grasps())
    # A target the camera can see: a class of an object with enough points.
    visible = [i for i in range(n_obj) if seen[i] >= cfg.min_object_points]
    classes = sorted({cat.entry(scene.names[i]).class_id for i in visible})
    trng = np.random.default_rng(scene_seed(master, split, kind, index, "target"))
    target = int(classes[int(trng.integers(len(classes)))]) if classes else -1
    return {**base, "points": cloud.points, "normals": cloud.normals,
            "instance": cloud.instance, **grasps, "target": np.int8(target)}


def _no_grasps() -> dict[str, np.ndarray]:
    return {"grasp_instance": np.zeros(0, np.int16), "index": np.zeros(0, np.int64),
            "position": np.zeros((0, 3)), "quaternion": np.zeros((0, 4)),
            "width": np.zeros(0), "factors": np.zeros((0, 5)), "fitness": np.zeros(0),
            "colliding": np.zeros(0, bool), "kept": np.zeros(0, bool),
            "seeded": np.zeros(0, bool), "physics": np.zeros(0, np.int8),
            "robust": np.zeros(0, np.float32)}


def _scene_model(cat: Any, scene: Any) -> Any:
    from grasp_bench.simulation.scene_trial import SceneModel

    return SceneModel(cat, scene.names, scene.poses)


def _verify_object(model: Any, res: SceneResolved, lab: Any, i: int, physics: np.ndarray,
                   robust: np.ndarray, ident: tuple[int, str, str, int]) -> None:
    """Object ``i``'s candidates executed robust_k times in the scene (only lifting it
    counts), until one holds every time; outcomes into ``physics`` and ``robust``."""
    from grasp_bench.simulation.robust import RobustConfig
    from grasp_bench.simulation.scene_trial import robust_scene_trial

    cfg = res.cfg
    rcfg = RobustConfig(k=cfg.robust_k, position_error=cfg.robust_position_error,
                        rotation_error=float(np.deg2rad(cfg.robust_rotation_error_deg)))
    rows = verify_candidates({"fitness": lab.fitness, "kept": lab.kept,
                              "colliding": lab.colliding, "seeded": lab.seeded},
                             cfg.verify_candidates)
    master, split, kind, index = ident
    for row in rows:
        rng = np.random.default_rng(scene_seed(master, split, kind, index, "physics", i,
                                               int(row)))
        fraction, trials = robust_scene_trial(
            model, lab.position[row], lab.quaternion[row], float(lab.width[row]), rng,
            robust=rcfg, target=i, gripper=res.label.gripper)
        physics[row], robust[row] = int(trials[0].success), fraction
        if fraction >= 1.0:
            break
