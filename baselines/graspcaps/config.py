"""A baseline run's settings: the training schedule, the network, the grasp selection and the
early checkpoint choice, read from a preset (``presets/NAME.toml``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from grasp_bench.api import ConfigError, load_toml

from .model import NetConfig

PRESETS = Path(__file__).parent / "presets"


@dataclass(frozen=True)
class TrainConfig:
    batch: int = 8
    lr: float = 1e-3
    stage1_epochs: int = 10
    stage2_epochs: int = 5
    seed: int = 0
    net: NetConfig = field(default_factory=NetConfig)
    #: Test-time votes (the thesis: 7) and the fitness smoothing over 100 neighbours.
    votes: int = 7
    smooth_k: int = 100
    #: Gaussian sigma of the smoothing, in normalised units (the cloud spans [-1, 1]).
    smooth_sigma: float = 0.1
    top_k: int = 5
    #: Grasp selection a robot would make (selection.py): the ``candidates`` best points by
    #: smoothed predicted fitness are tried in that order, each opened wide enough for the
    #: cloud between its fingers, and one whose gripper would pass under the table (z = 0) or
    #: through the cloud is skipped. 0 turns it off (the best points, as they are).
    candidates: int = 64
    #: The selection's guarded move down (m): a grasp from above ending at most this far over
    #: the fingertip height is taken down to it (selection.py), so that a centre predicted a
    #: few mm too shallow still closes at the table; 0 turns it off
    #: (docs/measurements/2026-12-21-thesis-1.5.0-baselines.md#the-guarded-move-down).
    tip_drop: float = 0.01
    #: The selection's preference for grasps near the cloud's centre (selection.preference:
    #: fitness times the labels' factor 1 to this power); 0, every preset's, leaves the order
    #: to the predicted fitness; off until every entry is predicted so
    #: (docs/measurements/2026-12-21-thesis-1.5.0-baselines.md#a-preference-for-the-centre).
    centre_weight: float = 0.0
    #: Whether the predicted width may open the gripper wider than the cloud between the
    #: fingers asks (selection.centred); false opens it for what the cloud shows alone
    #: (docs/measurements/2026-12-22-seed-robustness.md#where-the-failing-seed-grasps).
    predicted_width: bool = True
    #: The target task on clutter scenes (scenes.py): when no point's most likely class is the
    #: target, the points the network finds likeliest to be of it, this many, are the grasp
    #: candidates; 0 returns no grasp then. Measured on 200 clutter test scenes: a
    #: clutter-cpu GraspCaps (seed 0) called no point the target in 95, and its 32 likeliest
    #: points were of the target 48 % of the time, against the target's 31 % share of the
    #: points (docs/measurements/2026-12-22-loop-baselines.md#segmentation).
    target_points: int = 32
    #: Clouds a forward pass of prediction takes at once (a cloud's outputs do not depend on
    #: it: batch norm is in eval mode).
    batch_predict: int = 32
    #: The unit (metres) the loss measures width errors in (loss.py): 1 m by default (the
    #: tiny and cpu-small presets), 1 cm in the cpu and thesis presets.
    width_unit: float = 1.0
    #: torch.compile the training forward pass (CUDA only: on a CPU the compile costs more
    #: than a cpu preset's whole run saves).
    compile: bool = False
    #: torch's intra-op threads for training and prediction; 0 leaves torch's default (the
    #: cores it sees). The count changes the order of float sums, so a checkpoint's bytes:
    #: the run records the count it used.
    threads: int = 0
    #: Early checkpoint choice (validation.py): this many train clouds of the grasping set,
    #: drawn with ``val_seed`` (the same for every training seed), are held out of both
    #: stages; every ``val_every`` stage-2 epochs and at its last the network's top grasp on
    #: each is executed in physics, once per centre weight of ``val_centre_weights``, and the
    #: heads and weight with the best success are kept. 0 turns it off (the last epoch).
    val_clouds: int = 0
    val_every: int = 5
    val_seed: int = 0
    val_centre_weights: tuple[float, ...] = (0.0,)


def load_preset(name: str) -> TrainConfig:
    """A preset by name (``presets/NAME.toml``) or a TOML file of the same settings."""
    path = Path(name) if name.endswith(".toml") else PRESETS / f"{name}.toml"
    if name.endswith(".toml") and not path.is_file():
        raise ConfigError(f"{name}: no such preset file; pass a TOML file or a preset name")
    if not path.is_file():
        valid = ", ".join(sorted(p.stem for p in PRESETS.glob("*.toml")))
        raise ConfigError(f"unknown baseline preset {name!r}; valid presets are: {valid}")
    return config_from_dict(load_toml(path), str(path))


def config_from_dict(source: Mapping[str, Any], where: str = "config") -> TrainConfig:
    """A TrainConfig from a preset's table (or a checkpoint's record of one), its ``net``
    table the NetConfig; an unknown setting is a ConfigError naming ``where``."""
    data = dict(source)
    net = dict(data.pop("net", {}))
    net = {k: tuple(v) if isinstance(v, list) else v for k, v in net.items()}
    for part, names in ((data, TrainConfig), (net, NetConfig)):
        unknown = sorted(set(part) - {f.name for f in fields(names)})
        if unknown:
            raise ConfigError(f"{where}: unknown setting {unknown[0]!r}; valid: "
                              f"{', '.join(f.name for f in fields(names))}")
    data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return TrainConfig(**data, net=NetConfig(**net))
