"""The simulated set-up shared by the experiments (paper Sec. VI-A) and its seeding.

1. :class:`SequenceConfig`, :class:`RigConfig`, :class:`ImuConfig` describe a
   walking-like sequence, a stereo VGA rig and the IMU error model.
2. :func:`build_sequence` turns them into a :class:`~visfm_gtsam.sim.SimSequence`
   (cached per process: tasks of a run share one sequence).
3. :func:`window_ids` lists the window start frames along the sequence (every
   ``step`` frames), without those whose true speed at the first frame is below
   ``min_speed`` (the paper discards windows slower than 0.01 m/s).
4. :func:`realisation_seed` derives the seed of one (window, realisation) pair
   from the run seed with :class:`numpy.random.SeedSequence` (``spawn_key``), so a
   result never depends on how many jobs ran or in which order; the integer is
   written to the results CSV and :func:`realisation_rngs` rebuilds the two
   generators (scene: depths and pixel noise; IMU noise) from it alone.

IMU defaults are the densities and random walks of the ADIS16448 used in EuRoC
(:data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`): a typical MEMS unit of the
class the paper's calibrated noise models.  A fresh IMU noise sequence (white
noise and a bias random walk) is drawn for every realisation over the window
span by :func:`visfm_gtsam.sim.sample_imu`; the biases equal the configured
ones at the first sample of that span and random-walk from there (gtsam sign:
``measured = true + bias``).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..imu_noise import EUROC_IMU_NOISE
from ..sim import ImuNoise, SimSequence, SimWindow, make_rig, sample_imu, walking_trajectory

__all__ = ["SequenceConfig", "RigConfig", "ImuConfig", "WindowReference", "build_sequence", "window_ids",
           "realisation_seed", "realisation_rngs", "simulate"]


class WindowReference(str, enum.Enum):
    """Frame of the window whose camera back-projects the grid of points."""

    FIRST = "first"
    MIDDLE = "middle"
    LAST = "last"


def _positive(where: str, value: float, strict: bool = True):
    if not np.isfinite(value) or value < 0 or (strict and value == 0):
        raise ConfigError(where, "a positive number" if strict else "a non-negative number", repr(value))


@dataclass(frozen=True)
class SequenceConfig:
    """A walking-like trajectory (:func:`~visfm_gtsam.sim.walking_trajectory`).

    seed: draws the trajectory's frequencies and phases (the scene is fixed data;
    the run seed drives the noise).  speed m/s, duration s (the paper's sequence
    lasts 13 s), gravity m/s^2.
    """

    seed: int = 1
    speed: float = 1.0
    duration: float = 13.0
    gravity: float = 9.81

    def __post_init__(self):
        _positive("sequence.speed", self.speed, strict=False)
        _positive("sequence.duration", self.duration)
        _positive("sequence.gravity", self.gravity)


@dataclass(frozen=True)
class RigConfig:
    """Forward-looking VGA rig (:func:`~visfm_gtsam.sim.make_rig`).

    baseline m, focal px, fps frames/s, row_time s per image row (0 = global
    shutter).  The default is the paper's rolling shutter: a 480-row frame read
    in 10 ms (Sec. VI-A), i.e. 10 ms / 480 rows; observation times include the
    row offset and the solvers model it exactly.
    """

    stereo: bool = True
    baseline: float = 0.1
    focal: float = 460.0
    fps: float = 30.0
    row_time: float = 10e-3 / 480

    def __post_init__(self):
        _positive("rig.baseline", self.baseline)
        _positive("rig.focal", self.focal)
        _positive("rig.fps", self.fps)
        _positive("rig.row_time", self.row_time, strict=False)


@dataclass(frozen=True)
class ImuConfig:
    """IMU rate (Hz) and error model (:class:`~visfm_gtsam.sim.ImuNoise`): densities and random walks per
    sqrt(Hz), defaults :data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`; biases in gtsam sign."""

    rate: float = 800.0
    gyro_noise_density: float = EUROC_IMU_NOISE.gyro_noise_density   # rad/s/sqrt(Hz)
    acc_noise_density: float = EUROC_IMU_NOISE.acc_noise_density     # m/s^2/sqrt(Hz)
    gyro_random_walk: float = EUROC_IMU_NOISE.gyro_random_walk       # rad/s^2/sqrt(Hz)
    acc_random_walk: float = EUROC_IMU_NOISE.acc_random_walk         # m/s^3/sqrt(Hz)
    acc_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)   # m/s^2
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s

    def __post_init__(self):
        _positive("imu.rate", self.rate)
        for name in ("gyro_noise_density", "acc_noise_density", "gyro_random_walk", "acc_random_walk"):
            _positive(f"imu.{name}", getattr(self, name), strict=False)
        for name in ("acc_bias", "gyro_bias"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ConfigError(f"imu.{name}", "three finite numbers", repr(getattr(self, name)))

    @property
    def noise(self) -> ImuNoise:
        """The full error model: white noise, bias random walks and the initial biases."""
        return ImuNoise(gyro_noise_density=self.gyro_noise_density, gyro_random_walk=self.gyro_random_walk,
                        acc_noise_density=self.acc_noise_density, acc_random_walk=self.acc_random_walk,
                        gyro_bias=self.gyro_bias, acc_bias=self.acc_bias)

    @property
    def biases_only(self) -> ImuNoise:
        """Noise-free, with the constant biases (the shared sequence; noise is drawn per realisation)."""
        return ImuNoise(gyro_bias=self.gyro_bias, acc_bias=self.acc_bias)


@functools.lru_cache(maxsize=8)
def build_sequence(sequence: SequenceConfig, rig: RigConfig, imu: ImuConfig) -> SimSequence:
    """The sequence (noise-free IMU plus constant biases; noise is drawn per realisation)."""
    traj = walking_trajectory(np.random.default_rng(sequence.seed), speed=sequence.speed, gravity=sequence.gravity)
    r = make_rig(stereo=rig.stereo, baseline=rig.baseline, focal=rig.focal, row_time=rig.row_time)
    return SimSequence(traj, r, duration=sequence.duration, imu_rate=imu.rate, fps=rig.fps,
                       imu_noise=imu.biases_only)


def window_ids(seq: SimSequence, n_frames: int, max_stride: int, step: int, min_speed: float,
               with_candidates: bool = False):
    """Start frames of the windows used: every ``step``-th complete window of
    ``n_frames`` frames at the largest stride, true speed at the first frame >= ``min_speed``.

    ``with_candidates``: also return the start frames before the speed filter.
    """
    starts = seq.window_starts(n_frames, max_stride, step)
    t0 = seq.frame_times[starts]
    speed = np.linalg.norm(seq.traj.velocity(t0), axis=1) if starts.size else np.zeros(0)
    kept = starts[speed >= min_speed]
    return (kept, starts) if with_candidates else kept


def realisation_seed(seed: int, window_id: int, realisation: int) -> int:
    """64-bit seed of realisation ``realisation`` of window ``window_id`` in a run seeded ``seed``."""
    ss = np.random.SeedSequence(seed, spawn_key=(int(window_id), int(realisation)))
    return int(ss.generate_state(1, np.uint64)[0])


def realisation_rngs(task_seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(scene rng: point depths and pixel noise, IMU noise rng) of one realisation."""
    a, b = np.random.SeedSequence(task_seed).spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


def simulate(seq: SimSequence, imu: ImuConfig, start: int, n_frames: int, stride: int, *, task_seed: int,
             sigma_px: float, n_points: int, reference: WindowReference) -> SimWindow:
    """One realisation: a noisy IMU drawn over the window span, then the window itself.

    The scene generator is independent of the IMU draw, so with the same
    ``task_seed`` the point depths (and the unit pixel noise, scaled by
    ``sigma_px``) are the same at every setting of a sweep.
    """
    rng_scene, rng_imu = realisation_rngs(task_seed)
    ft = seq.frame_times
    t0 = float(ft[start])
    last = float(ft[start + stride * (n_frames - 1)])
    readout = max(c.row_time * (c.height or 0) for c in seq.rig.cameras)
    pad = 3.0 / imu.rate
    imu_data = sample_imu(seq.traj, max(t0 - pad, 0.0), last + readout + pad, imu.rate, imu.noise, rng_imu)
    return seq.window(start, n_frames, stride, rng=rng_scene, sigma_px=sigma_px, n_points=n_points,
                      reference=reference.value, imu=imu_data)
