"""Every quality gate: triggered by a scene built for it, not triggered by its near miss, at its threshold.

Two kinds of check per gate:

* scene: a window constructed to fail exactly that gate gets its status with the default gates, and a
  near miss of the same construction (the same defect, smaller) comes back OK;
* threshold: on a fixed window, the gate alone (every other gate off, ``NO_GATES``) passes with its
  threshold 20 % on the safe side of the measured diagnostic and fails 20 % on the other side -- so a
  gate that compares the wrong way, reads the wrong diagnostic or is switched off is caught.
"""

import dataclasses

import numpy as np
import pytest

from visfm_gtsam import DEFAULT_GATES, NO_GATES, ImuData, Observations, Status, solve_o2o, solve_p2o
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.degenerate import degenerate_scene
from visfm_gtsam.sim.scene import project_points

from conftest import make_sequence

SOLVERS = [solve_p2o, solve_o2o]
NOISY_IMU = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_bias=(0.003, -0.002, 0.004))


@pytest.fixture(scope="module")
def clean_stereo():
    """A good stereo walking window, noise-free 800 Hz IMU, 0.3 px."""
    return make_sequence(seed=5).window(30, 5, 3, rng=np.random.default_rng(2), sigma_px=0.3)


def with_points_behind(sw, n_points, rng):
    """The window plus ``n_points`` tracks of points *behind* every camera, through the pinhole model.

    A point with camera depth z < 0 still has normalized coordinates X/z, Y/z; the line of each such
    observation passes through the point, so the solution stays exact and those depths come out negative.
    """
    w = sw.window
    traj = sw.traj
    rig = w.rig
    ft = w.frame_times
    t_mid = ft[len(ft) // 2]
    R_wb = traj.rotation(t_mid)[0]
    cam0 = rig[0]
    c_w = traj.position(t_mid)[0] + R_wb @ cam0.p_imu_cam
    axis = R_wb @ cam0.R_imu_cam                      # camera axes in the world
    local = np.column_stack([rng.uniform(-2, 2, n_points), rng.uniform(-1.5, 1.5, n_points),
                             -rng.uniform(4.0, 8.0, n_points)])
    P_w = c_w + local @ axis.T
    rows = []
    for f in ft:
        for ci, cam in enumerate(rig.cameras):
            uv, z = project_points(traj, cam, P_w, np.full(n_points, f))
            xy = (uv - cam.K[:2, 2]) / np.diag(cam.K)[:2]
            vis = z < -1.0
            ids = 1_000_000 + np.flatnonzero(vis)
            rows.append((np.full(ids.size, f), np.full(ids.size, ci), ids, xy[vis]))
    t, cam, pid, xy = (np.concatenate(x) for x in zip(*rows))
    o = w.obs
    obs = Observations(np.r_[o.t, t], np.r_[o.cam, cam], np.r_[o.point_id, pid], np.r_[o.xy, xy], np.r_[o.frame_t, t])
    return w.with_obs(obs), pid.size / len(obs)


def with_acc_scale(w, scale):
    imu = w.imu
    return dataclasses.replace(w, imu=ImuData(imu.t, imu.gyro, imu.acc * scale))


# ----------------------------------------------------------------------------- scenes


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_cheirality_scene_and_near_miss(clean_stereo, solver):
    bad, share_bad = with_points_behind(clean_stereo, 14, np.random.default_rng(1))
    near, share_near = with_points_behind(clean_stereo, 3, np.random.default_rng(1))
    assert 0.09 < share_bad < 0.15 and 0.015 < share_near < 0.04   # 0.129 and 0.031 measured
    res = solver(bad)
    assert res.status is Status.CHEIRALITY, res.reason
    assert "negative depths" in res.reason and not res.ok
    assert res.diagnostics.cheirality == pytest.approx(1 - share_bad, abs=0.01)
    ok = solver(near)
    assert ok.ok, ok.reason
    assert ok.diagnostics.cheirality == pytest.approx(1 - share_near, abs=0.01)


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_gravity_mismatch_scene_and_near_miss(clean_stereo, solver):
    """An accelerometer scale error of 30 % (a broken calibration) against 3 %."""
    w = clean_stereo.window
    res = solver(with_acc_scale(w, 1.3))
    assert res.status is Status.GRAVITY_MISMATCH, res.reason
    dev = abs(np.linalg.norm(res.diagnostics.gravity_unconstrained) - 9.81) / 9.81
    assert dev > 0.2, dev                      # 0.36 measured (p2o and o2o)
    assert "deviates" in res.reason
    ok = solver(with_acc_scale(w, 1.03))
    assert ok.ok, ok.reason
    dev_ok = abs(np.linalg.norm(ok.diagnostics.gravity_unconstrained) - 9.81) / 9.81
    assert 0.02 < dev_ok < 0.07, dev_ok         # 0.043-0.044 measured
    # without the constraint there is nothing to compare with: no gravity gate
    assert solver(with_acc_scale(w, 1.3), gravity=None).status is not Status.GRAVITY_MISMATCH


@pytest.mark.parametrize("name, stereo, acc_bias, status, near", [
    ("static", False, False, Status.STATIC, ("walking", False, False)),
    ("constant_velocity", False, False, Status.LOW_ACCELERATION, ("constant_velocity", True, False)),
    ("pure_rotation", False, False, Status.LOW_PARALLAX, ("pure_rotation", True, False)),
    ("planar", True, True, Status.LOW_ROTATION, ("planar", True, False)),
    ("few_points", True, False, Status.TOO_FEW_POINTS, ("walking", True, False)),
    ("few_frames", True, False, Status.TOO_FEW_FRAMES, ("walking", True, False)),
    ("same_bearing", False, False, Status.ILL_CONDITIONED, ("walking", False, False)),
], ids=lambda x: x if isinstance(x, str) else None)
def test_named_scene_and_near_miss(name, stereo, acc_bias, status, near):
    """Each degenerate scene fails its gate; the closest solvable scene (other rig or model) passes.

    (A single camera's 5-frame walking window at 0.3 px is noise-limited in scale -- see gates.py -- so
    its near miss is noise-free.)
    """
    sw = degenerate_scene(name, stereo=stereo, rng=np.random.default_rng(4))
    n_name, n_stereo, n_bias = near
    sw_near = degenerate_scene(n_name, stereo=n_stereo, rng=np.random.default_rng(4),
                               sigma_px=0.3 if n_stereo else 0.0)
    for solver in SOLVERS:
        res = solver(sw.window, acc_bias=acc_bias)
        assert res.status is status, (solver.__name__, res.status, res.reason)
        ok = solver(sw_near.window, acc_bias=n_bias)
        assert ok.ok, (solver.__name__, n_name, ok.reason)


def test_mono_scale_gate_does_not_apply_to_a_baseline():
    """LOW_ACCELERATION is a single-camera verdict: the same motion with a stereo rig is solvable."""
    mono = degenerate_scene("constant_velocity", stereo=False, rng=np.random.default_rng(4))
    stereo = degenerate_scene("constant_velocity", stereo=True, rng=np.random.default_rng(4))
    strict = dataclasses.replace(NO_GATES, min_acc_excitation=10.0)
    assert solve_p2o(mono.window, gates=strict).status is Status.LOW_ACCELERATION
    assert solve_p2o(stereo.window, gates=strict).ok


# ------------------------------------------------------------------------- thresholds


def _measured(res, field):
    d = res.diagnostics
    if field == "max_acc_bias":
        return float(np.linalg.norm(res.acc_bias))
    if field == "max_gravity_deviation":
        return abs(np.linalg.norm(d.gravity_unconstrained) - 9.81) / 9.81
    return {"min_points": d.n_points, "min_frames": d.n_frames, "min_parallax_deg": d.parallax_deg,
            "min_acc_excitation": d.acc_excitation, "min_rotation_deg": d.rotation_deg,
            "min_rotation_axes_deg": d.rotation_axes_deg, "max_cond": d.cond, "max_cond_biased": d.cond,
            "min_cheirality": d.cheirality}[field]


# field, scene (name, stereo, acc_bias, gravity), status when the threshold is on the failing side
THRESHOLDS = [
    ("min_points", ("walking", True, False, 9.81), Status.TOO_FEW_POINTS),
    ("min_frames", ("walking", True, False, 9.81), Status.TOO_FEW_FRAMES),
    ("min_parallax_deg", ("walking", False, False, 9.81), Status.LOW_PARALLAX),
    ("min_acc_excitation", ("walking", False, False, 9.81), Status.LOW_ACCELERATION),
    ("min_rotation_deg", ("walking", True, True, 9.81), Status.LOW_ROTATION),
    ("min_rotation_axes_deg", ("walking", True, True, None), Status.LOW_ROTATION),
    ("max_cond", ("walking", True, False, 9.81), Status.ILL_CONDITIONED),
    ("max_cond_biased", ("walking", True, True, 9.81), Status.ILL_CONDITIONED),
    ("max_acc_bias", ("walking", True, True, 9.81), Status.ILL_CONDITIONED),
    ("max_gravity_deviation", ("walking", True, False, 9.81), Status.GRAVITY_MISMATCH),
]


@pytest.mark.parametrize("field, scene, status", THRESHOLDS, ids=[t[0] for t in THRESHOLDS])
@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_gate_alone_flips_at_its_threshold(field, scene, status, solver):
    name, stereo, acc_bias, gravity = scene
    sw = degenerate_scene(name, stereo=stereo, rng=np.random.default_rng(6), sigma_px=0.5)
    base = solver(sw.window, acc_bias=acc_bias, gravity=gravity, gates=NO_GATES)
    assert base.ok, base.reason
    x = _measured(base, field)
    assert np.isfinite(x) and x > 0, (field, x)
    if isinstance(x, (int, np.integer)):
        passing, failing = int(x), int(x) + 1
    elif field.startswith("min_"):
        passing, failing = 0.8 * x, 1.2 * x
    else:
        passing, failing = 1.2 * x, 0.8 * x
    res_pass = solver(sw.window, acc_bias=acc_bias, gravity=gravity,
                      gates=dataclasses.replace(NO_GATES, **{field: passing}))
    res_fail = solver(sw.window, acc_bias=acc_bias, gravity=gravity,
                      gates=dataclasses.replace(NO_GATES, **{field: failing}))
    assert res_pass.ok, (field, passing, res_pass.reason)
    assert res_fail.status is status, (field, failing, res_fail.status, res_fail.reason)
    assert not res_fail.ok and res_fail.reason


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_cheirality_threshold(clean_stereo, solver):
    bad, share = with_points_behind(clean_stereo, 8, np.random.default_rng(3))
    c = solver(bad, gates=NO_GATES).diagnostics.cheirality
    assert c == pytest.approx(1 - share, abs=0.01)
    assert solver(bad, gates=dataclasses.replace(NO_GATES, min_cheirality=c - 0.02)).ok
    assert solver(bad, gates=dataclasses.replace(NO_GATES, min_cheirality=c + 0.02)).status is Status.CHEIRALITY


def test_static_threshold():
    """STATIC needs rotation below static_max_rotation_deg: the noisy-IMU static scene rotates ~0.1-0.2 deg."""
    sw = degenerate_scene("static", stereo=False, rng=np.random.default_rng(1), imu_noise=NOISY_IMU)
    res = solve_p2o(sw.window)
    assert res.status is Status.STATIC, res.reason
    r = res.diagnostics.rotation_deg
    assert 0.02 < r < 0.5, r
    tight = solve_p2o(sw.window, gates=dataclasses.replace(DEFAULT_GATES, static_max_rotation_deg=0.8 * r))
    assert tight.status is not Status.STATIC and not tight.ok   # still unobservable: another gate names why
    assert "at rest" not in tight.reason
