"""End-to-end: closed form + LM initialisation, then iSAM2 over a 30 s synthetic stream."""

from dataclasses import dataclass

import numpy as np
import pytest

from visfm_gtsam import InputError
from visfm_gtsam.graph import GraphConfig, RefineConfig, refine
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
from visfm_gtsam.lie import so3_log
from visfm_gtsam.metrics import drift_errors
from visfm_gtsam.vio.config import InitConfig, VioConfig
from visfm_gtsam.vio.pipeline import run_vio
from visfm_gtsam.sim import ImuNoise, Trajectory, constant_velocity_trajectory, make_rig, static_trajectory
from visfm_gtsam.sim import walking_trajectory
from visfm_gtsam.types import Frame
from visfm_gtsam.sim.stream import simulate_stream

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))


def isam2_config(**kw) -> SmootherConfig:
    """SmootherConfig for the full iSAM2 smoother, on which the bounds below were measured (the fixed-lag
    variant, where the smoother has one, has its own tests in test_fixed_lag.py)."""
    if "lag" in SmootherConfig.__dataclass_fields__:
        kw.setdefault("lag", None)
    return SmootherConfig(**kw)


def _errors(stream, run):
    est = run.estimates
    t = np.array([e.t for e in est])
    R_true, p_true = stream.pose(t)
    e = drift_errors([x.p_w for x in est], [x.v_w for x in est], est[0].R_wb, p_true, stream.velocity(t), R_true[0])
    return e["drift"], e["distance"], e["velocity_rms"], e["ate"]


@pytest.fixture(scope="module")
def stereo_stream():
    return simulate_stream(np.random.default_rng(1), duration=30.0, sigma_px=0.5, imu_noise=NOISE)


def test_stereo_30s_drift_and_velocity(stereo_stream, backend):
    cfg = VioConfig(init=InitConfig(static_init=False, window_frames=7, window_stride=3, grow_frames=()),
                    smoother=isam2_config(pixel_sigma=0.5))
    run = run_vio(stereo_stream.imu, stereo_stream.rig, stereo_stream.frames, cfg)
    assert run.init.policy == "closed_form" and run.init.t < 3.0
    assert run.stats["resets"] == 0
    assert len(run.estimates) > 0.9 * len(stereo_stream.frames)
    drift, dist, v_rms, ate = _errors(stereo_stream, run)
    # measured (seed 1, both backends): 30.4 m, drift 0.064 m (0.21 %), velocity RMS 0.0098 m/s,
    # ATE 0.020 m (online estimates), bias errors 3.4e-5 rad/s and 0.011 m/s^2.  The README's targets
    # (1 %, 0.05 m/s, 0.10 m) are targets, not these bounds.
    assert dist > 25.0
    assert drift < 0.005 * dist, (drift, dist)
    assert v_rms < 0.025, v_rms
    assert ate < 0.05, ate
    # biases converge towards the simulated ones
    last = run.estimates[-1]
    assert np.linalg.norm(last.gyro_bias - np.array(NOISE.gyro_bias)) < 1e-4
    assert np.linalg.norm(last.acc_bias - np.array(NOISE.acc_bias)) < 0.03


def test_mono_rolling_shutter_20s(backend):
    s = simulate_stream(np.random.default_rng(4), duration=20.0, sigma_px=0.5, imu_noise=NOISE,
                        rig=make_rig(stereo=False, row_time=2e-5))
    cfg = VioConfig(init=InitConfig(static_init=False, window_frames=10, window_stride=3, grow_frames=()),
                    smoother=isam2_config(pixel_sigma=0.5))
    run = run_vio(s.imu, s.rig, s.frames, cfg)
    assert run.init.policy == "closed_form" and run.stats["resets"] == 0
    drift, dist, v_rms, ate = _errors(s, run)
    # measured (seed 4, both backends): 20.0 m, drift 0.030 m (0.15 %), velocity RMS 0.020 m/s, ATE 0.053 m
    assert drift < 0.004 * dist and v_rms < 0.05 and ate < 0.13, (drift, dist, v_rms, ate)


def test_priors_seed_mode_and_covariance(stereo_stream):
    s = stereo_stream
    w = s.window(20, 7, 3)
    from visfm_gtsam import solve_p2o
    rr = refine(w, solve_p2o(w), RefineConfig(graph=GraphConfig(pixel_sigma=0.5)))
    sm = VioSmoother.from_refine(rr, w, isam2_config(seed="priors", pixel_sigma=0.5))
    sm.add_imu(s.imu.t, s.imu.gyro, s.imu.acc)
    last = None
    for f in s.frames[39:120]:
        last = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
    cov = sm.covariance()
    assert cov["pose"].shape == (6, 6) and np.all(np.isfinite(cov["velocity"]))
    assert np.all(np.linalg.eigvalsh(cov["pose"]) > 0) and np.all(np.linalg.eigvalsh(cov["velocity"]) > 0)
    assert sm.stats["keyframes"] > 5 and sm.stats["resets"] == 0
    # the smoother continues in the refined window's world frame: compare with the truth through it
    R_true, p_true = s.pose([last.t, w.t0])
    R_w_rcs = rr.window_graph.R_w_rcs                   # world <- RCS (IMU frame at the window's t0)
    R_w_sim = R_w_rcs @ R_true[1].T                     # world <- simulation world
    v_true = R_w_sim @ s.velocity([last.t])[0]
    p_rel = R_w_sim @ (p_true[0] - p_true[1])
    ang = np.degrees(np.linalg.norm(so3_log((R_w_sim @ R_true[0]).T @ last.R_wb)))
    assert np.linalg.norm(last.v_w) > 0.3
    # after 4 s of "priors" VIO (seed 1): measured 0.022 m/s, 0.031 m, 1.57 deg
    assert np.linalg.norm(last.v_w - v_true) < 0.05, (last.v_w, v_true)
    assert np.linalg.norm(last.p_w - p_rel) < 0.08, (last.p_w, p_rel)
    assert ang < 3.5, ang


def test_static_start_at_rest():
    """Static initialisation fires on a resting platform and the smoother keeps it at rest."""
    traj = static_trajectory()
    s = simulate_stream(np.random.default_rng(2), duration=4.0, sigma_px=0.5, traj=traj, imu_noise=NOISE)
    run = run_vio(s.imu, s.rig, s.frames, VioConfig(smoother=isam2_config(pixel_sigma=0.5)))
    assert run.init.policy == "static" and run.init.t <= 0.6
    # seed 2, measured: max |v| 0.045 m/s (at the first keyframes), median 0.0047 m/s, tilt 0.55 deg,
    # gyroscope bias error 4.2e-4 rad/s
    speed = np.linalg.norm([e.v_w for e in run.estimates], axis=1)
    assert speed.max() < 0.1 and np.median(speed) < 0.012, (speed.max(), np.median(speed))
    # gravity from the mean specific force: the estimated tilt matches the truth
    R_true, _ = s.pose([run.estimates[0].t])
    up_est = run.estimates[0].R_wb.T @ np.array([0, 0, 1.0])
    up_true = R_true[0].T @ np.array([0, 0, 1.0])
    tilt = np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1)))
    assert tilt < 1.2, tilt
    bg_err = np.linalg.norm(run.estimates[-1].gyro_bias - np.array(NOISE.gyro_bias))
    assert bg_err < 1e-3, bg_err


@dataclass(frozen=True)
class RestThenMove(Trajectory):
    """``base`` slowed to a halt before ``t_move``: at rest, then a smooth start (ramp s) into ``base``'s motion.

    Time warp tau(t): 0 before t_move, tau' = 3x^2 - 2x^3 over the ramp (x = (t - t_move) / ramp), 1 after;
    every derivative is exact, so the IMU is sampled from the continuous motion as for any Trajectory.
    """

    base: Trajectory | None = None
    t_move: float = 1.5
    ramp: float = 1.0

    def _tau(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.clip((t - self.t_move) / self.ramp, 0.0, 1.0)
        after = np.maximum(t - self.t_move - self.ramp, 0.0)
        tau = self.ramp * (x ** 3 - 0.5 * x ** 4) + after
        d1 = 3 * x ** 2 - 2 * x ** 3
        d2 = np.where((x > 0) & (x < 1), (6 * x - 6 * x ** 2) / self.ramp, 0.0)
        return tau, d1, d2

    def rotation(self, t):
        return self.base.rotation(self._tau(t)[0])

    def position(self, t):
        return self.base.position(self._tau(t)[0])

    def velocity(self, t):
        tau, d1, _ = self._tau(t)
        return self.base.velocity(tau) * d1[:, None]

    def acceleration(self, t):
        tau, d1, d2 = self._tau(t)
        return self.base.acceleration(tau) * (d1 ** 2)[:, None] + self.base.velocity(tau) * d2[:, None]

    def omega_body(self, t):
        tau, d1, _ = self._tau(t)
        return self.base.omega_body(tau) * d1[:, None]


def rest_then_walk(rng, t_move=1.5):
    base = walking_trajectory(rng, speed=0.8)
    return RestThenMove(base.pos, base.euler, base.gravity, base=base, t_move=t_move)


def test_rest_then_move_trajectory_is_consistent():
    """The warped trajectory's derivatives agree with finite differences (the IMU oracle is exact)."""
    traj = rest_then_walk(np.random.default_rng(0))
    t = np.linspace(0.2, 4.0, 41) + 0.0123
    h = 1e-5
    v_fd = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    a_fd = (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h)
    assert np.abs(v_fd - traj.velocity(t)).max() < 1e-6 and np.abs(a_fd - traj.acceleration(t)).max() < 1e-4
    R_a, R_b = traj.rotation(t - h), traj.rotation(t + h)
    w_fd = np.array([so3_log(a.T @ b) for a, b in zip(R_a, R_b)]) / (2 * h)
    assert np.abs(w_fd - traj.omega_body(t)).max() < 1e-5
    assert np.abs(traj.velocity([0.5, 1.4])).max() == 0.0 and np.linalg.norm(traj.velocity([3.0])) > 0.5


@pytest.fixture(scope="module")
def rest_then_walk_run():
    s = simulate_stream(np.random.default_rng(2), duration=6.0, sigma_px=0.5, traj=rest_then_walk(
        np.random.default_rng(5)), imu_noise=NOISE)
    run = run_vio(s.imu, s.rig, s.frames, VioConfig(smoother=isam2_config(pixel_sigma=0.5)))
    t = np.array([e.t for e in run.estimates])
    return s, run, t


def test_static_start_then_motion(rest_then_walk_run):
    """Static start, zero-velocity constraints while at rest, released when the platform moves."""
    s, run, t = rest_then_walk_run
    assert run.init.policy == "static" and run.init.t <= 0.6
    assert run.stats["resets"] == 0
    est = run.estimates
    R_true, p_true = s.pose(t)
    e = drift_errors([x.p_w for x in est], [x.v_w for x in est], est[0].R_wb, p_true, s.velocity(t), R_true[0])
    v_est = np.array([x.v_w for x in est])
    rest = t < s.traj.t_move - 0.1
    moving = t > s.traj.t_move + s.traj.ramp
    speed_true = np.linalg.norm(s.velocity(t), axis=1)
    speed_est = np.linalg.norm(v_est, axis=1)
    assert speed_true[moving].min() > 0.3
    # at rest the zero-velocity constraints hold the state still (seed 2, measured: median speed 0.0038 m/s,
    # position drift 0.0009 m; without the constraints 0.043 m/s and 0.036 m)
    p_rest = np.array([x.p_w for x in est])[rest]
    assert np.median(speed_est[rest]) < 0.011, np.median(speed_est[rest])
    assert np.linalg.norm(p_rest[-1] - p_rest[0]) < 0.0025, np.linalg.norm(p_rest[-1] - p_rest[0])
    # moving: the constraints are released and the estimate follows the truth (measured over the whole run:
    # velocity RMS 0.0136 m/s, ATE 0.0059 m, 3.04 m travelled; largest speed error while moving 0.022 m/s)
    assert e["distance"] > 2.5
    assert e["velocity_rms"] < 0.035, e["velocity_rms"]
    assert e["ate"] < 0.015, e["ate"]
    assert np.abs(speed_est[moving] - speed_true[moving]).max() < 0.055


def test_constant_velocity_is_not_a_static_start():
    """A quiet IMU is not enough: at constant velocity the tracks move, so the static policy must not fire."""
    s = simulate_stream(np.random.default_rng(3), duration=3.0, sigma_px=0.5,
                        traj=constant_velocity_trajectory((0.5, 0.0, 0.0)),
                        imu_noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3))
    pipe_cfg = VioConfig(init=InitConfig(max_attempts=3, grow_frames=()), smoother=isam2_config(pixel_sigma=0.5))
    run = run_vio(s.imu, s.rig, s.frames, pipe_cfg)
    assert run.init.policy != "static"


def _with_offset_outliers(frames, frac, rng, lo_px=6.0, hi_px=12.0, focal=460.0):
    """In every frame, move ``frac`` of the observations 6-12 px in one common direction (drawn per frame):
    wrong matches that survive the smoother's 15 px gate and all pull the frame's pose the same way."""
    out = []
    for f in frames:
        xy = f.xy.copy()
        n = xy.shape[0]
        idx = rng.choice(n, int(round(frac * n)), replace=False) if n else np.zeros(0, int)
        a = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(lo_px, hi_px, idx.size) / focal
        xy[idx] += np.array([np.cos(a), np.sin(a)]) * r[:, None]
        out.append(Frame(f.t, f.cam, f.point_id, xy, f.t_obs))
    return out


def _run_smoother(s, frames, cauchy_k):
    cfg = VioConfig(init=InitConfig(static_init=False, window_frames=7, window_stride=3, grow_frames=()),
                    smoother=isam2_config(pixel_sigma=0.5, cauchy_k=cauchy_k))
    run = run_vio(s.imu, s.rig, frames, cfg)
    assert run.init.policy == "closed_form"
    est = run.estimates
    t = np.array([e.t for e in est])
    R_true, p_true = s.pose(t)
    return drift_errors([x.p_w for x in est], [x.v_w for x in est], est[0].R_wb, p_true, s.velocity(t), R_true[0])


def test_smoother_cauchy_loss_under_injected_outliers():
    """15 % of every frame's observations 6-12 px off (inside the 15 px gate, so they reach the graph), over
    two 10 s streams: the Cauchy loss keeps the errors within a few cm, a Gaussian model does several times
    worse."""
    ate = {"clean": [], "cauchy": [], "gauss": []}
    v_rms = {"clean": [], "cauchy": [], "gauss": []}
    for seed in (7, 8):
        s = simulate_stream(np.random.default_rng(seed), duration=10.0, sigma_px=0.5, imu_noise=NOISE)
        bad = _with_offset_outliers(s.frames, 0.15, np.random.default_rng(seed + 100))
        for name, frames, k in (("clean", s.frames, 2.0), ("cauchy", bad, 2.0), ("gauss", bad, None)):
            e = _run_smoother(s, frames, k)
            ate[name].append(e["ate"])
            v_rms[name].append(e["velocity_rms"])
    a = {k: float(np.mean(v)) for k, v in ate.items()}
    v = {k: float(np.mean(x)) for k, x in v_rms.items()}
    # measured means over the two seeds: ATE clean 0.030, Cauchy 0.053, Gaussian 0.213 m;
    # velocity RMS clean 0.016, Cauchy 0.043, Gaussian 0.146 m/s
    assert a["clean"] < 0.075 and v["clean"] < 0.04, (a, v)
    assert a["cauchy"] < 0.13 and v["cauchy"] < 0.11, (a, v)
    assert a["gauss"] > 2.0 * a["cauchy"] and v["gauss"] > 2.0 * v["cauchy"], (a, v)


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
