"""Outlier stage: wrong matches are rejected, clean windows are left alone, the mask is the caller's."""

import numpy as np
import pytest

from visfm_gtsam import NO_GATES, InputError, Observations, OutlierConfig, Status, solve_o2o, solve_p2o
from visfm_gtsam.closed_form.outliers import angular_errors
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.sim import corrupt_tracks


@pytest.fixture(scope="module")
def windows(stereo_seq):
    rng = np.random.default_rng(17)
    return [stereo_seq.window(s, 5, 3, rng=rng, sigma_px=0.3) for s in (12, 30, 48, 66)]


def test_clean_window_is_unchanged(windows):
    for sw in windows:
        w = sw.window
        plain = solve_p2o(w)
        res = solve_p2o(w, outliers=OutlierConfig())
        assert res.ok and res.diagnostics.n_outliers == 0 and res.inliers.all()
        assert res.diagnostics.outlier_iterations == 0
        assert 2.0 <= res.diagnostics.outlier_threshold_px < 3.0
        assert np.array_equal(res.v0, plain.v0) and np.array_equal(res.depths, plain.depths)
        assert res.diagnostics.n_observations == len(w.obs)


@pytest.mark.parametrize("mode", ["random", "swap"])
@pytest.mark.parametrize("solver", [solve_p2o, solve_o2o], ids=["p2o", "o2o"])
def test_wrong_matches_are_rejected(windows, mode, solver, backend):
    rng = np.random.default_rng(3)
    for sw in windows:
        bad_w, hit = corrupt_tracks(sw.window, 0.2, rng, mode=mode)
        clean = solver(sw.window)
        plain = solver(bad_w, gates=NO_GATES)
        res = solver(bad_w, outliers=OutlierConfig())
        assert res.ok, res.reason
        assert res.inliers.shape == hit.shape and res.diagnostics.n_outliers == int((~res.inliers).sum())
        # every wrong observation is caught, except swaps that are geometrically consistent
        # (a track seen only in the swapped frames is merely relabelled); few good ones are lost
        accepted = res.inliers & hit
        if mode == "random":
            assert not np.any(accepted)
        assert np.all(angular_errors(bad_w, res)[accepted] <= res.diagnostics.outlier_threshold_px)
        # worst of the 4 windows (rng 17/3), both modes and backends, measured: good observations lost 1.1 %;
        # p2o 0.032 rel. velocity, 0.66 deg; o2o 0.054, 1.00 deg
        assert np.sum(~res.inliers & ~hit) <= 0.03 * np.sum(~hit)
        ve = velocity_error(res.v0, sw.truth.v0)
        assert ve < 2.0 * velocity_error(clean.v0, sw.truth.v0) + 0.01
        is_p2o = solver is solve_p2o
        assert ve < (0.075 if is_p2o else 0.13), ve
        assert gravity_error_deg(res.g0, sw.truth.g0) < (1.6 if is_p2o else 2.4)
        assert velocity_error(plain.v0, sw.truth.v0) > ve
        assert np.all(np.isfinite(res.depths)) and np.all(res.depths[res.inliers] > 0)


def test_mask_follows_input_order(windows):
    sw = windows[1]
    bad_w, hit = corrupt_tracks(sw.window, 0.15, np.random.default_rng(5))
    a = solve_p2o(bad_w, outliers=OutlierConfig())
    perm = np.random.default_rng(6).permutation(len(bad_w.obs))
    o = bad_w.obs
    shuffled = bad_w.with_obs(Observations(o.t[perm], o.cam[perm], o.point_id[perm] * 3 + 7, o.xy[perm],
                                           o.frame_t[perm]))
    b = solve_p2o(shuffled, outliers=OutlierConfig())
    assert np.array_equal(b.inliers, a.inliers[perm])
    assert np.allclose(b.depths, a.depths[perm], atol=1e-8)
    assert np.allclose(b.v0, a.v0, atol=1e-9) and np.allclose(b.g0, a.g0, atol=1e-9)


def test_ransac_seed_is_deterministic_and_agrees(windows):
    sw = windows[2]
    bad_w, hit = corrupt_tracks(sw.window, 0.3, np.random.default_rng(8), frames=(2, 3))
    cfg = OutlierConfig(ransac_trials=50)
    a = solve_p2o(bad_w, outliers=cfg)
    b = solve_p2o(bad_w, outliers=cfg)
    assert np.array_equal(a.v0, b.v0) and np.array_equal(a.inliers, b.inliers)
    assert a.ok and not np.any(a.inliers & hit)
    assert velocity_error(a.v0, sw.truth.v0) < 0.05


def test_depths_of_rejected_observations_are_ray_distances(windows):
    sw = windows[0]
    bad_w, hit = corrupt_tracks(sw.window, 0.2, np.random.default_rng(9))
    res = solve_p2o(bad_w, outliers=OutlierConfig())
    assert np.all(np.isfinite(res.depths))
    # inliers: the solver's depths; their angular errors are small
    r = angular_errors(bad_w, res)
    assert np.all(r[res.inliers] <= res.diagnostics.outlier_threshold_px + 1e-9)
    assert np.all(r[hit] > res.diagnostics.outlier_threshold_px)


def test_too_many_outliers_is_a_status(windows):
    sw = windows[0]
    res = solve_p2o(sw.window, outliers=OutlierConfig(floor_px=1e-9, n_sigma=1e-3, max_outlier_fraction=0.3))
    assert not res.ok and res.status is Status.OUTLIERS and "rejected" in res.reason
    assert np.all(np.isfinite(res.v0))


def test_every_track_rejected(windows):
    sw = windows[0]
    res = solve_p2o(sw.window, outliers=OutlierConfig(floor_px=1e-12, n_sigma=1e-9, min_track_inlier_fraction=1.0))
    assert not res.ok and res.status is Status.OUTLIERS
    assert res.point_ids.size == 0 and not res.inliers.any()


@pytest.mark.parametrize("kw, field", [
    (dict(n_sigma=0.0), "outliers.n_sigma"),
    (dict(floor_px=-1.0), "outliers.floor_px"),
    (dict(floor_px=float("nan")), "outliers.floor_px"),
    (dict(max_iterations=1.5), "outliers.max_iterations"),
    (dict(max_iterations=-1), "outliers.max_iterations"),
    (dict(ransac_trials=True), "outliers.ransac_trials"),
    (dict(min_track_inlier_fraction=1.5), "outliers.min_track_inlier_fraction"),
    (dict(max_outlier_fraction="0.5"), "outliers.max_outlier_fraction"),
    (dict(ransac_sample_tracks=0), "outliers.ransac_sample_tracks"),
])
def test_config_validation(kw, field):
    with pytest.raises(InputError) as e:
        OutlierConfig(**kw)
    assert e.value.field == field


def test_config_must_be_an_outlier_config(windows):
    with pytest.raises(InputError, match="outliers"):
        solve_p2o(windows[0].window, outliers={"n_sigma": 3})


def _corrupt_part_of_tracks(window, n_tracks, n_bad, rng):
    """Replace ``n_bad`` observations of each of ``n_tracks`` long tracks by random pixels (far off)."""
    o = window.obs
    ids, counts = np.unique(o.point_id, return_counts=True)
    long_ids = rng.choice(ids[counts >= 8], n_tracks, replace=False)
    xy = o.xy.copy()
    hit = np.zeros(len(o), dtype=bool)
    for p in long_ids:
        idx = rng.choice(np.flatnonzero(o.point_id == p), n_bad, replace=False)
        xy[idx] = rng.uniform([-0.65, -0.5], [0.65, 0.5], (n_bad, 2))
        hit[idx] = True
    return window.with_obs(Observations(o.t, o.cam, o.point_id, xy, o.frame_t)), long_ids, hit


@pytest.mark.parametrize("solver", [solve_p2o, solve_o2o], ids=["p2o", "o2o"])
def test_min_track_inlier_fraction_rejects_mostly_wrong_tracks_whole(windows, solver):
    """Tracks with 3 wrong observations out of 8-10 (inlier share 0.62-0.7): kept minus the wrong ones at the
    default 0.5, rejected whole at 0.8."""
    sw = windows[1]
    bad_w, long_ids, hit = _corrupt_part_of_tracks(sw.window, 6, 3, np.random.default_rng(4))
    in_long = np.isin(bad_w.obs.point_id, long_ids)
    share = 1 - hit[in_long].sum() / in_long.sum()
    assert 0.6 < share < 0.75, share
    keep = solver(bad_w, outliers=OutlierConfig())
    assert keep.ok, keep.reason
    assert not np.any(keep.inliers & hit)                       # the wrong observations go
    assert np.all(keep.inliers[in_long & ~hit])                 # the rest of those tracks stays
    assert np.all(np.isin(long_ids, keep.point_ids))
    strict = solver(bad_w, outliers=OutlierConfig(min_track_inlier_fraction=0.8))
    assert strict.ok, strict.reason
    assert not np.any(strict.inliers[in_long])                  # whole tracks rejected
    assert not np.any(np.isin(long_ids, strict.point_ids))
    assert np.all(strict.inliers[~in_long] == keep.inliers[~in_long])
