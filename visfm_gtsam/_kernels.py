"""Compiled (numba) kernels of the closed-form hot path.

Same arithmetic as the numpy reference (``kinematics.py``, ``closed_form/p2o.py``),
written as loops so that a window is one pass over the IMU grid and one pass
over the observations, with no temporaries:

* :func:`integrate` -- the second-order IMU integration of ``kinematics.py``
  (midpoint rotation, exact integrals of piecewise-linear ``R f`` and ``R``).
* :func:`eval_terms` -- R_I, S, B (and the velocity terms) at arbitrary times.
* :func:`point_index` -- point ids -> dense sorted indices (a table when the id
  range is small, a sort otherwise).
* :func:`p2o_accumulate` -- per observation: bearing in RCS, ``c``, ``w = V^T q``;
  accumulates ``sum V^T V - w w^T`` and ``sum V^T c - w q.c`` and the per-point
  sums; then per point ``H = (sum P)^-1`` (adjugate, pseudo-inverse when
  rank-deficient), ``K = H F``, ``k = H e`` and the Schur update of (A, b).
* :func:`p2o_backsubstitute` -- depths, point-to-ray residual, parallax.

Kernels are compiled lazily with ``cache=True`` (numba's on-disk cache).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["build_grid", "integrate", "eval_terms", "eval_velocity", "point_index", "p2o_accumulate",
           "p2o_backsubstitute", "rotation_stats"]


@njit(cache=True, fastmath=False)
def _rodrigues(px, py, pz, out):
    th2 = px * px + py * py + pz * pz
    th = np.sqrt(th2)
    if th < 1e-4:
        a = 1.0 - th2 / 6.0 + th2 * th2 / 120.0
        b = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
    else:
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


@njit(cache=True)
def _matmul3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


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
    """Grid integration; returns R, y = R f, Vy, Sy, VR, SR at the nodes."""
    n = tg.shape[0]
    R = np.zeros((n, 3, 3))
    y = np.zeros((n, 3))
    Vy = np.zeros((n, 3))
    Sy = np.zeros((n, 3))
    VR = np.zeros((n, 3, 3))
    SR = np.zeros((n, 3, 3))
    E = np.empty((3, 3))
    for i in range(3):
        R[0, i, i] = 1.0
    for k in range(n - 1):
        h = tg[k + 1] - tg[k]
        _rodrigues(0.5 * (w[k, 0] + w[k + 1, 0]) * h, 0.5 * (w[k, 1] + w[k + 1, 1]) * h,
                   0.5 * (w[k, 2] + w[k + 1, 2]) * h, E)
        _matmul3(R[k], E, R[k + 1])
    for k in range(n):
        for i in range(3):
            y[k, i] = R[k, i, 0] * f[k, 0] + R[k, i, 1] * f[k, 1] + R[k, i, 2] * f[k, 2]
    for k in range(n - 1):
        h = tg[k + 1] - tg[k]
        h2 = h * h / 6.0
        for i in range(3):
            Vy[k + 1, i] = Vy[k, i] + 0.5 * h * (y[k, i] + y[k + 1, i])
            Sy[k + 1, i] = Sy[k, i] + h * Vy[k, i] + h2 * (2.0 * y[k, i] + y[k + 1, i])
            for j in range(3):
                VR[k + 1, i, j] = VR[k, i, j] + 0.5 * h * (R[k, i, j] + R[k + 1, i, j])
                SR[k + 1, i, j] = SR[k, i, j] + h * VR[k, i, j] + h2 * (2.0 * R[k, i, j] + R[k + 1, i, j])
    return R, y, Vy, Sy, VR, SR


@njit(cache=True)
def _partial_step(t, tg, w, f, R, Rt, E, fo):
    """Node k with tg[k] <= t < tg[k+1] and the partial step to t: fills R(t) into Rt and the
    interpolated specific force into fo (3,); returns (k, d = t - tg[k]).  Needs >= 2 nodes."""
    n = tg.shape[0]
    k = np.searchsorted(tg, t, side="right") - 1
    if k < 0:
        k = 0
    if k > n - 2:
        k = n - 2
    d = t - tg[k]
    if d < 0.0:
        d = 0.0
    a = d / (tg[k + 1] - tg[k])
    wx = w[k, 0] + a * (w[k + 1, 0] - w[k, 0])
    wy = w[k, 1] + a * (w[k + 1, 1] - w[k, 1])
    wz = w[k, 2] + a * (w[k + 1, 2] - w[k, 2])
    _rodrigues(0.5 * (w[k, 0] + wx) * d, 0.5 * (w[k, 1] + wy) * d, 0.5 * (w[k, 2] + wz) * d, E)
    _matmul3(R[k], E, Rt)
    for i in range(3):
        fo[i] = f[k, i] + a * (f[k + 1, i] - f[k, i])
    return k, d


@njit(cache=True)
def _eval_one(t, tg, w, f, R, y, Vy, Sy, VR, SR, Rt, St, Bt, E, fo):
    if tg.shape[0] == 1:
        for i in range(3):
            St[i] = 0.0
            for j in range(3):
                Rt[i, j] = 1.0 if i == j else 0.0
                Bt[i, j] = 0.0
        return
    k, d = _partial_step(t, tg, w, f, R, Rt, E, fo)
    d2 = d * d / 6.0
    for i in range(3):
        yt = Rt[i, 0] * fo[0] + Rt[i, 1] * fo[1] + Rt[i, 2] * fo[2]
        St[i] = Sy[k, i] + d * Vy[k, i] + d2 * (2.0 * y[k, i] + yt)
        for j in range(3):
            Bt[i, j] = SR[k, i, j] + d * VR[k, i, j] + d2 * (2.0 * R[k, i, j] + Rt[i, j])


@njit(cache=True)
def eval_terms(ts, tg, w, f, R, y, Vy, Sy, VR, SR):
    """R_I (n,3,3), S (n,3), B (n,3,3) at times ts."""
    m = ts.shape[0]
    Ro = np.empty((m, 3, 3))
    So = np.empty((m, 3))
    Bo = np.empty((m, 3, 3))
    E = np.empty((3, 3))
    fo = np.empty(3)
    for i in range(m):
        _eval_one(ts[i], tg, w, f, R, y, Vy, Sy, VR, SR, Ro[i], So[i], Bo[i], E, fo)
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
    for i in range(m):
        k, d = _partial_step(ts[i], tg, w, f, R, Rt, E, fo)
        for r in range(3):
            yt = Rt[r, 0] * fo[0] + Rt[r, 1] * fo[1] + Rt[r, 2] * fo[2]
            Vo[i, r] = Vy[k, r] + 0.5 * d * (y[k, r] + yt)
            for c in range(3):
                VRo[i, r, c] = VR[k, r, c] + 0.5 * d * (R[k, r, c] + Rt[r, c])
    return Vo, VRo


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


@njit(cache=True)
def _inv_sym3(H, out):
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
def _flush_time_run(A, bvec, cnt_run, csum, dt, h, Bt, biased):
    """Add the time run's sum V^T V and V^T (sum c) (V is constant within a run)."""
    if cnt_run == 0.0:
        return
    s2 = cnt_run * dt * dt
    s3 = cnt_run * dt * h
    s4 = cnt_run * h * h
    for i in range(3):
        A[i, i] += s2
        A[i, 3 + i] += s3
        A[3 + i, 3 + i] += s4
        bvec[i] += dt * csum[i]
        bvec[3 + i] += h * csum[i]
    if biased:
        # V = [dt I, h I, -Bt]:  V^T V blocks -dt Bt, -h Bt, Bt^T Bt;  V^T c = -Bt^T c
        for i in range(3):
            for j in range(3):
                A[i, 6 + j] -= cnt_run * dt * Bt[i, j]
                A[3 + i, 6 + j] -= cnt_run * h * Bt[i, j]
                sBB = Bt[0, i] * Bt[0, j] + Bt[1, i] * Bt[1, j] + Bt[2, i] * Bt[2, j]
                A[6 + i, 6 + j] += cnt_run * sBB
            bvec[6 + i] -= Bt[0, i] * csum[0] + Bt[1, i] * csum[1] + Bt[2, i] * csum[2]


@njit(cache=True)
def p2o_accumulate(t, cam, pidx, M, xy, R_ic, p_ic, t0, nz, tg, w, f, R, y, Vy, Sy, VR, SR):
    """One pass over observations; returns A, b, K, k, q, c, B - dt^2/2 I per obs (biased only), qsum.

    V = [dt I, h I, -Bt] (h = dt^2/2, Bt = B - h I) has structure, so the sums
    keep scalars and symmetric 3x3 blocks instead of full 3 x nz products:
    sum V^T V and sum V^T c per run of equal times, w w^T per observation
    (w = V^T q = [dt q, h q, -Bt^T q]), and per point sum dt, sum h, sum Bt,
    sum q q^T, sum dt q q^T, sum h q q^T, sum q (Bt^T q)^T, sum c, sum q (q.c), sum q.
    """
    N = t.shape[0]
    biased = nz == 9
    A = np.zeros((nz, nz))
    bvec = np.zeros(nz)
    q = np.empty((N, 3))
    cc = np.empty((N, 3))
    Bobs = np.zeros((N if biased else 0, 3, 3))
    cnt = np.zeros(M)
    sdt = np.zeros(M)
    sh = np.zeros(M)
    sB = np.zeros((M if biased else 0, 3, 3))
    sqq = np.zeros((M, 3, 3))
    sdqq = np.zeros((M, 3, 3))
    shqq = np.zeros((M, 3, 3))
    sqb = np.zeros((M if biased else 0, 3, 3))
    sc = np.zeros((M, 3))
    sqqc = np.zeros((M, 3))
    qsum = np.zeros((M, 3))
    Rt = np.empty((3, 3))
    St = np.empty(3)
    Bt = np.zeros((3, 3))
    E = np.empty((3, 3))
    RC = np.empty((3, 3))
    fo = np.empty(3)
    cvec = np.empty(3)
    csum = np.zeros(3)
    wv = np.empty(nz)
    last_t = np.nan
    last_cam = -1
    dt = 0.0
    h = 0.0
    cnt_run = 0.0
    for n in range(N):
        if t[n] != last_t:
            _flush_time_run(A, bvec, cnt_run, csum, dt, h, Bt, biased)
            cnt_run = 0.0
            csum[0] = 0.0
            csum[1] = 0.0
            csum[2] = 0.0
            _eval_one(t[n], tg, w, f, R, y, Vy, Sy, VR, SR, Rt, St, Bt, E, fo)
            last_t = t[n]
            last_cam = -1
            dt = t[n] - t0
            h = 0.5 * dt * dt
            for i in range(3):
                Bt[i, i] -= h
        if cam[n] != last_cam:
            ci = cam[n]
            _matmul3(Rt, R_ic[ci], RC)
            for i in range(3):
                cvec[i] = -(Rt[i, 0] * p_ic[ci, 0] + Rt[i, 1] * p_ic[ci, 1] + Rt[i, 2] * p_ic[ci, 2]) - St[i]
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
        cnt_run += 1.0
        csum[0] += cvec[0]
        csum[1] += cvec[1]
        csum[2] += cvec[2]
        qc = q0 * cvec[0] + q1 * cvec[1] + q2 * cvec[2]
        wv[0] = dt * q0
        wv[1] = dt * q1
        wv[2] = dt * q2
        wv[3] = h * q0
        wv[4] = h * q1
        wv[5] = h * q2
        if biased:
            for i in range(3):
                wv[6 + i] = -(Bt[0, i] * q0 + Bt[1, i] * q1 + Bt[2, i] * q2)
                for j in range(3):
                    Bobs[n, i, j] = Bt[i, j]
        for a_ in range(nz):
            wa = wv[a_]
            for b_ in range(a_, nz):
                A[a_, b_] -= wa * wv[b_]
            bvec[a_] -= wa * qc
        j = pidx[n]
        cnt[j] += 1.0
        sdt[j] += dt
        sh[j] += h
        qq00, qq01, qq02 = q0 * q0, q0 * q1, q0 * q2
        qq11, qq12, qq22 = q1 * q1, q1 * q2, q2 * q2
        sqq[j, 0, 0] += qq00
        sqq[j, 0, 1] += qq01
        sqq[j, 0, 2] += qq02
        sqq[j, 1, 1] += qq11
        sqq[j, 1, 2] += qq12
        sqq[j, 2, 2] += qq22
        sdqq[j, 0, 0] += dt * qq00
        sdqq[j, 0, 1] += dt * qq01
        sdqq[j, 0, 2] += dt * qq02
        sdqq[j, 1, 1] += dt * qq11
        sdqq[j, 1, 2] += dt * qq12
        sdqq[j, 2, 2] += dt * qq22
        shqq[j, 0, 0] += h * qq00
        shqq[j, 0, 1] += h * qq01
        shqq[j, 0, 2] += h * qq02
        shqq[j, 1, 1] += h * qq11
        shqq[j, 1, 2] += h * qq12
        shqq[j, 2, 2] += h * qq22
        sc[j, 0] += cvec[0]
        sc[j, 1] += cvec[1]
        sc[j, 2] += cvec[2]
        sqqc[j, 0] += q0 * qc
        sqqc[j, 1] += q1 * qc
        sqqc[j, 2] += q2 * qc
        qsum[j, 0] += q0
        qsum[j, 1] += q1
        qsum[j, 2] += q2
        if biased:
            for i in range(3):
                qi = q0 if i == 0 else (q1 if i == 1 else q2)
                for k2 in range(3):
                    sB[j, i, k2] += Bt[i, k2]
                    sqb[j, i, k2] += qi * (-wv[6 + k2])
    _flush_time_run(A, bvec, cnt_run, csum, dt, h, Bt, biased)
    for a_ in range(nz):
        for b_ in range(a_):
            A[a_, b_] = A[b_, a_]
    # per point: H = (sum P)^-1, F = sum P V, e = sum P c, Schur update
    K = np.empty((M, 3, nz))
    k = np.empty((M, 3))
    Hinv = np.empty((3, 3))
    H = np.empty((3, 3))
    F = np.empty((3, nz))
    e = np.empty(3)
    for j in range(M):
        for i in range(3):
            for i2 in range(i, 3):
                Hinv[i, i2] = -sqq[j, i, i2]
                Hinv[i2, i] = Hinv[i, i2]
                F[i, i2] = -sdqq[j, i, i2]
                F[i2, i] = F[i, i2]
                F[i, 3 + i2] = -shqq[j, i, i2]
                F[i2, 3 + i] = F[i, 3 + i2]
            Hinv[i, i] += cnt[j]
            F[i, i] += sdt[j]
            F[i, 3 + i] += sh[j]
            if biased:
                for k2 in range(3):
                    F[i, 6 + k2] = -sB[j, i, k2] + sqb[j, i, k2]
            e[i] = sc[j, i] - sqqc[j, i]
        _inv_sym3(Hinv, H)
        for i in range(3):
            for k2 in range(nz):
                K[j, i, k2] = H[i, 0] * F[0, k2] + H[i, 1] * F[1, k2] + H[i, 2] * F[2, k2]
            k[j, i] = H[i, 0] * e[0] + H[i, 1] * e[1] + H[i, 2] * e[2]
        for a_ in range(nz):
            for b_ in range(nz):
                A[a_, b_] -= F[0, a_] * K[j, 0, b_] + F[1, a_] * K[j, 1, b_] + F[2, a_] * K[j, 2, b_]
            bvec[a_] -= F[0, a_] * k[j, 0] + F[1, a_] * k[j, 1] + F[2, a_] * k[j, 2]
    return A, bvec, K, k, q, cc, Bobs, qsum


@njit(cache=True)
def p2o_backsubstitute(t, pidx, q, cc, Bobs, points, zi, t0, qsum):
    """Depths (N,), point-to-ray residual vectors (N, 3), median over points of the parallax (rad).

    Parallax of a point: twice the largest angle between one of its rays and its mean ray.
    """
    N = t.shape[0]
    M = points.shape[0]
    nz = zi.shape[0]
    depths = np.empty(N)
    res = np.empty((N, 3))
    mincos = np.ones(M)
    mean = np.empty((M, 3))
    for j in range(M):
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
        r0 = d0 - lam * q[n, 0]
        r1 = d1 - lam * q[n, 1]
        r2 = d2 - lam * q[n, 2]
        res[n, 0] = r0
        res[n, 1] = r1
        res[n, 2] = r2
        cs = q[n, 0] * mean[j, 0] + q[n, 1] * mean[j, 1] + q[n, 2] * mean[j, 2]
        if cs < mincos[j]:
            mincos[j] = cs
    for j in range(M):
        mincos[j] = np.arccos(max(mincos[j], -1.0))
    return depths, res, 2.0 * np.median(mincos)


@njit(cache=True)
def rotation_stats(R):
    """(max rotation angle rad, 3x3 covariance of rotation vectors) over a stack of rotations."""
    n = R.shape[0]
    phi = np.zeros((n, 3))
    mx = 0.0
    for k in range(n):
        tr = R[k, 0, 0] + R[k, 1, 1] + R[k, 2, 2]
        c = 0.5 * (tr - 1.0)
        if c > 1.0:
            c = 1.0
        if c < -1.0:
            c = -1.0
        th = np.arccos(c)
        s = np.sin(th)
        sc = 0.5 if th < 1e-8 else 0.5 * th / s if s > 1e-12 else 0.0
        phi[k, 0] = sc * (R[k, 2, 1] - R[k, 1, 2])
        phi[k, 1] = sc * (R[k, 0, 2] - R[k, 2, 0])
        phi[k, 2] = sc * (R[k, 1, 0] - R[k, 0, 1])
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
