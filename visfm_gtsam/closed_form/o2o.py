"""o2o: the observation-to-observation baseline (Martinelli IJCV 2013; Kaiser et al. RAL 2017).

Each observation i of point j is paired with the point's first observation r
(earliest time, then lowest camera index); the point is eliminated by the
difference of the two visual-inertial triangulations (eq. 4)::

    (V_r - V_i) z + lambda_r q_r - lambda_i q_i = c_r - c_i        (3 rows per pair)

with every depth an unknown.  Solution, as a sparse linear least-squares problem:

1. build D (dense, 3P x nz), E (scipy.sparse, 3P x N: two columns per pair) and y;
2. normal equations; the depth block E^T E is block-diagonal (one arrowhead
   block per point) and is factorised once with SuperLU (``scipy.sparse.linalg.splu``);
3. Schur complement onto z: ``A = D^T D - D^T E (E^T E)^-1 E^T D`` (6x6 or 9x9),
   then the same exact gravity-constrained solve as p2o (:mod:`.gravity`);
4. back-substitute all depths ``lambda = (E^T E)^-1 (E^T y - E^T D z)``;
5. points = mean of the depth-based reconstructions ``lambda_i q_i + p_C(t_i)``.
"""

from __future__ import annotations

import time

import numpy as np

from ..types import ClosedFormResult, Window
from ..backend import resolve
from .common import (Prepared, acc_excitation, assemble, bias_basis, camera_positions, check_common_args,
                     cheirality_of, gravity_hint, make_kinematics, parallax_deg, prepare, rotation_diagnostics,
                     segment_sum)
from .gates import QualityGates
from .gravity import QuadraticSolution, solve_reduced
from .outliers import solve_with_outliers
from .solvers import SolverSpec, register_solver

__all__ = ["solve_o2o", "o2o_system"]


def _pairs(prep: Prepared, t: np.ndarray, cam: np.ndarray):
    """(ref, other) observation indices: every observation paired with its point's first."""
    order = np.lexsort((np.arange(prep.n), cam, t, prep.pid_inv))
    pid_sorted = prep.pid_inv[order]
    first = np.ones(prep.n, dtype=bool)
    first[1:] = pid_sorted[1:] != pid_sorted[:-1]
    ref_of_sorted = order[np.flatnonzero(first)][np.cumsum(first) - 1]
    other = order[~first]
    ref = ref_of_sorted[~first]
    return ref, other


def o2o_system(prep: Prepared, nz: int, t: np.ndarray, cam: np.ndarray):
    """Dense D, sparse E, right-hand side y of the pairwise system."""
    import scipy.sparse as sp  # here, not at import: the package imports without scipy.sparse's cost

    ref, oth = _pairs(prep, t, cam)
    P = ref.shape[0]
    dtr, dto = prep.dt[ref], prep.dt[oth]
    D = np.zeros((P, 3, nz))
    idx = np.arange(3)
    D[:, idx, idx] = (dtr - dto)[:, None]
    D[:, idx, idx + 3] = (0.5 * (dtr * dtr - dto * dto))[:, None]
    if nz == 9:  # bias in the (v0, g0 - b_a, b_a) parameters, as p2o
        Bu = bias_basis(prep)
        D[:, :, 6:9] = -(Bu[prep.inv_u[ref]] - Bu[prep.inv_u[oth]])
    y = (prep.c[ref] - prep.c[oth]).reshape(-1)
    rows = np.arange(3 * P)
    data = np.concatenate([prep.q[ref].reshape(-1), -prep.q[oth].reshape(-1)])
    cols = np.concatenate([np.repeat(ref, 3), np.repeat(oth, 3)])
    E = sp.csr_matrix((data, (np.concatenate([rows, rows]), cols)), shape=(3 * P, prep.n))
    return D.reshape(3 * P, nz), E, y, ref, oth


def solve_o2o(window: Window, *, acc_bias: bool = False, gravity: float | None = 9.81, gyro_bias=None,
              kinematics=None, gates: QualityGates | None = None, outliers=None,
              backend: str | None = None) -> ClosedFormResult:
    """Observation-to-observation closed form (the paper's baseline); same calling convention as :func:`solve_p2o`.

    ``backend`` only selects the IMU integration (shared with p2o); the
    pairwise system is always built with numpy and solved with scipy.sparse.
    """
    if outliers is not None:
        return solve_with_outliers(O2O, window, acc_bias=acc_bias, gravity=gravity, gyro_bias=gyro_bias,
                                   kinematics=kinematics, gates=gates, config=outliers, backend=backend)
    return _solve_plain(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=gyro_bias, kinematics=kinematics,
                        gates=gates, backend=backend)


def _solve_plain(window: Window, *, acc_bias: bool = False, gravity: float | None = 9.81, gyro_bias=None,
                 kinematics=None, gates: QualityGates | None = None, backend: str | None = None) -> ClosedFormResult:
    """solve_o2o without the outlier stage."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    t_start = time.perf_counter()
    gamma, bg = check_common_args(window, acc_bias, gravity, gyro_bias, kinematics)
    kin = make_kinematics(window, kinematics, bg, resolve(backend) if kinematics is None else "numpy")
    t1 = time.perf_counter()
    prep = prepare(window, kin)
    nz = 9 if acc_bias else 6
    D, E, y, ref, oth = o2o_system(prep, nz, window.obs.t, window.obs.cam)
    Et = E.T.tocsr()
    EtE = (Et @ E).tocsc()
    EtD = Et @ D
    Ety = Et @ y
    solved = True
    X = None
    # no regularisation unless the depth block is exactly singular (rays of a
    # point all parallel): a ridge term biases every depth and hence z
    for reg in (0.0, 1e-12 * max(float(EtE.diagonal().max(initial=0.0)), 1.0)):
        try:
            M = EtE if reg == 0.0 else EtE + reg * sp.identity(prep.n, format="csc")
            X = spla.splu(M).solve(np.column_stack([EtD, Ety]))
        except RuntimeError:
            continue
        if np.all(np.isfinite(X)):
            break
        X = None
    if X is not None:
        A = D.T @ D - EtD.T @ X[:, :nz]
        b = D.T @ y - EtD.T @ X[:, nz]
    else:
        solved = False
        A = np.full((nz, nz), np.nan)
        b = np.full(nz, np.nan)
    t2 = time.perf_counter()
    if solved:
        sol = solve_reduced(A, b, gamma, hint=gravity_hint(prep), biased=acc_bias)
    else:
        nan = np.full(nz, np.nan)
        sol = QuadraticSolution(nan, nan, nan, float("inf"), 0.0, False)
    z = sol.z
    if sol.ok:
        depths = X[:, nz] - X[:, :nz] @ sol.z_internal
        p_c = camera_positions(prep, z)
        recon = depths[:, None] * prep.q + p_c
        points = segment_sum(recon, prep) / prep.counts[:, None]
        res = D @ z + E @ depths - y
        residual_rms = float(np.sqrt(np.sum(res * res) / max(ref.shape[0], 1)))
    else:
        depths = np.full(prep.n, np.nan)
        points = np.full((prep.point_ids.shape[0], 3), np.nan)
        residual_rms = float("nan")
    t3 = time.perf_counter()
    cheirality, finite = cheirality_of(z, points, depths)
    return assemble(solver="o2o", window=window, z=z, z_free=sol.z_free, cond=sol.cond,
                    point_ids=prep.point_ids, points=points, depths=depths, residual_rms=residual_rms,
                    acc_bias=acc_bias, gamma=gamma, gyro_bias=bg, gates=gates,
                    solved=solved and sol.ok and finite, cheirality=cheirality, parallax=parallax_deg(prep),
                    rotation=rotation_diagnostics(kin, prep.R_u),
                    excitation=acc_excitation(kin, window, z[6:9] if acc_bias else None),
                    timings=(t_start, t1 - t_start, t2 - t1, t3 - t2, time.perf_counter() - t3))


#: o2o in the solver registry (see :mod:`.solvers`).
O2O = register_solver(SolverSpec("o2o", _solve_plain))
