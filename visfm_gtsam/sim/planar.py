"""Images of a textured plane with exact correspondences, to test and benchmark the front end.

The world plane ``z = depth_m`` carries a texture of ``texel_m`` metres per
texel centred on the origin.  A camera of the rig, posed by the body pose
``(w_R_b, w_p_b)`` and its ``T_imu_cam``, sees at distorted pixel uv the plane
point hit by the pixel's ray: the image is ``cv2.remap`` of the texture at
those texture coordinates, so lens distortion (radtan or equidistant) and
rolling shutter (one body pose per image row) come out exact.  The same ray
casting maps a pixel of one view to its exact pixel in another
(:meth:`PlanarScene.transfer`).

Motions are callables ``pose(t (n,)) -> (w_R_b (n, 3, 3), w_p_b (n, 3))``;
:func:`constant_twist` builds one with constant body angular and linear
velocity and :func:`constant_twist_imu` its exact gyroscope samples.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from ..errors import InputError
from ..lie import so3_exp
from ..types import ImuData, Rig, distort_normalized, undistort_pixels


def _rays_z1(xy: np.ndarray) -> np.ndarray:
    """(n, 2) normalized coordinates -> (n, 3) rays with z = 1."""
    return np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)

__all__ = ["random_texture", "PlanarScene", "constant_twist", "constant_twist_imu"]

Pose = Callable[[np.ndarray], tuple]


def random_texture(rng: np.random.Generator, size: int = 2048) -> np.ndarray:
    """(size, size) uint8 texture: random blocks at several scales, lightly blurred (corner-rich)."""
    acc = np.zeros((size, size), np.float32)
    for cells, weight in ((16, 0.35), (48, 0.35), (160, 0.3)):
        small = rng.random((cells, cells)).astype(np.float32)
        acc += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_NEAREST)
    acc = cv2.GaussianBlur(acc, (0, 0), 1.2)
    acc = (acc - acc.min()) / max(float(acc.max() - acc.min()), 1e-6)
    return np.clip(20 + 215 * acc, 0, 255).astype(np.uint8)


def constant_twist(omega_b, v_b=(0.0, 0.0, 0.0), w_R_b0=None) -> Pose:
    """Body motion with constant angular velocity omega_b (rad/s, body frame) and
    constant velocity v_b (m/s, expressed in the body frame at t = 0), from the origin."""
    omega_b = np.asarray(omega_b, dtype=float)
    v_b = np.asarray(v_b, dtype=float)
    R0 = np.eye(3) if w_R_b0 is None else np.asarray(w_R_b0, dtype=float)

    def pose(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        R = R0[None] @ so3_exp(t[:, None] * omega_b[None])
        p = t[:, None] * (R0 @ v_b)[None]
        return R, p

    return pose


def constant_twist_imu(omega_b, t0: float, t1: float, rate_hz: float = 200.0) -> ImuData:
    """Exact gyroscope samples of :func:`constant_twist` over [t0, t1] (acc: 9.81 on z, unused)."""
    t = np.arange(t0, t1 + 0.5 / rate_hz, 1.0 / rate_hz)
    if t.size < 2:
        t = np.array([t0, t1])
    gyro = np.tile(np.asarray(omega_b, dtype=float), (t.size, 1))
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    return ImuData(t, gyro, acc)


class PlanarScene:
    """A textured plane z = depth_m (world) seen by the cameras of ``rig`` (each needs K, width, height)."""

    def __init__(self, rig: Rig, texture: np.ndarray, depth_m: float = 3.0, texel_m: float = 0.004):
        for i, c in enumerate(rig.cameras):
            if c.K is None or c.width is None or c.height is None:
                raise InputError(f"rig.cameras[{i}]", "K, width and height", "missing")
        if texture.ndim != 2:
            raise InputError("texture", "a 2-D grayscale texture", f"shape {texture.shape}")
        self.rig = rig
        self.texture = texture
        self.depth_m = float(depth_m)
        self.texel_m = float(texel_m)
        self._rays = []
        for c in rig.cameras:
            v, u = np.mgrid[0:c.height, 0:c.width]
            uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
            self._rays.append(_rays_z1(undistort_pixels(c, uv)).reshape(c.height, c.width, 3))

    def _cam_pose(self, cam: int, w_R_b, w_p_b):
        c = self.rig.cameras[cam]
        return w_R_b @ c.R_imu_cam, w_R_b @ c.p_imu_cam + w_p_b

    def _hit(self, rays_c, w_R_c, w_p_c):
        """World points (n, 3) on the plane of camera rays (n, 3) with per-ray poses (n, 3, 3), (n, 3)."""
        d = np.einsum("nij,nj->ni", w_R_c, rays_c)
        s = (self.depth_m - w_p_c[:, 2]) / d[:, 2]
        return w_p_c + s[:, None] * d

    def _row_poses(self, cam: int, t: float, rows: np.ndarray, pose: Pose):
        c = self.rig.cameras[cam]
        w_R_b, w_p_b = pose(t + rows * c.row_time)
        return self._cam_pose(cam, w_R_b, w_p_b)

    def render(self, t: float, pose: Pose) -> list:
        """One uint8 image per camera for the frame starting at time t (s)."""
        out = []
        h_t, w_t = self.texture.shape
        for k, c in enumerate(self.rig.cameras):
            rows = np.arange(c.height, dtype=float)
            w_R_c, w_p_c = self._row_poses(k, t, rows, pose)
            d = np.einsum("hij,hwj->hwi", w_R_c, self._rays[k])
            s = (self.depth_m - w_p_c[:, None, 2]) / d[..., 2]
            X = w_p_c[:, None, :2] + s[..., None] * d[..., :2]
            mx = (X[..., 0] / self.texel_m + 0.5 * (w_t - 1)).astype(np.float32)
            my = (X[..., 1] / self.texel_m + 0.5 * (h_t - 1)).astype(np.float32)
            out.append(cv2.remap(self.texture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT))
        return out

    def transfer(self, uv_a: np.ndarray, cam_a: int, t_a: float, cam_b: int, t_b: float, pose: Pose,
                 iterations: int = 5) -> np.ndarray:
        """Exact pixels (n, 2) in (cam_b, frame t_b) of pixels uv_a (n, 2) of (cam_a, frame t_a).

        Rolling shutter: the target row (hence time) is found by fixed-point iteration.
        """
        uv_a = np.asarray(uv_a, dtype=float).reshape(-1, 2)
        ca, cb = self.rig.cameras[cam_a], self.rig.cameras[cam_b]
        w_R_c, w_p_c = self._row_poses(cam_a, t_a, uv_a[:, 1], pose)
        X = self._hit(_rays_z1(undistort_pixels(ca, uv_a)), w_R_c, w_p_c)
        rows = np.full(uv_a.shape[0], 0.5 * cb.height)
        uv_b = np.full_like(uv_a, np.nan)
        for _ in range(iterations if cb.row_time > 0 else 1):
            R, p = self._row_poses(cam_b, t_b, rows, pose)
            Xc = np.einsum("nji,nj->ni", R, X - p)
            with np.errstate(divide="ignore", invalid="ignore"):
                xy = Xc[:, :2] / Xc[:, 2:3]
            good = Xc[:, 2] > 1e-6
            uv_b = np.full_like(uv_a, np.nan)
            if np.any(good):
                uv_b[good] = distort_normalized(cb, xy[good])
            rows = np.where(np.isfinite(uv_b[:, 1]), uv_b[:, 1], rows)
        return uv_b
