"""Gyroscope-bias estimation by minimising the p2o residual over b_g."""

import numpy as np
import pytest

from conftest import EUROC_V102
from visfm_gtsam import solve_p2o
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.sim import ImuNoise

from conftest import make_sequence


# mean relative error of the estimate over the 3 windows, measured (seed 71, both backends)
MEASURED_REL_ERR = {0.01: 0.110, 0.05: 0.0153}


@pytest.mark.parametrize("bg", [[0.01, -0.005, 0.008], [0.05, 0.03, -0.08]])
def test_recovers_simulated_gyro_bias(bg, backend):
    bg = np.array(bg)
    seq = make_sequence(seed=71, imu_rate=200.0, rng_seed=4,
                        noise=ImuNoise(gyro_bias=tuple(bg), gyro_noise_density=1.7e-4, acc_noise_density=2e-3))
    errs, gain_v, gain_g = [], [], []
    for start in (20, 60, 100):
        sw = seq.window(start, 7, 3, rng=np.random.default_rng(start), sigma_px=0.5)
        est = estimate_gyro_bias(sw.window)
        assert est.converged and est.result.ok
        assert est.cost <= est.cost0
        errs.append(np.linalg.norm(est.gyro_bias - bg) / np.linalg.norm(bg))
        plain = solve_p2o(sw.window)
        gain_v.append(velocity_error(plain.v0, sw.truth.v0) - velocity_error(est.result.v0, sw.truth.v0))
        gain_g.append(gravity_error_deg(plain.g0, sw.truth.g0) - gravity_error_deg(est.result.g0, sw.truth.g0))
        assert 4 <= est.n_solves <= 60
    assert np.mean(errs) < 2.3 * MEASURED_REL_ERR[bg[0]], errs
    assert np.mean(gain_v) > 0 and np.mean(gain_g) > 0, (gain_v, gain_g)


def test_noise_free_estimate_is_exact_to_integration_error(backend):
    bg = np.array([0.02, -0.01, 0.03])
    seq = make_sequence(seed=72, imu_rate=800.0, noise=ImuNoise(gyro_bias=tuple(bg)))
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(0))
    est = estimate_gyro_bias(sw.window)
    assert np.linalg.norm(est.gyro_bias - bg) < 3.5e-6   # 1.33e-6 rad/s measured
    assert np.allclose(est.result.gyro_bias, est.gyro_bias)


def test_real_euroc_imu_gyro_bias(backend):
    """Real V1_02 IMU (real noise, real ~0.078 rad/s bias) with tracks synthesised from its ground truth."""

    from visfm_gtsam.io import read_euroc
    from visfm_gtsam.sim import euroc_window

    d = read_euroc(EUROC_V102)
    for t0 in (10.0, 20.0, 30.0):
        ew = euroc_window(d, t0, 21, rng=np.random.default_rng(int(t0)), sigma_px=0.5, subtract_acc_bias=True)
        tr = ew.truth
        est = estimate_gyro_bias(ew.window)
        plain = solve_p2o(ew.window)
        assert est.result.ok, est.result.reason
        # measured at t0 = 10, 20, 30 s (both backends): b_g error 0.0044, 0.0002, 0.0013 rad/s;
        # |dv| 0.025, 0.036, 0.026 m/s (without b_g 0.71, 0.19, 0.97); gravity 0.19, 0.36, 0.55 deg
        # (without 2.3, 1.7, 3.2); 28, 17, 21 solves
        assert np.linalg.norm(est.gyro_bias - tr.gyro_bias) < 0.011, (est.gyro_bias, tr.gyro_bias)
        assert np.linalg.norm(est.result.v0 - tr.v0) < 0.08 < np.linalg.norm(plain.v0 - tr.v0)
        assert gravity_error_deg(est.result.g0, tr.g0) < 1.3 < gravity_error_deg(plain.g0, tr.g0)
        assert est.n_solves <= 45
