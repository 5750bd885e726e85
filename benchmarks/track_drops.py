"""Usage: track_drops.py [ENTRIES_DIR] [OUT.png]. The generalisation tracks' figure: for every
model measured on the thesis test split and on a track (novel objects, the Kinect sensor, real
scans), its physics success on the track minus on the thesis test, with the track's 95 %
interval, beside the rule's (docs/stages/tracks.md). Reads the leaderboard entries (default
leaderboard/entries), draws OUT (default docs/track_drops.png; ``--smoke``: in a temporary
folder, unless OUT is given). Last line: one JSON object."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
from grasp_bench.scoring.leaderboard import load_entries

BASE = ("grasp_bench-thesis@1.5.0", "test")
TRACKS = {"novel objects": ("grasp_bench-novel@1.6.0", "novel"),
          "Kinect v1 sensor": ("grasp_bench-kinect@1.0.0", "test"),
          "real scans": ("grasp_bench-scans@1.0.0", "test")}
ORDER = ("oracle", "heuristic", "constant", "random")


def drops(entries_dir: Path) -> dict[str, dict[str, dict[str, float]]]:
    """Per model (name and preset), per track: base and track physics success, the change
    and the track's interval; measured rows only."""
    found: dict[tuple[str, str], dict[str, dict]] = {}
    for _, e in load_entries(entries_dir):
        m = (e.get("metrics") or {}).get("physics_success")
        if e.get("reported") or not m:
            continue
        model = e["model"] + (f" ({e['preset']})" if e.get("preset") else "")
        found.setdefault((e["dataset"], e["split"]), {})[model] = e
    base = found.get(BASE, {})
    out: dict[str, dict[str, dict[str, float]]] = {}
    for track, key in TRACKS.items():
        for model, e in found.get(key, {}).items():
            if model in base:
                m = e["metrics"]["physics_success"]
                b = _base_of(base[model], e)
                out.setdefault(model, {})[track] = {
                    "thesis_test": b, "track": m["mean"], "change": round(m["mean"] - b, 4),
                    "ci95": m.get("ci95")}
    return out


def _base(entry: dict) -> float:
    return float(entry["metrics"]["physics_success"]["mean"])


def _base_of(base: dict, track: dict) -> float:
    """The thesis-test figure of the checkpoints a track row was predicted from: the base
    entry's per-seed figures of those checkpoints where it names them, else its mean."""
    named = [h for h in base.get("checkpoint_sha256", []) if h]
    wanted = [h for h in track.get("checkpoint_sha256", []) if h]
    per_seed = base["metrics"]["physics_success"].get("per_seed")
    if not wanted or not per_seed or not set(wanted) <= set(named):
        return _base(base)
    sel = [per_seed[base["checkpoint_sha256"].index(h)] for h in wanted]
    return round(sum(sel) / len(sel), 4)


def draw(table: dict[str, dict[str, dict[str, float]]], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grasp_bench.images import save_figure

    models = sorted(table, key=lambda m: (ORDER.index(m) if m in ORDER else -1, m))
    tracks = [t for t in TRACKS if any(t in table[m] for m in models)]
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    width = 0.8 / max(len(tracks), 1)
    for k, track in enumerate(tracks):
        xs, ys, lo, hi = [], [], [], []
        for i, model in enumerate(models):
            row = table[model].get(track)
            if row is None:
                continue
            xs.append(i + (k - (len(tracks) - 1) / 2) * width)
            ys.append(100 * row["change"])
            ci = row["ci95"] or [row["track"], row["track"]]
            lo.append(100 * (row["track"] - ci[0]))
            hi.append(100 * (ci[1] - row["track"]))
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=track)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(range(len(models)), models, rotation=20, ha="right")
    ax.set_ylabel("physics success: track - thesis test (points)")
    ax.set_title("Each model on the generalisation tracks against the thesis test split "
                 "(bars: the track's 95 % interval)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)


def main(folder: str) -> None:
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    entries = Path(a[0]) if a else Path("leaderboard/entries")
    out = Path(a[1]) if len(a) > 1 else (Path(folder) / "track_drops.png"
                                         if "--smoke" in sys.argv[1:] else
                                         Path("docs/track_drops.png"))
    table = drops(entries)
    if table:
        draw(table, out)
    print(json.dumps({"figure": str(out) if table else None, "drops": table,
                      "cores": os.cpu_count()}))


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        main(tmp)
