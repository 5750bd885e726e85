"""Usage: physics_speed.py [DATASET] [GRASPS] [--reference] [--stability] [--decide]
[--lift-step S]. Physics grasp trials per second per core (target >= 50; the default trial
ran 22-28 on 2026-12-25) and their success rate, on a fixed sample of grasps.

The sample: with DATASET, GRASPS (default 200) grasps drawn as trial_stability.py draws them
(stratified by class, 60 % kept, all simulated); without, the catalogue's first two objects
of each class are captured and labelled here (seeded) and GRASPS grasps are taken from their
labels the same way. ``--reference`` also runs physics.REFERENCE_TRIAL (the slow trial the
default one was measured against) on the same sample and reports both success rates.
``--stability`` also executes each grasp at its float32-rounded pose and at two poses 0.1 mm /
0.1 degree away (trial_stability.neighbours, seeded by the grasp's place in the sample) and
reports the share whose outcome none of them changes. ``--decide`` times the trial with
``decide_in_lift`` (a success decided in the lift, off by default), ``--lift-step S`` with the
lift and hold at S-second steps, ``--set KEY=VALUE`` (repeatable) with any other
GraspTrialConfig setting (a JSON value: ``--set lift_time=1.2 --set decide_margin=-0.07``);
any of them also runs the default trial and reports its figures beside (``default_*``) and
how many of the sample's outcomes the variant leaves as its.

``--smoke``: 8 grasps (one a class, unless GRASPS is given), from the first object of each
class without DATASET, in seconds.

One process. The rate is trials per second of process CPU time (the machine may be shared;
wall time is reported too). Loading each object's mesh and collision scene (cached per
process) happens before the timed loop and is reported apart. Prints one JSON object on its
last line.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.simulation.feasibility import trial_feasibility
from grasp_bench.simulation.trial import REFERENCE_TRIAL, GraspTrialConfig, grasp_trial

sys.path.insert(0, str(Path(__file__).resolve().parent))
from trial_stability import grasp_args, sample_grasps

Grasp = tuple[str, np.ndarray, np.ndarray, np.ndarray, float, str]


def dataset_sample(path: str, catalogue: Catalogue, n: int) -> list[Grasp]:
    from grasp_bench.data.h5io import read

    arrays = read(path)[0]
    cls = arrays["clouds"]["class_id"][arrays["grasps"]["cloud_index"]]
    return [(*grasp_args(arrays, i), CLASSES[cls[i]])
            for i in sample_grasps(arrays, catalogue, n)]


def captured_sample(catalogue: Catalogue, n: int, seed: int = 12, objects: int = 2
                    ) -> list[Grasp]:
    """Capture and label ``objects`` objects of each class; draw n grasps from their labels."""
    from grasp_bench.labelling.annealing import label_cloud, load_label_config
    from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config
    from grasp_bench.sensing.scene import posed_mesh

    cap_cfg, lab_cfg = load_capture_config(), load_label_config()
    rng = np.random.default_rng(seed)
    out: list[Grasp] = []
    per = n // len(CLASSES)
    for cls in CLASSES:
        pool: list[Grasp] = []
        for e in [e for e in catalogue if e.class_name == cls][:objects]:
            c = capture(catalogue, e.name, cap_cfg, capture_seed(seed, e.name, 0))
            p = c.processed
            if p.points is None:
                continue
            lab = label_cloud(p.points, p.normals, lab_cfg, np.random.default_rng(seed),
                              true_mesh=posed_mesh(catalogue, e.name, c.placement.pose),
                              camera_position=c.camera_pose[:3, 3])
            pool += [(e.name, c.placement.pose, lab.position[i].astype(np.float64),
                      lab.quaternion[i].astype(np.float64), float(lab.width[i]), cls,
                      bool(lab.kept[i])) for i in range(len(lab.fitness))]  # type: ignore[misc]
        for kept, k in ((True, round(per * 0.6)), (False, per - round(per * 0.6))):
            got = 0
            for j in rng.permutation(len(pool)):
                g = pool[j]
                if got == k:
                    break
                if g[6] == kept and trial_feasibility(catalogue, *g[:5]) == "":  # type: ignore[misc]
                    out.append(g[:6])
                    got += 1
    return out


def run(catalogue: Catalogue, sample: list[Grasp], cfg: GraspTrialConfig) -> dict[str, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    held = [grasp_trial(catalogue, *g[:5], cfg=cfg).success for g in sample]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    per_class = {c: [h for h, g in zip(held, sample, strict=True) if g[5] == c] for c in CLASSES}
    return {"trials": len(sample), "cpu_s": round(cpu, 2), "wall_s": round(wall, 2),
            "trials_per_s_per_core": round(len(sample) / cpu, 2),
            "trials_per_s_wall": round(len(sample) / wall, 2),
            "success_rate": round(float(np.mean(held)), 4),
            "per_class_success": {c: round(float(np.mean(h)), 3) for c, h in per_class.items()
                                  if h},
            "held": [int(h) for h in held]}


def stability(catalogue: Catalogue, sample: list[Grasp], held: list[int],
              cfg: GraspTrialConfig) -> float:
    """The share of the sample whose outcome (``held``) none of its neighbours changes."""
    from trial_stability import neighbours

    same = 0
    for k, (g, h) in enumerate(zip(sample, held, strict=True)):
        rng = np.random.default_rng(np.random.SeedSequence([12, k]))
        same += all(grasp_trial(catalogue, g[0], g[1], pos, q, g[4], cfg=cfg).success == h
                    for pos, q in neighbours(g[2], g[3], rng))
    return same / len(sample)


def main(dataset: str | None = None, n: int = 200, reference: bool = False,
         smoke: bool = False, stable: bool = False, decide: bool = False,
         lift_step: float | None = None, settings: dict[str, Any] | None = None) -> None:
    cat = Catalogue.load()
    sample = (dataset_sample(dataset, cat, n) if dataset
              else captured_sample(cat, n, objects=1 if smoke else 2))
    from grasp_bench.simulation.feasibility import clear_object_models, object_model

    clear_object_models()  # time the per-process cache a long run fills once
    t0 = time.perf_counter()
    for name in sorted({g[0] for g in sample}):
        object_model(cat, name)
    load = time.perf_counter() - t0
    cfg = GraspTrialConfig(**{"decide_in_lift": decide, "lift_time_step": lift_step,
                              **(settings or {})})
    fast = run(cat, sample, cfg)
    out: dict[str, Any] = {
        "benchmark": "physics_speed", "cores": os.cpu_count(),
        "sample": dataset or "captured", "grasps": len(sample), "decide_in_lift": decide,
        "lift_time_step": lift_step, "settings": settings or {},
        "physics_trials_per_s_per_core": fast["trials_per_s_per_core"],
        "physics_trials_per_s_wall": fast["trials_per_s_wall"],
        "success_rate": fast["success_rate"], "per_class_success": fast["per_class_success"],
        "cpu_s": fast["cpu_s"], "wall_s": fast["wall_s"], "model_load_s": round(load, 2),
        "target_trials_per_s_per_core": 50}
    line = (f"{len(sample)} trials: {fast['trials_per_s_per_core']:.1f} trials/s/core "
            f"(CPU), {fast['trials_per_s_wall']:.1f}/s wall; success {fast['success_rate']:.1%}")
    # A variant (--decide, --lift-step) is also set beside the default trial on every figure.
    trials = {"": (cfg, fast)}
    if cfg != GraspTrialConfig():
        default = run(cat, sample, GraspTrialConfig())
        trials["default_"] = (GraspTrialConfig(), default)
        out["default_trials_per_s_per_core"] = default["trials_per_s_per_core"]
        out["outcomes_as_default"] = round(float(np.mean(
            np.array(default["held"]) == np.array(fast["held"]))), 4)
        line += (f"; the default trial {default['trials_per_s_per_core']:.1f}/s, outcomes as "
                 f"it {out['outcomes_as_default']:.1%}")
    if reference:
        ref = run(cat, sample, REFERENCE_TRIAL)
        out.update({"reference_success_rate": ref["success_rate"],
                    "reference_per_class_success": ref["per_class_success"],
                    "reference_trials_per_s_per_core": ref["trials_per_s_per_core"],
                    "success_rate_difference": round(fast["success_rate"]
                                                     - ref["success_rate"], 4)})
        for key, (_, r) in trials.items():
            out[f"{key}outcome_agreement"] = round(float(np.mean(
                np.array(ref["held"]) == np.array(r["held"]))), 4)
        line += (f"; reference {ref['success_rate']:.1%} at "
                 f"{ref['trials_per_s_per_core']:.2f} trials/s/core, outcomes agree "
                 f"{out['outcome_agreement']:.1%}")
    if stable:
        for key, (c, r) in trials.items():
            out[f"{key}outcome_stability"] = round(stability(cat, sample, r["held"], c), 4)
        line += f"; outcomes stable {out['outcome_stability']:.1%}"
    print(line)
    print(json.dumps(out))


def trial_settings(argv: list[str]) -> dict[str, Any]:
    """The ``--set KEY=VALUE`` pairs of ``argv`` (removed from it) as GraspTrialConfig
    settings; an unknown key, a value that is not JSON or settings the trial refuses exit 2
    in one line."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(GraspTrialConfig)}
    settings: dict[str, Any] = {}
    while "--set" in argv:
        k = argv.index("--set")
        key, _, value = (argv[k + 1] if k + 1 < len(argv) else "").partition("=")
        del argv[k:k + 2]
        try:
            if key not in names:
                raise ValueError(f"no GraspTrialConfig setting {key!r}")
            settings[key] = json.loads(value)
        except ValueError as exc:
            print(f"error: --set {key}={value}: {exc}; give --set KEY=VALUE, VALUE in JSON",
                  file=sys.stderr)
            sys.exit(2)
    try:
        GraspTrialConfig(**settings)
    except (ValueError, TypeError) as exc:
        print(f"error: --set: {exc}; give settings the trial takes", file=sys.stderr)
        sys.exit(2)
    return settings


if __name__ == "__main__":
    argv = sys.argv[1:]
    step = None
    chosen = trial_settings(argv)
    if "--lift-step" in argv:
        k = argv.index("--lift-step")
        step = float(argv[k + 1])
        del argv[k:k + 2]
    args = [a for a in argv if not a.startswith("--")]
    smoke = "--smoke" in argv
    sizes = [int(a) for a in args if a.isdigit()]
    main(args[0] if args and not args[0].isdigit() else None,
         sizes[0] if sizes else 8 if smoke else 200, reference="--reference" in argv,
         smoke=smoke, stable="--stability" in argv, decide="--decide" in argv,
         lift_step=step, settings=chosen)
