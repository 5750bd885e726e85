"""The documentation site builds with warnings as errors, and its API page documents every
name the public API declares."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from grasp_bench import api

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    if shutil.which("mkdocs", path=str(Path(sys.executable).parent)) is None:
        pytest.fail("mkdocs is not installed: run bash scripts/setup.sh (the dev extra has it)")
    out = tmp_path_factory.mktemp("site")
    run = subprocess.run([str(Path(sys.executable).parent / "mkdocs"), "build", "--strict",
                          "--quiet", "--site-dir", str(out)], cwd=ROOT, capture_output=True,
                         text=True, timeout=600, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert run.returncode == 0, run.stderr[-3000:]
    return out


def _documented(page: Path) -> set[str]:
    return set(re.findall(r'id="grasp_bench\.api\.([A-Za-z_][A-Za-z0-9_]*)"', page.read_text()))


def test_the_api_page_covers_the_public_api(site):
    missing = set(api.__all__) - _documented(site / "reference" / "api" / "index.html")
    assert not missing, f"the API page lacks {sorted(missing)}"


def test_the_cli_page_has_every_command(site):
    from grasp_bench.cli import main

    text = (site / "reference" / "cli" / "index.html").read_text()
    for name in main.commands:
        assert f"grasp-bench {name}" in text, name


def test_the_checker_sees_an_undocumented_name(tmp_path):
    page = tmp_path / "index.html"
    page.write_text('<h2 id="grasp_bench.api.GraspDataset">GraspDataset</h2>')
    assert _documented(page) == {"GraspDataset"}
    assert set(api.__all__) - _documented(page)
