"""The grasp trial in a clutter scene: one grasp executed with every object of the scene on
the table (simulation/trial.py's rig, approach, close, lift and hold), judged by which object
ended lifted and held.

The grasped object is the one whose true surface is nearest the grasp centre (the middle of
the gap between the pads): the trial plans and watches that one as grasp_trial does, with its
neighbours as further bodies. Feasibility and the planned start see the whole scene: the
gripper at the pre-grasp inside any object is infeasible ("start"), and the free part of the
approach skipped is free of every object. Success: the grasped object rose ``min_lift`` and
touches both fingers at the end; a neighbour may move. ``disturbed`` counts the other objects
whose centre of mass moved more than ``DISTURBED`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.errors import ConfigError
from grasp_bench.simulation.collision import CollisionScene, merge_meshes
from grasp_bench.simulation.feasibility import (
    ObjectModel,
    infeasible_reason,
    object_model,
    opening_width,
    plan_trial,
)
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.simulation.rig import TrialRig
from grasp_bench.simulation.robust import RobustConfig, execution_poses
from grasp_bench.simulation.trial_config import GraspTrialConfig

if TYPE_CHECKING:
    from collections.abc import Sequence

    from grasp_bench.objects.catalogue import Catalogue

#: A neighbour whose centre of mass moved more than this (m) was disturbed by the grasp.
DISTURBED = 0.01


@dataclass(frozen=True)
class SceneTrial:
    """Outcome of one grasp in a scene: which object it was aimed at (``grasped``, an index
    into the scene's objects), whether that one was lifted and held, how high it rose, how
    many others it moved, and why it was not simulated (``infeasible``: "", "table" or
    "start", as grasp_trial). ``poses`` (n, 4, 4): every object's pose at the end, held
    or lying (the scene's own where it was not simulated), for the loop's next layout."""

    success: bool
    grasped: int
    lift: float
    disturbed: int
    infeasible: str = ""
    poses: np.ndarray | None = field(default=None, compare=False, repr=False)


class SceneModel:
    """What the trials of one scene reuse: each object's model and pose, and a collision
    scene of all their true meshes in the world frame."""

    def __init__(self, catalogue: Catalogue, names: Sequence[str], poses: np.ndarray):
        if len(names) == 0 or len(names) != len(poses):
            raise ConfigError(f"a scene needs one pose per object: {len(names)} names, "
                              f"{len(poses)} poses")
        self.names = list(names)
        self.poses = np.asarray(poses, dtype=np.float64)
        self.models = [object_model(catalogue, n) for n in self.names]
        self.vertices, self.faces, self.owner = merge_meshes(
            [catalogue.posed_mesh(n, p) for n, p in zip(self.names, self.poses, strict=True)])
        self.collision = CollisionScene(self.vertices, self.faces, table=False)
        self._surfaces: Any = None

    def nearest(self, point: np.ndarray) -> int:
        """The object whose true surface is nearest ``point`` (3,) (Open3D's distance query
        on each mesh: a vertex count says nothing of a flat face's extent)."""
        import importlib

        o3d: Any = importlib.import_module("open3d")
        if self._surfaces is None:
            self._surfaces = []
            for i in range(len(self.names)):
                faces = self.faces[self.owner[self.faces[:, 0]] == i]
                rc = o3d.t.geometry.RaycastingScene()
                rc.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                 o3d.core.Tensor(faces.astype(np.uint32)))
                self._surfaces.append(rc)
        q = o3d.core.Tensor(np.asarray(point, dtype=np.float32).reshape(1, 3))
        return int(np.argmin([float(rc.compute_distance(q).numpy()[0])
                              for rc in self._surfaces]))

    def planning_model(self, i: int) -> ObjectModel:
        """Object ``i``'s model with the whole scene's collision geometry (world frame, so
        its pose for planning is the identity)."""
        return replace(self.models[i], scene=self.collision)


def scene_trial(scene: SceneModel, position: np.ndarray,
                quaternion: np.ndarray, width: float, *, target: int | None = None,
                gripper: GripperConfig | None = None, cfg: GraspTrialConfig | None = None
                ) -> SceneTrial:
    """Execute one grasp (``position`` (3,) m world, ``quaternion`` (4,) w first, ``width``
    m) in ``scene``. With ``target`` (an object index), only lifting that object counts."""
    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    pos = np.asarray(position, dtype=np.float64)
    quat = np.asarray(quaternion, dtype=np.float64)
    grasped = scene.nearest(pos)
    open_w = opening_width(width, g, cfg)
    plan_model = scene.planning_model(grasped)
    eye = np.eye(4)
    why = infeasible_reason(plan_model, eye, pos, quat, float(width), open_w, g,
                            cfg.table_tolerance)
    if why:
        return SceneTrial(False, grasped, 0.0, 0, why, scene.poses.copy())
    plan = plan_trial(plan_model, eye, pos, quat, float(width), open_w, g, cfg)
    rig = TrialRig(scene.models[grasped], plan, g, cfg, float(cfg.time_step))
    rig.may_decide = False  # the loop lays out the next round from every pose at the end
    rig.place_object(scene.poses[grasped])
    others = {i: rig.spawn(m, scene.poses[i]) for i, m in enumerate(scene.models)
              if i != grasped}
    p, c = rig.p, rig.c
    start = {i: np.asarray(p.getBasePositionAndOrientation(b, physicsClientId=c)[0])
             for i, b in others.items()}
    lift, left, right = rig.execute()
    moved = sum(
        float(np.linalg.norm(np.asarray(p.getBasePositionAndOrientation(
            b, physicsClientId=c)[0]) - start[i])) > DISTURBED
        for i, b in others.items())
    held = bool(lift >= cfg.min_lift and left and right)
    if target is not None and grasped != target:
        held = False
    bodies = {**others, grasped: rig.obj}
    poses = np.stack([rig.sim.object_pose(bodies[i]) for i in range(len(scene.models))])
    return SceneTrial(held, grasped, float(lift), int(moved), "", poses)


def robust_scene_trial(scene: SceneModel, position: np.ndarray, quaternion: np.ndarray,
                       width: float, rng: np.random.Generator, *,
                       robust: RobustConfig | None = None, target: int | None = None,
                       gripper: GripperConfig | None = None, cfg: GraspTrialConfig | None = None
                       ) -> tuple[float, tuple[SceneTrial, ...]]:
    """A grasp executed ``robust.k`` times in ``scene``, at its pose and under the seeded
    execution errors of robust_trial (the same poses for the same Generator); returns the
    fraction held and each execution's outcome (row 0 at the grasp's own pose)."""
    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    positions, quats = execution_poses(position, quaternion, width, rng, robust, g, cfg)
    trials = tuple(scene_trial(scene, positions[i], quats[i], width, target=target,
                               gripper=g, cfg=cfg) for i in range(len(positions)))
    return sum(t.success for t in trials) / len(trials), trials
