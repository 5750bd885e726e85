"""The clutter protocols in the loop (docs/stages/loop.md): VGN's and GIGA's clutter removal
("declutter") and target grasping, one round at a time.

A round is a fresh scene of ``objects`` catalogue objects laid out as a pile or packed
(sensing/clutter.py), seeded by its identity (kind, seed, round). Each attempt: the scene as
it lies is captured (sensing/scene_capture.capture_layout), the policy returns ranked grasps,
the first is executed in physics with every object on the table
(simulation/scene_trial.py); an object lifted and held leaves the table, the rest are set down
where the trial left them and settled again, and any whose centre left the workspace is
removed. Success on declutter: the grasp lifted and held an object; on the target task: an
object of the round's target class (drawn from the classes on the table at the start).

A round ends when the table is clear (declutter) or its targets are gone (target), after
``max_failures`` failures in a row, when the policy returns no grasp, when the capture has too
few points to show, or after ``max_attempts``. Every constant is a field of LoopConfig, and
the result records the config whole.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.config import canonical_json, load_preset, require
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.loop.policy import Grasps, Observation, Truth
from grasp_bench.seeds import seed_for
from grasp_bench.sensing.clutter import KINDS
from grasp_bench.sensing.scene_capture import SceneCaptureConfig
from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.simulation.robust import RobustConfig
from grasp_bench.simulation.trial_config import GraspTrialConfig

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue

TASKS = ("declutter", "target")
OBJECT_SETS = ("catalogue", "novel")
#: Upper bounds checked when a config is loaded: a typo must not mean days of work.
BOUNDS = {"rounds": 10_000, "objects": 8, "seeds": 100, "max_attempts": 100}


@dataclass(frozen=True)
class LoopConfig:
    """Every constant of a loop run. ``seeds``: the protocol's seeds (each a different set of
    rounds); ``object_set``: the catalogue set the objects come from ("catalogue": the
    familiar objects, "novel"); ``execution_error``: when true, every executed grasp is moved
    by one seeded draw of ``robust``'s arm error first (off: VGN's and GIGA's protocol)."""

    name: str = "grasp_bench-loop"
    version: str = "0.1.0"
    task: str = "declutter"
    kind: str = "pile"
    rounds: int = 100
    objects: int = 5
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    master_seed: int = 2026
    object_set: str = "catalogue"
    #: Failures in a row that end a round (VGN's MAX_CONSECUTIVE_FAILURES).
    max_failures: int = 2
    #: Attempts after which a round ends whatever happens (a guard: 2 failures end most).
    max_attempts: int = 20
    execution_error: bool = False
    robust: RobustConfig = field(default_factory=RobustConfig)
    #: The scene-capture preset the policy sees through (the clutter dataset's: a model
    #: trained on it meets the same sensor), with its fewest points to keep a cloud replaced
    #: by ``min_points`` (a last small object alone must still be seen).
    capture_preset: str = "default"
    min_points: int = 16
    trial: GraspTrialConfig = field(default_factory=GraspTrialConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)

    def __post_init__(self) -> None:
        require(self.task in TASKS, f"task must be one of {', '.join(TASKS)}")
        require(self.kind in KINDS, f"kind must be one of {', '.join(KINDS)}")
        require(self.object_set in OBJECT_SETS,
                f"object_set must be one of {', '.join(OBJECT_SETS)}")
        require(1 <= self.rounds <= BOUNDS["rounds"],
                f"rounds must be 1..{BOUNDS['rounds']}")
        require(1 <= self.objects <= BOUNDS["objects"],
                f"objects must be 1..{BOUNDS['objects']}")
        require(1 <= len(self.seeds) <= BOUNDS["seeds"] and len(set(self.seeds)) == len(
            self.seeds) and all(0 <= s < 2 ** 31 for s in self.seeds),
                f"seeds must be 1..{BOUNDS['seeds']} distinct integers >= 0")
        require(self.max_failures >= 1, "max_failures must be >= 1")
        require(1 <= self.max_attempts <= BOUNDS["max_attempts"],
                f"max_attempts must be 1..{BOUNDS['max_attempts']}")
        require(0 <= self.master_seed < 2 ** 63, "master_seed must be >= 0")
        require(self.min_points >= 1, "min_points must be >= 1")

    @cached_property
    def capture(self) -> SceneCaptureConfig:
        """The resolved scene capture (capture_preset with min_points)."""
        from dataclasses import replace

        from grasp_bench.sensing.scene_capture import load_scene_capture_config

        cap = load_scene_capture_config(self.capture_preset)
        return replace(cap, preprocess=replace(cap.preprocess, min_points=self.min_points))

    def as_dict(self) -> dict[str, Any]:
        """The config with its capture resolved: what a result records."""
        from dataclasses import asdict

        return {**asdict(self), "capture": asdict(self.capture)}

    def config_hash(self) -> str:
        """sha256 of the config's canonical JSON: the run's identity."""
        return hashlib.sha256(canonical_json(self.as_dict()).encode()).hexdigest()

    def protocol_hash(self, catalogue_sha256: str) -> str:
        """sha256 of what decides a round: every field but the rounds and seeds counted, and
        the catalogue's manifest (its sha256: the objects, their masses and frictions). Runs
        of one protocol with other seeds or more rounds share it (the leaderboard's key)."""
        data = {k: v for k, v in self.as_dict().items() if k not in ("rounds", "seeds")}
        data["catalogue_sha256"] = catalogue_sha256
        return hashlib.sha256(canonical_json(data).encode()).hexdigest()


def load_loop_config(name_or_path: str | Path = "default") -> LoopConfig:
    """A shipped loop preset (``presets/loop-NAME.toml``) or a TOML file."""
    return load_preset(LoopConfig, name_or_path, "loop")


@dataclass
class RoundState:
    """A round as it goes (loop.protocol.run_round's record, for pictures): each attempt's
    capture and the grasp executed (None where the policy gave none), then one capture of
    the scene as the round left it."""

    captures: list[Any] = field(default_factory=list)
    grasps: list[tuple[np.ndarray, np.ndarray, float] | None] = field(default_factory=list)


def round_seed(cfg: LoopConfig, seed: int, index: int, *more: str | int
               ) -> np.random.SeedSequence:
    """A round's seed (and its parts'): keyed by kind, protocol seed and round, never by
    task or policy, so that every policy and both tasks meet the same scenes."""
    return seed_for(cfg.master_seed, "loop", cfg.kind, seed, index, *more)


def round_objects(catalogue: Catalogue, cfg: LoopConfig, seed: int, index: int) -> list[str]:
    """The objects a round starts with, drawn without repeats from ``cfg.object_set``."""
    names = sorted(e.name for e in catalogue.select([cfg.object_set]))
    if not names:
        raise ConfigError(f"the catalogue has no {cfg.object_set!r} objects for the loop")
    rng = np.random.default_rng(round_seed(cfg, seed, index, "objects"))
    n = min(cfg.objects, len(names))
    return [names[int(i)] for i in rng.choice(len(names), n, replace=False)]


def run_round(catalogue: Catalogue, policy: Any, cfg: LoopConfig, seed: int, index: int,
              record: RoundState | None = None) -> dict[str, Any]:
    """Play round ``index`` of protocol seed ``seed`` with ``policy``; the round's record as a
    JSON-ready dict (see docs/stages/loop.md#results)."""
    from grasp_bench.sensing.clutter import build_scene
    from grasp_bench.sensing.scene_capture import capture_layout
    from grasp_bench.simulation.scene_trial import SceneModel

    names = round_objects(catalogue, cfg, seed, index)
    scene = build_scene(catalogue, names, cfg.kind, cfg.capture.clutter,
                        np.random.default_rng(round_seed(cfg, seed, index, "scene")))
    start, left_out = list(scene.names), [list(r) for r in scene.removed]
    classes = {n: catalogue.entry(n).class_id for n in start}
    target: int | None = None
    if cfg.task == "target" and start:
        present = sorted(set(classes.values()))
        trng = np.random.default_rng(round_seed(cfg, seed, index, "target"))
        target = int(present[int(trng.integers(len(present)))])
    lo, hi = cfg.capture.clutter.bounds()
    attempts: list[dict[str, Any]] = []
    failures, end = 0, "attempts"
    privileged = bool(getattr(policy, "privileged", False))
    for a in range(cfg.max_attempts):
        if not scene.names:
            end = "clear"
            break
        if target is not None and target not in {classes[n] for n in scene.names}:
            end = "targets gone"
            break
        sensor, prep, pol, execute = round_seed(cfg, seed, index, "attempt", a).spawn(4)
        cap = capture_layout(catalogue, scene, cfg.capture, np.random.default_rng(sensor),
                             np.random.default_rng(prep))
        cloud = cap.cloud
        if cloud.points is None or cloud.normals is None or cloud.instance is None:
            end = "no points"
            break
        obs = Observation(cloud.points, cloud.normals, cap.camera_pose, (lo, hi), target, a,
                          int(pol.generate_state(1)[0]))
        model = SceneModel(catalogue, scene.names, scene.poses)
        truth = Truth(scene.names, scene.poses, np.array([classes[n] for n in scene.names]),
                      cloud.instance, model, cfg.gripper, cfg.trial) if privileged else None
        grasps = _ask(policy, obs, truth)
        if record is not None:
            record.captures.append(cap)
        if len(grasps) == 0:
            if record is not None:
                record.grasps.append(None)
            end = "no grasp"
            break
        scene, attempt, executed = _execute(catalogue, cfg, scene, model, grasps, classes,
                                            target, execute)
        if record is not None:
            record.grasps.append(executed)
        attempts.append(attempt)
        failures = 0 if attempt["success"] else failures + 1
        if failures >= cfg.max_failures:
            end = "failures"
            break
    else:
        if not scene.names:
            end = "clear"
    if record is not None:  # the scene as the round left it
        sensor, prep = round_seed(cfg, seed, index, "attempt", len(attempts)).spawn(2)
        record.captures.append(capture_layout(catalogue, scene, cfg.capture,
                                              np.random.default_rng(sensor),
                                              np.random.default_rng(prep)))
    targets = sum(classes[n] == target for n in start) if target is not None else len(start)
    return {"kind": cfg.kind, "seed": int(seed), "round": int(index), "objects": start,
            "left_out": left_out,
            "target_class": target, "targets": int(targets), "attempts": attempts,
            "successes": int(sum(t["success"] for t in attempts)), "end": end,
            "left": list(scene.names)}


def _execute(catalogue: Catalogue, cfg: LoopConfig, scene: Any, model: Any, grasps: Grasps,
             classes: dict[str, int], target: int | None, execute: np.random.SeedSequence
             ) -> tuple[Any, dict[str, Any], tuple[np.ndarray, np.ndarray, float]]:
    """The top grasp executed in ``scene`` (moved by the arm's error first, when the config
    says so), and the scene it leaves: the lifted object gone, the rest settled again, those
    off the workspace removed. Returns (that scene, the attempt's record, the grasp run)."""
    from grasp_bench.sensing.clutter import resettle
    from grasp_bench.simulation.robust import execution_poses
    from grasp_bench.simulation.scene_trial import scene_trial

    pos, quat, width = grasps.positions[0], grasps.quaternions[0], float(grasps.widths[0])
    if cfg.execution_error:
        poses, quats = execution_poses(pos, quat, width, np.random.default_rng(execute),
                                       RobustConfig(2, cfg.robust.position_error,
                                                    cfg.robust.rotation_error),
                                       cfg.gripper, cfg.trial)
        pos, quat = poses[1], quats[1]
    trial = scene_trial(model, pos, quat, width, gripper=cfg.gripper, cfg=cfg.trial)
    grasped = scene.names[trial.grasped]
    lifted = grasped if trial.success else None
    success = trial.success and (target is None or classes[grasped] == target)
    fell: list[str] = []
    if not trial.infeasible:
        stay = [i for i, n in enumerate(scene.names) if n != lifted]
        assert trial.poses is not None
        before = {n for n, _ in scene.removed}
        scene = resettle(catalogue, scene, [scene.names[i] for i in stay], trial.poses[stay],
                         cfg.capture.clutter)
        fell = sorted({n for n, _ in scene.removed} - before)
    return scene, {"grasped": grasped, "class": int(classes[grasped]),
                   "success": bool(success), "lifted": lifted, "infeasible": trial.infeasible,
                   "disturbed": int(trial.disturbed), "fell": fell}, (pos, quat, width)


def _ask(policy: Any, obs: Observation, truth: Truth | None) -> Grasps:
    """The policy's answer (a privileged one sees ``truth`` too), checked; a policy that
    fails is one line naming it."""
    try:
        out = policy(obs) if truth is None else policy(obs, truth)
    except GraspBenchError:
        raise
    except Exception as exc:  # a user's policy: say which and why, not a traceback
        raise GraspBenchError(f"policy {getattr(policy, 'name', policy)!r} failed on attempt "
                              f"{obs.attempt}: {type(exc).__name__}: {exc}") from None
    if isinstance(out, Grasps):
        return out
    if isinstance(out, tuple | list) and len(out) == 3:
        return Grasps(*out)
    raise GraspBenchError(f"policy {getattr(policy, 'name', policy)!r} returned "
                          f"{type(out).__name__}; return a grasp_bench.loop.Grasps")
