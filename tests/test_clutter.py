"""Clutter scenes: layouts settled in pybullet, their capture with per-point instances, the
grasp trial in a scene, and per-object labels with the scene as obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_bench.errors import ConfigError
from grasp_bench.sensing.clutter import ClutterConfig, build_scene

FIVE = ["can_04", "flat_box_04", "bowl_02", "hammer_01", "ball_01"]


def _top_down(vertices: np.ndarray) -> np.ndarray:
    """A grasp rotation approaching straight down (x = -z), closing across the narrow
    horizontal axis of ``vertices``."""
    from grasp_bench.transforms import matrix_to_quat

    xy = vertices[:, :2] - vertices[:, :2].mean(axis=0)
    narrow = np.linalg.eigh(xy.T @ xy)[1][:, 0]
    x, y = np.array([0.0, 0.0, -1.0]), np.array([narrow[0], narrow[1], 0.0])
    return matrix_to_quat(np.stack([x, y, np.cross(x, y)], axis=1))


@pytest.fixture(scope="module")
def packed(catalogue):
    return build_scene(catalogue, FIVE, "packed", ClutterConfig(), np.random.default_rng(7))


@pytest.fixture(scope="module")
def pile(catalogue):
    return build_scene(catalogue, FIVE, "pile", ClutterConfig(), np.random.default_rng(7))


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_a_scene_is_the_same_from_the_same_seed(catalogue, kind, request):
    first = request.getfixturevalue(kind)
    again = build_scene(catalogue, FIVE, kind, ClutterConfig(), np.random.default_rng(7))
    assert again.names == first.names and again.removed == first.removed
    assert np.array_equal(again.poses, first.poses)
    other = build_scene(catalogue, FIVE, kind, ClutterConfig(), np.random.default_rng(8))
    assert not (other.names == first.names and np.array_equal(other.poses, first.poses))


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_every_object_is_in_the_workspace_or_said_removed(catalogue, kind, request):
    scene = request.getfixturevalue(kind)
    cfg = ClutterConfig()
    assert sorted([*scene.names, *(n for n, _ in scene.removed)]) == sorted(FIVE)
    assert {why for _, why in scene.removed} <= {"outside", "no room"}
    lo, hi = cfg.bounds()
    for name, pose in zip(scene.names, scene.poses, strict=True):
        com = pose[:3, :3] @ np.asarray(catalogue.entry(name).center_mass) + pose[:3, 3]
        assert np.all(com[:2] >= lo) and np.all(com[:2] <= hi) and com[2] > 0
        v, _ = catalogue.posed_mesh(name, pose)
        assert v[:, 2].min() > -0.003, f"{name} sank into the table"


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_settled_objects_do_not_interpenetrate(catalogue, kind, request):
    import trimesh

    scene = request.getfixturevalue(kind)
    manager = trimesh.collision.CollisionManager()
    for i, (name, pose) in enumerate(zip(scene.names, scene.poses, strict=True)):
        manager.add_object(str(i), catalogue.mesh(name), transform=pose)
    _, contacts = manager.in_collision_internal(return_data=True)
    deepest = max((c.depth for c in contacts), default=0.0)
    assert deepest < 0.004, f"objects overlap by {deepest * 1000:.1f} mm"


def test_a_packed_scene_leaves_out_what_has_no_room(catalogue):
    cfg = ClutterConfig(workspace_size=0.20, box_size=0.10, packed_attempts=3)
    scene = build_scene(catalogue, ["bowl_02", "bowl_03", "plate_01", "flat_box_04"],
                        "packed", cfg, np.random.default_rng(1))
    assert any(why == "no room" for _, why in scene.removed)


@pytest.mark.parametrize("args, message", [
    ((FIVE, "heap"), "unknown scene kind"),
    (([], "pile"), "at least one object"),
    ((["no_such_object"], "pile"), "no_such_object"),
])
def test_bad_scenes_are_refused_by_name(catalogue, args, message):
    with pytest.raises(ConfigError, match=message):
        build_scene(catalogue, args[0], args[1], ClutterConfig(), np.random.default_rng(0))


# --------------------------------------------------------------------------- capture


@pytest.fixture(scope="module")
def captured(catalogue):
    from grasp_bench.sensing.scene_capture import capture_scene, load_scene_capture_config

    return capture_scene(catalogue, FIVE, "packed", load_scene_capture_config("default"), 11)


def test_a_scene_capture_labels_each_point_with_the_object_it_lies_on(catalogue, captured):
    import open3d as o3d

    cloud = captured.cloud
    assert cloud.discarded is None
    assert cloud.points.shape == (2048, 3) and cloud.instance.shape == (2048,)
    seen = set(np.unique(cloud.instance).tolist()) - {-1}
    assert len(seen) >= 3
    for i in seen:
        v, f = catalogue.posed_mesh(captured.scene.names[i], captured.scene.poses[i])
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                         o3d.core.Tensor(np.asarray(f, dtype=np.uint32)))
        d = rc.compute_distance(o3d.core.Tensor(cloud.points[cloud.instance == i])).numpy()
        assert np.percentile(d, 99) < 0.002, captured.scene.names[i]


def test_point_classes_follow_the_instances(catalogue, captured):
    from grasp_bench.sensing.scene_capture import point_classes

    ids = np.array([catalogue.entry(n).class_id for n in captured.scene.names])
    cls = point_classes(captured.cloud.instance, ids)
    inst = captured.cloud.instance
    assert np.array_equal(cls[inst >= 0], ids[inst[inst >= 0]])
    assert np.all(cls[inst < 0] == -1)


def test_a_scene_capture_is_the_same_from_the_same_seed(catalogue, captured):
    from grasp_bench.sensing.scene_capture import capture_scene, load_scene_capture_config

    again = capture_scene(catalogue, FIVE, "packed", load_scene_capture_config("default"), 11)
    assert np.array_equal(again.cloud.points, captured.cloud.points)
    assert np.array_equal(again.cloud.instance, captured.cloud.instance)


# --------------------------------------------------------------------------- labels, trials


@pytest.fixture(scope="module")
def labelled(catalogue, captured):
    from grasp_bench.labelling.annealing import AnnealConfig, load_label_config
    from grasp_bench.labelling.scene_labels import label_scene
    from grasp_bench.sensing.clutter import scene_meshes

    cfg = load_label_config("default")
    cfg = AnnealConfig(**{**cfg.__dict__, "n_grasps": 24, "iterations": 30})
    return label_scene(captured.cloud.points, captured.cloud.normals, captured.cloud.instance,
                       len(captured.scene.names), cfg, np.random.SeedSequence(3),
                       true_meshes=scene_meshes(catalogue, captured.scene),
                       camera_position=captured.camera_pose[:3, 3])


def test_kept_scene_grasps_meet_no_neighbour(catalogue, captured, labelled):
    from grasp_bench.simulation.collision import CollisionScene
    from grasp_bench.simulation.gripper import GripperConfig, world_boxes

    scene = captured.scene
    assert labelled.kept_count() > 0
    g = GripperConfig()
    for i, lab in enumerate(labelled.per_object):
        if lab is None or not lab.kept.any():
            continue
        assert np.all(captured.cloud.instance[lab.index] == i)
        for j, name in enumerate(scene.names):
            if j == i:
                continue
            v, f = catalogue.posed_mesh(name, scene.poses[j])
            obstacle = CollisionScene(v, f, table=False)
            k = lab.kept
            c, r, h = world_boxes(lab.position[k], lab.quaternion[k], lab.width[k], g)
            assert not obstacle.collide(c, r, h).any(), f"a grasp of {scene.names[i]} hits {name}"


def test_a_scene_of_one_object_tries_grasps_as_the_lone_trial(catalogue):
    from grasp_bench.simulation.scene_trial import SceneModel, scene_trial
    from grasp_bench.simulation.trial import GraspTrialConfig, grasp_trial

    scene = build_scene(catalogue, ["can_04"], "packed", ClutterConfig(),
                        np.random.default_rng(2))
    model = SceneModel(catalogue, scene.names, scene.poses)
    top = model.vertices[:, 2].max()
    centre = model.vertices.mean(axis=0)
    down = _top_down(model.vertices)
    outcomes = []
    # A scene trial runs the whole lift and hold (the loop reads every pose at the end).
    whole = GraspTrialConfig(decide_in_lift=False)
    for depth in (0.01, 0.03, 0.05):
        pos = np.array([centre[0], centre[1], top - depth])
        alone = grasp_trial(catalogue, "can_04", scene.poses[0], pos, down, 0.10, cfg=whole)
        inside = scene_trial(model, pos, down, 0.10)
        assert (inside.success, inside.infeasible) == (alone.success, alone.infeasible)
        assert inside.lift == pytest.approx(alone.lift, abs=1e-9)
        decided = grasp_trial(catalogue, "can_04", scene.poses[0], pos, down, 0.10,
                              cfg=GraspTrialConfig(decide_in_lift=True))
        assert decided.success == alone.success
        # Even asked to decide in the lift, the scene trial runs it all.
        asked = scene_trial(model, pos, down, 0.10, cfg=GraspTrialConfig(decide_in_lift=True))
        assert asked.lift == inside.lift
        outcomes.append(alone.success)
    assert any(outcomes)


def test_a_scene_trial_counts_only_the_target_and_refuses_a_start_inside_another(catalogue):
    from grasp_bench.simulation.scene_trial import SceneModel, scene_trial

    scene = build_scene(catalogue, ["can_04", "flat_box_04"], "packed", ClutterConfig(),
                        np.random.default_rng(2))
    assert scene.names == ("can_04", "flat_box_04")
    model = SceneModel(catalogue, scene.names, scene.poses)
    can = model.vertices[model.owner == 0]
    pos = np.array([*can.mean(axis=0)[:2], can[:, 2].max() - 0.03])
    down = _top_down(can)
    free = scene_trial(model, pos, down, 0.10)
    assert free.success and free.grasped == 0
    assert scene_trial(model, pos, down, 0.10, target=0).success
    assert not scene_trial(model, pos, down, 0.10, target=1).success
    # The box lifted to where the gripper starts: the pre-grasp is inside it.
    above = scene.poses.copy()
    above[1, :3, 3] = [pos[0], pos[1], pos[2] + 0.20]
    blocked = SceneModel(catalogue, scene.names, above)
    assert scene_trial(blocked, pos, down, 0.10).infeasible == "start"


def test_a_noisy_scene_capture_keeps_its_instances(catalogue):
    import open3d as o3d

    from grasp_bench.sensing.scene_capture import capture_scene, load_scene_capture_config

    cap = capture_scene(catalogue, FIVE, "pile", load_scene_capture_config("kinect"), 5)
    cloud = cap.cloud
    assert cloud.discarded is None and cloud.points.shape == (2048, 3)
    for i in set(np.unique(cloud.instance).tolist()) - {-1}:
        v, f = catalogue.posed_mesh(cap.scene.names[i], cap.scene.poses[i])
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                         o3d.core.Tensor(np.asarray(f, dtype=np.uint32)))
        d = rc.compute_distance(o3d.core.Tensor(cloud.points[cloud.instance == i])).numpy()
        assert np.median(d) < 0.004, cap.scene.names[i]  # Kinect noise: a few mm


def test_a_scene_is_set_down_again_where_a_grasp_left_it(catalogue, packed):
    """resettle (the loop's next layout): objects left in the air come to rest on the table,
    one pushed past the workspace's edge is removed, the earlier removals are kept."""
    from grasp_bench.sensing.clutter import resettle

    cfg = ClutterConfig()
    poses = packed.poses.copy()
    poses[0, 2, 3] += 0.05  # dropped from 5 cm up
    lo, _ = cfg.bounds()
    poses[1, :2, 3] = lo - 0.10  # off the workspace
    after = resettle(catalogue, packed, packed.names, poses, cfg)
    assert after.settled and packed.names[1] not in after.names
    assert (packed.names[1], "outside") in after.removed
    assert set(packed.removed) <= set(after.removed)
    first = after.names.index(packed.names[0])
    assert abs(after.poses[first, 2, 3] - packed.poses[0, 2, 3]) < 0.01  # back on the table
    again = resettle(catalogue, packed, packed.names, poses, cfg)
    assert np.array_equal(again.poses, after.poses)  # the same from the same start
