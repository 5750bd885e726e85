"""The three-box Robotiq 2F-140 and its wrist and pre-grasp poses."""

from __future__ import annotations

import numpy as np
import trimesh

from grasp_bench.simulation.gripper import (
    LEFT,
    PALM,
    RIGHT,
    GripperConfig,
    gripper_boxes,
    gripper_mesh,
    world_boxes,
    wrist_pose,
)
from grasp_bench.transforms import quat_to_matrix, random_quaternion

G = GripperConfig()


def test_boxes_in_the_grasp_frame():
    c, h = gripper_boxes(0.08, G)
    # Inner finger faces at -w/2 and +w/2; pads centred on x = 0 in their tips.
    assert np.isclose(c[LEFT, 1] + h[LEFT, 1], -0.04)
    assert np.isclose(c[RIGHT, 1] - h[RIGHT, 1], 0.04)
    assert np.isclose(c[LEFT, 0] + h[LEFT, 0], G.pad_length / 2)
    # The palm's back face is the wrist flange, the thesis' 0.15 m behind the grasp centre.
    assert np.isclose(c[PALM, 0] - h[PALM, 0], -0.15)
    assert np.isclose(G.wrist_offset, 0.15)
    # Fingers reach back to the palm's front face.
    assert np.isclose(c[LEFT, 0] - h[LEFT, 0], c[PALM, 0] + h[PALM, 0])


def test_world_boxes_and_wrist_follow_the_rotation():
    rng = np.random.default_rng(0)
    q = random_quaternion(rng)
    p = np.array([0.1, 0.4, 0.05])
    centres, rot, _ = world_boxes(p, q, 0.05, G)
    r = quat_to_matrix(q)
    local, _ = gripper_boxes(0.05, G)
    assert np.allclose(centres, p + local @ r.T)
    assert np.allclose(rot, r)
    w = wrist_pose(p, q, G)
    assert np.allclose(w[:3, 3], p - 0.15 * r[:, 0])
    pre = wrist_pose(p, q, G, back=G.pregrasp_offset)
    assert np.isclose(np.linalg.norm(pre[:3, 3] - w[:3, 3]), 0.20)


def test_gripper_mesh_is_three_closed_boxes():
    v, f = gripper_mesh(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.06, G)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert len(mesh.split(only_watertight=True)) == 3
    finger_len = G.pad_length + G.finger_back
    expected = 2 * finger_len * G.pad_thickness * G.pad_width + (
        G.palm_depth * G.palm_width * G.palm_height)
    assert np.isclose(mesh.volume, expected)
