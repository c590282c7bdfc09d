"""The fixed-lag window kept open for live landmarks (SmootherConfig.max_lag_factor): which keyframes stay, the bound,
a landmark seen for longer than the lag keeps the keyframes of its first factors, accuracy next to full iSAM2."""

import numpy as np
import pytest

from conftest import smoother_at_truth
from gtsam.symbol_shorthand import L, X

from visfm_gtsam import InputError
from visfm_gtsam.metrics import ate_rmse
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.scene import make_rig
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.vio.smoother import MONO_MAX_LAG_FACTOR, MULTI_CAMERA_MARGINALIZE_SLACK, SmootherConfig

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))
LAG = 2.0
FACTOR = 3.0
MAX_LAG = FACTOR * LAG
DURATION = 6 * LAG + 1.0


@pytest.fixture(scope="module")
def stream():
    return simulate_stream(np.random.default_rng(3), duration=DURATION, sigma_px=0.5, imu_noise=NOISE)


def _run(s, config, watch=None):
    """Smoother from the true state at t = 0 over the stream: (smoother, estimates, per-keyframe records).

    Each record: (time, oldest window keyframe's time, whether that keyframe holds a factor of a landmark whose
    newest factor is within the lag)."""
    sm = smoother_at_truth(s, config)
    est, rec = [], []
    for f in s.frames[1:]:
        e = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
        est.append(e)
        if e.keyframe:
            oldest = next(iter(sm._kf_t))
            rec.append((e.t, sm._kf_t[oldest], oldest))
            if watch is not None:
                watch(sm, e)
    return sm, est, rec


@pytest.fixture(scope="module")
def runs(stream):
    return {name: _run(stream, SmootherConfig(pixel_sigma=0.5, lag=lag, max_lag_factor=f))
            for name, lag, f in (("live", LAG, FACTOR), ("lag", LAG, 1.0), ("isam2", None, 1.0))}


def test_window_stays_within_max_lag_and_opens_for_live_landmarks(runs):
    slack = LAG * SmootherConfig().slack_fraction(2)  # batched marginalisation: the window may pass the lag by it
    for name, bound in (("live", max(MAX_LAG, LAG + slack)), ("lag", LAG + slack)):
        sm, _, rec = runs[name]
        assert sm.stats["resets"] == 0
        age = np.array([t - t_old for t, t_old, _ in rec])
        assert age.max() <= bound + 1e-6, (name, age.max())
    # without max_lag the oldest keyframe is never older than the lag plus the slack; with it, keyframes holding
    # live landmarks stay past that (measured: at most keyframes once the window has filled)
    live = np.array([t - t_old for t, t_old, _ in runs["live"][2]])
    assert np.mean(live[live > 0] > LAG + slack + 1e-6) > 0.5
    assert runs["live"][0].stats["keyframes_marginalized"] > 0  # the bound still marginalises


def test_long_lived_landmark_keeps_its_first_keyframe(stream):
    """A landmark observed for longer than the lag keeps its id, its estimate and the keyframe of its first
    factor in the window while it is observed (up to max_lag_factor x the lag)."""
    cfg = SmootherConfig(pixel_sigma=0.5, lag=LAG, max_lag_factor=FACTOR)
    seen = {}  # landmark id -> (first keyframe, time of its first factor) for the graph landmarks

    def watch(sm, e):
        vals = sm._isam.calculateEstimate()
        for p, tr in sm._landmarks.tracks.items():
            if tr.in_graph and p not in seen:
                ks = [k for k in sm._kf_t if p in sm._landmarks.on_keyframe(k)]
                seen[p] = (ks[0], sm._kf_t[ks[0]])
        # every landmark whose newest factor is within the lag: its first keyframe is still a state, unless that
        # keyframe is older than max_lag
        horizon = e.t - LAG
        for p, tr in sm._landmarks.tracks.items():
            if not tr.in_graph or sm._kf_t[tr.last_kf] < horizon:
                continue
            k0, t0 = seen[p]
            assert vals.exists(L(p))
            if e.t - t0 < MAX_LAG - 0.5:   # max_dt slack: the window is cut at whole keyframes
                assert vals.exists(X(k0)), (p, k0, t0, e.t)
                long_lived.add(p) if e.t - t0 > LAG + 0.5 else None

    long_lived: set = set()
    sm, _, _ = _run(stream, cfg, watch)
    assert len(long_lived) >= 10, len(long_lived)  # landmarks seen for longer than the lag, measured: 100+


def test_accuracy_next_to_full_isam2(stream, runs):
    """Final (smoothed keyframes) and online ATE with a fixed seed (stereo, where the default leaves the window
    at the plain lag): opened for live landmarks it is within 1.2x / 1.1x of full iSAM2."""
    ate = {}
    for name, (sm, est, _) in runs.items():
        t = np.array([e.t for e in est])
        _, p_true = stream.pose(t)
        kfs = sm.keyframe_states()
        _, p_kf = stream.pose(kfs.t)
        ate[name] = (ate_rmse(kfs.p_w, p_kf), ate_rmse(np.array([e.p_w for e in est]), p_true))
    # measured (final, online), m: live 0.0042 / 0.0183, plain lag 0.0072 / 0.0185, full iSAM2 0.0043 / 0.0190
    assert ate["live"][0] <= 1.2 * ate["isam2"][0], ate
    assert ate["live"][0] < ate["lag"][0], ate
    assert ate["live"][1] <= 1.1 * ate["isam2"][1], ate


@pytest.mark.parametrize("value", [0.5, 0.0, float("nan"), "3"])
def test_bad_max_lag_factor(value):
    with pytest.raises(InputError, match="smoother.max_lag_factor"):
        SmootherConfig(max_lag_factor=value)


def test_max_lag_factor_in_keyframes(stream):
    """lag_keyframes = 5 with factor 2: keyframe indices 4 behind the newest at the lag, 8 at most."""
    cfg = SmootherConfig(pixel_sigma=0.5, lag=None, lag_keyframes=5, max_lag_factor=2.0)
    sm, _, rec = _run(stream, cfg)
    assert sm.stats["resets"] == 0 and sm.stats["keyframes_marginalized"] > 0
    n_window = np.array([k_new - k_old + 1 for k_new, (_, _, k_old) in enumerate(rec, start=1)])
    assert n_window.max() <= 9 and n_window.max() > 5, n_window.max()


def test_default_factor_follows_the_rig():
    cfg = SmootherConfig()
    assert cfg.max_lag_factor is None
    assert cfg.window_factor(1) == MONO_MAX_LAG_FACTOR and cfg.window_factor(2) == 1.0
    assert cfg.slack_fraction(1) == 0.0 and cfg.slack_fraction(2) == MULTI_CAMERA_MARGINALIZE_SLACK
    assert SmootherConfig(marginalize_slack=0.5).slack_fraction(1) == 0.5
    assert SmootherConfig(max_lag_factor=2.0).window_factor(1) == 2.0


@pytest.fixture(scope="module")
def mono_stream():
    return simulate_stream(np.random.default_rng(3), duration=DURATION, sigma_px=0.5, imu_noise=NOISE,
                           rig=make_rig(stereo=False))


def test_mono_default_closer_to_full_isam2(mono_stream):
    """Monocular, fixed seed: the default (live window, 3x the lag) against the plain lag and full iSAM2.

    From the true start with zero biases, mono on this stream is poorly conditioned (other seeds drift by metres
    whatever the smoother); on this one every variant runs without a reset."""
    ate = {}
    for name, lag, f in (("default", LAG, None), ("lag", LAG, 1.0), ("isam2", None, None)):
        sm, est, _ = _run(mono_stream, SmootherConfig(pixel_sigma=0.5, lag=lag, max_lag_factor=f))
        assert sm.stats["resets"] == 0
        t = np.array([e.t for e in est])
        _, p_true = mono_stream.pose(t)
        kfs = sm.keyframe_states()
        _, p_kf = mono_stream.pose(kfs.t)
        ate[name] = (ate_rmse(kfs.p_w, p_kf), ate_rmse(np.array([e.p_w for e in est]), p_true))
    # measured (final, online), m: default 0.024 / 0.140, plain lag 0.227 / 0.248, full iSAM2 0.012 / 0.228
    assert ate["default"][0] < 0.5 * ate["lag"][0], ate
    assert ate["default"][1] < 1.1 * ate["isam2"][1], ate
    assert ate["default"][0] < 0.05, ate
