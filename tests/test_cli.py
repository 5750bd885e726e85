"""The command line as a user meets it: exit codes, one-line errors, JSON listings, pictures;
and its one vocabulary (every option has a help line and means the same in every command)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator

import click
import pytest
from click.testing import CliRunner
from PIL import Image

from grasp_bench import __version__
from grasp_bench.cli import main


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_help_and_version():
    assert run("--help").exit_code == 0
    result = run("--version")
    assert result.exit_code == 0 and __version__ in result.stdout


def test_help_imports_no_heavy_module():
    code = ("import sys; from grasp_bench.cli import main; "
            "heavy = [m for m in ('numpy', 'trimesh', 'open3d', 'pybullet', 'torch', 'h5py') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_objects_list_json(catalogue):
    result = run("objects", "list", "--json")
    assert result.exit_code == 0
    rows = json.loads(result.stdout)
    assert len(rows) == len(catalogue)
    assert {"name", "class", "set", "extents", "mass"} <= set(rows[0])
    assert sum(r["set"] == "novel" for r in rows) == 7
    table = run("objects", "list", "--set", "novel")
    assert table.exit_code == 0 and "7 objects" in table.stdout


def test_objects_show_and_sheet(tmp_path):
    out = tmp_path / "mug.png"
    result = run("objects", "show", "mug_01", "--out", str(out), "--size", "128")
    assert result.exit_code == 0, result.output
    assert Image.open(out).size == (128, 128)
    sheet = tmp_path / "novel.png"
    result = run("objects", "sheet", "--set", "novel", "--out", str(sheet))
    assert result.exit_code == 0, result.output
    assert Image.open(sheet).size[0] > 300


def test_unknown_object_is_one_line_exit_2(tmp_path):
    result = run("objects", "show", "teapot", "--out", str(tmp_path / "x.png"))
    assert result.exit_code == 2
    assert result.stderr.startswith("error: no object 'teapot'")
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists()


def test_missing_catalogue_is_one_line_exit_2(tmp_path):
    result = run("objects", "list", "--catalogue", str(tmp_path))
    assert result.exit_code == 2
    assert "no catalogue here" in result.stderr
    assert "Traceback" not in result.output


# The vocabulary: each check returns the rule breaks it finds as lines, so that a failing test
# names every command and option at fault, and so that each check can be run on a command
# made to break it.

#: Options that must have one type (range, choices, file or folder) in every command.
ONE_TYPE = ("--json", "--out", "--out-dir", "--preset", "--workers", "--split", "--seed",
            "--set", "--dataset", "--catalogue", "--registry")

#: Names the vocabulary retired, and the name that replaced each.
RETIRED = {"--config": "--preset", "--dir": "--out-dir"}


def commands(cmd: click.Command,
             path: str | None = None) -> Iterator[tuple[str, click.Command]]:
    """Every command of ``cmd`` with its path, the groups and their subcommands included."""
    path = path or ("grasp-bench" if cmd is main else str(cmd.name))
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name, sub in cmd.commands.items():
            yield from commands(sub, f"{path} {name}")


def options(root: click.Command) -> Iterator[tuple[str, str, click.Option]]:
    """(command path, option name, option) of every option name of every command."""
    for path, cmd in commands(root):
        for p in cmd.params:
            if isinstance(p, click.Option):
                for name in (*p.opts, *p.secondary_opts):
                    if name.startswith("--"):
                        yield path, name, p


def _kind(p: click.Option) -> str:
    return "flag" if p.is_flag else "count" if p.count else "value"


def without_help(root: click.Command) -> list[str]:
    return sorted({f"{path} {p.opts[-1]}: no help line" for path, _, p in options(root)
                   if not (p.help or "").strip()})


def kind_conflicts(root: click.Command) -> list[str]:
    """Option names that are a flag in one command and take a value in another."""
    kinds: dict[str, dict[str, str]] = {}
    for path, name, p in options(root):
        kinds.setdefault(name, {})[path] = _kind(p)
    return [f"{name}: {where}" for name, where in sorted(kinds.items())
            if len(set(where.values())) > 1]


def type_conflicts(root: click.Command) -> list[str]:
    """Options of ONE_TYPE declared with different types (ranges, choices, file or folder)."""
    types: dict[str, dict[str, str]] = {}
    for path, name, p in options(root):
        if name in ONE_TYPE:
            types.setdefault(name, {})[path] = json.dumps(p.type.to_info_dict(), sort_keys=True)
    return [f"{name}: {sorted(where)} differ" for name, where in sorted(types.items())
            if len(set(where.values())) > 1]


def meaning_breaks(root: click.Command) -> list[str]:
    """--json a flag, --out a file, --out-dir a folder, no retired name."""
    found = []
    for path, name, p in options(root):
        t = p.type
        if name == "--json" and not p.is_flag:
            found.append(f"{path} --json: not a flag (a file it writes is --out FILE)")
        if name == "--out" and not (isinstance(t, click.Path) and not t.dir_okay):
            found.append(f"{path} --out: not a file path (a folder is --out-dir DIR)")
        if name == "--out-dir" and not (isinstance(t, click.Path) and not t.file_okay):
            found.append(f"{path} --out-dir: not a folder path")
        if name in RETIRED:
            found.append(f"{path} {name}: retired, say {RETIRED[name]}")
    return found


CHECKS = (without_help, kind_conflicts, type_conflicts, meaning_breaks)


@pytest.mark.parametrize("check", CHECKS, ids=[c.__name__ for c in CHECKS])
def test_the_vocabulary_holds(check):
    assert check(main) == []


def test_the_walk_reaches_every_subcommand():
    paths = {path for path, _ in commands(main)}
    assert {"grasp-bench objects import", "grasp-bench labels report",
            "grasp-bench leaderboard add", "grasp-bench capture"} <= paths


def _rule_breaker() -> click.Group:
    """A made-up command line that breaks every rule once, in a nested subcommand."""

    @click.group()
    def root() -> None:
        """Root."""

    @root.group()
    def nested() -> None:
        """A group, so the walk must recurse."""

    @nested.command()
    @click.option("--out", type=click.Path(file_okay=False), help="A folder.")
    @click.option("--json", "json_file", type=click.Path(), help="A file, not a flag.")
    @click.option("--config", help="A preset by its retired name.")
    @click.option("--workers", type=click.IntRange(1, 256), help="Processes.")
    @click.option("--size", type=int)
    def one(**kw: object) -> None:
        """One."""

    @root.command()
    @click.option("--out-dir", type=click.Path(dir_okay=False), help="A file.")
    @click.option("--config", is_flag=True, help="A flag here, a value in 'one'.")
    @click.option("--workers", type=click.IntRange(1, 1024), help="Processes.")
    def two(**kw: object) -> None:
        """Two."""

    return root


def test_each_vocabulary_check_fails_on_a_command_that_breaks_it():
    bad = _rule_breaker()
    assert without_help(bad) == ["root nested one --size: no help line"]
    assert kind_conflicts(bad) == [
        "--config: {'root nested one': 'value', 'root two': 'flag'}"]
    assert type_conflicts(bad) == ["--workers: ['root nested one', 'root two'] differ"]
    assert sorted(meaning_breaks(bad)) == [
        "root nested one --config: retired, say --preset",
        "root nested one --json: not a flag (a file it writes is --out FILE)",
        "root nested one --out: not a file path (a folder is --out-dir DIR)",
        "root two --config: retired, say --preset",
        "root two --out-dir: not a folder path",
    ]


def test_old_option_names_are_refused(tmp_path):
    """The retired names fail as click's usage errors (exit 2), naming the option."""
    for args in (["capture", "mug_01", "--config", "kinect", "--out-dir", str(tmp_path)],
                 ["download", "grasp_bench-small", "--dir", str(tmp_path)],
                 ["generate", "--out", str(tmp_path)]):
        r = run(*args)
        assert r.exit_code == 2 and "No such option" in r.output, (args, r.output)


def test_score_and_compare_json_print_one_object(tiny_dataset, tmp_path):
    """--json prints the result on stdout instead of the table; --out FILE writes the same."""
    from grasp_bench.scoring.references import oracle_predictions, random_predictions

    path, _ = tiny_dataset
    a = oracle_predictions(path, "test", tmp_path / "o.h5")
    b = random_predictions(path, "test", tmp_path / "r.h5")
    files = []
    for pred, name in ((a, "a.json"), (b, "b.json")):
        r = run("score", str(pred), "--dataset", str(path), "--no-physics", "--json",
                "--out", str(tmp_path / name))
        assert r.exit_code == 0, r.output
        printed = json.loads(r.stdout)
        assert printed == json.loads((tmp_path / name).read_text())
        assert printed["model"] and printed["physics_success"] is None
        files.append(str(tmp_path / name))
    r = run("compare", *files, "--json", "--out", str(tmp_path / "cmp.json"))
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout) == json.loads((tmp_path / "cmp.json").read_text())
    assert "metrics" in json.loads(r.stdout)



@pytest.mark.parametrize("args, says", [
    (["score", "p.h5", "--dataset", "d.h5", "--position-error", "nan"], "not a finite number"),
    (["score", "p.h5", "--dataset", "d.h5", "--rotation-error", "inf"], "not in the range"),
    (["download", "grasp_bench-small", "--max-extracted-gib", "nan"], "not a finite number"),
    (["download", "grasp_bench-small", "--max-extracted-gib", "inf"], "not in the range"),
    (["download", "grasp_bench-small", "--max-expansion", "nan"], "not a finite number"),
    (["reference", "random", "--dataset", "d.h5", "--out", "r.h5", "--seed", str(2**64)],
     "--seed"),
    (["baseline", "graspcaps", "--dataset", "d.h5", "--device", "bogus"], "not a device"),
])
def test_numbers_and_names_out_of_range_are_one_line(args, says, tmp_path, monkeypatch):
    """NaN and infinity (which click's FloatRange lets through), a seed past 2^31 - 1 and a
    device that is none: refused where they enter, one line, exit 2."""
    monkeypatch.chdir(tmp_path)
    for name in ("p.h5", "d.h5"):
        (tmp_path / name).write_bytes(b"")
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert says in r.output and "Traceback" not in r.output, r.output


def test_a_selection_setting_out_of_range_is_refused():
    from baselines.graspcaps.config import load_preset
    from baselines.graspcaps.train import with_selection
    from grasp_bench.errors import ConfigError

    cfg = load_preset("tiny")
    for text in ("inf", "nan", "-inf", "1e9"):
        with pytest.raises(ConfigError, match="centre_weight"):
            with_selection(cfg, {"centre_weight": text})
    with pytest.raises(ConfigError, match="candidates"):
        with_selection(cfg, {"candidates": "100000000"})
    assert with_selection(cfg, {"centre_weight": "1.5"}).centre_weight == 1.5


@pytest.mark.parametrize("args,needle", [
    (["score", "--top-k", "x", "p.h5"], "Invalid value for '--top-k'"),
    (["scor"], "No such command 'scor'"),
    (["score"], "Missing argument 'PREDICTIONS'"),
    (["objects", "import"], "Missing argument 'FOLDER'"),
    (["generate", "--bogus"], "No such option '--bogus'"),
])
def test_a_usage_error_is_one_line_naming_the_help(args, needle):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert "--help`" in lines[0]
