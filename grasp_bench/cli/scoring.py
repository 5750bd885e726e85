"""Commands that make and score predictions: ``baseline``, ``score``, ``leaderboard``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from grasp_bench.cli.base import Group, echo_json, main
from grasp_bench.cli.options import (
    FiniteRange,
    catalogue_option,
    dataset_option,
    device_type,
    json_option,
    out_dir,
    out_file,
    preset_option,
    seed_option,
    split_option,
    workers_option,
)
from grasp_bench.errors import GraspBenchError
from grasp_bench.files import read_bytes_capped

physics_workers_option = workers_option("Local processes for the physics trials.")


@main.command("score")
@click.argument("predictions", type=click.Path(dir_okay=False, path_type=Path))
@dataset_option("The dataset file the predictions answer.")
@split_option("The dataset split the predictions answer.")
@click.option("--physics/--no-physics", default=True, show_default=True,
              help="Execute each cloud's ranked grasps in pybullet.")
@click.option("--robust-k", type=click.IntRange(1, 100), default=5, show_default=True,
              help="Executions of each top grasp for its robust success.")
@click.option("--position-error", type=FiniteRange(0, 0.05), default=0.002,
              show_default=True, help="Execution error in position (m).")
@click.option("--rotation-error", type=FiniteRange(0, 30), default=2.0,
              show_default=True, help="Execution error in rotation (degrees).")
@click.option("--top-k", "precision_k", type=click.IntRange(1, 20), default=5,
              show_default=True, help="Ranked grasps executed for the precision of the top k.")
@physics_workers_option
@catalogue_option
@out_file("Also write every metric (per-cloud rows included) to this JSON file.")
@json_option
@click.option("--png", "png_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Also draw confusion.png and per_class.png in this folder.")
def score_cmd(predictions: Path, dataset: Path, split: str, physics: bool, robust_k: int,
              position_error: float, rotation_error: float, precision_k: int, workers: int,
              catalogue_dir: Path | None, out: Path | None, as_json: bool,
              png_dir: Path | None) -> None:
    """Validate predictions.h5 against the dataset split and score it."""
    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.runner import Runner
    from grasp_bench.files import write_atomic
    from grasp_bench.scoring.evaluate import Evaluator, ScoreConfig, score_json, score_table
    from grasp_bench.scoring.plots import score_plots

    if _is_scene_predictions(predictions):
        cfg = ScoreConfig(physics=True, robust_k=robust_k, position_error=position_error,
                          rotation_error_deg=rotation_error)
        r = _score_scenes(dataset, predictions, catalogue_dir, cfg, workers)
        click.echo(score_json(r) if as_json else _scene_table(r))
        if out is not None:
            write_atomic(out, score_json(r))
        return
    ev = Evaluator(dataset, split)
    cat = catalogue_of(ev.attrs, catalogue_dir, dataset) if physics else None
    cfg = ScoreConfig(physics=physics, robust_k=robust_k, position_error=position_error,
                      rotation_error_deg=rotation_error, precision_k=precision_k)
    runner = Runner(workers)
    try:
        r = ev.score(predictions, catalogue=cat, cfg=cfg, runner=runner)
    finally:
        runner.close()
    click.echo(score_json(r) if as_json else score_table(r))
    if out is not None:
        write_atomic(out, score_json(r))
    if png_dir is not None:
        for path in score_plots(r, png_dir):
            click.echo(f"wrote {path}", err=as_json)


@main.command("reference")
@click.argument("name", type=click.Choice(["oracle", "heuristic", "random", "constant"]))
@dataset_option("The dataset file to answer.")
@split_option("The dataset split to answer.")
@out_file("The predictions file to write.", required=True)
@seed_option("Seed of the random reference.")
@click.option("--task", type=click.Choice(["any", "target"]), default="any",
              show_default=True, help="Clutter files only: lift any object, or one of the "
                                      "scene's target class.")
def reference_cmd(name: str, dataset: Path, split: str, out: Path, seed: int,
                  task: str) -> None:
    """Write a reference's predictions (oracle: the labels; heuristic: a top-down rule;
    random; constant), to be scored and entered like any model's."""
    from grasp_bench.data.h5io import file_format
    from grasp_bench.data.schema import SCENES_FORMAT
    from grasp_bench.scoring.references import reference_predictions

    if file_format(dataset) == SCENES_FORMAT:
        from grasp_bench.scoring.scene_references import scene_reference_predictions

        path = scene_reference_predictions(name, dataset, split, out, task=task, seed=seed)
    else:
        path = reference_predictions(name, dataset, split, out, seed=seed)
    click.echo(f"wrote {path}")


def _is_scene_predictions(path: Path) -> bool:
    from grasp_bench.data.h5io import file_format
    from grasp_bench.data.schema import SCENE_PREDICTIONS_FORMAT

    return file_format(path) == SCENE_PREDICTIONS_FORMAT


def _score_scenes(dataset: Path, predictions: Path, catalogue_dir: Path | None, cfg: Any,
                  workers: int) -> dict[str, Any]:
    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.h5io import read_attrs
    from grasp_bench.data.runner import Runner
    from grasp_bench.scoring.scene_scoring import score_scenes

    cat = catalogue_of(read_attrs(dataset), catalogue_dir, dataset)
    runner = Runner(workers)
    try:
        return score_scenes(dataset, predictions, cat, cfg, runner)
    finally:
        runner.close()


def _scene_table(r: dict[str, Any]) -> str:
    from grasp_bench.scoring.scene_scoring import scene_score_table

    return scene_score_table(r)


@main.command("compare")
@click.argument("a", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("b", type=click.Path(dir_okay=False, path_type=Path))
@dataset_option("The dataset file (needed when A or B is a predictions file).",
                required=False)
@split_option("The dataset split A and B answer.")
@physics_workers_option
@catalogue_option
@out_file("Also write the comparison to this JSON file.")
@json_option
def compare_cmd(a: Path, b: Path, dataset: Path | None, split: str, workers: int,
                catalogue_dir: Path | None, out: Path | None, as_json: bool) -> None:
    """Compare two models on the same clouds, paired: A and B are predictions files (scored
    here), score JSON files (`score --out FILE`) or loop results (`declutter`, the same
    rounds)."""
    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.h5io import read_attrs
    from grasp_bench.data.runner import Runner
    from grasp_bench.files import regular_file
    from grasp_bench.scoring.compare import compare, compare_table
    from grasp_bench.scoring.evaluate import Evaluator

    for path in (a, b):
        regular_file(path, "predictions file, score JSON or loop result")
    if _loop_results(a, b, out, as_json):
        return
    scores = []
    runner = Runner(workers)
    try:
        for path in (a, b):
            if path.suffix == ".json":
                try:
                    scores.append(json.loads(read_bytes_capped(path, "score JSON")))
                except (OSError, ValueError) as exc:
                    raise GraspBenchError(f"{path}: not a score JSON ({exc})") from None
                continue
            if dataset is None:
                raise GraspBenchError(f"{path} is a predictions file: pass --dataset to score "
                                      "it (or give its score JSON)")
            if _is_scene_predictions(path):
                from grasp_bench.scoring.scene_scoring import score_scenes
                from grasp_bench.scoring.trials import ScoreConfig

                cat = catalogue_of(read_attrs(dataset), catalogue_dir, dataset)
                scores.append(score_scenes(dataset, path, cat, ScoreConfig(), runner))
                continue
            ev = Evaluator(dataset, split)
            scores.append(ev.score(path, catalogue=catalogue_of(ev.attrs, catalogue_dir, dataset),
                                   runner=runner))
    finally:
        runner.close()
    result = compare(scores[0], scores[1])
    _emit(result, compare_table, out, as_json)


def _emit(result: dict[str, Any], table: Any, out: Path | None, as_json: bool) -> None:
    """A comparison printed (JSON or ``table``'s text) and written to ``out`` when given."""
    from grasp_bench.files import json_text, write_atomic

    if as_json:
        echo_json(result)
    else:
        click.echo(table(result))
    if out is not None:
        write_atomic(out, json_text(result))


def _loop_results(a: Path, b: Path, out: Path | None, as_json: bool) -> bool:
    """Compare two loop results (`declutter --out FILE`) round by round, when A and B are;
    False when neither is."""
    from grasp_bench.loop.runner import FORMAT, read_result
    from grasp_bench.scoring.loop_scoring import compare_loops, compare_loops_table

    def is_loop(path: Path) -> bool:
        try:
            with open(path, "rb") as f:
                return FORMAT.encode() in f.read(256)
        except OSError:
            return False

    loops = [is_loop(p) for p in (a, b)]
    if not any(loops):
        return False
    if not all(loops):
        raise GraspBenchError("one of A and B is a loop result and the other is not; compare "
                              "two `grasp-bench declutter` results")
    _emit(compare_loops(read_result(a), read_result(b)), compare_loops_table, out, as_json)
    return True


@main.group("leaderboard", cls=Group, invoke_without_command=True)
@click.option("--entries", "entries_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Entries folder (default: leaderboard/entries in the current "
                                 "folder, as in a checkout of the repository).")
@click.option("--screenshot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write a PNG of the page as headless Chromium shows it.")
@click.option("--readme", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="Also refresh the results table between the <!-- headline:start "
                                 "--> and <!-- headline:end --> lines of this Markdown file "
                                 "(e.g. README.md).")
@click.pass_context
def leaderboard_cmd(ctx: click.Context, entries_dir: Path | None,
                    screenshot: Path | None, readme: Path | None) -> None:
    """Regenerate LEADERBOARD.md and index.html beside the entries folder from its entries
    (`leaderboard add` makes an entry from score JSON files)."""
    from grasp_bench.scoring.leaderboard import render

    here = Path("leaderboard") / "entries"
    if entries_dir is None and not here.is_dir():
        raise GraspBenchError("no leaderboard/entries in this folder; pass --entries DIR "
                              "(a checkout's leaderboard/entries, or a folder of your own "
                              "for 'grasp-bench leaderboard --entries DIR add')")
    ctx.obj = entries_dir or here
    if ctx.invoked_subcommand is None:
        for path in render(ctx.obj, Path(ctx.obj).parent):
            click.echo(f"wrote {path}")
        if screenshot is not None:
            from grasp_bench.scoring.browser import screenshot as shoot

            click.echo(f"wrote {shoot(Path(ctx.obj).parent / 'index.html', screenshot)}")
        if readme is not None:
            from grasp_bench.scoring.headline import write_headline

            changed = write_headline(readme, ctx.obj)
            click.echo(f"{'wrote' if changed else 'unchanged:'} {readme}")


@leaderboard_cmd.command("add")
@click.argument("scores", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--seeds", required=True,
              help="The training seed of each score file, comma-separated (e.g. 0,1,2).")
@click.option("--parameters", type=click.IntRange(min=0), default=0, show_default=True,
              help="The model's number of trainable parameters (0 for a reference row).")
@click.option("--command", "command", required=True,
              help="The exact command that made the predictions (with {seed} for the seed).")
@preset_option("The model's preset, shown beside its name.", default="", metavar="NAME")
@click.option("--notes", default="", help="A line on anything a reader should know.")
@click.option("--plot", "plots", multiple=True,
              help="A committed plot to link from the page (a path from the page's folder, "
                   "e.g. ../docs/curves.png); repeat for several.")
@click.option("--checkpoint", "checkpoints", multiple=True,
              type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="The checkpoint each seed was predicted from, once per seed in the scores' "
                   "order (only where the predictions file does not record it); the entry "
                   "keeps its sha256.")
@click.pass_obj
def leaderboard_add(entries_dir: Path, scores: tuple[Path, ...], seeds: str, parameters: int,
                    command: str, preset: str, notes: str, plots: tuple[str, ...],
                    checkpoints: tuple[Path, ...]) -> None:
    """Average score JSON files (one per seed, from `grasp-bench score --out FILE`) into one
    entry naming each seed's checkpoint (its sha256), then regenerate the pages."""
    from grasp_bench.files import file_sha256
    from grasp_bench.scoring.leaderboard import make_entry, render, write_entry

    try:
        seed_list = [int(s) for s in seeds.split(",")]
        results = [json.loads(read_bytes_capped(p, "score JSON")) for p in scores]
    except ValueError as exc:
        raise GraspBenchError(f"--seeds must be integers and the scores JSON ({exc})") from None
    entry = make_entry(results, seeds=seed_list, parameters=parameters, command=command,
                       preset=preset, notes=notes,
                       checkpoints=[file_sha256(c) for c in checkpoints])
    if plots:
        entry["plots"] = list(plots)
    click.echo(f"wrote {write_entry(entry, entries_dir)}")
    for path in render(entries_dir, Path(entries_dir).parent):
        click.echo(f"wrote {path}")


def _baselines() -> dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group="grasp_bench.baselines")}


@main.command("baseline")
@click.argument("name")
@preset_option("The baseline's preset (tiny, cpu-small, cpu, thesis for the reference ones).",
               default="tiny", metavar="NAME")
@dataset_option("The dataset file to train on and predict.")
@out_dir("Folder for the checkpoint and predictions.h5.", default=Path("runs"))
@click.option("--device", default="cpu", show_default=True, type=device_type,
              help="cpu, cuda or cuda:N.")
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Load this checkpoint instead of training.")
@click.option("--force", is_flag=True, help="Use a checkpoint trained on another dataset.")
@split_option("The dataset split to predict.")
@seed_option("Training seed (default: the preset's); names the output files.", default=None)
@click.option("--select", "select", multiple=True, metavar="KEY=VALUE",
              help="Replace a grasp selection setting of the preset for the prediction "
                   "(candidates, top_k, tip_drop, centre_weight, predicted_width, "
                   "target_points; repeatable), e.g. "
                   "--select tip_drop=0 --select centre_weight=1.")
@click.option("--threads", type=click.IntRange(min=1), default=None, metavar="N",
              help="torch's thread count for training and prediction (default: the preset's, "
                   "else torch's); recorded in the output, as it changes a checkpoint's bytes.")
def baseline_cmd(name: str, preset: str, dataset: Path, out_dir: Path, device: str,
                 checkpoint: Path | None, force: bool, split: str, seed: int | None,
                 select: tuple[str, ...], threads: int | None) -> None:
    """Train (or load) baseline NAME, predict a split, and report its accuracies. Baselines
    are found through the entry-point group grasp_bench.baselines."""
    found = _baselines()
    if name not in found:
        raise GraspBenchError(f"unknown baseline {name!r}; installed: "
                              f"{', '.join(sorted(found)) or '(none)'}")
    pairs = [item.partition("=") for item in select]
    bad = [item for item, (k, eq, v) in zip(select, pairs, strict=True) if not (k and eq and v)]
    if bad:
        raise GraspBenchError(f"--select {bad[0]!r}: expected KEY=VALUE, e.g. centre_weight=1")
    extra: dict[str, Any] = {"selection": {k: v for k, _, v in pairs}} if select else {}
    if threads is not None:  # only when asked: an entry point of another project may not take it
        extra["threads"] = threads
    result = found[name].load()(preset=preset, dataset=dataset, out=out_dir, device=device,
                                checkpoint=checkpoint, force=force, split=split, seed=seed,
                                **extra)
    echo_json(result)
