"""The leaderboard as one self-contained HTML page (``leaderboard/index.html``): no build step,
no network, its style and its sorting script inline.

One table per dataset and split, under the dataset's name, version and content hash. Its rows
come in three bodies that sorting never mixes: the models, the reference rows (oracle,
heuristic, constant, random) and the thesis' reported rows. A click on a column heading sorts
each body by that column (the better end first, again for the other way); rates carry their
95 % interval as a bar beside the number; every measured row links to its entry's JSON and to
its committed plots (an entry's optional ``plots``, paths from the page's folder).
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Any

from grasp_bench.scoring.leaderboard import INTRO, METRICS, cell_parts, kind, label, provenance

#: Which end of each metric is better (for the first click on its heading).
LOWER_IS_BETTER = frozenset({"rotation_error_deg"})

_BODIES = (
    ("model", None),
    ("reference", "References: oracle (the labels), heuristic (a top-down rule), constant "
                  "and random predictions"),
    ("reported", "Reported by the GraspCaps thesis on its own Gazebo data (not comparable "
                 "bit for bit)"),
)

_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em 2em;color:#222;max-width:110em}
h1{margin-bottom:.2em}p.intro{max-width:60em;line-height:1.45;color:#444}
section{margin:2em 0}h2{margin:.2em 0}.hash{color:#555;margin:.2em 0 .6em}
.provenance{margin:.2em 0 .6em}.not-reproducible{color:#a33}
code{font-family:ui-monospace,monospace;font-size:.92em;background:#f2f2f2;padding:0 .2em}
table{border-collapse:collapse;font-size:.9em}
th,td{border-bottom:1px solid #ddd;padding:.35em .6em;text-align:right;vertical-align:top}
th:first-child,td:first-child{text-align:left;white-space:nowrap}
thead th{position:sticky;top:0;background:#fafafa;cursor:pointer;user-select:none;
border-bottom:2px solid #999}
thead th[aria-sort=descending]::after{content:" \\25BC"}
thead th[aria-sort=ascending]::after{content:" \\25B2"}
tr.group th{text-align:left;background:#eef3f8;font-weight:600;cursor:default;
border-top:2px solid #999}
tbody.reference td{background:#f7f7f7}tbody.reported td{color:#666;font-style:italic}
td{white-space:nowrap}.sd{color:#666}.ci{display:block;color:#777;font-size:.85em}
nav ul{margin:.3em 0;padding-left:1.2em}td.src{white-space:normal;max-width:14em}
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


def _inline(text: str) -> str:
    """Escaped text with Markdown `code` as <code> (the only markup INTRO uses)."""
    parts = re.split(r"`([^`]+)`", text)
    return "".join(f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p)
                   for i, p in enumerate(parts))


def _metric_cell(metric: dict[str, Any] | None, rate: bool) -> str:
    if metric is None:
        return '<td class="none" data-value="">-</td>'
    value, sd, interval = cell_parts(metric, rate)
    text = value + (f'<span class="sd"> {sd}</span>' if sd else "")
    if interval:
        text += f'<span class="ci">{interval}</span>'
        if rate:
            lo, hi, mean = (max(0.0, min(100.0, 100 * v)) for v in (*metric["ci95"],
                                                                     metric["mean"]))
            text += (f'<span class="bar" title="95 % interval"><span class="range" '
                     f'style="left:{lo:.1f}%;width:{max(hi - lo, 0.5):.1f}%"></span><span '
                     f'class="mean" style="left:{mean:.1f}%"></span></span>')
    return f'<td data-value="{metric["mean"]}">{text}</td>'


def _links(path: Path, entry: dict[str, Any]) -> str:
    if entry["reported"]:
        return html.escape(entry["source"])
    where = f"{path.parent.name}/{path.name}"  # the page lies beside its entries folder
    links = [f'<a class="json" href="{html.escape(where)}" title="{html.escape(path.name)}">'
             "JSON</a>"]
    for plot in entry.get("plots", []):  # committed plots (tests check they are there)
        links.append(f'<a class="plot" href="{html.escape(plot)}" title="'
                         f'{html.escape(Path(plot).name)}">plot</a>')
    return " ".join(links)


def page(tables: list[tuple[str, str, list[tuple[Path, dict[str, Any]]]]]) -> str:
    """index.html for the tables of leaderboard.groups."""
    head = ['<th data-type="text">model</th>', "<th>seeds</th>"]
    head += [f'<th data-better="{"lower" if k in LOWER_IS_BETTER else "higher"}">'
             f"{html.escape(name)}</th>" for k, name, _ in METRICS]
    head += ["<th>parameters</th>", '<th data-type="text">entry</th>']
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           "<title>grasp_bench leaderboard</title>", f"<style>{_STYLE}</style></head><body>",
           "<h1>grasp_bench leaderboard</h1>", f'<p class="intro">{_inline(INTRO)}</p>']
    def anchor(dataset: str, split: str) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{dataset}-{split}")

    out.append("<nav><ul>" + "".join(
        f'<li><a href="#{anchor(d, s)}">{html.escape(d.replace("@", " "))}, split '
        f"{html.escape(s)}</a> ({len(rows)} rows)</li>" for d, s, rows in tables)
        + "</ul></nav>")
    for dataset, split, rows in tables:
        name, _, version = dataset.partition("@")
        hashes = sorted({e["content_hash"] for _, e in rows if not e["reported"]})
        out += [f'<section id="{anchor(dataset, split)}">',
                f'<h2><span class="dataset">{html.escape(name)}</span> '
                f'<span class="version">{html.escape(version)}</span>, split '
                f'<span class="split">{html.escape(split)}</span></h2>']
        if hashes:
            out.append('<p class="hash">content hash ' + ", ".join(
                f"<code>{h}</code>" for h in hashes) + "</p>")
            line = provenance(dataset, rows)
            out.append(f'<p class="provenance {line.split(":")[0].replace(" ", "-")}">'
                       f"{_inline(line[0].upper() + line[1:])}</p>")
        else:
            out.append('<p class="hash">numbers reported on the thesis\' own data</p>')
        out += ['<table class="board">', "<thead><tr>" + "".join(head) + "</tr></thead>"]
        for body, title in _BODIES:
            mine = [(p, e) for p, e in rows if kind(e) == body]
            if not mine:
                continue
            out.append(f'<tbody class="{body}">')
            if title:
                out.append(f'<tr class="group"><th colspan="{len(head)}">'
                           f"{html.escape(title)}</th></tr>")
            for path, e in mine:
                seeds = "reported" if e["reported"] else str(len(e["seeds"]))
                params = e.get("parameters") or 0
                cells = [f'<td data-value="{html.escape(label(e))}">{html.escape(label(e))}'
                         "</td>",
                         f'<td data-value="{len(e.get("seeds") or [])}">{seeds}</td>']
                cells += [_metric_cell(e["metrics"].get(k), r) for k, _, r in METRICS]
                cells.append(f'<td data-value="{params}">{f"{params:,}" if params else "-"}'
                             "</td>")
                cells.append(f'<td class="src" data-value="{html.escape(path.name)}">'
                             f"{_links(path, e)}</td>")
                out.append(f'<tr class="{body}">' + "".join(cells) + "</tr>")
            out.append("</tbody>")
        out += ["</table>", "</section>"]
    out += [f"<script>{_SCRIPT}</script>", "</body></html>"]
    return "\n".join(out) + "\n"
