"""Named degenerate and weak scenes, for the quality gates' tests and the robustness table.

Each scene is the paper's set-up (800 Hz IMU, 30 Hz VGA, 5 frames every 3rd
frame, 0.3 px pixel noise by default) with one thing taken away:

* ``static``: the rig at rest.
* ``constant_velocity``: straight line, constant orientation.
* ``pure_rotation``: rotation about all axes about the IMU origin, no translation.
* ``planar``: varying horizontal acceleration, constant orientation.
* ``same_bearing``: every point on one ray of the reference camera (1-15 m).
* ``few_points``: 3 points.
* ``few_frames``: 2 frames.
* ``walking``: the good reference scene (walking with head motion).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..types import Window
from .scene import ImuNoise, SimSequence, SimWindow, WindowTruth, _pixels_to_obs, make_rig, project_points
from .trajectory import (Trajectory, constant_velocity_trajectory, planar_translation_trajectory,
                         pure_rotation_trajectory, static_trajectory, walking_trajectory)

__all__ = ["DEGENERATE_SCENES", "degenerate_scene", "observe_points"]

DEGENERATE_SCENES = ("walking", "static", "constant_velocity", "pure_rotation", "planar", "same_bearing",
                     "few_points", "few_frames")


def _trajectory(name: str, rng: np.random.Generator) -> Trajectory:
    if name in ("walking", "same_bearing", "few_points", "few_frames"):
        return walking_trajectory(rng)
    if name == "static":
        return static_trajectory()
    if name == "constant_velocity":
        return constant_velocity_trajectory()
    if name == "pure_rotation":
        return pure_rotation_trajectory(rng)
    return planar_translation_trajectory(rng)


def observe_points(traj: Trajectory, rig, frame_times, P_w: np.ndarray, *, rng: np.random.Generator, imu,
                   sigma_px: float = 0.0) -> SimWindow:
    """Window of given world points P_w (M, 3) seen by a global-shutter rig at frame_times."""
    ft = np.asarray(frame_times, dtype=float)
    pids = np.arange(P_w.shape[0])
    rows = []
    for f in ft:
        for ci, cam in enumerate(rig.cameras):
            uv, z = project_points(traj, cam, P_w, np.full(P_w.shape[0], f))
            vis = (z > 0.1) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= cam.width - 1) & \
                  (uv[:, 1] <= cam.height - 1)
            if sigma_px > 0:
                uv = np.clip(uv + rng.normal(0.0, sigma_px, uv.shape), 0, [cam.width - 1, cam.height - 1])
            rows.append((np.full(int(vis.sum()), f), np.full(int(vis.sum()), ci), pids[vis], uv[vis]))
    t, cam, pid, uv = (np.concatenate(x) for x in zip(*rows))
    _, inv, cnt = np.unique(pid, return_inverse=True, return_counts=True)
    keep = cnt[inv] >= 2
    obs = _pixels_to_obs(rig, t[keep], cam[keep], pid[keep], uv[keep])
    t0 = float(ft[0])
    window = Window(imu, rig, obs, t0=t0)
    R0 = traj.rotation(t0)[0]
    p0 = traj.position(t0)[0]
    seen = np.unique(obs.point_id)
    truth = WindowTruth(t0=t0, R_w_rcs=R0, p_w_rcs=p0, v0=R0.T @ traj.velocity(t0)[0], g0=R0.T @ traj.g_world,
                        acc_bias=np.zeros(3), gyro_bias=np.zeros(3), point_ids=seen, points=(P_w[seen] - p0) @ R0,
                        points_w=P_w[seen], frame_times=ft, depth_ref=np.full(seen.shape[0], np.nan))
    return SimWindow(window, truth, traj)


def degenerate_scene(name: str, *, stereo: bool, rng: np.random.Generator, sigma_px: float = 0.3,
                     imu_noise: ImuNoise | None = None, start: int = 30) -> SimWindow:
    """One window of the named scene (see the module docstring); ``start`` is the first frame index."""
    if name not in DEGENERATE_SCENES:
        raise InputError("name", f"one of {DEGENERATE_SCENES}", repr(name))
    traj = _trajectory(name, rng)
    seq = SimSequence(traj, make_rig(stereo=stereo), duration=start / 30.0 + 1.0, imu_rate=800.0,
                      imu_noise=imu_noise or ImuNoise(), rng=rng)
    n_frames = 2 if name == "few_frames" else 5
    if name == "same_bearing":
        ft = seq.frame_times[start + 3 * np.arange(n_frames)]
        cam = seq.rig[0]
        t_ref = ft[n_frames // 2]
        R_wb = traj.rotation(t_ref)[0]
        c_w = traj.position(t_ref)[0] + R_wb @ cam.p_imu_cam
        ray = R_wb @ cam.R_imu_cam @ np.array([0.05, -0.03, 1.0])
        ray /= np.linalg.norm(ray)
        P_w = c_w + np.linspace(1.0, 15.0, 100)[:, None] * ray
        return observe_points(traj, seq.rig, ft, P_w, rng=rng, imu=seq.imu, sigma_px=sigma_px)
    return seq.window(start, n_frames, 3, rng=rng, sigma_px=sigma_px, n_points=3 if name == "few_points" else 100)
