"""The command line's one vocabulary: every option two commands share, declared once.

An option name means the same thing in every command:

- ``--json`` is a flag: print the result as JSON on stdout instead of the table;
- ``--out FILE`` always names a file (a picture, a predictions file, a JSON file the command
  writes) and ``--out-dir DIR`` always a folder;
- ``--preset NAME|FILE`` takes a shipped preset's name (or a TOML file, where the stage reads
  one), wherever a command takes a preset;
- ``--workers N`` is the number of local processes, 1 to :data:`MAX_WORKERS`, default 1;
- ``--split``, ``--seed``, ``--set``, ``--dataset``, ``--catalogue`` and ``--registry`` have one
  type each.

The factories take a help line because what a file or a seed is for differs by command; the
name, type and kind (flag or value) are fixed here. ``tests/test_cli.py`` walks every command
and fails where a command breaks this.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])

#: The largest seed a command takes (the loop's and numpy's legacy bound: 2^31 - 1).
MAX_SEED = 2**31 - 1


class FiniteRange(click.FloatRange):
    """click's FloatRange that also refuses NaN and infinity (FloatRange lets NaN through:
    every comparison with it is false)."""

    name = "finite float range"

    def convert(self, value: Any, param: Any, ctx: Any) -> Any:
        import math

        out = super().convert(value, param, ctx)
        if not math.isfinite(out):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return out


def device_type(value: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N``; anything else is refused in one line."""
    import re

    if not re.fullmatch(r"cpu|cuda(:\d{1,2})?", value):
        raise click.BadParameter(f"{value!r} is not a device: cpu, cuda or cuda:N")
    return value

#: The most local worker processes any command takes.
MAX_WORKERS = 1024

#: The dataset splits a command can read.
SPLITS = ("train", "test", "novel")

#: The object sets of a catalogue, and "all" for every one of them.
OBJECT_SETS = ("catalogue", "novel", "imported", "all")

json_option = click.option(
    "--json", "as_json", is_flag=True,
    help="Print the result as JSON on stdout instead of the table.")

catalogue_option = click.option(
    "--catalogue", "catalogue_dir", type=click.Path(file_okay=False, path_type=Path),
    default=None, help="Catalogue folder (default: the committed object_meshes/).")

registry_option = click.option(
    "--registry", "registry_file", type=click.Path(dir_okay=False, path_type=Path),
    default=None, help="Registry TOML to use instead of the one shipped with grasp_bench.")


def out_file(help: str, *, required: bool = False) -> Callable[[F], F]:
    """``--out FILE``: the one file a command writes (``out`` in the command)."""
    return click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
                        required=required, default=None, metavar="FILE", help=help)


def out_dir(help: str, *, default: Path | None = None,
            required: bool = False) -> Callable[[F], F]:
    """``--out-dir DIR``: the folder a command writes its files into (``out_dir``)."""
    return click.option("--out-dir", type=click.Path(file_okay=False, path_type=Path),
                        required=required, default=default, show_default=default is not None,
                        metavar="DIR", help=help)


def preset_option(help: str, *, default: str | None = None,
                  metavar: str = "NAME|FILE") -> Callable[[F], F]:
    """``--preset NAME|FILE``: a shipped preset's name or a TOML file (``preset``); a command
    whose presets are names only says ``metavar="NAME"``."""
    return click.option("--preset", "preset", type=str, default=default,
                        show_default=bool(default), metavar=metavar, help=help)


def workers_option(help: str = "Local worker processes.") -> Callable[[F], F]:
    """``--workers N``: local processes, 1 to MAX_WORKERS, default 1 (``workers``)."""
    return click.option("--workers", type=click.IntRange(1, MAX_WORKERS), default=1,
                        show_default=True, help=help)


def split_option(help: str = "The dataset split to read.") -> Callable[[F], F]:
    """``--split train|test|novel``, default test (``split``)."""
    return click.option("--split", type=click.Choice(SPLITS), default="test",
                        show_default=True, help=help)


def seed_option(help: str, *, default: int | None = 0) -> Callable[[F], F]:
    """``--seed N``: a non-negative integer seed (``seed``)."""
    return click.option("--seed", type=click.IntRange(0, MAX_SEED), default=default,
                        show_default=default is not None, help=help)


def set_option(help: str, *, default: str = "all") -> Callable[[F], F]:
    """``--set catalogue|novel|imported|all``: which objects of the catalogue (``sets``)."""
    return click.option("--set", "sets", type=click.Choice(OBJECT_SETS), default=default,
                        show_default=True, help=help)


def dataset_option(help: str, *, required: bool = True) -> Callable[[F], F]:
    """``--dataset FILE``: a dataset HDF5 file (``dataset``)."""
    return click.option("--dataset", "dataset", type=click.Path(dir_okay=False, path_type=Path),
                        required=required, default=None, metavar="FILE", help=help)
