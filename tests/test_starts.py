"""The starts a person would try: anchored on cloud points, within reach, where the rule puts
them, and what the annealing begins from; the fitness of perturbed copies."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from grasp_bench.labelling.annealing import (
    AnnealConfig,
    label_cloud,
    perturbed_fitness,
    reachable,
)
from grasp_bench.labelling.fitness import combine, factors, on_table
from grasp_bench.labelling.starts import TOP_TURNS, person_starts, top_down
from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config
from grasp_bench.sensing.scene import posed_mesh
from grasp_bench.simulation.collision import CollisionScene
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.transforms import quat_to_matrix


@pytest.fixture(scope="module", params=["can_01", "bowl_04", "fork_02"])
def cap(request, catalogue):
    name = request.param
    return capture(catalogue, name, load_capture_config(), capture_seed(2023, name, 0))


def test_starts_are_anchored_on_cloud_points_and_within_reach(cap):
    p = cap.processed
    s = person_starts(p.points)
    assert len(s) >= len(TOP_TURNS) and s.kind[:len(TOP_TURNS)] == ("top",) * len(TOP_TURNS)
    x = quat_to_matrix(s.quaternion)[:, :, 0]
    at = s.position(p.points)
    # position = point - offset * x: the centre lies on the approach line through its point.
    rel = p.points[s.index].astype(np.float64) - at
    assert np.allclose(rel, s.offset[:, None] * x, atol=1e-9)
    assert reachable(s.quaternion, AnnealConfig()).all()
    assert ((s.width > 0) & (s.width <= GripperConfig().max_width + 1e-12)).all()
    for k, xk in zip(s.kind, x, strict=True):
        if k in ("top", "rim"):
            assert np.allclose(xk, [0, 0, -1])
        else:
            assert abs(xk[2]) < 1e-9
    # The rule's grasp moved onto its anchor's line by less than the point spacing.
    pos, _, _ = top_down(p.points)
    assert np.linalg.norm(at[0, :2] - pos[:2]) < 0.01 and abs(at[0, 2] - pos[2]) < 1e-9


def test_the_annealing_begins_from_the_starts(catalogue, cap):
    """The first grasps are the starts' points; a start that did not collide keeps its centre
    at its offset along the approach, and the grasps say which began from a start."""
    p = cap.processed
    cfg = AnnealConfig(n_grasps=30, iterations=10)
    mesh = posed_mesh(catalogue, cap.name, cap.placement.pose)
    labels = label_cloud(p.points, p.normals, cfg, np.random.default_rng(0), true_mesh=mesh)
    s = person_starts(p.points)
    assert (labels.index[:len(s)] == s.index).all()
    assert labels.seeded[:len(s)].any() and not labels.seeded[len(s):].any()
    seeded = np.flatnonzero(labels.seeded)
    x = quat_to_matrix(labels.quaternion[seeded])[:, :, 0]
    rel = p.points[labels.index[seeded]].astype(np.float64) - labels.position[seeded]
    assert np.allclose(rel, s.offset[seeded][:, None] * x, atol=1e-9)
    off = label_cloud(p.points, p.normals, dataclasses.replace(cfg, person_starts=False),
                      np.random.default_rng(0), true_mesh=mesh)
    assert not off.seeded.any()


def test_perturbed_fitness_without_error_is_the_fitness_and_falls_with_it(catalogue, cap):
    p = cap.processed
    cfg = AnnealConfig(n_grasps=30, iterations=20)
    mesh = posed_mesh(catalogue, cap.name, cap.placement.pose)
    labels = label_cloud(p.points, p.normals, cfg, np.random.default_rng(1), true_mesh=mesh)
    free = np.flatnonzero(~labels.colliding)
    scene = CollisionScene(*mesh)
    args = (p.points, p.normals, labels.index[free], labels.position[free],
            labels.quaternion[free], labels.width[free], scene, cfg)
    exact = perturbed_fitness(*args, np.random.default_rng(0), k=2, position_error=0.0,
                              rotation_error=0.0)
    at, q, w = labels.position[free], labels.quaternion[free], labels.width[free]
    f = factors(p.points, p.normals, labels.index[free], q, w, cfg.fitness, cfg.gripper,
                None, at, on_table(at, q, w, cfg.fitness, cfg.gripper))
    assert np.allclose(exact, combine(f, np.zeros(len(free), bool), cfg.fitness))
    shaken = perturbed_fitness(*args, np.random.default_rng(0), k=8, position_error=0.01,
                               rotation_error=np.radians(10.0))
    assert shaken.mean() < exact.mean()
