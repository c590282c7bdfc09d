"""Pre-processing and result assembly shared by the p2o and o2o solvers.

Per observation (j = point, i = observation) both solvers need, in the RCS:

* the bearing ``q_ji = R_I(t_ji) R_imu_cam u_ji`` (unit), and
* ``c_ji = -R_I(t_ji) p_imu_cam - S(t_ji)`` (eq. 4),

plus ``dt_ji`` and ``B(t_ji)``.  Rotations and position terms are evaluated once
per *distinct* time, and camera rotations once per distinct (time, camera)
pair, so a global-shutter stereo window costs 2 x frames rotations, not 2 x
observations.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics import ImuKinematics
from ..lie import so3_log
from ..types import ClosedFormDiagnostics, ClosedFormResult, Status, Window
from .gates import BASELINE_MIN_M, DEFAULT_GATES, QualityGates, evaluate_gates

__all__ = ["Prepared", "prepare", "make_kinematics", "segment_sum", "check_common_args"]


@dataclass(eq=False)
class Prepared:
    n: int
    dt_u: np.ndarray       # (U,) distinct times relative to t0
    inv_u: np.ndarray      # (N,) observation -> distinct time
    n_u: np.ndarray        # (U,) observations per distinct time
    R_u: np.ndarray        # (U, 3, 3)
    B_u: np.ndarray        # (U, 3, 3)
    S_u: np.ndarray        # (U, 3)
    combo_u: np.ndarray    # (P,) (time, camera) pair -> distinct time
    cinv: np.ndarray       # (N,) observation -> pair
    n_c: np.ndarray        # (P,) observations per pair
    c_pair: np.ndarray     # (P, 3)
    q: np.ndarray          # (N, 3) unit bearings in RCS (a view of a (3, N) array)
    point_ids: np.ndarray  # (M,) sorted distinct ids
    pid_inv: np.ndarray    # (N,) observation -> point
    order: np.ndarray | None  # (N,) observations sorted by point (None: already sorted)
    starts: np.ndarray     # (M,) segment starts in the sorted order
    counts: np.ndarray     # (M,)

    @functools.cached_property
    def c(self) -> np.ndarray:
        """(N, 3) ``c_ji = -R_I(t_ji) p_imu_cam - S(t_ji)`` (eq. 4) per observation."""
        return self.c_pair.take(self.cinv, axis=0)

    @functools.cached_property
    def dt(self) -> np.ndarray:
        """(N,) observation times relative to t0, s."""
        return self.dt_u[self.inv_u]


def check_common_args(window, acc_bias, gravity, gyro_bias, kinematics):
    from .._checks import finite_scalar, float_array

    if not isinstance(window, Window):
        raise InputError("window", "a Window", type(window).__name__)
    if not isinstance(acc_bias, (bool, np.bool_)):
        raise InputError("acc_bias", "True or False", repr(acc_bias))
    gamma = finite_scalar("gravity", gravity, positive=True, allow_none=True)
    bg = None if gyro_bias is None else float_array("gyro_bias", gyro_bias, (3,))
    if kinematics is not None:
        if not hasattr(kinematics, "at"):
            raise InputError("kinematics", "an object with at(t) -> KinematicTerms", type(kinematics).__name__)
        if bg is not None:
            raise InputError("gyro_bias", "None when kinematics are injected (they already fix the rotation)",
                             "an array")
    return gamma, bg


def make_kinematics(window: Window, kinematics, gyro_bias, backend: str = "numpy"):
    """The injected kinematics, or second-order IMU integration over the window."""
    if kinematics is not None:
        return kinematics
    return ImuKinematics(window.imu, window.t0, window.t_end, gyro_bias, backend)


def terms_at(kin, t: np.ndarray):
    """``kin.at(t)``, checked when the kinematics were injected by the caller.

    Injected kinematics must return dt (n,), R (n, 3, 3), S (n, 3), B (n, 3, 3),
    all finite, R orthonormal to 1e-6; anything else is the caller's mistake
    (:class:`InputError` naming ``kinematics.at``), not a solver failure.
    """
    terms = kin.at(t)
    if isinstance(kin, ImuKinematics):
        return terms
    from .._checks import float_array

    sizes = {"n": t.shape[0]}
    for name, shape in (("dt", ("n",)), ("R", ("n", 3, 3)), ("S", ("n", 3)), ("B", ("n", 3, 3))):
        if not hasattr(terms, name):
            raise InputError("kinematics.at", "an object with dt, R, S and B (KinematicTerms)",
                             type(terms).__name__)
        float_array(f"kinematics.at(t).{name}", getattr(terms, name), shape, sizes)
    R = np.asarray(terms.R, dtype=float)
    err = float(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max()) if R.shape[0] else 0.0
    if err > 1e-6:
        raise InputError("kinematics.at(t).R", "rotation matrices (|R^T R - I| <= 1e-6)", f"|R^T R - I| = {err:.2e}")
    return terms


def gravity_hint(prep: Prepared) -> np.ndarray:
    """Rough direction of g0 in RCS: -S(t_last) (S ~ -dt^2/2 g0 for short windows)."""
    return -prep.S_u[-1] if prep.S_u.shape[0] else np.zeros(3)


def segment_sum(X: np.ndarray, prep: Prepared) -> np.ndarray:
    """Per-point sums of per-observation rows X (N, ...) -> (M, ...)."""
    Xs = X if prep.order is None else X.take(prep.order, axis=0)
    return np.add.reduceat(Xs, prep.starts, axis=0)


def _groups(x: np.ndarray):
    """(distinct values, inverse, counts) of a 1-D array, as ``np.unique`` returns them; by its runs
    when ``x`` is already non-decreasing (observations stored time by time), without sorting."""
    n = x.shape[0]
    if n > 1 and bool((x[1:] >= x[:-1]).all()):
        new = np.empty(n, dtype=bool)
        new[0] = True
        np.not_equal(x[1:], x[:-1], out=new[1:])
        starts = new.nonzero()[0]
        counts = _run_lengths(starts, n)
        return x[starts], np.repeat(np.arange(starts.shape[0]), counts), counts
    return np.unique(x, return_inverse=True, return_counts=True)


def _run_lengths(starts: np.ndarray, n: int) -> np.ndarray:
    """Lengths of the runs that begin at ``starts`` (increasing, starts[0] = 0) in an array of length n."""
    counts = np.empty_like(starts)
    np.subtract(starts[1:], starts[:-1], out=counts[:-1])
    counts[-1] = n - starts[-1]
    return counts


def _point_index(pid: np.ndarray):
    """(point_ids, pid_inv, order, starts, counts) of the observations' point ids (see :class:`Prepared`)."""
    n = pid.shape[0]
    if n > 1 and bool((pid[1:] >= pid[:-1]).all()):
        order = None
        sp = pid
    else:
        # stable sort by id; ids within a span of 2^16 sort as uint16 (a radix sort, O(N))
        lo = pid.min()
        key = (pid - lo).astype(np.uint16) if int(pid.max() - lo) < 65536 else pid
        order = np.argsort(key, kind="stable")
        sp = pid[order]
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.not_equal(sp[1:], sp[:-1], out=new[1:])
    starts = new.nonzero()[0]
    counts = _run_lengths(starts, n)
    seg = np.repeat(np.arange(starts.shape[0]), counts)
    if order is None:
        pid_inv = seg
    else:
        pid_inv = np.empty(n, dtype=seg.dtype)
        pid_inv[order] = seg
    return sp[starts], pid_inv, order, starts, counts


def prepare(window: Window, kin) -> Prepared:
    obs = window.obs
    rig = window.rig
    t = obs.t
    tu, inv_u, n_u = _groups(t)
    terms = terms_at(kin, tu)
    R_u, S_u, B_u, dt_u = terms.R, terms.S, terms.B, np.asarray(terms.dt, dtype=float)
    C = len(rig)
    if C == 1:
        combo_u = np.arange(tu.shape[0])
        cinv = inv_u
        n_c = n_u
        cam_of_pair = np.zeros(tu.shape[0], dtype=np.int64)
    else:
        uk, cinv, n_c = _groups(inv_u * C + obs.cam)
        combo_u = uk // C
        cam_of_pair = uk % C
    R_ic = rig.R_imu_cam
    p_ic = rig.p_imu_cam
    R_pair = R_u[combo_u] @ R_ic[cam_of_pair]                                   # camera-to-RCS
    c_pair = -np.einsum("nij,nj->ni", R_u[combo_u], p_ic[cam_of_pair]) - S_u[combo_u]
    # unit bearings q = R_pair (x, y, 1) / |(x, y, 1)| in the RCS (the pair's camera-to-RCS rotation); as
    # rows (component x observation) so that every step runs along the observations
    xy = obs.xy.T
    inv_norm = 1.0 / np.sqrt(xy[0] * xy[0] + xy[1] * xy[1] + 1.0)
    ux = xy[0] * inv_norm
    uy = xy[1] * inv_norm
    G = R_pair.reshape(-1, 9).T.take(cinv, axis=1)                              # (9, N): row 3 i + j is R_ij
    qT = G[0::3] * ux
    qT += G[1::3] * uy
    qT += G[2::3] * inv_norm
    point_ids, pid_inv, order, starts, counts = _point_index(obs.point_id)
    return Prepared(t.shape[0], dt_u, inv_u, n_u, R_u, B_u, S_u, combo_u, cinv, n_c, c_pair, qT.T,
                    point_ids, pid_inv, order, starts, counts)


# ------------------------------------------------------------------ diagnostics


def parallax_deg(prep: Prepared, q_sum: np.ndarray | None = None) -> float:
    """Median over points of twice the largest angle between a ray and the point's mean ray.

    q_sum: the per-point sums of the bearings (M, 3) when the caller has them already.
    """
    qs = segment_sum(prep.q, prep) if q_sum is None else q_sum
    qs = qs / np.maximum(np.sqrt(np.einsum("mi,mi->m", qs, qs)), 1e-300)[:, None]
    cosang = np.einsum("ni,ni->n", prep.q, qs.take(prep.pid_inv, axis=0))
    cs = cosang if prep.order is None else cosang[prep.order]
    per_point = np.arccos(np.clip(np.minimum.reduceat(cs, prep.starts), -1.0, 1.0))
    return float(np.degrees(2.0 * _median(per_point)))


def _median(x: np.ndarray) -> float:
    """np.median of a 1-D array (the same value: the middle element, or the mean of the two)."""
    s = np.sort(x)
    n = s.shape[0]
    return float(s[n // 2]) if n % 2 else float(0.5 * (s[n // 2 - 1] + s[n // 2]))


def rotation_diagnostics(kin, R_at_obs_times: np.ndarray | None = None) -> tuple[float, float]:
    """(largest rotation from the reference, deg; ~peak-to-peak rotation about the second axis, deg).

    Over the IMU integration nodes (independent of the observations); for
    injected kinematics, over the rotations at the observation times.
    """
    if isinstance(kin, ImuKinematics):
        if kin.backend == "numba":
            from .. import _kernels
            mx, cov = _kernels.rotation_stats(kin.rotations)
            ev = np.linalg.eigvalsh(cov)
            return float(np.degrees(mx)), float(np.degrees(2.0 * np.sqrt(max(ev[1], 0.0))))
        phi = kin.rotation_vectors()
    elif R_at_obs_times is None or R_at_obs_times.shape[0] == 0:
        return float("nan"), float("nan")
    else:
        phi = so3_log(R_at_obs_times)
    n = phi.shape[0]
    mx = math.sqrt(float(np.einsum("ni,ni->n", phi, phi).max()))
    if n > 1:
        dev = phi - phi.sum(axis=0) * (1.0 / n)
        ev = np.linalg.eigvalsh(dev.T @ dev * (1.0 / n))
    else:
        ev = np.zeros(3)
    return math.degrees(mx), math.degrees(2.0 * math.sqrt(max(float(ev[1]), 0.0)))


def acc_excitation(kin, window: Window, b_a) -> float:
    """RMS variation of the mean linear acceleration between consecutive frames, m/s^2 (b_a: the
    estimated accelerometer bias or None); NaN for injected kinematics or fewer than 3 frames."""
    # the mean acceleration over [t_i, t_i+1] is (Vy_i+1 - Vy_i)/dt + g0: g0 drops out of the variation
    if not isinstance(kin, ImuKinematics):
        return float("nan")
    ft = window.frame_times
    if ft[0] < kin.t0:
        ft = ft[ft >= kin.t0]
    if ft.shape[0] < 3:
        return float("nan")
    Vy, VR = kin.velocity_terms(ft)
    if b_a is not None:
        Vy = Vy - VR @ b_a
    a = (Vy[1:] - Vy[:-1]) / (ft[1:] - ft[:-1])[:, None]
    a -= a.sum(axis=0) * (1.0 / a.shape[0])
    return math.sqrt(float(np.einsum("ij,ij->", a, a)) / a.shape[0])


def cheirality_of(z: np.ndarray, points: np.ndarray, depths: np.ndarray) -> tuple[float, bool]:
    """(share of positive depths, whether z, points and depths are all finite); NaN share if not finite."""
    finite = bool(np.isfinite(z).all() and np.isfinite(points).all() and np.isfinite(depths).all())
    n = depths.shape[0]
    return (float(np.count_nonzero(depths > 0)) / n if finite and n else float("nan")), finite


def assemble(*, solver: str, window: Window, z: np.ndarray, z_free: np.ndarray, cond: float,
             point_ids: np.ndarray, points: np.ndarray, depths: np.ndarray, residual_rms: float,
             acc_bias: bool, gamma: float | None, gyro_bias, gates: QualityGates | None, timings: tuple,
             solved: bool, cheirality: float, parallax: float, rotation: tuple[float, float], excitation: float,
             inliers=None, n_outliers: int = 0) -> ClosedFormResult:
    """Gate the solution and pack it with its diagnostics.

    timings: (t_start, t_integrate, t_build, t_solve, t_gate_numbers) in s; the time of the gate
    evaluation here is added to the last.  solved: the solve succeeded and every output is finite.
    """
    t_start, t_int, t_build, t_solve, t_gates = timings
    t_eval = time.perf_counter()
    v0, g0 = z[0:3].copy(), z[3:6].copy()
    ba = z[6:9].copy() if acc_bias else np.zeros(3)
    g_free = z_free[3:6].copy() if z_free.shape[0] >= 6 else np.full(3, np.nan)
    rot_deg, rot_axes = rotation
    if gates is None:
        gates = DEFAULT_GATES
    elif not isinstance(gates, QualityGates):
        raise InputError("gates", "a QualityGates or None", type(gates).__name__)
    n_obs = int(depths.shape[0])
    n_points = int(point_ids.shape[0])
    n_frames = int(window.n_frames)
    status, reason = evaluate_gates(
        gates, multi_camera=window.rig.baseline > BASELINE_MIN_M, n_frames=n_frames, n_points=n_points,
        acc_bias=acc_bias, gamma=gamma, cond=cond, cheirality=cheirality,
        g_free_norm=math.sqrt(float(g_free @ g_free)), excitation=excitation, rot_deg=rot_deg,
        rot_axes_deg=rot_axes, parallax_deg=parallax,
        acc_bias_norm=math.sqrt(float(ba @ ba)) if acc_bias else None, solved=solved)
    t_end = time.perf_counter()
    diag = ClosedFormDiagnostics(
        cond=float(cond), cheirality=cheirality, residual_rms=float(residual_rms), gravity_unconstrained=g_free,
        acc_excitation=excitation, rotation_deg=rot_deg, rotation_axes_deg=rot_axes, parallax_deg=parallax,
        n_observations=n_obs, n_points=n_points, n_frames=n_frames,
        n_outliers=int(n_outliers), t_integrate=t_int, t_build=t_build, t_solve=t_solve,
        t_gates=t_gates + (t_end - t_eval), t_total=t_end - t_start)
    bg = np.zeros(3) if gyro_bias is None else np.array(gyro_bias, dtype=float)
    for a in (v0, g0, ba, points, depths):
        a.setflags(write=False)
    return ClosedFormResult(
        v0=v0, g0=g0, acc_bias=ba, point_ids=point_ids, points=points, depths=depths,
        ok=status is Status.OK, status=status, reason=reason, solver=solver, t0=float(window.t0),
        gyro_bias=bg, acc_bias_estimated=bool(acc_bias),
        inliers=np.ones(n_obs, dtype=bool) if inliers is None else inliers, diagnostics=diag)


# ------------------------------------------------------- shared by the solvers


def inv_sym3(M: np.ndarray) -> np.ndarray:
    """Inverse of a stack of symmetric 3x3 matrices (n, 3, 3) by the adjugate (see :func:`inv_sym3_packed`)."""
    return inv_sym3_packed(M.reshape(-1, 9).T[[0, 1, 2, 4, 5, 8]])


def inv_sym3_packed(P: np.ndarray) -> np.ndarray:
    """Inverse (n, 3, 3) of a stack of symmetric 3x3 matrices given packed as rows (6, n): 00, 01, 02, 11, 12,
    22; by the adjugate.

    Blocks with a relative determinant below 1e-14 (a point whose rays are all
    parallel) get the pseudo-inverse instead, so a no-parallax point adds its
    perpendicular constraints and nothing along the ray.
    """
    a, b, c, d, e, f = P
    adj = np.empty((9, P.shape[1]))
    A, B, C, D, E, F = adj[0], adj[1], adj[2], adj[4], adj[5], adj[8]
    np.subtract(d * f, e * e, out=A)
    np.subtract(c * e, b * f, out=B)
    np.subtract(b * e, c * d, out=C)
    np.subtract(a * f, c * c, out=D)
    np.subtract(b * c, a * e, out=E)
    np.subtract(a * d, b * b, out=F)
    det = a * A + b * B + c * C
    tr = (a + d + f) * (1.0 / 3.0)
    bad = ~(det > 1e-14 * tr * tr * tr)
    inv_det = 1.0 / np.where(bad, 1.0, det)
    adj[0:3] *= inv_det
    adj[4:6] *= inv_det
    adj[8] *= inv_det
    adj[3], adj[6], adj[7] = adj[1], adj[2], adj[5]
    out = np.ascontiguousarray(adj.T).reshape(-1, 3, 3)
    if bad.any():
        M = P.T[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
        out[bad] = np.linalg.pinv(M[bad], rcond=1e-10, hermitian=True)
    return out


def bias_basis(prep: Prepared) -> np.ndarray:
    """(U, 3, 3) ``B(t) - dt^2/2 I``: the bias column in the (v0, g0 - b_a, b_a) parameters."""
    Bt = prep.B_u.copy()
    h = 0.5 * prep.dt_u * prep.dt_u
    for i in range(3):
        Bt[:, i, i] -= h
    return Bt


def camera_positions(prep: Prepared, z: np.ndarray, rows: bool = False) -> np.ndarray:
    """p_C (N, 3) in RCS: V z - c, evaluated per (time, camera) pair; z = (v0, g0, [b_a]).

    rows: return them as rows (3, N) instead.
    """
    tp = prep.dt_u[prep.combo_u]
    pc = tp[:, None] * z[0:3] + (0.5 * tp * tp)[:, None] * z[3:6] - prep.c_pair
    if z.shape[0] == 9:
        pc -= prep.B_u[prep.combo_u] @ z[6:9]
    return pc.T.take(prep.cinv, axis=1) if rows else pc.take(prep.cinv, axis=0)
