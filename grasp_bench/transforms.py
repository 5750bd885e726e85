"""Rigid transforms and quaternions in the conventions of DESIGN §3.

Quaternions are scalar-first ``(w, x, y, z)``, unit norm, canonical with ``w >= 0``.
Every function is vectorised over leading dimensions and computes in float64.
"""

from __future__ import annotations

import numpy as np


def canonical(q: np.ndarray) -> np.ndarray:
    """Normalise quaternions ``(..., 4)`` (w, x, y, z) and flip them so that ``w >= 0``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


#: The last conversion of up to _MEMO_SIZE numbers, kept to answer the same quaternions again:
#: the labeller converts each annealing step's rotations about nine times, a tenth of its time
#: (docs/measurements/2026-12-25-speed.md#where-the-labellers-time-goes).
_last: tuple[tuple[tuple[int, ...], bytes], np.ndarray] | None = None
_MEMO_SIZE = 4096


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)`` (w, x, y, z)."""
    global _last
    q = np.asarray(q, dtype=np.float64)
    key = (q.shape, q.tobytes()) if q.size <= _MEMO_SIZE else None
    last = _last
    if key is not None and last is not None and last[0] == key:
        return last[1].copy()
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    out = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    if key is not None:
        _last = (key, out.copy())  # a copy: the caller may write into what it is given
    return out


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Canonical unit quaternions ``(..., 4)`` (w, x, y, z) from rotation matrices."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(r, dtype=np.float64)
    xyzw = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    return canonical(xyzw[:, [3, 0, 1, 2]]).reshape(*r.shape[:-2], 4)


def random_quaternion(rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniformly random canonical unit quaternions: ``(4,)`` or ``(size, 4)``."""
    q = rng.normal(size=(4,) if size is None else (size, 4))
    return canonical(q)


def to_xyzw(q: np.ndarray) -> np.ndarray:
    """Scalar-last order ``(x, y, z, w)``, as pybullet and scipy take it."""
    return np.asarray(q, dtype=np.float64)[..., [1, 2, 3, 0]]


def from_xyzw(q: np.ndarray) -> np.ndarray:
    """Scalar-first canonical quaternions from scalar-last ``(x, y, z, w)``."""
    return canonical(np.asarray(q, dtype=np.float64)[..., [3, 0, 1, 2]])


def pose_matrix(position: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(..., 4, 4) homogeneous transforms from positions (..., 3) and quaternions (..., 4)."""
    position = np.asarray(position, dtype=np.float64)
    r = quat_to_matrix(q)
    m = np.zeros((*r.shape[:-2], 4, 4))
    m[..., :3, :3] = r
    m[..., :3, 3] = position
    m[..., 3, 3] = 1.0
    return m


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a b`` of quaternions (..., 4), w first, broadcast (not canonical:
    pass the result through ``canonical`` for storage)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)
