"""A model's answers for the scenes of one split of a clutter file: the
scene-predictions.h5 layout (schema.SCENE_PREDICTION_GROUPS), its builder and its reader."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.data.h5io import (
    Arrays,
    checkpoint_attr,
    read_attrs,
    read_layout,
    read_scenes,
    write_layout,
)
from grasp_bench.data.schema import (
    SCENE_PREDICTION_GROUPS,
    SCENE_PREDICTIONS_FORMAT,
    SCENE_PREDICTIONS_SCHEMA_VERSION,
    SCENE_TASKS,
    check_arrays,
    check_attrs,
)
from grasp_bench.errors import GraspBenchError, SchemaError, SplitError


class ScenePredictionsBuilder:
    """Ranked grasps for every scene of ``split`` of a clutter ``dataset``, for ``task``
    "any" (lift any object) or "target" (lift an object of the scene's target class).
    ``scenes``: the rows to answer, each once with ``add``; ``targets``: each row's target
    class (what a model of the target task is told)."""

    def __init__(self, dataset: str | Path, split: str, model: str, task: str = "any",
                 checkpoint_sha256: str | None = None):
        from grasp_bench import __version__

        if task not in SCENE_TASKS:
            raise GraspBenchError(f"unknown task {task!r}; choose one of "
                                  f"{', '.join(SCENE_TASKS)}")
        if not isinstance(model, str) or not model.strip():
            raise GraspBenchError("a predictions file needs the model's name (a non-empty "
                                  "string)")
        self.dataset = Path(dataset)
        arrays, attrs = read_scenes(self.dataset, verify=True)
        splits = arrays["scenes"]["split"].astype(str)
        self.scenes: np.ndarray = np.flatnonzero(splits == split)
        if len(self.scenes) == 0:
            raise SplitError(f"{self.dataset}: no scenes in split {split!r}; it has "
                             f"{', '.join(sorted(set(splits.tolist())))}")
        self.targets = {int(r): int(arrays["scenes"]["target_class"][r]) for r in self.scenes}
        self.split, self.task = split, task
        self.attrs: dict[str, Any] = {
            "format": SCENE_PREDICTIONS_FORMAT,
            "schema_version": SCENE_PREDICTIONS_SCHEMA_VERSION,
            "dataset_name": attrs["dataset_name"], "dataset_version": attrs["dataset_version"],
            "dataset_content_hash": attrs["content_hash"], "split": split, "model": model,
            "grasp_bench_version": __version__, "task": task}
        self.attrs.update(checkpoint_attr(checkpoint_sha256))
        self._answers: dict[int, dict[str, np.ndarray]] = {}

    def add(self, scene_index: int, position: Any, quaternion: Any, width: Any,
            score: Any) -> None:
        """Answer scene ``scene_index`` with its k >= 1 grasps, best first: position (k, 3)
        m world frame, quaternion (k, 4) (w, x, y, z), width (k,) m, score (k,)."""
        r = int(scene_index)
        where = f"scene {r} of split {self.split}"
        if r not in self.targets:
            raise SplitError(f"{self.dataset}: scene {r} is not in split {self.split}; "
                             "answer the rows of ScenePredictionsBuilder.scenes")
        if r in self._answers:
            raise SplitError(f"{self.dataset}: {where} answered twice; add each scene once")
        k = len(np.atleast_1d(np.asarray(width)))
        values = {"position": position, "quaternion": quaternion, "width": width,
                  "score": score}
        fields = {f.name: f for f in SCENE_PREDICTION_GROUPS["grasps"]}
        for name, v in values.items():
            if np.shape(v) != (k, *fields[name].shape):
                raise SchemaError(f"{where}: {name} is shaped {np.shape(v)}, not "
                                  f"{(k, *fields[name].shape)} (k = {k} grasps, best first)")
        if k == 0:
            raise SchemaError(f"{where}: no grasps; every scene needs at least one")
        out = {n: np.array(v, dtype=fields[n].dtype) for n, v in values.items()}
        out["scene_index"] = np.full(k, r, np.int32)
        out["rank"] = np.arange(k, dtype=np.int16)
        self._answers[r] = out

    def write(self, out: str | Path) -> Path:
        """Write the file atomically; every scene of the split must be answered."""
        missing = [int(r) for r in self.scenes if int(r) not in self._answers]
        if missing:
            raise SplitError(f"{len(missing)} scenes of split {self.split} not answered (first "
                             f"{missing[:5]}); answer every row of "
                             "ScenePredictionsBuilder.scenes")
        rows = [self._answers[int(r)] for r in self.scenes]
        arrays: Arrays = {
            "scenes": {"scene_index": self.scenes.astype(np.int32)},
            "grasps": {f.name: np.concatenate([a[f.name] for a in rows])
                       for f in SCENE_PREDICTION_GROUPS["grasps"]}}
        check_arrays(arrays, SCENE_PREDICTION_GROUPS)
        check_attrs(self.attrs, predictions=True, fmt=SCENE_PREDICTIONS_FORMAT)
        return write_layout(out, arrays, self.attrs, SCENE_PREDICTION_GROUPS)


def read_scene_predictions(path: str | Path) -> tuple[Arrays, dict[str, Any]]:
    """A clutter predictions file, checked against its layout."""
    attrs = read_attrs(path)
    if attrs.get("format") != SCENE_PREDICTIONS_FORMAT:
        raise SchemaError(f"{path}: not a {SCENE_PREDICTIONS_FORMAT} file (format "
                          f"{attrs.get('format')!r}); write it with ScenePredictionsBuilder")
    return read_layout(path, SCENE_PREDICTION_GROUPS, SCENE_PREDICTIONS_FORMAT)
