"""Compiled (numba) kernels of the closed-form hot path; p2o in one kernel call.

Same arithmetic as the numpy reference (``kinematics.py``, ``closed_form/p2o.py``,
``closed_form/gravity.py``, ``closed_form/common.py``), written as loops so that
a window costs one pass over the IMU grid, one pass over the observations to
build the reduced system and one to back-substitute, with no per-observation
temporaries beyond the bearings and the outputs.  :func:`p2o_solve` chains the
steps; each step is also a kernel of its own (the benchmark times them one by
one):

1. :func:`build_grid` / :func:`integrate`: second-order IMU integration of
   ``kinematics.py`` (midpoint rotation, exact integrals of piecewise-linear
   ``R f`` and ``R``); :func:`eval_terms` / :func:`eval_velocity` evaluate the
   terms at any time (also used by :class:`visfm_gtsam.kinematics.ImuKinematics`
   and so by o2o).
2. :func:`point_index`: point ids -> dense sorted indices.
3. :func:`p2o_accumulate`: the reduced normal equations (A, b) of eq. (7) and
   the point maps (K, k) of eq. (8).  ``V = [dt I, h I, -Bt]`` (h = dt^2/2,
   Bt = B - h I) is the same for every observation of one time, so the
   kinematics are evaluated once per run of equal times, and ``sum V^T V``,
   ``sum V^T c`` and the depth term ``sum w w^T`` (w = V^T q) are formed per
   run from ``sum q q^T`` and ``sum q (q.c)``; per point the kernel keeps one
   packed row of sums (count, dt, h, q q^T, dt q q^T, h q q^T, c, q (q.c), q
   and, with bias, Bt and q q^T Bt), then ``H = (sum P)^-1``, ``K = H F``,
   ``k = H e`` and the Schur update of (A, b).
4. :func:`reduced_solve`: the exact solve with or without ``|g0| = gamma``
   (Jacobi-scaled eigen-decomposition, covariance form, the 3x3 secular
   equation by safeguarded Newton: :mod:`visfm_gtsam.closed_form.gravity`).
5. :func:`p2o_backsubstitute`: points ``m = K z' - k``, depths, point-to-ray
   residuals, parallax.
6. The numbers the gates need: rotation statistics over the IMU nodes, the
   frame-to-frame acceleration variation, cheirality, residual RMS.

Times between the steps are read with ``time.perf_counter`` through numba's
object mode (a fraction of a microsecond per reading; `tests/closed_form/test_backends.py`
checks that the split adds up to less than the whole call).  Kernels are compiled lazily with
``cache=True`` (numba's on-disk cache).  They live in this one file on purpose:
numba's cache of a kernel is invalidated by changes to its own file only, so a
kernel calling into another file would keep running stale compiled code after
that file is edited.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit, objmode

__all__ = ["build_grid", "integrate", "eval_terms", "eval_velocity", "rotation_stats", "point_index", "time_runs",
           "p2o_accumulate", "p2o_backsubstitute", "reduced_solve", "acc_excitation", "p2o_solve", "clock"]


# ---------------------------------------------------------------- IMU integration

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
# costs a view and its reference count per call in numba, more than the product itself.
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


# ---------------------------------------------------------------- p2o

# packed per-point row of p2o_accumulate: offsets
_CNT, _SDT, _SH, _QQ, _DQQ, _HQQ, _SC, _SQC, _QS = 0, 1, 2, 3, 9, 15, 21, 24, 27
_ROW = 30          # unbiased row length
_SB, _SQB = 30, 39  # biased: sum Bt (9), sum q q^T Bt (9)
_ROW_BIASED = 48
# symmetric 3x3 packed as (00, 01, 02, 11, 12, 22)
_SYM_I = (0, 0, 0, 1, 1, 2)
_SYM_J = (0, 1, 2, 1, 2, 2)


@njit(cache=True)
def clock():
    """``time.perf_counter()`` from compiled code, s."""
    with objmode(t="float64"):
        t = time.perf_counter()
    return t


@njit(cache=True)
def point_index(pid):
    """Dense point indices in increasing id order: (pidx (N,), ids (M,), counts (M,))."""
    N = pid.shape[0]
    mn = pid[0]
    mx = pid[0]
    for i in range(N):
        if pid[i] < mn:
            mn = pid[i]
        if pid[i] > mx:
            mx = pid[i]
    span = mx - mn + 1
    pidx = np.empty(N, dtype=np.int64)
    if span <= 8 * N + 4096:
        table = np.full(span, -1, dtype=np.int64)
        for i in range(N):
            table[pid[i] - mn] = 0
        M = 0
        for v in range(span):
            if table[v] == 0:
                table[v] = M
                M += 1
        ids = np.empty(M, dtype=np.int64)
        counts = np.zeros(M, dtype=np.int64)
        for v in range(span):
            if table[v] >= 0:
                ids[table[v]] = v + mn
        for i in range(N):
            j = table[pid[i] - mn]
            pidx[i] = j
            counts[j] += 1
        return pidx, ids, counts
    order = np.argsort(pid)
    M = 0
    prev = pid[order[0]] - 1
    for i in range(N):
        if pid[order[i]] != prev:
            M += 1
            prev = pid[order[i]]
    ids = np.empty(M, dtype=np.int64)
    counts = np.zeros(M, dtype=np.int64)
    j = -1
    prev = pid[order[0]] - 1
    for i in range(N):
        o = order[i]
        if pid[o] != prev:
            j += 1
            ids[j] = pid[o]
            prev = pid[o]
        pidx[o] = j
        counts[j] += 1
    return pidx, ids, counts


@njit(cache=True, inline="always")
def _inv_sym3(H, out):
    """Inverse of a symmetric 3x3 by the adjugate; pseudo-inverse when the relative determinant is < 1e-14
    (a point whose rays are all parallel), as ``closed_form.common.inv_sym3``."""
    a, b, c = H[0, 0], H[0, 1], H[0, 2]
    d, e, f = H[1, 1], H[1, 2], H[2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    D = a * f - c * c
    Ee = b * c - a * e
    F = a * d - b * b
    det = a * A + b * B + c * C
    tr = (a + d + f) / 3.0
    if not (det > 1e-14 * tr * tr * tr):
        P = np.linalg.pinv(H, rcond=1e-10)
        for i in range(3):
            for j in range(3):
                out[i, j] = 0.5 * (P[i, j] + P[j, i])
        return
    inv = 1.0 / det
    out[0, 0] = A * inv
    out[0, 1] = B * inv
    out[1, 0] = B * inv
    out[0, 2] = C * inv
    out[2, 0] = C * inv
    out[1, 1] = D * inv
    out[1, 2] = Ee * inv
    out[2, 1] = Ee * inv
    out[2, 2] = F * inv


@njit(cache=True)
def time_runs(t):
    """Runs of equal consecutive times: (run index per observation (N,), the runs' times (nr,))."""
    N = t.shape[0]
    run = np.empty(N, dtype=np.int64)
    nr = 0
    last = np.nan
    for n in range(N):
        if t[n] != last:
            nr += 1
            last = t[n]
        run[n] = nr - 1
    tr = np.empty(nr)
    for n in range(N):
        tr[run[n]] = t[n]
    return run, tr


@njit(cache=True)
def p2o_accumulate(t, cam, pidx, M, xy, R_ic, p_ic, t0, nz, tg, w, f, R, y, Vy, Sy, VR, SR):
    """The reduced system in four passes (step 3 of the module doc).

    (a) runs of equal consecutive times and R_I, S, B at each (one per frame and camera group with a
    global shutter, one per observation with a rolling shutter); (b) per observation: the bearing q in
    RCS, c, and the run's and the point's sums; (c) per run: ``sum V^T V``, ``sum V^T c`` and the depth
    term ``sum w w^T`` from the run's ``sum q q^T`` and ``sum q (q.c)``; (d) per point: H, K, k and
    the Schur update.  (The passes are plain loops without helper calls: numba keeps reference counts
    for every array passed to a helper (atomic updates), which inside the per-observation loop cost more
    than the arithmetic.)

    Returns A (nz, nz), b (nz,), K (M, 3, nz), k (M, 3), q (N, 3) unit bearings in RCS,
    c (N, 3), Bt (N, 3, 3) = B - dt^2/2 I per observation (biased only; (0, 3, 3) otherwise)
    and qsum (M, 3) = sum of a point's bearings.
    """
    N = t.shape[0]
    biased = nz == 9
    # (a) runs and their kinematics
    run, tr = time_runs(t)
    nr = tr.shape[0]
    Rr, Sr, Br = eval_terms(tr, tg, w, f, R, y, Vy, Sy, VR, SR)
    for r in range(nr):
        dt = tr[r] - t0
        h = 0.5 * dt * dt
        for i in range(3):
            Br[r, i, i] -= h            # Bt = B - dt^2/2 I: the bias column in (v0, g0 - b_a, b_a)
    # (b) per observation
    A = np.zeros((nz, nz))
    bvec = np.zeros(nz)
    q = np.empty((N, 3))
    cc = np.empty((N, 3))
    Bobs = np.zeros((N if biased else 0, 3, 3))
    L = _ROW_BIASED if biased else _ROW
    P = np.zeros((M, L))
    RS = np.zeros((nr, 13))            # per run: count, sum c (3), sum q q^T (6, packed), sum q (q.c) (3)
    RC = np.empty((3, 3))
    cvec = np.empty(3)
    qBt = np.empty(3)
    last_r = -1
    last_cam = -1
    dt = 0.0
    h = 0.0
    for n in range(N):
        r = run[n]
        ci = cam[n]
        if r != last_r or ci != last_cam:
            # camera-to-RCS rotation and c = -R_I p_imu_cam - S of this (time, camera) pair
            for i in range(3):
                r0, r1, r2 = Rr[r, i, 0], Rr[r, i, 1], Rr[r, i, 2]
                for j in range(3):
                    RC[i, j] = r0 * R_ic[ci, 0, j] + r1 * R_ic[ci, 1, j] + r2 * R_ic[ci, 2, j]
                cvec[i] = -(r0 * p_ic[ci, 0] + r1 * p_ic[ci, 1] + r2 * p_ic[ci, 2]) - Sr[r, i]
            dt = tr[r] - t0
            h = 0.5 * dt * dt
            last_r = r
            last_cam = ci
        ux, uy = xy[n, 0], xy[n, 1]
        inv = 1.0 / np.sqrt(ux * ux + uy * uy + 1.0)
        ux *= inv
        uy *= inv
        q0 = RC[0, 0] * ux + RC[0, 1] * uy + RC[0, 2] * inv
        q1 = RC[1, 0] * ux + RC[1, 1] * uy + RC[1, 2] * inv
        q2 = RC[2, 0] * ux + RC[2, 1] * uy + RC[2, 2] * inv
        q[n, 0] = q0
        q[n, 1] = q1
        q[n, 2] = q2
        cc[n, 0] = cvec[0]
        cc[n, 1] = cvec[1]
        cc[n, 2] = cvec[2]
        qc = q0 * cvec[0] + q1 * cvec[1] + q2 * cvec[2]
        s00, s01, s02 = q0 * q0, q0 * q1, q0 * q2
        s11, s12, s22 = q1 * q1, q1 * q2, q2 * q2
        qqc0, qqc1, qqc2 = q0 * qc, q1 * qc, q2 * qc
        RS[r, 0] += 1.0
        RS[r, 1] += cvec[0]
        RS[r, 2] += cvec[1]
        RS[r, 3] += cvec[2]
        RS[r, 4] += s00
        RS[r, 5] += s01
        RS[r, 6] += s02
        RS[r, 7] += s11
        RS[r, 8] += s12
        RS[r, 9] += s22
        RS[r, 10] += qqc0
        RS[r, 11] += qqc1
        RS[r, 12] += qqc2
        j = pidx[n]
        P[j, _CNT] += 1.0
        P[j, _SDT] += dt
        P[j, _SH] += h
        P[j, _QQ + 0] += s00
        P[j, _QQ + 1] += s01
        P[j, _QQ + 2] += s02
        P[j, _QQ + 3] += s11
        P[j, _QQ + 4] += s12
        P[j, _QQ + 5] += s22
        P[j, _DQQ + 0] += dt * s00
        P[j, _DQQ + 1] += dt * s01
        P[j, _DQQ + 2] += dt * s02
        P[j, _DQQ + 3] += dt * s11
        P[j, _DQQ + 4] += dt * s12
        P[j, _DQQ + 5] += dt * s22
        P[j, _HQQ + 0] += h * s00
        P[j, _HQQ + 1] += h * s01
        P[j, _HQQ + 2] += h * s02
        P[j, _HQQ + 3] += h * s11
        P[j, _HQQ + 4] += h * s12
        P[j, _HQQ + 5] += h * s22
        P[j, _SC + 0] += cvec[0]
        P[j, _SC + 1] += cvec[1]
        P[j, _SC + 2] += cvec[2]
        P[j, _SQC + 0] += qqc0
        P[j, _SQC + 1] += qqc1
        P[j, _SQC + 2] += qqc2
        P[j, _QS + 0] += q0
        P[j, _QS + 1] += q1
        P[j, _QS + 2] += q2
        if biased:
            for k2 in range(3):
                qBt[k2] = Br[r, 0, k2] * q0 + Br[r, 1, k2] * q1 + Br[r, 2, k2] * q2   # (Bt^T q)_k2
            for i in range(3):
                qi = q0 if i == 0 else (q1 if i == 1 else q2)
                for k2 in range(3):
                    Bobs[n, i, k2] = Br[r, i, k2]
                    P[j, _SB + 3 * i + k2] += Br[r, i, k2]
                    P[j, _SQB + 3 * i + k2] += qi * qBt[k2]
    # (c) per run: V = [dt I, h I, -Bt] is the run's; with S = sum q q^T, qqc = sum q (q.c), csum = sum c:
    # V^T V = [dt^2 I, dt h I, -dt Bt; ., h^2 I, -h Bt; ., ., Bt^T Bt] (times the count), minus the depth term
    # w w^T = [dt^2 S, dt h S, dt S Bt; ., h^2 S, h S Bt; ., ., Bt^T S Bt] (w = V^T q, w_b = -Bt^T q);
    # b: V^T (csum - qqc) = [dt, h, -Bt^T] (csum - qqc).  Upper triangle; mirrored at the end.
    S = np.empty((3, 3))
    SB = np.empty((3, 3))
    e3 = np.empty(3)
    for r in range(nr):
        cnt = RS[r, 0]
        dt = tr[r] - t0
        h = 0.5 * dt * dt
        S[0, 0] = RS[r, 4]
        S[0, 1] = S[1, 0] = RS[r, 5]
        S[0, 2] = S[2, 0] = RS[r, 6]
        S[1, 1] = RS[r, 7]
        S[1, 2] = S[2, 1] = RS[r, 8]
        S[2, 2] = RS[r, 9]
        for i in range(3):
            e3[i] = RS[r, 1 + i] - RS[r, 10 + i]
        for i in range(3):
            A[i, i] += cnt * dt * dt
            A[i, 3 + i] += cnt * dt * h
            A[3 + i, 3 + i] += cnt * h * h
            bvec[i] += dt * e3[i]
            bvec[3 + i] += h * e3[i]
            for j in range(i, 3):
                A[i, j] -= dt * dt * S[i, j]
                A[3 + i, 3 + j] -= h * h * S[i, j]
            for j in range(3):
                A[i, 3 + j] -= dt * h * S[i, j]
        if biased:
            for i in range(3):
                for j in range(3):
                    SB[i, j] = S[i, 0] * Br[r, 0, j] + S[i, 1] * Br[r, 1, j] + S[i, 2] * Br[r, 2, j]
            for i in range(3):
                for j in range(3):
                    A[i, 6 + j] += -cnt * dt * Br[r, i, j] + dt * SB[i, j]
                    A[3 + i, 6 + j] += -cnt * h * Br[r, i, j] + h * SB[i, j]
                for j in range(i, 3):
                    sBB = Br[r, 0, i] * Br[r, 0, j] + Br[r, 1, i] * Br[r, 1, j] + Br[r, 2, i] * Br[r, 2, j]
                    sBSB = Br[r, 0, i] * SB[0, j] + Br[r, 1, i] * SB[1, j] + Br[r, 2, i] * SB[2, j]
                    A[6 + i, 6 + j] += cnt * sBB - sBSB
                bvec[6 + i] -= Br[r, 0, i] * e3[0] + Br[r, 1, i] * e3[1] + Br[r, 2, i] * e3[2]
    # (d) per point: H = (sum P)^-1, F = sum P V = [sum dt I - dt qq^T, sum h I - h qq^T, -sum Bt + qq^T Bt],
    # e = sum P c = sum c - q (q.c); Schur update A -= F^T H F, b -= F^T H e (upper triangle)
    K = np.empty((M, 3, nz))
    k = np.empty((M, 3))
    qsum = np.empty((M, 3))
    Hinv = np.empty((3, 3))
    H = np.empty((3, 3))
    F = np.empty((3, nz))
    e = np.empty(3)
    for j in range(M):
        for p in range(6):
            i, i2 = _SYM_I[p], _SYM_J[p]
            Hinv[i, i2] = -P[j, _QQ + p]
            Hinv[i2, i] = Hinv[i, i2]
            F[i, i2] = -P[j, _DQQ + p]
            F[i2, i] = F[i, i2]
            F[i, 3 + i2] = -P[j, _HQQ + p]
            F[i2, 3 + i] = F[i, 3 + i2]
        for i in range(3):
            Hinv[i, i] += P[j, _CNT]
            F[i, i] += P[j, _SDT]
            F[i, 3 + i] += P[j, _SH]
            if biased:
                for k2 in range(3):
                    F[i, 6 + k2] = -P[j, _SB + 3 * i + k2] + P[j, _SQB + 3 * i + k2]
            e[i] = P[j, _SC + i] - P[j, _SQC + i]
            qsum[j, i] = P[j, _QS + i]
        _inv_sym3(Hinv, H)
        for i in range(3):
            for k2 in range(nz):
                K[j, i, k2] = H[i, 0] * F[0, k2] + H[i, 1] * F[1, k2] + H[i, 2] * F[2, k2]
            k[j, i] = H[i, 0] * e[0] + H[i, 1] * e[1] + H[i, 2] * e[2]
        for a_ in range(nz):
            for b_ in range(a_, nz):
                A[a_, b_] -= F[0, a_] * K[j, 0, b_] + F[1, a_] * K[j, 1, b_] + F[2, a_] * K[j, 2, b_]
            bvec[a_] -= F[0, a_] * k[j, 0] + F[1, a_] * k[j, 1] + F[2, a_] * k[j, 2]
    for a_ in range(nz):
        for b_ in range(a_):
            A[a_, b_] = A[b_, a_]
    return A, bvec, K, k, q, cc, Bobs, qsum


@njit(cache=True)
def p2o_backsubstitute(t, pidx, q, cc, Bobs, K, k, zi, t0, qsum):
    """Eq. (8) and the per-observation numbers (step 5 of the module doc).

    Returns points (M, 3) = K z' - k, depths (N,), point-to-ray residual vectors (N, 3) and the median
    over points of the parallax (rad): twice the largest angle between one of a point's rays and its
    mean ray.
    """
    N = t.shape[0]
    M = K.shape[0]
    nz = zi.shape[0]
    points = np.empty((M, 3))
    depths = np.empty(N)
    res = np.empty((N, 3))
    mincos = np.ones(M)
    mean = np.empty((M, 3))
    for j in range(M):
        for i in range(3):
            s = -k[j, i]
            for a_ in range(nz):
                s += K[j, i, a_] * zi[a_]
            points[j, i] = s
        nrm = np.sqrt(qsum[j, 0] ** 2 + qsum[j, 1] ** 2 + qsum[j, 2] ** 2)
        if nrm < 1e-300:
            nrm = 1e-300
        for i in range(3):
            mean[j, i] = qsum[j, i] / nrm
    pc = np.empty(3)
    for n in range(N):
        dt = t[n] - t0
        h = 0.5 * dt * dt
        for i in range(3):
            pc[i] = dt * zi[i] + h * zi[3 + i] - cc[n, i]
            if nz == 9:  # zi = (v0, g0 - b_a, b_a); Bobs = B - dt^2/2 I
                pc[i] -= Bobs[n, i, 0] * zi[6] + Bobs[n, i, 1] * zi[7] + Bobs[n, i, 2] * zi[8]
        j = pidx[n]
        d0 = points[j, 0] - pc[0]
        d1 = points[j, 1] - pc[1]
        d2 = points[j, 2] - pc[2]
        lam = q[n, 0] * d0 + q[n, 1] * d1 + q[n, 2] * d2
        depths[n] = lam
        res[n, 0] = d0 - lam * q[n, 0]
        res[n, 1] = d1 - lam * q[n, 1]
        res[n, 2] = d2 - lam * q[n, 2]
        cs = q[n, 0] * mean[j, 0] + q[n, 1] * mean[j, 1] + q[n, 2] * mean[j, 2]
        if cs < mincos[j]:
            mincos[j] = cs
    for j in range(M):
        mincos[j] = np.arccos(max(mincos[j], -1.0))
    return points, depths, res, 2.0 * np.median(mincos)


@njit(cache=True)
def _sphere_min(M, m, gamma, hint):
    """argmin_g g^T M g - 2 m^T g on |g| = gamma; returns (g, mu).  Port of
    ``closed_form.gravity.sphere_constrained_min`` (same cases, same Newton iteration)."""
    Ms = 0.5 * (M + M.T)
    d, Q = np.linalg.eigh(Ms)
    beta = np.empty(3)
    for i in range(3):
        beta[i] = Q[0, i] * m[0] + Q[1, i] * m[1] + Q[2, i] * m[2]
    nb = np.sqrt(beta[0] ** 2 + beta[1] ** 2 + beta[2] ** 2)
    scale = max(max(abs(d[0]), abs(d[1]), abs(d[2])), nb / gamma, 1e-300)
    tiny = 1e-13 * scale
    g = np.empty(3)
    if nb <= tiny * gamma:
        for i in range(3):
            g[i] = Q[i, 0] * gamma
        if g[0] * hint[0] + g[1] * hint[1] + g[2] * hint[2] < 0:
            for i in range(3):
                g[i] = -g[i]
        return g, d[0]
    if abs(beta[0]) <= tiny * gamma:
        rest = np.zeros(3)
        for i in range(1, 3):
            gap = d[i] - d[0]
            if gap > tiny:
                rest[i] = beta[i] / gap
        nr = np.sqrt(rest[0] ** 2 + rest[1] ** 2 + rest[2] ** 2)
        if nr < gamma:
            tau = np.sqrt(gamma * gamma - nr * nr)
            g0 = np.empty(3)
            for i in range(3):
                g0[i] = Q[i, 1] * rest[1] + Q[i, 2] * rest[2]
            up = 0.0
            dn = 0.0
            for i in range(3):
                up += (g0[i] + tau * Q[i, 0]) * hint[i]
                dn += (g0[i] - tau * Q[i, 0]) * hint[i]
            if up < dn:
                tau = -tau
            for i in range(3):
                g[i] = g0[i] + tau * Q[i, 0]
            return g, d[0]
    b0 = max(abs(beta[0]), tiny * gamma)
    d0, d1, d2 = d[0], d[1], d[2]
    e0, e1, e2 = beta[0], beta[1], beta[2]
    lo = d0 - nb / gamma
    hi = d0 - b0 / gamma
    mu = lo
    inv_gamma = 1.0 / gamma
    for _ in range(200):
        a0, a1, a2 = d0 - mu, d1 - mu, d2 - mu
        r0, r1, r2 = e0 / a0, e1 / a1, e2 / a2
        n2 = r0 * r0 + r1 * r1 + r2 * r2
        nn = np.sqrt(n2)
        phi = 1.0 / nn - inv_gamma
        if phi > 0:
            lo = mu
        elif phi < 0:
            hi = mu
        if abs(phi) * gamma <= 4e-16 or hi - lo <= 1e-15 * max(1.0, abs(mu)):
            break
        dphi = -(r0 * r0 / a0 + r1 * r1 / a1 + r2 * r2 / a2) / (n2 * nn)
        new = mu - phi / dphi if dphi != 0 else 0.5 * (lo + hi)
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        mu = new
    x = np.empty(3)
    for i in range(3):
        x[i] = beta[i] / (d[i] - mu)
    for i in range(3):
        g[i] = Q[i, 0] * x[0] + Q[i, 1] * x[1] + Q[i, 2] * x[2]
    s = gamma / np.sqrt(g[0] ** 2 + g[1] ** 2 + g[2] ** 2)
    for i in range(3):
        g[i] *= s
    return g, mu


@njit(cache=True)
def reduced_solve(A, b, gamma, hint, biased):
    """Port of ``closed_form.gravity.solve_reduced``; gamma NaN = unconstrained.

    Returns (z (paper parameters), z_free, z_internal, cond, mu, ok).
    """
    n = A.shape[0]
    nan = np.full(n, np.nan)
    As = 0.5 * (A + A.T)
    finite = True
    for i in range(n):
        if not np.isfinite(b[i]) or not (As[i, i] > 0):
            finite = False
        for j in range(n):
            if not np.isfinite(As[i, j]):
                finite = False
    if not finite:
        return nan, nan.copy(), nan.copy(), np.inf, 0.0, False
    s = np.empty(n)
    for i in range(n):
        s[i] = 1.0 / np.sqrt(As[i, i])
    Ms = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Ms[i, j] = As[i, j] * s[i] * s[j]
    ev, Q = np.linalg.eigh(Ms)
    if ev[0] <= ev[n - 1] * 1e-15:
        cond = np.inf if ev[0] <= 0 else ev[n - 1] / ev[0]
        return nan, nan.copy(), nan.copy(), cond, 0.0, False
    cond = ev[n - 1] / ev[0]
    # Ainv = (s Q) diag(1/ev) (s Q)^T
    SQ = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            SQ[i, j] = s[i] * Q[i, j]
    Ainv = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for l in range(n):
                acc += SQ[i, l] * SQ[j, l] / ev[l]
            Ainv[i, j] = acc
    zf = np.zeros(n)
    for i in range(n):
        for j in range(n):
            zf[i] += Ainv[i, j] * b[j]
    z_free = zf.copy()
    if biased:
        for i in range(3):
            z_free[3 + i] = zf[3 + i] + zf[6 + i]
    if np.isnan(gamma):
        return z_free, z_free.copy(), zf, cond, 0.0, True
    # C = [0 I 0] (unbiased) or [0 I I] (biased): g0 = C z'
    AiCt = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            AiCt[i, j] = Ainv[i, 3 + j] + (Ainv[i, 6 + j] if biased else 0.0)
    S = np.empty((3, 3))
    g_f = np.empty(3)
    for i in range(3):
        g_f[i] = zf[3 + i] + (zf[6 + i] if biased else 0.0)
        for j in range(3):
            S[i, j] = AiCt[3 + i, j] + (AiCt[6 + i, j] if biased else 0.0)
    Minv = np.linalg.inv(0.5 * (S + S.T))
    m = np.empty(3)
    for i in range(3):
        m[i] = Minv[i, 0] * g_f[0] + Minv[i, 1] * g_f[1] + Minv[i, 2] * g_f[2]
    g, mu = _sphere_min(Minv, m, gamma, hint)
    dg = np.empty(3)
    for i in range(3):
        dg[i] = g[i] - g_f[i]
    u = np.empty(3)
    for i in range(3):
        u[i] = Minv[i, 0] * dg[0] + Minv[i, 1] * dg[1] + Minv[i, 2] * dg[2]
    zi = zf.copy()
    for i in range(n):
        zi[i] += AiCt[i, 0] * u[0] + AiCt[i, 1] * u[1] + AiCt[i, 2] * u[2]
    z = zi.copy()
    ok = True
    for i in range(3):
        if biased:
            z[3 + i] = zi[3 + i] + zi[6 + i]
        z[3 + i] = g[i]  # exactly on the sphere
    for i in range(n):
        if not np.isfinite(z[i]):
            ok = False
    return z, z_free, zi, cond, mu, ok


@njit(cache=True)
def acc_excitation(frame_t, t0, tg, w, f, R, y, Vy, Sy, VR, SR, ba, biased):
    """RMS variation of the mean linear acceleration between consecutive frames, m/s^2
    (``closed_form.common._acc_excitation``); NaN with fewer than 3 frames at or after t0."""
    n0 = 0
    while n0 < frame_t.shape[0] and frame_t[n0] < t0:
        n0 += 1
    ft = frame_t[n0:].copy()
    nf = ft.shape[0]
    if nf < 3:
        return np.nan
    Vo, VRo = eval_velocity(ft, tg, w, f, R, y, Vy, Sy, VR, SR)
    if biased:
        for i in range(nf):
            for r in range(3):
                Vo[i, r] -= VRo[i, r, 0] * ba[0] + VRo[i, r, 1] * ba[1] + VRo[i, r, 2] * ba[2]
    a = np.empty((nf - 1, 3))
    mean = np.zeros(3)
    for i in range(nf - 1):
        for r in range(3):
            a[i, r] = (Vo[i + 1, r] - Vo[i, r]) / (ft[i + 1] - ft[i])
            mean[r] += a[i, r]
    s = 0.0
    for i in range(nf - 1):
        for r in range(3):
            x = a[i, r] - mean[r] / (nf - 1)
            s += x * x
    return np.sqrt(s / (nf - 1))


@njit(cache=True)
def p2o_solve(imu_t, gyro, acc, bg, t0, t_end, t, cam, pid, xy, R_ic, p_ic, frame_t, nz, gamma):
    """The whole p2o solve (steps 1-6 of the module doc) in one call; gamma NaN = unconstrained.

    Returns (z (nz,) paper parameters, z_free (nz,), cond, solved, point_ids (M,), points (M, 3),
    depths (N,), residuals (N, 3), residual_rms, cheirality (share of positive depths; NaN if any
    output is non-finite), finite, parallax (rad), max rotation (rad), rotation spread about the
    second axis (rad, twice the sqrt of the middle eigenvalue of the rotation-vector covariance),
    acceleration variation (m/s^2), times (5,): perf_counter at the start and after steps 1, 3, 5, 6).
    """
    times = np.empty(5)
    times[0] = clock()
    biased = nz == 9
    tg, w, f = build_grid(imu_t, gyro, acc, t0, t_end, bg)
    R, y, Vy, Sy, VR, SR = integrate(tg, w, f)
    times[1] = clock()
    pidx, ids, counts = point_index(pid)
    M = ids.shape[0]
    A, b, K, k, q, cc, Bobs, qsum = p2o_accumulate(t, cam, pidx, M, xy, R_ic, p_ic, t0, nz,
                                                    tg, w, f, R, y, Vy, Sy, VR, SR)
    times[2] = clock()
    # gravity hint: -S(t_end) (S ~ -dt^2/2 g0 for short windows)
    te = np.empty(1)
    te[0] = t_end
    _, Sh, _ = eval_terms(te, tg, w, f, R, y, Vy, Sy, VR, SR)
    z, z_free, zi, cond, mu, solved = reduced_solve(A, b, gamma, -Sh[0], biased)
    points, depths, res, parallax = p2o_backsubstitute(t, pidx, q, cc, Bobs, K, k, zi, t0, qsum)
    times[3] = clock()
    N = t.shape[0]
    ss = 0.0
    pos = 0
    finite = solved
    for n in range(N):
        ss += res[n, 0] ** 2 + res[n, 1] ** 2 + res[n, 2] ** 2
        if depths[n] > 0:
            pos += 1
        if not np.isfinite(depths[n]):
            finite = False
    for j in range(M):
        for i in range(3):
            if not np.isfinite(points[j, i]):
                finite = False
    residual_rms = np.sqrt(ss / N)
    cheirality = pos / N if finite else np.nan
    mx, cov = rotation_stats(R)
    ev = np.linalg.eigvalsh(cov)
    axes = 2.0 * np.sqrt(max(ev[1], 0.0))
    ba = z[6:9].copy() if biased else np.zeros(3)
    excitation = acc_excitation(frame_t, t0, tg, w, f, R, y, Vy, Sy, VR, SR, ba, biased)
    times[4] = clock()
    return (z, z_free, cond, solved, ids, points, depths, res, residual_rms, cheirality, finite, parallax,
            mx, axes, excitation, times)
