"""The schema of a leaderboard entry (leaderboard.py makes, writes and shows them): its
metrics and their ranges, the names it may hold, and validate_entry, which every entry passes
when it is made, written or read."""

from __future__ import annotations

import math
import re
from typing import Any

from grasp_bench.errors import SchemaError
from grasp_bench.scoring.spread import check_seed_fields

#: Metrics of an entry, their labels, and whether they are rates (shown as %); the order is
#: the tables': the deciding ones first. Lower is better only for the rotation error.
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("physics_success", "physics success", True),
    ("robust_success", "robust success", True),
    ("classification", "classification", True),
    # In the loop (scoring/loop_scoring.py): successes / attempts, and the share of the
    # objects (declutter) or of the targets (target) lifted.
    ("grasp_success", "grasp success", True),
    ("declutter_rate", "declutter rate", True),
    ("target_rate", "target rate", True),
    ("fitness_accuracy", "fitness acc.", True),
    ("fitness_skill", "fitness skill", False),
    ("fitness_auc", "fitness AUC", False),
    ("rotation_error_deg", "rotation err. (deg)", False),
    ("rotation_skill", "rotation skill", False),
    ("collision_free", "collision-free", True),
    ("precision_at_5", "precision@5", True),
    # Clutter (scoring/scene_scoring.py): each layout's grasp success, and the share of top
    # grasps that moved another object.
    ("pile_success", "pile success", True),
    ("packed_success", "packed success", True),
    ("knocked", "knocked others", True),
)


#: The tables of the loop: one per task and layout (split), of the protocol's runs.
LOOP_SPLITS = ("declutter-pile", "declutter-packed", "target-pile", "target-packed")


#: The reference rows every table carries (scoring/references.py), in the order shown.
REFERENCE_MODELS = ("oracle", "heuristic", "constant", "random")


_HEX64 = re.compile(r"^[0-9a-f]{64}$")
_REQUIRED = {"model": str, "dataset": str, "split": str, "metrics": dict, "reported": bool}
_MEASURED = {"content_hash": str, "seeds": list, "parameters": int, "predictions_sha256": list,
             "command": str, "grasp_bench_version": str}


#: A model's or a preset's name: a token a table cell and a file name can hold as it is.
_TOKEN = re.compile(r"[A-Za-z0-9][A-Za-z0-9 ._+-]{0,63}")

#: What a metric may be beyond its rate bound: (low, high); rates are [0, 1].
_RANGES = {"rotation_error_deg": (0.0, 180.0), "fitness_auc": (0.0, 1.0),
           "fitness_skill": (-1e3, 1.0), "rotation_skill": (-1e3, 1.0)}



def _parse_spec(spec: str) -> tuple[str | None, str | None]:
    """The registry's NAME@VERSION rule; (None, None) where it does not hold."""
    from grasp_bench.errors import ConfigError
    from grasp_bench.publishing.registry import parse_spec

    try:
        return parse_spec(spec)
    except ConfigError:
        return None, None



def validate_entry(entry: Any, where: str = "entry") -> None:
    """Raise SchemaError naming the first thing wrong with a leaderboard entry."""
    if not isinstance(entry, dict):
        raise SchemaError(f"{where}: an entry is a JSON object")
    need = dict(_REQUIRED)
    if entry.get("reported") is True:
        need["source"] = str
    else:
        need.update(_MEASURED)
    for key, kind in need.items():
        if key not in entry:
            raise SchemaError(f"{where}: missing {key!r}")
        if not isinstance(entry[key], kind) or (kind is int and isinstance(entry[key], bool)):
            raise SchemaError(f"{where}: {key!r} must be of type {kind.__name__}")
    for key in ("model", "preset"):
        value = entry.get(key, "")
        if not isinstance(value, str) or ((value or key == "model") and not _TOKEN.fullmatch(
                value)):
            raise SchemaError(f"{where}: {key} {str(value)[:40]!r} must be 1-64 letters, "
                              "digits, spaces and . _ + - (starting with a letter or digit)")
    for key in ("notes", "source", "command"):
        if not isinstance(entry.get(key, ""), str) or len(entry.get(key, "")) > 4000:
            raise SchemaError(f"{where}: {key} must be text of at most 4000 characters")
    _, version = _parse_spec(entry["dataset"])
    if version is None:
        raise SchemaError(f"{where}: dataset must be NAME@MAJOR.MINOR.PATCH, not "
                          f"{entry['dataset']!r}")
    if entry["split"] not in ("train", "test", "novel", *LOOP_SPLITS):
        raise SchemaError(f"{where}: split must be train, test or novel (or a loop table's: "
                          f"{', '.join(LOOP_SPLITS)})")
    _check_metrics(entry["metrics"], where)
    plots = entry.get("plots", [])
    if not (isinstance(plots, list) and all(
            isinstance(p, str) and re.fullmatch(r"[A-Za-z0-9._/-]{1,200}", p)
            and not p.startswith("/") and "//" not in p for p in plots)):
        raise SchemaError(f"{where}: 'plots' must be a list of relative paths of letters, "
                          "digits and . _ - / (from the page's folder, e.g. "
                          "../docs/curves.png; no backslash, no scheme)")
    if not entry["reported"]:
        _check_measured(entry, where)


def _check_metrics(metrics: dict[str, Any], where: str) -> None:
    """Every metric known, each {mean, std, n} finite numbers within its range."""
    unknown = set(metrics) - {k for k, _, _ in METRICS}
    if unknown:
        raise SchemaError(f"{where}: unknown metrics {sorted(unknown)}")
    for key, _, rate in METRICS:
        m = metrics.get(key)
        if m is None:
            continue
        if not isinstance(m, dict) or not all(
                _finite(m.get(f)) or (f != "mean" and m.get(f) is None)
                for f in ("mean", "std", "n")):
            raise SchemaError(f"{where}: metrics.{key} must be {{mean, std, n}} finite numbers "
                              "(std and n may be null) or null")
        low, high = (0.0, 1.0) if rate else _RANGES.get(key, (-1e9, 1e9))
        if not low <= m["mean"] <= high:
            raise SchemaError(f"{where}: metrics.{key}.mean {m['mean']} is outside "
                              f"[{low:g}, {high:g}]")
        if m.get("std") is not None and m["std"] < 0:
            raise SchemaError(f"{where}: metrics.{key}.std is negative")
        ci = m.get("ci95")
        if ci is not None and not (isinstance(ci, list) and len(ci) == 2
                                   and all(_finite(v) and low <= v <= high for v in ci)
                                   and ci[0] <= ci[1]):
            raise SchemaError(f"{where}: metrics.{key}.ci95 must be [low, high] within "
                              f"[{low:g}, {high:g}] or absent")


def _check_measured(entry: dict[str, Any], where: str) -> None:
    """A measured row's hashes, seeds, checkpoints, kind and parameter count."""
    if not _HEX64.match(entry["content_hash"]):
        raise SchemaError(f"{where}: content_hash must be 64 hex digits")
    if not entry["seeds"] or len(entry["predictions_sha256"]) != len(entry["seeds"]):
        raise SchemaError(f"{where}: one predictions_sha256 per seed, and at least one seed")
    if not all(isinstance(h, str) and _HEX64.match(h) for h in entry["predictions_sha256"]):
        raise SchemaError(f"{where}: predictions_sha256 must be 64 hex digits each")
    for key, _, _ in METRICS:
        m = entry["metrics"].get(key)
        if m is not None and m.get("n") != len(entry["seeds"]):
            raise SchemaError(f"{where}: metrics.{key}.n must equal the number of seeds")
        if m is not None:
            check_seed_fields(m, len(entry["seeds"]), f"{where}: metrics.{key}")
    named = entry.get("checkpoint_sha256", [])
    # "" for a seed whose checkpoint was not kept (an entry made before checkpoints were)
    if not (isinstance(named, list) and all(isinstance(h, str) and (h == "" or _HEX64.match(h))
                                            for h in named)
            and (not named or (len(named) == len(entry["seeds"]) and any(named)))):
        raise SchemaError(f"{where}: checkpoint_sha256 must be one sha256 (64 hex digits, or "
                          "\"\" for one not kept) per seed, or absent")
    physics = entry.get("physics_sha256", "0" * 64)
    if not (isinstance(physics, str) and _HEX64.match(physics)):
        raise SchemaError(f"{where}: physics_sha256 must be 64 hex digits, or absent")
    if not isinstance(entry.get("shipped_protocol", False), bool):
        raise SchemaError(f"{where}: 'shipped_protocol' must be true or false")
    reference = entry.get("reference", False)
    if not isinstance(reference, bool):
        raise SchemaError(f"{where}: 'reference' must be true or false")
    if reference and entry["model"] not in REFERENCE_MODELS:
        raise SchemaError(f"{where}: a reference row is one of {', '.join(REFERENCE_MODELS)}, "
                          f"not {entry['model']!r}")
    if reference and named:
        raise SchemaError(f"{where}: a reference row has no checkpoint")
    if (entry["parameters"] < 0 or (entry["parameters"] == 0 and not reference)
            or not entry["command"].strip()):
        raise SchemaError(f"{where}: parameters must be > 0 (0 for a reference row) and "
                          "command not empty")


def _finite(v: Any) -> bool:
    """Whether ``v`` is a finite number (not a bool, NaN or infinity)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
