"""``grasp-bench generate --preset clutter-NAME``: a clutter recipe and a seed in, one HDF5
file of scenes out (schema.SCENE_GROUPS), the same bytes with any number of workers or on
Dask, resumable after an interruption (one job a scene: data/scene_jobs.py).

A scene whose capture the chain discards (fewer points than it needs), or whose every object
left the workspace, is left out of the file and counted in the summary: every scene in the
file has a cloud, so a model answers and is scored on all of them.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.data.assemble import (
    add_objects,
    approach_offsets,
    dataset_attrs,
    empty_columns,
    label_order,
    labels_kept,
    to_arrays,
)
from grasp_bench.data.generate import check_work, locked
from grasp_bench.data.jobs import load_job
from grasp_bench.data.runner import Runner
from grasp_bench.data.scene_jobs import scene_file, scene_id, scene_job, split_names
from grasp_bench.data.scene_recipe import SceneGenerateConfig, resolve_scenes
from grasp_bench.data.schema import SCENE_GROUPS, SCENE_POINTS
from grasp_bench.errors import ConfigError
from grasp_bench.sensing.scene_capture import point_classes

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


def scenes_output_path(out_dir: str | Path, cfg: SceneGenerateConfig) -> Path:
    return Path(out_dir) / f"{cfg.name}-v{cfg.version}.h5"


def generate_scenes(catalogue: Catalogue, cfg: SceneGenerateConfig, out_dir: str | Path, *,
                    runner: Runner | None = None) -> tuple[Path, dict[str, Any]]:
    """Make the clutter dataset of ``cfg`` in ``out_dir``; return its path and a summary."""
    runner = runner or Runner()
    out = scenes_output_path(out_dir, cfg)
    result: tuple[Path, dict[str, Any]] = locked(
        out, runner, lambda: _generate(catalogue, cfg, out, runner))
    return result


def _generate(catalogue: Catalogue, cfg: SceneGenerateConfig, out: Path, runner: Runner
              ) -> tuple[Path, dict[str, Any]]:
    t0 = time.perf_counter()
    res = resolve_scenes(cfg)
    if res.capture.preprocess.n_points != SCENE_POINTS:
        raise ConfigError(f"scene-capture preset {cfg.capture_preset!r} makes "
                          f"{res.capture.preprocess.n_points}-point clouds; the clutter layout "
                          f"holds {SCENE_POINTS} (set preprocess.n_points)")
    config_json = res.as_json()
    work = out.with_name(out.name.replace(".h5", ".work"))
    check_work(work, config_json)
    splits = {s for s, _, _ in cfg.scenes()}
    names = _object_names(catalogue, splits)
    if not names:
        raise ConfigError(f"the catalogue {catalogue.root} has no objects for the splits "
                          f"{sorted(splits)}")
    idents = cfg.scenes()
    base = (str(catalogue.root), str(work), config_json)
    done = runner.map(scene_job, [(*base, scene_id(*k)) for k in idents], "scenes")
    idents = _replace_discarded(runner, base, idents, done)
    scenes_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    arrays, summary = assemble_scenes(catalogue, work, idents, names)
    from grasp_bench.data.carried import embedded_files
    from grasp_bench.data.h5io import write_scenes

    write_scenes(out, arrays, dataset_attrs(cfg.name, cfg.version, config_json,
                                            cfg.master_seed, res.label.collision_mesh,
                                            catalogue),
                 files=embedded_files(catalogue, names))
    summary["stage_s"] = {"scenes": round(scenes_s, 1),
                          "assemble": round(time.perf_counter() - t1, 1)}
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    summary["file"] = str(out)
    return out, summary


#: Rounds of replacement scenes for discarded ones (each round adds one scene a discard).
REPLACE_ROUNDS = 3
_ORDER = {"train": 0, "test": 1, "novel": 2, "pile": 0, "packed": 1}


def _replace_discarded(runner: Runner, base: tuple[str, str, str],
                       idents: list[tuple[str, str, int]], results: list[tuple[Any, ...]]
                       ) -> list[tuple[str, str, int]]:
    """Every scene identity the file is assembled from: for each scene the chain discarded,
    the next index of its split and layout, in up to REPLACE_ROUNDS rounds, so that a split
    holds the scenes its recipe asks for (keyed by identity, like every scene: the same
    replacements with any number of workers)."""
    done = list(idents)
    nxt: dict[tuple[str, str], int] = {}
    for split, kind, index in idents:
        nxt[(split, kind)] = max(nxt.get((split, kind), 0), index + 1)
    todo = [k for k, r in zip(idents, results, strict=True) if r[4]]
    for _ in range(REPLACE_ROUNDS):
        if not todo:
            break
        extra = []
        for split, kind, _index in todo:
            extra.append((split, kind, nxt[(split, kind)]))
            nxt[(split, kind)] += 1
        again = runner.map(scene_job, [(*base, scene_id(*k)) for k in extra],
                           "replacement scenes")
        done += extra
        todo = [k for k, r in zip(extra, again, strict=True) if r[4]]
    return sorted(done, key=lambda k: (_ORDER[k[0]], _ORDER[k[1]], k[2]))


def _object_names(catalogue: Catalogue, splits: set[str]) -> list[str]:
    """The objects a file's scenes may hold, by class then name (the objects/ rows)."""
    pool = sorted({n for s in splits for n in split_names(catalogue, s)})
    return sorted(pool, key=lambda n: (catalogue.entry(n).class_id, n))


def assemble_scenes(catalogue: Catalogue, work: Path, idents: list[tuple[str, str, int]],
                    names: list[str]) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, Any]]:
    """The finished scene jobs, in identity order, as the clutter layout's arrays, and a
    summary of what they hold."""
    cols = empty_columns(SCENE_GROUPS)
    add_objects(cols, catalogue, names)
    obj_id = {n: k for k, n in enumerate(names)}
    sc, so, gr = cols["scenes"], cols["scene_objects"], cols["grasps"]
    summary: dict[str, Any] = {"scenes": {}, "discarded": [], "objects_placed": 0,
                               "objects_removed": 0, "grasps": 0, "kept_grasps": 0,
                               "objects_verified": 0, "objects_best_held": 0}
    for split, kind, index in idents:
        job = load_job(scene_file(work, split, kind, index))
        summary["objects_removed"] += len(json.loads(str(job["removed"])))
        if str(job["discarded"]):
            summary["discarded"].append([split, kind, index, str(job["discarded"])])
            continue
        row = len(sc["kind"])
        key = f"{split}/{kind}"
        summary["scenes"][key] = summary["scenes"].get(key, 0) + 1
        obj_names = [n.decode() for n in job["names"]]
        class_ids = np.array([catalogue.entry(n).class_id for n in obj_names], np.int8)
        inst = job["instance"].astype(np.int64)
        counts = np.bincount(inst[inst >= 0], minlength=len(obj_names))
        for i, n in enumerate(obj_names):
            for k, v in (("scene_index", row), ("object_id", obj_id[n]),
                         ("class_id", class_ids[i]), ("pose", job["poses"][i]),
                         ("n_points", counts[i])):
                so[k].append(v)
        summary["objects_placed"] += len(obj_names)
        g_off = len(gr["scene_index"])
        n_g = _add_scene_grasps(gr, row, job, summary)
        seed = _seed_key(split, kind, index)
        for k, v in (("kind", kind), ("split", split), ("scene_index", index), ("seed", seed),
                     ("points", job["points"]), ("normals", job["normals"]),
                     ("instance", job["instance"]),
                     ("point_class", point_classes(job["instance"], class_ids)),
                     ("camera_pose", job["camera_pose"]), ("n_raw_points", int(job["n_raw"])),
                     ("object_offset", len(so["scene_index"]) - len(obj_names)),
                     ("object_count", len(obj_names)), ("removed", str(job["removed"])),
                     ("target_class", int(job["target"])), ("grasp_offset", g_off),
                     ("grasp_count", n_g)):
            sc[k].append(v)
    return to_arrays(cols, SCENE_GROUPS), summary


def _seed_key(split: str, kind: str, index: int) -> int:
    """The identity of a scene's seed as one integer (recorded; seeds.seed_for keys it)."""
    from grasp_bench.seeds import name_key

    return name_key(f"scene|{split}|{kind}") ^ int(index)


def _add_scene_grasps(gr: dict[str, list[Any]], row: int, job: dict[str, np.ndarray],
                      summary: dict[str, Any]) -> int:
    """Append one scene's grasps, object by object, each object's ranked best first."""
    obj = np.asarray(job["grasp_instance"])
    n = 0
    for i in np.unique(obj):
        rows = np.flatnonzero(obj == i)
        robust = job["robust"][rows]
        kept = labels_kept(job["kept"][rows], robust, job["colliding"][rows])
        order = label_order(job["fitness"][rows], robust, kept)
        rank = np.empty(len(rows), np.int64)
        rank[order] = np.arange(len(rows))
        offsets = approach_offsets(job["points"], job["index"][rows], job["position"][rows],
                                   job["quaternion"][rows])
        if (robust >= 0).any():
            summary["objects_verified"] += 1
            summary["objects_best_held"] += int(robust.max() >= 1.0)
        for r, k in zip(rows, range(len(rows)), strict=True):
            for field, v in (("scene_index", row), ("instance", i),
                             ("point_index", job["index"][r]),
                             ("position", job["position"][r]),
                             ("approach_offset", offsets[k]),
                             ("quaternion", job["quaternion"][r]),
                             ("width", job["width"][r]), ("fitness", job["fitness"][r]),
                             ("terms", job["factors"][r]),
                             ("collision_free", not bool(job["colliding"][r])),
                             ("kept", bool(kept[k])), ("physics", job["physics"][r]),
                             ("physics_robust", robust[k]), ("rank", rank[k])):
                gr[field].append(v)
        n += len(rows)
        summary["grasps"] += len(rows)
        summary["kept_grasps"] += int(kept.sum())
    return n


def scene_info(path: str | Path) -> dict[str, Any]:
    """Provenance and counts of a clutter dataset file, by split and layout."""
    from grasp_bench.data.h5io import config_of, read_scenes

    arrays, attrs = read_scenes(path, verify=True)
    prov = {k: attrs[k] for k in ("dataset_name", "dataset_version", "schema_version",
                                  "grasp_bench_version", "git_revision", "master_seed",
                                  "config_hash", "content_hash", "collision_mesh")}
    sc, gr = arrays["scenes"], arrays["grasps"]
    splits: dict[str, dict[str, int]] = {}
    for row in range(len(sc["kind"])):
        key = f"{sc['split'][row].decode()}/{sc['kind'][row].decode()}"
        s = splits.setdefault(key, {"scenes": 0, "objects": 0, "grasps": 0, "kept": 0})
        s["scenes"] += 1
        s["objects"] += int(sc["object_count"][row])
        rows = gr["scene_index"] == row
        s["grasps"] += int(rows.sum())
        s["kept"] += int(gr["kept"][rows].sum())
    return {"file": str(path), "provenance": prov, "generate": config_of(attrs)["generate"],
            "splits": splits}


def verify_scenes(catalogue: Catalogue, path: str | Path, samples: int, seed: int = 0
                  ) -> dict[str, Any]:
    """Regenerate ``samples`` random scenes of a clutter file from its recorded recipe (the
    whole job: layout, capture, labels, physics) and compare them field by field; returns
    the mismatches by scene."""
    from grasp_bench.data.h5io import read_scenes
    from grasp_bench.data.scene_jobs import make_scene
    from grasp_bench.data.scene_recipe import scene_resolved_from_json
    from grasp_bench.logs import progress
    from grasp_bench.simulation.physics import reset_kept_worlds

    arrays, attrs = read_scenes(path, verify=True)
    sc, so, gr = arrays["scenes"], arrays["scene_objects"], arrays["grasps"]
    res = scene_resolved_from_json(attrs["config_json"])
    rng = np.random.default_rng(seed)
    rows = np.sort(rng.choice(len(sc["kind"]), min(samples, len(sc["kind"])), replace=False))
    mismatches: dict[str, list[str]] = {}
    for r in progress(rows, desc="verify"):
        split, kind, index = sc["split"][r].decode(), sc["kind"][r].decode(), int(
            sc["scene_index"][r])
        reset_kept_worlds()  # as the runner starts every job
        job = make_scene(catalogue, res, split, kind, index)
        bad = [f for f, k in (("points", "points"), ("normals", "normals"),
                              ("instance", "instance"), ("camera_pose", "camera_pose"))
               if np.asarray(job[k], sc[f].dtype).tobytes() != sc[f][r].tobytes()]
        o0, no = int(sc["object_offset"][r]), int(sc["object_count"][r])
        if np.asarray(job["poses"], np.float64).tobytes() != so["pose"][o0:o0 + no].tobytes():
            bad.append("poses")
        g0, ng = int(sc["grasp_offset"][r]), int(sc["grasp_count"][r])
        if len(job["fitness"]) != ng:
            bad.append("grasp count")
        else:
            order = np.argsort(job["grasp_instance"], kind="stable")
            for f, k in (("position", "position"), ("quaternion", "quaternion"),
                         ("width", "width"), ("fitness", "fitness"),
                         ("physics_robust", "robust")):
                want = gr[f][g0:g0 + ng]
                if np.asarray(job[k], want.dtype)[order].tobytes() != want.tobytes():
                    bad.append(f"grasps/{f}")
        if bad:
            mismatches[f"{split}/{kind}/{index}"] = bad
    return {"samples": len(rows), "mismatches": mismatches}
