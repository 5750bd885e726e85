"""The same dataset bits on every x86-64 machine: numpy's and OpenBLAS' CPU-dependent code is
pinned before numpy loads, whatever the environment asked for, and refused when it is not."""

from __future__ import annotations

import ctypes
import glob
import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from grasp_bench.determinism import BLAS, NUMPY_DISPATCH, _applies, dispatched

#: The `tiny` preset's arrays as grasp_bench makes them on any x86-64 machine with the pinned
#: stack (constraints.txt). A change here is a change of every dataset's bits: bump the
#: presets' versions with it, and the registry's content hashes.
TINY_CONTENT_HASH = "50cc7f15371e15f60b1a872eb6d31373d06336763408b8e37dff6063f110cb3e"

pinned_machine = pytest.mark.skipif(not _applies(),
                                    reason="the pin is for x86-64 machines with numpy 2.4")


def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=120)


def _openblas_cores() -> list[str]:
    """The kernel set each loaded OpenBLAS (numpy's, scipy's) runs, as it reports it."""
    import numpy as np
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS)

    out = []
    for lib in sorted(glob.glob(str(Path(np.__file__).parents[1] / "*.libs" / "*openblas*"))):
        so = ctypes.CDLL(lib)
        fn = next(getattr(so, n) for n in ("scipy_openblas_get_corename64_",
                                           "scipy_openblas_get_corename") if hasattr(so, n))
        fn.restype = ctypes.c_char_p
        out.append(fn().decode())
    return out


@pinned_machine
def test_this_process_runs_the_pinned_code():
    assert dispatched() == []
    cores = _openblas_cores()
    assert cores and set(cores) == {BLAS["OPENBLAS_CORETYPE"]}, cores


@pinned_machine
def test_the_pin_overrides_what_the_environment_asks():
    code = ("import grasp_bench, json, os; from grasp_bench.determinism import dispatched; "
            "print(json.dumps([dispatched(), os.environ['OPENBLAS_CORETYPE'], "
            "os.environ['NPY_DISABLE_CPU_FEATURES']]))")
    proc = _python(code, NPY_DISABLE_CPU_FEATURES="AVX512_SPR", OPENBLAS_CORETYPE="Haswell",
                   OPENBLAS_NUM_THREADS="2")
    assert proc.returncode == 0, proc.stderr
    on, core, disabled = json.loads(proc.stdout)
    assert on == [] and core == "Nehalem"
    assert sorted(disabled.split()) == sorted(NUMPY_DISPATCH)  # the user's AVX512_SPR once


@pinned_machine
def test_numpy_imported_first_is_refused_in_one_line():
    code = ("import numpy, grasp_bench\n"
            "from grasp_bench.errors import ConfigError\n"
            "from grasp_bench.data.runner import Runner\n"
            "try:\n    Runner()\nexcept ConfigError as e:\n    print(e)\n")
    proc = _python(code, NPY_DISABLE_CPU_FEATURES="")
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip()
    assert "\n" not in line and "would differ between machines" in line, line
    assert "import grasp_bench before numpy" in line


@pinned_machine
def test_tiny_is_the_same_bits_as_everywhere(tiny_dataset):
    path, _ = tiny_dataset
    with h5py.File(path, "r") as f:
        assert f.attrs["content_hash"] == TINY_CONTENT_HASH


@pinned_machine
def test_generate_says_whether_it_made_the_published_bits(tmp_path):
    from grasp_bench.publishing.registry import load_registry, published_check

    reg = load_registry()
    small = reg.resolve("grasp_bench-small")
    assert len(small.content_hash) == 64  # every shipped version records what it reproduces
    ok, line = published_check(small.name, small.version, small.content_hash, reg)
    assert ok and "bit for bit" in line
    ok, line = published_check(small.name, small.version, "0" * 64, reg)
    assert not ok and "makes other bits" in line
    assert published_check("grasp_bench-tiny", "0.6.0", "0" * 64, reg) is None


@pytest.mark.slow
@pinned_machine
def test_small_is_the_published_version(tmp_path):
    from click.testing import CliRunner

    from grasp_bench.cli import main

    result = CliRunner().invoke(main, ["generate", "--preset", "small", "--workers", "2",
                                       "--out-dir", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)  # --json prints one JSON object on stdout
    assert summary["published"] is True, summary["published_line"]
