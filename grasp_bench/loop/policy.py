"""What a policy is to the loop: a capture in, ranked grasps out (docs/stages/loop.md).

A policy is any object with a ``name`` and ``__call__(observation) -> Grasps``; the loop
executes the first grasp it returns and shows it the next capture. Three ways to name one
on the command line (``load_policy``):

- a reference (loop/reference_policies.py): ``oracle``, ``heuristic``, ``constant``,
  ``random``;
- an installed one, by its name in the entry-point group ``grasp_bench.policies`` (the
  mechanism ``grasp_bench.baselines`` uses), whose object is a factory called with the
  ``--option KEY=VALUE`` settings as strings;
- ``module:factory``, a factory importable from the working directory, called the same way.

A reference may be *privileged* (the oracle): it has ``privileged = True`` and is called with
the true scene too (``Truth``). A model must never need it; the loop only hands it over to
policies that say so, and the result records which did.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from grasp_bench.errors import ConfigError

#: The entry-point group that installed policies are found in.
POLICY_GROUP = "grasp_bench.policies"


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


def load_policy(spec: str, options: Mapping[str, str] | None = None) -> Any:
    """The policy ``spec`` names (see the module), made with ``options``."""
    from grasp_bench.loop.reference_policies import REFERENCE_POLICIES, reference_policy

    opts = dict(options or {})
    if spec in REFERENCE_POLICIES:
        return reference_policy(spec, opts)
    factory = _factory(spec)
    try:
        policy = factory(**opts)
    except TypeError as exc:
        raise ConfigError(f"policy {spec!r} does not take these options "
                          f"({', '.join(sorted(opts)) or 'none'}): {exc}") from None
    if not callable(policy):
        raise ConfigError(f"policy {spec!r}: its factory returned {type(policy).__name__}, "
                          "not a callable policy (see docs/stages/loop.md)")
    if not isinstance(getattr(policy, "name", None), str):
        raise ConfigError(f"policy {spec!r} has no name; give it a `name` string attribute")
    return policy


def _factory(spec: str) -> Callable[..., Any]:
    from importlib.metadata import entry_points

    from grasp_bench.loop.reference_policies import REFERENCE_POLICIES

    found = {ep.name: ep for ep in entry_points(group=POLICY_GROUP)}
    if spec in found:
        return found[spec].load()
    module, colon, attr = spec.partition(":")
    if colon and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # MODULE:FACTORY is looked for where the command runs
    if not (colon and module and attr):
        known = sorted(set(REFERENCE_POLICIES) | set(found))
        raise ConfigError(f"unknown policy {spec!r}; give one of {', '.join(known)} or "
                          "MODULE:FACTORY")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"policy {spec!r}: cannot import {attr!r} from {module!r} ({exc}); "
                          "run from the folder that holds the module") from None
    if not callable(obj):
        raise ConfigError(f"policy {spec!r} is not a factory (a callable)")
    return obj
