"""Checking a ``predictions.h5`` against its declared layout and the dataset split it answers,
before anything is scored: every cloud of the split answered exactly once, with exactly one
top (rank 0) grasp, values inside their ranges. A file that fails is refused with one line
that names the field, what was expected and what was found; nothing is dropped from the
denominator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import read_predictions
from grasp_bench.errors import GraspBenchError, SchemaError

#: The 2F-140's stroke: predicted widths must lie in [0, MAX_WIDTH] metres.
MAX_WIDTH = 0.14


def _ids(values: np.ndarray, limit: int = 5) -> str:
    shown = ", ".join(str(int(v)) for v in values[:limit])
    return shown + (f", ... ({len(values)} in all)" if len(values) > limit else "")


def validate_predictions(path: str | Path, attrs: dict[str, Any], split: str,
                         rows: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
    """The predictions' arrays and attributes, or a SchemaError saying what is wrong.

    The optional sets of fields (schema.PREDICTION_OPTIONAL) a file leaves out are absent
    from the arrays returned.

    Parameters
    ----------
    path : the predictions file.
    attrs : the dataset's root attributes (name, version, content hash).
    split : the split the file must answer.
    rows : (n,) int, the dataset rows (clouds) of that split.
    """
    path = Path(path)
    if not path.is_file():
        raise SchemaError(f"{path}: no such predictions file")
    if path.stat().st_size == 0:
        raise SchemaError(f"{path}: empty file; write it with the API's PredictionsBuilder")
    try:
        arrays, pattrs = read_predictions(path)
    except SchemaError as exc:
        said = str(exc) if str(exc).startswith(f"{path}: ") else f"{path}: {exc}"
        raise SchemaError(f"{said} (see docs/SCHEMA.md, predictions.h5)") from None
    except GraspBenchError as exc:
        raise SchemaError(f"{exc}; is it an HDF5 predictions file?") from None
    for key, mine in (("dataset_name", attrs["dataset_name"]),
                      ("dataset_version", attrs["dataset_version"]),
                      ("dataset_content_hash", attrs["content_hash"]), ("split", split)):
        if str(pattrs[key]) != str(mine):
            raise SchemaError(f"{path}: made for {key} {pattrs[key]!r}, this dataset and "
                              f"split have {mine!r}; predict the right file and split")
    _check_clouds(path, arrays["clouds"]["cloud_index"], split, rows)
    _check_values(path, arrays)
    _check_ranks(path, arrays, split, rows)
    cl = arrays["clouds"]
    if "predicted_class" in cl and ((cl["predicted_class"] < 0).any()
                                    or (cl["predicted_class"] >= len(CLASSES)).any()):
        raise SchemaError(f"{path}: clouds/predicted_class outside 0..{len(CLASSES) - 1}")
    return arrays, pattrs


def _check_clouds(path: Path, idx: np.ndarray, split: str, rows: np.ndarray) -> None:
    """Every cloud of the split answered, once."""
    if len(np.unique(idx)) != len(idx):
        raise SchemaError(f"{path}: clouds/cloud_index has duplicates")
    if set(idx.tolist()) != set(rows.tolist()):
        missing = np.array(sorted(set(rows.tolist()) - set(idx.tolist())))
        extra = np.array(sorted(set(idx.tolist()) - set(rows.tolist())))
        raise SchemaError(f"{path}: clouds/cloud_index must be exactly the {len(rows)} clouds "
                          f"of split {split} (missing [{_ids(missing)}], not in the split "
                          f"[{_ids(extra)}]); answer every cloud")


def _check_values(path: Path, arrays: dict[str, Any]) -> None:
    """Finite values; unit quaternions; widths within the stroke; fitness in [0, 1]."""
    cl, gr = arrays["clouds"], arrays["grasps"]
    for g, fields in arrays.items():
        for name, v in fields.items():
            if v.dtype.kind == "f" and not np.isfinite(v).all():
                raise SchemaError(f"{path}: {g}/{name} has NaN or infinite values")
    for where, q in (("clouds/point_quaternion", cl.get("point_quaternion")),
                     ("grasps/quaternion", gr["quaternion"])):
        if q is not None and len(q) and np.abs(np.linalg.norm(q, axis=-1) - 1).max() > 1e-3:
            raise SchemaError(f"{path}: {where} holds quaternions that are not unit length")
    for where, w in (("clouds/point_width", cl.get("point_width")),
                     ("grasps/width", gr["width"])):
        if w is not None and len(w) and (w.min() < 0 or w.max() > MAX_WIDTH + 1e-6):
            raise SchemaError(f"{path}: {where} outside the gripper's stroke 0-{MAX_WIDTH} m")
    fit = cl.get("point_fitness")
    if fit is not None and fit.size and (fit.min() < 0 or fit.max() > 1):
        raise SchemaError(f"{path}: clouds/point_fitness outside [0, 1] (found "
                          f"{float(fit.min()):.3g} to {float(fit.max()):.3g}); predict a "
                          "fitness in [0, 1]")


def _check_ranks(path: Path, arrays: dict[str, Any], split: str, rows: np.ndarray) -> None:
    """Grasps of answered clouds only; exactly one rank-0 grasp a cloud; no rank twice."""
    idx, gr = arrays["clouds"]["cloud_index"], arrays["grasps"]
    if not np.isin(gr["cloud_index"], idx).all():
        raise SchemaError(f"{path}: grasps/cloud_index names clouds the file does not answer")
    if len(gr["rank"]) and gr["rank"].min() < 0:
        raise SchemaError(f"{path}: grasps/rank must be 0 for a cloud's top grasp, then 1, 2, "
                          f"...; found {int(gr['rank'].min())}")
    top = gr["cloud_index"][gr["rank"] == 0]
    if len(np.unique(top)) != len(top):
        raise SchemaError(f"{path}: more than one grasp of rank 0 for a cloud")
    unanswered = np.setdiff1d(rows, top)
    if len(unanswered):
        raise SchemaError(f"{path}: no top grasp (rank 0) for {len(unanswered)} of the "
                          f"{len(rows)} clouds of split {split} (clouds [{_ids(unanswered)}]); "
                          "every cloud needs exactly one rank-0 grasp")
    pairs = gr["cloud_index"].astype(np.int64) * 65536 + gr["rank"].astype(np.int64)
    if len(np.unique(pairs)) != len(pairs):
        raise SchemaError(f"{path}: a cloud has two grasps of the same rank")
