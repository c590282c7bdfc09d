"""Synthetic tracks over the real EuRoC V1_02 IMU: geometry, consistency with the IMU, p2o sanity.

Bounds are measured values with a margin of ~2.5x (seed 7, 0.5 px noise, 1.5 s
stereo windows at t0 = 5, 10, ..., 35 s): with the ground-truth gyro bias
(accelerometer bias subtracted) the velocity error was at most 6.3 cm/s (median
3.2) and the gravity error at most 0.58 deg (median 0.21); without the gyro bias
the velocity error was >= 16x larger (median 54 cm/s) and the gravity error
1.9-6.9 deg (median 3.6).
"""


import numpy as np
import pytest

from conftest import EUROC_V102
from visfm_gtsam import InputError, solve_p2o
from visfm_gtsam.io import read_euroc
from visfm_gtsam.kinematics import ImuKinematics
from visfm_gtsam.lie import so3_log
from visfm_gtsam.metrics import gravity_error_deg
from visfm_gtsam.sim import euroc_frame_times, euroc_window

EUROC = EUROC_V102
T0S = (5.01, 10.01, 15.01, 20.01, 25.01, 30.01, 35.01)  # on the 40 Hz ground-truth grid


@pytest.fixture(scope="module")
def data():
    return read_euroc(EUROC)


def test_frame_times(data):
    ft = euroc_frame_times(data, 5.01, 5, stride=2)
    assert np.allclose(np.diff(ft), 0.1) and ft[0] == 5.01
    with pytest.raises(InputError, match="n_frames"):
        euroc_frame_times(data, 5.01, 1)


def test_noise_free_tracks_are_exact_projections(data):
    ew = euroc_window(data, 12.01, 21, rng=np.random.default_rng(0))
    w, tr = ew.window, ew.truth
    o = w.obs
    assert len(w.rig) == 2 and set(np.unique(o.cam)) == {0, 1}
    assert w.t0 == tr.t0 == tr.frame_times[0] and np.allclose(np.diff(tr.frame_times), 0.05)
    fi = np.searchsorted(tr.frame_times, o.frame_t)
    assert np.array_equal(tr.frame_times[fi], o.frame_t)
    R_c = w.rig.R_imu_cam[o.cam]
    p_c = w.rig.p_imu_cam[o.cam]
    P = tr.points[np.searchsorted(tr.point_ids, o.point_id)]
    X_b = np.einsum("nji,nj->ni", tr.R_frames[fi], P - tr.p_frames[fi])
    X_c = np.einsum("nji,nj->ni", R_c, X_b - p_c)
    assert np.all(X_c[:, 2] > 0.2)
    assert np.abs(X_c[:, :2] / X_c[:, 2:] - o.xy).max() < 1e-9
    # RCS conventions: identity pose at t0, gravity down with |g| = 9.81
    assert np.allclose(tr.R_frames[0], np.eye(3)) and np.allclose(tr.p_frames[0], 0)
    assert np.linalg.norm(tr.g0) == pytest.approx(9.81)
    assert np.allclose(tr.R_w_rcs @ tr.g0, [0, 0, -9.81])
    # depths 1-8 m in the anchor frames; other frames see them after the motion in between
    assert 2.0 < np.median(X_c[:, 2]) < 7.0 and X_c[:, 2].max() < 12.0  # 4.8 and 10.1 measured
    ids, counts = np.unique(o.point_id, return_counts=True)
    assert ids.size > 150 and counts.min() >= 2


def test_seeded_and_noisy(data):
    a = euroc_window(data, 12.01, 11, rng=np.random.default_rng(3), sigma_px=0.5)
    b = euroc_window(data, 12.01, 11, rng=np.random.default_rng(3), sigma_px=0.5)
    c = euroc_window(data, 12.01, 11, rng=np.random.default_rng(3))
    assert np.array_equal(a.window.obs.xy, b.window.obs.xy)
    # same scene, noisy pixels: the normalized error is ~sigma / f
    oa, oc = a.window.obs, c.window.obs
    def key(o):
        return o.point_id * 10_000_000 + o.cam * 1_000_000 + np.round(o.t * 1000).astype(int)

    common, ia, ic = np.intersect1d(key(oa), key(oc), return_indices=True)
    assert common.size > 0.95 * len(oc)
    rms_px = np.sqrt(np.mean((oa.xy[ia] - oc.xy[ic]) ** 2)) * data.rig[0].K[0, 0]
    assert 0.45 < rms_px < 0.8  # 0.63: undistortion stretches the border
    mono = euroc_window(data, 12.01, 11, rng=np.random.default_rng(3), cameras=(1,))
    assert len(mono.window.rig) == 1 and np.all(mono.window.obs.cam == 0)
    assert np.array_equal(mono.window.rig[0].K, data.rig[1].K)


def test_window_outside_ground_truth(data):
    with pytest.raises(InputError, match="ground truth"):
        euroc_window(data, 0.2, 11, rng=np.random.default_rng(0))  # ground truth starts at 1.01 s
    with pytest.raises(InputError, match="ground truth"):
        euroc_window(data, 39.5, 21, rng=np.random.default_rng(0))


def test_real_imu_matches_ground_truth(data):
    """Dead-reckoning the real IMU from the true state with the true biases follows the ground truth."""
    for t0 in (5.01, 25.01):
        ew = euroc_window(data, t0, 31, rng=np.random.default_rng(0))
        w, tr = ew.window, ew.truth
        for bg, rot_bound in ((tr.gyro_bias, 0.3), (None, None)):
            k = ImuKinematics(w.imu, w.t0, tr.frame_times[-1], gyro_bias=bg).at(tr.frame_times)
            rot = np.degrees(np.linalg.norm(so3_log(np.einsum("nji,njk->nik", k.R, tr.R_frames)), axis=1))
            if bg is None:
                assert rot.max() > 5.0  # ~0.076 rad/s about z over 1.5 s
                continue
            assert rot.max() < rot_bound  # 0.08-0.23 deg measured
            dt = k.dt[:, None]
            p = dt * tr.v0 + 0.5 * dt ** 2 * tr.g0 + k.S - np.einsum("nij,j->ni", k.B, tr.acc_bias)
            assert np.linalg.norm(p - tr.p_frames, axis=1).max() < 0.1  # 2-6 cm measured


@pytest.fixture(scope="module")
def solved(data):
    rows = []
    for t0 in T0S:
        ew = euroc_window(data, t0, 31, rng=np.random.default_rng(7), sigma_px=0.5, subtract_acc_bias=True)
        w, tr = ew.window, ew.truth
        with_bg = solve_p2o(w, gyro_bias=tr.gyro_bias)
        without = solve_p2o(w)
        rows.append(dict(ok=(with_bg.ok, without.ok),
                         dv=np.linalg.norm(with_bg.v0 - tr.v0), dg=gravity_error_deg(with_bg.g0, tr.g0),
                         dv0=np.linalg.norm(without.v0 - tr.v0), dg0=gravity_error_deg(without.g0, tr.g0)))
    return rows


def test_p2o_with_true_gyro_bias(solved):
    dv = np.array([r["dv"] for r in solved])
    dg = np.array([r["dg"] for r in solved])
    assert all(r["ok"][0] for r in solved)
    assert dv.max() < 0.15 and np.median(dv) < 0.075   # m/s; measured 0.063 and 0.032
    assert dg.max() < 1.4 and np.median(dg) < 0.5      # deg; measured 0.58 and 0.21


def test_p2o_without_gyro_bias_is_markedly_worse(solved):
    dv = np.array([r["dv"] for r in solved])
    dv0 = np.array([r["dv0"] for r in solved])
    dg0 = np.array([r["dg0"] for r in solved])
    assert np.all(dv0 > 6 * dv) and np.median(dv0) > 0.25   # measured: >= 16.6x, median 0.54 m/s
    assert dg0.min() > 0.8 and np.median(dg0) > 1.5         # measured: 1.88 deg, median 3.65


def test_acc_bias_left_in_tilts_gravity(data):
    """Without subtracting it, the ~0.14 m/s^2 accelerometer bias across gravity tilts g0 by ~0.8 deg."""
    dg, dg_corr = [], []
    for t0 in T0S[::2]:
        for sub, out in ((False, dg), (True, dg_corr)):
            ew = euroc_window(data, t0, 31, rng=np.random.default_rng(7), subtract_acc_bias=sub)
            r = solve_p2o(ew.window, gyro_bias=ew.truth.gyro_bias)
            out.append(gravity_error_deg(r.g0, ew.truth.g0))
        assert np.linalg.norm(ew.truth.acc_bias) == 0.0
    # measured medians 0.79 deg (bias left in) and 0.19 deg (subtracted)
    assert 0.35 < np.median(dg) < 1.8 and np.median(dg_corr) < 0.5 < np.median(dg)
