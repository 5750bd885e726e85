"""The recipes of the round classes (bowl, vertical_cylinder, horizontal_cylinder, ball,
vertical_object): revolved profiles, spheres and cups, in metres. Each takes its template's
parameters and returns the solid resting on z = 0."""

from __future__ import annotations

import math

import manifold3d
import numpy as np
from manifold3d import Manifold

from grasp_bench.objects.primitives import (
    N_BUMP,
    N_SMALL,
    N_SPHERE,
    TRIM_BALL,
    TRIM_CYLINDER,
    Params,
    bottle_profile,
    box,
    cup,
    ellipsoid,
    ground,
    hermite,
    lay_along_x,
    revolve,
    trim_bottom,
)

# --------------------------------------------------------------------------------------------
# bowl
# --------------------------------------------------------------------------------------------


def bowl(p: Params) -> Manifold:
    """Revolved thin-walled bowl on a foot ring."""
    r, h, t = p["diameter"] / 2, p["height"], p["wall"]
    foot_h, foot_t = 0.006, 0.004
    rb = 0.38 * r  # radius of the flat bottom, also the foot ring's outer radius
    pts = [(0.0, foot_h), (rb - foot_t, foot_h), (rb - foot_t, 0.0), (rb, 0.0)]
    theta = np.linspace(0.0, math.pi / 2, 14)
    # Outer and inner walls are quarter ellipses about the same centre, t apart at rim and base.
    pts += [(rb + (r - rb) * math.sin(a), h - (h - foot_h) * math.cos(a)) for a in theta]
    pts += [(rb + (r - t - rb) * math.sin(a), h - (h - foot_h - t) * math.cos(a))
            for a in theta[::-1]]
    pts.append((0.0, foot_h + t))
    return revolve(pts)


def plate(p: Params) -> Manifold:
    """Dinner plate with a flat well, a raised rim and a foot ring."""
    r, h, t = p["diameter"] / 2, p["height"], p["thickness"]
    foot_h, foot_t = 0.003, 0.004
    rf, rw = 0.45 * r, 0.62 * r  # foot ring and flat well radii; the rim slopes up beyond rw
    pts = [(0.0, foot_h), (rf - foot_t, foot_h), (rf - foot_t, 0.0), (rf, 0.0), (rf, foot_h),
           (rw, foot_h), (r, h - t), (r, h), (rw - 0.2 * t, foot_h + t), (0.0, foot_h + t)]
    return revolve(pts)


def mug(p: Params) -> Manifold:
    """Open cylindrical mug with a loop handle."""
    return cup(p["diameter"], p["height"], p["wall"], p["wall"] + 0.003, 0.0055)


# --------------------------------------------------------------------------------------------
# vertical_cylinder
# --------------------------------------------------------------------------------------------


def _can_body(diameter: float, height: float) -> Manifold:
    """Closed beverage can: narrower chime at the bottom and a necked-in lid rim at the top."""
    r = diameter / 2
    pts = [(0.0, 0.0), (r - 0.004, 0.0), (r, 0.008), (r, height - 0.012),
           (r - 0.005, height - 0.004), (r - 0.005, height), (0.0, height)]
    return revolve(pts)


def can(p: Params) -> Manifold:
    """Closed beverage can with narrower chime and lid rim."""
    return _can_body(p["diameter"], p["height"])


def tall_can(p: Params) -> Manifold:
    """Tall crisps tube with an overhanging lid."""
    r, h = p["diameter"] / 2, p["height"]
    # Crisps-tube: straight wall, rolled bottom edge, a lid that overhangs by 1 mm.
    pts = [(0.0, 0.0), (r - 0.002, 0.0), (r, 0.002), (r, h - 0.012), (r + 0.001, h - 0.011),
           (r + 0.001, h - 0.001), (r, h), (0.0, h)]
    return revolve(pts)


def bottle(p: Params) -> Manifold:
    """Closed drinks bottle with shoulder, neck and cap."""
    d, h = p["diameter"], p["height"]
    return revolve(bottle_profile(d, h, 0.013, 0.55 * h, 0.78 * h, 0.015, 0.022))


def novel_bottle(p: Params) -> Manifold:
    """Wine bottle with a long neck and a capsule."""
    d, h = p["diameter"], p["height"]
    # Wine bottle: tall body, short shoulder, long neck under a foil capsule.
    return revolve(bottle_profile(d, h, 0.0145, 0.58 * h, 0.68 * h, 0.016, 0.05))


# --------------------------------------------------------------------------------------------
# horizontal_cylinder
# --------------------------------------------------------------------------------------------


def lying_can(p: Params) -> Manifold:
    """Beverage can lying on its side, axis along x."""
    return lay_along_x(_can_body(p["diameter"], p["length"]), TRIM_CYLINDER)


def tube(p: Params) -> Manifold:
    """Marker or rolling tube with chamfered ends, lying along x."""
    r, length = p["diameter"] / 2, p["length"]
    c = min(0.0015, 0.1 * r)  # chamfer of the end caps
    pts = [(0.0, 0.0), (r - c, 0.0), (r, c), (r, length - c), (r - c, length), (0.0, length)]
    return lay_along_x(revolve(pts), TRIM_CYLINDER)


def rolling_pin(p: Params) -> Manifold:
    """Rolling pin with two thin handles on its axis, lying along x."""
    r, length, hl = p["diameter"] / 2, p["length"], p["handle_length"]
    rh = 0.22 * p["diameter"]  # handle radius: thinner than the roller, so it never touches
    z1, z2, z3 = hl, hl + length, 2 * hl + length
    pts = [(0.0, 0.0), (0.8 * rh, 0.0), (rh, 0.004), (rh, z1), (r - 0.003, z1), (r, z1 + 0.003),
           (r, z2 - 0.003), (r - 0.003, z2), (rh, z2), (rh, z3 - 0.004), (0.8 * rh, z3),
           (0.0, z3)]
    return lay_along_x(revolve(pts), TRIM_CYLINDER)


# --------------------------------------------------------------------------------------------
# ball
# --------------------------------------------------------------------------------------------


def ball(p: Params) -> Manifold:
    """Sphere with a small flat contact patch."""
    return trim_bottom(Manifold.sphere(p["diameter"] / 2, N_SPHERE), TRIM_BALL)


def fruit(p: Params) -> Manifold:
    """Oblate fruit with a stem."""
    r = p["diameter"] / 2
    rz = r * p["height_ratio"]
    stem = Manifold.cylinder(0.008, 0.0015, 0.0012, 12).translate((0.0, 0.0, rz - 0.003))
    return trim_bottom(ellipsoid(r, r, rz) + stem, TRIM_BALL)


def _icosahedron_directions() -> list[tuple[float, float, float]]:
    """The 12 vertex directions of an icosahedron with one vertex pointing straight down."""
    dirs = [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0)]
    zr, rr = 1 / math.sqrt(5), 2 / math.sqrt(5)
    for k in range(5):
        a, b = 2 * math.pi * k / 5, 2 * math.pi * (k + 0.5) / 5
        dirs.append((rr * math.cos(a), rr * math.sin(a), zr))
        dirs.append((rr * math.cos(b), rr * math.sin(b), -zr))
    return dirs


def bumpy_ball(p: Params) -> Manifold:
    """Ball with 12 bumps at the icosahedron vertices."""
    r = p["diameter"] / 2
    rb = p["bump_ratio"] * r
    bump = Manifold.sphere(rb, N_BUMP)
    parts = [Manifold.sphere(r, N_SPHERE)]
    parts += [bump.translate((r * x, r * y, r * z)) for x, y, z in _icosahedron_directions()]
    # A vertex bump points straight down, so the ball rests centred on that bump's flat.
    return trim_bottom(Manifold.batch_boolean(parts, manifold3d.OpType.Add), TRIM_BALL)


# --------------------------------------------------------------------------------------------
# vertical_object
# --------------------------------------------------------------------------------------------


def vase(p: Params) -> Manifold:
    """Open bulging vase with a thick wall."""
    h, r, t = p["height"], p["diameter"] / 2, p["wall"]
    zk = [0.0, 0.15 * h, 0.38 * h, 0.6 * h, 0.8 * h, 0.9 * h, h]
    rk = [0.55 * r, 0.85 * r, r, 0.85 * r, 0.5 * r, 0.45 * r, 0.55 * r]
    bottom = 1.5 * t
    z_out = np.linspace(0.0, h, 18)
    z_in = np.linspace(bottom, h, 18)[::-1]
    # Wall thickness is measured horizontally, which is close to the normal one here
    # because the profile never gets steeper than about 45 degrees.
    pts = [(0.0, 0.0), *zip(hermite(zk, rk, z_out), z_out, strict=True)]
    pts += [*zip(hermite(zk, rk, z_in) - t, z_in, strict=True), (0.0, bottom)]
    return revolve(pts)


def spray_bottle(p: Params) -> Manifold:
    """Spray bottle: rounded body, neck and a trigger head."""
    h, w, d = p["height"], p["width"], p["depth"]
    hb, rr, rn = 0.55 * h, 0.012, 0.0125
    corners = [Manifold.cylinder(hb, rr, rr, N_SMALL).translate((i * (w / 2 - rr),
                                                                 j * (d / 2 - rr), 0.0))
               for i in (-1, 1) for j in (-1, 1)]
    shoulder = Manifold.cylinder(0.015, 0.016, 0.016, N_SMALL).translate((0.0, 0.0, hb))
    body = Manifold.batch_hull([*corners, shoulder])
    zh = h - 0.045  # bottom of the trigger head
    neck = Manifold.cylinder(zh - hb, rn, rn, N_SMALL).translate((0.0, 0.0, hb + 0.005))
    head = Manifold.batch_hull([box(0.032, 0.028, 0.045, x=-0.006, z=zh),
                                box(0.035, 0.02, 0.023, x=0.0275, z=zh + 0.012)])
    # The trigger hangs free in front of the neck; it must stay clear of the shoulder, or
    # it would close a loop (genus 1) on short bottles.
    z_trigger = max(zh - 0.032, hb + 0.025)
    trigger = box(0.01, 0.016, zh + 0.005 - z_trigger, x=0.022, z=z_trigger)
    return ground(body + neck + head + trigger)


def pepper_mill(p: Params) -> Manifold:
    """Pepper mill with a waist and a top knob."""
    h, r = p["height"], p["diameter"] / 2
    rk = 0.25 * r  # knob radius
    zb = h - 2 * rk - 0.012  # top of the grinder body
    zk = [0.0, 0.03 * zb, 0.3 * zb, 0.6 * zb, 0.85 * zb, zb]
    rkn = [0.92 * r, r, 0.92 * r, 0.68 * r, 0.8 * r, 0.85 * r]
    z = np.linspace(0.0, zb, 22)
    pts = [(0.0, 0.0), *zip(hermite(zk, rkn, z), z, strict=True)]
    pts += [(0.5 * r, zb + 0.006), (0.6 * rk, zb + 0.010)]
    zc = h - rk
    pts += [(rk * math.cos(a), zc + rk * math.sin(a))
            for a in np.radians(np.linspace(-50.0, 80.0, 8))]
    pts.append((0.0, h))
    return revolve(pts)


def candlestick(p: Params) -> Manifold:
    """Candlestick: base disc, thin column, cup with a socket."""
    h, rb = p["height"], p["base_diameter"] / 2
    rc, rcup, rs = 0.008, 0.022, 0.0115  # column, cup and candle-socket radii
    zm = 0.5 * h
    pts = [(0.0, 0.0), (rb, 0.0), (rb, 0.006), (0.75 * rb, 0.012), (1.8 * rc, 0.03),
           (rc, 0.05), (rc, zm - 0.006), (1.8 * rc, zm), (rc, zm + 0.006), (rc, h - 0.035),
           (0.8 * rcup, h - 0.02), (rcup, h - 0.004), (rcup, h), (rs, h), (rs, h - 0.018),
           (0.0, h - 0.018)]
    return revolve(pts)


def beer_mug(p: Params) -> Manifold:
    """Thick-walled glass beer mug with a loop handle."""
    return cup(p["diameter"], p["height"], p["wall"], p["bottom"], 0.009)
