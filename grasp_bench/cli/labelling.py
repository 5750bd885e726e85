"""Commands of the labelling stage: ``labels show`` (anneal and draw one capture's grasps) and
``labels report`` (check a sample of labels in physics)."""

from __future__ import annotations

from pathlib import Path

import click

from grasp_bench.cli.base import Group, main
from grasp_bench.cli.options import (
    catalogue_option,
    out_dir,
    out_file,
    preset_option,
    seed_option,
    set_option,
    workers_option,
)
from grasp_bench.errors import GraspBenchError


@main.group(cls=Group)
def labels() -> None:
    """Grasp labels: anneal grasps on a capture, picture them, check them in physics."""


label_preset_option = preset_option(
    "Labeller preset name or TOML file (annealing, fitness and gripper settings).",
    default="default")


@labels.command("show")
@click.argument("name")
@catalogue_option
@seed_option("Seed of the capture and of the annealing.")
@out_file("PNG of the best grasps over the cloud.", required=True)
@click.option("--top", type=click.IntRange(1, 64), default=8, show_default=True,
              help="Draw this many of the best kept grasps.")
@label_preset_option
def labels_show(name: str, catalogue_dir: Path | None, seed: int, out: Path, top: int,
                preset: str) -> None:
    """Label one capture of catalogue object NAME and draw its best grasps."""
    import numpy as np

    from grasp_bench.labelling.annealing import label_cloud, load_label_config
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.pictures.sheets import grasp_sheet
    from grasp_bench.seeds import seed_for
    from grasp_bench.sensing.capture import capture, load_capture_config
    from grasp_bench.sensing.scene import posed_mesh

    cfg = load_label_config(preset)
    cat = Catalogue.load(catalogue_dir)
    entry = cat.entry(name)
    cap = capture(cat, entry.name, load_capture_config(), seed)
    p = cap.processed
    if p.points is None or p.normals is None:
        raise GraspBenchError(f"capture of {entry.name} with seed {seed} was discarded "
                              f"({p.discarded}); try another --seed")
    lab = label_cloud(p.points, p.normals, cfg,
                      np.random.default_rng(seed_for(seed, entry.name, "label")),
                      true_mesh=posed_mesh(cat, entry.name, cap.placement.pose),
                      camera_position=cap.camera_pose[:3, 3])
    best = [int(i) for i in np.argsort(-lab.fitness, kind="stable")[:top] if lab.kept[i]]
    grasp_sheet(p.points, [(lab.position[i], lab.quaternion[i], float(lab.width[i]),
                            float(lab.fitness[i])) for i in best], out,
                gripper=cfg.gripper, title=f"{entry.name}: best grasps of {len(lab.fitness)}")
    click.echo(f"{entry.name}: {len(lab.fitness)} grasps annealed, {int(lab.colliding.sum())} "
               f"colliding, {int(lab.kept.sum())} at fitness >= {cfg.threshold}; wrote {out}"
               + (f" ({lab.reason})" if lab.reason else ""))


@labels.command("report")
@catalogue_option
@out_dir("Folder for report.json, trials.json, clouds.json and calibration.png.",
         required=True)
@set_option("Which objects to label.", default="catalogue")
@click.option("--per-class", type=click.IntRange(min=1), default=None,
              help="At most this many objects of each class (default: all).")
@click.option("--top", type=click.IntRange(min=0), default=8, show_default=True,
              help="Trials of each cloud's best grasps ...")
@click.option("--spread", type=click.IntRange(min=0), default=8, show_default=True,
              help="... and of this many more drawn at random from the rest.")
@click.option("--mode", type=click.Choice(["true", "cloud"]), default=None,
              help="Collision mesh for the labeller (default: the preset's).")
@seed_option("Master seed of the captures, the annealing and the random sample of grasps.")
@workers_option("Local processes for the labelling and the physics trials.")
@label_preset_option
def labels_report(catalogue_dir: Path | None, out_dir: Path, sets: str, per_class: int | None,
                  top: int, spread: int, mode: str | None, seed: int, workers: int,
                  preset: str) -> None:
    """Label one capture of each object, execute a sample of the grasps in physics, and report
    success per fitness bin and class, ROC AUC and a calibration plot."""
    import dataclasses

    from grasp_bench.labelling.annealing import load_label_config
    from grasp_bench.labelling.labels import run_trials, write_report
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.sensing.capture import load_capture_config

    cfg = load_label_config(preset)
    if mode is not None:
        cfg = dataclasses.replace(cfg, collision_mesh=mode)
    cat = Catalogue.load(catalogue_dir)
    names: list[str] = []
    counts: dict[str, int] = {}
    chosen = ["catalogue", "novel", "imported"] if sets == "all" else [sets]
    for e in cat.select(chosen):
        counts[e.class_name] = counts.get(e.class_name, 0) + 1
        if per_class is None or counts[e.class_name] <= per_class:
            names.append(e.name)
    if not names:
        held = sorted({e.set for e in cat.select(["catalogue", "novel", "imported"])})
        raise GraspBenchError(f"no objects of set {sets!r} in {cat.root} (it holds "
                              f"{', '.join(held) or 'none'}); choose --set accordingly")
    if top + spread == 0:
        raise GraspBenchError("--top 0 and --spread 0 try no grasps; give either more than 0")
    trials, infos = run_trials(cat, names, load_capture_config(), cfg, master_seed=seed,
                               top=top, spread=spread, workers=workers)
    s = write_report(trials, infos, out_dir, cfg)
    click.echo(f"{s['clouds']} clouds, {s['grasps_per_cloud']} grasps and {s['kept_per_cloud']} "
               f"kept per cloud; {s['trials']} physics trials; above the threshold "
               f"{s['threshold']}: {s['above_threshold']} trials, success {s['success_above']}; "
               f"ROC AUC {s['roc_auc']}; kept grasps colliding on re-check: "
               f"{s['kept_colliding_recheck']}; wrote {out_dir}")
