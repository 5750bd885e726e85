"""Point-cloud preprocessing of the thesis, for synthetic and real captures alike: table-plane
removal (RANSAC), the basket filter, the radius outlier filter, topping up or sampling down to
1024 points, the seven voting subsets, and the normalisation and its inverse.

Each step is a pure function of arrays, a config and (where random) a Generator; ``run``
chains them as the config says. Clouds are world frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from grasp_bench.config import require
from grasp_bench.errors import ConfigError


@dataclass(frozen=True)
class PreprocessConfig:
    """The chain's constants. The thesis fixes basket_y, radius, min_neighbours, n_points and
    min_points; the rest are ours (see the docstrings of each step)."""

    #: RANSAC: hypotheses, points scored per hypothesis, and the inlier distance (m).
    ransac_iterations: int = 200
    ransac_sample: int = 4000
    #: Points closer than this (m) to the table plane, or below it, are the table.
    plane_threshold: float = 0.004
    #: Points past this y (m) are the basket.
    basket_y: float = 0.9
    #: A point stays only with at least min_neighbours others within radius (m).
    radius: float = 0.20
    min_neighbours: int = 300
    #: ... and with at least local_neighbours others within local_radius (m): see
    #: density_filter. 0 turns the step off.
    local_radius: float = 0.008
    local_neighbours: int = 8
    n_points: int = 1024
    min_points: int = 800
    #: Screened Poisson reconstruction depth for topping up small clouds.
    poisson_depth: int = 7
    #: Neighbours for normal estimation.
    normal_neighbours: int = 20
    #: Voting subsets for test-time classification.
    n_subsets: int = 7

    def __post_init__(self) -> None:
        require(self.ransac_iterations >= 1 and self.ransac_sample >= 3,
                "need ransac_iterations >= 1 and ransac_sample >= 3")
        require(self.plane_threshold > 0 and self.radius > 0 and self.local_radius > 0,
                "plane_threshold, radius and local_radius must be > 0")
        require(self.min_neighbours >= 0 and self.local_neighbours >= 0,
                "neighbour counts must be >= 0")
        require(1 <= self.min_points <= self.n_points, "need 1 <= min_points <= n_points")
        require(self.n_subsets >= 1 and self.normal_neighbours >= 3 and self.poisson_depth >= 1,
                "need n_subsets >= 1, normal_neighbours >= 3 and poisson_depth >= 1")


def _o3d() -> Any:
    import importlib

    return importlib.import_module("open3d")


def fit_plane(points: np.ndarray, cfg: PreprocessConfig, rng: np.random.Generator,
              toward: np.ndarray | None = None) -> np.ndarray:
    """The dominant plane (a, b, c, d) with unit normal, n·p + d = 0, by RANSAC.

    Vectorised over hypotheses, on a random subsample of ``ransac_sample`` points, then
    refined by least squares on its inliers. Written here rather than taken from Open3D so
    that the result depends on the Generator only (Open3D's RANSAC draws from a global,
    multi-threaded random engine). The normal points towards ``toward`` (the camera) if given.
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 3:
        raise ConfigError(f"cannot fit a plane to {len(pts)} points")
    sample = pts if len(pts) <= cfg.ransac_sample else pts[
        np.sort(rng.choice(len(pts), cfg.ransac_sample, replace=False))]
    tri = sample[rng.integers(0, len(sample), size=(cfg.ransac_iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    if not ok.any():
        raise ConfigError(f"cannot fit a plane: the {len(pts)} points coincide or are collinear")
    normals = normals[ok] / norm[ok, None]
    p0 = tri[ok, 0]
    d = -(normals[:, 0] * p0[:, 0] + normals[:, 1] * p0[:, 1] + normals[:, 2] * p0[:, 2])
    score = plane_scores(np.ascontiguousarray(sample), normals, d, cfg.plane_threshold)
    best = int(np.argmax(score))
    dist = plane_distances(np.ascontiguousarray(sample), np.append(normals[best], d[best]))
    inliers = sample[np.abs(dist) < cfg.plane_threshold]
    centre = inliers.mean(axis=0)
    normal = np.linalg.svd(inliers - centre, full_matrices=False)[2][2]
    plane = np.append(normal, -normal @ centre)
    if toward is not None and plane[:3] @ toward + plane[3] < 0:
        plane = -plane
    return plane


def remove_plane(points: np.ndarray, cfg: PreprocessConfig, rng: np.random.Generator,
                 camera_position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mask of the points that are not the table, and the table plane.

    The table is the dominant plane; a point is the table if it lies within plane_threshold
    of it or beyond it (seen from the camera). A thinner cut keeps objects' lowest
    millimetres, and density_filter removes the salt noise it leaves (the threshold's
    measurement: ``docs/stages/sensing.md``).
    """
    plane = fit_plane(points, cfg, rng, toward=camera_position)
    signed = plane_distances(np.ascontiguousarray(points, dtype=np.float64), plane)
    return signed > cfg.plane_threshold, plane


def basket_filter(points: np.ndarray, y_max: float) -> np.ndarray:
    """Mask of the points at y <= y_max (the basket stands behind)."""
    return np.asarray(points)[:, 1] <= y_max


def radius_filter(points: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    """Mask of the points with at least ``min_neighbours`` others within ``radius`` metres.

    Exact, and fast on clouds of a few thousand points where a plain count over a 0.2 m ball
    costs millions of pairs. Points are binned in a grid of side s = radius / (2 sqrt 3):
    every point of the 3 x 3 x 3 cells around a point's cell lies within ``radius`` of it (a
    lower bound on its count), and no point outside the 9 x 9 x 9 cells around it does (an
    upper bound). Only points the two bounds leave undecided are counted with a k-d tree.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    keep = np.zeros(len(pts), dtype=bool)
    if len(pts) == 0:
        return keep
    side = radius / (2.0 * np.sqrt(3.0))
    reach = int(np.ceil(radius / side))
    cell = np.floor((pts - pts.min(axis=0)) / side).astype(np.int64)
    shape = cell.max(axis=0) + 1
    undecided = np.ones(len(pts), dtype=bool)
    if int(np.prod(shape + 2 * reach)) <= 8_000_000:
        grid = np.zeros(tuple(shape), dtype=np.int64)
        np.add.at(grid, tuple(cell.T), 1)
        lower = _block_sums(grid, 1)[tuple(cell.T)] - 1
        upper = _block_sums(grid, reach)[tuple(cell.T)] - 1
        keep[lower >= min_neighbours] = True
        undecided = (lower < min_neighbours) & (upper >= min_neighbours)
    rest = np.flatnonzero(undecided)
    if len(rest):
        found = cKDTree(pts).query_ball_point(pts[rest], radius, return_length=True)
        keep[rest] = np.asarray(found) - 1 >= min_neighbours
    return keep


def _block_sums(grid: np.ndarray, m: int) -> np.ndarray:
    """For every cell, the sum of ``grid`` over the (2m + 1)^3 block centred on it (a
    summed-volume table; cells outside the grid count zero)."""
    padded = np.pad(grid, m)
    c = np.pad(padded.cumsum(0).cumsum(1).cumsum(2), ((1, 0), (1, 0), (1, 0)))
    n = 2 * m + 1
    nx, ny, nz = grid.shape
    hi = (slice(n, n + nx), slice(n, n + ny), slice(n, n + nz))

    def s(a: int, b: int, d: int) -> np.ndarray:
        return c[a : a + nx, b : b + ny, d : d + nz]

    return (c[hi] - s(0, n, n) - s(n, 0, n) - s(n, n, 0)
            + s(0, 0, n) + s(0, n, 0) + s(n, 0, 0) - s(0, 0, 0))


def density_filter(points: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    """Mask of the points with at least ``min_neighbours`` others within ``radius`` metres,
    for a small radius: the local-density step we add to the thesis' chain.

    At our point densities the thesis' filter (300 within 0.2 m) removes distant clusters but
    keeps the salt noise that the table cut leaves: single table pixels whose noise carried
    them above the threshold, which have hundreds of neighbours within 0.2 m (the object's).
    Within 8 mm such a pixel has almost none, while an object point has dozens (pixels are
    1.6 mm apart at 0.85 m). Keeping this step lets the table threshold be low enough to keep
    thin objects such as cutlery.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if len(pts) == 0 or min_neighbours <= 0:
        return np.ones(len(pts), dtype=bool)
    return has_neighbours(pts, radius, min_neighbours)


def radius_filter_reference(points: np.ndarray, radius: float, min_neighbours: int
                            ) -> np.ndarray:
    """The obvious version of radius_filter: count every point's neighbours (for tests)."""
    pts = np.asarray(points, dtype=np.float64)
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    return (d <= radius).sum(axis=1) - 1 >= min_neighbours


def estimate_normals(points: np.ndarray, k: int, toward: np.ndarray) -> np.ndarray:
    """Unit normals (n, 3) from k nearest neighbours (Open3D), turned towards ``toward``."""
    o3d = _o3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=k))
    pcd.orient_normals_towards_camera_location(np.asarray(toward, dtype=np.float64))
    return np.asarray(pcd.normals)


def top_up(points: np.ndarray, n: int, cfg: PreprocessConfig, rng: np.random.Generator,
           camera_position: np.ndarray) -> np.ndarray:
    """Add points sampled from a watertight mesh of the cloud until there are ``n``.

    The mesh is a screened Poisson reconstruction (Open3D, one thread, so the result is the
    same on every run); the new points are Poisson-disk samples of it (Open3D's sampler,
    seeded from ``rng``), kept within the cloud's bounding box grown by 5 mm, since Poisson
    surfaces reach beyond the data.
    """
    o3d = _o3d()
    pts = np.asarray(points, dtype=np.float64)
    need = n - len(pts)
    if need <= 0:
        return pts
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.normals = o3d.utility.Vector3dVector(
        estimate_normals(pts, cfg.normal_neighbours, camera_position))
    # PoissonRecon prints warnings ("bad average roots") to stdout on sparse clouds.
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            pcd, depth=cfg.poisson_depth, n_threads=1)
    lo, hi = pts.min(axis=0) - 0.005, pts.max(axis=0) + 0.005
    extra = np.zeros((0, 3))
    for factor in (2, 4, 8):
        o3d.utility.random.seed(int(rng.integers(0, 2**31 - 1)))
        sampled = np.asarray(mesh.sample_points_poisson_disk(need * factor).points)
        inside = sampled[np.all((sampled >= lo) & (sampled <= hi), axis=1)]
        if len(inside) >= need:
            extra = inside[np.sort(rng.choice(len(inside), need, replace=False))]
            break
    if len(extra) < need:  # pragma: no cover - a Poisson mesh far outside its own cloud
        extra = pts[rng.choice(len(pts), need, replace=True)]
    return np.concatenate([pts, extra])


def sample_down(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (n,) of a random subset, in ascending order, so the cloud keeps its order."""
    return np.sort(rng.choice(len(points), n, replace=False))


def voting_subsets(n_available: int, n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """(k, n) indices of k random n-point subsets of a cloud of ``n_available`` points, for
    test-time voting (the thesis classifies 7 and takes the mode)."""
    if n_available < n:
        raise ConfigError(f"a cloud of {n_available} points has no {n}-point subsets")
    return np.stack([sample_down(np.empty(n_available), n, rng) for _ in range(k)])


def normalise(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The thesis' normalisation: centre x and y on their mean, keep z (z >= 0 above the
    table), and divide by the largest absolute coordinate so the cloud spans [-1, 1].

    Returns (normalised (n, 3) float32, centre (3,) with centre z = 0, scale); the inverse is
    ``denormalise``.
    """
    pts = np.asarray(points, dtype=np.float64)
    centre = np.array([pts[:, 0].mean(), pts[:, 1].mean(), 0.0])
    shifted = pts - centre
    scale = float(np.abs(shifted).max())
    if not scale > 0:
        raise ConfigError("cannot normalise a cloud whose points all coincide")
    return (shifted / scale).astype(np.float32), centre, scale


def denormalise(points: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    """Undo ``normalise``: world-frame points (n, 3) float64."""
    return np.asarray(points, dtype=np.float64) * scale + np.asarray(centre, dtype=np.float64)


@dataclass(frozen=True)
class Processed:
    """The result of the chain for one capture.

    ``points`` and ``normals`` are (n_points, 3) float32 world frame, or None when the cloud
    was discarded (``discarded`` then says why). ``counts`` records how many points were left
    after each step; ``filled`` says the Poisson top-up was used; ``full`` is the cloud before
    sampling down (used for the voting subsets).
    """

    points: np.ndarray | None
    normals: np.ndarray | None
    counts: dict[str, int]
    filled: bool
    discarded: str | None
    full: np.ndarray | None
    subsets: np.ndarray | None
    plane: np.ndarray | None


def run(raw: np.ndarray, cfg: PreprocessConfig, rng: np.random.Generator,
        camera_position: np.ndarray) -> Processed:
    """The whole chain on a raw world-frame cloud (n, 3), as a sensor gives it.

    The raw cloud is taken as float32 (what a sensor and a PLY or PCD file hold), so the same
    cloud gives the same result from memory and from a file.
    """
    pts = np.asarray(raw, dtype=np.float32).astype(np.float64)
    counts = {"raw": len(pts)}
    if len(pts) and not np.isfinite(pts).all():
        pts = pts[np.isfinite(pts).all(axis=1)]
    counts["finite"] = len(pts)

    def discard(reason: str, plane: np.ndarray | None = None) -> Processed:
        return Processed(None, None, counts, False, reason, None, None, plane)

    if len(pts) < cfg.min_points:
        return discard(f"only {len(pts)} valid points in the capture")
    keep, plane = remove_plane(pts, cfg, rng, camera_position)
    pts = pts[keep]
    counts["after_plane"] = len(pts)
    pts = pts[basket_filter(pts, cfg.basket_y)]
    counts["after_basket"] = len(pts)
    # The local density filter runs first: it takes the table's salt noise away cheaply,
    # which leaves the radius filter's bounds (see radius_filter) little to count.
    pts = pts[density_filter(pts, cfg.local_radius, cfg.local_neighbours)]
    counts["after_density"] = len(pts)
    pts = pts[radius_filter(pts, cfg.radius, cfg.min_neighbours)]
    counts["after_radius"] = len(pts)
    if len(pts) < cfg.min_points:
        return discard(f"{len(pts)} object points, fewer than {cfg.min_points}", plane)
    filled = len(pts) < cfg.n_points
    if filled:
        pts = top_up(pts, cfg.n_points, cfg, rng, camera_position)
    full = pts
    subsets = voting_subsets(len(full), cfg.n_points, cfg.n_subsets, rng)
    points = full[sample_down(full, cfg.n_points, rng)]
    normals = estimate_normals(points, cfg.normal_neighbours, camera_position)
    return Processed(points.astype(np.float32), normals.astype(np.float32), counts, filled,
                     None, full.astype(np.float32), subsets, plane)

# --------------------------------------------------------------------------- compiled loops
# Compiled with numba. They use only +, -, *, /, sqrt (exact in IEEE arithmetic) and the C
# library's acos in float64, never fastmath or a BLAS product, so they give the same bits on
# every x86-64 CPU; random numbers are drawn by numpy beforehand and passed in. Compiled
# functions are cached on disk beside this file (numba's ``cache=True``): the first call on a
# fresh install compiles for a few seconds, later processes load the cache.

@njit(cache=True)
def plane_distances(points: np.ndarray, plane: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Signed distances (n,) float64 of points (n, 3) float64 to the plane n·p + d = 0."""
    n = points.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = (plane[0] * points[i, 0] + plane[1] * points[i, 1]
                  + plane[2] * points[i, 2] + plane[3])
    return out


@njit(cache=True)
def plane_scores(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                 threshold: float) -> np.ndarray:  # pragma: no cover - compiled
    """For each plane hypothesis (normals (k, 3), offsets (k,)), how many points (n, 3) lie
    within ``threshold`` of it."""
    k = normals.shape[0]
    scores = np.zeros(k, dtype=np.int64)
    for h in range(k):
        a, b, c, d = normals[h, 0], normals[h, 1], normals[h, 2], offsets[h]
        s = 0
        for i in range(points.shape[0]):
            if abs(a * points[i, 0] + b * points[i, 1] + c * points[i, 2] + d) < threshold:
                s += 1
        scores[h] = s
    return scores


@njit(cache=True)
def has_neighbours(points: np.ndarray, radius: float, k: int) -> np.ndarray:  # pragma: no cover
    """Whether each point (n, 3) float64 has at least ``k`` others within ``radius`` (exact).

    Points are counting-sorted into a grid of cubic cells of side at least ``radius`` (larger
    when the cloud spans more than 4 million such cells), so a point's neighbours lie in the
    27 cells around its own; each count stops as soon as it reaches ``k``.
    """
    n = points.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    if n == 0:
        return out
    lo = np.empty(3)
    span = np.empty(3)
    for m in range(3):
        lo[m] = points[:, m].min()
        span[m] = points[:, m].max() - lo[m]
    side = radius
    while (span[0] / side + 3) * (span[1] / side + 3) * (span[2] / side + 3) > 4e6:
        side *= 2.0
    dims = np.empty(3, dtype=np.int64)
    for m in range(3):
        dims[m] = np.int64(span[m] / side) + 3
    cells = np.empty((n, 3), dtype=np.int64)
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        for m in range(3):
            cells[i, m] = np.int64((points[i, m] - lo[m]) / side) + 1
        keys[i] = (cells[i, 0] * dims[1] + cells[i, 1]) * dims[2] + cells[i, 2]
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for i in range(n):
        start[keys[i] + 1] += 1
    for c in range(1, start.shape[0]):
        start[c] += start[c - 1]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[keys[i]]] = i
        fill[keys[i]] += 1
    sp = points[order]
    r2 = radius * radius
    # The 3 cells along z of each (dx, dy) column are consecutive keys; the point's own
    # column first, where most neighbours are.
    columns = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
    for i in range(n):
        count = 0
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for dx, dy in columns:
            if count >= k:
                break
            mid = ((cells[i, 0] + dx) * dims[1] + cells[i, 1] + dy) * dims[2] + cells[i, 2]
            s, e = start[mid - 1], start[mid + 2]
            while s < e and count < k:
                ex, ey, ez = sp[s, 0] - px, sp[s, 1] - py, sp[s, 2] - pz
                if ex * ex + ey * ey + ez * ez <= r2 and order[s] != i:
                    count += 1
                s += 1
        out[i] = count >= k
    return out
