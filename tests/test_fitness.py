"""The batched five-factor fitness agrees with its one-point-at-a-time reference."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_bench.labelling.fitness import (
    FitnessConfig,
    combine,
    factors,
    factors_reference,
    on_table,
)
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.transforms import random_quaternion

G = GripperConfig()
F = FitnessConfig()


def _cylinder_cloud(rng, n=600):
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, 0.1, n)
    pts = np.column_stack([0.035 * np.cos(a), 0.4 + 0.035 * np.sin(a), z])
    normals = np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])
    return pts, normals


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_factors_agree_with_reference(seed):
    rng = np.random.default_rng(seed)
    pts, nrm = _cylinder_cloud(rng)
    g = 25
    index = rng.integers(0, len(pts), g)
    q = random_quaternion(rng, g)
    w = rng.uniform(0.0, G.max_width, g)
    w[:3] = 0.0  # closed: nothing between the fingers
    fast = factors(pts, nrm, index, q, w, F, G)
    for k in range(g):
        ref = factors_reference(pts, nrm, int(index[k]), q[k], float(w[k]), F, G)
        assert np.allclose(fast[k], ref, atol=1e-9), k
    assert (fast >= 0).all() and (fast <= 1).all()
    assert (fast[:3, 1:4] == 0).all() and (fast[3:, 1] > 0).all()


def test_square_grasp_beats_a_slanted_one_and_collision_zeroes():
    from grasp_bench.transforms import matrix_to_quat

    rng = np.random.default_rng(5)
    pts, nrm = _cylinder_cloud(rng, 2000)
    i = int(np.argmin(np.linalg.norm(pts - [0.0, 0.365, 0.095], axis=1)))
    down = np.array([0.0, 0.0, -1.0])

    def grasp(angle):  # approach down, closing axis turned by angle from the wall's normal
        y = np.array([np.sin(angle), np.cos(angle), 0.0])
        return matrix_to_quat(np.stack([down, y, np.cross(down, y)], -1))[None]

    f_sq = factors(pts, nrm, np.array([i]), grasp(0.0), np.array([0.02]), F, G)
    f_sl = factors(pts, nrm, np.array([i]), grasp(np.radians(50)), np.array([0.02]), F, G)
    assert f_sq[0, 3] > 0.8 > f_sl[0, 3]
    fit = combine(np.vstack([f_sq, f_sq]), np.array([False, True]), F)
    assert fit[0] > 0 and fit[1] == 0


def _knife_cloud(rng, n=800):
    """The top of a 20 mm wide, 3 mm thick strip lying on the table along x: all a single
    view sees of a knife. Normals straight up."""
    pts = np.column_stack([rng.uniform(-0.1, 0.1, n), 0.4 + rng.uniform(-0.01, 0.01, n),
                           np.full(n, 0.003)])
    return pts, np.tile([0.0, 0.0, 1.0], (n, 1))


def _top_down(angle):
    """Approach straight down, closing axis turned by ``angle`` from across the strip."""
    from grasp_bench.transforms import matrix_to_quat

    down = np.array([0.0, 0.0, -1.0])
    y = np.array([np.sin(angle), np.cos(angle), 0.0])
    return matrix_to_quat(np.stack([down, y, np.cross(down, y)], -1))


@pytest.mark.parametrize("seed", [0, 1])
def test_fingertips_on_the_table_agree_with_reference(seed):
    from grasp_bench.labelling.annealing import AnnealConfig, table_lift

    rng = np.random.default_rng(seed)
    pts, nrm = _knife_cloud(rng)
    g = 12
    index = rng.integers(0, len(pts), g)
    q = np.stack([_top_down(a) for a in rng.uniform(-0.6, 0.6, g)])
    w = rng.uniform(0.025, 0.06, g)
    at, tips = table_lift(pts[index], nrm[index], q, w, AnnealConfig())
    assert np.allclose(at[:, 2], G.pad_length / 2 + F.tip_clearance / 2)  # tips 0.75 mm up
    assert tips.all() and (tips == on_table(at, q, w, F, G)).all()
    fast = factors(pts, nrm, index, q, w, F, G, position=at)
    for k in range(g):
        ref = factors_reference(pts, nrm, int(index[k]), q[k], float(w[k]), F, G, position=at[k])
        assert np.allclose(fast[k], ref, atol=1e-6), k


def test_walls_under_a_flat_top_score_when_the_fingertips_rest_on_the_table():
    from grasp_bench.labelling.annealing import AnnealConfig, table_lift

    pts, nrm = _knife_cloud(np.random.default_rng(3))
    i = int(np.argmin(np.linalg.norm(pts - [0.0, 0.4, 0.003], axis=1)))
    scores = []
    for angle in (0.0, np.radians(50)):
        q = _top_down(angle)[None]
        w = np.array([0.035])
        at, _ = table_lift(pts[[i]], nrm[[i]], q, w, AnnealConfig())
        scores.append(factors(pts, nrm, np.array([i]), q, w, F, G, position=at)[0, 3])
        # Centred on the point itself the fingertips are under the table: no walls assumed
        # (and the grasp collides with the table anyway).
        assert factors(pts, nrm, np.array([i]), q, w, F, G)[0, 3] == 0.0
    square, slanted = scores
    assert square > 0.9 * F.wall_weight and slanted < 0.5 * F.wall_weight
