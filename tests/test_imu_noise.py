"""The IMU noise at rest: the span found, its densities against the simulated ones, the floor it sets."""

import dataclasses

import numpy as np
import pytest

from visfm_gtsam import ImuData
from visfm_gtsam.errors import InputError
from visfm_gtsam.imu_noise import EUROC_IMU_NOISE, REST_MIN_SCALE, floor_at_rest, measure_rest_noise
from visfm_gtsam.vio.config import VioConfig, load_vio_config

RATE = 200.0


def _stream(rng, rest_s=4.0, move_s=4.0, factor=1.0, start_moving=False):
    """A 200 Hz stream: rest_s s at rest (level, small biases, white noise ``factor`` x EuRoC's densities),
    then move_s s of rotation and acceleration (or the other way round with ``start_moving``)."""
    n_rest, n_move = int(rest_s * RATE), int(move_s * RATE)
    t = np.arange(n_rest + n_move) / RATE
    sg = factor * EUROC_IMU_NOISE.gyro_noise_density * np.sqrt(RATE)
    sa = factor * EUROC_IMU_NOISE.acc_noise_density * np.sqrt(RATE)
    gyro = np.array([0.002, -0.001, 0.003]) + sg * rng.standard_normal((t.size, 3))
    acc = np.array([0.05, -0.03, 9.81]) + sa * rng.standard_normal((t.size, 3))
    moving = slice(0, n_move) if start_moving else slice(n_rest, None)
    tm = t[moving]
    gyro[moving] += np.stack([0.6 * np.sin(2.1 * tm), 0.4 * np.cos(1.3 * tm), 0.3 * np.sin(0.7 * tm)], axis=1)
    acc[moving] += np.stack([1.2 * np.sin(1.7 * tm), 0.8 * np.cos(2.3 * tm), 0.5 * np.sin(3.1 * tm)], axis=1)
    return t, gyro, acc


@pytest.mark.parametrize("factor", [1.0, 8.0])
def test_rest_span_and_densities_recovered(factor):
    """The rest span ends where the motion starts (within a block and the trim) and its densities are the
    simulated ones: a median over 3 axes and 3 intervals of ~3.5 s of samples (relative error of one
    Allan deviation at tau = 0.2 s over 3.5 s ~ 1 / sqrt(2 x 17) = 17 %, less after the median; over seeds
    0-59 of this stream the largest error was 13 %)."""
    rng = np.random.default_rng(4)
    t, gyro, acc = _stream(rng, factor=factor)
    rest = measure_rest_noise(t, gyro, acc)
    assert rest is not None
    assert 0.0 <= rest.t_start <= 0.5 and 3.25 <= rest.t_end <= 4.0
    assert rest.gyro_density == pytest.approx(factor * EUROC_IMU_NOISE.gyro_noise_density, rel=0.2)
    assert rest.acc_density == pytest.approx(factor * EUROC_IMU_NOISE.acc_noise_density, rel=0.2)
    assert rest.scale_over(EUROC_IMU_NOISE) == pytest.approx(factor, rel=0.2)


def test_rest_span_after_motion_is_found():
    rng = np.random.default_rng(5)
    t, gyro, acc = _stream(rng, factor=5.0, start_moving=True)
    rest = measure_rest_noise(t, gyro, acc)
    assert rest is not None and 4.0 <= rest.t_start <= 4.75 and rest.t_end > 7.5


@pytest.mark.parametrize("case", ["moving", "short", "not level", "few samples"])
def test_no_rest_span(case):
    rng = np.random.default_rng(6)
    if case == "moving":
        t, gyro, acc = _stream(rng, rest_s=0.0, move_s=8.0)
    elif case == "short":  # 1.5 s at rest: below the 2 s the densities need
        t, gyro, acc = _stream(rng, rest_s=1.5, move_s=6.0)
    elif case == "not level":  # a constant specific force far from gravity: not at rest on the earth
        t, gyro, acc = _stream(rng)
        acc = acc + np.array([0.0, 0.0, 3.0])
    else:
        t, gyro, acc = _stream(rng, rest_s=0.02, move_s=0.0)
    assert measure_rest_noise(t, gyro, acc) is None


def test_floor_raises_every_value_by_one_factor():
    rng = np.random.default_rng(7)
    t, gyro, acc = _stream(rng, factor=6.0)
    rest = measure_rest_noise(t, gyro, acc)
    s = rest.scale_over(EUROC_IMU_NOISE)
    out = floor_at_rest(EUROC_IMU_NOISE, rest)
    assert out.rest_scale == pytest.approx(s) and out.rest_span == (rest.t_start, rest.t_end)
    for name in ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk",
                 "integration_sigma"):
        assert getattr(out, name) == pytest.approx(s * getattr(EUROC_IMU_NOISE, name))
    assert out.source == EUROC_IMU_NOISE.source  # raised, not replaced: the source stays
    assert "raised" in out.describe() and "at rest" in out.describe()
    # the smaller of the two ratios: neither sensor is made noisier than measured
    noisy_gyro = dataclasses.replace(rest, gyro_density=3.0 * rest.gyro_density)
    assert floor_at_rest(EUROC_IMU_NOISE, noisy_gyro).rest_scale == pytest.approx(s)
    # a cap
    assert floor_at_rest(EUROC_IMU_NOISE, rest, max_scale=4.0).rest_scale == 4.0


def test_floor_leaves_a_model_the_rest_agrees_with():
    """A stream with the stated noise (and one up to REST_MIN_SCALE above it) does not change the model."""
    rng = np.random.default_rng(8)
    for factor in (1.0, 0.5 * (1.0 + REST_MIN_SCALE)):
        t, gyro, acc = _stream(rng, factor=factor)
        rest = measure_rest_noise(t, gyro, acc)
        assert rest is not None and floor_at_rest(EUROC_IMU_NOISE, rest) is EUROC_IMU_NOISE
    assert floor_at_rest(EUROC_IMU_NOISE, None) is EUROC_IMU_NOISE


def test_resolved_config_floors_every_stage():
    """The configuration tree writes the raised noise into LM's graph and the smoother; imu.noise_from_rest
    off keeps the stated one."""
    rng = np.random.default_rng(9)
    t, gyro, acc = _stream(rng, factor=6.0)
    imu = ImuData(t, gyro, acc)
    cfg = VioConfig().resolved(None, imu=imu)
    assert cfg.imu_noise.rest_scale == pytest.approx(6.0, rel=0.2)
    assert cfg.init.refine.graph.imu == cfg.smoother.imu == cfg.imu_noise
    off = load_vio_config(None, ["imu.noise_from_rest=false"]).resolved(None, imu=imu)
    assert off.imu_noise.rest_scale == 1.0 and off.imu_noise == EUROC_IMU_NOISE
    assert VioConfig().resolved(None).imu_noise.rest_scale == 1.0  # no stream: nothing measured


def test_rest_scale_validated():
    with pytest.raises(InputError, match="imu.rest_scale"):
        dataclasses.replace(EUROC_IMU_NOISE, rest_scale=0.5)


def test_embedded_recording_rest_span():
    """The embedded EuRoC V1_01 file begins with the MAV on the ground, rotors running: that span is found and
    shows 7-8.5x the datasheet's densities (docs/consistency.md)."""
    from visfm_gtsam.recording import load_recording

    imu = load_recording().imu
    rest = measure_rest_noise(imu.t, imu.gyro, imu.acc)
    assert rest is not None and rest.t_start < 0.5 and 4.0 < rest.t_end < 5.5
    assert 7.0 < rest.scale_over(EUROC_IMU_NOISE) < 8.5


def test_init_json_reports_the_noise_at_rest():
    """`visfm init --json` on the embedded recording says the noise was raised, by how much and from which span;
    with imu.noise_from_rest off it is the stated one and the window's own estimate has to find it."""
    from visfm_gtsam.cli.init import init_at

    on = init_at(None, 12.0)
    assert on["status"] == "ok" and 7.0 < on["imu_noise_rest_scale"] < 8.5
    assert on["imu_noise_rest_span"][0] < 0.5 and "raised" in on["imu_noise"]
    off = init_at(None, 12.0, config=load_vio_config(None, ["imu.noise_from_rest=false"]))
    assert off["imu_noise_rest_scale"] == 1.0 and off["imu_noise_rest_span"] is None
    assert "raised" not in off["imu_noise"]
    # the raised noise makes the reported uncertainty wider (the window's estimate starts from it)
    assert on["tilt_std_deg"] > off["tilt_std_deg"] and on["velocity_std"] > off["velocity_std"]


def test_long_rest_is_capped():
    """A long recording at rest is measured over at most max_duration s (the span stops growing there)."""
    rng = np.random.default_rng(10)
    t, gyro, acc = _stream(rng, rest_s=60.0, move_s=1.0, factor=3.0)
    rest = measure_rest_noise(t, gyro, acc, max_duration=10.0)
    assert rest is not None and rest.t_end - rest.t_start <= 10.0
    assert rest.scale_over(EUROC_IMU_NOISE) == pytest.approx(3.0, rel=0.2)
