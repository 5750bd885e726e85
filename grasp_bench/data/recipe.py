"""A dataset's recipe: the generate config, its split definition, and the capture and
labeller presets it names, resolved into one record."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from grasp_bench.config import canonical_json, load_preset, require
from grasp_bench.errors import ConfigError
from grasp_bench.resources import resource_dir

if TYPE_CHECKING:
    pass


#: A dataset name and version: plain file-name tokens, so NAME-vVERSION.h5 stays in --out-dir.
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
VERSION = re.compile(r"[0-9]{1,6}\.[0-9]{1,6}\.[0-9]{1,6}")

#: Upper bounds of the counts, checked when a config is loaded (the thesis preset: 572
#: clouds a class, 35 labelled): far above any preset, far below a hang.
BOUNDS = {"per_class": 100_000, "grasping_per_class": 100_000,
          "grasping_test_per_class": 100_000, "physics_per_class": 100_000,
          "objects_per_class": 100_000, "robust_k": 100, "robust_position_error": 0.05,
          "robust_rotation_error_deg": 45.0, "n_grasps": 100_000, "iterations": 100_000,
          "max_extra_rounds": 20}


def check_identity(name: str, version: str, master_seed: int) -> None:
    """For a config's ``__post_init__``: a dataset's name and version are plain file-name
    tokens and its master seed a non-negative 63-bit integer."""
    require(isinstance(name, str) and NAME.fullmatch(name) is not None and ".." not in name,
            f"name {name!r} must be a plain file name: 1-100 letters, digits, '.', '_' or "
            "'-', starting with a letter or digit (it names NAME-vVERSION.h5)")
    require(isinstance(version, str) and VERSION.fullmatch(version) is not None,
            f"version {version!r} must be a semantic version such as 1.0.0")
    require(0 <= master_seed < 2**63, "master_seed must be between 0 and 2^63 - 1")


@dataclass(frozen=True)
class GenerateConfig:
    """What a dataset is made of. Presets: ``presets/generate-{tiny,small,thesis}.toml``."""

    name: str = "grasp_bench-tiny"
    version: str = "0.1.0"
    master_seed: int = 2023
    #: Which objects: "catalogue" (the 90 household objects), "novel", "imported" (those
    #: ``objects import`` added to the catalogue given with ``--catalogue``), or "all".
    objects: str = "catalogue"
    #: At most this many objects of each class (0: all of them), first by name.
    objects_per_class: int = 0
    #: Recognition clouds per class, balanced (the thesis: 572).
    per_class: int = 4
    #: The split definition: splits/{splits}.toml (see splits/README.md).
    splits: str = "v1"
    #: Clouds per class labelled with grasps (the thesis: 35), taken from the train split.
    grasping_per_class: int = 1
    #: Which clouds of the scored splits (test, novel) are labelled with grasps: "all" (every
    #: one, so that fitness and rotation metrics and the oracle cover the whole split a model
    #: is scored on; the thesis does not say where its fitness accuracy was measured, our
    #: choice), or "sample": grasping_test_per_class test clouds a class and
    #: grasping_per_class novel ones.
    label_scored: str = "all"
    grasping_test_per_class: int = 0
    #: Physics trials of the kept grasps: "none", "sample" (physics_per_class per class) or
    #: "all".
    physics: str = "none"
    physics_per_class: int = 0
    #: Each checked grasp is executed robust_k times: at its pose (the ``physics`` field) and
    #: at robust_k - 1 poses under a seeded execution error of up to robust_position_error (m)
    #: per axis and robust_rotation_error_deg about a random axis (``physics_robust``: the
    #: fraction held). The seed is keyed by the grasp's identity (object, capture, row).
    robust_k: int = 5
    #: Physics picks each labelled cloud's best grasp: up to verify_candidates grasps a cloud
    #: are executed robust_k times each (as above), in the order of
    #: data/jobs.verify_candidates, stopping at the first that holds in every execution;
    #: the cloud's grasps are then ranked by verified robust success, then fitness
    #: (``grasps/rank``; data/assemble.label_order). 0: no verification, rank by fitness.
    verify_candidates: int = 0
    robust_position_error: float = 0.002
    robust_rotation_error_deg: float = 2.0
    #: Capture and labeller presets (names or TOML paths); their full settings are recorded.
    capture_preset: str = "default"
    label_preset: str = "default"
    #: Overrides of the labeller preset (0: keep the preset's).
    n_grasps: int = 0
    iterations: int = 0
    #: Extra capture passes allowed to make up for discarded captures (each pass adds the
    #: rounds the class's discard rate so far says it needs).
    max_extra_rounds: int = 3

    def __post_init__(self) -> None:
        check_identity(self.name, self.version, self.master_seed)
        for key, top in BOUNDS.items():
            value = getattr(self, key)
            require(value <= top, f"{key} = {value} is above its bound {top}; a dataset that "
                    "large is not something this tool can make on one machine")
        require(isinstance(self.splits, str) and NAME.fullmatch(self.splits) is not None
                and ".." not in self.splits,
                f"splits {self.splits!r} must name a split definition of splits/ (e.g. v1), "
                "not a path")
        require(self.objects in ("catalogue", "novel", "imported", "all"),
                "objects must be catalogue, novel, imported or all")
        require(self.per_class >= 1 and self.grasping_per_class >= 0
                and self.grasping_test_per_class >= 0,
                "need per_class >= 1 and grasping_per_class, grasping_test_per_class >= 0")
        require(self.physics in ("none", "sample", "all"), "physics must be none, sample or all")
        require(self.label_scored in ("all", "sample"), "label_scored must be all or sample")
        require(self.robust_k >= 1 and self.robust_position_error >= 0
                and self.robust_rotation_error_deg >= 0,
                "robust_k must be >= 1 and the execution errors >= 0")
        require(0 <= self.verify_candidates <= 64,
                "verify_candidates must be between 0 and 64 (grasps verified a cloud)")
        require(self.objects_per_class >= 0 and self.physics_per_class >= 0
                and self.max_extra_rounds >= 0 and self.n_grasps >= 0 and self.iterations >= 0,
                "counts must be >= 0")


def load_generate_config(name_or_path: str | Path) -> GenerateConfig:
    return load_preset(GenerateConfig, name_or_path, "generate")


@dataclass(frozen=True)
class Resolved:
    """A generate config with its capture and labeller presets loaded."""

    cfg: GenerateConfig
    capture: Any
    label: Any
    splits: dict[str, Any]

    def as_json(self) -> str:
        return canonical_json({"generate": dataclasses.asdict(self.cfg),
                               "capture": dataclasses.asdict(self.capture),
                               "label": dataclasses.asdict(self.label),
                               "splits": self.splits})


SPLITS_DIR = resource_dir("splits")


def load_splits(version: str) -> dict[str, Any]:
    """A split definition, ``splits/{version}.toml``."""
    from grasp_bench.config import load_toml

    path = SPLITS_DIR / f"{version}.toml"
    plain = isinstance(version, str) and NAME.fullmatch(version) is not None and ".." not in version
    if not plain or not path.is_file():  # a name, never a path out of splits/
        valid = sorted(p.stem for p in SPLITS_DIR.glob("*.toml"))
        raise ConfigError(f"unknown split definition {version!r}; valid: {', '.join(valid)}")
    data = load_toml(path)
    if data.get("rule") != "capture-index" or not 0 <= float(data.get("train_fraction", -1)) <= 1:
        raise ConfigError(f"{path}: expected rule = 'capture-index' and train_fraction in [0, 1]")
    return data


def resolve(cfg: GenerateConfig) -> Resolved:
    from grasp_bench.labelling.annealing import load_label_config
    from grasp_bench.sensing.capture import load_capture_config

    label = load_label_config(cfg.label_preset)
    if cfg.n_grasps:
        label = dataclasses.replace(label, n_grasps=cfg.n_grasps)
    if cfg.iterations:
        label = dataclasses.replace(label, iterations=cfg.iterations)
    return Resolved(cfg, load_capture_config(cfg.capture_preset), label, load_splits(cfg.splits))


def output_path(out_dir: str | Path, cfg: GenerateConfig) -> Path:
    return Path(out_dir) / f"{cfg.name}-v{cfg.version}.h5"


#: Core-seconds of one annealing step of one grasp (measured 2026-12-25: 300 clouds of the
#: scans preset, 120 grasps x 60 steps, labelled in 198 s on one core beside another job).
LABEL_STEP_S = 9.2e-5
#: Core-seconds of one physics execution (the same run: 300 clouds' best labels verified,
#: up to 6 candidates x 5 executions, in 179 s on one core).
TRIAL_S = 0.1
#: Above this the recipe is warned of with its ETA; above REFUSE_S it is refused.
WARN_S = 12 * 3600
REFUSE_S = 30 * 24 * 3600


def work_estimate(res: Resolved) -> float:
    """An upper bound on the core-seconds a recipe's labelling and physics take: every class
    (8) at its counts, each labelled cloud annealed in full, every verify candidate and
    physics sample executed robust_k times."""
    cfg, label = res.cfg, res.label
    scored = cfg.per_class * (1.0 - float(res.splits["train_fraction"]))
    labelled = 8 * (cfg.per_class if cfg.objects == "novel" else cfg.grasping_per_class + (
        scored if cfg.label_scored == "all" else cfg.grasping_test_per_class))
    steps = labelled * label.n_grasps * label.iterations
    trials = (labelled * cfg.verify_candidates + 8 * cfg.physics_per_class) * cfg.robust_k
    return steps * LABEL_STEP_S + trials * TRIAL_S


def check_work_size(res: Resolved, workers: int) -> str | None:
    """A recipe that means more than REFUSE_S core-seconds is refused (each count within its
    bound, their product not); one over WARN_S returns a warning line with its ETA."""
    core_s = work_estimate(res)
    hours = core_s / 3600 / max(1, workers)
    what = (f"{res.cfg.name} is up to {core_s / 3600:,.0f} core-hours of labelling and physics "
            f"(about {hours:,.1f} h on {max(1, workers)} worker(s))")
    if core_s > REFUSE_S:
        raise ConfigError(f"{what}, more than 30 core-days; lower per_class, n_grasps or "
                          "iterations")
    return f"{what}; it resumes where it stops" if core_s > WARN_S else None
