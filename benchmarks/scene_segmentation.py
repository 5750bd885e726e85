"""Usage: scene_segmentation.py CHECKPOINT DATASET [SCENES]. How well a per-point network trained
on clutter scenes (baselines/graspcaps/scenes.py) tells each point's class on the first SCENES
test scenes of a clutter DATASET (default 200): per-point accuracy over all points and over
object points, table against object, and for each scene's target class the share of its
points the network calls the target (recall) and of the points it calls the target, the
share that are (precision; against the target's share of the points), and the precision of
the 32 points it finds likeliest to be of the target (scenes.py's candidates where it calls
no point the target): what the target task's candidates rest on. ``--smoke``: the first
test scene (unless SCENES is given), in seconds. Last line: one JSON object."""

from __future__ import annotations

import json
import os
import sys

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np
import torch

from baselines.graspcaps.scenes import load_scene_checkpoint
from grasp_bench.api import SceneDataset


def main(checkpoint: str, dataset: str, scenes: int = 200) -> None:
    net, _, meta = load_scene_checkpoint(checkpoint)
    data = SceneDataset(dataset, "test", as_torch=False)
    n = min(scenes, len(data))

    hits = total = obj_hits = obj_total = side_hits = 0
    recall, precision, likeliest, base = [], [], [], []
    for i in range(n):
        item = data[i]
        with torch.no_grad():
            out = net(torch.as_tensor(item["points"][None]))
        logits = out["point_class"][0]
        pred = logits.argmax(dim=1).numpy()
        table = out["point_class"].shape[2] - 1
        true = np.asarray(item["point_class"])
        target = int(item["target_class"])
        hits += int((pred == true).sum())
        total += len(true)
        obj = true != table
        obj_hits += int((pred[obj] == true[obj]).sum())
        obj_total += int(obj.sum())
        side_hits += int(((pred == table) == (true == table)).sum())
        is_t, called_t = true == target, pred == target
        base.append(float(is_t.mean()))
        share = torch.log_softmax(logits, dim=1)[:, target].numpy()
        likeliest.append(float(is_t[np.argsort(-share, kind="stable")[:32]].mean()))
        if is_t.any():
            recall.append(float((called_t & is_t).sum() / is_t.sum()))
        precision.append(float((called_t & is_t).sum() / called_t.sum()) if called_t.any()
                         else 0.0)
    result = {"cores": os.cpu_count(), "model": meta["model"], "checkpoint": checkpoint,
              "scenes": n, "point_accuracy": round(hits / total, 4),
              "object_point_accuracy": round(obj_hits / max(obj_total, 1), 4),
              "table_vs_object": round(side_hits / total, 4),
              "target_recall": round(float(np.mean(recall)), 4),
              "target_precision": round(float(np.mean(precision)), 4),
              "likeliest_32_precision": round(float(np.mean(likeliest)), 4),
              "target_share": round(float(np.mean(base)), 4),
              "scenes_with_no_target_point_called": int(sum(p == 0.0 for p in precision))}
    print(f"{meta['model']}: point accuracy {result['point_accuracy']:.3f}, on objects "
          f"{result['object_point_accuracy']:.3f}, table/object {result['table_vs_object']:.3f}, "
          f"target recall {result['target_recall']:.3f}, precision "
          f"{result['target_precision']:.3f}, likeliest 32 precision "
          f"{result['likeliest_32_precision']:.3f}")
    print(json.dumps(result))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    if len(a) < 2:
        raise SystemExit(__doc__.splitlines()[0])
    main(a[0], a[1], int(a[2]) if len(a) > 2 else 1 if smoke else 200)
