"""Procedural shape templates of the object catalogue: parametric manifold3d recipes, in metres."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import manifold3d
import numpy as np
from manifold3d import CrossSection, Manifold

from grasp_bench.errors import ConfigError
from grasp_bench.objects.primitives import (
    _N_BIG,
    _N_BUMP,
    _N_SMALL,
    _N_SPHERE,
    _TRIM_BALL,
    _TRIM_CYLINDER,
    _bottle_profile,
    _box,
    _cup,
    _ellipsoid,
    _floor,
    _ground,
    _hermite,
    _lay_along_x,
    _polygon,
    _rect,
    _revolve,
    _stadium,
    _trim_bottom,
)

Params = Mapping[str, float]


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
# bowl
# --------------------------------------------------------------------------------------------


def _bowl(p: Params) -> Manifold:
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
    return _revolve(pts)


def _plate(p: Params) -> Manifold:
    r, h, t = p["diameter"] / 2, p["height"], p["thickness"]
    foot_h, foot_t = 0.003, 0.004
    rf, rw = 0.45 * r, 0.62 * r  # foot ring and flat well radii; the rim slopes up beyond rw
    pts = [(0.0, foot_h), (rf - foot_t, foot_h), (rf - foot_t, 0.0), (rf, 0.0), (rf, foot_h),
           (rw, foot_h), (r, h - t), (r, h), (rw - 0.2 * t, foot_h + t), (0.0, foot_h + t)]
    return _revolve(pts)


def _mug(p: Params) -> Manifold:
    return _cup(p["diameter"], p["height"], p["wall"], p["wall"] + 0.003, 0.0055)


# --------------------------------------------------------------------------------------------
# vertical_cylinder
# --------------------------------------------------------------------------------------------


def _can_body(diameter: float, height: float) -> Manifold:
    """Closed beverage can: narrower chime at the bottom and a necked-in lid rim at the top."""
    r = diameter / 2
    pts = [(0.0, 0.0), (r - 0.004, 0.0), (r, 0.008), (r, height - 0.012),
           (r - 0.005, height - 0.004), (r - 0.005, height), (0.0, height)]
    return _revolve(pts)


def _can(p: Params) -> Manifold:
    return _can_body(p["diameter"], p["height"])


def _tall_can(p: Params) -> Manifold:
    r, h = p["diameter"] / 2, p["height"]
    # Crisps-tube: straight wall, rolled bottom edge, a lid that overhangs by 1 mm.
    pts = [(0.0, 0.0), (r - 0.002, 0.0), (r, 0.002), (r, h - 0.012), (r + 0.001, h - 0.011),
           (r + 0.001, h - 0.001), (r, h), (0.0, h)]
    return _revolve(pts)


def _bottle(p: Params) -> Manifold:
    d, h = p["diameter"], p["height"]
    return _revolve(_bottle_profile(d, h, 0.013, 0.55 * h, 0.78 * h, 0.015, 0.022))


def _novel_bottle(p: Params) -> Manifold:
    d, h = p["diameter"], p["height"]
    # Wine bottle: tall body, short shoulder, long neck under a foil capsule.
    return _revolve(_bottle_profile(d, h, 0.0145, 0.58 * h, 0.68 * h, 0.016, 0.05))


# --------------------------------------------------------------------------------------------
# horizontal_cylinder
# --------------------------------------------------------------------------------------------


def _lying_can(p: Params) -> Manifold:
    return _lay_along_x(_can_body(p["diameter"], p["length"]), _TRIM_CYLINDER)


def _tube(p: Params) -> Manifold:
    r, length = p["diameter"] / 2, p["length"]
    c = min(0.0015, 0.1 * r)  # chamfer of the end caps
    pts = [(0.0, 0.0), (r - c, 0.0), (r, c), (r, length - c), (r - c, length), (0.0, length)]
    return _lay_along_x(_revolve(pts), _TRIM_CYLINDER)


def _rolling_pin(p: Params) -> Manifold:
    r, length, hl = p["diameter"] / 2, p["length"], p["handle_length"]
    rh = 0.22 * p["diameter"]  # handle radius: thinner than the roller, so it never touches
    z1, z2, z3 = hl, hl + length, 2 * hl + length
    pts = [(0.0, 0.0), (0.8 * rh, 0.0), (rh, 0.004), (rh, z1), (r - 0.003, z1), (r, z1 + 0.003),
           (r, z2 - 0.003), (r - 0.003, z2), (rh, z2), (rh, z3 - 0.004), (0.8 * rh, z3),
           (0.0, z3)]
    return _lay_along_x(_revolve(pts), _TRIM_CYLINDER)


# --------------------------------------------------------------------------------------------
# box
# --------------------------------------------------------------------------------------------


def _cuboid(p: Params) -> Manifold:
    return _box(p["length"], p["width"], p["height"])


def _flat_box(p: Params) -> Manifold:
    sx, sy, sz = p["length"], p["width"], p["height"]
    # Board-game box: the lid is 1 mm larger all round and covers the top 40 % of the base.
    base = _box(sx - 0.002, sy - 0.002, sz)
    lid = _box(sx, sy, 0.4 * sz, z=0.6 * sz)
    return base + lid


def _rounded_box(p: Params) -> Manifold:
    sx, sy, sz, rc = p["length"], p["width"], p["height"], p["corner_radius"]
    ball = Manifold.sphere(rc, _N_BUMP)
    corners = [ball.translate((i * (sx / 2 - rc), j * (sy / 2 - rc), k * (sz / 2 - rc)))
               for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]
    return _ground(Manifold.batch_hull(corners))


def _tea_box(p: Params) -> Manifold:
    return _box(p["length"], p["width"], p["height"])


def _tissue_box(p: Params) -> Manifold:
    sx, sy, sz, t = p["length"], p["width"], p["height"], p["wall"]
    hollow = _box(sx - 2 * t, sy - 2 * t, sz - 2 * t, z=t)
    slot = Manifold.extrude(CrossSection.circle(1.0, _N_BIG).scale((0.25 * sx, 0.12 * sy)), 2 * t)
    return _box(sx, sy, sz) - hollow - slot.translate((0.0, 0.0, sz - 1.5 * t))


def _mouse(p: Params) -> Manifold:
    sx, sy, sz = p["length"], p["width"], p["height"]
    rear = _ellipsoid(0.33 * sx, sy / 2, 0.75 * sz, 32).translate((-0.17 * sx, 0.0, 0.25 * sz))
    front = _ellipsoid(0.27 * sx, 0.42 * sy, 0.5 * sz, 32).translate((0.23 * sx, 0.0, 0.2 * sz))
    return _floor(Manifold.batch_hull([rear, front]))


# --------------------------------------------------------------------------------------------
# ball
# --------------------------------------------------------------------------------------------


def _ball(p: Params) -> Manifold:
    return _trim_bottom(Manifold.sphere(p["diameter"] / 2, _N_SPHERE), _TRIM_BALL)


def _fruit(p: Params) -> Manifold:
    r = p["diameter"] / 2
    rz = r * p["height_ratio"]
    stem = Manifold.cylinder(0.008, 0.0015, 0.0012, 12).translate((0.0, 0.0, rz - 0.003))
    return _trim_bottom(_ellipsoid(r, r, rz) + stem, _TRIM_BALL)


def _icosahedron_directions() -> list[tuple[float, float, float]]:
    """The 12 vertex directions of an icosahedron with one vertex pointing straight down."""
    dirs = [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0)]
    zr, rr = 1 / math.sqrt(5), 2 / math.sqrt(5)
    for k in range(5):
        a, b = 2 * math.pi * k / 5, 2 * math.pi * (k + 0.5) / 5
        dirs.append((rr * math.cos(a), rr * math.sin(a), zr))
        dirs.append((rr * math.cos(b), rr * math.sin(b), -zr))
    return dirs


def _bumpy_ball(p: Params) -> Manifold:
    r = p["diameter"] / 2
    rb = p["bump_ratio"] * r
    bump = Manifold.sphere(rb, _N_BUMP)
    parts = [Manifold.sphere(r, _N_SPHERE)]
    parts += [bump.translate((r * x, r * y, r * z)) for x, y, z in _icosahedron_directions()]
    # A vertex bump points straight down, so the ball rests centred on that bump's flat.
    return _trim_bottom(Manifold.batch_boolean(parts, manifold3d.OpType.Add), _TRIM_BALL)


# --------------------------------------------------------------------------------------------
# cutlery (flat outlines, long axis along x, handle end at x = 0)
# --------------------------------------------------------------------------------------------


def _fork(p: Params) -> Manifold:
    length, wh, wf, t = p["length"], p["handle_width"], p["head_width"], p["thickness"]
    neck_x, head_x = 0.55 * length, 0.70 * length
    handle = _stadium(wh / 2, neck_x, wh / 2, 0.25 * wh)
    head = CrossSection.batch_hull(
        [_rect(neck_x - 0.001, neck_x, -0.25 * wh, 0.25 * wh),
         _rect(head_x, length, -wf / 2, wf / 2)]
    )
    outline = handle + head
    gap = 0.15 * wf
    tine = (wf - 3 * gap) / 4
    for i in range(3):  # three slots between four tines
        y0 = -wf / 2 + tine + i * (tine + gap)
        outline = outline - _rect(0.78 * length, length + 0.001, y0, y0 + gap)
    return Manifold.extrude(outline, t)


def _knife(p: Params) -> Manifold:
    length, wh, wb, t = p["length"], p["handle_width"], p["blade_width"], p["thickness"]
    handle = _stadium(wh / 2, 0.42 * length - wh / 2, wh / 2, 0.45 * wh)
    blade = _polygon([(0.40 * length, -0.4 * wh), (0.46 * length, -wb / 2),
                      (0.80 * length, -wb / 2), (0.93 * length, -0.2 * wb),
                      (length, 0.35 * wb), (0.95 * length, wb / 2), (0.46 * length, wb / 2),
                      (0.40 * length, 0.4 * wh)])
    # A thin blade and a thick (wood or plastic) handle, as table knives have; both lie on
    # the table. The handle is what a depth sensor sees: a 2-3 mm blade lies within one
    # Kinect depth step (2 mm at 0.85 m) of the table.
    return Manifold.extrude(handle, p["handle_thickness"]) + Manifold.extrude(blade, t)


def _spoon(p: Params) -> Manifold:
    length, wh, wb, t = p["length"], p["handle_width"], p["bowl_width"], p["thickness"]
    bowl_len = 0.32 * length
    handle = CrossSection.batch_hull(
        [CrossSection.circle(wh / 2, _N_SMALL).translate((wh / 2, 0.0)),
         _rect(0.70 * length, 0.72 * length, -0.18 * wh, 0.18 * wh)]
    )
    bowl = CrossSection.circle(1.0, _N_BIG).scale((bowl_len / 2, wb / 2))
    return Manifold.extrude(handle + bowl.translate((length - bowl_len / 2, 0.0)), t)


def _spatula(p: Params) -> Manifold:
    length, wb, t = p["length"], p["blade_width"], p["thickness"]
    rc = 0.006  # blade corner rounding
    handle = _stadium(0.011, 0.6 * length, 0.011, 0.007)
    blade = CrossSection.batch_hull(
        [_rect(0.6 * length - 0.001, 0.6 * length, -0.008, 0.008)]
        + [CrossSection.circle(rc, _N_SMALL).translate((x, s * (f * wb / 2 - rc)))
           for x, f in ((0.68 * length, 0.8), (length - rc, 1.0)) for s in (-1, 1)]
    )
    for y in (-wb / 4, 0.0, wb / 4):  # three drain slots (genus 3)
        slot = _stadium(0.72 * length, length - 0.02, 0.003, 0.003)
        blade = blade - slot.translate((0.0, y))
    # A thick moulded handle on a thin blade, both lying on the table.
    return Manifold.extrude(handle, p["handle_thickness"]) + Manifold.extrude(blade, t)


# --------------------------------------------------------------------------------------------
# vertical_object
# --------------------------------------------------------------------------------------------


def _vase(p: Params) -> Manifold:
    h, r, t = p["height"], p["diameter"] / 2, p["wall"]
    zk = [0.0, 0.15 * h, 0.38 * h, 0.6 * h, 0.8 * h, 0.9 * h, h]
    rk = [0.55 * r, 0.85 * r, r, 0.85 * r, 0.5 * r, 0.45 * r, 0.55 * r]
    bottom = 1.5 * t
    z_out = np.linspace(0.0, h, 18)
    z_in = np.linspace(bottom, h, 18)[::-1]
    # Wall thickness is measured horizontally, which is close to the normal one here
    # because the profile never gets steeper than about 45 degrees.
    pts = [(0.0, 0.0), *zip(_hermite(zk, rk, z_out), z_out, strict=True)]
    pts += [*zip(_hermite(zk, rk, z_in) - t, z_in, strict=True), (0.0, bottom)]
    return _revolve(pts)


def _spray_bottle(p: Params) -> Manifold:
    h, w, d = p["height"], p["width"], p["depth"]
    hb, rr, rn = 0.55 * h, 0.012, 0.0125
    corners = [Manifold.cylinder(hb, rr, rr, _N_SMALL).translate((i * (w / 2 - rr),
                                                                 j * (d / 2 - rr), 0.0))
               for i in (-1, 1) for j in (-1, 1)]
    shoulder = Manifold.cylinder(0.015, 0.016, 0.016, _N_SMALL).translate((0.0, 0.0, hb))
    body = Manifold.batch_hull([*corners, shoulder])
    zh = h - 0.045  # bottom of the trigger head
    neck = Manifold.cylinder(zh - hb, rn, rn, _N_SMALL).translate((0.0, 0.0, hb + 0.005))
    head = Manifold.batch_hull([_box(0.032, 0.028, 0.045, x=-0.006, z=zh),
                                _box(0.035, 0.02, 0.023, x=0.0275, z=zh + 0.012)])
    # The trigger hangs free in front of the neck; it must stay clear of the shoulder, or
    # it would close a loop (genus 1) on short bottles.
    z_trigger = max(zh - 0.032, hb + 0.025)
    trigger = _box(0.01, 0.016, zh + 0.005 - z_trigger, x=0.022, z=z_trigger)
    return _ground(body + neck + head + trigger)


def _pepper_mill(p: Params) -> Manifold:
    h, r = p["height"], p["diameter"] / 2
    rk = 0.25 * r  # knob radius
    zb = h - 2 * rk - 0.012  # top of the grinder body
    zk = [0.0, 0.03 * zb, 0.3 * zb, 0.6 * zb, 0.85 * zb, zb]
    rkn = [0.92 * r, r, 0.92 * r, 0.68 * r, 0.8 * r, 0.85 * r]
    z = np.linspace(0.0, zb, 22)
    pts = [(0.0, 0.0), *zip(_hermite(zk, rkn, z), z, strict=True)]
    pts += [(0.5 * r, zb + 0.006), (0.6 * rk, zb + 0.010)]
    zc = h - rk
    pts += [(rk * math.cos(a), zc + rk * math.sin(a))
            for a in np.radians(np.linspace(-50.0, 80.0, 8))]
    pts.append((0.0, h))
    return _revolve(pts)


def _candlestick(p: Params) -> Manifold:
    h, rb = p["height"], p["base_diameter"] / 2
    rc, rcup, rs = 0.008, 0.022, 0.0115  # column, cup and candle-socket radii
    zm = 0.5 * h
    pts = [(0.0, 0.0), (rb, 0.0), (rb, 0.006), (0.75 * rb, 0.012), (1.8 * rc, 0.03),
           (rc, 0.05), (rc, zm - 0.006), (1.8 * rc, zm), (rc, zm + 0.006), (rc, h - 0.035),
           (0.8 * rcup, h - 0.02), (rcup, h - 0.004), (rcup, h), (rs, h), (rs, h - 0.018),
           (0.0, h - 0.018)]
    return _revolve(pts)


def _beer_mug(p: Params) -> Manifold:
    return _cup(p["diameter"], p["height"], p["wall"], p["bottom"], 0.009)


# --------------------------------------------------------------------------------------------
# hardware
# --------------------------------------------------------------------------------------------


def _hammer(p: Params) -> Manifold:
    length, hl, hw, ht = p["length"], p["head_length"], p["handle_width"], p["handle_height"]
    hx, hz = 0.026, ht + 0.008  # head size along x and z
    handle = Manifold.batch_hull([_box(0.01, hw, ht, x=0.005),
                                  _box(0.01, 0.75 * hw, 0.8 * ht, x=length - hx / 2)])
    # Chamfered head: hull of a slightly shorter full block and a full-length lower one.
    head = Manifold.batch_hull([_box(hx, hl - 0.01, hz, x=length - hx / 2),
                                _box(hx - 0.004, hl, hz - 0.004, x=length - hx / 2)])
    return handle + head


def _screwdriver(p: Params) -> Manifold:
    hl, rh = p["handle_length"], p["handle_diameter"] / 2
    sl, rs = p["shaft_length"], p["shaft_diameter"] / 2
    pts = [(0.0, 0.0), (0.8 * rh, 0.0), (rh, 0.006), (rh, hl - 0.012), (0.7 * rh, hl),
           (2 * rs, hl), (2 * rs, hl + 0.008), (rs, hl + 0.012), (rs, hl + sl - 0.006),
           (0.4 * rs, hl + sl), (0.0, hl + sl)]
    # A deeper flat than the plain cylinders: the handle must not roll off its strip.
    return _lay_along_x(_revolve(pts, 32), 0.0015)


def _wrench(p: Params) -> Manifold:
    length, t = p["length"], p["thickness"]
    rr, rj = 0.085 * length, 0.1 * length  # ring and jaw head radii
    xr, xj = rr, length - rj
    outline = (CrossSection.circle(rr, 32).translate((xr, 0.0))
               + CrossSection.circle(rj, 32).translate((xj, 0.0))
               + _stadium(xr, xj, 0.55 * rr, 0.5 * rj))
    opening = 0.75 * rj  # jaw width across flats
    jaw = (_rect(0.0, 2 * rj, -opening / 2, opening / 2)
           + CrossSection.circle(opening / 2, _N_SMALL)).rotate(15.0).translate((xj, 0.0))
    hole = CrossSection.circle(0.55 * rr, 12).translate((xr, 0.0))
    return Manifold.extrude(outline - jaw - hole, t)


def _padlock(p: Params) -> Manifold:
    w, h, t = p["width"], p["height"], p["thickness"]
    rod = 0.12 * w + 0.0005
    ro = 0.32 * w
    ri = ro - rod
    leg = 0.35 * h  # exposed shackle leg length
    arc = ((CrossSection.circle(ro, 32) - CrossSection.circle(ri, 32))
           ^ _rect(-ro, ro, 0.0, ro)).translate((0.0, h + leg))
    legs = _rect(ri, ro, h - 0.004, h + leg) + _rect(-ro, -ri, h - 0.004, h + leg)
    shackle = Manifold.extrude(arc + legs, rod).translate((0.0, 0.0, t / 2 - rod / 2))
    body = _box(w, h, t, y=h / 2)
    return body + shackle


def _clock(p: Params) -> Manifold:
    r, depth = p["diameter"] / 2, p["depth"]
    foot_h = 0.008
    zc = foot_h + r
    # Cylinders along y: build along z, then tip over so the face looks towards -y.
    def along_y(height: float, radius: float, y0: float) -> Manifold:
        cyl = Manifold.cylinder(height, radius, radius, _N_BIG).rotate((90.0, 0.0, 0.0))
        return cyl.translate((0.0, y0 + height, zc))

    body = along_y(depth, r, -depth / 2)
    # The bezel reaches 1 mm into the body: solids that only touch stay separate pieces.
    bezel = along_y(0.007, r + 0.003, -depth / 2 - 0.006) - along_y(0.004, r - 0.005,
                                                                  -depth / 2 - 0.0061)
    feet = [_box(0.012, 0.03, foot_h + 0.016, x=s * 0.6 * r) for s in (-1, 1)]
    bells = [Manifold.sphere(0.018, _N_SMALL).translate(
        (s * (r + 0.004) * math.sin(math.radians(40)), 0.0,
         zc + (r + 0.004) * math.cos(math.radians(40)))) for s in (-1, 1)]
    return _ground(body + bezel + feet[0] + feet[1] + bells[0] + bells[1])


def _novel_hammer(p: Params) -> Manifold:
    length, hl, t = p["length"], p["head_length"], p["head_thickness"]
    hx = 0.025  # head width along x
    xh = length - hx / 2  # head centre line
    handle = Manifold.batch_hull([_box(0.01, 0.032, 0.024, x=0.005),
                                  _box(0.01, 0.022, 0.018, x=xh)])
    # Lying on its side, the claw curves within the table plane back towards the handle.
    y_face, y_claw = -0.4 * hl, 0.15 * hl
    bar = _rect(length - hx, length, y_face, y_claw + 0.004)
    cr = 0.07  # claw centre-line radius (outer edge)
    cx, cy = length - cr, y_claw

    def sector(a0: float, a1: float, radius: float) -> CrossSection:
        a0r, a1r = math.radians(a0), math.radians(a1)
        return _polygon([(cx, cy), (cx + radius * math.cos(a0r), cy + radius * math.sin(a0r)),
                         (cx + radius * math.cos(a1r), cy + radius * math.sin(a1r))])

    ring = (CrossSection.circle(cr, 64) - CrossSection.circle(cr - 0.02, 64)).translate((cx, cy))
    head = Manifold.extrude(bar + (ring ^ sector(0.0, 55.0, 2 * cr)), t)
    # The claw tip is split into two prongs by a slit at mid-thickness.
    slit = Manifold.extrude(sector(30.0, 65.0, 2 * cr), 0.004).translate((0.0, 0.0, t / 2 - 0.002))
    face = Manifold.cylinder(0.022, t / 2, t / 2, 32).rotate((90.0, 0.0, 0.0))
    face = face.translate((xh, y_face + 0.01, t / 2))
    return _floor(handle + (head - slit) + face)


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
           _bowl, "revolved thin-walled bowl on a foot ring"),
        _T("plate", "bowl", False,
           {"diameter": (0.18, 0.27), "height": (0.015, 0.03), "thickness": (0.003, 0.005)},
           _plate, "dinner plate with a flat well, a raised rim and a foot ring"),
        _T("mug", "bowl", False,
           {"diameter": (0.07, 0.09), "height": (0.08, 0.11), "wall": (0.003, 0.005)},
           _mug, "open cylindrical mug with a loop handle"),
        # vertical_cylinder
        _T("can", "vertical_cylinder", False,
           {"diameter": (0.057, 0.075), "height": (0.10, 0.14)},
           _can, "closed beverage can with narrower chime and lid rim"),
        _T("tall_can", "vertical_cylinder", False,
           {"diameter": (0.055, 0.07), "height": (0.15, 0.25)},
           _tall_can, "tall crisps tube with an overhanging lid"),
        _T("bottle", "vertical_cylinder", False,
           {"diameter": (0.06, 0.08), "height": (0.18, 0.26)},
           _bottle, "closed drinks bottle with shoulder, neck and cap"),
        # horizontal_cylinder
        _T("lying_can", "horizontal_cylinder", False,
           {"diameter": (0.057, 0.08), "length": (0.10, 0.14)},
           _lying_can, "beverage can lying on its side, axis along x"),
        _T("tube", "horizontal_cylinder", False,
           {"diameter": (0.025, 0.05), "length": (0.15, 0.25)},
           _tube, "marker or rolling tube with chamfered ends, lying along x"),
        _T("rolling_pin", "horizontal_cylinder", False,
           {"diameter": (0.045, 0.06), "length": (0.18, 0.24), "handle_length": (0.05, 0.07)},
           _rolling_pin, "rolling pin with two thin handles on its axis, lying along x"),
        # box
        _T("cuboid", "box", False,
           {"length": (0.05, 0.21), "width": (0.05, 0.16), "height": (0.04, 0.10)},
           _cuboid, "rectangular carton"),
        _T("flat_box", "box", False,
           {"length": (0.12, 0.21), "width": (0.08, 0.16), "height": (0.02, 0.04)},
           _flat_box, "book or board-game box with an overlapping lid"),
        _T("rounded_box", "box", False,
           {"length": (0.06, 0.16), "width": (0.06, 0.16), "height": (0.06, 0.16),
            "corner_radius": (0.005, 0.015)},
           _rounded_box, "box with rounded edges and corners (hull of corner spheres)"),
        # ball
        _T("ball", "ball", False, {"diameter": (0.043, 0.128)},
           _ball, "sphere with a small flat contact patch"),
        _T("fruit", "ball", False,
           {"diameter": (0.06, 0.10), "height_ratio": (0.85, 0.95)},
           _fruit, "oblate fruit with a stem"),
        _T("bumpy_ball", "ball", False,
           {"diameter": (0.06, 0.10), "bump_ratio": (0.12, 0.2)},
           _bumpy_ball, "ball with 12 bumps at the icosahedron vertices"),
        # cutlery
        _T("fork", "cutlery", False,
           {"length": (0.17, 0.21), "handle_width": (0.012, 0.018),
            "head_width": (0.022, 0.028), "thickness": (0.002, 0.004)},
           _fork, "flat fork with four tines"),
        _T("knife", "cutlery", False,
           {"length": (0.20, 0.24), "handle_width": (0.014, 0.02),
            "blade_width": (0.018, 0.025), "thickness": (0.002, 0.003),
            "handle_thickness": (0.008, 0.012)},
           _knife, "table knife: thin pointed blade, thick handle"),
        _T("spoon", "cutlery", False,
           {"length": (0.15, 0.20), "handle_width": (0.010, 0.016),
            "bowl_width": (0.03, 0.045), "thickness": (0.002, 0.004)},
           _spoon, "flat spoon with an elliptical bowl"),
        _T("spatula", "cutlery", False,
           {"length": (0.25, 0.32), "blade_width": (0.06, 0.09), "thickness": (0.002, 0.004),
            "handle_thickness": (0.010, 0.014)},
           _spatula, "slotted kitchen spatula with a thick handle"),
        # vertical_object
        _T("vase", "vertical_object", False,
           {"height": (0.15, 0.25), "diameter": (0.08, 0.14), "wall": (0.004, 0.007)},
           _vase, "open bulging vase with a thick wall"),
        _T("spray_bottle", "vertical_object", False,
           {"height": (0.20, 0.28), "width": (0.08, 0.10), "depth": (0.045, 0.06)},
           _spray_bottle, "spray bottle: rounded body, neck and a trigger head"),
        _T("pepper_mill", "vertical_object", False,
           {"height": (0.14, 0.22), "diameter": (0.05, 0.07)},
           _pepper_mill, "pepper mill with a waist and a top knob"),
        _T("candlestick", "vertical_object", False,
           {"height": (0.15, 0.25), "base_diameter": (0.08, 0.12)},
           _candlestick, "candlestick: base disc, thin column, cup with a socket"),
        # hardware
        _T("hammer", "hardware", False,
           {"length": (0.25, 0.33), "head_length": (0.09, 0.13),
            "handle_width": (0.022, 0.03), "handle_height": (0.016, 0.022)},
           _hammer, "club hammer lying flat: tapered handle and a chamfered head block"),
        _T("screwdriver", "hardware", False,
           {"handle_length": (0.08, 0.11), "handle_diameter": (0.025, 0.035),
            "shaft_length": (0.08, 0.15), "shaft_diameter": (0.005, 0.007)},
           _screwdriver, "screwdriver lying along x on a flat of its handle"),
        _T("wrench", "hardware", False,
           {"length": (0.15, 0.25), "thickness": (0.005, 0.008)},
           _wrench, "combination wrench: open jaw and a ring end"),
        _T("padlock", "hardware", False,
           {"width": (0.04, 0.06), "height": (0.03, 0.05), "thickness": (0.015, 0.025)},
           _padlock, "padlock lying flat with its U shackle"),
        # novel objects (fixed parameters)
        _T("novel_bottle", "vertical_cylinder", True,
           _fixed(diameter=0.075, height=0.30),
           _novel_bottle,
           "wine bottle with a long neck and a capsule"),
        _T("clock", "hardware", True, _fixed(diameter=0.11, depth=0.04),
           _clock, "alarm clock standing on two feet, with two bells"),
        _T("mouse", "box", True, _fixed(length=0.11, width=0.06, height=0.035),
           _mouse, "computer mouse: hull of two ellipsoids with a flat bottom"),
        _T("beer_mug", "vertical_object", True,
           _fixed(diameter=0.085, height=0.15, wall=0.006, bottom=0.015),
           _beer_mug, "thick-walled glass beer mug with a loop handle"),
        _T("tea_box", "box", True, _fixed(length=0.15, width=0.07, height=0.07),
           _tea_box, "tea carton"),
        _T("tissue_box", "box", True,
           _fixed(length=0.24, width=0.12, height=0.09, wall=0.003),
           _tissue_box, "hollow tissue box with an oval slot on top"),
        _T("novel_hammer", "hardware", True,
           _fixed(length=0.33, head_length=0.13, head_thickness=0.026),
           _novel_hammer, "claw hammer lying on its side"),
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
