"""The labeller: deterministic, never colliding, within reach, and calm on degenerate clouds."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
import trimesh

from grasp_bench.labelling.annealing import (
    AnnealConfig,
    cloud_mesh,
    label_cloud,
    load_label_config,
    reachable,
)
from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config
from grasp_bench.sensing.scene import posed_mesh
from grasp_bench.simulation.collision import collide_reference
from grasp_bench.simulation.gripper import world_boxes

SMALL = AnnealConfig(n_grasps=24, iterations=20)


@pytest.fixture(scope="module")
def can_capture(catalogue):
    return capture(catalogue, "can_01", load_capture_config(), capture_seed(0, "can_01", 0))


def _label(catalogue, cap, cfg, seed=0):
    p = cap.processed
    return label_cloud(p.points, p.normals, cfg, np.random.default_rng(seed),
                       true_mesh=posed_mesh(catalogue, cap.name, cap.placement.pose),
                       camera_position=cap.camera_pose[:3, 3])


def test_same_seed_same_labels(catalogue, can_capture):
    a = _label(catalogue, can_capture, SMALL)
    b = _label(catalogue, can_capture, SMALL)
    c = _label(catalogue, can_capture, SMALL, seed=1)
    for field in ("index", "quaternion", "width", "factors", "fitness"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    assert not np.array_equal(a.quaternion, c.quaternion)


@pytest.mark.parametrize("mode", ["true", "cloud"])
def test_free_grasps_do_not_collide_and_stay_in_reach(catalogue, can_capture, mode):
    cfg = dataclasses.replace(SMALL, collision_mesh=mode)
    labels = _label(catalogue, can_capture, cfg)
    assert len(labels.fitness) == cfg.n_grasps
    free = ~labels.colliding
    assert free.sum() >= cfg.n_grasps // 2
    assert (labels.fitness[labels.colliding] == 0).all()
    assert (labels.fitness[labels.kept] >= cfg.threshold).all()
    assert reachable(labels.quaternion, cfg).all()
    # An independent FCL check against the same mesh and the table.
    if mode == "true":
        v, f = posed_mesh(catalogue, "can_01", can_capture.placement.pose)
    else:
        p = can_capture.processed
        v, f = cloud_mesh(p.points, p.normals, can_capture.camera_pose[:3, 3])
    centres, rot, half = world_boxes(labels.position[free], labels.quaternion[free],
                                     labels.width[free], cfg.gripper)
    assert not collide_reference(v, f, centres, rot, half).any()


def test_cloud_mesh_is_closed_and_wraps_the_cloud(can_capture):
    p = can_capture.processed
    v, f = cloud_mesh(p.points, p.normals, can_capture.camera_pose[:3, 3])
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts % 2 == 0).all()  # closed: every edge shared by an even number of faces
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.volume > 0 and v[:, 2].min() >= -0.005
    # Every cloud point lies on or just inside the solid.
    d = trimesh.proximity.signed_distance(mesh, p.points[::16].astype(np.float64))
    assert (d > -0.006).all()


def test_degenerate_clouds_give_reasons_not_errors(caplog):
    rng = np.random.default_rng(0)
    n = np.tile([0.0, 0.0, 1.0], (200, 1))
    line = np.column_stack([np.linspace(0, 0.1, 200), np.full(200, 0.4), np.full(200, 0.05)])
    spot = np.tile([0.0, 0.4, 0.05], (200, 1))
    with caplog.at_level(logging.INFO):
        for pts, why in ((line, "line"), (spot, "coincide"), (line[:2], "at least 3")):
            labels = label_cloud(pts, n[: len(pts)], SMALL, rng, true_mesh=None,
                                 camera_position=np.array([0, 0, 0.8]))
            assert len(labels.fitness) == 0 and why in labels.reason
    assert "no grasps" in caplog.text


def test_cloud_wider_than_the_gripper_scores_low():
    # A 0.6 m wall of points: nothing can be closed around it.
    rng = np.random.default_rng(1)
    y = rng.uniform(0.3, 0.9, 1024)
    z = rng.uniform(0.0, 0.4, 1024)
    wall = np.column_stack([np.zeros(1024), y, z])
    slab = trimesh.creation.box((0.3, 0.6, 0.4))
    slab.apply_translation((-0.15, 0.6, 0.2))
    normals = np.tile([1.0, 0.0, 0.0], (1024, 1))
    labels = label_cloud(wall, normals, SMALL, rng, true_mesh=(slab.vertices, slab.faces))
    assert not labels.kept.any() and labels.reason is not None
    assert (labels.fitness < SMALL.threshold).all()


def test_a_fork_lying_flat_gets_fingertip_grasps_that_hold(catalogue):
    """A fork is 3 mm high: its grasps reach down with the fingertips on the table, drawn
    back along the approach from the point they are annealed on, and the best one lifts it."""
    from grasp_bench.labelling.fitness import on_table
    from grasp_bench.simulation.trial import grasp_trial

    cap = capture(catalogue, "fork_02", load_capture_config(), capture_seed(2023, "fork_02", 0))
    p = cap.processed
    cfg = load_label_config()
    pose = cap.placement.pose
    labels = _label(catalogue, cap, cfg)
    kept = np.flatnonzero(labels.kept)
    assert len(kept) >= 5
    tips = on_table(labels.position[kept], labels.quaternion[kept], labels.width[kept],
                    cfg.fitness, cfg.gripper)
    assert tips.all()
    drawn_back = labels.position[kept] - p.points[labels.index[kept]]
    assert (np.linalg.norm(drawn_back, axis=1) > 0.02).all()
    best = kept[np.argmax(labels.fitness[kept])]
    assert grasp_trial(catalogue, "fork_02", pose, labels.position[best],
                       labels.quaternion[best], float(labels.width[best])).success
