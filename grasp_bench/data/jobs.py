"""The jobs of a generation, keyed by identity: a capture job per (object, capture index),
a label job and a verify job per cloud of the grasping set and a physics job per checked
grasp. Each writes
its result into the work folder (``NAME.work/jobs/``) as it finishes, so that a run stopped
and started again does only what is missing."""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.data.recipe import GenerateConfig, Resolved
from grasp_bench.errors import JobFileError
from grasp_bench.files import write_atomic
from grasp_bench.logs import get_logger
from grasp_bench.seeds import seed_for

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.simulation.robust import RobustTrial

log = get_logger(__name__)


def job_file(work: Path, kind: str, name: str, index: int) -> Path:
    return work / "jobs" / f"{kind}-{name}-{index:05d}.npz"


def save_job(path: Path, data: dict[str, Any]) -> None:
    """Write a job's result with its identity (its file name and the work folder's config)
    and a checksum of its arrays, so that ``load_job`` can tell a damaged or misplaced file."""
    buf = io.BytesIO()
    arrays: dict[str, Any] = {k: np.asarray(v) for k, v in data.items()}
    np.savez(buf, **arrays, __identity__=np.asarray(_identity(path)),
             __sha256__=np.asarray(_payload_sha256(arrays)))
    write_atomic(path, buf.getvalue())


def load_job(path: Path) -> dict[str, np.ndarray]:
    """A job's result, or a JobFileError when the file is missing, unreadable (truncated),
    another job's (copied over this one, or from another config's work folder) or changed."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise JobFileError(f"{path}: job file missing; {_REDO}") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise JobFileError(f"{path}: job file unreadable ({type(exc).__name__}); "
                           f"{_REDO}") from None
    ident, sha = data.pop("__identity__", None), data.pop("__sha256__", None)
    if ident is None or sha is None:
        raise JobFileError(f"{path}: job file without identity or checksum; {_REDO}")
    if str(ident) != _identity(path):
        raise JobFileError(f"{path}: holds job {str(ident)!r}, not this one; {_REDO}")
    if str(sha) != _payload_sha256(data):
        raise JobFileError(f"{path}: job file fails its checksum; {_REDO}")
    return data


def finished(path: Path) -> dict[str, np.ndarray] | None:
    """A job's stored result when it is there and sound; a damaged or misplaced file is
    removed (with a warning) so that the job is done again."""
    if not path.exists():
        return None
    if not path.is_file():  # a pipe or a device where a job file belongs: never read it
        log.warning("%s: not a regular file; doing the job again", path)
        path.unlink(missing_ok=True)
        return None
    try:
        return load_job(path)
    except JobFileError as exc:
        log.warning("%s", str(exc).replace(_REDO, "doing the job again"))
        path.unlink(missing_ok=True)
        return None


_REDO = "run the same generate command again to redo the job"
_CONFIG_TAGS: dict[tuple[str, int], str] = {}


def _identity(path: Path) -> str:
    """A job file's identity: its name and the sha256 of its work folder's config.json."""
    cfg = path.parent.parent / "config.json"
    try:
        key = (str(cfg), cfg.stat().st_mtime_ns)
    except OSError:
        return f"{path.stem}@"
    if key not in _CONFIG_TAGS:
        _CONFIG_TAGS[key] = hashlib.sha256(cfg.read_bytes()).hexdigest()[:16]
    return f"{path.stem}@{_CONFIG_TAGS[key]}"


def _payload_sha256(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def job_args(args: tuple[str, str, str, str], kind: str
         ) -> tuple[str, Path, Resolved, str, int, Path]:
    """A job's (catalogue, work folder, config, object, capture index, result file)."""
    cat_dir, work_dir, config_json, index_name = args
    name, index = split_id(index_name)
    work = Path(work_dir)
    return cat_dir, work, resolved_from_json(config_json), name, index, job_file(
        work, kind, name, index)


def capture_job(args: tuple[str, str, str, str]) -> tuple[str, int, bool, bool]:
    """Capture (object, index) and store the processed cloud; returns (name, index, usable,
    settled: whether the object came to rest in the drop before the capture)."""
    from grasp_bench.sensing.capture import capture, capture_seed
    from grasp_bench.sensing.preprocess import normalise

    cat_dir, _, res, name, index, out = job_args(args, "capture")
    if (done := finished(out)) is not None:
        return name, index, bool(done["usable"]), bool(done["settled"])
    cat = catalogue_at(cat_dir)
    cap = capture(cat, name, res.capture, capture_seed(res.cfg.master_seed, name, index))
    p = cap.processed
    data: dict[str, Any] = {"usable": p.points is not None, "n_raw": cap.raw.shape[0],
                            "reason": p.discarded or "", "filled": p.filled,
                            "object_pose": cap.placement.pose, "camera_pose": cap.camera_pose,
                            "settled": bool(cap.placement.settled)}
    if p.points is not None and p.normals is not None:
        _, centre, scale = normalise(p.points)
        data.update(points=p.points, normals=p.normals, centre=centre.astype(np.float32),
                    scale=np.float32(scale))
    save_job(out, data)
    return name, index, bool(data["usable"]), bool(data["settled"])


def label_job(args: tuple[str, str, str, str]) -> tuple[str, int, int]:
    """Anneal grasps on a stored cloud; returns (name, index, kept grasps)."""
    from grasp_bench.labelling.annealing import label_cloud
    from grasp_bench.sensing.scene import posed_mesh

    cat_dir, work, res, name, index, out = job_args(args, "label")
    if (done := finished(out)) is not None:
        return name, index, int(done["kept"].sum())
    cat = catalogue_at(cat_dir)
    c = load_job(job_file(work, "capture", name, index))
    rng = np.random.default_rng(seed_for(res.cfg.master_seed, name, index, "label"))
    lab = label_cloud(c["points"], c["normals"], res.label, rng,
                      true_mesh=posed_mesh(cat, name, c["object_pose"]),
                      camera_position=c["camera_pose"][:3, 3])
    save_job(out, {"index": lab.index, "position": lab.position, "quaternion": lab.quaternion,
                "width": lab.width, "factors": lab.factors, "fitness": lab.fitness,
                "colliding": lab.colliding, "kept": lab.kept, "seeded": lab.seeded,
                "physics": np.full(len(lab.fitness), -1, dtype=np.int8)})
    return name, index, int(lab.kept.sum())


def execute_row(cat: Catalogue, res: Resolved, name: str, index: int,
                capture: dict[str, np.ndarray], lab: dict[str, np.ndarray], row: int
                ) -> RobustTrial:
    """Grasp ``row`` of a labelled cloud executed robust_k times under the config's execution
    error (simulation/robust.py), seeded by the grasp's identity (master seed, object, capture,
    row): the physics sample and the verification run the same executions of a row."""
    from grasp_bench.simulation.robust import RobustConfig, robust_trial

    g = res.cfg
    robust = RobustConfig(k=g.robust_k, position_error=g.robust_position_error,
                          rotation_error=float(np.deg2rad(g.robust_rotation_error_deg)))
    rng = np.random.default_rng(seed_for(g.master_seed, name, index, "physics", row))
    return robust_trial(cat, name, capture["object_pose"], lab["position"][row],
                        lab["quaternion"][row], float(lab["width"][row]), rng, robust=robust,
                        gripper=res.label.gripper)


def physics_job(args: tuple[str, str, str, str]) -> tuple[str, int, int]:
    """Execute one kept grasp (row ``r`` of a labelled cloud) in physics, robust_k times (at
    its pose, then under seeded execution errors); returns (name, index, nominal success).
    One job a grasp, so that the trials spread evenly over the workers."""
    cat_dir, work_dir, config_json, index_name = args[0], args[1], args[2], args[3]
    name, index, (row,) = split_id(index_name, with_rows=True)
    res = resolved_from_json(config_json)
    out = job_file(Path(work_dir), f"physics-{name}-{index:05d}", "grasp", row)
    if (done := finished(out)) is not None:
        return name, index, int(done["success"])
    c = load_job(job_file(Path(work_dir), "capture", name, index))
    lab = load_job(job_file(Path(work_dir), "label", name, index))
    r = execute_row(catalogue_at(cat_dir), res, name, index, c, lab, row)
    nominal = r.trials[0]
    save_job(out, {"success": np.int8(nominal.success), "lift": np.float32(nominal.lift),
                   "robust": np.float32(r.fraction)})
    return name, index, int(nominal.success)


def verify_candidates(lab: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The rows a cloud's verification tries, in order, at most ``n``: the best by fitness
    of its kept grasps annealed from random starts and of its collision-free grasps annealed
    from a person's start (labelling/starts.py), kept or not, taken in turn, so that fitness,
    which ranks physics poorly within kept grasps, does not keep a person's starts from being
    tried. A person's start that holds in every execution becomes a label whatever its
    fitness (data/assemble.labels_kept), so that the best label is always one of the per-point
    targets of data/dataset.py."""
    order = np.argsort(-lab["fitness"], kind="stable")
    seeded = np.asarray(lab.get("seeded", np.zeros(len(lab["fitness"]), bool)), bool)[order]
    kept = np.asarray(lab["kept"], bool)[order]
    free = ~np.asarray(lab["colliding"], bool)[order]
    queues = [list(order[kept & ~seeded]), list(order[free & seeded])]
    out: list[int] = []
    fitness = lab["fitness"]
    while len(out) < n and (queues[0] or queues[1]):
        # One of each in turn, the fitter of the two first.
        for q in sorted((q for q in queues if q), key=lambda q: -float(fitness[q[0]])):
            if len(out) < n:
                out.append(int(q.pop(0)))
    return np.asarray(out, np.int64)


def verify_job(args: tuple[str, str, str, str]) -> tuple[str, int, float]:
    """Physics picks a labelled cloud's best grasp: its candidates (verify_candidates) are
    executed robust_k times each, seeded as physics_job seeds the same row (so the two agree
    on a grasp both execute), until one holds in every execution; returns (name, index, the
    best robust success found)."""
    cat_dir, work, res, name, index, out = job_args(args, "verify")
    if (z := finished(out)) is not None:
        return name, index, float(z["robust"].max()) if len(z["robust"]) else 0.0
    cat = catalogue_at(cat_dir)
    c = load_job(job_file(work, "capture", name, index))
    lab = load_job(job_file(work, "label", name, index))
    rows, success, fraction = [], [], []
    for row in verify_candidates(lab, res.cfg.verify_candidates):
        r = execute_row(cat, res, name, index, c, lab, int(row))
        rows.append(int(row))
        success.append(int(r.trials[0].success))
        fraction.append(r.fraction)
        if r.fraction >= 1.0:
            break
    save_job(out, {"rows": np.asarray(rows, np.int64), "success": np.asarray(success, np.int8),
                   "robust": np.asarray(fraction, np.float32)})
    return name, index, max(fraction, default=0.0)


_CATALOGUES: dict[str, Catalogue] = {}


def catalogue_at(root: str) -> Catalogue:
    """The catalogue at ``root``, loaded once per worker process."""
    if root not in _CATALOGUES:
        from grasp_bench.objects.catalogue import Catalogue

        _CATALOGUES[root] = Catalogue.load(root)
    return _CATALOGUES[root]


def job_id(name: str, index: int, rows: Sequence[int] = ()) -> str:
    return "|".join([name, str(index), *map(str, rows)])


def split_id(text: str, with_rows: bool = False) -> Any:
    parts = text.split("|")
    if with_rows:
        return parts[0], int(parts[1]), [int(r) for r in parts[2:]]
    return parts[0], int(parts[1])


_RESOLVED_CACHE: dict[str, Resolved] = {}


def resolved_from_json(text: str) -> Resolved:
    """The Resolved config of a job (workers get the JSON: the same bytes everywhere)."""
    if text not in _RESOLVED_CACHE:
        from grasp_bench.config import from_dict
        from grasp_bench.labelling.annealing import AnnealConfig
        from grasp_bench.sensing.capture import CaptureConfig

        data = json.loads(text)
        _RESOLVED_CACHE[text] = Resolved(from_dict(GenerateConfig, data["generate"]),
                                         from_dict(CaptureConfig, data["capture"]),
                                         from_dict(AnnealConfig, data["label"]),
                                         data["splits"])
    return _RESOLVED_CACHE[text]
