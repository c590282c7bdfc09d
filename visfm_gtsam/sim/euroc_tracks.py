"""Windows over real EuRoC IMU data with synthetic feature tracks and a known answer.

The IMU samples (real noise, real biases) and the stereo calibration
(intrinsics, radial-tangential distortion, extrinsics) come from an EuRoC ASL
folder (:func:`visfm_gtsam.io.read_euroc`); only the image measurements are
synthesised, from the ground-truth poses:

1. Frame times: the camera's image times when its ``data.csv`` is present,
   else a grid at the camera rate (20 Hz) from ``t0``; every ``stride``-th
   frame, ``n_frames`` of them.
2. Scene: ``n_points`` world points back-projected from ``n_anchors``
   anchor frames spread over the window (first ... last), each through a
   uniformly random pixel of cam0 at a uniformly random depth in
   ``depth_range`` (default 1-8 m, a room-sized scene).
3. Projection of every point into every frame and camera through the
   ground-truth IMU pose (slerp/linear interpolation of the 40 Hz ground
   truth), the camera extrinsic and the distortion model; a point is visible
   when it is at least ``near`` m in front of the camera, its undistorted
   radius stays inside the radius of the image border (where the
   distortion polynomial is trusted) and the pixel is inside the image with
   ``margin_px``.  Optional Gaussian pixel noise ``sigma_px``.
4. Tracks seen fewer than ``min_track_length`` times are dropped; the pixels
   become :class:`Observations` through :func:`observations_from_pixels`
   (OpenCV undistortion), as a user's tracker output would.

Ground truth is returned in the RCS = IMU frame at t0 (EuRoC's body frame is
the IMU frame): v0, g0 (world gravity [0, 0, -gravity], z up), biases (gtsam
sign, mean of the ground truth over the window), points, and the IMU poses at
the frame times.

Measured on EuRoC V1_02 (``tests/test_euroc_tracks.py``): stereo windows of
1-1.5 s, p2o with the ground-truth gyro bias and the accelerometer bias
subtracted recover v0 to ~0.5-4 cm/s and gravity to < 0.7 deg; without the
gyro bias (~0.08 rad/s about z) the errors are ~10-120 cm/s and 1.7-7 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_int, finite_scalar
from ..errors import InputError
from ..types import Camera, ImuData, Rig, Window, observations_from_pixels
from .scene import add_pixel_noise, distort

__all__ = ["EurocWindowTruth", "EurocTrackWindow", "euroc_window", "euroc_frame_times", "euroc_stream"]


@dataclass(frozen=True, eq=False)
class EurocWindowTruth:
    """Known answer of a :func:`euroc_window`, in the RCS unless named ``_w``.

    t0 s; R_w_rcs (3, 3), p_w_rcs (3,) m: pose of the RCS (IMU at t0) in the
    EuRoC world.  v0 (3,) m/s; g0 (3,) m/s^2.  gyro_bias (3,) rad/s, acc_bias
    (3,) m/s^2: ground-truth biases averaged over the window, ``corrected =
    measured - bias``.  point_ids (M,), points (M, 3) m, points_w (M, 3) m.
    frame_times (F,) s; R_frames (F, 3, 3), p_frames (F, 3) m, v_frames (F, 3)
    m/s: IMU pose and velocity at each frame time.
    """

    t0: float
    R_w_rcs: np.ndarray
    p_w_rcs: np.ndarray
    v0: np.ndarray
    g0: np.ndarray
    gyro_bias: np.ndarray
    acc_bias: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    points_w: np.ndarray
    frame_times: np.ndarray
    R_frames: np.ndarray
    p_frames: np.ndarray
    v_frames: np.ndarray


@dataclass(frozen=True, eq=False)
class EurocTrackWindow:
    """A :class:`Window` over the real IMU and its :class:`EurocWindowTruth`."""

    window: Window
    truth: EurocWindowTruth


def euroc_frame_times(data, t0: float, n_frames: int, stride: int = 1, camera: int = 0) -> np.ndarray:
    """Frame times (n_frames,) s: the camera's image times from t0 on (every ``stride``-th),
    or the grid ``t0 + k stride / rate_hz`` when the dataset has no image list."""
    check_int("n_frames", n_frames, minimum=2)
    check_int("stride", stride, minimum=1)
    t0 = finite_scalar("t0", t0)
    times = data.camera_times[camera] if data.camera_times else None
    if times is not None:
        i0 = int(np.searchsorted(times, t0 - 1e-9))
        idx = i0 + stride * np.arange(n_frames)
        if idx[-1] >= times.shape[0]:
            raise InputError("t0", f"{n_frames} frames (stride {stride}) after t0 in the {times.shape[0]} images",
                             f"t0 = {t0!r}")
        return np.array(times[idx], dtype=float)
    rate = data.camera_rates[camera] if data.camera_rates else None
    if rate is None:
        raise InputError(f"camera_rates[{camera}]", "a camera rate (rate_hz in sensor.yaml) or image times", "None")
    return t0 + stride * np.arange(n_frames) / rate


def _border_radius(cam: Camera) -> float:
    """Largest undistorted normalized radius of the image border (where the model is valid)."""
    if cam.dist is None:
        corners = np.array([[0.0, 0.0], [cam.width - 1.0, 0.0], [0.0, cam.height - 1.0],
                            [cam.width - 1.0, cam.height - 1.0]])
        return float(np.linalg.norm((corners - cam.K[:2, 2]) / np.diag(cam.K)[:2], axis=1).max())
    import cv2

    n = 64
    u = np.linspace(0.0, cam.width - 1.0, n)
    v = np.linspace(0.0, cam.height - 1.0, n)
    border = np.concatenate([np.column_stack([u, np.zeros(n)]), np.column_stack([u, np.full(n, v[-1])]),
                             np.column_stack([np.zeros(n), v]), np.column_stack([np.full(n, u[-1]), v])])
    xy = cv2.undistortPoints(border.reshape(-1, 1, 2), cam.K, cam.dist,
                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)).reshape(-1, 2)
    return float(np.linalg.norm(xy, axis=1).max())


def _project(cam: Camera, R_wb: np.ndarray, p_wb: np.ndarray, P_w: np.ndarray):
    """Pixels (n, 2), depth z (n,) and undistorted radius (n,) of world points in one frame."""
    R_wc = R_wb @ cam.R_imu_cam
    p_wc = p_wb + R_wb @ cam.p_imu_cam
    X = (P_w - p_wc) @ R_wc
    z = X[:, 2]
    xy = X[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    uv = distort(xy, cam.dist) @ cam.K[:2, :2].T + cam.K[:2, 2]
    return uv, z, np.linalg.norm(xy, axis=1)


def euroc_window(data, t0: float, n_frames: int = 20, *, rng: np.random.Generator, stride: int = 1,
                 cameras=None, n_points: int = 200, n_anchors: int = 3, depth_range=(1.0, 8.0),
                 sigma_px: float = 0.0, margin_px: float = 2.0, near: float = 0.2, min_track_length: int = 2,
                 gravity: float = 9.81, subtract_acc_bias: bool = False) -> EurocTrackWindow:
    """A window of real IMU samples with synthetic tracks (see the module docstring).

    data: :class:`visfm_gtsam.io.EurocData` with ground truth and cameras.
    t0: start of the window, s (the data's clock, from the first IMU sample);
    the frames are :func:`euroc_frame_times`.  cameras: indices into
    ``data.rig`` (default all: stereo on EuRoC).  rng: numpy Generator for the
    scene and the pixel noise.  sigma_px: pixel noise standard deviation, px.
    subtract_acc_bias: remove the ground-truth accelerometer bias (interpolated
    at each IMU sample) from the window's accelerometer readings, so that a
    solver without a bias model sees only the gyroscope bias (on EuRoC V1_02
    the accelerometer bias, ~0.14 m/s^2 across gravity, otherwise tilts the
    gravity estimate by ~0.8 deg).  ``truth.acc_bias`` is then zero.
    Returns :class:`EurocTrackWindow`; the window's t0 is the first frame time.
    """
    from ..io.euroc import EurocData

    if not isinstance(data, EurocData):
        raise InputError("data", "an EurocData (visfm_gtsam.io.read_euroc)", type(data).__name__)
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng", "a numpy Generator", type(rng).__name__)
    gt = data.ground_truth
    if gt is None:
        raise InputError("data.ground_truth", "ground truth (state_groundtruth_estimate0)", "None")
    if data.rig is None:
        raise InputError("data.rig", "the camera calibration (camN/sensor.yaml)", "None")
    cam_idx = tuple(range(len(data.rig))) if cameras is None else tuple(int(c) for c in cameras)
    if not cam_idx or any(c < 0 or c >= len(data.rig) for c in cam_idx):
        raise InputError("cameras", f"indices into the rig of {len(data.rig)} camera(s)", repr(cameras))
    sigma_px = finite_scalar("sigma_px", sigma_px, nonneg=True)
    lo, hi = (finite_scalar("depth_range", float(d), positive=True) for d in depth_range)
    if hi < lo:
        raise InputError("depth_range", "(min, max) with min <= max", repr(depth_range))
    check_int("n_anchors", n_anchors, minimum=1)

    ft = euroc_frame_times(data, t0, n_frames, stride, camera=cam_idx[0])
    if not gt.covers(ft[0], ft[-1]):
        raise InputError("t0", f"frames inside the ground truth [{gt.t_start!r}, {gt.t_end!r}] s",
                         f"frames at [{float(ft[0])!r}, {float(ft[-1])!r}] s")
    rig = Rig(tuple(data.rig[c] for c in cam_idx))
    states = gt.at(ft)
    R_wb, p_wb = states.R_w, states.p_w

    # 2. scene: back-projected from anchor frames through cam0 of the window
    cam0 = rig[0]
    anchors = np.unique(np.round(np.linspace(0, ft.shape[0] - 1, n_anchors)).astype(int))
    per = np.diff(np.round(np.linspace(0, n_points, anchors.shape[0] + 1)).astype(int))
    pts = []
    import cv2

    for a, m in zip(anchors, per):
        uv = np.column_stack([rng.uniform(margin_px, cam0.width - 1 - margin_px, m),
                              rng.uniform(margin_px, cam0.height - 1 - margin_px, m)])
        depth = rng.uniform(lo, hi, m)
        if cam0.dist is None:
            xy = (uv - cam0.K[:2, 2]) / np.diag(cam0.K)[:2]
        else:
            xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam0.K, cam0.dist,
                                     criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
                                     ).reshape(-1, 2)
        X_c = np.column_stack([xy, np.ones(m)]) * depth[:, None]
        X_b = X_c @ cam0.R_imu_cam.T + cam0.p_imu_cam
        pts.append(p_wb[a] + X_b @ R_wb[a].T)
    P_w = np.concatenate(pts)
    pids = np.arange(P_w.shape[0])

    # 3. projection into every frame and camera
    r_max = [_border_radius(c) * 1.02 for c in rig.cameras]
    rows = []
    for fi, f in enumerate(ft):
        for ci, cam in enumerate(rig.cameras):
            uv, z, r = _project(cam, R_wb[fi], p_wb[fi], P_w)
            if sigma_px > 0:
                uv = uv + rng.normal(0.0, sigma_px, uv.shape)
            vis = ((z > near) & (r <= r_max[ci]) & (uv[:, 0] >= margin_px) & (uv[:, 1] >= margin_px)
                   & (uv[:, 0] <= cam.width - 1 - margin_px) & (uv[:, 1] <= cam.height - 1 - margin_px))
            k = int(vis.sum())
            rows.append((np.full(k, f), np.full(k, ci), pids[vis], uv[vis]))
    frame_t = np.concatenate([r[0] for r in rows])
    cam = np.concatenate([r[1] for r in rows]).astype(np.int64)
    pid = np.concatenate([r[2] for r in rows])
    uvm = np.concatenate([r[3] for r in rows])
    ids, inv, cnt = np.unique(pid, return_inverse=True, return_counts=True)
    keep = cnt[inv] >= max(int(min_track_length), 2)
    if not np.any(keep):
        raise InputError("t0", "a window in which some points are seen at least twice", f"none at t0 = {t0!r}")
    obs = observations_from_pixels(rig, frame_t[keep], cam[keep], pid[keep], uvm[keep])
    imu = data.imu.slice(ft[0], ft[-1])
    if subtract_acc_bias:
        b = gt.at(np.clip(imu.t, gt.t_start, gt.t_end)).acc_bias
        imu = ImuData(imu.t, imu.gyro, imu.acc - b)
    window = Window(imu, rig, obs, t0=float(ft[0]))

    # truth in the RCS
    R0, p0 = R_wb[0], p_wb[0]
    seen = np.unique(obs.point_id)
    g_w = np.array([0.0, 0.0, -finite_scalar("gravity", gravity, positive=True)])
    t_imu = imu.t[(imu.t >= ft[0]) & (imu.t <= ft[-1])]
    bias = gt.at(t_imu if t_imu.size else ft)
    truth = EurocWindowTruth(
        t0=float(ft[0]), R_w_rcs=R0, p_w_rcs=p0, v0=R0.T @ states.v_w[0], g0=R0.T @ g_w,
        gyro_bias=bias.gyro_bias.mean(axis=0),
        acc_bias=np.zeros(3) if subtract_acc_bias else bias.acc_bias.mean(axis=0),
        point_ids=seen, points=(P_w[seen] - p0) @ R0, points_w=P_w[seen], frame_times=ft,
        R_frames=np.einsum("ji,njk->nik", R0, R_wb), p_frames=(p_wb - p0) @ R0, v_frames=states.v_w @ R0)
    return EurocTrackWindow(window, truth)


def euroc_stream(data, *, rng: np.random.Generator, sigma_px: float = 0.5, n_landmarks: int = 3000,
                 max_features: int = 80, margin: float = 3.0, clearance: float = 0.8, max_range: float = 10.0,
                 near: float = 0.2, margin_px: float = 2.0) -> list:
    """Frames of synthetic tracks over a whole EuRoC recording (for ``visfm vio`` on an ASL folder).

    A static room-like scene: ``n_landmarks`` points uniform in the box that
    encloses the ground-truth path grown by ``margin`` m, none closer than
    ``clearance`` m to the path.  Each frame (the cameras' image times when
    listed, else the camera rate over the ground-truth span) observes, in every
    camera, the points in front (``near`` .. ``max_range`` m) and inside the
    image (real intrinsics and distortion); at most ``max_features`` of them
    per frame, chosen by a fixed per-point priority so tracks persist.  Pixel
    noise ``sigma_px``; pixels become normalized coordinates through
    :func:`observations_from_pixels`.  Returns a list of :class:`Frame`.
    """
    from ..io.euroc import EurocData
    from ..types import Frame

    if not isinstance(data, EurocData):
        raise InputError("data", "an EurocData (visfm_gtsam.io.read_euroc)", type(data).__name__)
    gt = data.ground_truth
    if gt is None or data.rig is None:
        raise InputError("data", "ground truth and a camera calibration", "missing")
    sigma_px = finite_scalar("sigma_px", sigma_px, nonneg=True)
    rig = data.rig
    times = data.camera_times[0] if data.camera_times and data.camera_times[0] is not None else None
    t_lo, t_hi = max(gt.t_start, float(data.imu.t[0])), min(gt.t_end, float(data.imu.t[-1]))
    if times is None:
        rate = data.camera_rates[0] if data.camera_rates else 20.0
        times = np.arange(np.ceil(t_lo * rate), np.floor(t_hi * rate) + 1) / rate
    times = np.asarray(times, float)
    times = times[(times >= t_lo) & (times <= t_hi)]
    path = gt.at(np.linspace(t_lo, t_hi, 200)).p_w
    lo, hi = path.min(axis=0) - margin, path.max(axis=0) + margin
    cand = rng.uniform(lo, hi, (3 * n_landmarks, 3))
    d = np.min(np.linalg.norm(cand[:, None, :] - path[None, :, :], axis=2), axis=1)
    P_w = cand[d > clearance][:n_landmarks]
    priority = rng.permutation(P_w.shape[0])
    r_max = [_border_radius(c) * 1.02 for c in rig.cameras]
    states = gt.at(times)
    frames = []
    for fi, f in enumerate(times):
        vis_all = []
        for ci, cam in enumerate(rig.cameras):
            uv, z, r = _project(cam, states.R_w[fi], states.p_w[fi], P_w)
            vis = ((z > near) & (z < max_range) & (r <= r_max[ci]) & (uv[:, 0] >= margin_px)
                   & (uv[:, 1] >= margin_px) & (uv[:, 0] <= cam.width - 1 - margin_px)
                   & (uv[:, 1] <= cam.height - 1 - margin_px))
            vis_all.append((uv, vis))
        first = np.flatnonzero(vis_all[0][1])
        keep = first[np.argsort(priority[first])][:max_features]
        cams, pids, uvs = [], [], []
        for ci, (uv, vis) in enumerate(vis_all):
            sel = keep[vis[keep]]
            cams.append(np.full(sel.size, ci))
            pids.append(sel)
            uvs.append(uv[sel])
        cam_a = np.concatenate(cams).astype(np.int64)
        pid = np.concatenate(pids)
        uvm = add_pixel_noise(np.concatenate(uvs), cam_a, rig, sigma_px, rng)
        if pid.size == 0:
            frames.append(Frame(float(f), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2))))
            continue
        obs = observations_from_pixels(rig, np.full(pid.size, f), cam_a, pid, uvm)
        frames.append(Frame(float(f), obs.cam, obs.point_id, obs.xy, obs.t))
    return frames
