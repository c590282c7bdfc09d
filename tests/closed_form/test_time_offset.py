"""Camera-IMU time offset by minimising the p2o residual over td and b_g.

The simulator's observations carry exact times.  A camera whose clock runs
``td`` behind the IMU (Kalibr's ``t_imu = t_cam + td``) stamps an observation
made at true time t with ``t - td``; :func:`camera_stamps` does that to every
observation time, frame time and t0 of a simulated window (built here from the
data model, independently of the module's own ``shift_window``).  The estimate
at the true offset puts the result's t0 back on the true frame time, so v0 and
g0 compare with the sim's ground truth directly.

Measured values (both backends agree to better than 1e-6 ms) sit next to each assertion;
bounds are 2-3x them (docs/testing.md).
"""

import numpy as np
import pytest

from conftest import make_sequence
from visfm_gtsam import InputError, Observations, Window
from visfm_gtsam.closed_form import TimeOffsetEstimate, estimate_time_offset
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.closed_form.p2o import solve_p2o_residuals
from visfm_gtsam.closed_form.time_offset import rate_excitation, shift_window
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.degenerate import degenerate_scene

NOISY_IMU = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3)
OFFSETS = (0.0, 0.005, -0.005, 0.015, -0.015, 0.03, -0.03)


def camera_stamps(window: Window, td: float) -> Window:
    """The window as a camera whose clock is ``td`` s behind the IMU reports it."""
    o = window.obs
    return Window(window.imu, window.rig, Observations(o.t - td, o.cam, o.point_id, o.xy, o.frame_t - td),
                  t0=window.t0 - td, max_imu_gap=window.max_imu_gap)


_SEQ: dict = {}
_EST: dict = {}


def sim_window(stereo: bool, start: int, *, sigma_px: float = 0.0, noise=None, seed: int = 1, n_frames: int = 7,
               depth_range=(1.0, 15.0)):
    key = (stereo, seed, noise)
    if key not in _SEQ:
        _SEQ[key] = make_sequence(seed=seed, stereo=stereo, noise=noise)
    return _SEQ[key].window(start, n_frames, 3, rng=np.random.default_rng(start), sigma_px=sigma_px,
                            depth_range=depth_range)


def cached(key, backend, make):
    """One estimate per (case, backend) for the whole module (each costs 45-130 p2o solves)."""
    k = (key, backend)
    if k not in _EST:
        _EST[k] = make()
    return _EST[k]


# ------------------------------------------------------------------------------------------- noise-free


# noise-free, seed 1, frames 20.. every 3rd, 7 frames, 800 Hz, measured on both backends: the largest
# |td error| over the offsets (ms), their spread (ms; every offset is a whole number of 1.25 ms IMU
# samples, so the data are the same up to the sample grid), |dv|/|v|, gravity (deg), |b_g| (rad/s), solves
MEASURED_CLEAN = {
    True: dict(err_ms=2.90e-5, spread_ms=9.1e-8, v=1.82e-5, g=1.45e-4, bg=2.84e-7, solves=65),
    False: dict(err_ms=1.65e-4, spread_ms=4.6e-7, v=4.88e-5, g=3.20e-4, bg=3.50e-7, solves=66),
}


@pytest.mark.parametrize("stereo", [True, False], ids=["stereo", "mono"])
def test_noise_free_offsets_recovered(stereo, backend):
    m = MEASURED_CLEAN[stereo]
    sw = sim_window(stereo, 20)
    offsets = OFFSETS if stereo else (0.0, 0.015, -0.03)
    errs = []
    for td in offsets:
        est = cached(("clean", stereo, td), backend, lambda: estimate_time_offset(camera_stamps(sw.window, td)))
        assert isinstance(est, TimeOffsetEstimate)
        assert est.observable and est.reason == "" and est.converged, est.reason
        assert est.result.ok and est.time_offset == est.candidate and est.n_dropped == 0
        err = est.time_offset - td
        errs.append(err * 1e3)
        # the result's RCS is the IMU frame at the true first frame time, up to the error
        assert abs(est.result.t0 - (sw.truth.t0 + err)) < 1e-12
        assert abs(est.window.t0 - est.result.t0) == 0.0
        assert velocity_error(est.result.v0, sw.truth.v0) < 2.5 * m["v"]
        assert gravity_error_deg(est.result.g0, sw.truth.g0) < 2.5 * m["g"]
        assert np.linalg.norm(est.gyro_bias) < 2.5 * m["bg"]
        assert est.n_solves <= 2.5 * m["solves"]
    assert max(abs(e) for e in errs) < 2.5 * m["err_ms"] < 0.1, errs
    assert np.ptp(errs) < 2.5 * m["spread_ms"], errs


# ------------------------------------------------------------------------------------------------ noisy


# 0.5 px, the IMU noise above, seed 1, three windows each (both backends).  Stereo with points at 1-15 m;
# mono with points at 1-5 m, an indoor scene: at 1-15 m the single-camera p2o residual's own noise bias
# makes the offset error several ms on most trajectories (module docstring).
NOISY_CASES = {
    "stereo": dict(stereo=True, starts=(5, 29, 53), depth_range=(1.0, 15.0), td=(0.015, -0.03, 0.005)),
    "mono": dict(stereo=False, starts=(5, 29, 53), depth_range=(1.0, 5.0), td=(-0.015, 0.03, -0.005)),
}
# RMS td error (ms): errors stereo -0.590, -0.286, -0.356; mono -0.399, -0.891, +0.490
MEASURED_NOISY_RMS_MS = {"stereo": 0.431, "mono": 0.631}
# mean over the windows of (error with the offset found) / (error on the synchronised window with b_g
# estimated): velocity, gravity
MEASURED_RATIO = {"stereo": (0.97, 0.94), "mono": (1.11, 1.05)}


def _noisy(case, start, td, backend):
    c = NOISY_CASES[case]
    sw = sim_window(c["stereo"], start, sigma_px=0.5, noise=NOISY_IMU, depth_range=c["depth_range"])
    est = cached(("noisy", case, start, td), backend, lambda: estimate_time_offset(camera_stamps(sw.window, td)))
    return sw, est


@pytest.mark.parametrize("case", list(NOISY_CASES))
def test_noisy_offsets_recovered(case, backend):
    c = NOISY_CASES[case]
    errs = []
    for start, td in zip(c["starts"], c["td"]):
        sw, est = _noisy(case, start, td, backend)
        assert est.observable, est.reason
        assert 0 < est.std < 2.5 * 0.25e-3                                # measured 0.21-0.25 ms
        errs.append((est.time_offset - td) * 1e3)
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert rms < 2.4 * MEASURED_NOISY_RMS_MS[case], errs               # stereo: within 1 ms
    if case == "stereo":
        assert rms < 1.0


@pytest.mark.parametrize("case", list(NOISY_CASES))
def test_state_with_the_offset_found_is_as_good_as_synchronised(case, backend):
    """v0 / g0 errors with the offset found against the synchronised window with b_g estimated."""
    c = NOISY_CASES[case]
    ratios_v, ratios_g = [], []
    for start, td in zip(c["starts"], c["td"]):
        sw, est = _noisy(case, start, td, backend)
        sync = estimate_gyro_bias(sw.window)
        ratios_v.append(velocity_error(est.result.v0, sw.truth.v0) / velocity_error(sync.result.v0, sw.truth.v0))
        ratios_g.append(gravity_error_deg(est.result.g0, sw.truth.g0) / gravity_error_deg(sync.result.g0, sw.truth.g0))
    # within 1.5x of the synchronised errors (measured in MEASURED_RATIO)
    assert np.mean(ratios_v) < 1.5 and np.mean(ratios_g) < 1.5, (ratios_v, ratios_g)


def test_an_uncorrected_offset_costs_accuracy(backend):
    """15 ms left in: |dv|/|v| 0.289 and gravity 4.57 deg; with the offset found 0.041 and 0.072 deg."""
    sw, est = _noisy("stereo", 5, 0.015, backend)
    plain = estimate_gyro_bias(camera_stamps(sw.window, 0.015))
    ev, eg = velocity_error(est.result.v0, sw.truth.v0), gravity_error_deg(est.result.g0, sw.truth.g0)
    assert ev < 2.5 * 0.041 and eg < 2.5 * 0.072
    assert velocity_error(plain.result.v0, sw.truth.v0) > 2.5 * ev                 # measured 7x
    assert gravity_error_deg(plain.result.g0, sw.truth.g0) > 25 * eg               # measured 63x


# ------------------------------------------------------------------------------------------- gyro bias


# |td error| (ms) and |b_g error| (rad/s), both backends; the synchronised window alone gives b_g errors
# 6.4e-7 and 2.8e-3 rad/s
MEASURED_JOINT = {0.0: (2.01e-4, 6.52e-7), 0.5: (0.286, 2.65e-3)}


@pytest.mark.parametrize("sigma_px", [0.0, 0.5], ids=["noise_free", "noisy"])
def test_joint_with_a_gyro_bias(sigma_px, backend):
    bg = np.array([0.01, 0.01, 0.01])
    noise = ImuNoise(gyro_bias=tuple(bg), **({} if sigma_px == 0 else dict(gyro_noise_density=1.7e-4,
                                                                           acc_noise_density=2e-3)))
    sw = sim_window(True, 29, sigma_px=sigma_px, noise=noise)
    td = -0.015
    est = cached(("bias", sigma_px), backend, lambda: estimate_time_offset(camera_stamps(sw.window, td)))
    assert est.observable, est.reason
    m = MEASURED_JOINT[sigma_px]
    assert abs(est.time_offset - td) * 1e3 < 2.5 * m[0]
    assert np.linalg.norm(est.gyro_bias - bg) < 2.5 * m[1]
    assert np.allclose(est.result.gyro_bias, est.gyro_bias)


# ------------------------------------------------------------------------------------------ observability


@pytest.mark.parametrize("scene", ["static", "constant_velocity"])
@pytest.mark.parametrize("stereo", [True, False], ids=["stereo", "mono"])
def test_no_motion_change_is_not_observable(scene, stereo):
    sw = degenerate_scene(scene, stereo=stereo, rng=np.random.default_rng(0), sigma_px=0.5, imu_noise=NOISY_IMU)
    init = np.array([0.001, -0.002, 0.003])
    est = estimate_time_offset(sw.window, prior=0.012, init=init)
    assert not est.observable and "too little motion change" in est.reason, est.reason
    assert est.time_offset == 0.012 and np.array_equal(est.gyro_bias, init)
    assert np.isnan(est.candidate) and est.std == np.inf and est.offsets.shape == (0,)
    assert est.window is sw.window and est.result.t0 == sw.window.t0
    assert est.rate_excitation < 0.02 and est.acc_excitation < 0.1     # measured 0.0007 rad/s, 0.0085 m/s^2
    assert est.n_solves == 1


@pytest.mark.parametrize("sigma_px", [0.0, 0.5], ids=["noise_free", "noisy"])
def test_flat_cost_is_not_observable_without_the_excitation_test(sigma_px):
    """Constant velocity with the excitation test switched off: the cost curve itself says flat."""
    sw = degenerate_scene("constant_velocity", stereo=True, rng=np.random.default_rng(0), sigma_px=sigma_px,
                          imu_noise=NOISY_IMU if sigma_px > 0 else None)
    est = estimate_time_offset(sw.window, min_rate_excitation=0.0, min_acc_excitation=0.0)
    assert not est.observable and est.time_offset == 0.0 and "flat cost" in est.reason, est.reason
    assert est.offsets.shape[0] > 0 and np.isfinite(est.candidate)
    if sigma_px == 0:
        assert est.sensitivity_px_per_ms < 0.005                      # measured 5.6e-10 px per ms
    else:
        assert est.std > 0.75e-3                                      # measured 16 ms


def test_minimum_on_the_edge_is_not_observable():
    sw = sim_window(True, 20)
    est = estimate_time_offset(camera_stamps(sw.window, 0.045), search=(-0.02, 0.02))
    assert not est.observable and "edge" in est.reason, est.reason
    assert est.time_offset == 0.0 and abs(est.candidate - 0.02) < 1e-9
    # widened, the same window is fine
    est2 = estimate_time_offset(camera_stamps(sw.window, 0.045), search=(-0.02, 0.06))
    assert est2.observable and abs(est2.time_offset - 0.045) < 1e-6


# ------------------------------------------------------------------------------------- cost curve


def test_cost_curve_has_its_minimum_at_the_estimate(backend):
    sw = sim_window(True, 5, sigma_px=0.5, noise=NOISY_IMU)
    _, est = _noisy("stereo", 5, 0.015, backend)
    offsets, costs = est.cost_curve
    assert offsets.shape == costs.shape and np.all(np.diff(offsets) >= 0)
    assert offsets[0] == -0.05 and offsets[-1] == 0.05
    i = int(np.argmin(costs))
    assert offsets[i] == est.time_offset and costs[i] == est.cost
    # the curve is at the final gyroscope bias, on the estimator's observation set
    k = 3
    w = shift_window(camera_stamps(sw.window, 0.015), float(offsets[k]))
    r = solve_p2o_residuals(w, gyro_bias=est.gyro_bias)[1]
    assert np.isclose(float(np.sum(r * r)), costs[k], rtol=1e-9)
    # uncertainty: from the curvature and the residual variance
    assert 0 < est.std < 1e-3 and est.curvature > 0 and est.sensitivity_px_per_ms > 0


# ---------------------------------------------------------------------------- prior, IMU coverage


def test_prior_already_applied_gives_the_total_offset():
    sw = sim_window(True, 20)
    shifted = shift_window(camera_stamps(sw.window, 0.025), 0.01)   # a reader added a 10 ms calibration shift
    est = estimate_time_offset(shifted, prior=0.01)
    assert est.observable and abs(est.time_offset - 0.025) < 1e-6 and est.prior == 0.01
    assert abs(est.window.t0 - sw.truth.t0) < 1e-6


def test_imu_ending_early_drops_observations_once():
    sw = sim_window(True, 20)
    w = camera_stamps(sw.window, 0.015)
    imu = w.imu.slice(w.t0 - 0.06, w.t_end + 0.02)
    est = estimate_time_offset(Window(imu, w.rig, w.obs, w.t0), search=(-0.04, 0.04))
    assert est.n_dropped > 0 and est.observable
    assert abs(est.time_offset - 0.015) < 1e-6


def test_imu_not_covering_any_shift_is_refused_cleanly():
    sw = sim_window(True, 20, n_frames=2)
    w = sw.window
    imu = w.imu.slice(w.t0, w.t_end)
    est = estimate_time_offset(Window(imu, w.rig, w.obs, w.t0))
    assert not est.observable and "IMU" in est.reason and est.time_offset == 0.0


def test_shift_window_moves_every_time():
    sw = sim_window(True, 20)
    w = sw.window
    s = shift_window(w, 0.004)
    assert np.allclose(s.obs.t, w.obs.t + 0.004) and np.allclose(s.obs.frame_t, w.obs.frame_t + 0.004)
    assert s.t0 == w.t0 + 0.004 and s.imu is w.imu
    with pytest.raises(InputError) as e:
        shift_window(w, 1e3)
    assert e.value.field == "window.imu.t"


def test_rate_excitation_measures_rotation_change():
    static = degenerate_scene("static", stereo=True, rng=np.random.default_rng(0), sigma_px=0.0)
    assert rate_excitation(static.window) == 0.0
    assert rate_excitation(sim_window(True, 20).window) > 0.1


# ------------------------------------------------------------------------------------- caller mistakes


@pytest.mark.parametrize("kwargs, field", [
    (dict(search=(0.05, -0.05)), "search"),
    (dict(search=(-0.05, 0.05, 0.1)), "search"),
    (dict(search=(-np.inf, 0.05)), "search"),
    (dict(search=(-0.05, np.nan)), "search"),
    (dict(search="wide"), "search"),
    (dict(prior=0.08), "search"),
    (dict(prior=np.nan), "prior"),
    (dict(init=[0.0, 0.0]), "init"),
    (dict(scan_step=0.2), "scan_step"),
    (dict(scan_step=0.0), "scan_step"),
    (dict(max_iterations=0), "max_iterations"),
    (dict(max_std=-1.0), "max_std"),
    (dict(min_rate_excitation=-0.1), "min_rate_excitation"),
    (dict(acc_bias="yes"), "acc_bias"),
    (dict(gravity=-9.81), "gravity"),
])
def test_caller_mistakes(kwargs, field):
    w = sim_window(True, 20).window
    with pytest.raises(InputError) as e:
        estimate_time_offset(w, **kwargs)
    assert e.value.field == field


def test_window_must_be_a_window():
    with pytest.raises(InputError) as e:
        estimate_time_offset("window")
    assert e.value.field == "window"


def test_std_counts_the_imu_noise():
    """The images' std alone ignores the IMU: on an IMU 10x noisier than EuRoC's (white noise; stereo, 0.3 px,
    15 frames every 3rd, the initialisation's window), the estimate's RMS error over 12 IMU noise draws was 1.81
    ms, the images' std 0.09 ms (20x too small), and with the IMU's share (``imu_noise``) 1.74 ms.  Bounds:
    RMS / std within 0.6-1.6 (the RMS of 12 draws has ~20 % sampling error) with the share, > 5 without."""
    from visfm_gtsam.imu_noise import EUROC_IMU_NOISE as E

    noise = ImuNoise(gyro_noise_density=10 * E.gyro_noise_density, acc_noise_density=10 * E.acc_noise_density,
                     gyro_random_walk=1e-9, acc_random_walk=1e-9)
    td = 0.015
    err, std_with, std_without = [], [], []
    for k in range(12):
        seq = make_sequence(seed=1, stereo=True, noise=noise, rng_seed=200 + k)
        w = camera_stamps(seq.window(20, 15, 3, rng=np.random.default_rng(k), sigma_px=0.3).window, td)
        plain = estimate_time_offset(w)
        full = estimate_time_offset(w, imu_noise=noise.model)
        assert full.observable and plain.observable
        assert full.time_offset == plain.time_offset  # the share changes the std, not the estimate
        assert full.std_pixels == pytest.approx(plain.std, rel=1e-12) and full.std_imu > 0
        assert full.std == pytest.approx(np.hypot(full.std_pixels, full.std_imu))
        err.append(full.time_offset - td)
        std_with.append(full.std)
        std_without.append(plain.std)
    rms = float(np.sqrt(np.mean(np.square(err))))
    assert 0.6 < rms / np.median(std_with) < 1.6
    assert rms / np.median(std_without) > 5.0


def test_imu_noise_argument_checked():
    sw = sim_window(True, 20)
    with pytest.raises(InputError, match="imu_noise"):
        estimate_time_offset(sw.window, imu_noise=0.002)
    with pytest.raises(InputError, match="rng"):
        estimate_time_offset(sw.window, imu_noise=ImuNoise(gyro_noise_density=1e-4), rng=3)
