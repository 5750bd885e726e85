"""The leaderboard page in a real browser: headless Chromium loads the page generated from the
committed entries in a laptop-sized window, a script clicks column headings and switches as a
person would, and the test reads the rendered DOM back (rows per table, the order after each
click, the text a reader sees, how wide the tables are and how tall their rows)."""

from __future__ import annotations

import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

from grasp_bench.scoring.browser import rendered_dom, screenshot
from grasp_bench.scoring.leaderboard import (
    LEADERBOARD_DIR,
    groups,
    kind,
    load_entries,
    page_columns,
    page_tables,
    render,
)

ROOT = Path(__file__).resolve().parents[1]

# Appended to a copy of the page: clicks the "physics success" heading of every table twice
# and writes what the DOM holds after each click into <pre id="probe">.
PROBE = """
<script>
(function () {
  function state(table) {
    var out = {};
    table.querySelectorAll('tbody').forEach(function (b) {
      out[b.className] = Array.prototype.filter.call(b.rows, function (r) {
        return !r.classList.contains('group'); }).map(function (r) {
        return [r.cells[0].textContent, r.cells[COL].dataset.value]; });
    });
    return out;
  }
  var result = [];
  document.querySelectorAll('table.board').forEach(function (table) {
    var th = table.querySelectorAll('thead th')[COL];
    var t = {title: table.parentNode.querySelector('h2').textContent, before: state(table)};
    th.click(); t.first = state(table); t.first_sort = th.getAttribute('aria-sort');
    th.click(); t.second = state(table); t.second_sort = th.getAttribute('aria-sort');
    result.push(t);
  });
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify({tables: result, text: document.body.innerText});
  document.body.appendChild(pre);
})();
</script>
"""


# Measures each table as laid out in the window: its width against the viewport's, the
# headings shown before and after its switch is turned, and each reported row's height against
# one line of its text (the model's name) and the cell's padding.
LAYOUT = """
<script>
(function () {
  function shown(table) {
    return Array.prototype.filter.call(table.querySelectorAll('thead th'), function (th) {
      return th.offsetWidth > 0; }).map(function (th) { return th.textContent; });
  }
  var result = {viewport: document.documentElement.clientWidth,
                page: document.documentElement.scrollWidth, tables: []};
  document.querySelectorAll('table.board').forEach(function (table) {
    var t = {right: table.getBoundingClientRect().right, before: shown(table), reported: []};
    table.querySelectorAll('tr.reported').forEach(function (tr) {
      var cell = tr.cells[0], style = getComputedStyle(cell), range = document.createRange();
      range.selectNodeContents(cell);
      t.reported.push({row: tr.getBoundingClientRect().height,
                       line: range.getBoundingClientRect().height,
                       padding: parseFloat(style.paddingTop) + parseFloat(style.paddingBottom)});
    });
    table.parentNode.querySelector('input.more').click();
    t.after = shown(table);
    result.tables.push(t);
  });
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(result);
  document.body.appendChild(pre);
})();
</script>
"""


class _Probe(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.inside, self.text = False, ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.inside = self.inside or (tag == "pre" and ("id", "probe") in attrs)

    def handle_endtag(self, tag: str) -> None:
        self.inside = self.inside and tag != "pre"

    def handle_data(self, data: str) -> None:
        if self.inside:
            self.text += data


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """The committed entries rendered into a fresh folder, with the plot one entry links."""
    root = tmp_path_factory.mktemp("site")
    shutil.copytree(LEADERBOARD_DIR / "entries", root / "leaderboard" / "entries")
    shutil.copytree(ROOT / "docs", root / "docs")
    render(root / "leaderboard" / "entries", root / "leaderboard")
    return root / "leaderboard"


def _probe(board: Path, column: int, script: str = PROBE) -> dict:
    page = (board / "index.html").read_text()
    probe = board / "probe.html"
    probe.write_text(page.replace("</body>", script.replace("COL", str(column)) + "</body>"))
    parser = _Probe()
    parser.feed(rendered_dom(probe))
    assert parser.text, "the probe script did not run in the browser"
    return json.loads(parser.text)


def test_the_page_sorts_by_a_click_and_keeps_reference_rows_apart(board):
    column = [c.label for c in page_columns()].index("physics success")
    seen = _probe(board, column)
    tables = groups(load_entries(board / "entries"))
    assert [t["title"] for t in seen["tables"]] == [
        f"{d.split('@')[0]} {d.split('@')[1]}, split {s}" for d, s, _ in tables]
    for t, (_, _, rows) in zip(seen["tables"], tables, strict=True):
        want = {k: sum(kind(e) == k for _, e in rows) for k in ("model", "reference",
                                                                 "reported")}
        assert {k: len(v) for k, v in t["before"].items()} == {k: n for k, n in want.items()
                                                               if n}
        for state, order in (("first", "descending"), ("second", "ascending")):
            assert t[f"{state}_sort"] == order
            for body, cells in t[state].items():
                assert sorted(map(tuple, cells)) == sorted(map(tuple, t["before"][body]))
                values = [float(v) for _, v in cells if v]
                assert values == sorted(values, reverse=order == "descending"), (body, cells)
                assert all(v for _, v in cells[:len(values)])  # a row without a value: last
        if "reference" in t["first"]:  # the rows stay in their own body, whatever the order
            assert {n for n, _ in t["first"]["reference"]} <= {"oracle", "heuristic",
                                                              "constant", "random"}


def test_the_page_shows_no_raw_markdown_and_names_each_dataset(board):
    seen = _probe(board, 0)
    text = seen["text"]
    # No Markdown left: code spans, emphasis (*reported*, **x**), links [a](b), headings.
    assert "`" not in text and not re.search(r"(^|\s)\*+\w", text), text
    assert not re.search(r"\]\(", text) and not re.search(r"(?m)^#+ ", text)
    for _, e in load_entries(board / "entries"):
        if not e["reported"]:
            assert e["content_hash"] in text
    page = (board / "index.html").read_text()
    assert "<script src" not in page and "http" not in page.replace(
        "http-equiv", "")  # self-contained: nothing fetched
    assert 'href="../docs/curves_graspcaps_pointwise_cpu.png"' in page  # a committed plot
    for _, e in load_entries(LEADERBOARD_DIR / "entries"):
        for plot in e.get("plots", []):
            assert (LEADERBOARD_DIR / plot).is_file(), plot  # every plot linked is committed
    assert page.count('class="json"') == sum(not e["reported"]
                                             for _, e in load_entries(board / "entries"))


def test_the_tables_fit_a_laptop_screen_and_reported_rows_are_one_line(board):
    seen = _probe(board, 0, LAYOUT)
    assert seen["viewport"] == 1366 and seen["page"] <= seen["viewport"]  # no sideways scroll
    columns = page_columns()
    main = [c.label for c in columns if c.main]
    assert main[1:4] == ["physics success", "robust success", "classification"]
    assert seen["tables"] and any(t["reported"] for t in seen["tables"])
    tables = page_tables(groups(load_entries(board / "entries")))
    assert len(tables) == len(seen["tables"])
    for t, table in zip(seen["tables"], tables, strict=True):
        assert t["right"] <= seen["viewport"], t
        # The table's deciding columns first (a loop table's are its own), the rest behind
        # the switch.
        assert t["before"] == [c.label for c in table.columns if c.main]
        assert t["before"][0] == "model" and t["before"][-2:] == ["seeds", "entry"]
        # The switch shows the table's own metrics: those its rows have.
        assert t["after"] == [c.label for c in table.columns]
        assert set(t["after"]) <= {c.label for c in columns}
        for row in t["reported"]:
            assert row["line"] > 0 and row["row"] <= row["padding"] + 1.5 * row["line"] + 2, row


def test_a_screenshot_of_the_page(board, tmp_path):
    png = screenshot(board / "index.html", tmp_path / "leaderboard.png", 1440, 900)
    from PIL import Image

    with Image.open(png) as im:
        assert im.size == (1440, 900)
        colours = len(im.convert("RGB").resize((144, 90)).getcolors(144 * 90) or [])
    assert colours > 20  # a page was drawn, not a blank frame
    with Image.open(ROOT / "docs" / "leaderboard.png") as im:
        assert im.size == (1440, 900)  # the committed picture is a laptop's screen
