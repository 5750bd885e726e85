"""Commands of the clutter protocols in the loop: ``declutter`` (and its target task)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from grasp_bench.cli.base import echo_json, main
from grasp_bench.cli.options import (
    catalogue_option,
    json_option,
    out_file,
    preset_option,
    workers_option,
)
from grasp_bench.errors import GraspBenchError

if TYPE_CHECKING:
    from grasp_bench.loop.protocol import LoopConfig


def _seeds(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise GraspBenchError(f"--seeds {text!r}: give whole numbers separated by commas, "
                              "e.g. 0,1,2") from None
    return seeds


def _options(items: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not (key and eq and value):
            raise GraspBenchError(f"--option {item!r}: expected KEY=VALUE, e.g. "
                                  "checkpoint=runs/model.pt")
        out[key] = value
    return out


@main.command("declutter")
@click.argument("policy")
@click.option("--task", type=click.Choice(["declutter", "target"]), default=None,
              help="declutter (clear the table) or target (lift the named class); default: "
                   "the preset's (declutter).")
@click.option("--scenes", "kind", type=click.Choice(["pile", "packed"]), default=None,
              help="The rounds' layout; default: the preset's (pile).")
@preset_option("The loop's protocol preset (default) or a TOML file.", default="default")
@click.option("--rounds", type=click.IntRange(1, 10_000), default=None,
              help="Rounds per seed (default: the preset's, 100).")
@click.option("--objects", type=click.IntRange(1, 8), default=None,
              help="Objects a round starts with (default: the preset's, 5).")
@click.option("--seeds", "seeds_text", default=None, metavar="S,S,...",
              help="The protocol's seeds, each a different set of rounds (default: the "
                   "preset's, 0,1,2,3,4).")
@click.option("--option", "option_items", multiple=True, metavar="KEY=VALUE",
              help="A setting of the policy (repeatable), e.g. --option checkpoint=model.pt; "
                   "the oracle takes candidates, n_grasps, iterations, min_points.")
@workers_option("Local worker processes (the result is the same for any number).")
@click.option("--scheduler", default=None,
              help="Dask scheduler address (tcp://HOST:PORT): play the rounds on that cluster.")
@catalogue_option
@out_file("The result JSON (default: runs/loop/POLICY-TASK-KIND.json); its rounds are kept in "
          "FILE.work/ as they finish, so the same command resumes an interrupted run.")
@click.option("--sheet", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also draw the first round of the first seed, attempt by attempt, as a PNG.")
@json_option
def declutter_cmd(policy: str, task: str | None, kind: str | None, preset: str,
                  rounds: int | None, objects: int | None, seeds_text: str | None,
                  option_items: tuple[str, ...], workers: int, scheduler: str | None,
                  catalogue_dir: Path | None, out: Path | None, sheet: Path | None,
                  as_json: bool) -> None:
    """Play POLICY in the loop on fresh clutter scenes: each attempt it sees a new capture,
    its top grasp is executed in physics, lifted objects leave (VGN's and GIGA's clutter
    removal; --task target names a class to lift). POLICY is a reference (oracle, heuristic,
    constant, random), an installed grasp_bench.policies entry point, or MODULE:FACTORY."""
    from grasp_bench.loop.protocol import load_loop_config
    from grasp_bench.loop.runner import run_loop
    from grasp_bench.scoring.loop_scoring import loop_table

    cfg = load_loop_config(preset)
    changes: dict[str, Any] = {k: v for k, v in (("task", task), ("kind", kind), ("rounds", rounds),
                                 ("objects", objects), ("seeds", _seeds(seeds_text)))
               if v is not None}
    try:
        cfg = dataclasses.replace(cfg, **changes)
    except ValueError as exc:
        raise GraspBenchError(f"loop setting: {exc}") from None
    options = _options(option_items)
    if out is None:
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", policy)
        out = Path("runs") / "loop" / f"{stem}-{cfg.task}-{cfg.kind}.json"
    result = run_loop(policy, options, cfg, out, catalogue_dir=catalogue_dir,
                      workers=workers, scheduler=scheduler)
    if sheet is not None:
        _sheet(policy, options, cfg, catalogue_dir, sheet)
    if as_json:
        echo_json({k: v for k, v in result.items() if k != "rounds"})
    else:
        click.echo(loop_table(result))
        click.echo(f"wrote {out}" + (f" and {sheet}" if sheet else ""))


def _sheet(policy: str, options: dict[str, str], cfg: LoopConfig, catalogue_dir: Path | None,
           sheet: Path) -> None:
    from grasp_bench.loop.protocol import RoundState, run_round
    from grasp_bench.loop.registry import load_policy
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.pictures.loop_sheet import round_sheet

    record = RoundState()
    result = run_round(Catalogue.load(catalogue_dir), load_policy(policy, options), cfg,
                       cfg.seeds[0], 0, record=record)
    round_sheet(record, result, sheet)
