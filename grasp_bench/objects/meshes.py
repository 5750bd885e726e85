"""Mesh-level geometry of the object catalogue: conversion, validation, resting pose, convex
decomposition for physics, and the deterministic files (and sha256) of a mesh (repair:
objects/repair.py).

Everything here works on ``trimesh.Trimesh`` and ``manifold3d.Manifold`` objects in metres,
in the object frame: z up, resting on z = 0, centre of mass at x = y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grasp_bench.errors import BadMeshError

if TYPE_CHECKING:
    import manifold3d
    import trimesh

#: Vertices are snapped to this grid (metres) before writing, so that the last bits of
#: floating-point noise in CSG cannot change a file's sha256.
QUANTUM = 1e-6

#: How an imported mesh comes to rest: its most probable pose, or the one nearest its file's.
POSES = ("as-is", "stable")

#: A vertex this close to the lowest z is part of the support patch (metres).
SUPPORT_TOL = 1e-6


def manifold_to_trimesh(m: manifold3d.Manifold) -> trimesh.Trimesh:
    """Convert a manifold3d solid to a trimesh (vertices float64, faces int64)."""
    import trimesh

    mesh = m.to_mesh()
    return trimesh.Trimesh(
        np.asarray(mesh.vert_properties[:, :3], dtype=np.float64),
        np.asarray(mesh.tri_verts, dtype=np.int64),
        process=False,
    )


def trimesh_to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    """Convert a watertight trimesh to a manifold3d solid; raises BadMeshError if it is not one."""
    import manifold3d

    m = manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )
    if m.status() != manifold3d.Error.NoError or m.is_empty():
        raise BadMeshError(f"mesh is not a valid closed manifold ({m.status()})")
    return m


def canonicalise(mesh: trimesh.Trimesh, quantum: float = QUANTUM) -> trimesh.Trimesh:
    """Move a mesh into the object frame and snap its vertices to the ``quantum`` grid.

    The centre of mass goes to x = y = 0 and the lowest point to z = 0. The mesh must already
    be in its resting orientation.
    """
    import trimesh

    com = np.asarray(mesh.center_mass, dtype=np.float64)
    v = np.asarray(mesh.vertices, dtype=np.float64) - [com[0], com[1], mesh.bounds[0, 2]]
    v = quantise(v, quantum)
    v[:, 2] = np.maximum(v[:, 2], 0.0)
    v += 0.0  # turns -0.0 into 0.0, so equal meshes have equal bytes
    return trimesh.Trimesh(v, np.asarray(mesh.faces, dtype=np.int64), process=False)


def validate(mesh: trimesh.Trimesh, min_volume: float = 1e-9) -> None:
    """Raise BadMeshError (one line, the reason) unless ``mesh`` is a usable solid.

    Usable: at least one face, finite vertices, watertight, consistently wound with positive
    volume of at least ``min_volume`` cubic metres.
    """
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise BadMeshError("empty mesh (no faces)")
    if not np.isfinite(mesh.vertices).all():
        raise BadMeshError("vertices contain NaN or infinite values")
    if not mesh.is_watertight:
        raise BadMeshError("surface is open (not watertight) and could not be closed")
    volume = float(mesh.volume)
    if abs(volume) < min_volume:
        raise BadMeshError(f"zero volume ({volume:.3g} m^3, need at least {min_volume:g})")
    if not mesh.is_volume:
        raise BadMeshError("not a consistent solid (inconsistent winding or self-intersecting)")


def rest_pose(mesh: trimesh.Trimesh, pose: str = "stable") -> np.ndarray:
    """A stable resting pose of ``mesh`` on a plane, as a (4, 4) transform.

    ``pose = "stable"``: the most probable way of resting, from trimesh's quasi-static
    stable-pose analysis (the probability of landing on each face of the convex hull when
    dropped from a random orientation), summed over the poses that tilt the file's up axis
    alike (a cylinder's side facets are one way of lying). ``"as-is"``: the stable pose
    that keeps the file's up axis (+z) most nearly up, the one a gentle drop from the file's
    orientation lands in: a bottle stored standing stays standing. Either is then turned
    about z so that its footprint's minimum-area rectangle is axis-aligned, the long side
    along x.
    """
    from trimesh.bounds import oriented_bounds_2D

    if pose not in POSES:
        raise BadMeshError(f"pose {pose!r} is not one of {', '.join(POSES)}")
    import trimesh

    transforms, probs = trimesh.poses.compute_stable_poses(
        _pose_hull(mesh), center_mass=mesh.center_mass, n_samples=1)
    if not len(transforms):
        rest = np.eye(4)
    elif pose == "stable":
        # Poses that tilt the file's up axis alike are one way of resting (a cylinder lies on
        # any of its side facets): the likeliest way, then its likeliest pose.
        tilt = np.round([t[2, 2] for t in transforms], 1)
        ways = {k: float(np.sum(np.asarray(probs)[tilt == k])) for k in set(tilt.tolist())}
        best = max(ways, key=lambda k: (ways[k], k))
        among = np.flatnonzero(tilt == best)
        rest = np.asarray(transforms[int(among[np.argmax(np.asarray(probs)[among])])])
    else:  # the file's +z, turned by each pose: keep the one that leaves it most nearly up
        rest = np.asarray(transforms[int(np.argmax([t[2, 2] for t in transforms]))])
    hull = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
    xy = (hull @ rest[:3, :3].T)[:, :2]
    to_rect, size = oriented_bounds_2D(xy)
    yaw = np.eye(4)
    yaw[:2, :2] = to_rect[:2, :2]
    if size[1] > size[0]:
        # Quarter turn so that the long side of the rectangle lies along x.
        yaw[:2, :2] = np.array([[0.0, -1.0], [1.0, 0.0]]) @ yaw[:2, :2]
    return yaw @ rest


#: The stable-pose analysis is quadratic in the hull's faces (82k faces: minutes); hulls with
#: more vertices are reduced to one vertex a cell of a 24-cell grid first.
MAX_HULL_VERTICES = 1500


def _pose_hull(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The convex hull the resting poses are computed on: the mesh's, or where that has more
    than MAX_HULL_VERTICES vertices, the hull of its vertex farthest from the centre in each
    cell of a grid 24 cells across (a scan's facets to within 1/24 of its size)."""
    import trimesh

    hull = mesh.convex_hull
    v = np.asarray(hull.vertices, dtype=np.float64)
    if len(v) <= MAX_HULL_VERTICES:
        return hull
    lo, hi = v.min(axis=0), v.max(axis=0)
    cell = np.floor((v - lo) / (float((hi - lo).max()) / 24.0 + 1e-12)).astype(np.int64)
    far = np.linalg.norm(v - v.mean(axis=0), axis=1)
    order = np.lexsort((-far, cell[:, 2], cell[:, 1], cell[:, 0]))  # farthest first a cell
    _, first = np.unique(cell[order], axis=0, return_index=True)
    return trimesh.Trimesh(v[order[first]], process=False).convex_hull


def up_axis_change(transform: np.ndarray) -> float:
    """The angle (degrees) between a file's up axis (+z) before and after ``transform``."""
    return float(np.degrees(np.arccos(np.clip(transform[2, 2], -1.0, 1.0))))


def support_margin(mesh: trimesh.Trimesh, tol: float = SUPPORT_TOL) -> float:
    """Signed distance (metres) from the centre of mass, projected on z = 0, to the edge of the
    support polygon (the convex hull of the vertices within ``tol`` of the lowest z).

    Positive: inside, by that margin (stable). Zero or slightly negative: on a support line or
    point (a ball or a lying cylinder, neutrally stable). Clearly negative: it tips over.
    """
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(mesh.vertices)
    pts = v[v[:, 2] <= v[:, 2].min() + tol, :2]
    com = np.asarray(mesh.center_mass)[:2]
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        # Collinear or a single point: distance to the segment they span, negated.
        if len(pts) == 1:
            return -float(np.linalg.norm(com - pts[0]))
        d = pts - pts.mean(axis=0)
        axis = np.linalg.svd(d, full_matrices=False)[2][0]
        t = (pts - pts[0]) @ axis
        a, b = pts[0] + t.min() * axis, pts[0] + t.max() * axis
        ab = b - a
        s = np.clip((com - a) @ ab / max(ab @ ab, 1e-30), 0.0, 1.0)
        return -float(np.linalg.norm(com - (a + s * ab)))
    # Facet equations n·x + c <= 0 inside, with unit n: the margin is the smallest -(n·x + c).
    eq = hull.equations
    return float(np.min(-(eq[:, :2] @ com + eq[:, 2])))


@dataclass(frozen=True)
class ConvexPieces:
    """A convex decomposition: each piece is the (vertices, faces) of one convex hull."""

    pieces: tuple[tuple[np.ndarray, np.ndarray], ...]
    #: Sum of piece volumes over the solid's volume (1.0 is exact; a single hull of a mug ~4).
    excess_ratio: float


def convex_pieces(
    solid: manifold3d.Manifold,
    rel_tolerance: float = 0.2,
    abs_tolerance: float = 2e-7,
    max_pieces: int = 96,
    min_volume: float = 1e-10,
) -> ConvexPieces:
    """Approximate convex decomposition by recursive cutting, for physics collision shapes.

    A part is kept as its convex hull once the hull adds at most ``rel_tolerance`` of the
    part's volume, or at most ``abs_tolerance`` cubic metres. Otherwise the part whose hull
    adds the most volume is cut next, by an axis-aligned plane (three axes, seven positions
    each) that leaves the smallest total hull volume; where no cut helps much at once (a ring:
    each half of a ring still has a hull as big as half the disc), the cut goes through the
    middle of the longest side. Each connected part of a cut is treated alike, until every
    part fits or ``max_pieces`` is reached. Concave shapes (mugs, bowls, forks) thus keep their
    openings, where a single hull would fill them; convex ones stay one piece. Deterministic:
    no randomness, only manifold3d booleans in a fixed order.

    Parameters
    ----------
    solid : the closed solid, metres.
    rel_tolerance : volume a hull may add, as a fraction of its part's volume.
    abs_tolerance : volume a hull may add in any case (cubic metres).
    max_pieces : the most pieces to make.
    min_volume : parts smaller than this (cubic metres) are dropped as slivers.
    """
    import heapq

    counter = 0
    heap: list[tuple[float, int, manifold3d.Manifold, manifold3d.Manifold]] = []
    done: list[tuple[int, manifold3d.Manifold]] = []

    def push(part: manifold3d.Manifold) -> None:
        nonlocal counter
        hull = part.hull()
        excess = hull.volume() - part.volume()
        if excess <= max(rel_tolerance * part.volume(), abs_tolerance):
            done.append((counter, hull))
        else:
            heapq.heappush(heap, (-excess, counter, part, hull))
        counter += 1

    push(solid)
    while heap and len(heap) + len(done) < max_pieces:
        _, order, part, hull = heapq.heappop(heap)
        halves = _best_cut(part)
        if halves is None:
            done.append((order, hull))
            continue
        for half in halves:
            for comp in half.decompose():
                if comp.volume() >= min_volume:
                    push(comp)
    done.extend((order, hull) for _, order, _, hull in heap)
    done.sort(key=lambda item: item[0])
    hulls = [h for _, h in done]
    pieces = []
    for h in hulls:
        mesh = h.to_mesh()
        pieces.append(
            (
                np.asarray(mesh.vert_properties[:, :3], dtype=np.float64),
                np.asarray(mesh.tri_verts, dtype=np.int64),
            )
        )
    total = sum(h.volume() for h in hulls)
    return ConvexPieces(tuple(pieces), float(total / max(solid.volume(), 1e-30)))


#: Where a part may be cut, as fractions of its extent along each axis.
_CUT_FRACTIONS = (0.5, 0.25, 0.75, 0.125, 0.375, 0.625, 0.875)

#: A cut must save this fraction of the part's hull excess to beat the middle cut.
_CUT_GAIN = 0.05


def _best_cut(part: manifold3d.Manifold) -> tuple[manifold3d.Manifold, ...] | None:
    """The two halves of the best axis-aligned cut of ``part`` (see convex_pieces)."""
    box = np.asarray(part.bounding_box(), dtype=np.float64)
    lo, hi = box[:3], box[3:]
    longest = int(np.argmax(hi - lo))
    hull_volume = part.hull().volume()
    excess = hull_volume - part.volume()
    middle = best = None
    for axis in range(3):
        if hi[axis] - lo[axis] < 1e-4:
            continue
        normal = [0.0, 0.0, 0.0]
        normal[axis] = 1.0
        for frac in _CUT_FRACTIONS:
            cut = part.split_by_plane(normal, lo[axis] + frac * (hi[axis] - lo[axis]))
            halves = tuple(h for h in cut if not h.is_empty())
            if len(halves) < 2:
                continue
            cost = sum(h.hull().volume() for h in halves)
            if axis == longest and frac == 0.5:
                middle = (cost, halves)
            if best is None or cost < best[0] - 1e-15:
                best = (cost, halves)
    if best is None:
        return None
    if middle is not None and hull_volume - best[0] < _CUT_GAIN * excess:
        return middle[1]
    return best[1]


def quantise(vertices: np.ndarray, quantum: float = QUANTUM) -> np.ndarray:
    """Snap vertices to the ``quantum`` grid (metres), turning -0.0 into 0.0."""
    return np.round(np.asarray(vertices, dtype=np.float64) / quantum) * quantum + 0.0


def mesh_bytes(mesh: trimesh.Trimesh) -> bytes:
    """The mesh as binary little-endian PLY (float32 vertices, int32 faces), deterministic."""
    return mesh.export(file_type="ply", encoding="binary")


def collision_obj_text(pieces: ConvexPieces, quantum: float = QUANTUM) -> str:
    """The convex pieces as one Wavefront OBJ with an ``o`` group per piece.

    pybullet loads such a file as a compound of convex hulls, one per group.
    """
    digits = max(0, round(-np.log10(quantum)))
    lines = ["# grasp_bench convex decomposition: one convex hull per object group"]
    offset = 1
    for i, (verts, faces) in enumerate(pieces.pieces):
        lines.append(f"o piece_{i:03d}")
        q = quantise(verts, quantum)
        lines.extend("v " + " ".join(f"{c:.{digits}f}" for c in row) for row in q)
        lines.extend(f"f {a} {b} {c}" for a, b, c in (faces + offset))
        offset += len(verts)
    return "\n".join(lines) + "\n"


def load_mesh_file(path: str | Path) -> trimesh.Trimesh:
    """Load an OBJ/STL/PLY/GLB/OFF file as one mesh (scenes are concatenated).

    Raises BadMeshError with the reason when the file cannot be read or holds no triangles.
    """
    import trimesh

    path = Path(path)
    if not path.exists():
        raise BadMeshError("file not found")
    if path.stat().st_size == 0:
        raise BadMeshError("empty file (0 bytes)")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise BadMeshError(f"cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise BadMeshError("holds no triangles")
    return loaded
