"""The procedural shape templates of the object catalogue: each template's class, parameter
ranges and recipe (in :mod:`~grasp_bench.objects.round_shapes` and
:mod:`~grasp_bench.objects.flat_shapes`), and :func:`build`, in metres."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import manifold3d

from grasp_bench.errors import ConfigError
from grasp_bench.objects import flat_shapes, round_shapes


@dataclass(frozen=True)
class Template:
    """One procedural object recipe of the catalogue.

    Attributes
    ----------
    name : str
        Template name, e.g. ``"mug"``.
    class_name : str
        One of the eight shape classes of :mod:`grasp_bench.classes`.
    novel : bool
        True only for the seven novel (held-out) objects, whose parameters are fixed.
    ranges : Mapping[str, tuple[float, float]]
        Parameter name -> ``(low, high)`` in metres or radians; ``low == high`` is fixed.
    build : Callable[[Mapping[str, float]], manifold3d.Manifold]
        Builds the solid in its resting pose (lowest point at z = 0, z up).
    description : str
        One short line.
    """

    name: str
    class_name: str
    novel: bool
    ranges: Mapping[str, tuple[float, float]]
    build: Callable[[Mapping[str, float]], manifold3d.Manifold]
    description: str


# --------------------------------------------------------------------------------------------
# Catalogue
# --------------------------------------------------------------------------------------------


def _fixed(**values: float) -> dict[str, tuple[float, float]]:
    """Ranges of a novel object: every parameter pinned (low == high)."""
    return {k: (v, v) for k, v in values.items()}


_T = Template

TEMPLATES: dict[str, Template] = {
    t.name: t
    for t in (
        # bowl
        _T("bowl", "bowl", False,
           {"diameter": (0.12, 0.20), "height": (0.05, 0.08), "wall": (0.003, 0.005)},
           round_shapes.bowl, "revolved thin-walled bowl on a foot ring"),
        _T("plate", "bowl", False,
           {"diameter": (0.18, 0.27), "height": (0.015, 0.03), "thickness": (0.003, 0.005)},
           round_shapes.plate, "dinner plate with a flat well, a raised rim and a foot ring"),
        _T("mug", "bowl", False,
           {"diameter": (0.07, 0.09), "height": (0.08, 0.11), "wall": (0.003, 0.005)},
           round_shapes.mug, "open cylindrical mug with a loop handle"),
        # vertical_cylinder
        _T("can", "vertical_cylinder", False,
           {"diameter": (0.057, 0.075), "height": (0.10, 0.14)},
           round_shapes.can, "closed beverage can with narrower chime and lid rim"),
        _T("tall_can", "vertical_cylinder", False,
           {"diameter": (0.055, 0.07), "height": (0.15, 0.25)},
           round_shapes.tall_can, "tall crisps tube with an overhanging lid"),
        _T("bottle", "vertical_cylinder", False,
           {"diameter": (0.06, 0.08), "height": (0.18, 0.26)},
           round_shapes.bottle, "closed drinks bottle with shoulder, neck and cap"),
        # horizontal_cylinder
        _T("lying_can", "horizontal_cylinder", False,
           {"diameter": (0.057, 0.08), "length": (0.10, 0.14)},
           round_shapes.lying_can, "beverage can lying on its side, axis along x"),
        _T("tube", "horizontal_cylinder", False,
           {"diameter": (0.025, 0.05), "length": (0.15, 0.25)},
           round_shapes.tube, "marker or rolling tube with chamfered ends, lying along x"),
        _T("rolling_pin", "horizontal_cylinder", False,
           {"diameter": (0.045, 0.06), "length": (0.18, 0.24), "handle_length": (0.05, 0.07)},
           round_shapes.rolling_pin,
           "rolling pin with two thin handles on its axis, lying along x"),
        # box
        _T("cuboid", "box", False,
           {"length": (0.05, 0.21), "width": (0.05, 0.16), "height": (0.04, 0.10)},
           flat_shapes.cuboid, "rectangular carton"),
        _T("flat_box", "box", False,
           {"length": (0.12, 0.21), "width": (0.08, 0.16), "height": (0.02, 0.04)},
           flat_shapes.flat_box, "book or board-game box with an overlapping lid"),
        _T("rounded_box", "box", False,
           {"length": (0.06, 0.16), "width": (0.06, 0.16), "height": (0.06, 0.16),
            "corner_radius": (0.005, 0.015)},
           flat_shapes.rounded_box, "box with rounded edges and corners (hull of corner spheres)"),
        # ball
        _T("ball", "ball", False, {"diameter": (0.043, 0.128)},
           round_shapes.ball, "sphere with a small flat contact patch"),
        _T("fruit", "ball", False,
           {"diameter": (0.06, 0.10), "height_ratio": (0.85, 0.95)},
           round_shapes.fruit, "oblate fruit with a stem"),
        _T("bumpy_ball", "ball", False,
           {"diameter": (0.06, 0.10), "bump_ratio": (0.12, 0.2)},
           round_shapes.bumpy_ball, "ball with 12 bumps at the icosahedron vertices"),
        # cutlery
        _T("fork", "cutlery", False,
           {"length": (0.17, 0.21), "handle_width": (0.012, 0.018),
            "head_width": (0.022, 0.028), "thickness": (0.002, 0.004)},
           flat_shapes.fork, "flat fork with four tines"),
        _T("knife", "cutlery", False,
           {"length": (0.20, 0.24), "handle_width": (0.014, 0.02),
            "blade_width": (0.018, 0.025), "thickness": (0.002, 0.003),
            "handle_thickness": (0.008, 0.012)},
           flat_shapes.knife, "table knife: thin pointed blade, thick handle"),
        _T("spoon", "cutlery", False,
           {"length": (0.15, 0.20), "handle_width": (0.010, 0.016),
            "bowl_width": (0.03, 0.045), "thickness": (0.002, 0.004)},
           flat_shapes.spoon, "flat spoon with an elliptical bowl"),
        _T("spatula", "cutlery", False,
           {"length": (0.25, 0.32), "blade_width": (0.06, 0.09), "thickness": (0.002, 0.004),
            "handle_thickness": (0.010, 0.014)},
           flat_shapes.spatula, "slotted kitchen spatula with a thick handle"),
        # vertical_object
        _T("vase", "vertical_object", False,
           {"height": (0.15, 0.25), "diameter": (0.08, 0.14), "wall": (0.004, 0.007)},
           round_shapes.vase, "open bulging vase with a thick wall"),
        _T("spray_bottle", "vertical_object", False,
           {"height": (0.20, 0.28), "width": (0.08, 0.10), "depth": (0.045, 0.06)},
           round_shapes.spray_bottle, "spray bottle: rounded body, neck and a trigger head"),
        _T("pepper_mill", "vertical_object", False,
           {"height": (0.14, 0.22), "diameter": (0.05, 0.07)},
           round_shapes.pepper_mill, "pepper mill with a waist and a top knob"),
        _T("candlestick", "vertical_object", False,
           {"height": (0.15, 0.25), "base_diameter": (0.08, 0.12)},
           round_shapes.candlestick, "candlestick: base disc, thin column, cup with a socket"),
        # hardware
        _T("hammer", "hardware", False,
           {"length": (0.25, 0.33), "head_length": (0.09, 0.13),
            "handle_width": (0.022, 0.03), "handle_height": (0.016, 0.022)},
           flat_shapes.hammer, "club hammer lying flat: tapered handle and a chamfered head block"),
        _T("screwdriver", "hardware", False,
           {"handle_length": (0.08, 0.11), "handle_diameter": (0.025, 0.035),
            "shaft_length": (0.08, 0.15), "shaft_diameter": (0.005, 0.007)},
           flat_shapes.screwdriver, "screwdriver lying along x on a flat of its handle"),
        _T("wrench", "hardware", False,
           {"length": (0.15, 0.25), "thickness": (0.005, 0.008)},
           flat_shapes.wrench, "combination wrench: open jaw and a ring end"),
        _T("padlock", "hardware", False,
           {"width": (0.04, 0.06), "height": (0.03, 0.05), "thickness": (0.015, 0.025)},
           flat_shapes.padlock, "padlock lying flat with its U shackle"),
        # novel objects (fixed parameters)
        _T("novel_bottle", "vertical_cylinder", True,
           _fixed(diameter=0.075, height=0.30),
           round_shapes.novel_bottle,
           "wine bottle with a long neck and a capsule"),
        _T("clock", "hardware", True, _fixed(diameter=0.11, depth=0.04),
           flat_shapes.clock, "alarm clock standing on two feet, with two bells"),
        _T("mouse", "box", True, _fixed(length=0.11, width=0.06, height=0.035),
           flat_shapes.mouse, "computer mouse: hull of two ellipsoids with a flat bottom"),
        _T("beer_mug", "vertical_object", True,
           _fixed(diameter=0.085, height=0.15, wall=0.006, bottom=0.015),
           round_shapes.beer_mug, "thick-walled glass beer mug with a loop handle"),
        _T("tea_box", "box", True, _fixed(length=0.15, width=0.07, height=0.07),
           flat_shapes.tea_box, "tea carton"),
        _T("tissue_box", "box", True,
           _fixed(length=0.24, width=0.12, height=0.09, wall=0.003),
           flat_shapes.tissue_box, "hollow tissue box with an oval slot on top"),
        _T("novel_hammer", "hardware", True,
           _fixed(length=0.33, head_length=0.13, head_thickness=0.026),
           flat_shapes.novel_hammer, "claw hammer lying on its side"),
    )
}


def build(name: str, params: Mapping[str, float]) -> manifold3d.Manifold:
    """Build template ``name`` with ``params``.

    Parameters
    ----------
    name : str
        A key of :data:`TEMPLATES`.
    params : Mapping[str, float]
        A value for every parameter in the template's ``ranges`` (metres / radians).

    Returns
    -------
    manifold3d.Manifold
        The solid in its resting pose, lowest point at z = 0.

    Raises
    ------
    ConfigError
        If ``name`` is unknown or a parameter is missing.
    """
    try:
        template = TEMPLATES[name]
    except KeyError:
        raise ConfigError(
            f"unknown shape template {name!r}; valid templates are: {', '.join(TEMPLATES)}"
        ) from None
    missing = [k for k in template.ranges if k not in params]
    if missing:
        raise ConfigError(
            f"shape template {name!r} needs parameter(s) {', '.join(missing)}; "
            f"it takes: {', '.join(template.ranges)}"
        )
    return template.build(params)
