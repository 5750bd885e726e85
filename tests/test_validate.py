"""The predictions validator under fuzzing: a valid file mutated in structure, dtypes,
shapes, values, attributes and links is either scored, with every figure inside its range, or
refused with one line (exit 2 at the command line); never a traceback."""

from __future__ import annotations

import math
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from grasp_bench.cli import main
from grasp_bench.data.schema import PREDICTION_ATTRS, PREDICTION_GROUPS
from grasp_bench.errors import GraspBenchError
from grasp_bench.scoring.evaluate import Evaluator
from grasp_bench.scoring.references import oracle_predictions

FIELDS = [f"{g}/{f.name}" for g, fields in PREDICTION_GROUPS.items() for f in fields]
DTYPES = ["int8", "int16", "int32", "int64", "uint8", "float16", "float32", "float64", "bool",
          "S8", "complex64"]
VALUES = [np.nan, np.inf, -np.inf, -1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 1e30, -1e30, 7, 8, 255,
          -32768, 32767, 2**31 - 1]
ATTR_VALUES = [None, 5, 1.5, "", "grasp_bench-predictions", "x" * 300, b"\xff\xfe",
               np.array([1, 2]), np.array([b"a", b"b"]), np.float64(np.nan)]


def _mutate(f: h5py.File, data: st.DataObject) -> str:
    """Apply one drawn mutation to an open predictions file; returns its description."""
    kind = data.draw(st.sampled_from([
        "delete", "add_field", "add_group", "group_for_field", "dataset_for_group", "soft_link",
        "external_link", "scalar", "empty", "dtype", "rows", "trailing", "extra_dim",
        "values", "value_all", "attribute", "delete_attribute", "resize", "swap"]))
    name = data.draw(st.sampled_from(FIELDS))
    group = name.split("/")[0]

    def replace(new):
        del f[name]
        f[name] = new

    if kind == "delete":
        del f[data.draw(st.sampled_from([name, group]))]
    elif kind == "add_field":
        f[f"{group}/extra"] = np.zeros(len(f[name]))
    elif kind == "add_group":
        f.create_group(data.draw(st.sampled_from(["extra", "clouds2", "meta"])))
    elif kind == "group_for_field":
        del f[name]
        f.create_group(name)
    elif kind == "dataset_for_group":
        del f[group]
        f[group] = np.zeros(4)
    elif kind == "soft_link":
        replace(h5py.SoftLink(data.draw(st.sampled_from(["/nowhere", "/" + FIELDS[0]]))))
    elif kind == "external_link":
        target = data.draw(st.sampled_from([f.filename, "/dev/zero", "/nonexistent.h5"]))
        if data.draw(st.booleans()):
            del f[group]
            f[group] = h5py.ExternalLink(target, "/" + group)
        else:
            replace(h5py.ExternalLink(target, "/" + name))
    elif kind == "scalar":
        replace(np.float32(data.draw(st.sampled_from(VALUES))))
    elif kind == "empty":
        replace(h5py.Empty(data.draw(st.sampled_from(["f4", "i4"]))))
    elif kind == "dtype":
        a = f[name][()]
        dt = data.draw(st.sampled_from(DTYPES))
        with np.errstate(all="ignore"):
            replace(a.astype(dt))
    elif kind == "rows":
        a = f[name][()]
        n = data.draw(st.integers(0, len(a) + 3))
        replace(np.resize(a, (n, *a.shape[1:])) if n else a[:0])
    elif kind == "trailing":
        a = f[name][()]
        if a.ndim > 1:
            k = data.draw(st.integers(0, a.shape[-1] + 2))
            replace(np.resize(a, (*a.shape[:-1], k)))
        else:
            replace(a[:, None])
    elif kind == "extra_dim":
        replace(f[name][()][..., None])
    elif kind in ("values", "value_all"):
        a = f[name][()]
        v = data.draw(st.sampled_from(VALUES))
        with np.errstate(all="ignore"):
            v_cast = np.array(v).astype(a.dtype) if a.dtype.kind != "f" else np.float32(v)
        if a.size == 0:
            return kind
        if kind == "value_all":
            a[...] = v_cast
        else:
            flat = a.reshape(-1)
            flat[data.draw(st.integers(0, flat.size - 1))] = v_cast
        replace(a)
    elif kind == "attribute":
        key = data.draw(st.sampled_from(sorted(PREDICTION_ATTRS)))
        v = data.draw(st.sampled_from(ATTR_VALUES))
        if v is None:
            f.attrs[key] = h5py.Empty("f4")
        else:
            f.attrs[key] = v
    elif kind == "delete_attribute":
        del f.attrs[data.draw(st.sampled_from(sorted(PREDICTION_ATTRS)))]
    elif kind == "resize":
        a = f[name][()]
        del f[name]
        ds = f.create_dataset(name, data=a, maxshape=(None, *a.shape[1:]), chunks=True)
        ds.resize(data.draw(st.sampled_from([0, 1, len(a) * 2, 10**6, 10**9])), axis=0)
    elif kind == "swap":
        other = data.draw(st.sampled_from([n for n in FIELDS if n.startswith(group) and n != name]))
        a, b = f[name][()], f[other][()]
        del f[name]
        del f[other]
        f[name], f[other] = b, a
    return kind


def _check_ranges(r: dict) -> None:
    """Every figure of a score inside its range."""
    def rate(x):
        assert 0.0 <= x["rate"] <= 1.0 and 0.0 <= x["ci95"][0] <= x["ci95"][1] <= 1.0

    rate(r["classification"])
    rate(r["collision_free"])
    rate(r["label_agreement"])
    for v in r["classification_per_class"].values():
        rate(v)
    for key in ("fitness_accuracy", "fitness_auc", "fitness_constant_accuracy"):
        if r[key] is not None:
            assert 0.0 <= r[key] <= 1.0, (key, r[key])
    for key in ("fitness_skill", "rotation_skill"):
        if r[key] is not None:
            assert math.isfinite(r[key]) and r[key] <= 1.0 + 1e-9, (key, r[key])
    if r["rotation_error_deg"] is not None:
        assert 0.0 <= r["rotation_error_deg"] <= 180.0


@pytest.fixture(scope="module")
def scored(tiny_dataset, tmp_path_factory):
    path, _ = tiny_dataset
    tmp = tmp_path_factory.mktemp("fuzz")
    return Evaluator(path, "test"), oracle_predictions(path, "test", tmp / "good.h5"), tmp


@settings(max_examples=1000, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(data=st.data())
def test_a_mutated_predictions_file_is_scored_in_range_or_refused_in_one_line(scored, data):
    ev, good, tmp = scored
    bad = tmp / "bad.h5"
    shutil.copy(good, bad)
    with h5py.File(bad, "r+") as f:
        kind = _mutate(f, data)
    try:
        r = ev.score(bad, physics=False)
    except GraspBenchError as exc:
        event(f"{kind}: refused")
        assert "\n" not in str(exc) and str(exc), str(exc)
    else:
        event(f"{kind}: scored")
        _check_ranges(r)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(data=st.data())
def test_at_the_command_line_a_mutated_file_exits_0_or_2_in_one_line(scored, tiny_dataset,
                                                                     data):
    _, good, tmp = scored
    bad = tmp / "bad-cli.h5"
    shutil.copy(good, bad)
    with h5py.File(bad, "r+") as f:
        _mutate(f, data)
    r = CliRunner().invoke(main, ["score", str(bad), "--dataset", str(tiny_dataset[0]),
                                  "--no-physics"])
    assert r.exit_code in (0, 2), r.output
    if r.exit_code == 2:
        assert r.output.startswith("error: ") and r.output.count("\n") == 1, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
