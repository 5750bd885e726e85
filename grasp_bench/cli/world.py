"""Commands of the world, sensing and labelling stages: ``objects``, ``capture``,
``labels``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from grasp_bench.cli.base import (
    EXIT_USER_ERROR,
    _emit_json,
    _Group,
    catalogue_option,
    main,
)
from grasp_bench.errors import GraspBenchError


@main.group(cls=_Group)
def objects() -> None:
    """The object catalogue: list, picture, build from the recipe, import your own meshes."""


@objects.command("list")
@catalogue_option
@click.option("--set", "sets", type=click.Choice(["catalogue", "novel", "imported", "all"]),
              default="all", show_default=True, help="Which objects to list.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def objects_list(catalogue_dir: Path | None, sets: str, as_json: bool) -> None:
    """List the objects: name, class, set, extents and mass."""
    from grasp_bench.objects.catalogue import SETS, Catalogue

    cat = Catalogue.load(catalogue_dir)
    rows = cat.select(SETS if sets == "all" else (sets,))
    if as_json:
        _emit_json([
            {"name": e.name, "class": e.class_name, "class_id": e.class_id, "set": e.set,
             "template": e.template, "extents": list(e.extents), "mass": e.mass,
             "volume": e.volume, "sha256": e.sha256}
            for e in rows
        ])
        return
    click.echo(f"{'name':<22} {'class':<20} {'set':<10} {'extents (mm)':<20} {'mass (kg)':>9}")
    for e in rows:
        ext = "×".join(f"{1000 * x:.0f}" for x in e.extents)
        click.echo(f"{e.name:<22} {e.class_name:<20} {e.set:<10} {ext:<20} {e.mass:>9.3f}")
    click.echo(f"{len(rows)} objects")


@objects.command("show")
@click.argument("name")
@catalogue_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="PNG file to write.")
@click.option("--size", type=click.IntRange(32, 4096), default=512, show_default=True)
def objects_show(name: str, catalogue_dir: Path | None, out: Path, size: int) -> None:
    """Render one object to a PNG."""
    from grasp_bench.images import save_png
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.pictures.render import render_mesh

    cat = Catalogue.load(catalogue_dir)
    mesh = cat.mesh(cat.entry(name).name)
    save_png(render_mesh(mesh.vertices, mesh.faces, size=(size, size)), out)
    click.echo(f"wrote {out}")


@objects.command("sheet")
@catalogue_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="PNG file to write.")
@click.option("--set", "sets", type=click.Choice(["catalogue", "novel", "imported", "all"]),
              default="all", show_default=True)
@click.option("--columns", type=click.IntRange(1, 64), default=12, show_default=True)
def objects_sheet(catalogue_dir: Path | None, out: Path, sets: str, columns: int) -> None:
    """Draw a contact sheet of the catalogue, grouped by class (novel objects last)."""
    from grasp_bench.classes import CLASSES
    from grasp_bench.objects.catalogue import SETS, Catalogue
    from grasp_bench.pictures.sheets import SheetItem, contact_sheet

    cat = Catalogue.load(catalogue_dir)
    rows = cat.select(SETS if sets == "all" else (sets,))

    def group(e: Any) -> str:
        return e.class_name if e.set == "catalogue" else e.set

    order = {c: i for i, c in enumerate(CLASSES)}
    rows = sorted(rows, key=lambda e: (e.set != "catalogue", order.get(group(e), 99), e.name))
    items = []
    for e in rows:
        mesh = cat.mesh(e.name)
        caption = "×".join(f"{1000 * x:.0f}" for x in e.extents) + " mm"
        items.append(SheetItem(e.name, group(e), mesh.vertices, mesh.faces, caption))
    contact_sheet(items, out, title=f"{cat.meta.get('name', 'catalogue')}: {len(items)} objects",
                  columns=columns)
    click.echo(f"wrote {out} ({len(items)} objects)")


@objects.command("build")
@click.option("--recipe", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Recipe TOML (default: object_meshes/recipe.toml).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@click.option("--check", "check_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Compare every sha256 with this catalogue's manifest.")
def objects_build(recipe: Path | None, out: Path, workers: int, check_dir: Path | None) -> None:
    """Build the catalogue from its recipe (the same bytes on every run and worker count)."""
    import time

    from grasp_bench.objects.catalogue import (
        Catalogue,
        build_catalogue,
        compare_manifests,
        default_catalogue_dir,
        load_recipe,
    )

    recipe = recipe or default_catalogue_dir() / "recipe.toml"
    cfg = load_recipe(recipe)
    t0 = time.perf_counter()
    cat = build_catalogue(cfg, out, workers=workers, recipe_text=recipe.read_text())
    dt = time.perf_counter() - t0
    click.echo(f"built {len(cat)} objects into {out} in {dt:.1f} s")
    if check_dir is not None:
        problems = compare_manifests(cat, Catalogue.load(check_dir))
        if problems:
            for line in problems:
                click.echo(f"mismatch: {line}", err=True)
            raise GraspBenchError(
                f"{len(problems)} object(s) differ from {check_dir}; the recipe or a geometry "
                "library version changed (see constraints.txt)"
            )
        click.echo(f"all {len(cat)} sha256 values match {check_dir}")


@objects.command("import")
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="A new catalogue folder for the imported objects ...")
@click.option("--into", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="... or an existing catalogue to add them to (e.g. a copy of "
                   "object_meshes/), so that a dataset mixes both.")
@click.option("--manifest", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Import manifest TOML (default: FOLDER/manifest.toml).")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Multiply every mesh's coordinates (e.g. 0.001 for millimetres).")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True,
              help="Meshes repaired and decomposed in parallel.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def objects_import(folder: Path, out: Path | None, into: Path | None, manifest: Path | None,
                   scale: float, workers: int, as_json: bool) -> None:
    """Import a folder of OBJ/STL/PLY/GLB meshes mapped to classes by a small manifest."""
    from grasp_bench.objects.catalogue import default_catalogue_dir
    from grasp_bench.objects.importing import import_meshes

    if (out is None) == (into is None):
        raise GraspBenchError("give either --out NEW_FOLDER or --into EXISTING_CATALOGUE")
    if into is not None and into.resolve() == default_catalogue_dir().resolve():
        raise GraspBenchError(f"{into} is the committed catalogue; copy it first (cp -r "
                              f"{into} my_catalogue) and import --into the copy")
    target = out if out is not None else into
    assert target is not None
    report = import_meshes(folder, target, manifest=manifest, scale=scale,
                           into=into is not None, workers=workers)
    if as_json:
        _emit_json({"imported": list(report.imported),
                    "failed": [{"file": f, "reason": r} for f, r in report.failures],
                    "repaired": [{"file": f, "steps": list(steps),
                                  "moved_mm": round(1000 * moved, 3)}
                                 for f, steps, moved in report.repairs],
                    "up_axis_turned": [{"file": f, "degrees": d} for f, d in report.turned]})
    else:
        _import_table(report)
        for file, reason in report.failures:
            click.echo(f"refused {file}: {reason}", err=True)
        click.echo(f"imported {len(report.imported)} mesh(es) into {target}, "
                   f"{len(report.failures)} refused")
    if not report.imported:
        sys.exit(EXIT_USER_ERROR)


def _import_table(report: Any) -> None:
    """One row per imported object: where from, what it became, what the import did."""
    if not report.imported:
        return
    repairs = {f: (steps, moved) for f, steps, moved in report.repairs}
    turned = dict(report.turned)
    rows = [("file", "object", "class", "mass kg", "size cm", "pieces", "up turned",
             "repairs (surface moved)")]
    for name, file in zip(report.imported, report.files, strict=True):
        e = report.catalogue.entry(name)
        steps, moved = repairs.get(file, ((), 0.0))
        rows.append((file, name, e.class_name, f"{e.mass:.3g}" + (" (hollow)" if e.shell
                                                                  else ""),
                     " x ".join(f"{100 * x:.1f}" for x in e.extents), str(e.n_collision_pieces),
                     f"{turned[file]:g} deg" if file in turned else "-",
                     f"{'; '.join(steps)} ({1000 * moved:.2f} mm)" if steps else "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1])


@main.command("capture")
@click.argument("name", required=False)
@catalogue_option
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the capture.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for cloud.ply, depth.png, view.png and capture.json.")
@click.option("--config", "config", default=None,
              help="Capture preset name (default: the thesis' ideal Gazebo sensor; kinect: a "
                   "real Kinect's noise, the default with --real) or a TOML file.")
@click.option("--real", "real", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Run a real capture (PLY/PCD cloud or 16-bit depth PNG) through the chain.")
@click.option("--intrinsics", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="JSON intrinsics for a depth PNG (fx, fy, cx, cy, width, height, "
                   "depth_scale).")
@click.option("--camera-pose", "camera_pose_file", type=click.Path(dir_okay=False,
              path_type=Path), default=None,
              help="JSON world-from-camera pose {\"matrix\": 4x4}, for clouds in the camera "
                   "frame and depth images (default: the rig's Kinect).")
def capture_cmd(name: str | None, catalogue_dir: Path | None, seed: int, out: Path,
                config: str | None, real: Path | None, intrinsics: Path | None,
                camera_pose_file: Path | None) -> None:
    """Capture catalogue object NAME with the simulated Kinect, or a real file with --real."""
    from grasp_bench.sensing import capture as cap

    # Real depth is noisy: its default preprocessing is the Kinect preset's (4 mm table cut).
    cfg = cap.load_capture_config(config or ("kinect" if real is not None else "default"))
    if real is not None:
        if name is not None:
            raise GraspBenchError("give either an object NAME or --real FILE, not both")
        pose = cap.read_pose(camera_pose_file) if camera_pose_file else None
        if real.suffix.lower() == ".png":
            if intrinsics is None:
                raise GraspBenchError(f"{real}: a depth PNG needs --intrinsics FILE.json")
            raw, _ = cap.read_depth_png(real, intrinsics, cfg.camera, pose)
            pose_used = pose
        else:
            raw = cap.read_cloud_file(real, pose)
            pose_used = pose
        processed = cap.process_real(raw, cfg, seed, pose_used)
        meta = cap.capture_meta(None, processed, cfg, {"source": str(real), "seed": seed})
        cap.write_outputs(out, processed, meta)
    else:
        if name is None:
            raise GraspBenchError("name an object to capture (see 'grasp-bench objects list') "
                                  "or give --real FILE")
        from grasp_bench.objects.catalogue import Catalogue
        from grasp_bench.pictures.sheets import cloud_overlay
        from grasp_bench.sensing.camera import project

        catalogue = Catalogue.load(catalogue_dir)
        entry = catalogue.entry(name)
        result = cap.capture(catalogue, entry.name, cfg, seed)
        processed = result.processed
        pts = processed.points if processed.points is not None else result.raw[:0]
        picture = cloud_overlay(result.cos_incidence, result.mesh_id, project(pts, cfg.camera))
        meta = cap.capture_meta(result, processed, cfg, {"seed": seed})
        cap.write_outputs(out, processed, meta, depth=result.depth, picture=picture)
    counts = ", ".join(f"{k} {v}" for k, v in processed.counts.items())
    if meta.get("settled") is False:
        click.echo(f"warning: {name} had not settled when its drop test's time ran out "
                   "(settled: false in capture.json): the cloud shows it where it was; give "
                   "the scene a longer settle_time or another --seed", err=True)
    if processed.discarded:
        click.echo(f"discarded: {processed.discarded} ({counts}); wrote {out}/capture.json")
        sys.exit(1)
    click.echo(f"wrote {out}: 1024 points{' (topped up)' if processed.filled else ''}; "
               f"{counts}")


@main.group(cls=_Group)
def labels() -> None:
    """Grasp labels: anneal grasps on a capture, picture them, check them in physics."""


label_config_option = click.option(
    "--config", "config", default="default", show_default=True,
    help="Labeller preset name or TOML file (annealing, fitness and gripper settings).")


@labels.command("show")
@click.argument("name")
@catalogue_option
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the capture and of the annealing.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="PNG of the best grasps over the cloud.")
@click.option("--top", type=click.IntRange(1, 64), default=8, show_default=True)
@label_config_option
def labels_show(name: str, catalogue_dir: Path | None, seed: int, out: Path, top: int,
                config: str) -> None:
    """Label one capture of catalogue object NAME and draw its best grasps."""
    import numpy as np

    from grasp_bench.labelling.annealing import label_cloud, load_label_config
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.pictures.sheets import grasp_sheet
    from grasp_bench.seeds import seed_for
    from grasp_bench.sensing.capture import capture, load_capture_config
    from grasp_bench.sensing.scene import posed_mesh

    cfg = load_label_config(config)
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
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for report.json, trials.json, clouds.json and calibration.png.")
@click.option("--objects", "which",
              type=click.Choice(["all", "catalogue", "novel", "imported"]),
              default="catalogue", show_default=True)
@click.option("--per-class", type=click.IntRange(min=1), default=None,
              help="At most this many objects of each class (default: all).")
@click.option("--top", type=click.IntRange(min=0), default=8, show_default=True,
              help="Trials of each cloud's best grasps ...")
@click.option("--spread", type=click.IntRange(min=0), default=8, show_default=True,
              help="... and of this many more drawn at random from the rest.")
@click.option("--mode", type=click.Choice(["true", "cloud"]), default=None,
              help="Collision mesh for the labeller (default: the preset's).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@label_config_option
def labels_report(catalogue_dir: Path | None, out: Path, which: str, per_class: int | None,
                  top: int, spread: int, mode: str | None, seed: int, workers: int,
                  config: str) -> None:
    """Label one capture of each object, execute a sample of the grasps in physics, and report
    success per fitness bin and class, ROC AUC and a calibration plot."""
    import dataclasses

    from grasp_bench.labelling.annealing import load_label_config
    from grasp_bench.labelling.labels import run_trials, write_report
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.sensing.capture import load_capture_config

    cfg = load_label_config(config)
    if mode is not None:
        cfg = dataclasses.replace(cfg, collision_mesh=mode)
    cat = Catalogue.load(catalogue_dir)
    names: list[str] = []
    counts: dict[str, int] = {}
    sets = ["catalogue", "novel", "imported"] if which == "all" else [which]
    for e in cat.select(sets):
        counts[e.class_name] = counts.get(e.class_name, 0) + 1
        if per_class is None or counts[e.class_name] <= per_class:
            names.append(e.name)
    if not names:
        held = sorted({e.set for e in cat.select(["catalogue", "novel", "imported"])})
        raise GraspBenchError(f"no objects of set {which!r} in {cat.root} (it holds "
                              f"{', '.join(held) or 'none'}); choose --objects accordingly")
    if top + spread == 0:
        raise GraspBenchError("--top 0 and --spread 0 try no grasps; give either more than 0")
    trials, infos = run_trials(cat, names, load_capture_config(), cfg, master_seed=seed,
                               top=top, spread=spread, workers=workers)
    s = write_report(trials, infos, out, cfg)
    click.echo(f"{s['clouds']} clouds, {s['grasps_per_cloud']} grasps and {s['kept_per_cloud']} "
               f"kept per cloud; {s['trials']} physics trials; above the threshold "
               f"{s['threshold']}: {s['above_threshold']} trials, success {s['success_above']}; "
               f"ROC AUC {s['roc_auc']}; kept grasps colliding on re-check: "
               f"{s['kept_colliding_recheck']}; wrote {out}")
