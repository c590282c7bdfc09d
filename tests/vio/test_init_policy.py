"""The one initialisation policy (vio/init_policy.py): the same decision for `visfm init` and `visfm vio`,
the growth schedule and its flags, the camera-IMU time offset applied on a stream, and the IMU noise
of the configuration tree reaching every stage."""

from pathlib import Path

import numpy as np
import pytest

from visfm_gtsam import InputError
from visfm_gtsam.cli.init import init_at
from visfm_gtsam.imu_noise import EUROC_IMU_NOISE
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.recording import Recording
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.vio.config import InitConfig, TimeOffsetConfig, VioConfig, load_vio_config
from visfm_gtsam.vio.init_policy import initialise_from, shift_frames
from visfm_gtsam.vio.pipeline import VioPipeline

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))


@pytest.fixture(scope="module")
def stream():
    return simulate_stream(np.random.default_rng(3), duration=6.0, sigma_px=0.5, imu_noise=NOISE)


def _recording(s, frames=None) -> Recording:
    return Recording(name="sim", imu=s.imu, rig=s.rig, frames=list(frames if frames is not None else s.frames),
                     t0_abs=0.0, truth=None, source="sim", path=Path("sim"))


FAST = dict(window_frames=10, window_stride=2, grow_frames=(14,), static_init=False)


def test_vio_and_init_decide_through_the_same_function(stream):
    """The window a stream accepts, handed to `visfm init` at its start time, gives the same outcome
    to the last digit: both call initialise_from on the same frames."""
    cfg = VioConfig(init=InitConfig(**FAST))
    pipe = VioPipeline(stream.rig, stream.imu, cfg)
    for f in stream.frames:
        pipe.add_frame(f)
        if pipe.smoother is not None:
            break
    ini = pipe.init
    assert ini.policy == "closed_form" and ini.decision is not None and ini.decision.final
    t_start = float(pipe._frames[0].t)
    rep = init_at(None, t_start, recording=_recording(stream), config=cfg)
    assert rep["status"] == "ok" and rep["frames"] == ini.decision.frames
    np.testing.assert_array_equal(rep["v0_imu"], ini.outcome.v0)
    np.testing.assert_array_equal(rep["g0_imu"], ini.outcome.g0)
    assert rep["time_offset"] == ini.time_offset and rep["time_offset_source"] == ini.time_offset_source


def test_growth_schedule_accepts_the_first_window_under_the_tilt_limit(stream):
    frames = stream.frames
    loose = initialise_from(stream.imu, stream.rig, frames, 0, InitConfig(**FAST, max_tilt_std_deg=50.0))
    assert loose.ok and loose.frames == 10 and len(loose.attempts) == 1 and not loose.weak
    # a limit no window meets: every size tried, the smallest std accepted, flagged weak
    strict = initialise_from(stream.imu, stream.rig, frames, 0, InitConfig(**FAST, max_tilt_std_deg=1e-6))
    assert [a["frames"] for a in strict.attempts] == [10, 14] and strict.weak and strict.complete
    tilts = [a["tilt_std_deg"] for a in strict.attempts]
    assert strict.outcome.tilt_std_deg == min(tilts) and strict.final
    assert any("weak window" in w for w in strict.warnings)


def test_growth_clipped_at_the_end_of_the_data_is_not_complete(stream):
    n = len(stream.frames)
    i0 = n - 1 - 9 * 2  # room for exactly the first window
    dec = initialise_from(stream.imu, stream.rig, stream.frames, i0, InitConfig(**FAST, max_tilt_std_deg=1e-6))
    assert not dec.complete and dec.weak and not dec.final
    assert any("not available" in w for w in dec.warnings)


def test_max_new_windows_spreads_the_work_and_keeps_the_decision(stream):
    cfg = InitConfig(**FAST, max_tilt_std_deg=1e-6)
    memo = {}
    first = initialise_from(stream.imu, stream.rig, stream.frames, 0, cfg, memo=memo, max_new_windows=1)
    assert first.pending and not first.final and len(first.attempts) == 1
    second = initialise_from(stream.imu, stream.rig, stream.frames, 0, cfg, memo=memo, max_new_windows=1)
    full = initialise_from(stream.imu, stream.rig, stream.frames, 0, cfg)
    assert not second.pending and second.final
    np.testing.assert_array_equal(second.outcome.v0, full.outcome.v0)


def test_bad_start_is_an_input_error(stream):
    with pytest.raises(InputError) as exc:
        initialise_from(stream.imu, stream.rig, stream.frames, len(stream.frames) - 2, InitConfig(**FAST))
    assert exc.value.field == "i0"


@pytest.mark.parametrize("offset", [0.015, -0.03])
def test_stream_estimates_and_applies_the_time_offset(offset):
    """Frames stamped on a camera clock `offset` s behind the IMU's (t_imu = t_cam + offset): the stream
    finds the offset on its first window, initialises as well as on synchronised frames and shifts
    every later frame onto the IMU clock."""
    s = simulate_stream(np.random.default_rng(5), duration=5.0, sigma_px=0.5, imu_noise=NOISE)
    synced = [f for f in s.frames if f.t >= 0.1]
    cam_clock = shift_frames(synced, -offset)      # what an unsynchronised camera reports
    # a 0.9 s window rotates too little for the offset search's default accelerometer-bias model (its
    # verdict: "does not separate bias from gravity", prior kept); this stream's biases are small
    # (0.1 m/s^2), so the search runs without the bias here
    cfg = VioConfig(init=InitConfig(**FAST, time_offset=TimeOffsetConfig(acc_bias=False)))
    out = {}
    for name, frames in (("synced", synced), ("offset", cam_clock)):
        pipe = VioPipeline(s.rig, s.imu, cfg)
        ests = [e for f in frames if (e := pipe.add_frame(f)) is not None]
        ini = pipe.init
        w = ini.outcome.window
        R_true, _ = s.pose(np.array([w.t0]))
        g_true = R_true[0].T @ np.array([0.0, 0.0, -9.81])
        v_true = R_true[0].T @ s.velocity(np.array([w.t0]))[0]
        out[name] = (ini, gravity_error_deg(ini.outcome.g0, g_true), velocity_error(ini.outcome.v0, v_true), ests)
    ini, g_err, v_err, ests = out["offset"]
    # measured (seeds 5-7, +15 / -30 ms): the offset to 0.2-0.7 ms (std 0.2-0.35 ms); the window's
    # gravity error 0.24-0.73 deg and velocity 0.3-1.6 % with or without an offset (a 1.3 s window:
    # the accelerometer bias and the tilt trade off, which dominates)
    assert ini.time_offset_source == "estimated" and abs(ini.time_offset - offset) < 1e-3, ini.time_offset
    assert ini.time_offset_std is not None and 0 < ini.time_offset_std < 1e-3
    assert ini.outcome.window.t0 == pytest.approx(out["synced"][0].outcome.window.t0, abs=2e-3)
    assert g_err < 1.5 and v_err < 0.04, (g_err, v_err, out["synced"][1:3])
    # later frames reach the smoother on the IMU clock: the estimates' times are the synchronised ones
    # to within the offset's error
    t_synced = np.array([e.t for e in out["synced"][3]])
    t_shifted = np.array([e.t for e in ests])
    n = min(t_synced.size, t_shifted.size)
    assert n > 50 and np.abs(t_shifted[-n:] - t_synced[-n:]).max() < 1e-3


def test_stated_imu_noise_reaches_lm_and_the_smoother():
    stated = EUROC_IMU_NOISE.scaled(10.0)
    cfg = VioConfig().resolved(stated)
    assert cfg.imu_noise.source == "calibration"
    assert cfg.init.refine.graph.imu.acc_noise_density == pytest.approx(10 * EUROC_IMU_NOISE.acc_noise_density)
    assert cfg.smoother.imu == cfg.init.refine.graph.imu
    # a value set in the tree wins over the calibration's, the rest still comes from the calibration
    mixed = load_vio_config(None, ["imu.acc_noise_density=0.05"]).resolved(stated)
    assert mixed.imu_noise.acc_noise_density == 0.05 and mixed.imu_noise.source == "caller"
    assert mixed.imu_noise.gyro_noise_density == stated.gyro_noise_density
    # nothing stated: EuRoC's values, and the tree says so
    assert VioConfig().resolved(None).imu_noise.source == "default"


def test_stated_noise_changes_the_estimate(stream):
    """The same window with a 10x noisier IMU stated gives a different LM estimate (the IMU factors
    are weighted by the stated noise)."""
    rec = _recording(stream)
    cfg = VioConfig(init=InitConfig(**FAST, time_offset=TimeOffsetConfig(estimate=False)))
    a = init_at(None, 0.0, recording=rec, config=cfg)
    b = init_at(None, 0.0, recording=_recording(stream), config=load_vio_config(
        None, [f"imu.{k}={10 * getattr(EUROC_IMU_NOISE, k)}" for k in
               ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk")], base=cfg))
    assert a["imu_noise_source"] == "default" and b["imu_noise_source"] == "caller"
    assert a["status"] == b["status"] == "ok"
    assert not np.allclose(a["v0_imu"], b["v0_imu"], rtol=0, atol=1e-6)
    # a noisier IMU leaves the state less certain
    assert b["velocity_std"] > a["velocity_std"]


@pytest.fixture(scope="module")
def offset_stream():
    s = simulate_stream(np.random.default_rng(6), duration=8.0, sigma_px=0.5, imu_noise=NOISE)
    synced = [f for f in s.frames if f.t >= 0.1]
    return s, synced, shift_frames(synced, -0.015)   # the IMU clock 15 ms ahead of the camera's


def _recheck_run(s, frames, **tc):
    cfg = VioConfig(init=InitConfig(**FAST, time_offset=TimeOffsetConfig(
        recheck_after=3.0, recheck_frames=21, recheck_stride=3, **tc)))
    pipe = VioPipeline(s.rig, s.imu, cfg)
    ests = [e for f in frames if (e := pipe.add_frame(f)) is not None]
    return pipe, ests


def test_recheck_finds_an_offset_the_first_window_missed(offset_stream):
    """With the first window's search off (the offset stays at the calibration's 0), the recheck on a
    3 s window 3 s after initialisation finds the 15 ms and moves every later frame onto the IMU clock."""
    s, synced, cam_clock = offset_stream
    pipe, ests = _recheck_run(s, cam_clock, estimate=False)
    assert pipe.init.time_offset == 0.0 and pipe.init.time_offset_source == "calibration"
    rc = pipe.time_offset_recheck
    assert rc is not None and rc.observable and rc.applied, rc
    assert rc.before == 0.0 and rc.window_s == pytest.approx(3.0, abs=0.06)
    # measured (seeds 6, 7): 14.93 / 15.06 ms +- 0.07 ms; synchronised: -0.07 / +0.06 ms (kept)
    assert abs(rc.time_offset - 0.015) < 1e-3 and 0 < rc.std < 1e-3
    assert "applied from then on" in rc.note
    after = np.array([e.t for e in ests if e.t > rc.t + 0.2])
    on_imu = np.array([f.t for f in synced if f.t > rc.t + 0.2])
    n = min(after.size, on_imu.size)
    assert n > 20 and np.abs(after[-n:] - on_imu[-n:]).max() < 1e-3


def test_recheck_keeps_an_offset_it_confirms(offset_stream):
    """Synchronised frames: the recheck's estimate lies within its error of 0 and nothing moves."""
    s, synced, _ = offset_stream
    pipe, ests = _recheck_run(s, synced, estimate=False)
    rc = pipe.time_offset_recheck
    assert rc is not None and rc.observable and not rc.applied, rc
    assert abs(rc.time_offset) < 1e-3 and "(kept)" in rc.note
    assert pipe._shift == 0.0


def test_recheck_is_off_by_default(offset_stream):
    """Without ``recheck_after`` the run never estimates the offset again (docs/configuration.md: the
    estimate's std is overconfident on a noisy IMU), and a bad value is an InputError."""
    assert TimeOffsetConfig().recheck_after is None
    s, _, cam_clock = offset_stream
    pipe = VioPipeline(s.rig, s.imu, VioConfig(init=InitConfig(**FAST, time_offset=TimeOffsetConfig(estimate=False))))
    for f in cam_clock:
        pipe.add_frame(f)
    assert pipe.smoother is not None and pipe.time_offset_recheck is None and pipe._shift == 0.0
    with pytest.raises(InputError) as exc:
        TimeOffsetConfig(recheck_frames=2)
    assert exc.value.field == "init.time_offset.recheck_frames"


def test_the_smoother_continues_with_the_windows_imu_noise():
    """An IMU 5x noisier than the stated (EuRoC's) noise: the accepted window's graph finds it
    (imu_noise_scale > 1) and the smoother continues at that scale; ``init.hand_over_imu_noise=false``
    keeps the stated noise in the smoother."""
    noisy = ImuNoise(gyro_noise_density=5 * 1.7e-4, acc_noise_density=5 * 2e-3, gyro_random_walk=1.9e-5,
                     acc_random_walk=3e-3, gyro_bias=NOISE.gyro_bias, acc_bias=NOISE.acc_bias)
    s = simulate_stream(np.random.default_rng(8), duration=4.0, sigma_px=0.5, imu_noise=noisy)
    stated = EUROC_IMU_NOISE
    got = {}
    for hand_over in (True, False):
        cfg = VioConfig(init=InitConfig(**FAST, hand_over_imu_noise=hand_over,
                                        time_offset=TimeOffsetConfig(estimate=False))).resolved(None)
        pipe = VioPipeline(s.rig, s.imu, cfg)
        for f in s.frames:
            pipe.add_frame(f)
            if pipe.smoother is not None:
                break
        assert pipe.init.policy == "closed_form"
        got[hand_over] = (pipe.init.refine.imu_noise_scale, pipe.init.smoother_imu_noise_scale,
                          pipe.smoother.config.imu)
    scale, used, imu = got[True]
    assert 2.0 < scale < 10.0, scale  # the window's estimate; measured 4.22 for the 5x noise
    assert used == scale and imu.acc_noise_density == pytest.approx(scale * stated.acc_noise_density)
    assert imu.gyro_random_walk == pytest.approx(scale * stated.gyro_random_walk)
    scale_off, used_off, imu_off = got[False]
    assert scale_off == pytest.approx(scale) and used_off == 1.0 and imu_off == cfg.smoother.imu
