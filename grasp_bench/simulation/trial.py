"""The grasp trial, the referee of the benchmark: a grasp executed on the true object in
pybullet (approach, close under a force limit, lift, hold) and judged held or dropped. It
verifies the labels and scores every model; docs/PHYSICS_TRIAL.md says what it does step by
step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.simulation.feasibility import (
    infeasible_reason,
    object_model,
    opening_width,
    plan_trial,
)
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.simulation.rig import TrialRig
from grasp_bench.simulation.trial_config import REFERENCE_TRIAL, GraspTrialConfig

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue

__all__ = ["REFERENCE_TRIAL", "GraspTrial", "GraspTrialConfig", "grasp_trial"]


@dataclass(frozen=True)
class GraspTrial:
    """Outcome of one executed grasp: success, how high the object ended above where it lay,
    and whether it touched each finger at the end."""

    success: bool
    #: How high (m) the object's centre of mass ended above where it lay.
    lift: float
    left_contact: bool
    right_contact: bool
    #: Why it failed before any simulation: "" (it was executed), "table" (the gripper at the
    #: pre-grasp or the grasp pose reaches below the table top) or "start" (the gripper at
    #: the pre-grasp already intersects the object). Neither can be executed by an arm.
    infeasible: str = ""


def grasp_trial(catalogue: Catalogue, name: str, object_pose: np.ndarray,
                position: np.ndarray, quaternion: np.ndarray, width: float,
                gripper: Any = None, cfg: GraspTrialConfig | None = None,
                time_step: float | None = None, trace: list[dict[str, Any]] | None = None,
                ) -> GraspTrial:
    """Execute one grasp on the true object lying at ``object_pose`` (4, 4) on the table.

    Parameters
    ----------
    catalogue, name
        The object.
    object_pose
        (4, 4) float64 pose of the object frame in the world, as it lies at rest.
    position, quaternion, width
        The grasp: frame origin (3,) m (world), rotation (4,) (w, x, y, z), opening (m).
    gripper
        GripperConfig (default: the 2F-140's).
    cfg
        How it is executed (default: GraspTrialConfig(), the fast trial).
    time_step
        Overrides ``cfg.time_step`` (s) when given.
    trace
        When a list, one dict is appended per simulated step of the close phase (phase
        "closing"), one about every 10 ms of the lift and hold ("lifting", "holding") and one
        at the end of each phase ("approach", "close", "lift", "hold"): the object's centre
        of mass and the grasp frame origin (world, m), the object's and the grasp frame's
        (4, 4) poses, the finger joints (m), the gap between the pads (m) and the counts of
        contact points touching the palm, left and right finger.

    Returns
    -------
    GraspTrial
        Success: the object rose by ``cfg.min_lift`` and still touches both fingers.

    The gripper: the three boxes of gripper.py on a gantry fixed to the world (translations
    along world x, y, z and a turn about the vertical, each a stiff position motor: an arm's
    wrist, which contacts cannot push off its path), the fingers on prismatic joints coupled
    by a gear and closed by one velocity motor at ``close_speed`` under the grip force of
    GripperConfig; a finger closing towards the table stops on it, and no contact can push
    the fingers open. It starts at the pre-grasp, opened a little wider than the grasp (with
    ``skip_free_approach``, as near the object as the geometry proves free), moves along the
    grasp's x axis to the grasp pose (fingertip grasps: pressed onto the table, see
    ``tip_snap``), closes, lifts ``lift_height`` at ``lift_acceleration``, and holds while
    shaken. docs/PHYSICS_TRIAL.md describes each step and the measurements behind it.
    Deterministic: the same inputs give the same outcome bit for bit, whatever ran before in
    the process (the world is emptied between trials; test_physics checks it).

    A grasp that no arm could execute fails without being simulated (``infeasible`` says why):
    the gripper at the pre-grasp or at the grasp pose below the table top (by more than
    ``cfg.table_tolerance``), or the gripper at the pre-grasp already inside the object.
    Simulating those would start the bodies interpenetrating, and Bullet's push-out can fling
    an object upwards into the fingers: a "success" no robot could reproduce.
    """
    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    dt = float(time_step if time_step is not None else cfg.time_step)
    model = object_model(catalogue, name)
    object_pose = np.asarray(object_pose, dtype=np.float64)
    quat = np.asarray(quaternion, dtype=np.float64)
    grasp_pos = np.asarray(position, dtype=np.float64)
    open_w = opening_width(width, g, cfg)
    why = infeasible_reason(model, object_pose, grasp_pos, quat, float(width), open_w, g,
                            cfg.table_tolerance)
    if why:
        return GraspTrial(False, 0.0, False, False, why)
    plan = plan_trial(model, object_pose, grasp_pos, quat, float(width), open_w, g, cfg)
    rig = TrialRig(model, plan, g, cfg, dt, trace)  # this process's world, emptied
    rig.place_object(object_pose)
    lift, left, right = rig.execute()
    return GraspTrial(bool(lift >= cfg.min_lift and left and right), lift, left, right)
