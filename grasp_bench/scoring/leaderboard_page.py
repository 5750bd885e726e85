"""The leaderboard as one self-contained HTML page (``leaderboard/index.html``): no build step,
no network, its style and its sorting script inline.

This module only draws: ``scoring/leaderboard.py`` decides what the page says (which columns,
in which order, each cell's text) and hands it over as the small records below, so that the
page knows nothing of entries.

One table per dataset and split, under the dataset's name, version and content hash. The
deciding columns come first (physics and robust success with their 95 % intervals, then
classification); the other metrics are columns a per-table switch shows, so that the table a
reader first sees fits a 1366-pixel laptop screen. Its rows come in three bodies that sorting
never mixes: the models, the reference rows (oracle, heuristic, constant, random) and the
thesis' reported rows. A click on a column heading sorts each body by that column (the better
end first, again for the other way); rates carry their interval as a bar beside the number;
every measured row links to its entry's JSON and to its committed plots.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from dataclasses import dataclass

#: The bodies of a table, in order, with the title row each shows above its rows.
BODIES = (
    ("model", None),
    ("reference", "References: oracle (the labels), heuristic (a top-down rule), constant "
                  "and random"),
    ("reported", "Reported by the GraspCaps thesis on its own Gazebo data (not comparable "
                 "bit for bit)"),
)


@dataclass(frozen=True)
class Column:
    """A column heading: its label, whether it is shown before the switch is turned (main),
    whether it sorts as text, which end of it is better, and a CSS class for its cells."""

    label: str
    main: bool = True
    text: bool = False
    lower_is_better: bool = False
    css: str = ""


@dataclass(frozen=True)
class Link:
    """A link in a row's entry cell: its CSS class, target (from the page's folder), title
    and text."""

    kind: str
    href: str
    title: str
    text: str


@dataclass(frozen=True)
class Cell:
    """One cell as shown: its value (with unit), "± sd" or None, "[low, high]" or None, the
    interval bar as (low, high, mean) in percent or None, the value sorting uses ('' for
    none: such a row sorts last), and links (the entry cell)."""

    value: str
    sort: str = ""
    sd: str | None = None
    interval: str | None = None
    bar: tuple[float, float, float] | None = None
    links: tuple[Link, ...] = ()


@dataclass(frozen=True)
class Row:
    """One row: its body (model, reference or reported) and one cell per column."""

    body: str
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class Table:
    """One dataset's split: its anchor, dataset name, version, split, content hashes (none
    for a table of reported rows), the provenance line (Markdown `code` allowed) and rows."""

    anchor: str
    name: str
    version: str
    split: str
    hashes: tuple[str, ...]
    provenance: str
    rows: tuple[Row, ...]
    #: The table's own columns (its rows' cells in this order); () for the page's.
    columns: tuple[Column, ...] = ()


_STYLE = """
body{font-family:system-ui,sans-serif;margin:1em 1.5em;color:#222}
h1{margin:0 0 .2em}p.lede{margin:.2em 0;color:#444}
details.intro{max-width:60em;color:#444;line-height:1.45;margin:.2em 0}
details.intro summary{cursor:pointer;color:#1d4f80}
nav{margin:.4em 0}nav a{margin-right:1.2em;white-space:nowrap}
section{margin:1.2em 0 2em}h2{margin:.2em 0;font-size:1.3em}
.hash,.provenance{margin:.15em 0;font-size:.92em}.hash{color:#555}.not-reproducible{color:#a33}
code{font-family:ui-monospace,monospace;font-size:.92em;background:#f2f2f2;padding:0 .2em}
label.more{display:inline-block;margin:.3em 0 .4em;font-size:.92em;cursor:pointer}
input.more:not(:checked)~table .extra{display:none}
table{border-collapse:collapse;font-size:.9em}
th,td{border-bottom:1px solid #ddd;padding:.3em .6em;text-align:right;vertical-align:top;
white-space:nowrap}
th:first-child,td:first-child,.src{text-align:left}
td.seeds .ci{display:block;margin-left:0}
thead th{position:sticky;top:0;background:#fafafa;cursor:pointer;user-select:none;
border-bottom:2px solid #999}
thead th[aria-sort=descending]::after{content:" \\25BC"}
thead th[aria-sort=ascending]::after{content:" \\25B2"}
tr.group th{text-align:left;background:#eef3f8;font-weight:600;cursor:default;
border-top:2px solid #999}
tbody.reference td{background:#f7f7f7}tbody.reported td{color:#666;font-style:italic}
.sd{color:#666}.ci{color:#777;font-size:.85em;margin-left:.4em}
.bar{display:block;position:relative;height:4px;background:#e4e4e4;margin-top:3px;
min-width:6em}.bar .range{position:absolute;top:0;height:4px;background:#6a9fd4}
.bar .mean{position:absolute;top:-2px;width:2px;height:8px;background:#1d4f80}
td.none{color:#aaa}a{color:#1d4f80}
"""

# Sorts each body of the clicked table by the column's data-value (numbers; a row without
# one goes last), the better end first on the first click.
_SCRIPT = """
document.querySelectorAll('table.board').forEach(function (table) {
  table.querySelectorAll('thead th').forEach(function (th, col) {
    th.addEventListener('click', function () {
      var asc = th.getAttribute('aria-sort') ? th.getAttribute('aria-sort') === 'descending'
                                             : th.dataset.better === 'lower';
      table.querySelectorAll('thead th').forEach(function (o) { o.removeAttribute('aria-sort'); });
      th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
      table.querySelectorAll('tbody').forEach(function (body) {
        var rows = Array.prototype.filter.call(body.rows, function (r) {
          return !r.classList.contains('group'); });
        function key(r) { var c = r.cells[col]; var v = c && c.dataset.value;
          return v === undefined || v === '' ? null : (isNaN(+v) ? v : +v); }
        rows.sort(function (a, b) {
          var x = key(a), y = key(b);
          if (x === null || y === null) { return (x === null) - (y === null); }
          var d = typeof x === 'number' && typeof y === 'number' ? x - y
                  : String(x).localeCompare(String(y));
          return asc ? d : -d;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
});
"""


def inline(text: str) -> str:
    """Escaped text with Markdown `code` as <code> (the only markup the page's texts use)."""
    parts = re.split(r"`([^`]+)`", text)
    return "".join(f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p)
                   for i, p in enumerate(parts))


def _classes(*names: str) -> str:
    """A class attribute of the names given ('' where all are empty)."""
    names = tuple(n for n in names if n)
    return f' class="{" ".join(names)}"' if names else ""


def _cell(cell: Cell, column: Column) -> str:
    attrs = _classes(column.css, "" if column.main else "extra",
                     "none" if cell.value == "-" and not cell.links else "")
    if cell.links:
        text = " ".join(f'<a class="{html.escape(a.kind)}" href="{html.escape(a.href)}" '
                        f'title="{html.escape(a.title)}">{html.escape(a.text)}</a>'
                        for a in cell.links)
    else:
        text = html.escape(cell.value)
    if cell.sd:
        text += f'<span class="sd"> {html.escape(cell.sd)}</span>'
    if cell.interval:
        text += f'<span class="ci">{html.escape(cell.interval)}</span>'
    if cell.bar:
        lo, hi, mean = (max(0.0, min(100.0, v)) for v in cell.bar)
        text += (f'<span class="bar" title="95 % interval"><span class="range" '
                 f'style="left:{lo:.1f}%;width:{max(hi - lo, 0.5):.1f}%"></span><span '
                 f'class="mean" style="left:{mean:.1f}%"></span></span>')
    return f'<td{attrs} data-value="{html.escape(cell.sort)}">{text}</td>'


def _heading(column: Column) -> str:
    """A column's heading: text columns sort as text, the others by their better end."""
    sort = ('data-type="text"' if column.text else
            f'data-better="{"lower" if column.lower_is_better else "higher"}"')
    return (f'<th{_classes(column.css, "" if column.main else "extra")} {sort}>'
            f"{html.escape(column.label)}</th>")


def _group_row(title: str, columns: Sequence[Column]) -> str:
    """A body's title row: one heading cell per run of main or switched columns, so that
    hiding the switched ones leaves the row as wide as the table; the title in the first."""
    runs: list[tuple[bool, int]] = []
    for column in columns:
        if runs and runs[-1][0] == column.main:
            runs[-1] = (column.main, runs[-1][1] + 1)
        else:
            runs.append((column.main, 1))
    cells = [f'<th{_classes("" if main else "extra")} colspan="{n}">'
             f'{html.escape(title) if k == 0 else ""}</th>' for k, (main, n) in enumerate(runs)]
    return '<tr class="group">' + "".join(cells) + "</tr>"


def _table(table: Table, columns: Sequence[Column]) -> list[str]:
    """One dataset's section: its heading, hash, provenance, switch and table."""
    out = [f'<section id="{table.anchor}">',
           f'<h2><span class="dataset">{html.escape(table.name)}</span> '
           f'<span class="version">{html.escape(table.version)}</span>, split '
           f'<span class="split">{html.escape(table.split)}</span></h2>']
    if table.hashes:
        out.append('<p class="hash">content hash ' + ", ".join(
            f"<code>{h}</code>" for h in table.hashes) + "</p>")
        line = table.provenance
        out.append(f'<p class="provenance {line.split(":")[0].replace(" ", "-")}">'
                   f"{inline(line[0].upper() + line[1:])}</p>")
    else:
        out.append('<p class="hash">numbers reported on the thesis\' own data</p>')
    switch = f"more-{table.anchor}"
    hidden = ", ".join(c.label for c in columns if not c.main)
    out += [f'<input type="checkbox" class="more" id="{switch}">'
            f'<label class="more" for="{switch}"> show every metric: {html.escape(hidden)}</label>',
            '<table class="board">',
            "<thead><tr>" + "".join(_heading(c) for c in columns) + "</tr></thead>"]
    for body, title in BODIES:
        mine = [row for row in table.rows if row.body == body]
        if not mine:
            continue
        out.append(f'<tbody class="{body}">')
        if title:
            out.append(_group_row(title, columns))
        out += [f'<tr class="{body}">' + "".join(_cell(cell, column) for cell, column
                                                 in zip(row.cells, columns, strict=True))
                + "</tr>" for row in mine]
        out.append("</tbody>")
    return [*out, "</table>", "</section>"]


def page(columns: Sequence[Column], tables: Sequence[Table], intro: str, lede: str) -> str:
    """index.html: the lede (a sentence or two), the intro behind a summary, one link per
    table, then the tables. Texts may hold Markdown `code`."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           "<title>grasp_bench leaderboard</title>", f"<style>{_STYLE}</style></head><body>",
           "<h1>grasp_bench leaderboard</h1>", f'<p class="lede">{inline(lede)}</p>',
           f'<details class="intro"><summary>How each figure is measured</summary>'
           f"<p>{inline(intro)}</p></details>"]
    # Spaces between the links: each link stays on one line, the row wraps between them.
    out.append("<nav>" + " ".join(
        f'<a href="#{t.anchor}">{html.escape(t.name)} {html.escape(t.version)}, '
        f"{html.escape(t.split)}</a>" for t in tables) + "</nav>")
    for table in tables:
        out += _table(table, table.columns or columns)
    out += [f"<script>{_SCRIPT}</script>", "</body></html>"]
    return "\n".join(out) + "\n"
