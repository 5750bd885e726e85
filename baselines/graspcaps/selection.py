"""Grasp selection a robot would make from a network's per-point grasps and the cloud it saw
(world frame, the table at z = 0), before anything is executed.

The candidates are the best points by smoothed predicted fitness, in that order; with
``centre_weight`` w > 0 (``preference``) by that fitness times the labels' factor 1 to the
power w, the factor computed from the cloud itself (1 - d / r, d the point's distance from
the cloud's centroid, r the cloud's radius capped at 0.10 m): a robot's prior for the centre
of mass, which the network's fitness head learns only as one term of five. For each:

1. **Centre on what it sees and open wide enough.** The cloud points the pads would close
   on (those between the finger boxes' x and z extents) span some distance across the
   closing axis: where that plus ``WIDTH_MARGIN`` (the heuristic's margin) fits the stroke,
   the grasp moves across to their middle and opens at least that wide. A predicted width
   only ever opens the gripper wider: the fingers close until they touch, so a wider start
   costs nothing but room, while a width narrower than the object puts a finger into it.
2. **Fingertips onto the table, not into it.** A grasp approaching from above (at least 30
   degrees below the horizontal) whose lowest box corner would end under the table is backed
   off along its approach until that corner is ``TIP_HEIGHT`` above it (where the labeller
   puts its fingertip grasps, and the trial's guarded move presses them onto the table), by
   at most ``MAX_LIFT``: on a flat object a few millimetres thick, a centre predicted a few
   millimetres too deep is the difference between a pinch and a finger in the table.
   With ``drop`` > 0 (the presets': 1 cm) the move goes the other way too, a guarded move
   down: a grasp from above whose lowest corner ends at most ``drop`` over ``TIP_HEIGHT`` is
   moved on along its approach down to it, so a centre predicted a few millimetres too
   shallow still closes at the table (a knife lies 2-5 mm high; the trial presses only grasps ending
   within its ``tip_snap`` onto the table). Grasps ending higher stay where they are.
3. **Skip what no arm would try**: a gripper box corner under the table at the grasp pose or
   at the pre-grasp (opened ``open_margin`` wider, as the trial opens it), or a cloud point
   inside a box at the grasp pose or inside the volume a box sweeps from the pre-grasp to
   the grasp along the approach (the palm or a finger would hit what the camera saw).

The first candidate left is the top grasp; the rest of the top_k follow in order, filled
with skipped ones only when too few are left. The cloud is one view: what it does not see
(the back of an object) is not checked, and the scorer's trial on the true mesh is the judge.
"""

from __future__ import annotations

import numpy as np

from grasp_bench.api import (
    WIDTH_MARGIN,
    FitnessConfig,
    GraspTrialConfig,
    GripperConfig,
    box_corners,
    centre_factor,
    gripper_boxes,
    quat_to_matrix,
    world_boxes,
)

#: The farthest (m) a grasp is backed off its approach to clear the table.
MAX_LIFT = 0.015
#: The height (m) of a lifted grasp's lowest box corner: the labeller's fingertip height.
TIP_HEIGHT = FitnessConfig().tip_clearance / 2
#: Grasps approaching at least this steeply downwards (the approach's -z component) are lifted.
STEEP = 0.5


def _local(points: np.ndarray, position: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Cloud points (n, 3) in each grasp's frame: (g, n, 3)."""
    rel = np.asarray(points, dtype=np.float64)[None, :, :] - position[:, None, :]
    out: np.ndarray = np.einsum("gnk,gkj->gnj", rel, rot)
    return out


def centred(points: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
            width: np.ndarray, gripper: GripperConfig | None = None,
            margin: float = WIDTH_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Each grasp's centre (g, 3) and opening (g,) for what the cloud shows between its
    fingers: the points between the fingers' x and z extents, up to a stroke either side of
    the centre, span some distance across the closing axis; where that plus ``margin`` fits
    the stroke, the centre moves across to their middle and opens at least that wide (the
    jaws close symmetrically: off centre, one finger lands first and pushes). Otherwise the
    centre stays, opened for the farthest point within half a stroke. A wider predicted
    ``width`` is kept; nothing opens past the stroke."""
    g = gripper or GripperConfig()
    rot = quat_to_matrix(quaternion)
    local = _local(points, position, rot)
    back = g.pad_length / 2 + g.finger_back
    y = local[..., 1]
    band = ((local[..., 0] > -back) & (local[..., 0] < g.pad_length / 2)
            & (np.abs(local[..., 2]) < g.pad_width / 2) & (np.abs(y) < g.max_width))
    seen = band.any(axis=1)
    lo = np.where(seen, np.where(band, y, np.inf).min(axis=1, initial=np.inf), 0.0)
    hi = np.where(seen, np.where(band, y, -np.inf).max(axis=1, initial=-np.inf), 0.0)
    fits = seen & (hi - lo + margin <= g.max_width)
    shift = np.where(fits, (lo + hi) / 2, 0.0)
    near = band & (np.abs(y) < g.max_width / 2)
    reach = np.where(near, np.abs(y), 0.0).max(axis=1, initial=0.0)
    need = np.where(fits, hi - lo + margin,
                    np.where(near.any(axis=1), 2 * reach + margin, 0.0))
    centre: np.ndarray = np.asarray(position, np.float64) + rot[:, :, 1] * shift[:, None]
    opening: np.ndarray = np.minimum(np.maximum(np.asarray(width, np.float64), need),
                                     g.max_width)
    return centre, opening


def feasible(points: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
             width: np.ndarray, tolerance: float = 0.001,
             gripper: GripperConfig | None = None, open_margin: float | None = None
             ) -> np.ndarray:
    """Which grasps (g) a robot would try on a cloud (n, 3): no gripper box corner under the
    table (z = 0, less ``tolerance``) at the grasp pose or at the pre-grasp opened
    ``open_margin`` wider (the trial's), and no cloud point inside a box (shrunk by
    ``tolerance``) at the grasp pose or in the volume it sweeps on the approach."""
    g = gripper or GripperConfig()
    margin = GraspTrialConfig().open_margin if open_margin is None else open_margin
    w = np.asarray(width, dtype=np.float64)
    open_w = np.minimum(w + margin, g.max_width)
    centres, rot, half = world_boxes(position, quaternion, w, g)
    approach = rot[:, :, 0]
    pre_c, _, pre_h = world_boxes(position - approach * g.pregrasp_offset, quaternion, open_w, g)
    above = ((box_corners(centres, rot, half)[..., 2].min(axis=(-1, -2)) >= -tolerance)
             & (box_corners(pre_c, rot, pre_h)[..., 2].min(axis=(-1, -2)) >= -tolerance))
    local = _local(points, position, rot)
    free = np.ones(len(w), dtype=bool)
    for widths, sweep in ((w, 0.0), (open_w, g.pregrasp_offset)):
        c, h = gripper_boxes(widths, g)  # (g, 3, 3) in the grasp frame
        for b in range(c.shape[1]):
            d = local - c[:, None, b, :]
            lo = -h[:, None, b, 0] - sweep + tolerance
            inside = ((d[..., 0] > lo) & (d[..., 0] < h[:, None, b, 0] - tolerance)
                      & (np.abs(d[..., 1]) < h[:, None, b, 1] - tolerance)
                      & (np.abs(d[..., 2]) < h[:, None, b, 2] - tolerance))
            free &= ~inside.any(axis=1)
    out: np.ndarray = above & free
    return out


def lifted(position: np.ndarray, quaternion: np.ndarray, width: np.ndarray,
           gripper: GripperConfig | None = None, open_margin: float | None = None,
           clearance: float = TIP_HEIGHT, drop: float = 0.0) -> np.ndarray:
    """Grasp centres (g, 3), those approaching steeply downwards with a gripper box corner
    below ``clearance`` (at the grasp pose, opened ``width``, or at the pre-grasp, opened
    ``open_margin`` wider) backed off along the approach until it is at ``clearance``, by at
    most MAX_LIFT; with ``drop`` (m), those whose lowest corner is above ``clearance`` by at
    most ``drop`` moved on along the approach down to it."""
    g = gripper or GripperConfig()
    margin = GraspTrialConfig().open_margin if open_margin is None else open_margin
    w = np.asarray(width, dtype=np.float64)
    centres, rot, half = world_boxes(position, quaternion, w, g)
    approach = rot[:, :, 0]
    pre_c, _, pre_h = world_boxes(position - approach * g.pregrasp_offset, quaternion,
                                  np.minimum(w + margin, g.max_width), g)
    lowest = np.minimum(box_corners(centres, rot, half)[..., 2].min(axis=(-1, -2)),
                        box_corners(pre_c, rot, pre_h)[..., 2].min(axis=(-1, -2)))
    down = -approach[:, 2]
    lift = np.where(down >= STEEP, (clearance - lowest) / np.maximum(down, STEEP), 0.0)
    # A negative lift is a move down: only for grasps ending within ``drop`` of the table.
    lift = np.where(lift < -drop, 0.0, np.clip(lift, -drop, MAX_LIFT))
    out: np.ndarray = np.asarray(position, np.float64) - approach * lift[:, None]
    return out


def preference(points: np.ndarray, fitness: np.ndarray, centre_weight: float = 0.0
               ) -> np.ndarray:
    """The order of preference of a cloud's points (n, 3), world frame: their smoothed
    predicted ``fitness`` (n,), times the labels' factor 1 (``centre_factor``, the radius
    capped as the labeller caps it) to the power ``centre_weight``; 0 leaves it unchanged."""
    if centre_weight <= 0:
        return fitness
    near = centre_factor(points, np.arange(len(fitness)), FitnessConfig().centre_radius_cap)
    return fitness * near ** centre_weight


def select(points: np.ndarray, position: np.ndarray, quaternion: np.ndarray,
           width: np.ndarray, top_k: int, drop: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The robot's choice among candidates (g, in order of preference): the indices of its
    top_k (feasible ones first, in order), every candidate's centre and opening (centred,
    then lifted, or dropped by at most ``drop``), and how many candidates it skipped before
    its top grasp."""
    centre, opening = centred(points, position, quaternion, width)
    centre = lifted(centre, quaternion, opening, drop=drop)
    ok = feasible(points, centre, quaternion, opening)
    chosen = np.concatenate([np.flatnonzero(ok), np.flatnonzero(~ok)])[:top_k]
    skipped = int(np.argmax(ok)) if ok.any() else len(ok)
    return chosen, centre, opening, skipped
