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

from .lie import quat_cumprod, quat_exp, quat_to_rot, so3_exp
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
        if self.backend == "numba":
            from . import _kernels
            tg, w, f = _kernels.build_grid(imu.t, imu.gyro, imu.acc, self.t0, self.t_end, bg)
            self._grid, self._w, self._f = tg, w, f
            self._R, self._y, self._Vy, self._Sy, self._VR, self._SR = _kernels.integrate(tg, w, f)
            return
        ts = imu.t
        i0 = int(np.searchsorted(ts, t0, side="right"))  # first sample strictly after t0
        i1 = int(np.searchsorted(ts, t_end, side="left"))  # first sample >= t_end
        inner = slice(i0, i1)
        # grid: t0, inner samples, t_end (t_end may equal t0: a one-node grid)
        tg = np.concatenate(([t0], ts[inner], [t_end])) if t_end > t0 else np.array([t0])
        w = np.empty((tg.shape[0], 3))
        f = np.empty((tg.shape[0], 3))
        w[1:-1] = imu.gyro[inner]
        f[1:-1] = imu.acc[inner]
        w[0], f[0] = _lerp_sample(imu, t0)
        w[-1], f[-1] = _lerp_sample(imu, tg[-1])
        w -= bg
        self._grid = tg
        self._w = w
        self._f = f
        n = tg.shape[0]
        h = np.diff(tg)
        q = np.empty((n, 4))
        q[0] = (1.0, 0.0, 0.0, 0.0)
        if n > 1:
            q[1:] = quat_exp(0.5 * (w[:-1] + w[1:]) * h[:, None])
            q = quat_cumprod(q)
        R = quat_to_rot(q)
        y = np.einsum("nij,nj->ni", R, f)
        # velocity-like and position-like integrals of y (3,) and of R (3, 3)
        Vy = np.zeros((n, 3))
        Sy = np.zeros((n, 3))
        VR = np.zeros((n, 3, 3))
        SR = np.zeros((n, 3, 3))
        if n > 1:
            dVy = 0.5 * h[:, None] * (y[:-1] + y[1:])
            Vy[1:] = np.cumsum(dVy, axis=0)
            dVR = 0.5 * h[:, None, None] * (R[:-1] + R[1:])
            VR[1:] = np.cumsum(dVR, axis=0)
            h2 = (h * h / 6.0)
            dSy = h[:, None] * Vy[:-1] + h2[:, None] * (2.0 * y[:-1] + y[1:])
            Sy[1:] = np.cumsum(dSy, axis=0)
            dSR = h[:, None, None] * VR[:-1] + h2[:, None, None] * (2.0 * R[:-1] + R[1:])
            SR[1:] = np.cumsum(dSR, axis=0)
        self._R, self._y, self._Vy, self._Sy, self._VR, self._SR = R, y, Vy, Sy, VR, SR

    def arrays(self) -> tuple:
        """(grid, w, f, R, y, Vy, Sy, VR, SR): the integrated nodes, for compiled kernels."""
        return self._grid, self._w, self._f, self._R, self._y, self._Vy, self._Sy, self._VR, self._SR

    @property
    def grid(self) -> np.ndarray:
        """Integration nodes (absolute times), s."""
        return self._grid

    def at(self, t) -> KinematicTerms:
        """Terms of eq. (3) at absolute times t (n,) in [t0, t_end]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InputError("t", "a finite 1-D array of query times", f"shape {t.shape}")
        tg = self._grid
        eps = 1e-9
        if t.size and (t.min() < self.t0 - eps or t.max() > self.t_end + eps):
            raise InputError("t", f"query times in [{self.t0!r}, {self.t_end!r}]",
                             f"[{t.min()!r}, {t.max()!r}]")
        if self.backend == "numba":
            from . import _kernels
            R, S, B = _kernels.eval_terms(np.ascontiguousarray(t), *self.arrays())
            return KinematicTerms(t - self.t0, R, S, B)
        n = tg.shape[0]
        if n == 1:
            m = t.shape[0]
            return KinematicTerms(t - self.t0, np.broadcast_to(np.eye(3), (m, 3, 3)).copy(),
                                  np.zeros((m, 3)), np.zeros((m, 3, 3)))
        k, d, R_t, y_t = self._partial_step(t)
        Rk = self._R[k]
        d2 = (d * d / 6.0)
        S = self._Sy[k] + d[:, None] * self._Vy[k] + d2[:, None] * (2.0 * self._y[k] + y_t)
        B = self._SR[k] + d[:, None, None] * self._VR[k] + d2[:, None, None] * (2.0 * Rk + R_t)
        return KinematicTerms(t - self.t0, R_t, S, B)

    def _partial_step(self, t: np.ndarray):
        """Node k with grid[k] <= t < grid[k+1], d = t - grid[k], R(t) and y(t) = R(t) f(t) from the
        interpolated samples (the partial step of the module doc, step 4).  Needs >= 2 nodes."""
        tg = self._grid
        k = np.clip(np.searchsorted(tg, t, side="right") - 1, 0, tg.shape[0] - 2)
        d = np.clip(t - tg[k], 0.0, None)
        a = (d / (tg[k + 1] - tg[k]))[:, None]
        w_t = self._w[k] + a * (self._w[k + 1] - self._w[k])
        f_t = self._f[k] + a * (self._f[k + 1] - self._f[k])
        R_t = self._R[k] @ so3_exp(0.5 * (self._w[k] + w_t) * d[:, None])
        return k, d, R_t, np.einsum("nij,nj->ni", R_t, f_t)

    def velocity_terms(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(Vy (n, 3), VR (n, 3, 3)): single integrals of R f and R at absolute times t.

        ``v_I(t) = v0 + dt g0 + Vy(t) - VR(t) b_a`` in RCS.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.backend == "numba":
            from . import _kernels
            return _kernels.eval_velocity(np.ascontiguousarray(t), *self.arrays())
        tg = self._grid
        n = tg.shape[0]
        if n == 1:
            return np.zeros((t.shape[0], 3)), np.zeros((t.shape[0], 3, 3))
        k, d, R_t, y_t = self._partial_step(t)
        Vy = self._Vy[k] + 0.5 * d[:, None] * (self._y[k] + y_t)
        VR = self._VR[k] + 0.5 * d[:, None, None] * (self._R[k] + R_t)
        return Vy, VR

    def linear_acceleration(self, g0: np.ndarray, acc_bias=None) -> np.ndarray:
        """(K, 3) linear acceleration R f + g0 (RCS, m/s^2) at the grid nodes."""
        y = self._y
        if acc_bias is not None:
            y = y - self._R @ np.asarray(acc_bias, dtype=float)
        return y + np.asarray(g0, dtype=float)

    @property
    def rotations(self) -> np.ndarray:
        """(K, 3, 3) IMU-to-RCS rotations at the grid nodes."""
        return self._R


def _lerp_sample(imu: ImuData, t: float) -> tuple[np.ndarray, np.ndarray]:
    ts = imu.t
    j = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.shape[0] - 2))
    a = (t - ts[j]) / (ts[j + 1] - ts[j])
    a = min(max(a, 0.0), 1.0)
    return (imu.gyro[j] + a * (imu.gyro[j + 1] - imu.gyro[j]),
            imu.acc[j] + a * (imu.acc[j + 1] - imu.acc[j]))
