"""The building blocks the procedural templates are made of (polygons, revolves, grounding,
handles, profiles), in metres; public, since every shape module builds from them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from manifold3d import CrossSection, Manifold

__all__ = [
    "N_BIG", "N_BUMP", "N_SMALL", "N_SPHERE", "TRIM_BALL", "TRIM_CYLINDER", "Params",
    "bottle_profile", "box", "cup", "ellipsoid", "floor", "ground", "hermite", "lay_along_x",
    "loop_handle", "polygon", "rect", "revolve", "stadium", "trim_bottom",
]

# Fixed tessellation: the mesh bytes must depend on the parameters only, never on the
# library-wide defaults (which scale with the radius and may change between releases).
N_BIG = 48  # large revolves and cylinders
N_SMALL = 24  # handles, feet, small discs
N_SPHERE = 40  # balls and fruit
N_BUMP = 16  # small spheres (bumps, corner roundings)

# Depth (m) of the flat trimmed off round objects: a real ball or can flattens or sits on a
# seam, and the flat gives the physics engine a contact patch instead of a single vertex.
TRIM_BALL = 0.001
TRIM_CYLINDER = 0.0008

#: A template's parameters: name -> value, in metres or radians.
Params = Mapping[str, float]


def polygon(points: Sequence[tuple[float, float]] | np.ndarray) -> CrossSection:
    """Return a cross-section of one simple polygon, whatever its winding."""
    pts = np.asarray(points, dtype=np.float64)
    x, y = pts[:, 0], pts[:, 1]
    # The Positive fill rule drops clockwise contours silently, so normalise the winding.
    if float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) < 0.0:
        pts = pts[::-1].copy()
    return CrossSection([pts])


def revolve(profile: Sequence[tuple[float, float]] | np.ndarray, n: int = N_BIG) -> Manifold:
    """Revolve a (radius, height) profile polygon about the z axis with ``n`` segments."""
    return Manifold.revolve(polygon(profile), circular_segments=n)


def ground(m: Manifold) -> Manifold:
    """Translate ``m`` so that its lowest vertex lies exactly at z = 0."""
    return m.translate((0.0, 0.0, -m.bounding_box()[2]))


def floor(m: Manifold) -> Manifold:
    """Cut away whatever lies below z = 0 (tangent round parts) and ground the result."""
    return ground(m.trim_by_plane((0.0, 0.0, 1.0), 0.0))


def trim_bottom(m: Manifold, depth: float) -> Manifold:
    """Slice a flat of ``depth`` off the bottom of ``m`` and ground it on that flat."""
    zmin = m.bounding_box()[2]
    return ground(m.trim_by_plane((0.0, 0.0, 1.0), zmin + depth))


def box(
    sx: float, sy: float, sz: float, x: float = 0.0, y: float = 0.0, z: float = 0.0
) -> Manifold:
    """Return an axis-aligned box centred at (x, y) in the plane, spanning z .. z + sz."""
    return Manifold.cube((sx, sy, sz), center=False).translate((x - sx / 2, y - sy / 2, z))


def lay_along_x(upright: Manifold, trim: float) -> Manifold:
    """Lay a solid of revolution on its side (axis along x, centred) and flatten its bottom."""
    zmin, zmax = upright.bounding_box()[2], upright.bounding_box()[5]
    lying = upright.rotate((0.0, 90.0, 0.0)).translate((-(zmin + zmax) / 2, 0.0, 0.0))
    return trim_bottom(lying, trim)


def hermite(zk: Sequence[float], rk: Sequence[float], z: np.ndarray) -> np.ndarray:
    """Evaluate a smooth radius profile r(z) through the knots with Catmull-Rom tangents.

    A profile given as a function of height cannot fold back on itself, so the revolved
    polygon is always simple.
    """
    zk_a, rk_a = np.asarray(zk, dtype=np.float64), np.asarray(rk, dtype=np.float64)
    slopes = np.gradient(rk_a, zk_a)
    i = np.clip(np.searchsorted(zk_a, z, side="right") - 1, 0, len(zk_a) - 2)
    h = zk_a[i + 1] - zk_a[i]
    t = (z - zk_a[i]) / h
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * rk_a[i] + h10 * h * slopes[i] + h01 * rk_a[i + 1] + h11 * h * slopes[i + 1]


def loop_handle(x: float, z: float, radius: float, tube: float) -> Manifold:
    """Return a torus loop in the x-z plane (hole along y), centred at (x, 0, z)."""
    ring = CrossSection.circle(tube, N_BUMP).translate((radius, 0.0))
    torus = Manifold.revolve(ring, circular_segments=N_SMALL)
    return torus.rotate((90.0, 0.0, 0.0)).translate((x, 0.0, z))


def cup(diameter: float, height: float, wall: float, bottom: float, tube: float) -> Manifold:
    """Open cylindrical cup with a torus handle loop on the +x side (mug, beer mug).

    The handle is unioned with the solid outer cylinder before the cavity is cut, so the
    part of the torus that would poke into the cavity is removed and the loop keeps a hole
    between itself and the outer wall (genus 1).
    """
    r = diameter / 2
    loop_r = 0.28 * height
    outer = Manifold.cylinder(height, r, r, N_BIG)
    handle = loop_handle(r + 0.35 * loop_r, 0.52 * height, loop_r, tube)
    cavity = Manifold.cylinder(height, r - wall, r - wall, N_BIG).translate((0, 0, bottom))
    return ground((outer + handle) - cavity)


def bottle_profile(
    diameter: float,
    height: float,
    neck_r: float,
    shoulder_z: float,
    neck_z: float,
    cap_r: float,
    cap_h: float,
) -> list[tuple[float, float]]:
    """Closed bottle profile: body, cosine shoulder from ``shoulder_z`` to ``neck_z``, neck, cap."""
    r = diameter / 2
    pts = [(0.0, 0.0), (r - 0.003, 0.0), (r, 0.004)]
    for s in np.linspace(0.0, 1.0, 12):
        pts.append((neck_r + (r - neck_r) * (1 + math.cos(math.pi * s)) / 2,
                    shoulder_z + (neck_z - shoulder_z) * s))
    pts += [(neck_r, height - cap_h), (cap_r, height - cap_h), (cap_r, height - 0.001),
            (cap_r - 0.001, height), (0.0, height)]
    return pts


def ellipsoid(rx: float, ry: float, rz: float, n: int = N_SPHERE) -> Manifold:
    """Return an ellipsoid centred at the origin with semi-axes (rx, ry, rz)."""
    return Manifold.sphere(1.0, n).scale((rx, ry, rz))


def stadium(x0: float, x1: float, r0: float, r1: float) -> CrossSection:
    """Return the 2-D hull of two circles on the x axis (a tapered rounded bar)."""
    return CrossSection.batch_hull(
        [CrossSection.circle(r0, N_SMALL).translate((x0, 0.0)),
         CrossSection.circle(r1, N_SMALL).translate((x1, 0.0))]
    )


def rect(x0: float, x1: float, y0: float, y1: float) -> CrossSection:
    """Return the axis-aligned rectangle [x0, x1] x [y0, y1]."""
    return CrossSection.square((x1 - x0, y1 - y0)).translate((x0, y0))
