"""Ground-truth states (pose, velocity, biases) and their interpolation in time.

Frames: ``w`` = the dataset's world frame (EuRoC: z up, gravity [0, 0, -g]);
the body is the IMU.  Biases follow gtsam and EuRoC:
``corrected = measured - bias`` (checked on EuRoC V1_02: the IMU gyro minus
the ground-truth gyro bias matches the ground-truth angular rate, and the same
for the accelerometer against the differentiated ground-truth velocity).

:meth:`GroundTruth.at` interpolates: rotation by slerp between the two
neighbouring samples, position, velocity and biases linearly.  At a sample
time it returns that sample exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import float_array
from ..errors import InputError
from ..lie import quat_to_rot

__all__ = ["GroundTruth", "GroundTruthStates", "slerp"]


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (n, 4) [w, x, y, z] at fractions alpha (n,).

    Takes the short way (flips q1 when q0 . q1 < 0).  Exact at alpha = 0 and 1;
    normalized linear interpolation below 1e-8 rad apart.
    """
    q1_given = q1
    dot = np.einsum("ni,ni->n", q0, q1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-8
    s = np.sin(np.where(small, 1.0, theta))
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / s)
    w1 = np.where(small, alpha, np.sin(alpha * theta) / s)
    out = w0[:, None] * q0 + w1[:, None] * q1
    renorm = small & (alpha != 0) & (alpha != 1)
    if np.any(renorm):
        out[renorm] /= np.linalg.norm(out[renorm], axis=1, keepdims=True)
    end = alpha == 1
    out[end] = q1_given[end]
    return out


@dataclass(frozen=True, eq=False)
class GroundTruthStates:
    """States at given times (the output of :meth:`GroundTruth.at`).

    t (n,) s; p_w (n, 3) m, IMU position in the world; q_w (n, 4) [w, x, y, z]
    and R_w (n, 3, 3): IMU orientation in the world (x_w = R_w x_imu + p_w);
    v_w (n, 3) m/s; gyro_bias (n, 3) rad/s and acc_bias (n, 3) m/s^2 in the
    IMU frame, ``corrected = measured - bias``.
    """

    t: np.ndarray
    p_w: np.ndarray
    q_w: np.ndarray
    R_w: np.ndarray
    v_w: np.ndarray
    gyro_bias: np.ndarray
    acc_bias: np.ndarray

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Ground-truth trajectory of the IMU (body) frame.

    t (n,) s, strictly increasing (EuRoC reader: seconds from the first IMU
    sample); p_w (n, 3) m; q_w (n, 4) unit quaternions [w, x, y, z] of R_w;
    R_w (n, 3, 3) derived from q_w when not given; v_w (n, 3) m/s, world frame;
    gyro_bias (n, 3) rad/s, acc_bias (n, 3) m/s^2: IMU frame, gtsam/EuRoC sign
    ``corrected = measured - bias``.
    """

    t: np.ndarray
    p_w: np.ndarray
    q_w: np.ndarray
    v_w: np.ndarray
    gyro_bias: np.ndarray
    acc_bias: np.ndarray
    R_w: np.ndarray | None = None

    def __post_init__(self):
        sizes: dict = {}
        t = float_array("ground_truth.t", self.t, ("n",), sizes)
        if t.shape[0] < 2:
            raise InputError("ground_truth.t", "at least 2 samples", f"{t.shape[0]}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise InputError("ground_truth.t", "strictly increasing times",
                             f"{float(t[i + 1])!r} after {float(t[i])!r} at index {i + 1}")
        q = float_array("ground_truth.q_w", self.q_w, ("n", 4), sizes)
        qn = np.linalg.norm(q, axis=1)
        if np.any(np.abs(qn - 1.0) > 1e-6):
            i = int(np.argmax(np.abs(qn - 1.0)))
            raise InputError("ground_truth.q_w", "unit quaternions (|q| = 1 within 1e-6)",
                             f"|q| = {qn[i]:.8g} at index {i}")
        vals = {"t": t, "q_w": q}
        for name in ("p_w", "v_w", "gyro_bias", "acc_bias"):
            vals[name] = float_array(f"ground_truth.{name}", getattr(self, name), ("n", 3), sizes)
        if self.R_w is None:
            R = quat_to_rot(q)
            R.setflags(write=False)
        else:
            R = float_array("ground_truth.R_w", self.R_w, ("n", 3, 3), sizes)
        vals["R_w"] = R
        for k, v in vals.items():
            object.__setattr__(self, k, v)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def t_start(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def covers(self, t_start: float, t_end: float) -> bool:
        """True when [t_start, t_end] lies inside the ground-truth time span."""
        return bool(self.t[0] <= t_start and t_end <= self.t[-1])

    def at(self, t) -> GroundTruthStates:
        """States at times t (scalar or (m,), s, inside [t_start, t_end]).

        Rotation: slerp between the neighbouring samples; position, velocity
        and biases: linear.  Exact at the sample times.  Returns
        :class:`GroundTruthStates` with arrays of length m (1 for a scalar).
        """
        tq = float_array("t", np.atleast_1d(t), (None,))
        if tq.size and (tq.min() < self.t[0] or tq.max() > self.t[-1]):
            bad = tq[(tq < self.t[0]) | (tq > self.t[-1])][0]
            raise InputError("t", f"times inside the ground truth [{float(self.t[0])!r}, {float(self.t[-1])!r}] s",
                             repr(float(bad)))
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, len(self) - 2)
        t0, t1 = self.t[i], self.t[i + 1]
        a = (tq - t0) / (t1 - t0)

        def lerp(x):
            return (1.0 - a)[:, None] * x[i] + a[:, None] * x[i + 1]

        q = slerp(self.q_w[i], self.q_w[i + 1], a)
        return GroundTruthStates(t=tq, p_w=lerp(self.p_w), q_w=q, R_w=quat_to_rot(q), v_w=lerp(self.v_w),
                                 gyro_bias=lerp(self.gyro_bias), acc_bias=lerp(self.acc_bias))
