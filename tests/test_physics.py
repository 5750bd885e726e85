"""pybullet world: spawn poses round-trip, true mass properties, objects settle on the table."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from grasp_bench.objects import meshes
from grasp_bench.objects.importing import import_meshes
from grasp_bench.objects.mass import mesh_inertia
from grasp_bench.simulation.physics import Simulator, drop_test
from grasp_bench.simulation.trial import GraspTrialConfig
from grasp_bench.transforms import quat_to_matrix, random_quaternion


@pytest.fixture(scope="module")
def small_catalogue(tmp_path_factory):
    """A box and a mug, imported into a catalogue of their own."""
    import manifold3d as m3

    folder = tmp_path_factory.mktemp("objs")
    trimesh.creation.box((0.1, 0.06, 0.04)).export(folder / "box.stl")
    profile = np.array([(0, 0), (0.04, 0), (0.042, 0.1), (0.037, 0.1), (0.035, 0.006),
                        (0, 0.006)])
    cup = m3.Manifold.revolve(m3.CrossSection([profile]), circular_segments=32)
    meshes.manifold_to_trimesh(cup).export(folder / "cup.ply")
    (folder / "manifest.toml").write_text(
        '[[objects]]\nfile = "box.stl"\nclass = "box"\n'
        '[[objects]]\nfile = "cup.ply"\nclass = "bowl"\n'
    )
    report = import_meshes(folder, tmp_path_factory.mktemp("cat"))
    assert not report.failures
    return report.catalogue


def test_spawn_pose_round_trips(small_catalogue):
    rng = np.random.default_rng(3)
    entry = small_catalogue.entry("cup")
    q = random_quaternion(rng)
    pos = np.array([0.1, -0.2, 0.5])
    with Simulator() as sim:
        body = sim.add_object(entry, small_catalogue.collision_path("cup"), pos, q)
        pose = sim.object_pose(body)
    assert np.allclose(pose[:3, 3], pos, atol=1e-9)
    assert np.allclose(pose[:3, :3], quat_to_matrix(q), atol=1e-9)


def test_mass_and_inertia_follow_the_mesh(small_catalogue):
    entry = small_catalogue.entry("box")
    mesh = small_catalogue.mesh("box")
    moments, axes = mesh_inertia(mesh, entry.mass)
    m = entry.mass
    expect = sorted(m / 12 * np.array([0.06**2 + 0.04**2, 0.1**2 + 0.04**2, 0.1**2 + 0.06**2]))
    assert np.allclose(sorted(moments), expect, rtol=1e-3)
    assert np.allclose(axes @ axes.T, np.eye(3), atol=1e-9)


@pytest.mark.parametrize("name", ["box", "cup"])
def test_dropped_object_settles_on_the_table(small_catalogue, name):
    result = drop_test(small_catalogue, name, np.random.default_rng(7))
    assert result.settled
    assert result.rest_time < 2.0
    assert result.min_z > -0.001
    # The resting object lies on the table, not floating above it.
    v = np.asarray(small_catalogue.mesh(name).vertices)
    low = float((v @ result.final_pose[:3, :3].T + result.final_pose[:3, 3])[:, 2].min())
    assert abs(low) < 0.002


def test_drop_is_deterministic(small_catalogue):
    a = drop_test(small_catalogue, "box", np.random.default_rng(11))
    b = drop_test(small_catalogue, "box", np.random.default_rng(11))
    assert np.array_equal(a.final_pose, b.final_pose)


def test_a_drop_in_the_kept_world_is_the_drop_in_a_fresh_one(catalogue, monkeypatch):
    """Drops share one world a process (emptied between, reset every few): each gives the
    bits it gives in a world of its own, across the catalogue's shapes."""
    from grasp_bench.simulation import physics

    rng = np.random.default_rng(5)
    names = [e.name for e in catalogue][::5]
    cases = [(names[i % len(names)], rng.uniform(-0.1, 0.1, 2), random_quaternion(rng))
             for i in range(16)]

    def drop(case):
        r = physics.drop_object(catalogue, case[0], case[1], case[2], stop_at_rest=True)
        return r.final_pose.tobytes(), r.rest_time, r.min_z

    fresh = []
    for case in cases:
        physics.clear_drop_worlds()
        fresh.append(drop(case))
    physics.clear_drop_worlds()
    monkeypatch.setattr(physics.DROP_WORLDS, "reset_every", 3)  # resets among the kept drops too
    assert [drop(case) for case in cases] == fresh
    key = (os.getpid(), physics.TIME_STEP)
    sim = physics.DROP_WORLDS._worlds[key]
    assert sim.p.getNumBodies(physicsClientId=sim.client) == 2  # the last drop's object
    physics.reset_kept_worlds()  # what every job starts from (data/runner)
    assert sim.p.getNumBodies(physicsClientId=sim.client) == 1  # the table alone
    assert physics.DROP_WORLDS._uses[key] == 0  # its resets counted anew
    # Without the depth (as captures drop), the same rest and the same pose, bit for bit.
    for case, want in zip(cases[:4], fresh, strict=False):
        r = physics.drop_object(catalogue, *case, stop_at_rest=True, depth=False)
        assert (r.final_pose.tobytes(), r.rest_time) == want[:2] and np.isnan(r.min_z)


@pytest.fixture(scope="module")
def can_on_table(catalogue):
    from grasp_bench.sensing.scene import SceneConfig, place_object, posed_mesh

    placement = place_object(catalogue, "can_01", SceneConfig(), np.random.default_rng(3))
    v, _ = posed_mesh(catalogue, "can_01", placement.pose)
    return placement.pose, v


def _top_down(v, shift=0.0):
    """A top-down grasp across the middle of the object's top 2 cm, closing along world x."""
    from grasp_bench.transforms import matrix_to_quat

    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2 + shift, (lo[1] + hi[1]) / 2, hi[2] - 0.02])
    x, y = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    q = matrix_to_quat(np.stack([x, y, np.cross(x, y)], -1))
    return centre, q, float(hi[0] - lo[0]) + 0.01


def test_grasp_trial_holds_a_good_grasp_and_drops_an_empty_one(catalogue, can_on_table):
    from grasp_bench.simulation.trial import grasp_trial

    pose, v = can_on_table
    centre, q, width = _top_down(v)
    trace: list = []
    good = grasp_trial(catalogue, "can_01", pose, centre, q, width, trace=trace)
    assert good.success and good.left_contact and good.right_contact
    assert 0.15 < good.lift < 0.21
    # The fingers close symmetrically (the gear constraint).
    left, right = next(t for t in trace if t["phase"] == "close")["fingers"]
    assert abs(left + right) < 1e-3 and right > 0.01
    empty = grasp_trial(catalogue, "can_01", pose, *_top_down(v, shift=0.2)[:2], width)
    assert not empty.success and abs(empty.lift) < 0.01
    again = grasp_trial(catalogue, "can_01", pose, centre, q, width)
    assert again == good


# ----------------------------------------------------------------- the close phase


def _lying(catalogue, name):
    """The rest pose of ``name`` dropped flat (object frame upright) at the origin."""
    from grasp_bench.simulation.physics import drop_object

    return drop_object(catalogue, name, np.zeros(2), np.array([1.0, 0, 0, 0]), height=0.002,
                       duration=1.0, stop_at_rest=True).final_pose


def _grasp_frame(x, y):
    from grasp_bench.transforms import matrix_to_quat

    x, y = np.asarray(x, float), np.asarray(y, float)
    return matrix_to_quat(np.stack([x, y, np.cross(x, y)], -1))


def _fingertip_grasp(catalogue, name, pose, frac, clearance=0.00075):
    """A top-down grasp across a lying object's long axis at fraction ``frac`` of its length,
    the fingertips ``clearance`` above the table, opened 5 mm wider than the slab of the
    object between the pads (so the approach is free)."""
    from grasp_bench.simulation.gripper import GripperConfig

    g = GripperConfig()
    mesh = catalogue.mesh(name)
    v = np.asarray(mesh.vertices) @ pose[:3, :3].T + pose[:3, 3]
    axis = pose[:3, 0] * np.array([1.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    side = np.array([-axis[1], axis[0], 0.0])
    s = v @ axis
    at = s.min() + frac * (s.max() - s.min())
    lo, hi = at - g.pad_width / 2 - 0.001, at + g.pad_width / 2 + 0.001
    # The slab lo <= s <= hi of the surface: the vertices inside it and the points where
    # edges cross its faces.
    a, b = np.asarray(mesh.edges_unique).T
    points = [v[(s >= lo) & (s <= hi)]]
    for cut in (lo, hi):
        cross = (s[a] - cut) * (s[b] - cut) < 0
        f = (cut - s[a][cross]) / (s[b][cross] - s[a][cross])
        points.append(v[a][cross] + f[:, None] * (v[b][cross] - v[a][cross]))
    t = np.concatenate(points) @ side
    centre = axis * at + side * (t.min() + t.max()) / 2
    centre[2] = clearance + g.pad_length / 2
    return centre, _grasp_frame([0, 0, -1], side), float(np.ptp(t)) + 0.005


def _tilted_grasp(catalogue, name, pose, degrees, clearance=0.00075):
    """A grasp of a lying object along its long axis, the closing direction tilted
    ``degrees`` up from the horizontal, drawn back along its approach until the lowest box
    corner is ``clearance`` above the table (the labeller's table lift)."""
    from grasp_bench.simulation.gripper import GripperConfig, box_corners, world_boxes

    v = np.asarray(catalogue.mesh(name).vertices) @ pose[:3, :3].T + pose[:3, 3]
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    axis = pose[:3, 0] * np.array([1.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    a = np.radians(degrees)
    y = axis * np.cos(a) + np.array([0, 0, np.sin(a)])
    x = axis * np.sin(a) - np.array([0, 0, np.cos(a)])
    q = _grasp_frame(x, y)
    width = float(np.ptp((v - centre) @ y)) + 0.005
    low = box_corners(*world_boxes(centre, q, width, GripperConfig()))[..., 2].min()
    return centre - x * (clearance - low) / -x[2], q, width


#: Hand-built grasps (no dataset needed): fingertip grasps 0.75 mm above the table across
#: cutlery and a hammer handle lying flat, and a lying can grasped along its axis with the
#: closing direction tilted 30 and 40 degrees (its lower finger closes towards the table).
#: The old trial (free palm on a fixed constraint, gear against two position motors,
#: fingers touching the table) failed every one: its palm lagged 0.8 mm off the pose (3.6 mm
#: for the 40-degree can) and the cans' fingers opened 1.4-1.5 mm while closing.
CLOSE_CASES = [("fork_02", "tip", 0.35), ("fork_02", "tip", 0.9), ("spoon_01", "tip", 0.5),
               ("knife_01", "tip", 0.5), ("hammer_01", "tip", 0.5),
               ("lying_can_02", "tilt", 30.0), ("lying_can_02", "tilt", 40.0)]


@pytest.mark.parametrize(("name", "kind", "where"), CLOSE_CASES)
def test_fingers_never_open_while_closing(catalogue, name, kind, where):
    from grasp_bench.simulation.trial import grasp_trial

    pose = _lying(catalogue, name)
    make = _fingertip_grasp if kind == "tip" else _tilted_grasp
    position, q, width = make(catalogue, name, pose, where)
    trace: list = []
    grasp_trial(catalogue, name, pose, position, q, width, trace=trace)
    steps = [t for t in trace if t["phase"] == "closing"]
    assert len(steps) >= 10
    gap = np.array([t["gap"] for t in steps])
    # Non-increasing, to 0.5 mm: never wider than the narrowest it has been.
    assert (gap - np.minimum.accumulate(gap)).max() < 0.0005
    # The gripper holds its pose (the old free palm was pushed ~3 mm off it): at the grasp
    # pose, or moved on along the approach until the fingertips press on the table.
    grip = np.array([t["gripper"] for t in steps])
    assert np.abs(grip - grip[0]).max() < 1e-4
    x = quat_to_matrix(q)[:, 0]
    along = (grip[0] - position) @ x
    assert np.linalg.norm(grip[0] - position - along * x) < 1e-6 and -1e-6 < along < 0.003
    # Symmetric fingers (the linkage).
    assert max(abs(sum(t["fingers"])) for t in steps) < 5e-4
    # A finger closing towards the table stops on it, table_sink below it (or below where
    # it started, when the opened gripper's lower finger starts under the table top).
    low = np.array([_finger_corners(t)[..., 2].min(axis=-1) for t in steps])  # (steps, 2)
    floor = np.minimum(low[0], 0.0) - GraspTrialConfig().table_sink
    assert (low > floor - 1e-5).all()


def _finger_corners(record):
    """Corners (2, 8, 3) of the finger boxes in a trace record."""
    from grasp_bench.simulation.gripper import (
        LEFT,
        RIGHT,
        GripperConfig,
        box_corners,
        gripper_boxes,
    )

    local, half = gripper_boxes(0.0, GripperConfig())
    local[LEFT, 1], local[RIGHT, 1] = record["fingers"]
    m = record["gripper_pose"]
    return box_corners(local @ m[:3, :3].T + m[:3, 3], m[:3, :3], half)[:2]


def test_trials_do_not_depend_on_what_ran_before(catalogue, can_on_table):
    from grasp_bench.simulation import trial as physics
    from grasp_bench.simulation.rig import clear_worlds

    pose, v = can_on_table
    can = (catalogue, "can_01", pose, *_top_down(v))
    clear_worlds()  # a fresh world
    first: list = []
    a = physics.grasp_trial(*can, trace=first)
    fork = _lying(catalogue, "fork_02")
    physics.grasp_trial(catalogue, "fork_02", fork, *_fingertip_grasp(catalogue, "fork_02",
                                                                      fork, 0.35))
    again: list = []
    b = physics.grasp_trial(*can, trace=again)
    assert a == b
    assert [t["object"] for t in first] == [t["object"] for t in again]


def test_a_held_grasp_is_decided_in_the_lift_and_only_when_it_is_still(catalogue,
                                                                       can_on_table):
    from grasp_bench.simulation.trial import GraspTrialConfig, grasp_trial

    pose, v = can_on_table
    grasp = (catalogue, "can_01", pose, *_top_down(v))
    phases = []
    for cfg in (GraspTrialConfig(decide_in_lift=True), GraspTrialConfig(),
                GraspTrialConfig(decide_in_lift=True, decide_window=0.4),
                GraspTrialConfig(decide_in_lift=True, decide_margin=0.5)):
        trace: list = []
        result = grasp_trial(*grasp, cfg=cfg, trace=trace)
        assert result.success
        phases.append([t["phase"] for t in trace])
    decided, whole, too_long, too_low = phases
    # Decided: the lift stops past half way (200 steps at 3 ms, a look every 3) and no hold.
    assert "hold" not in decided and decided[-1] == "lift"
    assert 100 // 3 <= decided.count("lifting") < 200 // 3
    assert whole.count("lifting") == 200 // 3 and whole[-1] == "hold"
    # A still window longer than the lift has left, or a height no lift reaches: no decision.
    assert too_long == whole and too_low == whole
    with pytest.raises(ValueError, match="decide_from"):
        GraspTrialConfig(decide_from=1.5)


def test_a_negative_margin_decides_below_min_lift_and_counts_the_lift_to_go(catalogue,
                                                                          can_on_table):
    from grasp_bench.simulation.trial import GraspTrialConfig, grasp_trial

    pose, v = can_on_table
    grasp = (catalogue, "can_01", pose, *_top_down(v))
    looks, rose = [], []
    for cfg in (GraspTrialConfig(decide_in_lift=True),
                GraspTrialConfig(decide_in_lift=True, decide_from=0.1, decide_margin=-0.07)):
        trace: list = []
        result = grasp_trial(*grasp, cfg=cfg, trace=trace)
        assert result.success and result.lift >= cfg.min_lift  # it adds the lift to go
        looks.append([t["phase"] for t in trace].count("lifting"))
        rose.append(max(t["object"][2] for t in trace) - trace[0]["object"][2])
    assert looks[1] < looks[0] and rose[1] < 0.1 <= rose[0]  # decided at 3 cm, not 10.5 cm
    with pytest.raises(ValueError, match="decide_margin"):
        GraspTrialConfig(decide_margin=-0.095)


def test_the_lift_and_hold_take_their_own_step(catalogue, can_on_table):
    from grasp_bench.simulation.trial import GraspTrialConfig, grasp_trial

    pose, v = can_on_table
    grasp = (catalogue, "can_01", pose, *_top_down(v))
    whole: list = []
    at_5ms: list = []
    assert grasp_trial(*grasp, trace=whole) == grasp_trial(
        *grasp, cfg=GraspTrialConfig(lift_time_step=0.003))
    assert grasp_trial(*grasp, cfg=GraspTrialConfig(lift_time_step=0.005), trace=at_5ms).success
    # 0.6 s of lift: 200 steps of 3 ms or 120 of 5 ms, a look about every 10 ms (3 or 2).
    assert [t["phase"] for t in whole].count("lifting") == 200 // 3
    assert [t["phase"] for t in at_5ms].count("lifting") == 120 // 2
    # The close is at time_step either way.
    assert [(t["object"], t["fingers"]) for t in whole if t["phase"] == "closing"] == [
        (t["object"], t["fingers"]) for t in at_5ms if t["phase"] == "closing"]
    with pytest.raises(ValueError, match="lift_time_step"):
        GraspTrialConfig(lift_time_step=0.0)


def test_fast_trial_agrees_with_the_reference_on_a_good_grasp(catalogue, can_on_table):
    from grasp_bench.simulation.trial import REFERENCE_TRIAL, grasp_trial

    pose, v = can_on_table
    fast = grasp_trial(catalogue, "can_01", pose, *_top_down(v))
    slow = grasp_trial(catalogue, "can_01", pose, *_top_down(v), cfg=REFERENCE_TRIAL)
    assert fast.success and slow.success and abs(fast.lift - slow.lift) < 0.01


def test_perturbed_poses_stay_within_the_execution_error():
    from grasp_bench.simulation.robust import RobustConfig, perturbed_poses
    from grasp_bench.transforms import canonical

    cfg = RobustConfig(k=400)
    q = canonical(np.array([0.3, -0.2, 0.9, 0.1]))
    pos = np.array([0.1, 0.4, 0.05])
    p1, q1 = perturbed_poses(pos, q, np.random.default_rng(3), cfg)
    p2, q2 = perturbed_poses(pos, q, np.random.default_rng(3), cfg)
    assert p1.tobytes() == p2.tobytes() and q1.tobytes() == q2.tobytes()
    assert p1.shape == (400, 3) and q1.shape == (400, 4)
    assert np.array_equal(p1[0], pos) and np.allclose(q1[0], q)
    shift = p1[1:] - pos
    assert np.abs(shift).max() <= cfg.position_error
    assert np.abs(shift).max() > 0.9 * cfg.position_error  # uniform over the box
    angle = 2 * np.arccos(np.clip(np.abs(q1[1:] @ q), 0, 1))
    assert angle.max() <= cfg.rotation_error + 1e-9 and angle.max() > 0.9 * cfg.rotation_error
    with pytest.raises(ValueError):
        RobustConfig(k=0)


def test_robust_trial_executes_k_seeded_perturbations(catalogue, can_on_table):
    from grasp_bench.simulation.robust import RobustConfig, robust_trial
    from grasp_bench.simulation.trial import grasp_trial

    pose, v = can_on_table
    centre, q, width = _top_down(v)
    cfg = RobustConfig(k=3)
    a = robust_trial(catalogue, "can_01", pose, centre, q, width, np.random.default_rng(7),
                     robust=cfg)
    b = robust_trial(catalogue, "can_01", pose, centre, q, width, np.random.default_rng(7),
                     robust=cfg)
    assert a.trials == b.trials and a.positions.tobytes() == b.positions.tobytes()
    assert len(a.trials) == 3 and a.fraction == a.held.mean()
    # Execution 0 is the grasp itself; a centred can holds under 2 mm / 2 degree errors.
    assert a.trials[0] == grasp_trial(catalogue, "can_01", pose, centre, q, width)
    assert a.fraction == 1.0
