"""Keyframe selection of the VIO smoother: when a frame becomes a keyframe.

:class:`KeyframePolicy` decides for every frame, from the time since the last keyframe, the camera-0
features the frame shares with it and the rotation between the two (the smoother's IMU
prediction).  A frame is a keyframe when

1. at least ``min_dt`` has passed since the last keyframe, and
2. ``max_dt`` has passed, or (unless the platform is known to be at rest)
3. the last keyframe had no camera-0 features, or fewer than ``track_ratio`` of them are still
   tracked (none at all included), or
4. the median rotation-compensated parallax of the shared features reaches ``parallax_deg``: each
   current ray is rotated into the last keyframe's camera by the predicted rotation, so a pure
   rotation gives no parallax.

Times are compared with a slack of :data:`DT_TOL` (frame times on a grid are sums of floats).
The policy keeps only the last keyframe's camera-0 features (point id -> normalized xy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import finite_scalar
from ..errors import InputError

__all__ = ["KeyframeConfig", "KeyframePolicy", "DT_TOL"]

#: Slack on the keyframe time rules, s (0.3 - 0.0 is 0.29999999999999993: frame times on a grid are not exact).
DT_TOL = 1e-9


@dataclass(frozen=True)
class KeyframeConfig:
    """The keyframe rules (module docstring), section ``smoother.keyframes``.

    min_dt, max_dt: the least and the most time between keyframes, s; parallax_deg: median
    rotation-compensated parallax (camera 0) that makes a keyframe, deg; track_ratio: a frame that
    still sees fewer than this share of the last keyframe's camera-0 features is a keyframe.
    """

    min_dt: float = 0.1
    max_dt: float = 0.5
    parallax_deg: float = 1.5
    track_ratio: float = 0.6

    def __post_init__(self):
        for name in ("min_dt", "max_dt", "parallax_deg"):
            finite_scalar(f"smoother.keyframes.{name}", getattr(self, name), positive=True)
        finite_scalar("smoother.keyframes.track_ratio", self.track_ratio, nonneg=True)
        if self.max_dt < self.min_dt:
            raise InputError("smoother.keyframes.max_dt", f">= keyframes.min_dt = {self.min_dt}", repr(self.max_dt))
        if self.track_ratio > 1:
            raise InputError("smoother.keyframes.track_ratio", "a fraction in [0, 1]", repr(self.track_ratio))


class KeyframePolicy:
    """The keyframe decision of :class:`visfm_gtsam.vio.smoother.VioSmoother` (module docstring).

    config: the rules; b_R_c0: rotation of camera 0 in the IMU frame (3, 3).
    """

    def __init__(self, config: KeyframeConfig, b_R_c0: np.ndarray):
        self.config = config
        self._b_R_c = np.asarray(b_R_c0, dtype=float)
        self._last_obs: dict = {}  # the last keyframe's camera-0 features: point id -> normalized xy (2,)

    def remember(self, features: dict) -> None:
        """The camera-0 features (point id -> normalized xy (2,)) of the keyframe just made."""
        self._last_obs = features

    def decide(self, dt: float, cam, pid, xy, kf_R_b: np.ndarray, zero_velocity: bool) -> bool:
        """Whether a frame is a keyframe.

        dt: time since the last keyframe, s; cam (n,), pid (n,), xy (n, 2) normalized: the frame's
        observations; kf_R_b (3, 3): the body rotation at the frame expressed in the last keyframe's body
        frame (b_kf <- b_now); zero_velocity: the platform is known to be at rest (only the time rules act).
        """
        c = self.config
        dt = dt + DT_TOL
        if dt < c.min_dt:
            return False
        if dt >= c.max_dt:
            return True
        if zero_velocity:
            return False
        m = cam == 0
        prev = self._last_obs
        if not prev:
            return True
        common = [(i, prev[p]) for i, p in zip(np.flatnonzero(m), pid[m]) if p in prev]
        if len(common) < c.track_ratio * len(prev):
            return True
        if not common:
            return True
        # rotation-compensated parallax in camera 0: the current rays in the keyframe's camera
        ckf_R_c = self._b_R_c.T @ kf_R_b @ self._b_R_c
        idx = np.array([i for i, _ in common])
        a = np.column_stack([xy[idx], np.ones(idx.size)])
        b = np.column_stack([np.array([x for _, x in common]), np.ones(idx.size)])
        a = (a / np.linalg.norm(a, axis=1, keepdims=True)) @ ckf_R_c.T
        b = b / np.linalg.norm(b, axis=1, keepdims=True)
        ang = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))
        return bool(np.median(ang) >= c.parallax_deg)
