"""pybullet world: spawn poses round-trip, true mass properties, objects settle on the table."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasp_bench import meshes
from grasp_bench.catalogue import import_meshes
from grasp_bench.physics import Simulator, drop_test, mesh_inertia
from grasp_bench.transforms import quat_to_matrix, random_quaternion


@pytest.fixture(scope="module")
def small_catalogue(tmp_path_factory):
    """A box and a mug, imported into a catalogue of their own."""
    import manifold3d as m3

    folder = tmp_path_factory.mktemp("objs")
    trimesh.creation.box((0.1, 0.06, 0.04)).export(folder / "box.stl")
    profile = np.array([(0, 0), (0.04, 0), (0.042, 0.1), (0.037, 0.1), (0.035, 0.006),
                        (0, 0.006)])
    cup = m3.Manifold.revolve(m3.CrossSection([profile]), circular_segments=32)
    meshes.manifold_to_trimesh(cup).export(folder / "cup.ply")
    (folder / "manifest.toml").write_text(
        '[[objects]]\nfile = "box.stl"\nclass = "box"\n'
        '[[objects]]\nfile = "cup.ply"\nclass = "bowl"\n'
    )
    report = import_meshes(folder, tmp_path_factory.mktemp("cat"))
    assert not report.failures
    return report.catalogue


def test_spawn_pose_round_trips(small_catalogue):
    rng = np.random.default_rng(3)
    entry = small_catalogue.entry("cup")
    q = random_quaternion(rng)
    pos = np.array([0.1, -0.2, 0.5])
    with Simulator() as sim:
        body = sim.add_object(entry, small_catalogue.collision_path("cup"), pos, q)
        pose = sim.object_pose(body)
    assert np.allclose(pose[:3, 3], pos, atol=1e-9)
    assert np.allclose(pose[:3, :3], quat_to_matrix(q), atol=1e-9)


def test_mass_and_inertia_follow_the_mesh(small_catalogue):
    entry = small_catalogue.entry("box")
    mesh = small_catalogue.mesh("box")
    moments, axes = mesh_inertia(mesh, entry.mass)
    m = entry.mass
    expect = sorted(m / 12 * np.array([0.06**2 + 0.04**2, 0.1**2 + 0.04**2, 0.1**2 + 0.06**2]))
    assert np.allclose(sorted(moments), expect, rtol=1e-3)
    assert np.allclose(axes @ axes.T, np.eye(3), atol=1e-9)


@pytest.mark.parametrize("name", ["box", "cup"])
def test_dropped_object_settles_on_the_table(small_catalogue, name):
    result = drop_test(small_catalogue, name, np.random.default_rng(7))
    assert result.settled
    assert result.rest_time < 2.0
    assert result.min_z > -0.001
    # The resting object lies on the table, not floating above it.
    v = np.asarray(small_catalogue.mesh(name).vertices)
    low = float((v @ result.final_pose[:3, :3].T + result.final_pose[:3, 3])[:, 2].min())
    assert abs(low) < 0.002


def test_drop_is_deterministic(small_catalogue):
    a = drop_test(small_catalogue, "box", np.random.default_rng(11))
    b = drop_test(small_catalogue, "box", np.random.default_rng(11))
    assert np.array_equal(a.final_pose, b.final_pose)
