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

import contextlib
import hashlib
import json
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.assemble import assemble, dataset_attrs
from grasp_bench.data.jobs import (
    capture_job,
    job_file,
    job_id,
    label_job,
    load_job,
    physics_job,
    verify_job,
)
from grasp_bench.data.recipe import GenerateConfig, check_work_size, output_path, resolve
from grasp_bench.data.runner import Runner
from grasp_bench.data.summary import summarise
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.files import write_atomic
from grasp_bench.logs import get_logger

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


log = get_logger(__name__)


def objects_by_class(catalogue: Catalogue, cfg: GenerateConfig) -> dict[str, list[str]]:
    sets = {"catalogue": ["catalogue"], "novel": ["novel"], "imported": ["imported"],
            "all": ["catalogue", "novel", "imported"]}[cfg.objects]
    by: dict[str, list[str]] = {c: [] for c in CLASSES}
    for e in sorted(catalogue.select(sets), key=lambda e: e.name):
        by[e.class_name].append(e.name)
    if cfg.objects_per_class:
        by = {c: names[: cfg.objects_per_class] for c, names in by.items()}
    return {c: names for c, names in by.items() if names}


#: The work folder's record of the code that made its jobs (source_hash).
CODE_MARKER = "code.sha256"


def source_hash() -> str:
    """sha256 of the package's source (every ``.py`` and ``.toml`` under grasp_bench/, by
    path): the code that makes a job's bytes. A work folder records it, so that jobs made by
    other code are never mixed into one file (docs/stages/data.md#resumable)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(q for q in root.rglob("*") if q.suffix in (".py", ".toml")
                    and "__pycache__" not in q.parts):
        h.update(f"{f.relative_to(root).as_posix()}|{f.stat().st_size}|".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def check_work(work: Path, config_json: str) -> None:
    """Refuse to resume a work folder made with other settings, naming the differences, or
    made by other code (its jobs could hold other bytes than this code makes)."""
    marker = work / "config.json"
    code = work / CODE_MARKER
    if not marker.exists():
        work.mkdir(parents=True, exist_ok=True)
        write_atomic(code, source_hash())
        write_atomic(marker, config_json)
        return
    try:
        old = json.loads(marker.read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{marker} is damaged; delete the folder {work} and run the same "
                          "command again (its jobs are redone)") from None
    new = json.loads(config_json)
    if old != new:
        diffs = sorted(_diff(old, new))
        raise ConfigError(f"{work} was started with other settings ({', '.join(diffs[:6])}"
                          f"{' ...' if len(diffs) > 6 else ''}); use the same settings to "
                          "resume, or another --out-dir")
    _check_code(work, code)


def _check_code(work: Path, code: Path) -> None:
    """Refuse a work folder whose jobs another version of grasp_bench's source made."""
    try:
        made_by = code.read_text().strip()
    except OSError:
        made_by = "none recorded"
    here = source_hash()
    if made_by != here:
        shown = made_by[:12] if len(made_by) == 64 else made_by
        raise ConfigError(f"{work} holds jobs made by other grasp_bench code (source {shown}, "
                          f"this code {here[:12]}), whose bytes may differ from this code's; "
                          "delete the folder to make them again, or resume with the code that "
                          "started it")


def _diff(a: Any, b: Any, where: str = "") -> Iterable[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from _diff(a.get(k), b.get(k), f"{where}.{k}" if where else k)
    elif a != b:
        yield f"{where}: {a!r} -> {b!r}"


@contextlib.contextmanager
def work_lock(work: Path, out: Path) -> Iterator[None]:
    """Hold ``work/lock`` for the length of a generation: a second generation into the same
    output is refused in one line instead of racing the first for its files."""
    import fcntl

    work.mkdir(parents=True, exist_ok=True)
    with (work / "lock").open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GraspBenchError(f"another generation is writing {out} (it holds "
                                  f"{work / 'lock'}); wait for it to finish, or use another "
                                  "--out-dir") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def generate(catalogue: Catalogue, cfg: GenerateConfig, out_dir: str | Path, *,
             runner: Runner | None = None) -> tuple[Path, dict[str, Any]]:
    """Make the dataset of ``cfg`` in ``out_dir``; return its path and a summary."""
    if not objects_by_class(catalogue, cfg):  # before the work folder is made
        how = ("; import meshes with `grasp-bench objects import DIR --out-dir CAT` and pass "
               "--catalogue CAT" if cfg.objects == "imported" else "")
        raise ConfigError(f"no objects of set {cfg.objects!r} in catalogue {catalogue.root}{how}")
    runner = runner or Runner()
    warning = check_work_size(resolve(cfg), runner.workers)  # a product of bounds: days
    if warning:
        log.warning(warning)
    return locked(output_path(out_dir, cfg), runner,
                  lambda: _generate(catalogue, cfg, out_dir, runner))


def locked(out: Path, runner: Runner, make: Any) -> Any:
    """``make()`` under the work folder's lock (work_lock) of output ``out``, an OSError
    turned into one line that says the work is kept, and the runner closed after."""
    try:
        with work_lock(out.with_name(out.name.replace(".h5", ".work")), out):
            return make()
    except OSError as exc:
        raise GraspBenchError(
            f"cannot write under {out.parent}: {exc.strerror or exc}; what was done is kept in "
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
    check_work(work, config_json)
    by_class = objects_by_class(catalogue, cfg)
    base = (str(catalogue.root), str(work), config_json)
    stages: dict[str, float] = {}
    with _stage_time(stages, "captures"):
        rounds, usable, settled = _capture_rounds(runner, base, by_class, cfg)
        chosen = _choose(by_class, rounds, usable, cfg, float(res.splits["train_fraction"]))
        unsettled = _warn_of_shortfalls(by_class, chosen, settled, cfg)
    # Labels, the verification of each cloud's best, then the physics sample.
    grasping = [key for key, row in chosen.items() if row["grasping"]]
    with _stage_time(stages, "labels"):
        runner.map(label_job, [(*base, job_id(n, i)) for n, i in grasping], "labels")
    with _stage_time(stages, "verify"):
        if cfg.verify_candidates:
            runner.map(verify_job, [(*base, job_id(n, i)) for n, i in grasping], "verify")
    with _stage_time(stages, "physics"):
        phys = physics_rows(work, grasping, chosen, cfg)
        # A row the verification executed has its outcome (the same seed): not run again.
        verified = verified_rows(work, grasping) if cfg.verify_candidates else {}
        runner.map(physics_job, [(*base, job_id(n, i, [r])) for (n, i), rows in phys.items()
                                 for r in rows if r not in verified.get((n, i), {})], "physics")
    with _stage_time(stages, "assemble"):
        arrays = assemble(catalogue, work, by_class, chosen, phys, verified)
        _write_dataset(out, arrays, cfg, config_json, res.label.collision_mesh, catalogue)
    summary = summarise(arrays, usable, time.perf_counter() - t0)
    summary["stage_s"] = {k: round(v, 1) for k, v in stages.items()}
    summary["unsettled"] = len(unsettled)
    summary["file"] = str(out)
    return out, summary


@contextlib.contextmanager
def _stage_time(stages: dict[str, float], name: str) -> Iterator[None]:
    """Add the seconds the block takes to ``stages[name]`` (for the summary)."""
    t0 = time.perf_counter()
    yield
    stages[name] = time.perf_counter() - t0


def _capture_rounds(runner: Runner, base: tuple[str, str, str], by_class: dict[str, list[str]],
                    cfg: GenerateConfig) -> tuple[dict[str, int], dict[tuple[str, int], bool],
                                                  dict[tuple[str, int], bool]]:
    """Capture rounds of indices until every class has ``per_class`` usable clouds (or
    ``max_extra_rounds`` more rounds were made). Returns the rounds made per class, and per
    (object, index) whether the capture is usable and whether the object had settled."""
    usable: dict[tuple[str, int], bool] = {}
    settled: dict[tuple[str, int], bool] = {}
    rounds = {c: math.ceil(cfg.per_class / len(n)) for c, n in by_class.items()}
    done_rounds = {c: 0 for c in by_class}
    for _extra in range(cfg.max_extra_rounds + 1):
        jobs = [(*base, job_id(n, i)) for c, names in by_class.items()
                for i in range(done_rounds[c], rounds[c]) for n in names]
        for name, index, ok, rest in runner.map(capture_job, jobs, "captures"):
            usable[(name, index)] = ok
            settled[(name, index)] = rest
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
    return rounds, usable, settled


def _warn_of_shortfalls(by_class: dict[str, list[str]],
                        chosen: dict[tuple[str, int], dict[str, Any]],
                        settled: dict[tuple[str, int], bool], cfg: GenerateConfig) -> list[str]:
    """Log the classes short of ``per_class`` clouds and the clouds whose object had not
    settled; return the latter as ``"object/index"``."""
    for c in by_class:
        got = sum(1 for v in chosen.values() if v["class"] == c)
        if got < cfg.per_class:
            log.warning("class %s: %d of %d clouds (too many captures discarded)", c, got,
                        cfg.per_class)
    # An object still moving when the drop test's time ran out is captured where it was;
    # such clouds are kept (the capture is what the sensor saw) and counted.
    unsettled = sorted(f"{n}/{i}" for n, i in chosen if not settled[(n, i)])
    if unsettled:
        log.warning("%d of %d clouds show an object that had not settled in its drop (%s%s)",
                    len(unsettled), len(chosen), ", ".join(unsettled[:5]),
                    " ..." if len(unsettled) > 5 else "")
    return unsettled


def _write_dataset(out: Path, arrays: dict[str, Any], cfg: GenerateConfig, config_json: str,
                   collision_mesh: str, catalogue: Catalogue) -> None:
    """Write the assembled arrays to ``out`` with the provenance attributes and, so that
    score and verify need only the file, its objects' catalogue files."""
    from grasp_bench.data.carried import embedded_files
    from grasp_bench.data.h5io import write

    names = [n.decode() for n in arrays["objects"]["name"]]
    write(out, arrays, dataset_attrs(cfg.name, cfg.version, config_json, cfg.master_seed,
                                     collision_mesh, catalogue),
          files=embedded_files(catalogue, names))


def _choose(by_class: dict[str, list[str]], rounds: dict[str, int],
            usable: dict[tuple[str, int], bool], cfg: GenerateConfig, train_fraction: float
            ) -> dict[tuple[str, int], dict[str, Any]]:
    """The clouds kept: per class the first per_class usable captures in (index, object)
    order; per object the first train_fraction of its clouds (by index) are train (split
    rule v1). The grasping set: the first grasping_per_class train clouds of each class (same
    order), and every test and novel cloud (label_scored "all"; "sample": the first
    grasping_test_per_class test and grasping_per_class novel clouds of each class)."""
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
        every = cfg.label_scored == "all"
        want = {"train": cfg.grasping_per_class,
                "novel": len(picked) if every else cfg.grasping_per_class,
                "test": len(picked) if every else cfg.grasping_test_per_class}
        for key in picked:
            take = want[split[key]] > 0
            want[split[key]] -= take
            chosen[key] = {"class": c, "split": split[key], "grasping": take}
    return chosen


def verified_rows(work: Path, grasping: Sequence[tuple[str, int]]
                  ) -> dict[tuple[str, int], dict[int, tuple[int, float]]]:
    """Each labelled cloud's verified rows: row -> (nominal success, robust fraction)."""
    out: dict[tuple[str, int], dict[int, tuple[int, float]]] = {}
    for key in grasping:
        z = load_job(job_file(work, "verify", *key))
        out[key] = {int(r): (int(s), float(f))
                    for r, s, f in zip(z["rows"], z["success"], z["robust"], strict=True)}
    return out


def physics_rows(work: Path, grasping: Sequence[tuple[str, int]],
                  chosen: dict[tuple[str, int], dict[str, Any]], cfg: GenerateConfig
                  ) -> dict[tuple[str, int], list[int]]:
    """Which kept grasps get a physics trial: all, or the first physics_per_class of each
    class (cloud order, then fitness order)."""
    if cfg.physics == "none":
        return {}
    left = {c: cfg.physics_per_class for c in CLASSES}
    rows: dict[tuple[str, int], list[int]] = {}
    for key in grasping:
        lab = load_job(job_file(work, "label", *key))
        kept = np.flatnonzero(lab["kept"])
        kept = kept[np.argsort(-lab["fitness"][kept], kind="stable")]
        if cfg.physics == "sample":
            c = chosen[key]["class"]
            kept = kept[: left[c]]
            left[c] -= len(kept)
        if len(kept):
            rows[key] = sorted(int(k) for k in kept)
    return rows
