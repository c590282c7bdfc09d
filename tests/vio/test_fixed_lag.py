"""The fixed-lag smoother: bounded size over a stream several lags long, accuracy next to full iSAM2, config."""

import numpy as np
import pytest

from conftest import smoother_at_truth

from visfm_gtsam import InputError
from visfm_gtsam.metrics import ate_rmse
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.vio.smoother import SmootherConfig

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))
LAG = 2.0
DURATION = 6 * LAG + 1.0


@pytest.fixture(scope="module")
def stream():
    return simulate_stream(np.random.default_rng(3), duration=DURATION, sigma_px=0.5, imu_noise=NOISE)


def _run(s, config):
    """Smoother from the true state at t = 0 over the whole stream: (smoother, estimates, variables per keyframe)."""
    sm = smoother_at_truth(s, config)
    est, n_vars = [], []
    for f in s.frames[1:]:
        e = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
        est.append(e)
        if e.keyframe:
            n_vars.append((e.t, sm.n_variables()))
    return sm, est, np.array(n_vars)


@pytest.fixture(scope="module")
def runs(stream):
    return {name: _run(stream, SmootherConfig(pixel_sigma=0.5, lag=lag))
            for name, lag in (("fixed_lag", LAG), ("isam2", None))}


def test_variables_bounded_over_a_stream_six_lags_long(runs):
    sm, _, n_vars = runs["fixed_lag"]
    t, n = n_vars[:, 0], n_vars[:, 1]
    assert sm.config.fixed_lag and sm.stats["resets"] == 0
    assert sm.stats["keyframes_marginalized"] > 0 and sm.stats["landmarks_marginalized"] > 0
    # once the window is full the size stays put (measured: at most 130 variables up to 2 lags, 141 after, 111 at
    # the end); full iSAM2 keeps growing (316 at the end)
    full = n[t <= 2 * LAG].max()
    assert n[t > 2 * LAG].max() <= 1.5 * full, (full, n[t > 2 * LAG].max())
    _, _, n_isam = runs["isam2"]
    assert n_isam[-1, 1] > 2.0 * n[-1], (n_isam[-1, 1], n[-1])
    # landmarks held by the smoother (what FrameEstimate reports) stay bounded too
    assert runs["fixed_lag"][1][-1].n_landmarks < 0.6 * runs["isam2"][1][-1].n_landmarks  # measured 96 vs 232


def test_accuracy_close_to_full_isam2(stream, runs):
    ate = {}
    for name, (sm, est, _) in runs.items():
        t = np.array([e.t for e in est])
        _, p_true = stream.pose(t)
        ate[name] = ate_rmse(np.array([e.p_w for e in est]), p_true)
        assert sm.stats["resets"] == 0
    # measured on this stream (online estimates): fixed lag 2 s 0.019 m, full iSAM2 0.019 m
    assert ate["fixed_lag"] < 2.0 * ate["isam2"] + 0.01, ate
    assert ate["fixed_lag"] < 0.05, ate


def test_keyframe_states_cover_the_whole_run(stream, runs):
    sm, est, n_vars = runs["fixed_lag"]
    kfs = sm.keyframe_states()
    assert len(kfs) == sm.stats["keyframes"] + 1  # + the start state
    assert np.all(np.diff(kfs.t) > 0) and kfs.t[0] == 0.0 and kfs.t[-1] == pytest.approx(n_vars[-1, 0])
    _, p_true = stream.pose(kfs.t)
    assert ate_rmse(kfs.p_w, p_true) < 0.05
    # the newest keyframe is the one the smoother reports
    assert np.allclose(kfs.p_w[-1], sm.estimate().p_w)
    cov = sm.covariance()
    assert all(np.all(np.isfinite(c)) for c in cov.values())


def test_lag_in_keyframes(stream):
    cfg = SmootherConfig(pixel_sigma=0.5, lag=None, lag_keyframes=6, marginalize_slack=0.0)
    assert cfg.fixed_lag
    s = stream
    sm = smoother_at_truth(s, cfg)
    for f in s.frames[1:int(0.6 * len(s.frames))]:
        sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
    assert sm.stats["resets"] == 0 and sm.stats["keyframes"] > 8
    assert sm.stats["keyframes_marginalized"] == sm.stats["keyframes"] + 1 - 6
    assert len(sm.keyframe_states()) == sm.stats["keyframes"] + 1


def test_batched_marginalisation_in_keyframes(stream):
    """lag_keyframes = 6 (stamps 5 behind the newest) with slack 0.5 (2.5 keyframes): the window grows to 8
    keyframes (the oldest 7 behind the newest); at the next keyframe the oldest is 8 behind, past lag + slack, and
    the 3 older than the lag leave in one update (back to 6) -- every third keyframe once the window is full."""
    cfg = SmootherConfig(pixel_sigma=0.5, lag=None, lag_keyframes=6, marginalize_slack=0.5)
    s = stream
    sm = smoother_at_truth(s, cfg)
    sizes, left = [], []
    for f in s.frames[1:int(0.6 * len(s.frames))]:
        n_before = sm.stats["keyframes_marginalized"]
        if sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs).keyframe:
            sizes.append(len(sm._kf_t))
            left.append(sm.stats["keyframes_marginalized"] - n_before)
    assert sm.stats["resets"] == 0 and len(sizes) > 12
    full = sizes.index(8)
    assert all(6 <= n <= 8 for n in sizes[full:]), sizes
    assert set(left[full:]) <= {0, 3} and set(left[:full]) == {0}, left
    assert len(sm.keyframe_states()) == sm.stats["keyframes"] + 1


@pytest.mark.parametrize("kwargs, field", [
    (dict(lag=-1.0), "smoother.lag"),
    (dict(lag=float("nan")), "smoother.lag"),
    (dict(lag="5"), "smoother.lag"),
    (dict(lag=1.0), "smoother.lag"),  # < lm_min_obs x keyframes.max_dt = 1.5 s
    (dict(lag=None, lag_keyframes=3), "smoother.lag_keyframes"),  # < lm_min_obs + 1
    (dict(lag=None, lag_keyframes=2.5), "smoother.lag_keyframes"),
    (dict(lag=5.0, lag_keyframes=10), "smoother.lag_keyframes"),
    (dict(marginalize_slack=-0.1), "smoother.marginalize_slack"),
    (dict(marginalize_slack=float("inf")), "smoother.marginalize_slack"),
])
def test_bad_lag_config(kwargs, field):
    with pytest.raises(InputError, match=field):
        SmootherConfig(**kwargs)


def test_full_isam2_still_available():
    cfg = SmootherConfig(lag=None)
    assert not cfg.fixed_lag and cfg.lag_keyframes is None
