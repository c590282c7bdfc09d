"""Synthetic windows reproducing the paper's set-up (Sec. VI-A, VI-B).

* IMU sampled from a continuous trajectory (default 800 Hz) through one
  error model, :class:`ImuNoise`: ``measured = true + bias(t) + white`` (gtsam
  sign), white noise ``density * sqrt(rate)`` per sample, biases starting at
  the given values at the first sample and random-walking ``walk / sqrt(rate)``
  per sample (:func:`sample_imu`, which can return the bias trajectories).
* Stereo (or mono) VGA rig at 30 Hz, pinhole with optional OpenCV
  radial-tangential distortion and optional rolling shutter (``row_time``).
* Per window, 100 points back-projected on an even 10 x 10 grid of the
  reference frame's first camera with random depth in [1, 15] m, re-projected
  into every frame and camera of the window where they are visible, Gaussian
  pixel noise ``sigma_px``, then converted to observations through the same
  pixel helper a user would call (undistortion, rolling-shutter row times).
* Windows of N frames with temporal down-sampling N_f (every N_f-th frame).
* Ground truth in the RCS (IMU frame at the window's first frame time).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import describe, float_array
from ..errors import InputError
from ..imu_noise import ImuNoiseModel, sample_errors
from ..types import Camera, ImuData, Observations, Rig, Window, observations_from_pixels
from .trajectory import Trajectory

__all__ = ["ImuNoise", "sample_imu", "make_rig", "WindowTruth", "SimWindow", "SimSequence", "simulate_window",
           "observe", "add_pixel_noise",
           "project_points", "distort"]


@dataclass(frozen=True, kw_only=True)
class ImuNoise(ImuNoiseModel):
    """The simulator's IMU error model: an :class:`~visfm_gtsam.imu_noise.ImuNoiseModel` plus initial biases.

    Densities and random walks as in :mod:`visfm_gtsam.imu_noise` (per sqrt(Hz));
    they default to 0, a noise-free simulation.  ``gyro_bias`` (rad/s) and
    ``acc_bias`` (m/s^2) are the biases at the first sample, gtsam sign
    (``measured = true + bias``); from there they random-walk with
    ``gyro_random_walk`` / ``acc_random_walk`` (constant when those are 0).
    Keyword-only, like :class:`ImuNoiseModel`; ``source`` is "caller".
    :attr:`model` is the plain noise model an estimator should assume.
    """

    gyro_noise_density: float = 0.0     # rad/s/sqrt(Hz)
    gyro_random_walk: float = 0.0       # rad/s^2/sqrt(Hz)
    acc_noise_density: float = 0.0      # m/s^2/sqrt(Hz)
    acc_random_walk: float = 0.0        # m/s^3/sqrt(Hz)
    source: str = "caller"
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s at the first sample
    acc_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)   # m/s^2 at the first sample

    def __post_init__(self):
        super().__post_init__()
        for name in ("gyro_bias", "acc_bias"):
            b = float_array(f"imu.{name}", getattr(self, name), (3,))
            object.__setattr__(self, name, tuple(float(v) for v in b))

    @classmethod
    def from_model(cls, model: ImuNoiseModel, *, gyro_bias=(0.0, 0.0, 0.0),
                   acc_bias=(0.0, 0.0, 0.0)) -> "ImuNoise":
        """The densities, random walks, integration sigma and rate of ``model``, with these initial biases."""
        if not isinstance(model, ImuNoiseModel):
            raise InputError("model", "an ImuNoiseModel", describe(model))
        return cls(**{n: getattr(model, n) for n in _MODEL_VALUES}, gyro_bias=gyro_bias, acc_bias=acc_bias)

    @property
    def model(self) -> ImuNoiseModel:
        """The plain :class:`ImuNoiseModel` (same densities, no biases, source "caller") an estimator should
        assume for data sampled with this error model."""
        return ImuNoiseModel(**{n: getattr(self, n) for n in _MODEL_VALUES}, source="caller")


_MODEL_VALUES = ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk",
                 "integration_sigma", "rate_hz")


def sample_imu(traj: Trajectory, t_start: float, t_end: float, rate: float = 800.0,
               noise: ImuNoiseModel | None = None, rng: np.random.Generator | None = None, *,
               return_biases: bool = False):
    """IMU readings sampled from the continuous motion on [t_start, t_end] at ``rate`` Hz.

    ``measured = true + bias(t) + white`` (gtsam sign).  noise: an :class:`ImuNoise`
    (a plain :class:`ImuNoiseModel` means zero initial biases; None: noise-free,
    no bias).  Per sample the white noise has std ``density * sqrt(rate)``; the
    biases equal ``noise.gyro_bias`` / ``noise.acc_bias`` at the first sample and
    then move by a Gaussian increment of std ``walk / sqrt(rate)`` per sample.
    Draw order from ``rng`` (needed when any density is positive): gyro white
    noise (K, 3), acc white noise (K, 3), gyro bias increments (K, 3; only with a
    gyro random walk), acc bias increments (K, 3; only with an acc random walk),
    the first increment being discarded.

    Returns ImuData, or with ``return_biases`` (ImuData, gyro_bias (K, 3) rad/s,
    acc_bias (K, 3) m/s^2): the true bias at every sample.
    """
    if rate <= 0:
        raise InputError("rate", "a positive IMU rate in Hz", repr(rate))
    if noise is None:
        noise = ImuNoise()
    elif not isinstance(noise, ImuNoiseModel):
        raise InputError("noise", "an ImuNoise, an ImuNoiseModel or None", describe(noise))
    elif not isinstance(noise, ImuNoise):
        noise = ImuNoise.from_model(noise)
    n = int(np.floor((t_end - t_start) * rate + 1e-9)) + 1
    t = t_start + np.arange(n) / rate
    if t[-1] < t_end - 1e-12:
        t = np.append(t, t[-1] + 1.0 / rate)
    shape = (t.shape[0], 3)
    gyro_bias = np.broadcast_to(np.asarray(noise.gyro_bias, dtype=float), shape)
    acc_bias = np.broadcast_to(np.asarray(noise.acc_bias, dtype=float), shape)
    gyro_white = acc_white = 0.0
    if not noise.zero:
        if rng is None:
            raise InputError("rng", "a numpy Generator for a noisy IMU", "None")
        gyro_white, acc_white, gyro_walk, acc_walk = sample_errors(noise, t.shape[0], rate, rng)
        gyro_bias, acc_bias = gyro_bias + gyro_walk, acc_bias + acc_walk
    imu = ImuData(t, traj.omega_body(t) + gyro_bias + gyro_white, traj.specific_force(t) + acc_bias + acc_white)
    if return_biases:
        return imu, np.array(gyro_bias), np.array(acc_bias)
    return imu


def _R_body_cam_forward() -> np.ndarray:
    """Camera looking along body +x: cam x = -body y, cam y = -body z, cam z = body x."""
    return np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def make_rig(stereo: bool = True, baseline: float = 0.1, focal: float = 460.0, width: int = 640,
             height: int = 480, row_time: float = 0.0, dist=None, lever_arm=(0.05, 0.0, 0.02),
             tilt_deg: float = 3.0) -> Rig:
    """A forward-looking VGA rig; ``baseline`` m between the two cameras along body y.

    The extrinsic includes a small ``tilt_deg`` rotation and a lever arm so that
    nothing is accidentally axis-aligned.
    """
    from ..lie import so3_exp

    K = np.array([[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    R = so3_exp(np.radians(tilt_deg) * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])) \
        @ _R_body_cam_forward()
    cams = []
    offsets = [0.5 * baseline, -0.5 * baseline] if stereo else [0.0]
    for off in offsets:
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.asarray(lever_arm, dtype=float) + np.array([0.0, off, 0.0])
        cams.append(Camera(T, K=K, dist=dist, width=width, height=height, row_time=row_time))
    return Rig(tuple(cams))


def distort(xy: np.ndarray, dist) -> np.ndarray:
    """OpenCV radial-tangential distortion (k1, k2, p1, p2[, k3]) of normalized points."""
    if dist is None:
        return xy
    d = np.zeros(5)
    dd = np.asarray(dist, dtype=float).ravel()
    d[: min(5, dd.shape[0])] = dd[:5]
    k1, k2, p1, p2, k3 = d
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def project_points(traj: Trajectory, cam: Camera, P_w: np.ndarray, t: np.ndarray):
    """Pixels (n, 2) and camera-frame depth z (n,) of world points P_w (n, 3) at times t (n,)."""
    R_wb = traj.rotation(t)
    p_wb = traj.position(t)
    R_wc = R_wb @ cam.R_imu_cam
    p_wc = p_wb + np.einsum("nij,j->ni", R_wb, cam.p_imu_cam)
    X = np.einsum("nji,nj->ni", R_wc, P_w - p_wc)
    z = X[:, 2]
    xy = X[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    xyd = distort(xy, cam.dist)
    uv = xyd @ cam.K[:2, :2].T + cam.K[:2, 2]
    return uv, z


def observe(traj: Trajectory, cam: Camera, P_w: np.ndarray, t_frame: float, *, near: float = 0.1,
            far: float = np.inf, margin_px: float = 0.0, iterations: int = 6):
    """Pixels (n, 2) and visibility (n,) of world points P_w (n, 3) in the frame that starts at t_frame.

    Rolling shutter: each point is projected at its own row time
    ``t_frame + row * row_time`` (fixed point over ``iterations`` projections).
    Visible: depth in (near, far) and the pixel ``margin_px`` inside the image.
    """
    t = np.full(P_w.shape[0], float(t_frame))
    for _ in range(iterations if cam.row_time > 0 else 1):
        uv, z = project_points(traj, cam, P_w, t)
        if cam.row_time > 0:
            t = t_frame + np.clip(uv[:, 1], 0, cam.height - 1) * cam.row_time
    vis = ((z > near) & (z < far) & (uv[:, 0] >= margin_px) & (uv[:, 1] >= margin_px)
           & (uv[:, 0] <= cam.width - 1 - margin_px) & (uv[:, 1] <= cam.height - 1 - margin_px))
    return uv, vis


def add_pixel_noise(uv: np.ndarray, cam_idx: np.ndarray, rig: Rig, sigma_px: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Gaussian pixel noise, clipped to each camera's image (a real detector reports pixels inside it)."""
    if sigma_px <= 0:
        return uv
    out = uv + rng.normal(0.0, sigma_px, uv.shape)
    for ci, cam in enumerate(rig.cameras):
        m = cam_idx == ci
        out[m, 0] = np.clip(out[m, 0], 0, cam.width - 1)
        out[m, 1] = np.clip(out[m, 1], 0, cam.height - 1)
    return out


@dataclass(frozen=True, eq=False)
class WindowTruth:
    """Ground truth of a simulated window, in the RCS unless named _w (world)."""

    t0: float
    R_w_rcs: np.ndarray
    p_w_rcs: np.ndarray
    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    points_w: np.ndarray
    frame_times: np.ndarray
    depth_ref: np.ndarray  # depth of each point in the reference camera, m

    def poses(self, traj: Trajectory, t) -> tuple[np.ndarray, np.ndarray]:
        """IMU poses (R (n,3,3), p (n,3)) in the RCS at times t."""
        R = np.einsum("ji,njk->nik", self.R_w_rcs, traj.rotation(t))
        p = (traj.position(t) - self.p_w_rcs) @ self.R_w_rcs
        return R, p

    def velocities(self, traj: Trajectory, t) -> np.ndarray:
        return traj.velocity(t) @ self.R_w_rcs


@dataclass(frozen=True, eq=False)
class SimWindow:
    window: Window
    truth: WindowTruth
    traj: Trajectory


@dataclass(eq=False)
class SimSequence:
    """A trajectory with its IMU stream and frame times; cut into windows on demand.

    imu_rate Hz, fps frames/s, duration s.  The IMU is sampled once for the whole
    sequence (so noise realisations are shared by overlapping windows).
    """

    traj: Trajectory
    rig: Rig
    duration: float = 13.0
    imu_rate: float = 800.0
    fps: float = 30.0
    imu_noise: ImuNoise = field(default_factory=ImuNoise)
    rng: np.random.Generator | None = None
    imu: ImuData = field(init=False)

    def __post_init__(self):
        self.imu = sample_imu(self.traj, 0.0, self.duration + 0.1, self.imu_rate, self.imu_noise, self.rng)

    @property
    def frame_times(self) -> np.ndarray:
        """Start time of every frame (first row for rolling shutter), s."""
        last = max(c.row_time * (c.height or 0) for c in self.rig.cameras)
        n = int(np.floor((self.duration - last) * self.fps)) + 1
        return np.arange(n) / self.fps

    def window_starts(self, n_frames: int, stride: int, step: int = 1) -> np.ndarray:
        """First frame index of every complete window."""
        nf = self.frame_times.shape[0]
        span = (n_frames - 1) * stride
        return np.arange(0, max(nf - span, 0), step)

    def window(self, start: int, n_frames: int = 5, stride: int = 3, *, rng: np.random.Generator,
               n_points: int = 100, depth_range=(1.0, 15.0), sigma_px: float = 0.0,
               reference: str = "middle", margin_px: float = 20.0, imu: ImuData | None = None) -> SimWindow:
        """Window of ``n_frames`` frames every ``stride`` frames from frame ``start``."""
        ft_all = self.frame_times
        idx = start + stride * np.arange(n_frames)
        if idx[-1] >= ft_all.shape[0] or start < 0:
            raise InputError("start", f"a window inside the {ft_all.shape[0]} frames", f"frames {idx[0]}..{idx[-1]}")
        ft = ft_all[idx]
        return simulate_window(self.traj, self.rig, ft, rng=rng, imu=self.imu if imu is None else imu,
                               n_points=n_points, depth_range=depth_range, sigma_px=sigma_px,
                               reference=reference, margin_px=margin_px,
                               acc_bias=self.imu_noise.acc_bias, gyro_bias=self.imu_noise.gyro_bias)


def simulate_window(traj: Trajectory, rig: Rig, frame_times, *, rng: np.random.Generator, imu: ImuData,
                    n_points: int = 100, depth_range=(1.0, 15.0), sigma_px: float = 0.0,
                    reference: str = "middle", margin_px: float = 20.0, point_id_offset: int = 0,
                    acc_bias=(0.0, 0.0, 0.0), gyro_bias=(0.0, 0.0, 0.0)) -> SimWindow:
    """Observations of grid points back-projected from a reference frame (see module doc)."""
    ft = np.asarray(frame_times, dtype=float)
    ref_i = {"first": 0, "middle": ft.shape[0] // 2, "last": ft.shape[0] - 1}.get(reference)
    if ref_i is None:
        raise InputError("reference", "'first', 'middle' or 'last'", repr(reference))
    cam0 = rig[0]
    if cam0.K is None or cam0.width is None or cam0.height is None:
        raise InputError("rig.cameras[0]", "K, width and height for the simulator", "missing")
    g = int(round(np.sqrt(n_points)))
    gx = int(np.ceil(n_points / g))
    us = np.linspace(margin_px, cam0.width - 1 - margin_px, gx)
    vs = np.linspace(margin_px, cam0.height - 1 - margin_px, g)
    uu, vv = np.meshgrid(us, vs)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)[:n_points]
    depth = rng.uniform(depth_range[0], depth_range[1], uv.shape[0])
    # back-project (undistorted grid in pixel space of the reference camera)
    import cv2

    dist = cam0.dist if cam0.dist is not None else np.zeros(4)
    xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam0.K, dist).reshape(-1, 2) if cam0.dist is not None \
        else (uv - cam0.K[:2, 2]) / np.diag(cam0.K)[:2]
    t_ref = ft[ref_i] + uv[:, 1] * cam0.row_time
    R_wb = traj.rotation(t_ref)
    p_wb = traj.position(t_ref)
    X_c = np.column_stack([xy, np.ones(xy.shape[0])]) * depth[:, None]
    P_w = p_wb + np.einsum("nij,nj->ni", R_wb, X_c @ cam0.R_imu_cam.T + cam0.p_imu_cam)
    pids = point_id_offset + np.arange(uv.shape[0])
    rows_t, rows_cam, rows_pid, rows_uv = [], [], [], []
    for f in ft:
        for ci, cam in enumerate(rig.cameras):
            uvp, vis = observe(traj, cam, P_w, f)
            rows_t.append(np.full(int(vis.sum()), f))
            rows_cam.append(np.full(int(vis.sum()), ci))
            rows_pid.append(pids[vis])
            rows_uv.append(uvp[vis])
    frame_t = np.concatenate(rows_t)
    cam_idx = np.concatenate(rows_cam)
    pid = np.concatenate(rows_pid)
    uvm = add_pixel_noise(np.concatenate(rows_uv), cam_idx, rig, sigma_px, rng)
    # drop points seen only once
    ids, inv, cnt = np.unique(pid, return_inverse=True, return_counts=True)
    keep = cnt[inv] >= 2
    obs = _pixels_to_obs(rig, frame_t[keep], cam_idx[keep], pid[keep], uvm[keep])
    t0 = float(ft[0])
    window = Window(imu, rig, obs, t0=t0)
    R0 = traj.rotation(t0)[0]
    p0 = traj.position(t0)[0]
    seen = np.unique(obs.point_id)
    sel = np.searchsorted(pids, seen)
    truth = WindowTruth(
        t0=t0, R_w_rcs=R0, p_w_rcs=p0, v0=R0.T @ traj.velocity(t0)[0], g0=R0.T @ traj.g_world,
        acc_bias=np.asarray(acc_bias, dtype=float), gyro_bias=np.asarray(gyro_bias, dtype=float), point_ids=seen,
        points=(P_w[sel] - p0) @ R0,
        points_w=P_w[sel], frame_times=ft, depth_ref=depth[sel])
    return SimWindow(window, truth, traj)


def _pixels_to_obs(rig: Rig, frame_t, cam, pid, uv) -> Observations:
    """Pixel helper, except the exact K^-1 path for distortion-free cameras."""
    if all(c.dist is None for c in rig.cameras):
        xy = np.empty_like(uv)
        t = frame_t.copy()
        for ci, c in enumerate(rig.cameras):
            m = cam == ci
            xy[m] = (uv[m] - c.K[:2, 2]) / np.diag(c.K)[:2]
            if c.row_time > 0:
                t[m] = frame_t[m] + uv[m, 1] * c.row_time
        return Observations(t, cam, pid, xy, frame_t)
    return observations_from_pixels(rig, frame_t, cam, pid, uv)
