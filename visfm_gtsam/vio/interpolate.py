"""The smoother's final estimate at arbitrary times (numpy only).

Between smoothed keyframes k and k+1 the state is the IMU propagation from
keyframe k (its bias, the second-order kinematics of :mod:`visfm_gtsam.kinematics`),
with the mismatch found at keyframe k+1 spread linearly over the interval, so the
curve passes through every smoothed keyframe.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import ImuKinematics
from ..lie import so3_exp, so3_log
from ..states import StateTrajectory
from ..types import ImuData

__all__ = ["smooth_frames", "final_estimate"]


def final_estimate(keyframes: StateTrajectory, imu: ImuData, online: StateTrajectory,
                   gravity: float = 9.81) -> StateTrajectory:
    """:func:`smooth_frames` at every online estimate's time; estimates before the first smoothed
    keyframe (only after a smoother reset) keep their online value."""
    late = online.t >= keyframes.t[0]
    out = smooth_frames(keyframes, imu, online.t[late], gravity)
    if np.all(late):
        return out
    return StateTrajectory.concatenate([online.select(~late), out])


def smooth_frames(keyframes: StateTrajectory, imu: ImuData, times, gravity: float = 9.81) -> StateTrajectory:
    """The smoothed state at ``times`` (s, the keyframes' clock) from smoothed ``keyframes``.

    Between keyframes k and k+1: IMU propagation from k, the mismatch at k+1
    spread linearly (position, velocity, rotation through the tangent space).
    Times after the last keyframe are propagated from it (no correction); times
    before the first are clipped to it.
    """
    kt = keyframes.t
    times = np.maximum(np.asarray(times, dtype=float), kt[0])
    n = times.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    v = np.empty((n, 3))
    ba = np.empty((n, 3))
    bg = np.empty((n, 3))
    seg = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, kt.shape[0] - 1)
    g_w = np.array([0.0, 0.0, -gravity])
    for k in np.unique(seg):
        m = seg == k
        Rk, pk, vk = keyframes.R_wb[k], keyframes.p_w[k], keyframes.v_w[k]
        bak, bgk = keyframes.acc_bias[k], keyframes.gyro_bias[k]
        ba[m], bg[m] = bak, bgk
        last = k == kt.shape[0] - 1
        t_a = float(kt[k])
        t_b = float(times[m].max()) if last else float(kt[k + 1])
        if t_b <= t_a:
            R[m], p[m], v[m] = Rk, pk, vk
            continue
        q = np.append(times[m], t_b)
        kin = ImuKinematics(imu, t_a, t_b, gyro_bias=bgk)
        terms = kin.at(q)
        Vy, VR = kin.velocity_terms(q)
        d = terms.dt
        v_b = Rk.T @ vk
        g_b = Rk.T @ g_w
        p_b = d[:, None] * v_b + 0.5 * (d * d)[:, None] * g_b + terms.S - terms.B @ bak
        vel_b = v_b + d[:, None] * g_b + Vy - VR @ bak
        Rw = Rk @ terms.R
        pw = pk + p_b @ Rk.T
        vw = vel_b @ Rk.T
        if last:
            R[m], p[m], v[m] = Rw[:-1], pw[:-1], vw[:-1]
            continue
        # mismatch at the next keyframe, spread linearly
        a = (d[:-1] / (t_b - t_a))[:, None]
        dp = keyframes.p_w[k + 1] - pw[-1]
        dv = keyframes.v_w[k + 1] - vw[-1]
        dphi = so3_log(Rw[-1].T @ keyframes.R_wb[k + 1])
        R[m] = Rw[:-1] @ so3_exp(a * dphi)
        p[m] = pw[:-1] + a * dp
        v[m] = vw[:-1] + a * dv
    return StateTrajectory(times, R, p, v, ba, bg)
