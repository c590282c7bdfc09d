"""A long synthetic visual-inertial stream for end-to-end tests with ground truth.

A walking-like trajectory through a static world of landmarks scattered around
the path (a corridor-like volume).  Every frame observes the landmarks that are
in front of a camera, inside its image and within ``max_range``; when more than
``max_features`` are visible, a fixed per-landmark priority picks which (so
tracks persist from frame to frame the way a tracker's do, and features enter
and leave view as the rig moves and turns).  Pixel noise, optional rolling
shutter (row times) and a noisy, biased IMU sampled from the continuous motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..imu_noise import EUROC_IMU_NOISE
from ..types import Frame, ImuData, Observations, Rig, Window, observations_from_frames
from .scene import ImuNoise, _pixels_to_obs, add_pixel_noise, make_rig, observe, sample_imu
from .trajectory import Trajectory, walking_trajectory

__all__ = ["Frame", "SimStream", "simulate_stream"]


@dataclass(eq=False)
class SimStream:
    traj: Trajectory
    rig: Rig
    imu: ImuData
    frames: list
    landmarks_w: np.ndarray
    imu_noise: ImuNoise = field(default_factory=ImuNoise)

    @property
    def frame_times(self) -> np.ndarray:
        return np.array([f.t for f in self.frames])

    def observations(self, i0: int, i1: int, stride: int = 1) -> Observations:
        """Observations of frames i0, i0 + stride, ... < i1 (single-observation tracks dropped)."""
        fr = self.frames[i0:i1:stride]
        if not fr:
            raise InputError("frames", f"a non-empty range of the {len(self.frames)} frames", f"[{i0}, {i1})")
        return observations_from_frames(fr).drop_short_tracks(2)

    def window(self, i0: int, n_frames: int, stride: int) -> Window:
        obs = self.observations(i0, i0 + (n_frames - 1) * stride + 1, stride)
        return Window(self.imu, self.rig, obs, t0=self.frames[i0].t)

    def pose(self, t):
        """True IMU poses (R_wb (n,3,3), p_w (n,3)) in the simulation world (z up)."""
        return self.traj.rotation(t), self.traj.position(t)

    def velocity(self, t) -> np.ndarray:
        return self.traj.velocity(t)


def simulate_stream(rng: np.random.Generator, *, duration: float = 30.0, fps: float = 20.0,
                    imu_rate: float = 200.0, rig: Rig | None = None, traj: Trajectory | None = None,
                    n_landmarks: int = 4000, max_features: int = 80, max_range: float = 15.0,
                    sigma_px: float = 0.5, imu_noise: ImuNoise | None = None, margin_px: float = 2.0) -> SimStream:
    """Simulate ``duration`` s of frames at ``fps`` and IMU at ``imu_rate`` (see module doc).

    imu_noise: an :class:`.scene.ImuNoise`; None: the densities and random walks of
    :data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`, zero initial biases.
    """
    rig = make_rig(stereo=True) if rig is None else rig
    traj = walking_trajectory(rng) if traj is None else traj
    imu_noise = ImuNoise.from_model(EUROC_IMU_NOISE) if imu_noise is None else imu_noise
    imu = sample_imu(traj, 0.0, duration + 0.2, imu_rate, imu_noise, rng)
    # landmarks in a corridor around the path, at least 1.5 m from it
    ts = np.linspace(0.0, duration, int(duration * 4) + 1)
    path = traj.position(ts)
    lo = path.min(axis=0) - np.array([6.0, 8.0, 1.6])
    hi = path.max(axis=0) + np.array([max_range, 8.0, 2.5])
    cand = rng.uniform(lo, hi, (n_landmarks * 3, 3))
    d = np.min(np.linalg.norm(cand[:, None, :2] - path[None, :, :2], axis=2), axis=1)
    cand = cand[d > 1.5][:n_landmarks]
    priority = rng.permutation(cand.shape[0])
    frames = []
    n_frames = int(np.floor(duration * fps)) + 1
    for k in range(n_frames):
        tf = k / fps
        cams, pids, xys = [], [], []
        for ci, cam in enumerate(rig.cameras):
            uv, vis = observe(traj, cam, cand, tf, near=0.3, far=max_range, margin_px=margin_px, iterations=4)
            cams.append(np.full(int(vis.sum()), ci))
            pids.append(np.flatnonzero(vis))
            xys.append(uv[vis])
        pid = np.concatenate(pids)
        # keep the max_features highest-priority landmarks of the first camera (and their stereo partners)
        first = np.unique(pids[0]) if pids else np.zeros(0, int)
        keep_ids = first[np.argsort(priority[first])][:max_features]
        sel = np.isin(pid, keep_ids)
        cam_a = np.concatenate(cams)[sel]
        pid = pid[sel]
        uv = add_pixel_noise(np.concatenate(xys)[sel], cam_a, rig, sigma_px, rng)
        obs = _pixels_to_obs(rig, np.full(pid.shape[0], tf), cam_a, pid, uv)
        frames.append(Frame(tf, obs.cam, obs.point_id, obs.xy, obs.t))
    return SimStream(traj=traj, rig=rig, imu=imu, frames=frames, landmarks_w=cand, imu_noise=imu_noise)
