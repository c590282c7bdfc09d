"""Matching camera-0 features into the other cameras of a rig.

For a camera c with pose ``c_T_0`` relative to camera 0 (from the rig's
``T_imu_cam``):

1. Seed: the camera-c pixel of the track in the previous frame when there is
   one, else the projection of the camera-0 ray at the nominal depth
   ``stereo_depth_m`` (a point on the calibrated epipolar line).
2. KLT from camera 0 into camera c from the seed, then back (left-right
   check, error <= ``stereo_lr_px``).
3. Accepted when the epipolar distance ``|x_c^T E x_0| / |(E x_0)_xy|`` (E =
   [p_c0]x c_R_0, in px of camera c) is <= ``stereo_epipolar_px`` and the
   two-ray triangulation puts the point in front of both cameras.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..lie import skew
from ..types import Camera, distort_normalized, undistort_pixels
from .config import FrontendConfig
from .geometry import homogeneous, to_pixels_xy
from .track import klt_track

__all__ = ["relative_pose", "epipolar_distance_px", "stereo_match"]


def relative_pose(cam0: Camera, camc: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(c_R_0 (3, 3), c_p_0 (3,)): x_c = c_R_0 x_0 + c_p_0 (m)."""
    c_R_b = camc.R_imu_cam.T
    return c_R_b @ cam0.R_imu_cam, c_R_b @ (cam0.p_imu_cam - camc.p_imu_cam)


def epipolar_distance_px(xy0: np.ndarray, xyc: np.ndarray, c_R_0: np.ndarray, c_p_0: np.ndarray,
                         focal_px: float) -> np.ndarray:
    """(n,) distance of xyc (camera c, normalized) to the epipolar line of xy0, px."""
    E = skew(c_p_0) @ c_R_0
    line = homogeneous(xy0) @ E.T
    num = np.abs(np.einsum("nk,nk->n", line, homogeneous(xyc)))
    den = np.maximum(np.hypot(line[:, 0], line[:, 1]), 1e-15)
    return num / den * focal_px


def _depths(xy0, xyc, c_R_0, c_p_0) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares depths (z) of two rays: lam0 c_R_0 x0 + c_p_0 = lamc xc."""
    a = homogeneous(xy0) @ c_R_0.T
    b = homogeneous(xyc)
    aa, bb, ab = (a * a).sum(1), (b * b).sum(1), (a * b).sum(1)
    ap, bp = a @ c_p_0, b @ c_p_0
    det = aa * bb - ab * ab
    det = np.where(np.abs(det) < 1e-15, 1e-15, det)
    # minimise |lam0 a - lamc b + p|^2
    lam0 = (-bb * ap + ab * bp) / det
    lamc = (aa * bp - ab * ap) / det
    return lam0, lamc


def stereo_match(img0, imgc, uv0: np.ndarray, seed: np.ndarray, cam0: Camera, camc: Camera,
                 config: FrontendConfig, xy0: np.ndarray | None = None, with_xy: bool = False) -> tuple:
    """Match camera-0 pixels uv0 (n, 2) into camera c.

    img0/imgc: uint8 images; seed (n, 2): previous camera-c pixels (NaN:
    none); xy0: uv0 undistorted (n, 2) when the caller has it.  Returns (uvc (n, 2), ok (n,)), and with
    ``with_xy`` also xyc (n, 2): the accepted pixels undistorted (NaN elsewhere).
    """
    n = uv0.shape[0]
    if n == 0:
        return (np.zeros((0, 2)), np.zeros(0, bool)) + ((np.zeros((0, 2)),) if with_xy else ())
    c_R_0, c_p_0 = relative_pose(cam0, camc)
    if xy0 is None:
        xy0 = undistort_pixels(cam0, uv0)
    guess = seed.copy()
    need = ~np.all(np.isfinite(guess), axis=1)
    if np.any(need):
        X = homogeneous(xy0[need]) * config.stereo_depth_m
        xyp = to_pixels_xy(X @ c_R_0.T + c_p_0)
        fin = np.all(np.isfinite(xyp), axis=1)
        g = np.full((int(need.sum()), 2), np.nan)
        if np.any(fin):
            g[fin] = distort_normalized(camc, xyp[fin])
        guess[need] = g
    fin = np.all(np.isfinite(guess), axis=1)
    uvc = np.full((n, 2), np.nan)
    xy_out = np.full((n, 2), np.nan)
    ok = np.zeros(n, bool)
    if not np.any(fin):
        return (uvc, ok, xy_out) if with_xy else (uvc, ok)
    idx = np.flatnonzero(fin)
    lr_cfg = replace(config, fb_threshold_px=config.stereo_lr_px)
    uv_c, good, _ = klt_track(img0, imgc, uv0[idx], guess[idx], lr_cfg, fb_check=True)
    idx, uv_c = idx[good], uv_c[good]
    if idx.size:
        xyc = undistort_pixels(camc, uv_c)
        fin = np.all(np.isfinite(xyc), axis=1)
        f = camc.focal_or(1.0)
        with np.errstate(invalid="ignore"):
            epi = epipolar_distance_px(xy0[idx], np.where(fin[:, None], xyc, 0.0), c_R_0, c_p_0, f)
            lam0, lamc = _depths(xy0[idx], np.where(fin[:, None], xyc, 0.0), c_R_0, c_p_0)
        acc = fin & (epi <= config.stereo_epipolar_px)
        if np.linalg.norm(c_p_0) > 0:
            acc &= (lam0 > 0) & (lamc > 0)
        uvc[idx[acc]] = uv_c[acc]
        xy_out[idx[acc]] = xyc[acc]
        ok[idx[acc]] = True
    return (uvc, ok, xy_out) if with_xy else (uvc, ok)

