"""The command line as a user meets it: exit codes, one-line errors, JSON listings, pictures."""

from __future__ import annotations

import json
import subprocess
import sys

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
