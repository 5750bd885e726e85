"""What a policy is to the loop: a capture in, ranked grasps out (docs/stages/loop.md).

A policy is any object with a ``name`` and ``__call__(observation) -> Grasps``; the loop
executes the first grasp it returns and shows it the next capture (loop/registry.py finds
one by name).

A reference may be *privileged* (the oracle): it has ``privileged = True`` and is called with
the true scene too (``Truth``). A model must never need it; the loop only hands it over to
policies that say so, and the result records which did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from grasp_bench.errors import ConfigError


@dataclass(frozen=True)
class Observation:
    """What a policy sees before an attempt.

    ``points``, ``normals`` (n, 3) float32: the preprocessed single-view cloud in the world
    frame (metres; z up, the table at z = 0), table points cut. ``camera_pose`` (4, 4): the
    camera in the world. ``workspace``: its square's (x, y) corners, low and high.
    ``target_class``: the class id to lift (grasp_bench.classes order) on the target task,
    None on declutter. ``attempt``: 0 for a round's first capture. ``seed``: an integer the
    policy may draw from, fixed by the round and attempt (so a random policy is the same on
    every run and worker).
    """

    points: np.ndarray
    normals: np.ndarray
    camera_pose: np.ndarray
    workspace: tuple[np.ndarray, np.ndarray]
    target_class: int | None
    attempt: int
    seed: int


@dataclass(frozen=True)
class Truth:
    """The true scene, for privileged references only: each object's catalogue name, pose
    (n, 4, 4) and class id, each cloud point's object (``instance``, -1 for the table), and
    what the loop executes grasps in (a simulation.scene_trial.SceneModel, with the trial's
    gripper and config)."""

    names: tuple[str, ...]
    poses: np.ndarray
    class_ids: np.ndarray
    instance: np.ndarray
    model: Any
    gripper: Any
    trial: Any


@dataclass(frozen=True)
class Grasps:
    """Ranked grasps, best first: ``positions`` (k, 3) m world, ``quaternions`` (k, 4) w
    first (the gripper frame of docs/CONVENTIONS: x approach, y closing), ``widths`` (k,) m.
    k = 0 means the policy has no grasp for this scene (the round ends)."""

    positions: np.ndarray
    quaternions: np.ndarray
    widths: np.ndarray

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        quat = np.asarray(self.quaternions, dtype=np.float64).reshape(-1, 4)
        width = np.asarray(self.widths, dtype=np.float64).reshape(-1)
        if not len(pos) == len(quat) == len(width):
            raise ConfigError(f"a policy returned {len(pos)} positions, {len(quat)} "
                              f"quaternions and {len(width)} widths; give one of each a grasp")
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()
                and np.isfinite(width).all()):
            raise ConfigError("a policy returned a grasp with NaN or infinity; return finite "
                              "grasps, or none")
        norms = np.linalg.norm(quat, axis=1)
        if (norms < 1e-9).any():
            raise ConfigError("a policy returned a zero quaternion; return unit quaternions")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "quaternions", quat / norms[:, None])
        object.__setattr__(self, "widths", width)

    def __len__(self) -> int:
        return len(self.widths)

    @classmethod
    def none(cls) -> Grasps:
        return cls(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0))

    @classmethod
    def of(cls, grasps: list[tuple[np.ndarray, np.ndarray, float]]) -> Grasps:
        """From (position, quaternion, width) tuples."""
        if not grasps:
            return cls.none()
        return cls(np.array([g[0] for g in grasps]), np.array([g[1] for g in grasps]),
                   np.array([g[2] for g in grasps]))


@runtime_checkable
class Policy(Protocol):
    """A capture in, ranked grasps out (a privileged one also takes ``truth``)."""

    name: str

    def __call__(self, observation: Observation) -> Grasps: ...
