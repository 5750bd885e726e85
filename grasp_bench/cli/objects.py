"""Commands of the object catalogue: ``objects list``, ``show``, ``sheet``, ``build`` and
``import``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from grasp_bench.cli.base import EXIT_USER_ERROR, Group, echo_json, main
from grasp_bench.cli.options import (
    catalogue_option,
    json_option,
    out_dir,
    out_file,
    set_option,
    workers_option,
)
from grasp_bench.errors import GraspBenchError


@main.group(cls=Group)
def objects() -> None:
    """The object catalogue: list, picture, build from the recipe, import your own meshes."""


@objects.command("list")
@catalogue_option
@set_option("Which objects to list.")
@json_option
def objects_list(catalogue_dir: Path | None, sets: str, as_json: bool) -> None:
    """List the objects: name, class, set, extents and mass."""
    from grasp_bench.objects.catalogue import SETS, Catalogue

    cat = Catalogue.load(catalogue_dir)
    rows = cat.select(SETS if sets == "all" else (sets,))
    if as_json:
        echo_json([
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
@out_file("PNG file to write.", required=True)
@click.option("--size", type=click.IntRange(32, 4096), default=512, show_default=True,
              help="Width and height of the picture, in pixels.")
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
@out_file("PNG file to write.", required=True)
@set_option("Which objects to draw.")
@click.option("--columns", type=click.IntRange(1, 64), default=12, show_default=True,
              help="Pictures in a row of the sheet.")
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
@out_dir("Folder for the built catalogue (meshes and manifest).", required=True)
@workers_option("Objects built in parallel (the bytes are the same for any number).")
@click.option("--check", "check_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Compare every sha256 with this catalogue's manifest.")
def objects_build(recipe: Path | None, out_dir: Path, workers: int,
                  check_dir: Path | None) -> None:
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
    cat = build_catalogue(cfg, out_dir, workers=workers, recipe_text=recipe.read_text())
    dt = time.perf_counter() - t0
    click.echo(f"built {len(cat)} objects into {out_dir} in {dt:.1f} s")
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
@out_dir("A new catalogue folder for the imported objects ...")
@click.option("--into", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="... or an existing catalogue to add them to (e.g. a copy of "
                   "object_meshes/), so that a dataset mixes both.")
@click.option("--manifest", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Import manifest TOML (default: FOLDER/manifest.toml).")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Multiply every mesh's coordinates (e.g. 0.001 for millimetres).")
@workers_option("Meshes repaired and decomposed in parallel.")
@json_option
def objects_import(folder: Path, out_dir: Path | None, into: Path | None,
                   manifest: Path | None, scale: float, workers: int, as_json: bool) -> None:
    """Import a folder of OBJ/STL/PLY/GLB meshes mapped to classes by a small manifest."""
    from grasp_bench.objects.catalogue import default_catalogue_dir
    from grasp_bench.objects.importing import import_meshes

    if (out_dir is None) == (into is None):
        raise GraspBenchError("give either --out-dir NEW_FOLDER or --into EXISTING_CATALOGUE")
    if into is not None and into.resolve() == default_catalogue_dir().resolve():
        raise GraspBenchError(f"{into} is the committed catalogue; copy it first (cp -r "
                              f"{into} my_catalogue) and import --into the copy")
    target = out_dir if out_dir is not None else into
    assert target is not None
    report = import_meshes(folder, target, manifest=manifest, scale=scale,
                           into=into is not None, workers=workers)
    if as_json:
        echo_json({"imported": list(report.imported),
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
