"""Keyframe selection of the VIO smoother (visfm_gtsam.vio.keyframes; visfm_gtsam.vio.smoother, step 3).

A frame becomes a keyframe when at least ``keyframes.min_dt`` has passed since the last keyframe and either
``keyframes.max_dt`` has passed, the median rotation-compensated parallax (camera 0) of the features it shares
with the last keyframe reaches ``keyframes.parallax_deg``, or fewer than ``keyframes.track_ratio`` of the last
keyframe's features are still tracked.  The decision is read from ``FrameEstimate.keyframe`` on short
synthetic streams with ground truth, and each one is compared with the rules evaluated on the true
rotations (an oracle independent of the smoother's estimate).  Frames whose true parallax lies within
15 % of the threshold are left to the smoother (its rotation is an estimate); every other frame must
get the oracle's answer.

Measured (seeded streams, 20 Hz, default config): pure rotation -- true compensated parallax at most
0.064 deg, uncompensated 1.1-12.5 deg, keyframes exactly 0.5 s apart; sideways motion at 1.6 m/s --
keyframes 0.2-0.25 s apart, each once 1.5-1.83 deg is reached; walking at 1 m/s (4 s) -- 8 keyframes
after the start, all 0.5 s apart, at 0.71-1.14 deg.
"""

import numpy as np
import pytest

from conftest import smoother_at_truth

from visfm_gtsam.sim import ImuNoise, make_rig
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.sim.trajectory import Sinusoids, Trajectory
from visfm_gtsam.types import Frame
from visfm_gtsam.vio.keyframes import DT_TOL, KeyframeConfig
from visfm_gtsam.vio.smoother import SmootherConfig

FPS = 20.0
PERIOD = 1.0 / FPS
BAND = 0.15   # frames within +-15 % of the parallax threshold are not judged


def _feed(sm, frames):
    """add_frame over ``frames``; the keyframe flag of every frame."""
    return [sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs).keyframe for f in frames]


def _cam0(f):
    m = f.cam == 0
    return dict(zip(f.point_id[m].tolist(), f.xy[m]))


def _true_parallax(s, f_kf, f, compensate=True):
    """Median angle (deg) between the camera-0 rays of the features ``f`` shares with ``f_kf``, the current
    rays rotated into the keyframe's camera by the true rotation (or not rotated); share of the keyframe's
    camera-0 features that ``f`` still sees."""
    prev, now = _cam0(f_kf), _cam0(f)
    ids = [p for p in now if p in prev]
    if not prev or not ids:
        return np.nan, (len(ids) / len(prev) if prev else 0.0)
    R_ic = s.rig.R_imu_cam[0]
    ck_R_c = (s.traj.rotation([f_kf.t])[0] @ R_ic).T @ (s.traj.rotation([f.t])[0] @ R_ic)
    if not compensate:
        ck_R_c = np.eye(3)

    def rays(xy):
        r = np.column_stack([np.asarray(xy), np.ones(len(xy))])
        return r / np.linalg.norm(r, axis=1, keepdims=True)

    a = rays([now[p] for p in ids]) @ ck_R_c.T
    b = rays([prev[p] for p in ids])
    ang = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))
    return float(np.median(ang)), len(ids) / len(prev)


def _oracle(s, config, frames, flags):
    """Each decision against the rules on the truth, given the smoother's previous keyframes.

    Returns rows (t, dt, parallax, track share, expected or None when undecided, actual)."""
    last = Frame(0.0, np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)))   # the start: no observations
    rows = []
    for f, kf in zip(frames, flags):
        dt = f.t - last.t + DT_TOL  # the rules' slack on frame times that are sums of floats
        par, share = _true_parallax(s, last, f)
        if dt < config.keyframes.min_dt:
            expect = False
        elif dt >= config.keyframes.max_dt or share < config.keyframes.track_ratio or np.isnan(par):
            expect = True
        elif par >= (1 + BAND) * config.keyframes.parallax_deg:
            expect = True
        elif par <= (1 - BAND) * config.keyframes.parallax_deg:
            expect = False
        else:
            expect = None
        rows.append((f.t, dt, par, share, expect, kf))
        if kf:
            last = f
    return rows


def _check_oracle(rows):
    wrong = [r for r in rows if r[4] is not None and r[4] != r[5]]
    assert not wrong, "(t, dt, parallax deg, track share, expected, keyframe): " + repr(wrong[:5])


def _spacing(frames, flags):
    return np.diff([0.0] + [f.t for f, k in zip(frames, flags) if k])


# ------------------------------------------------------------------ streams


@pytest.fixture(scope="module")
def rotation_stream():
    """Pure rotation of a mono rig with no lever arm (the camera does not translate): 20 deg/s of yaw plus
    pitch and roll, 2 s.  The camera-IMU rotation is not the identity (forward-looking, tilted)."""
    rig = make_rig(stereo=False, lever_arm=(0.0, 0.0, 0.0))
    traj = Trajectory((Sinusoids(0.0), Sinusoids(0.0), Sinusoids(1.6)),
                      (Sinusoids(0.0, 0.35), Sinusoids(0.05, 0.0, (0.1,), (2 * np.pi * 0.5,), (0.3,)),
                       Sinusoids(0.0, 0.0, (0.05,), (2 * np.pi * 0.7,), (1.0,))))
    return simulate_stream(np.random.default_rng(0), duration=2.0, fps=FPS, rig=rig, traj=traj, sigma_px=0.3,
                           imu_noise=ImuNoise())


@pytest.fixture(scope="module")
def sideways_stream():
    """A mono rig moving sideways (along body y, the image x axis) at 1.6 m/s while yawing: real parallax
    of about 0.4 deg per frame, 2 s."""
    traj = Trajectory((Sinusoids(0.0), Sinusoids(0.0, 1.6), Sinusoids(1.6)),
                      (Sinusoids(0.0, 0.0, (0.2,), (2 * np.pi * 0.4,), (0.0,)), Sinusoids(0.05), Sinusoids(0.0)))
    return simulate_stream(np.random.default_rng(1), duration=2.0, fps=FPS, rig=make_rig(stereo=False), traj=traj,
                           sigma_px=0.3, imu_noise=ImuNoise())


@pytest.fixture(scope="module")
def walking_stream():
    """The stereo walking stream of the VIO tests (noisy IMU, 0.5 px), 4 s."""
    return simulate_stream(np.random.default_rng(3), duration=4.0, fps=FPS, sigma_px=0.5)


# ------------------------------------------------------------------ tests


def test_pure_rotation_is_not_a_keyframe_before_max_dt(rotation_stream):
    s, cfg = rotation_stream, SmootherConfig()
    frames = s.frames[1:]
    sm = smoother_at_truth(s, cfg)
    flags = _feed(sm, frames)
    assert sm.stats["resets"] == 0
    rows = _oracle(s, cfg, frames, flags)
    # the scene is a real test of the compensation: without it the parallax passes the threshold within
    # keyframes.min_dt (measured 2.3-2.5 deg at 0.1 s), with it it stays at the pixel noise (measured <= 0.064 deg)
    kf_frames = [Frame(0.0, np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)))] + \
        [f for f, k in zip(frames, flags) if k]
    raw = [_true_parallax(s, kf_frames[-1], f, compensate=False)[0] for f in frames[-8:]]
    assert max(raw) > 2 * cfg.keyframes.parallax_deg, raw
    assert np.nanmax([r[2] for r in rows]) < 0.2 * cfg.keyframes.parallax_deg
    kc = cfg.keyframes
    assert min(r[3] for r in rows if r[1] >= kc.min_dt and not np.isnan(r[2])) >= kc.track_ratio + 0.1
    # (measured >= 0.78: the track rule is idle)
    _check_oracle(rows)
    # so the only keyframes after the first (no tracks at the start) are the keyframes.max_dt ones, one frame late
    # at most
    gaps = _spacing(frames, flags)[1:]
    assert gaps.size >= 3
    assert np.all(gaps >= cfg.keyframes.max_dt - 1e-9) and np.all(gaps <= cfg.keyframes.max_dt + PERIOD + 1e-9), gaps


def test_real_parallax_makes_keyframes_before_max_dt(sideways_stream):
    s, cfg = sideways_stream, SmootherConfig()
    frames = s.frames[1:]
    sm = smoother_at_truth(s, cfg)
    flags = _feed(sm, frames)
    assert sm.stats["resets"] == 0
    rows = _oracle(s, cfg, frames, flags)
    _check_oracle(rows)
    judged = [r for r in rows if r[4] is not None and cfg.keyframes.min_dt <= r[1] < cfg.keyframes.max_dt]
    # both sides of the threshold were judged: small parallax refused, about 2 deg accepted (measured 1.75-1.83)
    assert sum(1 for r in judged if not r[4]) >= 5
    assert sum(1 for r in judged if r[4] and r[2] <= 2.5) >= 2, rows
    # every keyframe after the first comes from the parallax, before keyframes.max_dt (measured 0.2-0.25 s apart)
    gaps = _spacing(frames, flags)[1:]
    assert gaps.size >= 6 and np.all(gaps < cfg.keyframes.max_dt), gaps


@pytest.mark.parametrize("parallax_deg, below, above", [(1.5, 1.0, 2.0), (2.5, 1.9, 3.1)])
def test_about_two_degrees_of_parallax_is_a_keyframe(sideways_stream, parallax_deg, below, above):
    """After the keyframe at 0.1 s, the frame whose true parallax is nearest ``below`` is not a keyframe and
    then the one nearest ``above`` is, both before keyframes.max_dt (measured: 1.14 and 1.92 deg at 0.25 and 0.35 s;
    1.92 and 3.13 deg at 0.35 and 0.5 s)."""
    s = sideways_stream
    cfg = SmootherConfig(keyframes=KeyframeConfig(parallax_deg=parallax_deg))
    sm = smoother_at_truth(s, cfg)
    f = s.frames
    assert _feed(sm, f[1:3]) == [False, True]
    later = [g for g in f[3:] if cfg.keyframes.min_dt + 1e-6 <= g.t - f[2].t < cfg.keyframes.max_dt]
    par = np.array([_true_parallax(s, f[2], g)[0] for g in later])
    lo, hi = int(np.argmin(np.abs(par - below))), int(np.argmin(np.abs(par - above)))
    assert lo < hi and par[lo] <= (1 - BAND) * parallax_deg and par[hi] >= (1 + BAND) * parallax_deg, par
    assert min(_true_parallax(s, f[2], later[i])[1] for i in (lo, hi)) >= cfg.keyframes.track_ratio
    assert _feed(sm, [later[lo], later[hi]]) == [False, True]


def test_track_ratio_and_min_dt(rotation_stream):
    """Pure rotation (no parallax): a frame that keeps too few of the last keyframe's tracks is a keyframe,
    one that keeps enough is not, and neither rule acts before keyframes.min_dt."""
    s, cfg = rotation_stream, SmootherConfig()
    sm = smoother_at_truth(s, cfg)
    f = s.frames
    assert _feed(sm, f[1:3]) == [False, True]       # 0.05 s: too early; 0.1 s: the first keyframe (no tracks)
    ids0 = np.array(sorted(_cam0(f[2])))

    def keep_share(frame, share):
        """``frame`` with only ``share`` of the keyframe's camera-0 features (its new features kept)."""
        seen = ids0[np.isin(ids0, frame.point_id)]
        m = ~np.isin(frame.point_id, seen[int(round(share * ids0.size)):])
        return Frame(frame.t, frame.cam[m], frame.point_id[m], frame.xy[m], frame.t_obs[m])

    # 0.15 s (before keyframes.min_dt): every old track gone is still not a keyframe
    assert _feed(sm, [keep_share(f[3], 0.0)]) == [False]
    # 0.2 s: 75 % kept (>= keyframes.track_ratio 0.6) is not one; 0.25 s: 45 % kept is
    a, b = keep_share(f[4], 0.75), keep_share(f[5], 0.45)
    assert _true_parallax(s, f[2], a)[1] == pytest.approx(0.75, abs=0.02)
    assert _true_parallax(s, f[2], b)[1] == pytest.approx(0.45, abs=0.02)
    assert _feed(sm, [a, b]) == [False, True]
    assert sm.stats["resets"] == 0


def test_keyframe_count_and_spacing_on_a_walking_stream(walking_stream):
    s = walking_stream
    cfg = SmootherConfig(pixel_sigma=0.5)
    frames = s.frames[1:]
    sm = smoother_at_truth(s, cfg)
    flags = _feed(sm, frames)
    assert sm.stats["resets"] == 0 and sm.stats["keyframes"] == sum(flags)
    duration = frames[-1].t
    gaps = _spacing(frames, flags)
    # what the rules imply: at most one keyframe per keyframes.min_dt, at least one per keyframes.max_dt (plus a frame)
    assert sum(flags) <= duration / cfg.keyframes.min_dt + 1
    assert sum(flags) >= duration / (cfg.keyframes.max_dt + PERIOD)
    assert np.all(gaps >= cfg.keyframes.min_dt - 1e-9) and np.all(gaps <= cfg.keyframes.max_dt + PERIOD + 1e-9), gaps
    # walking at 1 m/s gives less than keyframes.parallax_deg within keyframes.max_dt (measured up to 1.14 deg):
    # the oracle judges every frame, and the count is the keyframes.max_dt one (measured 8 keyframes in 4 s,
    # 0.5 s apart)
    rows = _oracle(s, cfg, frames, flags)
    _check_oracle(rows)
    assert sum(1 for r in rows if r[4] is None) <= 2
    assert sum(flags) <= duration / cfg.keyframes.max_dt + 1


def test_keyframe_thresholds_come_from_the_config(walking_stream):
    """The same walking stream with keyframes.max_dt 0.3 s: keyframes 0.3 s apart, or one frame later where the
    frame times fall a rounding error short of it (parallax stays below 1.5 deg)."""
    s = walking_stream
    cfg = SmootherConfig(pixel_sigma=0.5, keyframes=KeyframeConfig(max_dt=0.3))
    frames = s.frames[1:41]
    sm = smoother_at_truth(s, cfg)
    flags = _feed(sm, frames)
    _check_oracle(_oracle(s, cfg, frames, flags))
    gaps = _spacing(frames, flags)[1:]
    assert gaps.size >= 5 and np.all(gaps >= 0.3 - 1e-9) and np.all(gaps <= 0.3 + PERIOD + 1e-9), gaps
