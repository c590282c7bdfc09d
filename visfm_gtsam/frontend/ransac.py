"""Outlier rejection on raw matches with the rotation known from the gyroscope.

With ``c1_R_c0`` known, the epipolar constraint ``x1^T [t]x R x0 = 0`` reads
``t . (R x0 x x1) = 0``: every match gives a plane normal ``n = R x0 x x1``
that the translation direction t is orthogonal to.

1. Hypotheses: two matches a, b give ``t = n_a x n_b`` (all hypotheses are
   drawn and scored at once, vectorised).
2. Residual of a match under t: distance of x1 to the epipolar line
   ``l = t x R x0`` in the normalized image plane, times the focal length (px).
3. The best hypothesis (most inliers) is refined by least squares on its
   inliers (t = the singular vector of the stacked normals with the smallest
   singular value) and the inliers recomputed.
4. Near-zero translation (static, pure rotation): the "no translation" model,
   residual = the rotation-compensated displacement |pi(R x0) - x1| in px
   (threshold x 1.25: a 2-D residual), is scored as well and wins when it
   explains at least ``static_ratio`` times as many matches as the best
   2-point model; it never rejects a match that does not move.
5. Without a rotation (no IMU) the 5-point essential-matrix RANSAC of OpenCV
   (``cv2.findEssentialMat`` on normalized coordinates) is used instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import homogeneous

__all__ = ["RansacResult", "rotation_ransac", "essential_ransac"]

#: The no-translation residual is 2-D, the epipolar one 1-D: the same share of
#: Gaussian noise passes sqrt(chi2_2(0.95) / chi2_1(0.95)) = 1.25 times the threshold.
STATIC_THRESHOLD_FACTOR = 1.25


@dataclass(frozen=True, eq=False)
class RansacResult:
    """inliers (n,) bool; t_dir (3,) unit translation direction in camera 1
    (zeros for the no-translation model); static: the no-translation model won;
    residual_px (n,) residuals of the chosen model."""

    inliers: np.ndarray
    t_dir: np.ndarray
    static: bool
    residual_px: np.ndarray


def _line_residual(t: np.ndarray, g: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(m, n) distances of x1 to the lines l = t_m x g_n in the normalized plane of frame 1.

    x1 . (t x g) = t . (g x x1) = t . n, and the line's (x, y) part is linear in t,
    so everything is a (m, 3) x (3, n) product.  normals = g x x1 (n, 3), x1 with z = 1.
    """
    num = np.abs(t @ normals.T)
    zero = np.zeros(g.shape[0])
    lx = t @ np.stack([zero, g[:, 2], -g[:, 1]])
    ly = t @ np.stack([-g[:, 2], zero, g[:, 0]])
    den = np.hypot(lx, ly)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = num / den
    return np.where(den > 1e-15, r, np.inf)


def rotation_ransac(xy0: np.ndarray, xy1: np.ndarray, c1_R_c0: np.ndarray, focal_px: float,
                    threshold_px: float, rng: np.random.Generator, iterations: int = 100,
                    static_ratio: float = 0.95) -> RansacResult:
    """Rotation-compensated 2-point RANSAC on matches xy0 -> xy1 (n, 2) of undistorted
    normalized coordinates; ``c1_R_c0`` (3, 3) maps rays of frame 0 into frame 1;
    threshold_px: largest epipolar distance, px (divided by ``focal_px``)."""
    n = xy0.shape[0]
    thr = threshold_px / focal_px
    if n == 0:
        return RansacResult(np.zeros(0, bool), np.zeros(3), True, np.zeros(0))
    g = homogeneous(xy0) @ c1_R_c0.T
    g_xy = g[:, :2] / g[:, 2:3]
    x1 = homogeneous(xy1)
    disp = np.linalg.norm(g_xy - xy1, axis=1)
    static_in = disp <= STATIC_THRESHOLD_FACTOR * thr
    if n < 3:
        return RansacResult(static_in, np.zeros(3), True, disp * focal_px)
    normals = np.cross(g, x1)
    ia = rng.integers(0, n, iterations)
    ib = (ia + rng.integers(1, n, iterations)) % n
    t = np.cross(normals[ia], normals[ib])
    tn = np.linalg.norm(t, axis=1)
    keep = tn > 1e-12
    best_t, best_in, best_r = None, None, None
    if np.any(keep):
        t = t[keep] / tn[keep, None]
        r = _line_residual(t, g, normals)
        counts = (r <= thr).sum(axis=1)
        m = int(np.argmax(counts))
        inl = r[m] <= thr
        t_best = t[m]
        for _ in range(2):
            if inl.sum() < 3:
                break
            nn = normals[inl]
            nn = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-15)
            t_ref = np.linalg.svd(nn, full_matrices=False)[2][-1]
            r_ref = _line_residual(t_ref[None], g, normals)[0]
            inl_ref = r_ref <= thr
            if inl_ref.sum() < inl.sum():
                break
            t_best, inl, r[m] = t_ref, inl_ref, r_ref
        best_t, best_in, best_r = t_best, inl, r[m]
    if best_in is None or static_in.sum() >= static_ratio * best_in.sum():
        return RansacResult(static_in, np.zeros(3), True, disp * focal_px)
    return RansacResult(best_in, best_t, False, best_r * focal_px)


def essential_ransac(xy0: np.ndarray, xy1: np.ndarray, focal_px: float, threshold_px: float,
                     seed: int = 0) -> np.ndarray:
    """(n,) bool inliers of OpenCV's 5-point RANSAC on normalized matches (no rotation known).

    When at least half the matches move by less than the (x 1.25) threshold the
    camera is taken as static and the moving ones are rejected;
    fewer than 8 matches, or a failed estimate, keep all matches.
    """
    n = xy0.shape[0]
    if n < 8:
        return np.ones(n, bool)
    still = np.linalg.norm(xy1 - xy0, axis=1) * focal_px <= STATIC_THRESHOLD_FACTOR * threshold_px
    if still.mean() >= 0.5:
        # a static camera leaves E undefined: keep what does not move
        return still
    cv2.setRNGSeed(int(seed))
    try:
        E, mask = cv2.findEssentialMat(xy0.astype(np.float64), xy1.astype(np.float64), np.eye(3), cv2.RANSAC,
                                       0.999, threshold_px / focal_px)
    except cv2.error:
        return np.ones(n, bool)
    if E is None or mask is None:
        return np.ones(n, bool)
    inl = mask.reshape(-1).astype(bool)
    return inl | still
