"""Batched SO(3) helpers in plain numpy (no gtsam).

Quaternions are ``[w, x, y, z]`` (Hamilton, active rotation ``x' = R x``).
Every function works on stacks: ``phi (n, 3)``, ``q (n, 4)``, ``R (n, 3, 3)``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "skew",
    "so3_exp",
    "so3_log",
    "quat_exp",
    "quat_mul",
    "quat_to_rot",
    "rot_to_quat",
    "quat_cumprod",
    "angle_between",
]


def skew(v: np.ndarray) -> np.ndarray:
    """(n, 3) -> (n, 3, 3) cross-product matrices; also accepts a single (3,)."""
    v = np.asarray(v, dtype=float)
    single = v.ndim == 1
    v = np.atleast_2d(v)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out[0] if single else out


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, (n, 3) rotation vectors -> (n, 3, 3); Taylor series near 0."""
    phi = np.asarray(phi, dtype=float)
    single = phi.ndim == 1
    phi = np.atleast_2d(phi)
    th2 = np.einsum("ni,ni->n", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0 + th2 * th2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = skew(phi)
    R = np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)
    return R[0] if single else R


def so3_log(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) -> (n, 3) rotation vectors (angle in [0, pi])."""
    R = np.asarray(R, dtype=float)
    single = R.ndim == 2
    q = rot_to_quat(R[None] if single else R)
    w = np.clip(q[:, 0], -1.0, 1.0)
    xyz = q[:, 1:]
    s = np.linalg.norm(xyz, axis=1)
    ang = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(np.abs(w) < 1e-300, 1.0, w), ang / np.where(small, 1.0, s))
    out = xyz * scale[:, None]
    return out[0] if single else out


def quat_exp(phi: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors -> (n, 4) unit quaternions."""
    phi = np.atleast_2d(np.asarray(phi, dtype=float))
    th2 = np.einsum("ni,ni->n", phi, phi)
    th = np.sqrt(th2)
    half = 0.5 * th
    small = th < 1e-4
    # sin(th/2)/th
    k = np.where(small, 0.5 - th2 / 48.0, np.sin(half) / np.where(small, 1.0, th))
    out = np.empty((phi.shape[0], 4))
    out[:, 0] = np.cos(half)
    out[:, 1:] = phi * k[:, None]
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product, broadcasting over leading dims."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_cumprod(q: np.ndarray) -> np.ndarray:
    """Inclusive prefix product ``q[0] q[1] ... q[k]`` for every k.

    Hillis-Steele scan: ceil(log2 n) vectorised passes instead of a Python loop
    over samples; exact up to rounding because the product is associative.
    """
    out = np.array(q, dtype=float, copy=True)
    n = out.shape[0]
    d = 1
    while d < n:
        out[d:] = quat_mul(out[:-d], out[d:])
        d *= 2
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions -> (n, 3, 3)."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    R[:, 0, 0] = 1 - 2 * (yy + zz)
    R[:, 0, 1] = 2 * (xy - wz)
    R[:, 0, 2] = 2 * (xz + wy)
    R[:, 1, 0] = 2 * (xy + wz)
    R[:, 1, 1] = 1 - 2 * (xx + zz)
    R[:, 1, 2] = 2 * (yz - wx)
    R[:, 2, 0] = 2 * (xz - wy)
    R[:, 2, 1] = 2 * (yz + wx)
    R[:, 2, 2] = 1 - 2 * (xx + yy)
    return R


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) -> (n, 4) with w >= 0 (Shepperd's method, numerically stable)."""
    R = np.asarray(R, dtype=float)
    single = R.ndim == 2
    R = R[None] if single else R
    n = R.shape[0]
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    diag = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(diag, axis=1)
    q = np.empty((n, 4))
    for case in range(4):
        m = k == case
        if not np.any(m):
            continue
        r = R[m]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + tr[m])
            q[m, 0] = 0.25 * s
            q[m, 1] = (r[:, 2, 1] - r[:, 1, 2]) / s
            q[m, 2] = (r[:, 0, 2] - r[:, 2, 0]) / s
            q[m, 3] = (r[:, 1, 0] - r[:, 0, 1]) / s
        elif case == 1:
            s = 2.0 * np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2])
            q[m, 0] = (r[:, 2, 1] - r[:, 1, 2]) / s
            q[m, 1] = 0.25 * s
            q[m, 2] = (r[:, 0, 1] + r[:, 1, 0]) / s
            q[m, 3] = (r[:, 0, 2] + r[:, 2, 0]) / s
        elif case == 2:
            s = 2.0 * np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2])
            q[m, 0] = (r[:, 0, 2] - r[:, 2, 0]) / s
            q[m, 1] = (r[:, 0, 1] + r[:, 1, 0]) / s
            q[m, 2] = 0.25 * s
            q[m, 3] = (r[:, 1, 2] + r[:, 2, 1]) / s
        else:
            s = 2.0 * np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1])
            q[m, 0] = (r[:, 1, 0] - r[:, 0, 1]) / s
            q[m, 1] = (r[:, 0, 2] + r[:, 2, 0]) / s
            q[m, 2] = (r[:, 1, 2] + r[:, 2, 1]) / s
            q[m, 3] = 0.25 * s
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q[0] if single else q


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between vectors along the last axis, robust near 0 and pi."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.arctan2(cross, dot)
