"""The command group every command joins, its error handling, and the JSON writer of
``--json``."""

from __future__ import annotations

from typing import Any

import click

from grasp_bench import __version__
from grasp_bench.errors import GraspBenchError
from grasp_bench.files import json_text

EXIT_USER_ERROR = 2


class Group(click.Group):
    """A click group that turns GraspBenchError into one line and exit code 2."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:  # click's own is four lines; ours is one
            where = exc.ctx.command_path if exc.ctx is not None else ctx.command_path
            message = " ".join(exc.format_message().split())
            click.echo(f"error: {message} (see `{where} --help`)", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except GraspBenchError as exc:
            click.echo(f"error: {exc}", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except MemoryError:  # a reader's bound (grasp_bench/memory.py) let too much through
            click.echo("error: out of memory: this process may not allocate what the command "
                       "needs; free memory, raise the limit or give it smaller inputs", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)


@click.group(cls=Group)
@click.version_option(__version__, prog_name="grasp-bench")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def main(verbose: int) -> None:
    """grasp_bench: datasets, baselines and scoring for 6-DoF grasping from point clouds."""
    from grasp_bench.logs import configure

    configure(verbose)


def echo_json(data: Any) -> None:
    """Print ``data`` as indented JSON on stdout (what ``--json`` prints)."""
    click.echo(json_text(data))
