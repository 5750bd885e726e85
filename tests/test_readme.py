"""The README is a front door that keeps its promises: short, its two set-up commands the ones
CI runs, every `grasp-bench` command it shows a real command with real options, and its
Python example run on the `tiny` dataset."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", README, re.M | re.S)


def _commands() -> list[str]:
    """Every `grasp-bench ...` line of the README's bash blocks, comments and continuations
    folded."""
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #", 1)[0].strip()
            if line.startswith("grasp-bench"):
                out.append(line)
    return out


def _resolve(tokens: list[str]) -> tuple[click.Command, list[str], list[str]]:
    """The command a README line names, its path, and the tokens after the path."""
    command: click.Command = main
    path: list[str] = []
    rest = list(tokens)
    while isinstance(command, click.Group) and rest and rest[0] in command.commands:
        path.append(rest[0])
        command = command.commands[rest.pop(0)]
    return command, path, rest


def _option_names(command: click.Command) -> set[str]:
    names = {"--help"}
    for param in command.params:
        if isinstance(param, click.Option):
            names.update(param.opts + param.secondary_opts)
    return names


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 250


def test_the_quick_start_is_what_ci_runs():
    quick = README[README.index("## Quick start"):]
    quick = quick[:quick.index("\n## ", 4)]
    assert re.findall(r"^bash (scripts/\S+)", quick, re.M) == ["scripts/demo.sh",
                                                                "scripts/test.sh"]
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()


def test_the_readme_shows_commands():
    assert len(_commands()) >= 8


@pytest.mark.parametrize("line", _commands())
def test_every_readme_command_exists_with_its_options(line):
    tokens = shlex.split(line)[1:]
    command, path, rest = _resolve(tokens)
    assert path, f"{line!r} names no grasp-bench command"
    known = _option_names(command)
    for token in rest:
        if token.startswith("--"):
            name = token.split("=", 1)[0]
            assert name in known, f"{line!r}: {' '.join(path)} has no option {name}"
    result = CliRunner().invoke(main, [*path, "--help"])
    assert result.exit_code == 0, result.output


def test_the_checker_catches_a_stale_option():
    command, path, rest = _resolve(["score", "P.h5", "--no-such-option"])
    assert path == ["score"] and rest == ["P.h5", "--no-such-option"]
    assert "--no-such-option" not in _option_names(command)


def test_the_python_example_runs_on_tiny(tiny_dataset, tmp_path):
    (example,) = _blocks("python")
    path, _ = tiny_dataset
    named = re.findall(r'"(datasets/[^"]+\.h5)"', example)
    assert named, "the example names no dataset file under datasets/"
    for name in set(named):
        example = example.replace(f'"{name}"', repr(str(path)))
    script = tmp_path / "example.py"
    script.write_text(example)
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "physics" in run.stdout
