"""Commands for published versions: ``download``, ``cite``, ``release``."""

from __future__ import annotations

from pathlib import Path

import click

from grasp_bench.cli.base import main
from grasp_bench.cli.options import FiniteRange, out_dir, registry_option


@main.command("download")
@click.argument("spec", metavar="NAME[@VERSION]")
@out_dir("Folder for the files (archives are extracted into DIR/NAME-vVERSION/).",
         default=Path("datasets"))
@registry_option
@click.option("--max-extracted-gib", type=FiniteRange(min=0, max=1e6, min_open=True),
              default=64.0, show_default=True, help="An archive may unpack to at most this.")
@click.option("--max-expansion", type=FiniteRange(min=1, max=1e6), default=50.0,
              show_default=True, help="... and to at most this many times its own size.")
@click.option("--max-members", type=click.IntRange(min=1), default=100_000,
              show_default=True, help="An archive may hold at most this many members.")
def download_cmd(spec: str, out_dir: Path, registry_file: Path | None, max_extracted_gib: float,
                 max_expansion: float, max_members: int) -> None:
    """Download a published dataset version or checkpoint (NAME alone: its newest), verify
    every sha256, and extract archives safely. An interrupted transfer resumes when run
    again."""
    from grasp_bench.publishing.download import ExtractLimits, download

    limits = ExtractLimits(int(max_extracted_gib * 2**30), max_expansion, max_members)
    path = download(spec, out_dir, registry=registry_file, limits=limits)
    click.echo(f"{spec}: verified; {path}")


@main.command("cite")
@click.argument("spec", metavar="NAME[@VERSION]")
@registry_option
def cite_cmd(spec: str, registry_file: Path | None) -> None:
    """Print BibTeX for a dataset version (from the registry) and for the GraspCaps thesis."""
    from grasp_bench.publishing.registry import cite

    click.echo(cite(spec, registry_file), nl=False)


@main.command("release")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@out_dir("Folder for NAME-vVERSION.tar.gz or .pt (default: FILE's folder).")
def release_cmd(file: Path, out_dir: Path | None) -> None:
    """Pack a dataset file and its card into a deterministic NAME-vVERSION.tar.gz, or copy a
    checkpoint (.pt) as NAME-vVERSION.pt, and print the registry entry (TOML, on stdout)
    that publishes it."""
    from grasp_bench.publishing.checkpoints import is_checkpoint_file, release_checkpoint
    from grasp_bench.publishing.release import release

    make = release_checkpoint if is_checkpoint_file(file) else release
    archive, entry = make(file, file.parent if out_dir is None else out_dir)
    click.echo(entry, nl=False)
    click.echo(f"wrote {archive}", err=True)

