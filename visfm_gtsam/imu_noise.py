"""The one IMU noise type: continuous-time densities and random walks, and where they came from.

Every stage that weighs IMU data takes an :class:`ImuNoiseModel`: the window
graph's preintegration and bias priors (``graph/build.py``), the smoother
(``vio/smoother.py``), the simulators that sample noisy IMU data
(``sim/``), and the readers that find a stated noise in a calibration
(``imu0/sensor.yaml``, Kalibr's ``imu.yaml``).  The fields are keyword-only,
so a call cannot mix up the order of the four values.

Units (the Kalibr / EuRoC convention):

* ``gyro_noise_density`` rad/s/sqrt(Hz), ``acc_noise_density`` m/s^2/sqrt(Hz):
  white noise; the per-sample standard deviation at rate f is ``density * sqrt(f)``;
* ``gyro_random_walk`` rad/s^2/sqrt(Hz), ``acc_random_walk`` m/s^3/sqrt(Hz):
  bias diffusion; over dt the bias moves by ``walk * sqrt(dt)`` (1 sigma);
* ``integration_sigma`` m/s^2/sqrt(Hz): gtsam's integration uncertainty (not
  a sensor property; the estimators' default);
* ``rate_hz``: the nominal sample rate the calibration states (None if not);
* ``source``: where the values came from -- ``"default"`` (the EuRoC values
  below), ``"calibration"`` (a file: ``path`` names it) or ``"caller"``;
* ``rest_scale``, ``rest_span``: the factor the values were raised by to the
  noise the recording itself shows while at rest, and that rest span (s), from
  :func:`measure_rest_noise` (1 and None: not raised).

A stated noise is a datasheet value, measured on a bench.  In operation the
sensor shakes (rotors, engines, a walking user), and that vibration is noise
to every estimator: on the embedded EuRoC V1_01 recording, 4 s on the ground
with the rotors running show 7.5x the datasheet's accelerometer and 8.2x its
gyroscope density at 0.05-0.2 s (the preintegration intervals of a window),
and the per-window estimate in flight on V1_02 says 2-9x (median 7x,
:mod:`visfm_gtsam.graph.noise`).  A window of 1-2 s cannot tell: it has too
few redundant IMU residuals to reject the stated noise, so it keeps it and is
over-confident (V1_01: velocity error 1.9x its std; 1.1x with the floor, and
more accurate: docs/consistency.md).  :func:`measure_rest_noise` finds a span
at rest in the recording's IMU stream and measures its effective white-noise
densities (Allan deviation); :func:`floor_at_rest` raises a model to them.

:data:`EUROC_IMU_NOISE` is the ADIS16448 of EuRoC's ``imu0/sensor.yaml``, the
default wherever no calibration states a noise; this module is the only place
these numbers are written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ._checks import finite_scalar
from .errors import InputError

__all__ = ["ImuNoiseModel", "EUROC_IMU_NOISE", "NOISE_SOURCES", "RestNoise", "measure_rest_noise", "floor_at_rest",
           "REST_MIN_SCALE", "sample_errors"]

#: The values of :attr:`ImuNoiseModel.source`.
NOISE_SOURCES = ("default", "calibration", "caller")

_DENSITIES = ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk")


@dataclass(frozen=True, kw_only=True)
class ImuNoiseModel:
    """Continuous-time IMU noise (see the module docstring for units); defaults: EuRoC's ADIS16448."""

    gyro_noise_density: float = 1.6968e-4
    gyro_random_walk: float = 1.9393e-5
    acc_noise_density: float = 2.0e-3
    acc_random_walk: float = 3.0e-3
    integration_sigma: float = 1e-4
    rate_hz: float | None = None
    source: str = "default"
    path: str | None = None
    rest_scale: float = 1.0
    rest_span: tuple[float, float] | None = None

    def __post_init__(self):
        for name in _DENSITIES:
            object.__setattr__(self, name, finite_scalar(f"imu.{name}", getattr(self, name), nonneg=True))
        object.__setattr__(self, "integration_sigma",
                           finite_scalar("imu.integration_sigma", self.integration_sigma, positive=True))
        object.__setattr__(self, "rate_hz", finite_scalar("imu.rate_hz", self.rate_hz, positive=True,
                                                          allow_none=True))
        if self.source not in NOISE_SOURCES:
            raise InputError("imu.source", f"one of {', '.join(NOISE_SOURCES)}", repr(self.source))
        if self.path is not None and not isinstance(self.path, str):
            raise InputError("imu.path", "None or a file path (str)", repr(self.path))
        if finite_scalar("imu.rest_scale", self.rest_scale, positive=True) < 1.0:
            raise InputError("imu.rest_scale", "a factor >= 1 (the noise is only ever raised to the rest level)",
                             repr(self.rest_scale))

    @property
    def usable(self) -> bool:
        """Whether every density and random walk is positive (an estimator needs all four)."""
        return all(getattr(self, n) > 0 for n in _DENSITIES)

    @property
    def zero(self) -> bool:
        """Whether every density and random walk is zero (a noise-free simulation)."""
        return all(getattr(self, n) == 0 for n in _DENSITIES)

    def scaled(self, factor: float) -> "ImuNoiseModel":
        """Every density and random walk times ``factor`` (e.g. a consumer-grade IMU from EuRoC's)."""
        factor = finite_scalar("factor", factor, nonneg=True)
        return dataclasses.replace(self, source="caller", path=None,
                                   **{n: getattr(self, n) * factor for n in _DENSITIES})

    def raised(self, scale: float) -> "ImuNoiseModel":
        """Every density, random walk and the integration sigma times ``scale`` (covariances by its square),
        source and path kept: the same sensor found noisier (at rest, :func:`floor_at_rest`; by a window,
        :mod:`visfm_gtsam.graph.noise`)."""
        scale = finite_scalar("scale", scale, positive=True)
        if scale == 1.0:
            return self
        return dataclasses.replace(self, **{n: scale * getattr(self, n) for n in (*_DENSITIES, "integration_sigma")})

    def describe(self) -> str:
        """One line for summaries: the source and the four values."""
        where = f" ({self.path})" if self.path else ""
        if self.rest_span is not None:
            where += (f", raised {self.rest_scale:.3g}x to the noise at rest "
                      f"{self.rest_span[0]:.2f}-{self.rest_span[1]:.2f} s")
        return (f"{self.source}{where}: gyro {self.gyro_noise_density:.3g} rad/s/sqrt(Hz), walk "
                f"{self.gyro_random_walk:.3g}; acc {self.acc_noise_density:.3g} m/s^2/sqrt(Hz), walk "
                f"{self.acc_random_walk:.3g}")


#: EuRoC's ADIS16448 (``imu0/sensor.yaml`` of every EuRoC sequence): the default.
EUROC_IMU_NOISE = ImuNoiseModel()


def sample_errors(noise: ImuNoiseModel, n: int, rate: float, rng: np.random.Generator) -> tuple:
    """One draw of ``noise``'s errors on ``n`` samples at ``rate`` Hz: (gyro white, acc white, gyro bias walk,
    acc bias walk), each (n, 3) (rad/s, m/s^2).  White noise: std ``density * sqrt(rate)`` per sample; a walk
    is zero at the first sample and moves by ``walk / sqrt(rate)`` per sample (zeros without a random walk).
    Draw order: gyro white, acc white, gyro walk increments (only with a gyro random walk), acc walk
    increments (only with an acc random walk), the first increment discarded."""
    shape = (n, 3)
    sq = np.sqrt(rate)
    out = [rng.normal(0.0, noise.gyro_noise_density * sq, shape), rng.normal(0.0, noise.acc_noise_density * sq, shape)]
    for walk in (noise.gyro_random_walk, noise.acc_random_walk):
        w = np.zeros(shape)
        if walk > 0:
            steps = rng.normal(0.0, walk / sq, shape)
            steps[0] = 0.0
            w = np.cumsum(steps, axis=0)
        out.append(w)
    return tuple(out)


#: a rest span's noise raises the model only above this factor (a 2 s span measures the densities at
#: 0.05-0.2 s to ~20 %: below 1.5x the difference is within the measurement's own error)
REST_MIN_SCALE = 1.5
#: the Allan-deviation intervals, s: the spacing of a window's keyframes to the span of its bias states
REST_TAUS = (0.05, 0.1, 0.2)


@dataclass(frozen=True)
class RestNoise:
    """Effective white-noise densities of an IMU span at rest (:func:`measure_rest_noise`).

    t_start, t_end: the span, s (the IMU's clock); gyro_density rad/s/sqrt(Hz), acc_density
    m/s^2/sqrt(Hz): the median over the axes and :data:`REST_TAUS` of sigma_Allan(tau) sqrt(tau)."""

    t_start: float
    t_end: float
    gyro_density: float
    acc_density: float

    def scale_over(self, noise: ImuNoiseModel) -> float:
        """The smaller of the two density ratios rest / ``noise`` (how far the model is below it)."""
        return float(min(self.gyro_density / noise.gyro_noise_density, self.acc_density / noise.acc_noise_density))


def _allan_density(x: np.ndarray, rate: float, tau: float) -> np.ndarray:
    """Per axis sigma_Allan(tau) sqrt(tau) (overlapping Allan deviation of the samples x (n, 3))."""
    m = max(int(round(tau * rate)), 1)
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    avg = (c[m:] - c[:-m]) / m
    d = avg[m:] - avg[:-m]
    return np.sqrt(0.5 * np.mean(d * d, axis=0) * tau)


def measure_rest_noise(t, gyro, acc, *, block: float = 0.25, min_duration: float = 2.0,
                       max_duration: float = 30.0, gyro_tol: float = 0.03, acc_tol: float = 0.15,
                       gravity: float = 9.81, gravity_tol: float = 0.5) -> RestNoise | None:
    """The longest span of an IMU stream at rest and its effective noise densities, or None.

    t (K,) s increasing, gyro (K, 3) rad/s, acc (K, 3) m/s^2 (e.g. an ``ImuData``'s arrays).

    1. The stream is cut into blocks of ``block`` s; a block's mean angular rate and specific force
       average the noise (vibration included) away but not a motion.
    2. A span at rest: consecutive blocks whose means stay within ``gyro_tol`` rad/s and ``acc_tol``
       m/s^2 of the span's median block, with |specific force| within ``gravity_tol`` of ``gravity``;
       the longest such span of at least ``min_duration`` s (one block trimmed at each end: the
       transitions) is measured; a span stops growing at ``max_duration`` s (enough samples, and
       a long recording at rest costs no more).
    3. Effective densities: the median over the axes and :data:`REST_TAUS` of the Allan deviation
       times sqrt(tau) (a white density's value at every tau; vibration that averages out faster
       than white noise shows less at longer tau).

    None when no span at rest is long enough or the stream's sampling is irregular (gaps over 3x the
    median interval inside the span).  A hand holding a phone "still" moves: its span may pass the
    tolerances, and its tremor then counts as noise (conservative, never over-confident).
    """
    t = np.asarray(t, dtype=float)
    gyro, acc = np.asarray(gyro, dtype=float), np.asarray(acc, dtype=float)
    if t.ndim != 1 or t.shape[0] < 10 or gyro.shape != (t.shape[0], 3) or acc.shape != (t.shape[0], 3):
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    rate = 1.0 / dt
    n = max(int(round(block * rate)), 1)
    nb = t.shape[0] // n
    if nb < 3:
        return None
    mg = gyro[:nb * n].reshape(nb, n, 3).mean(axis=1)
    ma = acc[:nb * n].reshape(nb, n, 3).mean(axis=1)
    level = np.abs(np.linalg.norm(ma, axis=1) - gravity) <= gravity_tol
    best = (0, 0)
    max_blocks = max(int(max_duration / (n * dt)), 3)
    i = 0
    while i < nb:  # greedy: extend a span while its blocks agree with its running median
        if not level[i]:
            i += 1
            continue
        j = i + 1
        while j < nb and level[j] and j - i < max_blocks:
            cg, ca = np.median(mg[i:j + 1], axis=0), np.median(ma[i:j + 1], axis=0)
            if (np.abs(mg[i:j + 1] - cg).max() > gyro_tol) or (np.abs(ma[i:j + 1] - ca).max() > acc_tol):
                break
            j += 1
        if j - i > best[1] - best[0]:
            best = (i, j)
        i = j
    b0, b1 = best[0] + 1, best[1] - 1  # the transitions trimmed
    if (b1 - b0) * n * dt < min_duration:
        return None
    s = slice(b0 * n, b1 * n)
    if np.diff(t[s]).max() > 3.0 * dt:
        return None
    g = np.median([_allan_density(gyro[s], rate, tau) for tau in REST_TAUS])
    a = np.median([_allan_density(acc[s], rate, tau) for tau in REST_TAUS])
    return RestNoise(t_start=float(t[s][0]), t_end=float(t[s][-1]), gyro_density=float(g), acc_density=float(a))


def floor_at_rest(noise: ImuNoiseModel, rest: RestNoise | None, max_scale: float = 20.0) -> ImuNoiseModel:
    """``noise`` with every density, random walk and the integration sigma raised by the factor
    ``rest.scale_over(noise)`` (at most ``max_scale``) when it exceeds :data:`REST_MIN_SCALE`; else
    ``noise`` unchanged.  One factor for all values, like the per-window estimate
    (:mod:`visfm_gtsam.graph.noise`); the smaller of the gyroscope and accelerometer ratios, so that
    neither sensor is made noisier than it was measured."""
    if rest is None:
        return noise
    s = min(rest.scale_over(noise), float(max_scale))
    if not s > REST_MIN_SCALE:
        return noise
    return dataclasses.replace(noise.raised(s), rest_scale=float(s), rest_span=(rest.t_start, rest.t_end))
