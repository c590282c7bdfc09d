"""Noise levels of a window estimated from its own residuals at the LM solution.

The window graph weighs two groups of measurements: the projection factors
(pixel sigma) and the IMU factors (the IMU noise model).  Configured values that
are too small make LM's marginals over-confident and give the IMU or the
images too much say (docs/consistency.md: 3-4x too confident on EuRoC).  At a
solution, each group's noise level follows from its residuals and its
redundancy (variance component estimation: Foerstner 1979; Koch, "Parameter
estimation and hypothesis testing in linear models", 1999):

1. Pixels, first: a robust scale sigma_mad = 1.4826 x the median absolute pixel
   residual (per coordinate); a median ignores the outliers the Cauchy loss is
   there for.  Inliers: residual norm within 3 sigma_mad (98.9 % of a 2-D
   Gaussian).
2. The window's Gaussian model at the solution: the IMU factors and priors as
   built, the inlier projection factors with sigma_mad and no Cauchy loss (its
   weights, 1 / (1 + (r / k)^2) < 1 for ordinary residuals, make the images
   look less informative than they are; on synthetic windows with an exact IMU
   model that biased the IMU estimate low, median 0.4 instead of 1), the
   outliers as built (Cauchy: they keep their landmarks determined as in LM
   and count as residuals of the images, with little weight).
   Linearised: information N and vector eta = sum_f A_f^T b_f (whitened
   Jacobians and right-hand sides); landmarks eliminated by a Schur complement
   on their 3x3 blocks: S (states) and g.
3. Redundancy of a group G: r_G = n_G - sum_{f in G} tr(A_f N^-1 A_f^T), its
   residuals minus the parameters it determines (over all groups: rows minus
   parameters p).  The IMU and prior factors touch states only, so S is
   enough; r_vis = n_vis - (p - t_IMU - t_prior).  Pixel sigma:
   sigma_mad sqrt(n_vis / r_vis) (the residuals' lost degrees of freedom).
   The lag-one correlation rho of the residuals along the tracks (consecutive
   keyframes of one point in one camera): -0.1 to 0.1 on independent noise
   (synthetic, the V1_02 tracks), 0.4-0.65 on the image front end (rendered
   sequences) and 0.5-0.8 on the EuRoC V1_01 tracks, where a tracker's error
   drifts along a track (KLT on a rendered sequence against the true
   projections: 0.15 px rms one frame apart, 1 px ten frames apart, 3 px
   twenty).  The fit absorbs most of a drift, so the residuals' level
   understates it: above :data:`DRIFT_CORRELATION` the pixel sigma is kept at
   least at the configured tracker noise (``correlated_pixel_floor``; measured
   on two rendered sequences: the residual level, 0.16-0.23 px, gave velocity
   median |e|/std 1.5-1.6, the configured 1 px 0.84-1.20).  Inflating sigma by
   sqrt((1 + rho) / (1 - rho)) (the variance of a mean of AR(1) samples) is no
   model of it: it made synthetic windows with stationary AR(1) track noise
   over-conservative (median |e|/std 0.38 / 0.48 against 0.80 / 0.83 without).
4. IMU: weighting the IMU factors by beta (noise scale s / sqrt(beta)), with the
   images at that pixel sigma, the linearised window's optimum, its IMU
   residual E(beta) and redundancy r(beta) are closed forms in the generalized
   eigenvectors of (S_IMU, S) (S -> I, S_IMU -> diag(mu), the rest
   diag(1 - mu)).  The variance component is the fixed point
   beta E(beta) = r(beta): the IMU weight at which its whitened residuals match
   their redundancy.  These are the stationary points of the restricted
   (REML) log-likelihood of beta, which in the same basis is a sum over mu as
   well (:func:`_imu_reml`): the estimate is its maximum.  Estimating
   s^2 = chi2_IMU / r_IMU once and re-solving
   converges slowly (giving the IMU less weight raises its redundancy and its
   residuals; measured on EuRoC V1_02 windows: 3.8, 5.3, 6.0 after 1, 2, 3
   re-solves); the fixed point is reached at once on the linearised window and
   LM re-solves only for what the linearisation leaves.  A short window has
   few redundant IMU residuals (3-16 at the datasheet noise on 2-6 s EuRoC
   windows: the per-keyframe velocity and bias states absorb most), so the
   estimate is noisy, and where the images cannot check the IMU (mono, noisy
   tracks: r_IMU ~ 0.2) the likelihood is nearly flat and its maximum can lie
   far away (measured: 10x on synthetic windows with an exact IMU).  So the
   graph's IMU noise is kept unless the likelihood-ratio test rejects it
   (2 (l(beta) - l(1)) > 3.84, chi-square with one degree of freedom at 5 %)
   and the estimate has >= :data:`MIN_IMU_REDUNDANCY` redundant residuals; it
   is bounded below by the configured model (never more confident than the
   sensor's specification).

Returns a :class:`NoiseEstimate`; :func:`visfm_gtsam.graph.refine.refine` uses it
when ``RefineConfig.noise_passes`` > 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from scipy.linalg import cho_factor, eigh, solve_triangular

from .build import GraphConfig, WindowGraph

__all__ = ["NoiseEstimate", "estimate_noise", "MIN_IMU_REDUNDANCY", "DRIFT_CORRELATION"]

_DIM = {"x": 6, "v": 3, "b": 6, "l": 3}

#: fewest redundant IMU residuals (at the estimate) for the IMU noise scale to be estimated
MIN_IMU_REDUNDANCY = 10.0
#: the likelihood-ratio statistic above which the graph's IMU noise is rejected (chi-square, 1 dof, 5 %)
LR_CRITICAL = 3.841
#: upper clip of the reported track correlation of the pixel residuals
MAX_TRACK_CORRELATION = 0.99
#: track correlation of the pixel residuals above which they are taken for a tracker's drift (independent
#: noise: -0.1 to 0.1 at these windows' fits; the image front ends: 0.4-0.8)
DRIFT_CORRELATION = 0.3


@dataclass(frozen=True)
class NoiseEstimate:
    """Noise levels estimated at a solution (see the module doc).

    pixel_sigma px and imu_scale (factor on every IMU noise value of the configured model) after the
    bounds; pixel_sigma_raw and imu_scale_raw before them; track_correlation: the lag-one correlation
    of the pixel residuals along the tracks (step 3).  n_vis / r_vis: projection residuals (2 per
    observation) and their redundancy; n_imu: IMU residuals; r_imu and chi2_imu: their redundancy and
    whitened chi-square at the graph's noise, r_imu_fixed at the estimated one; imu_lr: the
    likelihood-ratio statistic of the estimate against the graph's IMU noise; n_params: parameters of
    the window.
    """

    pixel_sigma: float
    imu_scale: float
    pixel_sigma_raw: float
    imu_scale_raw: float
    track_correlation: float
    n_vis: int
    r_vis: float
    n_imu: int
    r_imu: float
    chi2_imu: float
    r_imu_fixed: float
    n_params: int
    imu_lr: float = 0.0


def _key_dim(key: int) -> int:
    return _DIM[chr(gtsam.Symbol(key).chr())]


def _imu_reml(mu, a, c, bb, n_imu, beta_lo, beta_hi):
    """REML estimate of the IMU weight beta in [beta_lo, beta_hi] (module doc, step 4).

    mu (n,): generalized eigenvalues of (S_IMU, S) in [0, 1]; a, c (n,): the other factors' and the
    IMU factors' reduced gradients in that basis; bb: the IMU chi2 at beta = 1.  With d = 1 - mu + beta mu
    the restricted log-likelihood is, up to a constant,
    l(beta) = n_imu/2 ln beta - (beta bb - sum (a + beta c)^2 / d) / 2 - sum ln(d) / 2;
    its stationary points are the fixed points beta E(beta) = r(beta).  Returns (beta at the maximum
    of l, the likelihood-ratio statistic 2 (l(beta) - l(1)), r(beta))."""

    def ell(beta):
        d = 1.0 - mu + beta * mu
        return 0.5 * n_imu * np.log(beta) - 0.5 * (beta * bb - float(np.sum((a + beta * c) ** 2 / d))) \
            - 0.5 * float(np.sum(np.log(d)))

    def redundancy(beta):
        return n_imu - beta * float(np.sum(mu / (1.0 - mu + beta * mu)))

    grid = np.linspace(np.log(beta_lo), np.log(beta_hi), 161)
    vals = np.array([ell(np.exp(x)) for x in grid])
    k = int(np.argmax(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.shape[0] - 1)]
    for _ in range(40):  # golden-section refinement of the maximum
        m1, m2 = lo + 0.382 * (hi - lo), hi - 0.382 * (hi - lo)
        if ell(np.exp(m1)) < ell(np.exp(m2)):
            lo = m1
        else:
            hi = m2
    beta = float(np.exp(0.5 * (lo + hi)))
    return beta, 2.0 * (ell(beta) - ell(1.0)), redundancy(beta)


def _pixel_residuals(window, wg: WindowGraph, values: gtsam.Values, config: GraphConfig, first: int):
    """(N, 2) reprojection residuals in pixels of the graph's projection factors (``first`` is the index
    of the first one) and the focal length of each."""
    focal = np.array([cam.focal_or(config.default_focal) for cam in window.rig.cameras])
    f_obs = focal[window.obs.cam[wg.obs_mask]]
    graph = wg.graph
    e = np.array([graph.at(first + j).unwhitenedError(values) for j in range(wg.n_projection_factors)])
    return e.reshape(-1, 2) * f_obs[:, None], f_obs


def _track_correlation(window, wg: WindowGraph, px: np.ndarray, inlier: np.ndarray) -> float:
    """Lag-one correlation of the pixel residuals along the tracks, clipped to [0, MAX_TRACK_CORRELATION]:
    mean of r_k . r_k+1 over consecutive inlier observations of one point in one camera (keyframe
    order) over the mean of |r|^2 over the inliers."""
    obs = window.obs
    pid, cam = obs.point_id[wg.obs_mask], obs.cam[wg.obs_mask]
    kf = wg.obs_keyframe[wg.obs_mask]
    order = np.lexsort((kf, cam, pid))
    a, b = order[:-1], order[1:]
    pair = (pid[a] == pid[b]) & (cam[a] == cam[b]) & inlier[a] & inlier[b]
    if not np.any(pair) or not np.any(inlier):
        return 0.0
    num = float(np.mean(np.einsum("ij,ij->i", px[a[pair]], px[b[pair]])))
    den = float(np.mean(np.einsum("ij,ij->i", px[inlier], px[inlier])))
    return float(np.clip(num / den, 0.0, MAX_TRACK_CORRELATION)) if den > 0 else 0.0


def estimate_noise(window, wg: WindowGraph, values: gtsam.Values, config: GraphConfig,
                   pixel_sigma_bounds=(0.1, 5.0), imu_scale_bounds=(1.0, 20.0),
                   correlated_pixel_floor: float | None = None) -> NoiseEstimate:
    """Pixel sigma (px) and IMU noise scale of ``window`` at ``values`` (see the module doc).

    wg: the window's graph, built with ``config`` (its factor layout: the IMU factors, the gauge and
    bias priors, then one projection factor per kept observation in observation order).  The IMU scale
    multiplies ``config.imu`` (``config.imu_noise_scale`` is the graph's); both values are clipped to
    their bounds.  correlated_pixel_floor (px): the lower bound of the pixel sigma when the residuals
    are correlated along the tracks (track correlation above :data:`DRIFT_CORRELATION`; None: no such
    bound).  gtsam errors and ``np.linalg.LinAlgError`` (a singular window) propagate: call it inside
    the caller's ``try``.
    """
    graph = wg.graph
    n_imu_f = wg.n_imu_factors
    first = graph.size() - wg.n_projection_factors
    # 1. robust pixel scale; inliers within 3 of it (a 2-D Gaussian residual: 98.9 %)
    px, f_obs = _pixel_residuals(window, wg, values, config, first)
    sigma_mad = 1.4826 * float(np.median(np.abs(px))) if px.size else float("nan")
    if not np.isfinite(sigma_mad) or sigma_mad <= 0.0:
        sigma_mad = float(config.pixel_sigma)
    inlier = np.linalg.norm(px, axis=1) <= 3.0 * sigma_mad
    rho = _track_correlation(window, wg, px, inlier)
    # 2. the window's Gaussian model at the solution: IMU factors and priors as built, inlier projection
    # factors with sigma_mad (the Cauchy weights would make the images look less informative than they
    # are and bias the IMU's share, see docs/consistency.md), outliers as built
    g2 = gtsam.NonlinearFactorGraph()
    for i in range(first):
        g2.add(graph.at(i))
    for j in range(wg.n_projection_factors):
        f = graph.at(first + j)
        g2.add(f.cloneWithNewNoiseModel(gtsam.noiseModel.Isotropic.Sigma(2, sigma_mad / f_obs[j])) if inlier[j] else f)
    lin = g2.linearize(values)
    keys = list(g2.keyVector())
    states = [k for k in keys if chr(gtsam.Symbol(k).chr()) != "l"]
    lms = [k for k in keys if chr(gtsam.Symbol(k).chr()) == "l"]
    order = gtsam.Ordering()
    offset = {}
    n = 0
    for k in states + lms:
        order.push_back(k)
        offset[k] = n
        n += _key_dim(k)
    ns = sum(_key_dim(k) for k in states)
    H, eta = lin.hessian(order)
    eta = np.asarray(eta).ravel()
    # landmarks eliminated (3x3 blocks): S x = g on the states
    m = len(lms)
    S, g = H[:ns, :ns], eta[:ns]
    if m:
        Bm = H[:ns, ns:]
        D = H[ns:, ns:].reshape(m, 3, m, 3)[np.arange(m), :, np.arange(m), :]
        BD = np.einsum("imk,mkl->iml", Bm.reshape(ns, m, 3), np.linalg.inv(D)).reshape(ns, 3 * m)
        S = S - BD @ Bm.T
        g = g - BD @ eta[ns:]
    # IMU and prior factors (states only): information, gradient, chi2
    S_imu, g_imu = np.zeros((ns, ns)), np.zeros(ns)
    S_pri, g_pri = np.zeros((ns, ns)), np.zeros(ns)
    chi2_imu = 0.0
    n_imu = 0
    for i in range(first):
        Af, bf = lin.at(i).jacobian()
        cols = np.concatenate([np.arange(offset[k], offset[k] + _key_dim(k)) for k in lin.at(i).keys()])
        Si, gi = (S_imu, g_imu) if i < n_imu_f else (S_pri, g_pri)
        Si[np.ix_(cols, cols)] += Af.T @ Af
        gi[cols] += Af.T @ bf
        if i < n_imu_f:
            chi2_imu += float(bf @ bf)
            n_imu += Af.shape[0]
    S_vis, g_vis = S - S_imu - S_pri, g - g_imu - g_pri
    # 3. redundancies at sigma_mad and the graph's IMU noise: traces of S^-1 times each group's information;
    # the pixel sigma
    L = np.tril(cho_factor(S, lower=True)[0])

    def trace_inv(Si):  # tr(S^-1 Si)
        return float(np.trace(solve_triangular(L, solve_triangular(L, Si, lower=True).T, lower=True)))

    t_imu, t_pri = trace_inv(S_imu), trace_inv(S_pri)
    n_vis = 2 * wg.n_projection_factors
    r_vis = n_vis - (n - t_imu - t_pri)
    r_imu = n_imu - t_imu
    sigma_raw = sigma_mad * np.sqrt(n_vis / r_vis) if r_vis > 0 else float("nan")
    lo, hi = pixel_sigma_bounds
    if correlated_pixel_floor is not None and rho > DRIFT_CORRELATION:
        lo = min(max(lo, correlated_pixel_floor), hi)
    sigma = float(np.clip(sigma_raw, lo, hi)) if np.isfinite(sigma_raw) else float(config.pixel_sigma)
    # 4. IMU: REML with the images at the estimated pixel sigma, S(beta) = S_rest + beta S_imu, in the
    # generalized eigenvectors of (S_imu, S(1)): S(1) = L L^T, L^-1 S_imu L^-T = W diag(mu) W^T
    alpha = (sigma_mad / sigma) ** 2
    S_rest, g_rest = alpha * S_vis + S_pri, alpha * g_vis + g_pri
    L = np.tril(cho_factor(S_rest + S_imu, lower=True)[0])
    M = solve_triangular(L, solve_triangular(L, S_imu, lower=True).T, lower=True)
    mu, W = eigh(0.5 * (M + M.T))
    mu = np.clip(mu, 0.0, 1.0)
    a = W.T @ solve_triangular(L, g_rest, lower=True)
    c = W.T @ solve_triangular(L, g_imu, lower=True)
    s_cur = config.imu_noise_scale
    slo, shi = imu_scale_bounds
    if n_imu > 0:
        # s_new = s_cur / sqrt(beta); searched well beyond the bounds so that the raw value is reported
        beta, lr, r_fixed = _imu_reml(mu, a, c, chi2_imu, n_imu, (s_cur / shi) ** 2 * 1e-2,
                                      (s_cur / slo) ** 2 * 1e2)
        scale_raw = s_cur / np.sqrt(beta)
    else:
        scale_raw, lr, r_fixed = float("nan"), 0.0, float("nan")
    # the graph's IMU noise stays unless the likelihood-ratio test rejects it (5 %: chi-square with one
    # degree of freedom) and the estimate has >= MIN_IMU_REDUNDANCY redundant residuals (relative std of
    # s^2 ~ sqrt(2 / r) below 45 %): where the images cannot check the IMU, the likelihood is flat in it
    ok = lr > LR_CRITICAL and np.isfinite(scale_raw) and r_fixed >= MIN_IMU_REDUNDANCY
    scale = float(np.clip(scale_raw, slo, shi)) if ok else float(np.clip(s_cur, slo, shi))
    return NoiseEstimate(pixel_sigma=sigma, imu_scale=scale, pixel_sigma_raw=float(sigma_raw), track_correlation=rho,
                         imu_scale_raw=float(scale_raw), n_vis=n_vis, r_vis=float(r_vis), n_imu=n_imu,
                         r_imu=float(r_imu), chi2_imu=chi2_imu, r_imu_fixed=float(r_fixed), n_params=n,
                         imu_lr=float(lr))
