"""``grasp-bench generate``: a recipe and a seed in, one HDF5 dataset out, the same bytes on
any machine and with any number of workers, resumable after an interruption.

The work is split into jobs keyed by identity: a *capture* job per (object, capture index)
and a *label* job per cloud of the grasping set. Each job writes its result to the work
folder beside the output (``NAME.work/``) as it finishes, so a run that is stopped (Ctrl-C or
kill -9) and started again with the same command does only what is missing. When every job
is done, the results are assembled in identity order into ``NAME.h5.part`` and renamed.

Balancing: each class gets ``per_class`` clouds from its objects, round-robin by capture
index; an object is captured only as often as its class needs, plus the rounds that make up
for discarded captures, so nothing is rendered to be thrown away beyond that last round.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import subprocess
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from .classes import CLASSES, class_id
from .config import canonical_json, config_hash, load_preset, require
from .errors import ConfigError, GraspBenchError
from .logs import get_logger, progress
from .meshes import write_atomic
from .seeds import name_key, seed_for

if TYPE_CHECKING:
    from .catalogue import Catalogue

log = get_logger(__name__)


@dataclass(frozen=True)
class GenerateConfig:
    """What a dataset is made of. Presets: ``presets/generate-{tiny,small,thesis}.toml``."""

    name: str = "grasp_bench-tiny"
    version: str = "0.1.0"
    master_seed: int = 2023
    #: Which objects: "catalogue" (the 90 household objects), "novel", or "all".
    objects: str = "catalogue"
    #: At most this many objects of each class (0: all of them), first by name.
    objects_per_class: int = 0
    #: Recognition clouds per class, balanced (the thesis: 572).
    per_class: int = 4
    #: The split definition: splits/{splits}.toml (see splits/README.md).
    splits: str = "v1"
    #: Clouds per class labelled with grasps (the thesis: 35), taken from the train split.
    grasping_per_class: int = 1
    #: Clouds per class of the test split labelled too, so that the scorer can measure
    #: fitness accuracy and rotation error on clouds no model trained on (the thesis does not
    #: say where its fitness accuracy was measured; our choice).
    grasping_test_per_class: int = 0
    #: Physics trials of the kept grasps: "none", "sample" (physics_per_class per class) or
    #: "all".
    physics: str = "none"
    physics_per_class: int = 0
    #: Capture and labeller presets (names or TOML paths); their full settings are recorded.
    capture_preset: str = "default"
    label_preset: str = "default"
    #: Overrides of the labeller preset (0: keep the preset's).
    n_grasps: int = 0
    iterations: int = 0
    #: Extra capture passes allowed to make up for discarded captures (each pass adds the
    #: rounds the class's discard rate so far says it needs).
    max_extra_rounds: int = 3

    def __post_init__(self) -> None:
        require(self.objects in ("catalogue", "novel", "all"),
                "objects must be catalogue, novel or all")
        require(self.per_class >= 1 and self.grasping_per_class >= 0
                and self.grasping_test_per_class >= 0,
                "need per_class >= 1 and grasping_per_class, grasping_test_per_class >= 0")
        require(self.physics in ("none", "sample", "all"), "physics must be none, sample or all")
        require(self.objects_per_class >= 0 and self.physics_per_class >= 0
                and self.max_extra_rounds >= 0 and self.n_grasps >= 0 and self.iterations >= 0,
                "counts must be >= 0")


def load_generate_config(name_or_path: str | Path) -> GenerateConfig:
    return load_preset(GenerateConfig, name_or_path, "generate")


@dataclass(frozen=True)
class Resolved:
    """A generate config with its capture and labeller presets loaded."""

    cfg: GenerateConfig
    capture: Any
    label: Any
    splits: dict[str, Any]

    def as_json(self) -> str:
        return canonical_json({"generate": dataclasses.asdict(self.cfg),
                               "capture": dataclasses.asdict(self.capture),
                               "label": dataclasses.asdict(self.label),
                               "splits": self.splits})


SPLITS_DIR = Path(__file__).resolve().parent.parent / "splits"


def load_splits(version: str) -> dict[str, Any]:
    """A split definition, ``splits/{version}.toml``."""
    from .config import load_toml

    path = SPLITS_DIR / f"{version}.toml"
    if not path.is_file():
        valid = sorted(p.stem for p in SPLITS_DIR.glob("*.toml"))
        raise ConfigError(f"unknown split definition {version!r}; valid: {', '.join(valid)}")
    data = load_toml(path)
    if data.get("rule") != "capture-index" or not 0 <= float(data.get("train_fraction", -1)) <= 1:
        raise ConfigError(f"{path}: expected rule = 'capture-index' and train_fraction in [0, 1]")
    return data


def resolve(cfg: GenerateConfig) -> Resolved:
    from .annealing import load_label_config
    from .capture import load_capture_config

    label = load_label_config(cfg.label_preset)
    if cfg.n_grasps:
        label = dataclasses.replace(label, n_grasps=cfg.n_grasps)
    if cfg.iterations:
        label = dataclasses.replace(label, iterations=cfg.iterations)
    return Resolved(cfg, load_capture_config(cfg.capture_preset), label, load_splits(cfg.splits))


# --------------------------------------------------------------------------- jobs


def _job_file(work: Path, kind: str, name: str, index: int) -> Path:
    return work / "jobs" / f"{kind}-{name}-{index:05d}.npz"


def _save(path: Path, data: dict[str, Any]) -> None:
    buf = io.BytesIO()
    arrays: dict[str, Any] = {k: np.asarray(v) for k, v in data.items()}
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())


def _load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _job(args: tuple[str, str, str, str], kind: str
         ) -> tuple[str, Path, Resolved, str, int, Path]:
    """A job's (catalogue, work folder, config, object, capture index, result file)."""
    cat_dir, work_dir, config_json, index_name = args
    name, index = _split_id(index_name)
    work = Path(work_dir)
    return cat_dir, work, _resolved_from_json(config_json), name, index, _job_file(
        work, kind, name, index)


def capture_job(args: tuple[str, str, str, str]) -> tuple[str, int, bool]:
    """Capture (object, index) and store the processed cloud; returns (name, index, usable)."""
    from .capture import capture, capture_seed
    from .preprocess import normalise

    cat_dir, _, res, name, index, out = _job(args, "capture")
    if out.exists():
        return name, index, bool(_load(out)["usable"])
    cat = _catalogue(cat_dir)
    cap = capture(cat, name, res.capture, capture_seed(res.cfg.master_seed, name, index))
    p = cap.processed
    data: dict[str, Any] = {"usable": p.points is not None, "n_raw": cap.raw.shape[0],
                            "reason": p.discarded or "", "filled": p.filled,
                            "object_pose": cap.placement.pose, "camera_pose": cap.camera_pose}
    if p.points is not None and p.normals is not None:
        _, centre, scale = normalise(p.points)
        data.update(points=p.points, normals=p.normals, centre=centre.astype(np.float32),
                    scale=np.float32(scale))
    _save(out, data)
    return name, index, bool(data["usable"])


def label_job(args: tuple[str, str, str, str]) -> tuple[str, int, int]:
    """Anneal grasps on a stored cloud; returns (name, index, kept grasps)."""
    from .annealing import label_cloud
    from .scene import posed_mesh

    cat_dir, work, res, name, index, out = _job(args, "label")
    if out.exists():
        return name, index, int(_load(out)["kept"].sum())
    cat = _catalogue(cat_dir)
    c = _load(_job_file(work, "capture", name, index))
    rng = np.random.default_rng(seed_for(res.cfg.master_seed, name, index, "label"))
    lab = label_cloud(c["points"], c["normals"], res.label, rng,
                      true_mesh=posed_mesh(cat, name, c["object_pose"]),
                      camera_position=c["camera_pose"][:3, 3])
    _save(out, {"index": lab.index, "position": lab.position, "quaternion": lab.quaternion,
                "width": lab.width, "factors": lab.factors, "fitness": lab.fitness,
                "colliding": lab.colliding, "kept": lab.kept,
                "physics": np.full(len(lab.fitness), -1, dtype=np.int8)})
    return name, index, int(lab.kept.sum())


def physics_job(args: tuple[str, str, str, str]) -> tuple[str, int, int]:
    """Execute one kept grasp (row ``r`` of a labelled cloud) in physics; returns (name,
    index, success). One job a grasp, so that the trials spread evenly over the workers."""
    from .physics import grasp_trial

    cat_dir, work_dir, config_json, index_name = args[0], args[1], args[2], args[3]
    name, index, (row,) = _split_id(index_name, with_rows=True)
    res = _resolved_from_json(config_json)
    out = _job_file(Path(work_dir), f"physics-{name}-{index:05d}", "grasp", row)
    if out.exists():
        return name, index, int(_load(out)["success"])
    cat = _catalogue(cat_dir)
    c = _load(_job_file(Path(work_dir), "capture", name, index))
    lab = _load(_job_file(Path(work_dir), "label", name, index))
    r = grasp_trial(cat, name, c["object_pose"], lab["position"][row], lab["quaternion"][row],
                    float(lab["width"][row]), res.label.gripper)
    _save(out, {"success": np.int8(r.success), "lift": np.float32(r.lift)})
    return name, index, int(r.success)


_CATALOGUES: dict[str, Catalogue] = {}


def _catalogue(root: str) -> Catalogue:
    """The catalogue at ``root``, loaded once per worker process."""
    if root not in _CATALOGUES:
        from .catalogue import Catalogue

        _CATALOGUES[root] = Catalogue.load(root)
    return _CATALOGUES[root]


def _job_id(name: str, index: int, rows: Sequence[int] = ()) -> str:
    return "|".join([name, str(index), *map(str, rows)])


def _split_id(text: str, with_rows: bool = False) -> Any:
    parts = text.split("|")
    if with_rows:
        return parts[0], int(parts[1]), [int(r) for r in parts[2:]]
    return parts[0], int(parts[1])


_RESOLVED_CACHE: dict[str, Resolved] = {}


def _resolved_from_json(text: str) -> Resolved:
    """The Resolved config of a job (workers get the JSON: the same bytes everywhere)."""
    if text not in _RESOLVED_CACHE:
        from .annealing import AnnealConfig
        from .capture import CaptureConfig
        from .config import from_dict

        data = json.loads(text)
        _RESOLVED_CACHE[text] = Resolved(from_dict(GenerateConfig, data["generate"]),
                                         from_dict(CaptureConfig, data["capture"]),
                                         from_dict(AnnealConfig, data["label"]),
                                         data["splits"])
    return _RESOLVED_CACHE[text]


# --------------------------------------------------------------------------- running


class Runner:
    """Runs jobs on a local process pool (``workers``) or a Dask cluster (``scheduler``)."""

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 client: Any = None):
        self.workers = workers
        self.scheduler = scheduler
        self.client = client
        self._pool: Any = None

    def close(self) -> None:
        """Stop the local worker processes (started once, on first use, for every stage)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any], desc: str) -> list[Any]:
        if not jobs:
            return []
        if self.client is not None or self.scheduler is not None:
            return self._dask(fn, jobs, desc)
        if self.workers <= 1:
            return [fn(j) for j in progress(jobs, desc=desc)]
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers)
        return list(progress(self._pool.map(fn, jobs), total=len(jobs), desc=desc))

    def _dask(self, fn: Callable[[Any], Any], jobs: Sequence[Any], desc: str) -> list[Any]:
        from distributed import Client, as_completed

        client = self.client or Client(self.scheduler)
        try:
            futures = client.map(fn, list(jobs), pure=False)
            for _ in progress(as_completed(futures), total=len(futures), desc=desc):
                pass
            return list(client.gather(futures))
        finally:
            if self.client is None:
                client.close()


def _objects_by_class(catalogue: Catalogue, cfg: GenerateConfig) -> dict[str, list[str]]:
    sets = {"catalogue": ["catalogue"], "novel": ["novel"],
            "all": ["catalogue", "novel", "imported"]}[cfg.objects]
    by: dict[str, list[str]] = {c: [] for c in CLASSES}
    for e in sorted(catalogue.select(sets), key=lambda e: e.name):
        by[e.class_name].append(e.name)
    if cfg.objects_per_class:
        by = {c: names[: cfg.objects_per_class] for c, names in by.items()}
    return {c: names for c, names in by.items() if names}


def output_path(out_dir: str | Path, cfg: GenerateConfig) -> Path:
    return Path(out_dir) / f"{cfg.name}-v{cfg.version}.h5"


def _check_work(work: Path, config_json: str) -> None:
    """Refuse to resume a work folder made with other settings, naming the differences."""
    marker = work / "config.json"
    if not marker.exists():
        work.mkdir(parents=True, exist_ok=True)
        write_atomic(marker, config_json)
        return
    old, new = json.loads(marker.read_text()), json.loads(config_json)
    if old != new:
        diffs = sorted(_diff(old, new))
        raise ConfigError(f"{work} was started with other settings ({', '.join(diffs[:6])}"
                          f"{' ...' if len(diffs) > 6 else ''}); use the same settings to "
                          "resume, or another --out")


def _diff(a: Any, b: Any, where: str = "") -> Iterable[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from _diff(a.get(k), b.get(k), f"{where}.{k}" if where else k)
    elif a != b:
        yield f"{where}: {a!r} -> {b!r}"


def generate(catalogue: Catalogue, cfg: GenerateConfig, out_dir: str | Path, *,
             runner: Runner | None = None) -> tuple[Path, dict[str, Any]]:
    """Make the dataset of ``cfg`` in ``out_dir``; return its path and a summary."""
    runner = runner or Runner()
    try:
        return _generate(catalogue, cfg, out_dir, runner)
    except OSError as exc:
        raise GraspBenchError(
            f"cannot write under {out_dir}: {exc.strerror or exc}; what was done is kept in "
            "its .work folder: free space or fix the path and run the same command to resume"
        ) from None
    finally:
        runner.close()


def _generate(catalogue: Catalogue, cfg: GenerateConfig, out_dir: str | Path, runner: Runner
              ) -> tuple[Path, dict[str, Any]]:
    t0 = time.perf_counter()
    res = resolve(cfg)
    config_json = res.as_json()
    out = output_path(out_dir, cfg)
    work = out.with_name(out.name.replace(".h5", ".work"))
    _check_work(work, config_json)
    by_class = _objects_by_class(catalogue, cfg)
    if not by_class:
        raise ConfigError(f"no objects of set {cfg.objects!r} in catalogue {catalogue.root}")
    base = (str(catalogue.root), str(work), config_json)

    stages: dict[str, float] = {}
    t_stage = time.perf_counter()
    # Captures: rounds of indices until every class has per_class usable clouds.
    usable: dict[tuple[str, int], bool] = {}
    rounds = {c: math.ceil(cfg.per_class / len(n)) for c, n in by_class.items()}
    done_rounds = {c: 0 for c in by_class}
    for _extra in range(cfg.max_extra_rounds + 1):
        jobs = [(*base, _job_id(n, i)) for c, names in by_class.items()
                for i in range(done_rounds[c], rounds[c]) for n in names]
        for name, index, ok in runner.map(capture_job, jobs, "captures"):
            usable[(name, index)] = ok
        done_rounds = dict(rounds)
        have = {c: sum(usable[(n, i)] for n in names for i in range(rounds[c]))
                for c, names in by_class.items()}
        short = {c: cfg.per_class - h for c, h in have.items() if h < cfg.per_class}
        if not short:
            break
        for c, missing in short.items():
            # Enough rounds for the shortfall at this class's discard rate so far.
            rate = have[c] / max(rounds[c] * len(by_class[c]), 1)
            rounds[c] += max(1, math.ceil(missing / max(rate, 0.05) / len(by_class[c])))
    chosen = _choose(by_class, rounds, usable, cfg, float(res.splits["train_fraction"]))
    for c in by_class:
        got = sum(1 for v in chosen.values() if v["class"] == c)
        if got < cfg.per_class:
            log.warning("class %s: %d of %d clouds (too many captures discarded)", c, got,
                        cfg.per_class)
    stages["captures"] = time.perf_counter() - t_stage
    t_stage = time.perf_counter()

    # Labels, then physics, for the grasping set.
    grasping = [key for key, row in chosen.items() if row["grasping"]]
    runner.map(label_job, [(*base, _job_id(n, i)) for n, i in grasping], "labels")
    stages["labels"] = time.perf_counter() - t_stage
    t_stage = time.perf_counter()
    phys = _physics_rows(work, grasping, chosen, cfg)
    runner.map(physics_job, [(*base, _job_id(n, i, [r])) for (n, i), rows in phys.items()
                             for r in rows], "physics")
    stages["physics"] = time.perf_counter() - t_stage
    t_stage = time.perf_counter()
    arrays = _assemble(catalogue, work, by_class, chosen, phys)
    from .h5io import write

    attrs = {"format": "grasp_bench-dataset", "dataset_name": cfg.name,
             "dataset_version": cfg.version, "grasp_bench_version": __version__,
             "git_revision": _git_revision(), "config_json": config_json,
             "config_hash": config_hash(json.loads(config_json)),
             "master_seed": cfg.master_seed, "classes_json": json.dumps(list(CLASSES)),
             "collision_mesh": res.label.collision_mesh}
    from .schema import SCHEMA_VERSION

    attrs["schema_version"] = SCHEMA_VERSION
    write(out, arrays, attrs)
    stages["assemble"] = time.perf_counter() - t_stage
    summary = summarise(arrays, usable, time.perf_counter() - t0)
    summary["stage_s"] = {k: round(v, 1) for k, v in stages.items()}
    summary["file"] = str(out)
    return out, summary


def _choose(by_class: dict[str, list[str]], rounds: dict[str, int],
            usable: dict[tuple[str, int], bool], cfg: GenerateConfig, train_fraction: float
            ) -> dict[tuple[str, int], dict[str, Any]]:
    """The clouds kept: per class the first per_class usable captures in (index, object)
    order; per object the first train_fraction of its clouds (by index) are train (split
    rule v1); the first
    grasping_per_class train (or novel) clouds and the first grasping_test_per_class test
    clouds of each class (same order) form the grasping set."""
    chosen: dict[tuple[str, int], dict[str, Any]] = {}
    for c, names in by_class.items():
        order = [(n, i) for i in range(rounds[c]) for n in names if usable.get((n, i))]
        picked = order[: cfg.per_class]
        novel = cfg.objects == "novel"
        per_obj: dict[str, list[int]] = {}
        for n, i in picked:
            per_obj.setdefault(n, []).append(i)
        split = {}
        for n, idx in per_obj.items():
            n_train = round(train_fraction * len(idx))
            for k, i in enumerate(sorted(idx)):
                split[(n, i)] = "novel" if novel else ("train" if k < n_train else "test")
        want = {"train": cfg.grasping_per_class, "novel": cfg.grasping_per_class,
                "test": cfg.grasping_test_per_class}
        for key in picked:
            take = want[split[key]] > 0
            want[split[key]] -= take
            chosen[key] = {"class": c, "split": split[key], "grasping": take}
    return chosen


def _physics_rows(work: Path, grasping: Sequence[tuple[str, int]],
                  chosen: dict[tuple[str, int], dict[str, Any]], cfg: GenerateConfig
                  ) -> dict[tuple[str, int], list[int]]:
    """Which kept grasps get a physics trial: all, or the first physics_per_class of each
    class (cloud order, then fitness order)."""
    if cfg.physics == "none":
        return {}
    left = {c: cfg.physics_per_class for c in CLASSES}
    rows: dict[tuple[str, int], list[int]] = {}
    for key in grasping:
        lab = _load(_job_file(work, "label", *key))
        kept = np.flatnonzero(lab["kept"])
        kept = kept[np.argsort(-lab["fitness"][kept], kind="stable")]
        if cfg.physics == "sample":
            c = chosen[key]["class"]
            kept = kept[: left[c]]
            left[c] -= len(kept)
        if len(kept):
            rows[key] = sorted(int(k) for k in kept)
    return rows


def _assemble(catalogue: Catalogue, work: Path, by_class: dict[str, list[str]],
              chosen: dict[tuple[str, int], dict[str, Any]],
              phys: dict[tuple[str, int], list[int]]) -> dict[str, dict[str, np.ndarray]]:
    from .schema import GROUPS

    names = [n for c in CLASSES for n in by_class.get(c, [])]
    obj_id = {n: k for k, n in enumerate(names)}
    cols: dict[str, dict[str, list[Any]]] = {g: {f.name: [] for f in fs}
                                              for g, fs in GROUPS.items()}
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
    keys = sorted(chosen, key=lambda k: (class_id(chosen[k]["class"]), obj_id[k[0]], k[1]))
    cl, gr = cols["clouds"], cols["grasps"]
    for row, (n, i) in enumerate(keys):
        c = _load(_job_file(work, "capture", n, i))
        info = chosen[(n, i)]
        vals = {"points": c["points"], "normals": c["normals"],
                "class_id": class_id(info["class"]), "object_id": obj_id[n],
                "capture_index": i, "seed": _seed_key(n, i), "object_pose": c["object_pose"],
                "camera_pose": c["camera_pose"], "n_raw_points": int(c["n_raw"]),
                "filled": bool(c["filled"]), "split": info["split"],
                "grasping": info["grasping"], "centre": c["centre"], "scale": c["scale"],
                "grasp_offset": len(gr["cloud_index"])}
        count = 0
        if info["grasping"]:
            lab = _load(_job_file(work, "label", n, i))
            physics = lab["physics"].copy()
            for r in phys.get((n, i), []):
                physics[r] = _load(_job_file(work, f"physics-{n}-{i:05d}", "grasp", r))["success"]
            count = len(lab["fitness"])
            gr["cloud_index"].extend([row] * count)
            gr["point_index"].extend(lab["index"])
            gr["position"].extend(lab["position"])
            gr["quaternion"].extend(lab["quaternion"])
            gr["width"].extend(lab["width"])
            gr["fitness"].extend(lab["fitness"])
            gr["terms"].extend(lab["factors"])
            gr["collision_free"].extend(~lab["colliding"])
            gr["kept"].extend(lab["kept"])
            gr["physics"].extend(physics)
        vals["grasp_count"] = count
        for k, val in vals.items():
            cl[k].append(val)
    arrays: dict[str, dict[str, np.ndarray]] = {}
    for g, fs in GROUPS.items():
        arrays[g] = {f.name: np.asarray(cols[g][f.name], dtype=f.dtype).reshape(-1, *f.shape)
                     for f in fs}
    return arrays


def _seed_key(name: str, index: int) -> int:
    """The identity of a capture's seed as one integer (name key xor index)."""
    return name_key(name) ^ int(index)


def _git_revision() -> str:
    """HEAD of the checkout grasp_bench runs from, with "+dirty" when the code that makes
    data (the package, splits, the catalogue) has uncommitted changes; "unknown" outside git."""
    here = Path(__file__).parent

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


def summarise(arrays: dict[str, dict[str, np.ndarray]],
              usable: dict[tuple[str, int], bool] | None = None,
              wall: float | None = None) -> dict[str, Any]:
    """Counts per class and split, fill and discard rates, grasps per cloud."""
    cl, gr = arrays["clouds"], arrays["grasps"]
    per_class: dict[str, dict[str, int]] = {}
    for k, c in enumerate(CLASSES):
        m = cl["class_id"] == k
        if not m.any():
            continue
        splits = cl["split"][m].astype(str)
        per_class[c] = {s: int((splits == s).sum()) for s in ("train", "test", "novel")
                        if (splits == s).any()}
    out: dict[str, Any] = {
        "clouds": len(cl["points"]), "objects": len(arrays["objects"]["name"]),
        "per_class": per_class,
        "filled": int(cl["filled"].sum()),
        "grasping_clouds": int(cl["grasping"].sum()),
        "grasps": len(gr["fitness"]), "kept_grasps": int(gr["kept"].sum()),
        "grasps_per_labelled_cloud": round(float(cl["grasp_count"][cl["grasping"]].mean()), 1)
        if cl["grasping"].any() else 0.0,
        "physics_trials": int((gr["physics"] >= 0).sum()),
        "physics_success": round(float((gr["physics"] == 1).sum()
                                       / max((gr["physics"] >= 0).sum(), 1)), 4),
    }
    if usable is not None:
        out["captures_rendered"] = len(usable)
        out["captures_discarded"] = int(sum(not v for v in usable.values()))
    if wall is not None:
        out["wall_s"] = round(wall, 1)
    return out


# --------------------------------------------------------------------------- info, verify


def info(path: str | Path, arrays: Any = None, attrs: dict[str, Any] | None = None
         ) -> dict[str, Any]:
    """Provenance, counts and statistics of a dataset file (``arrays`` and ``attrs``: the
    file as already read, if it was)."""
    from .h5io import config_of, read

    if arrays is None or attrs is None:
        arrays, attrs = read(path)
    prov = {k: attrs[k] for k in ("dataset_name", "dataset_version", "schema_version",
                                  "grasp_bench_version", "git_revision", "master_seed",
                                  "config_hash", "content_hash", "collision_mesh")}
    cfg = config_of(attrs)["generate"]
    return {"file": str(path), "provenance": prov, "generate": cfg, **summarise(arrays)}


def verify(catalogue: Catalogue, path: str | Path, samples: int, seed: int = 0
           ) -> dict[str, Any]:
    """Regenerate ``samples`` random clouds (and their grasps) of a file from its recorded
    config and compare them field by field; returns the mismatches by sample."""
    import tempfile

    from .h5io import read

    arrays, attrs = read(path)
    cl, gr = arrays["clouds"], arrays["grasps"]
    names = arrays["objects"]["name"].astype(str)
    rng = np.random.default_rng(seed)
    rows = np.sort(rng.choice(len(cl["points"]), min(samples, len(cl["points"])),
                              replace=False))
    mismatches: dict[str, list[str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        config_json = attrs["config_json"]
        base = (str(catalogue.root), str(work), config_json)
        for r in progress(rows, desc="verify"):
            name, index = names[cl["object_id"][r]], int(cl["capture_index"][r])
            jid = _job_id(name, index)
            capture_job((*base, jid))
            c = _load(_job_file(work, "capture", name, index))
            bad = [f for f, k in (("points", "points"), ("normals", "normals"),
                                  ("object_pose", "object_pose"), ("camera_pose", "camera_pose"),
                                  ("centre", "centre"), ("scale", "scale"))
                   if k not in c or np.asarray(c[k], cl[f].dtype).tobytes() != cl[f][r].tobytes()]
            if bool(c["filled"]) != bool(cl["filled"][r]):
                bad.append("filled")
            if cl["grasping"][r] and not bad:
                label_job((*base, jid))
                lab = _load(_job_file(work, "label", name, index))
                s, n = int(cl["grasp_offset"][r]), int(cl["grasp_count"][r])
                for f, k in (("position", "position"), ("quaternion", "quaternion"),
                             ("width", "width"), ("fitness", "fitness"), ("terms", "factors"),
                             ("kept", "kept")):
                    mine = np.asarray(lab[k], dtype=gr[f].dtype)
                    if mine.tobytes() != gr[f][s:s + n].tobytes():
                        bad.append(f"grasps/{f}")
            if bad:
                mismatches[f"{name}#{index} (row {int(r)})"] = bad
    return {"file": str(path), "samples": len(rows), "identical": len(rows) - len(mismatches),
            "mismatches": mismatches}


# --------------------------------------------------------------------------- real captures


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
        require(len(self.capture) >= 1, "the manifest lists no [[capture]] entries")
        for c in self.capture:
            require(c.label in CLASSES, f"{c.file}: class {c.label!r} is not one of "
                                        f"{', '.join(CLASSES)}")
            require(c.split in ("train", "test"), f"{c.file}: split must be train or test")


def real_job(args: tuple[str, str, str, str]) -> tuple[str, int, bool]:
    """Read, preprocess and (optionally) label real capture number ``index``."""
    from .annealing import AnnealConfig, label_cloud
    from .capture import (
        CaptureConfig,
        process_real,
        read_cloud_file,
        read_depth_png,
        read_pose,
    )
    from .config import from_dict
    from .preprocess import normalise

    folder, work_dir, config_json, index_name = args
    _, index = _split_id(index_name)
    data = json.loads(config_json)
    real = from_dict(RealConfig, data["real"])
    cap_cfg = from_dict(CaptureConfig, data["capture"])
    lab_cfg = dataclasses.replace(from_dict(AnnealConfig, data["label"]), collision_mesh="cloud")
    entry = real.capture[index]
    out = _job_file(Path(work_dir), "real", "capture", index)
    if out.exists():
        return entry.file, index, bool(_load(out)["usable"])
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
    from .camera import camera_pose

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
    _save(out, result)
    return entry.file, index, bool(result["usable"])


def generate_real(folder: str | Path, out_dir: str | Path, *, runner: Runner | None = None
                  ) -> tuple[Path, dict[str, Any]]:
    """A dataset from a folder of real captures and its ``manifest.toml`` (see RealConfig),
    through the same preprocessing and labeller; resumable like ``generate``."""
    from .annealing import load_label_config
    from .capture import load_capture_config
    from .config import from_dict, load_toml
    from .h5io import write
    from .schema import SCHEMA_VERSION

    runner = runner or Runner()
    folder = Path(folder)
    manifest = folder / "manifest.toml"
    if not manifest.is_file():
        raise ConfigError(f"{folder}: no manifest.toml (it lists each capture's file and class)")
    real = from_dict(RealConfig, load_toml(manifest), str(manifest))
    for c in real.capture:
        for f in (c.file, c.pose, c.intrinsics):
            if f and not (folder / f).is_file():
                raise ConfigError(f"{manifest}: {f} not found in {folder}")
    label = load_label_config(real.label_preset)
    config_json = canonical_json({"real": dataclasses.asdict(real),
                                  "capture": dataclasses.asdict(
                                      load_capture_config(real.capture_preset)),
                                  "label": dataclasses.asdict(label)})
    out = Path(out_dir) / f"{real.name}-v{real.version}.h5"
    work = out.with_name(out.name.replace(".h5", ".work"))
    t0 = time.perf_counter()
    try:
        _check_work(work, config_json)
        jobs = [(str(folder), str(work), config_json, _job_id("real", i))
                for i in range(len(real.capture))]
        results = runner.map(real_job, jobs, "real captures")
    except OSError as exc:
        raise GraspBenchError(f"cannot write under {out_dir}: {exc.strerror or exc}") from None
    finally:
        runner.close()
    from .schema import GROUPS

    objects = list(dict.fromkeys(c.object or Path(c.file).stem for c in real.capture))
    cols: dict[str, dict[str, list[Any]]] = {g: {f.name: [] for f in fs}
                                              for g, fs in GROUPS.items()}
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
        r = _load(_job_file(work, "real", "capture", i))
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
            gr["cloud_index"].extend([row] * n)
            gr["point_index"].extend(r["g_index"])
            gr["position"].extend(r["g_position"])
            gr["quaternion"].extend(r["g_quaternion"])
            gr["width"].extend(r["g_width"])
            gr["fitness"].extend(r["g_fitness"])
            gr["terms"].extend(r["g_factors"])
            gr["collision_free"].extend(~r["g_colliding"])
            gr["kept"].extend(r["g_kept"])
            gr["physics"].extend([-1] * n)  # not simulated: there is no true object
    arrays = {g: {f.name: np.asarray(cols[g][f.name], dtype=f.dtype).reshape(-1, *f.shape)
                  for f in fs} for g, fs in GROUPS.items()}
    attrs = {"format": "grasp_bench-dataset", "schema_version": SCHEMA_VERSION,
             "dataset_name": real.name, "dataset_version": real.version,
             "grasp_bench_version": __version__, "git_revision": _git_revision(),
             "config_json": config_json, "config_hash": config_hash(json.loads(config_json)),
             "master_seed": real.master_seed, "classes_json": json.dumps(list(CLASSES)),
             "collision_mesh": "cloud"}
    write(out, arrays, attrs)
    summary = summarise(arrays, {(c.file, i): bool(res[2]) for i, (c, res) in
                                 enumerate(zip(real.capture, results, strict=True))},
                        time.perf_counter() - t0)
    summary.update(file=str(out), discarded=discarded)
    return out, summary
