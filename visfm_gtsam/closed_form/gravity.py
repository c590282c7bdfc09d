"""Least squares on the reduced system with or without ``|g0| = gamma``.

Both solvers reduce to the quadratic ``J(z) = z^T A z - 2 b^T z`` in
``z = [v0 (3), g0 (3), b_a (3, optional)]``.  With the constraint:

1. eliminate u = (v0, b_a):  u = A_uu^-1 (b_u - A_ug g);
2. what is left is ``g^T M g - 2 m^T g`` with the 3x3 Schur complement M;
3. minimise on the sphere |g| = gamma exactly: with M = Q diag(d) Q^T and
   beta = Q^T m, the minimiser is g = Q beta / (d - mu) where mu <= d_min solves
   the secular equation sum_i beta_i^2 / (d_i - mu)^2 = gamma^2 (one scalar
   root, bracketed and found by safeguarded Newton to machine precision); the
   "hard case" beta_min = 0 is handled explicitly.

No iteration on z itself: the answer is exact up to the 1-D root.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["QuadraticSolution", "solve_reduced", "scaled_condition", "sphere_constrained_min"]


@dataclass(frozen=True, eq=False)
class QuadraticSolution:
    z: np.ndarray            # (v0, g0[, b_a]): constrained if gamma given
    z_free: np.ndarray       # unconstrained solution, same parameters (NaN if singular)
    z_internal: np.ndarray   # solution in the parameters A was built in
    cond: float              # condition number of the Jacobi-scaled A
    mu: float                # Lagrange multiplier of |g0| = gamma (0 without)
    ok: bool                 # False if A is numerically singular


def scaled_condition(A: np.ndarray) -> float:
    """2-norm condition number of D A D with D = diag(A)^-1/2 (inf if singular)."""
    d = np.diag(A)
    if not np.all(np.isfinite(A)) or np.any(d <= 0):
        return float("inf")
    s = 1.0 / np.sqrt(d)
    ev = np.linalg.eigvalsh(A * s[:, None] * s[None, :])
    if ev[0] <= ev[-1] * 1e-300:
        return float("inf")
    return float(ev[-1] / ev[0])


def sphere_constrained_min(M: np.ndarray, m: np.ndarray, gamma: float,
                           hint: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """argmin_g g^T M g - 2 m^T g subject to |g| = gamma; returns (g, mu).

    M (3, 3) symmetric; ``hint`` breaks the sign tie of the hard case (and of
    m = 0), e.g. the direction of -mean(R f).
    """
    d, Q = np.linalg.eigh(0.5 * (M + M.T))
    beta = Q.T @ m
    nb = math.sqrt(float(beta @ beta))
    scale = max(float(np.abs(d).max()), nb / gamma, 1e-300)
    tiny = 1e-13 * scale
    if nb <= tiny * gamma:
        # m ~ 0: any minimiser is an eigenvector of the smallest eigenvalue
        g = Q[:, 0] * gamma
        if hint is not None and g @ hint < 0:
            g = -g
        return g, float(d[0])
    if abs(beta[0]) <= tiny * gamma:
        # hard case candidate: mu = d_0 if the remaining part is shorter than gamma
        gap = d[1:] - d[0]
        ok = gap > tiny
        rest = np.zeros(3)
        rest[1:][ok] = beta[1:][ok] / gap[ok]
        nr = float(np.linalg.norm(rest))
        if nr < gamma:
            tau = np.sqrt(gamma * gamma - nr * nr)
            g = Q @ rest
            e0 = Q[:, 0]
            if hint is not None and (g + tau * e0) @ hint < (g - tau * e0) @ hint:
                tau = -tau
            return g + tau * e0, float(d[0])

    # phi(mu) = 1/|g(mu)| - 1/gamma decreases on (-inf, d0): phi(lo) >= 0 >= phi(hi).
    # Scalar safeguarded Newton in plain floats (3 terms; numpy per step costs more than the math).
    d0, d1, d2 = d.tolist()
    e0, e1, e2 = beta.tolist()
    b0 = max(abs(e0), tiny * gamma)
    lo = d0 - nb / gamma
    hi = d0 - b0 / gamma
    mu = lo
    inv_gamma = 1.0 / gamma
    for _ in range(200):
        a0, a1, a2 = d0 - mu, d1 - mu, d2 - mu
        r0, r1, r2 = e0 / a0, e1 / a1, e2 / a2
        n2 = r0 * r0 + r1 * r1 + r2 * r2
        n = math.sqrt(n2)
        phi = 1.0 / n - inv_gamma
        if phi > 0:
            lo = mu
        elif phi < 0:
            hi = mu
        if abs(phi) * gamma <= 4e-16 or hi - lo <= 1e-15 * max(1.0, abs(mu)):
            break
        dphi = -(r0 * r0 / a0 + r1 * r1 / a1 + r2 * r2 / a2) / (n2 * n)
        new = mu - phi / dphi if dphi != 0 else 0.5 * (lo + hi)
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        mu = new
    g = Q @ (beta / (d - mu))
    g *= gamma / math.sqrt(float(g @ g))
    return g, float(mu)


def _to_paper(zi: np.ndarray, biased: bool) -> np.ndarray:
    z = zi.copy()
    if biased:
        z[3:6] = zi[3:6] + zi[6:9]
    return z


def solve_reduced(A: np.ndarray, b: np.ndarray, gamma: float | None, hint: np.ndarray | None = None,
                  biased: bool = False) -> QuadraticSolution:
    """Minimise z'^T A z' - 2 b^T z', optionally with |g0| = gamma.

    Unbiased: z' = (v0, g0).  Biased: z' = (v0, g0 - b_a, b_a) (see p2o), so
    g0 = C z' with C = [0 I I].  Exact constrained minimiser via the covariance
    form: with z'_f = A^-1 b and S = C A^-1 C^T, the cost restricted to
    C z' = g is (g - g_f)^T S^-1 (g - g_f) + const, minimised on the sphere by
    :func:`sphere_constrained_min`; then z' = z'_f + A^-1 C^T S^-1 (g - g_f).
    """
    n = A.shape[0]
    A = 0.5 * (A + A.T)
    d = A.diagonal()
    if not (np.isfinite(A).all() and np.isfinite(b).all() and (d > 0).all()):
        nan = np.full(n, np.nan)
        return QuadraticSolution(nan, nan, nan, float("inf"), 0.0, False)
    s = 1.0 / np.sqrt(d)
    ev, Q = np.linalg.eigh(A * s[:, None] * s[None, :])
    if ev[0] <= ev[-1] * 1e-15:
        nan = np.full(n, np.nan)
        cond = float("inf") if ev[0] <= 0 else float(ev[-1] / ev[0])
        return QuadraticSolution(nan, nan, nan, cond, 0.0, False)
    cond = float(ev[-1] / ev[0])
    Ainv = (s[:, None] * Q) @ ((Q.T * s[None, :]) / ev[:, None])
    zf = Ainv @ b
    z_free = _to_paper(zf, biased)
    if gamma is None:
        return QuadraticSolution(z_free, z_free, zf, cond, 0.0, True)
    # C z' = g0 with C = [0 I 0] or [0 I I]: A^-1 C^T, S = C A^-1 C^T and g_f = C z'_f by slicing
    AiCt = Ainv[:, 3:6] + Ainv[:, 6:9] if biased else Ainv[:, 3:6]
    S = AiCt[3:6] + AiCt[6:9] if biased else AiCt[3:6]
    g_f = zf[3:6] + zf[6:9] if biased else zf[3:6]
    M = np.linalg.inv(0.5 * (S + S.T))
    g, mu = sphere_constrained_min(M, M @ g_f, gamma, hint)
    zi = zf + AiCt @ (M @ (g - g_f))
    z = _to_paper(zi, biased)
    z[3:6] = g  # exactly on the sphere
    return QuadraticSolution(z, z_free, zi, cond, mu, bool(np.isfinite(z).all()))
