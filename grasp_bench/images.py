"""PNG files written whole or not at all: images as arrays and matplotlib figures. Every stage
may draw; this is where its pictures reach the disk."""

from __future__ import annotations

import io
import os
import pathlib
from typing import Any

import numpy as np

from grasp_bench.errors import GraspBenchError

__all__ = ["finish_part", "part_path", "save_figure", "save_png"]


def part_path(out) -> tuple[pathlib.Path, pathlib.Path]:
    """Return ``(out, out + '.part')`` with the parent folder created, or raise."""
    out = pathlib.Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraspBenchError(
            f"cannot create the folder for {out}: {exc.strerror or exc}; "
            "choose an output path in a writable folder"
        ) from None
    return out, out.with_name(out.name + ".part")


def finish_part(part: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """Atomically move the finished ``part`` file to ``out``."""
    os.replace(part, out)
    return out


def save_png(image: np.ndarray, out) -> pathlib.Path:
    """Write one RGB image as a PNG file.

    The file is written to ``out`` + ``.part`` and then renamed, so ``out`` is never left
    half-written; parent folders are created.

    Parameters
    ----------
    image : numpy.ndarray, shape (h, w, 3), uint8
        RGB image, row 0 at the top.
    out : str or pathlib.Path
        Destination PNG path.

    Returns
    -------
    pathlib.Path
        ``out``.
    """
    from PIL import Image

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise GraspBenchError(
            f"image must be an (h, w, 3) uint8 array; found {image.shape} {image.dtype}"
        )
    out, part = part_path(out)
    try:
        Image.fromarray(image).save(part, format="PNG")
        return finish_part(part, out)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"cannot write {out}: {exc.strerror or exc}") from None


def save_figure(fig: Any, out) -> pathlib.Path:
    """Write a matplotlib figure as a PNG (atomically, like save_png) and close it."""
    import matplotlib.pyplot as plt

    from grasp_bench.files import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    out = pathlib.Path(out)
    write_atomic(out, buf.getvalue())
    return out
