"""The Robotiq 2F-140 as the thesis models it: three boxes (two fingers, one palm) in the
grasp frame of DESIGN §3, and the wrist and pre-grasp poses of a grasp.

Grasp frame: origin at the centre of the gap between the finger pads, x the approach
direction (palm towards object), y the closing direction, z = x × y. All sizes are metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_bench.config import require
from grasp_bench.transforms import quat_to_matrix


@dataclass(frozen=True)
class GripperConfig:
    """Box sizes from the real gripper (Robotiq 2F-140 data sheet and its ROS URDF).

    The pad is 65 mm long (along x), 27 mm wide (z) and 7.5 mm thick (y); each finger box
    is the pad plus ``finger_back`` of the finger link behind it (the link is as wide as the
    pad), so a finger reaches from x = -(pad_length / 2 + finger_back) to +pad_length / 2.
    The palm box (the gripper base, 100 mm deep, 85 mm across the closing direction, 75 mm
    across z) sits right behind the fingers, and its back face is the wrist flange. The
    thesis' wrist offset (0.15 m behind the grasp centre) fixes where that is:
    pad_length / 2 + finger_back + palm_depth = 0.0325 + 0.0175 + 0.10 = 0.15.
    """

    max_width: float = 0.140
    pad_length: float = 0.065
    pad_width: float = 0.027
    pad_thickness: float = 0.0075
    finger_back: float = 0.0175
    palm_depth: float = 0.100
    palm_width: float = 0.085
    palm_height: float = 0.075
    #: The pre-grasp pose is this far behind the grasp along -x (the thesis: 0.20 m).
    pregrasp_offset: float = 0.20
    #: Grip force limit of each finger (N); the 2F-140 grips with 10-125 N.
    grip_force: float = 60.0

    def __post_init__(self) -> None:
        require(self.max_width > 0 and min(self.pad_length, self.pad_width,
                                           self.pad_thickness, self.palm_depth,
                                           self.palm_width, self.palm_height) > 0,
                "gripper sizes must be > 0")
        require(self.finger_back >= 0 and self.pregrasp_offset >= 0,
                "finger_back and pregrasp_offset must be >= 0")
        require(10.0 <= self.grip_force <= 125.0, "grip_force must be 10-125 N (the 2F-140's)")

    @property
    def wrist_offset(self) -> float:
        """Distance (m) from the grasp centre back to the wrist flange along -x."""
        return self.pad_length / 2 + self.finger_back + self.palm_depth


#: Box indices in the arrays gripper_boxes returns.
LEFT, RIGHT, PALM = 0, 1, 2


def gripper_boxes(width: np.ndarray | float, cfg: GripperConfig
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The three boxes at opening ``width`` (..., m) in the grasp frame: centres (..., 3, 3)
    and half extents (..., 3, 3), boxes in the order LEFT (-y finger), RIGHT (+y), PALM."""
    w = np.asarray(width, dtype=np.float64)
    finger_len = cfg.pad_length + cfg.finger_back
    finger_x = cfg.pad_length / 2 - finger_len / 2
    off = w / 2 + cfg.pad_thickness / 2
    centres = np.zeros((*w.shape, 3, 3))
    centres[..., LEFT, 0] = finger_x
    centres[..., LEFT, 1] = -off
    centres[..., RIGHT, 0] = finger_x
    centres[..., RIGHT, 1] = off
    centres[..., PALM, 0] = -(finger_len - cfg.pad_length / 2) - cfg.palm_depth / 2
    half = np.zeros((*w.shape, 3, 3))
    half[..., :2, :] = np.array([finger_len, cfg.pad_thickness, cfg.pad_width]) / 2
    half[..., PALM, :] = np.array([cfg.palm_depth, cfg.palm_width, cfg.palm_height]) / 2
    return centres, half


def world_boxes(position: np.ndarray, quaternion: np.ndarray, width: np.ndarray | float,
                cfg: GripperConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The boxes of grasps (position (..., 3), quaternion (..., 4) w-first, width (...)) in
    the world: centres (..., 3, 3), rotations (..., 3, 3) (the grasp's, shared by its three
    boxes) and half extents (..., 3, 3)."""
    rot = quat_to_matrix(quaternion)
    local, half = gripper_boxes(width, cfg)
    pos = np.asarray(position, dtype=np.float64)
    # Element-wise rather than matmul (no BLAS: the same bits on every CPU).
    centres = pos[..., None, :] + sum(rot[..., None, :, k] * local[..., k:k + 1]
                                      for k in range(3))
    return centres, rot, half


def box_corners(centres: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The 8 corners (..., 3, 8, 3) of boxes (centres (..., 3, 3), one rotation (..., 3, 3)
    per grasp, half extents (..., 3, 3))."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                     dtype=np.float64)
    local = half[..., None, :] * signs  # (..., 3, 8, 3)
    r = rot[..., None, None, :, :]
    return centres[..., None, :] + sum(r[..., :, k] * local[..., k:k + 1] for k in range(3))


def wrist_pose(position: np.ndarray, quaternion: np.ndarray, cfg: GripperConfig,
               back: float = 0.0) -> np.ndarray:
    """(4, 4) world pose of the wrist flange for a grasp, ``back`` metres further along -x
    (``cfg.pregrasp_offset`` for the pre-grasp). The flange frame has the grasp's axes."""
    rot = quat_to_matrix(quaternion)
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = np.asarray(position, dtype=np.float64) - rot[:, 0] * (cfg.wrist_offset + back)
    return m


def gripper_mesh(position: np.ndarray, quaternion: np.ndarray, width: float,
                 cfg: GripperConfig) -> tuple[np.ndarray, np.ndarray]:
    """The three boxes of one grasp as one triangle mesh (vertices (24, 3), faces (36, 3)),
    for pictures."""
    centres, rot, half = world_boxes(np.asarray(position), np.asarray(quaternion),
                                     np.asarray(width), cfg)
    corners = box_corners(centres, rot, half)  # (3, 8, 3)
    # Corner index = 4 sx + 2 sy + sz (0 for -, 1 for +): the 12 outward triangles of a box.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    faces = np.concatenate([tri + 8 * i for i in range(3)])
    return corners.reshape(-1, 3), faces
