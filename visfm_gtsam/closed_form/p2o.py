"""p2o: the point-to-observation closed-form solver (the paper, Sec. III-IV).

Every observation i of point j is triangulated against the point itself
(eq. 4): ``V_ji z - m_j + lambda_ji q_ji = c_ji`` with ``V_ji = [dt I, dt^2/2 I, -B_ji]``
(the last block only with accelerometer bias; gtsam bias sign).

With bias, the system is built in the equivalent parameters
``z' = (v0, g0 - b_a, b_a)`` whose bias column is ``-(B - dt^2/2 I)``: for small
rotations B is close to dt^2/2 I, so in the paper's parameters the g0 and b_a
columns are nearly parallel and the 9x9 normal matrix loses ~8 digits
(condition ~1e9 on a 0.4 s window); in z' the columns are well separated and
the exact-data solution is accurate to ~1e-12.  The result is mapped back.

1. Depths: ``P_ji = I - q_ji q_ji^T`` projects them out (eq. 6); q is unit so
   no inversion is needed.
2. Points: per point, ``H_j = (sum_i P_ji)^-1`` (closed-form 3x3 inverse),
   ``F_j = sum_i P_ji V_ji``, ``e_j = sum_i P_ji c_ji``.
3. Reduced system (eq. 7) without forming P, W, Q or the 3MN rows:
   ``A = sum V^T P V - sum_j F_j^T H_j F_j``, ``b = sum V^T P c - sum_j F_j^T H_j e_j``,
   6x6 (9x9 with bias).  ``sum V^T P V = sum V^T V - sum w w^T`` with
   ``w = V^T q``; the ``V^T V`` part is accumulated per distinct time.
4. ``z`` from ``A z = b``, or with ``|g0| = gamma`` (:mod:`.gravity`).
5. Points by eq. (8): ``m_j = H_j (F_j z - e_j)``; depths
   ``lambda_ji = q_ji . (m_j - p_C(t_ji))`` and the point-to-ray residuals.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..types import ClosedFormResult, Window
from ..backend import resolve
from .common import (Prepared, acc_excitation, assemble, bias_basis, camera_positions, check_common_args,
                     cheirality_of, gravity_hint, inv_sym3_packed, make_kinematics, parallax_deg, prepare,
                     rotation_diagnostics)
from .gates import QualityGates
from .gravity import solve_reduced
from .outliers import solve_with_outliers
from .solvers import SolverSpec, register_solver

__all__ = ["solve_p2o", "solve_p2o_residuals", "p2o_system", "P2O"]


#: packed symmetric 3x3 (00, 01, 02, 11, 12, 22), its unpacking to row-major 3x3, and I packed
_SYM_I = np.array([0, 0, 0, 1, 1, 2])
_SYM_J = np.array([0, 1, 2, 1, 2, 2])
_SYM_FULL = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])
_EYE_PACKED = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])[:, None]
_D0, _D1 = np.arange(3), np.arange(3, 6)


def _fe_columns(nz: int) -> np.ndarray:
    """Rows of the per-point sums Y (see :func:`_p2o_system`) that make [F_j | e_j] (3, nz + 1), row-major."""
    cols = []
    for r in range(3):
        cols += [6 + _SYM_FULL[3 * r + c] for c in range(3)] + [12 + _SYM_FULL[3 * r + c] for c in range(3)]
        if nz == 9:
            cols += [24 + 3 * r + c for c in range(3)]
        cols.append(18 + r)
    return np.array(cols)


_FE_COLUMNS = {6: _fe_columns(6), 9: _fe_columns(9)}

#: per-thread scratch for the per-observation rows X of :func:`_p2o_system` (every row is written on each
#: call).  A fresh ~0.5-1 MB array per call costs more in page faults (the allocator hands such blocks back
#: to the system between calls) than the arithmetic on it; windows above _SCRATCH_MAX values allocate anew.
_scratch = threading.local()
_SCRATCH_MAX = 1 << 21


def _rows_buffer(rows: int, n: int) -> np.ndarray:
    size = rows * n
    if size > _SCRATCH_MAX:
        return np.empty((rows, n))
    buf = getattr(_scratch, "buf", None)
    if buf is None or buf.shape[0] < size:
        buf = _scratch.buf = np.empty(max(size, 1 << 16))
    return buf[:size].reshape(rows, n)


def p2o_system(prep: Prepared, nz: int):
    """Reduced normal equations (A, b) and the point maps (K, k): m_j = K_j z' - k_j.

    ``A = sum V^T P V - sum_j F_j^T H_j F_j`` (eq. 7 in normal-equation form);
    ``sum V^T P V = sum V^T V - sum w w^T`` with ``w = V^T q``, the ``V^T V``
    part accumulated per distinct time and ``V^T c`` per distinct (time,
    camera) pair.  (A centred two-pass form ``sum (V - K)^T P (V - K)`` was
    measured to be *less* accurate on exact data: K = H F amplifies H's error
    along the rays of low-parallax points, which F^T H F does not see.)
    """
    return _p2o_system(prep, nz)[:4]


def _p2o_system(prep: Prepared, nz: int):
    """:func:`p2o_system` and the per-point sums of the bearings (M, 3) (for the parallax).

    Per-observation quantities are rows (quantity x observation) in the order of the points, so that every
    step is one numpy call along the observations and the per-point sums are one ``reduceat``.  The rows
    are the products with ``P = I - q q^T`` themselves (P, dt P, dt^2/2 P packed, P c, q [, -P Bt]), so the
    sums are H_j^-1, F_j and e_j without further arithmetic.
    """
    N = prep.n
    biased = nz == 9
    # per (time, camera) pair: dt, dt^2/2, c (and the bias basis Bt); per observation through its pair
    tp = prep.dt_u[prep.combo_u]
    hp = 0.5 * tp * tp
    o = prep.order
    pair = prep.cinv if o is None else prep.cinv[o]
    q = prep.q.T if o is None else prep.q.T.take(o, axis=1)                      # (3, N), sorted by point
    dt = tp[pair]
    h = hp[pair]
    c = prep.c_pair.T.take(pair, axis=1)
    qc = np.einsum("in,in->n", q, c)
    # w = V^T q per observation, (nz, N)
    wT = np.empty((nz, N))
    np.multiply(dt, q, out=wT[0:3])
    np.multiply(h, q, out=wT[3:6])
    if biased:
        Bu = bias_basis(prep)
        Bt = Bu[prep.combo_u].reshape(-1, 9).T.take(pair, axis=1)              # (9, N) row-major Bt
        wT[6:9] = -np.einsum("jin,jn->in", Bt.reshape(3, 3, N), q)
    # sum V^T V per distinct time, sum V^T c per distinct (time, camera) pair
    tu, nu = prep.dt_u, prep.n_u.astype(float)
    tu2 = tu * tu
    A = np.zeros((nz, nz))
    A[_D0, _D0] = nu @ tu2
    A[_D0, _D1] = A[_D1, _D0] = 0.5 * float(nu @ (tu2 * tu))
    A[_D1, _D1] = 0.25 * float(nu @ (tu2 * tu2))
    cw = prep.c_pair * prep.n_c.astype(float)[:, None]
    b = np.empty(nz)
    b[0:3] = tp @ cw
    b[3:6] = hp @ cw
    if biased:
        A[0:3, 6:9] = -np.einsum("u,uij->ij", nu * tu, Bu)
        A[3:6, 6:9] = -np.einsum("u,uij->ij", nu * 0.5 * tu2, Bu)
        A[6:9, 0:3] = A[0:3, 6:9].T
        A[6:9, 3:6] = A[3:6, 6:9].T
        A[6:9, 6:9] = np.einsum("u,uki,ukj->ij", nu, Bu, Bu)
        b[6:9] = -np.einsum("pki,pk->i", Bu[prep.combo_u], cw)
    A -= wT @ wT.T
    b -= wT @ qc
    # per-point sums, rows: P (6, packed), dt P (6), dt^2/2 P (6), P c (3), q (3) [, P V_b = -(Bt + q w_b^T) (9)]
    X = _rows_buffer(33 if biased else 24, N)
    P = X[0:6]
    np.multiply(q[_SYM_I], q[_SYM_J], out=P)
    np.subtract(_EYE_PACKED, P, out=P)
    np.multiply(dt, P, out=X[6:12])
    np.multiply(h, P, out=X[12:18])
    np.multiply(q, qc, out=X[18:21])
    np.subtract(c, X[18:21], out=X[18:21])
    X[21:24] = q
    if biased:
        Xb = X[24:33].reshape(3, 3, N)
        np.multiply(q[:, None, :], wT[None, 6:9, :], out=Xb)
        Xb += Bt.reshape(3, 3, N)
        np.negative(Xb, out=Xb)
    Y = np.add.reduceat(X, prep.starts, axis=1)
    M = Y.shape[1]
    # [F_j | e_j] (M, 3, nz + 1); [K_j | k_j] = H_j [F_j | e_j]; one product gives the A and b updates
    FE = Y.T[:, _FE_COLUMNS[nz]].reshape(M, 3, nz + 1)
    KE = inv_sym3_packed(Y[0:6]) @ FE
    G = FE.reshape(-1, nz + 1).T[:nz] @ KE.reshape(-1, nz + 1)
    A -= G[:, :nz]
    b -= G[:, nz]
    return A, b, KE[:, :, :nz], KE[:, :, nz], Y[21:24].T


def solve_p2o(window: Window, *, acc_bias: bool = False, gravity: float | None = 9.81, gyro_bias=None,
              kinematics=None, gates: QualityGates | None = None, outliers=None,
              backend: str | None = None) -> ClosedFormResult:
    """Closed-form visual-inertial structure from motion, point-to-observation (the paper).

    window: IMU + rig + observations; RCS = IMU frame at window.t0.
    acc_bias: estimate the accelerometer bias (9x9 system) instead of 6x6.
    gravity: |g0| to enforce, m/s^2; None solves unconstrained.
    gyro_bias (3,) rad/s: known gyroscope bias removed before integration.
    kinematics: object with ``at(t) -> KinematicTerms`` replacing IMU
    integration (exact-algebra tests, external integrators).
    gates: :class:`QualityGates` (defaults documented there).
    outliers: optional :class:`OutlierConfig` for residual-based track rejection.
    backend: "numpy" (reference), "numba" (compiled) or None (auto, see
    :mod:`visfm_gtsam.backend`).

    Returns a :class:`ClosedFormResult`; expected failures (weak excitation,
    degenerate geometry) set ``ok=False`` with a status and reason.
    """
    if outliers is not None:
        return solve_with_outliers(P2O, window, acc_bias=acc_bias, gravity=gravity, gyro_bias=gyro_bias,
                                   kinematics=kinematics, gates=gates, config=outliers, backend=backend)
    return solve_p2o_residuals(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=gyro_bias,
                               kinematics=kinematics, gates=gates, backend=backend)[0]


def solve_p2o_residuals(window: Window, *, acc_bias: bool = False, gravity: float | None = 9.81, gyro_bias=None,
                        kinematics=None, gates: QualityGates | None = None,
                        backend: str | None = None) -> tuple[ClosedFormResult, np.ndarray]:
    """:func:`solve_p2o` without the outlier stage, also returning the point-to-ray residuals.

    Returns (result, r) with r (N, 3) m: ``P_ji (p_C(t_ji) - m_j)`` per observation in
    input order (what the outlier stage scores and the gyroscope-bias estimate minimises).
    """
    t_start = time.perf_counter()
    gamma, bg = check_common_args(window, acc_bias, gravity, gyro_bias, kinematics)
    backend = resolve(backend)
    nz = 9 if acc_bias else 6
    if backend == "numba" and kinematics is None:
        return _solve_compiled(window, nz, gamma, bg, gates, t_start)
    # numpy reference (and any injected kinematics, evaluated through their own at())
    kin = make_kinematics(window, kinematics, bg, "numpy")
    t1 = time.perf_counter()
    prep = prepare(window, kin)
    A, b, K, k, q_sum = _p2o_system(prep, nz)
    t2 = time.perf_counter()
    sol = solve_reduced(A, b, gamma, hint=gravity_hint(prep), biased=acc_bias)
    points = K @ sol.z_internal - k
    # as rows (component x observation), like the bearings: d = m_j - p_C, depths = q . d, r = d - depth q
    qT = prep.q.T
    rT = points.T.take(prep.pid_inv, axis=1)
    rT -= camera_positions(prep, sol.z, rows=True)
    depths = np.einsum("in,in->n", qT, rT)
    rT -= depths * qT
    residual_rms = math.sqrt(float(np.einsum("in,in->", rT, rT)) / depths.shape[0])
    r = rT.T
    t3 = time.perf_counter()
    cheirality, finite = cheirality_of(sol.z, points, depths)
    res = assemble(solver="p2o", window=window, z=sol.z, z_free=sol.z_free, cond=sol.cond,
                   point_ids=prep.point_ids, points=points, depths=depths, residual_rms=residual_rms,
                   acc_bias=acc_bias, gamma=gamma, gyro_bias=bg, gates=gates, solved=sol.ok and finite,
                   cheirality=cheirality, parallax=parallax_deg(prep, q_sum),
                   rotation=rotation_diagnostics(kin, prep.R_u),
                   excitation=acc_excitation(kin, window, sol.z[6:9] if acc_bias else None),
                   timings=(t_start, t1 - t_start, t2 - t1, t3 - t2, time.perf_counter() - t3))
    return res, r


_NO_GYRO_BIAS = np.zeros(3)
_NO_GYRO_BIAS.setflags(write=False)


def _solve_compiled(window: Window, nz: int, gamma: float | None, bg, gates, t_start: float):
    """The compiled path: one call of :func:`visfm_gtsam._kernels.p2o_solve` (integration, build,
    exact solve, back-substitution and the gates' numbers), then the gates and the result."""
    from .. import _kernels

    imu, obs, rig = window.imu, window.obs, window.rig
    (z, z_free, cond, _, point_ids, points, depths, r, residual_rms, cheirality, finite, parallax, rot_max,
     rot_axes, excitation, tk) = _kernels.p2o_solve(
        imu.t, imu.gyro, imu.acc, _NO_GYRO_BIAS if bg is None else bg, window.t0, window.t_end, obs.t, obs.cam,
        obs.point_id, obs.xy, rig.R_imu_cam, rig.p_imu_cam, window.frame_times, nz,
        math.nan if gamma is None else gamma)
    tk = tk.tolist()
    res = assemble(solver="p2o", window=window, z=z, z_free=z_free, cond=cond, point_ids=point_ids, points=points,
                   depths=depths, residual_rms=residual_rms, acc_bias=nz == 9, gamma=gamma, gyro_bias=bg,
                   gates=gates, solved=finite, cheirality=cheirality, parallax=math.degrees(parallax),
                   rotation=(math.degrees(rot_max), math.degrees(rot_axes)), excitation=excitation,
                   timings=(t_start, tk[1] - tk[0], tk[2] - tk[1], tk[3] - tk[2], tk[4] - tk[3]))
    return res, r


def _solve_plain(window: Window, **kw) -> ClosedFormResult:
    return solve_p2o_residuals(window, **kw)[0]


#: p2o in the solver registry: the outlier stage and the gyroscope-bias estimate reach the
#: solver (and its point-to-ray residuals) through this, not by name.
P2O = register_solver(SolverSpec("p2o", _solve_plain, solve_p2o_residuals))
