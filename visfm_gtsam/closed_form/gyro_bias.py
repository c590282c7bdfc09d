"""Gyroscope bias before the graph: minimise the p2o residual over b_g.

The closed form is linear in (v0, g0, b_a) only for a known rotation; a
gyroscope bias rotates every bearing and breaks that (Sec. III).  Following the
idea of Kaiser et al. (RAL 2017) applied to p2o, b_g is found by non-linear
least squares on the p2o point-to-ray residuals, each evaluation a full p2o
solve (variable projection: v0, g0, b_a and the points are re-solved exactly
for every b_g):

1. r(b_g) = the stacked residuals ``P_ji (p_C(t_ji) - m_j)`` of solve_p2o with
   the gyroscope corrected by b_g (3N values, m);
2. Levenberg-Marquardt on the 3 unknowns, forward-difference Jacobian
   (step 1e-5 rad/s: 4 solves per iteration), damping adapted on success;
3. stop when the step is below ``tol`` rad/s or the cost stops decreasing.

Cost: typically 3-5 iterations, ~15-25 solves (see ``scripts/bench_refine.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._checks import check_int, finite_scalar, float_array
from ..types import ClosedFormResult, Window
from .gates import QualityGates
from .p2o import solve_p2o_residuals

__all__ = ["GyroBiasEstimate", "estimate_gyro_bias"]


@dataclass(frozen=True, eq=False)
class GyroBiasEstimate:
    """gyro_bias (3,) rad/s (gtsam sign); result: the p2o solve at that bias;
    cost0/cost: sum of squared residuals (m^2) at the initial and final bias;
    covariance (3, 3): Gauss-Newton covariance of b_g scaled by the residual
    variance ((rad/s)^2); iterations, n_solves, elapsed (s), converged."""

    gyro_bias: np.ndarray
    result: ClosedFormResult
    cost0: float
    cost: float
    covariance: np.ndarray
    iterations: int
    n_solves: int
    elapsed: float
    converged: bool


def estimate_gyro_bias(window: Window, *, acc_bias: bool = False, gravity: float | None = 9.81, init=None,
                       max_iterations: int = 10, tol: float = 1e-6, step: float = 1e-5,
                       gates: QualityGates | None = None, backend: str | None = None) -> GyroBiasEstimate:
    """Gyroscope bias (3,) rad/s minimising the p2o residual of ``window``.

    init (3,): starting bias (default zeros).  The other arguments are those of
    :func:`solve_p2o`.  The returned ``result`` is the p2o solve at the estimate
    (its own ok/status apply).
    """
    t_start = time.perf_counter()
    b = np.zeros(3) if init is None else float_array("init", init, (3,)).copy()
    check_int("max_iterations", max_iterations, minimum=1)
    tol = finite_scalar("tol", tol, positive=True)
    step = finite_scalar("step", step, positive=True)
    n_solves = 0

    def evaluate(bg):
        nonlocal n_solves
        n_solves += 1
        res, r = solve_p2o_residuals(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=bg, gates=gates,
                                     backend=backend)
        return res, r.reshape(-1)

    res, r = evaluate(b)
    cost0 = cost = float(r @ r)
    lam = 1e-3
    converged = False
    it = 0
    JtJ = np.eye(3)
    for it in range(1, max_iterations + 1):
        if not np.all(np.isfinite(r)):
            break
        J = np.empty((r.shape[0], 3))
        for i in range(3):
            db = b.copy()
            db[i] += step
            J[:, i] = (evaluate(db)[1] - r) / step
        JtJ = J.T @ J
        g = J.T @ r
        improved = False
        for _ in range(8):
            delta = -np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ)) + 1e-18 * np.eye(3), g)
            res_new, r_new = evaluate(b + delta)
            cost_new = float(r_new @ r_new)
            if np.isfinite(cost_new) and cost_new <= cost:
                b = b + delta
                res, r = res_new, r_new
                improved = cost - cost_new
                cost = cost_new
                lam = max(lam / 10.0, 1e-9)
                break
            lam *= 10.0
        if improved is False or np.linalg.norm(delta) < tol or improved <= 1e-12 * cost:
            converged = improved is not False or np.linalg.norm(delta) < tol
            break
    dof = max(r.shape[0] - 3, 1)
    try:
        cov = np.linalg.inv(JtJ) * (cost / dof)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    return GyroBiasEstimate(gyro_bias=b, result=res, cost0=cost0, cost=cost, covariance=cov, iterations=it,
                            n_solves=n_solves, elapsed=time.perf_counter() - t_start, converged=bool(converged))
