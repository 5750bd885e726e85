"""The scorer's physics: each cloud's ranked grasps executed on the true object in its true
pose, one job a cloud, on the runner of ``data/runner.py`` (in process, a local pool or Dask;
the results do not depend on which).

The top grasp is executed ``robust_k`` times (simulation/physics.py's robust trial): at its pose
(the nominal outcome) and at ``robust_k - 1`` poses under a seeded execution error. The seed is
keyed by the cloud's identity (dataset master seed, object, capture index), never by the file
scored, so every predictions file for a dataset meets the same execution errors and two files
are compared on equal terms. Ranks 1 .. precision_k - 1 are executed once each.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from grasp_bench.config import require
from grasp_bench.data.jobs import catalogue_at
from grasp_bench.seeds import seed_for

if TYPE_CHECKING:
    from grasp_bench.data.runner import Runner
    from grasp_bench.objects.catalogue import Catalogue


@dataclass(frozen=True)
class ScoreConfig:
    """How a predictions file is scored in physics."""

    physics: bool = True
    #: Executions of each top grasp for its robust success (the first at the pose itself).
    robust_k: int = 5
    #: The execution error of the others: uniform within this distance (m) ...
    position_error: float = 0.002
    #: ... and a turn about a random axis by up to this angle (degrees).
    rotation_error_deg: float = 2.0
    #: Ranks 0..precision_k-1 are executed once each for the precision of the top k.
    precision_k: int = 5

    def __post_init__(self) -> None:
        require(self.robust_k >= 1 and self.precision_k >= 1, "robust_k, precision_k >= 1")
        require(self.position_error >= 0 and self.rotation_error_deg >= 0,
                "execution errors must be >= 0")


class ScoredDataset(Protocol):
    """What the trials need of the dataset scored (an Evaluator has it): its arrays and root
    attributes as h5io.read gives them, and its path (for the catalogue it carries)."""

    dataset_path: Path
    arrays: dict[str, dict[str, np.ndarray]]
    attrs: dict[str, Any]


def cloud_job(args: tuple[str, str, list[list[float]], str, np.random.SeedSequence, str]
              ) -> tuple[int, dict[str, Any]]:
    """Execute one cloud's ranked grasps; returns (cloud row, its physics results).

    ``args``: catalogue root, object name, object pose (4 x 4 nested lists), the ranked
    grasps as JSON (a list of [position, quaternion, width] or null per rank), the cloud's
    seed sequence (keyed by its identity), and the ScoreConfig as JSON with the row.
    """
    from grasp_bench.simulation.robust import RobustConfig, robust_trial
    from grasp_bench.simulation.trial import grasp_trial

    root, name, pose_rows, grasps_json, seed, cfg_json = args
    cfg = json.loads(cfg_json)
    cat = catalogue_at(root)
    pose = np.asarray(pose_rows, dtype=np.float64)
    grasps = json.loads(grasps_json)
    rng = np.random.default_rng(seed)
    robust_cfg = RobustConfig(k=cfg["robust_k"], position_error=cfg["position_error"],
                              rotation_error=np.deg2rad(cfg["rotation_error_deg"]))
    out: dict[str, Any] = {}
    top = grasps[0]
    res = robust_trial(cat, name, pose, np.asarray(top[0]), np.asarray(top[1]), float(top[2]),
                       rng, robust=robust_cfg)
    nominal = res.trials[0]
    out["physics"] = bool(nominal.success)
    out["robust"] = round(float(res.fraction), 4)
    out["infeasible"] = nominal.infeasible
    held = [bool(nominal.success)]
    for g in grasps[1:]:
        if g is None:
            held.append(False)
            continue
        held.append(bool(grasp_trial(cat, name, pose, np.asarray(g[0]), np.asarray(g[1]),
                                     float(g[2])).success))
    out["precision"] = round(sum(held) / len(held), 4)
    out["ranks_held"] = held
    return int(cfg["row"]), out


def execute(ev: ScoredDataset, ranked: dict[int, list[Any]], cfg: ScoreConfig,
            catalogue: Catalogue | None, runner: Runner | None
            ) -> tuple[dict[int, dict[str, Any]], dict[str, str]]:
    """Physics results of every cloud of ``ranked`` (row -> grasps of rank 0..k-1), and
    what the trials read of the catalogue (data/physics_inputs: checked first)."""
    from dataclasses import asdict

    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.physics_inputs import physics_inputs
    from grasp_bench.data.runner import Runner

    cat = catalogue or catalogue_of(ev.attrs, dataset=ev.dataset_path)
    o = ev.arrays["objects"]
    # Checked once per dataset and catalogue: training validates every epoch (~0.3 s a check).
    checked = ev.__dict__.setdefault("_physics_inputs", {})
    key = str(cat.root)
    inputs = checked[key] = checked.get(key) or physics_inputs(cat, o)
    clouds = ev.arrays["clouds"]
    master = int(ev.attrs["master_seed"])
    jobs = []
    for r, grasps in ranked.items():
        name = o["name"][int(clouds["object_id"][r])].decode()
        seed = seed_for(master, name, int(clouds["capture_index"][r]), "score")
        payload = [None if g is None else [g[0].tolist(), g[1].tolist(), g[2]] for g in grasps]
        jobs.append((str(cat.root), name, clouds["object_pose"][r].tolist(), json.dumps(payload),
                     seed,
                     json.dumps({**asdict(cfg), "row": int(r)})))
    own = runner is None
    runner = runner or Runner()
    try:
        return dict(runner.map(cloud_job, jobs, "physics trials")), inputs
    finally:
        if own:
            runner.close()
