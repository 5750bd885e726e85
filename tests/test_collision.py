"""The batched collision check agrees with the obvious FCL one, boxes inside included."""

from __future__ import annotations

import numpy as np
import trimesh

from grasp_bench.simulation.collision import CollisionScene, collide_reference
from grasp_bench.transforms import quat_to_matrix, random_quaternion


def test_fast_collision_agrees_with_reference():
    can = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
    can.apply_translation((0.0, 0.4, 0.05))
    rng = np.random.default_rng(4)
    g, b = 60, 3
    centres = rng.uniform([-0.08, 0.32, -0.02], [0.08, 0.48, 0.14], (g, b, 3))
    centres[:5] = [0.0, 0.4, 0.05]  # boxes wholly inside the can: no surface contact at all
    rot = quat_to_matrix(random_quaternion(rng, g))
    half = rng.uniform(0.002, 0.03, (g, b, 3))
    half[:5] = 0.005
    scene = CollisionScene(can.vertices, can.faces)
    fast = scene.collide(centres, rot, half)
    ref = collide_reference(can.vertices, can.faces, centres, rot, half)
    assert np.array_equal(fast, ref)
    assert fast[:5].all()  # containment is a collision
    assert 0.2 < fast.mean() < 0.9  # the sample has both answers


def test_table_only_scene():
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    box.apply_translation((0.0, 0.4, 0.025))
    scene = CollisionScene(box.vertices, box.faces)
    centres = np.array([[[0.3, 0.4, 0.004], [0.3, 0.4, 0.02]]])
    half = np.full((1, 2, 3), 0.005)
    hit = scene.collide(centres, np.eye(3)[None], half)
    assert hit.tolist() == [[True, False]]
    no_table = CollisionScene(box.vertices, box.faces, table=False)
    assert not no_table.collide(centres, np.eye(3)[None], half).any()
