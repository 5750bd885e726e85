"""Where a model's top grasps land, class by class, beside their physics outcome: what tells a
seed that fails from one that holds (docs/measurements/2026-12-22-seed-robustness.md).

    .venv/bin/python benchmarks/top_grasps.py DATASET LABEL=PREDICTIONS.h5:SCORE.json ...

Per class and model: physics success at the pose, the top grasp's horizontal distance from
the cloud's centroid (median, mm) and that distance over the cloud's radius, the share
approaching from above (approach at least 30 degrees below the horizontal), the opening (mm)
the predicted fitness at the chosen grasp (the selection's score) and the angle between the
closing direction and the cloud's narrow side on the table (its xy minor principal axis; 0:
the fingers close across the narrow side, 90: along the long one), and the grasp centre's
height over the table beside the cloud's highest point (mm, medians). Last line: one JSON
object with every figure and the machine's core count. ``--smoke`` changes nothing but is
accepted as every benchmark's is: the inputs set the size (a tiny dataset's run in seconds).
"""

from __future__ import annotations

import json
import os
import sys

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.api import CLASSES, GraspDataset, quat_to_matrix, read_predictions


def per_class(dataset: str, predictions: str, score: str) -> dict[str, dict[str, float]]:
    data = GraspDataset(dataset, "test", as_torch=False)
    arrays, _ = read_predictions(predictions)
    gr = arrays["grasps"]
    top = {int(c): i for i, (c, r) in enumerate(zip(gr["cloud_index"], gr["rank"], strict=True))
           if r == 0}
    held = {int(c["cloud_index"]): bool(c["physics"])
            for c in json.load(open(score))["per_cloud"]}
    rows: dict[str, list[list[float]]] = {c: [] for c in CLASSES}
    for i in range(len(data)):
        cloud = data.world_cloud(i)
        r = int(cloud["index"])
        g = top[r]
        pts = cloud["points"]
        centroid = pts.mean(axis=0)
        radius = float(np.linalg.norm(pts[:, :2] - centroid[:2], axis=1).max())
        d = float(np.linalg.norm(gr["position"][g][:2] - centroid[:2]))
        frame = quat_to_matrix(gr["quaternion"][g].astype(np.float64)[None])[0]
        approach, closing = frame[:, 0], frame[:2, 1]
        # The cloud's narrow direction on the table: its xy minor principal axis.
        _, vecs = np.linalg.eigh(np.cov((pts[:, :2] - centroid[:2]).T))
        across = abs(float(closing @ vecs[:, 0])) / max(float(np.linalg.norm(closing)), 1e-9)
        cls = CLASSES[int(data[i]["class_id"])]
        rows[cls].append([held[r], 1000 * d, d / max(radius, 1e-9), approach[2] <= -0.5,
                          1000 * float(gr["width"][g]), float(gr["score"][g]),
                          float(np.degrees(np.arccos(min(across, 1.0)))),
                          1000 * float(gr["position"][g][2]), 1000 * float(pts[:, 2].max())])
    out = {}
    for c, v in rows.items():
        if not v:
            continue
        a = np.array(v, dtype=np.float64)
        out[c] = {"clouds": len(a), "physics": round(a[:, 0].mean(), 3),
                  "off_centre_mm": round(float(np.median(a[:, 1])), 1),
                  "off_centre_of_radius": round(float(np.median(a[:, 2])), 2),
                  "from_above": round(a[:, 3].mean(), 2),
                  "opening_mm": round(float(np.median(a[:, 4])), 1),
                  "score": round(float(np.median(a[:, 5])), 3),
                  "closing_off_narrow_deg": round(float(np.median(a[:, 6])), 1),
                  "centre_height_mm": round(float(np.median(a[:, 7])), 1),
                  "cloud_top_mm": round(float(np.median(a[:, 8])), 1)}
    return out


def main(argv: list[str]) -> None:
    dataset, models = argv[0], argv[1:]
    figures = {}
    for spec in models:
        label, _, files = spec.partition("=")
        predictions, _, score = files.partition(":")
        figures[label] = per_class(dataset, predictions, score)
    keys = ("physics", "off_centre_mm", "off_centre_of_radius", "from_above", "opening_mm",
            "score", "closing_off_narrow_deg", "centre_height_mm", "cloud_top_mm")
    print("| class | model | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for c in CLASSES:
        for label, table in figures.items():
            if c in table:
                print(f"| {c} | {label} | " + " | ".join(str(table[c][k]) for k in keys) + " |")
    print(json.dumps({"cores": os.cpu_count(), "per_class": figures}))


if __name__ == "__main__":
    main([a for a in sys.argv[1:] if a != "--smoke"])
