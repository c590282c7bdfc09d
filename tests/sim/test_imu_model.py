"""The simulator's IMU error model (sim.ImuNoise) and its one sampler (sim.sample_imu).

Statistical laws with fixed seeds: the white noise per sample has std density * sqrt(rate), a bias
increment per sample has std walk / sqrt(rate).  The std estimate of n independent Gaussian samples has
relative standard deviation 1 / sqrt(2 n); each bound is 4 of those.
"""

import dataclasses

import numpy as np
import pytest

from visfm_gtsam.errors import InputError
from visfm_gtsam.imu_noise import EUROC_IMU_NOISE, ImuNoiseModel
from visfm_gtsam.sim import ImuNoise, sample_imu, walking_trajectory
from visfm_gtsam.sim.rendered import EUROC_IMU_NOISE as RENDERED_OLD_NAME
from visfm_gtsam.sim.rendered import EUROC_LIKE_IMU, make_sequence

RATE = 200.0
DURATION = 100.0  # s: 20001 samples x 3 axes per sensor
GYRO_BIAS = (0.01, -0.02, 0.005)
ACC_BIAS = (-0.1, 0.05, 0.2)


@pytest.fixture(scope="module")
def traj():
    return walking_trajectory(np.random.default_rng(1))


def _rel_bound(n: int) -> float:
    """4 standard deviations of the relative error of a std estimated from n samples."""
    return 4.0 / np.sqrt(2.0 * n)


def _sample(traj, noise, seed):
    imu, bg, ba = sample_imu(traj, 0.0, DURATION, RATE, noise, np.random.default_rng(seed), return_biases=True)
    return imu, bg, ba, traj.omega_body(imu.t), traj.specific_force(imu.t)


def test_white_noise_std_per_sample_is_density_times_sqrt_rate(traj):
    noise = ImuNoise(gyro_noise_density=EUROC_IMU_NOISE.gyro_noise_density,
                     acc_noise_density=EUROC_IMU_NOISE.acc_noise_density, gyro_bias=GYRO_BIAS, acc_bias=ACC_BIAS)
    imu, bg, ba, omega, f = _sample(traj, noise, seed=3)
    assert np.array_equal(bg, np.broadcast_to(GYRO_BIAS, bg.shape))  # no random walk: constant biases
    assert np.array_equal(ba, np.broadcast_to(ACC_BIAS, ba.shape))
    for white, density in ((imu.gyro - omega - bg, noise.gyro_noise_density),
                           (imu.acc - f - ba, noise.acc_noise_density)):
        expected = density * np.sqrt(RATE)
        assert abs(white.std() / expected - 1) < _rel_bound(white.size)  # measured -0.0033, 0.0001 (bound 0.0115)
        assert np.abs(white.mean(axis=0)).max() < 4 * expected / np.sqrt(white.shape[0])


def test_bias_walk_increment_std_is_walk_over_sqrt_rate(traj):
    noise = ImuNoise(gyro_random_walk=EUROC_IMU_NOISE.gyro_random_walk,
                     acc_random_walk=EUROC_IMU_NOISE.acc_random_walk, gyro_bias=GYRO_BIAS, acc_bias=ACC_BIAS)
    imu, bg, ba, omega, f = _sample(traj, noise, seed=4)
    # no white noise: the measurement is the motion plus the bias trajectory
    assert np.allclose(imu.gyro - omega, bg, rtol=0, atol=1e-12)
    assert np.allclose(imu.acc - f, ba, rtol=0, atol=1e-12)
    for bias, walk in ((bg, noise.gyro_random_walk), (ba, noise.acc_random_walk)):
        steps = np.diff(bias, axis=0)
        expected = walk / np.sqrt(RATE)
        assert abs(steps.std() / expected - 1) < _rel_bound(steps.size)  # measured 0.0001, 0.0019 (bound 0.0115)


def test_white_noise_and_walk_together(traj):
    """Both at once (EuRoC's densities): the residual after the bias trajectory is the white noise alone."""
    noise = ImuNoise.from_model(EUROC_IMU_NOISE, gyro_bias=GYRO_BIAS, acc_bias=ACC_BIAS)
    imu, bg, ba, omega, f = _sample(traj, noise, seed=5)
    for white, density in ((imu.gyro - omega - bg, noise.gyro_noise_density),
                           (imu.acc - f - ba, noise.acc_noise_density)):
        assert abs(white.std() / (density * np.sqrt(RATE)) - 1) < _rel_bound(white.size)  # measured -0.0028, 0.0027
    for bias, walk in ((bg, noise.gyro_random_walk), (ba, noise.acc_random_walk)):
        steps = np.diff(bias, axis=0)
        assert abs(steps.std() / (walk / np.sqrt(RATE)) - 1) < _rel_bound(steps.size)  # measured 0.0020, 0.0042


def test_bias_trajectory_starts_at_the_given_bias(traj):
    noise = ImuNoise.from_model(EUROC_IMU_NOISE, gyro_bias=GYRO_BIAS, acc_bias=ACC_BIAS)
    imu, bg, ba = sample_imu(traj, 0.5, 3.0, RATE, noise, np.random.default_rng(6), return_biases=True)
    assert bg.shape == ba.shape == (imu.t.shape[0], 3)
    assert np.array_equal(bg[0], GYRO_BIAS) and np.array_equal(ba[0], ACC_BIAS)
    assert np.abs(bg[-1] - bg[0]).max() > 0 and np.abs(ba[-1] - ba[0]).max() > 0  # and then walks


def test_noise_free_gives_the_exact_motion(traj):
    imu = sample_imu(traj, 0.0, 2.0, 800.0)  # no noise, no rng needed
    assert np.array_equal(imu.gyro, traj.omega_body(imu.t)) and np.array_equal(imu.acc, traj.specific_force(imu.t))
    biased, bg, ba = sample_imu(traj, 0.0, 2.0, 800.0, ImuNoise(gyro_bias=GYRO_BIAS, acc_bias=ACC_BIAS),
                                return_biases=True)
    assert np.allclose(biased.gyro - imu.gyro, GYRO_BIAS, rtol=0, atol=1e-15)
    assert np.allclose(biased.acc - imu.acc, ACC_BIAS, rtol=0, atol=1e-14)
    assert np.array_equal(bg, np.broadcast_to(GYRO_BIAS, bg.shape))
    assert ImuNoise().zero and not ImuNoise().usable


def test_same_seed_same_draws(traj):
    noise = ImuNoise.from_model(EUROC_IMU_NOISE)
    a = sample_imu(traj, 0.0, 1.0, RATE, noise, np.random.default_rng(7))
    b = sample_imu(traj, 0.0, 1.0, RATE, noise, np.random.default_rng(7))
    assert np.array_equal(a.gyro, b.gyro) and np.array_equal(a.acc, b.acc)


def test_a_plain_noise_model_samples_with_zero_initial_biases(traj):
    _, bg, ba = sample_imu(traj, 0.0, 1.0, RATE, EUROC_IMU_NOISE, np.random.default_rng(8), return_biases=True)
    assert np.array_equal(bg[0], np.zeros(3)) and np.array_equal(ba[0], np.zeros(3))


def test_positional_construction_fails():
    with pytest.raises(TypeError):
        ImuNoise(1.7e-4, 2e-3)


def test_imu_noise_is_the_one_noise_type_plus_biases():
    n = ImuNoise(gyro_noise_density=1e-4, acc_random_walk=2e-3, acc_bias=[0.1, 0.0, -0.1])
    assert isinstance(n, ImuNoiseModel) and n.source == "caller"
    assert n.acc_bias == (0.1, 0.0, -0.1) and n.gyro_bias == (0.0, 0.0, 0.0)
    assert n.gyro_noise_density == 1e-4 and n.acc_noise_density == 0.0  # densities default to 0
    m = n.model
    assert type(m) is ImuNoiseModel and m.source == "caller"
    assert {f.name for f in dataclasses.fields(m)} == {f.name for f in dataclasses.fields(ImuNoiseModel)}
    assert (m.gyro_noise_density, m.acc_random_walk) == (1e-4, 2e-3)
    hash(n)  # frozen, biases stored as tuples


@pytest.mark.parametrize("kwargs, field", [
    (dict(acc_bias=(0.1, 0.0)), "imu.acc_bias"),
    (dict(gyro_bias=(0.0, np.nan, 0.0)), "imu.gyro_bias"),
    (dict(gyro_noise_density=-1.0), "imu.gyro_noise_density"),
])
def test_bad_values_are_input_errors(kwargs, field):
    with pytest.raises(InputError) as e:
        ImuNoise(**kwargs)
    assert e.value.field == field


def test_noisy_sampling_needs_a_generator(traj):
    with pytest.raises(InputError) as e:
        sample_imu(traj, 0.0, 1.0, RATE, ImuNoise(acc_random_walk=1e-3))
    assert e.value.field == "rng"


def test_euroc_like_imu_has_euroc_densities_and_biases():
    for name in ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk"):
        assert getattr(EUROC_LIKE_IMU, name) == getattr(EUROC_IMU_NOISE, name)
    assert any(EUROC_LIKE_IMU.gyro_bias) and any(EUROC_LIKE_IMU.acc_bias)
    assert RENDERED_OLD_NAME is EUROC_LIKE_IMU


def test_rendered_sequence_biases_come_from_the_sampler():
    """A rendered sequence's ground-truth biases start at its initial biases and explain the measurements."""
    seq = make_sequence(motion="walking", duration=2.0, seed=3)
    assert np.array_equal(seq.gyro_bias[0], EUROC_LIKE_IMU.gyro_bias)
    assert np.array_equal(seq.acc_bias[0], EUROC_LIKE_IMU.acc_bias)
    white = seq.imu.acc - seq.traj.specific_force(seq.imu.t) - seq.acc_bias
    expected = EUROC_LIKE_IMU.acc_noise_density * np.sqrt(seq.settings["imu_rate"])
    assert abs(white.std() / expected - 1) < _rel_bound(white.size)  # 1203 values: measured 0.022 (bound 0.082)
    model = seq.imu_noise_params()
    assert type(model) is ImuNoiseModel and model.rate_hz == seq.settings["imu_rate"]
    assert model.acc_noise_density == EUROC_IMU_NOISE.acc_noise_density


def test_a_wrong_noise_type_is_an_input_error(traj):
    with pytest.raises(InputError) as e:
        sample_imu(traj, 0.0, 1.0, RATE, {"acc_noise_density": 2e-3}, np.random.default_rng(0))
    assert e.value.field == "noise"
    with pytest.raises(InputError) as e:
        make_sequence(duration=0.5, imu_noise="euroc")
    assert e.value.field == "imu_noise"
