"""A PyTorch ``Dataset`` over a grasp_bench HDF5 file (torch is imported lazily).

Each item is one cloud: the normalised 1024 points (x, y centred, z kept, divided by the
recorded scale), its class id, and for clouds of the grasping set the per-point grasp targets
of the thesis: for every point a grasp was annealed on, its fitness, and where that grasp was
kept, its quaternion, width and approach offset (the best grasp wins where several share a
point), with masks. The offset is in metres, not normalised: the grasp centre is the point
drawn back by it along the grasp's x axis (non-zero for fingertip-on-table grasps only), so
the three per-point targets place every kept grasp exactly. Each DataLoader worker opens its
own read-only HDF5 handle.

The thesis' augmentation (``augment=True``): a random rotation about the vertical axis and
Gaussian jitter of sigma 0.005 clipped to +-0.005 after normalisation (its §4.4).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.data.h5io import read_attrs, verified
from grasp_bench.errors import GraspBenchError
from grasp_bench.transforms import canonical, quat_multiply

SPLITS = ("train", "test", "novel")


class GraspDataset:
    """Clouds of one split of a dataset file, as (points, class, grasp targets) items.

    ``split`` is train, test or novel; ``grasping_only`` keeps the labelled clouds only.
    Items are dicts of numpy arrays (or torch tensors with ``as_torch=True``):
    ``points`` (1024, 3) float32 normalised, ``class_id`` int64, ``quaternion`` (1024, 4),
    ``width`` (1024,), ``offset`` (1024,) (m: the grasp centre is the world point minus
    offset times the grasp's x axis), ``fitness`` (1024,) (of the best grasp annealed on each
    point), ``annealed`` (1024,) bool (a grasp was annealed there), ``labelled`` (1024,) bool
    (a kept grasp: quaternion, width and offset are its), ``index`` the cloud row.

    ``attrs`` holds the file's root attributes (name, version, ``content_hash``, ...);
    ``world_cloud(i)`` gives item i's cloud as captured, in the world frame, where grasps
    are answered.
    """

    def __init__(self, path: str | Path, split: str = "train", *, grasping_only: bool = False,
                 augment: bool = False, seed: int = 0, as_torch: bool = True):
        import h5py

        if split not in SPLITS:
            raise GraspBenchError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        self.path = Path(path)
        if not self.path.is_file():
            raise GraspBenchError(f"{self.path}: no such dataset file")
        verified(self.path)  # its layout checked and its content hash recomputed, once
        self.attrs: dict[str, Any] = read_attrs(self.path)
        with h5py.File(self.path, "r") as f:
            splits = f["clouds/split"][()].astype(str)
            keep = splits == split
            if grasping_only:
                keep &= f["clouds/grasping"][()]
            self.rows = np.flatnonzero(keep)
        self.augment = augment
        self.as_torch = as_torch
        self.rng = np.random.default_rng(seed)
        self._file: Any = None

    def __len__(self) -> int:
        return len(self.rows)

    def _h5(self) -> Any:
        if self._file is None:  # opened lazily: one handle in each DataLoader worker
            import h5py

            self._file = h5py.File(self.path, "r")
        return self._file

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_file"] = None
        return state

    def world_cloud(self, i: int) -> dict[str, Any]:
        """Item ``i``'s cloud as captured: ``points`` and ``normals`` (1024, 3) float64, world
        frame (metres; z up, the table at z = 0), and its normalisation, ``centre`` (3,)
        float64 and ``scale`` float (normalised = (points - centre) / scale), ``index`` the
        cloud row."""
        f = self._h5()
        r = int(self.rows[i])
        return {"points": f["clouds/points"][r].astype(np.float64),
                "normals": f["clouds/normals"][r].astype(np.float64),
                "centre": f["clouds/centre"][r].astype(np.float64),
                "scale": float(f["clouds/scale"][r]), "index": r}

    def __getitem__(self, i: int) -> dict[str, Any]:
        f = self._h5()
        r = int(self.rows[i])
        pts = f["clouds/points"][r].astype(np.float64)
        centre = f["clouds/centre"][r].astype(np.float64)
        scale = float(f["clouds/scale"][r])
        x = (pts - centre) / scale
        n = int(f["clouds/grasp_count"][r])
        s = int(f["clouds/grasp_offset"][r])
        targets = point_targets(len(x), {k: f[f"grasps/{k}"][s:s + n] for k in TARGET_FIELDS})
        if self.augment:
            x, targets["quaternion"] = augmented(x, targets["quaternion"], self.rng)
        item = {"points": x.astype(np.float32), "class_id": np.int64(f["clouds/class_id"][r]),
                **targets, "index": np.int64(r)}
        return as_tensors(item) if self.as_torch else item


#: The grasp fields the per-point targets come from.
TARGET_FIELDS = ("point_index", "quaternion", "width", "approach_offset", "fitness", "kept",
                 "rank")


def point_targets(n_points: int, g: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The per-point grasp targets of one cloud from its grasps (TARGET_FIELDS): for every
    point a grasp was annealed on, its fitness, and where that grasp was kept, its
    quaternion, width and approach offset; the best (rank 0: physics' pick,
    data/assemble.label_order) wins where several share a point."""
    quat = np.zeros((n_points, 4), np.float32)
    quat[:, 0] = 1.0
    width = np.zeros(n_points, np.float32)
    offset = np.zeros(n_points, np.float32)
    fitness = np.zeros(n_points, np.float32)
    labelled = np.zeros(n_points, bool)
    annealed = np.zeros(n_points, bool)
    for k in np.argsort(-np.asarray(g["rank"], np.int64), kind="stable"):  # the best last
        p = int(g["point_index"][k])
        fitness[p], annealed[p] = g["fitness"][k], True
        if g["kept"][k]:
            quat[p], width[p], labelled[p] = g["quaternion"][k], g["width"][k], True
            offset[p] = g["approach_offset"][k]
    return {"quaternion": quat, "width": width, "offset": offset, "fitness": fitness,
            "labelled": labelled, "annealed": annealed}


def augmented(x: np.ndarray, quat: np.ndarray, rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray]:
    """The thesis' augmentation of a normalised cloud and its grasp rotations: a random turn
    about the vertical and jitter of sigma 0.005 clipped to +-0.005."""
    a = rng.uniform(0, 2 * np.pi)
    c, s_ = np.cos(a), np.sin(a)
    rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    x = x @ rot.T + np.clip(rng.normal(0, 0.005, x.shape), -0.005, 0.005)
    # Rotate the grasp frames with the cloud: q' = q_z(a) * q.
    qz = np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])
    return x, canonical(quat_multiply(qz, quat)).astype(np.float32)


def as_tensors(item: dict[str, Any]) -> dict[str, Any]:
    import torch

    return {k: torch.as_tensor(v) for k, v in item.items()}
