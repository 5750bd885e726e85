"""A leaderboard entry's spread over its training seeds: each seed's value and 95 % interval
beside the mean, and whether the seeds disagree (two seeds' intervals over clouds do not
overlap: the difference between them is more than the clouds' sampling explains)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from grasp_bench.errors import SchemaError


def seed_fields(values: Sequence[float], intervals: Sequence[Sequence[float]]
                ) -> dict[str, Any]:
    """The fields a metric of an entry of several seeds carries: ``per_seed`` (each seed's
    value, in the entry's seed order) and, when every seed has one, ``per_seed_ci95``."""
    out: dict[str, Any] = {"per_seed": [round(float(v), 4) for v in values]}
    if intervals and len(intervals) == len(values):
        out["per_seed_ci95"] = [[round(float(lo), 4), round(float(hi), 4)]
                                for lo, hi in intervals]
    return out


def disagree(metric: dict[str, Any] | None) -> bool:
    """Whether some two seeds' 95 % intervals over clouds do not overlap."""
    cis = (metric or {}).get("per_seed_ci95") or []
    return bool(cis) and max(lo for lo, _ in cis) > min(hi for _, hi in cis)


def spread_text(metric: dict[str, Any] | None, rate: bool) -> str | None:
    """The lowest and highest seed's value ("84.9–88.7 %"), or None for fewer than 2 seeds."""
    values = (metric or {}).get("per_seed") or []
    if len(values) < 2:
        return None
    scale, unit, digits = (100.0, " %", 1) if rate else (1.0, "", 2)
    return f"{scale * min(values):.{digits}f}–{scale * max(values):.{digits}f}{unit}"


def check_seed_fields(metric: dict[str, Any], seeds: int, where: str) -> None:
    """Raise SchemaError when a metric's per-seed fields do not fit its ``seeds`` seeds."""
    values = metric.get("per_seed")
    if values is not None and not (isinstance(values, list) and len(values) == seeds
                                   and all(isinstance(v, int | float) for v in values)):
        raise SchemaError(f"{where}.per_seed must be one number per seed ({seeds})")
    cis = metric.get("per_seed_ci95")
    if cis is not None and not (
            values is not None and isinstance(cis, list) and len(cis) == seeds
            and all(isinstance(c, list) and len(c) == 2 and all(isinstance(v, int | float)
                                                                 for v in c) and c[0] <= c[1]
                    for c in cis)):
        raise SchemaError(f"{where}.per_seed_ci95 must be one [low, high] per seed ({seeds}), "
                          "beside per_seed")
