"""Sensor truth on rendered images: unsynchronised clocks and consumer-grade IMUs.

One rendered folder (6 s of walking, half-resolution EuRoC-like stereo, 200 Hz IMU with EuRoC-like
noise and biases, seed 3) and its IMU variants (:func:`visfm_gtsam.sim.variants.imu_variant`): the
same images, the IMU re-sampled with the clock running ``time_offset`` ahead of the cameras'
(``t_imu = t_cam + time_offset``, stated nowhere) or ten times noisier.  ``visfm init`` and ``visfm
vio`` must find the offset and keep their accuracy; the stated IMU noise must reach the estimate.

Everything runs with the default configuration, whose offset search models the accelerometer bias
(``init.time_offset.acc_bias``): without it the search absorbed the unmodelled bias (0.12 m/s^2
here) and missed the offset by 3-5 ms, far outside its own std (0.2-0.3 ms).  A constant-velocity
rendered folder covers the case where no offset can be observed.  The values written beside the
assertions were measured with ``--set init.acc_bias=true`` (the closed form with b_a as well; numpy
and numba agree); the bounds hold with the defaults, which these tests run.
"""

import contextlib
import io
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from visfm_gtsam.cli import main
from visfm_gtsam.errors import InputError
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.tum import read_tum
from visfm_gtsam.metrics import ate_rmse, gravity_error_deg, velocity_error
from visfm_gtsam.sim.rendered import euroc_like_rig, load_sequence, render_sequence
from visfm_gtsam.sim.trajectory import constant_velocity_trajectory
from visfm_gtsam.sim.variants import imu_variant, read_variant

#: The window start of every init check, s: its 21-frame window (1.5-4.5 s) stays inside the data.
T0 = 1.5
#: The configuration of the time-offset checks (module docstring).
ACC_BIAS = ()  # the defaults (the closed form without b_a; the offset search with it)
OFFSETS_MS = (0, 5, -5, 15, -15, 30, -30)
#: Measured at T0 (ACC_BIAS): time_offset - truth, ms; velocity error %; gravity error deg.  The
#: synchronised estimate (about -0.35 ms too) is within its significance test, so the prior 0 is kept.
MEASURED = {0: (0.0, 1.54, 0.226), 5: (-0.34, 1.53, 0.216), -5: (-0.35, 1.52, 0.227),
            15: (-0.37, 1.53, 0.217), -15: (-0.36, 1.50, 0.215), 30: (-0.34, 1.55, 0.220),
            -30: (-0.31, 1.49, 0.214)}
#: Absolute floors of the init error bounds: ~2x LM's own marginal std at T0 (velocity_std 0.0091 m/s,
#: ~0.7 % of the speed; tilt_std_deg 0.105 deg), below which a difference is noise.
FLOOR_V_PCT = 2.0
FLOOR_G_DEG = 0.2


def _visfm(*argv) -> tuple[int, str]:
    """``visfm ARGV`` in this process; (exit code, stdout)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([str(a) for a in argv])
    return rc, buf.getvalue()


def _init(folder, t0=T0, *extra) -> dict:
    rc, out = _visfm("init", folder, "--t0", t0, "--json", *extra)
    assert rc == 0
    return json.loads(out.strip().splitlines()[-1])


def _errors(folder, r) -> tuple[float, float]:
    """(velocity error % of the speed, gravity direction error deg) of an init answer against the folder's
    ground truth at the window's t0 (IMU clock), both in the IMU frame at t0."""
    s = read_euroc(folder).ground_truth.at(np.array([r["t0"]]))
    R = s.R_w[0]
    return (100.0 * velocity_error(np.array(r["v0_imu"]), R.T @ s.v_w[0]),
            gravity_error_deg(np.array(r["g0_imu"]), R.T @ np.array([0.0, 0.0, -9.81])))


def _ate(folder, traj):
    d = read_euroc(folder)
    tum = read_tum(traj)
    t = tum.t - d.t0_abs
    ok = (t >= d.ground_truth.t_start) & (t <= d.ground_truth.t_end)
    return ate_rmse(tum.p_w[ok], d.ground_truth.at(t[ok]).p_w)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """6 s of room walking (~1.3 m/s, 1.7 Hz steps, head motion), 376 x 240 stereo, seed 3."""
    root = tmp_path_factory.mktemp("sensor_truth")
    return render_sequence(root / "walk", motion="walking", duration=6.0, seed=3, rig=euroc_like_rig(scale=0.5))


@pytest.fixture(scope="module")
def variant(source, tmp_path_factory):
    """variant(name, **imu_variant options) -> folder, made once per module."""
    root = tmp_path_factory.mktemp("variants")
    made = {}

    def make(name, **kw):
        if name not in made:
            made[name] = imu_variant(source, root / name, **kw)
        return made[name]

    return make


def _offset_folder(variant, ms):
    return variant(f"offset{ms:+d}", time_offset=ms * 1e-3)


@pytest.fixture(scope="module")
def synchronised(variant):
    """The init answer and its errors on the synchronised variant (= the source's IMU), ACC_BIAS."""
    folder = _offset_folder(variant, 0)
    r = _init(folder, T0, *ACC_BIAS)
    return r, _errors(folder, r)


# ----------------------------------------------------------------------------- the variant itself

def test_the_default_variant_is_the_source(source, variant):
    """Same seed, noise scale 1, no offset: every file the readers consume is the source's, byte for byte."""
    folder = variant("same")
    for rel in ("imu0/data.csv", "imu0/sensor.yaml", "state_groundtruth_estimate0/data.csv", "cam0/data.csv",
                "cam1/sensor.yaml"):
        assert (folder / "mav0" / rel).read_bytes() == (source / "mav0" / rel).read_bytes(), rel
    assert (folder / "mav0" / "cam0" / "data").resolve() == (source / "mav0" / "cam0" / "data").resolve()


def test_an_offset_moves_the_imu_clock_and_nothing_states_it(source, variant):
    off = 0.015
    folder = variant("noisefree+15", time_offset=off, noise_scale=0.0)
    d, s = read_euroc(folder), read_euroc(source)
    traj = load_sequence(source, rig=s.rig).traj
    assert d.t0_ns == s.t0_ns and np.array_equal(d.imu.t, s.imu.t)  # the source's stamps
    t_true = d.imu.t - off  # the sample stamped t on the IMU clock measures true time t - offset
    gt = d.ground_truth
    assert np.array_equal(gt.t, d.imu.t)
    assert np.abs(d.imu.acc - gt.acc_bias - traj.specific_force(t_true)).max() < 1e-12
    assert np.abs(d.imu.gyro - gt.gyro_bias - traj.omega_body(t_true)).max() < 1e-12
    assert np.abs(gt.p_w - traj.position(t_true)).max() < 1e-12  # ground truth on the IMU clock
    assert np.array_equal(d.camera_times[0], s.camera_times[0])  # images on the camera clock, unchanged
    for f in (folder / "mav0").rglob("*.yaml"):
        assert "timeshift" not in f.read_text(), f
    assert (folder / "mav0" / "cam0" / "sensor.yaml").read_bytes() == (source / "mav0" / "cam0" /
                                                                       "sensor.yaml").read_bytes()
    v = read_variant(folder)
    assert v.time_offset == off and v.noise_scale == 0.0 and v.truth_error < 1e-9


def test_noise_scales_linearly_with_the_same_draws(variant):
    """Same seed: measured - (noise-free measurement) is exactly noise_scale times the source's."""
    z, one, ten = (read_euroc(variant(n, noise_scale=k)) for n, k in (("x0", 0.0), ("x1", 1.0), ("x10", 10.0)))
    for field in ("acc", "gyro"):
        e1 = getattr(one.imu, field) - getattr(z.imu, field)
        e10 = getattr(ten.imu, field) - getattr(z.imu, field)
        assert np.abs(e10 - 10.0 * e1).max() < 1e-9 * max(1.0, np.abs(e10).max())
        assert np.abs(e1).max() > 0
    db1 = one.ground_truth.acc_bias - z.ground_truth.acc_bias
    db10 = ten.ground_truth.acc_bias - z.ground_truth.acc_bias
    assert np.allclose(db10, 10.0 * db1, atol=1e-12)  # the random walk scales, the initial bias stays
    assert np.allclose(z.ground_truth.acc_bias, [-0.02, 0.12, 0.08])
    assert ten.imu_noise.acc_noise_density == pytest.approx(0.02) and ten.imu_noise.source == "calibration"
    wrong = read_euroc(variant("x10_euroc", noise_scale=10.0, state_noise=False))
    assert wrong.imu_noise.acc_noise_density == pytest.approx(0.002)
    assert np.array_equal(wrong.imu.acc, ten.imu.acc)  # the same IMU, another stated noise


def test_caller_mistakes_name_the_field(source, variant, tmp_path):
    cases = [(dict(src=tmp_path, dst=tmp_path / "a"), "src"),
             (dict(src=source, dst=source), "dst"),
             (dict(src=source, dst=variant("same")), "dst"),  # exists, no overwrite
             (dict(src=source, dst=tmp_path / "b", noise_scale=-1.0), "noise_scale"),
             (dict(src=source, dst=tmp_path / "c", time_offset=2.0), "time_offset"),
             (dict(src=source, dst=tmp_path / "d", link="copy!"), "link"),
             (dict(src=source, dst=tmp_path / "e", motion=constant_velocity_trajectory()), "motion")]
    for kw, field in cases:
        with pytest.raises(InputError) as exc:
            imu_variant(kw.pop("src"), kw.pop("dst"), **kw)
        assert exc.value.field == field, (kw, str(exc.value))


def test_the_script_writes_a_variant(source, tmp_path):
    dst = tmp_path / "v"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "imu_variant.py"), str(source), str(dst),
                        "--time-offset", "0.005", "--noise-scale", "2", "--wrong-noise", "--link", "hardlink"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    v = read_variant(dst)
    assert (v.time_offset, v.noise_scale, v.state_noise, v.link) == (0.005, 2.0, False, "hardlink")
    assert not (dst / "mav0" / "cam0" / "data").is_symlink()
    assert len(list((dst / "mav0" / "cam0" / "data").iterdir())) == 121
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "imu_variant.py"), str(source), str(dst)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "dst" in r.stderr  # exists, no --overwrite


# ----------------------------------------------------------------------------- visfm init on the variants

@pytest.mark.parametrize("ms", OFFSETS_MS)
def test_init_finds_the_time_offset_and_keeps_its_accuracy(variant, synchronised, ms):
    folder = _offset_folder(variant, ms)
    r = _init(folder, T0, *ACC_BIAS) if ms else synchronised[0]
    assert r["status"] == "ok"
    err_ms = 1e3 * (r["time_offset"] - ms * 1e-3)
    assert abs(err_ms) <= 1.0  # ms; measured MEASURED[ms][0] (-0.37 .. 0 ms)
    if ms:
        assert r["time_offset_source"] == "estimated"
        assert r["time_offset_std"] < 1e-3  # s; measured 0.144 ms
        assert r["t0"] == pytest.approx(T0 + r["time_offset"], abs=1e-9)  # the window's t0 on the IMU clock
    v_err, g_err = _errors(folder, r)
    v_sync, g_sync = synchronised[1]
    assert v_err <= max(1.5 * v_sync, FLOOR_V_PCT)  # %; measured MEASURED[ms][1] (sync 1.54 %)
    assert g_err <= max(1.5 * g_sync, FLOOR_G_DEG)  # deg; measured MEASURED[ms][2] (sync 0.226 deg)


def test_default_init_finds_no_offset_on_the_synchronised_folder(variant):
    """The default configuration searches the offset with the accelerometer bias modelled
    (init.time_offset.acc_bias): without it the search absorbed the unmodelled bias (-4.75 ms at
    17 sigma on this folder)."""
    r = _init(_offset_folder(variant, 0), T0, "--no-refine")  # the offset is decided before LM
    assert abs(r["time_offset"]) <= 1e-3


def test_the_stated_imu_noise_reaches_the_estimate(variant):
    """Consumer grade (10x EuRoC's noise): its noise stated in sensor.yaml, or EuRoC's stated instead.

    With the graph's configured noise only (``init.refine.noise_passes=0``) the stated noise decides
    the answer.  Measured over t0 = 0.5, 1, 1.5, 2, 2.5 s (ACC_BIAS), stated vs EuRoC's noise stated:
    velocity error 1.44/1.69/1.22/0.65/0.53 % vs 1.25/2.16/3.02/1.82/3.11 %, gravity
    0.149/0.157/0.038/0.180/0.192 vs 0.062/0.223/0.371/0.372/0.471 deg: the stated noise is closer in 4
    of 5 windows (not at 0.5 s, where EuRoC's noise accepts the 15-frame window its smaller claimed
    std allows).  EuRoC's noise claims a tilt std 1.7-3.6x smaller and is overconfident (gravity error
    / std 2.1-4.0 from 1 s on) where the stated one is not (0.11-0.59).  Asserted at T0, where both
    orders hold with a margin.

    With the window's noise estimated (the default, docs/consistency.md) the stated noise is the
    floor: stated, nothing is added (scale 1); EuRoC's stated, the window's IMU residuals reject it
    and the estimate scales it (measured 8.97x at T0), which brings the answer to the stated one's
    (velocity 1.17 vs 1.21 %, gravity 0.025 vs 0.024 deg) with an honest std."""
    stated, euroc = variant("consumer10", noise_scale=10.0), variant("consumer10_euroc", noise_scale=10.0,
                                                                     state_noise=False)
    fixed = ("--set", "init.refine.noise_passes=0")
    a, b = _init(stated, T0, *ACC_BIAS, *fixed), _init(euroc, T0, *ACC_BIAS, *fixed)
    (va, ga), (vb, gb) = _errors(stated, a), _errors(euroc, b)
    assert a["status"] == b["status"] == "ok"
    assert a["imu_noise_source"] == b["imu_noise_source"] == "calibration"
    assert "0.02 m/s^2" in a["imu_noise"] and "0.002 m/s^2" in b["imu_noise"]
    assert a["imu_noise_scale"] == b["imu_noise_scale"] == 1.0
    assert np.linalg.norm(np.subtract(a["v0_imu"], b["v0_imu"])) > 0.01  # m/s; measured 0.042
    assert va < vb and ga < gb  # measured 1.22 vs 3.02 %, 0.038 vs 0.371 deg
    assert ga <= a["tilt_std_deg"]  # consistent: measured 0.038 deg for a stated std of 0.334 deg
    assert gb > 2.0 * b["tilt_std_deg"]  # overconfident: measured 0.371 deg for a claimed std of 0.106 deg
    assert b["tilt_std_deg"] < 0.5 * a["tilt_std_deg"]  # measured 0.106 vs 0.334 deg

    a, b = _init(stated, T0, *ACC_BIAS), _init(euroc, T0, *ACC_BIAS)
    (va, ga), (vb, gb) = _errors(stated, a), _errors(euroc, b)
    assert a["status"] == b["status"] == "ok"
    assert a["imu_noise_scale"] == 1.0 and 4.0 <= b["imu_noise_scale"] <= 20.0, b["imu_noise_scale"]
    assert vb < 2.0 and gb < 0.1, (vb, gb)  # measured 1.21 %, 0.024 deg (0.371 deg with the noise fixed)
    assert gb <= b["tilt_std_deg"] and ga <= a["tilt_std_deg"]  # measured 0.024 / 0.305, 0.025 / 0.334 deg


def test_an_unobservable_offset_is_kept_at_the_calibration(tmp_path_factory):
    """Constant velocity and orientation: the IMU readings are constant, so a clock offset leaves no trace in
    them (the +15 ms variant's IMU file is the synchronised one's) and init must keep the calibration's 0."""
    root = tmp_path_factory.mktemp("constant_velocity")
    traj = constant_velocity_trajectory((0.4, 0.0, 0.0)).transformed(np.eye(3), np.array([-2.0, -1.0, 0.0]))
    src = render_sequence(root / "cv", motion=traj, duration=3.0, seed=4, rig=euroc_like_rig(scale=0.5),
                          tracks=False)
    folder = imu_variant(src, root / "cv+15", time_offset=0.015, motion=traj)
    assert (folder / "mav0/imu0/data.csv").read_bytes() == (src / "mav0/imu0/data.csv").read_bytes()
    r = _init(folder, 0.0, "--no-refine")  # the offset is decided before LM
    assert r["status"] == "ok"
    assert r["time_offset"] == 0.0 and r["time_offset_source"] == "calibration" and r["time_offset_std"] is None
    assert any("time offset not observable" in w for w in r["warnings"])
    # (with LM, the same window's velocity is 0.74 % off; the closed form alone, 24 %)


# ----------------------------------------------------------------------------- visfm vio

def test_vio_with_a_15_ms_offset_keeps_the_synchronised_accuracy(variant, tmp_path):
    ates = {}
    for ms in (0, 15):
        out = tmp_path / f"traj{ms}.txt"
        rc, text = _visfm("vio", _offset_folder(variant, ms), "--out", out, "--quiet", "--no-plots", *ACC_BIAS)
        assert rc == 0
        m = re.search(r"camera-IMU time offset: ([+-]\d+\.\d+) ms .*\((estimated|calibration);", text)
        assert m, text
        assert abs(float(m.group(1)) - ms) <= 1.0  # ms; measured +0.00 (calibration) and +14.6-14.8 (estimated)
        assert m.group(2) == ("estimated" if ms else "calibration")
        ates[ms] = _ate(_offset_folder(variant, ms), out)
    assert ates[15] <= 1.3 * ates[0]  # measured 0.0082 vs 0.0070 m (default configuration: 0.013 vs 0.011 m)
