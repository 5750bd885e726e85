"""The starts a person would try, for the annealing to begin from beside its random
ones, and for the heuristic reference (scoring/references.py) to submit unchanged:

- ``top``: straight down onto the middle of the cloud, closing across its narrow horizontal
  axis (turned by 0, 30, -30, 60 and 90 degrees), as deep as the palm allows over the
  object's top with the fingertips clear of the table, opened 2 cm wider than the cloud
  across the fingers;
- ``side``: horizontal approaches at the height of the centre of mass (half the object's
  height: the cloud sees the top and one side, so its own mean is biased upwards), along the
  narrow axis' normal and along the reach direction (+y) and 30 degrees either side of it,
  closing horizontally across the object, as deep as the palm allows;
- ``rim``: pinches of a wall or rim from above, at the outermost point in four directions
  about the middle, closing radially across the wall, the fingertips clear of whatever lies
  under them (a bowl's inside, a plate's well, the table).

Every start is anchored on a cloud point, as the dataset's per-point format needs: the
point nearest the approach line through the centre the rule chose, and the centre moved onto
that point's line (by the point spacing, a few millimetres), ``offset`` along the approach
from the point (position = point - offset * x axis, positive when the centre is drawn back
behind the point, negative when it lies deeper). None of this knows the object's class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.transforms import canonical, matrix_to_quat

#: The rule's fingertips stay this far (m) above the table (or whatever lies under them), so
#: that an execution error of a few millimetres does not put them into it.
TIP_CLEARANCE = 0.004
#: ... and its palm this far clear of the object's nearest point.
PALM_CLEARANCE = 0.005
#: Opening beyond the cloud's extent across the fingers (m).
WIDTH_MARGIN = 0.02
#: The top-down turns of the closing axis from the narrow axis (degrees), best first.
TOP_TURNS = (0.0, 30.0, -30.0, 60.0, 90.0)
#: Opening of a rim pinch (m): a wall or rim a few millimetres thick, with room either side.
RIM_WIDTH = 0.03
#: Side grasps need an object at least this high (m): the pads are 27 mm tall.
SIDE_MIN_HEIGHT = 0.025

Grasp = tuple[np.ndarray, np.ndarray, float]


@dataclass(frozen=True)
class Starts:
    """Starts (s of them) anchored on cloud points: ``index`` (s,), ``quaternion`` (s, 4)
    w-first canonical, ``width`` (s,), ``offset`` (s,) along the approach from the point to
    the centre, ``kind`` (s,) "top", "side" or "rim"."""

    index: np.ndarray
    quaternion: np.ndarray
    width: np.ndarray
    offset: np.ndarray
    kind: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.index)

    def position(self, points: np.ndarray) -> np.ndarray:
        """The grasp centres (s, 3) on ``points``, the cloud the starts were made on."""
        from grasp_bench.transforms import quat_to_matrix

        x = quat_to_matrix(self.quaternion)[:, :, 0]
        out: np.ndarray = np.asarray(points, np.float64)[self.index] - self.offset[:, None] * x
        return out


def _frame(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Canonical quaternion of the frame with approach ``x`` and closing axis ``y`` (unit,
    perpendicular)."""
    rot = np.stack([x, y, np.cross(x, y)], axis=1)
    return canonical(matrix_to_quat(rot))


def top_down(points: np.ndarray, turn: float = 0.0, gripper: GripperConfig | None = None
             ) -> Grasp:
    """The rule's top-down grasp of a cloud (n, 3) (world frame, table at z = 0): approach
    straight down, closing along the cloud's narrow horizontal axis turned by ``turn`` rad;
    returns (position (3,), quaternion (4,), width)."""
    g = gripper or GripperConfig()
    pts = np.asarray(points, dtype=np.float64)
    xy = pts[:, :2]
    centre = xy.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((xy - centre).T))
    minor = axes[:, 0]
    c, s = np.cos(turn), np.sin(turn)
    closing = np.array([c * minor[0] - s * minor[1], s * minor[0] + c * minor[1]])
    along = np.array([-closing[1], closing[0]])
    half_pad = g.pad_length / 2
    # Deepest centre with the palm (finger_back behind the pads) above the object's top, but
    # never with the fingertips lower than the clearance.
    top = float(pts[:, 2].max())
    z = max(half_pad + TIP_CLEARANCE, top - (half_pad + g.finger_back) + PALM_CLEARANCE)
    # The fingers pass around everything at or above their tips.
    band = xy[pts[:, 2] >= z - half_pad]
    band = band if len(band) else xy
    across, length = band @ closing, band @ along
    mid = closing * (across.min() + across.max()) / 2 + along * (length.min() + length.max()) / 2
    width = float(min(g.max_width, across.max() - across.min() + WIDTH_MARGIN))
    q = _frame(np.array([0.0, 0.0, -1.0]), np.array([closing[0], closing[1], 0.0]))
    return np.array([mid[0], mid[1], z]), q, width


def _side(points: np.ndarray, approach: np.ndarray, g: GripperConfig) -> Grasp | None:
    """A horizontal grasp along unit ``approach`` (3,) at half the object's height through
    the middle of the cloud, or None if the object is too low for the pads."""
    pts = np.asarray(points, dtype=np.float64)
    top = float(pts[:, 2].max())
    if top < SIDE_MIN_HEIGHT:
        return None
    x = approach / np.linalg.norm(approach)
    y = np.array([-x[1], x[0], 0.0])
    z = max(top / 2, g.pad_width / 2 + TIP_CLEARANCE)
    mid = np.array([*pts[:, :2].mean(axis=0), z])
    local = (pts - mid) @ np.stack([x, y, np.array([0.0, 0.0, 1.0])], axis=1)
    band = local[np.abs(local[:, 2]) <= g.pad_width / 2]
    if len(band) == 0:
        return None
    # The palm, finger_back behind the pads, stays clear of the nearest point of the band.
    back = g.pad_length / 2 + g.finger_back - PALM_CLEARANCE
    near = float(band[:, 0].min())
    shift = max(0.0, -back - near)
    mid = mid + shift * x
    inside = band[np.abs(band[:, 0] - shift) <= g.pad_length / 2]
    inside = inside if len(inside) else band
    across = inside[:, 1]
    centre_y = float(across.min() + across.max()) / 2
    width = float(min(g.max_width, across.max() - across.min() + WIDTH_MARGIN))
    return mid + centre_y * y, _frame(x, y), width


def _rim(points: np.ndarray, direction: np.ndarray, g: GripperConfig) -> Grasp | None:
    """A top-down pinch of the wall at the cloud's outermost point in its upper half within
    25 degrees of the horizontal unit ``direction`` from its middle, closing radially, or
    None if there is none or the fingertips would pass above it."""
    pts = np.asarray(points, dtype=np.float64)
    mid = pts[:, :2].mean(axis=0)
    rel = pts[:, :2] - mid
    r = np.linalg.norm(rel, axis=1)
    cos = (rel @ direction) / np.maximum(r, 1e-12)
    # The rim or wall top: among the upper half of the cloud (an upturned bowl's rim is on
    # the table, out of reach).
    cone = np.flatnonzero((cos >= np.cos(np.radians(25.0))) & (pts[:, 2] >= pts[:, 2].max() / 2))
    if len(cone) == 0:
        return None
    radial = rel @ direction
    outer = cone[np.argmax(radial[cone])]
    # A wall is a few millimetres thick: the centre sits just inside the outer surface.
    u = np.array([direction[0], direction[1], 0.0])
    centre_xy = pts[outer, :2] - direction * 0.004
    tangent = np.array([-direction[1], direction[0]])
    w = RIM_WIDTH
    # Whatever lies under either finger (its footprint with 2 mm to spare) keeps its tip up.
    low = 0.0
    for side in (-1.0, 1.0):
        at = centre_xy + side * direction * (w / 2 + g.pad_thickness / 2)
        d = pts[:, :2] - at
        under = (np.abs(d @ direction) <= g.pad_thickness / 2 + 0.002) & (
            np.abs(d @ tangent) <= g.pad_width / 2 + 0.002)
        if under.any():
            low = max(low, float(pts[under, 2].max()))
    z = low + TIP_CLEARANCE + g.pad_length / 2
    if z - g.pad_length / 2 >= float(pts[outer, 2]):
        return None  # the fingertips would pass above the wall
    return np.array([centre_xy[0], centre_xy[1], z]), _frame(np.array([0.0, 0.0, -1.0]), u), w


def anchor(points: np.ndarray, grasps: list[Grasp], kinds: list[str]) -> Starts:
    """Anchor grasps (centre, quaternion, width) on their nearest cloud points (the module)."""
    from grasp_bench.transforms import quat_to_matrix

    pts = np.asarray(points, dtype=np.float64)
    idx, quat, width, offset = [], [], [], []
    for centre, q, w in grasps:
        x = quat_to_matrix(q[None])[0][:, 0]
        rel = pts - centre
        along = rel @ x
        perp = np.linalg.norm(rel - along[:, None] * x, axis=1)
        p = int(np.argmin(perp))
        # The centre moved onto the line through point p: position = p - offset * x.
        idx.append(p)
        quat.append(q)
        width.append(w)
        offset.append(float(along[p]))
    return Starts(np.asarray(idx, np.int64), np.asarray(quat, np.float64).reshape(-1, 4),
                  np.asarray(width, np.float64), np.asarray(offset, np.float64), tuple(kinds))


def person_starts(points: np.ndarray, gripper: GripperConfig | None = None,
                  min_approach_y: float = -0.5) -> Starts:
    """The starts of the module for a cloud (n, 3), world frame, table at z = 0; side
    approaches keep their y component >= ``min_approach_y`` (annealing's reach bound)."""
    g = gripper or GripperConfig()
    pts = np.asarray(points, dtype=np.float64)
    grasps: list[Grasp] = [top_down(pts, np.deg2rad(t), g) for t in TOP_TURNS]
    kinds = ["top"] * len(grasps)
    xy = pts[:, :2] - pts[:, :2].mean(axis=0)
    _, axes = np.linalg.eigh(np.cov(xy.T))
    major = axes[:, 1] * (1.0 if axes[1, 1] >= 0 else -1.0)
    side_dirs = [major]
    for a in (0.0, 30.0, -30.0):
        t = np.deg2rad(90.0 + a)
        side_dirs.append(np.array([np.cos(t), np.sin(t)]))
    for d in side_dirs:
        if d[1] >= min_approach_y:
            s = _side(pts, np.array([d[0], d[1], 0.0]), g)
            if s is not None:
                grasps.append(s)
                kinds.append("side")
    for a in (0.0, 90.0, 180.0, 270.0):
        t = np.deg2rad(a)
        d = np.array([np.cos(t) * major[0] - np.sin(t) * major[1],
                      np.sin(t) * major[0] + np.cos(t) * major[1]])
        r = _rim(pts, d, g)
        if r is not None:
            grasps.append(r)
            kinds.append("rim")
    return anchor(pts, grasps, kinds)
