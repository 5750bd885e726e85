"""The grasp trial's rig: a pybullet world (one per process and time step, emptied between
trials) with the object on its table and the Robotiq 2F-140 on a stiff gantry, and each step
of a trial (approach, close, lift, hold) as a method over their shared state."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from grasp_bench.simulation.feasibility import ObjectModel, TrialPlan
from grasp_bench.simulation.gripper import LEFT, PALM, GripperConfig, gripper_boxes
from grasp_bench.simulation.physics import COLLISION_MARGIN, KeptWorlds, Simulator
from grasp_bench.simulation.trial_config import GraspTrialConfig
from grasp_bench.transforms import from_xyzw, matrix_to_quat, pose_matrix, to_xyzw

__all__ = ["GANTRY_FORCE", "GANTRY_INERTIA", "GANTRY_LINK_MASS", "GANTRY_TORQUE", "GEAR_ERP",
           "GEAR_FORCE", "GEAR_RATIO", "TOUCH_DISTANCE", "TrialRig", "clear_worlds",
           "lift_profile"]

#: Joints of the gripper body: a fixed gantry (world x, y, z, then a turn about the vertical)
#: carries the palm on a fixed joint; the fingers slide on the palm's y axis.
_X, _Y, _Z, _YAW, _PALM, _LEFT, _RIGHT = range(7)
_GANTRY = [_X, _Y, _Z, _YAW]

#: Force (N) and torque (N m) limits of the gantry's motors: an arm's stiffness, far above
#: anything the grip can push back with (2 x 125 N at most).
GANTRY_FORCE = 2000.0
GANTRY_TORQUE = 200.0
#: Mass (kg) and moments of inertia (kg m^2) of each of the gantry's four shapeless links:
#: light, as the solver converged worse with 1 kg links next to the fingers
#: (docs/PHYSICS_TRIAL.md#masses-and-motors).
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

#: The gantry's motor limits and gains, in _GANTRY's order.
_FORCES = [GANTRY_FORCE] * 3 + [GANTRY_TORQUE]
_GAINS = [1.0] * 4
_ZEROS = [0.0] * 4

#: One trial world per process and time step, emptied between trials; reset every 1,000
#: (which empties its cache of collision shapes). Kept rather than reset: a reset and new
#: collision shapes cost 4-10 ms a trial.
TRIAL_WORLDS = KeptWorlds(1000)


def _world(time_step: float, iterations: int, cone_friction: bool = True,
           residual: float = 1e-7) -> Simulator:
    """This process's trial world for ``time_step``, emptied of the last trial's bodies, with
    ``iterations`` solver iterations a step."""
    sim = TRIAL_WORLDS.get(time_step, iterations)
    sim.p.setPhysicsEngineParameter(numSolverIterations=int(iterations),
                                    fixedTimeStep=float(time_step),
                                    enableConeFriction=int(cone_friction),
                                    solverResidualThreshold=float(residual),
                                    physicsClientId=sim.client)
    return sim


def clear_worlds() -> None:
    """Close this process's trial worlds: the next trial starts in a fresh one."""
    TRIAL_WORLDS.clear()


def _look_every(dt: float) -> int:
    """Steps between looks at the contacts and limits in the lift and hold (about 10 ms)."""
    return max(1, round(0.01 / dt))


def lift_profile(height: float, duration: float, acceleration: float, t: float) -> float:
    """Height (m) at time ``t`` (s) of a lift of ``height`` (m) in ``duration`` (s): constant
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


class TrialRig:
    """One grasp trial's world and the steps that run in it, in this order: place_object,
    build_gripper, approach, close, then (unless closed_on_nothing) lift and, if the object
    stayed, hold; measure at the end.

    Parameters
    ----------
    model
        The object (feasibility.object_model).
    plan
        Where the simulation starts and what stops the fingers (feasibility.plan_trial).
    g, cfg
        The gripper and how the grasp is executed.
    dt
        Simulation step (s).
    trace
        When a list, the steps append records to it (see grasp_trial).

    Creating a rig takes this process's trial world for ``dt`` and empties it.
    """

    def __init__(self, model: ObjectModel, plan: TrialPlan, g: GripperConfig,
                 cfg: GraspTrialConfig, dt: float, trace: list[dict[str, Any]] | None = None):
        self.model, self.plan, self.g, self.cfg, self.dt, self.trace = (
            model, plan, g, cfg, dt, trace)
        #: Half a pad's thickness (m): a finger joint's position is its pad's centre.
        self.off = off = g.pad_thickness / 2
        self.sim = _world(dt, cfg.solver_iterations, cfg.cone_friction, cfg.solver_residual)
        self.p, self.c = self.sim.p, self.sim.client
        self.obj = self.body = -1
        self.rest_com = np.zeros(3)
        #: The finger joints (m) opened, and closed all the way.
        self.opened = {_LEFT: -(plan.open_width / 2 + off), _RIGHT: plan.open_width / 2 + off}
        self.closed = (-off, off)
        #: The closest each finger has come so far (the ratchet of limit_fingers).
        self.held = [self.opened[_LEFT], self.opened[_RIGHT]]
        #: The finger limits as last set: left lower, upper, right lower, upper.
        self.limits = [math.nan] * 4
        #: The grasp pose as an offset (m) of the gantry from the start (set by approach).
        self.at = (0.0, 0.0, 0.0)
        #: Lift and hold look at the finger limits and the contacts every `every` steps
        #: (about 10 ms; each look costs about a fifth of a step).
        self.every = _look_every(dt)
        self.lost = 0
        self.table_on = True
        #: Whether lift may decide a success (GraspTrialConfig.decide_in_lift); scene trials
        #: switch it off, as the loop reads every object's pose after the whole lift and hold.
        self.may_decide = cfg.early_stop and cfg.decide_in_lift
        #: How much of the lift (m) was left when the lift decided a success (None: it did not).
        self.decided: float | None = None
        #: The lift's recent (time, object pose against the palm) while it may decide.
        self.window: list[tuple[float, np.ndarray, np.ndarray]] = []

    def place_object(self, object_pose: np.ndarray) -> None:
        """Spawn the object at ``object_pose`` ((4, 4) float64, object frame in the world)."""
        p, c = self.p, self.c
        self.obj = obj = self.spawn(self.model, object_pose)
        self.rest_com = np.asarray(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0])

    def spawn(self, model: ObjectModel, object_pose: np.ndarray) -> int:
        """Spawn ``model`` at ``object_pose`` with the trial's contact settings; its body id
        (place_object for the grasped object; scene trials add its neighbours with it)."""
        sim, p, c = self.sim, self.p, self.c
        obj = sim.add_object(
            model.entry, model.collision_file, object_pose[:3, 3],
            matrix_to_quat(object_pose[:3, :3]), inertia=model.inertia,
            shape=sim.collision_shape(model.collision_file, COLLISION_MARGIN))
        # Friction anchors keep a squeezed object from creeping between the pads; contacts
        # over 5 mm apart leave the solver (docs/PHYSICS_TRIAL.md#why-the-measurements).
        p.changeDynamics(obj, -1, frictionAnchor=1, contactProcessingThreshold=0.005,
                         physicsClientId=c)
        # pybullet hands a removed body's id to the next body and keeps its collision filters:
        # switch the table back on (watch_table may have left it off for the last trial's).
        p.setCollisionFilterPair(obj, sim.table, -1, -1, 1, physicsClientId=c)
        return int(obj)

    def _gripper_body(self) -> int:
        """The gripper as one multibody at the start pose: gantry, palm, two fingers."""
        sim, p, c, cfg = self.sim, self.p, self.c, self.cfg
        centres, half = gripper_boxes(0.0, self.g)
        # Sharp box edges, like the objects' (Bullet rounds a box's edges by its margin).
        palm = sim.box_shape(half[PALM], centres[PALM], COLLISION_MARGIN)
        finger = sim.box_shape(half[LEFT], margin=COLLISION_MARGIN)
        unit = [0.0, 0.0, 0.0, 1.0]
        orn = to_xyzw(self.plan.quaternion).tolist()
        body = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, basePosition=self.plan.start.tolist(),
            linkMasses=[GANTRY_LINK_MASS] * 4 + [cfg.palm_mass, cfg.finger_mass,
                                                 cfg.finger_mass],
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
            # The gantry's links carry no shape; give them a solid's inertia so the
            # articulated body is well conditioned.
            p.changeDynamics(body, j, localInertiaDiagonal=[GANTRY_INERTIA] * 3,
                             physicsClientId=c)
        return int(body)

    def build_gripper(self) -> None:
        """Spawn the gripper opened at the start pose, its fingers geared, out of the table's
        contacts (the table stops are joint limits, see limit_fingers)."""
        p, c, g, cfg, off = self.p, self.c, self.g, self.cfg, self.off
        self.body = body = self._gripper_body()
        for j in (_LEFT, _RIGHT):
            p.resetJointState(body, j, self.opened[j], physicsClientId=c)
            p.changeDynamics(body, j, lateralFriction=cfg.pad_friction,
                             jointLowerLimit=-(g.max_width / 2 + off), jointUpperLimit=-off,
                             physicsClientId=c)
        p.changeDynamics(body, _RIGHT, jointLowerLimit=off, jointUpperLimit=g.max_width / 2 + off,
                         physicsClientId=c)
        p.changeDynamics(body, _PALM, lateralFriction=cfg.pad_friction, physicsClientId=c)
        # The 2F-140's linkage moves its fingers symmetrically: without the gear a can's weight
        # slid both fingers along the closing axis (docs/PHYSICS_TRIAL.md#why-the-measurements).
        gear = p.createConstraint(body, _LEFT, body, _RIGHT, p.JOINT_GEAR, [0, 1, 0], [0, 0, 0],
                                  [0, 0, 0], physicsClientId=c)
        p.changeConstraint(gear, gearRatio=GEAR_RATIO, maxForce=GEAR_FORCE, erp=GEAR_ERP,
                           physicsClientId=c)
        for j in (_PALM, _LEFT, _RIGHT):
            p.setCollisionFilterPair(body, self.sim.table, j, -1, 0, physicsClientId=c)

    def limit_fingers(self, lift: float) -> None:
        """Refresh the finger joint limits with the gripper ``lift`` (m) above the grasp pose.

        The closed side is at the table stop (which recedes as the gripper rises), the open
        side ratcheted to the fingers' closest approach so far: the drive is not
        backdrivable, a contact cannot push the fingers open
        (docs/PHYSICS_TRIAL.md#why-the-measurements).
        """
        p, c, body, opened, held, limits = (self.p, self.c, self.body, self.opened, self.held,
                                            self.limits)
        closed_l, closed_r = self.closed
        stop = self.plan.table_stop + lift * self.plan.table_stop_rate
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

    def drive(self, x: float, y: float, z: float, yaw: float) -> None:
        """Set the gantry's targets: offsets (m) from the start and a turn (rad).

        Position motors with both gains 1: each step the joint moves exactly to its target
        (btMultiBodyJointMotor: velocity = (target - q) / dt), unless a contact needs more
        than the motor's force.
        """
        self.p.setJointMotorControlArray(self.body, _GANTRY, self.p.POSITION_CONTROL,
                                         targetPositions=[x, y, z, yaw],
                                         targetVelocities=_ZEROS, forces=_FORCES,
                                         positionGains=_GAINS, velocityGains=_GAINS,
                                         physicsClientId=self.c)

    def touching(self, link: int, obj: int | None = None) -> bool:
        """Whether the object (or body ``obj``) touches gripper link ``link`` (within
        TOUCH_DISTANCE)."""
        return any(pt[8] < TOUCH_DISTANCE for pt in
                   self.p.getContactPoints(self.body, self.obj if obj is None else obj,
                                           linkIndexA=link, physicsClientId=self.c))

    def grips(self, obj: int) -> bool:
        """Whether body ``obj`` touches both fingers."""
        return self.touching(_LEFT, obj) and self.touching(_RIGHT, obj)

    def record(self, phase: str) -> None:
        """Append a trace record of ``phase`` (see grasp_trial), when tracing."""
        if self.trace is None:
            return
        p, c, body, obj = self.p, self.c, self.body, self.obj
        q = [s[0] for s in p.getJointStates(body, [_LEFT, _RIGHT], physicsClientId=c)]
        link = p.getLinkState(body, _PALM, computeForwardKinematics=True, physicsClientId=c)
        self.trace.append({
            "phase": phase,
            "object": p.getBasePositionAndOrientation(obj, physicsClientId=c)[0],
            "object_pose": self.sim.object_pose(obj),
            "gripper": link[4],
            "gripper_pose": pose_matrix(np.asarray(link[4]), from_xyzw(np.asarray(link[5]))),
            "fingers": q, "gap": q[1] - q[0] - 2 * self.off,
            "contacts": [sum(pt[8] < TOUCH_DISTANCE for pt in p.getContactPoints(
                body, obj, linkIndexA=j, physicsClientId=c)) for j in (_PALM, _LEFT, _RIGHT)]})

    def approach(self) -> None:
        """Move the open gripper along the approach from the start to the grasp pose."""
        p, c, cfg, dt, travel = self.p, self.c, self.cfg, self.dt, self.plan.travel
        self.limit_fingers(0.0)
        # Fingers held open during the approach.
        p.setJointMotorControlArray(self.body, [_LEFT, _RIGHT], p.POSITION_CONTROL,
                                    targetPositions=[self.opened[_LEFT], self.opened[_RIGHT]],
                                    forces=[self.g.grip_force] * 2, physicsClientId=c)
        x_axis = self.plan.rotation[:, 0]
        n = round(travel / cfg.approach_speed / dt)
        for i in range(1, n + 1):
            ax, ay, az = (x_axis * (travel * i / n)).tolist()
            self.drive(ax, ay, az, 0.0)
            p.stepSimulation(physicsClientId=c)
        gx, gy, gz = (x_axis * travel).tolist()
        self.at = (gx, gy, gz)
        self.drive(gx, gy, gz, 0.0)
        self.record("approach")

    def close(self) -> None:
        """Close the fingers (their free travel skipped, see TrialPlan.pre_close) until they
        are still or closed on nothing, at most ``cfg.close_time``."""
        p, c, body, cfg, dt, plan = self.p, self.c, self.body, self.cfg, self.dt, self.plan
        if plan.pre_close > 0:
            shut = min(plan.pre_close, plan.table_stop, plan.open_width / 2)
            p.resetJointState(body, _LEFT, self.opened[_LEFT] + shut, physicsClientId=c)
            p.resetJointState(body, _RIGHT, self.opened[_RIGHT] - shut, physicsClientId=c)
        # One motor, on the left finger, drives both through the gear (twice the grip force:
        # each pad then presses with grip_force; docs/PHYSICS_TRIAL.md#masses-and-motors).
        p.setJointMotorControlArray(body, [_LEFT, _RIGHT], p.VELOCITY_CONTROL,
                                    targetVelocities=[cfg.close_speed, 0.0],
                                    forces=[2 * self.g.grip_force, 0.0], physicsClientId=c)
        closed_l, closed_r = self.closed
        still = 0
        settle = max(1, round(cfg.settle_time / dt))
        for _ in range(round(cfg.close_time / dt)):
            self.limit_fingers(0.0)
            p.stepSimulation(physicsClientId=c)
            self.record("closing")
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
        self.record("close")

    def closed_on_nothing(self) -> bool:
        """Whether the fingers closed all the way on fewer than two contacts."""
        return self.held[0] >= -self.off - 1e-4 and not (self.touching(_LEFT)
                                                         and self.touching(_RIGHT))

    def dropped(self) -> bool:
        """Whether the object has touched neither finger for ``cfg.lost_time`` (called every
        `every` steps)."""
        self.lost = 0 if self.touching(_LEFT) or self.touching(_RIGHT) else self.lost + self.every
        return self.lost * self.dt >= self.cfg.lost_time

    def watch_table(self) -> None:
        """Switch the object's table contacts off while it is surely clear of the table:
        above it by 1 cm plus twice what it can fall before the next look (a cheaper step;
        docs/PHYSICS_TRIAL.md#why-the-measurements)."""
        p, c, obj = self.p, self.c, self.obj
        (_, _, z), _ = p.getBasePositionAndOrientation(obj, physicsClientId=c)
        (_, _, vz), _ = p.getBaseVelocity(obj, physicsClientId=c)
        on = z - self.model.radius < 0.01 + 2 * abs(vz) * self.every * self.dt
        if on != self.table_on:
            p.setCollisionFilterPair(obj, self.sim.table, -1, -1, int(on), physicsClientId=c)
            self.table_on = on

    def lift(self) -> bool:
        """Lift ``cfg.lift_height`` along lift_profile; False when the object dropped on the
        way (with ``cfg.early_stop``)."""
        p, c, cfg = self.p, self.c, self.cfg
        if cfg.lift_iterations != cfg.solver_iterations:
            p.setPhysicsEngineParameter(numSolverIterations=cfg.lift_iterations,
                                        physicsClientId=c)
        if cfg.lift_time_step is not None and cfg.lift_time_step != self.dt:
            # The lift and the hold at their own step (the hold reads self.dt and self.every).
            self.dt = float(cfg.lift_time_step)
            self.every = _look_every(self.dt)
            p.setPhysicsEngineParameter(fixedTimeStep=self.dt, physicsClientId=c)
        dt, every = self.dt, self.every
        gx, gy, gz = self.at
        stop0, stop_rate = self.plan.table_stop, self.plan.table_stop_rate
        n = max(1, round(cfg.lift_time / dt))
        for i in range(1, n + 1):
            h = lift_profile(cfg.lift_height, n * dt, cfg.lift_acceleration, i * dt)
            self.drive(gx, gy, gz + h, 0.0)
            # Every step while the table stop is what limits the fingers.
            if i % every == 0 or stop0 + h * stop_rate < self.plan.open_width / 2:
                self.limit_fingers(h)
            if i % every == 0:
                self.watch_table()
            p.stepSimulation(physicsClientId=c)
            if i % every == 0:
                self.record("lifting")
            if cfg.early_stop and i % every == 0 and self.dropped():
                self.record("lift")
                return False
            if (self.may_decide and i % every == 0 and i >= cfg.decide_from * n
                    and self.held_still(i * dt)):
                self.decided = cfg.lift_height - h
                break
        self.record("lift")
        return True

    def held_still(self, t: float) -> bool:
        """Whether the lift can decide a success at time ``t`` (s) (see
        GraspTrialConfig.decide_in_lift); called every `every` steps from decide_from on."""
        p, c, cfg, window = self.p, self.c, self.cfg, self.window
        pos, orn = p.getBasePositionAndOrientation(self.obj, physicsClientId=c)
        if pos[2] - self.rest_com[2] < cfg.min_lift + cfg.decide_margin or self.lost or not (
                self.grips(self.obj)):
            window.clear()
            return False
        palm = p.getLinkState(self.body, _PALM, physicsClientId=c)
        inv_pos, inv_orn = p.invertTransform(palm[4], palm[5])
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, pos, orn)
        window.append((t, np.asarray(rel_pos), np.asarray(rel_orn)))
        old = [w for w in window if t - w[0] >= cfg.decide_window - 1e-9]
        if not old:
            return False
        t0, pos0, orn0 = old[-1]
        span = t - t0
        turn = 2.0 * math.acos(min(1.0, abs(float(np.dot(window[-1][2], orn0)))))
        return bool(np.linalg.norm(window[-1][1] - pos0) <= cfg.decide_speed * span
                    and turn <= cfg.decide_turn * span)

    def hold(self) -> None:
        """Hold at the top for ``cfg.hold_time``, shaken (see GraspTrialConfig.hold_time)."""
        p, c, cfg, dt, every = self.p, self.c, self.cfg, self.dt, self.every
        gx, gy, gz = self.at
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
            self.drive(gx + r * math.sin(phase), gy + r * (1 - math.cos(phase)), top,
                       cfg.shake_twist * ramp * math.sin(phase))
            if i % every == 0:
                self.limit_fingers(cfg.lift_height)
                self.watch_table()
            p.stepSimulation(physicsClientId=c)
            if i % every == 0:
                self.record("holding")
            if cfg.early_stop and i % every == 0 and self.dropped():
                break
            if cfg.early_stop and i >= n - fade_out:
                break  # the fade-out only eases the shake: what survived its peak stays held
        self.record("hold")

    def execute(self) -> tuple[float, bool, bool]:
        """The trial's steps after place_object, in order (build_gripper, approach, close,
        then lift and hold unless it closed on nothing), and its measure."""
        self.build_gripper()
        self.approach()
        self.close()
        if (not (self.cfg.early_stop and self.closed_on_nothing()) and self.lift()
                and self.decided is None):
            self.hold()
        return self.measure()

    def measure(self) -> tuple[float, bool, bool]:
        """How high (m) the object's centre of mass is above where it lay, and whether it
        touches the left and the right finger."""
        p, c = self.p, self.c
        com = np.asarray(p.getBasePositionAndOrientation(self.obj, physicsClientId=c)[0])
        touch = [self.touching(j) for j in (_LEFT, _RIGHT)]
        # A decided lift counts the height still to go: the object moves with the palm.
        rise = float(com[2] - self.rest_com[2]) + (self.decided or 0.0)
        return rise, touch[0], touch[1]
