"""Host-side (numpy, float64) quaternion helpers for motion I/O and authoring. Quaternions are ``w, x, y, z``."""

from __future__ import annotations

import numpy as np


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a b`` of ``(..., 4)`` arrays."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def conj(q: np.ndarray) -> np.ndarray:
    """Conjugate of ``(..., 4)`` quaternions (the inverse of unit ones)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (axis times angle [rad]), ``(..., 3) -> (..., 4)``."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half), scale * rotvec], axis=-1)


def log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (short arc) of a unit quaternion, ``(..., 4) -> (..., 3)``."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0 / np.maximum(q[..., :1], 1e-300))
    return scale * v


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4)."""
    qv = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    return mul(mul(q, qv), conj(q))[..., 1:]


def yaw(angle) -> np.ndarray:
    """Quaternions (..., 4) of rotations by ``angle`` [rad] (...) about +z."""
    angle = np.asarray(angle, dtype=np.float64)
    return np.stack([np.cos(0.5 * angle), 0 * angle, 0 * angle, np.sin(0.5 * angle)], axis=-1)


def heading(q: np.ndarray) -> np.ndarray:
    """Heading (...) [rad]: the yaw about +z of the +x axis rotated by ``q`` (..., 4)."""
    x = rotate(q, np.broadcast_to(np.array([1.0, 0.0, 0.0]), q.shape[:-1] + (3,)))
    return np.arctan2(x[..., 1], x[..., 0])


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)``."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` (w >= 0) of rotation matrices ``(..., 3, 3)``, by Shepperd's method: the
    largest of 1 + trace and the 1 + 2 r_ii - trace is the pivot, so no division by a small number."""
    r = np.asarray(r, dtype=np.float64)
    t = np.trace(r, axis1=-2, axis2=-1)
    cand = np.stack([1 + t, 1 + 2 * r[..., 0, 0] - t, 1 + 2 * r[..., 1, 1] - t, 1 + 2 * r[..., 2, 2] - t], axis=-1)
    k = np.argmax(cand, axis=-1)
    p = np.take_along_axis(cand, k[..., None], -1)[..., 0]  # 4 q_k^2; each row below is 4 q_k q
    q = np.empty(r.shape[:-2] + (4,))
    wx, wy, wz = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]
    xy, xz, yz = r[..., 0, 1] + r[..., 1, 0], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1]
    rows = [np.stack([p, wx, wy, wz], -1), np.stack([wx, p, xy, xz], -1),
            np.stack([wy, xy, p, yz], -1), np.stack([wz, xz, yz, p], -1)]
    for i, row in enumerate(rows):
        q[k == i] = row[k == i]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``a`` to ``b`` (short arc) at fractions ``t`` (broadcast over ``(...)``)."""
    t = np.asarray(t, dtype=np.float64)[..., None]
    return mul(a, exp(t * log(mul(conj(a), b))))
