"""The five-factor grasp fitness of the thesis (§4.5.2), batched over grasps, with a slow
reference implementation for tests.

A grasp is centred on one cloud point; in its frame (gripper.py) a cloud point is *between
the fingers* when it lies within the pads' length along x (|x| <= pad_length / 2), their width
along z (|z| <= pad_width / 2), and inside the opening along y (|y| < width / 2). Each factor
is in [0, 1]; the fitness is their weighted mean, and 0 for a colliding grasp.

1. ``centre``: 1 - |p - c| / r, p the grasp point, c the cloud's centroid and r the largest
   distance of a cloud point from c, but at most ``centre_radius_cap`` (ours: the thesis has
   no cap). The thesis' proxy for the centre of mass; fixed per grasp. The cap makes the lever
   arm count in metres on long objects, where the torque a grip must resist grows with it:
   kept grasps of hammers more than 8 cm from the centre of mass held 43 % of executions
   under a 1 mm / 1 degree error, those nearer 93-96 % (docs/LABELLER.md).
2. ``between``: the fraction of the cloud between the fingers, divided by ``full_between``
   (0.15: a pad-sized slice through a can from one side holds about that much of its visible
   cloud) and capped at 1. Grasps on more of the object hold it better.
3. ``contact``: exp(-(d_left + d_right) / (2 contact_scale)), d the gap between each finger's
   inner face and the nearest point between the fingers; 0 with nothing between. Fingers that
   close on surface right away do not shove the object while closing.
4. ``normals``: how far inside a friction cone about the closing axis the surface normals
   at the two contacts lie: for the normals within ``normal_band`` of each finger's nearest
   point, (|n . y| - cos a) / (1 - cos a) clipped to [0, 1], a = ``normal_cone``, averaged
   per finger and over the two fingers; 0 with nothing between. A squeeze holds only when
   its force lies inside the friction cone, half-angle atan(mu) = 26.6 degrees for the
   catalogue's mu = 0.5; a = 30 degrees leaves room for the noise of normals estimated from
   20 neighbours. Measured (labels report, 16 objects): scored as the plain mean |n . y|,
   this factor separated held from dropped grasps with ROC AUC 0.79, and big balls grasped
   above their equator (27 degrees off the axis) still scored 0.85.
   *Fingertips on the table.* A single view of a flat object (cutlery, a spatula, a low
   box) sees only its top; a gripper reaching over it with its fingertips resting on the
   table (``on_table``: approach downwards, lowest box corner between the table top and
   ``tip_clearance`` above it) squeezes the walls below that top, which the cloud does not
   show. There, a contact point at most ``wall_height`` above the table whose normal
   faces the approach (inside the cone about x) stands for the wall under it. The wall
   runs along the cloud's edge at the finger's nearest point: the major axis of the
   spread, in the grasp's y-z plane, of the points within ``wall_radius`` of it (at least
   3; a straight edge's neighbourhood is a half disc, longest along the edge). The wall's
   normal is perpendicular to the edge, scored like a seen normal times ``wall_weight``.
   Measured: the tuning runs in docs/LABELLER.md.
5. ``width``: 1 - width / max_width, the thesis' small penalty on opening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from grasp_bench.config import require
from grasp_bench.simulation.gripper import GripperConfig, box_corners, world_boxes
from grasp_bench.transforms import quat_to_matrix

FACTORS = ("centre", "between", "contact", "normals", "width")


@dataclass(frozen=True)
class FitnessConfig:
    """Weights of the five factors (normalised by their sum) and the factors' scales.

    Tuned on physics with ``grasp-bench labels report`` (the runs: docs/LABELLER.md):
    with weights 0.15/0.20/0.25/0.30/0.10 fitness predicted success with ROC AUC 0.72; the
    normals factor alone gave 0.85, the contact factor 0.46 (the fingers close slowly, so
    where they start hardly matters) and the between factor 0.56. Normals now carry half the
    weight and contact a token share; the width penalty stays small, as the thesis asks.
    """

    w_centre: float = 0.20
    w_between: float = 0.10
    w_contact: float = 0.05
    w_normals: float = 0.50
    w_width: float = 0.15
    full_between: float = 0.15
    contact_scale: float = 0.010
    normal_band: float = 0.003
    normal_cone: float = 30.0
    #: Fingertips at most this high above the table (m) rest on it (factor 4's walls).
    tip_clearance: float = 0.0015
    #: Radius (m) of the neighbourhood that gives an unseen wall's direction (factor 4).
    wall_radius: float = 0.010
    #: Only a flat object's top stands for a wall: contact points at most this high (m).
    wall_height: float = 0.020
    #: An unseen wall's score counts this much of a seen normal's (its direction is a
    #: guess: with 1.0, fingertip grasps on cutlery and tools scored above every other
    #: grasp and held in 70 % of trials, and fitness above 0.6 predicted success worse
    #: than fitness 0.5-0.6).
    wall_weight: float = 0.5
    #: Factor 1's radius r is at most this (m); 0: the thesis' r, the cloud's own extent.
    centre_radius_cap: float = 0.10

    def __post_init__(self) -> None:
        w = self.weights()
        require(bool((w >= 0).all()) and w.sum() > 0, "fitness weights must be >= 0, not all 0")
        require(self.full_between > 0 and self.contact_scale > 0 and self.normal_band >= 0,
                "need full_between > 0, contact_scale > 0 and normal_band >= 0")
        require(0 < self.normal_cone < 90, "normal_cone must be in (0, 90) degrees")
        require(self.centre_radius_cap >= 0, "centre_radius_cap must be >= 0 (0: no cap)")
        require(self.tip_clearance >= 0 and self.wall_radius > 0
                and 0 <= self.wall_weight <= 1,
                "need tip_clearance >= 0, wall_radius > 0 and wall_weight in [0, 1]")

    def cone_score(self, cos_to_axis: np.ndarray) -> np.ndarray:
        """Factor 4's score of |n . y| values: 0 outside the cone, 1 along the axis."""
        c = np.cos(np.radians(self.normal_cone))
        return np.clip((np.asarray(cos_to_axis) - c) / (1.0 - c), 0.0, 1.0)

    def weights(self) -> np.ndarray:
        return np.array([self.w_centre, self.w_between, self.w_contact, self.w_normals,
                         self.w_width])


def centre_factor(points: np.ndarray, index: np.ndarray, cap: float = 0.0) -> np.ndarray:
    """Factor 1 for grasps centred on ``points[index]``: (g,); ``cap`` > 0 caps the radius
    (FitnessConfig.centre_radius_cap)."""
    pts = np.asarray(points, dtype=np.float64)
    c = pts.mean(axis=0)
    r = float(np.sqrt(((pts - c) ** 2).sum(axis=1)).max())
    r = min(r, cap) if cap > 0 else r
    d = np.sqrt(((pts[index] - c) ** 2).sum(axis=1))
    return np.clip(1.0 - d / r, 0.0, 1.0) if r > 0 else np.ones(len(index))


def on_table(position: np.ndarray, quaternion: np.ndarray, width: np.ndarray,
             cfg: FitnessConfig, gripper: GripperConfig) -> np.ndarray:
    """Whether grasps (position (g, 3), quaternion (g, 4), width (g,)) reach down with their
    fingertips resting on the table: approach downwards (x_z below -0.1) and the lowest box
    corner at most ``cfg.tip_clearance`` above z = 0 (and not below it)."""
    corners = box_corners(*world_boxes(position, quaternion, width, gripper))
    low = corners[..., 2].min(axis=(-1, -2))
    down = quat_to_matrix(quaternion)[:, 2, 0] < -0.1
    out: np.ndarray = down & (low >= 0.0) & (low <= cfg.tip_clearance)
    return out


def factors(points: np.ndarray, normals: np.ndarray, index: np.ndarray, quaternion: np.ndarray,
            width: np.ndarray, cfg: FitnessConfig, gripper: GripperConfig,
            centre: np.ndarray | None = None, position: np.ndarray | None = None,
            tips: np.ndarray | None = None) -> np.ndarray:
    """The five factors (g, 5) of g grasps on the points ``points[index]``, centred there or
    at ``position`` (g, 3) (a grasp lifted along its approach, annealing.table_lift), with
    rotations ``quaternion`` (g, 4) and openings ``width`` (g,); ``centre`` is factor 1 if
    already known, ``tips`` their on_table (annealing.table_lift has it). One compiled pass
    over the cloud per grasp (grasp_factors)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    rot = np.ascontiguousarray(quat_to_matrix(q))  # (g, 3, 3), columns the axes
    w = np.ascontiguousarray(width, dtype=np.float64)
    idx = np.ascontiguousarray(index, dtype=np.int64)
    at = np.ascontiguousarray(pts[idx] if position is None else position, dtype=np.float64)
    params = np.array([gripper.pad_length / 2, gripper.pad_width / 2, cfg.contact_scale,
                       cfg.normal_band, np.cos(np.radians(cfg.normal_cone)), cfg.wall_radius,
                       cfg.wall_height, cfg.wall_weight])
    out = np.zeros((len(w), 5))
    out[:, 0] = (centre_factor(pts, idx, cfg.centre_radius_cap) if centre is None
                 else centre)
    table = np.ascontiguousarray(on_table(at, q, w, cfg, gripper) if tips is None else tips)
    between, out[:, 2], out[:, 3] = grasp_factors(pts, nrm, at, rot, w, table,
                                                          params).T
    out[:, 1] = np.minimum(between / cfg.full_between, 1.0)
    out[:, 4] = 1.0 - np.clip(w / gripper.max_width, 0.0, 1.0)
    return out


def combine(f: np.ndarray, colliding: np.ndarray, cfg: FitnessConfig) -> np.ndarray:
    """Fitness (g,) in [0, 1] from factors (g, 5): their weighted mean, 0 where colliding."""
    w = cfg.weights()
    fit = (f * w).sum(axis=-1) / w.sum()
    return np.where(colliding, 0.0, np.clip(fit, 0.0, 1.0))


def factors_reference(points: np.ndarray, normals: np.ndarray, i: int, quaternion: np.ndarray,
                      width: float, cfg: FitnessConfig, gripper: GripperConfig,
                      position: np.ndarray | None = None) -> np.ndarray:
    """The five factors (5,) of one grasp, one point at a time (the obvious way; for tests)."""
    pts = np.asarray(points, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    at = pts[i] if position is None else np.asarray(position, dtype=np.float64)
    r = quat_to_matrix(q)
    centroid = pts.mean(axis=0)
    radius = max(float(np.linalg.norm(p - centroid)) for p in pts)
    if cfg.centre_radius_cap > 0:
        radius = min(radius, cfg.centre_radius_cap)
    f1 = 1.0 - float(np.linalg.norm(pts[i] - centroid)) / radius if radius > 0 else 1.0
    lowest = min(float(c[2]) for c in box_corners(*world_boxes(at, q, width, gripper))
                 .reshape(-1, 3))
    tips_down = r[2, 0] < -0.1 and 0.0 <= lowest <= cfg.tip_clearance
    cos_cone = np.cos(np.radians(cfg.normal_cone))
    # (gap left, gap right, normal, local y, local z, height)
    inside: list[tuple[float, float, np.ndarray, float, float, float]] = []
    local = [(r.T @ (p - at), np.asarray(n, dtype=np.float64)) for p, n in zip(pts, normals,
                                                                             strict=True)]
    for ((x, y, z), n), height in zip(local, pts[:, 2], strict=True):
        if abs(x) <= gripper.pad_length / 2 and abs(z) <= gripper.pad_width / 2 and (
                abs(y) < width / 2):
            inside.append((y + width / 2, width / 2 - y, n, y, z, float(height)))
    f2 = min(len(inside) / (cfg.full_between * len(pts)), 1.0)
    f3 = f4 = 0.0
    if inside:
        dl = min(c[0] for c in inside)
        dr = min(c[1] for c in inside)
        f3 = float(np.exp(-(dl + dr) / (2 * cfg.contact_scale)))
        sides = []
        for side, d in ((0, dl), (1, dr)):
            contacts = [c for c in inside if c[side] <= d + cfg.normal_band]
            nearest = next(c for c in inside if c[side] == d)
            walls = [c for c in contacts if tips_down and abs(c[2] @ r[:, 0]) >= cos_cone
                     and c[5] <= cfg.wall_height]
            seen = [float(cfg.cone_score(abs(c[2] @ r[:, 1]))) for c in contacts
                    if not any(c is w for w in walls)]
            wall = 0.0
            yz = np.array([[v[1] - nearest[3], v[2] - nearest[4]] for v, _ in local])
            yz = yz[(yz**2).sum(axis=1) <= cfg.wall_radius**2]
            if walls and len(yz) >= 3:
                _, vecs = np.linalg.eigh(np.cov(yz.T, bias=True))
                wall = cfg.wall_weight * float(cfg.cone_score(abs(vecs[1, 1])))  # edge's z
            sides.append((sum(seen) + len(walls) * wall) / len(contacts))
        f4 = 0.5 * (sides[0] + sides[1])
    f5 = 1.0 - min(max(width / gripper.max_width, 0.0), 1.0)
    return np.array([max(min(f1, 1.0), 0.0), f2, f3, f4, f5])

# --------------------------------------------------------------------------- compiled loops
# Compiled with numba. They use only +, -, *, /, sqrt (exact in IEEE arithmetic) and the C
# library's acos in float64, never fastmath or a BLAS product, so they give the same bits on
# every x86-64 CPU; random numbers are drawn by numpy beforehand and passed in. Compiled
# functions are cached on disk beside this file (numba's ``cache=True``): the first call on a
# fresh install compiles for a few seconds, later processes load the cache.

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
