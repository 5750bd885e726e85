"""The capture scene of the thesis: a table, the camera rig, the two arm bases and the
basket, and one catalogue object dropped at a random place in view and settled by physics.

Deterministic from a Generator: the object's spawn orientation and place are drawn from it,
and pybullet is deterministic for a given start.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from grasp_bench.config import require
from grasp_bench.transforms import random_quaternion

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


@dataclass(frozen=True)
class SceneConfig:
    """Where objects are spawned and what stands around them (metres, world frame).

    The object is kept in view: its centre is drawn from x in ``spawn_x`` and y in
    ``spawn_y`` + r, r the radius of the sphere about its centre of mass that holds it (it may
    come to rest on any side). The camera's view meets the table from
    y = 0.28 m, where each object covers the most pixels: small objects (a 5 cm ball, a fork
    seen edge-on) give the 800 points preprocessing needs only this close.
    """

    spawn_x: tuple[float, float] = (-0.12, 0.12)
    spawn_y: tuple[float, float] = (0.30, 0.40)
    #: Height of the object's lowest point above the table when it is dropped.
    drop_height: float = 0.02
    #: Longest simulated settling time (s); an object still moving then is used as it lies.
    settle_time: float = 2.0
    #: The two UR5e bases (recorded for execution later).
    arm_bases: tuple[tuple[float, float, float], ...] = ((-0.25, 0.0, 0.0), (0.25, 0.0, 0.0))
    #: The basket behind the object: whether it is there, its centre (x, y), its outer size
    #: (x, y, z) and wall thickness. Preprocessing drops every point past y = 0.9.
    basket: bool = True
    basket_centre: tuple[float, float] = (0.0, 1.12)
    basket_size: tuple[float, float, float] = (0.40, 0.30, 0.15)
    basket_wall: float = 0.005
    #: The table top: a rectangle at z = 0, x and y ranges.
    table_x: tuple[float, float] = (-1.0, 1.0)
    table_y: tuple[float, float] = (-0.5, 2.5)

    def __post_init__(self) -> None:
        for name in ("spawn_x", "spawn_y", "table_x", "table_y"):
            lo, hi = getattr(self, name)
            require(lo <= hi, f"{name} must be (low, high) with low <= high")
        require(self.drop_height >= 0 and self.settle_time > 0,
                "need drop_height >= 0 and settle_time > 0")
        require(min(self.basket_size) > 2 * self.basket_wall > 0,
                "basket walls must be thinner than half the basket")


@dataclass(frozen=True)
class Placement:
    """Where an object ended up: its settled pose (4, 4) and how settling went."""

    name: str
    pose: np.ndarray
    spawn_quaternion: np.ndarray
    spawn_xy: np.ndarray
    settled: bool
    settle_time: float


def place_object(catalogue: Catalogue, name: str, cfg: SceneConfig, rng: np.random.Generator
                 ) -> Placement:
    """Drop object ``name`` at a random place in view, in a random orientation, and let it
    settle on the table (pybullet, see physics.drop_object)."""
    from grasp_bench.simulation.physics import drop_object

    mesh = catalogue.mesh(name)
    # The object may come to rest on any side, so keep the whole sphere it sweeps in view.
    com = np.asarray(catalogue.entry(name).center_mass)
    radius = float(np.linalg.norm(np.asarray(mesh.vertices) - com, axis=1).max())
    q = random_quaternion(rng)
    xy = np.array([rng.uniform(*cfg.spawn_x), rng.uniform(*cfg.spawn_y) + radius])
    result = drop_object(catalogue, name, xy, q, height=cfg.drop_height,
                         duration=cfg.settle_time, stop_at_rest=True, depth=False)
    return Placement(name, result.final_pose, q, xy, result.settled, result.rest_time)


def _box_mesh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2.0)
    return np.asarray(box.vertices), np.asarray(box.faces)


def table_mesh(cfg: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """The table as a 2 cm slab whose top is z = 0 (for renderers without a plane)."""
    return _box_mesh(np.array([cfg.table_x[0], cfg.table_y[0], -0.02]),
                     np.array([cfg.table_x[1], cfg.table_y[1], 0.0]))


def static_meshes(cfg: SceneConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """What stands on the table besides the object: the basket (an open box), if configured,
    as (vertices, faces) in the world frame. The table itself is a plane (SceneConfig
    table_x, table_y), which camera.render_depth intersects analytically."""
    if not cfg.basket:
        return []
    v, f = _basket(tuple(cfg.basket_centre), tuple(cfg.basket_size), cfg.basket_wall)
    return [(v.copy(), f.copy())]


@functools.lru_cache(maxsize=8)
def _basket(centre: tuple[float, ...], size: tuple[float, ...], wall: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """The basket's mesh, made once per shape (a boolean difference, 6 ms a capture)."""
    import trimesh

    cx, cy = centre
    sx, sy, sz = size
    outer = trimesh.creation.box(extents=(sx, sy, sz))
    inner = trimesh.creation.box(extents=(sx - 2 * wall, sy - 2 * wall, sz))
    inner.apply_translation((0.0, 0.0, wall))
    basket = outer.difference(inner, engine="manifold")
    basket.apply_translation((cx, cy, sz / 2.0))
    return np.asarray(basket.vertices), np.asarray(basket.faces)


def posed_mesh(catalogue: Catalogue, name: str, pose: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The true mesh of ``name`` moved to ``pose``: (vertices (n, 3) world frame, faces)."""
    return catalogue.posed_mesh(name, pose)
