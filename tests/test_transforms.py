"""Quaternion and pose conventions (w, x, y, z; w >= 0), checked as properties."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from grasp_bench import transforms as T

quats = arrays(np.float64, (4,), elements=st.floats(-1, 1)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_matrix_is_a_rotation_and_round_trips(q):
    r = T.quat_to_matrix(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)
    assert np.isclose(np.linalg.det(r), 1.0)
    back = T.matrix_to_quat(r)
    assert back[0] >= 0
    # q and -q are the same rotation; the canonical one has w >= 0.
    assert np.allclose(T.quat_to_matrix(back), r, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(quats)
def test_canonical_is_unit_and_nonnegative_w(q):
    c = T.canonical(q)
    assert np.isclose(np.linalg.norm(c), 1.0)
    assert c[0] >= 0
    assert np.allclose(T.quat_to_matrix(c), T.quat_to_matrix(q))


def test_known_rotation_about_z():
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # 90° about z
    assert np.allclose(T.quat_to_matrix(q) @ [1, 0, 0], [0, 1, 0])


def test_xyzw_round_trip_and_random_is_uniform_unit():
    rng = np.random.default_rng(0)
    q = T.random_quaternion(rng, 1000)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert (q[:, 0] >= 0).all()
    assert np.allclose(T.from_xyzw(T.to_xyzw(q)), q)
    # Uniform rotations: the rotated x axis averages to about zero.
    assert np.linalg.norm(T.quat_to_matrix(q)[:, :, 0].mean(axis=0)) < 0.1


def test_pose_matrix_batches():
    rng = np.random.default_rng(1)
    q = T.random_quaternion(rng, 5)
    p = rng.normal(size=(5, 3))
    m = T.pose_matrix(p, q)
    assert m.shape == (5, 4, 4)
    assert np.allclose(m[:, :3, 3], p)
    assert np.allclose(m[:, 3], [0, 0, 0, 1])


def test_a_repeated_conversion_is_the_same_and_not_shared():
    quat_to_matrix, random_quaternion = T.quat_to_matrix, T.random_quaternion
    rng = np.random.default_rng(4)
    q = random_quaternion(rng, 50)
    first = quat_to_matrix(q)
    first[:] = 0.0  # what a caller does with its result is its own
    again = quat_to_matrix(q.copy())
    assert np.array_equal(again, quat_to_matrix(q))
    assert not np.any(np.all(again == 0.0, axis=(1, 2)))
    # The same bits as a conversion never seen before (a fresh array of other quaternions
    # in between, then the first again, and one too large to keep).
    other = quat_to_matrix(random_quaternion(rng, 50))
    assert not np.array_equal(other, again)
    big = random_quaternion(rng, 5000)
    assert np.array_equal(quat_to_matrix(big)[:50], quat_to_matrix(big[:50]))
    assert np.array_equal(quat_to_matrix(q), again)
    # A changed input is converted again, not answered from the last one.
    q2 = q.copy()
    q2[0] = [1.0, 0.0, 0.0, 0.0]
    assert np.array_equal(quat_to_matrix(q2)[0], np.eye(3))
