"""Clutter scenes: several catalogue objects on the table, settled together in pybullet.

Two layouts, after VGN (Breyer et al. 2020, docs/stages/clutter.md):

- **pile**: the objects are dropped one after another, in random orientations, into an open
  box standing on the table; when they have settled the box is taken away and they settle
  again, spilling as they may.
- **packed**: each object is set down in one of its stable poses (trimesh's
  ``compute_stable_poses``, drawn by its probability) with a random yaw at a random place; a
  placement that touches an object already there is taken back and tried again elsewhere,
  up to ``packed_attempts`` times, after which the object is left out.

An object whose centre of mass ends outside the workspace (or below the table) is removed,
and the scene says which and why. Deterministic from a Generator: every draw comes from it and
pybullet is deterministic for a given start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from grasp_bench.config import require
from grasp_bench.errors import ConfigError
from grasp_bench.transforms import matrix_to_quat, quat_to_matrix, random_quaternion

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.simulation.physics import Simulator

KINDS = ("pile", "packed")


@dataclass(frozen=True)
class ClutterConfig:
    """Where the objects go and how they are settled (metres, seconds, world frame).

    The workspace is a square on the table, ``workspace_size`` wide, centred at
    ``workspace_centre``: VGN's 0.30 m, placed where the camera of the thesis' rig sees the
    whole of it (its view meets the table from y = 0.28 m).
    """

    workspace_centre: tuple[float, float] = (0.0, 0.55)
    workspace_size: float = 0.50
    #: The pile's box: inner width (m, square), wall height and thickness.
    box_size: float = 0.24
    box_height: float = 0.15
    box_wall: float = 0.01
    #: Each pile object starts this far (m) above the highest point of those already dropped.
    drop_gap: float = 0.02
    #: Packed: placements tried per object before it is left out.
    packed_attempts: int = 10
    #: Longest settling (s) after each pile drop and at the end; it stops early at rest.
    settle_time: float = 3.0
    drop_settle_time: float = 1.0
    #: Physics step (s) for settling.
    time_step: float = 1.0 / 500.0

    def __post_init__(self) -> None:
        require(self.workspace_size > 0 and self.box_size > 0 and self.box_height > 0
                and self.box_wall > 0, "workspace and box sizes must be > 0")
        require(self.box_size < self.workspace_size,
                "the pile's box must fit inside the workspace")
        require(self.packed_attempts >= 1, "packed_attempts must be >= 1")
        require(self.settle_time > 0 and self.drop_settle_time > 0 and self.time_step > 0,
                "settling times and time_step must be > 0")

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The workspace's (x, y) corners: low (2,), high (2,)."""
        c = np.asarray(self.workspace_centre, dtype=np.float64)
        half = self.workspace_size / 2.0
        return c - half, c + half


@dataclass(frozen=True)
class ClutterScene:
    """A settled scene: which objects lie where, and which were removed and why.

    ``names`` and ``poses`` (n, 4, 4; object frame in the world) are the objects left on the
    table, in the order they were drawn; ``removed`` maps each object that is not there to
    "outside" (its centre left the workspace) or "no room" (packed: no free placement).
    """

    kind: str
    names: tuple[str, ...]
    poses: np.ndarray
    removed: tuple[tuple[str, str], ...]
    settled: bool
    settle_time: float


def _add(sim: Simulator, catalogue: Catalogue, name: str, position: np.ndarray,
         q: np.ndarray) -> int:
    from grasp_bench.objects.mass import mesh_inertia

    entry = catalogue.entry(name)
    return sim.add_object(entry, catalogue.collision_path(name), position, q,
                          inertia=mesh_inertia(catalogue.mesh(name), entry.mass, entry.shell))


def _at_rest(sim: Simulator, bodies: list[int]) -> bool:
    from grasp_bench.simulation.physics import REST_ANGULAR, REST_LINEAR

    for body in bodies:
        lin, ang = sim.velocity(body)
        if lin >= REST_LINEAR or ang >= REST_ANGULAR:
            return False
    return True


def settle(sim: Simulator, bodies: list[int], duration: float) -> float:
    """Step until every body is at rest for REST_HOLD seconds, or ``duration`` has passed;
    return the simulated time (inf when it never came to rest)."""
    from grasp_bench.simulation.physics import REST_HOLD

    every = max(1, round(0.01 / sim.time_step))
    hold = max(1, round(REST_HOLD / (every * sim.time_step)))
    still = 0
    steps = round(duration / sim.time_step)
    for i in range(0, steps, every):
        sim.step(every)
        still = still + 1 if _at_rest(sim, bodies) else 0
        if still >= hold:
            return (i + every) * sim.time_step
    return math.inf


def _top(sim: Simulator, bodies: list[int]) -> float:
    """The highest z of the bodies' bounding boxes (0: none)."""
    tops = [sim.p.getAABB(b, physicsClientId=sim.client)[1][2] for b in bodies]
    return float(max(tops, default=0.0))


def _box_walls(sim: Simulator, cfg: ClutterConfig) -> list[int]:
    """The pile's open box: four static walls around the workspace centre."""
    p, c = sim.p, sim.client
    cx, cy = cfg.workspace_centre
    half_in, t, h = cfg.box_size / 2.0, cfg.box_wall / 2.0, cfg.box_height / 2.0
    walls = []
    for dx, dy, hx, hy in ((half_in + t, 0.0, t, half_in + 2 * t),
                           (-half_in - t, 0.0, t, half_in + 2 * t),
                           (0.0, half_in + t, half_in, t),
                           (0.0, -half_in - t, half_in, t)):
        shape = sim.box_shape(np.array([hx, hy, h]))
        walls.append(int(p.createMultiBody(0, shape, basePosition=[cx + dx, cy + dy, h],
                                           physicsClientId=c)))
    return walls


def _pile(sim: Simulator, catalogue: Catalogue, names: list[str], cfg: ClutterConfig,
          rng: np.random.Generator) -> list[int]:
    cx, cy = cfg.workspace_centre
    bodies: list[int] = []
    walls = _box_walls(sim, cfg)
    for name in names:
        q = random_quaternion(rng)
        rot = quat_to_matrix(q)
        # Keep the object's footprint inside the box where it can.
        hull = catalogue.hull_vertices(name) @ rot.T
        reach = np.maximum(cfg.box_size / 2.0 - (hull[:, :2].max(0) - hull[:, :2].min(0)) / 2.0,
                           0.0)
        xy = np.array([cx, cy]) + rng.uniform(-1.0, 1.0, 2) * reach
        centre_xy = (hull[:, :2].max(0) + hull[:, :2].min(0)) / 2.0
        z = max(_top(sim, bodies), 0.0) + cfg.drop_gap - float(hull[:, 2].min())
        bodies.append(_add(sim, catalogue, name, np.append(xy - centre_xy, z), q))
        settle(sim, bodies, cfg.drop_settle_time)
    for wall in reversed(walls):
        sim.p.removeBody(wall, physicsClientId=sim.client)
    return bodies


_STABLE: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}


def stable_poses(catalogue: Catalogue, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The object's stable resting poses on a plane (k, 4, 4) and their probabilities (k,),
    from trimesh's quasi-static analysis of its convex hull (cached per mesh)."""
    import trimesh

    key = (str(catalogue.root), catalogue.entry(name).sha256)
    if key not in _STABLE:
        mesh = catalogue.mesh(name)
        poses, probs = trimesh.poses.compute_stable_poses(
            mesh, center_mass=np.asarray(catalogue.entry(name).center_mass), n_samples=1)
        probs = np.asarray(probs, dtype=np.float64)
        if len(poses) == 0 or not probs.sum() > 0:  # pragma: no cover - degenerate hull
            poses, probs = np.eye(4)[None], np.ones(1)
        _STABLE[key] = (np.asarray(poses, dtype=np.float64), probs / probs.sum())
    return _STABLE[key]


def _overlaps(sim: Simulator, body: int, others: list[int]) -> bool:
    p, c = sim.p, sim.client
    for other in others:
        if p.getClosestPoints(body, other, 0.0, physicsClientId=c):
            return True
    return False


def _packed(sim: Simulator, catalogue: Catalogue, names: list[str], cfg: ClutterConfig,
            rng: np.random.Generator) -> tuple[list[int], list[str], list[str]]:
    lo, hi = cfg.bounds()
    bodies: list[int] = []
    placed: list[str] = []
    left_out: list[str] = []
    for name in names:
        poses, probs = stable_poses(catalogue, name)
        for _ in range(cfg.packed_attempts):
            rest = poses[int(rng.choice(len(poses), p=probs))]
            yaw = rng.uniform(-math.pi, math.pi)
            turn = np.array([[math.cos(yaw), -math.sin(yaw), 0.0],
                             [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
            rot = turn @ rest[:3, :3]
            hull = catalogue.hull_vertices(name) @ rot.T
            span_lo, span_hi = hull[:, :2].min(0), hull[:, :2].max(0)
            # The whole footprint inside the workspace (where it fits at all).
            x0, x1 = lo - span_lo, hi - span_hi
            xy = rng.uniform(np.minimum(x0, x1), np.maximum(x0, x1))
            z = 0.001 - float(hull[:, 2].min())
            body = _add(sim, catalogue, name, np.append(xy, z), matrix_to_quat(rot))
            sim.p.performCollisionDetection(physicsClientId=sim.client)
            if not _overlaps(sim, body, bodies):
                bodies.append(body)
                placed.append(name)
                break
            sim.p.removeBody(body, physicsClientId=sim.client)
        else:
            left_out.append(name)
    return bodies, placed, left_out


def build_scene(catalogue: Catalogue, names: list[str] | tuple[str, ...], kind: str,
                cfg: ClutterConfig, rng: np.random.Generator) -> ClutterScene:
    """Lay ``names`` out as a ``kind`` scene ("pile" or "packed") and settle it."""
    from grasp_bench.simulation.physics import Simulator

    if kind not in KINDS:
        raise ConfigError(f"unknown scene kind {kind!r}: use one of {', '.join(KINDS)}")
    if not names:
        raise ConfigError("a scene needs at least one object")
    names = [str(n) for n in names]
    left_out: list[str] = []
    for name in names:
        catalogue.entry(name)  # a clear error for an unknown name
    with Simulator(cfg.time_step) as sim:
        if kind == "pile":
            bodies, placed = _pile(sim, catalogue, names, cfg, rng), names
        else:
            bodies, placed, left_out = _packed(sim, catalogue, names, cfg, rng)
        return _settled(sim, bodies, kind, placed, [(n, "no room") for n in left_out], cfg)


def resettle(catalogue: Catalogue, scene: ClutterScene, names: list[str] | tuple[str, ...],
             poses: np.ndarray, cfg: ClutterConfig) -> ClutterScene:
    """``scene`` after a grasp: ``names`` at ``poses`` (n, 4, 4; where the trial left them, at
    rest or not) set down at rest in a fresh world and settled again, objects whose centre
    left the workspace removed ("outside"); the removals so far are kept."""
    from grasp_bench.simulation.physics import Simulator

    with Simulator(cfg.time_step) as sim:
        bodies = [_add(sim, catalogue, n, p[:3, 3], matrix_to_quat(p[:3, :3]))
                  for n, p in zip(names, poses, strict=True)]
        return _settled(sim, bodies, scene.kind, list(names), list(scene.removed), cfg)


def _settled(sim: Simulator, bodies: list[int], kind: str, placed: list[str],
             removed: list[tuple[str, str]], cfg: ClutterConfig) -> ClutterScene:
    """Settle ``bodies`` (the objects ``placed``) and make the scene of those that stayed in
    the workspace, the others added to ``removed`` as "outside"."""
    rest = settle(sim, bodies, cfg.settle_time)
    poses = [sim.object_pose(b) for b in bodies]
    coms = [np.asarray(sim.p.getBasePositionAndOrientation(b, physicsClientId=sim.client)[0])
            for b in bodies]
    lo, hi = cfg.bounds()
    keep_names: list[str] = []
    keep_poses: list[np.ndarray] = []
    removed = list(removed)
    for name, pose, com in zip(placed, poses, coms, strict=True):
        inside = bool(np.all(com[:2] >= lo) and np.all(com[:2] <= hi) and com[2] > 0.0)
        if inside:
            keep_names.append(name)
            keep_poses.append(pose)
        else:
            removed.append((name, "outside"))
    arr = np.stack(keep_poses) if keep_poses else np.zeros((0, 4, 4))
    return ClutterScene(kind, tuple(keep_names), arr, tuple(removed), math.isfinite(rest), rest)


def scene_meshes(catalogue: Catalogue, scene: ClutterScene) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each object's true mesh at its settled pose, (vertices world frame, faces), in order."""
    from grasp_bench.sensing.scene import posed_mesh

    return [posed_mesh(catalogue, n, p) for n, p in zip(scene.names, scene.poses, strict=True)]

