"""The label-quality report: ROC AUC, summaries, the plot, and the CLI commands."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.labelling.labels import Trial, roc_auc, summarise


def test_roc_auc_counts_ordered_pairs():
    rng = np.random.default_rng(0)
    s = rng.integers(0, 5, 60).astype(float)  # ties on purpose
    y = rng.random(60) < 0.4
    pairs = [(a > b) + 0.5 * (a == b) for a in s[y] for b in s[~y]]
    assert np.isclose(roc_auc(s, y), np.mean(pairs))
    assert roc_auc(np.arange(4.0), np.array([0, 0, 1, 1], bool)) == 1.0
    assert np.isnan(roc_auc(np.arange(3.0), np.ones(3, bool)))


def test_summary_bins_and_classes():
    trials = [Trial("a", "ball", f, (f,) * 5, 0.05, f >= 0.5, f >= 0.5, 0.2)
              for f in (0.1, 0.3, 0.55, 0.7, 0.95)]
    s = summarise(trials, 0.5)
    assert s["above_threshold"] == 3 and s["success_above"] == 1.0 and s["roc_auc"] == 1.0
    assert [b["bin"] for b in s["bins"]] == ["0.1-0.2", "0.3-0.4", "0.5-0.6", "0.7-0.8",
                                             "0.9-1.0"]
    assert s["per_class"]["ball"] == {"trials": 3, "success": 1.0}


def test_labels_show_and_report_cli(tmp_path):
    runner = CliRunner()
    png = tmp_path / "can.png"
    r = runner.invoke(main, ["labels", "show", "can_01", "--out", str(png), "--top", "2"])
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = tmp_path / "report"
    r = runner.invoke(main, ["labels", "report", "--set", "novel", "--per-class", "1",
                             "--top", "2", "--spread", "1", "--out-dir", str(out)])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "report.json").read_text())
    assert report["trials"] == len(json.loads((out / "trials.json").read_text())) > 0
    assert report["kept_colliding_recheck"] == 0
    assert (out / "calibration.png").stat().st_size > 1000
    bad = runner.invoke(main, ["labels", "show", "no_such_object", "--out", str(png)])
    assert bad.exit_code == 2 and "no object" in bad.output


def test_an_object_wider_than_the_stroke_is_named_as_such():
    import trimesh

    from grasp_bench.labelling.labels import why_ungraspable

    plate = trimesh.creation.box((0.30, 0.20, 0.02))
    plate.apply_transform(trimesh.transformations.rotation_matrix(0.4, [0, 0, 1]))
    assert why_ungraspable(plate.vertices, 0.14).startswith(
        "wider than the 0.14 m stroke across every horizontal closing direction (narrowest 0.20")
    stick = trimesh.creation.box((0.30, 0.03, 0.02))
    assert "0.030 m fits the 0.14 m stroke (20 mm high)" in why_ungraspable(stick.vertices, 0.14)
