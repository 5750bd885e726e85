"""A loop run: every round of every protocol seed a job, each written to the run's work folder
(``OUT.work/jobs/round-KIND-SEED-ROUND.npz``) as it finishes, so that a run stopped (kill -9
included) and started again plays only the rounds that are missing. Each round is seeded by its
identity and starts in a fresh trial world, so that it does not depend on what its worker ran
before (docs/stages/loop.md#runs-resumption-workers).

The result (``OUT``, JSON): the policy and its options, the config whole (every constant of
the protocol), each round's record and the summary of scoring/loop_scoring.py. It holds no
timings, so that a rerun is byte-identical; those go to the log.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.config import canonical_json, from_dict
from grasp_bench.errors import GraspBenchError
from grasp_bench.files import file_sha256, write_atomic
from grasp_bench.logs import get_logger
from grasp_bench.loop.protocol import LoopConfig

log = get_logger(__name__)

#: The result's format, for readers.
FORMAT = "grasp_bench-loop-result"
FORMAT_VERSION = "1.0.0"

#: The largest result file read (bytes): 10,000 rounds are a few MB.
MAX_RESULT_BYTES = 256 * 1024 * 1024

_POLICIES: dict[str, Any] = {}
_CONFIGS: dict[str, LoopConfig] = {}


def work_folder(out: Path) -> Path:
    return out.with_name(out.name + ".work")


def _job_file(work: Path, kind: str, seed: int, index: int) -> Path:
    return work / "jobs" / f"round-{kind}-{seed:03d}-{index:05d}.npz"


def round_job(args: tuple[str, str, str, str, int, int]) -> dict[str, Any]:
    """Play one round and store it (or read it back when stored); returns its record."""
    from grasp_bench.data.jobs import catalogue_at, finished, save_job
    from grasp_bench.loop.protocol import run_round
    from grasp_bench.loop.registry import load_policy

    cat_dir, work_dir, config_json, policy_json, seed, index = args
    if config_json not in _CONFIGS:
        _CONFIGS[config_json] = _config_from_json(config_json)
    cfg = _CONFIGS[config_json]
    out = _job_file(Path(work_dir), cfg.kind, seed, index)
    if (done := finished(out)) is not None:
        return json.loads(str(done["record"]))
    from grasp_bench.simulation.rig import clear_worlds

    # A fresh trial world a round: a reused one carries state from the rounds before it in
    # this process, which moved a trial's outcome in the last digits (docs/stages/loop.md).
    clear_worlds()
    if policy_json not in _POLICIES:
        spec = json.loads(policy_json)
        _POLICIES[policy_json] = load_policy(spec["policy"], spec["options"])
    text = canonical_json(run_round(catalogue_at(cat_dir), _POLICIES[policy_json], cfg, seed,
                                    index))
    save_job(out, {"record": np.asarray(text)})
    return json.loads(text)  # as a resumed round reads back


def _config_from_json(text: str) -> LoopConfig:
    data = json.loads(text)
    data.pop("capture", None)  # resolved again from capture_preset
    return from_dict(LoopConfig, data)


def run_loop(policy: str, options: dict[str, str], cfg: LoopConfig, out: str | Path, *,
             catalogue_dir: str | Path | None = None, workers: int = 1,
             scheduler: str | None = None, client: Any = None) -> dict[str, Any]:
    """Play every round of ``cfg`` with ``policy`` (made with ``options``) and write the
    result to ``out``; returns it. ``scheduler`` (an address) or ``client`` (a Dask Client)
    plays the rounds on a Dask cluster."""
    from grasp_bench.data.runner import Runner
    from grasp_bench.loop.registry import load_policy
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.scoring.loop_scoring import summarise

    out = Path(out)
    cat = Catalogue.load(catalogue_dir)
    made = load_policy(policy, options)  # a bad name or option fails before any work
    settings = made.settings() if hasattr(made, "settings") else dict(options)
    config_json = canonical_json(cfg.as_dict())
    policy_json = canonical_json({"policy": policy, "options": dict(sorted(options.items()))})
    work = work_folder(out)
    _claim(work, config_json, policy_json)
    jobs = [(str(cat.root), str(work), config_json, policy_json, seed, index)
            for seed in cfg.seeds for index in range(cfg.rounds)]
    t0 = time.perf_counter()
    # Spawned workers: a policy may have run torch (or any OpenMP code) in this process.
    runner = Runner(workers, scheduler, client, spawn=True)
    try:
        records = runner.map(round_job, jobs, desc=f"{cfg.task} {cfg.kind} {policy}")
    finally:
        runner.close()
    log.info("%d rounds in %.1f s", len(records), time.perf_counter() - t0)
    from grasp_bench import __version__

    catalogue_sha = file_sha256(Path(cat.root) / "manifest.json")
    protocol = cfg.protocol_hash(catalogue_sha)
    shipped = shipped_protocol_hash(cfg.task, cfg.kind)
    result = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "model": made.name,
        "policy": policy, "options": dict(sorted(options.items())), "settings": settings,
        "privileged": bool(getattr(made, "privileged", False)),
        "task": cfg.task, "kind": cfg.kind,
        "dataset": f"{cfg.name}@{cfg.version}", "split": f"{cfg.task}-{cfg.kind}",
        "protocol_hash": protocol, "shipped_protocol": protocol == shipped,
        "config_hash": cfg.config_hash(),
        "config": cfg.as_dict(), "catalogue_sha256": catalogue_sha,
        "grasp_bench_version": __version__,
        **summarise(records, cfg, protocol), "rounds": records}
    # The leaderboard's "predictions" of a loop run: its rounds.
    result["predictions_sha256"] = _sha(canonical_json(records))
    text = json.dumps(result, indent=1, allow_nan=False) + "\n"
    write_atomic(out, text)
    return result


def shipped_protocol_hash(task: str, kind: str) -> str:
    """The protocol hash of the shipped preset (loop-default) for ``task`` and ``kind`` with
    the committed catalogue: a run that has it plays the leaderboard's rounds."""
    from dataclasses import replace

    from grasp_bench.loop.protocol import load_loop_config
    from grasp_bench.objects.catalogue import default_catalogue_dir

    cfg = replace(load_loop_config("default"), task=task, kind=kind)
    return cfg.protocol_hash(file_sha256(default_catalogue_dir() / "manifest.json"))


def _sha(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


def _claim(work: Path, config_json: str, policy_json: str) -> None:
    """Make the work folder, or check that an existing one is this run's."""
    marker = work / "config.json"
    body = json.dumps({"config": json.loads(config_json), "policy": json.loads(policy_json)},
                      sort_keys=True)
    if marker.exists():
        if marker.read_text() != body:
            raise GraspBenchError(f"{work} holds another run (another policy or protocol); "
                                  "remove it or give another --out")
        return
    try:
        (work / "jobs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraspBenchError(f"cannot make the run's work folder {work} ({exc.strerror}); give "
                              "an --out FILE in a folder you can write") from None
    write_atomic(marker, body)


def read_result(path: str | Path) -> dict[str, Any]:
    """A loop result written by run_loop, checked enough to compare or enter."""
    path = Path(path)
    try:
        if not path.is_file():
            raise GraspBenchError(f"{path}: no such file (or not a regular file); give the "
                                  "--out FILE of a `grasp-bench declutter` run")
        if path.stat().st_size > MAX_RESULT_BYTES:
            raise GraspBenchError(f"{path}: {path.stat().st_size} bytes, over the "
                                  f"{MAX_RESULT_BYTES} a loop result can hold")
        data = json.loads(path.read_text(), parse_constant=_no_constant)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise GraspBenchError(f"{path}: not readable as JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise GraspBenchError(f"{path}: not a loop result (no format {FORMAT!r}); make one "
                              "with `grasp-bench declutter POLICY --out FILE`")
    if not isinstance(data.get("rounds"), list) or not data["rounds"]:
        raise GraspBenchError(f"{path}: a loop result without its rounds; run it again")
    for key, kind in (("model", str), ("task", str), ("kind", str), ("protocol_hash", str)):
        if not isinstance(data.get(key), kind):
            raise GraspBenchError(f"{path}: a loop result without a {key!r}; run it again")
    for i, r in enumerate(data["rounds"]):
        if not _round_ok(r):
            raise GraspBenchError(f"{path}: round {i} is malformed (it needs seed, round, "
                                  "successes, targets, end and attempts with success and fell); "
                                  "run it again")
    return data


def _round_ok(r: Any) -> bool:
    def count(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    return (isinstance(r, dict) and all(count(r.get(k)) for k in ("seed", "round", "successes",
                                                                    "targets"))
            and isinstance(r.get("end"), str) and isinstance(r.get("attempts"), list)
            and all(isinstance(a, dict) and isinstance(a.get("success"), bool)
                    and isinstance(a.get("fell"), list) for a in r["attempts"])
            and r["successes"] == sum(a["success"] for a in r["attempts"])
            and r["successes"] <= max(r["targets"], len(r["attempts"])))


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a result may hold")
