"""Lens models: ``distort_normalized`` inverts ``undistort_pixels`` over the whole image, and both agree with OpenCV.

Cameras, every distortion coefficient non-zero:

* radtan (k1 k2 p1 p2, and k1 k2 p1 p2 k3): EuRoC cam0 at 752 x 480, checked on
  a grid over the whole image, the four corners included (normalized radius
  1.37 / 1.44 there, where the lens compresses most);
* equidistant (k1..k4): a TUM-VI-like 512 x 512 fisheye (f = 191 px), checked up
  to MAX_RAY_DEG = 89 deg from the axis (the largest
  ``FrontendConfig.max_ray_angle_deg``; its image corners are past 90 deg), and
  a mild fisheye at EuRoC size whose corners are at 57.6 deg.

Tolerances come from the solvers' stopping rules and float64 rounding, not from
a measurement:

* radtan: ``undistort_pixels`` runs ``cv2.undistortPoints`` until OpenCV's own
  reprojection of the result is within RADTAN_SOLVER_PX = 1e-12 px of the
  input, so re-distorted it lands within that plus the rounding of two
  evaluations of the polynomial at ~1e3 px (``agreement_tol``, ~1e-10 px);
* equidistant: ``fisheye_bearings`` accepts a ray angle theta when
  |theta_d(theta) - theta_d| < FISHEYE_SOLVER = 1e-9 (normalized units), so
  re-distorted it lands within 1e-9 f px (2e-7 px at f = 191 px);
* in the normalized direction an error of e px is e / sigma_min(d uv / d xy)
  (the lens Jacobian from ``cv2.projectPoints``), or for the fisheye an angle
  error of FISHEYE_SOLVER / min d theta_d / d theta.

One dropped coefficient moves pixels by far more, from 0.04 px (p2 of EuRoC's
radtan at the corners) to 2.0 px (k4 of the TUM-VI-like lens at 89 deg).

Two radtan cases that once did not round trip are checked too: coefficients past
k3 (the 8-, 12- and 14-coefficient models ``Camera`` accepts) and a skewed K.
"""

import cv2
import numpy as np
import pytest
from tolerances import agreement_tol, within

from visfm_gtsam.types import Camera, distort_normalized, undistort_pixels

#: undistort_pixels' stopping rule for radtan: OpenCV's reprojection within this many px.
RADTAN_SOLVER_PX = 1e-12
#: fisheye_bearings accepts a ray angle when the lens polynomial is matched to this (normalized units).
FISHEYE_SOLVER = 1e-9
#: The widest ray angle a fisheye observation may have (FrontendConfig.max_ray_angle_deg <= 89).
MAX_RAY_DEG = 89.0

K_EUROC = np.array([[458.654, 0.0, 367.215], [0.0, 457.296, 248.375], [0.0, 0.0, 1.0]])
K_TUMVI = np.array([[190.98, 0.0, 254.93], [0.0, 190.98, 256.90], [0.0, 0.0, 1.0]])

RADTAN_CAMERAS = {
    "euroc_k1k2p1p2": Camera(np.eye(4), K_EUROC, [-0.2834, 0.0740, 0.0002, 1.76e-5], 752, 480),
    "euroc_k1k2p1p2k3": Camera(np.eye(4), K_EUROC, [-0.2834, 0.0740, 0.0002, 1.76e-5, -0.004], 752, 480),
}
FISHEYE_CAMERAS = {
    "tumvi_512": Camera(np.eye(4), K_TUMVI, [0.0034, 0.0007, -0.0020, 0.0002], 512, 512, model="equidistant"),
    "euroc_size": Camera(np.eye(4), K_EUROC, [-0.01, 0.004, -0.002, 0.0005], 752, 480, model="equidistant"),
}


def _pixel_grid(cam: Camera, nu: int, nv: int) -> np.ndarray:
    """(nu * nv, 2) pixels spanning the whole image, edges and corners included."""
    u, v = np.meshgrid(np.linspace(0.0, cam.width - 1.0, nu), np.linspace(0.0, cam.height - 1.0, nv))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def _scale_px(cam: Camera) -> float:
    return float(cam.width + cam.height)


def _radtan_tol_px(cam: Camera) -> float:
    return RADTAN_SOLVER_PX + agreement_tol(_scale_px(cam))


def _opencv_radtan(cam: Camera, xy: np.ndarray):
    """OpenCV's pixels of normalized points and each point's Jacobian d uv / d xy (n, 2, 2)."""
    X = np.c_[xy, np.ones(len(xy))]
    uv, jac = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    # z = 1 and X_c = X + t: the derivative by the translation's x, y is the one by the point's x, y
    return uv.reshape(-1, 2), jac[:, 3:5].reshape(-1, 2, 2)


def _theta_d(cam: Camera, theta: np.ndarray) -> np.ndarray:
    k1, k2, k3, k4 = cam.dist
    t2 = theta * theta
    return theta * (1 + k1 * t2 + k2 * t2 ** 2 + k3 * t2 ** 3 + k4 * t2 ** 4)


def _dtheta_d(cam: Camera, theta: np.ndarray) -> np.ndarray:
    k1, k2, k3, k4 = cam.dist
    t2 = theta * theta
    return 1 + 3 * k1 * t2 + 5 * k2 * t2 ** 2 + 7 * k3 * t2 ** 3 + 9 * k4 * t2 ** 4


def _fisheye_pixels(cam: Camera) -> tuple[np.ndarray, bool]:
    """Pixels of a grid over the whole image whose ray is at most MAX_RAY_DEG from the axis, and
    whether that is all of them (the whole image, corners included)."""
    uv = _pixel_grid(cam, 129, 129 * cam.height // cam.width)
    theta_d = np.hypot((uv[:, 0] - cam.K[0, 2]) / cam.K[0, 0], (uv[:, 1] - cam.K[1, 2]) / cam.K[1, 1])
    keep = theta_d <= _theta_d(cam, np.radians(MAX_RAY_DEG))
    return uv[keep], bool(keep.all())


def _angle(xy_a: np.ndarray, xy_b: np.ndarray) -> np.ndarray:
    a, b = np.c_[xy_a, np.ones(len(xy_a))], np.c_[xy_b, np.ones(len(xy_b))]
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ni,ni->n", a, b))


@pytest.fixture(params=sorted(RADTAN_CAMERAS), ids=sorted(RADTAN_CAMERAS))
def radtan(request):
    cam = RADTAN_CAMERAS[request.param]
    assert np.all(cam.dist != 0)
    return cam


@pytest.fixture(params=sorted(FISHEYE_CAMERAS), ids=sorted(FISHEYE_CAMERAS))
def fisheye(request):
    cam = FISHEYE_CAMERAS[request.param]
    assert np.all(cam.dist != 0)
    theta = np.radians(np.linspace(0.0, MAX_RAY_DEG, 2000))
    assert np.all(_dtheta_d(cam, theta) > 0.5)  # the model inverts up to MAX_RAY_DEG
    return cam


# --------------------------------------------------------------------------- radtan


def test_radtan_round_trip_over_the_whole_image(radtan):
    """undistort_pixels then distort_normalized returns every pixel, corners included."""
    uv = _pixel_grid(radtan, 95, 61)
    w, h = radtan.width - 1.0, radtan.height - 1.0
    assert all(np.any(np.all(uv == c, axis=1)) for c in ([0, 0], [w, 0], [0, h], [w, h]))
    xy = undistort_pixels(radtan, uv)
    within(np.linalg.norm(distort_normalized(radtan, xy) - uv, axis=1), _radtan_tol_px(radtan),
           "radtan uv -> xy -> uv, px")  # measured 1.0e-12 px


def test_radtan_round_trip_from_normalized_points(radtan):
    """distort_normalized then undistort_pixels returns normalized points covering the image: the
    error is the solver's pixel tolerance through the inverse lens Jacobian."""
    w, h = radtan.width - 1.0, radtan.height - 1.0
    corners = cv2.undistortPoints(np.array([[[0.0, 0.0]], [[w, 0.0]], [[0.0, h]], [[w, h]]]), radtan.K, radtan.dist,
                                  criteria=(3, 100, 1e-14)).reshape(-1, 2)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    x, y = np.meshgrid(np.linspace(lo[0], hi[0], 90), np.linspace(lo[1], hi[1], 60))
    xy = np.stack([x.ravel(), y.ravel()], axis=1)
    uv_cv, J = _opencv_radtan(radtan, xy)
    keep = (uv_cv[:, 0] >= 0) & (uv_cv[:, 1] >= 0) & (uv_cv[:, 0] <= w) & (uv_cv[:, 1] <= h)
    xy, J = xy[keep], J[keep]
    # barrel distortion: the box's corners fall outside the image; the kept points reach its corners
    assert np.hypot(xy[:, 0], xy[:, 1]).max() >= 0.98 * np.hypot(corners[:, 0], corners[:, 1]).min()
    sigma_min = np.linalg.svd(J, compute_uv=False)[:, -1]
    assert sigma_min.min() > 0  # measured 234 / 209 px per unit at the corners (457 at the centre)
    err = np.linalg.norm(undistort_pixels(radtan, distort_normalized(radtan, xy)) - xy, axis=1)
    within(err * sigma_min, _radtan_tol_px(radtan), "radtan xy -> uv -> xy, px equivalent")  # measured 1.1e-12


def test_radtan_agrees_with_opencv(radtan):
    """distort_normalized is cv2.projectPoints; undistort_pixels is cv2.undistortPoints run to convergence."""
    uv = _pixel_grid(radtan, 95, 61)
    xy_cv = cv2.undistortPoints(uv.reshape(-1, 1, 2), radtan.K, radtan.dist,
                                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)).reshape(-1, 2)
    uv_cv, J = _opencv_radtan(radtan, xy_cv)
    within(distort_normalized(radtan, xy_cv) - uv_cv, agreement_tol(_scale_px(radtan)),
           "radtan distort vs cv2.projectPoints, px")  # measured 2.3e-13 px
    sigma_min = np.linalg.svd(J, compute_uv=False)[:, -1]
    err = np.linalg.norm(undistort_pixels(radtan, uv) - xy_cv, axis=1)
    within(err * sigma_min, 2 * _radtan_tol_px(radtan),
           "radtan undistort vs cv2.undistortPoints, px equivalent")  # measured 1.1e-12


# --------------------------------------------------------------------------- equidistant


def test_equidistant_round_trip_up_to_the_widest_ray(fisheye):
    """undistort_pixels then distort_normalized returns every pixel up to MAX_RAY_DEG."""
    uv, whole_image = _fisheye_pixels(fisheye)
    xy = undistort_pixels(fisheye, uv)
    assert np.all(np.isfinite(xy))
    widest = np.degrees(np.arctan(np.hypot(xy[:, 0], xy[:, 1])).max())
    assert whole_image or widest >= MAX_RAY_DEG - 1.0  # measured: euroc_size whole image; tumvi_512 88.7 deg
    f_max = max(fisheye.K[0, 0], fisheye.K[1, 1])
    within(np.linalg.norm(distort_normalized(fisheye, xy) - uv, axis=1), FISHEYE_SOLVER * f_max,
           "equidistant uv -> xy -> uv, px")  # measured 1.2e-13 px


def test_equidistant_round_trip_from_rays(fisheye):
    """distort_normalized then undistort_pixels returns rays from 0 to MAX_RAY_DEG in every direction."""
    theta, phi = np.meshgrid(np.radians(np.linspace(0.0, MAX_RAY_DEG, 90)), np.linspace(0, 2 * np.pi, 73))
    xy = np.tan(theta.ravel())[:, None] * np.stack([np.cos(phi.ravel()), np.sin(phi.ravel())], axis=1)
    back = undistort_pixels(fisheye, distort_normalized(fisheye, xy))
    slope = _dtheta_d(fisheye, np.radians(np.linspace(0.0, MAX_RAY_DEG, 2000))).min()
    within(_angle(back, xy), FISHEYE_SOLVER / slope, "equidistant xy -> uv -> xy, rad")  # measured 7e-16 rad


def test_equidistant_agrees_with_opencv(fisheye):
    """distort_normalized is cv2.fisheye.projectPoints and cv2.fisheye.distortPoints; undistort_pixels
    is cv2.fisheye.undistortPoints run to convergence."""
    uv, _ = _fisheye_pixels(fisheye)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    xy_cv = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), fisheye.K, fisheye.dist, criteria=crit).reshape(-1, 2)
    slope = _dtheta_d(fisheye, np.radians(np.linspace(0.0, MAX_RAY_DEG, 2000))).min()
    within(_angle(undistort_pixels(fisheye, uv), xy_cv), 2 * FISHEYE_SOLVER / slope,
           "equidistant undistort vs cv2.fisheye.undistortPoints, rad")  # measured 7e-16 rad
    X = np.c_[xy_cv, np.ones(len(xy_cv))].reshape(-1, 1, 3)
    uv_proj, _ = cv2.fisheye.projectPoints(X, np.zeros(3), np.zeros(3), fisheye.K, fisheye.dist)
    uv_dist = cv2.fisheye.distortPoints(xy_cv.reshape(-1, 1, 2), fisheye.K, fisheye.dist)
    mine = distort_normalized(fisheye, xy_cv)
    tol = agreement_tol(_scale_px(fisheye))
    within(mine - uv_proj.reshape(-1, 2), tol, "equidistant distort vs cv2.fisheye.projectPoints, px")  # 2.3e-13
    within(mine - uv_dist.reshape(-1, 2), tol, "equidistant distort vs cv2.fisheye.distortPoints, px")  # 2.3e-13


# --------------------------------------------------------------------------- rational model, skew


def test_radtan_rational_model_round_trip():
    cam = Camera(np.eye(4), K_EUROC, [-0.2834, 0.0740, 0.0002, 1.76e-5, -0.004, 0.01, 0.002, 0.001], 752, 480)
    uv = _pixel_grid(cam, 95, 61)
    within(np.linalg.norm(distort_normalized(cam, undistort_pixels(cam, uv)) - uv, axis=1), _radtan_tol_px(cam),
           "radtan (8 coefficients) uv -> xy -> uv, px")


def test_radtan_skewed_K_round_trip():
    K = K_EUROC.copy()
    K[0, 1] = 2.0
    cam = Camera(np.eye(4), K, [-0.2834, 0.0740, 0.0002, 1.76e-5], 752, 480)
    uv = _pixel_grid(cam, 95, 61)
    within(np.linalg.norm(distort_normalized(cam, undistort_pixels(cam, uv)) - uv, axis=1), _radtan_tol_px(cam),
           "radtan (skewed K) uv -> xy -> uv, px")
