"""IMU integration: orientation and the position basis of eq. (3) at any time.

With the RCS = IMU frame at ``t0`` and ``dt = t - t0``::

    p_I(t) = dt v0 + dt^2/2 g0 + S(t) - B(t) b_a        (eq. 3, gtsam bias sign)
    S(t)   = int_t0^t int_t0^s R_I(r) f(r) dr ds        (3,)   m
    B(t)   = int_t0^t int_t0^s R_I(r) dr ds             (3, 3) s^2
    R_I(t) : IMU-to-RCS rotation, R_I(t0) = I

``f`` is the measured specific force and ``b_a`` the accelerometer bias in gtsam's
convention (``corrected = measured - b_a``); the paper's bias compensation is
``-b_a``.

Second-order scheme (the literal rectangle rule of eq. 3 is first order and
costs ~18 % velocity error at 200 Hz over 0.4 s, see docs/design.md):

1. Grid = t0, every IMU sample strictly inside (t0, t_end), t_end; gyro and
   specific force linearly interpolated to the grid ends.
2. Rotation: midpoint rule per interval, ``R_{k+1} = R_k Exp((w_k + w_{k+1})/2 h_k)``;
   the product is a prefix scan over quaternions (log2 K vectorised passes).
3. ``y = R f`` (and ``Y = R`` for B) treated as linear on each interval; the
   single and double integrals of a linear function are exact:
   ``v_{k+1} = v_k + h/2 (y_k + y_{k+1})``, ``s_{k+1} = s_k + h v_k + h^2/6 (2 y_k + y_{k+1})``.
4. Any query time t in [t_k, t_{k+1}] uses the same formulas on the partial
   interval [t_k, t] with interpolated samples, so rolling-shutter and
   unsynchronised observations get second-order accurate terms too.

The solvers only need an object with ``at(t) -> KinematicTerms`` (``t0`` and
``gyro_bias`` attributes optional), so exact or alternative kinematics can be
injected (see :class:`KinematicTerms`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .lie import so3_log
from .types import ImuData
from .backend import resolve
from .errors import InputError
from ._checks import finite_scalar, float_array

__all__ = ["KinematicTerms", "Kinematics", "ImuKinematics"]


@dataclass(frozen=True, eq=False)
class KinematicTerms:
    """Terms of eq. (3) at n query times (relative to the window's t0).

    dt (n,) s; R (n, 3, 3) IMU-to-RCS; S (n, 3) m; B (n, 3, 3) s^2.
    """

    dt: np.ndarray
    R: np.ndarray
    S: np.ndarray
    B: np.ndarray


class Kinematics(Protocol):
    t0: float

    def at(self, t: np.ndarray) -> KinematicTerms:  # pragma: no cover - protocol
        ...


class ImuKinematics:
    """Second-order integration of IMU samples from ``t0`` to ``t_end``.

    gyro_bias (3,) rad/s is removed from the gyroscope before integration.
    Query with :meth:`at` for any times in [t0, t_end].
    """

    def __init__(self, imu: ImuData, t0: float, t_end: float, gyro_bias=None, backend: str | None = None):
        if not isinstance(imu, ImuData):
            raise InputError("imu", "an ImuData", type(imu).__name__)
        t0 = finite_scalar("t0", t0)
        t_end = finite_scalar("t_end", t_end)
        if t_end < t0:
            raise InputError("t_end", f">= t0 = {t0!r}", repr(t_end))
        if imu.t[0] > t0 + 1e-12 or imu.t[-1] < t_end - 1e-12:
            raise InputError("imu.t", f"samples covering [{t0!r}, {t_end!r}]", f"[{imu.t[0]!r}, {imu.t[-1]!r}]")
        self.t0 = float(t0)
        self.t_end = float(t_end)
        bg = np.zeros(3) if gyro_bias is None else np.array(float_array("gyro_bias", gyro_bias, (3,)))
        self.gyro_bias = bg
        self.backend = resolve(backend)
        self._q = None     # numpy path: (4, K) node quaternions; None on the compiled path
        self._aos = None   # numpy path: the node arrays as (K, 3) / (K, 3, 3), built on demand
        self._step_memo = None  # numpy path: (times, partial step) of the last query
        if self.backend == "numba":
            from . import _kernels
            tg, w, f = _kernels.build_grid(imu.t, imu.gyro, imu.acc, self.t0, self.t_end, bg)
            self._grid, self._w, self._f = tg, w, f
            self._R, self._y, self._Vy, self._Sy, self._VR, self._SR = _kernels.integrate(tg, w, f)
            return
        ts = imu.t
        i0 = int(ts.searchsorted(t0, side="right"))   # first sample strictly after t0
        i1 = int(ts.searchsorted(t_end, side="left"))  # first sample >= t_end
        # grid: t0, inner samples, t_end (t_end may equal t0: a one-node grid)
        n = i1 - i0 + 2 if t_end > t0 else 1
        tg = np.empty(n)
        tg[0] = t0
        tg[n - 1] = t_end
        tg[1:n - 1] = ts[i0:i1]
        # samples as rows (gyro x y z, specific force x y z) x nodes: every step below is a few numpy calls over
        # the whole grid with the nodes on the fast axis
        wf = np.empty((6, n))
        wf[0:3, 1:n - 1] = imu.gyro[i0:i1].T
        wf[3:6, 1:n - 1] = imu.acc[i0:i1].T
        wf[:, [0, n - 1]] = _lerp_ends(imu, t0, tg[n - 1])
        wf[0:3] -= bg[:, None]
        self._grid = tg
        self._wf = wf
        w, f = wf[0:3], wf[3:6]
        h = tg[1:] - tg[:-1]
        # midpoint rotation increments, their prefix product, R at every node (rows: R flattened row-major)
        q = np.empty((4, n))
        q[:, 0] = (1.0, 0.0, 0.0, 0.0)
        if n > 1:
            q[:, 1:] = _quat_exp(0.5 * (w[:, :-1] + w[:, 1:]) * h)
            q = _quat_cumprod(q)
        self._q = q
        # Y = [R f (3); R (9)] per node; V, S: its single and double integrals (velocity- and position-like)
        Y = np.empty((12, n))
        _quat_to_rot_rows(q, out=Y[3:12])
        Y[0:3] = np.einsum("ijn,jn->in", Y[3:12].reshape(3, 3, n), f)
        V = np.empty((12, n))
        S = np.empty((12, n))
        V[:, 0] = 0.0
        S[:, 0] = 0.0
        if n > 1:
            Ys = Y[:, :-1] + Y[:, 1:]                                            # y_k + y_k+1
            np.cumsum(Ys * (0.5 * h), axis=1, out=V[:, 1:])
            Ys += Y[:, :-1]                                                      # 2 y_k + y_k+1
            Ys *= h * h / 6.0
            Ys += h * V[:, :-1]
            np.cumsum(Ys, axis=1, out=S[:, 1:])
        self._Y, self._V, self._S = Y, V, S

    def _nodes(self) -> tuple:
        """(w, f, R, y, Vy, Sy, VR, SR) at the nodes as (K, 3) / (K, 3, 3) arrays, built once on demand."""
        if self._aos is None:
            n = self._grid.shape[0]
            Y, V, S = self._Y, self._V, self._S

            def mat(a):
                return np.ascontiguousarray(a[3:12].T).reshape(n, 3, 3)

            self._aos = (np.ascontiguousarray(self._wf[0:3].T), np.ascontiguousarray(self._wf[3:6].T), mat(Y),
                         np.ascontiguousarray(Y[0:3].T), np.ascontiguousarray(V[0:3].T),
                         np.ascontiguousarray(S[0:3].T), mat(V), mat(S))
        return self._aos

    def arrays(self) -> tuple:
        """(grid, w, f, R, y, Vy, Sy, VR, SR): the integrated nodes, for compiled kernels."""
        if self.backend == "numba":
            return self._grid, self._w, self._f, self._R, self._y, self._Vy, self._Sy, self._VR, self._SR
        return (self._grid, *self._nodes())

    @property
    def grid(self) -> np.ndarray:
        """Integration nodes (absolute times), s."""
        return self._grid

    def at(self, t) -> KinematicTerms:
        """Terms of eq. (3) at absolute times t (n,) in [t0, t_end]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or not np.isfinite(t).all():
            raise InputError("t", "a finite 1-D array of query times", f"shape {t.shape}")
        eps = 1e-9
        if t.size and (t.min() < self.t0 - eps or t.max() > self.t_end + eps):
            raise InputError("t", f"query times in [{self.t0!r}, {self.t_end!r}]",
                             f"[{t.min()!r}, {t.max()!r}]")
        if self.backend == "numba":
            from . import _kernels
            R, S, B = _kernels.eval_terms(np.ascontiguousarray(t), *self.arrays())
            return KinematicTerms(t - self.t0, R, S, B)
        m = t.shape[0]
        if self._grid.shape[0] == 1:
            return KinematicTerms(t - self.t0, np.broadcast_to(np.eye(3), (m, 3, 3)).copy(),
                                  np.zeros((m, 3)), np.zeros((m, 3, 3)))
        k, d, Y_t = self._partial_step(t)
        Y_k = self._Y.take(k, axis=1)
        SB = self._S.take(k, axis=1) + d * self._V.take(k, axis=1) + (d * d / 6.0) * (2.0 * Y_k + Y_t)
        return KinematicTerms(t - self.t0, np.ascontiguousarray(Y_t[3:12].T).reshape(m, 3, 3),
                              np.ascontiguousarray(SB[0:3].T), np.ascontiguousarray(SB[3:12].T).reshape(m, 3, 3))

    def _partial_step(self, t: np.ndarray):
        """Node k with grid[k] <= t < grid[k+1], d = t - grid[k] and Y(t) = [R(t) f(t); R(t)] (12, n) from the
        interpolated samples (the partial step of the module doc, step 4: the node's quaternion times the
        midpoint increment over [t_k, t]).  Needs >= 2 nodes."""
        memo = self._step_memo
        if memo is not None and memo[0].shape == t.shape and np.array_equal(memo[0], t):
            return memo[1]
        tg = self._grid
        n = t.shape[0]
        k = tg.searchsorted(t, side="right") - 1
        np.minimum(k, tg.shape[0] - 2, out=k)
        np.maximum(k, 0, out=k)
        d = np.maximum(t - tg[k], 0.0)
        a = d / (tg[k + 1] - tg[k])
        wf_k = self._wf.take(k, axis=1)
        wf_t = wf_k + a * (self._wf.take(k + 1, axis=1) - wf_k)
        q_k = self._q.take(k, axis=1)
        q_t = _quat_mul(q_k, _quat_exp(0.5 * (wf_k[0:3] + wf_t[0:3]) * d))
        Y_t = np.empty((12, n))
        _quat_to_rot_rows(q_t, out=Y_t[3:12])
        Y_t[0:3] = np.einsum("ijn,jn->in", Y_t[3:12].reshape(3, 3, n), wf_t[3:6])
        # the solvers ask at() and velocity_terms() for the same times (global shutter: the frame times)
        self._step_memo = (t.copy(), (k, d, Y_t))
        return k, d, Y_t

    def velocity_terms(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(Vy (n, 3), VR (n, 3, 3)): single integrals of R f and R at absolute times t.

        ``v_I(t) = v0 + dt g0 + Vy(t) - VR(t) b_a`` in RCS.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.backend == "numba":
            from . import _kernels
            return _kernels.eval_velocity(np.ascontiguousarray(t), *self.arrays())
        m = t.shape[0]
        if self._grid.shape[0] == 1:
            return np.zeros((m, 3)), np.zeros((m, 3, 3))
        k, d, Y_t = self._partial_step(t)
        V = self._V.take(k, axis=1) + 0.5 * d * (self._Y.take(k, axis=1) + Y_t)
        return np.ascontiguousarray(V[0:3].T), np.ascontiguousarray(V[3:12].T).reshape(m, 3, 3)

    def linear_acceleration(self, g0: np.ndarray, acc_bias=None) -> np.ndarray:
        """(K, 3) linear acceleration R f + g0 (RCS, m/s^2) at the grid nodes."""
        if self.backend == "numba":
            R, y = self._R, self._y
        else:
            R, y = self._nodes()[2:4]
        if acc_bias is not None:
            y = y - R @ np.asarray(acc_bias, dtype=float)
        return y + np.asarray(g0, dtype=float)

    @property
    def rotations(self) -> np.ndarray:
        """(K, 3, 3) IMU-to-RCS rotations at the grid nodes."""
        return self._R if self.backend == "numba" else self._nodes()[2]

    def rotation_vectors(self) -> np.ndarray:
        """(K, 3) rotation vectors (angle in [0, pi], rad) of the node rotations: Log(R_I(t_k))."""
        if self._q is None:
            return so3_log(self.rotations)
        q = self._q
        # angle 2 atan2(|v|, |w|) along v, with the sign of w (q and -q are the same rotation); |v| -> 0 gives
        # 2 / |w| (atan2 is exact to the last digit there), and v = 0 gives 0
        s = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        scale = np.arctan2(s, np.abs(q[0]))
        scale /= np.maximum(s, 1e-300)
        np.copysign(scale, q[0], out=scale)
        scale *= 2.0
        return (q[1:4] * scale).T


#: (9, 16) map from the products q_i q_j (i, j in w x y z, row-major) to R (row-major) of a unit quaternion
_QUAT_TO_ROT = np.zeros((9, 16))
for _r, _c, _terms in ((0, 0, ((0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1))), (0, 1, ((1, 2, 2), (0, 3, -2))),
                       (0, 2, ((1, 3, 2), (0, 2, 2))), (1, 0, ((1, 2, 2), (0, 3, 2))),
                       (1, 1, ((0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1))), (1, 2, ((2, 3, 2), (0, 1, -2))),
                       (2, 0, ((1, 3, 2), (0, 2, -2))), (2, 1, ((2, 3, 2), (0, 1, 2))),
                       (2, 2, ((0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)))):
    for _i, _j, _v in _terms:
        _QUAT_TO_ROT[3 * _r + _c, 4 * _i + _j] = _v

#: (4, 16) Hamilton product: (a b)_i = sum_jk _HAMILTON[i, 4 j + k] a_j b_k  (w x y z)
_HAMILTON = np.zeros((4, 16))
for _i, _j, _k, _v in ((0, 0, 0, 1), (0, 1, 1, -1), (0, 2, 2, -1), (0, 3, 3, -1),
                       (1, 0, 1, 1), (1, 1, 0, 1), (1, 2, 3, 1), (1, 3, 2, -1),
                       (2, 0, 2, 1), (2, 1, 3, -1), (2, 2, 0, 1), (2, 3, 1, 1),
                       (3, 0, 3, 1), (3, 1, 2, 1), (3, 2, 1, -1), (3, 3, 0, 1)):
    _HAMILTON[_i, 4 * _j + _k] = _v


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a_i b_i of (4, n) quaternions (w x y z): the 16 component products, then one (4, 16)
    matrix product."""
    return _HAMILTON @ (a[:, None, :] * b[None, :, :]).reshape(16, a.shape[1])


def _quat_to_rot_rows(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rotation matrices of (4, n) unit quaternions as rows (9, n), row-major, written into ``out``."""
    return np.matmul(_QUAT_TO_ROT, (q[:, None, :] * q[None, :, :]).reshape(16, q.shape[1]), out=out)


def _quat_exp(phi: np.ndarray) -> np.ndarray:
    """(3, n) rotation vectors -> (4, n) unit quaternions (w x y z)."""
    th = np.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    half = 0.5 * th
    out = np.empty((4, phi.shape[1]))
    np.cos(half, out=out[0])
    # sin(th/2)/th: sin is accurate to the last digit for tiny arguments (sin(x)/x = 1 - x^2/6), so no series
    # is needed; th = 0 gives 0 / tiny = 0, the exact vector part
    k = np.sin(half)
    k /= np.maximum(th, 1e-300)
    np.multiply(phi, k, out=out[1:4])
    return out


def _quat_cumprod(q: np.ndarray) -> np.ndarray:
    """Inclusive prefix product ``q[:, 0] q[:, 1] ... q[:, k]`` of (4, n) quaternions, normalised.

    Hillis-Steele scan: ceil(log2 n) passes, each one Hamilton product of every node with the node d
    before it (the 16 component products, then one (4, 16) matrix product), instead of a Python loop over
    samples; exact up to rounding because the product is associative.
    """
    out = q.copy()
    n = out.shape[1]
    d = 1
    while d < n:
        out[:, d:] = _quat_mul(out[:, :n - d], out[:, d:])
        d *= 2
    out /= np.sqrt(np.einsum("in,in->n", out, out))
    return out


def _lerp_ends(imu: ImuData, t0: float, t1: float) -> np.ndarray:
    """(6, 2) gyro and specific force linearly interpolated at t0 and t1 (clamped to the samples)."""
    ts = imu.t
    last = ts.shape[0] - 2
    j0, j1 = (min(max(j - 1, 0), last) for j in ts.searchsorted((t0, t1), side="right").tolist())
    idx = [j0, j0 + 1, j1, j1 + 1]
    ta, tb, tc, td = ts[idx].tolist()
    a = np.array((min(max((t0 - ta) / (tb - ta), 0.0), 1.0), min(max((t1 - tc) / (td - tc), 0.0), 1.0)))
    s = np.concatenate((imu.gyro[idx], imu.acc[idx]), axis=1)                # (4, 6): samples j0, j0+1, j1, j1+1
    return (s[0::2] + a[:, None] * (s[1::2] - s[0::2])).T
