"""Shared fixtures: tiny synthetic meshes, and the committed catalogue."""

from __future__ import annotations

import json
import os
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's loops before numpy is imported)

# isort: split
import numpy as np
import pytest

os.environ.setdefault("GRASP_BENCH_NO_PROGRESS", "1")


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, one OpenMP thread a worker (torch reads it when it loads, after
    this): two workers on two cores, rather than four threads contending."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def catalogue():
    from grasp_bench.objects.catalogue import Catalogue

    return Catalogue.load()


@pytest.fixture()
def mug_solid():
    """A mug-like manifold: an open cup with a square handle loop (metres)."""
    import manifold3d as m3

    profile = np.array([(0, 0), (0.04, 0), (0.042, 0.1), (0.037, 0.1), (0.035, 0.006),
                        (0, 0.006)])
    cup = m3.Manifold.revolve(m3.CrossSection([profile]), circular_segments=32)
    outer = m3.Manifold.cube((0.04, 0.008, 0.06), True).translate((0.055, 0, 0.05))
    hole = m3.Manifold.cube((0.03, 0.02, 0.04), True).translate((0.05, 0, 0.05))
    return cup + (outer - hole)


def once_a_run(tmp_path_factory: pytest.TempPathFactory, name: str, make):
    """``make(folder)`` run once a test run, its JSON-able result shared: by the session
    scope alone, and under pytest-xdist by a file lock over the workers' common temporary
    folder (https://pytest-xdist.readthedocs.io/en/stable/how-to.html)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return make(tmp_path_factory.mktemp(name))
    from filelock import FileLock

    root = tmp_path_factory.getbasetemp().parent / name
    with FileLock(str(root) + ".lock"):
        done = root / "result.json"
        if done.is_file():
            return json.loads(done.read_text())
        root.mkdir(exist_ok=True)
        result = make(root)
        done.write_text(json.dumps(result, default=str))
        return json.loads(done.read_text())


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests of the trained baselines first: pytest-xdist hands its first worker the
    collection's first tests (and steals from the end of its queue), so one worker trains
    them while the other runs the rest, rather than both waiting for the lock. (Its
    ``loadgroup`` groups nothing under pytest 9: it renames ``item._nodeid``, which pytest 9
    no longer reads.)"""
    items.sort(key=lambda item: not any("trained" in name
                                        for name in getattr(item, "fixturenames", ())))


def _dataset(made) -> tuple[Path, dict]:
    path, summary = made
    return Path(path), summary


@pytest.fixture(scope="session")
def tiny_dataset(catalogue, tmp_path_factory):
    """The `tiny` preset generated once: (path, summary)."""
    from grasp_bench.data.generate import generate
    from grasp_bench.data.recipe import load_generate_config

    return _dataset(once_a_run(tmp_path_factory, "tiny", lambda out: generate(
        catalogue, load_generate_config("tiny"), out)))


@pytest.fixture(scope="session")
def clutter_tiny_dataset(catalogue, tmp_path_factory):
    """The `clutter-tiny` preset generated once: (path, summary)."""
    from grasp_bench.data.scene_recipe import load_scene_generate_config
    from grasp_bench.data.scenes import generate_scenes

    return _dataset(once_a_run(tmp_path_factory, "clutter-tiny", lambda out: generate_scenes(
        catalogue, load_scene_generate_config("clutter-tiny"), out)))


class _Runs:
    """Each tiny baseline trained on `tiny` the first time a test asks for it, once a run
    (once_a_run), and predicted on its train split: ``runs[model]`` is its run record
    (checkpoint, predictions, accuracies). A model no test of the run asks for is not
    trained (the default suite asks for none: their learning is checked with -m heavy)."""

    def __init__(self, dataset: Path, tmp_path_factory: pytest.TempPathFactory, preset: str):
        self.dataset, self.factory, self.preset = dataset, tmp_path_factory, preset
        self.made: dict[str, dict] = {}

    def __getitem__(self, model: str) -> dict:
        if model not in self.made:
            from baselines.graspcaps.train import run

            self.made[model] = once_a_run(
                self.factory, f"runs-{Path(self.preset).stem}-{model}",
                lambda out: run(model, self.preset, self.dataset, out, split="train"))
        return self.made[model]



@pytest.fixture(scope="session")
def trained(tiny_dataset, tmp_path_factory):
    """The tiny baselines of the `tiny` preset, each trained when first asked for (_Runs)."""
    return _Runs(tiny_dataset[0], tmp_path_factory, "tiny")


@pytest.fixture(scope="session")
def briefly_trained(tiny_dataset, tmp_path_factory):
    """The tiny baselines trained for two epochs and one (the `tiny` preset otherwise): real
    checkpoints and predictions for the tests that read them but not how well they learnt."""
    import re

    from baselines.graspcaps.config import PRESETS

    text = (PRESETS / "tiny.toml").read_text()
    for key, value in (("stage1_epochs", 2), ("stage2_epochs", 1)):
        text, n = re.subn(rf"^{key} = \d+$", f"{key} = {value}", text, flags=re.M)
        assert n == 1, key
    preset = tmp_path_factory.mktemp("brief-preset") / "brief.toml"
    preset.write_text(text)
    return _Runs(tiny_dataset[0], tmp_path_factory, str(preset))
