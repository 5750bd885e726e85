"""The same bits on every x86-64 machine: numpy pinned to its baseline loops, OpenBLAS to one
kernel set.

numpy chooses SIMD loops at import, by what the CPU offers (AVX2, AVX-512, ...), and some of
them round differently in the last bit (its AVX-512 ``sin``, ``exp`` and ``log`` are SVML's,
not libm's). A dataset made on an AVX-512 machine then differs from one made on an AVX2
machine. OpenBLAS (numpy's and scipy's) likewise picks its kernels by CPU, and its matrix
products round by the kernel: one dataset came out with four content hashes this way
(``docs/stages/data.md``, "Same bytes on any machine"). So grasp_bench turns numpy's
dispatched loops off and names OpenBLAS' kernels (Nehalem: SSE4.2, what numpy's X86_V2
baseline assumes) and its threads (one) before numpy is imported (``pin``, from
``grasp_bench/__init__``), and every job checks that where it runs (``require_pinned``, from
data/runner). It costs no measurable time (the same page). Libraries with their own dispatch
that the pipeline uses (Open3D's Embree, with AVX and AVX2 kernels only; Bullet and FCL,
compiled without dispatch) give the same bits on every AVX2 machine.

Only this module's standard-library imports run at ``import grasp_bench``.
"""

from __future__ import annotations

import os
import platform
import sys

#: numpy's dispatched x86 feature groups (numpy 2.4): every loop above the X86_V2 baseline.
NUMPY_DISPATCH = ("X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR")

#: The numpy releases whose dispatch names are those above (constraints.txt pins 2.4.6).
NUMPY_SERIES = "2.4."

ENV = "NPY_DISABLE_CPU_FEATURES"

#: OpenBLAS' kernels and threads, read when numpy loads it (a thread count changes how some
#: products are split, and so their rounding).
BLAS = {"OPENBLAS_CORETYPE": "Nehalem", "OPENBLAS_NUM_THREADS": "1"}


def _numpy_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("numpy")
    except PackageNotFoundError:
        return ""


def _applies() -> bool:
    return (platform.machine().lower() in ("x86_64", "amd64")
            and _numpy_version().startswith(NUMPY_SERIES))


def pin() -> None:
    """Add numpy's dispatched features to ``NPY_DISABLE_CPU_FEATURES`` (kept with any the
    user set), unless numpy is imported already (then ``require_pinned`` says so) or this is
    not an x86-64 machine with numpy 2.4 (other machines make other bits anyway)."""
    if "numpy" in sys.modules or not _applies():
        return
    have = os.environ.get(ENV, "").replace(",", " ").split()
    os.environ[ENV] = " ".join(dict.fromkeys(have + list(NUMPY_DISPATCH)))
    os.environ.update(BLAS)


def dispatched() -> list[str]:
    """The dispatched numpy features in use in this process (empty when pinned)."""
    import importlib

    umath = importlib.import_module("numpy._core._multiarray_umath")
    return [k for k in umath.__cpu_dispatch__ if umath.__cpu_features__.get(k)]


def require_pinned() -> None:
    """Refuse to make or score data where numpy or OpenBLAS runs CPU-dependent code
    (ConfigError)."""
    if not _applies():
        return
    on = dispatched() + [f"{k}={os.environ.get(k, '')}" for k, v in BLAS.items()
                         if os.environ.get(k) != v]
    if on:
        from grasp_bench.errors import ConfigError

        need = " ".join([f"{ENV}='{' '.join(NUMPY_DISPATCH)}'"]
                        + [f"{k}={v}" for k, v in BLAS.items()])
        raise ConfigError(
            f"numpy runs CPU-dependent code ({', '.join(on)}), so results would differ "
            f"between machines: import grasp_bench before numpy (or set {need} before "
            "starting Python)")
