"""Usage: trial_agreement.py DATASET [N] [--trial MODULE:FUNCTION] [--seed S]
[--disagreements OUT.json] [--settings JSON]

How often the project's grasp trial and the independent one of tests/independent_trial.py
agree. Samples N grasps (default 208) of DATASET, stratified by class (the same number from
each) and by fitness within a class (half at or above the labeller's threshold, 30 % in
[0.1, threshold), 20 % below 0.1), only grasps whose cloud's object is in the catalogue; runs
both trials on each in this one process; prints the confusion matrix, the agreement per class
and a diagnostic line for each disagreement (class, object, fitness, width, each trial's lift,
why a trial did not simulate it, and whether it is a fingertip-on-table grasp: the gripper's
lowest point less than 3 mm above the table at the grasp pose). The last line is JSON.

``--trial`` names the function to compare with (default grasp_bench.simulation.trial:grasp_trial),
called as f(catalogue, name, object_pose, position, quaternion, width); it may return an
object with ``success`` (and ``lift``, ``infeasible``) attributes, or a (success, info dict)
pair. ``--disagreements`` writes every disagreement, with all diagnostics, to a JSON file
(to sort them by cause). ``--settings`` overrides fields of the independent trial's
TrialSettings, e.g. '{"self_locking": false}', to measure how much a modelling choice
matters. ``--smoke``: the first 2 grasps (by row: the first class's, one at or above the
threshold and one in [0.1, threshold)) of a sample of N (default 16), in seconds.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from independent_trial import (
    TrialSettings,
    independent_trial,
    lowest_point,
    quat_wxyz_to_matrix,
)

from grasp_bench.data.h5io import read
from grasp_bench.errors import ConfigError
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.simulation.gripper import GripperConfig

#: Fitness strata within a class and their shares: at or above the labeller's threshold, in
#: [0.1, threshold), below 0.1.
STRATA = (("high", 0.5), ("mid", 0.3), ("low", 0.2))

#: A grasp whose gripper comes this close (m) to the table at the grasp pose counts as
#: "fingertip on the table".
TABLE_NEAR = 0.003


def cause(d: dict[str, Any], min_lift: float) -> str:
    """A first guess at why the trials disagree on grasp ``d`` (a disagreement record):
    "feasibility" (one trial refused it unsimulated, the other ran it), "threshold" (both
    lifted it to within 2 cm of ``min_lift``: held, but slipping), "near table" (fingertips
    less than TABLE_NEAR above the table), else "dynamics"."""
    if bool(d["infeasible_project"]) != bool(d["infeasible_independent"]):
        return "feasibility"
    lifts = (d["lift_project"], d["lift_independent"])
    if all(math.isfinite(v) and abs(v - min_lift) < 0.02 for v in lifts):
        return "threshold"
    return "near table" if d["fingertip_on_table"] else "dynamics"


def load_trial(path: str) -> Any:
    """The function named ``module:function``."""
    module, _, func = path.partition(":")
    return getattr(importlib.import_module(module), func or "grasp_trial")


def outcome(result: Any) -> tuple[bool, float, str]:
    """(success, lift m, why not simulated) of a trial's result, whatever its form."""
    if isinstance(result, tuple) and len(result) == 2 and isinstance(result[1], dict):
        ok, info = result
        return bool(ok), float(info.get("lift", math.nan)), str(info.get("infeasible", ""))
    return (bool(result.success), float(getattr(result, "lift", math.nan)),
            str(getattr(result, "infeasible", "")))


def finite(value: Any) -> Any:
    """``value`` with NaN and infinities as None, so the JSON written is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def sample(arrays: dict[str, dict[str, np.ndarray]], attrs: dict[str, Any], names: set[str],
           n: int, rng: np.random.Generator) -> np.ndarray:
    """Grasp rows (k,) stratified by class and fitness (see the module docstring)."""
    g, cl, ob = arrays["grasps"], arrays["clouds"], arrays["objects"]
    threshold = float(json.loads(attrs["config_json"])["label"]["threshold"])
    obj = cl["object_id"][g["cloud_index"]]
    known = np.array([ob["name"][o].decode() in names for o in obj])
    cls = cl["class_id"][g["cloud_index"]]
    fit = g["fitness"].astype(np.float64)
    classes = np.unique(cls)
    per = math.ceil(n / len(classes))
    rows: list[int] = []
    for c in classes:
        pool = known & (cls == c)
        bounds = {"high": (threshold, math.inf), "mid": (0.1, threshold), "low": (-1.0, 0.1)}
        chosen: list[int] = []
        left = per
        for i, (stratum, share) in enumerate(STRATA):
            lo, hi = bounds[stratum]
            cand = np.flatnonzero(pool & (fit >= lo) & (fit < hi))
            cand = np.setdiff1d(cand, chosen)
            want = left if i == len(STRATA) - 1 else min(left, round(per * share))
            take = rng.choice(cand, size=min(want, len(cand)), replace=False)
            chosen += [int(x) for x in take]
            left = per - len(chosen)
        if left > 0:  # a short stratum: top up from the rest of the class
            rest = np.setdiff1d(np.flatnonzero(pool), chosen)
            chosen += [int(x) for x in rng.choice(rest, size=min(left, len(rest)), replace=False)]
        rows += chosen
    return np.array(sorted(rows), dtype=np.int64)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("n", nargs="?", type=int, default=None)
    ap.add_argument("--trial", default="grasp_bench.simulation.trial:grasp_trial")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--disagreements", type=Path, default=None)
    ap.add_argument("--settings", default="{}", help="TrialSettings overrides as JSON")
    ap.add_argument("--smoke", action="store_true",
                    help="the first 2 grasps of a sample of N (default 16)")
    args = ap.parse_args()
    if args.n is None:
        args.n = 16 if args.smoke else 208
    settings = TrialSettings(**json.loads(args.settings))

    trial = load_trial(args.trial)
    cat = Catalogue.load()
    names = {e.name for e in cat}
    arrays, attrs = read(args.dataset)
    classes = json.loads(attrs["classes_json"])
    rows = sample(arrays, attrs, names, args.n, np.random.default_rng(args.seed))
    if args.smoke:
        rows = rows[:2]
    g, cl, ob = arrays["grasps"], arrays["clouds"], arrays["objects"]
    cfg = GripperConfig()
    counts: Counter[str] = Counter()
    refused: Counter[str] = Counter()  # grasps a trial failed unsimulated, by trial
    both_sim = [0, 0]  # agreements, grasps simulated by both trials
    per_class: dict[str, list[int]] = {c: [0, 0] for c in classes}
    disagreements: list[dict[str, Any]] = []
    t_proj = t_ind = 0.0
    t_start = time.perf_counter()
    for k, r in enumerate(rows):
        ci = int(g["cloud_index"][r])
        name = ob["name"][cl["object_id"][ci]].decode()
        cls = classes[int(cl["class_id"][ci])]
        pose = cl["object_pose"][ci].astype(np.float64)
        pos = g["position"][r].astype(np.float64)
        quat = g["quaternion"][r].astype(np.float64)
        width = float(g["width"][r])
        t0 = time.perf_counter()
        ok_p, lift_p, why_p = outcome(trial(cat, name, pose, pos, quat, width))
        t1 = time.perf_counter()
        ok_i, info = independent_trial(cat, name, pose, pos, quat, width, settings=settings)
        t2 = time.perf_counter()
        t_proj += t1 - t0
        t_ind += t2 - t1
        key = {(True, True): "both", (True, False): "only_project",
               (False, True): "only_independent", (False, False): "neither"}[(ok_p, ok_i)]
        counts[key] += 1
        per_class[cls][0] += int(ok_p == ok_i)
        per_class[cls][1] += 1
        refused["project"] += int(bool(why_p))
        refused["independent"] += int(bool(info["infeasible"]))
        if not why_p and not info["infeasible"]:
            both_sim[0] += int(ok_p == ok_i)
            both_sim[1] += 1
        if ok_p != ok_i:
            low = lowest_point(pos, quat_wxyz_to_matrix(quat), width / 2, cfg)
            d = {"row": int(r), "class": cls, "object": name,
                 "fitness": float(g["fitness"][r]), "width": width,
                 "label_physics": int(g["physics"][r]), "project": ok_p,
                 "independent": ok_i, "lift_project": lift_p, "lift_independent": info["lift"],
                 "infeasible_project": why_p, "infeasible_independent": info["infeasible"],
                 "lowest_z_grasp": low, "fingertip_on_table": bool(low < TABLE_NEAR),
                 "approach_z": float(quat_wxyz_to_matrix(quat)[2, 0]),
                 **{f"ind_{k2}": v for k2, v in info.items() if k2 not in ("lift", "infeasible")}}
            d["cause"] = cause(d, settings.min_lift)
            disagreements.append(d)
        print(f"[{k + 1}/{len(rows)}] {cls:19s} {name:16s} fit {g['fitness'][r]:.2f} "
              f"project {int(ok_p)} independent {int(ok_i)}", flush=True)
    seconds = time.perf_counter() - t_start
    n = len(rows)
    agree = counts["both"] + counts["neither"]

    print("\nconfusion matrix (rows: project trial, columns: independent trial)")
    print(f"{'':18s}{'indep holds':>12s}{'indep drops':>12s}")
    print(f"{'project holds':18s}{counts['both']:12d}{counts['only_project']:12d}")
    print(f"{'project drops':18s}{counts['only_independent']:12d}{counts['neither']:12d}")
    print(f"\nagreement {agree}/{n} = {agree / n:.3f}")
    print(f"failed unsimulated (unreachable): project {refused['project']}, independent "
          f"{refused['independent']}; agreement on the {both_sim[1]} grasps both simulated: "
          f"{both_sim[0]}/{both_sim[1]} = {both_sim[0] / max(both_sim[1], 1):.3f}")
    print("\nper class:")
    for c, (a, m) in per_class.items():
        if m:
            print(f"  {c:19s} {a:3d}/{m:3d} = {a / m:.3f}")
    if disagreements:
        print("\ndisagreements:")
        for d in disagreements:
            print(f"  row {d['row']:5d} [{d['cause']}] {d['class']:19s} {d['object']:16s} "
                  f"fit {d['fitness']:.2f} width {d['width'] * 1000:5.1f} mm  "
                  f"lift project {d['lift_project']:+.3f} independent "
                  f"{d['lift_independent']:+.3f}  "
                  f"not simulated: project {d['infeasible_project'] or '-'} independent "
                  f"{d['infeasible_independent'] or '-'}  "
                  f"fingertip-on-table {d['fingertip_on_table']} "
                  f"(lowest {d['lowest_z_grasp'] * 1000:+.1f} mm at the grasp width, "
                  f"{d['ind_lowest_z'] * 1000:+.1f} mm opened)  "
                  f"contacts L{int(d['ind_left_contact'])} R{int(d['ind_right_contact'])}")
        causes = Counter(d["cause"] for d in disagreements)
        print("by cause: " + ", ".join(f"{c} {k}" for c, k in causes.most_common()))
    if args.disagreements is not None:
        args.disagreements.write_text(json.dumps(
            [{k: finite(v) for k, v in d.items()} for d in disagreements], indent=1))
    print(f"\n{seconds:.0f} s: project trial {t_proj / n:.2f} s/grasp, independent "
          f"{t_ind / n:.2f} s/grasp")
    print(json.dumps({"cores": os.cpu_count(), "agreement": agree / n, "n": n,
                      "both": counts["both"], "only_project": counts["only_project"],
                      "only_independent": counts["only_independent"],
                      "neither": counts["neither"], "trial": args.trial,
                      "settings": json.loads(args.settings),
                      "refused": dict(refused), "n_simulated_both": both_sim[1],
                      "agreement_simulated_both": both_sim[0] / max(both_sim[1], 1),
                      "causes": dict(Counter(d["cause"] for d in disagreements)),
                      "seconds": round(seconds, 1),
                      "per_class": {c: a / m for c, (a, m) in per_class.items() if m}}))


if __name__ == "__main__":
    try:
        main()
    except ConfigError as exc:
        sys.exit(f"trial_agreement: {exc}")
