"""Compiled (numba) kernels of the closed-form hot path.

Same arithmetic as the numpy reference (``kinematics.py``, ``closed_form/p2o.py``),
written as loops so that a window is one pass over the IMU grid and one pass
over the observations, with no temporaries:

* :func:`integrate` -- the second-order IMU integration of ``kinematics.py``
  (midpoint rotation, exact integrals of piecewise-linear ``R f`` and ``R``).
* :func:`eval_terms` -- R_I, S, B (and the velocity terms) at arbitrary times.
* :func:`rotation_stats` -- largest rotation and rotation-vector spread over the nodes.

The p2o solve itself (built on these) is :mod:`visfm_gtsam._p2o_kernels`.

Kernels are compiled lazily with ``cache=True`` (numba's on-disk cache).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["build_grid", "integrate", "eval_terms", "eval_velocity", "rotation_stats"]


# Taylor coefficients of sin(th)/th and (1 - cos th)/th^2 in th^2
_A1, _A2, _A3, _A4 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_B1, _B2, _B3, _B4 = -1.0 / 24.0, 1.0 / 720.0, -1.0 / 40320.0, 1.0 / 3628800.0


@njit(cache=True, inline="always")
def _rodrigues(px, py, pz, out):
    th2 = px * px + py * py + pz * pz
    if th2 < 1e-4:
        # |th| < 0.01 rad (an IMU step below 8 rad/s at 800 Hz): Taylor series of sin(th)/th and
        # (1 - cos th)/th^2 to th^8; the first omitted term is < 3e-28, below double rounding
        a = 1.0 + th2 * (_A1 + th2 * (_A2 + th2 * (_A3 + th2 * _A4)))
        b = 0.5 + th2 * (_B1 + th2 * (_B2 + th2 * (_B3 + th2 * _B4)))
    else:
        th = np.sqrt(th2)
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th2
    # R = I + a K + b K^2,  K^2 = p p^T - th2 I
    out[0, 0] = 1.0 + b * (px * px - th2)
    out[1, 1] = 1.0 + b * (py * py - th2)
    out[2, 2] = 1.0 + b * (pz * pz - th2)
    out[0, 1] = -a * pz + b * px * py
    out[1, 0] = a * pz + b * px * py
    out[0, 2] = a * py + b * px * pz
    out[2, 0] = -a * py + b * px * pz
    out[1, 2] = -a * px + b * py * pz
    out[2, 1] = a * px + b * py * pz


# The product with one matrix of a stack, indexed in place: a slice such as R[k] passed to a helper
# costs ~100 ns per call in numba (a view with its reference count), more than the product itself.
@njit(cache=True, inline="always")
def _matmul3_stack_left(As, ka, B, out):
    """out = As[ka] @ B."""
    for i in range(3):
        for j in range(3):
            out[i, j] = As[ka, i, 0] * B[0, j] + As[ka, i, 1] * B[1, j] + As[ka, i, 2] * B[2, j]


@njit(cache=True)
def build_grid(ts, gyro, acc, t0, t_end, bg):
    """Integration nodes t0, samples strictly inside (t0, t_end), t_end; samples interpolated at the ends."""
    K = ts.shape[0]
    i0 = np.searchsorted(ts, t0, side="right")
    i1 = np.searchsorted(ts, t_end, side="left")
    n = (i1 - i0) + 2 if t_end > t0 else 1
    tg = np.empty(n)
    w = np.empty((n, 3))
    f = np.empty((n, 3))
    ends = (0, n - 1)
    for e in range(2 if n > 1 else 1):
        idx = ends[e]
        t = t0 if e == 0 else t_end
        j = np.searchsorted(ts, t, side="right") - 1
        if j < 0:
            j = 0
        if j > K - 2:
            j = K - 2
        a = (t - ts[j]) / (ts[j + 1] - ts[j])
        if a < 0.0:
            a = 0.0
        if a > 1.0:
            a = 1.0
        tg[idx] = t
        for i in range(3):
            w[idx, i] = gyro[j, i] + a * (gyro[j + 1, i] - gyro[j, i]) - bg[i]
            f[idx, i] = acc[j, i] + a * (acc[j + 1, i] - acc[j, i])
    for k in range(i0, i1):
        idx = k - i0 + 1
        tg[idx] = ts[k]
        for i in range(3):
            w[idx, i] = gyro[k, i] - bg[i]
            f[idx, i] = acc[k, i]
    return tg, w, f


@njit(cache=True)
def integrate(tg, w, f):
    """Grid integration; returns R, y = R f, Vy, Sy, VR, SR at the nodes (one pass)."""
    n = tg.shape[0]
    R = np.empty((n, 3, 3))
    y = np.empty((n, 3))
    Vy = np.empty((n, 3))
    Sy = np.empty((n, 3))
    VR = np.empty((n, 3, 3))
    SR = np.empty((n, 3, 3))
    E = np.empty((3, 3))
    for i in range(3):
        Vy[0, i] = 0.0
        Sy[0, i] = 0.0
        y[0, i] = f[0, i]
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
            VR[0, i, j] = 0.0
            SR[0, i, j] = 0.0
    for k in range(n - 1):
        h = tg[k + 1] - tg[k]
        _rodrigues(0.5 * (w[k, 0] + w[k + 1, 0]) * h, 0.5 * (w[k, 1] + w[k + 1, 1]) * h,
                   0.5 * (w[k, 2] + w[k + 1, 2]) * h, E)
        for i in range(3):
            for j in range(3):
                R[k + 1, i, j] = R[k, i, 0] * E[0, j] + R[k, i, 1] * E[1, j] + R[k, i, 2] * E[2, j]
        h2 = h * h / 6.0
        for i in range(3):
            y[k + 1, i] = R[k + 1, i, 0] * f[k + 1, 0] + R[k + 1, i, 1] * f[k + 1, 1] + R[k + 1, i, 2] * f[k + 1, 2]
            Vy[k + 1, i] = Vy[k, i] + 0.5 * h * (y[k, i] + y[k + 1, i])
            Sy[k + 1, i] = Sy[k, i] + h * Vy[k, i] + h2 * (2.0 * y[k, i] + y[k + 1, i])
            for j in range(3):
                VR[k + 1, i, j] = VR[k, i, j] + 0.5 * h * (R[k, i, j] + R[k + 1, i, j])
                SR[k + 1, i, j] = SR[k, i, j] + h * VR[k, i, j] + h2 * (2.0 * R[k, i, j] + R[k + 1, i, j])
    return R, y, Vy, Sy, VR, SR


@njit(cache=True, inline="always")
def _locate(tg, t, k):
    """The interval of t: the largest k in [0, n-2] with tg[k] <= t (0 if t < tg[0]), i.e.
    ``clip(searchsorted(tg, t, "right") - 1, 0, n - 2)``, searched from the hint k by galloping then
    bisection: O(1) for the next observation of a time-sorted window, O(log n) at worst."""
    last = tg.shape[0] - 2
    if k > last:
        k = last
    if k < 0:
        k = 0
    if tg[k] <= t:
        if k == last or t < tg[k + 1]:
            return k
        lo = k + 1                      # tg[lo] <= t
        step = 1
        hi = lo + step
        while hi <= last and tg[hi] <= t:
            lo = hi
            step *= 2
            hi = lo + step
        if hi > last:
            if tg[last] <= t:
                return last
            hi = last
    else:
        hi = k                          # tg[hi] > t
        step = 1
        lo = hi - step
        while lo > 0 and tg[lo] > t:
            hi = lo
            step *= 2
            lo = hi - step
        if lo <= 0:
            if tg[0] > t:
                return 0
            lo = 0
    while hi - lo > 1:                  # tg[lo] <= t < tg[hi]
        mid = (lo + hi) >> 1
        if tg[mid] <= t:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def _partial_step(t, tg, w, f, R, Rt, E, fo, k_hint):
    """Node k with tg[k] <= t < tg[k+1] (searched from k_hint) and the partial step to t: fills R(t)
    into Rt and the interpolated specific force into fo (3,); returns (k, d = t - tg[k]).  Needs >= 2
    nodes."""
    k = _locate(tg, t, k_hint)
    d = t - tg[k]
    if d < 0.0:
        d = 0.0
    a = d / (tg[k + 1] - tg[k])
    wx = w[k, 0] + a * (w[k + 1, 0] - w[k, 0])
    wy = w[k, 1] + a * (w[k + 1, 1] - w[k, 1])
    wz = w[k, 2] + a * (w[k + 1, 2] - w[k, 2])
    _rodrigues(0.5 * (w[k, 0] + wx) * d, 0.5 * (w[k, 1] + wy) * d, 0.5 * (w[k, 2] + wz) * d, E)
    _matmul3_stack_left(R, k, E, Rt)
    for i in range(3):
        fo[i] = f[k, i] + a * (f[k + 1, i] - f[k, i])
    return k, d


@njit(cache=True)
def eval_terms(ts, tg, w, f, R, y, Vy, Sy, VR, SR):
    """R_I (n,3,3), S (n,3), B (n,3,3) at times ts (sorted times are found in O(1) each)."""
    m = ts.shape[0]
    Ro = np.empty((m, 3, 3))
    So = np.empty((m, 3))
    Bo = np.empty((m, 3, 3))
    if tg.shape[0] == 1:
        for n in range(m):
            for i in range(3):
                So[n, i] = 0.0
                for j in range(3):
                    Ro[n, i, j] = 1.0 if i == j else 0.0
                    Bo[n, i, j] = 0.0
        return Ro, So, Bo
    E = np.empty((3, 3))
    fo = np.empty(3)
    Rt = np.empty((3, 3))
    k = 0
    for n in range(m):
        k, d = _partial_step(ts[n], tg, w, f, R, Rt, E, fo, k)
        d2 = d * d / 6.0
        for i in range(3):
            yt = Rt[i, 0] * fo[0] + Rt[i, 1] * fo[1] + Rt[i, 2] * fo[2]
            So[n, i] = Sy[k, i] + d * Vy[k, i] + d2 * (2.0 * y[k, i] + yt)
            for j in range(3):
                Ro[n, i, j] = Rt[i, j]
                Bo[n, i, j] = SR[k, i, j] + d * VR[k, i, j] + d2 * (2.0 * R[k, i, j] + Rt[i, j])
    return Ro, So, Bo


@njit(cache=True)
def eval_velocity(ts, tg, w, f, R, y, Vy, Sy, VR, SR):
    """Single integrals Vy (n,3) of R f and VR (n,3,3) of R at times ts."""
    m = ts.shape[0]
    n = tg.shape[0]
    Vo = np.zeros((m, 3))
    VRo = np.zeros((m, 3, 3))
    E = np.empty((3, 3))
    Rt = np.empty((3, 3))
    if n == 1:
        return Vo, VRo
    fo = np.empty(3)
    k = 0
    for i in range(m):
        k, d = _partial_step(ts[i], tg, w, f, R, Rt, E, fo, k)
        for r in range(3):
            yt = Rt[r, 0] * fo[0] + Rt[r, 1] * fo[1] + Rt[r, 2] * fo[2]
            Vo[i, r] = Vy[k, r] + 0.5 * d * (y[k, r] + yt)
            for c in range(3):
                VRo[i, r, c] = VR[k, r, c] + 0.5 * d * (R[k, r, c] + Rt[r, c])
    return Vo, VRo


@njit(cache=True)
def rotation_stats(R):
    """(max rotation angle rad, 3x3 covariance of rotation vectors) over a stack of rotations."""
    n = R.shape[0]
    phi = np.zeros((n, 3))
    mx = 0.0
    for k in range(n):
        # angle from atan2(sin, cos) (accurate for small angles, unlike arccos of the trace)
        vx = R[k, 2, 1] - R[k, 1, 2]
        vy = R[k, 0, 2] - R[k, 2, 0]
        vz = R[k, 1, 0] - R[k, 0, 1]
        s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
        c = 0.5 * (R[k, 0, 0] + R[k, 1, 1] + R[k, 2, 2] - 1.0)
        th = np.arctan2(s, c)
        sc = 0.5 if th < 1e-8 else 0.5 * th / s if s > 1e-12 else 0.0
        phi[k, 0] = sc * vx
        phi[k, 1] = sc * vy
        phi[k, 2] = sc * vz
        if th > mx:
            mx = th
    mean = np.zeros(3)
    for k in range(n):
        for i in range(3):
            mean[i] += phi[k, i] / n
    cov = np.zeros((3, 3))
    for k in range(n):
        for i in range(3):
            for j in range(3):
                cov[i, j] += (phi[k, i] - mean[i]) * (phi[k, j] - mean[j]) / n
    return mx, cov
