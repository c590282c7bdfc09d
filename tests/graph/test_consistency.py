"""Consistency of the window's marginal covariances against the truth, on synthetic windows with known noise.

The biases of every window are drawn from the graph's bias priors (so the priors are right, as a
consistent estimate needs), the IMU noise is the graph's IMU model (or a multiple of it), the pixel
noise is known.  For each window: the gravity-direction error e_g (2-D, rad) with its covariance from
the marginal pose rotation block, the velocity error e_v (3-D) with ``RefineResult.cov_v0_rcs``.

Bands (derived, not tuned): for a consistent estimator the number of windows whose NEES lies below the
chi-square 95 % quantile is Binomial(n, 0.95), and the sample median of |e| / sqrt(trace C) over n
windows has a distribution that follows from the windows' own covariances (Monte Carlo, e ~ N(0, C));
each check accepts what a consistent estimator does with probability >= 99.8 % (0.1 % per side).
"""

import dataclasses

import numpy as np
import pytest
from scipy.stats import binom

from visfm_gtsam import Observations, Window, solve_p2o
from visfm_gtsam.graph import refine
from visfm_gtsam.graph.build import GraphConfig
from visfm_gtsam.graph.noise import DRIFT_CORRELATION
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory
from visfm_gtsam.vio.initialise import INIT_REFINE

N_WINDOWS = 12
CHI2_95 = {2: 5.991, 3: 7.815}
DATASHEET = GraphConfig().imu


def _skew(u):
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


def _windows(sigma_px: float, imu_factor: float = 1.0, n: int = N_WINDOWS, seed: int = 0, track_rho: float = 0.0):
    """n stereo windows (10 frames every 6th at 30 Hz: 1.8 s) of walking with biases drawn from the priors.

    track_rho > 0: the pixel noise is AR(1) along each track (stationary std sigma_px, correlation
    track_rho between consecutive observations of a point in a camera) instead of independent."""
    g = INIT_REFINE.graph
    out = []
    for k in range(n):
        rng = np.random.default_rng(seed * 1000 + k)
        noise = ImuNoise(gyro_noise_density=imu_factor * DATASHEET.gyro_noise_density,
                         acc_noise_density=imu_factor * DATASHEET.acc_noise_density,
                         gyro_random_walk=imu_factor * DATASHEET.gyro_random_walk,
                         acc_random_walk=imu_factor * DATASHEET.acc_random_walk,
                         gyro_bias=tuple(rng.normal(0.0, g.gyro_bias_sigma, 3)),
                         acc_bias=tuple(rng.normal(0.0, g.acc_bias_sigma, 3)))
        seq = SimSequence(walking_trajectory(rng), make_rig(stereo=True), duration=2.2, imu_rate=200.0,
                          imu_noise=noise, rng=rng)
        sw = seq.window(3, 10, 6, rng=rng, sigma_px=0.0 if track_rho > 0 else sigma_px)
        if track_rho > 0:
            sw = dataclasses.replace(sw, window=_ar1_noise(sw.window, seq.rig, sigma_px, track_rho, rng))
        out.append(sw)
    return out


def _ar1_noise(window, rig, sigma_px, rho, rng):
    """The window with AR(1) pixel noise along every track (per point and camera, in time order)."""
    obs = window.obs
    f = np.array([c.K[0, 0] for c in rig.cameras])[obs.cam]
    noise = np.zeros_like(obs.xy)
    order = np.lexsort((obs.t, obs.cam, obs.point_id))
    prev = None
    for i in order:
        key = (obs.point_id[i], obs.cam[i])
        e = rng.normal(0.0, sigma_px, 2)
        if prev is not None and prev[0] == key:
            e = rho * prev[1] + np.sqrt(1.0 - rho * rho) * e
        noise[i] = e
        prev = (key, e)
    xy = obs.xy + noise / f[:, None]
    return Window(window.imu, window.rig, Observations(obs.t, obs.cam, obs.point_id, xy, obs.frame_t), t0=window.t0)


def _errors(sw, config):
    """(e_g, C_g, e_v, C_v, result) of one refined window against its truth (RCS)."""
    rr = refine(sw.window, solve_p2o(sw.window), config)
    assert rr.ok, rr.reason
    u = rr.g0 / np.linalg.norm(rr.g0)
    C_g = _skew(u) @ rr.cov_pose0[:3, :3] @ _skew(u).T
    return sw.truth.g0 / np.linalg.norm(sw.truth.g0) - u, C_g, rr.v0 - sw.truth.v0, rr.cov_v0_rcs, rr


def _median_band(covs, rng, trials=4000):
    """0.1 % and 99.9 % quantiles of the sample median of |e| / sqrt(trace C) over the windows (e ~ N(0, C))."""
    ratios = []
    for C in covs:
        w, U = np.linalg.eigh(0.5 * (C + C.T))
        e = (rng.standard_normal((trials, 3)) * np.sqrt(np.maximum(w, 0.0))) @ U.T
        ratios.append(np.linalg.norm(e, axis=1) / np.sqrt(np.trace(C)))
    med = np.median(np.stack(ratios, axis=1), axis=1)
    return np.quantile(med, 0.001), np.quantile(med, 0.999)


def _check_consistent(rows, rng):
    n = len(rows)
    min_inside = int(binom.ppf(0.001, n, 0.95))  # a consistent estimator has fewer with probability <= 0.1 %
    out = {}
    for name, (ie, ic, dof) in {"tilt": (0, 1, 2), "velocity": (2, 3, 3)}.items():
        e = [r[ie] for r in rows]
        C = [r[ic] for r in rows]
        ratio = np.median([np.linalg.norm(x) / np.sqrt(np.trace(c)) for x, c in zip(e, C)])
        nees = np.array([x @ np.linalg.pinv(c, rcond=1e-9, hermitian=True) @ x for x, c in zip(e, C)])
        lo, hi = _median_band(C, rng)
        inside = int(np.sum(nees <= CHI2_95[dof]))
        out[name] = (ratio, lo, hi, inside)
        assert lo <= ratio <= hi, f"{name}: median |e|/std {ratio:.2f} outside the consistent band [{lo:.2f}, {hi:.2f}]"
        assert inside >= min_inside, f"{name}: {inside}/{n} inside the 95 % region (consistent: >= {min_inside})"
    return out


@pytest.fixture(scope="module", params=[0.3, 2.0], ids=["0.3px", "2px"])
def pixel_case(request):
    """(sigma px, rows with the noise estimated, rows with the configured 1 px; N_WINDOWS windows)."""
    sigma = request.param
    windows = _windows(sigma)
    configured = dataclasses.replace(INIT_REFINE, noise_passes=0)
    return (sigma, [_errors(sw, INIT_REFINE) for sw in windows],
            [_errors(sw, configured) for sw in windows])


def test_marginals_consistent_at_the_pixel_noise_of_the_data(pixel_case):
    # measured (12 windows): 0.3 px: median |e|/std tilt 0.82 in [0.37, 1.38], velocity 0.79 in [0.46, 1.39],
    # 12 and 12 of 12 inside the 95 % region (>= 8 needed); 2 px: tilt 0.80 in [0.35, 1.41], velocity 0.52 in
    # [0.39, 1.44], 12 and 12 inside
    sigma, rows, _ = pixel_case
    _check_consistent(rows, np.random.default_rng(1))


def test_the_pixel_sigma_is_estimated_from_the_window(pixel_case):
    # measured: median estimate 0.295 px (true 0.3) and 1.85 px (true 2.0: the Cauchy solution fits the
    # residuals' core a little closer); the IMU, exactly its model, keeps the configured noise
    sigma, rows, _ = pixel_case
    assert np.median([r[4].pixel_sigma for r in rows]) == pytest.approx(sigma, rel=0.15)
    assert np.median([r[4].imu_noise_scale for r in rows]) == 1.0


def test_ignoring_the_pixel_noise_of_the_data_is_inconsistent(pixel_case):
    # the configured 1 px on the same windows (12): 0.3 px data: median velocity |e|/std 0.32, below the
    # consistent band [0.40, 1.42] (over-conservative); 2 px data: 5 of 12 tilt errors inside the 95 %
    # region, 8 needed (over-confident).  The tests above therefore fail when the estimate is not used.
    sigma, _, rows = pixel_case
    with pytest.raises(AssertionError, match="velocity: median" if sigma < 1.0 else "tilt: .* inside"):
        _check_consistent(rows, np.random.default_rng(1))


def test_correlated_track_residuals_keep_the_configured_pixel_sigma():
    # AR(1) pixel noise along the tracks (0.5 px, correlation 0.7 between consecutive keyframes): the
    # residuals' correlation (measured 0.51-0.57) marks a tracker's drift, whose level the residuals
    # understate, so the pixel sigma stays at the configured 1 px (conservative here: tilt 0.29, velocity
    # 0.39, all 10 inside; the residual level alone, 0.44 px, would be consistent for this stationary noise)
    rows = [_errors(sw, INIT_REFINE) for sw in _windows(0.5, n=10, seed=2, track_rho=0.7)]
    assert min(r[4].noise.track_correlation for r in rows) > DRIFT_CORRELATION
    assert min(r[4].pixel_sigma for r in rows) >= INIT_REFINE.correlated_pixel_floor
    assert all(r[0] @ np.linalg.pinv(r[1], hermitian=True) @ r[0] <= CHI2_95[2] for r in rows)


def test_imu_noisier_than_its_model_is_found():
    # IMU noise 4x the graph's model, 0.5 px: the estimated factor (measured median 3.32) and pixel sigma
    # (0.495 px) keep the marginals in the consistent band (tilt 0.94, velocity 1.13 in [0.45, 1.47]; 9 and 9
    # of 10 inside, >= 6 needed)
    rows = [_errors(sw, INIT_REFINE) for sw in _windows(0.5, imu_factor=4.0, n=10, seed=1)]
    assert 2.5 < np.median([r[4].imu_noise_scale for r in rows]) < 6.0
    _check_consistent(rows, np.random.default_rng(2))
