"""``grasp-bench verify``: regenerate sample clouds of a file from its recorded config and
compare them byte for byte."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.data.assemble import labels_kept
from grasp_bench.data.jobs import capture_job, job_file, job_id, label_job, load_job
from grasp_bench.logs import progress
from grasp_bench.simulation.physics import reset_kept_worlds

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


def verify(catalogue: Catalogue, path: str | Path, samples: int, seed: int = 0
           ) -> dict[str, Any]:
    """Regenerate ``samples`` random clouds (and their grasps) of a file from its recorded
    config and compare them field by field; returns the mismatches by sample."""
    import tempfile

    from grasp_bench.data.h5io import read

    arrays, attrs = read(path, verify=True)  # a changed byte anywhere fails before sampling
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
            jid = job_id(name, index)
            reset_kept_worlds()  # as the runner starts every job
            capture_job((*base, jid))
            c = load_job(job_file(work, "capture", name, index))
            bad = [f for f, k in (("points", "points"), ("normals", "normals"),
                                  ("object_pose", "object_pose"), ("camera_pose", "camera_pose"),
                                  ("centre", "centre"), ("scale", "scale"))
                   if k not in c or np.asarray(c[k], cl[f].dtype).tobytes() != cl[f][r].tobytes()]
            if bool(c["filled"]) != bool(cl["filled"][r]):
                bad.append("filled")
            if cl["grasping"][r] and not bad:
                label_job((*base, jid))
                lab = load_job(job_file(work, "label", name, index))
                s, n = int(cl["grasp_offset"][r]), int(cl["grasp_count"][r])
                # kept: the labeller's, or held in every execution (the stored physics,
                # which this check does not re-run; data/assemble.add_grasps).
                robust = gr["physics_robust"][s:s + n] if n == len(lab["kept"]) else 0.0
                lab = {**lab, "kept": labels_kept(lab["kept"], robust, lab["colliding"])}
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
