"""End-to-end: closed form + LM initialisation, then iSAM2 over a 30 s synthetic stream."""

import numpy as np
import pytest

from visfm_gtsam import InputError
from visfm_gtsam.graph import GraphConfig, RefineConfig, refine
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
from visfm_gtsam.metrics import drift_errors
from visfm_gtsam.vio.policy import InitPolicyConfig, VioConfig, run_vio
from visfm_gtsam.sim import ImuNoise, make_rig, static_trajectory
from visfm_gtsam.sim.stream import simulate_stream

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))


def _errors(stream, run):
    est = run.estimates
    t = np.array([e.t for e in est])
    R_true, p_true = stream.pose(t)
    e = drift_errors([x.p_w for x in est], [x.v_w for x in est], est[0].R_wb, p_true, stream.velocity(t), R_true[0])
    return e["drift"], e["distance"], e["velocity_rms"], e["ate"]


@pytest.fixture(scope="module")
def stereo_stream():
    return simulate_stream(np.random.default_rng(1), duration=30.0, sigma_px=0.5, imu_noise=NOISE)


def test_stereo_30s_drift_and_velocity(stereo_stream):
    cfg = VioConfig(policy=InitPolicyConfig(static_init=False, window_frames=7, window_stride=3),
                    smoother=SmootherConfig(pixel_sigma=0.5))
    run = run_vio(stereo_stream.imu, stereo_stream.rig, stereo_stream.frames, cfg)
    assert run.init.policy == "closed_form" and run.init.t < 3.0
    assert run.stats["resets"] == 0
    assert len(run.estimates) > 0.9 * len(stereo_stream.frames)
    drift, dist, v_rms, ate = _errors(stereo_stream, run)
    assert dist > 25.0
    assert drift < 0.01 * dist, (drift, dist)
    assert v_rms < 0.05, v_rms
    assert ate < 0.10, ate
    # biases converge towards the simulated ones
    last = run.estimates[-1]
    assert np.linalg.norm(last.gyro_bias - np.array(NOISE.gyro_bias)) < 2e-3
    assert np.linalg.norm(last.acc_bias - np.array(NOISE.acc_bias)) < 0.08


def test_mono_rolling_shutter_20s():
    s = simulate_stream(np.random.default_rng(4), duration=20.0, sigma_px=0.5, imu_noise=NOISE,
                        rig=make_rig(stereo=False, row_time=2e-5))
    cfg = VioConfig(policy=InitPolicyConfig(static_init=False, window_frames=10, window_stride=3),
                    smoother=SmootherConfig(pixel_sigma=0.5))
    run = run_vio(s.imu, s.rig, s.frames, cfg)
    assert run.init.policy == "closed_form" and run.stats["resets"] == 0
    drift, dist, v_rms, _ = _errors(s, run)
    assert drift < 0.015 * dist and v_rms < 0.05, (drift, dist, v_rms)


def test_priors_seed_mode_and_covariance(stereo_stream):
    s = stereo_stream
    w = s.window(20, 7, 3)
    from visfm_gtsam import solve_p2o
    rr = refine(w, solve_p2o(w), RefineConfig(graph=GraphConfig(pixel_sigma=0.5)))
    sm = VioSmoother.from_refine(rr, w, SmootherConfig(seed="priors", pixel_sigma=0.5))
    sm.add_imu(s.imu.t, s.imu.gyro, s.imu.acc)
    last = None
    for f in s.frames[39:120]:
        last = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
    cov = sm.covariance()
    assert cov["pose"].shape == (6, 6) and np.all(np.isfinite(cov["velocity"]))
    R_true, _ = s.pose([last.t])
    assert np.linalg.norm(last.v_w) > 0.3
    assert sm.stats["keyframes"] > 5 and sm.stats["resets"] == 0


def test_static_start_then_motion():
    """Static initialisation fires on a resting platform and the smoother keeps it at rest."""
    traj = static_trajectory()
    s = simulate_stream(np.random.default_rng(2), duration=4.0, sigma_px=0.5, traj=traj, imu_noise=NOISE)
    run = run_vio(s.imu, s.rig, s.frames, VioConfig(smoother=SmootherConfig(pixel_sigma=0.5)))
    assert run.init.policy == "static" and run.init.t <= 0.6
    v = np.array([e.v_w for e in run.estimates])
    assert np.abs(v).max() < 0.05
    # gravity from the mean specific force: the estimated tilt matches the truth
    R_true, _ = s.pose([run.estimates[0].t])
    up_est = run.estimates[0].R_wb.T @ np.array([0, 0, 1.0])
    up_true = R_true[0].T @ np.array([0, 0, 1.0])
    assert np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1))) < 1.0
    assert np.linalg.norm(run.estimates[-1].gyro_bias - np.array(NOISE.gyro_bias)) < 2e-3


def test_smoother_bad_inputs(stereo_stream):
    s = stereo_stream
    sm = VioSmoother.from_state(s.rig, 0.0, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                                imu=s.imu)
    f = s.frames[3]
    with pytest.raises(InputError, match="cam"):
        sm.add_frame(f.t, f.cam + 5, f.point_id, f.xy)
    with pytest.raises(InputError, match="xy"):
        sm.add_frame(f.t, f.cam, f.point_id, f.xy[:, :1])
    sm.add_frame(f.t, f.cam, f.point_id, f.xy)
    with pytest.raises(InputError, match="t: expected a frame time after"):
        sm.add_frame(0.0, f.cam, f.point_id, f.xy)
    with pytest.raises(InputError, match="smoother.seed"):
        SmootherConfig(seed="magic")
