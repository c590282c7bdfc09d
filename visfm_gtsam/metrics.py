"""Error metrics used by the tests, experiments and the paper's figures.

* velocity: relative magnitude error ``|v - v_true| / |v_true|`` (Sec. VI-B).
* gravity: angle between estimated and true gravity directions, deg.
* points: ``|m - m_true| / |m_true|`` per point (distance normalised by the
  point's distance from the RCS origin, the paper's "normalised by depth").
"""

from __future__ import annotations

import numpy as np

from .lie import angle_between

__all__ = ["velocity_error", "gravity_error_deg", "point_errors", "bias_error", "align_yaw_translation", "ate_rmse",
           "drift_errors"]


def velocity_error(v, v_true) -> float:
    """Relative velocity error (fraction, not percent)."""
    v, v_true = np.asarray(v, float), np.asarray(v_true, float)
    return float(np.linalg.norm(v - v_true) / max(np.linalg.norm(v_true), 1e-12))


def gravity_error_deg(g, g_true) -> float:
    """Angle between gravity directions, degrees."""
    return float(np.degrees(angle_between(np.asarray(g, float), np.asarray(g_true, float))))


def point_errors(point_ids, points, true_ids, true_points) -> np.ndarray:
    """Relative error of every estimated point that has a ground truth (fraction)."""
    point_ids = np.asarray(point_ids)
    true_ids = np.asarray(true_ids)
    common, ia, ib = np.intersect1d(point_ids, true_ids, return_indices=True)
    d = np.linalg.norm(np.asarray(points)[ia] - np.asarray(true_points)[ib], axis=1)
    return d / np.maximum(np.linalg.norm(np.asarray(true_points)[ib], axis=1), 1e-12)


def bias_error(b, b_true) -> float:
    """Euclidean bias error, same unit as the bias."""
    return float(np.linalg.norm(np.asarray(b, float) - np.asarray(b_true, float)))


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def align_yaw_translation(p_est, p_true, R_est0=None, R_true0=None):
    """Rotation about z and translation mapping the true trajectory onto the estimate.

    With R_est0/R_true0 (3, 3): anchored at the first pose (yaw of the first
    orientations, first positions) -- the VIO gauge, for drift.  Without: least
    squares over all positions (4-DoF Umeyama), for ATE.  Returns (R (3,3), t (3,)):
    aligned truth = p_true @ R.T + t.
    """
    p_est = np.asarray(p_est, float)
    p_true = np.asarray(p_true, float)
    if R_est0 is not None and R_true0 is not None:
        M = np.asarray(R_est0) @ np.asarray(R_true0).T
        R = _yaw_matrix(float(np.arctan2(M[1, 0], M[0, 0])))
        return R, p_est[0] - R @ p_true[0]
    me, mt = p_est.mean(axis=0), p_true.mean(axis=0)
    a, b = p_true - mt, p_est - me
    # maximise sum b . Rz a over the yaw angle
    s = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    c = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    R = _yaw_matrix(float(np.arctan2(s, c)))
    return R, me - R @ mt


def ate_rmse(p_est, p_true) -> float:
    """Absolute trajectory error (RMSE, m) after the 4-DoF (yaw + translation) alignment."""
    R, t = align_yaw_translation(p_est, p_true)
    d = np.asarray(p_est) - (np.asarray(p_true) @ R.T + t)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def drift_errors(p_est, v_est, R_est0, p_true, v_true, R_true0) -> dict:
    """VIO errors against ground truth at the same times (world frames may differ by yaw + translation).

    The truth is aligned at the first pose (the VIO gauge).  Returns
    ``distance`` travelled (m, truth), final ``drift`` (m) and ``drift_fraction``,
    ``velocity_rms`` (m/s) and ``ate`` (m, 4-DoF least-squares alignment).
    """
    p_est, v_est = np.asarray(p_est, float), np.asarray(v_est, float)
    p_true, v_true = np.asarray(p_true, float), np.asarray(v_true, float)
    R, t = align_yaw_translation(p_est, p_true, R_est0, R_true0)
    p_al = p_true @ R.T + t
    dist = float(np.sum(np.linalg.norm(np.diff(p_true, axis=0), axis=1)))
    drift = float(np.linalg.norm(p_est[-1] - p_al[-1]))
    v_rms = float(np.sqrt(np.mean(np.sum((v_est - v_true @ R.T) ** 2, axis=1))))
    return {"distance": dist, "drift": drift, "drift_fraction": drift / max(dist, 1e-12), "velocity_rms": v_rms,
            "ate": ate_rmse(p_est, p_true)}
