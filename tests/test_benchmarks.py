"""Every script of benchmarks/ in its smoke mode (benchmarks/README.md): run with ``--smoke`` on
tiny inputs, its last line of output parsed as JSON and the figures its docstring promises
checked for presence, and its headline figures for being finite numbers. No timing is
asserted: a benchmark's figures are for a person to read, not for the suite to judge."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import runpy
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
#: Files of benchmarks/ that are not benchmarks (a module the others import), with why. None
#: now: trial_stability.py lends grasp_args and sample_grasps to label_robustness.py and
#: physics_speed.py, but is a benchmark of its own too.
NOT_BENCHMARKS: dict[str, str] = {}
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if p.stem not in NOT_BENCHMARKS)

Get = Callable[[str], Any]  # a fixture's value by name (request.getfixturevalue)


@dataclass(frozen=True)
class Smoke:
    """How a benchmark's smoke run is made and what its JSON line must hold."""

    #: The arguments after the script's path, from the fixtures (``--smoke`` is added).
    args: Callable[[Get], list[str]]
    #: Keys the JSON object must have.
    keys: tuple[str, ...]
    #: Its headline figures, which must be finite numbers: dotted paths into the object, a
    #: ``*`` standing for every key (or item) at that level, of which there must be one.
    numbers: tuple[str, ...]
    #: Why the script runs in a child process; empty: in this one (no second start-up).
    child: str = ""
    #: A session fixture that made the run already (its output the text of its stdout), so
    #: that other runs can take its files as their inputs.
    shared: str = ""


def _tiny(get: Get) -> str:
    return str(get("tiny_dataset")[0])


SMOKE: dict[str, Smoke] = {
    "baseline_train": Smoke(
        lambda get: [], shared="baseline_run",
        keys=("benchmark", "model", "preset", "seed", "dataset", "cores", "torch_threads",
              "wall_s", "train_s", "predict_s", "clouds", "parameters",
              "classification_accuracy", "fitness_accuracy", "target_wall_s"),
        numbers=("wall_s", "train_s", "predict_s", "clouds", "parameters",
                 "classification_accuracy", "fitness_accuracy")),
    "capture_rates": Smoke(
        lambda get: [],
        keys=("benchmark", "config", "cores", "seeds", "captures", "usable", "usable_fraction",
              "far_points_fraction", "per_class"),
        numbers=("captures", "usable", "usable_fraction", "far_points_fraction",
                 "per_class.*.captures")),
    "capture_speed": Smoke(
        lambda get: [],
        keys=("benchmark", "cores", "captures", "settle_ms", "render_ms", "noise_ms",
              "preprocess_ms", "captures_per_s_per_core", "with_settle_per_s_per_core",
              "target_per_s_per_core"),
        numbers=("settle_ms", "render_ms", "noise_ms", "preprocess_ms",
                 "captures_per_s_per_core", "with_settle_per_s_per_core")),
    "catalogue": Smoke(
        lambda get: [],
        child="it builds on a pool of 2 forked workers, and a fork of a process that has run "
              "torch's OpenMP threads (this one) can hang",
        keys=("benchmark", "cores", "objects", "build_s_1_worker", "build_s_2_workers",
              "speedup_2_workers", "drop_wall_s_median", "drop_wall_s_max",
              "rest_time_s_median", "rest_time_s_max", "pieces_median"),
        numbers=("objects", "build_s_1_worker", "build_s_2_workers", "speedup_2_workers",
                 "drop_wall_s_median", "drop_wall_s_max", "rest_time_s_median",
                 "rest_time_s_max", "pieces_median")),
    "cli_help": Smoke(
        lambda get: [],
        keys=("benchmark", "cores", "repeats", "median_s", "max_s", "target_s"),
        numbers=("median_s", "max_s")),
    "clutter_generate": Smoke(
        lambda get: [], shared="clutter_run",
        keys=("cores", "workers", "preset", "wall_s", "wall_min", "scenes", "discarded",
              "seconds_per_scene_per_worker", "stage_s", "objects_placed", "objects_removed",
              "grasps", "kept_grasps", "objects_verified", "objects_best_held",
              "content_hash"),
        numbers=("wall_s", "seconds_per_scene_per_worker", "scenes.*", "stage_s.*", "grasps",
                 "kept_grasps", "objects_placed")),
    "clutter_scenes": Smoke(
        lambda get: ["1", "default", str(get("tmp_path") / "sheet.png")],
        keys=("cores", "config", "seconds_per_scene", "pile", "packed"),
        numbers=("seconds_per_scene.*", *(f"{kind}.{k}" for kind in ("pile", "packed")
                                           for k in ("scene_held", "alone_held", "trials",
                                                     "kept_labels", "points_median_1024",
                                                     "points_median_4096")))),
    "edgeconv_speed": Smoke(
        lambda get: [],
        keys=("benchmark", "cores", "torch_threads", "batch", "points", "k", "votes",
              "reference_inference_samples_per_s", "reference_train_samples_per_s",
              "fast_inference_samples_per_s", "fast_train_samples_per_s",
              "inference_speedup", "train_speedup", "target_inference_speedup"),
        numbers=("reference_inference_samples_per_s", "reference_train_samples_per_s",
                 "fast_inference_samples_per_s", "fast_train_samples_per_s",
                 "inference_speedup", "train_speedup")),
    "generate_scaling": Smoke(
        lambda get: [],
        keys=("benchmark", "cores", "presets", "modes", "same_bytes_every_mode", "tiny",
              "cluster_estimate"),
        numbers=("tiny.1.wall_s", "tiny.1.clouds", "tiny.1.stage_s.*", "tiny.core_s_per_cloud",
                 "tiny.efficiency.*", "cluster_estimate.jobs_core_s",
                 "cluster_estimate.wall_s")),
    "generate_speed": Smoke(
        lambda get: [],
        keys=("benchmark", "preset", "cores", "wall_s", "stage_s", "speedup", "clouds",
              "captures_rendered", "grasps", "physics_trials", "target_wall_s"),
        numbers=("wall_s.*", "stage_s.*.*", "speedup.*", "clouds", "captures_rendered",
                 "grasps", "physics_trials")),
    "label_robustness": Smoke(
        lambda get: [_tiny(get)],
        keys=("benchmark", "cores", "dataset", "position_error_mm", "rotation_error_deg",
              "per_class", "fitness_auc_held_all", "not_held_all", "wall_s", "target_held"),
        numbers=("per_class.*.grasps", "per_class.*.held", "per_class.*.held_ci95.*",
                 "per_class.*.held_all", "not_held_all", "wall_s")),
    "labeller_speed": Smoke(
        lambda get: [],
        keys=("benchmark", "cores", "clouds", "grasps", "iterations",
              "annealed_grasps_per_s_per_core", "fitness_s", "collision_s", "other_s",
              "fitness_evals_per_s", "collision_checks_per_s", "physics_trials",
              "physics_trials_per_s", "target_grasps_per_s_per_core"),
        numbers=("annealed_grasps_per_s_per_core", "fitness_s", "collision_s", "other_s",
                 "fitness_evals_per_s", "collision_checks_per_s", "physics_trials_per_s")),
    "loop_breakdown": Smoke(
        lambda get: [],
        keys=("cores", "results"),
        numbers=("results.*.rounds", "results.*.attempts", "results.*.grasp_success",
                 "results.*.infeasible", "results.*.by_class.*.attempts")),
    "loop_declutter": Smoke(
        lambda get: [],
        keys=("cores", "workers", "policy", "rounds", "objects", "wall_s", "wall_min",
              "second_run_s", "seconds_per_round_per_worker", "identical_rerun",
              "killed_after_s", "rounds_stored_when_killed", "resume_s",
              "identical_after_resume", "grasp_success", "declutter_rate", "sha256"),
        numbers=("wall_s", "second_run_s", "seconds_per_round_per_worker", "killed_after_s",
                 "resume_s", "grasp_success", "declutter_rate")),
    "physics_speed": Smoke(
        lambda get: ["--stability", "--decide", "--lift-step", "0.005", "--set", "lift_time=1.2",
                     "--set", "lift_acceleration=4", "--set", "decide_from=0.1", "--set",
                     "decide_margin=-0.07"],
        keys=("benchmark", "cores", "sample", "grasps", "decide_in_lift", "lift_time_step",
              "settings",
              "physics_trials_per_s_per_core", "physics_trials_per_s_wall", "success_rate",
              "per_class_success", "cpu_s", "wall_s", "model_load_s",
              "target_trials_per_s_per_core", "outcome_stability",
              "default_trials_per_s_per_core", "outcomes_as_default",
              "default_outcome_stability"),
        numbers=("grasps", "physics_trials_per_s_per_core", "physics_trials_per_s_wall",
                 "success_rate", "per_class_success.*", "cpu_s", "wall_s", "model_load_s",
                 "outcome_stability", "default_trials_per_s_per_core",
                 "outcomes_as_default", "default_outcome_stability")),
    "real_scans": Smoke(
        lambda get: [str(get("tmp_path"))],
        keys=("benchmark", "cores", "workers", "scans", "missing", "imported", "refused",
              "import_s", "reports"),
        numbers=("imported", "import_s", "reports.imported.wall_s", "reports.procedural.wall_s",
                 "reports.*.clouds", "reports.*.trials", "reports.*.kept_per_cloud")),
    "scene_segmentation": Smoke(
        lambda get: [get("scene_checkpoint"), get("clutter_run")["path"]],
        keys=("cores", "model", "checkpoint", "scenes", "point_accuracy",
              "object_point_accuracy", "table_vs_object", "target_recall", "target_precision",
              "likeliest_32_precision", "target_share", "scenes_with_no_target_point_called"),
        numbers=("scenes", "point_accuracy", "object_point_accuracy", "table_vs_object",
                 "target_recall", "target_precision", "likeliest_32_precision",
                 "target_share")),
    "scene_trial_agreement": Smoke(
        lambda get: [get("clutter_run")["path"]],
        keys=("cores", "dataset", "grasps", "agreement", "confusion_scene_by_independent",
              "kept_sampled", "kept_held_in_scene", "agreement_by_kind", "wall_s"),
        numbers=("grasps", "agreement", "confusion_scene_by_independent.*.*",
                 "agreement_by_kind.*", "wall_s")),
    "score_speed": Smoke(
        lambda get: [_tiny(get), "oracle", "test"],
        keys=("benchmark", "cores", "split", "model", "clouds", "score_s_no_physics",
              "score_s_physics", "physics_trials", "infeasible_top_grasps",
              "physics_trials_per_s_per_core"),
        numbers=("clouds", "score_s_no_physics", "score_s_physics", "physics_trials",
                 "physics_trials_per_s_per_core")),
    "selection_drop": Smoke(
        lambda get: [get("baseline_run")["checkpoint"], "tiny", _tiny(get),
                     get("baseline_run")["score"]],
        keys=("benchmark", "cores", "workers", "model", "dataset", "split", "drop_mm",
              "clouds", "moved", "moved_per_class", "physics_before", "physics_after",
              "robust_before", "robust_after", "physics_difference", "robust_difference",
              "mcnemar", "score_selection", "rescored_mismatch", "predict_s", "trials_s"),
        numbers=("clouds", "moved", "physics_before", "physics_after", "robust_before",
                 "robust_after", "physics_difference.difference", "rescored_mismatch",
                 "predict_s", "trials_s")),
    "top_grasps": Smoke(
        lambda get: [_tiny(get), f"smoke={get('baseline_run')['predictions']}:"
                                 f"{get('baseline_run')['score']}"],
        keys=("cores", "per_class"),
        numbers=("per_class.smoke.*.clouds", "per_class.smoke.*.physics",
                 "per_class.smoke.*.off_centre_mm", "per_class.smoke.*.opening_mm",
                 "per_class.smoke.*.centre_height_mm")),
    "track_drops": Smoke(
        lambda get: [str(ROOT / "leaderboard" / "entries"),
                     str(get("tmp_path") / "track_drops.png")],
        keys=("figure", "drops", "cores"),
        numbers=("drops.*.*.thesis_test", "drops.*.*.track", "drops.*.*.change")),
    "trial_agreement": Smoke(
        lambda get: [_tiny(get)],
        keys=("cores", "agreement", "n", "both", "only_project", "only_independent", "neither",
              "trial", "settings", "refused", "n_simulated_both", "agreement_simulated_both",
              "causes", "seconds", "per_class"),
        numbers=("agreement", "n", "both", "neither", "agreement_simulated_both", "seconds",
                 "per_class.*")),
    "trial_pictures": Smoke(
        lambda get: [str(get("tmp_path"))],
        keys=("benchmark", "cores", "held", "dropped"),
        numbers=("held.lift", "dropped.lift", "held.x_axis_z", "dropped.x_axis_z")),
    "trial_stability": Smoke(
        lambda get: [_tiny(get)],
        keys=("benchmark", "cores", "dataset", "config", "grasps", "trials", "stable",
              "changed", "success_rate", "per_class_stable", "position_step_m",
              "rotation_step_deg", "wall_s", "cpu_s"),
        numbers=("grasps", "trials", "stable", "success_rate", "per_class_stable.*", "wall_s",
                 "cpu_s")),
}


def run_in_process(script: Path, args: list[str]) -> str:
    """Run ``script`` as ``__main__`` with ``args`` from the repository root, in this process
    (its imports are already paid for); returns what it printed."""
    saved = sys.argv[:], sys.path[:], Path.cwd()
    out = io.StringIO()
    try:
        sys.argv = [str(script), *args]
        os.chdir(ROOT)
        with contextlib.redirect_stdout(out):
            runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv[:], sys.path[:] = saved[0], saved[1]
        os.chdir(saved[2])
    return out.getvalue()


def run_child(script: Path, args: list[str]) -> str:
    r = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"{script.name} {' '.join(args)} failed:\n{r.stderr[-3000:]}"
    return r.stdout


def last_json(stdout: str) -> dict[str, Any]:
    lines = stdout.strip().splitlines()
    assert lines, "no output"
    try:
        obj = json.loads(lines[-1])
    except json.JSONDecodeError as exc:
        raise AssertionError(f"the last line is not JSON ({exc}): {lines[-1][:300]}") from None
    assert isinstance(obj, dict), f"the last line is not a JSON object: {lines[-1][:300]}"
    return obj


def values(obj: Any, path: str) -> list[tuple[str, Any]]:
    """The values at dotted ``path`` in ``obj``, ``*`` for every key or item of a level, each
    with its full path; a missing key fails."""
    found = [("", obj)]
    for part in path.split("."):
        step = []
        for where, v in found:
            if part == "*":
                assert isinstance(v, dict | list) and len(v), f"{where or '.'}: nothing under it"
                items = v.items() if isinstance(v, dict) else enumerate(v)
                step += [(f"{where}.{k}".lstrip("."), x) for k, x in items]
            else:
                assert isinstance(v, dict) and part in v, f"no {part!r} in {where or 'the JSON'}"
                step.append((f"{where}.{part}".lstrip("."), v[part]))
        found = step
    return found


def check(obj: dict[str, Any], smoke: Smoke) -> None:
    missing = [k for k in smoke.keys if k not in obj]
    assert not missing, f"keys missing from the JSON line: {missing}"
    assert obj["cores"] == os.cpu_count()
    for path in smoke.numbers:
        for where, v in values(obj, path):
            assert isinstance(v, int | float) and not isinstance(v, bool), \
                f"{where} = {v!r}: not a number"
            assert math.isfinite(v), f"{where} = {v!r}: not finite"


@pytest.fixture(scope="session")
def baseline_run(tiny_dataset, catalogue, tmp_path_factory):
    """baseline_train.py's smoke run on the tiny dataset (a checkpoint of one epoch a stage
    and its test predictions) and the score JSON of those predictions, as `grasp-bench score
    --top-k 1 --out` writes it: selection_drop.py and top_grasps.py take them as their
    inputs."""
    from grasp_bench.scoring.evaluate import Evaluator, ScoreConfig, score_json

    out = tmp_path_factory.mktemp("baseline-smoke")
    stdout = run_in_process(BENCHMARKS / "baseline_train.py",
                            ["graspcaps-pointwise", "tiny", str(tiny_dataset[0]), "--out-dir",
                             str(out), "--smoke"])
    predictions = out / "predictions-graspcaps-pointwise-test-seed0.h5"
    score = out / "score.json"
    score.write_text(score_json(Evaluator(tiny_dataset[0], "test").score(
        predictions, catalogue=catalogue, cfg=ScoreConfig(precision_k=1))))
    return {"stdout": stdout, "checkpoint": str(out / "graspcaps-pointwise-tiny-seed0.pt"),
            "predictions": str(predictions), "score": str(score)}


@pytest.fixture(scope="session")
def clutter_run(tmp_path_factory):
    """clutter_generate.py's smoke run (the clutter-tiny preset) and the file it wrote: the
    clutter dataset of the scene benchmarks' smoke runs."""
    out = tmp_path_factory.mktemp("clutter-smoke")
    stdout = run_in_process(BENCHMARKS / "clutter_generate.py",
                            ["clutter-tiny", str(out), "1", "--smoke"])
    path, = out.glob("*.h5")
    return {"stdout": stdout, "path": str(path)}


@pytest.fixture(scope="session")
def scene_checkpoint(clutter_run, tmp_path_factory):
    """A checkpoint of the per-point scene network of the clutter-tiny preset, untrained (no
    epoch: scene_segmentation.py measures what a network tells, whatever it learnt)."""
    import dataclasses

    from baselines.graspcaps.scenes import save_scene_checkpoint, train_scenes
    from baselines.graspcaps.train import load_preset

    cfg = dataclasses.replace(load_preset("clutter-tiny"), stage1_epochs=0)
    net, record = train_scenes(clutter_run["path"], cfg, "graspcaps-pointwise")
    path = tmp_path_factory.mktemp("scene-smoke") / "graspcaps-pointwise-untrained.pt"
    return str(save_scene_checkpoint(path, net, cfg, clutter_run["path"], record))


def test_every_benchmark_has_a_smoke_test():
    names = {p.stem for p in SCRIPTS}
    assert names, "no benchmark found"
    assert not names - set(SMOKE), f"benchmarks without a smoke test here: {names - set(SMOKE)}"
    assert not set(SMOKE) - names, f"smoke tests of no benchmark: {set(SMOKE) - names}"


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_smoke(script, request):
    assert script.stem in SMOKE, (f"benchmarks/{script.name} has no smoke test: give it a "
                                  "--smoke mode and an entry in SMOKE")
    assert "--smoke" in script.read_text(), f"benchmarks/{script.name} reads no --smoke flag"
    smoke = SMOKE[script.stem]
    if smoke.shared:
        stdout = request.getfixturevalue(smoke.shared)["stdout"]
    else:
        args = [*smoke.args(request.getfixturevalue), "--smoke"]
        stdout = (run_child if smoke.child else run_in_process)(script, args)
    check(last_json(stdout), smoke)


def test_the_checks_can_fail():
    smoke = SMOKE["cli_help"]
    good = {"benchmark": "cli_help", "cores": os.cpu_count(), "repeats": 2, "median_s": 0.1,
            "max_s": 0.2, "target_s": 1.0}
    check(good, smoke)
    for bad in ({k: v for k, v in good.items() if k != "max_s"}, {**good, "median_s": None},
                {**good, "median_s": float("nan")}, {**good, "cores": 0}):
        with pytest.raises(AssertionError):
            check(bad, smoke)
    with pytest.raises(AssertionError):
        values({"a": {}}, "a.*")
    with pytest.raises(AssertionError):
        last_json("figures\nnot json\n")
