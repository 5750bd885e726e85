"""The committed catalogue: coverage of the classes, sound meshes, reproducible sha256."""

from __future__ import annotations

import collections

import numpy as np
import pytest
import trimesh

from grasp_bench.classes import CLASSES
from grasp_bench.errors import ConfigError
from grasp_bench.objects import meshes
from grasp_bench.objects.catalogue import (
    DEFAULT_CATALOGUE,
    build_catalogue,
    compare_manifests,
    load_recipe,
    object_seed,
    plan,
)
from grasp_bench.simulation.physics import drop_test

NOVEL = {"novel_bottle", "clock", "mouse", "beer_mug", "tea_box", "tissue_box", "novel_hammer"}


def test_catalogue_covers_every_class(catalogue):
    main = catalogue.select(["catalogue"])
    assert len(main) >= 90
    per_class = collections.Counter(e.class_name for e in main)
    assert set(per_class) == set(CLASSES)
    assert min(per_class.values()) >= 8
    templates = collections.defaultdict(set)
    for e in main:
        templates[e.class_name].add(e.template)
    assert all(len(t) >= 3 for t in templates.values()), templates
    assert {e.name for e in catalogue.select(["novel"])} == NOVEL


def test_committed_files_match_the_manifest(catalogue):
    assert catalogue.verify() == []


def test_every_mesh_is_a_stable_watertight_volume(catalogue):
    for e in catalogue:
        mesh = catalogue.mesh(e.name)
        assert mesh.is_watertight, e.name
        assert mesh.is_volume, e.name
        assert mesh.volume == pytest.approx(e.volume, rel=1e-9), e.name
        assert mesh.bounds[0, 2] == 0.0, e.name
        assert np.allclose(mesh.center_mass[:2], 0.0, atol=1e-5), e.name
        # Stable: the centre of mass is over the support patch (at most 1 mm outside it for
        # the balls and lying cylinders, which rest on a narrow flat).
        assert meshes.support_margin(mesh) > -0.001, e.name
        assert e.mass == pytest.approx(e.volume * e.density, abs=1e-6), e.name
        assert 0.0 < e.friction <= 0.6


def test_sizes_are_household(catalogue):
    for e in catalogue:
        assert 0.002 <= min(e.extents) and max(e.extents) <= 0.40, (e.name, e.extents)
        assert 0.005 <= e.mass <= 2.0, (e.name, e.mass)


def test_concave_objects_have_real_decompositions(catalogue):
    # A single hull would fill the mug and the bowl; the decomposition keeps them open.
    for e in catalogue:
        if e.template in {"mug", "bowl", "beer_mug"}:
            assert e.n_collision_pieces > 4, e.name
            assert e.collision_excess < 1.6, (e.name, e.collision_excess)
            solid = catalogue.mesh(e.name)
            assert solid.convex_hull.volume / solid.volume > 2.0, e.name


def _read_pieces(path):
    """The convex pieces of a collision OBJ, as lists of vertex arrays (one per 'o' group)."""
    pieces, current = [], None
    for line in path.read_text().splitlines():
        if line.startswith("o "):
            current = []
            pieces.append(current)
        elif line.startswith("v "):
            current.append([float(x) for x in line.split()[1:]])
    return [np.asarray(p) for p in pieces]


def test_collision_pieces_cover_the_true_shape(catalogue):
    from scipy.spatial import ConvexHull

    for name in ("mug_01", "fork_01", "bowl_01", "wrench_01", "tissue_box"):
        solid = catalogue.mesh(name)
        pts = trimesh.sample.volume_mesh(solid, 2000)
        inside = np.zeros(len(pts), dtype=bool)
        for v in _read_pieces(catalogue.collision_path(name)):
            eq = ConvexHull(v).equations
            inside |= (pts @ eq[:, :3].T + eq[:, 3] <= 1e-6).all(axis=1)
        assert inside.mean() > 0.995, (name, inside.mean())


def test_object_seeds_depend_on_name_only():
    a = object_seed(2023, "mug_01").generate_state(4)
    b = object_seed(2023, "mug_01").generate_state(4)
    c = object_seed(2023, "mug_02").generate_state(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.heavy
def test_rebuilding_everything_reproduces_committed_sha256(tmp_path, catalogue):
    cfg = load_recipe(DEFAULT_CATALOGUE / "recipe.toml")
    built = build_catalogue(cfg, tmp_path / "rebuilt", workers=2)
    assert compare_manifests(built, catalogue) == []
    assert (tmp_path / "rebuilt" / "manifest.json").read_bytes() == (
        DEFAULT_CATALOGUE / "manifest.json").read_bytes()


def test_recipe_errors_are_clear(tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text('master_seed = 1\n[[objects]]\ntemplate = "teapot"\n')
    with pytest.raises(ConfigError, match="unknown template 'teapot'; valid templates are: "):
        load_recipe(bad)
    bad.write_text('master_seed = 1\n[densities]\nbowl = 1.0\n[[objects]]\ntemplate = "mug"\n'
                   'count = 1\n[[objects]]\ntemplate = "mug"\ncount = 1\n')
    with pytest.raises(ConfigError, match="duplicate object names: mug_01"):
        plan(load_recipe(bad))


def test_unknown_object_name_suggests(catalogue):
    with pytest.raises(ConfigError, match="did you mean: mug_01"):
        catalogue.entry("mug_1")


@pytest.mark.heavy
def test_every_object_settles_when_dropped(catalogue):
    # Each object once, from a random orientation 2 cm above the table (about a minute).
    failures = []
    for i, e in enumerate(catalogue):
        r = drop_test(catalogue, e.name, np.random.default_rng(i))
        v = np.asarray(catalogue.mesh(e.name).vertices)
        low = float((v @ r.final_pose[:3, :3].T + r.final_pose[:3, 3])[:, 2].min())
        if not (r.settled and r.rest_time <= 2.0 and r.min_z > -0.002 and abs(low) < 0.001):
            failures.append((e.name, r.settled, r.rest_time, r.min_z, low))
    assert failures == []


def test_a_mesh_is_read_once_handed_out_as_a_copy_and_read_again_when_its_file_changes(
        catalogue, tmp_path):
    import shutil

    from grasp_bench.objects.catalogue import Catalogue

    root = tmp_path / "cat"
    shutil.copytree(catalogue.root, root)
    cat = Catalogue.load(root)
    name = catalogue.entries[0].name
    first = cat.mesh(name)
    first.apply_translation([1.0, 0.0, 0.0])  # a caller's change stays its own
    again = cat.mesh(name)
    assert np.array_equal(again.vertices, catalogue.mesh(name).vertices)
    assert np.array_equal(cat.hull_vertices(name), catalogue.mesh(name).convex_hull.vertices)
    other = catalogue.entries[1].name
    shutil.copy(cat.mesh_path(other), cat.mesh_path(name))  # the file changes under it
    assert np.array_equal(cat.mesh(name).vertices, catalogue.mesh(other).vertices)
