"""The thesis' grasp labeller (§4.5): each grasp centred on a random cloud point, its rotation
and opening width optimised by simulated annealing against the five-factor fitness, never
moving from a free pose into collision. All grasps of a cloud anneal at once as arrays.

The collision model is a watertight mesh: made from the cloud (``cloud_mesh``, as the thesis
did and the only choice for real captures) or the true object mesh (synthetic data), always
with the table.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from grasp_bench.config import require
from grasp_bench.labelling.fitness import FitnessConfig, centre_factor, combine, factors, on_table
from grasp_bench.labelling.starts import Starts, person_starts
from grasp_bench.simulation.collision import CollisionScene
from grasp_bench.simulation.gripper import GripperConfig, world_boxes
from grasp_bench.transforms import canonical, quat_multiply, quat_to_matrix

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AnnealConfig:
    """The annealing schedule and search space (all ours: the thesis gives none).

    Temperature falls geometrically from t_start to t_end over ``iterations``; a candidate
    with fitness change delta is accepted when delta >= 0 or with probability exp(delta / T)
    (Metropolis), and never when it collides while the current state does not. Step sizes
    shrink with the temperature from rot_step / width_step to a tenth of them. Each grasp
    keeps the best collision-free state it visits.
    """

    n_grasps: int = 120
    iterations: int = 60
    t_start: float = 0.05
    t_end: float = 0.002
    rot_step: float = 0.35
    width_step: float = 0.02
    #: Random starts tried per grasp; annealing begins at the first collision-free one.
    init_tries: int = 8
    #: Fraction of grasps started from the side (approach horizontal); the rest top-down.
    side_fraction: float = 0.5
    #: Reachability: the approach direction's z at most max_approach_z (0: never from below
    #: the horizontal, i.e. from under the table) and its y at least min_approach_y (the arms
    #: stand at y = 0, the objects at y = 0.3-0.5: no approach back towards the robot).
    max_approach_z: float = 0.0
    min_approach_y: float = -0.5
    #: Fingertips on the table: a grasp reaching down onto a flat object's top (cutlery lies
    #: 2-5 mm high, the pads reach 32.5 mm past the grasp centre) whose boxes would dip below
    #: the table is drawn back along its approach until its lowest corner is
    #: fitness.tip_clearance / 2 above the table, by at most max_lift (m), so that the
    #: point stays between the pads (the pad half length); 0 turns it off (table_lift).
    max_lift: float = 0.0325
    #: Begin some grasps from the starts a person would try (labelling/starts.py: top-down
    #: across the narrow axis, side grasps at the centre of mass height, rim pinches) in
    #: place of as many random points; random starts alone missed the grasps a fixed rule
    #: finds (measured: docs/LABELLER.md, "Starts a person would try").
    person_starts: bool = True
    #: A person's start anneals with its steps scaled by this, refining the start rather than
    #: wandering off it (its centre stays at its offset from its point, no table_lift).
    start_step_scale: float = 0.25
    #: Grasps below this fitness are dropped from the dataset.
    threshold: float = 0.45
    #: "true": the object's true mesh; "cloud": a watertight mesh made from the cloud.
    collision_mesh: str = "true"
    fitness: FitnessConfig = field(default_factory=FitnessConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)

    def __post_init__(self) -> None:
        require(min(self.n_grasps, self.iterations, self.init_tries) >= 1,
                "need n_grasps, iterations and init_tries >= 1")
        require(self.t_start >= self.t_end > 0, "need t_start >= t_end > 0")
        require(self.rot_step > 0 and self.width_step > 0, "step sizes must be > 0")
        require(0 <= self.side_fraction <= 1, "side_fraction must be in [0, 1]")
        require(-1 <= self.max_approach_z <= 1 and -1 <= self.min_approach_y <= 1,
                "approach bounds are direction components in [-1, 1]")
        require(0 <= self.threshold <= 1, "threshold must be in [0, 1]")
        require(0 <= self.max_lift <= self.gripper.pad_length / 2,
                "max_lift must be in [0, pad_length / 2]")
        require(0 < self.start_step_scale <= 1, "start_step_scale must be in (0, 1]")
        require(self.collision_mesh in ("true", "cloud"),
                "collision_mesh must be 'true' or 'cloud'")


def load_label_config(name_or_path: str = "default") -> AnnealConfig:
    """A shipped labeller preset (``presets/label-NAME.toml``) or a TOML file."""
    from grasp_bench.config import load_preset

    return load_preset(AnnealConfig, name_or_path, "label")


@dataclass(frozen=True)
class Labels:
    """The annealed grasps of one cloud, before the threshold (``kept`` marks those above).

    ``index`` (g,) the cloud point each is centred on; ``position`` (g, 3), ``quaternion``
    (g, 4) w-first canonical, ``width`` (g,); ``factors`` (g, 5) and ``fitness`` (g,);
    ``colliding`` (g,) whether the final state collides (fitness 0); ``seeded`` (g,) whether
    it annealed from a person's start (labelling/starts.py); ``reason`` says why a cloud gave
    no usable grasps (None otherwise).
    """

    index: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    width: np.ndarray
    factors: np.ndarray
    fitness: np.ndarray
    colliding: np.ndarray
    kept: np.ndarray
    seeded: np.ndarray
    reason: str | None = None

    @staticmethod
    def empty(reason: str) -> Labels:
        z = np.zeros(0)
        return Labels(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 4)), z,
                      np.zeros((0, 5)), z, np.zeros(0, dtype=bool), np.zeros(0, dtype=bool),
                      np.zeros(0, dtype=bool), reason)


def cloud_mesh(points: np.ndarray, normals: np.ndarray, camera_position: np.ndarray,
               voxel: float = 0.004, depth: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """A watertight mesh (vertices, faces) of what a single view says is solid.

    Each cloud point is a sample of the front surface; behind it, along the camera ray, the
    object is taken to be ``depth`` metres thick (or to reach the table, if sooner). Voxels of
    side ``voxel`` that some point's ray segment passes through are solid, and the mesh is the
    surface of the solid voxels (scikit-image's marching cubes on a padded grid), which is
    closed. The thesis does
    not say how it meshed its clouds; a Poisson surface of a single view was not watertight
    and bulged below the table in our trials, which is why we use this carving.
    """
    import trimesh
    from scipy.ndimage import binary_closing
    from skimage.measure import marching_cubes

    pts = np.asarray(points, dtype=np.float64)
    eye = np.asarray(camera_position, dtype=np.float64)
    ray = pts - eye
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    steps = np.arange(0.0, depth + 1e-12, voxel / 2)
    seg = pts[:, None, :] + ray[:, None, :] * steps[None, :, None]  # (n, s, 3)
    seg = seg[seg[..., 2] >= 0.0]
    lo = seg.min(axis=0) - 2 * voxel  # two empty voxels all round: the surface closes
    idx = np.floor((seg - lo) / voxel).astype(np.int64)
    grid = np.zeros(tuple(idx.max(axis=0) + 3), dtype=np.float32)
    grid[tuple(idx.T)] = 1.0
    # The rays of a 1024-point cloud lie a few millimetres apart: close the gaps between them
    # (the surface grows by about half a voxel, on the safe side for collisions).
    grid = binary_closing(grid > 0, iterations=1).astype(np.float32)
    grid[0], grid[-1], grid[:, 0], grid[:, -1], grid[:, :, 0], grid[:, :, -1] = 0, 0, 0, 0, 0, 0
    verts, faces, _, _ = marching_cubes(grid, level=0.5, spacing=(voxel,) * 3)
    mesh = trimesh.Trimesh(verts.astype(np.float64) + lo + voxel / 2, faces[:, ::-1])
    mesh.merge_vertices()
    # Voxel i spans [lo + i voxel, lo + (i + 1) voxel): its sample sits at its centre.
    return np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)


def _random_rotation_steps(rng: np.random.Generator, n: int,
                           sigma: float | np.ndarray) -> np.ndarray:
    """Quaternions (n, 4) of rotations about uniform random axes by N(0, sigma) angles
    (radians; ``sigma`` one value or one per rotation, (n,))."""
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.standard_normal(n) * sigma
    return np.concatenate([np.cos(angle / 2)[:, None], axis * np.sin(angle / 2)[:, None]], 1)


def _axes_to_quat(x: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Quaternions of grasp frames with approach ``x`` (n, 3) unit and a roll angle (n,) about
    it, from a reference closing axis perpendicular to x."""
    from grasp_bench.transforms import matrix_to_quat

    ref = np.where(np.abs(x[:, 2:3]) > 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0, 0, 1.0]]))
    y0 = np.cross(ref, x)
    y0 /= np.linalg.norm(y0, axis=1, keepdims=True)
    z0 = np.cross(x, y0)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    y = c * y0 + s * z0
    z = np.cross(x, y)
    return matrix_to_quat(np.stack([x, y, z], axis=-1))


def initial_rotations(rng: np.random.Generator, n: int, cfg: AnnealConfig) -> np.ndarray:
    """Start rotations (n, 4): top-down (approach straight down) or from the side (approach
    horizontal, at an azimuth inside the reach bounds), each with a random roll."""
    side = rng.random(n) < cfg.side_fraction
    # Azimuths whose approach has y >= min_approach_y.
    phi_max = float(np.arccos(np.clip(-cfg.min_approach_y, -1.0, 1.0)))
    phi = rng.uniform(-phi_max, phi_max, n) + np.pi / 2  # about +y, away from the robot
    x = np.where(side[:, None], np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1),
                 np.array([[0.0, 0.0, -1.0]]))
    return _axes_to_quat(x, rng.uniform(0.0, 2 * np.pi, n))


def reachable(quaternion: np.ndarray, cfg: AnnealConfig) -> np.ndarray:
    """Whether grasps (n, 4) respect the approach bounds."""
    x = quat_to_matrix(quaternion)[:, :, 0]
    low = x[:, 2] <= cfg.max_approach_z + 1e-12
    ahead = x[:, 1] >= cfg.min_approach_y - 1e-12
    out: np.ndarray = low & ahead
    return out


def table_lift(points: np.ndarray, normals: np.ndarray, quaternion: np.ndarray,
               width: np.ndarray, cfg: AnnealConfig) -> tuple[np.ndarray, np.ndarray]:
    """Grasp centres (g, 3) for grasps on ``points`` (g, 3) with ``normals`` (g, 3), and
    which of them rest their fingertips on the table (fitness.on_table, from the same
    corners). A centre is the point itself, or, for a grasp reaching down onto the top of a
    flat object (the point at most fitness.wall_height above the table, its normal inside
    the normal cone about the vertical) whose boxes would dip below the table, the point
    drawn back along the approach until the lowest box corner is tip_clearance / 2 above
    the table, by at most ``cfg.max_lift`` (further, and the grasp stays where it is, to
    collide)."""
    from grasp_bench.simulation.gripper import box_corners

    fc = cfg.fitness
    pts = np.asarray(points, dtype=np.float64)
    x = quat_to_matrix(quaternion)[:, :, 0]
    low = box_corners(*world_boxes(pts, quaternion, width, cfg.gripper))[..., 2].min(
        axis=(-1, -2))
    flat_top = (pts[:, 2] <= fc.wall_height) & (
        np.asarray(normals)[:, 2] >= np.cos(np.radians(fc.normal_cone)))
    down = x[:, 2] < -0.1
    lifting = down & flat_top
    lift = np.where(lifting, (fc.tip_clearance / 2 - low) / np.where(lifting, -x[:, 2], 1.0),
                    0.0)
    lift = np.where((lift > 0) & (lift <= cfg.max_lift), lift, 0.0)
    # Drawn back by lift along x, every corner rises by -x_z lift.
    low = low - x[:, 2] * lift
    tips: np.ndarray = down & (low >= 0.0) & (low <= fc.tip_clearance)
    out: np.ndarray = pts - x * lift[:, None]
    return out, tips


def _collides(scene: CollisionScene, position: np.ndarray, q: np.ndarray, w: np.ndarray,
              gripper: GripperConfig) -> np.ndarray:
    centres, rot, half = world_boxes(position, q, w, gripper)
    out: np.ndarray = np.any(scene.collide(centres, rot, half), axis=1)
    return out


def perturbed_fitness(points: np.ndarray, normals: np.ndarray, index: np.ndarray,
                      position: np.ndarray, quaternion: np.ndarray, width: np.ndarray,
                      scene: CollisionScene, cfg: AnnealConfig, rng: np.random.Generator,
                      k: int = 8, position_error: float = 0.001,
                      rotation_error: float = float(np.radians(1.0))) -> np.ndarray:
    """Robust beats lucky: the mean fitness (g,) of ``k`` copies of each grasp under an
    execution error, its centre moved by N(0, position_error) along each axis and turned
    about a random axis by N(0, rotation_error) rad, a copy that collides or leaves the reach
    bounds scoring 0. A grasp whose fitness holds only at its exact pose scores low."""
    pts = np.asarray(points, dtype=np.float64)
    g = len(index)
    if g == 0:
        return np.zeros(0)
    fc, gc = cfg.fitness, cfg.gripper
    centre = centre_factor(pts, index, cfg.fitness.centre_radius_cap)
    w = np.asarray(width, dtype=np.float64)
    total = np.zeros(g)
    for _ in range(k):
        q = canonical(quat_multiply(_random_rotation_steps(rng, g, rotation_error),
                                    np.asarray(quaternion, dtype=np.float64)))
        at = np.asarray(position, dtype=np.float64) + rng.normal(0.0, position_error, (g, 3))
        f = factors(pts, normals, index, q, w, fc, gc, centre, at, on_table(at, q, w, fc, gc))
        hit = _collides(scene, at, q, w, gc) | ~reachable(q, cfg)
        total += combine(f, hit, fc)
    out: np.ndarray = total / k
    return out


def anneal(points: np.ndarray, normals: np.ndarray, index: np.ndarray, scene: CollisionScene,
           cfg: AnnealConfig, rng: np.random.Generator,
           timings: dict[str, float] | None = None, starts: Starts | None = None) -> Labels:
    """Anneal grasps centred on ``points[index]`` (all at once) and return them all.

    ``starts``, if given, begin the first len(starts) grasps (whose ``index`` must be the
    starts' points) where they are collision-free; the others, and a colliding start, begin
    from random starts. ``timings``, if given, gathers the seconds spent in the fitness and in
    collision checks.
    """
    run = _Annealer(points, normals, index, scene, cfg, timings)
    run.begin(rng, starts)
    decay = (cfg.t_end / cfg.t_start) ** (1.0 / max(cfg.iterations - 1, 1))
    for it in range(cfg.iterations):
        run.step(rng, cfg.t_start * decay**it)
    return run.labels()


class _Annealer:
    """The state of one cloud's annealing: every grasp's current rotation ``q`` (g, 4),
    width ``w`` (g,), centre ``at`` (g, 3), factors ``f`` (g, 5), fitness ``fit`` (g,) and
    collision ``hit`` (g,), and the best collision-free state each has visited."""

    def __init__(self, points: np.ndarray, normals: np.ndarray, index: np.ndarray,
                 scene: CollisionScene, cfg: AnnealConfig,
                 timings: dict[str, float] | None) -> None:
        self.clock = {"fitness": 0.0, "collision": 0.0} if timings is None else timings
        self.clock.setdefault("fitness", 0.0)
        self.clock.setdefault("collision", 0.0)
        self.pts = np.asarray(points, dtype=np.float64)
        self.normals, self.index, self.scene, self.cfg = normals, index, scene, cfg
        self.g = g = len(index)
        self.pos = self.pts[index]
        self.nrm = np.asarray(normals, dtype=np.float64)[index]
        self.fc, self.gc = cfg.fitness, cfg.gripper
        self.centre = centre_factor(self.pts, index, cfg.fitness.centre_radius_cap)
        # Grasps begun from a person's start keep their centre at the start's offset from
        # their point along the approach (``base``) and take smaller steps.
        self.fixed = np.zeros(g, dtype=bool)
        self.base = np.zeros(g)

    def _timed(self, key: str, fn: Any, *args: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args)
        self.clock[key] += time.perf_counter() - t0
        return out

    def _place(self, q: np.ndarray, w: np.ndarray, rows: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Centres and fingertips-on-table of grasps ``rows`` (all if None) at (q, w)."""
        r = np.arange(self.g) if rows is None else rows
        at, tips = table_lift(self.pos[r], self.nrm[r], q, w, self.cfg)
        f = self.fixed[r]
        if f.any():
            x = quat_to_matrix(q[f])[:, :, 0]
            at[f] = self.pos[r][f] - self.base[r][f][:, None] * x
            tips[f] = on_table(at[f], q[f], w[f], self.fc, self.gc)
        return at, tips

    def _factors(self, q: np.ndarray, w: np.ndarray, at: np.ndarray,
                 tips: np.ndarray) -> np.ndarray:
        return self._timed("fitness", factors, self.pts, self.normals, self.index, q, w,
                           self.fc, self.gc, self.centre, at, tips)

    def begin(self, rng: np.random.Generator, starts: Starts | None) -> None:
        """Start each grasp from a person's start, else from the first collision-free of
        ``init_tries`` random starts, if any: random rotations (top-down or side), fully open
        on even tries (the fewest collisions) and at random openings on odd ones (so that thin
        walls, bowl and mug rims, get starts with one finger on each side)."""
        cfg, g = self.cfg, self.g
        tries = initial_rotations(rng, g * cfg.init_tries, cfg).reshape(cfg.init_tries, g, 4)
        widths = rng.uniform(0.0, self.gc.max_width, (cfg.init_tries, g))
        widths[::2] = self.gc.max_width
        self.q, self.w = tries[0].copy(), widths[0].copy()
        self.hit = np.ones(g, dtype=bool)
        if starts is not None and len(starts):
            self._begin_at_starts(starts)
        for k in range(cfg.init_tries):
            todo = np.flatnonzero(self.hit)
            if len(todo) == 0:
                break
            at, _ = table_lift(self.pos[todo], self.nrm[todo], tries[k, todo], widths[k, todo],
                               cfg)
            free = ~self._timed("collision", _collides, self.scene, at, tries[k, todo],
                                widths[k, todo], self.gc)
            self.q[todo[free]] = tries[k, todo[free]]
            self.w[todo[free]] = widths[k, todo[free]]
            self.hit[todo[free]] = False
        self.at, tips = self._place(self.q, self.w)
        self.f = self._factors(self.q, self.w, self.at, tips)
        self.fit = combine(self.f, self.hit, self.fc)
        self.best = (self.q.copy(), self.w.copy(), self.f.copy(), self.fit.copy(),
                     self.hit.copy(), self.at.copy())
        self.step_scale = np.where(self.fixed, cfg.start_step_scale, 1.0)

    def _begin_at_starts(self, starts: Starts) -> None:
        """The first grasps begin at the person's starts that are free and reachable."""
        s = np.arange(min(len(starts), self.g))
        require(bool(np.all(np.asarray(self.index)[s] == starts.index[s])),
                "the first grasps' points must be the starts' points")
        self.fixed[s], self.base[s] = True, starts.offset[s]
        sq, sw = canonical(starts.quaternion[s]), starts.width[s]
        at, _ = self._place(sq, sw, s)
        free = (~self._timed("collision", _collides, self.scene, at, sq, sw, self.gc)
                & reachable(sq, self.cfg))
        self.q[s[free]], self.w[s[free]], self.hit[s[free]] = sq[free], sw[free], False
        self.fixed[s[~free]], self.base[s[~free]] = False, 0.0

    def step(self, rng: np.random.Generator, temp: float) -> None:
        """One move of every grasp at temperature ``temp``: a candidate drawn, accepted by
        the Metropolis rule (never from free into collision, never out of reach)."""
        cfg, g, gc = self.cfg, self.g, self.gc
        scale = 0.1 + 0.9 * (temp - cfg.t_end) / max(cfg.t_start - cfg.t_end, 1e-12)
        q_new = canonical(quat_multiply(
            _random_rotation_steps(rng, g, cfg.rot_step * scale * self.step_scale), self.q))
        w_new = np.clip(self.w + rng.standard_normal(g) * cfg.width_step * scale
                        * self.step_scale, 0.0, gc.max_width)
        u = rng.random(g)
        ok = reachable(q_new, cfg)
        at_new, tips = self._place(q_new, w_new)
        f_new = self._factors(q_new, w_new, at_new, tips)
        hit_new = np.ones(g, dtype=bool)
        if ok.any():
            hit_new[ok] = self._timed("collision", _collides, self.scene, at_new[ok],
                                      q_new[ok], w_new[ok], gc)
        fit_new = combine(f_new, hit_new, self.fc)
        delta = fit_new - self.fit
        accept = (ok & ~(hit_new & ~self.hit)
                  & ((delta >= 0) | (u < np.exp(np.minimum(delta, 0) / temp))))
        self.q = np.where(accept[:, None], q_new, self.q)
        self.w = np.where(accept, w_new, self.w)
        self.at = np.where(accept[:, None], at_new, self.at)
        self.f = np.where(accept[:, None], f_new, self.f)
        self.fit = np.where(accept, fit_new, self.fit)
        self.hit = np.where(accept, hit_new, self.hit)
        self._keep_best()

    def _keep_best(self) -> None:
        best = self.best
        better = ~self.hit & (self.fit > best[3])
        self.best = (np.where(better[:, None], self.q, best[0]),
                     np.where(better, self.w, best[1]),
                     np.where(better[:, None], self.f, best[2]),
                     np.where(better, self.fit, best[3]),
                     np.where(better, False, best[4]),
                     np.where(better[:, None], self.at, best[5]))

    def labels(self) -> Labels:
        """Every grasp at its best state, ``kept`` where free and above the threshold."""
        q, w, f, fit, hit, at = self.best
        kept = ~hit & (fit >= self.cfg.threshold)
        return Labels(np.asarray(self.index), at, q, w, f, fit, hit, kept, self.fixed.copy())


def label_cloud(points: np.ndarray, normals: np.ndarray, cfg: AnnealConfig,
                rng: np.random.Generator, *, true_mesh: tuple[np.ndarray, np.ndarray] | None
                = None, camera_position: np.ndarray | None = None,
                timings: dict[str, float] | None = None,
                collision: CollisionScene | None = None) -> Labels:
    """Label a processed cloud (n, 3) world frame with ``cfg.n_grasps`` annealed grasps.

    The collision mesh is ``true_mesh`` in "true" mode and ``cloud_mesh`` of the cloud in
    "cloud" mode (which needs ``camera_position``); ``collision``, when given, is used
    instead of either (a clutter scene's, labelling/scene_labels.py). Degenerate clouds (too
    few points, all on a line or in one spot) give no grasps and a reason, logged, rather
    than an error.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    reason = _degenerate(pts, nrm)
    if reason is None and collision is None:
        if cfg.collision_mesh == "true" and true_mesh is None:
            reason = "collision_mesh 'true' needs the object's true mesh"
        elif cfg.collision_mesh == "cloud" and camera_position is None:
            reason = "collision_mesh 'cloud' needs the camera position"
    if reason is not None:
        log.warning("no grasps: %s", reason)
        return Labels.empty(reason)
    if collision is not None:
        scene = collision
    else:
        if cfg.collision_mesh == "true":
            assert true_mesh is not None
            v, fcs = true_mesh
        else:
            assert camera_position is not None
            v, fcs = cloud_mesh(pts, nrm, camera_position)
        scene = CollisionScene(v, fcs)
    index = np.sort(rng.choice(len(pts), cfg.n_grasps, replace=cfg.n_grasps > len(pts)))
    starts = None
    if cfg.person_starts:
        starts = person_starts(pts, cfg.gripper, cfg.min_approach_y)
        s = min(len(starts), cfg.n_grasps)
        index[:s] = starts.index[:s]
    labels = anneal(pts, nrm, index, scene, cfg, rng, timings, starts)
    if not labels.kept.any():
        reason = (f"no grasp reached the threshold {cfg.threshold} (best fitness "
                  f"{labels.fitness.max():.2f})")
        log.info("%s", reason)
        labels = Labels(**{**labels.__dict__, "reason": reason})
    return labels


def _degenerate(points: np.ndarray, normals: np.ndarray) -> str | None:
    """Why a cloud cannot be labelled, or None."""
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        return f"a cloud needs at least 3 points (n, 3), found shape {points.shape}"
    if normals.shape != points.shape:
        return f"normals {normals.shape} do not match points {points.shape}"
    if not (np.isfinite(points).all() and np.isfinite(normals).all()):
        return "the cloud has non-finite points or normals"
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if spread[0] < 1e-6:
        return "all points coincide"
    if spread[1] < 1e-6 * spread[0] or spread[1] < 1e-6:
        return "all points lie on a line"
    return None
