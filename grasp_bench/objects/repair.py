"""Repairing a scanned or hand-made mesh into a solid the catalogue can use: what is wrong
with it (``defects``), the repairs a careful user would make, in order (merge vertices, drop
degenerate and duplicate faces, split non-manifold edges and vertices, fix the winding, fill
holes), and, when the surface still is not a closed solid, a remesh from its inside/outside
field, kept only when it stays within a stated distance of the original surface.

Scanners commonly leave *pinches*: two parts of a surface touching along an edge or at a
vertex, so that an edge is shared by four faces. Such a mesh has no hole; it is closed but
not manifold. Splitting gives each sheet its own copy of the shared vertices, which closes
each sheet without moving anything (``split_nonmanifold``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.errors import BadMeshError

if TYPE_CHECKING:
    import trimesh

#: The remesh is kept when its Hausdorff distance to the original surface is at most this
#: fraction of the bounding box's diagonal, or REMESH_FLOOR metres, whichever is more.
REMESH_TOLERANCE = 0.01
REMESH_FLOOR = 0.001
#: Grid cells along the longest side of the bounding box for the remesh (its error is about
#: half a cell: 0.4 % of the longest side), and the faces it is decimated to.
REMESH_CELLS = 128
REMESH_FACES = 6000
#: More open edges than this fraction of all edges is a soup of triangles, not holes.
MAX_OPEN_FRACTION = 0.2
#: Holes are capped only while the caps add at most this fraction of the surface's area.
MAX_CAP_FRACTION = 0.1
#: A connected piece of less than this fraction of the largest piece's volume is debris.
LOOSE_FRACTION = 0.001


@dataclass(frozen=True)
class Defects:
    """What is wrong with a mesh's surface, counted."""

    open_edges: int
    nonmanifold_edges: int
    degenerate_faces: int
    duplicate_faces: int

    def describe(self) -> str:
        parts = [f"{n} {what}" for n, what in (
            (self.open_edges, "open edges (holes)"),
            (self.nonmanifold_edges, "non-manifold edges (shared by more than two faces)"),
            (self.degenerate_faces, "degenerate faces"),
            (self.duplicate_faces, "duplicate faces")) if n]
        return ", ".join(parts) or "no surface defects"


@dataclass(frozen=True)
class Repair:
    """A repaired mesh and what was done: the defects found, the steps taken (in order),
    and, for a remesh, its Hausdorff distance to the original surface (metres)."""

    mesh: trimesh.Trimesh
    found: Defects
    steps: tuple[str, ...]
    hausdorff: float = 0.0

    @property
    def remeshed(self) -> bool:
        return "remeshed" in self.steps


def defects(mesh: trimesh.Trimesh) -> Defects:
    """Count the surface defects of ``mesh`` (after merging coincident vertices)."""
    m = _geometry(mesh)
    faces = np.asarray(m.faces)
    degenerate = int((~m.nondegenerate_faces()).sum()) if len(faces) else 0
    duplicate = int((~m.unique_faces()).sum()) if len(faces) else 0
    uses = _edge_uses(faces[m.unique_faces()] if len(faces) else faces)
    return Defects(open_edges=int((uses == 1).sum()), nonmanifold_edges=int((uses > 2).sum()),
                   degenerate_faces=degenerate, duplicate_faces=duplicate)


def _geometry(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh's geometry alone, coincident vertices merged: texture coordinates and normals
    would keep a textured file's seams apart (a UV seam is not a hole)."""
    import trimesh

    m = trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces),
                        process=False)
    m.merge_vertices()
    return m


def _edge_uses(faces: np.ndarray) -> np.ndarray:
    """How many faces use each undirected edge."""
    if len(faces) == 0:
        return np.zeros(0, np.int64)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return counts


def split_nonmanifold(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Give every sheet of the surface its own vertices where sheets meet at an edge shared
    by more than two faces or at a single vertex, without moving any vertex.

    Face corners are joined across every manifold edge; around a non-manifold edge the faces
    are sorted by angle about the edge and each face is joined to the neighbour that closes
    the same wedge of material (a face's material lies behind its normal). Each class of
    joined corners becomes one vertex, so a vertex where two sheets only touch is split too.
    """
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    n = len(f)
    # Directed edges: face k, corner j runs from f[k, j] to f[k, (j + 1) % 3]; the corners
    # (3 * face + corner) at the edge's lower and higher vertex index.
    k = np.repeat(np.arange(n), 3)
    j = np.tile(np.arange(3), n)
    a, b = f[k, j], f[k, (j + 1) % 3]
    forward = a <= b
    c_lo = np.where(forward, 3 * k + j, 3 * k + (j + 1) % 3)
    c_hi = np.where(forward, 3 * k + (j + 1) % 3, 3 * k + j)
    key = np.minimum(a, b) * (len(v) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    _, start, count = np.unique(key[order], return_index=True, return_counts=True)
    pairs = [np.zeros((0, 2), np.int64)]
    two = start[count == 2]
    first, second = order[two], order[two + 1]
    pairs += [np.column_stack([c_lo[first], c_lo[second]]),
              np.column_stack([c_hi[first], c_hi[second]])]
    for s0, c in zip(start[count > 2], count[count > 2], strict=True):
        group = order[s0:s0 + c]
        corners = {int(k[g]): (int(c_lo[g]), int(c_hi[g])) for g in group}
        lo, hi = int(min(a[group[0]], b[group[0]])), int(max(a[group[0]], b[group[0]]))
        for k1, k2 in _wedge_pairs(v, f, lo, hi, [(int(k[g]), int(j[g])) for g in group]):
            pairs.append(np.array([[corners[k1][0], corners[k2][0]],
                                   [corners[k1][1], corners[k2][1]]], np.int64))
    edges = np.vstack(pairs)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(3 * n, 3 * n))
    # Components are numbered by their lowest corner, so vertices keep a stable order.
    _, new_index = connected_components(graph, directed=False)
    corner_vertex = f.reshape(-1)
    verts = np.zeros((new_index.max() + 1, 3))
    verts[new_index] = v[corner_vertex]
    return trimesh.Trimesh(verts, new_index.reshape(-1, 3), process=False)


def _wedge_pairs(v: np.ndarray, f: np.ndarray, a: int, b: int,
                 uses: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The faces around the non-manifold edge (a, b) paired by the wedge of material each
    pair closes; no pairs when the faces' orientations do not alternate around the edge (an
    inconsistently wound fan, left to the remesh)."""
    axis = v[b] - v[a]
    axis /= np.linalg.norm(axis) or 1.0
    ref = np.eye(3)[int(np.argmin(np.abs(axis)))]
    x = np.cross(axis, ref)
    x /= np.linalg.norm(x)
    y = np.cross(axis, x)
    rows = []
    for k, j in uses:
        third = int(next(c for c in f[k] if c not in (a, b)))
        d = v[third] - v[a]
        forward = int(f[k, j]) == a  # the face runs a -> b: its material lies clockwise
        rows.append((float(np.arctan2(d @ y, d @ x)), forward, k))
    rows.sort()
    forwards = [r[1] for r in rows]
    if len(rows) % 2 or any(forwards[i] == forwards[(i + 1) % len(rows)]
                            for i in range(len(rows))):
        return []
    # Material lies counter-clockwise of a backward face, up to the next (forward) face.
    start = 0 if not rows[0][1] else 1
    return [(rows[(start + 2 * i) % len(rows)][2], rows[(start + 2 * i + 1) % len(rows)][2])
            for i in range(len(rows) // 2)]


def repair(mesh: trimesh.Trimesh, *, remesh: bool = True) -> Repair:
    """Repair ``mesh`` into a closed, consistently wound solid where that can be done.

    Steps, each taken only when needed: merge coincident vertices; drop degenerate and
    duplicate faces; split non-manifold edges and vertices; fix the winding; fill holes.
    When the surface is still not a closed solid and ``remesh``, it is rebuilt from its
    inside/outside field (``remesh_solid``: the winding number on a REMESH_CELLS grid,
    marching cubes, quadric decimation) and kept when its Hausdorff distance to the original stays
    within REMESH_TOLERANCE of the diagonal. Non-finite vertices are refused first; a mesh
    that cannot be repaired is returned as it is, for ``meshes.validate`` to name its defect.
    """
    if len(mesh.vertices) and not np.isfinite(mesh.vertices).all():
        raise BadMeshError("vertices contain NaN or infinite values")
    found = defects(mesh)
    steps: list[str] = []
    m = _geometry(mesh)
    if found.degenerate_faces or found.duplicate_faces:
        m.update_faces(m.nondegenerate_faces())
        m.update_faces(m.unique_faces())
        m.remove_unreferenced_vertices()
        steps.append("dropped degenerate and duplicate faces")
    if len(m.faces) == 0:
        return Repair(m, found, tuple(steps))
    referenced = len(np.unique(np.asarray(m.faces)))
    m = split_nonmanifold(m)  # also where only a vertex is shared: no edge count shows it
    if len(m.vertices) > referenced:
        steps.append(f"split {len(m.vertices) - referenced} non-manifold vertices")
    before = np.asarray(m.faces).copy()
    m.fix_normals()
    if not np.array_equal(before, np.asarray(m.faces)):
        steps.append("fixed the winding")
    if not m.is_watertight:
        loops = fill_loops(m)
        if loops is not None:
            m, count = loops
            steps.append(f"filled {count} holes")
    if m.is_watertight:
        m, dropped = drop_loose(m)
        if dropped:
            steps.append(f"dropped {dropped} loose pieces")
    flat = m.is_watertight and abs(float(m.volume)) < 1e-12  # closed, encloses nothing
    if (m.is_watertight and m.is_volume) or flat or not remesh:
        # How far a filled hole's cap strays from the original surface.
        moved = hausdorff(m, mesh, one_way=True) if any("filled" in s for s in steps) else 0.0
        return Repair(m, found, tuple(steps), moved)
    try:
        rebuilt = remesh_solid(mesh)
    except BadMeshError as exc:
        raise BadMeshError(f"{found.describe()}; {exc}") from None
    gap = hausdorff(mesh, rebuilt)
    limit = max(REMESH_FLOOR, REMESH_TOLERANCE * float(np.linalg.norm(mesh.extents)))
    if gap > limit:
        raise BadMeshError(f"{found.describe()}; the remesh from its inside/outside field "
                           f"moved the surface {1000 * gap:.1f} mm, more than the "
                           f"{1000 * limit:.1f} mm allowed")
    return Repair(rebuilt, found, (*steps, "remeshed"), gap)


def fill_loops(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int] | None:
    """Close every hole of ``mesh`` with a fan of triangles from a new vertex at the centroid
    of its boundary loop, wound to match; None when the boundary does not form simple loops
    (a vertex on two holes), when it is a soup of triangles, or when the caps would add more
    than MAX_CAP_FRACTION of the area (a missing side): each left to the remesh."""
    import trimesh

    f = np.asarray(mesh.faces, dtype=np.int64)
    directed = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    have = {(int(a), int(b)) for a, b in directed}
    nxt: dict[int, int] = {}
    for a, b in have:
        if (b, a) not in have:
            if a in nxt:
                return None
            nxt[a] = b
    if len(nxt) > MAX_OPEN_FRACTION * len(have):
        return None  # a soup of triangles, not a surface with holes: left to the remesh
    v = [np.asarray(mesh.vertices, dtype=np.float64)]
    new_faces = [f]
    count, base = 0, len(mesh.vertices)
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        while nxt.get(loop[-1], start) != start:
            loop.append(nxt.pop(loop[-1]))
            if len(loop) > len(have):
                return None
        nxt.pop(loop[-1], None)
        if len(loop) < 3:
            return None
        centre = base + count
        v.append(v[0][loop].mean(axis=0, keepdims=True))
        new_faces.append(np.array([[loop[(i + 1) % len(loop)], loop[i], centre]
                                   for i in range(len(loop))], dtype=np.int64))
        count += 1
    out = trimesh.Trimesh(np.vstack(v), np.vstack(new_faces), process=False)
    if out.area - mesh.area > MAX_CAP_FRACTION * mesh.area:
        return None  # a missing side, not a hole: no cap would be the object's surface
    return out, count


def drop_loose(mesh: trimesh.Trimesh, fraction: float = LOOSE_FRACTION
               ) -> tuple[trimesh.Trimesh, int]:
    """``mesh`` without its connected pieces of less than ``fraction`` of the largest
    piece's volume (a scanner's floating debris, a closed flap of no volume); the count
    dropped."""
    from trimesh.graph import connected_component_labels

    labels = connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    if labels.max() == 0:
        return mesh, 0
    tri = np.asarray(mesh.triangles)
    # Signed volume of each piece: the divergence theorem over its faces.
    each = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    volume = np.bincount(labels, weights=each)
    keep = volume >= fraction * volume.max()
    if keep.all():
        return mesh, 0
    out = mesh.copy()
    out.update_faces(keep[labels])
    out.remove_unreferenced_vertices()
    return out, int((~keep).sum())


def remesh_solid(mesh: trimesh.Trimesh, cells: int = REMESH_CELLS,
                 faces: int = REMESH_FACES) -> trimesh.Trimesh:
    """A closed manifold surface through the inside of ``mesh``, which need not be closed or
    manifold: its generalised winding number (libigl's fast winding number: about 1 inside,
    0 outside, 1/2 across a hole, robust to holes, pinches and overlaps) on a grid of
    ``cells`` along the longest side, marching cubes (scikit-image) at 1/2, decimated to
    about ``faces`` faces (open3d's quadric decimation)."""
    import igl
    import open3d as o3d
    import trimesh
    from skimage.measure import marching_cubes

    lo, hi = np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1])
    pitch = float((hi - lo).max()) / cells
    lo, hi = lo - 3 * pitch, hi + 3 * pitch
    shape = np.ceil((hi - lo) / pitch).astype(int) + 1
    axes = [lo[i] + pitch * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    field = igl.fast_winding_number(np.asarray(mesh.vertices, np.float64),
                                    np.asarray(mesh.faces, np.int64), grid).reshape(shape)
    field = np.abs(field)  # a surface wound inside out encloses the same solid
    if field.max() < 0.5:
        raise BadMeshError("the remesh found no inside: the surface encloses nothing")
    verts, tris, _, _ = marching_cubes(field, level=0.5, spacing=(pitch,) * 3,
                                       allow_degenerate=False)
    verts = verts + lo
    o3 = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts),
                                   o3d.utility.Vector3iVector(tris[:, ::-1].astype(np.int32)))
    if len(tris) > faces:
        o3 = o3.simplify_quadric_decimation(target_number_of_triangles=faces)
    out = trimesh.Trimesh(np.asarray(o3.vertices), np.asarray(o3.triangles), process=True)
    out.remove_unreferenced_vertices()  # decimation leaves the collapsed ones behind
    out.fix_normals()
    if not (out.is_watertight and out.is_volume):
        raise BadMeshError("the remesh from its inside/outside field is not a closed solid")
    return out


def hausdorff(a: trimesh.Trimesh, b: trimesh.Trimesh, samples: int = 20_000,
              seed: int = 0, one_way: bool = False) -> float:
    """The symmetric Hausdorff distance between two surfaces (metres), estimated from
    ``samples`` seeded points on each (and its vertices) and their exact distance to the
    other surface (open3d's ray-casting scene); with ``one_way``, only how far ``a`` lies
    from ``b``."""
    from trimesh.sample import sample_surface

    o3d: Any = importlib.import_module("open3d")  # its bundled stubs lack these overloads

    def one_way_distance(x: trimesh.Trimesh, y: trimesh.Trimesh, s: int) -> float:
        pts = np.ascontiguousarray(np.vstack([np.asarray(sample_surface(x, samples, seed=s)[0]),
                                              np.asarray(x.vertices)]), dtype=np.float32)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(y.vertices, dtype=np.float32)),
                            o3d.core.Tensor(np.ascontiguousarray(y.faces, dtype=np.uint32)))
        return float(scene.compute_distance(o3d.core.Tensor(pts)).numpy().max())

    there = one_way_distance(a, b, seed)
    return there if one_way else max(there, one_way_distance(b, a, seed + 1))
