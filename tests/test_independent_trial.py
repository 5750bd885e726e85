"""The independent grasp trial (tests/independent_trial.py): it holds good grasps, drops empty
ones, refuses unreachable ones, models the same gripper as gripper.py, and (slow) agrees with
grasp_bench.simulation.trial.grasp_trial on grasps drawn from the catalogue."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from independent_trial import (
    APPROACH,
    LEFT,
    LIFT,
    RIGHT,
    TrialSettings,
    build_world,
    gripper_layout,
    gripper_urdf,
    independent_trial,
    lowest_point,
    matrix_to_xyzw,
    quat_wxyz_to_matrix,
)

from grasp_bench.simulation.gripper import GripperConfig
from grasp_bench.transforms import matrix_to_quat, quat_to_matrix, random_quaternion

#: The catalogue meshes rest in a stable pose on z = 0, centre of mass over the origin.
REST = np.eye(4)


def top_down(mesh, shift: float = 0.0, depth: float = 0.02, yaw: float = 0.0):
    """A top-down grasp across the middle of the object's top ``depth`` m, closing along
    world x turned by ``yaw`` (rad), moved ``shift`` m along the closing direction:
    (position (3,), quaternion (4,) w-first, width m)."""
    lo, hi = mesh.bounds
    x = np.array([0.0, 0.0, -1.0])
    y = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] - depth]) + shift * y
    q = matrix_to_quat(np.stack([x, y, np.cross(x, y)], -1))
    span = np.asarray(mesh.vertices) @ y
    return centre, q, float(span.max() - span.min()) + 0.01


@pytest.fixture(scope="module")
def can(catalogue):
    return catalogue.mesh("can_01")


def test_quaternion_helpers_match_the_project_convention():
    rng = np.random.default_rng(5)
    for q in random_quaternion(rng, 20):
        r = quat_to_matrix(q)
        assert np.allclose(quat_wxyz_to_matrix(q), r, atol=1e-12)
        x, y, z, w = matrix_to_xyzw(r)
        assert np.allclose(quat_to_matrix(np.array([w, x, y, z])), r, atol=1e-12)


def test_layout_is_the_gripper_of_gripper_py():
    # The same Robotiq 2F-140 as the labeller's boxes, built here from the numbers alone.
    from grasp_bench.simulation.gripper import LEFT as G_LEFT
    from grasp_bench.simulation.gripper import PALM as G_PALM
    from grasp_bench.simulation.gripper import RIGHT as G_RIGHT
    from grasp_bench.simulation.gripper import gripper_boxes

    g = GripperConfig()
    width = 0.06
    centres, half = gripper_boxes(width, g)
    mine = gripper_layout(width / 2, g)
    for name, k in (("palm", G_PALM), ("left", G_LEFT), ("right", G_RIGHT)):
        assert np.allclose(mine[name][0], centres[k], atol=1e-12)
        assert np.allclose(mine[name][1], half[k], atol=1e-12)
    # Fingertips at pad_length / 2 ahead of the centre, the wrist 0.15 m behind it.
    c, h = mine["palm"]
    assert np.isclose(c[0] - h[0], -g.wrist_offset)
    assert np.isclose(mine["left"][0][0] + mine["left"][1][0], g.pad_length / 2)


def test_lift_joint_is_world_z_for_any_orientation():
    import xml.etree.ElementTree as ET

    rng = np.random.default_rng(2)
    g = GripperConfig()
    for q in random_quaternion(rng, 5):
        r = quat_to_matrix(q)
        root = ET.fromstring(gripper_urdf(r, g, TrialSettings()))
        joints = root.findall("joint")
        assert [j.get("type") for j in joints] == ["prismatic"] * 4
        axes = [np.array(j.find("axis").get("xyz").split(), dtype=float) for j in joints]
        assert np.allclose(r @ axes[LIFT], [0, 0, 1], atol=1e-12)
        assert np.allclose(axes[APPROACH], [1, 0, 0])
        assert np.allclose(axes[LEFT], [0, -1, 0]) and np.allclose(axes[RIGHT], [0, 1, 0])
        # Each finger has its own motor limit: the grip force, per finger.
        efforts = [float(j.find("limit").get("effort")) for j in joints]
        assert efforts[LEFT] == efforts[RIGHT] == g.grip_force


def test_bodies_have_the_intended_dynamics(catalogue, can):
    # pybullet reads a numpy scalar's repr as no number and drops a link's friction when
    # the same call sets other properties: check what the simulator actually holds.
    from grasp_bench.simulation.physics import pybullet_module

    p = pybullet_module()
    s = TrialSettings()
    g = GripperConfig()
    entry = catalogue.entry("can_01")
    centre, q, _ = top_down(can)
    c = p.connect(p.DIRECT)
    try:
        table, obj, robot = build_world(p, c, catalogue, "can_01", REST, centre,
                                        quat_wxyz_to_matrix(q), g, s)
        info = p.getDynamicsInfo(obj, -1, physicsClientId=c)
        assert info[0] == pytest.approx(entry.mass)
        assert info[1] == pytest.approx(entry.friction)
        assert (info[6], info[7]) == pytest.approx((entry.rolling_friction,
                                                    entry.spinning_friction))
        assert info[11] == pytest.approx(s.object_margin)
        # The centre of mass is where the catalogue puts it.
        com = np.asarray(p.getBasePositionAndOrientation(obj, physicsClientId=c)[0])
        assert np.allclose(com, entry.center_mass, atol=1e-9)
        for link, mass in ((APPROACH, s.palm_mass), (LEFT, s.finger_mass),
                           (RIGHT, s.finger_mass)):
            info = p.getDynamicsInfo(robot, link, physicsClientId=c)
            assert info[0] == pytest.approx(mass)
            assert info[1] == pytest.approx(s.pad_friction)
            assert min(info[2]) > 0  # the URDF's box inertia was read
        assert p.getDynamicsInfo(table, -1, physicsClientId=c)[1] == s.table_friction
        # The fingers' pads face each other across the grasp centre at their joint
        # coordinate: reset them to 2 cm and measure the pad faces' world positions.
        for j in (LEFT, RIGHT):
            p.resetJointState(robot, j, 0.02, physicsClientId=c)
        p.resetJointState(robot, APPROACH, g.pregrasp_offset, physicsClientId=c)
        r = quat_wxyz_to_matrix(q)
        for j, sign in ((LEFT, -1), (RIGHT, 1)):
            link_pos = np.asarray(p.getLinkState(robot, j, physicsClientId=c)[4])
            local = r.T @ (link_pos - centre)
            assert local[1] - sign * g.pad_thickness / 2 == pytest.approx(sign * 0.02, abs=1e-7)
            assert local[0] + (g.pad_length + g.finger_back) / 2 == pytest.approx(
                g.pad_length / 2, abs=1e-7)
    finally:
        p.disconnect(c)


def test_holds_a_top_down_grasp_on_a_standing_can(catalogue, can):
    centre, q, width = top_down(can)
    trace: list = []
    ok, info = independent_trial(catalogue, "can_01", REST, centre, q, width, trace=trace)
    assert ok and info["infeasible"] == ""
    assert info["left_contact"] and info["right_contact"]
    assert 0.18 < info["lift"] < 0.21
    # Squeezed with the grip force from each side, closed on the can's 67.2 mm (plus the
    # object's collision margin each side).
    assert info["left_force"] == pytest.approx(60.0, rel=0.1)
    assert info["right_force"] == pytest.approx(60.0, rel=0.1)
    margin = TrialSettings().object_margin
    assert info["gap_closed"] == pytest.approx(0.0672 + 2 * margin, abs=3e-4)
    assert [t["phase"] for t in trace] == ["settle", "approach", "close", "lift", "hold"]
    # The can did not move while the gripper came down.
    assert np.allclose(trace[1]["object"], trace[0]["object"], atol=5e-4)
    again = independent_trial(catalogue, "can_01", REST, centre, q, width)
    assert again == (ok, info)


def test_holds_a_lying_can_across_its_axis(catalogue):
    mesh = catalogue.mesh("lying_can_01")
    # The lying can's axis is x: close along y, over the middle of the can.
    ok, info = independent_trial(catalogue, "lying_can_01", REST,
                                 *top_down(mesh, depth=0.03, yaw=np.pi / 2))
    assert ok and info["lift"] > 0.18


def test_drops_an_empty_grasp_beside_the_can(catalogue, can):
    centre, q, width = top_down(can, shift=0.2)
    ok, info = independent_trial(catalogue, "can_01", REST, centre, q, width)
    assert not ok and info["infeasible"] == ""
    assert abs(info["lift"]) < 0.005
    assert not info["left_contact"] and not info["right_contact"]
    assert info["gap_end"] < 1e-3  # the fingers closed on air


def test_unreachable_grasps_are_not_simulated(catalogue, can):
    g = GripperConfig()
    centre, q, width = top_down(can)
    # Fingertips 1 cm into the table.
    low = centre.copy()
    low[2] = g.pad_length / 2 - 0.01
    ok, info = independent_trial(catalogue, "can_01", REST, low, q, width)
    assert not ok and info["infeasible"] == "table"
    assert info["lowest_z"] == pytest.approx(-0.01, abs=1e-6)
    # A side grasp whose pre-grasp has the fingers (opened to 4 cm) inside the can: the grasp
    # pose is 0.2 m past it.
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    side = matrix_to_quat(np.stack([x, y, np.cross(x, y)], -1))
    ok, info = independent_trial(catalogue, "can_01", REST, np.array([0.2, 0, 0.06]), side,
                                 0.03)
    assert not ok and info["infeasible"] == "start"
    # A box wholly inside an object crosses none of its triangles: the point test finds it.
    import trimesh
    from independent_trial import gripper_hits_object

    big = trimesh.creation.box((0.6, 0.4, 0.4))
    pose = np.eye(4)
    pose[2, 3] = 0.2
    assert gripper_hits_object(big, pose, np.array([0, 0, 0.2]), np.eye(3), 0.02, g)


def test_lowest_point_of_a_tilted_gripper():
    g = GripperConfig()
    # Approach straight down: the fingertips are the lowest, pad_length / 2 below the centre.
    x, y = np.array([0, 0, -1.0]), np.array([1.0, 0, 0])
    r = np.stack([x, y, np.cross(x, y)], -1)
    assert lowest_point(np.array([0, 0, 0.1]), r, 0.03, g) == pytest.approx(0.1 - 0.0325)
    # Closing straight down: the lower finger's outer face or the palm's side, whichever
    # reaches further.
    x, y = np.array([1.0, 0, 0]), np.array([0, 0, -1.0])
    r = np.stack([x, y, np.cross(x, y)], -1)
    for half_gap in (0.01, 0.06):
        reach = max(half_gap + g.pad_thickness, g.palm_width / 2)
        assert lowest_point(np.array([0, 0, 0.1]), r, half_gap, g) == pytest.approx(0.1 - reach)


# ---------------------------------------------------------------------- agreement (slow)


def sample_grasps(catalogue, rng: np.random.Generator, per_object: int = 3):
    """Grasps on one catalogue object of each class, lying in its resting pose: per object a
    centred top-down grasp, an off-centre top-down one (up to 3 cm off, some miss) and a side
    grasp at mid height where the object is tall enough. Returns [(name, position (3,),
    quaternion (4,), width m)]."""
    import trimesh

    g = GripperConfig()
    names, seen = [], set()
    for e in catalogue:
        if e.set == "catalogue" and e.class_name not in seen:
            seen.add(e.class_name)
            names.append(e.name)
    out = []
    for name in names:
        mesh = catalogue.mesh(name)
        pts, _ = trimesh.sample.sample_surface(mesh, 4000, seed=int(rng.integers(2**31)))
        lo, hi = mesh.bounds
        for k in range(per_object):
            yaw = rng.uniform(0, np.pi)
            y = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            if k < 2 or hi[2] < 0.05:
                x = np.array([0.0, 0.0, -1.0])
                depth = rng.uniform(0.01, 0.025)
                z = max(hi[2] - depth, g.pad_length / 2 + 0.002)
                shift = rng.uniform(-0.005, 0.005) if k == 0 else rng.uniform(-0.03, 0.03)
            else:
                x = np.cross(y, [0.0, 0.0, 1.0])
                z = max(rng.uniform(0.3, 0.7) * hi[2], g.palm_height / 2 + 0.002)
                shift = rng.uniform(-0.005, 0.005)
            r = np.stack([x, y, np.cross(x, y)], -1)
            centre = np.array([0.0, 0.0, z])
            if x[2] > -0.5:  # a side grasp: its centre goes to the object's middle
                centre[:2] = (lo[:2] + hi[:2]) / 2
            local = (pts - centre) @ r
            band = ((np.abs(local[:, 0]) < g.pad_length / 2)
                    & (np.abs(local[:, 2]) < g.pad_width / 2))
            if not band.any():
                continue
            mid = (local[band, 1].min() + local[band, 1].max()) / 2
            width = min(float(np.ptp(local[band, 1])) + 0.01, g.max_width - 0.01)
            out.append((name, centre + r[:, 1] * (mid + shift), matrix_to_quat(r), width))
    return out


@pytest.mark.slow
def test_agrees_with_grasp_trial(catalogue):
    from grasp_bench.simulation.trial import grasp_trial

    grasps = sample_grasps(catalogue, np.random.default_rng(12))
    assert len(grasps) >= 20
    outcomes = []
    for name, pos, q, width in grasps:
        mine, _ = independent_trial(catalogue, name, REST, pos, q, width)
        theirs = grasp_trial(catalogue, name, REST, pos, q, width)
        outcomes.append((mine, theirs.success))
    agree = np.mean([a == b for a, b in outcomes])
    held = sum(a for a, _ in outcomes)
    # Both outcomes must occur, or agreement would say nothing.
    assert 0 < held < len(outcomes)
    assert agree >= 0.85, outcomes
