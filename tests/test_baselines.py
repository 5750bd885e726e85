"""The reference baselines: exact fast EdgeConv, training that learns, valid predictions,
checkpoints that refuse another dataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from baselines.graspcaps.edgeconv import EdgeConv  # noqa: E402
from baselines.graspcaps.loss import symmetric_rotation_loss  # noqa: E402
from baselines.graspcaps.train import load_checkpoint, run  # noqa: E402
from grasp_bench.data.h5io import read, read_predictions, write  # noqa: E402
from grasp_bench.errors import GraspBenchError  # noqa: E402


@pytest.mark.parametrize("train", [True, False])
@pytest.mark.parametrize("channels", [3, 16])  # 3: the first layer (k-d tree neighbours)
def test_fast_edgeconv_is_the_reference(train, channels):
    torch.manual_seed(0)
    layer = EdgeConv(channels, 32, 10).double()
    with torch.no_grad():  # batch norm with negative scales and real statistics
        layer.bn.weight.uniform_(-1, 1)
        layer.bn.bias.normal_()
        layer.bn.running_mean.normal_()
        layer.bn.running_var.uniform_(0.5, 2)
    layer.train(train)
    x = torch.randn(3, channels, 200, dtype=torch.float64)
    assert torch.allclose(layer.reference(x), layer.fast_forward(x), atol=1e-12, rtol=0)


def test_rotation_loss_treats_the_flipped_grasp_as_equal():
    q = torch.nn.functional.normalize(torch.randn(5, 4, dtype=torch.float64), dim=-1)
    w, x, y, z = q.unbind(-1)
    flipped = torch.stack([-x, w, z, -y], -1)  # q * (0, 1, 0, 0): turned by pi about x
    assert torch.allclose(symmetric_rotation_loss(flipped, q), torch.zeros(5, dtype=q.dtype),
                          atol=1e-12)
    assert (symmetric_rotation_loss(torch.roll(q, 1, 0), q) > 0).any()


@pytest.mark.heavy  # three models trained on the full `tiny` preset: about 2 minutes
@pytest.mark.parametrize("model", ["graspcaps", "ablated", "graspcaps-pointwise"])
def test_tiny_training_learns_and_predicts(trained, tiny_dataset, model):
    r = trained[model]
    losses = r["stage1_loss"]
    assert losses[-1] < 0.8 * losses[0]
    # 16 train clouds of 8 classes: chance is 2 in 16; both networks separate them.
    assert r["classification_accuracy"] >= 0.5
    arrays, attrs = read_predictions(r["predictions"])
    _, dattrs = read(tiny_dataset[0])
    assert attrs["dataset_content_hash"] == dattrs["content_hash"]
    assert len(arrays["clouds"]["cloud_index"]) == 16
    assert (arrays["grasps"]["rank"] == 0).sum() == 16
    q = arrays["grasps"]["quaternion"]
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-5) and (q[:, 0] >= 0).all()
    # Learning curves beside the checkpoint: one row an epoch of both stages, the training
    # terms and the held-out clouds' terms and accuracy; and their picture.
    import json
    from pathlib import Path

    from PIL import Image

    ckpt = Path(r["checkpoint"])
    curves = json.loads(ckpt.with_name(ckpt.stem + ".curves.json").read_text())
    assert len(curves) == len(r["stage1_loss"]) + len(r["stage2_loss"])
    assert [c["train"]["loss"] for c in curves] == pytest.approx(
        r["stage1_loss"] + r["stage2_loss"])
    assert all(0 <= c["held_out"]["accuracy"] <= 1 and c["held_out"]["loss"] > 0
               and 0 <= c["held_out"]["rotation_deg"] <= 180 for c in curves)
    assert Image.open(r["curves_png"]).size[0] > 500


def test_checkpoint_reloads_and_refuses_another_dataset(briefly_trained, tiny_dataset,
                                                        tmp_path):
    path, _ = tiny_dataset
    first = briefly_trained["graspcaps"]
    again = run("graspcaps", briefly_trained.preset, path, tmp_path,
                checkpoint=first["checkpoint"], split="train")
    assert again["classification_accuracy"] == first["classification_accuracy"]
    ckpt = first["checkpoint"]
    arrays, attrs = read(path)
    arrays["clouds"]["points"][0, 0, 0] += 0.001  # another dataset version
    other = write(tmp_path / "other.h5", arrays, {k: v for k, v in attrs.items()
                                                  if k != "content_hash"})
    with pytest.raises(GraspBenchError, match="--force"):
        load_checkpoint(ckpt, other)
    _, meta = load_checkpoint(ckpt, other, force=True)
    assert meta["dataset_content_hash"] == attrs["content_hash"]


def test_a_file_that_is_not_a_checkpoint_is_one_line(briefly_trained, tiny_dataset, tmp_path):
    """Garbage, an empty file, a pickle of something else, a torch file without our metadata
    and a checkpoint whose network settings this version lacks: each refused in one line,
    exit 2, naming what the file is not."""
    import pickle

    from click.testing import CliRunner

    from grasp_bench.cli import main

    cases = {"garbage.pt": bytes(range(256)) * 3, "empty.pt": b"",
             "list.pt": pickle.dumps([1, 2, 3])}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    blob = torch.load(briefly_trained["graspcaps"]["checkpoint"], weights_only=True)
    blob["meta"]["net"]["wings"] = 2
    torch.save(blob, tmp_path / "future.pt")
    # Odd network settings, and a weight that is not a number: refused before predicting.
    for name, change in (("k0.pt", {"k": 0}), ("keight.pt", {"k": "eight"}),
                         ("heads.pt", {"head_hidden": [64]})):
        odd = torch.load(briefly_trained["graspcaps"]["checkpoint"], weights_only=True)
        odd["meta"]["net"].update(change)
        torch.save(odd, tmp_path / name)
    nan = torch.load(briefly_trained["graspcaps"]["checkpoint"], weights_only=True)
    first = next(k for k, v in nan["state_dict"].items() if v.is_floating_point())
    nan["state_dict"][first] = torch.full_like(nan["state_dict"][first], float("nan"))
    torch.save(nan, tmp_path / "nan.pt")
    import shutil

    shutil.copyfile(briefly_trained["graspcaps-pointwise"]["checkpoint"], tmp_path / "pointwise.pt")
    expect = {"garbage.pt": "not a checkpoint", "empty.pt": "not a checkpoint",
              "list.pt": "not a checkpoint", "other.pt": "not a grasp_bench checkpoint",
              "future.pt": "network settings", "/dev/null": "not a checkpoint",
              "k0.pt": "setting k = 0", "keight.pt": "setting k = 'eight'",
              "heads.pt": "head_hidden", "nan.pt": "NaN or infinity",
              "pointwise.pt": "holds graspcaps-pointwise, not graspcaps"}
    for name, text in expect.items():
        r = CliRunner().invoke(main, ["baseline", "graspcaps", "--dataset",
                                      str(tiny_dataset[0]), "--checkpoint",
                                      str(tmp_path / name), "--out-dir", str(tmp_path / "o")])
        assert r.exit_code == 2, (name, r.output)
        assert text in r.output and "Traceback" not in r.output, (name, r.output)
        assert len(r.output.strip().splitlines()) == 1, (name, r.output)


def test_baseline_cli_lists_what_is_installed(tiny_dataset):
    from click.testing import CliRunner

    from grasp_bench.cli import main

    r = CliRunner().invoke(main, ["baseline", "nope", "--dataset", str(tiny_dataset[0])])
    assert r.exit_code == 2 and ("installed: ablated, ablated-pointwise, graspcaps, "
                                 "graspcaps-pointwise") in r.output


@pytest.mark.parametrize("capsules", [True, False])
def test_pointwise_heads_follow_the_points_and_the_thesis_heads_do_not(capsules):
    """Permuting a cloud's points permutes the per-point network's outputs (the grasp at a
    point belongs to the point); the thesis' global heads tie output i to index i."""
    from baselines.graspcaps.model import GraspNet, NetConfig

    torch.manual_seed(0)
    cfg = NetConfig(points=64, k=8, channels=(8, 8, 16, 16), emb=32, fc=16, class_dim=8,
                    head_hidden=(16, 32))
    x = torch.randn(2, 64, 3, dtype=torch.float64)
    perm = torch.randperm(64)
    for pointwise in (True, False):
        net = GraspNet(cfg, capsules=capsules, pointwise=pointwise).double().eval()
        a, b = net(x), net(x[:, perm])
        assert torch.allclose(a["class_scores"], b["class_scores"], atol=1e-9)
        # The votes' shortcut gives the forward pass' class scores.
        assert torch.allclose(net.classify(x), a["class_scores"], atol=1e-12)
        follows = all(torch.allclose(a[k][:, perm], b[k], atol=1e-9)
                      for k in ("quaternion", "quality", "width", "offset"))
        assert follows == pointwise
        assert a["offset"].shape == (2, 64) and a["quaternion"].shape == (2, 64, 4)


def test_predicted_grasps_are_placed_by_the_predicted_offset(briefly_trained, tiny_dataset):
    """position = point - offset * approach, then centred across the closing axis (the
    selection): each grasp centre lies in the plane of its approach and closing axes through
    the cloud point it was predicted at (found by its quaternion among the per-point ones)."""
    from grasp_bench.transforms import quat_to_matrix

    arrays, _ = read_predictions(briefly_trained["graspcaps-pointwise"]["predictions"])
    data, _ = read(tiny_dataset[0])
    g, rows = arrays["grasps"], arrays["clouds"]
    frames = quat_to_matrix(g["quaternion"].astype(np.float64))
    for pos, q, rot, c in zip(g["position"].astype(np.float64), g["quaternion"], frames,
                              g["cloud_index"], strict=True):
        pts = data["clouds"]["points"][c].astype(np.float64)
        per_point = rows["point_quaternion"][np.flatnonzero(rows["cloud_index"] == c)[0]]
        source = np.flatnonzero(np.abs(per_point @ q) > 1 - 1e-6)
        assert len(source) >= 1
        off_plane = np.abs((pts[source] - pos) @ rot[:, 2])
        assert off_plane.min() < 1e-5


def test_the_robot_skips_grasps_under_the_table_or_inside_the_cloud():
    from baselines.graspcaps.selection import feasible
    from grasp_bench.simulation.gripper import GripperConfig

    g = GripperConfig()
    # A 4 cm cube of points on the table, and grasps straight down (x = -z, closing along y).
    rng = np.random.default_rng(0)
    cube = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], (500, 3))
    from grasp_bench.transforms import matrix_to_quat, quat_to_matrix

    # Approach x = -z, closing y = +y.
    down = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))[None]
    assert np.allclose(quat_to_matrix(down)[0][:, 0], [0, 0, -1])
    clear = np.array([[0.0, 0.0, g.pad_length / 2 + 0.01]])  # pads around the cube, above
    below = np.array([[0.0, 0.0, g.pad_length / 2 - 0.01]])  # fingertips 1 cm under the table
    narrow = np.array([0.02])  # fingers 2 cm apart: inside a 4 cm cube
    assert feasible(cube, clear, down, np.array([0.08])).tolist() == [True]
    assert feasible(cube, below, down, np.array([0.08])).tolist() == [False]
    assert feasible(cube, clear, down, narrow).tolist() == [False]


def test_the_robot_opens_for_what_it_sees_and_keeps_its_approach_clear():
    from baselines.graspcaps.selection import centred, feasible, select
    from grasp_bench.labelling.starts import WIDTH_MARGIN
    from grasp_bench.simulation.gripper import GripperConfig
    from grasp_bench.transforms import matrix_to_quat

    g = GripperConfig()
    rng = np.random.default_rng(1)
    # A box 6 cm across y, 3 cm along x, 5 cm tall; grasps straight down closing along y.
    box = rng.uniform([-0.015, -0.03, 0.0], [0.015, 0.03, 0.05], (800, 3))
    down = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))[None]
    at = np.array([[0.0, 0.0, g.pad_length / 2 + 0.02]])
    # Predicted 2 cm: opened to the box's 6 cm across the fingers plus the margin.
    c, w = centred(box, at, down, np.array([0.02]))
    assert 0.06 + WIDTH_MARGIN - 0.003 < w[0] <= 0.06 + WIDTH_MARGIN
    assert np.abs(c - at).max() < 0.002  # already in the middle
    assert feasible(box, at, down, np.array([0.02])).tolist() == [False]
    assert feasible(box, at, down, w).tolist() == [True]
    # 2 cm off centre across the closing axis: moved back to the middle, the same opening.
    off = at + np.array([0.0, 0.02, 0.0])
    c2, w2 = centred(box, off, down, np.array([0.02]))
    assert np.abs(c2 - c).max() < 1e-9 and w2[0] == pytest.approx(w[0])
    # A wider prediction is kept; nothing opens past the stroke, and a cloud wider than the
    # stroke does not move the grasp.
    assert centred(box, at, down, np.array([0.12]))[1][0] == pytest.approx(0.12)
    wide = box * np.array([1.0, 3.0, 1.0])  # 18 cm across
    c3, w3 = centred(wide, off, down, np.array([0.02]))
    assert w3[0] == pytest.approx(g.max_width) and np.allclose(c3, off)
    # Approaching sideways along +y through the box: the fingers' and palm's path crosses the
    # cloud on the way in (the grasp pose alone is clear: it is past the box).
    side = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))[None]
    past = np.array([[0.0, 0.03 + g.pad_length / 2 + g.finger_back + 0.11, 0.04]])
    assert feasible(box, past, side, np.array([0.1]), open_margin=0.0).tolist() == [False]
    at_once = GripperConfig(pregrasp_offset=0.0)  # no approach: only the pose is checked
    assert feasible(box, past, side, np.array([0.1]), gripper=at_once).tolist() == [True]
    # A side grasp whose pre-grasp, opened wider, would put a finger under the table.
    tall = np.array([[0.0, -0.2, 0.0605]])
    side_z = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))[None]
    far = np.full((1, 3), 5.0)  # no cloud near it
    assert feasible(far, tall, side_z, np.array([0.10]), open_margin=0.0).tolist() == [True]
    assert feasible(far, tall, side_z, np.array([0.10]), open_margin=0.02).tolist() == [False]
    # select: the feasible candidate first, the opening per candidate.
    chosen, centre, opening, skipped = select(box, np.concatenate([past, at]),
                                              np.concatenate([side, down]),
                                              np.array([0.1, 0.02]), 2)
    assert chosen.tolist() == [1, 0] and skipped == 1 and opening[1] == pytest.approx(w[0])
    # Neither is lifted (both clear the table); the box's is centred to within its sampling.
    assert np.abs(centre - np.concatenate([past, at])).max() < 0.002


def test_the_robot_lifts_a_grasp_whose_fingertips_would_end_in_the_table():
    from baselines.graspcaps.selection import MAX_LIFT, TIP_HEIGHT, feasible, lifted, select
    from grasp_bench.simulation.gripper import GripperConfig
    from grasp_bench.transforms import matrix_to_quat

    g = GripperConfig()
    rng = np.random.default_rng(2)
    # A washer-thin plate, 3 mm tall, 5 cm across; straight down with the pad centre placed
    # so that the fingertips end 3.5 mm under the table.
    plate = rng.uniform([-0.025, -0.025, 0.0], [0.025, 0.025, 0.003], (600, 3))
    down = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))[None]
    deep = np.array([[0.0, 0.0, g.pad_length / 2 - 0.0035]])
    assert feasible(plate, deep, down, np.array([0.08])).tolist() == [False]
    up = lifted(deep, down, np.array([0.08]))
    assert up[0, 2] - deep[0, 2] == pytest.approx(0.0035 + TIP_HEIGHT)
    assert feasible(plate, up, down, np.array([0.08])).tolist() == [True]
    assert select(plate, deep, down, np.array([0.08]), 1)[3] == 0  # chosen, not skipped
    # Never more than MAX_LIFT; a side grasp is not lifted.
    sunk = deep - [0.0, 0.0, 0.05]
    assert lifted(sunk, down, np.array([0.08]))[0, 2] == pytest.approx(sunk[0, 2] + MAX_LIFT)
    side = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))[None]
    low = np.array([[0.0, 0.0, 0.01]])
    assert np.allclose(lifted(low, side, np.array([0.08])), low)


def test_the_guarded_move_down_takes_only_shallow_grasps_from_above_to_the_table():
    from baselines.graspcaps.selection import TIP_HEIGHT, lifted, select
    from grasp_bench.simulation.gripper import GripperConfig
    from grasp_bench.transforms import matrix_to_quat

    g = GripperConfig()
    down = matrix_to_quat(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))[None]
    w = np.array([0.08])
    # Fingertips 4.6 mm above the table (a knife's pads closing over it): off by default,
    # taken down to TIP_HEIGHT with a 1 cm drop, left alone when 2 cm above.
    shallow = np.array([[0.0, 0.0, g.pad_length / 2 + 0.0046]])
    assert np.allclose(lifted(shallow, down, w), shallow)
    low = lifted(shallow, down, w, drop=0.01)
    assert low[0, 2] - shallow[0, 2] == pytest.approx(TIP_HEIGHT - 0.0046)
    high = shallow + np.array([0.0, 0.0, 0.02])
    assert np.allclose(lifted(high, down, w, drop=0.01), high)
    knife = np.random.default_rng(3).uniform([-0.1, -0.005, 0.0], [0.1, 0.005, 0.003], (400, 3))
    centre = select(knife, shallow, down, w, 1, drop=0.01)[1]
    assert centre[0, 2] == pytest.approx(low[0, 2])


def test_the_centre_preference_reorders_toward_the_centroid_and_is_off_by_default():
    from baselines.graspcaps.selection import preference
    from baselines.graspcaps.train import load_preset

    # A 30 cm handle along x: equal predicted fitness everywhere, but the labels' factor 1
    # (radius capped at 0.10 m) falls to 0 from 10 cm out.
    pts = np.column_stack([np.linspace(-0.15, 0.15, 31), np.zeros(31), np.full(31, 0.02)])
    fit = np.full(31, 0.8)
    assert preference(pts, fit) is fit
    pref = preference(pts, fit, 1.0)
    assert np.argmax(pref) == 15 and pref[15] == pytest.approx(0.8)
    assert (pref[np.abs(pts[:, 0]) >= 0.10] < 1e-12).all()
    # A point a little better at the handle's end loses to the centre; squared, more so.
    fit[0] = 0.9
    assert np.argmax(preference(pts, fit, 1.0)) == 15
    assert preference(pts, fit, 2.0)[10] < preference(pts, fit, 1.0)[10]
    assert all(load_preset(n).centre_weight == 0 for n in ("tiny", "cpu-small", "cpu", "thesis"))


def test_select_replaces_only_selection_settings_with_one_line_errors(briefly_trained,
                                                                      tiny_dataset, tmp_path):
    from click.testing import CliRunner

    from grasp_bench.cli import main

    ckpt = briefly_trained["graspcaps-pointwise"]["checkpoint"]
    base = ["baseline", "graspcaps-pointwise", "--dataset", str(tiny_dataset[0]), "--checkpoint",
            ckpt, "--out-dir", str(tmp_path), "--split", "test"]
    for bad, says in ((["--select", "lr=0.1"], "not a selection setting"),
                      (["--select", "centre_weight=much"], "expected float in 0..100"),
                      (["--select", "top_k=0"], "expected int in 1..100000"),
                      (["--select", "predicted_width=0"], "expected true or false"),
                      (["--select", "tip_drop"], "expected KEY=VALUE")):
        r = CliRunner().invoke(main, [*base, *bad])
        assert r.exit_code == 2 and says in r.output and len(r.output.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())
    r = CliRunner().invoke(main, [*base, "--select", "tip_drop=0", "--select", "centre_weight=1"])
    assert r.exit_code == 0, r.output
    report = json.loads(r.output)
    assert report["selection"] == {"candidates": 64, "top_k": 5, "tip_drop": 0.0,
                                   "centre_weight": 1.0, "predicted_width": True,
                                   "target_points": 32}
    # Without the predicted width the gripper opens for what the cloud shows, never wider.
    widths = {}
    for flag in ("true", "false"):
        r = CliRunner().invoke(main, [*base, "--select", f"predicted_width={flag}"])
        assert r.exit_code == 0, r.output
        grasps = read_predictions(json.loads(r.output)["predictions"])[0]["grasps"]
        widths[flag] = grasps["width"][grasps["rank"] == 0].astype(float)
    assert (widths["false"] <= widths["true"] + 1e-9).all()
    assert (widths["false"] < widths["true"] - 1e-3).any()


@pytest.mark.parametrize("model", ["graspcaps", "graspcaps-pointwise"])
def test_the_thesis_preset_takes_a_step_of_each_stage_at_full_width(tiny_dataset, model):
    """The GPU preset is known to work before anyone spends a GPU on it: at the thesis' full
    widths, one Adam step of stage 1 (everything) and one of stage 2 (features and capsules
    frozen) on a batch of 2 clouds, on CPU; the loss is finite and the right parameters move."""
    from baselines.graspcaps.loss import total_loss
    from baselines.graspcaps.train import load_preset, net_for
    from grasp_bench.data.dataset import GraspDataset

    cfg = load_preset("thesis")
    assert cfg.net.emb == 1024 and cfg.net.k == 20 and cfg.net.channels == (64, 64, 128, 256)
    torch.manual_seed(0)
    net = net_for(model, cfg.net)
    ds = GraspDataset(tiny_dataset[0], "train", grasping_only=True)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=2)))
    kept: list[torch.Tensor] = []
    for stage in (1, 2):
        if stage == 2:
            for m in (net.features, net.caps):
                m.eval()
                for p in m.parameters():
                    p.requires_grad_(False)
            kept = [p.detach().clone() for p in net.features.parameters()]
        params = [p for p in net.parameters() if p.requires_grad]
        before = [p.detach().clone() for p in params]
        opt = torch.optim.Adam(params, lr=cfg.lr)
        loss = total_loss(net(batch["points"], batch["class_id"]), batch, True)["loss"]
        assert torch.isfinite(loss)
        opt.zero_grad()
        loss.backward()
        opt.step()
        assert any(not torch.equal(a, p) for a, p in zip(before, params, strict=True))
    # Stage 2 moved the heads only.
    assert all(torch.equal(a, p) for a, p in zip(kept, net.features.parameters(), strict=True))


def test_canonical_yaw_turns_the_outputs_with_the_cloud():
    """With ``canonical_yaw`` the network reads the cloud in its principal-axes frame: a
    cloud turned about z gives the same qualities, widths and offsets, and its rotations
    (and reconstruction) turned by the same angle."""
    from baselines.graspcaps.model import (
        GraspNet,
        NetConfig,
        quat_turn_about_z,
        turn_about_z,
        yaw_frame,
    )
    from grasp_bench.transforms import quat_to_matrix

    torch.manual_seed(0)
    cfg = NetConfig(points=64, k=8, channels=(8, 8, 16, 16), emb=32, fc=16, class_dim=8,
                    head_hidden=(16, 32), canonical_yaw=True)
    # An elongated cloud whose long axis lies 30 degrees from x.
    x = torch.randn(1, 64, 3, dtype=torch.float64) * torch.tensor([0.6, 0.15, 0.1],
                                                                  dtype=torch.float64)
    x = turn_about_z(x, torch.tensor([0.5236], dtype=torch.float64))
    assert float(yaw_frame(x)[0]) == pytest.approx(0.5236, abs=0.1)
    turn = torch.tensor([0.4], dtype=torch.float64)
    for pointwise in (True, False):
        net = GraspNet(cfg, pointwise=pointwise).double().eval()
        a, b = net(x), net(turn_about_z(x, turn))
        for key in ("class_scores", "quality", "width", "offset"):
            assert torch.allclose(a[key], b[key], atol=1e-9), key
        assert torch.allclose(b["recon"], turn_about_z(a["recon"], turn), atol=1e-9)
        turned = quat_turn_about_z(a["quaternion"], turn)
        assert torch.allclose(b["quaternion"], turned, atol=1e-9)
    # quat_turn_about_z is the world turn: its matrices are Rz @ R.
    rz = np.array([[np.cos(0.4), -np.sin(0.4), 0], [np.sin(0.4), np.cos(0.4), 0], [0, 0, 1]])
    q = a["quaternion"][0, :5].detach().numpy()
    assert np.allclose(quat_to_matrix(turned[0, :5].detach().numpy()), rz @ quat_to_matrix(q),
                       atol=1e-9)
    # Without it the network's rotations do not turn with the cloud.
    plain = GraspNet(NetConfig(**{**cfg.__dict__, "canonical_yaw": False}),
                     pointwise=True).double().eval()
    assert not torch.allclose(plain(turn_about_z(x, turn))["quaternion"],
                              quat_turn_about_z(plain(x)["quaternion"], turn), atol=1e-3)


def test_the_width_unit_scales_only_the_width_term():
    """A 2 cm width error measured in millimetres weighs what the loss says (0.001 x 20^2 x
    fitness), in metres next to nothing; no other term moves."""
    from baselines.graspcaps.loss import WIDTH_WEIGHT, total_loss

    q = torch.tensor([[[1.0, 0.0, 0.0, 0.0]] * 4])
    out = {"class_scores": torch.tensor([[0.9] + [0.0] * 7]), "recon": torch.zeros(1, 4, 3),
           "quaternion": q, "quality": torch.full((1, 4), 0.5),
           "width": torch.full((1, 4), 0.08), "offset": torch.zeros(1, 4)}
    batch = {"class_id": torch.tensor([0]), "points": torch.zeros(1, 4, 3), "quaternion": q,
             "width": torch.full((1, 4), 0.06), "offset": torch.zeros(1, 4),
             "fitness": torch.full((1, 4), 0.5), "annealed": torch.ones(1, 4, dtype=bool),
             "labelled": torch.ones(1, 4, dtype=bool)}
    metres = total_loss(out, batch, True)
    mm = total_loss(out, batch, True, width_unit=0.001)
    assert float(mm["grasp"]) == pytest.approx(0.5 * WIDTH_WEIGHT * 20.0**2, rel=1e-4)
    assert float(metres["grasp"]) == pytest.approx(0.5 * WIDTH_WEIGHT * 0.02**2, rel=1e-4)
    for k in ("class", "recon", "quality"):
        assert float(mm[k]) == float(metres[k])


def test_a_per_point_network_trains_on_clutter_scenes_and_plays_in_the_loop(
        clutter_tiny_dataset, tmp_path):
    """graspcaps-pointwise on clutter-tiny's train scenes (each point's class, one stage):
    the checkpoint plays the loop through the grasp_bench.policies entry point, and on the
    target task grasps only points it calls the target's class."""
    import dataclasses

    from baselines.graspcaps.scenes import load_scene_checkpoint, scene_grasps
    from grasp_bench.loop.protocol import load_loop_config, run_round
    from grasp_bench.loop.registry import load_policy
    from grasp_bench.objects.catalogue import Catalogue

    path, _ = clutter_tiny_dataset
    r = _cli("baseline", "graspcaps-pointwise", "--preset", "clutter-tiny", "--dataset",
             str(path), "--out-dir", str(tmp_path))
    assert r.exit_code == 0, r.output
    done = json.loads(r.output)
    assert done["train_scenes"] == 4 and np.isfinite(done["last_epoch"]["loss"])
    # its single-shot predictions score like any clutter predictions
    for task in ("any", "target"):
        r = _cli("score", done["predictions"][task], "--dataset", str(path), "--json")
        assert r.exit_code == 0, r.output
        assert json.loads(r.output)["model"] == "graspcaps-pointwise"
    ckpt = done["checkpoint"]
    net, cfg, meta = load_scene_checkpoint(ckpt)
    assert net.cfg.segment and meta["model"] == "graspcaps-pointwise"
    policy = load_policy("graspcaps-pointwise", {"checkpoint": ckpt})
    cfg_loop = dataclasses.replace(load_loop_config("default"), objects=2, rounds=1,
                                   seeds=(0,))
    rec = run_round(Catalogue.load(), policy, cfg_loop, 0, 0)
    assert rec["end"] in {"clear", "failures", "no grasp", "no points", "attempts"}
    # On the target task, only points it calls that class are candidates.
    import torch

    from grasp_bench.api import SceneDataset

    cloud = SceneDataset(path, "test", as_torch=False).world_cloud(0)["points"]
    x = torch.as_tensor(normalise_points(cloud)[None])
    with torch.no_grad():
        labels = net(x)["point_class"][0].argmax(dim=1).numpy()
    # (a class no point is called: test_the_target_task_falls_back_to_the_likeliest_points)
    present = sorted(c for c in set(labels.tolist()) if c < 8)
    assert present, "a trained network calls some point an object"
    g = scene_grasps(net, cfg, cloud, target_class=present[0])
    assert 0 < len(g) <= cfg.top_k
    # the wrong network, a preset without a per-point class, a non-checkpoint: one line each
    r = _cli("declutter", "ablated-pointwise", "--option", f"checkpoint={ckpt}", "--rounds",
             "1", "--seeds", "0", "--out", str(tmp_path / "x.json"))
    assert r.exit_code == 2 and "holds graspcaps-pointwise" in r.output
    r = _cli("baseline", "graspcaps-pointwise", "--preset", "tiny", "--dataset", str(path),
             "--out-dir", str(tmp_path))
    assert r.exit_code == 2 and "segment = true" in r.output
    r = _cli("baseline", "graspcaps", "--preset", "clutter-tiny", "--dataset", str(path),
             "--out-dir", str(tmp_path))
    assert r.exit_code == 2 and "does not train on clutter scenes" in r.output


def normalise_points(points):
    from grasp_bench.api import normalise

    return normalise(points)[0].astype(np.float32)


def _cli(*args):
    from click.testing import CliRunner

    from grasp_bench.cli import main

    return CliRunner().invoke(main, list(args))


def test_every_shipped_preset_loads_and_a_clutter_one_reads_the_scene_capture():
    """A preset that does not load would fail only when someone trains with it; a clutter
    preset must read as many points as the loop's scene capture gives (scenes._check)."""
    from baselines.graspcaps.config import PRESETS, load_preset
    from grasp_bench.sensing.scene_capture import load_scene_capture_config

    points = load_scene_capture_config("default").preprocess.n_points
    names = sorted(p.stem for p in PRESETS.glob("*.toml"))
    assert {"clutter-cpu", "clutter-tiny", "cpu", "thesis"} <= set(names)
    for name in names:
        cfg = load_preset(name)
        assert cfg.net.segment == name.startswith("clutter-"), name
        if cfg.net.segment:
            assert cfg.net.points == points, name


def test_the_target_task_falls_back_to_the_likeliest_points_of_the_target():
    """No point's most likely class is the target: with target_points > 0 the grasps are at
    the points likeliest to be of it, with 0 there is no grasp (scenes.scene_grasps)."""
    import dataclasses

    import torch

    from baselines.graspcaps.config import load_preset
    from baselines.graspcaps.scenes import scene_grasps

    cfg = load_preset("clutter-tiny")
    n = cfg.net.points
    rng = np.random.default_rng(0)
    # Two boxes on a table: points x < 0 belong to the left one, which the net calls class 1
    # and, second likeliest, class 3; the right one class 2, class 3 far less likely.
    pts = np.c_[rng.uniform(-0.1, 0.1, n), rng.uniform(-0.03, 0.03, n),
                rng.uniform(0.0, 0.04, n)]
    left = pts[:, 0] < 0
    logits = np.full((n, 9), -9.0, np.float32)
    logits[left, 1], logits[left, 3] = 3.0, 1.0
    logits[~left, 2], logits[~left, 3] = 3.0, -2.0

    class Fixed(torch.nn.Module):
        def forward(self, x):
            q = torch.zeros(1, n, 4)
            q[..., 0] = 1.0
            return {"point_class": torch.as_tensor(logits)[None], "quality": torch.ones(1, n),
                    "quaternion": q, "width": torch.full((1, n), 0.05),
                    "offset": torch.zeros(1, n)}

    net = Fixed()
    g = scene_grasps(net, cfg, pts, target_class=3)
    assert 0 < len(g) <= cfg.top_k
    # the candidates are the left box's points: every grasp centre lies over it
    assert (g.positions[:, 0] < 0.01).all()
    none = scene_grasps(net, dataclasses.replace(cfg, target_points=0), pts, target_class=3)
    assert len(none) == 0
    # a class some point is called: only those points, as before
    assert (scene_grasps(net, cfg, pts, target_class=2).positions[:, 0] > -0.01).all()
