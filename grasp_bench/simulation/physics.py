"""pybullet simulation of catalogue objects on the table: spawning with true mass properties
and convex-decomposition collision shapes, settling, and the drop test.

One implementation serves every stage that needs physics (the scene, the labeller's
verification and the scorer), so that what the labels promise is what the scorer checks.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.errors import ConfigError, MissingDependencyError
from grasp_bench.objects.mass import mesh_inertia
from grasp_bench.transforms import (
    from_xyzw,
    matrix_to_quat,
    pose_matrix,
    quat_to_matrix,
    random_quaternion,
    to_xyzw,
)

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue, ObjectEntry

#: Simulation step (s): grasps hinge on millimetre contacts, and at coarser steps a dropped
#: box sank millimetres into the table (docs/PHYSICS_TRIAL.md#world-settings).
TIME_STEP = 1.0 / 1000.0

#: An object is at rest when its centre moves slower than this (m/s) ...
REST_LINEAR = 0.005
#: ... and it turns slower than this (rad/s) ...
REST_ANGULAR = 0.05
#: ... for this long (s).
REST_HOLD = 0.1

#: Collision margin of every object (m): small, so objects rest on the table, still
#: (docs/PHYSICS_TRIAL.md#world-settings).
COLLISION_MARGIN = 0.0002

#: Fraction of a contact's penetration the solver removes each step: more than Bullet's 0.2,
#: so a dropped object does not sink into the table (docs/PHYSICS_TRIAL.md#world-settings).
CONTACT_ERP = 0.8

#: Table friction coefficient; the contact uses the product rule of Bullet (object × table).
TABLE_FRICTION = 1.0


def pybullet_module() -> Any:
    """The pybullet module, imported without its start-up line.

    pybullet's C code prints its build time to standard error when imported, which would
    land among the command line's messages; standard error is pointed at /dev/null for the
    import.
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
        import pybullet
    except ImportError:  # pragma: no cover - pybullet is a hard dependency
        raise MissingDependencyError(
            "pybullet is needed for physics: pip install pybullet"
        ) from None
    finally:
        _flush_c_stdio()
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers, so nothing pybullet wrote waits past the import."""
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush
        pass


class Simulator:
    """A headless pybullet world (DIRECT mode) with gravity and a table plane at z = 0.

    Use as a context manager; each instance owns its own physics client, so several can run
    in one process (one per worker).
    """

    def __init__(self, time_step: float = TIME_STEP, gravity: float = -9.81, *,
                 solver_iterations: int | None = None):
        self.p = pybullet_module()
        self.client = self.p.connect(self.p.DIRECT)
        self.time_step = time_step
        self.gravity = gravity
        self.solver_iterations = solver_iterations
        self._shapes: dict[tuple[Any, ...], int] = {}
        self._setup()

    def _setup(self) -> None:
        """Engine parameters, gravity and the table: what a new world (or a reset) needs."""
        p, c = self.p, self.client
        extra = ({} if self.solver_iterations is None
                 else {"numSolverIterations": int(self.solver_iterations)})
        p.setPhysicsEngineParameter(fixedTimeStep=self.time_step, deterministicOverlappingPairs=1,
                                    contactERP=CONTACT_ERP, physicsClientId=c, **extra)
        p.setGravity(0, 0, self.gravity, physicsClientId=c)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self.table = p.createMultiBody(0, plane, physicsClientId=c)
        p.changeDynamics(self.table, -1, lateralFriction=TABLE_FRICTION, physicsClientId=c)

    def reset(self) -> None:
        """Empty the world back to a fresh one (the table only), keeping the connection.

        pybullet's resetSimulation discards every body, constraint, collision shape and
        contact cache, so what runs next cannot depend on what ran before (test_physics
        checks trials bit for bit against fresh worlds); it costs 0.7 ms against 18 ms for a
        new connection.
        """
        self.p.resetSimulation(physicsClientId=self.client)
        self._shapes.clear()
        self._setup()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.client >= 0 and self.p.isConnected(self.client):
            self.p.disconnect(self.client)
        self.client = -1

    def remove_bodies(self) -> None:
        """Remove every body but the table, the newest first.

        Removing in reverse order of creation leaves Bullet's arrays of objects as they were
        before the bodies came, so what runs next nearly always does not depend on them
        (test_physics checks trials bit for bit against fresh worlds; see KeptWorlds). The
        collision shapes stay for the next bodies (collision_shape, box_shape).
        """
        p, c = self.p, self.client
        bodies = [p.getBodyUniqueId(i, physicsClientId=c)
                  for i in range(p.getNumBodies(physicsClientId=c))]
        for body in sorted(bodies, reverse=True):
            if body != self.table:
                p.removeBody(body, physicsClientId=c)

    def collision_shape(self, collision_file: str | Path, margin: float | None = None) -> int:
        """The collision shape of a convex-decomposition file, loaded once per world (until
        reset; pybullet parses the file anew for every createCollisionShape, 5 ms for a
        96-piece bowl), with collision margin ``margin`` (m) when given (see
        _configured)."""
        key = ("mesh", str(collision_file), margin)
        col = self._shapes.get(key)
        if col is None:
            col = self._shapes[key] = self._configured(self._load(collision_file), margin)
        return col

    def box_shape(self, half_extents: np.ndarray, offset: np.ndarray | None = None,
                  margin: float | None = None) -> int:
        """A box collision shape (half extents (3,) m, centred at ``offset`` (3,) in its
        body's frame; collision margin ``margin`` m when given), made once per world."""
        half = tuple(float(x) for x in half_extents)
        at = tuple(float(x) for x in (offset if offset is not None else np.zeros(3)))
        key = ("box", half, at, margin)
        col = self._shapes.get(key)
        if col is None:
            col = self.p.createCollisionShape(
                self.p.GEOM_BOX, halfExtents=list(half), collisionFramePosition=list(at),
                physicsClientId=self.client)
            self._shapes[key] = col = self._configured(int(col), margin)
        return int(col)

    def _configured(self, shape: int, margin: float | None) -> int:
        """``shape`` with its collision margin set, before any body uses it.

        The margin belongs to the shape, and pybullet sets it only through a body. Set on
        each body that reuses a shape, it re-fit a compound shape's tree of child bounding
        boxes every time; set once, after the first body was made, that body alone started
        from bounding boxes of the old margin. Either way trials depended on the trials
        before them (docs/PHYSICS_TRIAL.md#why-the-measurements), so a throwaway body takes
        the setting.
        """
        if margin is None:
            return shape
        p, c = self.p, self.client
        body = p.createMultiBody(0, shape, basePosition=[0.0, 0.0, -10.0], physicsClientId=c)
        p.changeDynamics(body, -1, collisionMargin=margin, physicsClientId=c)
        p.removeBody(body, physicsClientId=c)
        return shape

    def add_object(self, entry: ObjectEntry, collision_file: str | Path,
                   position: np.ndarray, quaternion_wxyz: np.ndarray,
                   inertia: tuple[np.ndarray, np.ndarray] | None = None,
                   shape: int | None = None) -> int:
        """Spawn a catalogue object; return its body id.

        ``position`` and ``quaternion_wxyz`` place the object frame (not the centre of mass)
        in the world. The inertial frame sits at the entry's centre of mass; ``inertia`` is
        (principal moments (3,) kg m^2, principal axes (3, 3) as columns) in the object frame
        (see mesh_inertia); when None, a solid of the entry's extents is assumed, with equal
        moments mass * mean(extents^2) / 12. ``shape``: a collision shape of
        ``collision_file`` already given COLLISION_MARGIN (collision_shape with the margin);
        when None, a new one is loaded and the margin set on the body.
        """
        p, c = self.p, self.client
        col = shape if shape is not None else self._load(collision_file)
        if inertia is None:
            moments = np.full(3, entry.mass * float(np.mean(np.square(entry.extents))) / 12.0)
            axes = np.eye(3)
        else:
            moments, axes = inertia
        axes_quat = to_xyzw(matrix_to_quat(axes)).tolist()
        body = p.createMultiBody(
            baseMass=entry.mass,
            baseCollisionShapeIndex=col,
            basePosition=[float(x) for x in position],
            baseOrientation=to_xyzw(quaternion_wxyz).tolist(),
            baseInertialFramePosition=[float(x) for x in entry.center_mass],
            baseInertialFrameOrientation=axes_quat,
            physicsClientId=c,
        )
        margin = {} if shape is not None else {"collisionMargin": COLLISION_MARGIN}
        p.changeDynamics(body, -1, lateralFriction=entry.friction,
                         rollingFriction=entry.rolling_friction,
                         spinningFriction=entry.spinning_friction,
                         localInertiaDiagonal=[float(m) for m in moments],
                         physicsClientId=c, **margin)
        return int(body)

    def _load(self, collision_file: str | Path) -> int:
        """A new, uncached collision shape of a convex-decomposition file."""
        p, c = self.p, self.client
        if not Path(collision_file).is_file():
            raise ConfigError(f"{collision_file}: collision shape missing from the catalogue")
        try:
            col = p.createCollisionShape(p.GEOM_MESH, fileName=str(collision_file),
                                         physicsClientId=c)
        except p.error:
            col = -1
        if col < 0:
            raise ConfigError(f"{collision_file}: pybullet cannot load this collision shape; "
                              "rebuild or re-import the catalogue")
        return int(col)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.p.stepSimulation(physicsClientId=self.client)

    def inertial_frame(self, body: int) -> np.ndarray:
        """(4, 4) pose of the body's inertial frame (centre of mass, principal axes) in its
        object frame."""
        info = self.p.getDynamicsInfo(body, -1, physicsClientId=self.client)
        return pose_matrix(np.asarray(info[3]), from_xyzw(np.asarray(info[4])))

    def object_pose(self, body: int) -> np.ndarray:
        """(4, 4) float64 transform of the body's object frame in the world."""
        # getBasePositionAndOrientation reports the inertial frame; undo its offset.
        pos, orn = self.p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        world_com = pose_matrix(np.asarray(pos), from_xyzw(np.asarray(orn)))
        return world_com @ np.linalg.inv(self.inertial_frame(body))

    def velocity(self, body: int) -> tuple[float, float]:
        """(linear speed m/s, angular speed rad/s) of the body."""
        lin, ang = self.p.getBaseVelocity(body, physicsClientId=self.client)
        return float(np.linalg.norm(lin)), float(np.linalg.norm(ang))


class KeptWorlds:
    """Worlds kept one per process and time step, each emptied of the last use's bodies
    (Simulator.remove_bodies) and reset every ``reset_every`` uses (Simulator.reset, which
    also drops the collision shapes that pile up). What runs in one nearly always gives the
    bits it gives in a fresh world (test_physics checks drops and trials so), not always (a
    scene trial once did not), so every job starts from reset worlds
    (reset_kept_worlds)."""

    def __init__(self, reset_every: int):
        self.reset_every = reset_every
        self._worlds: dict[tuple[int, float], Simulator] = {}
        self._uses: dict[tuple[int, float], int] = {}
        _KEPT.append(self)

    def get(self, time_step: float, solver_iterations: int | None = None) -> Simulator:
        """This process's world for ``time_step``, emptied (``solver_iterations`` set when
        it is made)."""
        key = (os.getpid(), float(time_step))
        sim = self._worlds.get(key)
        if sim is None or sim.client < 0 or not sim.p.isConnected(sim.client):
            sim = self._worlds[key] = Simulator(time_step, solver_iterations=solver_iterations)
            self._uses[key] = 0
        elif self._uses[key] >= self.reset_every:
            sim.reset()
            self._uses[key] = 0
        else:
            sim.remove_bodies()
        self._uses[key] += 1
        return sim

    def clear(self) -> None:
        """Close this process's worlds: the next use starts in a fresh one."""
        for sim in self._worlds.values():
            sim.close()
        self._worlds.clear()

    def reset_all(self) -> None:
        """Reset this process's used worlds (Simulator.reset) and their use counts, so that
        what runs next gives what it gives in a fresh process."""
        for key, sim in self._worlds.items():
            if self._uses.get(key) and sim.client >= 0 and sim.p.isConnected(sim.client):
                sim.reset()
                self._uses[key] = 0


#: Every KeptWorlds of this process (reset_kept_worlds).
_KEPT: list[KeptWorlds] = []


def reset_kept_worlds() -> None:
    """Reset every kept world of this process: a job then runs as in a fresh process,
    whatever ran in the process before it. A scene trial of a kept world once depended on
    the trials run before it in that worker (1 of 1,846 robust fractions of ``clutter``),
    so a job's bytes depended on how the jobs were spread over the workers
    (docs/measurements/2026-12-25-speed.md#the-clutter-hash)."""
    for kept in _KEPT:
        kept.reset_all()


#: The drop worlds: kept, as connecting, setting up and disconnecting a world cost 25 ms of
#: a 50 ms drop; reset every 200 drops (each drop loads its collision shape anew).
DROP_WORLDS = KeptWorlds(200)


def drop_world(time_step: float) -> Simulator:
    """This process's drop world for ``time_step``, emptied of the last drop's body."""
    return DROP_WORLDS.get(time_step)


def clear_drop_worlds() -> None:
    """Close this process's drop worlds: the next drop starts in a fresh one."""
    DROP_WORLDS.clear()


@dataclass(frozen=True)
class DropResult:
    """Outcome of dropping one object onto the table."""

    name: str
    settled: bool
    #: Simulated time (s) at which it came to rest for good; inf if it never did.
    rest_time: float
    #: Lowest z (metres) any vertex of the true mesh reached: negative means it sank in.
    min_z: float
    #: Final pose (4, 4) of the object frame.
    final_pose: np.ndarray


def drop_object(catalogue: Catalogue, name: str, xy: np.ndarray, quaternion: np.ndarray, *,
                height: float = 0.02, duration: float = 2.0, stop_at_rest: bool = False,
                time_step: float = TIME_STEP, depth: bool = True) -> DropResult:
    """Drop object ``name`` in orientation ``quaternion`` (w, x, y, z) above the table point
    ``xy`` (metres, world frame), its lowest point ``height`` metres above the table, and
    simulate up to ``duration`` seconds.

    Records when it came to rest (speeds below REST_LINEAR and REST_ANGULAR for REST_HOLD
    seconds, and never moving again) and how deep any true-mesh vertex went below z = 0. With
    ``stop_at_rest`` the simulation ends as soon as the object is at rest (for scenes).
    ``depth=False`` skips the depth (``min_z`` is then nan), which captures do not use.
    """
    entry = catalogue.entry(name)
    mesh = catalogue.mesh(name)
    rot = quat_to_matrix(quaternion)
    hull_v = catalogue.hull_vertices(name)
    lowest = float((hull_v @ rot.T)[:, 2].min())
    position = np.array([float(xy[0]), float(xy[1]), height - lowest])
    steps = round(duration / time_step)
    hold = round(REST_HOLD / time_step)
    sim = drop_world(time_step)
    body = sim.add_object(entry, catalogue.collision_path(name), position, quaternion,
                          inertia=mesh_inertia(mesh, entry.mass, entry.shell))
    # Hull vertices in the body's inertial frame, so that each step needs only the row of
    # the body's rotation that gives world z (the full pose of every step cost 4x the
    # physics itself).
    inertial = sim.inertial_frame(body)
    hull_com = (hull_v - inertial[:3, 3]) @ inertial[:3, :3]
    p, client = sim.p, sim.client
    min_z = np.inf
    still = 0
    rest_step = None
    for i in range(steps):
        p.stepSimulation(physicsClientId=client)
        if depth:
            (_, _, pz), (qx, qy, qz, qw) = p.getBasePositionAndOrientation(
                body, physicsClientId=client)
            z_row = np.array([2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw),
                              1 - 2 * (qx * qx + qy * qy)])
            min_z = min(min_z, pz + float((hull_com @ z_row).min()))
        (vx, vy, vz), (wx, wy, wz) = p.getBaseVelocity(body, physicsClientId=client)
        lin = math.sqrt(vx * vx + vy * vy + vz * vz)
        ang = math.sqrt(wx * wx + wy * wy + wz * wz)
        if lin < REST_LINEAR and ang < REST_ANGULAR:
            still += 1
            if still == hold and rest_step is None:
                rest_step = i - hold + 1
                if stop_at_rest:
                    break
        else:
            still = 0
            rest_step = None
    final = sim.object_pose(body)
    settled = rest_step is not None
    rest_time = (rest_step + 1) * time_step if rest_step is not None else float("inf")
    return DropResult(name, settled, rest_time, float(min_z) if depth else math.nan, final)


def drop_test(catalogue: Catalogue, name: str, rng: np.random.Generator, *,
              duration: float = 2.0, height: float = 0.02,
              time_step: float = TIME_STEP) -> DropResult:
    """Drop object ``name`` from a random orientation above the origin (see drop_object).

    The defaults (2 cm, 2 s) let every catalogue object come to rest
    (docs/PHYSICS_TRIAL.md#world-settings).
    """
    return drop_object(catalogue, name, np.zeros(2), random_quaternion(rng), height=height,
                       duration=duration, time_step=time_step)
