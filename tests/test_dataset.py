"""The PyTorch Dataset over a generated file: shapes, normalisation, grasp targets, workers."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_bench.data.dataset import GraspDataset
from grasp_bench.data.h5io import read
from grasp_bench.errors import GraspBenchError


def test_items_are_normalised_clouds_with_targets(tiny_dataset):
    path, _ = tiny_dataset
    arrays, _ = read(path)
    train = GraspDataset(path, "train", as_torch=False)
    test = GraspDataset(path, "test", as_torch=False)
    assert len(train) == 16 and len(test) == 8
    item = train[0]
    assert item["points"].shape == (1024, 3) and item["points"].dtype == np.float32
    assert np.abs(item["points"]).max() == pytest.approx(1.0, abs=1e-5)
    assert item["points"][:, 2].min() >= 0
    labelled = GraspDataset(path, "train", grasping_only=True, as_torch=False)
    assert len(labelled) == 8
    kept = int(arrays["grasps"]["kept"].sum())
    assert sum(int(labelled[i]["labelled"].sum()) for i in range(len(labelled))) <= kept
    targets = [labelled[i] for i in range(len(labelled))]
    got = [t for t in targets if t["labelled"].any()]
    assert got, "the tiny set has kept grasps"
    q = got[0]["quaternion"][got[0]["labelled"]]
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-5) and (q[:, 0] >= 0).all()


def test_augmentation_and_torch_loader(tiny_dataset):
    torch = pytest.importorskip("torch")
    path, _ = tiny_dataset
    plain = GraspDataset(path, "train", as_torch=False)[1]
    aug = GraspDataset(path, "train", augment=True, seed=3, as_torch=False)[1]
    # A rotation about z keeps each point's height and radius; jitter is at most 0.005.
    assert np.abs(aug["points"][:, 2] - plain["points"][:, 2]).max() <= 0.005 + 1e-6
    r0 = np.linalg.norm(plain["points"][:, :2], axis=1)
    r1 = np.linalg.norm(aug["points"][:, :2], axis=1)
    assert np.abs(r0 - r1).max() <= 0.0075
    assert not np.allclose(aug["points"], plain["points"], atol=0.01)
    loader = torch.utils.data.DataLoader(GraspDataset(path, "train"), batch_size=4,
                                         num_workers=2)
    batch = next(iter(loader))
    assert batch["points"].shape == (4, 1024, 3) and batch["class_id"].dtype == torch.int64
    with pytest.raises(GraspBenchError, match="unknown split"):
        GraspDataset(path, "val")


def test_per_point_targets_rebuild_every_kept_grasp_and_the_oracle(tiny_dataset, tmp_path):
    """A per-point model that predicts quaternion, width and offset at a point places every
    kept label exactly, the fingertip grasps drawn back from their points included."""
    import h5py

    from grasp_bench.scoring.references import oracle_predictions
    from grasp_bench.transforms import quat_to_matrix

    path, _ = tiny_dataset
    arrays, _ = read(path)
    gr, cl = arrays["grasps"], arrays["clouds"]
    # Drawn back (fingertips on the table, > 0) or deeper than the point (a person's start
    # centred inside the object, < 0), never further than the pads reach.
    assert np.isfinite(gr["approach_offset"]).all()
    assert (np.abs(gr["approach_offset"][gr["kept"]]) <= 0.3).all()
    drawn = gr["kept"] & (gr["approach_offset"] > 1e-4)
    assert drawn.any(), "the tiny set has fingertip grasps drawn back from their points"
    ds = GraspDataset(path, "train", grasping_only=True, as_torch=False)
    oracle = oracle_predictions(path, "train", tmp_path / "oracle.h5")
    with h5py.File(oracle, "r") as f:
        top = {int(c): (f["grasps/position"][i], f["grasps/quaternion"][i], f["grasps/width"][i])
               for i, (c, rank) in enumerate(zip(f["grasps/cloud_index"][:], f["grasps/rank"][:],
                                                 strict=True)) if rank == 0}
    rebuilt_top = 0
    for i in range(len(ds)):
        item = ds[i]
        r = int(item["index"])
        world = item["points"].astype(np.float64) * float(cl["scale"][r]) + cl["centre"][r]
        x = quat_to_matrix(item["quaternion"].astype(np.float64))[:, :, 0]
        centre = world - item["offset"][:, None] * x
        s, n = int(cl["grasp_offset"][r]), int(cl["grasp_count"][r])
        rows = np.arange(s, s + n)
        for p in np.flatnonzero(item["labelled"]):
            at = rows[(gr["point_index"][rows] == p) & gr["kept"][rows]]
            best = at[np.argmin(gr["rank"][at])]
            assert np.abs(centre[p] - gr["position"][best]).max() < 1e-5
            assert np.allclose(item["quaternion"][p], gr["quaternion"][best])
            assert item["width"][p] == gr["width"][best]
        best = rows[np.argmin(gr["rank"][rows])]
        if gr["kept"][best]:  # the cloud's best label: rank 0, at its point
            p = int(gr["point_index"][best])
            pos, q, w = top[r]
            assert np.abs(centre[p] - pos).max() < 1e-5
            assert np.allclose(item["quaternion"][p], q, atol=1e-6) and item["width"][p] == w
            rebuilt_top += 1
    assert rebuilt_top >= 4
