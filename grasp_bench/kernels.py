"""The per-pixel and per-point loops of the capture path, compiled with numba.

A 640 x 480 frame is 307,200 pixels, nearly all of them table; written as whole-array numpy
expressions the sensor model makes a dozen passes over the frame, each with its own
temporary. Each loop here makes one pass. They use only +, -, *, /, sqrt (exact in IEEE
arithmetic) and the C library's acos in float64, never fastmath or a BLAS product, so they
give the same bits on every x86-64 CPU. The random numbers are drawn by numpy beforehand and
passed in, so the draws are numpy's and stay tied to the Generator.

Compiled functions are cached on disk beside this file (numba's ``cache=True``): the first
call on a fresh install compiles for a few seconds, later processes load the cache.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def table_hits(x: np.ndarray, y: np.ndarray, r: np.ndarray, eye: np.ndarray,
               bounds: np.ndarray, depth: np.ndarray, cos: np.ndarray,
               gid: np.ndarray) -> None:  # pragma: no cover - compiled
    """Where each pixel ray (optical-frame direction (x, y, 1), float32 (h, w)) meets the
    table z = 0 inside ``bounds`` (x0, x1, y0, y1): writes its distance along the ray in units
    of the optical axis (= z-depth), the cosine of incidence, and mesh id 0, in place."""
    h, w = x.shape
    ex, ey, ez = np.float32(eye[0]), np.float32(eye[1]), np.float32(eye[2])
    x0, x1 = np.float32(bounds[0]), np.float32(bounds[1])
    y0, y1 = np.float32(bounds[2]), np.float32(bounds[3])
    one = np.float32(1.0)
    for i in range(h):
        for j in range(w):
            a, b = x[i, j], y[i, j]
            dz = r[2, 0] * a + r[2, 1] * b + r[2, 2]
            if dz >= 0:
                continue
            t = -ez / dz
            px = ex + t * (r[0, 0] * a + r[0, 1] * b + r[0, 2])
            py = ey + t * (r[1, 0] * a + r[1, 1] * b + r[1, 2])
            if px < x0 or px > x1 or py < y0 or py > y1 or t >= depth[i, j]:
                continue
            depth[i, j] = t
            cos[i, j] = -dz / np.float32(math.sqrt(a * a + b * b + one))
            gid[i, j] = 0


@njit(cache=True)
def sensor_noise(depth: np.ndarray, cos: np.ndarray, normal: np.ndarray, uniform: np.ndarray,
                 params: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The Kinect's reading of a true z-depth frame (float32 (h, w), 0 = no hit).

    ``params``: axial a, b, c, angle coefficient; f * baseline * subpixel; grazing start and
    span (rad); edge jump (m), edge dropout; min and max range (m). Per pixel: Gaussian
    axial noise of the Nguyen sigma (``normal`` holds standard normal draws), disparity
    quantisation, dropout with a probability rising over the grazing span and raised next to
    depth jumps (``uniform`` holds the uniform draws), then the range limits.
    """
    a, b, c, k_angle = params[0], params[1], params[2], params[3]
    fbk = np.float32(params[4])
    g0, span, jump, p_edge = params[5], params[6], params[7], params[8]
    lo, hi = params[9], params[10]
    half_pi = 0.5 * math.pi
    h, w = depth.shape
    out = np.zeros((h, w), dtype=np.float32)
    for i in range(h):
        for j in range(w):
            z = np.float64(depth[i, j])
            if z <= 0:
                continue
            cz = min(max(np.float64(cos[i, j]), 0.0), 1.0)
            theta = min(math.acos(cz), half_pi - 1e-3)
            sigma = (a + b * (z - c) ** 2
                     + k_angle / math.sqrt(z) * theta**2 / (half_pi - theta) ** 2)
            noisy = max(np.float32(z + np.float64(normal[i, j]) * sigma), np.float32(1e-3))
            steps = np.rint(fbk / noisy)  # float32, as quantise_depth computes it
            if steps < 1:
                continue
            zq = fbk / steps
            p = min(max((theta - g0) / span, 0.0), 1.0)
            edge = False
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                ni, nj = i + di, j + dj
                if 0 <= ni < h and 0 <= nj < w and depth[ni, nj] > 0:
                    if abs(np.float64(depth[ni, nj]) - z) > jump:
                        edge = True
            if edge:
                p = 1.0 - (1.0 - p) * (1.0 - p_edge)
            if uniform[i, j] < p:
                continue
            if lo <= zq <= hi:
                out[i, j] = zq
    return out


@njit(cache=True)
def range_limit(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:  # pragma: no cover
    """The frame with returns outside [lo, hi] metres set to 0 (an ideal sensor)."""
    h, w = depth.shape
    out = np.zeros((h, w), dtype=np.float32)
    for i in range(h):
        for j in range(w):
            z = depth[i, j]
            if z > 0 and lo <= z <= hi:
                out[i, j] = z
    return out


@njit(cache=True)
def back_project(depth: np.ndarray, x: np.ndarray, y: np.ndarray, r: np.ndarray,
                 t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """World points (n, 3) float32 of the pixels with a return, in row-major pixel order,
    and their flat pixel indices: p = R (x z, y z, z) + t, in float32."""
    h, w = depth.shape
    n = 0
    for i in range(h):
        for j in range(w):
            if depth[i, j] > 0:
                n += 1
    pts = np.empty((n, 3), dtype=np.float32)
    flat = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(h):
        for j in range(w):
            z = depth[i, j]
            if z > 0:
                xz, yz = x[i, j] * z, y[i, j] * z
                for m in range(3):
                    pts[k, m] = r[m, 0] * xz + r[m, 1] * yz + r[m, 2] * z + t[m]
                flat[k] = i * w + j
                k += 1
    return pts, flat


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


@njit(cache=True)
def grasp_factors(points: np.ndarray, normals: np.ndarray, centres: np.ndarray, rot: np.ndarray,
                  width: np.ndarray, on_table: np.ndarray, params: np.ndarray
                  ) -> np.ndarray:  # pragma: no cover
    """Factors 2-4 of fitness.py for g grasps centred at ``centres`` (g, 3) (columns 0-2 of
    the (g, 3) result): the share of points between the fingers (before the full_between
    scaling), the contact score and the normals score. ``on_table`` (g,) marks grasps whose
    fingertips rest on the table: there a contact point that faces the approach (|n . x| at
    least the cone's cosine) stands for the unseen wall below it, whose normal is taken
    perpendicular to the cloud's edge at the finger's nearest point (_wall_score; see
    fitness.py, factor 4), if it lies at most ``wall_height`` above the table. ``params``:
    pad half length, pad half width, contact scale, normal band, cos of the normal cone,
    wall radius, wall height, wall weight."""
    hx, hz, scale, band, cos_cone = params[0], params[1], params[2], params[3], params[4]
    radius, wall_height, wall_weight = params[5], params[6], params[7]
    g, n = centres.shape[0], points.shape[0]
    out = np.zeros((g, 3))
    gap_l = np.empty(n)
    gap_r = np.empty(n)
    loc_y = np.empty(n)
    loc_z = np.empty(n)
    for k in range(g):
        c = centres[k]
        half = width[k] / 2
        count = 0
        d_l, d_r = np.inf, np.inf
        near_l, near_r = 0, 0
        for i in range(n):
            dx, dy, dz = points[i, 0] - c[0], points[i, 1] - c[1], points[i, 2] - c[2]
            lx = dx * rot[k, 0, 0] + dy * rot[k, 1, 0] + dz * rot[k, 2, 0]
            ly = dx * rot[k, 0, 1] + dy * rot[k, 1, 1] + dz * rot[k, 2, 1]
            lz = dx * rot[k, 0, 2] + dy * rot[k, 1, 2] + dz * rot[k, 2, 2]
            loc_y[i] = ly
            loc_z[i] = lz
            if abs(lx) <= hx and abs(lz) <= hz and abs(ly) < half:
                count += 1
                gap_l[i] = ly + half
                gap_r[i] = half - ly
                if gap_l[i] < d_l:
                    d_l, near_l = gap_l[i], i
                if gap_r[i] < d_r:
                    d_r, near_r = gap_r[i], i
            else:
                gap_l[i] = np.inf
                gap_r[i] = np.inf
        if count == 0:
            continue
        out[k, 0] = count / n
        out[k, 1] = math.exp(-(d_l + d_r) / (2 * scale))
        # Per finger: the summed scores of its seen contacts, and how many stand for an
        # unseen wall.
        s_l, n_l, s_r, n_r = 0.0, 0, 0.0, 0
        walls_l, walls_r = 0, 0
        for i in range(n):
            if gap_l[i] == np.inf:
                continue
            nx = abs(normals[i, 0] * rot[k, 0, 0] + normals[i, 1] * rot[k, 1, 0]
                     + normals[i, 2] * rot[k, 2, 0])
            wall = on_table[k] and nx >= cos_cone and points[i, 2] <= wall_height
            ny = abs(normals[i, 0] * rot[k, 0, 1] + normals[i, 1] * rot[k, 1, 1]
                     + normals[i, 2] * rot[k, 2, 1])
            score = min(max((ny - cos_cone) / (1.0 - cos_cone), 0.0), 1.0)
            if gap_l[i] <= d_l + band:
                n_l += 1
                if wall:
                    walls_l += 1
                else:
                    s_l += score
            if gap_r[i] <= d_r + band:
                n_r += 1
                if wall:
                    walls_r += 1
                else:
                    s_r += score
        if walls_l:
            s_l += walls_l * wall_weight * _wall_score(loc_y, loc_z, near_l, radius, cos_cone)
        if walls_r:
            s_r += walls_r * wall_weight * _wall_score(loc_y, loc_z, near_r, radius, cos_cone)
        out[k, 2] = 0.5 * (s_l / n_l + s_r / n_r)
    return out


@njit(cache=True)
def _wall_score(loc_y: np.ndarray, loc_z: np.ndarray, near: int, radius: float,
                cos_cone: float) -> float:  # pragma: no cover
    """Factor 4's score of the unseen wall at a finger's nearest point ``near``: the wall
    runs along the cloud's edge there, the major axis of the spread (in the grasp's y-z
    plane) of the points within ``radius`` of it; its normal lies perpendicular to that, so
    its alignment with the closing axis y is the |sin| of the edge's angle to y."""
    m0, my, mz, myy, mzz, myz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r2 = radius * radius
    for i in range(loc_y.shape[0]):
        y, z = loc_y[i] - loc_y[near], loc_z[i] - loc_z[near]
        if y * y + z * z <= r2:
            m0 += 1.0
            my += y
            mz += z
            myy += y * y
            mzz += z * z
            myz += y * z
    if m0 < 3:
        return 0.0
    a = myy / m0 - (my / m0) ** 2
    c = mzz / m0 - (mz / m0) ** 2
    b = myz / m0 - (my / m0) * (mz / m0)
    phi = 0.5 * math.atan2(2.0 * b, a - c)
    return min(max((abs(math.sin(phi)) - cos_cone) / (1.0 - cos_cone), 0.0), 1.0)
