"""Your own policy in the loop, through grasp_bench.api only: straight down onto the highest
point of the cloud, closing across the narrow side of the points near it. Run it from this
folder with `grasp-bench declutter loop_policy:make --rounds 10`; a packaged policy is named
in the entry-point group grasp_bench.policies instead (docs/stages/loop.md)."""

from grasp_bench import api  # before numpy: grasp_bench pins numpy's CPU-dependent code

# isort: split
import numpy as np


class HighestPoint:
    name = "highest-point"

    def __init__(self, radius=0.04):
        self.radius = radius

    def __call__(self, obs):
        pts = obs.points.astype(np.float64)
        if len(pts) == 0:
            return api.Grasps.none()  # nothing seen: the round ends
        top = pts[np.argmax(pts[:, 2])]
        near = pts[np.linalg.norm(pts[:, :2] - top[:2], axis=1) < self.radius]
        xy = near[:, :2] - near[:, :2].mean(axis=0)
        narrow = np.append(np.linalg.svd(xy, full_matrices=False)[2][-1], 0.0)
        down = np.array([0.0, 0.0, -1.0])  # approach (x) down, closing (y) across
        q = api.matrix_to_quat(np.column_stack([down, narrow, np.cross(down, narrow)]))
        width = min(float(np.ptp(xy @ narrow[:2])) + 0.02, api.MAX_WIDTH)
        centre = [*near[:, :2].mean(axis=0), max(top[2] - 0.03, 0.04)]
        return api.Grasps([centre], [q], [width])  # ranked best first; one is enough


def make(radius="0.04"):
    """The factory the loop calls, with each --option KEY=VALUE as a string."""
    return HighestPoint(float(radius))
