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
  below), ``"calibration"`` (a file: ``path`` names it) or ``"caller"``.

:data:`EUROC_IMU_NOISE` is the ADIS16448 of EuRoC's ``imu0/sensor.yaml``, the
default wherever no calibration states a noise; this module is the only place
these numbers are written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ._checks import finite_scalar
from .errors import InputError

__all__ = ["ImuNoiseModel", "EUROC_IMU_NOISE", "NOISE_SOURCES"]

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

    def describe(self) -> str:
        """One line for summaries: the source and the four values."""
        where = f" ({self.path})" if self.path else ""
        return (f"{self.source}{where}: gyro {self.gyro_noise_density:.3g} rad/s/sqrt(Hz), walk "
                f"{self.gyro_random_walk:.3g}; acc {self.acc_noise_density:.3g} m/s^2/sqrt(Hz), walk "
                f"{self.acc_random_walk:.3g}")


#: EuRoC's ADIS16448 (``imu0/sensor.yaml`` of every EuRoC sequence): the default.
EUROC_IMU_NOISE = ImuNoiseModel()
