"""Rotation-compensated 2-point RANSAC on synthetic two-view geometry (seeded).

Measured values are written next to each assertion; thresholds are within 2-3x of them.
"""

import numpy as np
import pytest

from visfm_gtsam.frontend import essential_ransac, rotation_ransac
from visfm_gtsam.lie import so3_exp

F = 458.0


def _two_views(rng, t_c1, n=200, noise_px=0.3, outliers=0.1, rot=(0.02, -0.05, 0.01)):
    """Points 1-8 m in front; c1_R_c0 = so3_exp(rot); x1 = c1_R_c0 X + t_c1; pixel noise; gross outliers."""
    X = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(1, 8, n)])
    R = so3_exp(np.asarray(rot))
    X1 = X @ R.T + np.asarray(t_c1)
    xy0 = X[:, :2] / X[:, 2:] + rng.normal(0, noise_px / F, (n, 2))
    xy1 = X1[:, :2] / X1[:, 2:] + rng.normal(0, noise_px / F, (n, 2))
    bad = rng.random(n) < outliers
    xy1[bad] = rng.uniform([-0.8, -0.5], [0.8, 0.5], (int(bad.sum()), 2))
    return xy0, xy1, R, bad


@pytest.mark.parametrize("t_c1", [(0.2, 0.0, 0.05), (0.0, 0.0, 0.3), (0.05, 0.1, -0.1)])
def test_translation_outliers_removed_inliers_kept(t_c1):
    rng = np.random.default_rng(1)
    removed, kept = [], []
    for _ in range(10):
        xy0, xy1, R, bad = _two_views(rng, t_c1)
        res = rotation_ransac(xy0, xy1, R, F, 1.0, rng, 100)
        removed.append((~res.inliers[bad]).mean())
        kept.append(res.inliers[~bad].mean())
        assert not res.static
        t = np.asarray(t_c1) / np.linalg.norm(t_c1)
        assert abs(res.t_dir @ t) >= 0.99  # measured >= 0.999: translation direction recovered
    assert np.mean(removed) >= 0.9  # measured 0.98-0.99
    assert np.mean(kept) >= 0.95  # measured 0.98-0.99


def test_static_and_pure_rotation_keep_matches():
    rng = np.random.default_rng(2)
    for rot in [(0.0, 0.0, 0.0), (0.03, -0.06, 0.02)]:
        xy0, xy1, R, bad = _two_views(rng, (0.0, 0.0, 0.0), rot=rot)
        res = rotation_ransac(xy0, xy1, R, F, 1.0, rng, 100)
        assert res.static  # the no-translation model wins
        assert res.inliers[~bad].mean() >= 0.95  # measured 0.99
        assert (~res.inliers[bad]).mean() >= 0.95  # measured 1.0
        np.testing.assert_array_equal(res.t_dir, 0.0)


def test_tiny_translation_is_not_rejected():
    """1 mm baseline: sub-pixel parallax, nothing should be thrown away but the outliers."""
    rng = np.random.default_rng(3)
    xy0, xy1, R, bad = _two_views(rng, (0.001, 0.0, 0.0))
    res = rotation_ransac(xy0, xy1, R, F, 1.0, rng, 100)
    assert res.inliers[~bad].mean() >= 0.95  # measured 0.98
    assert (~res.inliers[bad]).mean() >= 0.9  # measured 1.0


def test_degenerate_inputs():
    rng = np.random.default_rng(4)
    res = rotation_ransac(np.zeros((0, 2)), np.zeros((0, 2)), np.eye(3), F, 1.0, rng)
    assert res.inliers.shape == (0,)
    res = rotation_ransac(np.zeros((2, 2)), np.zeros((2, 2)), np.eye(3), F, 1.0, rng)
    assert res.inliers.all()
    # identical points: every 2-point hypothesis is degenerate, the static model keeps them
    xy = rng.uniform(-0.5, 0.5, (50, 2))
    assert rotation_ransac(xy, xy, np.eye(3), F, 1.0, rng).inliers.all()


def test_essential_fallback_without_rotation():
    rng = np.random.default_rng(5)
    xy0, xy1, _, bad = _two_views(rng, (0.3, 0.0, 0.1))
    inl = essential_ransac(xy0, xy1, F, 1.0)
    assert (~inl[bad]).mean() >= 0.85  # measured 0.94
    assert inl[~bad].mean() >= 0.85  # measured 0.94
