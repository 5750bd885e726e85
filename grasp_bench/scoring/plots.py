"""Pictures of a score: the confusion matrix and the per-class rates with their intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.classes import CLASSES


def _as_rate(mean: dict[str, Any] | None) -> dict[str, Any] | None:
    """A bootstrap mean ({"mean", "ci95"}) in the shape of a rate ({"rate", "ci95"})."""
    return None if mean is None else {"rate": mean["mean"], "ci95": mean["ci95"]}


def score_plots(result: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Two PNGs of a score: ``confusion.png`` (rows: true class, columns: predicted, each row
    as fractions with its counts) and ``per_class.png`` (classification, collision-free, physics
    and robust success per class with their 95 % intervals); no confusion.png (nor
    classification bars) for a file that gives no classes. Returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grasp_bench.images import save_figure

    out = Path(out_dir)
    title = f"{result['model']} on {result['dataset']} {result['split']}"
    paths: list[Path] = []
    if result["confusion"] is not None:  # None: the file gives no classes
        conf = np.asarray(result["confusion"], dtype=float)
        rows = conf.sum(axis=1, keepdims=True)
        frac = np.divide(conf, rows, out=np.zeros_like(conf), where=rows > 0)
        fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
        ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
        for i, j in np.ndindex(conf.shape):
            if conf[i, j]:
                ax.text(j, i, f"{int(conf[i, j])}", ha="center", va="center", fontsize=8,
                        color="white" if frac[i, j] > 0.5 else "black")
        ax.set_xticks(range(len(CLASSES)), CLASSES, rotation=40, ha="right", fontsize=8)
        ax.set_yticks(range(len(CLASSES)), CLASSES, fontsize=8)
        ax.set_xlabel("predicted class")
        ax.set_ylabel("true class")
        acc = result["classification"]["rate"]
        ax.set_title(f"{title}\nclassification {100 * acc:.1f} % (counts; shade: row fraction)",
                     fontsize=9)
        fig.tight_layout()
        paths.append(save_figure(fig, out / "confusion.png"))

    per = result.get("per_class", {})
    names = list(result["classification_per_class"] or per)
    bars: list[tuple[str, list[dict[str, Any] | None]]] = [
        ("classification", [result["classification_per_class"][c] for c in names])
    ] if result["classification_per_class"] is not None else []
    bars.append(("collision-free", [per.get(c, {}).get("collision_free") for c in names]))
    if result.get("physics_success") is not None:
        bars.append(("physics success", [per.get(c, {}).get("physics") for c in names]))
        bars.append(("robust success", [_as_rate(per.get(c, {}).get("robust")) for c in names]))
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    width = 0.8 / len(bars)
    x = np.arange(len(names))
    for b, (label, rates) in enumerate(bars):
        val = np.array([r["rate"] if r and r["rate"] is not None else np.nan for r in rates])
        lo = np.array([r["ci95"][0] if r else np.nan for r in rates])
        hi = np.array([r["ci95"][1] if r else np.nan for r in rates])
        pos = x + (b - (len(bars) - 1) / 2) * width
        ax.bar(pos, np.nan_to_num(val), width, label=label)
        ax.errorbar(pos, np.nan_to_num(val), yerr=[np.nan_to_num(val - lo),
                                                   np.nan_to_num(hi - val)],
                    fmt="none", ecolor="0.25", elinewidth=0.8, capsize=2)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("rate (95 % interval)")
    ax.set_title(f"{title}: per class", fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    paths.append(save_figure(fig, out / "per_class.png"))
    return paths
