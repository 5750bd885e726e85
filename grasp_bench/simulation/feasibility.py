"""What a grasp trial works out before it simulates: whether an arm could execute the grasp
at all (nothing below the table, nothing starting inside the object), the plan of the
simulated part (where a fingertip grasp is pressed onto the table, the free parts of the
approach and the close, where the table stops the closing fingers), and the per-object
models (inertia, collision scene) that trials reuse."""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.objects.mass import mesh_inertia
from grasp_bench.simulation.collision import CollisionScene
from grasp_bench.simulation.gripper import LEFT, RIGHT, GripperConfig, box_corners, world_boxes
from grasp_bench.simulation.trial_config import GraspTrialConfig
from grasp_bench.transforms import quat_to_matrix

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue, ObjectEntry

__all__ = ["ObjectModel", "TrialPlan", "clear_object_models", "infeasible_reason",
           "lowest_corner", "object_model", "opening_width", "plan_trial", "trial_feasibility"]


@dataclass(frozen=True)
class ObjectModel:
    """What trials of one object reuse: its entry, collision file, inertia and a collision
    scene of its true mesh in the object frame."""

    entry: ObjectEntry
    #: The convex decomposition pybullet loads.
    collision_file: str
    #: (principal moments (3,) kg m^2, principal axes (3, 3) as columns), object frame.
    inertia: tuple[np.ndarray, np.ndarray]
    #: CollisionScene of the true mesh, object frame.
    scene: Any
    #: The largest distance (m) of a mesh vertex from the centre of mass.
    radius: float


#: Loaded object models, newest last: a load costs more than a whole fast trial, and a few
#: dozen objects fit easily in memory.
_MODELS: OrderedDict[tuple[str, ...], ObjectModel] = OrderedDict()
_MODELS_MAX = 32


def object_model(catalogue: Catalogue, name: str) -> ObjectModel:
    """The cached model of object ``name`` (keyed by its files' sha256, so an edited
    catalogue is reloaded)."""
    entry = catalogue.entry(name)
    key = (str(catalogue.root), name, entry.sha256, entry.collision_sha256)
    model = _MODELS.get(key)
    if model is not None:
        _MODELS.move_to_end(key)
        return model
    mesh = catalogue.mesh(name)
    scene = CollisionScene(np.asarray(mesh.vertices), np.asarray(mesh.faces), table=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    radius = float(np.linalg.norm(v - np.asarray(entry.center_mass), axis=1).max())
    model = ObjectModel(entry, str(catalogue.collision_path(name)),
                        mesh_inertia(mesh, entry.mass, entry.shell), scene, radius)
    _MODELS[key] = model
    while len(_MODELS) > _MODELS_MAX:
        _MODELS.popitem(last=False)
    return model


def clear_object_models() -> None:
    """Forget every cached object model (the next trial of each object loads it again)."""
    _MODELS.clear()


def opening_width(width: float, g: GripperConfig, cfg: GraspTrialConfig) -> float:
    """The opening (m) of the gripper at the pre-grasp: the grasp's ``width`` (m) plus
    ``cfg.open_margin``, capped at the stroke."""
    return min(float(width) + cfg.open_margin, g.max_width)


def _boxes_in_object(object_pose: np.ndarray, centres: np.ndarray, rot: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """World boxes (centres (..., 3, 3), rotations (..., 3, 3)) in the object frame."""
    r_o, t_o = object_pose[:3, :3], object_pose[:3, 3]
    return (centres - t_o) @ r_o, np.swapaxes(r_o, -1, -2) @ rot


def lowest_corner(position: np.ndarray, quaternion: np.ndarray, width: float,
                  open_width: float, g: GripperConfig) -> float:
    """Lowest z (m, world) of the gripper's box corners at the grasp pose (opened to
    ``width``) and at the pre-grasp (opened to ``open_width``); between them the corners
    move linearly.

    Parameters
    ----------
    position : (3,) float64, m, world frame
        The grasp frame's origin.
    quaternion : (4,) float64, (w, x, y, z)
        The grasp frame's rotation.
    width, open_width : float, m
        The opening at the grasp pose and at the pre-grasp.
    g : GripperConfig
    """
    pre = position - quat_to_matrix(quaternion)[:, 0] * g.pregrasp_offset
    return min(float(box_corners(*world_boxes(p, quaternion, w, g))[..., 2].min())
               for p, w in ((position, width), (pre, open_width)))


def infeasible_reason(model: ObjectModel, object_pose: np.ndarray, position: np.ndarray,
                      quaternion: np.ndarray, width: float, open_width: float,
                      g: GripperConfig, tolerance: float) -> str:
    """Why no arm could execute a grasp: "table" (a gripper box more than ``tolerance`` (m)
    below the table top at the grasp pose or at the pre-grasp), "start" (the gripper opened
    to ``open_width`` already inside the object at the pre-grasp) or "" (it could).

    ``object_pose`` (4, 4) float64 places the object frame in the world; the grasp
    (``position`` (3,) m world, ``quaternion`` (4,) w first, ``width`` m) as for
    lowest_corner.
    """
    if lowest_corner(position, quaternion, width, open_width, g) < -tolerance:
        return "table"
    pre = position - quat_to_matrix(quaternion)[:, 0] * g.pregrasp_offset
    c, r, h = world_boxes(pre[None], quaternion[None], np.array([open_width]), g)
    c, r = _boxes_in_object(object_pose, c, r)
    return "start" if model.scene.collide(c, r, h).any() else ""


def trial_feasibility(catalogue: Catalogue, name: str, object_pose: np.ndarray,
                      position: np.ndarray, quaternion: np.ndarray, width: float,
                      gripper: GripperConfig | None = None,
                      cfg: GraspTrialConfig | None = None) -> str:
    """Why grasp_trial would not simulate a grasp: "table", "start" or "" when it would (see
    infeasible_reason; arguments as for grasp_trial)."""
    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    open_w = opening_width(width, g, cfg)
    return infeasible_reason(object_model(catalogue, name), np.asarray(object_pose, np.float64),
                             np.asarray(position, np.float64),
                             np.asarray(quaternion, np.float64), float(width), open_w, g,
                             cfg.table_tolerance)


@dataclass(frozen=True, eq=False)
class TrialPlan:
    """Where the simulated part of a trial starts and what stops its fingers: the geometry
    plan_trial works out before any simulation."""

    #: (3,) float64, m, world: the grasp frame's origin as executed (a fingertip grasp
    #: pressed onto the table, see GraspTrialConfig.tip_snap).
    position: np.ndarray
    #: (4,) float64, (w, x, y, z): the grasp frame's rotation.
    quaternion: np.ndarray
    #: (3, 3) float64: the same rotation as a matrix (column 0 the approach direction).
    rotation: np.ndarray
    #: The opening (m) at the start (opening_width).
    open_width: float
    #: How far (m) the gripper moves along the approach in the simulation.
    travel: float
    #: How far (m) each finger is closed before the simulated close starts (its free travel).
    pre_close: float
    #: (3,) float64, m, world: the grasp frame's origin where the simulation starts.
    start: np.ndarray
    #: How far (m) the fingers can close at the start before one reaches the table stop, and
    #: how much further per metre of lift (inf and 0 when neither closes downwards).
    table_stop: float
    table_stop_rate: float


def plan_trial(model: ObjectModel, object_pose: np.ndarray, position: np.ndarray,
               quaternion: np.ndarray, width: float, open_width: float, g: GripperConfig,
               cfg: GraspTrialConfig) -> TrialPlan:
    """The plan of a feasible grasp's simulated part (see TrialPlan; arguments as for
    infeasible_reason): the fingertip snap, then with ``cfg.skip_free_approach`` the free
    part of the approach skipped, and with ``cfg.skip_free_close`` too (when the whole
    approach is free) the fingers' free travel; then the table stop at the start."""
    rot = quat_to_matrix(quaternion)
    position = _snap_to_table(model, object_pose, position, quaternion, rot, width, open_width,
                              g, cfg)
    travel = float(g.pregrasp_offset)
    if cfg.skip_free_approach:
        free = _free_approach(model, object_pose, position, quaternion, open_width, g)
        travel = min(travel, max(0.0, g.pregrasp_offset - free + cfg.approach_clearance))
    pre_close = 0.0
    if cfg.skip_free_approach and cfg.skip_free_close and travel <= cfg.approach_clearance:
        # The object is untouched until the fingers close: skip their free travel too.
        pre_close = max(0.0, _free_close(model, object_pose, position, quaternion, open_width,
                                         g) - cfg.approach_clearance)
    start = position - rot[:, 0] * travel
    stop, rate = _table_stop(start, quaternion, rot, open_width, g, cfg.table_sink)
    return TrialPlan(position, quaternion, rot, open_width, travel, pre_close, start, stop, rate)


def _free_approach(model: ObjectModel, object_pose: np.ndarray, position: np.ndarray,
                   quaternion: np.ndarray, open_width: float, g: GripperConfig) -> float:
    """How far (m) the open gripper can move from the pre-grasp towards the grasp pose before
    it touches the object, to 0.5 mm (the whole pregrasp_offset when it never does).

    The boxes move along their own x axis, so the volume a box sweeps over a travel ``s`` is
    the box lengthened by ``s``: one exact collision query per bisection step.
    """
    rot = quat_to_matrix(quaternion)
    x = rot[:, 0]
    pre = position - x * g.pregrasp_offset
    c0, r, h0 = world_boxes(pre[None], quaternion[None], np.array([open_width]), g)

    def hits(s: float) -> bool:
        c = c0 + x * (s / 2)
        h = h0.copy()
        h[..., 0] += s / 2
        cc, rr = _boxes_in_object(object_pose, c, r)
        return bool(model.scene.collide(cc, rr, h).any())

    return _bisect(hits, float(g.pregrasp_offset))


def _bisect(hits: Any, total: float, tol: float = 0.0005) -> float:
    """The largest travel in [0, total] (m, to ``tol``) for which ``hits(travel)`` is False,
    ``hits`` being monotone (a longer sweep contains a shorter one)."""
    if not hits(total):
        return total
    lo, hi = 0.0, total
    while hi - lo > tol:
        mid = (lo + hi) / 2
        if hits(mid):
            hi = mid
        else:
            lo = mid
    return lo


def _free_close(model: ObjectModel, object_pose: np.ndarray, position: np.ndarray,
                quaternion: np.ndarray, open_width: float, g: GripperConfig) -> float:
    """How far (m) each finger can close from ``open_width`` at the grasp pose before a finger
    box touches the object, to 0.5 mm (open_width / 2 when neither ever does).

    As for the approach: a finger moves along its own y axis, so its swept volume is the box
    lengthened inwards, and both fingers move together (the gear).
    """
    c0, r, h0 = world_boxes(position[None], quaternion[None], np.array([open_width]), g)
    c0, r, h0 = c0[:, :2], r, h0[:, :2]  # the fingers; the palm does not move
    y = quat_to_matrix(quaternion)[:, 1]

    def hits(s: float) -> bool:
        c = c0.copy()
        c[:, LEFT] += y * (s / 2)
        c[:, RIGHT] -= y * (s / 2)
        h = h0.copy()
        h[..., 1] += s / 2
        cc, rr = _boxes_in_object(object_pose, c, r)
        return bool(model.scene.collide(cc, rr, h).any())

    return _bisect(hits, open_width / 2)


def _table_stop(position: np.ndarray, quaternion: np.ndarray, rot: np.ndarray,
                open_width: float, g: GripperConfig, sink: float) -> tuple[float, float]:
    """How far (m) the fingers can close from the opening ``open_width`` before a finger box
    reaches ``sink`` (m) below the table top, and how much further per metre the gripper is
    lifted: (travel, travel per metre of lift); (inf, 0) when neither finger closes
    downwards.

    A finger closing downwards stops on the table: the arm holds the gripper rigidly, so the
    table cannot push it up, and the finger cannot slide into the table. The trial makes that
    an exact joint stop (both fingers, as the linkage couples them) and leaves the table out
    of the gripper's contacts, which opened the fingers or dragged the pads on the table
    (docs/PHYSICS_TRIAL.md#why-the-measurements).
    """
    corners = box_corners(*world_boxes(position, quaternion, open_width, g))
    # The left finger (box 0) closes along +y, the right one along -y: one of them sinks.
    for box, sinks in ((0, -float(rot[2, 1])), (1, float(rot[2, 1]))):
        if sinks > 1e-9:
            low = float(corners[box, :, 2].min())
            # A finger that starts below the table top (a fingertip grasp pressed on it, or
            # a pose within table_tolerance) may sink ``sink`` further.
            return (low - min(0.0, low) + sink) / sinks, 1.0 / sinks
    return math.inf, 0.0


def _snap_to_table(model: ObjectModel, object_pose: np.ndarray, position: np.ndarray,
                   quaternion: np.ndarray, rot: np.ndarray, width: float, open_width: float,
                   g: GripperConfig, cfg: GraspTrialConfig) -> np.ndarray:
    """The grasp position a fingertip grasp is executed at (see GraspTrialConfig.tip_snap):
    moved on along its approach until its lowest box corner is ``tip_depth`` below the
    table top, unless the gripper (at the grasp's width or opened) would then reach into
    the object (a finger inside a bowl, over its bottom).

    Without it, whether a fork's thin edge slipped under a fingertip 0.75 mm above the table
    changed with the pose by a tenth of a millimetre (docs/PHYSICS_TRIAL.md#step-by-step).
    """
    down = -float(rot[2, 0])
    if cfg.tip_snap <= 0 or down < 0.1:
        return position
    low = float(box_corners(*world_boxes(position, quaternion, width, g))[..., 2].min())
    if not -cfg.table_tolerance <= low <= cfg.tip_snap:
        return position
    snapped = position + rot[:, 0] * ((low + cfg.tip_depth) / down)
    c, r, h = world_boxes(np.stack([snapped, snapped]), np.stack([quaternion, quaternion]),
                          np.array([width, open_width]), g)
    c, r = _boxes_in_object(object_pose, c, r)
    return position if model.scene.collide(c, r, h).any() else snapped
