"""A clutter dataset's recipe: how many pile and packed scenes each split has, how many
objects a scene draws, the scene-capture and labeller presets, and the physics check of the
labels; resolved into one record (presets ``presets/clutter-NAME.toml``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasp_bench.config import canonical_json, load_preset, require
from grasp_bench.data.recipe import check_identity

#: The splits and the object set each draws from: train and test scenes from the catalogue's
#: familiar objects (the thesis' split is by capture, not by object), novel scenes from the
#: novel objects.
SPLIT_SETS = {"train": "catalogue", "test": "catalogue", "novel": "novel"}
#: Upper bounds of the counts, checked when a config is loaded.
BOUNDS = {"scenes": 100_000, "objects": 8, "n_grasps": 10_000, "iterations": 10_000,
          "verify_candidates": 64, "robust_k": 100}


@dataclass(frozen=True)
class SceneGenerateConfig:
    """What a clutter dataset is made of (docs/stages/clutter.md)."""

    name: str = "grasp_bench-clutter-tiny"
    version: str = "0.1.0"
    master_seed: int = 2026
    #: Scenes of each split and layout.
    train_pile: int = 2
    train_packed: int = 2
    test_pile: int = 1
    test_packed: int = 1
    novel_pile: int = 0
    novel_packed: int = 0
    #: Objects a train scene draws: 1 + Poisson(train_objects_mean), at most
    #: train_objects_max; a test or novel scene draws scored_objects.
    train_objects_mean: float = 4.0
    train_objects_max: int = 8
    scored_objects: int = 5
    #: Scene-capture and labeller presets (names or TOML paths), and overrides of the
    #: labeller's grasps an object and iterations (0: the preset's).
    capture_preset: str = "default"
    label_preset: str = "default"
    n_grasps: int = 0
    iterations: int = 0
    #: The physics check: up to verify_candidates grasps of each object (data/jobs.py
    #: verify_candidates' order) executed robust_k times in the whole scene, stopping at the
    #: first that holds every time; in the scored splits, and in train with verify_train.
    verify_candidates: int = 3
    verify_train: bool = False
    robust_k: int = 5
    robust_position_error: float = 0.002
    robust_rotation_error_deg: float = 2.0
    #: An object with fewer points than this in the cloud gets no labels.
    min_object_points: int = 32

    def __post_init__(self) -> None:
        check_identity(self.name, self.version, self.master_seed)
        counts = [self.train_pile, self.train_packed, self.test_pile, self.test_packed,
                  self.novel_pile, self.novel_packed]
        require(all(0 <= c <= BOUNDS["scenes"] for c in counts),
                f"scene counts must be between 0 and {BOUNDS['scenes']}")
        require(sum(counts) >= 1, "a clutter dataset needs at least one scene")
        require(1 <= self.scored_objects <= BOUNDS["objects"]
                and 1 <= self.train_objects_max <= BOUNDS["objects"],
                f"objects a scene must be between 1 and {BOUNDS['objects']}")
        require(0 <= self.train_objects_mean <= BOUNDS["objects"],
                "train_objects_mean must be between 0 and 8")
        require(0 <= self.n_grasps <= BOUNDS["n_grasps"]
                and 0 <= self.iterations <= BOUNDS["iterations"],
                "n_grasps and iterations must be >= 0 (0: the labeller preset's)")
        require(0 <= self.verify_candidates <= BOUNDS["verify_candidates"]
                and 1 <= self.robust_k <= BOUNDS["robust_k"],
                "need 0 <= verify_candidates <= 64 and 1 <= robust_k <= 100")
        require(0 <= self.robust_position_error <= 0.05
                and 0 <= self.robust_rotation_error_deg <= 45,
                "execution errors must be within 0-0.05 m and 0-45 degrees")
        require(self.min_object_points >= 3, "min_object_points must be >= 3")

    def scenes(self) -> list[tuple[str, str, int]]:
        """Every scene's identity (split, kind, index), in the file's order."""
        return [(split, kind, i) for split in ("train", "test", "novel")
                for kind in ("pile", "packed")
                for i in range(getattr(self, f"{split}_{kind}"))]


_SCENE_KEYS = {f"{s}_{k}" for s in ("train", "test", "novel") for k in ("pile", "packed")}


def is_scene_recipe(name_or_path: str | Path) -> bool:
    """Whether a --preset names a clutter recipe: a shipped ``clutter-NAME``, or a TOML file
    that sets a scene count."""
    text = str(name_or_path)
    if not (text.endswith(".toml") or "/" in text or "\\" in text):
        return text == "clutter" or text.startswith("clutter-")
    from grasp_bench.config import load_toml
    from grasp_bench.errors import GraspBenchError

    try:
        return bool(_SCENE_KEYS & set(load_toml(text)))
    except GraspBenchError:  # unreadable: the single-object loader says why
        return False


def load_scene_generate_config(name_or_path: str | Path) -> SceneGenerateConfig:
    """A shipped clutter preset (``clutter``, ``clutter-small``, ``clutter-tiny``: the files
    ``presets/NAME.toml``) or a TOML file."""
    from grasp_bench.config import PRESET_DIR, from_dict, load_toml
    from grasp_bench.errors import ConfigError

    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or "\\" in text:
        return load_preset(SceneGenerateConfig, text, "clutter")
    path = PRESET_DIR / f"{text}.toml"
    if not text.startswith("clutter") or not path.is_file():
        valid = sorted(p.stem for p in PRESET_DIR.glob("clutter*.toml"))
        raise ConfigError(f"unknown clutter preset {text!r}; valid presets are: "
                          f"{', '.join(valid)} (or give a path to a .toml file)")
    return from_dict(SceneGenerateConfig, load_toml(path), f"clutter preset {text}")


@dataclass(frozen=True)
class SceneResolved:
    """A clutter config with its scene-capture and labeller presets loaded."""

    cfg: SceneGenerateConfig
    capture: Any
    label: Any

    def as_json(self) -> str:
        return canonical_json({"generate": dataclasses.asdict(self.cfg),
                               "capture": dataclasses.asdict(self.capture),
                               "label": dataclasses.asdict(self.label)})


def resolve_scenes(cfg: SceneGenerateConfig) -> SceneResolved:
    from grasp_bench.labelling.annealing import load_label_config
    from grasp_bench.sensing.scene_capture import load_scene_capture_config

    label = load_label_config(cfg.label_preset)
    if cfg.n_grasps:
        label = dataclasses.replace(label, n_grasps=cfg.n_grasps)
    if cfg.iterations:
        label = dataclasses.replace(label, iterations=cfg.iterations)
    return SceneResolved(cfg, load_scene_capture_config(cfg.capture_preset), label)


def scene_resolved_from_json(text: str) -> SceneResolved:
    """The SceneResolved of a job (workers get the JSON: the same bytes everywhere)."""
    import json

    from grasp_bench.config import from_dict
    from grasp_bench.labelling.annealing import AnnealConfig
    from grasp_bench.sensing.scene_capture import SceneCaptureConfig

    data = json.loads(text)
    return SceneResolved(from_dict(SceneGenerateConfig, data["generate"]),
                         from_dict(SceneCaptureConfig, data["capture"]),
                         from_dict(AnnealConfig, data["label"]))
