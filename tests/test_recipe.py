"""Recipes under fuzzing: a generate preset (with the capture and labeller presets it names)
and a real-capture manifest, written with random keys and values, either load into a config
whose output stays inside ``--out-dir`` and whose counts are inside their bounds, or are refused
with one line (exit 2 at the command line); never a traceback."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from grasp_bench.cli import main
from grasp_bench.data.real import MAX_CAPTURES, RealCapture, RealConfig, load_manifest
from grasp_bench.data.recipe import (
    BOUNDS,
    GenerateConfig,
    load_generate_config,
    output_path,
    resolve,
)
from grasp_bench.errors import ConfigError

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

#: Values of every TOML type, ordinary and extreme.
SCALARS = st.one_of(
    st.integers(-2**63, 2**63 - 1), st.sampled_from([0, 1, -1, 3, 10**12, 2**63 - 1]),
    st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.sampled_from(["", "tiny", "default", "kinect", "../../escaped", "/abs/path", "a" * 200,
                     "x.toml", "none", "sample", "all", "v1", "1.0.0", "grasp_bench-x",
                     "nul\x00byte", "é"]),
    st.text(max_size=12))
VALUES = st.one_of(SCALARS, st.lists(SCALARS, max_size=4),
                   st.dictionaries(st.sampled_from(["a", "k", "camera"]), SCALARS, max_size=2))

GENERATE_KEYS = [f.name for f in dataclasses.fields(GenerateConfig)] + ["unknown"]
CAPTURE_TABLES = {"scene": ["settle_time", "drop_height", "spawn_x", "basket", "arm_bases"],
                  "camera": ["width", "height", "fx", "pitch", "noise"],
                  "preprocess": ["plane_threshold", "radius", "min_neighbours"],
                  "other": ["x"]}
CAPTURE_KEYS = [k for keys in CAPTURE_TABLES.values() for k in keys]


def _write(path, data):
    path.write_bytes(tomli_w.dumps(data).encode())


def _valid_or_refused(load):
    """``load()`` returns a config, or raises a one-line ConfigError (returned as None)."""
    try:
        cfg = load()
    except ConfigError as exc:
        assert str(exc) and "\n" not in str(exc), str(exc)
        event("refused")
        return None
    event("loaded")
    return cfg


@SETTINGS
@given(data=st.data())
def test_a_fuzzed_generate_preset_loads_within_bounds_or_is_refused(tmp_path, data):
    preset = tmp_path / "p.toml"
    table = data.draw(st.dictionaries(st.sampled_from(GENERATE_KEYS), VALUES, max_size=5))
    if data.draw(st.booleans()):  # name a fuzzed capture preset too
        capture = tmp_path / "c.toml"
        _write(capture, data.draw(st.dictionaries(
            st.sampled_from(sorted(CAPTURE_TABLES)),
            st.dictionaries(st.sampled_from(CAPTURE_KEYS), VALUES, max_size=2), max_size=2)))
        table["capture_preset"] = str(capture)
    try:
        _write(preset, table)
    except (TypeError, ValueError):  # not expressible in TOML (a NUL in a key, ...)
        event("not TOML")
        return
    cfg = _valid_or_refused(lambda: load_generate_config(preset))
    if cfg is None:
        return
    out = tmp_path / "out"
    assert output_path(out, cfg).parent == out and output_path(out, cfg).name.endswith(".h5")
    assert 0 <= cfg.master_seed < 2**63 and cfg.per_class >= 1
    for key, top in BOUNDS.items():
        assert getattr(cfg, key) <= top
    _valid_or_refused(lambda: resolve(cfg))  # the presets it names load, or are refused


@SETTINGS
@given(data=st.data())
def test_a_fuzzed_manifest_loads_or_is_refused(tmp_path, data):
    folder = tmp_path / "real"
    folder.mkdir(exist_ok=True)
    (folder / "scan.ply").write_text("ply\n")
    (folder / "pose.json").write_text("{}")
    files = st.sampled_from(["scan.ply", "pose.json", "missing.ply", "../scan.ply",
                             "/etc/hostname", "", "sub/../scan.ply", "a\\b.ply"])
    entry = st.fixed_dictionaries({}, optional={
        "file": files, "label": st.sampled_from(["box", "ball", "spoon", "", 3]),
        "object": SCALARS, "pose": files, "intrinsics": files,
        "split": st.sampled_from(["train", "test", "novel", 1]), "extra": SCALARS})
    table = data.draw(st.one_of(st.just({}), st.dictionaries(
        st.sampled_from([f.name for f in dataclasses.fields(RealConfig) if f.name != "capture"]
                        + ["unknown"]), VALUES, max_size=3)))
    valid = st.fixed_dictionaries({"file": st.just("scan.ply"), "label": st.just("box")},
                                  optional={"pose": st.just("pose.json"),
                                            "split": st.just("train")})
    table["capture"] = data.draw(st.one_of(st.lists(valid, min_size=1, max_size=3),
                                           st.lists(st.one_of(valid, entry), max_size=3),
                                           VALUES))
    try:
        _write(folder / "manifest.toml", table)
    except (TypeError, ValueError):
        event("not TOML")
        return
    real = _valid_or_refused(lambda: load_manifest(folder))
    if real is None:
        return
    assert 1 <= len(real.capture) <= MAX_CAPTURES
    for c in real.capture:
        assert isinstance(c, RealCapture)
        for f in (c.file, c.pose, c.intrinsics):
            assert not f or (folder / f).resolve().is_relative_to(folder.resolve())


@pytest.mark.parametrize("text", [b"name = \"x\"\nname = \"y\"\n", b"\xff\xfe\x00", b"[[[",
                                  b"per_class = 1e400\n", b"master_seed = 99999999999999999999\n",
                                  b"splits = \"../../x\"\n", b"splits = \"/etc/passwd\"\n",
                                  b"splits = \"../splits/v1\"\n"])
def test_at_the_command_line_a_broken_preset_is_one_line(tmp_path, text):
    preset = tmp_path / "p.toml"
    preset.write_bytes(text)
    r = CliRunner().invoke(main, ["generate", "--preset", str(preset),
                                  "--out-dir", str(tmp_path / "out")])
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1, (
        r.output)
    assert not (tmp_path / "out").exists()


def test_the_shipped_presets_are_inside_the_bounds():
    for name in ("tiny", "small", "thesis", "novel", "kinect", "scans"):
        cfg = load_generate_config(name)
        assert all(getattr(cfg, k) <= top for k, top in BOUNDS.items()), name
        assert not math.isnan(cfg.robust_position_error) and np.isfinite(cfg.master_seed)


def test_a_product_of_bounds_that_means_months_is_refused_and_days_are_warned(tmp_path):
    """Each count within its bound, their product not: tiny with 100,000 grasps x 100,000
    steps is refused in one line before any work folder; a thesis recipe of about 50 times
    its annealing steps is warned of with its ETA; the shipped presets are neither."""
    from grasp_bench.data.recipe import check_work_size

    preset = tmp_path / "p.toml"
    preset.write_text('name = "grasp_bench-tiny"\nversion = "0.6.0"\nobjects_per_class = 1\n'
                      'per_class = 3\ngrasping_per_class = 1\nn_grasps = 100000\n'
                      'iterations = 100000\n')
    r = CliRunner().invoke(main, ["generate", "--preset", str(preset),
                                  "--out-dir", str(tmp_path / "out")])
    assert r.exit_code == 2 and "more than 30 core-days" in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()
    slow = dataclasses.replace(load_generate_config("thesis"), iterations=3000)
    warning = check_work_size(resolve(slow), workers=2)
    assert warning is not None and "core-hours" in warning and "on 2 worker(s)" in warning
    for name in ("tiny", "small", "thesis", "novel", "kinect", "scans"):
        assert check_work_size(resolve(load_generate_config(name)), workers=2) is None, name
