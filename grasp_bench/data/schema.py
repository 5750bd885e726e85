"""The dataset file layout (DESIGN §5), declared once: the writer, the reader, the validator
and ``docs/SCHEMA.md`` all come from ``GROUPS`` and ``ROOT_ATTRS``.

Each field is one HDF5 dataset ``group/name`` whose first axis is the group's row count
(``objects``: one row per object, ``clouds``: per capture, ``grasps``: per grasp, and the
meshes' vertices and faces, all objects' stacked) and whose other axes are fixed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_bench.errors import SchemaError

FORMAT = "grasp_bench-dataset"
SCHEMA_VERSION = "1.3.0"


@dataclass(frozen=True)
class Field:
    """One HDF5 dataset ``group/name`` of a layout: its dtype, its shape after the row axis,
    what it holds, and the optional set it belongs to ("" where it is required)."""

    name: str
    dtype: str
    shape: tuple[int, ...]
    doc: str
    optional: str = ""


def _f(name: str, dtype: str, shape: tuple[int, ...], doc: str, optional: str = "") -> Field:
    return Field(name, dtype, shape, doc, optional)


GROUPS: dict[str, tuple[Field, ...]] = {
    "objects": (
        _f("name", "S64", (), "object name (ASCII)"),
        _f("class_id", "int8", (), "class id, 0..7 in the order of the class list"),
        _f("source", "S64", (), "catalogue template, or 'imported'"),
        _f("set", "S16", (), "catalogue, novel or imported"),
        _f("mesh_sha256", "S64", (), "sha256 of the mesh file in the catalogue"),
        _f("mass", "float32", (), "kg"),
        _f("friction", "float32", (), "lateral friction coefficient"),
        _f("vertex_offset", "int64", (), "first row of its vertices in mesh_vertices/"),
        _f("vertex_count", "int64", (), "number of its vertices"),
        _f("face_offset", "int64", (), "first row of its faces in mesh_faces/"),
        _f("face_count", "int64", (), "number of its faces"),
    ),
    "mesh_vertices": (
        _f("position", "float32", (3,), "true mesh vertices of every object, object frame, "
                                        "metres; an object's rows: objects/vertex_offset, "
                                        "vertex_count"),
    ),
    "mesh_faces": (
        _f("vertices", "int32", (3,), "triangles, indices into the object's own vertices; an "
                                      "object's rows: objects/face_offset, face_count"),
    ),
    "clouds": (
        _f("points", "float32", (1024, 3), "processed cloud, world frame, metres"),
        _f("normals", "float32", (1024, 3), "unit normals, turned towards the camera"),
        _f("class_id", "int8", (), "class id"),
        _f("object_id", "int32", (), "row in objects/"),
        _f("capture_index", "int32", (), "capture number of this object (its identity)"),
        _f("seed", "uint64", (), "the capture's seed key: seeds.seed_for(master, name, index)"),
        _f("object_pose", "float64", (4, 4), "object frame in the world, as it lay"),
        _f("camera_pose", "float64", (4, 4), "camera optical frame in the world"),
        _f("n_raw_points", "int32", (), "valid depth pixels before preprocessing"),
        _f("filled", "bool", (), "topped up to 1024 by the Poisson fill"),
        _f("split", "S8", (), "train, test or novel"),
        _f("grasping", "bool", (), "in the grasping set (has annealed grasps)"),
        _f("centre", "float32", (3,), "normalisation centre (x, y mean; z 0)"),
        _f("scale", "float32", (), "normalisation scale: normalised = (p - centre) / scale"),
        _f("grasp_offset", "int64", (), "first row of this cloud's grasps in grasps/"),
        _f("grasp_count", "int32", (), "number of its grasps (all annealed, before the "
                                       "threshold)"),
    ),
    "grasps": (
        _f("cloud_index", "int32", (), "row in clouds/"),
        _f("point_index", "int16", (), "the cloud point the grasp was annealed on (0..1023)"),
        _f("position", "float32", (3,), "grasp frame origin (gap centre), world frame: the "
           "point, or drawn back along the approach with the fingertips on the table"),
        _f("approach_offset", "float32", (), "how far (m) position is drawn back from the "
           "point along the approach: position = point - approach_offset * x axis of "
           "quaternion; 0 for most grasps, the lift of a fingertip-on-table grasp"),
        _f("quaternion", "float32", (4,), "grasp rotation (w, x, y, z), w >= 0"),
        _f("width", "float32", (), "opening, metres"),
        _f("fitness", "float32", (), "weighted fitness in [0, 1]; 0 when colliding"),
        _f("terms", "float32", (5,), "the five factors: centre, between, contact, normals, "
                                     "width"),
        _f("collision_free", "bool", (), "no collision with the labeller's mesh and table"),
        _f("kept", "bool", (), "a label: fitness at or above the threshold, or held in "
           "every execution of its physics verification"),
        _f("physics", "int8", (), "-1 not simulated, 0 failed, 1 held in the grasp trial at "
           "its pose (docs/PHYSICS_TRIAL.md)"),
        _f("rank", "int16", (), "the grasp's place in its cloud's order, 0 its best label: "
           "kept grasps before the rest, and within each, those verified in physics that "
           "held, by robust success then fitness; then the unverified, by fitness; then the "
           "verified that dropped (data/assemble.py label_order)"),
        _f("physics_robust", "float32", (), "-1 not simulated, else the fraction of robust_k "
           "executions that held: at its pose and under seeded execution errors (the "
           "generate config's robust_* settings)"),
    ),
}

SCENES_FORMAT = "grasp_bench-scenes"
#: The scenes layout's own version.
SCENES_SCHEMA_VERSION = "1.0.0"
#: Points a scene cloud holds (docs/stages/clutter.md#point-count).
SCENE_POINTS = 2048

#: A clutter dataset (docs/stages/clutter.md): the objects and meshes as above; a row per
#: scene with its cloud, each point's instance and class; a row per object lying in a scene;
#: a row per grasp, with the object it was annealed on.
SCENE_GROUPS: dict[str, tuple[Field, ...]] = {
    "objects": GROUPS["objects"],
    "mesh_vertices": GROUPS["mesh_vertices"],
    "mesh_faces": GROUPS["mesh_faces"],
    "scenes": (
        _f("kind", "S8", (), "pile or packed"),
        _f("split", "S8", (), "train, test or novel"),
        _f("scene_index", "int32", (), "the scene's number in its split and kind (its "
                                       "identity with them)"),
        _f("seed", "uint64", (), "the scene's seed key: seeds.seed_for(master, 'scene', "
                                 "split, kind, index)"),
        _f("points", "float32", (SCENE_POINTS, 3), "processed cloud, world frame, metres"),
        _f("normals", "float32", (SCENE_POINTS, 3), "unit normals, turned towards the camera"),
        _f("instance", "int16", (SCENE_POINTS,), "the object each point lies on: its place "
           "among the scene's objects (scene_objects/ rows object_offset + instance); -1 a "
           "table point the chain kept"),
        _f("point_class", "int8", (SCENE_POINTS,), "class id of each point's object; -1 table"),
        _f("camera_pose", "float64", (4, 4), "camera optical frame in the world"),
        _f("n_raw_points", "int32", (), "valid depth pixels before preprocessing"),
        _f("object_offset", "int64", (), "first row of the scene's objects in scene_objects/"),
        _f("object_count", "int16", (), "objects lying in the scene"),
        _f("removed", "S512", (), "JSON [[name, why], ...] of the objects drawn for the "
           "scene and not in it: 'outside' (left the workspace) or 'no room' (packed)"),
        _f("target_class", "int8", (), "a class present in the scene, named for the target "
           "task (-1: none)"),
        _f("grasp_offset", "int64", (), "first row of the scene's grasps in grasps/"),
        _f("grasp_count", "int32", (), "number of its grasps (all annealed)"),
    ),
    "scene_objects": (
        _f("scene_index", "int32", (), "row in scenes/"),
        _f("object_id", "int32", (), "row in objects/"),
        _f("class_id", "int8", (), "class id"),
        _f("pose", "float64", (4, 4), "object frame in the world, settled"),
        _f("n_points", "int32", (), "points of the scene cloud on this object"),
    ),
    "grasps": (
        _f("scene_index", "int32", (), "row in scenes/"),
        _f("instance", "int16", (), "the object annealed on: its place among the scene's "
                                    "objects"),
        _f("point_index", "int16", (), "the scene cloud point the grasp was annealed on"),
        _f("position", "float32", (3,), "grasp frame origin (gap centre), world frame"),
        _f("approach_offset", "float32", (), "how far (m) position is drawn back from the "
           "point along the approach (as grasps/approach_offset of single-object files)"),
        _f("quaternion", "float32", (4,), "grasp rotation (w, x, y, z), w >= 0"),
        _f("width", "float32", (), "opening, metres"),
        _f("fitness", "float32", (), "weighted fitness in [0, 1] of its object's points; 0 "
                                     "when colliding"),
        _f("terms", "float32", (5,), "the five factors: centre, between, contact, normals, "
                                     "width"),
        _f("collision_free", "bool", (), "no collision with the table or any object"),
        _f("kept", "bool", (), "a label: fitness at or above the threshold, or held in every "
           "execution of its verification in the scene"),
        _f("physics", "int8", (), "-1 not simulated, 0 failed, 1 its object lifted and held "
           "in the scene trial at its pose (simulation/scene_trial.py)"),
        _f("physics_robust", "float32", (), "-1 not simulated, else the fraction of robust_k "
           "scene trials that held, at its pose and under seeded execution errors"),
        _f("rank", "int16", (), "the grasp's place in its object's order, 0 its best label "
                                "(data/assemble.py label_order)"),
    ),
}

ROOT_ATTRS: dict[str, str] = {
    "format": f"always '{FORMAT}'",
    "schema_version": "version of this layout (semantic)",
    "dataset_name": "dataset name, e.g. grasp_bench-tiny",
    "dataset_version": "dataset version (semantic)",
    "grasp_bench_version": "package version that wrote it",
    "git_revision": "git revision of the package (+dirty: uncommitted code changes), or 'unknown'",
    "config_json": "the full generate config as JSON (capture and labeller settings included)",
    "config_hash": "sha256 of the canonical config",
    "master_seed": "master seed of every per-sample seed",
    "classes_json": "the class list, JSON, in id order",
    "collision_mesh": "the labeller's collision mesh: 'true' or 'cloud'",
    "content_hash": "sha256 over every array (see h5io.content_hash)",
}


#: Root attributes that files made before them lack.
OPTIONAL_ROOT_ATTRS: dict[str, str] = {
    "catalogue": "the catalogue the dataset was made from: 'committed' (object_meshes/), a "
                 "folder's absolute path, or 'none' (real captures); score and verify use it "
                 "when no --catalogue is given and the file carries no catalogue/",
    "catalogue_manifest_sha256": "sha256 of that catalogue's manifest.json",
}

#: The optional root group of a dataset file that carries files beside its arrays.
FILES_GROUP = "catalogue"
FILES_DOC = (
    "Optional (files made before it and real captures have none): the catalogue files that "
    "score and verify need beyond the arrays, so that they need only the dataset file: "
    "`manifest.json` of the catalogue as it was (its sha256 is the root attribute "
    "`catalogue_manifest_sha256`) and `meshes/NAME.ply` and `collision/NAME.obj` of every "
    "object in `objects/`, each checked against the manifest's sha256 before use. One uint8 "
    "dataset `bytes` (gzip), the files one after another in name order, and an attribute "
    "`index`, JSON `[[name, offset, size], ...]`. The content hash covers the arrays only; "
    "a changed file here is refused by its sha256.")

#: The root attributes stored as integers; every other one is a string.
INT_ATTRS = frozenset({"master_seed"})

PREDICTIONS_FORMAT = "grasp_bench-predictions"
#: The predictions layout's own version (up to 1.3.0 it shared the dataset's): 1.4.0 made the
#: class and per-point fields optional.
PREDICTIONS_SCHEMA_VERSION = "1.4.0"

#: The optional sets of predictions fields, each given whole or not at all, and what the
#: scorer reports as not given (null in the score JSON) without it.
PREDICTION_OPTIONAL: dict[str, str] = {
    "classes": "a model that does not classify: classification, its per-class rates and the "
               "confusion matrix are not given",
    "per_point": "a model that outputs grasps only (as VGN, GIGA or Contact-GraspNet do): the "
                 "fitness and rotation metrics at the labelled points are not given",
}

#: predictions.h5: a model's answers for one split of one dataset version.
PREDICTION_GROUPS: dict[str, tuple[Field, ...]] = {
    "clouds": (
        _f("cloud_index", "int32", (), "row in the dataset's clouds/"),
        _f("class_scores", "float32", (8,), "a score per class (higher: more likely)",
           "classes"),
        _f("predicted_class", "int8", (), "the predicted class id", "classes"),
        _f("point_quaternion", "float32", (1024, 4), "per-point grasp rotation (w, x, y, z)",
           "per_point"),
        _f("point_width", "float32", (1024,), "per-point opening, metres", "per_point"),
        _f("point_fitness", "float32", (1024,), "per-point predicted fitness in [0, 1]",
           "per_point"),
    ),
    "grasps": (
        _f("cloud_index", "int32", (), "row in the dataset's clouds/"),
        _f("rank", "int16", (), "0 for the model's best grasp of that cloud, then 1, 2, ..."),
        _f("position", "float32", (3,), "grasp frame origin, world frame, metres"),
        _f("quaternion", "float32", (4,), "grasp rotation (w, x, y, z), world frame"),
        _f("width", "float32", (), "opening, metres"),
        _f("score", "float32", (), "the model's score of the grasp"),
    ),
}

SCENE_PREDICTIONS_FORMAT = "grasp_bench-scene-predictions"
SCENE_PREDICTIONS_SCHEMA_VERSION = "1.0.0"
#: The tasks a clutter predictions file answers: grasp any object, or an object of the
#: scene's target class (scenes/target_class, given to the model).
SCENE_TASKS = ("any", "target")

#: scene-predictions.h5: a model's ranked grasps for every scene of one split of a clutter file.
SCENE_PREDICTION_GROUPS: dict[str, tuple[Field, ...]] = {
    "scenes": (
        _f("scene_index", "int32", (), "row in the dataset's scenes/"),
    ),
    "grasps": (
        _f("scene_index", "int32", (), "row in the dataset's scenes/"),
        _f("rank", "int16", (), "0 for the model's best grasp of that scene, then 1, 2, ..."),
        _f("position", "float32", (3,), "grasp frame origin, world frame, metres"),
        _f("quaternion", "float32", (4,), "grasp rotation (w, x, y, z), world frame"),
        _f("width", "float32", (), "opening, metres"),
        _f("score", "float32", (), "the model's score of the grasp"),
    ),
}

PREDICTION_ATTRS: dict[str, str] = {
    "format": f"always '{PREDICTIONS_FORMAT}'",
    "schema_version": "version of this layout",
    "dataset_name": "the dataset answered",
    "dataset_version": "its version",
    "dataset_content_hash": "its content hash: predictions are for exactly that file",
    "split": "the split answered (train, test or novel)",
    "model": "the model's name",
    "grasp_bench_version": "package version that wrote the file",
}

#: Root attributes a predictions file may carry.
OPTIONAL_PREDICTION_ATTRS: dict[str, str] = {
    "checkpoint_sha256": "sha256 of the checkpoint file the predictions were made from (a "
                         "learnt model's), so that a leaderboard row names it",
}


def checkpoint_sha256_ok(value: Any) -> bool:
    """Whether ``value`` is a sha256 as a predictions file or an entry records it."""
    return isinstance(value, str) and re.fullmatch(r"[0-9a-f]{64}", value) is not None


def check_optional(present: dict[str, set[str]], groups: dict[str, tuple[Field, ...]],
                   where: str = "") -> list[str]:
    """The optional sets of ``groups`` whose fields are all absent from ``present`` (group ->
    the field names there); SchemaError for a set given in part or a required field absent.
    ``where`` (a file's path and ": ") opens every message."""
    sets: dict[str, list[str]] = {}
    for g, fields in groups.items():
        for f in fields:
            here = f.name in present.get(g, set())
            if not f.optional and not here:
                raise SchemaError(f"{where}{g}/{f.name} is missing")
            if f.optional:
                sets.setdefault(f.optional, []).append(f"{g}/{f.name}" if here else "")
    absent = [name for name, seen in sets.items() if not any(seen)]
    for name, seen in sets.items():
        if any(seen) and not all(seen):
            every = [f"{g}/{f.name}" for g, fs in groups.items() for f in fs
                     if f.optional == name]
            missing = [n for n in every if n not in seen]
            raise SchemaError(f"{where}{', '.join(missing)} missing: the optional fields "
                              f"{', '.join(every)} come together (all of them or none)")
    return absent


def empty_arrays() -> dict[str, dict[str, np.ndarray]]:
    """Arrays of zero rows for every field."""
    return {g: {f.name: np.zeros((0, *f.shape), dtype=f.dtype) for f in fields}
            for g, fields in GROUPS.items()}


def check_arrays(arrays: dict[str, dict[str, np.ndarray]],
                 groups: dict[str, tuple[Field, ...]] | None = None) -> None:
    """Raise SchemaError unless ``arrays`` holds every field of ``groups`` (default: the
    dataset's; an optional set of fields whole or not at all) with its dtype and shape and
    the same row count within each group."""
    groups = GROUPS if groups is None else groups
    for g in groups:
        if g not in arrays:
            raise SchemaError(f"group {g}/ is missing")
    check_optional({g: set(arrays[g]) for g in groups}, groups)
    for g, fields in groups.items():
        rows = None
        for f in fields:
            a = arrays[g].get(f.name)
            if a is None:
                continue
            if a.dtype != np.dtype(f.dtype) or a.shape[1:] != f.shape:
                raise SchemaError(f"{g}/{f.name} is {a.dtype} {a.shape[1:]}, the schema says "
                                  f"{f.dtype} {f.shape}")
            if rows is not None and len(a) != rows:
                raise SchemaError(f"{g}/{f.name} has {len(a)} rows, the group {rows}")
            rows = len(a)
        extra = set(arrays[g]) - {f.name for f in fields}
        if extra:
            raise SchemaError(f"{g}/ has fields the schema does not know: {sorted(extra)}")


def check_attrs(attrs: dict[str, Any], predictions: bool = False, fmt: str | None = None
                ) -> None:
    """Raise SchemaError unless ``attrs`` are a dataset's (format ``fmt``, default the
    single-object one) or, with ``predictions``, a predictions file's root attributes (a
    clutter predictions file's with ``fmt`` SCENE_PREDICTIONS_FORMAT)."""
    spec, default = ((PREDICTION_ATTRS, PREDICTIONS_FORMAT) if predictions
                     else (ROOT_ATTRS, FORMAT))
    if fmt == SCENE_PREDICTIONS_FORMAT:
        spec = {**PREDICTION_ATTRS, "task": "the task answered: any or target"}
    fmt = fmt or default
    missing = [k for k in spec if k not in attrs]
    if missing:
        raise SchemaError(f"root attributes missing: {missing}")
    for k in spec:
        v, want = attrs[k], (int if k in INT_ATTRS else str)
        if isinstance(v, bool) or not isinstance(v, want):
            shape = f" of shape {np.shape(v)}" if np.ndim(v) else ""
            raise SchemaError(f"root attribute {k} is {type(v).__name__}{shape}, not a single "
                              f"{'integer' if want is int else 'string'}")
    if predictions and "checkpoint_sha256" in attrs \
            and not checkpoint_sha256_ok(attrs["checkpoint_sha256"]):
        raise SchemaError("root attribute checkpoint_sha256 is not 64 lowercase hex digits")
    if attrs["format"] != fmt:
        hint = {SCENES_FORMAT: "; a clutter dataset: read it with data/h5io.read_scenes",
                FORMAT: "; a single-object dataset"}.get(str(attrs["format"]), "")
        raise SchemaError(f"not a {fmt} file (format {attrs['format']!r}{hint})")


def _field_table(group: str, fields: tuple[Field, ...]) -> list[str]:
    lines = ["", f"## `{group}/`", "", "| field | dtype | shape | meaning |", "|---|---|---|---|"]
    for f in fields:
        shape = "(rows" + "".join(f", {s}" for s in f.shape) + ")"
        given = f" (optional: set `{f.optional}`)" if f.optional else ""
        lines.append(f"| `{f.name}` | {f.dtype} | {shape} | {f.doc}{given} |")
    return lines


def schema_markdown() -> str:
    """docs/SCHEMA.md: the layout, generated from this module."""
    lines = ["# Dataset file layout", "",
             f"Generated from `grasp_bench/data/schema.py` (schema version {SCHEMA_VERSION}); "
             "do not edit by hand: `grasp-bench schema --out docs/SCHEMA.md` rewrites it, and a "
             "test fails when it is stale.", "",
             "One HDF5 file per dataset version. Each field is a dataset `group/field` whose "
             "first axis is the group's rows. Arrays are stored uncompressed-equivalent: the "
             "content hash covers the values, not the chunking.", "",
             "## Root attributes", "", "| attribute | meaning |", "|---|---|"]
    lines += [f"| `{k}` | {v} |" for k, v in ROOT_ATTRS.items()]
    lines += [f"| `{k}` | {v} (optional) |" for k, v in OPTIONAL_ROOT_ATTRS.items()]
    for g, fields in GROUPS.items():
        lines += _field_table(g, fields)
    lines += ["", f"## `{FILES_GROUP}/`", "", FILES_DOC]
    lines += ["", "# Clutter datasets", "",
              f"Layout version {SCENES_SCHEMA_VERSION}, format `{SCENES_FORMAT}`: the same "
              "root attributes, `objects/`, `mesh_vertices/`, `mesh_faces/` and "
              f"`{FILES_GROUP}/` as above; a row per scene, per object lying in a scene and "
              "per grasp (docs/stages/clutter.md)."]
    for g, fields in SCENE_GROUPS.items():
        if g not in GROUPS or fields is not GROUPS[g]:
            lines += _field_table(g, fields)
    lines += ["", "## scene-predictions.h5", "",
              f"Layout version {SCENE_PREDICTIONS_SCHEMA_VERSION}, format "
              f"`{SCENE_PREDICTIONS_FORMAT}`: a model's ranked grasps for every scene of a "
              "split, written with `grasp_bench.api.ScenePredictionsBuilder`. Root attributes "
              "as predictions.h5's, and `task`: `any` (lift any object) or `target` (lift an "
              "object of the scene's `target_class`)."]
    for g, fields in SCENE_PREDICTION_GROUPS.items():
        lines += _field_table(g, fields)
    lines += ["", "# predictions.h5", "",
              f"Layout version {PREDICTIONS_SCHEMA_VERSION}. A model's answers for one split of "
              "one dataset version, checked against this layout and against the dataset (name, "
              "version, content hash, split) before scoring. Write it with "
              "`grasp_bench.api.PredictionsBuilder`, which fills the root attributes.", "",
              "## Root attributes", "", "| attribute | meaning |", "|---|---|"]
    lines += [f"| `{k}` | {v} |" for k, v in PREDICTION_ATTRS.items()]
    lines += [f"| `{k}` | {v} (optional) |" for k, v in OPTIONAL_PREDICTION_ATTRS.items()]
    lines += ["", "## Optional fields", "",
              "Each set is given whole (every field of it) or not at all; the scorer reports "
              "what a file leaves out as not given (null in the score JSON), never as a "
              "guess.", "", "| set | fields | without it |", "|---|---|---|"]
    for name, doc in PREDICTION_OPTIONAL.items():
        names = ", ".join(f"`{g}/{f.name}`" for g, fs in PREDICTION_GROUPS.items() for f in fs
                          if f.optional == name)
        lines.append(f"| `{name}` | {names} | {doc} |")
    for g, fields in PREDICTION_GROUPS.items():
        lines += _field_table(g, fields)
    return "\n".join(lines) + "\n"
