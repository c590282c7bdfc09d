"""|g0| = gamma: the exact sphere-constrained minimiser against a brute-force minimisation on the sphere.

The reduced quadratic ``J(z') = z'^T A z' - 2 b^T z'`` (``z' = (v0, g0)`` or, biased, ``(v0, g0 - b_a, b_a)``)
is minimised here independently of :mod:`visfm_gtsam.closed_form.gravity`: for every g on the sphere the
other unknowns are eliminated by their own normal equations, and the sphere is searched on a dense
Fibonacci grid followed by a local polish in spherical angles.  Cases: random quadratics whose Schur
complement in g is strongly anisotropic (where "scale the free solution to gamma" is visibly wrong),
the hard case of the trust-region subproblem (the free solution orthogonal to the smallest eigenvector,
inside the sphere), and the reduced systems of real windows.  Every case runs on both implementations: the
numpy reference (:func:`solve_reduced`) and its compiled port (``_kernels.reduced_solve``).
"""

import numpy as np
import pytest
from scipy.optimize import minimize

from visfm_gtsam.backend import numba_available
from visfm_gtsam.closed_form.common import make_kinematics, prepare
from visfm_gtsam.closed_form.gravity import QuadraticSolution, solve_reduced, sphere_constrained_min
from visfm_gtsam.closed_form.p2o import p2o_system
from visfm_gtsam.sim import ImuNoise

from conftest import make_sequence

GAMMA = 9.81


def _compiled_solve_reduced(A, b, gamma, hint=None, biased=False):
    from visfm_gtsam import _kernels

    z, z_free, zi, cond, mu, ok = _kernels.reduced_solve(
        np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(b, dtype=float),
        np.nan if gamma is None else float(gamma), np.zeros(3) if hint is None else np.asarray(hint, dtype=float),
        biased)
    return QuadraticSolution(z, z_free, zi, cond, mu, ok)


def _compiled_sphere_min(M, m, gamma, hint=None):
    from visfm_gtsam import _kernels

    return _kernels._sphere_min(np.asarray(M, dtype=float), np.asarray(m, dtype=float), float(gamma),
                                    np.zeros(3) if hint is None else np.asarray(hint, dtype=float))


_NUMBA = pytest.mark.skipif(not numba_available(), reason="numba not installed")


@pytest.fixture(params=[pytest.param("numpy"), pytest.param("numba", marks=_NUMBA)])
def impl(request):
    """(solve_reduced, sphere_constrained_min) of the numpy reference or of the compiled kernels."""
    if request.param == "numpy":
        return solve_reduced, sphere_constrained_min
    return _compiled_solve_reduced, _compiled_sphere_min


def _free_map(biased: bool):
    """z' = N u + E g with u the unknowns other than g: (v0) or (v0, b_a)."""
    n = 9 if biased else 6
    nu = n - 3
    N = np.zeros((n, nu))
    E = np.zeros((n, 3))
    N[0:3, 0:3] = np.eye(3)
    E[3:6] = np.eye(3)
    if biased:
        N[3:6, 3:6] = -np.eye(3)   # g0 - b_a
        N[6:9, 3:6] = np.eye(3)
    return N, E


def _cost_on_sphere(A, b, biased):
    """J restricted to C z' = g with the other unknowns at their optimum: a function of g."""
    N, E = _free_map(biased)
    H = N.T @ A @ N

    u0 = np.linalg.solve(H, N.T @ b)
    K = np.linalg.solve(H, N.T @ A @ E)

    def J(g):
        """Cost at g (3,) or at each row of g (n, 3)."""
        G = np.atleast_2d(g)
        Z = (u0 - G @ K.T) @ N.T + G @ E.T
        j = np.einsum("ni,ij,nj->n", Z, A, Z) - 2 * Z @ b
        return float(j[0]) if np.ndim(g) == 1 else j

    return J


def _brute_force(J, gamma, n_grid=20000):
    """Global minimum of J on |g| = gamma: Fibonacci grid, then Nelder-Mead in angles from the 4 best nodes."""
    k = np.arange(n_grid) + 0.5
    polar = np.arccos(1 - 2 * k / n_grid)
    azim = np.pi * (1 + 5 ** 0.5) * k

    def g_of(a):
        return gamma * np.array([np.sin(a[0]) * np.cos(a[1]), np.sin(a[0]) * np.sin(a[1]), np.cos(a[0])])

    grid = gamma * np.stack([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)], axis=1)
    costs = J(grid)
    best = None
    for i in np.argsort(costs)[:4]:
        r = minimize(lambda a: J(g_of(a)), [polar[i], azim[i]], method="Nelder-Mead",
                     options=dict(xatol=1e-11, fatol=1e-14, maxiter=4000))
        if best is None or r.fun < best[1]:
            best = (g_of(r.x), float(r.fun))
    return best


def _random_spd(rng, n, spread):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(np.logspace(0, spread, n)) @ Q.T


def _system_with_schur(rng, biased, d, beta, gamma=GAMMA):
    """(A, b) whose Schur complement in g is Q diag(d) Q^T and whose ``m = M g_free`` is Q beta."""
    n = 9 if biased else 6
    A = _random_spd(rng, n, 1.5)
    C = np.zeros((3, n))
    C[:, 3:6] = np.eye(3)
    if biased:
        C[:, 6:9] = np.eye(3)
    Ainv = np.linalg.inv(A)
    M0 = np.linalg.inv(C @ Ainv @ C.T)
    # change of variables in g so that the Schur complement becomes exactly M = Q diag(d) Q^T:
    # with T^T M0 T = M and P = I + C^+ (T - I) C (so that C P^-1 = T^-1 C), P^T A P has Schur complement M
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    M = Q @ np.diag(d) @ Q.T
    L0 = np.linalg.cholesky(M0)
    L1 = np.linalg.cholesky(M)
    T = np.linalg.solve(L0.T, L1.T)
    P = np.eye(n) + np.linalg.pinv(C) @ (T - np.eye(3)) @ C
    A = P.T @ A @ P
    A = 0.5 * (A + A.T)
    Ainv = np.linalg.inv(A)
    Mchk = np.linalg.inv(C @ Ainv @ C.T)
    assert np.allclose(Mchk, M, rtol=1e-8, atol=1e-8 * np.abs(d).max())
    m = Q @ np.asarray(beta, dtype=float)
    g_free = np.linalg.solve(M, m)
    b = A @ C.T @ np.linalg.solve(C @ C.T, g_free)
    return A, b, Q


def _check_against_brute_force(solve, A, b, biased, hint=None, gamma=GAMMA):
    sol = solve(A, b, gamma, hint=hint, biased=biased)
    assert sol.ok
    g = sol.z[3:6]
    assert abs(np.linalg.norm(g) - gamma) < 1e-12 * gamma
    J = _cost_on_sphere(A, b, biased)
    g_bf, j_bf = _brute_force(J, gamma)
    z = sol.z_internal
    j_sol = float(z @ A @ z - 2 * b @ z)
    scale = max(abs(j_bf), float(np.abs(A).max()) * gamma ** 2)
    # the solver's full z' is optimal on the sphere (never worse than the brute force, up to rounding)
    assert j_sol <= j_bf + 1e-10 * scale, (j_sol, j_bf)
    assert abs(J(g) - j_sol) <= 1e-10 * scale  # the other unknowns are at their optimum for that g
    return sol, g_bf, j_sol, j_bf, J


@pytest.mark.parametrize("biased", [False, True], ids=["unbiased", "biased"])
@pytest.mark.parametrize("outside", [True, False], ids=["free_outside", "free_inside"])
def test_ordinary_case_matches_brute_force(biased, outside, impl):
    rng = np.random.default_rng(11 if outside else 12)
    # anisotropic Schur complement: scaling the free solution to gamma is far from the constrained optimum
    beta = rng.normal(size=3)
    d = np.array([1.0, 30.0, 900.0])
    r = np.linalg.norm(beta / d)
    beta *= (1.4 if outside else 0.6) * GAMMA / r
    A, b, Q = _system_with_schur(rng, biased, d, beta)
    sol, g_bf, j_sol, j_bf, J = _check_against_brute_force(impl[0], A, b, biased)
    assert np.linalg.norm(sol.z[3:6] - g_bf) < 1e-4 * GAMMA
    # the free solution scaled to the sphere is clearly worse: this is what the exact minimiser buys
    g_f = sol.z_free[3:6]
    j_scaled = J(g_f * GAMMA / np.linalg.norm(g_f))
    assert j_scaled - j_sol > 1e-3 * abs(j_sol) + 1e-6, (j_scaled, j_sol)


@pytest.mark.parametrize("biased", [False, True], ids=["unbiased", "biased"])
def test_hard_case_matches_brute_force(biased, impl):
    """m orthogonal to the smallest eigenvector and the rest of the free solution inside the sphere."""
    rng = np.random.default_rng(21)
    d = np.array([2.0, 20.0, 200.0])
    rest = np.array([0.0, 3.0, -2.0])                 # |rest| = 3.6 < gamma: the hard case
    beta = rest * (d - d[0])
    A, b, Q = _system_with_schur(rng, biased, d, beta)
    hint = Q[:, 0] + 0.1 * Q[:, 1]
    sol, g_bf, j_sol, j_bf, J = _check_against_brute_force(impl[0], A, b, biased, hint=hint)
    g = sol.z[3:6]
    # two mirror minimisers +-tau e0 (same cost); the hint picks the one on its side
    assert min(np.linalg.norm(g - g_bf), np.linalg.norm(g - (2 * (Q[:, 1:] @ (Q[:, 1:].T @ g_bf)) - g_bf))) < 1e-4
    assert g @ Q[:, 0] > 0
    assert abs(sol.mu - d[0]) < 1e-9 * d[0] * 10


def test_sphere_min_hard_case_direct(impl):
    rng = np.random.default_rng(5)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    d = np.array([-1.0, 4.0, 9.0])
    rest = np.array([0.0, 0.5, 0.4])
    M = Q @ np.diag(d) @ Q.T
    m = Q @ (rest * (d - d[0]))
    g, mu = impl[1](M, m, 2.0, hint=Q[:, 0])

    def J(x):
        X = np.atleast_2d(x)
        j = np.einsum("ni,ij,nj->n", X, M, X) - 2 * X @ m
        return float(j[0]) if np.ndim(x) == 1 else j

    g_bf, j_bf = _brute_force(J, 2.0)
    assert J(g) <= j_bf + 1e-10 and abs(np.linalg.norm(g) - 2.0) < 1e-12
    assert g @ Q[:, 0] > 0 and mu == pytest.approx(d[0])


@pytest.mark.parametrize("biased", [False, True], ids=["unbiased", "biased"])
def test_real_window_systems_match_brute_force(biased, impl):
    """The reduced systems p2o builds on noisy windows: the constrained solution is the sphere's minimum."""
    ba = (0.1, -0.06, 0.08) if biased else (0.0, 0.0, 0.0)
    seq = make_sequence(seed=31, noise=ImuNoise(acc_bias=ba, acc_noise_density=2e-3, gyro_noise_density=1.7e-4))
    sw = seq.window(40, 7, 3, rng=np.random.default_rng(3), sigma_px=1.0)
    w = sw.window
    kin = make_kinematics(w, None, None, "numpy")
    prep = prepare(w, kin)
    A, b, _, _ = p2o_system(prep, 9 if biased else 6)
    sol, g_bf, j_sol, j_bf, J = _check_against_brute_force(impl[0], A, b, biased, hint=-prep.S_u[-1])
    assert np.linalg.norm(sol.z[3:6] - g_bf) < 1e-3


def test_sphere_min_zero_linear_term_takes_smallest_eigenvector_on_the_hint_side(impl):
    """m = 0: every minimiser is +-gamma times the smallest eigenvector; the hint picks the sign."""
    rng = np.random.default_rng(8)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    M = Q @ np.diag([0.5, 3.0, 7.0]) @ Q.T
    for sign in (1.0, -1.0):
        g, mu = impl[1](M, np.zeros(3), GAMMA, hint=sign * Q[:, 0] + 0.2 * Q[:, 2])
        assert np.allclose(g, sign * GAMMA * Q[:, 0], atol=1e-12 * GAMMA)
        assert mu == pytest.approx(0.5)


@pytest.mark.parametrize("biased", [False, True], ids=["unbiased", "biased"])
def test_unconstrained_and_singular_systems(biased, impl):
    rng = np.random.default_rng(9)
    n = 9 if biased else 6
    A = _random_spd(rng, n, 2.0)
    b = rng.normal(size=n)
    sol = impl[0](A, b, None, biased=biased)
    zi = np.linalg.solve(A, b)
    assert sol.ok and sol.mu == 0.0 and np.allclose(sol.z_internal, zi, rtol=1e-12, atol=1e-12)
    if biased:  # reported in the paper's parameters: g0 = (g0 - b_a) + b_a
        assert np.allclose(sol.z[3:6], zi[3:6] + zi[6:9], atol=1e-12) and np.allclose(sol.z[6:9], zi[6:9])
    assert np.array_equal(sol.z, sol.z_free)
    assert sol.cond == pytest.approx(np.linalg.cond(A * (d := 1 / np.sqrt(np.diag(A)))[:, None] * d), rel=1e-8)
    # a rank-deficient system is reported, not solved
    U = rng.normal(size=(n, n - 1))
    bad = impl[0](U @ U.T, b, GAMMA, biased=biased)
    assert not bad.ok and np.all(np.isnan(bad.z)) and bad.cond > 1e14
    nonfinite = A.copy()
    nonfinite[0, 1] = nonfinite[1, 0] = np.nan
    assert not impl[0](nonfinite, b, GAMMA, biased=biased).ok
