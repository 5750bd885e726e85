"""The leaderboard: every committed entry is valid, the committed pages are what the entries
generate, and entries are made from real scores."""

from __future__ import annotations

import copy
import json

import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.errors import SchemaError
from grasp_bench.scoring.evaluate import Evaluator
from grasp_bench.scoring.headline import (
    HEADLINE_END,
    HEADLINE_START,
    headline,
    write_headline,
)
from grasp_bench.scoring.leaderboard import (
    LEADERBOARD_DIR,
    load_entries,
    make_entry,
    render,
    validate_entry,
    write_entry,
)
from grasp_bench.scoring.references import oracle_predictions


def test_every_committed_entry_is_valid():
    entries = load_entries(LEADERBOARD_DIR / "entries")
    assert any(e["reported"] for _, e in entries)  # the thesis' reference rows
    assert all(e["metrics"] for _, e in entries)


def test_committed_pages_are_generated_from_the_entries(tmp_path):
    render(LEADERBOARD_DIR / "entries", tmp_path)
    for name in ("LEADERBOARD.md", "index.html"):
        assert (tmp_path / name).read_text() == (LEADERBOARD_DIR / name).read_text(), (
            f"leaderboard/{name} is stale or hand-edited: run `grasp-bench leaderboard`")


def test_the_readme_headline_table_is_generated_from_the_entries():
    readme = (LEADERBOARD_DIR.parent / "README.md").read_text(encoding="utf-8")
    assert readme.count(HEADLINE_START) == 1 and readme.count(HEADLINE_END) == 1, (
        "README.md has no headline block: put <!-- headline:start --> and "
        "<!-- headline:end --> around its headline table")
    block = readme.split(HEADLINE_START)[1].split(HEADLINE_END)[0]
    assert block == "\n" + headline(LEADERBOARD_DIR / "entries"), (
        "README.md's headline table is stale or hand-edited: regenerate it with "
        "grasp_bench.scoring.leaderboard.write_headline")


def test_the_headline_table_is_the_newest_thesis_version(tmp_path):
    table = headline(LEADERBOARD_DIR / "entries")
    newest = max(e["dataset"] for _, e in load_entries(LEADERBOARD_DIR / "entries")
                 if e["dataset"].startswith("grasp_bench-thesis@") and not e["reported"])
    assert newest.replace("@", " ") + ", split test" in table
    lines = table.splitlines()
    assert lines[0] == "| model | seeds | physics success | robust success | classification |"
    models = [line.split(" | ")[0].removeprefix("| ") for line in lines[2:] if line]
    assert [m.split(" (")[0] for m in models[:-1]] == [
        "oracle", "per-point GraspCaps", "per-point ablated", "faithful GraspCaps",
        "faithful ablated", "heuristic", "constant", "random"]
    assert "[leaderboard/LEADERBOARD.md](leaderboard/LEADERBOARD.md)" in table
    with pytest.raises(SchemaError, match="no measured entry on grasp_bench-none"):
        headline(LEADERBOARD_DIR / "entries", dataset="grasp_bench-none")


def test_the_headline_block_is_replaced_and_a_file_without_one_refused(tmp_path):
    doc = tmp_path / "README.md"
    doc.write_text(f"# x\n\nbefore\n{HEADLINE_START}\nold table\n{HEADLINE_END}\nafter\n")
    assert write_headline(doc, LEADERBOARD_DIR / "entries") is True
    text = doc.read_text()
    assert text == (f"# x\n\nbefore\n{HEADLINE_START}\n{headline(LEADERBOARD_DIR / 'entries')}"
                    f"{HEADLINE_END}\nafter\n")
    assert write_headline(doc, LEADERBOARD_DIR / "entries") is False  # already current
    for bad in ("no markers\n", f"{HEADLINE_END}\n{HEADLINE_START}\n",
                f"{HEADLINE_START}\n{HEADLINE_START}\n{HEADLINE_END}\n"):
        doc.write_text(bad)
        with pytest.raises(SchemaError, match="no headline block; put one line"):
            write_headline(doc, LEADERBOARD_DIR / "entries")
        assert doc.read_text() == bad  # left as it was


@pytest.fixture(scope="module")
def oracle_score(tiny_dataset, tmp_path_factory):
    path, _ = tiny_dataset
    pred = oracle_predictions(path, "test", tmp_path_factory.mktemp("lb") / "o.h5")
    return Evaluator(path, "test").score(pred, physics=False)


def test_entry_from_scores_and_the_cli(oracle_score, tmp_path):
    second = copy.deepcopy(oracle_score)
    second["classification"]["rate"] = 0.5
    entry = make_entry([oracle_score, second], seeds=[0, 1], parameters=10,
                       command="grasp-bench baseline oracle --seed {seed}")
    cls = entry["metrics"]["classification"]
    assert {k: cls[k] for k in ("mean", "std", "n")} == {"mean": 0.75, "std": 0.3536, "n": 2}
    assert cls["ci95"] == oracle_score["classification"]["ci95"]  # the seeds' mean interval
    assert entry["reference"] is True  # the oracle is a reference row
    assert entry["metrics"]["physics_success"] is None
    assert entry["content_hash"] == oracle_score["dataset_content_hash"]

    entries = tmp_path / "lb" / "entries"
    files = []
    for seed, score in enumerate((oracle_score, second)):
        files.append(tmp_path / f"s{seed}.json")
        files[-1].write_text(json.dumps(score))
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries), "add",
                                  *map(str, files), "--seeds", "0,1", "--parameters", "10",
                                  "--command", "make-oracle"])
    assert r.exit_code == 0, r.output
    written = json.loads(next(entries.glob("*.json")).read_text())
    assert written["seeds"] == [0, 1] and written["parameters"] == 10
    table = (tmp_path / "lb" / "LEADERBOARD.md").read_text()
    # the deciding columns first (physics and robust success: none without physics), then
    # classification, the seeds and the kind of row
    assert "| oracle | - | - | 75.0 ± 35.4 % [" in table and "] | 2 | reference |" in table
    bad = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries), "add",
                                    str(files[0]), "--seeds", "0,1", "--parameters", "10",
                                    "--command", "x"])
    assert bad.exit_code == 2 and bad.output.count("\n") == 1 and "one distinct seed" in bad.output


def _seeds_scoring(oracle_score, successes):
    """Copies of a real score, one per seed, with physics success ``k`` of 1,000 clouds."""
    from grasp_bench.scoring import metrics as M

    return [dict(copy.deepcopy(oracle_score), physics_success=M.rate(k, 1000))
            for k in successes]


@pytest.mark.parametrize("successes, disagree", [((870, 880, 861), False),
                                                 ((870, 880, 703), True)])
def test_an_entry_gives_every_seed_and_marks_seeds_that_disagree(oracle_score, tmp_path,
                                                                  successes, disagree):
    scores = _seeds_scoring(oracle_score, successes)
    entry = make_entry(scores, seeds=[0, 1, 2], parameters=10, command="c --seed {seed}")
    physics = entry["metrics"]["physics_success"]
    assert physics["per_seed"] == [k / 1000 for k in successes]
    assert physics["per_seed_ci95"] == [s["physics_success"]["ci95"] for s in scores]
    entries = tmp_path / "lb" / "entries"
    write_entry(entry, entries)
    render(entries, tmp_path / "lb")
    table = (tmp_path / "lb" / "LEADERBOARD.md").read_text()
    low, high = min(successes) / 10, max(successes) / 10
    assert f"| 3 ({low:.1f}–{high:.1f} %){', seeds disagree' if disagree else ''} |" in table
    assert ("seeds disagree |" in table) is disagree


@pytest.mark.parametrize("change, message", [
    (lambda m: m.update(per_seed=[0.5]), "one number per seed"),
    (lambda m: m.update(per_seed_ci95=[[0.1, 0.2]] * 2), "one \\[low, high\\] per seed"),
    (lambda m: m.update(per_seed_ci95=[[0.3, 0.2]] * 3), "one \\[low, high\\] per seed"),
])
def test_malformed_seed_fields_are_refused(oracle_score, change, message):
    entry = make_entry(_seeds_scoring(oracle_score, (1, 2, 3)), seeds=[0, 1, 2],
                       parameters=10, command="c")
    change(entry["metrics"]["physics_success"])
    with pytest.raises(SchemaError, match=message):
        validate_entry(entry)


@pytest.mark.parametrize("bad", [{}, [1], {"model": "x"}])
def test_a_file_that_is_not_a_score_is_one_line(bad, tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(bad))
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(tmp_path / "e"), "add",
                                  str(path), "--seeds", "0", "--parameters", "1",
                                  "--command", "x"])
    assert r.exit_code == 2 and r.output.count("\n") == 1
    assert "not a `grasp-bench score --json` result" in r.output


def test_scores_of_different_models_are_not_averaged(oracle_score):
    other = dict(oracle_score, model="random")
    with pytest.raises(SchemaError, match="differ in model"):
        make_entry([oracle_score, other], seeds=[0, 1], parameters=1, command="x")


@pytest.mark.parametrize("change, message", [
    (lambda e: e.pop("command"), "missing 'command'"),
    (lambda e: e.update(content_hash="abc"), "64 hex digits"),
    (lambda e: e.update(dataset="tiny"), "NAME@MAJOR.MINOR.PATCH"),
    (lambda e: e["metrics"]["classification"].update(mean=1.5), r"outside \[0, 1\]"),
    (lambda e: e.update(seeds=[0, 1]), "one predictions_sha256 per seed"),
    (lambda e: e["metrics"].update(speed=1), "unknown metrics"),
    (lambda e: e.update(split="val"), "split must be"),
    (lambda e: e.update(parameters=True), "must be of type int"),
    (lambda e: e["metrics"]["classification"].update(std="big"), "numbers"),
])
def test_malformed_entries_are_refused(oracle_score, change, message):
    entry = make_entry([oracle_score], seeds=[0], parameters=5, command="x")
    change(entry)
    with pytest.raises(SchemaError, match=message):
        validate_entry(entry)


@pytest.mark.parametrize("change, message", [
    (lambda e: e.update(model="x | y"), "model"),
    (lambda e: e.update(model="<script>alert(1)</script>"), "model"),
    (lambda e: e.update(model="a\n## injected"), "model"),
    (lambda e: e.update(preset="cpu|100.0 %"), "preset"),
    (lambda e: e.update(plots=["\\\\host\\x.png"]), "no backslash"),
    (lambda e: e.update(plots=["http://host/x.png"]), "no scheme"),
    (lambda e: e["metrics"].update(rotation_error_deg={"mean": -5, "std": 0, "n": 1}),
     r"outside \[0, 180\]"),
    (lambda e: e["metrics"].update(fitness_auc={"mean": 7, "std": 0, "n": 1}), "outside"),
    (lambda e: e["metrics"].update(fitness_skill={"mean": 1e9, "std": 0, "n": 1}), "outside"),
    (lambda e: e["metrics"]["classification"].update(mean=float("nan")), "finite"),
    (lambda e: e["metrics"]["classification"].update(std=float("inf")), "finite"),
    (lambda e: e["metrics"]["classification"].update(ci95=[-0.5, 0.9]), "ci95"),
])
def test_hostile_entries_are_refused(oracle_score, change, message):
    """Names a token set, plot paths relative and plain, every number finite and in its
    range: an entry that could forge a cell or a link, or show an impossible figure."""
    entry = make_entry([oracle_score], seeds=[0], parameters=5, command="x")
    change(entry)
    with pytest.raises(SchemaError, match=message):
        validate_entry(entry)


def test_a_hostile_entry_is_one_line_and_the_page_keeps_its_cells(oracle_score, tmp_path):
    """What a Markdown parser makes of LEADERBOARD.md: each row exactly the heading's cells
    and no raw HTML, whatever a reported row's source or a model's name holds."""
    import markdown as md_parser

    from grasp_bench.scoring.leaderboard import md_cell

    entries = tmp_path / "leaderboard" / "entries"
    entries.mkdir(parents=True)
    good = make_entry([oracle_score], seeds=[0], parameters=5, command="x")
    with pytest.raises(SchemaError, match="a reference row is one of"):
        validate_entry(dict(good, model="my_model-1.2+x"))
    write_entry(dict(good, model="my_model-1.2+x", reference=False), entries)
    hostile = ("a | 100.0 % | b\n## injected <script>alert(1)</script> "
               "<img src=x onerror=alert(2)> [click](javascript:alert(3)) \\| end")
    reported = {"model": "paper_model", "dataset": good["dataset"], "split": good["split"],
                "metrics": {"physics_success": {"mean": 0.5, "std": None, "n": 10}},
                "reported": True, "source": hostile}
    (entries / "reported.json").write_text(json.dumps(reported))
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries)])
    assert r.exit_code == 0, r.output
    html = md_parser.markdown((tmp_path / "leaderboard" / "LEADERBOARD.md").read_text(),
                              extensions=["tables"])
    assert "<script" not in html and "<img" not in html and 'href="javascript' not in html
    assert "<h2>injected" not in html
    import re

    for table in re.findall(r"<table>.*?</table>", html, re.S):
        head = len(re.findall(r"<th[ >]", table))
        rows = re.findall(r"<tr>(.*?)</tr>", table, re.S)[1:]
        assert rows and all(len(re.findall(r"<td[ >]", row)) == head for row in rows)
    assert "my_model-1.2+x" in html and "alert(1)" in html  # shown as text, not dropped
    assert md_cell("x\\|y") == "x\\\\\\|y"
    # A hostile name in an entry file: refused in one line, exit 2.
    (entries / "bad.json").write_text(json.dumps(dict(good, model="x | y", reference=False)))
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries)])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and "model" in r.output


def test_leaderboard_reads_the_current_folder_or_says_what_to_pass(tmp_path, monkeypatch):
    """An installed package runs anywhere: ./leaderboard/entries, else --entries DIR."""
    import shutil

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["leaderboard"])
    assert r.exit_code == 2 and "pass --entries DIR" in r.output and r.output.count("\n") == 1
    shutil.copytree(LEADERBOARD_DIR / "entries", tmp_path / "leaderboard" / "entries")
    r = CliRunner().invoke(main, ["leaderboard"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "leaderboard" / "index.html").read_text() == (
        LEADERBOARD_DIR / "index.html").read_text()


def test_each_table_says_whether_its_dataset_can_be_made_again(oracle_score, tmp_path):
    from pathlib import Path

    from grasp_bench.publishing.registry import load_registry
    from grasp_bench.scoring.leaderboard import groups, markdown, provenance

    small = load_registry().resolve("grasp_bench-small")
    entry = make_entry([oracle_score], seeds=[0], parameters=0, command="c")
    made = dict(entry, dataset=small.spec, content_hash=small.content_hash)
    stale = dict(entry, dataset=small.spec, content_hash="0" * 64)
    line = provenance(small.spec, [(Path("a.json"), made)])
    assert line.startswith("reproducible") and small.regenerate in line
    assert provenance(small.spec, [(Path("b.json"), stale)]).startswith("not reproducible")
    # the unknown tiny version and a table mixing two hashes are not reproducible either
    assert provenance(entry["dataset"], [(Path("c.json"), entry)]).startswith("not")
    assert provenance(small.spec, [(Path("a.json"), made), (Path("b.json"), stale)]
                      ).startswith("not")
    stale_other = dict(stale, dataset="grasp_bench-small@0.5.0")
    tables = groups([(Path("b.json"), stale_other), (Path("a.json"), made)])
    assert [t[0] for t in tables] == [small.spec, "grasp_bench-small@0.5.0"]  # reproducible first
    text = markdown(tables)
    assert text.index("Dataset reproducible") < text.index("Dataset not reproducible")
