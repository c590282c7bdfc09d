"""Error metrics used by the tests, experiments and the paper's figures.

* velocity: relative magnitude error ``|v - v_true| / |v_true|`` (Sec. VI-B).
* gravity: angle between estimated and true gravity directions, deg.
* points: ``|m - m_true| / |m_true|`` per point (distance normalised by the
  point's distance from the RCS origin, the paper's "normalised by depth").
"""

from __future__ import annotations

import numpy as np

from .lie import angle_between

__all__ = ["velocity_error", "gravity_error_deg", "point_errors", "bias_error"]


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
