"""An independent second grasp trial, for the tests only: a referee for the referee.

``grasp_bench.simulation.trial.grasp_trial`` decides which grasps "hold". This module decides
the same question with a trial built another way, so that the two can be cross-checked
(``tests/test_independent_trial.py``, ``benchmarks/trial_agreement.py``). It shares nothing
with the project's trial but the catalogue (mass, friction, the true mesh and its
convex-decomposition OBJ) and the gripper's dimensions (``GripperConfig`` values); the bodies,
the drive, the feasibility checks and the judge are all written here.

How it differs from the project's trial
---------------------------------------
* The gripper is a **fixed-base articulated robot** loaded from a URDF written here
  (``useFixedBase=True``), not a free-floating body dragged by a constraint. The static
  anchor (the base) sits at the pre-grasp pose with the grasp frame's axes; the chain is

  ``anchor --lift (prismatic, world z)--> carriage --approach (prismatic, grasp x)--> palm``
  ``palm --left (prismatic, -y)--> left finger``,  ``palm --right (prismatic, +y)--> right``

  The lift joint comes first so that the lift is straight up whatever the grasp's
  orientation (its axis is world z written in the anchor's frame). Every joint is driven by
  its own position motor; the arm joints follow minimum-jerk trajectories (a real arm
  accelerates smoothly; a linear ramp starts with an infinite acceleration).
* The fingers are **independent**: each has its own motor, target "zero gap", force limit
  ``GripperConfig.grip_force`` *per finger* and no gear between them. 60 N per finger is the
  2F-140's rated grip force as Robotiq defines it (the force each pad applies); with the
  object between the pads the two motors balance, so the object is squeezed with 60 N from
  each side. A finger that touches first pushes the object towards the other one until both
  touch; nothing forces the two to stay symmetric.
* The finger joint coordinate is the half gap (pad face to the grasp centre, metres), with
  joint limits [0, max_width / 2], so fingers can neither cross nor over-open.
* The table is a thick static box whose top is z = 0 (not a plane).
* The object's body frame is its centre of mass with principal axes (the collision shape is
  offset into that frame), so the simulator's base pose is directly the centre of mass.
* "Touching" needs a contact point within ``touch_distance`` (1 mm), not merely a point in
  Bullet's contact manifold (which also keeps points that have come apart, until they pass
  its breaking threshold).

Choices (see ``TrialSettings``), with what each changed on the 208 grasps that
``benchmarks/trial_agreement.py`` samples from the small dataset: 1 ms time step (a step
then moves a closing finger 0.1 mm; 2 ms changed 3 outcomes, all with the fingertips at the
table); collision margin 0.1 mm on the object (a convex hull grows by its margin, so it is
kept small against the thinnest objects: cutlery is 2.4 mm thick, and 0.5 mm, 40 % of that,
changed 8 outcomes, all grasps with the fingertips at the table; resting objects of the
small dataset stay as still at 0.1 mm as at 0.2 or 0.5 mm); no shake while holding (a 1 cm
vertical shake at 2 Hz changed 1 outcome, a hammer that slipped to a lift of about 0.10 m
either way); the gripper's boxes keep the 1 mm margin of pybullet's URDF importer, which
Bullet takes from inside a box (outer sizes exact, edges rounded with a 1 mm radius, like a
real pad's fillet; pybullet 3.2.7's changeDynamics does not reach a child link's margin,
measured); pad friction 1.0 and pad spinning/rolling friction 0 so that Bullet's combination
rules leave each pad contact the catalogue's own friction, rolling and spinning values;
table friction 1.0 likewise. The fingers do not back-drive (see
``TrialSettings.self_locking``; letting them back-drive changed 1 outcome, the same hammer).

Grasps that no arm could execute fail without simulation (``unreachable``): any gripper box
more than 1 mm below the table top at the pre-grasp or at the grasp pose, the fingers opened
as they travel (width + 1 cm, capped at the stroke: that is the gripper's shape during the
approach, so it is also the lowest it gets), or the opened gripper at the pre-grasp
intersecting the object (python-fcl triangle/box tests plus a point-in-mesh test of the box
centres and corners, so a box wholly inside the object counts too).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.simulation.physics import pybullet_module

#: Finger names in the order of their joints.
FINGERS = ("left", "right")


@dataclass(frozen=True)
class TrialSettings:
    """How the independent trial runs. Lengths in m, times in s, forces in N, masses in kg.

    The phases: ``settle_time`` with the gripper waiting at the pre-grasp (the object finds
    its rest under this simulator's margins), the approach along the grasp's x axis in
    ``approach_time``, the close (fingers at ``close_speed`` each, for ``close_time``), the lift
    of ``lift_height`` in ``lift_time``, then the hold for ``hold_time`` (with a vertical
    shake of ``shake_amplitude`` at ``shake_hz`` when the amplitude is > 0).
    """

    time_step: float = 1e-3
    solver_iterations: int = 100
    #: Contact ERP (fraction of a penetration removed per step); None: Bullet's default.
    contact_erp: float | None = None
    settle_time: float = 0.1
    approach_time: float = 1.0
    close_speed: float = 0.1
    close_time: float = 1.0
    lift_height: float = 0.20
    lift_time: float = 1.5
    #: "min_jerk" (an arm's smooth start and stop) or "linear" (constant speed: the velocity
    #: jumps at the start, a jerk no arm makes; kept to measure how much outcomes hinge on it).
    lift_profile: str = "min_jerk"
    hold_time: float = 1.0
    shake_amplitude: float = 0.0
    shake_hz: float = 2.0
    #: Force limit of each finger's motor; None: GripperConfig.grip_force (per finger).
    grip_force: float | None = None
    #: The 2F-140 drives its fingers through a lead screw (Robotiq's manual: transmission screw
    #: and nut), which does not back-drive: the motor's current limit bounds how hard the
    #: fingers close, and once stopped on an object a load does not push them open. Modelled
    #: as a ratchet on each finger's opening limit, ``backlash`` (m) behind the finger.
    self_locking: bool = True
    backlash: float = 1e-4
    #: Force limit of the lift and approach motors: a stiff arm, but not an infinite one.
    arm_force: float = 400.0
    palm_mass: float = 1.0
    finger_mass: float = 0.1
    carriage_mass: float = 0.1
    pad_friction: float = 1.0
    table_friction: float = 1.0
    object_margin: float = 1e-4
    #: Tolerance (m) below the table top before a grasp counts as unreachable (stored poses
    #: are float32: rounding only).
    table_tolerance: float = 1e-3
    open_margin: float = 0.01
    min_lift: float = 0.10
    touch_distance: float = 1e-3


# ------------------------------------------------------------------------------ geometry


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (4,) given (w, x, y, z); normalised first."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])


def matrix_to_xyzw(r: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w), pybullet's order, of a rotation matrix (3, 3)."""
    # Shepperd's method: branch on the largest of the four squared components (stable).
    m = np.asarray(r, dtype=np.float64)
    t = np.trace(m)
    cands = np.array([t, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    n = math.sqrt(sum(c * c for c in q))
    return [float(c / n) for c in q]


def gripper_layout(half_gap: float, g: GripperConfig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The gripper's three boxes in the grasp frame at pad faces ``half_gap`` (m) either side
    of the centre: name -> (centre (3,), half extents (3,)), names "palm", "left", "right".

    A finger is the pad (``pad_length`` along x, its front edge ``pad_length / 2`` ahead of
    the centre) plus ``finger_back`` of link behind it; the palm fills the next
    ``palm_depth`` back to the wrist flange.
    """
    tip = g.pad_length / 2
    finger_len = g.pad_length + g.finger_back
    fx = tip - finger_len / 2
    fy = half_gap + g.pad_thickness / 2
    finger_half = np.array([finger_len, g.pad_thickness, g.pad_width]) / 2
    palm_centre = np.array([tip - finger_len - g.palm_depth / 2, 0.0, 0.0])
    return {
        "palm": (palm_centre, np.array([g.palm_depth, g.palm_width, g.palm_height]) / 2),
        "left": (np.array([fx, -fy, 0.0]), finger_half),
        "right": (np.array([fx, fy, 0.0]), finger_half.copy()),
    }


def box_points(centre: np.ndarray, half: np.ndarray, rot: np.ndarray, origin: np.ndarray
               ) -> np.ndarray:
    """The 8 corners and the centre (9, 3) of a box given in a frame (``rot`` (3, 3),
    ``origin`` (3,)), in world coordinates (m)."""
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)] + [[0, 0, 0]],
                     dtype=np.float64)
    local = centre + signs * half
    return origin + local @ rot.T


def lowest_point(position: np.ndarray, rot: np.ndarray, half_gap: float,
                 g: GripperConfig) -> float:
    """Lowest world z (m) of the gripper's boxes with the grasp frame at ``position`` (3,),
    axes ``rot`` (3, 3), pads ``half_gap`` from the centre."""
    return min(float(box_points(c, h, rot, position)[:, 2].min())
               for c, h in gripper_layout(half_gap, g).values())


def _fcl_mesh(mesh: Any, object_pose: np.ndarray) -> Any:
    import fcl

    bvh = fcl.BVHModel()
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    bvh.beginModel(len(v), len(f))
    bvh.addSubModel(v, f)
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform(object_pose[:3, :3], object_pose[:3, 3]))


def gripper_hits_object(mesh: Any, object_pose: np.ndarray, position: np.ndarray,
                        rot: np.ndarray, half_gap: float, g: GripperConfig) -> bool:
    """Whether any gripper box (grasp frame at ``position`` (3,), ``rot`` (3, 3), pads
    ``half_gap`` m from the centre) intersects the true mesh posed at ``object_pose`` (4, 4).

    Two tests, because each misses what the other sees: python-fcl's triangle/box test (a box
    crossing the surface) and trimesh's point-in-mesh test of each box's corners and centre
    (a box wholly inside the object crosses no triangle).
    """
    import fcl

    obj = _fcl_mesh(mesh, object_pose)
    inv_r, t = object_pose[:3, :3].T, object_pose[:3, 3]
    for centre, half in gripper_layout(half_gap, g).values():
        box = fcl.CollisionObject(fcl.Box(*(2 * half)), fcl.Transform(rot, position + rot @ centre))
        if fcl.collide(obj, box, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
            return True
        pts = (box_points(centre, half, rot, position) - t) @ inv_r.T
        if bool(np.any(mesh.contains(pts))):
            return True
    return False


def unreachable(mesh: Any, object_pose: np.ndarray, position: np.ndarray, rot: np.ndarray,
                open_width: float, g: GripperConfig, tolerance: float) -> tuple[str, float]:
    """Why no arm could execute a grasp, before any simulation: ("table" | "start" | "",
    lowest gripper z in m over the approach).

    The gripper travels in a straight line from the pre-grasp to the grasp with its fingers
    opened to ``open_width``, so its lowest point on the way is at one end; "table": that is
    more than ``tolerance`` below the table top. "start": the opened gripper at the pre-grasp
    already intersects the object (the arm could not get there).
    """
    pre = position - rot[:, 0] * g.pregrasp_offset
    low = min(lowest_point(p, rot, open_width / 2, g) for p in (pre, position))
    if low < -tolerance:
        return "table", low
    if gripper_hits_object(mesh, object_pose, pre, rot, open_width / 2, g):
        return "start", low
    return "", low


# ---------------------------------------------------------------------------- the bodies


def _box_inertia(mass: float, half: np.ndarray) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a solid box of ``mass`` and half extents (3,)."""
    s = (2 * np.asarray(half)) ** 2
    return (mass * (s[1] + s[2]) / 12, mass * (s[0] + s[2]) / 12, mass * (s[0] + s[1]) / 12)


def _xyz(v: np.ndarray | list[float]) -> str:
    return " ".join(repr(float(c)) for c in v)


def _link(name: str, mass: float, half: np.ndarray | None) -> str:
    """A URDF link: a solid box of ``half`` extents (3,) centred on the link frame (so its
    inertia needs no offset) or, with ``half`` None, a collision-free point mass."""
    # Plain floats: the repr of a numpy scalar ("np.float64(...)") is no URDF number.
    moments = [float(m) for m in (_box_inertia(mass, half) if half is not None
                                  else (1e-5, 1e-5, 1e-5))]
    col = (f'<collision><geometry><box size="{_xyz(2 * half)}"/></geometry></collision>'
           if half is not None else "")
    return (f'<link name="{name}"><inertial><mass value="{float(mass)!r}"/><inertia '
            f'ixx="{moments[0]!r}" iyy="{moments[1]!r}" izz="{moments[2]!r}" ixy="0" ixz="0" '
            f'iyz="0"/></inertial>{col}</link>')


def _joint(name: str, parent: str, child: str, origin: np.ndarray, axis: np.ndarray,
           lower: float, upper: float, effort: float) -> str:
    """A URDF prismatic joint at ``origin`` (3,) in the parent's frame, along ``axis`` (3,)."""
    return (f'<joint name="{name}" type="prismatic"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{_xyz(origin)}" rpy="0 0 0"/>'
            f'<axis xyz="{_xyz(axis)}"/><limit lower="{float(lower)!r}" '
            f'upper="{float(upper)!r}" effort="{float(effort)!r}" velocity="1.0"/>'
            '<dynamics damping="0" friction="0"/></joint>')


def gripper_urdf(rot: np.ndarray, g: GripperConfig, s: TrialSettings) -> str:
    """URDF text of the gripper on its two arm joints, for an anchor with axes ``rot``
    (3, 3) placed at the pre-grasp grasp frame: joints lift (0), approach (1), left (2),
    right (3).

    Joint coordinates: lift = height risen (m, world z); approach = distance travelled from
    the pre-grasp along the grasp's x (m); each finger = half gap, its pad's inner face to the
    grasp centre (m). Every link frame is its box's centre (see _link), with the grasp
    frame's axes.
    """
    boxes = gripper_layout(0.0, g)  # finger boxes with the pads touching: joint coordinate 0
    up = rot.T @ np.array([0.0, 0.0, 1.0])  # world z in the anchor's frame
    grip = float(s.grip_force if s.grip_force is not None else g.grip_force)
    palm_c, palm_h = boxes["palm"]
    parts = [
        '<?xml version="1.0"?><robot name="independent_2f140">',
        # The anchor is fixed (useFixedBase); it still gets an inertial so the importer does
        # not invent one.
        _link("anchor", 0.0, None),
        _link("carriage", s.carriage_mass, None),
        _link("palm", s.palm_mass, palm_h),
        _link("left_finger", s.finger_mass, boxes["left"][1]),
        _link("right_finger", s.finger_mass, boxes["right"][1]),
        _joint("lift", "anchor", "carriage", np.zeros(3), up, -0.5, 1.0, s.arm_force),
        _joint("approach", "carriage", "palm", palm_c, np.array([1.0, 0, 0]), -0.05,
               g.pregrasp_offset + 0.05, s.arm_force),
        _joint("left", "palm", "left_finger", boxes["left"][0] - palm_c,
               np.array([0, -1.0, 0]), 0.0, g.max_width / 2, grip),
        _joint("right", "palm", "right_finger", boxes["right"][0] - palm_c,
               np.array([0, 1.0, 0]), 0.0, g.max_width / 2, grip),
        "</robot>",
    ]
    return "\n".join(parts)


LIFT, APPROACH, LEFT, RIGHT = 0, 1, 2, 3


def load_object(p: Any, client: int, catalogue: Any, name: str, object_pose: np.ndarray,
                s: TrialSettings) -> tuple[int, np.ndarray]:
    """Spawn catalogue object ``name`` with its object frame at ``object_pose`` (4, 4).

    Returns (body id, (4, 4) pose of the body frame in the object frame). The body frame is
    the centre of mass with the principal axes of the true mesh's inertia (scaled to the
    catalogue mass), the collision OBJ being offset into it.
    """
    entry = catalogue.entry(name)
    mesh = catalogue.mesh(name)
    com = np.asarray(entry.center_mass, dtype=np.float64)
    # trimesh's moment_inertia is about the centre of mass, for the mesh's own density 1.
    tensor = np.asarray(mesh.moment_inertia, dtype=np.float64) * (entry.mass / mesh.mass)
    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    body_in_obj = np.eye(4)
    body_in_obj[:3, :3], body_in_obj[:3, 3] = axes, com
    col = p.createCollisionShape(
        p.GEOM_MESH, fileName=str(catalogue.collision_path(name)),
        collisionFramePosition=(-(axes.T @ com)).tolist(),
        collisionFrameOrientation=matrix_to_xyzw(axes.T), physicsClientId=client)
    world = object_pose @ body_in_obj
    body = p.createMultiBody(baseMass=entry.mass, baseCollisionShapeIndex=col,
                             basePosition=world[:3, 3].tolist(),
                             baseOrientation=matrix_to_xyzw(world[:3, :3]),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=entry.friction,
                     rollingFriction=entry.rolling_friction,
                     spinningFriction=entry.spinning_friction,
                     localInertiaDiagonal=np.maximum(moments, 1e-9).tolist(),
                     collisionMargin=s.object_margin, physicsClientId=client)
    return int(body), body_in_obj


def _min_jerk(u: float) -> tuple[float, float]:
    """Minimum-jerk profile at phase ``u`` in [0, 1]: (fraction done, its derivative in u)."""
    u = min(max(u, 0.0), 1.0)
    return u ** 3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2


# ------------------------------------------------------------------------------ the trial


def independent_trial(catalogue: Any, name: str, object_pose: np.ndarray,
                      position: np.ndarray, quaternion: np.ndarray, width: float,
                      gripper: GripperConfig | None = None,
                      settings: TrialSettings | None = None,
                      trace: list[dict[str, Any]] | None = None,
                      neighbours: list[tuple[str, np.ndarray]] | None = None
                      ) -> tuple[bool, dict[str, Any]]:
    """Execute one grasp on catalogue object ``name`` lying at ``object_pose`` (4, 4).

    Parameters
    ----------
    catalogue : grasp_bench.objects.catalogue.Catalogue
    name : str
        Catalogue object.
    object_pose : ndarray (4, 4)
        The object frame in the world, resting on the table (z = 0 is the table top).
    position : ndarray (3,)
        Grasp frame origin (centre of the gap between the pads), world, m.
    quaternion : ndarray (4,)
        Grasp rotation (w, x, y, z): x approach, y closing, z = x × y.
    width : float
        Grasp opening (m); the gripper approaches opened to width + 1 cm (capped at the
        stroke).
    gripper, settings
        Gripper dimensions (default GripperConfig()) and trial settings (TrialSettings()).
    trace : list, optional
        When given, a snapshot is appended at the end of each phase (settle, approach, close,
        lift, hold): object centre of mass (3,), the four joint positions, and the number of
        contact points (within ``touch_distance``) of palm, left and right with the object.
    neighbours : list of (name, (4, 4) pose), optional
        A clutter scene's other objects, spawned as further bodies: the grasp is judged on
        ``name`` alone, and the gripper at the pre-grasp inside a neighbour is "start".

    Returns
    -------
    success : bool
        Object centre of mass raised by at least ``min_lift`` and touching both pads at the
        end.
    info : dict
        ``infeasible`` ("" when simulated, "table" or "start"), ``lift`` (m), ``left_contact``
        and ``right_contact`` (bool), ``left_force`` / ``right_force`` (N, summed normal
        force of the contact points at the end), ``gap_closed`` (pad gap m after the close),
        ``gap_end`` (at the end), ``lowest_z`` (lowest gripper point over the approach, m),
        ``arm_error`` (largest tracking error of the arm joints, m).
    """
    g = gripper if gripper is not None else GripperConfig()
    s = settings if settings is not None else TrialSettings()
    rot = quat_wxyz_to_matrix(np.asarray(quaternion, dtype=np.float64))
    grasp = np.asarray(position, dtype=np.float64)
    object_pose = np.asarray(object_pose, dtype=np.float64)
    open_w = min(float(width) + s.open_margin, g.max_width)
    mesh = catalogue.mesh(name)
    why, low = unreachable(mesh, object_pose, grasp, rot, open_w, g, s.table_tolerance)
    pre = grasp - rot[:, 0] * g.pregrasp_offset
    if not why and any(gripper_hits_object(catalogue.mesh(n), np.asarray(pose, np.float64),
                                           pre, rot, open_w / 2, g)
                       for n, pose in neighbours or []):
        why = "start"
    info: dict[str, Any] = {"infeasible": why, "lift": 0.0, "left_contact": False,
                            "right_contact": False, "left_force": 0.0, "right_force": 0.0,
                            "gap_closed": float("nan"), "gap_end": float("nan"),
                            "lowest_z": low, "arm_error": 0.0}
    if why:
        return False, info
    p = pybullet_module()
    client = p.connect(p.DIRECT)
    try:
        success = _simulate(p, client, catalogue, name, object_pose, grasp, rot, open_w, g,
                            s, info, trace, neighbours or [])
    finally:
        p.disconnect(client)
    return success, info


def build_world(p: Any, c: int, catalogue: Any, name: str, object_pose: np.ndarray,
                grasp: np.ndarray, rot: np.ndarray, g: GripperConfig, s: TrialSettings
                ) -> tuple[int, int, int]:
    """Set up client ``c``: physics settings, the table, the object at ``object_pose``
    (4, 4) and the gripper's anchor at the pre-grasp of the grasp (``grasp`` (3,), ``rot``
    (3, 3)). Returns the body ids (table, object, gripper)."""
    p.setPhysicsEngineParameter(fixedTimeStep=s.time_step,
                                numSolverIterations=s.solver_iterations,
                                deterministicOverlappingPairs=1, physicsClientId=c)
    if s.contact_erp is not None:
        p.setPhysicsEngineParameter(contactERP=s.contact_erp, physicsClientId=c)
    p.setGravity(0, 0, -9.81, physicsClientId=c)
    # The table: a 0.1 m thick static slab, 2 m across, under the object, top face at z = 0.
    slab = p.createCollisionShape(p.GEOM_BOX, halfExtents=[1.0, 1.0, 0.05], physicsClientId=c)
    table = p.createMultiBody(0, slab, basePosition=[float(object_pose[0, 3]),
                                                     float(object_pose[1, 3]), -0.05],
                              physicsClientId=c)
    p.changeDynamics(table, -1, lateralFriction=s.table_friction, physicsClientId=c)
    obj, _ = load_object(p, c, catalogue, name, object_pose, s)
    pre = grasp - rot[:, 0] * g.pregrasp_offset
    with tempfile.TemporaryDirectory(prefix="independent_trial_") as tmp:
        urdf = Path(tmp) / "gripper.urdf"
        urdf.write_text(gripper_urdf(rot, g, s))
        robot = p.loadURDF(str(urdf), basePosition=pre.tolist(),
                           baseOrientation=matrix_to_xyzw(rot), useFixedBase=True,
                           flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
    for link in (-1, LIFT, APPROACH, LEFT, RIGHT):
        # One property per call: on a child link, pybullet 3.2.7 drops the friction of a
        # call that also sets the damping (measured: the pads kept the default 0.5).
        p.changeDynamics(robot, link, lateralFriction=s.pad_friction, physicsClientId=c)
        p.changeDynamics(robot, link, rollingFriction=0.0, physicsClientId=c)
        p.changeDynamics(robot, link, spinningFriction=0.0, physicsClientId=c)
    return int(table), obj, int(robot)


def _simulate(p: Any, c: int, catalogue: Any, name: str, object_pose: np.ndarray,
              grasp: np.ndarray, rot: np.ndarray, open_w: float, g: GripperConfig,
              s: TrialSettings, info: dict[str, Any],
              trace: list[dict[str, Any]] | None,
              neighbours: list[tuple[str, np.ndarray]]) -> bool:
    """The simulation of independent_trial in client ``c``; fills ``info``, returns success."""
    dt = s.time_step
    _, obj, robot = build_world(p, c, catalogue, name, object_pose, grasp, rot, g, s)
    for n, pose in neighbours:
        load_object(p, c, catalogue, n, np.asarray(pose, np.float64), s)
    # The fingers' lead screws do not back-drive: each finger's upper joint limit follows it
    # down (a ratchet, ``backlash`` behind), so loads cannot open it; its motor only closes.
    ratchet = {}
    for j in (LEFT, RIGHT):
        p.resetJointState(robot, j, open_w / 2, physicsClientId=c)
        ratchet[j] = g.max_width / 2
    grip = float(s.grip_force if s.grip_force is not None else g.grip_force)

    def lock(j: int, q: float) -> None:
        if s.self_locking and q + s.backlash < ratchet[j]:
            ratchet[j] = q + s.backlash
            p.changeDynamics(robot, j, jointLowerLimit=0.0, jointUpperLimit=ratchet[j],
                             physicsClientId=c)

    for j in (LEFT, RIGHT):
        lock(j, open_w / 2)

    def arm(lift: float, lift_v: float, approach: float, approach_v: float) -> None:
        for j, q, v in ((LIFT, lift, lift_v), (APPROACH, approach, approach_v)):
            p.setJointMotorControl2(robot, j, p.POSITION_CONTROL, targetPosition=q,
                                    targetVelocity=v, force=s.arm_force, positionGain=0.2,
                                    velocityGain=1.0, physicsClientId=c)

    def fingers(half_gap: float) -> None:
        for j in (LEFT, RIGHT):
            p.setJointMotorControl2(robot, j, p.POSITION_CONTROL, targetPosition=half_gap,
                                    targetVelocity=0.0, force=grip, maxVelocity=s.close_speed,
                                    physicsClientId=c)

    worst = 0.0

    def step(lift: float, approach: float) -> None:
        nonlocal worst
        p.stepSimulation(physicsClientId=c)
        ql, qa, q_left, q_right = (st[0] for st in p.getJointStates(
            robot, [LIFT, APPROACH, LEFT, RIGHT], physicsClientId=c))
        worst = max(worst, abs(ql - lift), abs(qa - approach))
        lock(LEFT, q_left)
        lock(RIGHT, q_right)

    def gap() -> float:
        return float(sum(p.getJointState(robot, j, physicsClientId=c)[0] for j in (LEFT, RIGHT)))

    def record(phase: str) -> None:
        if trace is None:
            return
        trace.append({
            "phase": phase,
            "object": p.getBasePositionAndOrientation(obj, physicsClientId=c)[0],
            "joints": [p.getJointState(robot, j, physicsClientId=c)[0]
                       for j in (LIFT, APPROACH, LEFT, RIGHT)],
            "contacts": [sum(pt[8] <= s.touch_distance for pt in p.getContactPoints(
                robot, obj, linkIndexA=j, physicsClientId=c)) for j in (APPROACH, LEFT, RIGHT)],
        })

    def run(seconds: float) -> int:
        return max(1, round(seconds / dt))

    # Settle: the gripper waits at the pre-grasp, opened.
    arm(0.0, 0.0, 0.0, 0.0)
    fingers(open_w / 2)
    for _ in range(run(s.settle_time)):
        step(0.0, 0.0)
    rest_z = float(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0][2])
    record("settle")

    # Approach along the grasp's x axis.
    n = run(s.approach_time)
    for i in range(1, n + 1):
        f, df = _min_jerk(i / n)
        a = g.pregrasp_offset * f
        arm(0.0, 0.0, a, g.pregrasp_offset * df / s.approach_time)
        step(0.0, a)
    a = g.pregrasp_offset
    arm(0.0, 0.0, a, 0.0)
    record("approach")

    # Close both fingers towards zero gap, each under its own force limit.
    fingers(0.0)
    for _ in range(run(s.close_time)):
        step(0.0, a)
    info["gap_closed"] = gap()
    record("close")

    # Lift straight up along world z.
    n = run(s.lift_time)
    for i in range(1, n + 1):
        f, df = _min_jerk(i / n) if s.lift_profile == "min_jerk" else (i / n, 1.0)
        z = s.lift_height * f
        arm(z, s.lift_height * df / s.lift_time, a, 0.0)
        step(z, a)
    record("lift")

    # Hold (and shake up and down when asked), ending still.
    n = run(s.hold_time)
    for i in range(1, n + 1):
        ramp = min(1.0, 4.0 * (1.0 - i / n))  # still for the last quarter
        w = 2 * math.pi * s.shake_hz
        z = s.lift_height + s.shake_amplitude * ramp * math.sin(w * i * dt)
        v = s.shake_amplitude * ramp * w * math.cos(w * i * dt)
        arm(z, v, a, 0.0)
        step(z, a)

    record("hold")
    com_z = float(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0][2])
    info["lift"] = com_z - rest_z
    for j, finger in zip((LEFT, RIGHT), FINGERS, strict=True):
        pts = [pt for pt in p.getContactPoints(robot, obj, linkIndexA=j, physicsClientId=c)
               if pt[8] <= s.touch_distance]
        info[f"{finger}_contact"] = bool(pts)
        info[f"{finger}_force"] = float(sum(pt[9] for pt in pts))
    info["gap_end"] = gap()
    info["arm_error"] = worst
    return bool(info["lift"] >= s.min_lift and info["left_contact"] and info["right_contact"])
