"""The IMU noise handed to gtsam: the stated sigmas, squared, in ``PreintegrationCombinedParams``.

:class:`ImuNoiseModel` states continuous-time standard deviations (densities and bias random walks);
gtsam takes covariances.  Read back from the params object (``make_preintegration_params``, the
smoother's ``params``, the window graph's ``params``) every covariance is sigma^2 I3, and the
preintegrated covariance of the factors grows by exactly those values: over an interval dt of a
zero-input IMU (no rotation, free fall) the bias blocks of ``preintMeasCov`` are walk^2 dt and the
rotation and velocity blocks density^2 dt plus the bias walk's walk^2 dt^3 / 3.

Each noise below has its five values distinct and away from 1, so a sigma used unsquared, or two
fields swapped, changes the numbers by orders of magnitude.
"""

import gtsam
import numpy as np
import pytest

from visfm_gtsam import solve_p2o
from visfm_gtsam.graph import GraphConfig, build_graph
from visfm_gtsam.graph.build import ImuNoiseModel, make_preintegration_params, preintegrate
from visfm_gtsam.sim import make_rig
from visfm_gtsam.types import ImuData
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother

from conftest import make_sequence

NOISES = {
    "euroc": ImuNoiseModel(),
    "distinct": ImuNoiseModel(gyro_noise_density=3e-3, acc_noise_density=2e-2, gyro_random_walk=5e-4,
                              acc_random_walk=7e-3, integration_sigma=4e-3),
    "consumer": ImuNoiseModel(gyro_noise_density=1.2e-2, acc_noise_density=8e-2, gyro_random_walk=2e-3,
                              acc_random_walk=4e-2, integration_sigma=1e-3),
}

#: (getter, ImuNoiseModel field) of every covariance gtsam takes
FIELDS = [("getGyroscopeCovariance", "gyro_noise_density"),
          ("getAccelerometerCovariance", "acc_noise_density"),
          ("getIntegrationCovariance", "integration_sigma"),
          ("getBiasOmegaCovariance", "gyro_random_walk"),
          ("getBiasAccCovariance", "acc_random_walk")]


def _check_params(params, noise, gravity):
    assert isinstance(params, gtsam.PreintegrationCombinedParams)
    for getter, name in FIELDS:
        sigma = getattr(noise, name)
        np.testing.assert_allclose(getattr(params, getter)(), sigma ** 2 * np.eye(3), rtol=1e-12, atol=0,
                                   err_msg=f"{getter} != {name}^2 I3 ({name} = {sigma})")
    g = params.n_gravity() if callable(params.n_gravity) else params.n_gravity
    np.testing.assert_allclose(np.asarray(g), [0.0, 0.0, -gravity], rtol=1e-12)


@pytest.mark.parametrize("name", sorted(NOISES))
@pytest.mark.parametrize("gravity", [9.81, 9.7952])
def test_params_hold_the_squared_sigmas(name, gravity):
    _check_params(make_preintegration_params(NOISES[name], gravity), NOISES[name], gravity)


@pytest.mark.parametrize("name", sorted(NOISES))
def test_preintegrated_covariance_grows_with_the_stated_sigmas(name):
    """Zero-input IMU (no rotation, free fall) at 200 Hz over 0.5 s: the covariance blocks of the
    preintegrated measurement (order: rotation, position, velocity, acc bias, gyro bias) against the
    continuous-time values of the stated densities and walks."""
    noise = NOISES[name]
    t = np.arange(0.0, 1.0 + 1e-9, 0.005)
    imu = ImuData(t, np.zeros((t.size, 3)), np.zeros((t.size, 3)))
    dt = 0.5
    pim = preintegrate(imu, 0.0, dt, make_preintegration_params(noise, 9.81), gtsam.imuBias.ConstantBias())
    assert pim.deltaTij() == pytest.approx(dt)
    C = pim.preintMeasCov()
    assert C.shape == (15, 15)
    g_d, a_d = noise.gyro_noise_density, noise.acc_noise_density
    g_w, a_w = noise.gyro_random_walk, noise.acc_random_walk

    def block(i):
        return C[3 * i:3 * i + 3, 3 * i:3 * i + 3]

    # the bias blocks are the walk's diffusion alone: exact
    np.testing.assert_allclose(block(3), a_w ** 2 * dt * np.eye(3), rtol=1e-9, atol=0)
    np.testing.assert_allclose(block(4), g_w ** 2 * dt * np.eye(3), rtol=1e-9, atol=0)
    # rotation and velocity: white noise (density^2 dt) plus the bias walk integrated once, int_0^dt t^2
    # = dt^3 / 3 as its sum over the 100 steps of 5 ms (0.985 of it); both exact up to rounding
    h = 0.005
    walk = h ** 3 * np.sum(np.arange(round(dt / h)) ** 2.0)
    assert walk == pytest.approx(dt ** 3 / 3, rel=0.02)
    np.testing.assert_allclose(block(0), (g_d ** 2 * dt + g_w ** 2 * walk) * np.eye(3), rtol=1e-9, atol=0)
    np.testing.assert_allclose(block(2), (a_d ** 2 * dt + a_w ** 2 * walk) * np.eye(3), rtol=1e-9, atol=0)
    # position: the velocity noise integrated once more (continuous-time value; measured within 1.9e-3
    # relative), plus gtsam's integration uncertainty
    pos = a_d ** 2 * dt ** 3 / 3 + noise.integration_sigma ** 2 * dt + a_w ** 2 * dt ** 5 / 20
    np.testing.assert_allclose(np.diag(block(1)), pos, rtol=5e-3)


@pytest.mark.parametrize("name", ["distinct", "consumer"])
def test_smoother_params_hold_the_squared_sigmas(name):
    sm = VioSmoother(make_rig(), SmootherConfig(imu=NOISES[name]), gravity=9.80)
    _check_params(sm.params, NOISES[name], 9.80)


@pytest.fixture(scope="module")
def window():
    return make_sequence(seed=91).window(30, 5, 3, rng=np.random.default_rng(0)).window


@pytest.mark.parametrize("name", ["distinct", "consumer"])
def test_window_graph_factors_carry_the_squared_sigmas(window, name):
    noise = NOISES[name]
    seed = solve_p2o(window)
    wg = build_graph(window, seed, GraphConfig(imu=noise))
    _check_params(wg.params, noise, float(np.linalg.norm(seed.g0)))
    factors = [wg.graph.at(i) for i in range(wg.graph.size())]
    imu = [f for f in factors if isinstance(f, gtsam.CombinedImuFactor)]
    assert len(imu) == wg.n_imu_factors == 4
    for f in imu:
        pim = f.preintegratedMeasurements()
        dt, C = pim.deltaTij(), pim.preintMeasCov()
        assert dt == pytest.approx(0.1, abs=1e-6)
        np.testing.assert_allclose(C[9:12, 9:12], noise.acc_random_walk ** 2 * dt * np.eye(3), rtol=1e-9, atol=0)
        np.testing.assert_allclose(C[12:15, 12:15], noise.gyro_random_walk ** 2 * dt * np.eye(3), rtol=1e-9,
                                   atol=0)
