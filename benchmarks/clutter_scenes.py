"""Usage: clutter_scenes.py [SCENES] [CONFIG] [SHEET]. SCENES pile and SCENES packed scenes of
5 catalogue objects (scene-capture preset CONFIG, default labeller): each stage's time, the
objects removed, how many points each object gets at 1024, 2048 and 4096 points a scene, the
kept labels, and the best 3 kept grasps of each object executed in the whole scene and alone
(held rates and their confusion). Writes the sheet of the first two scenes of each kind to
SHEET (default docs/clutter_scenes.png). ``--smoke``: 1 scene of each kind (unless SCENES is
given) of 2 objects, 32 grasps an object annealed for 20 steps, the sheet in a temporary folder
(unless SHEET is given), in seconds. Last line: one JSON object."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.labelling.annealing import load_label_config
from grasp_bench.labelling.scene_labels import label_scene
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.pictures.scene_sheet import ScenePanel, scene_sheet
from grasp_bench.seeds import seed_for
from grasp_bench.sensing.clutter import scene_meshes
from grasp_bench.sensing.scene_capture import (
    capture_scene,
    load_scene_capture_config,
    process_scene,
)
from grasp_bench.simulation.scene_trial import SceneModel, scene_trial
from grasp_bench.simulation.trial import grasp_trial

COUNTS = (1024, 2048, 4096)


def main(scenes: int = 10, config: str = "default", sheet: str = "docs/clutter_scenes.png",
         objects: int = 5, smoke: bool = False) -> None:
    cat = Catalogue.load()
    names = sorted(e.name for e in cat.select(["catalogue"]))
    cfg = load_scene_capture_config(config)
    lcfg = load_label_config("default")
    if smoke:
        lcfg = dataclasses.replace(lcfg, n_grasps=32, iterations=20)
    t: dict[str, float] = {"settle": 0.0, "render": 0.0, "preprocess": 0.0, "label": 0.0,
                           "trials": 0.0}
    out: dict[str, dict[str, float]] = {}
    panels: list[ScenePanel] = []
    for kind in ("pile", "packed"):
        removed = present = 0
        thin = {n: 0 for n in COUNTS}
        per_object = {n: [] for n in COUNTS}
        kept = 0
        confusion = np.zeros((2, 2), dtype=int)  # [scene held, alone held]
        aimed = tried = 0
        for s in range(scenes):
            ss = seed_for(2026, "clutter-benchmark", kind, s)
            pick = [str(x) for x in np.random.default_rng(ss).choice(names, objects,
                                                                      replace=False)]
            cap = capture_scene(cat, pick, kind, cfg, ss)
            for k in ("settle", "render", "preprocess"):
                t[k] += cap.timings[k]
            removed += len(cap.scene.removed)
            present += len(cap.scene.names)
            cl = cap.cloud
            if cl.discarded:
                print(kind, s, "discarded:", cl.discarded)
                continue
            # The same chain at each point count (the raw cloud rebuilt from the render).
            for n in COUNTS:
                c2 = dataclasses.replace(cfg, preprocess=dataclasses.replace(
                    cfg.preprocess, n_points=n, min_points=min(cfg.preprocess.min_points, n)))
                again = _reprocess(cap, c2)
                counts = np.bincount(again.instance[again.instance >= 0],
                                     minlength=len(cap.scene.names))
                per_object[n] += counts.tolist()
                thin[n] += int((counts < 32).sum())
            t0 = time.perf_counter()
            labs = label_scene(cl.points, cl.normals, cl.instance, len(cap.scene.names), lcfg,
                               ss, true_meshes=scene_meshes(cat, cap.scene),
                               camera_position=cap.camera_pose[:3, 3])
            t["label"] += time.perf_counter() - t0
            kept += labs.kept_count()
            model = SceneModel(cat, cap.scene.names, cap.scene.poses)
            t0 = time.perf_counter()
            best_grasps = []
            for i, lab in enumerate(labs.per_object):
                if lab is None or not lab.kept.any():
                    continue
                k = np.flatnonzero(lab.kept)
                top = k[np.argsort(-lab.fitness[k], kind="stable")][:3]
                best_grasps.append((lab.position[top[0]], lab.quaternion[top[0]],
                                    float(lab.width[top[0]]), i))
                for j in top:
                    r = scene_trial(model, lab.position[j], lab.quaternion[j],
                                    float(lab.width[j]))
                    a = grasp_trial(cat, cap.scene.names[i], cap.scene.poses[i],
                                    lab.position[j], lab.quaternion[j], float(lab.width[j]))
                    confusion[int(r.success), int(a.success)] += 1
                    aimed += int(r.grasped == i)
                    tried += 1
            t["trials"] += time.perf_counter() - t0
            if s < 2:
                panels.append(ScenePanel(cap.render.cos_incidence, cap.render.mesh_id,
                                         cl.points, cl.instance, best_grasps,
                                         f"{kind} {s}: " + ", ".join(cap.scene.names)))
            print(kind, s, cap.scene.names, "removed", cap.scene.removed, "kept",
                  labs.kept_count(), flush=True)
        held = int(confusion[1].sum())
        out[kind] = {
            "scenes": scenes, "objects_left": present, "objects_removed": removed,
            "kept_labels": kept, "trials": tried,
            "scene_held": round(held / max(tried, 1), 3),
            "alone_held": round(int(confusion[:, 1].sum()) / max(tried, 1), 3),
            "confusion_scene_by_alone": confusion.tolist(),
            "aimed_at_labelled_object": round(aimed / max(tried, 1), 3),
            **{f"points_median_{n}": float(np.median(per_object[n])) for n in COUNTS},
            **{f"objects_under_32_points_{n}": thin[n] for n in COUNTS},
        }
    path = scene_sheet(panels, sheet)
    print("sheet:", path)
    total = 2 * scenes
    print(json.dumps({"cores": os.cpu_count(), "config": config,
                      "seconds_per_scene": {k: round(v / total, 3) for k, v in t.items()},
                      **out}))


def _reprocess(cap, cfg):
    """The scene chain again on the capture's noiseless raw cloud (its render)."""
    from grasp_bench.sensing.camera import depth_to_points

    raw, pix = depth_to_points(cap.render.depth, cfg.camera, cap.camera_pose)
    inst = cap.render.mesh_id[pix[:, 0], pix[:, 1]].astype(np.int64) - 1
    return process_scene(raw, inst, len(cap.scene.names), cfg, np.random.default_rng(0),
                         cap.camera_pose[:3, 3])


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    with tempfile.TemporaryDirectory() as tmp:
        main(int(a[0]) if a else 1 if smoke else 10, a[1] if len(a) > 1 else "default",
             a[2] if len(a) > 2 else str(Path(tmp) / "clutter_scenes.png") if smoke
             else "docs/clutter_scenes.png", 2 if smoke else 5, smoke)
