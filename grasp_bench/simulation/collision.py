"""Collision checks of gripper boxes against the table (z <= 0) and one object mesh, with
python-fcl.

A box collides with a watertight mesh when their surfaces intersect (FCL's box-versus-BVH
test) or when the box lies wholly inside the mesh, which a surface test cannot see: then the
box centre is inside. ``CollisionScene.collide`` is the fast, batched check used by the
labeller; ``collide_reference`` the obvious one (every box through FCL, the table as an FCL
box, containment by trimesh), against which tests hold it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from grasp_bench.simulation.gripper import box_corners

#: Thickness of the FCL table box of the reference check (m); its top face is z = 0.
_TABLE_DEPTH = 1.0


def _fcl() -> Any:
    import importlib

    return importlib.import_module("fcl")


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> Any:
    fcl = _fcl()
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def merge_meshes(meshes: Sequence[tuple[np.ndarray, np.ndarray]]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Several meshes (vertices, faces) as one: vertices (n, 3) float64, faces (m, 3) int64,
    and the index of the mesh each vertex came from (n,)."""
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes])
    v = np.concatenate([np.asarray(v, dtype=np.float64) for v, _ in meshes])
    f = np.concatenate([np.asarray(f, dtype=np.int64) + o
                        for (_, f), o in zip(meshes, offsets[:-1], strict=True)])
    return v, f, np.repeat(np.arange(len(meshes)), np.diff(offsets))


class CollisionScene:
    """The table and one watertight object mesh (world frame), for batched box queries."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, table: bool = True):
        import importlib

        o3d: Any = importlib.import_module("open3d")
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.table = table
        self.lo, self.hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self._object = _bvh(self.vertices, self.faces)
        self._fcl = _fcl()
        self._request = self._fcl.CollisionRequest()
        self._geoms: dict[tuple[float, float, float], Any] = {}
        self._o3d = o3d
        self._ray = o3d.t.geometry.RaycastingScene()
        self._ray.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                o3d.core.Tensor(self.faces.astype(np.uint32)))

    def _box(self, half: np.ndarray) -> Any:
        key = (float(half[0]), float(half[1]), float(half[2]))
        geom = self._geoms.get(key)
        if geom is None:
            geom = self._geoms[key] = self._fcl.Box(*(2 * np.asarray(key)))
        return geom

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Whether points (n, 3) lie inside the mesh (Open3D ray-parity occupancy)."""
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        q = self._o3d.core.Tensor(np.asarray(points, dtype=np.float32))
        return self._ray.compute_occupancy(q).numpy() > 0.5

    def collide(self, centres: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Which boxes collide: centres (g, b, 3), one rotation (g, 3, 3) per row of boxes,
        half extents (g, b, 3); returns (g, b) bool.

        The table test is exact and vectorised (a box meets z <= 0 when a corner does).
        Boxes whose world bounding box misses the mesh's are skipped; the rest go through
        FCL, then the containment test.
        """
        g, b = centres.shape[:2]
        corners = box_corners(centres, rot, half)  # (g, b, 8, 3)
        hit = np.zeros((g, b), dtype=bool)
        if self.table:
            hit |= corners[..., 2].min(axis=-1) < 0.0
        lo, hi = corners.min(axis=2), corners.max(axis=2)
        near = np.all((hi >= self.lo) & (lo <= self.hi), axis=-1) & ~hit
        fcl = self._fcl
        for i, j in zip(*np.nonzero(near), strict=True):
            box = fcl.CollisionObject(self._box(half[i, j]),
                                      fcl.Transform(rot[i], centres[i, j]))
            if fcl.collide(box, self._object, self._request, fcl.CollisionResult()) > 0:
                hit[i, j] = True
        rest = near & ~hit
        if rest.any():
            hit[rest] = self.inside(centres[rest])
        return hit


def collide_reference(vertices: np.ndarray, faces: np.ndarray, centres: np.ndarray,
                      rot: np.ndarray, half: np.ndarray, table: bool = True) -> np.ndarray:
    """The same answer as CollisionScene.collide, the obvious way: every box against an FCL
    table box and the FCL mesh, and trimesh's ray test for a box wholly inside the mesh."""
    import trimesh

    fcl = _fcl()
    obj = _bvh(vertices, faces)
    slab = fcl.CollisionObject(fcl.Box(100.0, 100.0, _TABLE_DEPTH),
                               fcl.Transform(np.array([0.0, 0.0, -_TABLE_DEPTH / 2])))
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces),
                           process=False)
    g, b = centres.shape[:2]
    hit = np.zeros((g, b), dtype=bool)
    for i in range(g):
        for j in range(b):
            box = fcl.CollisionObject(fcl.Box(*(2 * half[i, j])),
                                      fcl.Transform(rot[i], centres[i, j]))
            on_table = table and fcl.collide(box, slab, fcl.CollisionRequest(),
                                             fcl.CollisionResult()) > 0
            on_mesh = fcl.collide(box, obj, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
            hit[i, j] = (on_table or on_mesh
                         or bool(mesh.contains(centres[i, j][None])[0]))
    return hit
