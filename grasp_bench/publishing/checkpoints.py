"""Checkpoints as artefacts: ``grasp-bench release MODEL.pt`` copies a trained network's file
as ``NAME-vVERSION.pt`` (the same bytes, so the same sha256) and prints its registry entry,
``[checkpoints."NAME@VERSION"]``; ``grasp-bench download NAME@VERSION`` fetches and verifies
it like a dataset. A leaderboard entry names each seed's checkpoint by that sha256, so that a
row can be re-predicted and re-scored without training again.

Both checkpoint layouts of the GraspCaps baselines are read (torch, weights only: no code is
unpickled): the single-object one (``state_dict`` and a ``meta`` table) and the clutter one
(``state`` and a ``meta`` JSON string).
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

from grasp_bench import __version__
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.files import file_sha256
from grasp_bench.publishing.registry import parse_spec, registry_from_dict

#: The first bytes of a torch checkpoint (a zip archive).
ZIP_MAGIC = b"PK\x03\x04"
#: The largest checkpoint released (bytes): the thesis-size network is about 60 MB.
MAX_CHECKPOINT_BYTES = 2 * 1024**3


def is_checkpoint_file(path: str | Path) -> bool:
    """Whether ``path`` is a regular file that starts like a torch checkpoint."""
    p = Path(path)
    if not p.is_file():
        return False
    with p.open("rb") as fh:
        return fh.read(4) == ZIP_MAGIC


def checkpoint_meta(path: str | Path) -> dict[str, str]:
    """What a baseline checkpoint records of itself: ``model``, ``trained_on``
    (NAME@VERSION), ``dataset_content_hash``, ``grasp_bench_version`` and ``command`` (the
    training command, or "")."""
    import torch

    how = "pass a .pt file that `grasp-bench baseline` wrote"
    p = Path(path)
    if not p.is_file():
        raise GraspBenchError(f"{p}: no such checkpoint file; {how}")
    if p.stat().st_size > MAX_CHECKPOINT_BYTES:
        raise GraspBenchError(f"{p}: {p.stat().st_size:,} bytes is larger than any checkpoint "
                              f"grasp_bench writes ({MAX_CHECKPOINT_BYTES:,}); {how}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a file that is not a checkpoint
        raise GraspBenchError(f"{p}: not a checkpoint (torch.load with weights only refused "
                              f"it: {type(exc).__name__}); {how}") from None
    meta: Any = blob.get("meta") if isinstance(blob, dict) else None
    if isinstance(meta, str):  # the clutter layout keeps its metadata as JSON
        try:
            meta = json.loads(meta)
        except ValueError:
            meta = None
    if isinstance(meta, dict) and "dataset_name" in meta:  # the single-object layout
        meta = {**meta, "dataset": f"{meta['dataset_name']}@{meta.get('dataset_version')}",
                "content_hash": meta.get("dataset_content_hash")}
    fields = ("model", "dataset", "content_hash")
    if not (isinstance(meta, dict) and all(isinstance(meta.get(k), str) for k in fields)):
        raise GraspBenchError(f"{p}: a torch file, but not a grasp_bench checkpoint (no meta "
                              f"with model, dataset and content hash); {how}")
    record = meta.get("record")
    command = record.get("command", "") if isinstance(record, dict) else ""
    return {"model": meta["model"], "trained_on": meta["dataset"],
            "dataset_content_hash": meta["content_hash"],
            "grasp_bench_version": str(meta.get("grasp_bench_version", __version__)),
            "command": command if isinstance(command, str) else ""}


def release_checkpoint(path: str | Path, out_dir: str | Path, name: str | None = None
                       ) -> tuple[Path, str]:
    """Copy a checkpoint to ``out_dir/NAME-vVERSION.pt`` (NAME: the file's stem unless
    given; VERSION: the grasp_bench version that trained it) and return that path and its
    registry entry (TOML; mirrors left empty to fill in)."""
    import tomli_w

    from grasp_bench.config import tomllib

    src = Path(path)
    meta = checkpoint_meta(src)
    name = name or src.stem
    version = meta["grasp_bench_version"]
    try:
        ok = parse_spec(f"{name}@{version}") == (name, version)
    except ConfigError:
        ok = False
    if not ok:
        raise ConfigError(f"{src}: checkpoint name {name!r} version {version!r} cannot be "
                          "published: the registry needs a plain name (letters, digits, . _ -) "
                          "and a semantic version; rename the file")
    out = Path(out_dir) / f"{name}-v{version}.pt"
    sha = file_sha256(src)
    part = out.with_name(out.name + ".part")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.resolve() != src.resolve():
            shutil.copyfile(src, part)
            os.replace(part, out)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"{out}: cannot be written ({exc.strerror or exc})") from None
    table: dict[str, Any] = {
        "model": meta["model"], "trained_on": meta["trained_on"],
        "dataset_content_hash": meta["dataset_content_hash"], "sha256": sha,
        "description": f"{meta['model']} trained on {meta['trained_on']} "
                       f"(grasp_bench {version})",
        "licence": "MIT", "mirrors": [], "regenerate": meta["command"],
        "files": [{"name": out.name, "size": out.stat().st_size, "sha256": sha}],
    }
    head = (f"# Registry entry of {out.name}: add the base URLs that host it to mirrors, then "
            "paste into a registry.\n")
    entry = head + tomli_w.dumps({"checkpoints": {f"{name}@{version}": table}})
    registry_from_dict(tomllib.loads(entry), out)  # what is printed must load
    return out, entry
