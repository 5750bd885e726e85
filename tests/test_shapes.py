"""Procedural templates: each builds a sound, resting, deterministic solid at its range ends."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_bench.classes import CLASSES
from grasp_bench.errors import ConfigError
from grasp_bench.objects import meshes, shapes


def _corners(template):
    lo = {k: v[0] for k, v in template.ranges.items()}
    hi = {k: v[1] for k, v in template.ranges.items()}
    mid = {k: 0.5 * (v[0] + v[1]) for k, v in template.ranges.items()}
    return [lo, mid, hi]


@pytest.mark.parametrize("name", list(shapes.TEMPLATES))
def test_template_is_a_resting_watertight_solid(name):
    t = shapes.TEMPLATES[name]
    assert t.class_name in CLASSES
    for params in _corners(t):
        solid = shapes.build(name, params)
        mesh = meshes.manifold_to_trimesh(solid)
        assert mesh.is_watertight and mesh.is_volume, (name, params)
        assert abs(mesh.bounds[0, 2]) < 1e-9, (name, params)
        assert len(mesh.faces) < 6000
        assert meshes.support_margin(mesh) > -0.001, (name, params)


def test_build_is_deterministic():
    t = shapes.TEMPLATES["mug"]
    params = _corners(t)[1]
    a = meshes.mesh_bytes(meshes.manifold_to_trimesh(shapes.build("mug", params)))
    b = meshes.mesh_bytes(meshes.manifold_to_trimesh(shapes.build("mug", params)))
    assert a == b


def test_mug_and_padlock_have_holes():
    for name in ("mug", "padlock"):
        solid = shapes.build(name, _corners(shapes.TEMPLATES[name])[1])
        assert solid.genus() >= 1, name


def test_parameters_change_the_shape():
    t = shapes.TEMPLATES["can"]
    lo, _, hi = _corners(t)
    v_lo = shapes.build("can", lo).volume()
    v_hi = shapes.build("can", hi).volume()
    assert v_hi > 2 * v_lo
    assert np.isclose(v_lo, shapes.build("can", lo).volume())


def test_unknown_template_lists_valid_ones():
    with pytest.raises(ConfigError, match=r"valid templates are: .*mug"):
        shapes.build("teapot", {})
