"""The grasp trial, the referee of the benchmark: a grasp executed on the true object in
pybullet (approach, close under a force limit, lift, hold) and judged held or dropped. It
verifies the labels and scores every model; docs/PHYSICS_TRIAL.md says what it does step by
step."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.config import require
from grasp_bench.transforms import (
    from_xyzw,
    matrix_to_quat,
    pose_matrix,
    quat_to_matrix,
    to_xyzw,
)

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue

from grasp_bench.simulation.feasibility import (
    _free_approach,
    _free_close,
    _infeasible,
    _object_model,
    _snap_to_table,
    _table_stop,
)
from grasp_bench.simulation.physics import COLLISION_MARGIN, Simulator


@dataclass(frozen=True)
class GraspTrialConfig:
    """How a grasp is executed in pybullet (see grasp_trial). Times in s, speeds in m/s.

    Friction: Bullet multiplies the two bodies' coefficients, so the finger pads' 1.0 leaves
    each contact the object's own catalogue friction (0.5 in the recipe, under the 0.6 that a
    lenient simulator would exceed). The pads get no torsional (spinning) friction beyond the
    object's, so an object held off-centre can swing about the closing axis, as on a real
    gripper with hard pads.

    The defaults are the fast trial; ``REFERENCE_TRIAL`` is the slow one it was measured
    against. Each saving was measured on the 200 dataset grasps of
    benchmarks/trial_stability.py's sample (8 classes, kept and not kept) against the
    reference: see docs/PHYSICS_TRIAL.md for the runs.
    """

    pad_friction: float = 1.0
    approach_speed: float = 0.25
    close_speed: float = 0.15
    #: The longest the fingers close (s); the close ends sooner once the fingers are still
    #: (settle_time).
    close_time: float = 0.8
    #: The lift: lift_height (m) in lift_time (s), speeding up and slowing down at
    #: lift_acceleration (m/s^2) and cruising between (more when lift_time is too short for
    #: it: 0.6 s needs 4 h / t^2 = 2.2 m/s^2, so this lift speeds up for its first half and
    #: slows down for its second). What loosens a marginal grip is how long the load lasts,
    #: not only its peak: the reference's 1 s lift speeds up at 4 m/s^2 for 53 ms and cruises
    #: at 0.21 m/s; a 0.45 s lift at 4 m/s^2 speeds up for 0.22 s, and bowls and hammers
    #: slid out of grips the reference held. Measured on the 400 grasps of
    #: benchmarks/physics_speed.py's sample of small 0.2.0 against the reference's 79.0 %:
    #: 0.45 s at 4 m/s^2 held 75.5 %, 0.75 s at 4 m/s^2 77.0 % (too slow, 18 trials/s),
    #: 0.6 s at 2.2 m/s^2 77.25 % at 24 trials/s.
    lift_height: float = 0.20
    lift_time: float = 0.6
    lift_acceleration: float = 2.0
    #: The hold (s), shaken: a circle of shake_radius (m) at shake_hz, and a twist of
    #: shake_twist (rad) about the vertical, faded in over shake_ramp (s) and out over the
    #: last shake_ramp. A fixed fade, so a shorter hold is no harsher (the fade adds
    #: 2 ramp' omega r to the circle's acceleration). 0.3 s: 0.6 of a turn of the circle, of
    #: which 0.05 s at full size. On the 400-grasp sample a 1 s, a 0.45 s, a 0.35 s and a
    #: 0.3 s hold dropped the same grasps: what the shake shakes loose, it shakes loose in
    #: its fade-in.
    hold_time: float = 0.3
    shake_radius: float = 0.01
    shake_hz: float = 2.0
    shake_twist: float = 0.15
    shake_ramp: float = 0.125
    #: How far (m) a gripper box may dip below the table top before the grasp counts as
    #: unreachable (the labeller allows none; this forgives float rounding of stored poses).
    table_tolerance: float = 0.001
    #: Extra opening (m) beyond the grasp's width at the pre-grasp, capped at the stroke.
    open_margin: float = 0.01
    palm_mass: float = 0.5
    #: Each finger's mass (kg). 0.2 rather than a pad's 0.05: the solver converges better
    #: with masses nearer the objects' (see close_fingers in grasp_trial).
    finger_mass: float = 0.2
    #: Success: lifted at least this much (m) and touching both fingers at the end.
    min_lift: float = 0.10
    #: Simulation step (s), and constraint-solver iterations per step in the close
    #: (solver_iterations) and in the lift and hold (lift_iterations). Measured on the
    #: 200-grasp sample against the reference's 1 ms and 200 (with friction anchors): at
    #: 2 ms and 20 the same outcome for 98 % of the grasps, at 3 ms and 30 for 96.5 %, at
    #: 4 ms and 30 for 93 %, 7 points fewer held (thin cutlery and balls slip out at coarse
    #: steps). At 3 ms the close needs
    #: 50: the gear then keeps a fork's fingers within 0.2 mm of symmetry (1.6 mm at 30); and
    #: so do the lift and hold: with 30, 8 of the 200 outcomes changed under a 0.1 mm / 0.1
    #: degree change of the pose (benchmarks/trial_stability.py), with 50, 4 (then 2-3 with
    #: the later changes).
    time_step: float = 0.003
    solver_iterations: int = 50
    lift_iterations: int = 50
    #: The solver stops iterating once the largest change of an impulse in an iteration is
    #: below this (pybullet's default 1e-7 runs every iteration almost always). Measured on
    #: the 200-grasp sample: 1e-5 gave 20.7 -> 25.5 trials/s, 73.5 % held either way, and
    #: the reference's outcome for 99.5 % of the grasps (98.5 % at 1e-7).
    solver_residual: float = 1e-5
    #: Bullet's friction model: the friction cone (pybullet's default) or, when False, two
    #: independent directions (a pyramid, up to sqrt(2) stronger across them). Measured: the
    #: pyramid left the stability at 96 % (other grasps changed) and 4.5 points fewer held.
    cone_friction: bool = True
    #: Start the simulation where the open gripper's swept volume along the approach first
    #: comes within approach_clearance (m) of the object, rather than at the pre-grasp: the
    #: free-space part of the approach is checked geometrically (exactly: the boxes move
    #: along their own x axis, so their swept volumes are boxes).
    skip_free_approach: bool = True
    approach_clearance: float = 0.005
    #: When the whole approach is free, start the close the same way: the fingers already
    #: as far closed as their swept volumes prove free, less approach_clearance.
    skip_free_close: bool = True
    #: The close ends once the fingers have moved slower than settle_speed (m/s) for
    #: settle_time (s): on the object, at a stop, or both; nothing changes after that.
    settle_time: float = 0.015
    settle_speed: float = 0.005
    #: Stop as soon as the outcome is decided: fingers closed all the way on fewer than two
    #: contacts after the close, or an object touching neither finger for lost_time (s)
    #: during lift and hold (it is falling).
    early_stop: bool = True
    #: With early_stop, end the hold where its fade-out begins (the shake only eases after
    #: that). Measured on the 400 grasps of physics_speed.py's sample: every outcome the
    #: same as with the whole hold, 12 % faster.
    skip_fade_out: bool = True
    lost_time: float = 0.05
    #: Fingertip grasps: a grasp approaching downwards whose lowest box corner (at the grasp
    #: pose and width, as the labeller checks it) is at most tip_snap (m) above the table
    #: (the labeller puts fingertip grasps tip_clearance / 2 = 0.75 mm above it) is executed
    #: moved on along its approach until that corner is tip_depth (m) below the table top:
    #: pressed on the table, as a guarded move would leave them. Below, not at, the top: a
    #: finger's bottom face level with the table let a fork's edge wedge under the pad's
    #: bottom edge and jam the gantry.
    tip_snap: float = 0.0015
    tip_depth: float = 0.0005
    #: How far (m) a closing finger may sink below the table top (the arm's and fingers'
    #: compliance) before it stops on the table.
    table_sink: float = 0.001

    def __post_init__(self) -> None:
        require(self.time_step > 0 and min(self.solver_iterations, self.lift_iterations) >= 1
                and self.solver_residual >= 0,
                "time_step must be > 0, solver_iterations and lift_iterations >= 1, "
                "solver_residual >= 0")
        require(min(self.approach_speed, self.close_speed, self.close_time, self.lift_time,
                    self.lift_acceleration) > 0,
                "approach_speed, close_speed, close_time, lift_time and lift_acceleration "
                "must be > 0")
        require(min(self.hold_time, self.settle_time, self.lost_time, self.open_margin,
                    self.approach_clearance, self.table_tolerance, self.tip_snap,
                    self.tip_depth, self.table_sink, self.shake_ramp) >= 0,
                "times, margins and tolerances must be >= 0")


#: The slow trial the fast defaults were measured against: the whole approach simulated
#: from the pre-grasp, the full 0.8 s close, a 1 s lift and a 1 s hold, no early stop, at
#: 1 ms steps with 200 solver iterations (about 1 s of CPU a trial).
REFERENCE_TRIAL = GraspTrialConfig(lift_time=1.0, lift_acceleration=4.0, hold_time=1.0,
                                   time_step=0.001,
                                   solver_iterations=200, lift_iterations=200,
                                   solver_residual=1e-7, skip_free_approach=False,
                                   settle_time=0.8, early_stop=False)


#: Joints of the gripper body: a fixed gantry (world x, y, z, then a turn about the vertical)
#: carries the palm on a fixed joint; the fingers slide on the palm's y axis.
_X, _Y, _Z, _YAW, _PALM, _LEFT, _RIGHT = range(7)
_GANTRY = [_X, _Y, _Z, _YAW]

#: Force (N) and torque (N m) limits of the gantry's motors: an arm's stiffness, far above
#: anything the grip can push back with (2 x 125 N at most).
GANTRY_FORCE = 2000.0
GANTRY_TORQUE = 200.0
#: Mass (kg) and moments of inertia (kg m^2) of each of the gantry's four shapeless links:
#: light, as the solver converged worse with 1 kg links next to the fingers (measured with
#: close_fingers' 21 grasps: 4 more agreed with the reference with 0.1 kg).
GANTRY_LINK_MASS = 0.1
GANTRY_INERTIA = 0.001

#: The gear constraint's ratio that makes the finger joints move opposite ways (checked by
#: test_physics.test_fingers_never_open_while_closing), its force limit (N) and the share of
#: its error corrected each step.
GEAR_RATIO = 1.0
GEAR_FORCE = 1000.0
GEAR_ERP = 0.8

#: A contact point nearer than this (m) counts as touching; Bullet also reports points up to
#: its contact-breaking threshold apart.
TOUCH_DISTANCE = 0.0005


@dataclass(frozen=True)
class GraspTrial:
    """Outcome of one executed grasp: success, how high the object ended above where it lay,
    and whether it touched each finger at the end."""

    success: bool
    lift: float
    left_contact: bool
    right_contact: bool
    #: Why it failed before any simulation: "" (it was executed), "table" (the gripper at the
    #: pre-grasp or the grasp pose reaches below the table top) or "start" (the gripper at
    #: the pre-grasp already intersects the object). Neither can be executed by an arm.
    infeasible: str = ""


#: One trial world per process and time step, emptied between trials.
_WORLDS: dict[tuple[int, float], Simulator] = {}

#: Trials per world before it is reset (which empties its cache of collision shapes).
_WORLD_TRIALS = 1000
_WORLD_USES: dict[tuple[int, float], int] = {}


def _world(time_step: float, iterations: int, cone_friction: bool = True,
           residual: float = 1e-7) -> Simulator:
    """This process's trial world for ``time_step``, emptied of the last trial's bodies (see
    Simulator.remove_bodies), with ``iterations`` solver iterations a step.

    Kept rather than reset: a reset and new collision shapes cost 4-10 ms a trial.
    """
    key = (os.getpid(), float(time_step))
    sim = _WORLDS.get(key)
    if sim is None or sim.client < 0 or not sim.p.isConnected(sim.client):
        sim = _WORLDS[key] = Simulator(time_step, solver_iterations=iterations)
        _WORLD_USES[key] = 0
    elif _WORLD_USES[key] >= _WORLD_TRIALS:
        sim.reset()
        _WORLD_USES[key] = 0
    else:
        sim.remove_bodies()
    _WORLD_USES[key] += 1
    sim.p.setPhysicsEngineParameter(numSolverIterations=int(iterations),
                                    fixedTimeStep=float(time_step),
                                    enableConeFriction=int(cone_friction),
                                    solverResidualThreshold=float(residual),
                                    physicsClientId=sim.client)
    return sim


def lift_profile(height: float, duration: float, acceleration: float, t: float) -> float:
    """Height (m) at time ``t`` (s) of a lift of ``height`` in ``duration``: constant
    ``acceleration`` (m/s^2) up to a cruise speed and the same down to rest at the top (the
    acceleration raised to 4 height / duration^2 when that is too short for it)."""
    a = max(acceleration, 4.0 * height / duration ** 2)
    # The cruise speed v with v (duration - v / a) = height.
    v = a * (duration - math.sqrt(max(duration ** 2 - 4.0 * height / a, 0.0))) / 2.0
    ta = v / a
    t = min(max(t, 0.0), duration)
    if t < ta:
        return a * t * t / 2.0
    if t > duration - ta:
        return height - a * (duration - t) ** 2 / 2.0
    return a * ta * ta / 2.0 + v * (t - ta)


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
    from grasp_bench.simulation.gripper import LEFT, PALM, GripperConfig, gripper_boxes

    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    dt = float(time_step if time_step is not None else cfg.time_step)
    model = _object_model(catalogue, name)
    entry = model.entry
    object_pose = np.asarray(object_pose, dtype=np.float64)
    quat = np.asarray(quaternion, dtype=np.float64)
    rot = quat_to_matrix(quat)
    grasp_pos = np.asarray(position, dtype=np.float64)
    orn = to_xyzw(quat).tolist()
    centres, half = gripper_boxes(0.0, g)
    open_w = min(float(width) + cfg.open_margin, g.max_width)
    why = _infeasible(model, object_pose, grasp_pos, quat, float(width), open_w, g,
                      cfg.table_tolerance)
    if why:
        return GraspTrial(False, 0.0, False, False, why)
    grasp_pos = _snap_to_table(model, object_pose, grasp_pos, quat, rot, float(width), open_w,
                               g, cfg)
    travel = float(g.pregrasp_offset)
    if cfg.skip_free_approach:
        free = _free_approach(model, object_pose, grasp_pos, quat, open_w, g)
        travel = min(travel, max(0.0, g.pregrasp_offset - free + cfg.approach_clearance))
    pre_close = 0.0
    if cfg.skip_free_approach and cfg.skip_free_close and travel <= cfg.approach_clearance:
        # The object is untouched until the fingers close: skip their free travel too.
        pre_close = max(0.0, _free_close(model, object_pose, grasp_pos, quat, open_w, g)
                        - cfg.approach_clearance)
    start = grasp_pos - rot[:, 0] * travel
    stop0, stop_rate = _table_stop(start, quat, rot, open_w, g, cfg.table_sink)
    off = g.pad_thickness / 2
    sim = _world(dt, cfg.solver_iterations, cfg.cone_friction, cfg.solver_residual)
    p, c = sim.p, sim.client
    obj = sim.add_object(entry, model.collision_file, object_pose[:3, 3],
                         matrix_to_quat(object_pose[:3, :3]), inertia=model.inertia,
                         shape=sim.collision_shape(model.collision_file, COLLISION_MARGIN))
    # Friction anchors: a contact keeps its anchor point while it sticks, so a squeezed
    # object does not creep between the pads. Measured on the 9 of 200 dataset grasps that
    # held at 1 ms steps and 200 solver iterations but slipped out at 2 ms and 30: without
    # anchors, a ball pinched above its equator crept 19 mm across the table under the
    # closing fingers and popped out on the lift; with them, 8 of the 9 held, and 24 of 24
    # others kept their outcome.
    # Contacts further apart than 5 mm are left out of the solver (Bullet keeps them from
    # 20 mm): nothing here closes 5 mm in a step (the fastest, the lift's cruise at
    # 0.55 m/s, moves 1.7 mm in 3 ms). Measured on the 200-grasp sample at 2 ms steps:
    # 15.0 -> 16.5 trials/s, every outcome the same.
    p.changeDynamics(obj, -1, frictionAnchor=1, contactProcessingThreshold=0.005,
                     physicsClientId=c)
    # pybullet hands a removed body's id to the next body and keeps its collision filters:
    # switch the table back on (watch_table may have left it off for the last trial's).
    p.setCollisionFilterPair(obj, sim.table, -1, -1, 1, physicsClientId=c)
    rest_com = np.asarray(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0])
    # Sharp box edges, like the objects' (Bullet rounds a box's edges by its margin).
    palm = sim.box_shape(half[PALM], centres[PALM], COLLISION_MARGIN)
    finger = sim.box_shape(half[LEFT], margin=COLLISION_MARGIN)
    unit = [0.0, 0.0, 0.0, 1.0]
    body = p.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, basePosition=start.tolist(),
        linkMasses=[GANTRY_LINK_MASS] * 4 + [cfg.palm_mass, cfg.finger_mass, cfg.finger_mass],
        linkCollisionShapeIndices=[-1, -1, -1, -1, palm, finger, finger],
        linkVisualShapeIndices=[-1] * 7,
        linkPositions=[[0, 0, 0]] * 5 + [[float(centres[LEFT, 0]), 0.0, 0.0]] * 2,
        linkOrientations=[unit] * 4 + [orn] + [unit] * 2,
        linkInertialFramePositions=[[0, 0, 0]] * 7,
        linkInertialFrameOrientations=[unit] * 7,
        linkParentIndices=[0, 1, 2, 3, 4, 5, 5],
        linkJointTypes=[p.JOINT_PRISMATIC] * 3 + [p.JOINT_REVOLUTE, p.JOINT_FIXED]
        + [p.JOINT_PRISMATIC] * 2,
        linkJointAxis=[[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 1, 0],
                       [0, 1, 0]],
        physicsClientId=c)
    for j in _GANTRY:
        # The gantry's links carry no shape; give them a solid's inertia so the articulated
        # body is well conditioned.
        p.changeDynamics(body, j, localInertiaDiagonal=[GANTRY_INERTIA] * 3,
                         physicsClientId=c)
    opened = {_LEFT: -(open_w / 2 + off), _RIGHT: open_w / 2 + off}
    for j in (_LEFT, _RIGHT):
        p.resetJointState(body, j, opened[j], physicsClientId=c)
        p.changeDynamics(body, j, lateralFriction=cfg.pad_friction,
                         jointLowerLimit=-(g.max_width / 2 + off), jointUpperLimit=-off,
                         physicsClientId=c)
    p.changeDynamics(body, _RIGHT, jointLowerLimit=off, jointUpperLimit=g.max_width / 2 + off,
                     physicsClientId=c)
    p.changeDynamics(body, _PALM, lateralFriction=cfg.pad_friction, physicsClientId=c)
    # The 2F-140's linkage moves its fingers symmetrically: a gear couples the two joints.
    # Measured (dataset grasp 1499, a lying can closed along a direction 30 degrees off the
    # horizontal): with the gear dropped and each finger on its own motor, both motors
    # saturate on the object and nothing centres it; the can's weight slid both fingers 30 mm
    # along the closing axis during the lift, to the stroke's end.
    gear = p.createConstraint(body, _LEFT, body, _RIGHT, p.JOINT_GEAR, [0, 1, 0], [0, 0, 0],
                              [0, 0, 0], physicsClientId=c)
    p.changeConstraint(gear, gearRatio=GEAR_RATIO, maxForce=GEAR_FORCE, erp=GEAR_ERP,
                       physicsClientId=c)
    for j in (_PALM, _LEFT, _RIGHT):
        p.setCollisionFilterPair(body, sim.table, j, -1, 0, physicsClientId=c)
    forces = [GANTRY_FORCE] * 3 + [GANTRY_TORQUE]
    # Finger joint limits, refreshed each step: the closed side at the table stop (which
    # recedes as the gripper rises), the open side ratcheted to the fingers' closest approach
    # so far. The drive is not backdrivable: a contact cannot push the fingers open. Measured
    # without the ratchet (dataset grasp 1728, a lying can pressed against the table by one
    # finger): Bullet's push-out of the jammed contact opened the fingers 2.3 mm in 0.8 s
    # against the 60 N motors.
    closed_l, closed_r = -off, off
    held = [opened[_LEFT], opened[_RIGHT]]  # the closest each finger has come so far
    limits = [math.nan] * 4  # as last set: left lower, upper, right lower, upper

    def limit_fingers(lift: float) -> None:
        stop = stop0 + lift * stop_rate
        (q_l, *_), (q_r, *_) = p.getJointStates(body, [_LEFT, _RIGHT], physicsClientId=c)
        held[0] = max(held[0], min(q_l, closed_l))
        held[1] = min(held[1], max(q_r, closed_r))
        want = [held[0], max(held[0], min(closed_l, opened[_LEFT] + stop)),
                min(held[1], max(closed_r, opened[_RIGHT] - stop)), held[1]]
        for k, j in ((0, _LEFT), (2, _RIGHT)):
            if want[k] != limits[k] or want[k + 1] != limits[k + 1]:
                limits[k], limits[k + 1] = want[k], want[k + 1]
                p.changeDynamics(body, j, jointLowerLimit=want[k], jointUpperLimit=want[k + 1],
                                 physicsClientId=c)

    gains = [1.0] * 4
    zeros = [0.0] * 4

    def drive(x: float, y: float, z: float, yaw: float) -> None:
        # Position motors with both gains 1: each step the joint moves exactly to its target
        # (btMultiBodyJointMotor: velocity = (target - q) / dt), unless a contact needs more
        # than the motor's force. Targets are offsets (m) from the start and a turn (rad).
        p.setJointMotorControlArray(body, _GANTRY, p.POSITION_CONTROL,
                                    targetPositions=[x, y, z, yaw],
                                    targetVelocities=zeros, forces=forces,
                                    positionGains=gains, velocityGains=gains,
                                    physicsClientId=c)

    def close_fingers(speed: float) -> None:
        # One motor, on the left finger, drives both through the gear (twice the grip force:
        # each pad then presses with grip_force). Measured on 21 dataset grasps whose outcome
        # at 2 ms steps and 20 solver iterations differed from 1 ms and 200: a motor on each
        # finger as well as the gear gave three constraints on one degree of freedom, and the
        # solver agreed on none of them; one motor, 8 of 21 (13 with the lighter gantry links
        # and heavier fingers).
        p.setJointMotorControlArray(body, [_LEFT, _RIGHT], p.VELOCITY_CONTROL,
                                    targetVelocities=[speed, 0.0],
                                    forces=[2 * g.grip_force, 0.0], physicsClientId=c)

    def touching(link: int) -> bool:
        return any(pt[8] < TOUCH_DISTANCE for pt in
                   p.getContactPoints(body, obj, linkIndexA=link, physicsClientId=c))

    def record(phase: str) -> None:
        if trace is None:
            return
        q = [s[0] for s in p.getJointStates(body, [_LEFT, _RIGHT], physicsClientId=c)]
        link = p.getLinkState(body, _PALM, computeForwardKinematics=True, physicsClientId=c)
        trace.append({
            "phase": phase,
            "object": p.getBasePositionAndOrientation(obj, physicsClientId=c)[0],
            "object_pose": sim.object_pose(obj),
            "gripper": link[4],
            "gripper_pose": pose_matrix(np.asarray(link[4]), from_xyzw(np.asarray(link[5]))),
            "fingers": q, "gap": q[1] - q[0] - 2 * off,
            "contacts": [sum(pt[8] < TOUCH_DISTANCE for pt in p.getContactPoints(
                body, obj, linkIndexA=j, physicsClientId=c)) for j in (_PALM, _LEFT, _RIGHT)]})

    def outcome() -> GraspTrial:
        com = np.asarray(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0])
        touch = [touching(j) for j in (_LEFT, _RIGHT)]
        lift = float(com[2] - rest_com[2])
        return GraspTrial(bool(lift >= cfg.min_lift and all(touch)), lift, touch[0], touch[1])

    # Fingers held open during the approach.
    limit_fingers(0.0)
    p.setJointMotorControlArray(body, [_LEFT, _RIGHT], p.POSITION_CONTROL,
                                targetPositions=[opened[_LEFT], opened[_RIGHT]],
                                forces=[g.grip_force] * 2, physicsClientId=c)
    x_axis = rot[:, 0]
    n = round(travel / cfg.approach_speed / dt)
    for i in range(1, n + 1):
        ax, ay, az = (x_axis * (travel * i / n)).tolist()
        drive(ax, ay, az, 0.0)
        p.stepSimulation(physicsClientId=c)
    gx, gy, gz = (x_axis * travel).tolist()
    drive(gx, gy, gz, 0.0)
    record("approach")

    if pre_close > 0:
        shut = min(pre_close, stop0, open_w / 2)
        p.resetJointState(body, _LEFT, opened[_LEFT] + shut, physicsClientId=c)
        p.resetJointState(body, _RIGHT, opened[_RIGHT] - shut, physicsClientId=c)
    close_fingers(cfg.close_speed)
    still = 0
    settle = max(1, round(cfg.settle_time / dt))
    for _ in range(round(cfg.close_time / dt)):
        limit_fingers(0.0)
        p.stepSimulation(physicsClientId=c)
        record("closing")
        if not cfg.early_stop:
            continue
        (q_l, v_l, *_), (q_r, v_r, *_) = p.getJointStates(body, [_LEFT, _RIGHT],
                                                          physicsClientId=c)
        if q_l > closed_l - 5e-4 and q_r < closed_r + 5e-4:
            break  # closed on nothing (the gear and the stops then jitter for good)
        # Still fingers (on the object, at a stop, or both) stay still: the close is over.
        still = still + 1 if max(abs(v_l), abs(v_r)) < cfg.settle_speed else 0
        if still >= settle:
            break
    record("close")
    if cfg.early_stop and held[0] >= -off - 1e-4 and not (touching(_LEFT)
                                                              and touching(_RIGHT)):
        return outcome()  # closed all the way on fewer than two contacts: nothing to lift

    if cfg.lift_iterations != cfg.solver_iterations:
        p.setPhysicsEngineParameter(numSolverIterations=cfg.lift_iterations,
                                    physicsClientId=c)
    # Lift and hold: the finger limits and the contacts are looked at every `every` steps
    # (about 10 ms; each look costs about a fifth of a step), and every step while the
    # table stop is what limits the fingers.
    every = max(1, round(0.01 / dt))
    lost = 0
    table_on = True

    def dropped() -> bool:
        nonlocal lost
        lost = 0 if touching(_LEFT) or touching(_RIGHT) else lost + every
        return lost * dt >= cfg.lost_time

    def watch_table() -> None:
        # The object's contacts with the table are switched off while it is surely clear of
        # it: above it by 1 cm plus twice what it can fall before the next look. Measured on
        # the 200-grasp sample: 10-20 us of a 60-100 us step for the one-piece objects.
        nonlocal table_on
        (_, _, z), _ = p.getBasePositionAndOrientation(obj, physicsClientId=c)
        (_, _, vz), _ = p.getBaseVelocity(obj, physicsClientId=c)
        on = z - model.radius < 0.01 + 2 * abs(vz) * every * dt
        if on != table_on:
            p.setCollisionFilterPair(obj, sim.table, -1, -1, int(on), physicsClientId=c)
            table_on = on

    n = max(1, round(cfg.lift_time / dt))
    for i in range(1, n + 1):
        h = lift_profile(cfg.lift_height, n * dt, cfg.lift_acceleration, i * dt)
        drive(gx, gy, gz + h, 0.0)
        if i % every == 0 or stop0 + h * stop_rate < open_w / 2:
            limit_fingers(h)
        if i % every == 0:
            watch_table()
        p.stepSimulation(physicsClientId=c)
        if i % every == 0:
            record("lifting")
        if cfg.early_stop and i % every == 0 and dropped():
            record("lift")
            return outcome()
    record("lift")
    top = gz + cfg.lift_height
    n = round(cfg.hold_time / dt)
    fade = min(cfg.shake_ramp, n * dt / 2)
    fade_out = round(fade / dt) if cfg.skip_fade_out else 0
    for i in range(1, n + 1):
        phase = 2 * math.pi * cfg.shake_hz * i * dt
        # Faded in and out: no jump in velocity (a jump's acceleration would be its size /
        # time_step, so outcomes would hang on the step).
        ramp = min(1.0, i * dt / fade, (n - i) * dt / fade) if fade > 0 else float(i < n)
        r = cfg.shake_radius * ramp
        drive(gx + r * math.sin(phase), gy + r * (1 - math.cos(phase)), top,
              cfg.shake_twist * ramp * math.sin(phase))
        if i % every == 0:
            limit_fingers(cfg.lift_height)
            watch_table()
        p.stepSimulation(physicsClientId=c)
        if i % every == 0:
            record("holding")
        if cfg.early_stop and i % every == 0 and dropped():
            break
        if cfg.early_stop and i >= n - fade_out:
            break  # the fade-out only eases the shake: what survived its peak stays held
    record("hold")
    return outcome()
