"""The reference policies of the loop, the rows every loop table carries:

- ``oracle`` (privileged: it sees the true scene): each object it may lift (every object on
  declutter, the target's class on the target task) labelled on the current capture by the
  annealer (labelling/), against the true meshes of the whole scene as it lies now; its
  collision-free grasps taken best fitness first, object by object from the highest down,
  then the rule's grasps, and up to ``candidates`` of them executed in physics on the true
  scene (the trial the loop runs); the first that lifted its object is ranked first. The
  ceiling: with no execution error the loop's execution is that same trial. An object that
  has not moved keeps its labels (in its own frame) for the round's next attempts. Where none
  of its candidates holds, every object is labelled again with ``escalate`` times the grasps
  and ``escalate`` times the candidates are tried; where none of those holds either, it
  returns no grasp (it knows that nothing it found lifts, and the round ends, as VGN's policy
  ends one when it detects no grasp): with no execution error every grasp it executes holds.
  On the target task, where no grasp of a target holds, it first lifts another object out of
  the way (a failed attempt there, one of the two a round allows).
- ``heuristic`` (the rule): scoring/scene_references.heuristic_grasps, the clutter rule of
  the single-shot table (top-down on the highest cluster that fits the stroke), class-blind.
- ``constant``: scoring/scene_references' constant grasp, every time.
- ``random``: a random cloud point, rotation and opening, from the observation's seed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from grasp_bench.errors import ConfigError
from grasp_bench.loop.policy import Grasps, Observation, Truth

REFERENCE_POLICIES = ("oracle", "heuristic", "constant", "random")

#: An object that moved less than this (m, and ANGLE rad) keeps the oracle's labels.
STILL = 0.001
STILL_ANGLE = 0.02


class HeuristicPolicy:
    name = "heuristic"

    def __call__(self, obs: Observation) -> Grasps:
        from grasp_bench.scoring.scene_references import heuristic_grasps

        if len(obs.points) == 0:
            return Grasps.none()
        return Grasps.of(heuristic_grasps(obs.points.astype(np.float64)))


class ConstantPolicy:
    name = "constant"

    def __call__(self, obs: Observation) -> Grasps:
        from grasp_bench.scoring.scene_references import CONSTANT_HEIGHT

        mid = (obs.workspace[0] + obs.workspace[1]) / 2
        return Grasps.of([(np.array([mid[0], mid[1], CONSTANT_HEIGHT]),
                           np.array([0.0, 0.70710678, 0.70710678, 0.0]), 0.08)])


class RandomPolicy:
    name = "random"

    def __call__(self, obs: Observation) -> Grasps:
        from grasp_bench.scoring.scene_references import RANKS
        from grasp_bench.scoring.validate import MAX_WIDTH
        from grasp_bench.transforms import canonical

        if len(obs.points) == 0:
            return Grasps.none()
        rng = np.random.default_rng(obs.seed)
        pts = obs.points.astype(np.float64)
        rows = rng.choice(len(pts), min(RANKS, len(pts)), replace=False)
        return Grasps.of([(pts[i], canonical(rng.standard_normal(4)),
                           float(rng.uniform(0, MAX_WIDTH))) for i in rows])


class OraclePolicy:
    """See the module. ``candidates``: trials per attempt; ``n_grasps``, ``iterations``: the
    annealer's (the clutter dataset's labeller otherwise); ``min_points``: the fewest cloud
    points an object needs to be labelled."""

    name = "oracle"
    privileged = True

    def __init__(self, candidates: int = 12, n_grasps: int = 60, iterations: int = 60,
                 min_points: int = 32, escalate: int = 4):
        from grasp_bench.labelling.annealing import load_label_config

        if min(candidates, n_grasps, iterations, min_points, escalate) < 1:
            raise ConfigError("oracle options candidates, n_grasps, iterations, min_points and "
                              "escalate must be >= 1")
        if max(candidates, n_grasps, escalate) > 10_000 or iterations > 10_000:
            raise ConfigError("oracle options candidates, n_grasps, iterations and escalate "
                              "must be <= 10000")
        self.candidates, self.min_points, self.escalate = candidates, min_points, escalate
        self.label = replace(load_label_config("default"), n_grasps=n_grasps,
                             iterations=iterations, collision_mesh="true")
        #: Per object name: (its pose when labelled, its kept grasps in its own frame).
        self._cache: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray]] = {}

    def settings(self) -> dict[str, Any]:
        return {"candidates": self.candidates, "n_grasps": self.label.n_grasps,
                "iterations": self.label.iterations, "min_points": self.min_points,
                "escalate": self.escalate}

    def __call__(self, obs: Observation, truth: Truth) -> Grasps:
        if obs.attempt == 0:
            self._cache.clear()
        inst = np.asarray(truth.instance, dtype=np.int64)
        counts = np.bincount(inst[inst >= 0], minlength=len(truth.names))
        wanted = [i for i in range(len(truth.names)) if counts[i] >= self.min_points
                  and (obs.target_class is None or truth.class_ids[i] == obs.target_class)]
        # Highest object first: what lies on top is what a person would take.
        wanted.sort(key=lambda i: -float(obs.points[inst == i, 2].max()))
        order = self._ranked(obs, truth, inst, wanted, self.label, fresh=False)
        win = self._first_held(obs, truth, order, self.candidates)
        if win is None and self.escalate > 1:
            more = replace(self.label, n_grasps=self.label.n_grasps * self.escalate)
            order = self._ranked(obs, truth, inst, wanted, more, fresh=True)
            win = self._first_held(obs, truth, order, self.candidates * self.escalate)
        if win is None and obs.target_class is not None:
            # No target grasp holds: lift another object out of its way (a failed attempt on
            # this task, one of the two a round allows), as a person clears a pile.
            others = [i for i in range(len(truth.names))
                      if counts[i] >= self.min_points and i not in wanted]
            others.sort(key=lambda i: -float(obs.points[inst == i, 2].max()))
            order = self._ranked(obs, truth, inst, others, self.label, fresh=False)
            win = self._first_held(obs, truth, order, self.candidates, any_object=True)
        if win is None:  # it knows nothing it found holds: it stops, as VGN's policy does
            return Grasps.none()
        return Grasps.of([order[win], *order[:win], *order[win + 1:]])

    def _ranked(self, obs: Observation, truth: Truth, inst: np.ndarray, wanted: list[int],
                label: Any, fresh: bool) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """The wanted objects' grasps, rank by rank across objects, then the rule's; labels
        kept from earlier attempts where the object is still (unless ``fresh``)."""
        from grasp_bench.simulation.collision import CollisionScene

        collision: CollisionScene | None = None
        per_object: list[list[tuple[np.ndarray, np.ndarray, float]]] = []
        for i in wanted:
            name, pose = truth.names[i], truth.poses[i]
            hit = self._cache.get(name)
            if hit is None or fresh or not _still(hit[0], pose):
                if collision is None:
                    collision = CollisionScene(truth.model.vertices, truth.model.faces)
                hit = self._labels(obs, inst, i, pose, collision, label)
                self._cache[name] = hit
            _, local_pos, local_rot, widths, _ = hit
            world_pos = local_pos @ pose[:3, :3].T + pose[:3, 3]
            world_rot = np.einsum("ij,njk->nik", pose[:3, :3], local_rot)
            per_object.append([(world_pos[k], _quat(world_rot[k]), float(widths[k]))
                               for k in range(len(widths))])
        order: list[tuple[np.ndarray, np.ndarray, float]] = [
            g for rank in range(max(map(len, per_object), default=0))
                 for obj in per_object if rank < len(obj) for g in [obj[rank]]]
        # Then the rule's grasps: the ceiling is never under the rule for want of a label.
        rule = HeuristicPolicy()(obs)
        return order + [(rule.positions[k], rule.quaternions[k], float(rule.widths[k]))
                        for k in range(len(rule))]

    @staticmethod
    def _first_held(obs: Observation, truth: Truth,
                    order: list[tuple[np.ndarray, np.ndarray, float]], budget: int,
                    any_object: bool = False) -> int | None:
        """The index of the first of ``order``'s first ``budget`` grasps that lifts (the
        target's class, on the target task, unless ``any_object``) in the true scene, or
        None."""
        from grasp_bench.simulation.scene_trial import scene_trial

        for k, (pos, quat, width) in enumerate(order[:budget]):
            trial = scene_trial(truth.model, pos, quat, width, gripper=truth.gripper,
                                cfg=truth.trial)
            if trial.success and (obs.target_class is None or any_object
                                  or truth.class_ids[trial.grasped] == obs.target_class):
                return k
        return None

    def _labels(self, obs: Observation, inst: np.ndarray, i: int, pose: np.ndarray,
                collision: Any, label: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray]:
        """Object i's kept grasps, best fitness first, in its own frame."""
        from grasp_bench.labelling.annealing import label_cloud
        from grasp_bench.transforms import quat_to_matrix

        rows = np.flatnonzero(inst == i)
        rng = np.random.default_rng(np.random.SeedSequence([obs.seed, i]))
        lab = label_cloud(obs.points[rows].astype(np.float64),
                          obs.normals[rows].astype(np.float64), label, rng,
                          collision=collision)
        # Not only those over the dataset's threshold: physics decides here.
        keep = np.flatnonzero(~lab.colliding & (lab.fitness > 0))
        keep = keep[np.argsort(-lab.fitness[keep], kind="stable")]
        inv = np.linalg.inv(pose)
        pos = lab.position[keep] @ inv[:3, :3].T + inv[:3, 3]
        rot = np.stack([inv[:3, :3] @ quat_to_matrix(q) for q in lab.quaternion[keep]]) \
            if len(keep) else np.zeros((0, 3, 3))
        return pose.copy(), pos, rot, lab.width[keep], lab.fitness[keep]


def _still(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two poses are within STILL and STILL_ANGLE of each other."""
    turn = a[:3, :3].T @ b[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])) < STILL and angle < STILL_ANGLE


def _quat(rot: np.ndarray) -> np.ndarray:
    from grasp_bench.transforms import canonical, matrix_to_quat

    return canonical(matrix_to_quat(rot))


def reference_policy(name: str, options: dict[str, str]) -> Any:
    """Reference ``name`` made with ``options`` (strings, as the command line gives them)."""
    if name != "oracle":
        if options:
            raise ConfigError(f"reference policy {name!r} takes no options "
                              f"(got {', '.join(sorted(options))})")
        return {"heuristic": HeuristicPolicy, "constant": ConstantPolicy,
                "random": RandomPolicy}[name]()
    known = {"candidates", "n_grasps", "iterations", "min_points", "escalate"}
    bad = sorted(set(options) - known)
    if bad:
        raise ConfigError(f"oracle has no option {bad[0]!r}; its options are "
                          f"{', '.join(sorted(known))}")
    try:
        values = {k: int(v) for k, v in options.items()}
    except ValueError:
        raise ConfigError("oracle options take whole numbers, e.g. --option candidates=8"
                          ) from None
    return OraclePolicy(**values)
