"""Commands on dataset files: ``generate``, ``info``, ``verify``, ``schema``."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from grasp_bench.cli.base import echo_json, main
from grasp_bench.cli.options import (
    catalogue_option,
    json_option,
    out_dir,
    out_file,
    preset_option,
    seed_option,
    workers_option,
)


@main.command("generate")
@preset_option("Dataset preset name (tiny, small, thesis, novel; clutter-tiny, clutter-small, "
               "clutter for scenes) or a TOML file.", default="tiny")
@out_dir("Folder for NAME-vVERSION.h5 (and its .work/ folder).", default=Path("datasets"))
@catalogue_option
@workers_option("Local worker processes (the file is the same for any number).")
@click.option("--scheduler", default=None,
              help="Dask scheduler address (tcp://HOST:PORT): run the jobs on that cluster.")
@click.option("--real", "real", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Instead of a preset: a folder of real captures with a manifest.toml.")
@json_option
def generate_cmd(preset: str, out_dir: Path, catalogue_dir: Path | None, workers: int,
                 scheduler: str | None, real: Path | None, as_json: bool) -> None:
    """Generate a dataset from a preset (captures, labels, physics checks) or from a folder
    of real captures, into one HDF5 file. Stopped and started again with the same command,
    it resumes."""
    from grasp_bench.data.generate import generate
    from grasp_bench.data.real import generate_real
    from grasp_bench.data.recipe import load_generate_config
    from grasp_bench.data.runner import Runner
    from grasp_bench.data.scene_recipe import is_scene_recipe
    from grasp_bench.objects.catalogue import Catalogue

    runner = Runner(workers, scheduler)
    if real is None and is_scene_recipe(preset):
        _generate_scenes(preset, out_dir, catalogue_dir, runner, as_json)
        return
    if real is not None:
        path, summary = generate_real(real, out_dir, runner=runner)
    else:
        path, summary = generate(Catalogue.load(catalogue_dir), load_generate_config(preset),
                                 out_dir, runner=runner)
    if real is None:
        _published(path, summary)
    if as_json:
        echo_json(summary)
        return
    click.echo(f"wrote {path}: {summary['clouds']} clouds of {summary['objects']} objects "
               f"({summary['filled']} topped up; {summary['captures_discarded']} of "
               f"{summary['captures_rendered']} captures discarded), "
               f"{summary['grasping_clouds']} labelled with {summary['grasps']} grasps "
               f"({summary['kept_grasps']} kept), {summary['physics_trials']} physics trials; "
               f"{summary['wall_s']} s")
    if summary.get("unsettled"):
        click.echo(f"  {summary['unsettled']} clouds show an object that had not settled in "
                   "its drop (kept; see the log for which)")
    if "best_verified_all" in summary and summary["grasping_clouds"]:
        click.echo(f"  best label verified in physics: held every time in "
                   f"{summary['best_verified_all']}, at least once in "
                   f"{summary['best_verified_some']} of {summary['grasping_clouds']} clouds")
    _echo_per_class(summary["per_class"])
    if summary.get("published") is not None:
        click.echo(f"  {summary['published_line']}")


def _generate_scenes(preset: str, out_dir: Path, catalogue_dir: Path | None, runner: object,
                     as_json: bool) -> None:
    from grasp_bench.data.scene_recipe import load_scene_generate_config
    from grasp_bench.data.scenes import generate_scenes
    from grasp_bench.objects.catalogue import Catalogue

    path, summary = generate_scenes(Catalogue.load(catalogue_dir),
                                    load_scene_generate_config(preset), out_dir,
                                    runner=runner)  # type: ignore[arg-type]
    _published(path, summary)
    if as_json:
        echo_json(summary)
        return
    scenes = ", ".join(f"{n} {k}" for k, n in summary["scenes"].items())
    click.echo(f"wrote {path}: scenes {scenes}; {summary['objects_placed']} objects "
               f"({summary['objects_removed']} drawn and removed), {summary['grasps']} grasps "
               f"({summary['kept_grasps']} kept); best verified grasp held every time for "
               f"{summary['objects_best_held']} of {summary['objects_verified']} objects; "
               f"{summary['wall_s']} s")
    if summary["discarded"]:
        click.echo(f"  {len(summary['discarded'])} scene captures discarded, each replaced by "
                   "the next scene of its split (see --json)")
    if summary.get("published") is not None:
        click.echo(f"  {summary['published_line']}")


def _published(path: Path, summary: dict) -> None:
    """Record in ``summary`` whether ``path`` is the published version of its name, bit for
    bit (``published``: True, False, or None where the registry records no content hash)."""
    import h5py

    from grasp_bench.publishing.registry import published_check

    with h5py.File(path, "r") as f:
        a = f.attrs
        got = published_check(str(a["dataset_name"]), str(a["dataset_version"]),
                              str(a["content_hash"]))
    summary["published"], summary["published_line"] = got if got else (None, "")


@main.command("info")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@json_option
def info_cmd(file: Path, as_json: bool) -> None:
    """Provenance, counts and statistics of a dataset file."""
    from grasp_bench.data.h5io import file_format
    from grasp_bench.data.schema import SCENES_FORMAT
    from grasp_bench.data.summary import info

    if file_format(file) == SCENES_FORMAT:
        from grasp_bench.data.scenes import scene_info

        data = scene_info(file)
        if as_json:
            echo_json(data)
            return
        p = data["provenance"]
        click.echo(f"{p['dataset_name']} v{p['dataset_version']} (clutter, schema "
                   f"{p['schema_version']}), content {p['content_hash']}")
        for key, row in data["splits"].items():
            click.echo(f"  {key}: {row['scenes']} scenes, {row['objects']} objects, "
                       f"{row['grasps']} grasps ({row['kept']} kept)")
        return
    data = info(file)
    if as_json:
        echo_json(data)
        return
    p = data["provenance"]
    click.echo(f"{p['dataset_name']} v{p['dataset_version']} (schema {p['schema_version']}, "
               f"grasp_bench {p['grasp_bench_version']}, git "
               f"{p['git_revision'][:10]}{'+dirty' * p['git_revision'].endswith('+dirty')})")
    click.echo(f"  content {p['content_hash']}, config {p['config_hash'][:16]}, "
               f"master seed {p['master_seed']}, collision mesh {p['collision_mesh']}")
    physics = p.get("physics_sha256")
    click.echo(f"  physics inputs {physics[:16] if physics else 'not checked'} (catalogue "
               f"{str(p.get('catalogue_manifest_sha256') or 'not on this machine')[:16]})")
    click.echo(f"  {data['clouds']} clouds of {data['objects']} objects, {data['filled']} topped "
               f"up; {data['grasping_clouds']} labelled, {data['grasps']} grasps "
               f"({data['kept_grasps']} kept), {data['physics_trials']} physics trials")
    _echo_per_class(data["per_class"])


@main.command("verify")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--samples", type=click.IntRange(min=1), default=5, show_default=True,
              help="Clouds to regenerate and compare.")
@seed_option("Which samples (a seed for choosing them).")
@catalogue_option
def verify_cmd(file: Path, samples: int, seed: int, catalogue_dir: Path | None) -> None:
    """Regenerate random samples of a dataset from its recorded recipe and compare bytes."""
    from grasp_bench.data.carried import catalogue_of
    from grasp_bench.data.h5io import file_format, read_attrs
    from grasp_bench.data.schema import SCENES_FORMAT
    from grasp_bench.data.verify import verify

    attrs = read_attrs(file)
    what = "clouds"
    if file_format(file) == SCENES_FORMAT:
        from grasp_bench.data.scenes import verify_scenes

        r, what = verify_scenes(catalogue_of(attrs, catalogue_dir, file), file, samples,
                                seed), "scenes"
    else:
        r = verify(catalogue_of(attrs, catalogue_dir, file), file, samples, seed)
    if not r["mismatches"]:
        click.echo(f"{file}: all {r['samples']} sampled {what} regenerate identically")
        return
    for sample, fields in r["mismatches"].items():
        click.echo(f"mismatch {sample}: {', '.join(fields)}")
    click.echo(f"{file}: {len(r['mismatches'])} of {r['samples']} sampled {what} differ")
    sys.exit(1)


@main.command("schema")
@out_file("Write the layout document here (docs/SCHEMA.md); default: print it.")
def schema_cmd(out: Path | None) -> None:
    """The dataset file layout, as markdown."""
    from grasp_bench.data.schema import schema_markdown
    from grasp_bench.files import write_atomic

    text = schema_markdown()
    if out is None:
        click.echo(text, nl=False)
    else:
        write_atomic(out, text)
        click.echo(f"wrote {out}")


def _echo_per_class(per_class: dict[str, dict[str, int]]) -> None:
    for c, splits in per_class.items():
        click.echo(f"  {c:<20} " + ", ".join(f"{k} {v}" for k, v in splits.items()))
