"""Readers under a 2 GiB address-space limit, on files a few kilobytes long that declare
10 GiB: each command refuses in one line with exit 2 before reading (grasp_bench/memory.py),
never a MemoryError traceback."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from grasp_bench.data.schema import FILES_GROUP, GROUPS, PREDICTION_GROUPS
from grasp_bench.scoring.references import oracle_predictions

LIMIT = 2 << 30
DECLARED = 10 << 30


def _declaring(src: Path, dst: Path, groups, declared: int = DECLARED) -> Path:
    """``dst``: ``src``'s attributes and ``groups``' layout, every group's rows chosen so that
    the fields declare ``declared`` bytes in all, stored as unwritten gzip chunks (a few KB)."""
    with h5py.File(src, "r") as f:
        attrs = dict(f.attrs)
    share = declared // len(groups)
    with h5py.File(dst, "w") as f:
        f.attrs.update(attrs)
        for g, fields in groups.items():
            row = sum(np.dtype(fd.dtype).itemsize * int(np.prod(fd.shape)) for fd in fields)
            rows = share // row + 1
            grp = f.create_group(g)
            for fd in fields:
                grp.create_dataset(fd.name, shape=(rows, *fd.shape), dtype=fd.dtype,
                                   chunks=(min(rows, 1024), *fd.shape), compression="gzip")
    return dst


def _carried_declaring(src: Path, dst: Path) -> Path:
    """A copy of the dataset ``src`` whose carried files declare 10 GiB of bytes."""
    import shutil

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        index = f[FILES_GROUP].attrs["index"]
        del f[FILES_GROUP]
        grp = f.create_group(FILES_GROUP)
        grp.create_dataset("bytes", shape=(DECLARED,), dtype=np.uint8, chunks=(1 << 20,),
                           compression="gzip")
        grp.attrs["index"] = index
    return dst


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))


def _run(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("grasp-bench")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300,
                          preexec_fn=_limited)


@pytest.fixture(scope="module")
def files(tiny_dataset, tmp_path_factory):
    path, _ = tiny_dataset
    tmp = tmp_path_factory.mktemp("memory")
    pred = oracle_predictions(path, "test", tmp / "oracle.h5")
    out = {"dataset": path, "predictions": pred,
           "big_dataset": _declaring(path, tmp / "big.h5", GROUPS),
           "big_predictions": _declaring(pred, tmp / "big-pred.h5", PREDICTION_GROUPS),
           "big_carried": _carried_declaring(path, tmp / "big-carried.h5")}
    for key in ("big_dataset", "big_predictions", "big_carried"):
        assert out[key].stat().st_size < 4 << 20  # a small file declaring 10 GiB
    return out


@pytest.mark.parametrize("command", [
    ("info", "{big_dataset}"),
    ("verify", "{big_dataset}", "--samples", "1"),
    ("score", "{predictions}", "--dataset", "{big_dataset}", "--top-k", "1"),
    ("score", "{big_predictions}", "--dataset", "{dataset}", "--top-k", "1"),
    ("info", "{big_carried}"),
    ("score", "{predictions}", "--dataset", "{big_carried}", "--top-k", "1"),
], ids=["info", "verify", "score-dataset", "score-predictions", "info-carried",
        "score-carried"])
def test_readers_refuse_what_the_limit_cannot_hold(files, command):
    args = [a.format(**{k: str(v) for k, v in files.items()}) for a in command]
    r = _run(*args)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "GiB" in lines[0] and "may allocate" in lines[0], lines[0]


def test_the_same_commands_run_under_the_limit_on_honest_files(files):
    """The bound refuses what is too large, not everything: the real tiny files are read."""
    r = _run("info", str(files["dataset"]))
    assert r.returncode == 0, r.stderr[-2000:]
    r = _run("score", str(files["predictions"]), "--dataset", str(files["dataset"]),
             "--no-physics")
    assert r.returncode == 0, r.stderr[-2000:]
