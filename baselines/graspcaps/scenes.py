"""The per-point GraspCaps and its ablation on clutter scenes (docs/stages/baselines.md#clutter):
trained on a clutter file's train scenes, and run in the loop as policies (entry-point group
``grasp_bench.policies``: ``graspcaps-pointwise``, ``ablated-pointwise``).

What changes from single objects, and why:

- **Each point's class** (``NetConfig.segment``): a scene holds several classes, so the
  cloud's class of the thesis becomes a per-point one, the table a ninth; the per-point heads
  read every capsule (no single capsule is the scene's). It is the segmentation the target
  task reads: only points predicted of the target class are grasp candidates (none such: the
  points likeliest to be of it, ``TrainConfig.target_points``).
- **One stage**: the thesis' first stage learns the capsules from the cloud's class, which a
  scene does not have; here the whole network learns the per-point class, the reconstruction
  and the grasp terms at once (loss.scene_loss), ``stage1_epochs`` epochs.
- **The same grasp selection** as on single objects (predict.choose: the best points by
  smoothed predicted fitness, opened for what the cloud shows, none under the table).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from grasp_bench.api import (
    MAX_WIDTH,
    ConfigError,
    GraspBenchError,
    Grasps,
    Observation,
    SceneDataset,
    ScenePredictionsBuilder,
    file_sha256,
    normalise,
    progress,
)

from .config import TrainConfig, load_preset
from .loss import scene_loss
from .model import GraspNet
from .predict import choose, smooth_fitness
from .selection import preference

#: The networks that train on scenes: the per-point ones.
SCENE_MODELS = ("graspcaps-pointwise", "ablated-pointwise")


def _check(model: str, cfg: TrainConfig, points: int) -> None:
    if model not in SCENE_MODELS:
        raise ConfigError(f"{model} does not train on clutter scenes; use one of "
                          f"{', '.join(SCENE_MODELS)}")
    if not cfg.net.segment or cfg.net.points != points:
        raise ConfigError(f"a clutter preset needs [net] segment = true and points = {points} "
                          "(see the clutter-tiny preset)")


def train_scenes(dataset: str | Path, cfg: TrainConfig, model: str, device: str = "cpu"
                 ) -> tuple[GraspNet, dict[str, Any]]:
    """Train ``model`` on the train scenes of a clutter ``dataset``; returns the network and
    a record (each epoch's mean loss terms, the time, the environment)."""
    from .train import environment, net_for, train_epochs

    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    data = SceneDataset(dataset, "train", augment=True, seed=cfg.seed)
    if len(data) == 0:
        raise GraspBenchError(f"{dataset}: no train scenes")
    _check(model, cfg, int(data[0]["points"].shape[0]))
    torch.manual_seed(cfg.seed)
    t0 = time.perf_counter()
    net = net_for(model, cfg.net).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    loader: Any = torch.utils.data.DataLoader(
        data, batch_size=cfg.batch, shuffle=True,  # type: ignore[arg-type]
        generator=torch.Generator().manual_seed(cfg.seed))
    curves: list[dict[str, Any]] = []
    net.train()
    train_epochs(net, loader, opt, cfg.stage1_epochs, device, "scenes", [], curves,
                 loss_of=lambda batch: scene_loss(net(batch["points"]), batch, cfg.width_unit))
    net.eval()
    return net, {"curves": curves, "train_scenes": len(data),
                 "train_s": round(time.perf_counter() - t0, 1),
                 "environment": environment(device)}


def scene_grasps(net: GraspNet, cfg: TrainConfig, points: np.ndarray,
                 target_class: int | None = None, device: str = "cpu",
                 fallback: bool = False) -> Grasps:
    """The network's ranked grasps for one scene cloud (n, 3) world frame: the points it
    calls an object (of ``target_class`` when given) are the candidates, the best by
    smoothed predicted fitness first (predict.choose). No point called the target: its
    ``cfg.target_points`` likeliest points. None such: no grasp, or with ``fallback`` every
    point a candidate (a predictions file answers every scene)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) != cfg.net.points:
        raise GraspBenchError(f"the network reads {cfg.net.points} points, the capture has "
                              f"{len(pts)}; use the scene capture it was trained on")
    x, _, _ = normalise(pts)
    with torch.no_grad():
        out = {k: v[0].float().cpu().numpy() for k, v in
               net(torch.as_tensor(x[None].astype(np.float32)).to(device)).items()}
    label = out["point_class"].argmax(axis=1)
    table = out["point_class"].shape[1] - 1
    mine = label == target_class if target_class is not None else label != table
    if target_class is not None and not mine.any() and cfg.target_points > 0:
        # No point called the target: its likeliest points (TrainConfig.target_points).
        logits = out["point_class"].astype(np.float64)
        share = logits[:, target_class] - np.logaddexp.reduce(logits, axis=1)
        mine = np.zeros(len(pts), bool)
        mine[np.argsort(-share, kind="stable")[:cfg.target_points]] = True
    if not mine.any():
        if not fallback:
            return Grasps.none()
        mine = np.ones(len(pts), bool)
    fitness = smooth_fitness(x, out["quality"], cfg.smooth_k, cfg.smooth_sigma)
    smooth = preference(pts, np.where(mine, fitness, 0.0), cfg.centre_weight)
    at, q, opening, _, _ = choose(pts, smooth, out["quaternion"],
                                  np.clip(out["width"], 0.0, MAX_WIDTH),
                                  out["offset"].astype(np.float64), cfg)
    return Grasps(at, q, opening)


class ScenePolicy:
    """A checkpoint of a network trained on scenes, as a loop policy."""

    def __init__(self, net: GraspNet, cfg: TrainConfig, device: str = "cpu",
                 checkpoint_sha256: str = ""):
        self.net, self.cfg, self.device = net.to(device).eval(), cfg, device
        self.name, self.checkpoint_sha256 = net.name, checkpoint_sha256

    def settings(self) -> dict[str, Any]:
        """What a loop result records of it: its selection and the checkpoint it runs."""
        return {"top_k": self.cfg.top_k, "candidates": self.cfg.candidates,
                "centre_weight": self.cfg.centre_weight, "tip_drop": self.cfg.tip_drop,
                "target_points": self.cfg.target_points,
                "checkpoint_sha256": self.checkpoint_sha256}

    def __call__(self, obs: Observation) -> Grasps:
        return scene_grasps(self.net, self.cfg, obs.points, obs.target_class, self.device)


def save_scene_checkpoint(path: str | Path, net: GraspNet, cfg: TrainConfig,
                          dataset: str | Path, record: dict[str, Any]) -> Path:
    """The network's weights with what made it: the model, the config, the dataset."""
    import json

    data = SceneDataset(dataset, "train", as_torch=False)
    meta = {"model": net.name, "config": dataclasses.asdict(cfg),
            "dataset": f"{data.attrs['dataset_name']}@{data.attrs['dataset_version']}",
            "content_hash": str(data.attrs.get("content_hash", "")),
            "record": {k: v for k, v in record.items() if k != "curves"}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    torch.save({"state": net.state_dict(), "meta": json.dumps(meta)}, part)
    part.replace(path)
    return path


def load_scene_checkpoint(path: str | Path) -> tuple[GraspNet, TrainConfig, dict[str, Any]]:
    """A checkpoint of save_scene_checkpoint: the network (eval mode), its config, its
    metadata; a file that is not one is a one-line error."""
    import json

    from .config import config_from_dict
    from .train import check_finite_weights, net_for

    if not Path(path).is_file():
        raise GraspBenchError(f"{path}: no such checkpoint")
    try:
        with warnings.catch_warnings():  # torch warns of a pickle protocol before refusing
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
        meta = json.loads(blob["meta"])
        cfg = config_from_dict(meta["config"])
        net = net_for(meta["model"], cfg.net)
        net.load_state_dict(blob["state"])
    except GraspBenchError as exc:  # a config error names what is wrong: keep its words
        raise GraspBenchError(f"{path}: {exc}") from None
    except Exception as exc:  # torch raises many kinds for a file that is not a checkpoint
        raise GraspBenchError(f"{path}: not a clutter checkpoint of the GraspCaps baselines "
                              f"({type(exc).__name__}); train one with `grasp-bench baseline "
                              "graspcaps-pointwise --preset clutter-tiny --dataset FILE`") from None
    check_finite_weights(blob["state"], path)
    return net.eval(), cfg, meta


def _policy(model: str, checkpoint: str = "", device: str = "cpu", **selection: str
            ) -> ScenePolicy:
    from .train import with_selection

    if not checkpoint:
        raise ConfigError(f"{model} in the loop needs --option checkpoint=FILE (a clutter "
                          "checkpoint of `grasp-bench baseline`)")
    net, cfg, meta = load_scene_checkpoint(checkpoint)
    if meta["model"] != model:
        raise ConfigError(f"{checkpoint} holds {meta['model']}, not {model}")
    return ScenePolicy(net, with_selection(cfg, selection), device, file_sha256(checkpoint))


def graspcaps_policy(**options: str) -> ScenePolicy:
    """The per-point GraspCaps in the loop (entry point ``grasp_bench.policies:
    graspcaps-pointwise``): ``--option checkpoint=FILE``, and any selection setting."""
    return _policy("graspcaps-pointwise", **options)


def ablated_policy(**options: str) -> ScenePolicy:
    """The per-point ablated network in the loop (``ablated-pointwise``)."""
    return _policy("ablated-pointwise", **options)


def predict_scenes(net: GraspNet, cfg: TrainConfig, dataset: str | Path, split: str,
                   out_dir: Path, device: str = "cpu", checkpoint_sha256: str | None = None
                   ) -> dict[str, str]:
    """Single-shot predictions for every scene of ``split``, for task "any" and "target"
    (grasp-bench score executes each scene's top grasp), naming the checkpoint they came
    from; returns their paths by task."""
    data = SceneDataset(dataset, split, as_torch=False)
    paths = {}
    for task in ("any", "target"):
        builder = ScenePredictionsBuilder(dataset, split, model=net.name, task=task,
                                          checkpoint_sha256=checkpoint_sha256)
        for i in progress(range(len(data)), desc=f"predict {split} ({task})", unit="scene"):
            cloud = data.world_cloud(i)
            target = builder.targets[int(cloud["index"])] if task == "target" else None
            g = scene_grasps(net, cfg, cloud["points"], target, device, fallback=True)
            builder.add(int(cloud["index"]), g.positions, g.quaternions, g.widths,
                        np.linspace(1.0, 0.5, len(g)))
        paths[task] = str(builder.write(
            out_dir / f"predictions-{net.name}-{split}-{task}-seed{cfg.seed}.h5"))
    return paths


def run_scenes(model: str, preset: str, dataset: str | Path, out: str | Path,
               device: str = "cpu", seed: int | None = None, threads: int | None = None
               ) -> dict[str, Any]:
    """Train ``model`` on a clutter file's train scenes, write its checkpoint and its
    single-shot predictions of the test scenes (what `grasp-bench baseline NAME --dataset
    CLUTTER.h5` runs); the loop plays it with `grasp-bench declutter NAME --option
    checkpoint=FILE`."""
    from .train import training_command

    cfg = load_preset(preset)
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=seed)
    if threads is not None:
        cfg = dataclasses.replace(cfg, threads=threads)
    net, record = train_scenes(dataset, cfg, model, device)
    record["command"] = training_command(model, preset, cfg.seed)
    ckpt = save_scene_checkpoint(Path(out) / f"{model}-{Path(preset).stem}-seed{cfg.seed}.pt",
                                 net, cfg, dataset, record)
    t0 = time.perf_counter()
    sha = file_sha256(ckpt)
    predictions = predict_scenes(net, cfg, dataset, "test", Path(out), device, sha)
    last = record["curves"][-1]["train"] if record["curves"] else {}
    return {"model": model, "preset": preset, "seed": cfg.seed, "checkpoint": str(ckpt),
            "checkpoint_sha256": sha, "parameters": sum(p.numel() for p in net.parameters()),
            "train_scenes": record["train_scenes"], "train_s": record["train_s"],
            "last_epoch": {k: round(v, 4) for k, v in last.items()},
            "curves": [{k: round(v, 4) for k, v in c["train"].items()}
                       for c in record["curves"]],
            "predictions": predictions, "predict_s": round(time.perf_counter() - t0, 1),
            "loop": f"grasp-bench declutter {model} --option checkpoint={ckpt}",
            "environment": record["environment"]}
