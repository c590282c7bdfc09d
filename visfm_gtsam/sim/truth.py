"""Exact kinematic terms from a simulated trajectory (for algebra tests).

:class:`TruthKinematics` satisfies eq. (3) *exactly* for the true state: it
returns the true rotation ``R_I(t)``, a position-basis matrix ``B(t)`` (from
integrating the noise-free IMU; any full-rank choice would do) and
``S(t) = p_I(t) - dt v0 - dt^2/2 g0 + B(t) b_a`` built from the true IMU
position, so that ``p_I = dt v0 + dt^2/2 g0 + S - B b_a`` holds to rounding.
Fed to a solver, it isolates the algebra from integration error.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import ImuKinematics, KinematicTerms
from .scene import WindowTruth, sample_imu
from .trajectory import Trajectory

__all__ = ["TruthKinematics"]


class TruthKinematics:
    def __init__(self, traj: Trajectory, truth: WindowTruth, t_end: float, rate: float = 2000.0):
        self.t0 = truth.t0
        self.traj = traj
        self.truth = truth
        imu = sample_imu(traj, truth.t0 - 0.01, t_end + 0.01, rate)
        self._basis = ImuKinematics(imu, truth.t0, t_end)

    def at(self, t) -> KinematicTerms:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        R, p = self.truth.poses(self.traj, t)
        B = self._basis.at(t).B
        dt = t - self.t0
        tr = self.truth
        S = p - dt[:, None] * tr.v0 - (0.5 * dt * dt)[:, None] * tr.g0 + B @ tr.acc_bias
        return KinematicTerms(dt, R, S, B)
