"""Small geometric helpers of the front end (numpy only, vectorised).

1. :func:`gyro_rotation`: ``b0_R_b1``, the IMU rotation between two times from
   the integrated gyroscope (linear interpolation at the ends, midpoint rule,
   ``so3_exp`` per interval).
2. :func:`camera_rotation`: ``c1_R_c0 = c_R_b b1_R_b0 b_R_c`` for one camera.
3. :func:`rotate_pixels`: the infinite homography on undistorted coordinates,
   re-distorted, so it also holds for fisheye lenses.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..lie import so3_exp
from ..types import Camera, ImuData, distort_normalized, undistort_pixels

__all__ = ["gyro_rotation", "camera_rotation", "rotate_pixels", "homogeneous", "to_pixels_xy"]


def gyro_rotation(imu: ImuData, t0: float, t1: float, gyro_bias=None) -> np.ndarray:
    """``b0_R_b1`` (3, 3): orientation of the IMU at t1 in the IMU frame at t0.

    gyro_bias (3,) rad/s, gtsam sign (corrected = measured - bias).  The IMU
    must cover [t0, t1] (InputError otherwise).
    """
    if t1 < t0:
        raise InputError("t", f"a frame time after the previous one ({t0!r})", repr(t1))
    if imu.t[0] > t0 + 1e-9 or imu.t[-1] < t1 - 1e-9:
        raise InputError("imu.t", f"samples covering the frame interval [{t0!r}, {t1!r}]",
                         f"[{imu.t[0]!r}, {imu.t[-1]!r}]")
    if t1 == t0:
        return np.eye(3)
    inner = (imu.t > t0) & (imu.t < t1)
    ts = np.concatenate([[t0], imu.t[inner], [t1]])
    w = np.stack([np.interp(ts, imu.t, imu.gyro[:, k]) for k in range(3)], axis=1)
    if gyro_bias is not None:
        w = w - np.asarray(gyro_bias, dtype=float).reshape(1, 3)
    phi = 0.5 * (w[1:] + w[:-1]) * np.diff(ts)[:, None]
    R = np.eye(3)
    for Ri in so3_exp(phi):
        R = R @ Ri
    return R


def camera_rotation(camera: Camera, b0_R_b1: np.ndarray) -> np.ndarray:
    """``c1_R_c0`` (3, 3): maps a ray of the camera at t0 into the camera at t1."""
    b_R_c = camera.R_imu_cam
    return b_R_c.T @ b0_R_b1.T @ b_R_c


def homogeneous(xy: np.ndarray) -> np.ndarray:
    """(n, 2) normalized coordinates -> (n, 3) rays with z = 1."""
    return np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)


def to_pixels_xy(rays: np.ndarray) -> np.ndarray:
    """(n, 3) rays -> (n, 2) normalized coordinates x/z, y/z (NaN behind the camera)."""
    z = rays[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = rays[:, :2] / z
    xy[(z[:, 0] <= 1e-9)] = np.nan
    return xy


def rotate_pixels(camera: Camera, uv: np.ndarray, c1_R_c0: np.ndarray, xy: np.ndarray | None = None) -> np.ndarray:
    """Pixels (n, 2) of ``camera`` moved by the camera rotation ``c1_R_c0``.

    Undistort, rotate the ray (infinite homography K R K^-1 in normalized
    coordinates), re-distort.  Rays that leave the front half-space are NaN.
    xy: the pixels' undistorted coordinates (n, 2) when the caller has them (not undistorted again).
    """
    if uv.shape[0] == 0:
        return uv.copy()
    rays = homogeneous(undistort_pixels(camera, uv) if xy is None else xy) @ c1_R_c0.T
    xy = to_pixels_xy(rays)
    good = np.all(np.isfinite(xy), axis=1)
    out = np.full_like(uv, np.nan, dtype=np.float64)
    if np.any(good):
        out[good] = distort_normalized(camera, xy[good])
    return out
