"""Training and checkpoints for GraspCaps and the ablated network, each with the thesis' global
heads or per-point ones (model.py), and ``run``, what `grasp-bench baseline` calls (train or
load, then predict.py), through grasp_bench's public API only (``grasp_bench.api``).

Two stages as the thesis: the whole network on the recognition set (train split), then the
feature extractor and capsules frozen and the heads trained on the grasping set. Adam,
deterministic seeds; on CUDA mixed precision (bfloat16) and, where the preset asks,
torch.compile. Checkpoints are plain state dicts with their metadata, loaded with
``weights_only=True``, and record the content hash of the dataset they were trained on:
another dataset is refused unless forced. A run records what changes its bytes besides the
seed and the preset: torch's thread count, the versions, the device (``environment``).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from grasp_bench import __version__
from grasp_bench.api import (
    SCENES_FORMAT,
    ConfigError,
    GraspBenchError,
    GraspDataset,
    file_format,
    file_sha256,
    json_text,
    progress,
    save_figure,
    symmetric_angle,
    write_atomic,
)

from .config import PRESETS, TrainConfig, load_preset
from .loss import total_loss
from .model import GraspNet, NetConfig
from .predict import predict
from .validation import Validation, held_out_rows

__all__ = ["MODELS", "PRESETS", "TrainConfig", "load_checkpoint", "load_preset", "net_for",
           "predict", "run", "save_checkpoint", "train"]


def _loader(ds: GraspDataset, batch: int, shuffle: bool, seed: int,
            without: np.ndarray | None = None) -> Any:
    """Batches of ``ds``, shuffled by ``seed``, leaving out the dataset rows ``without``."""
    g = torch.Generator().manual_seed(seed)
    data: Any = ds
    if without is not None and len(without):
        keep = np.flatnonzero(~np.isin(ds.rows, without)).tolist()
        data = torch.utils.data.Subset(ds, keep)  # type: ignore[arg-type]
    return torch.utils.data.DataLoader(data, batch_size=batch, shuffle=shuffle,
                                       generator=g, drop_last=False)


#: Learning curves: the clouds of the dataset's test split a curve is measured on, at most
#: (seeded). Only watched: no choice (epochs, early stopping) is made from them.
CURVE_CLOUDS = 48


@torch.no_grad()
def _measure(net: GraspNet, loader: Any, device: str, width_unit: float = 1.0
             ) -> dict[str, float]:
    """Mean loss terms, classification accuracy and the mean rotation error (degrees, the
    scorer's symmetric angle) at the kept grasps over ``loader`` in eval mode, the network's
    train/eval state restored after."""
    modes = {m: m.training for m in net.modules()}
    net.eval()
    sums: dict[str, float] = {}
    correct, n = 0, 0
    angles: list[np.ndarray] = []
    for batch in loader:
        batch = {k: v.to(device) for k, v in batch.items()}
        out = net(batch["points"], batch["class_id"])
        for k, v in total_loss(out, batch, net.capsules, width_unit).items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(batch["points"])
        correct += int((out["class_scores"].argmax(dim=1) == batch["class_id"]).sum())
        n += len(batch["points"])
        kept = batch["labelled"]
        angles.append(symmetric_angle(out["quaternion"][kept].float().cpu().numpy(),
                                      batch["quaternion"][kept].float().cpu().numpy()))
    for m, training in modes.items():
        m.train(training)
    out_terms = {k: v / max(n, 1) for k, v in sums.items()}
    out_terms["accuracy"] = correct / max(n, 1)
    every = np.concatenate(angles) if angles else np.zeros(0)
    if len(every):
        out_terms["rotation_deg"] = float(np.degrees(every).mean())
    return out_terms


def train_epochs(net: GraspNet, loader: Any, opt: Any, epochs: int, device: str,
                 desc: str, history: list[float], curves: list[dict[str, Any]] | None = None,
                 watch: Any = None, forward: Any = None, width_unit: float = 1.0,
                 after: Callable[[int], dict[str, Any] | None] | None = None,
                 loss_of: Callable[[dict[str, Any]], dict[str, Any]] | None = None) -> None:
    """Train ``epochs`` epochs; ``history`` gets each epoch's mean loss, ``curves`` (if
    given) each epoch's mean training terms and, on ``watch``, held-out terms and accuracy.
    ``forward`` is the callable run on a batch (``net``, or its torch.compile'd form);
    ``after`` is called with each epoch (1-based) and what it returns joins the curve;
    ``loss_of`` maps a batch to its loss terms (default: the thesis' loss on single objects;
    scenes.py passes the per-point scene loss)."""
    use_amp = device.startswith("cuda")
    forward = net if forward is None else forward
    if loss_of is None:
        def loss_of(batch: dict[str, Any]) -> dict[str, Any]:
            return total_loss(forward(batch["points"], batch["class_id"]), batch,
                              net.capsules, width_unit)
    for epoch in progress(range(epochs), desc=f"train {desc}", unit="epoch"):
        sums: dict[str, float] = {}
        n = 0
        for batch in progress(loader, desc=f"{desc} epoch {epoch + 1}/{epochs}", unit="batch"):
            batch = {k: v.to(device) for k, v in batch.items()}
            # Mixed precision on CUDA in bfloat16: float32's range, so no loss scaling.
            with torch.autocast("cuda", dtype=torch.bfloat16, enabled=use_amp):
                terms = loss_of(batch)
            opt.zero_grad()
            terms["loss"].backward()
            opt.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + v.item() * len(batch["points"])
            n += len(batch["points"])
        history.append(sums.get("loss", 0.0) / max(n, 1))
        if curves is not None:
            row: dict[str, Any] = {"stage": desc, "epoch": epoch + 1,
                                   "train": {k: v / max(n, 1) for k, v in sums.items()}}
            if watch is not None:
                row["held_out"] = _measure(net, watch, device, width_unit)
            curves.append(row)
        checked = after(epoch + 1) if after is not None else None
        if checked and curves is not None:
            curves[-1]["validation"] = checked


def curves_plot(curves: list[dict[str, Any]], out: str | Path, title: str = "") -> Path:
    """A PNG of the learning curves: loss per epoch (training and held out, both stages one
    after the other), held-out classification accuracy and held-out rotation error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(1, len(curves) + 1)
    fig, (ax, acc, rot) = plt.subplots(1, 3, figsize=(12, 3.6), dpi=110)
    for key, style in (("loss", "-"), ("class", "--"), ("quality", ":"), ("grasp", "-.")):
        ax.plot(x, [c["train"].get(key, np.nan) for c in curves], style, color="tab:blue",
                label=f"train {key}")
        if any("held_out" in c for c in curves):
            ax.plot(x, [c.get("held_out", {}).get(key, np.nan) for c in curves], style,
                    color="tab:orange", label=f"held-out {key}")
    stage2 = [i for i, c in enumerate(curves) if c["stage"] != curves[0]["stage"]]
    for a in (ax, acc, rot):
        if stage2:
            a.axvline(stage2[0] + 0.5, color="0.6", lw=1)
        a.set_xlabel("epoch (stage 1, then stage 2 right of the line)")
    ax.set_yscale("log")
    ax.set_ylabel("loss")
    ax.legend(fontsize=6, ncol=2)
    acc.plot(x, [c.get("held_out", {}).get("accuracy", np.nan) for c in curves], "o-",
             color="tab:orange", ms=3)
    acc.set_ylim(0, 1)
    acc.set_ylabel("held-out classification accuracy")
    rot.plot(x, [c.get("held_out", {}).get("rotation_deg", np.nan) for c in curves], "o-",
             color="tab:orange", ms=3)
    rot.set_ylim(bottom=0)
    rot.set_ylabel("held-out rotation error at kept grasps (deg)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out)


MODELS = ("graspcaps", "ablated", "graspcaps-pointwise", "ablated-pointwise")


def net_for(model: str, cfg: NetConfig) -> GraspNet:
    """The network a baseline name stands for (MODELS)."""
    if model not in MODELS:
        raise ConfigError(f"unknown model {model!r}; valid: {', '.join(MODELS)}")
    return GraspNet(cfg, capsules=model.startswith("graspcaps"),
                    pointwise=model.endswith("-pointwise"))


def environment(device: str) -> dict[str, Any]:
    """What changes a run's bytes besides its seed and preset: torch's thread count (the order
    of float sums), the versions of torch and numpy, the device and the machine."""
    return {"torch_threads": torch.get_num_threads(), "torch": str(torch.__version__),
            "numpy": np.__version__, "device": device, "machine": platform.machine(),
            "cpu_count": os.cpu_count()}


def train(dataset: str | Path, cfg: TrainConfig, model: str, device: str = "cpu"
          ) -> tuple[GraspNet, dict[str, Any]]:
    """Train baseline ``model`` (MODELS) on ``dataset``; returns the network and a record
    (losses per epoch, time, the environment, the validation's choice if the preset has one)."""
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    t0 = time.perf_counter()
    net = net_for(model, cfg.net).to(device)
    capsules = net.capsules
    recog = GraspDataset(dataset, "train", augment=True, seed=cfg.seed)
    if len(recog) == 0:
        raise GraspBenchError(f"{dataset}: no train clouds")
    held = held_out_rows(dataset, cfg)
    history1: list[float] = []
    history2: list[float] = []
    curves: list[dict[str, Any]] = []
    watch = _watch_loader(dataset, cfg)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    net.train()
    forward = torch.compile(net) if cfg.compile and device.startswith("cuda") else net
    train_epochs(net, _loader(recog, cfg.batch, True, cfg.seed, held), opt,
                 cfg.stage1_epochs, device, "stage 1", history1, curves, watch, forward,
                 cfg.width_unit)
    # Stage 2: features and capsules frozen (batch-norm statistics too), heads trained.
    frozen = [net.features] + ([net.caps] if capsules else [net.classifier])
    for m in frozen:
        m.eval()
        for p in m.parameters():
            p.requires_grad_(False)
    grasping = GraspDataset(dataset, "train", grasping_only=True, augment=True, seed=cfg.seed)
    heads = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.Adam(heads, lr=cfg.lr)
    check = Validation(dataset, held, cfg, device) if len(held) else None
    last = cfg.stage2_epochs

    def after(epoch: int) -> dict[str, Any] | None:
        return check(net, epoch) if check is not None and check.due(epoch, last) else None

    if len(grasping):
        train_epochs(net, _loader(grasping, cfg.batch, True, cfg.seed + 1, held), opt,
                     last, device, "stage 2", history2, curves, watch, forward, cfg.width_unit,
                     after)
    chosen = check.choose(net) if check is not None else {}
    net.eval()
    record = {"stage1_loss": history1, "stage2_loss": history2,
              "train_clouds": {"stage 1": int((~np.isin(recog.rows, held)).sum()),
                               "stage 2": int((~np.isin(grasping.rows, held)).sum())},
              "train_s": round(time.perf_counter() - t0, 1), "curves": curves,
              "environment": environment(device)}
    if chosen:
        record["validation"] = chosen
    return net, record


def _watch_loader(dataset: str | Path, cfg: TrainConfig) -> Any:
    """The held-out clouds the learning curves are measured on (CURVE_CLOUDS of the test
    split, seeded), or None when the dataset has no test split."""
    test = GraspDataset(dataset, "test")
    if len(test) == 0:
        return None
    pick = np.sort(np.random.default_rng(cfg.seed).permutation(len(test))[:CURVE_CLOUDS])
    return torch.utils.data.DataLoader(torch.utils.data.Subset(test, pick.tolist()),  # type: ignore[arg-type]
                                       batch_size=cfg.batch, shuffle=False)


def _dataset_attrs(dataset: str | Path) -> dict[str, Any]:
    """The dataset file's root attributes (its name, version and content hash)."""
    return GraspDataset(dataset, "train", as_torch=False).attrs


def save_checkpoint(path: str | Path, net: GraspNet, cfg: TrainConfig, dataset: str | Path,
                    record: dict[str, Any]) -> Path:
    """A state dict with metadata (plain types only, so weights_only loading works)."""
    attrs = _dataset_attrs(dataset)
    meta = {"model": net.name,
            "dataset_content_hash": attrs["content_hash"],
            "dataset_name": attrs["dataset_name"], "dataset_version": attrs["dataset_version"],
            "net": dataclasses.asdict(cfg.net), "grasp_bench_version": __version__,
            "record": {k: v for k, v in record.items() if k not in ("history", "curves")}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    torch.save({"state_dict": net.state_dict(), "meta": meta}, part)
    part.replace(path)
    return path


def load_checkpoint(path: str | Path, dataset: str | Path, force: bool = False
                    ) -> tuple[GraspNet, dict[str, Any]]:
    """Load a checkpoint (``weights_only=True``: no code is unpickled). One trained on another
    dataset (content hash) is refused unless ``force``."""
    how = "pass a .pt file that `grasp-bench baseline` wrote"
    if not Path(path).is_file():  # a pipe would block torch.load for ever
        raise GraspBenchError(f"{path}: not a checkpoint (no such file, or not a regular "
                              f"file); {how}")
    try:
        with warnings.catch_warnings():  # torch warns of a pickle protocol before refusing
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a file that is not a checkpoint
        raise GraspBenchError(f"{path}: not a checkpoint (torch.load with weights only "
                              f"refused it: {type(exc).__name__}); {how}") from None
    meta = blob.get("meta") if isinstance(blob, dict) else None
    if not (isinstance(meta, dict) and isinstance(blob.get("state_dict"), dict)
            and isinstance(meta.get("net"), dict)
            and all(isinstance(meta.get(k), str) for k in ("model", "dataset_content_hash",
                                                           "dataset_name",
                                                           "dataset_version"))):
        raise GraspBenchError(f"{path}: a torch file, but not a grasp_bench checkpoint (no "
                              f"state_dict and meta with model, net and dataset); {how}")
    attrs = _dataset_attrs(dataset)
    if meta["dataset_content_hash"] != attrs["content_hash"] and not force:
        raise GraspBenchError(
            f"{path} was trained on {meta['dataset_name']} v{meta['dataset_version']} "
            f"(content {meta['dataset_content_hash'][:12]}), not on {attrs['dataset_name']} "
            f"v{attrs['dataset_version']} ({attrs['content_hash'][:12]}); retrain, or pass "
            "--force to use it anyway")
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                              for k, v in meta["net"].items()}
    try:
        net_cfg = NetConfig(**fields)
    except TypeError:
        raise GraspBenchError(f"{path}: its network settings ({', '.join(sorted(fields))}) "
                              "are not this version's; retrain it") from None
    except ConfigError as exc:
        raise GraspBenchError(f"{path}: {exc}; not a checkpoint `grasp-bench baseline` "
                              "wrote") from None
    check_finite_weights(blob["state_dict"], path)
    net = net_for(meta["model"], net_cfg)
    try:
        net.load_state_dict(blob["state_dict"])
    except (RuntimeError, TypeError, ValueError):
        raise GraspBenchError(f"{path}: its weights do not fit the {meta['model']} network of "
                              "this version (a checkpoint from before the offset head?); "
                              "retrain it") from None
    net.eval()
    return net, meta


def check_finite_weights(state: dict[str, Any], path: str | Path) -> None:
    """Refuse a state dict holding a weight that is not a finite number (NaN predictions
    follow from it, and a JSON with NaN)."""
    for name, tensor in state.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point() and not bool(
                torch.isfinite(tensor).all()):
            raise GraspBenchError(f"{path}: weight {name} holds NaN or infinity; the "
                                  "checkpoint is damaged: train it again")


#: The preset fields ``run``'s ``selection`` may replace: prediction only, never training.
SELECTION_FIELDS = ("candidates", "top_k", "tip_drop", "centre_weight", "predicted_width",
                    "target_points")


def with_selection(cfg: TrainConfig, selection: dict[str, str]) -> TrainConfig:
    """``cfg`` with the selection fields named in ``selection`` (text values, as typed on
    the command line) replaced; a ConfigError for another field or a value of the wrong
    type or below its least (top_k 1, the others 0)."""
    changes: dict[str, Any] = {}
    for key, text in selection.items():
        if key not in SELECTION_FIELDS:
            raise ConfigError(f"--select {key}: not a selection setting; valid: "
                              f"{', '.join(SELECTION_FIELDS)} (training settings are the preset's)")
        kind = type(getattr(cfg, key))
        try:
            value = kind(text) if kind is not bool else {"true": True, "false": False}[text]
        except (KeyError, ValueError):
            value = None
        least = 1 if key == "top_k" else 0
        # A bound too: NaN and infinity are refused, and counts that mean days of work.
        most = 100.0 if kind is float else 100_000
        if value is None or not (kind is bool or least <= value <= most):
            want = ("true or false" if kind is bool
                    else f"{kind.__name__} in {least}..{most:g}")
            raise ConfigError(f"--select {key}={text}: expected {want} (the preset's is "
                              f"{getattr(cfg, key)})")
        changes[key] = value
    return dataclasses.replace(cfg, **changes)


def run(model: str, preset: str, dataset: str | Path, out: str | Path, device: str = "cpu",
        checkpoint: str | Path | None = None, force: bool = False, split: str = "test",
        seed: int | None = None, selection: dict[str, str] | None = None,
        threads: int | None = None) -> dict[str, Any]:
    """Train (or load ``checkpoint``), predict ``split`` and report; what `grasp-bench
    baseline` calls. ``seed`` replaces the preset's training seed (leaderboard entries are
    means over several); it names the checkpoint and predictions files. ``selection``
    replaces the preset's grasp selection settings (``SELECTION_FIELDS``) for the prediction;
    a centre weight the run's validation chose is used unless ``selection`` names one.
    ``threads`` replaces the preset's torch thread count."""
    if model not in MODELS:
        raise ConfigError(f"unknown model {model!r}; valid: {', '.join(MODELS)}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise GraspBenchError("--device cuda asked for, but torch sees no CUDA device")
    if file_format(dataset) == SCENES_FORMAT:  # clutter: trained on its scenes (scenes.py)
        from .scenes import run_scenes

        if checkpoint is not None or selection:
            raise ConfigError("on a clutter file the baseline trains only; play a checkpoint "
                              "with `grasp-bench declutter NAME --option checkpoint=FILE`")
        return run_scenes(model, preset, dataset, out, device, seed, threads)
    cfg = with_selection(load_preset(preset), selection or {})
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=seed)
    if threads is not None:
        cfg = dataclasses.replace(cfg, threads=threads)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(out)
    if checkpoint is not None:
        net, meta = load_checkpoint(checkpoint, dataset, force)
        if meta["model"] != model:  # its files and JSON would carry the wrong name
            raise ConfigError(f"{checkpoint} holds {meta['model']}, not {model}; run "
                              f"`grasp-bench baseline {meta['model']} --checkpoint ...`")
        chosen = meta.get("record", {}).get("validation", {})
        record: dict[str, Any] = {"checkpoint": str(checkpoint)}
        ckpt = Path(checkpoint)
    else:
        net, record = train(dataset, cfg, model, device)
        record["command"] = training_command(model, preset, cfg.seed)
        chosen = record.get("validation", {})
        ckpt = save_checkpoint(out / f"{model}-{Path(preset).stem}-seed{cfg.seed}.pt", net,
                               cfg, dataset, record)
        record["checkpoint"] = str(ckpt)
        # The learning curves beside the checkpoint: JSON, and a PNG a person reads.
        curves = record.pop("curves")
        stem = ckpt.with_suffix("")
        write_atomic(stem.with_name(stem.name + ".curves.json"), json_text(curves))
        record["curves_png"] = str(curves_plot(
            curves, stem.with_name(stem.name + ".curves.png"),
            f"{model} {preset} seed {cfg.seed}: loss terms and held-out accuracy per epoch"))
    if "centre_weight" in chosen and "centre_weight" not in (selection or {}):
        cfg = dataclasses.replace(cfg, centre_weight=float(chosen["centre_weight"]))
    record["checkpoint_sha256"] = file_sha256(ckpt)
    t0 = time.perf_counter()
    path, scores = predict(net, dataset, split, cfg,
                           out / f"predictions-{model}-{split}-seed{cfg.seed}.h5", device,
                           record["checkpoint_sha256"])
    scores["predict_s"] = round(time.perf_counter() - t0, 1)
    parameters = sum(p.numel() for p in net.parameters())
    return {"model": model, "preset": preset, "seed": cfg.seed, "parameters": parameters,
            "selection": {k: getattr(cfg, k) for k in SELECTION_FIELDS},
            "predictions": str(path), **record, **scores,
            "environment": environment(device)}


def training_command(model: str, preset: str, seed: int) -> str:
    """The command that trains the checkpoint again (kept in it, for its registry entry)."""
    return (f"grasp-bench baseline {model} --preset {Path(preset).stem} --dataset DATASET.h5 "
            f"--seed {seed}")


def graspcaps(**kwargs: Any) -> dict[str, Any]:
    """The GraspCaps baseline (entry point ``grasp_bench.baselines: graspcaps``)."""
    return run("graspcaps", **kwargs)


def ablated(**kwargs: Any) -> dict[str, Any]:
    """The ablated network (entry point ``grasp_bench.baselines: ablated``)."""
    return run("ablated", **kwargs)


def graspcaps_pointwise(**kwargs: Any) -> dict[str, Any]:
    """GraspCaps with per-point heads (entry point ``graspcaps-pointwise``)."""
    return run("graspcaps-pointwise", **kwargs)


def ablated_pointwise(**kwargs: Any) -> dict[str, Any]:
    """The ablated network with per-point heads (entry point ``ablated-pointwise``)."""
    return run("ablated-pointwise", **kwargs)
