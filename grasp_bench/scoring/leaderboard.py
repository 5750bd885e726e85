"""The leaderboard: entries as data (``leaderboard/entries/*.json``), tables generated from them.

An entry is one model scored on one split of one dataset version, as the mean and standard
deviation over its training seeds of the scorer's metrics (evaluate.Evaluator.score JSON),
with what is needed to check it: the dataset's content hash, each seed's predictions sha256,
the model's parameter count and the exact command that made the predictions. Entries with
``"reported": true`` are numbers a paper reported (the GraspCaps thesis), kept as reference
rows: they were measured on the paper's own data, so they carry a source instead of hashes.

``render`` writes ``LEADERBOARD.md`` and ``index.html`` from the entries alone; neither is
ever edited by hand (a test regenerates them and compares). This module decides what the
tables say (columns, their order, each cell's text); ``scoring/leaderboard_page.py`` only
draws the page; ``scoring/headline.py`` makes the README's short table from the same entries.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

from grasp_bench.errors import SchemaError
from grasp_bench.scoring.entry_schema import (
    LOOP_SPLITS,
    METRICS,
    REFERENCE_MODELS,
    validate_entry,
)
from grasp_bench.scoring.leaderboard_page import Cell, Column, Link, Row, Table, page
from grasp_bench.scoring.spread import disagree, seed_fields, spread_text

#: The committed leaderboard of a source checkout: ``leaderboard/entries`` and the generated
#: pages beside it (the command reads ``leaderboard/entries`` of the current folder, or
#: ``--entries``).
LEADERBOARD_DIR = Path(__file__).resolve().parents[2] / "leaderboard"

#: The metrics the page shows before its switch is turned (the rest are one click away).
DECIDING = ("physics_success", "robust_success", "classification", "grasp_success",
            "declutter_rate", "target_rate")

#: The loop's tables' dataset name.
LOOP_DATASET = "grasp_bench-loop"

#: Which end of each metric is better (for the first click on its heading).
LOWER_IS_BETTER = frozenset({"rotation_error_deg", "knocked"})

#: What make_entry needs of each score dict (a loop result: of each run).
_SCORE_KEYS = ("model", "dataset", "dataset_content_hash", "split", "clouds",
               "predictions_sha256", "classification", "fitness_accuracy", "physics_success")
_LOOP_KEYS = ("model", "dataset", "dataset_content_hash", "split", "clouds",
              "predictions_sha256", "grasp_success")
#: Markdown's inline specials (a backslash first, so that the escapes are not escaped again).
_MD_SPECIAL = re.compile(r"([\\`*_\[\]|#])")
def md_cell(text: Any) -> str:
    """``text`` as one Markdown table cell shows it, whatever it holds: on one line, its
    Markdown specials (the cell separator ``|`` too) escaped, its HTML as text."""
    one = re.sub(r"[\x00-\x1f\x7f]+", " ", str(text))
    one = one.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _MD_SPECIAL.sub(r"\\\1", one).strip()


def _value(metric: Any) -> float | None:
    """A score's metric as one number: rates are dicts with "rate", bootstrap means dicts
    with "mean", the rest plain numbers."""
    if isinstance(metric, dict):
        return metric.get("rate", metric.get("mean"))
    return None if metric is None else float(metric)


def _interval(metric: Any) -> list[float] | None:
    """A score's 95 % interval over clouds, where it has one."""
    if isinstance(metric, dict) and isinstance(metric.get("ci95"), list) \
            and all(isinstance(v, int | float) for v in metric["ci95"]):
        return [float(v) for v in metric["ci95"]]
    return None


def make_entry(scores: Sequence[dict[str, Any]], *, seeds: Sequence[int], parameters: int,
               command: str, preset: str = "", notes: str = "",
               checkpoints: Sequence[str] = ()) -> dict[str, Any]:
    """One entry from the score dicts of the same model on the same dataset and split, one
    per seed (in the order of ``seeds``). A learnt model's entry names each seed's checkpoint
    (its sha256): the one its predictions file or loop result records, or ``checkpoints``
    (one sha256 a seed) where they record none."""
    from grasp_bench import __version__

    if not scores:
        raise SchemaError("no scores given; pass one score JSON per training seed")
    loop = all(isinstance(s, dict) and s.get("format") == "grasp_bench-loop-result"
               for s in scores)
    for k, s in enumerate(scores):
        need = _LOOP_KEYS if loop else _SCORE_KEYS
        missing = [key for key in need if not isinstance(s, dict) or key not in s]
        if missing:
            raise SchemaError(f"score {k + 1} is not a `grasp-bench score --json` result "
                              f"or a loop result (no {missing[0]!r}); score the predictions "
                              "again")
    if len(scores) != len(seeds) or len(set(seeds)) != len(seeds):
        raise SchemaError(f"{len(scores)} scores for seeds {list(seeds)}: give one distinct "
                          "seed per score")
    first = scores[0]
    if len({s["physics_sha256"] for s in scores if s.get("physics_sha256")}) > 1:
        raise SchemaError("the scores' trials read other physics (physics_sha256 differs); "
                          "score every seed against the catalogue the dataset carries")
    for key in ("model", "dataset", "dataset_content_hash", "split"):
        if any(s[key] != first[key] for s in scores):
            raise SchemaError(f"the scores differ in {key}; an entry averages seeds of one model "
                              "on one dataset split")
    metrics: dict[str, Any] = {}
    for key, _, _ in METRICS:
        values = [_value(s.get(key)) for s in scores]
        known = [v for v in values if v is not None]
        if len(known) != len(values):
            metrics[key] = None
            continue
        mean = sum(known) / len(known)
        std = math.sqrt(sum((v - mean) ** 2 for v in known) / (len(known) - 1)) \
            if len(known) > 1 else 0.0
        metrics[key] = {"mean": round(mean, 4), "std": round(std, 4), "n": len(known)}
        intervals = [i for i in (_interval(s.get(key)) for s in scores) if i is not None]
        if len(intervals) == len(scores):
            # One seed: its interval over clouds; several: the mean of their intervals.
            metrics[key]["ci95"] = [round(sum(i[b] for i in intervals) / len(intervals), 4)
                                    for b in (0, 1)]
        if len(known) > 1:
            metrics[key].update(seed_fields(known, intervals))
        stds = [s[key].get("seed_std") for s in scores if isinstance(s.get(key), dict)]
        if loop and stds and all(isinstance(v, int | float) for v in stds):
            # The spread over the protocol's seeds (each a fresh set of rounds), as VGN's.
            metrics[key]["protocol_std"] = round(sum(stds) / len(stds), 4)
    entry = {
        "model": first["model"], "preset": preset, "dataset": first["dataset"],
        "content_hash": first["dataset_content_hash"], "split": first["split"],
        "clouds": first["clouds"], "reported": False,
        "reference": first["model"] in REFERENCE_MODELS, "seeds": list(seeds),
        "parameters": int(parameters), "metrics": metrics,
        "predictions_sha256": [s["predictions_sha256"] for s in scores],
        "command": command, "grasp_bench_version": __version__, "notes": notes,
    }
    if loop:
        entry["shipped_protocol"] = all(s.get("shipped_protocol") is True for s in scores)
    if first.get("physics_sha256"):  # what the trials read of the catalogue
        entry["physics_sha256"] = first["physics_sha256"]
    named = _checkpoints(scores, list(checkpoints))
    if named:
        entry["checkpoint_sha256"] = named
    validate_entry(entry)
    return entry


def checkpoint_of(score: dict[str, Any]) -> str | None:
    """The checkpoint sha256 a score (from its predictions file) or a loop result (its
    policy's settings) records, or None."""
    settings = score.get("settings")
    found = score.get("checkpoint_sha256") or (
        settings.get("checkpoint_sha256") if isinstance(settings, dict) else None)
    return found if isinstance(found, str) and found else None


def _checkpoints(scores: Sequence[dict[str, Any]], given: list[str]) -> list[str]:
    """Each seed's checkpoint sha256 (empty when none is named): recorded, or given."""
    recorded = [checkpoint_of(s) for s in scores]
    if given:
        if len(given) != len(scores):
            raise SchemaError(f"{len(given)} checkpoints for {len(scores)} scores: give one "
                              "checkpoint per seed, in the order of the scores")
        for k, (r, g) in enumerate(zip(recorded, given, strict=True)):
            if r is not None and r != g:
                raise SchemaError(f"score {k + 1} was predicted from checkpoint {r[:12]}, not "
                                  f"from the {g[:12]} given; pass the checkpoint that made it")
        return list(given)
    if any(recorded) and not all(recorded):
        raise SchemaError("some scores name their checkpoint and some do not; pass "
                          "--checkpoint FILE once per seed")
    return [r for r in recorded if r is not None]


def entry_name(entry: dict[str, Any]) -> str:
    """The file name an entry is kept under: MODEL[-PRESET]-DATASET-VERSION-SPLIT-NseedS.json
    (a one-seed run, as the demo makes, does not overwrite a several-seed entry)."""
    n = len(entry.get("seeds") or [])
    parts = [entry["model"], entry.get("preset") or "", entry["dataset"].replace("@", "-"),
             entry["split"], "reported" if entry["reported"] else f"{n}seed{'s' * (n != 1)}"]
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", "-".join(p for p in parts if p)) + ".json"


def write_entry(entry: dict[str, Any], entries_dir: str | Path) -> Path:
    """Validate and write an entry (replacing one of the same name); returns its path."""
    from grasp_bench.files import write_atomic

    validate_entry(entry)
    path = Path(entries_dir) / entry_name(entry)
    write_atomic(path, json.dumps(entry, indent=1, sort_keys=True) + "\n")
    return path


def load_entries(entries_dir: str | Path) -> list[tuple[Path, dict[str, Any]]]:
    """Every entry of a folder, validated, in file-name order."""
    out = []
    for path in sorted(Path(entries_dir).glob("*.json")):
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SchemaError(f"{path}: not readable JSON ({exc}); fix or remove it") from None
        validate_entry(entry, str(path))
        out.append((path, entry))
    return out


def cell_parts(metric: dict[str, Any], rate: bool) -> tuple[str, str | None, str | None]:
    """A metric as text: its mean (with its unit), "± std" over several seeds (or None) and
    its 95 % interval "[low, high]" (or None); rates in percent."""
    scale, unit, digits = (100.0, " %", 1) if rate else (1.0, "", 2)
    sd = (f"± {scale * metric['std']:.{digits}f}"
          if metric.get("std") is not None and (metric.get("n") or 1) > 1 else None)
    if sd is None and isinstance(metric.get("protocol_std"), int | float):
        sd = f"± {scale * metric['protocol_std']:.{digits}f}"
    ci = metric.get("ci95")
    interval = f"[{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]" if ci else None
    return f"{scale * metric['mean']:.{digits}f}{unit}", sd, interval


def cell_text(metric: dict[str, Any] | None, rate: bool) -> str:
    if metric is None:
        return "-"
    value, sd, interval = cell_parts(metric, rate)
    unit = " %" if rate else ""
    text = value.removesuffix(unit) + (f" {sd}" if sd else "") + unit
    return text + (f" {interval}" if interval else "")


def groups(entries: list[tuple[Path, dict[str, Any]]]
           ) -> list[tuple[str, str, list[tuple[Path, dict[str, Any]]]]]:
    """(dataset, split, its entries in order) per table: the models by robust success (then
    physics success), best first; then the reference rows (oracle, heuristic, constant,
    random); then the thesis' reported rows of the same split (a split with only reported rows
    gets its own table, after the others)."""
    measured = [(p, e) for p, e in entries if not e["reported"]]
    reported = [(p, e) for p, e in entries if e["reported"]]
    found = {(e["dataset"], e["split"]) for _, e in measured}
    splits = {split for _, split in found}
    found |= {(e["dataset"], e["split"]) for _, e in reported if e["split"] not in splits}

    def key(item: tuple[Path, dict[str, Any]]) -> tuple[int, float, float, str]:
        e = item[1]
        m = e["metrics"]
        robust = m.get("robust_success") or m.get("declutter_rate") or m.get("target_rate")
        nominal = headline_metric(e)
        ref = (REFERENCE_MODELS.index(e["model"]) + 1) if e.get("reference") else 0
        return (ref, -(robust["mean"] if robust else -1.0),
                -(nominal["mean"] if nominal else -1.0), item[0].name)

    out = []
    # Tables with measured rows first, those of a reproducible dataset before the others; a
    # split with only the thesis' reported rows last.
    with_rows = {(e["dataset"], e["split"]) for _, e in measured}

    def order(g: tuple[str, str]) -> tuple[bool, bool, tuple[str, str]]:
        rows = [(p, e) for p, e in measured if (e["dataset"], e["split"]) == g]
        return (g not in with_rows,
                not provenance(g[0], rows).startswith("reproducible"), g)

    for dataset, split in sorted(found, key=order):
        mine = sorted([(p, e) for p, e in measured
                       if (e["dataset"], e["split"]) == (dataset, split)], key=key)
        # The thesis' reported rows are single-object results: not beside clutter scores.
        clutter = any(e["metrics"].get("pile_success") for _, e in mine)
        out.append((dataset, split, mine + [(p, e) for p, e in reported
                                            if e["split"] == split and not clutter]))
    return out


def headline_metric(e: dict[str, Any]) -> dict[str, Any] | None:
    """The metric a row's seeds are judged on: physics success, or a loop's grasp success."""
    m = e["metrics"]
    return m.get("physics_success") or m.get("grasp_success")


def provenance(dataset: str, rows: list[tuple[Path, dict[str, Any]]]) -> str:
    """Whether a table's dataset can be made again: its content hash against the one the
    shipped registry publishes for that version ('' for the thesis' reported rows); for a
    loop table, its protocol hash against the shipped preset's."""
    from grasp_bench.publishing.registry import load_registry

    hashes = {e["content_hash"] for _, e in rows if not e["reported"]}
    if not hashes:
        return ""
    name, _, version = dataset.partition("@")
    if name == LOOP_DATASET:
        return _loop_provenance(rows[0][1]["split"], rows)
    entry = load_registry().entry(name, version)
    if entry is not None and entry.content_hash and hashes == {entry.content_hash}:
        return f"reproducible: `{entry.regenerate}` makes these bits on any x86-64 machine"
    return ("not reproducible: no published version has this content hash (made before "
            "grasp_bench pinned numpy's and OpenBLAS' CPU-dependent code, on a machine that "
            "rounded differently); kept as the record of what was measured")


def _loop_provenance(split: str, rows: list[tuple[Path, dict[str, Any]]]) -> str:
    """A loop table's line: reproducible when every run is of the shipped protocol (its
    result said so: loop/runner.py compares its protocol hash with loop-default's)."""
    task, _, layout = split.partition("-")
    if all(e.get("shipped_protocol") is True for _, e in rows if not e["reported"]):
        return (f"the shipped one, `grasp-bench declutter POLICY --task {task} --scenes "
                f"{layout}` plays these rounds, the same bytes on any number of workers")
    return ("not the shipped one: its constants or its catalogue differ from the "
            "loop-default preset's and the committed catalogue (see each entry's command)")


def kind(entry: dict[str, Any]) -> str:
    """model, reference (scoring/references.py) or reported (a paper's own numbers)."""
    return "reported" if entry["reported"] else ("reference" if entry.get("reference")
                                                 else "model")


def label(entry: dict[str, Any]) -> str:
    """The model's name as shown, with its preset."""
    return entry["model"] + (f" ({entry['preset']})" if entry.get("preset") else "")


#: The leaderboard's introduction, in Markdown (the page turns its `code` into <code>).
INTRO = ("Generated by `grasp-bench leaderboard` from `leaderboard/entries/*.json`; do not "
         "edit by hand. Each measured row is the mean ± standard deviation over training seeds "
         "of `grasp-bench score` on the split named, with the 95 % interval over clouds in "
         "brackets (one seed: its own; several: the mean of theirs); the seeds column gives the "
         "lowest and highest seed's physics success and says \"seeds disagree\" where two seeds' "
         "intervals do not overlap. Physics success: each "
         "cloud's top grasp executed once at its pose in pybullet; robust success: the "
         "fraction held over 5 executions under a 2 mm / 2 degree execution error; "
         "precision@5: the top 5 ranked grasps executed. Skills: 1 - error / error of the "
         "best constant (1 perfect, <= 0 no better than a constant). Reference rows "
         "(`grasp-bench reference`): oracle (the labels), heuristic (a top-down rule), "
         "constant and random. Rows marked reported are the GraspCaps thesis' own numbers on "
         "its own Gazebo data (success judged by a person, 10 trials a class): a reference, "
         "not a bit-for-bit comparable result. Loop tables (`grasp-bench declutter`, "
         "docs/stages/loop.md): grasp success is successes / attempts and the declutter "
         "(target) rate the share of the objects (targets) lifted, pooled over every round of "
         "the protocol's seeds with the 95 % interval over rounds in brackets; ± is the "
         "standard deviation over the protocol's seeds for a single run, over training seeds "
         "where a model has several. Their reported rows are VGN's, GIGA's and Edge Grasp "
         "Network's published figures on their own object sets and simulators.")
#: The page's first line, above the introduction it folds away.
LEDE = ("Generated by `grasp-bench leaderboard` from `leaderboard/entries/*.json`. Physics "
        "and robust success decide: the top grasp held in pybullet at its pose, and under "
        "an execution error; brackets hold the 95 % interval over clouds.")

_REST = [m for m in METRICS if m[0] not in DECIDING]
_HEAD = (["model"] + [lbl for k, lbl, _ in METRICS if k in DECIDING] + ["seeds", "kind"]
         + [lbl for _, lbl, _ in _REST] + ["parameters", "entry"])


def seeds_text(e: dict[str, Any]) -> str:
    """A measured entry's seeds cell: the count, the range of physics success over the seeds
    and "seeds disagree" where two seeds' intervals do not overlap (spread.py)."""
    physics = headline_metric(e)
    spread = spread_text(physics, rate=True)
    text = str(len(e["seeds"])) + (f" ({spread})" if spread else "")
    return text + (", seeds disagree" if disagree(physics) else "")


def _row(path: Path, e: dict[str, Any]) -> list[str]:
    """One entry's cells in LEADERBOARD.md, in the order of its heading."""
    seeds = "reported" if e["reported"] else seeds_text(e)
    if e["split"] in LOOP_SPLITS and not e["reported"]:
        seeds += f"; {e['clouds']:,} rounds"
    params = f"{e['parameters']:,}" if e.get("parameters") else "-"
    where = (md_cell(e["source"]) if e["reported"] else
             f"[{md_cell(path.name)}](entries/{quote(path.name)})")
    deciding = [cell_text(e["metrics"].get(k), r) for k, _, r in METRICS if k in DECIDING]
    rest = [cell_text(e["metrics"].get(k), r) for k, _, r in _REST]
    return [md_cell(label(e)), *deciding, seeds, kind(e), *rest, params, where]


def shown(rows: list[tuple[Path, dict[str, Any]]]) -> list[bool]:
    """Which cells of _HEAD a table shows: every column but the metrics behind the switch
    that none of its rows has (a clutter table has no classification; a single-object
    table no pile success); a loop table its own deciding figures, not physics success."""
    has = {k for _, e in rows for k, v in e["metrics"].items() if v is not None}
    rest = [k in has for k, _, _ in _REST]
    # A loop table shows the loop's figures it has; any other the first three, always.
    loop = any(e["split"] in LOOP_SPLITS for _, e in rows)
    deciding = [(k in has) if loop else k in DECIDING[:3] for k, _, _ in METRICS
                if k in DECIDING]
    return [True, *deciding, True, True, *rest, True, True]


def markdown(tables: list[tuple[str, str, list[tuple[Path, dict[str, Any]]]]]) -> str:
    """LEADERBOARD.md: one table per dataset and split, the deciding metrics first."""
    md = ["# grasp_bench leaderboard", "", INTRO, ""]
    for dataset, split, rows in tables:
        md += [f"## {dataset}, split {split}", ""]
        line = provenance(dataset, rows)
        what = "Protocol:" if split in LOOP_SPLITS else "Dataset"
        md += [f"{what} {line}.", ""] if line else []
        keep = shown(rows)
        head = [h for h, k in zip(_HEAD, keep, strict=True) if k]
        md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        md += ["| " + " | ".join(c for c, k in zip(_row(path, e), keep, strict=True) if k)
               + " |" for path, e in rows]
        md.append("")
    return "\n".join(md)


def page_columns() -> list[Column]:
    """The page's columns: the model, the deciding metrics, the seeds, then the metrics its
    switch shows (and the parameter count), then the entry."""
    deciding = [Column(lbl) for k, lbl, _ in METRICS if k in DECIDING]
    rest = [Column(lbl, main=False, lower_is_better=k in LOWER_IS_BETTER)
            for k, lbl, _ in _REST]
    return [Column("model", text=True), *deciding, Column("seeds", css="seeds"), *rest,
            Column("parameters", main=False), Column("entry", text=True, css="src")]


def _metric(metric: dict[str, Any] | None, rate: bool) -> Cell:
    """A metric's cell on the page: value, "± sd", interval and, for a rate, its bar."""
    if metric is None:
        return Cell("-")
    value, sd, interval = cell_parts(metric, rate)
    bar = None
    if interval and rate:
        bar = (100 * metric["ci95"][0], 100 * metric["ci95"][1], 100 * metric["mean"])
    return Cell(value, str(metric["mean"]), sd, interval, bar)


def _page_row(path: Path, e: dict[str, Any]) -> Row:
    """One entry's row on the page, in the order of page_columns."""
    if e["reported"]:
        where = Cell(e["source"], path.name)
    else:
        # The page lies beside its entries folder; plots are paths from the page's folder.
        links = [Link("json", f"{path.parent.name}/{path.name}", path.name, "JSON")]
        links += [Link("plot", p, Path(p).name, "plot") for p in e.get("plots", [])]
        where = Cell("", path.name, links=tuple(links))
    params = e.get("parameters") or 0
    n = len(e.get("seeds") or [])
    return Row(kind(e), (
        Cell(label(e), label(e)),
        *[_metric(e["metrics"].get(k), r) for k, _, r in METRICS if k in DECIDING],
        _seeds_cell(e, n),
        *[_metric(e["metrics"].get(k), r) for k, _, r in _REST],
        Cell(f"{params:,}" if params else "-", str(params)), where))


def _seeds_cell(e: dict[str, Any], n: int) -> Cell:
    """The page's seeds cell: the count and the seeds' range, "seeds disagree" below them
    (the cell stays narrow enough for a laptop's screen)."""
    if e["reported"]:
        return Cell("reported", str(n))
    physics = headline_metric(e)
    spread = spread_text(physics, rate=True)
    return Cell(str(n) + (f" ({spread})" if spread else ""), str(n),
                interval="seeds disagree" if disagree(physics) else None)


def page_tables(tables: list[tuple[str, str, list[tuple[Path, dict[str, Any]]]]]
                ) -> list[Table]:
    """The tables of groups as the page draws them."""
    out = []
    columns = page_columns()
    for dataset, split, rows in tables:
        name, _, version = dataset.partition("@")
        # The page's columns are _HEAD's but "kind" (a row's style there).
        keep = [k for k, h in zip(shown(rows), _HEAD, strict=True) if h != "kind"]
        page_rows = [_page_row(path, e) for path, e in rows]
        out.append(Table(
            anchor=re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{dataset}-{split}"), name=name,
            version=version, split=split,
            hashes=tuple(sorted({e["content_hash"] for _, e in rows if not e["reported"]})),
            provenance=provenance(dataset, rows),
            rows=tuple(Row(r.body, tuple(c for c, k in zip(r.cells, keep, strict=True) if k))
                       for r in page_rows),
            columns=tuple(c for c, k in zip(columns, keep, strict=True) if k)))
    return out


def render(entries_dir: str | Path, out_dir: str | Path) -> list[Path]:
    """Write LEADERBOARD.md and index.html (scoring/leaderboard_page.py) into ``out_dir``;
    returns their paths."""
    from grasp_bench.files import write_atomic

    entries = load_entries(entries_dir)
    if not entries:
        raise SchemaError(f"{entries_dir}: no entries (*.json) to build a leaderboard from")
    tables = groups(entries)
    out = Path(out_dir)
    md_path, html_path = out / "LEADERBOARD.md", out / "index.html"
    write_atomic(md_path, markdown(tables))
    write_atomic(html_path, page(page_columns(), page_tables(tables), INTRO, LEDE))
    return [md_path, html_path]
