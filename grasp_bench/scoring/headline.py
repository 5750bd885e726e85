"""The README's short table of the headline results, made from the leaderboard's entries
alone (``headline``), and ``write_headline``, which puts it between the README's
``<!-- headline:start -->`` and ``<!-- headline:end -->`` markers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from grasp_bench.errors import SchemaError
from grasp_bench.scoring.leaderboard import DECIDING, METRICS, cell_text, load_entries, md_cell

#: The rows of the README's headline table: each model as the README names it, in order.
HEADLINE_MODELS = (
    ("oracle", "oracle (the labels)"),
    ("graspcaps-pointwise", "per-point GraspCaps"),
    ("ablated-pointwise", "per-point ablated"),
    ("graspcaps", "faithful GraspCaps"),
    ("ablated", "faithful ablated"),
    ("heuristic", "heuristic (a top-down rule)"),
    ("constant", "constant"),
    ("random", "random"),
)
HEADLINE_START, HEADLINE_END = "<!-- headline:start -->", "<!-- headline:end -->"


def _newest(entries: list[tuple[Path, dict[str, Any]]], name: str, split: str) -> str:
    """NAME@VERSION of the newest version of dataset ``name`` with measured entries on
    ``split`` (the thesis' reported rows name the paper's data, not a version of ours)."""
    versions = {e["dataset"] for _, e in entries if not e["reported"] and e["split"] == split
                and e["dataset"].partition("@")[0] == name}
    if not versions:
        found = sorted({e["dataset"] for _, e in entries if not e["reported"]})
        raise SchemaError(f"no measured entry on {name}, split {split}, to make the headline "
                          f"table from; the entries hold {', '.join(found) or 'none'}")
    return max(versions, key=lambda d: tuple(int(v) for v in d.partition("@")[2].split(".")))


def _without_interval(metric: dict[str, Any] | None) -> dict[str, Any] | None:
    """A metric of an entry without its 95 % interval."""
    return None if metric is None else {f: v for f, v in metric.items() if f != "ci95"}


def headline(entries_dir: str | Path, dataset: str = "grasp_bench-thesis", split: str = "test",
             link: str = "leaderboard/LEADERBOARD.md") -> str:
    """The README's headline table, in Markdown, made from the entries alone: the newest
    measured version of ``dataset``, split ``split``, one row per model of HEADLINE_MODELS
    that has an entry there (the one of most seeds, then first by file name), its physics
    success, robust success and classification as mean ± sd over its seeds; under it a line
    linking ``link`` (the whole leaderboard, from the file the table goes in)."""
    entries = load_entries(entries_dir)
    spec = _newest(entries, dataset, split)
    mine = [(p, e) for p, e in entries
            if not e["reported"] and (e["dataset"], e["split"]) == (spec, split)]
    shown = [(k, lbl, r) for k, lbl, r in METRICS if k in DECIDING[:3]]
    md = ["| model | seeds | " + " | ".join(lbl for _, lbl, _ in shown) + " |",
          "|---|---|" + "---|" * len(shown)]
    clouds = set()
    for model, name in HEADLINE_MODELS:
        rows = sorted((e for _, e in mine if e["model"] == model),
                      key=lambda e: -len(e["seeds"]))
        if not rows:
            continue
        e = rows[0]
        clouds.add(e["clouds"])
        preset = f" ({md_cell(e['preset'])})" if e.get("preset") else ""
        # Intervals stay on the leaderboard: the headline is mean ± sd over seeds.
        cells = [cell_text(_without_interval(e["metrics"].get(k)), r) for k, _, r in shown]
        md.append(f"| {name}{preset} | {len(e['seeds'])} | " + " | ".join(cells) + " |")
    name, _, version = spec.partition("@")
    size = f"{clouds.pop():,} clouds" if len(clouds) == 1 else "clouds"
    md += ["", f"{name} {version}, split {split} ({size}); mean ± sd over training seeds. "
               f"Every metric, the 95 % intervals and every dataset version: "
               f"[{link}]({link})."]
    return "\n".join(md) + "\n"


def write_headline(markdown_file: str | Path, entries_dir: str | Path, **options: str) -> bool:
    """Replace what lies between ``<!-- headline:start -->`` and ``<!-- headline:end -->`` in
    ``markdown_file`` by ``headline(entries_dir, **options)``; True if the file changed.
    A file without exactly one pair of markers, in that order, is refused (SchemaError)."""
    from grasp_bench.files import write_atomic

    path = Path(markdown_file)
    text = path.read_text(encoding="utf-8")
    start, end = text.find(HEADLINE_START), text.find(HEADLINE_END)
    if (text.count(HEADLINE_START), text.count(HEADLINE_END)) != (1, 1) or end < start:
        raise SchemaError(f"{path}: no headline block; put one line {HEADLINE_START} and, "
                          f"below it, one line {HEADLINE_END} where the table goes")
    new = (text[:start + len(HEADLINE_START)] + "\n" + headline(entries_dir, **options)
           + text[end:])
    if new == text:
        return False
    write_atomic(path, new)
    return True
