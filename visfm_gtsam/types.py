"""Data model: IMU samples, cameras, rig, observations, window and results.

All containers are frozen dataclasses validated at construction; arrays are
stored as read-only float64/int64 copies.  Conventions (see docs/design.md):

* ``ImuData.acc`` is specific force in the IMU frame (level and at rest it reads
  +9.81 on the up axis), the convention of ``gtsam.PreintegrationParams.MakeSharedU``.
* ``Camera.T_imu_cam`` is the pose of the camera in the IMU frame:
  ``x_imu = R_imu_cam @ x_cam + p_imu_cam``.
* ``Observations.xy`` are undistorted normalized image coordinates (x/z, y/z).
* The reference frame (RCS) of a window is the IMU frame at ``Window.t0``.
* Biases follow gtsam: ``corrected = measured - bias``.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass, field

import numpy as np

from ._checks import check_int, describe, finite_scalar, float_array, int_array
from .errors import InputError

__all__ = [
    "ImuData",
    "Camera",
    "Rig",
    "Observations",
    "Window",
    "Status",
    "ClosedFormDiagnostics",
    "ClosedFormResult",
    "observations_from_pixels",
    "undistort_pixels",
    "fisheye_bearings",
    "distort_normalized",
    "CAMERA_MODELS",
    "DEFAULT_FOCAL_PX",
    "Frame",
    "frames_from_observations",
    "observations_from_frames",
]


#: Focal length assumed for a camera without intrinsics (px), wherever angles are converted to pixel
#: equivalents (outlier thresholds, projection noise): the EuRoC / VGA cameras' ~460 px.
DEFAULT_FOCAL_PX = 460.0

#: Lens models of :class:`Camera` (``Camera.model``).
CAMERA_MODELS = ("radtan", "equidistant")

#: Largest accepted |x/z| or |y/z| of an observation: beyond it the bearing is within
#: 0.06 deg of the image plane, which no pinhole measurement produces.
MAX_NORMALIZED_COORD = 1e3


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- IMU


@dataclass(frozen=True, eq=False)
class ImuData:
    """IMU samples.

    t (K,) s, strictly increasing; gyro (K, 3) rad/s; acc (K, 3) m/s^2 specific
    force, both in the IMU frame.
    """

    t: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray

    def __post_init__(self):
        sizes: dict = {}
        t = float_array("imu.t", self.t, ("K",), sizes)
        gyro = float_array("imu.gyro", self.gyro, ("K", 3), sizes)
        acc = float_array("imu.acc", self.acc, ("K", 3), sizes)
        if t.shape[0] < 2:
            raise InputError("imu.t", "at least 2 samples", f"{t.shape[0]}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            kind = "duplicate" if dt[i] == 0 else "decreasing"
            raise InputError("imu.t", "strictly increasing times",
                             f"{kind} time at index {i + 1} ({t[i]!r} then {t[i + 1]!r})")
        _set(self, "t", t)
        _set(self, "gyro", gyro)
        _set(self, "acc", acc)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def slice(self, t_start: float, t_end: float) -> "ImuData":
        """Samples covering [t_start, t_end]: the last sample <= t_start to the first >= t_end."""
        i0 = max(int(np.searchsorted(self.t, t_start, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(self.t, t_end, side="left")) + 1, len(self))
        if i1 - i0 < 2:
            i1 = min(i0 + 2, len(self))
            i0 = max(i1 - 2, 0)
        return ImuData(self.t[i0:i1], self.gyro[i0:i1], self.acc[i0:i1])


# ------------------------------------------------------------------------ camera


@dataclass(frozen=True, eq=False)
class Camera:
    """One camera of the rig.

    T_imu_cam (4, 4): pose of the camera in the IMU frame.
    K (3, 3) pinhole intrinsics in pixels, dist distortion coefficients -- both
    only needed to convert pixels.
    width, height: image size in pixels (optional).
    row_time: rolling-shutter readout time per image row, s (0 = global shutter).
    model: the lens model of ``dist``: ``"radtan"`` (OpenCV's radial-tangential,
    (k1, k2, p1, p2[, k3, ...]), Kalibr's ``radtan``) or ``"equidistant"``
    (OpenCV's fisheye model, (k1, k2, k3, k4), Kalibr's ``equidistant``).
    """

    T_imu_cam: np.ndarray
    K: np.ndarray | None = None
    dist: np.ndarray | None = None
    width: int | None = None
    height: int | None = None
    row_time: float = 0.0
    model: str = "radtan"

    def __post_init__(self):
        T = float_array("camera.T_imu_cam", self.T_imu_cam, (4, 4))
        R = T[:3, :3]
        err = np.abs(R.T @ R - np.eye(3)).max()
        if err > 1e-6 or np.linalg.det(R) <= 0:
            raise InputError("camera.T_imu_cam", "a rigid transform (orthonormal rotation, det +1)",
                             f"|R^T R - I| = {err:.2e}, det = {np.linalg.det(R):.4f}")
        if np.abs(T[3] - np.array([0, 0, 0, 1.0])).max() > 1e-9:
            raise InputError("camera.T_imu_cam", "last row [0, 0, 0, 1]", f"{T[3].tolist()}")
        _set(self, "T_imu_cam", T)
        if self.K is not None:
            K = float_array("camera.K", self.K, (3, 3))
            if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or np.any(K[[1, 2, 2], [0, 0, 1]] != 0):
                raise InputError("camera.K", "upper-triangular intrinsics with fx, fy > 0 and K[2,2] = 1",
                                 f"{K.tolist()}")
            _set(self, "K", K)
        if self.model not in CAMERA_MODELS:
            raise InputError("camera.model", f"one of {CAMERA_MODELS}", describe(self.model))
        if self.dist is not None:
            d = float_array("camera.dist", np.ravel(self.dist) if not np.isscalar(self.dist) else self.dist, (None,))
            if self.model == "radtan" and d.shape[0] not in (4, 5, 8, 12, 14):
                raise InputError("camera.dist", "4, 5, 8, 12 or 14 OpenCV coefficients", f"{d.shape[0]}")
            if self.model == "equidistant" and d.shape[0] != 4:
                raise InputError("camera.dist", "4 equidistant (fisheye) coefficients k1..k4", f"{d.shape[0]}")
            _set(self, "dist", d)
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None:
                _set(self, name, check_int(f"camera.{name}", v, minimum=1, expected="a positive integer (pixels)",
                                           show=describe))
        _set(self, "row_time", finite_scalar("camera.row_time", self.row_time, nonneg=True))

    @property
    def R_imu_cam(self) -> np.ndarray:
        return self.T_imu_cam[:3, :3]

    @property
    def p_imu_cam(self) -> np.ndarray:
        return self.T_imu_cam[:3, 3]

    @property
    def rolling_shutter(self) -> bool:
        return self.row_time > 0

    @property
    def focal_px(self) -> float | None:
        """Mean focal length (fx + fy) / 2, px per unit of normalized coordinate; None without K."""
        if self.K is None:
            return None
        return 0.5 * float(self.K[0, 0] + self.K[1, 1])

    def focal_or(self, default_px: float) -> float:
        """:attr:`focal_px`, or ``default_px`` for a camera without intrinsics."""
        f = self.focal_px
        return float(default_px) if f is None else f


@dataclass(frozen=True, eq=False)
class Rig:
    """Cameras rigidly attached to the IMU; stereo = two cameras."""

    cameras: tuple

    def __post_init__(self):
        cams = self.cameras
        if isinstance(cams, Camera):
            cams = (cams,)
        if not isinstance(cams, (list, tuple)) or len(cams) == 0:
            raise InputError("rig.cameras", "a non-empty sequence of Camera", describe(cams))
        for i, c in enumerate(cams):
            if not isinstance(c, Camera):
                raise InputError(f"rig.cameras[{i}]", "a Camera", describe(c))
        _set(self, "cameras", tuple(cams))

    def __len__(self) -> int:
        return len(self.cameras)

    def __getitem__(self, i) -> Camera:
        return self.cameras[i]

    @functools.cached_property
    def R_imu_cam(self) -> np.ndarray:
        """(C, 3, 3) camera rotations in the IMU frame (read-only)."""
        R = np.stack([c.R_imu_cam for c in self.cameras])
        R.setflags(write=False)
        return R

    @functools.cached_property
    def p_imu_cam(self) -> np.ndarray:
        """(C, 3) camera positions in the IMU frame, m (read-only)."""
        p = np.stack([c.p_imu_cam for c in self.cameras])
        p.setflags(write=False)
        return p

    @functools.cached_property
    def baseline(self) -> float:
        """Largest distance between the first camera and another one, m (0 for a single camera)."""
        p = self.p_imu_cam
        return float(np.linalg.norm(p - p[0], axis=1).max())


# ------------------------------------------------------------------ observations


@dataclass(frozen=True, eq=False)
class Observations:
    """Feature observations.

    t (N,) exposure time of each observation, s (rolling shutter: includes the row
    offset); cam (N,) index into the rig; point_id (N,) landmark id; xy (N, 2)
    undistorted normalized coordinates.  frame_t (N,) optional: start time of the
    image the observation comes from (defaults to t; used for keyframes).
    """

    t: np.ndarray
    cam: np.ndarray
    point_id: np.ndarray
    xy: np.ndarray
    frame_t: np.ndarray | None = None

    def __post_init__(self):
        sizes: dict = {}
        t = float_array("obs.t", self.t, ("N",), sizes)
        cam = int_array("obs.cam", self.cam, ("N",), sizes)
        pid = int_array("obs.point_id", self.point_id, ("N",), sizes)
        xy = float_array("obs.xy", self.xy, ("N", 2), sizes)
        if t.shape[0] == 0:
            raise InputError("obs", "at least one observation", "0")
        big = np.abs(xy).max(axis=1) > MAX_NORMALIZED_COORD
        if np.any(big):
            i = int(np.argmax(big))
            raise InputError("obs.xy", f"normalized coordinates within +-{MAX_NORMALIZED_COORD:g} (a bearing within "
                             "89.94 deg of the optical axis, in front of the camera)", f"{xy[i].tolist()} at index {i}")
        if np.any(cam < 0):
            raise InputError("obs.cam", "non-negative camera indices", f"{int(cam.min())}")
        if self.frame_t is None:
            ft = t
        else:
            ft = float_array("obs.frame_t", self.frame_t, ("N",), sizes)
            if np.any(ft > t + 1e-12):
                i = int(np.argmax(ft > t + 1e-12))
                raise InputError("obs.frame_t", "frame start time <= observation time t",
                                 f"frame_t={ft[i]!r} > t={t[i]!r} at index {i}")
        _set(self, "t", t)
        _set(self, "cam", cam)
        _set(self, "point_id", pid)
        _set(self, "xy", xy)
        _set(self, "frame_t", ft)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_bearings(cls, t, cam, point_id, bearings, frame_t=None, tol: float = 1e-6) -> "Observations":
        """Build from unit bearing vectors (N, 3) in the camera frame (z > 0 in front)."""
        sizes: dict = {}
        b = float_array("obs.bearings", bearings, ("N", 3), sizes)
        float_array("obs.t", t, ("N",), sizes)
        tol = finite_scalar("tol", tol, positive=True)
        n = np.linalg.norm(b, axis=1)
        if np.any(n == 0):
            raise InputError("obs.bearings", "non-zero unit vectors", f"zero vector at index {int(np.argmax(n == 0))}")
        bad = np.abs(n - 1) > tol
        if np.any(bad):
            i = int(np.argmax(bad))
            raise InputError("obs.bearings", f"unit vectors (|norm - 1| <= {tol:g})", f"norm {n[i]:.6g} at index {i}")
        if np.any(b[:, 2] <= 0):
            i = int(np.argmax(b[:, 2] <= 0))
            raise InputError("obs.bearings", "bearings in front of the camera (z > 0)",
                             f"z = {b[i, 2]:.6g} at index {i}")
        return cls(t, cam, point_id, b[:, :2] / b[:, 2:3], frame_t)

    def subset(self, mask_or_index) -> "Observations":
        """Observations selected by a boolean mask or an index array."""
        idx = np.asarray(mask_or_index)
        return Observations(self.t[idx], self.cam[idx], self.point_id[idx], self.xy[idx], self.frame_t[idx])

    def track_lengths(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids, counts): the distinct point ids and their number of observations."""
        return np.unique(self.point_id, return_counts=True)

    def drop_short_tracks(self, min_len: int = 2) -> "Observations":
        """Drop observations of points seen fewer than ``min_len`` times."""
        ids, inv, cnt = np.unique(self.point_id, return_inverse=True, return_counts=True)
        return self.subset(cnt[inv] >= min_len)

    def bearings(self) -> np.ndarray:
        """(N, 3) unit bearing vectors in the camera frame."""
        b = np.empty((len(self), 3))
        b[:, :2] = self.xy
        b[:, 2] = 1.0
        return b / np.linalg.norm(b, axis=1, keepdims=True)


def fisheye_bearings(camera: Camera, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit bearings (n, 3) in the camera frame and validity (n,) of pixels uv (n, 2) of an equidistant
    camera (OpenCV's fisheye model, theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
    k4 theta^8)); rays may pass 90 deg from the axis.  Newton on theta; a pixel is valid where the
    model inverts (converged, 0 <= theta < pi, monotonic there)."""
    K = camera.K
    d = camera.dist if camera.dist is not None else np.zeros(4)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    yd = (uv[:, 1] - K[1, 2]) / K[1, 1]
    xd = (uv[:, 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
    theta_d = np.hypot(xd, yd)

    def f_df(th, td):
        t2 = th * th
        f = th * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) - td
        df = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])))
        return f, df

    theta = theta_d.copy()
    active = np.arange(theta.shape[0])
    for _ in range(40):  # Newton, each pixel until its step stops changing theta (quadratic: ~5 steps)
        th = theta[active]
        f, df = f_df(th, theta_d[active])
        new = th - f / np.where(np.abs(df) < 1e-12, 1e-12, df)
        theta[active] = new
        active = active[np.abs(new - th) > 1e-15 * np.maximum(1.0, np.abs(new))]
        if active.size == 0:
            break
    res, df = f_df(theta, theta_d)
    ok = (np.abs(res) < 1e-9) & (theta >= 0) & (theta < np.pi) & (df > 0)
    s = np.where(theta_d > 1e-15, np.sin(theta) / np.where(theta_d > 1e-15, theta_d, 1.0), 1.0)
    return np.stack([xd * s, yd * s, np.cos(theta)], axis=-1), ok


def undistort_pixels(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Undistorted normalized coordinates (n, 2) of distorted pixels uv (n, 2) of ``camera``.

    radtan: ``cv2.undistortPoints`` iterated to 1e-12.  equidistant: :func:`fisheye_bearings`
    (Newton on the ray angle), agreeing with ``cv2.fisheye.distortPoints`` to ~1e-13 px.  An
    equidistant pixel whose ray is 90 deg or more from the optical axis has no
    normalized coordinates: it comes back as NaN, and callers must reject it
    (``observations_from_pixels`` raises InputError).
    """
    import cv2  # local: keeps import of the data model light

    if camera.K is None:
        raise InputError("camera.K", "intrinsics to convert pixels", "None")
    pts = np.ascontiguousarray(np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2))
    if pts.shape[0] == 0:
        return np.zeros((0, 2))
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    if camera.model == "equidistant":
        bearings, ok = fisheye_bearings(camera, pts.reshape(-1, 2))
        ok &= bearings[:, 2] > np.cos(np.pi / 2 - 1e-6)
        xy = np.full((bearings.shape[0], 2), np.nan)
        xy[ok] = bearings[ok, :2] / bearings[ok, 2:3]
        return xy
    dist = camera.dist if camera.dist is not None else np.zeros(4)
    K = camera.K
    if K[0, 1] != 0.0:  # cv2.undistortPoints ignores the skew: take it out of the pixels first
        pts = pts.copy()
        pts[:, 0, 0] -= K[0, 1] * (pts[:, 0, 1] - K[1, 2]) / K[1, 1]
        K = K.copy()
        K[0, 1] = 0.0
    return cv2.undistortPoints(pts, K, dist, criteria=crit).reshape(-1, 2)


def distort_normalized(camera: Camera, xy: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of undistorted normalized coordinates xy (n, 2): the inverse of
    :func:`undistort_pixels` (OpenCV's radtan or equidistant model)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if camera.K is None:
        raise InputError("camera.K", "intrinsics to convert to pixels", "None")
    d = np.zeros(8) if camera.dist is None else camera.dist
    x, y = xy[:, 0], xy[:, 1]
    if camera.model == "equidistant":
        r = np.hypot(x, y)
        th = np.arctan(r)
        t2 = th * th
        thd = th * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
        s = np.where(r > 1e-12, thd / np.where(r > 1e-12, r, 1), 1.0)
        xd, yd = x * s, y * s
    elif d.shape[0] > 5 and np.any(d[5:] != 0):
        # the rational / thin-prism / tilted models (8, 12, 14 coefficients): OpenCV's own projection,
        # the model undistort_pixels inverts
        import cv2

        P = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1).reshape(-1, 1, 3)
        uv, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), np.eye(3), np.asarray(d, dtype=np.float64))
        xd, yd = uv.reshape(-1, 2).T
    else:
        dd = np.zeros(5)
        dd[: min(5, d.shape[0])] = d[:5]
        k1, k2, p1, p2, k3 = dd
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = camera.K
    return np.stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)


def observations_from_pixels(rig: Rig, frame_t, cam, point_id, uv) -> Observations:
    """Observations from distorted pixel measurements.

    Each pixel goes through its camera's OpenCV model (``cv2.undistortPoints``
    with K and dist) to normalized coordinates.  For a rolling-shutter camera the
    exposure time is ``t = frame_t + v * row_time`` with ``v`` the *distorted*
    (measured) row, as in the paper (Sec. IV, "Rolling Shutter").

    frame_t (N,) time of the first image row, s; cam (N,); point_id (N,); uv (N, 2) px.
    """
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    sizes: dict = {}
    frame_t = float_array("frame_t", frame_t, ("N",), sizes)
    cam = int_array("cam", cam, ("N",), sizes)
    point_id = int_array("point_id", point_id, ("N",), sizes)
    uv = float_array("uv", uv, ("N", 2), sizes)
    if np.any(cam < 0) or np.any(cam >= len(rig)):
        bad = cam[(cam < 0) | (cam >= len(rig))][0]
        raise InputError("cam", f"camera indices in [0, {len(rig) - 1}]", f"{int(bad)}")
    xy = np.empty_like(uv)
    t = frame_t.copy()
    for c in np.unique(cam):
        camera = rig[int(c)]
        m = cam == c
        if camera.K is None:
            raise InputError(f"rig.cameras[{int(c)}].K", "intrinsics to convert pixels", "None")
        if camera.width is not None and camera.height is not None:
            u, v = uv[m, 0], uv[m, 1]
            out = (u < -0.5) | (v < -0.5) | (u > camera.width - 0.5) | (v > camera.height - 0.5)
            if np.any(out):
                i = int(np.flatnonzero(m)[np.argmax(out)])
                raise InputError("uv", f"pixels inside the {camera.width}x{camera.height} image of camera {int(c)}",
                                 f"{uv[i].tolist()} at index {i}")
        xy[m] = undistort_pixels(camera, uv[m])
        bad = ~np.all(np.isfinite(xy[m]), axis=1)
        if np.any(bad):
            i = int(np.flatnonzero(m)[np.argmax(bad)])
            raise InputError("uv", f"pixels whose ray is less than 90 deg from the optical axis of camera {int(c)}",
                             f"{uv[i].tolist()} at index {i} (beyond the field a normalized coordinate can express)")
        if camera.row_time > 0:
            t[m] = frame_t[m] + uv[m, 1] * camera.row_time
    return Observations(t, cam, point_id, xy, frame_t)


# ------------------------------------------------------------------------- frames


@dataclass(frozen=True, eq=False)
class Frame:
    """One image of a stream (all cameras): start time t (s) and its observations
    cam (n,), point_id (n,), xy (n, 2) undistorted normalized, t_obs (n,) exposure
    times (rolling shutter: t + row * row_time; defaults to t)."""

    t: float
    cam: np.ndarray
    point_id: np.ndarray
    xy: np.ndarray
    t_obs: np.ndarray | None = None

    def __post_init__(self):
        _set(self, "t", finite_scalar("frame.t", self.t))
        sizes: dict = {}
        _set(self, "cam", int_array("frame.cam", self.cam, ("n",), sizes))
        _set(self, "point_id", int_array("frame.point_id", self.point_id, ("n",), sizes))
        _set(self, "xy", float_array("frame.xy", self.xy, ("n", 2), sizes))
        if self.t_obs is None:
            t_obs = np.full(self.cam.shape[0], self.t)
            t_obs.setflags(write=False)
        else:
            t_obs = float_array("frame.t_obs", self.t_obs, ("n",), sizes)
            if np.any(t_obs < self.t - 1e-12):
                raise InputError("frame.t_obs", f"times >= the frame time {self.t!r}", f"min {t_obs.min()!r}")
        _set(self, "t_obs", t_obs)

    def __len__(self) -> int:
        return int(self.cam.shape[0])


def frames_from_observations(obs: Observations) -> list:
    """Split observations into frames by their frame start time (sorted)."""
    order = np.argsort(obs.frame_t, kind="stable")
    ft = obs.frame_t[order]
    cuts = np.flatnonzero(np.diff(ft) > 0) + 1
    out = []
    for idx in np.split(order, cuts):
        if idx.size:
            out.append(Frame(float(obs.frame_t[idx[0]]), obs.cam[idx], obs.point_id[idx], obs.xy[idx], obs.t[idx]))
    return out


def observations_from_frames(frames) -> Observations:
    """Concatenate frames into Observations (frame_t = each frame's start time)."""
    if len(frames) == 0:
        raise InputError("frames", "at least one frame", "0")
    return Observations(np.concatenate([f.t_obs for f in frames]), np.concatenate([f.cam for f in frames]),
                        np.concatenate([f.point_id for f in frames]), np.concatenate([f.xy for f in frames]),
                        np.concatenate([np.full(len(f), f.t) for f in frames]))


# ------------------------------------------------------------------------ window


@dataclass(frozen=True, eq=False)
class Window:
    """IMU samples + rig + observations over one initialisation window.

    t0 (s): time of the reference frame (RCS = IMU frame at t0); defaults to the
    earliest observation time.  The IMU must cover [t0, last observation].
    max_imu_gap (s): largest allowed interval between IMU samples inside the
    window (None: 10x the median sample interval).
    """

    imu: ImuData
    rig: Rig
    obs: Observations
    t0: float | None = None
    max_imu_gap: float | None = None

    def __post_init__(self):
        if not isinstance(self.imu, ImuData):
            raise InputError("window.imu", "an ImuData", describe(self.imu))
        rig = self.rig
        if isinstance(rig, Camera):
            rig = Rig((rig,))
        if not isinstance(rig, Rig):
            raise InputError("window.rig", "a Rig", describe(self.rig))
        _set(self, "rig", rig)
        if not isinstance(self.obs, Observations):
            raise InputError("window.obs", "an Observations", describe(self.obs))
        obs = self.obs
        if np.any(obs.cam >= len(rig)):
            i = int(np.argmax(obs.cam >= len(rig)))
            raise InputError("obs.cam", f"camera indices in [0, {len(rig) - 1}] (rig has {len(rig)})",
                             f"{int(obs.cam[i])} at index {i}")
        t_first = float(obs.t.min())
        t_last = float(obs.t.max())
        t0 = t_first if self.t0 is None else finite_scalar("window.t0", self.t0)
        if t0 > t_first + 1e-12:
            raise InputError("window.t0", f"t0 <= earliest observation time {t_first!r}", repr(t0))
        _set(self, "t0", t0)
        imu = self.imu
        if imu.t[0] > t0 + 1e-12 or imu.t[-1] < t_last - 1e-12:
            raise InputError("window.imu.t", f"IMU samples covering [{t0!r}, {t_last!r}]",
                             f"[{imu.t[0]!r}, {imu.t[-1]!r}]")
        # duplicate (point, camera, time) observations
        key = np.lexsort((obs.t, obs.cam, obs.point_id))
        same = ((np.diff(obs.point_id[key]) == 0) & (np.diff(obs.cam[key]) == 0)
                & (np.diff(obs.t[key]) == 0))
        if np.any(same):
            i = int(key[np.argmax(same) + 1])
            raise InputError("obs", "at most one observation per (point_id, cam, t)",
                             f"duplicate of point {int(obs.point_id[i])}, cam {int(obs.cam[i])} at index {i}")
        ids, counts = np.unique(obs.point_id, return_counts=True)
        if np.any(counts < 2):
            bad = ids[counts < 2]
            raise InputError("obs.point_id", "tracks of at least 2 observations (see Observations.drop_short_tracks)",
                             f"{bad.size} single-observation track(s), e.g. point {int(bad[0])}")
        # IMU gaps inside the window
        i0 = max(int(np.searchsorted(imu.t, t0, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(imu.t, t_last, side="left")) + 1, len(imu))
        dts = np.diff(imu.t[i0:i1])
        gap = self.max_imu_gap
        if gap is None:
            gap = 10.0 * float(np.median(np.diff(imu.t))) if len(imu) > 2 else np.inf
        else:
            gap = finite_scalar("window.max_imu_gap", gap, positive=True)
        _set(self, "max_imu_gap", gap)
        if dts.size and dts.max() > gap:
            j = int(np.argmax(dts))
            raise InputError("window.imu.t", f"no gap between IMU samples longer than {gap:.4g} s",
                             f"a gap of {dts[j]:.4g} s at t = {imu.t[i0 + j]!r}")

    @functools.cached_property
    def t_end(self) -> float:
        """Latest observation time, s."""
        return float(self.obs.t.max())

    @functools.cached_property
    def frame_times(self) -> np.ndarray:
        """Distinct frame (start) times in the window, sorted, s."""
        ft = np.unique(self.obs.frame_t)
        ft.setflags(write=False)
        return ft

    @property
    def n_frames(self) -> int:
        return int(self.frame_times.shape[0])

    def with_obs(self, obs: Observations) -> "Window":
        """Same IMU, rig and t0 with other observations."""
        return Window(self.imu, self.rig, obs, self.t0, self.max_imu_gap)


# ----------------------------------------------------------------------- results


class Status(str, enum.Enum):
    """Outcome of a solve; the value is the machine-readable code."""

    OK = "ok"
    TOO_FEW_FRAMES = "too_few_frames"
    TOO_FEW_POINTS = "too_few_points"
    LOW_ACCELERATION = "low_acceleration"
    LOW_ROTATION = "low_rotation"
    LOW_PARALLAX = "low_parallax"
    ILL_CONDITIONED = "ill_conditioned"
    CHEIRALITY = "cheirality"
    GRAVITY_MISMATCH = "gravity_mismatch"
    OUTLIERS = "outliers"
    NOT_CONVERGED = "not_converged"
    NUMERICAL_FAILURE = "numerical_failure"
    STATIC = "static"
    NO_DATA = "no_data"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, eq=False)
class ClosedFormDiagnostics:
    """What a closed-form solve measured about itself.

    cond: 2-norm condition number of the Jacobi-scaled reduced normal matrix
    (6x6 or 9x9).  cheirality: share of observations with positive depth.
    residual_rms: RMS of the solver's own residual (p2o: point-to-ray distance;
    o2o: pairwise reconstruction difference), m.  gravity_unconstrained: g0 of the
    unconstrained solve (RCS, m/s^2).  acc_excitation: RMS deviation of the
    linear acceleration from its window mean, m/s^2.  rotation_deg: largest
    rotation from the reference frame; rotation_axes_deg: second singular value
    of the rotation-vector spread (rotation about a second axis).
    parallax_deg: median over points of the largest angle between two of its
    rays.  n_observations: observations of the window (with an outlier stage,
    the caller's count, inliers and outliers); n_outliers: how many of them the
    outlier stage rejected; outlier_iterations: its re-solves;
    outlier_threshold_px: its final threshold on the angular reprojection
    error, pixel equivalents (NaN without the stage).  Times in seconds:
    t_integrate (IMU integration), t_build (reduced system), t_solve (reduced
    solve and back-substitution of points, depths and residuals), t_gates (the
    numbers the gates need and their evaluation), t_total (the whole call,
    argument checks and result included; the rest is Python overhead).
    """

    cond: float = float("nan")
    cheirality: float = float("nan")
    residual_rms: float = float("nan")
    gravity_unconstrained: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    acc_excitation: float = float("nan")
    rotation_deg: float = float("nan")
    rotation_axes_deg: float = float("nan")
    parallax_deg: float = float("nan")
    n_observations: int = 0
    n_points: int = 0
    n_frames: int = 0
    n_outliers: int = 0
    outlier_iterations: int = 0
    outlier_threshold_px: float = float("nan")
    t_integrate: float = 0.0
    t_build: float = 0.0
    t_solve: float = 0.0
    t_gates: float = 0.0
    t_total: float = 0.0


@dataclass(frozen=True, eq=False)
class ClosedFormResult:
    """Result of :func:`solve_p2o` / :func:`solve_o2o`.

    v0 (3,) IMU velocity at t0 in RCS, m/s.  g0 (3,) gravity acceleration in RCS,
    m/s^2 (points down).  acc_bias (3,) gtsam convention (zeros if not
    estimated).  gyro_bias (3,) the gyroscope bias that was removed (zeros if none).
    point_ids (M,), points (M, 3) in RCS, m.  depths (N,) per observation in input
    order (lambda of eq. 1, > 0 in front), m.  inliers (N,) bool: observations
    used (all True without an outlier stage; with one, rejected observations
    are False, their points may be absent from point_ids and their depths are
    the informative ray distances documented in
    :mod:`visfm_gtsam.closed_form.outliers`).
    ok/status/reason: ``ok`` is True only for ``Status.OK``; otherwise the
    numbers are the best the solver could do (NaN where nothing could be computed).
    """

    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    depths: np.ndarray
    ok: bool
    status: Status
    reason: str
    solver: str
    t0: float
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc_bias_estimated: bool = False
    inliers: np.ndarray | None = None
    diagnostics: ClosedFormDiagnostics = field(default_factory=ClosedFormDiagnostics)

    def raise_for_status(self) -> "ClosedFormResult":
        """Return self if ok, else raise :class:`DegenerateWindowError` with the status and reason."""
        if not self.ok:
            from .errors import DegenerateWindowError
            raise DegenerateWindowError(self.status, self.reason)
        return self

    def point(self, point_id: int) -> np.ndarray:
        """Position (3,) of one landmark in RCS."""
        i = np.searchsorted(self.point_ids, point_id)
        if i >= self.point_ids.shape[0] or self.point_ids[i] != point_id:
            raise InputError("point_id", "an id of a reconstructed point", repr(point_id))
        return self.points[i]
