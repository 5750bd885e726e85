"""What a dataset holds: provenance, counts per class and split, rates (``grasp-bench info``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES

if TYPE_CHECKING:
    pass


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
    if "rank" in gr and cl["grasping"].any():
        best = gr["rank"] == 0
        # Of the labelled clouds, how many have a best label that physics verified: held in
        # every robust execution, or at least once.
        out["best_verified_all"] = int((best & (gr["physics_robust"] >= 1.0)).sum())
        out["best_verified_some"] = int((best & (gr["physics_robust"] > 0)).sum())
    if usable is not None:
        out["captures_rendered"] = len(usable)
        out["captures_discarded"] = int(sum(not v for v in usable.values()))
    if wall is not None:
        out["wall_s"] = round(wall, 1)
    return out


def info(path: str | Path, arrays: Any = None, attrs: dict[str, Any] | None = None
         ) -> dict[str, Any]:
    """Provenance, counts and statistics of a dataset file (``arrays`` and ``attrs``: the
    file as already read, if it was)."""
    from grasp_bench.data.h5io import config_of, read

    if arrays is None or attrs is None:
        arrays, attrs = read(path, verify=True)
    prov = {k: attrs[k] for k in ("dataset_name", "dataset_version", "schema_version",
                                  "grasp_bench_version", "git_revision", "master_seed",
                                  "config_hash", "content_hash", "collision_mesh")}
    from grasp_bench.data.physics_inputs import dataset_physics

    prov.update(dataset_physics(path, arrays, attrs))  # an edited carried catalogue refused
    cfg = config_of(attrs)["generate"]
    return {"file": str(path), "provenance": prov, "generate": cfg, **summarise(arrays)}
