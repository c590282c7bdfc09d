"""Frame-to-frame trackers: pyramidal KLT with forward-backward check, and ECC.

Both take the previous pixels, an initial guess of the new ones (the
gyro-predicted position, or the previous pixels without an IMU) and return the
new pixels with a per-point success flag.

KLT: ``cv2.calcOpticalFlowPyrLK`` forward from the guess
(``OPTFLOW_USE_INITIAL_FLOW``), then backward from the result seeded at the
previous pixels (two pyramid levels: the backward flow from that seed is
tiny; saves ~0.6 ms per call at 752x480); a track is kept when both succeed, it stays inside the image
and the forward-backward error (distance of the backward result from the start pixel, float64) is at
most ``fb_threshold_px``.

ECC: per point, ``cv2.findTransformECC`` with a translation model aligns a
``ecc_patch`` template around the previous pixel with a larger window around
the guess; kept when it converges with correlation >= ``ecc_min_correlation``.
"""

from __future__ import annotations

import cv2
import numpy as np

from .config import FrontendConfig

__all__ = ["klt_track", "ecc_track", "inside"]


def inside(uv: np.ndarray, shape: tuple, margin: float = 0.0) -> np.ndarray:
    """(n,) bool: pixels finite and at least ``margin`` px inside an image of ``shape`` (h, w)."""
    h, w = shape[:2]
    with np.errstate(invalid="ignore"):
        return (np.all(np.isfinite(uv), axis=1) & (uv[:, 0] >= margin) & (uv[:, 1] >= margin)
                & (uv[:, 0] <= w - 1 - margin) & (uv[:, 1] <= h - 1 - margin))


def _criteria(config: FrontendConfig):
    return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, config.klt_iterations, config.klt_epsilon)


def klt_track(img0, img1, uv0: np.ndarray, guess: np.ndarray, config: FrontendConfig,
              fb_check: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track pixels uv0 (n, 2) of img0 into img1.

    img0/img1: uint8 images.
    Returns (uv1 (n, 2) float64, ok (n,) bool, fb_fail (n,) bool: points that
    KLT tracked but the forward-backward check rejected).
    """
    n = uv0.shape[0]
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool)
    win = (config.klt_window, config.klt_window)
    p0 = np.ascontiguousarray(uv0, dtype=np.float32).reshape(-1, 1, 2)
    g = np.where(np.isfinite(guess), guess, uv0)
    p1 = np.ascontiguousarray(g, dtype=np.float32).reshape(-1, 1, 2)
    crit = _criteria(config)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, p1, winSize=win, maxLevel=config.klt_levels,
                                         criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    uv1 = p1.reshape(-1, 2).astype(np.float64)
    ok = st.reshape(-1).astype(bool) & inside(uv1, img1.shape)
    fb_fail = np.zeros(n, bool)
    if fb_check and np.any(ok):
        idx = np.flatnonzero(ok)
        q1 = np.ascontiguousarray(p1[idx])
        q0 = np.ascontiguousarray(p0[idx])
        # seeded at the previous pixels the backward flow is tiny: one pyramid level is enough
        q0b, st_b, _ = cv2.calcOpticalFlowPyrLK(img1, img0, q1, q0.copy(), winSize=win,
                                                maxLevel=min(1, config.klt_levels), criteria=crit,
                                                flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        # in float64 from the caller's pixels: a float32 norm compared with the threshold rounds
        # both, and accepted errors up to one float32 ulp above fb_threshold_px
        err = np.linalg.norm(q0b.reshape(-1, 2).astype(np.float64) - uv0[idx], axis=1)
        bad = ~st_b.reshape(-1).astype(bool) | ~(err <= config.fb_threshold_px)
        fb_fail[idx[bad]] = True
        ok[idx[bad]] = False
    return uv1, ok, fb_fail


def ecc_track(img0: np.ndarray, img1: np.ndarray, uv0: np.ndarray, guess: np.ndarray,
              config: FrontendConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track pixels uv0 (n, 2) of uint8 img0 into img1 with ECC on patches.

    Returns (uv1, ok, fb_fail) as :func:`klt_track` (fb_fail: converged but
    below the correlation threshold).
    """
    n = uv0.shape[0]
    uv1 = np.full((n, 2), np.nan)
    ok = np.zeros(n, bool)
    low = np.zeros(n, bool)
    if n == 0:
        return uv1, ok, low
    half = config.ecc_patch // 2
    big = half + max(4, half // 2)
    h, w = img0.shape
    g = np.where(np.isfinite(guess), guess, uv0)
    c0 = np.round(uv0).astype(np.int64)
    c1 = np.round(g).astype(np.int64)
    fit0 = (c0[:, 0] >= half) & (c0[:, 1] >= half) & (c0[:, 0] < w - half) & (c0[:, 1] < h - half)
    fit1 = (c1[:, 0] >= big) & (c1[:, 1] >= big) & (c1[:, 0] < w - big) & (c1[:, 1] < h - big)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, config.ecc_iterations, 1e-4)
    f0 = img0.astype(np.float32)
    f1 = img1.astype(np.float32)
    warp = np.eye(2, 3, dtype=np.float32)
    for i in np.flatnonzero(fit0 & fit1):
        (a0, b0), (a1, b1) = c0[i], c1[i]
        tmpl = f0[b0 - half:b0 + half + 1, a0 - half:a0 + half + 1]
        srch = f1[b1 - big:b1 + big + 1, a1 - big:a1 + big + 1]
        # template pixel (x, y) maps to search pixel (x + tx, y + ty); the point
        # sits at template (half + du0, half + dv0) and at search (big + guess offset).
        d0 = uv0[i] - c0[i]
        warp[:, 2] = (big - half) + (g[i] - c1[i]) - d0
        try:
            cc, W = cv2.findTransformECC(tmpl, srch, warp.copy(), cv2.MOTION_TRANSLATION, crit, None, 1)
        except cv2.error:
            continue
        p = np.array([half + d0[0] + W[0, 2], half + d0[1] + W[1, 2]], dtype=np.float64)
        if cc >= config.ecc_min_correlation and np.all(np.abs(p - big) <= big - 1):
            uv1[i] = p + (c1[i] - big)
            ok[i] = True
        else:
            low[i] = True
    return uv1, ok, low
