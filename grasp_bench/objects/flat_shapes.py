"""The recipes of the flat-faced classes (box, cutlery, hardware): boxes, and outlines extruded
to lie on the table, in metres. Each takes its template's parameters and returns the solid
resting on z = 0."""

from __future__ import annotations

import math

from manifold3d import CrossSection, Manifold

from grasp_bench.objects.primitives import (
    N_BIG,
    N_BUMP,
    N_SMALL,
    Params,
    box,
    ellipsoid,
    floor,
    ground,
    lay_along_x,
    polygon,
    rect,
    revolve,
    stadium,
)

# --------------------------------------------------------------------------------------------
# box
# --------------------------------------------------------------------------------------------


def cuboid(p: Params) -> Manifold:
    """Rectangular carton."""
    return box(p["length"], p["width"], p["height"])


def flat_box(p: Params) -> Manifold:
    """Book or board-game box with an overlapping lid."""
    sx, sy, sz = p["length"], p["width"], p["height"]
    # Board-game box: the lid is 1 mm larger all round and covers the top 40 % of the base.
    base = box(sx - 0.002, sy - 0.002, sz)
    lid = box(sx, sy, 0.4 * sz, z=0.6 * sz)
    return base + lid


def rounded_box(p: Params) -> Manifold:
    """Box with rounded edges and corners (hull of corner spheres)."""
    sx, sy, sz, rc = p["length"], p["width"], p["height"], p["corner_radius"]
    ball = Manifold.sphere(rc, N_BUMP)
    corners = [ball.translate((i * (sx / 2 - rc), j * (sy / 2 - rc), k * (sz / 2 - rc)))
               for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]
    return ground(Manifold.batch_hull(corners))


def tea_box(p: Params) -> Manifold:
    """Tea carton."""
    return box(p["length"], p["width"], p["height"])


def tissue_box(p: Params) -> Manifold:
    """Hollow tissue box with an oval slot on top."""
    sx, sy, sz, t = p["length"], p["width"], p["height"], p["wall"]
    hollow = box(sx - 2 * t, sy - 2 * t, sz - 2 * t, z=t)
    slot = Manifold.extrude(CrossSection.circle(1.0, N_BIG).scale((0.25 * sx, 0.12 * sy)), 2 * t)
    return box(sx, sy, sz) - hollow - slot.translate((0.0, 0.0, sz - 1.5 * t))


def mouse(p: Params) -> Manifold:
    """Computer mouse: hull of two ellipsoids with a flat bottom."""
    sx, sy, sz = p["length"], p["width"], p["height"]
    rear = ellipsoid(0.33 * sx, sy / 2, 0.75 * sz, 32).translate((-0.17 * sx, 0.0, 0.25 * sz))
    front = ellipsoid(0.27 * sx, 0.42 * sy, 0.5 * sz, 32).translate((0.23 * sx, 0.0, 0.2 * sz))
    return floor(Manifold.batch_hull([rear, front]))


# --------------------------------------------------------------------------------------------
# cutlery (flat outlines, long axis along x, handle end at x = 0)
# --------------------------------------------------------------------------------------------


def fork(p: Params) -> Manifold:
    """Flat fork with four tines."""
    length, wh, wf, t = p["length"], p["handle_width"], p["head_width"], p["thickness"]
    neck_x, head_x = 0.55 * length, 0.70 * length
    handle = stadium(wh / 2, neck_x, wh / 2, 0.25 * wh)
    head = CrossSection.batch_hull(
        [rect(neck_x - 0.001, neck_x, -0.25 * wh, 0.25 * wh),
         rect(head_x, length, -wf / 2, wf / 2)]
    )
    outline = handle + head
    gap = 0.15 * wf
    tine = (wf - 3 * gap) / 4
    for i in range(3):  # three slots between four tines
        y0 = -wf / 2 + tine + i * (tine + gap)
        outline = outline - rect(0.78 * length, length + 0.001, y0, y0 + gap)
    return Manifold.extrude(outline, t)


def knife(p: Params) -> Manifold:
    """Table knife: thin pointed blade, thick handle."""
    length, wh, wb, t = p["length"], p["handle_width"], p["blade_width"], p["thickness"]
    handle = stadium(wh / 2, 0.42 * length - wh / 2, wh / 2, 0.45 * wh)
    blade = polygon([(0.40 * length, -0.4 * wh), (0.46 * length, -wb / 2),
                      (0.80 * length, -wb / 2), (0.93 * length, -0.2 * wb),
                      (length, 0.35 * wb), (0.95 * length, wb / 2), (0.46 * length, wb / 2),
                      (0.40 * length, 0.4 * wh)])
    # A thin blade and a thick (wood or plastic) handle, as table knives have; both lie on
    # the table. The handle is what a depth sensor sees: a 2-3 mm blade lies within one
    # Kinect depth step (2 mm at 0.85 m) of the table.
    return Manifold.extrude(handle, p["handle_thickness"]) + Manifold.extrude(blade, t)


def spoon(p: Params) -> Manifold:
    """Flat spoon with an elliptical bowl."""
    length, wh, wb, t = p["length"], p["handle_width"], p["bowl_width"], p["thickness"]
    bowl_len = 0.32 * length
    handle = CrossSection.batch_hull(
        [CrossSection.circle(wh / 2, N_SMALL).translate((wh / 2, 0.0)),
         rect(0.70 * length, 0.72 * length, -0.18 * wh, 0.18 * wh)]
    )
    bowl = CrossSection.circle(1.0, N_BIG).scale((bowl_len / 2, wb / 2))
    return Manifold.extrude(handle + bowl.translate((length - bowl_len / 2, 0.0)), t)


def spatula(p: Params) -> Manifold:
    """Slotted kitchen spatula with a thick handle."""
    length, wb, t = p["length"], p["blade_width"], p["thickness"]
    rc = 0.006  # blade corner rounding
    handle = stadium(0.011, 0.6 * length, 0.011, 0.007)
    blade = CrossSection.batch_hull(
        [rect(0.6 * length - 0.001, 0.6 * length, -0.008, 0.008)]
        + [CrossSection.circle(rc, N_SMALL).translate((x, s * (f * wb / 2 - rc)))
           for x, f in ((0.68 * length, 0.8), (length - rc, 1.0)) for s in (-1, 1)]
    )
    for y in (-wb / 4, 0.0, wb / 4):  # three drain slots (genus 3)
        slot = stadium(0.72 * length, length - 0.02, 0.003, 0.003)
        blade = blade - slot.translate((0.0, y))
    # A thick moulded handle on a thin blade, both lying on the table.
    return Manifold.extrude(handle, p["handle_thickness"]) + Manifold.extrude(blade, t)


# --------------------------------------------------------------------------------------------
# hardware
# --------------------------------------------------------------------------------------------


def hammer(p: Params) -> Manifold:
    """Club hammer lying flat: tapered handle and a chamfered head block."""
    length, hl, hw, ht = p["length"], p["head_length"], p["handle_width"], p["handle_height"]
    hx, hz = 0.026, ht + 0.008  # head size along x and z
    handle = Manifold.batch_hull([box(0.01, hw, ht, x=0.005),
                                  box(0.01, 0.75 * hw, 0.8 * ht, x=length - hx / 2)])
    # Chamfered head: hull of a slightly shorter full block and a full-length lower one.
    head = Manifold.batch_hull([box(hx, hl - 0.01, hz, x=length - hx / 2),
                                box(hx - 0.004, hl, hz - 0.004, x=length - hx / 2)])
    return handle + head


def screwdriver(p: Params) -> Manifold:
    """Screwdriver lying along x on a flat of its handle."""
    hl, rh = p["handle_length"], p["handle_diameter"] / 2
    sl, rs = p["shaft_length"], p["shaft_diameter"] / 2
    pts = [(0.0, 0.0), (0.8 * rh, 0.0), (rh, 0.006), (rh, hl - 0.012), (0.7 * rh, hl),
           (2 * rs, hl), (2 * rs, hl + 0.008), (rs, hl + 0.012), (rs, hl + sl - 0.006),
           (0.4 * rs, hl + sl), (0.0, hl + sl)]
    # A deeper flat than the plain cylinders: the handle must not roll off its strip.
    return lay_along_x(revolve(pts, 32), 0.0015)


def wrench(p: Params) -> Manifold:
    """Combination wrench: open jaw and a ring end."""
    length, t = p["length"], p["thickness"]
    rr, rj = 0.085 * length, 0.1 * length  # ring and jaw head radii
    xr, xj = rr, length - rj
    outline = (CrossSection.circle(rr, 32).translate((xr, 0.0))
               + CrossSection.circle(rj, 32).translate((xj, 0.0))
               + stadium(xr, xj, 0.55 * rr, 0.5 * rj))
    opening = 0.75 * rj  # jaw width across flats
    jaw = (rect(0.0, 2 * rj, -opening / 2, opening / 2)
           + CrossSection.circle(opening / 2, N_SMALL)).rotate(15.0).translate((xj, 0.0))
    hole = CrossSection.circle(0.55 * rr, 12).translate((xr, 0.0))
    return Manifold.extrude(outline - jaw - hole, t)


def padlock(p: Params) -> Manifold:
    """Padlock lying flat with its U shackle."""
    w, h, t = p["width"], p["height"], p["thickness"]
    rod = 0.12 * w + 0.0005
    ro = 0.32 * w
    ri = ro - rod
    leg = 0.35 * h  # exposed shackle leg length
    arc = ((CrossSection.circle(ro, 32) - CrossSection.circle(ri, 32))
           ^ rect(-ro, ro, 0.0, ro)).translate((0.0, h + leg))
    legs = rect(ri, ro, h - 0.004, h + leg) + rect(-ro, -ri, h - 0.004, h + leg)
    shackle = Manifold.extrude(arc + legs, rod).translate((0.0, 0.0, t / 2 - rod / 2))
    body = box(w, h, t, y=h / 2)
    return body + shackle


def clock(p: Params) -> Manifold:
    """Alarm clock standing on two feet, with two bells."""
    r, depth = p["diameter"] / 2, p["depth"]
    foot_h = 0.008
    zc = foot_h + r
    # Cylinders along y: build along z, then tip over so the face looks towards -y.
    def along_y(height: float, radius: float, y0: float) -> Manifold:
        cyl = Manifold.cylinder(height, radius, radius, N_BIG).rotate((90.0, 0.0, 0.0))
        return cyl.translate((0.0, y0 + height, zc))

    body = along_y(depth, r, -depth / 2)
    # The bezel reaches 1 mm into the body: solids that only touch stay separate pieces.
    bezel = along_y(0.007, r + 0.003, -depth / 2 - 0.006) - along_y(0.004, r - 0.005,
                                                                  -depth / 2 - 0.0061)
    feet = [box(0.012, 0.03, foot_h + 0.016, x=s * 0.6 * r) for s in (-1, 1)]
    bells = [Manifold.sphere(0.018, N_SMALL).translate(
        (s * (r + 0.004) * math.sin(math.radians(40)), 0.0,
         zc + (r + 0.004) * math.cos(math.radians(40)))) for s in (-1, 1)]
    return ground(body + bezel + feet[0] + feet[1] + bells[0] + bells[1])


def novel_hammer(p: Params) -> Manifold:
    """Claw hammer lying on its side."""
    length, hl, t = p["length"], p["head_length"], p["head_thickness"]
    hx = 0.025  # head width along x
    xh = length - hx / 2  # head centre line
    handle = Manifold.batch_hull([box(0.01, 0.032, 0.024, x=0.005),
                                  box(0.01, 0.022, 0.018, x=xh)])
    # Lying on its side, the claw curves within the table plane back towards the handle.
    y_face, y_claw = -0.4 * hl, 0.15 * hl
    bar = rect(length - hx, length, y_face, y_claw + 0.004)
    cr = 0.07  # claw centre-line radius (outer edge)
    cx, cy = length - cr, y_claw

    def sector(a0: float, a1: float, radius: float) -> CrossSection:
        a0r, a1r = math.radians(a0), math.radians(a1)
        return polygon([(cx, cy), (cx + radius * math.cos(a0r), cy + radius * math.sin(a0r)),
                         (cx + radius * math.cos(a1r), cy + radius * math.sin(a1r))])

    ring = (CrossSection.circle(cr, 64) - CrossSection.circle(cr - 0.02, 64)).translate((cx, cy))
    head = Manifold.extrude(bar + (ring ^ sector(0.0, 55.0, 2 * cr)), t)
    # The claw tip is split into two prongs by a slit at mid-thickness.
    slit = Manifold.extrude(sector(30.0, 65.0, 2 * cr), 0.004).translate((0.0, 0.0, t / 2 - 0.002))
    face = Manifold.cylinder(0.022, t / 2, t / 2, 32).rotate((90.0, 0.0, 0.0))
    face = face.translate((xh, y_face + 0.01, t / 2))
    return floor(handle + (head - slit) + face)
