"""Assembly: the finished jobs of a generation, in identity order, into the arrays of the
dataset layout, and the provenance attributes of the file."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES, class_id
from grasp_bench.data.carried import catalogue_record
from grasp_bench.data.jobs import job_file, load_job
from grasp_bench.seeds import name_key

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


def assemble(catalogue: Catalogue, work: Path, by_class: dict[str, list[str]],
              chosen: dict[tuple[str, int], dict[str, Any]],
              phys: dict[tuple[str, int], list[int]],
              verified: dict[tuple[str, int], dict[int, tuple[int, float]]] | None = None
              ) -> dict[str, dict[str, np.ndarray]]:
    names = [n for c in CLASSES for n in by_class.get(c, [])]
    obj_id = {n: k for k, n in enumerate(names)}
    cols = empty_columns()
    add_objects(cols, catalogue, names)
    keys = sorted(chosen, key=lambda k: (class_id(chosen[k]["class"]), obj_id[k[0]], k[1]))
    cl, gr = cols["clouds"], cols["grasps"]
    for row, (n, i) in enumerate(keys):
        c = load_job(job_file(work, "capture", n, i))
        info = chosen[(n, i)]
        vals = {"points": c["points"], "normals": c["normals"],
                "class_id": class_id(info["class"]), "object_id": obj_id[n],
                "capture_index": i, "seed": seed_key(n, i), "object_pose": c["object_pose"],
                "camera_pose": c["camera_pose"], "n_raw_points": int(c["n_raw"]),
                "filled": bool(c["filled"]), "split": info["split"],
                "grasping": info["grasping"], "centre": c["centre"], "scale": c["scale"],
                "grasp_offset": len(gr["cloud_index"])}
        count = 0
        if info["grasping"]:
            lab = load_job(job_file(work, "label", n, i))
            physics = lab["physics"].copy()
            robust = np.full(len(physics), -1.0, dtype=np.float32)
            done = (verified or {}).get((n, i), {})
            for r, (success, fraction) in done.items():
                physics[r], robust[r] = success, fraction
            for r in phys.get((n, i), []):
                if r not in done:
                    trial = load_job(job_file(work, f"physics-{n}-{i:05d}", "grasp", r))
                    physics[r], robust[r] = trial["success"], trial["robust"]
            count = add_grasps(gr, row, lab, c["points"], physics, robust)
        vals["grasp_count"] = count
        for k, val in vals.items():
            cl[k].append(val)
    return to_arrays(cols)


Columns = dict[str, dict[str, list[Any]]]


def add_objects(cols: Columns, catalogue: Catalogue, names: list[str]) -> None:
    """The rows of ``names`` (in that order) in objects/, with their true meshes."""
    o = cols["objects"]
    v_off = f_off = 0
    for n in names:
        e = catalogue.entry(n)
        mesh = catalogue.mesh(n)
        v, f = np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32)
        for k, val in (("name", n), ("class_id", class_id(e.class_name)),
                       ("source", e.template or "imported"), ("set", e.set),
                       ("mesh_sha256", e.sha256), ("mass", e.mass), ("friction", e.friction),
                       ("vertex_offset", v_off), ("vertex_count", len(v)),
                       ("face_offset", f_off), ("face_count", len(f))):
            o[k].append(val)
        cols["mesh_vertices"]["position"].extend(v)
        cols["mesh_faces"]["vertices"].extend(f)
        v_off, f_off = v_off + len(v), f_off + len(f)


def empty_columns(groups: dict[str, tuple[Any, ...]] | None = None) -> Columns:
    """One empty list per field of every group of the layout (default the single-object
    dataset's)."""
    from grasp_bench.data.schema import GROUPS

    return {g: {f.name: [] for f in fs} for g, fs in (GROUPS if groups is None
                                                      else groups).items()}


def add_grasps(grasps: dict[str, list[Any]], row: int, lab: dict[str, np.ndarray],
               points: np.ndarray, physics: np.ndarray, robust: np.ndarray,
               prefix: str = "") -> int:
    """Append the grasps of one labelled cloud (a label job's arrays, keys ``prefix`` +
    index, position, quaternion, width, factors, fitness, colliding, kept) as rows of cloud
    ``row``, whose ``points`` they were annealed on, with their physics outcomes (nominal,
    and the robust fraction held; -1 not simulated); kept: above the fitness threshold, or
    held in every execution; returns how many."""
    n = len(lab[prefix + "fitness"])
    grasps["cloud_index"].extend([row] * n)
    grasps["approach_offset"].extend(approach_offsets(
        points, lab[prefix + "index"], lab[prefix + "position"], lab[prefix + "quaternion"]))
    for field, key in (("point_index", "index"), ("position", "position"),
                       ("quaternion", "quaternion"), ("width", "width"),
                       ("fitness", "fitness"), ("terms", "factors")):
        grasps[field].extend(lab[prefix + key])
    kept = labels_kept(lab[prefix + "kept"], robust, lab[prefix + "colliding"])
    grasps["kept"].extend(kept)
    grasps["collision_free"].extend(~lab[prefix + "colliding"])
    grasps["physics"].extend(physics)
    grasps["physics_robust"].extend(robust)
    rank = np.empty(n, np.int16)
    rank[label_order(np.asarray(lab[prefix + "fitness"]), np.asarray(robust), kept)] = (
        np.arange(n))
    grasps["rank"].extend(rank)
    return n


def labels_kept(kept: np.ndarray, robust: np.ndarray | float, colliding: np.ndarray
                ) -> np.ndarray:
    """Which grasps are labels: the labeller's (fitness at or above its threshold), and, since
    physics is the referee, every collision-free grasp that held in all executions of its
    verification (``robust`` 1), whatever its fitness (data/jobs.verify_candidates)."""
    out: np.ndarray = np.asarray(kept, bool) | (
        (np.asarray(robust) >= 1.0) & ~np.asarray(colliding, bool))
    return out


def label_order(fitness: np.ndarray, robust: np.ndarray, kept: np.ndarray | None = None
                ) -> np.ndarray:
    """A cloud's grasps best first: the labels (``kept``; all if None) before the rest, and
    within each, those verified in physics that held at least once, by robust success then
    fitness; then the unverified (robust -1), by fitness; then those verified that never
    held. Ties keep row order. The verification tries grasps in fitness order, so an
    unverified grasp is one that a better-ranked grasp made unnecessary; labels first, so
    that rank 0 is a per-point target wherever the cloud has one."""
    fitness, robust = np.asarray(fitness, np.float64), np.asarray(robust, np.float64)
    label = np.ones(len(fitness), bool) if kept is None else np.asarray(kept, bool)
    tier = np.where(robust > 0, 0, np.where(robust < 0, 1, 2))
    held = np.where(robust > 0, robust, 0.0)
    out: np.ndarray = np.lexsort((np.arange(len(fitness)), -fitness, -held, tier, ~label))
    return out


def approach_offsets(points: np.ndarray, index: np.ndarray, position: np.ndarray,
                     quaternion: np.ndarray) -> np.ndarray:
    """How far each grasp centre is drawn back from its point along its approach (the grasp
    frame's x axis): (point - position) . x, in float64 from the stored float32 values, so
    that a per-point model can place every label (annealing.table_lift draws the centre
    back along x and nothing else)."""
    from grasp_bench.transforms import quat_to_matrix

    if len(index) == 0:
        return np.zeros(0, np.float32)
    pts = np.asarray(points, np.float32).astype(np.float64)[np.asarray(index, np.int64)]
    pos = np.asarray(position, np.float32).astype(np.float64)
    x = quat_to_matrix(np.asarray(quaternion, np.float32).astype(np.float64))[:, :, 0]
    return np.einsum("ij,ij->i", pts - pos, x).astype(np.float32)


def to_arrays(cols: Columns, groups: dict[str, tuple[Any, ...]] | None = None
              ) -> dict[str, dict[str, np.ndarray]]:
    """The columns as the layout's arrays (dtype and shape of each field; ``groups`` the
    layout, default the single-object dataset's)."""
    from grasp_bench.data.schema import GROUPS

    return {g: {f.name: np.asarray(cols[g][f.name], dtype=f.dtype).reshape(-1, *f.shape)
                for f in fs} for g, fs in (GROUPS if groups is None else groups).items()}


def dataset_attrs(name: str, version: str, config_json: str, master_seed: int,
                  collision_mesh: str, catalogue: Catalogue | None = None) -> dict[str, Any]:
    """The root attributes of a dataset file: what it is, what made it, from which settings,
    and from which catalogue (``catalogue_record``; none for real captures)."""
    from grasp_bench import __version__
    from grasp_bench.config import config_hash
    from grasp_bench.data.schema import SCHEMA_VERSION

    return {"format": "grasp_bench-dataset", "schema_version": SCHEMA_VERSION,
            "dataset_name": name, "dataset_version": version,
            "grasp_bench_version": __version__, "git_revision": git_revision(),
            "config_json": config_json, "config_hash": config_hash(json.loads(config_json)),
            "master_seed": master_seed, "classes_json": json.dumps(list(CLASSES)),
            "collision_mesh": collision_mesh, **catalogue_record(catalogue)}


def seed_key(name: str, index: int) -> int:
    """The identity of a capture's seed as one integer (name key xor index)."""
    return name_key(name) ^ int(index)


def git_revision() -> str:
    """HEAD of the checkout grasp_bench runs from, with "+dirty" when the code that makes
    data (the package, splits, the catalogue) has uncommitted changes; "unknown" outside git."""
    here = Path(__file__).resolve().parents[1]  # the grasp_bench package

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=here,
                              timeout=5, check=False).stdout.strip()

    try:
        rev = git("rev-parse", "HEAD")
        if not rev:
            return "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", "../grasp_bench",
                    "../splits", "../object_meshes")
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
