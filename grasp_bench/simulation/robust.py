"""Robust success: a grasp executed k times, at its pose and under seeded execution errors of
an arm, and the fraction that held."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.config import require
from grasp_bench.simulation.feasibility import lowest_corner, opening_width
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.simulation.trial import GraspTrial, grasp_trial
from grasp_bench.simulation.trial_config import GraspTrialConfig
from grasp_bench.transforms import canonical, quat_multiply

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue

__all__ = ["RobustConfig", "RobustTrial", "execution_poses", "perturbed_poses", "robust_trial"]


@dataclass(frozen=True)
class RobustConfig:
    """How robust_trial perturbs a grasp: k executions, the first at the grasp's own pose,
    the other k - 1 with a seeded execution error of an arm.

    The error: a position offset uniform in [-position_error, position_error] (m) along each
    world axis (a box, not a ball: an arm's per-axis repeatability), and a rotation of an
    angle uniform in [-rotation_error, rotation_error] (rad) about a uniformly random axis
    through the grasp origin, applied in the world frame.
    """

    k: int = 5
    position_error: float = 0.002
    rotation_error: float = float(np.deg2rad(2.0))

    def __post_init__(self) -> None:
        require(self.k >= 1, "k must be >= 1")
        require(self.position_error >= 0 and self.rotation_error >= 0,
                "position_error and rotation_error must be >= 0")


@dataclass(frozen=True)
class RobustTrial:
    """Outcome of robust_trial: the fraction of the k executions that held, each one's
    GraspTrial, and the poses executed (positions (k, 3) m, quaternions (k, 4) w first; row
    0 is the grasp itself)."""

    fraction: float
    trials: tuple[GraspTrial, ...]
    positions: np.ndarray
    quaternions: np.ndarray

    @property
    def held(self) -> np.ndarray:
        """(k,) bool: which executions held."""
        return np.array([t.success for t in self.trials], dtype=bool)


def perturbed_poses(position: np.ndarray, quaternion: np.ndarray, rng: np.random.Generator,
                    cfg: RobustConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The k poses robust_trial executes: row 0 the grasp (position (3,) m, quaternion (4,)
    w first), rows 1..k-1 perturbed by RobustConfig's execution error.

    Draws, in this order, from ``rng``: (k - 1, 3) uniforms for the offsets, (k - 1, 3)
    normals for the axes and (k - 1,) uniforms for the angles, so a Generator keyed by the
    grasp's identity gives the same poses on every machine.
    """
    cfg = cfg if cfg is not None else RobustConfig()
    pos = np.asarray(position, dtype=np.float64)
    q = canonical(np.asarray(quaternion, dtype=np.float64))
    m = cfg.k - 1
    shift = rng.uniform(-1.0, 1.0, (m, 3)) * cfg.position_error
    axis = rng.normal(size=(m, 3))
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    angle = rng.uniform(-1.0, 1.0, m) * cfg.rotation_error
    turn = np.concatenate([np.cos(angle / 2)[:, None], axis * np.sin(angle / 2)[:, None]], 1)
    positions = np.concatenate([pos[None], pos + shift])
    quats = np.concatenate([q[None], canonical(quat_multiply(turn, q))])
    return positions, quats


def execution_poses(position: np.ndarray, quaternion: np.ndarray, width: float,
                    rng: np.random.Generator, robust: RobustConfig | None, g: GripperConfig,
                    cfg: GraspTrialConfig) -> tuple[np.ndarray, np.ndarray]:
    """The k poses a robust trial executes (perturbed_poses), each perturbed one below the
    table raised straight up to the grasp's own lowest corner (see robust_trial)."""
    positions, quats = perturbed_poses(position, quaternion, rng, robust)
    open_w = opening_width(width, g, cfg)
    floor_z = max(lowest_corner(positions[0], quats[0], float(width), open_w, g), 0.0)
    for i in range(1, len(positions)):
        low = lowest_corner(positions[i], quats[i], float(width), open_w, g)
        if low < 0.0:
            positions[i, 2] += floor_z - low
    return positions, quats


def robust_trial(catalogue: Catalogue, name: str, object_pose: np.ndarray,
                 position: np.ndarray, quaternion: np.ndarray, width: float,
                 rng: np.random.Generator, *, robust: RobustConfig | None = None,
                 gripper: Any = None, cfg: GraspTrialConfig | None = None) -> RobustTrial:
    """Execute a grasp ``robust.k`` times, at its pose and at k - 1 poses off it by a seeded
    execution error (see RobustConfig and perturbed_poses); return the fraction that held.

    Parameters
    ----------
    catalogue, name, object_pose, position, quaternion, width, gripper, cfg
        As for grasp_trial.
    rng
        The execution errors' Generator; derive it from the grasp's identity (e.g. a
        SeedSequence keyed by cloud and grasp), never from global state.
    robust
        k and the error sizes (default RobustConfig()).

    Returns
    -------
    RobustTrial
        "Held" is grasp_trial's success: the object lifted by at least ``cfg.min_lift`` and
        touching both fingers after the hold. An execution that no arm could start (the
        perturbed pre-grasp inside the object) counts as not held. A perturbed pose that would
        put the gripper below the table top is raised straight up until its lowest box corner
        is as high as the grasp's own (or at the table top): the arm's error cannot push the
        gripper into the table, which stops it, as a guarded move would.
    """
    g = gripper if gripper is not None else GripperConfig()
    cfg = cfg if cfg is not None else GraspTrialConfig()
    positions, quats = execution_poses(position, quaternion, width, rng, robust, g, cfg)
    trials = tuple(grasp_trial(catalogue, name, object_pose, positions[i], quats[i], width,
                               gripper=g, cfg=cfg) for i in range(len(positions)))
    return RobustTrial(sum(t.success for t in trials) / len(trials), trials, positions, quats)
