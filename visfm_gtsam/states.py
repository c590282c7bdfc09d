"""A trajectory of navigation states: the typed result of the smoother and of the VIO run.

:class:`StateTrajectory` holds n states in time order, each the IMU (body) frame
in a gravity-aligned world (z up, gravity -z):

* ``t`` (n,) s; ``R_wb`` (n, 3, 3) body orientation in the world; ``p_w`` (n, 3) m
  body position; ``v_w`` (n, 3) m/s body velocity, world frame;
* ``acc_bias``, ``gyro_bias`` (n, 3), gtsam sign (``corrected = measured - bias``),
  m/s^2 and rad/s.

It converts to TUM rows (``t tx ty tz qx qy qz qw``) for evo and ground-truth
tools.  numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import float_array
from .errors import InputError
from .lie import rot_to_quat

__all__ = ["StateTrajectory"]


@dataclass(frozen=True, eq=False)
class StateTrajectory:
    """n navigation states (see the module doc); arrays read-only, validated at construction."""

    t: np.ndarray
    R_wb: np.ndarray
    p_w: np.ndarray
    v_w: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray

    def __post_init__(self):
        sizes: dict = {}
        for name, shape in (("t", ("n",)), ("R_wb", ("n", 3, 3)), ("p_w", ("n", 3)), ("v_w", ("n", 3)),
                            ("acc_bias", ("n", 3)), ("gyro_bias", ("n", 3))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.size == 0:
                a = a.reshape((0,) + tuple(3 for _ in shape[1:]))
            object.__setattr__(self, name, float_array(f"states.{name}", a, shape, sizes))
        if self.t.shape[0] > 1 and np.any(np.diff(self.t) < 0):
            i = int(np.argmax(np.diff(self.t) < 0)) + 1
            raise InputError("states.t", "times in non-decreasing order", f"{self.t[i]!r} after {self.t[i - 1]!r}")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def empty(cls) -> "StateTrajectory":
        z = np.zeros((0, 3))
        return cls(np.zeros(0), np.zeros((0, 3, 3)), z, z, z, z)

    @classmethod
    def from_states(cls, states) -> "StateTrajectory":
        """From objects with ``t, R_wb, p_w, v_w, acc_bias, gyro_bias`` (e.g. FrameEstimate), in order."""
        states = list(states)
        if not states:
            return cls.empty()
        return cls(*(np.array([getattr(s, k) for s in states], dtype=float) for k in
                     ("t", "R_wb", "p_w", "v_w", "acc_bias", "gyro_bias")))

    @classmethod
    def concatenate(cls, parts) -> "StateTrajectory":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                     ("t", "R_wb", "p_w", "v_w", "acc_bias", "gyro_bias")))

    def select(self, index) -> "StateTrajectory":
        """The states at a boolean mask or integer index array (order kept as given)."""
        idx = np.asarray(index)
        if idx.dtype == bool and idx.shape != self.t.shape:
            raise InputError("index", f"a boolean mask of shape {self.t.shape}", f"shape {idx.shape}")
        return StateTrajectory(self.t[idx], self.R_wb[idx], self.p_w[idx], self.v_w[idx], self.acc_bias[idx],
                               self.gyro_bias[idx])

    def tum_rows(self, t_offset: float = 0.0) -> np.ndarray:
        """(n, 8) rows ``t tx ty tz qx qy qz qw`` (Hamilton quaternion, scalar last), times + t_offset s."""
        q_wxyz = rot_to_quat(self.R_wb) if len(self) else np.zeros((0, 4))
        return np.column_stack([self.t + float(t_offset), self.p_w, q_wxyz[:, 1:4], q_wxyz[:, 0]])
