"""Front end on images of a textured plane with exact correspondences (visfm_gtsam.sim.planar).

Measured values (seeded) are written next to each assertion; thresholds are 2-3x them.
"""

import numpy as np
import pytest

from visfm_gtsam.frontend import FeatureTracker, FrontendConfig, rotation_ransac, track_sequence
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.types import Camera, Observations, Rig, undistort_pixels

K = np.array([[458.6, 0, 367.2], [0, 457.3, 248.4], [0, 0, 1.0]])
RADTAN = np.array([-0.283, 0.074, 0.0002, 1.8e-5])
DT = 0.05


def _rig(stereo=True, row_time=0.0, model="radtan"):
    dist = RADTAN if model == "radtan" else np.array([0.01, -0.005, 0.001, 0.0])
    T1 = np.eye(4)
    T1[0, 3] = 0.11
    cams = [Camera(np.eye(4), K, dist, 752, 480, row_time=row_time, model=model)]
    if stereo:
        cams.append(Camera(T1, K, dist, 752, 480, row_time=row_time, model=model))
    return Rig(tuple(cams))


@pytest.fixture(scope="module")
def texture():
    return random_texture(np.random.default_rng(0))


def _run(rig, texture, omega, v, n_frames=8, config=None, use_imu=True):
    scene = PlanarScene(rig, texture, depth_m=3.0)
    pose = constant_twist(omega, v)
    imu = constant_twist_imu(omega, 0.0, n_frames * DT) if use_imu else None
    tr = FeatureTracker(rig, config or FrontendConfig())
    errs, serrs, frames, prev = [], [], [], None
    for k in range(n_frames):
        t = k * DT
        frames.append(tr.process(t, scene.render(t, pose), imu))
        ids, uv = tr.pixels(0)
        if prev is not None:
            _, ia, ib = np.intersect1d(prev[0], ids, return_indices=True)
            errs.append(np.linalg.norm(scene.transfer(prev[1][ia], 0, prev[2], 0, t, pose) - uv[ib], axis=1))
        if len(rig) > 1:
            ids1, uv1 = tr.pixels(1)
            _, ia, ib = np.intersect1d(ids, ids1, return_indices=True)
            serrs.append(np.linalg.norm(scene.transfer(uv[ia], 0, t, 1, t, pose) - uv1[ib], axis=1))
        prev = (ids, uv, t)
    serr = np.concatenate(serrs) if serrs else np.zeros(0)
    return tr, frames, np.concatenate(errs), serr, scene, pose


def test_pure_rotation_klt_accuracy(texture):
    omega = np.array([0.2, 0.6, 0.1])  # ~0.03 rad per frame, ~14 px image motion
    tr, frames, err, serr, _, _ = _run(_rig(), texture, omega, np.zeros(3))
    assert np.median(err) <= 0.1  # measured 0.030 px
    assert np.percentile(err, 90) <= 0.2  # measured 0.066 px
    assert np.median(serr) <= 0.1  # measured 0.035 px (stereo vs exact)
    st = tr.stats
    assert min(len(np.unique(f.point_id)) for f in frames) >= 190  # measured 200 tracks every frame
    assert st.stereo_matched >= 0.9 * st.stereo_attempted  # measured 1573 / 1595
    assert st.rejected_ransac <= 0.02 * st.tracked  # measured 0


def test_rotation_and_translation_klt_accuracy(texture):
    tr, frames, err, serr, _, _ = _run(_rig(), texture, np.array([0.1, 0.4, 0.05]), np.array([0.4, 0.1, 0.2]))
    assert np.median(err) <= 0.1  # measured 0.026 px
    assert np.median(serr) <= 0.1  # measured 0.034 px
    assert tr.stats.rejected_ransac <= 0.02 * tr.stats.tracked  # measured 0


def test_ecc_tracker_accuracy(texture):
    cfg = FrontendConfig(tracker="ecc")
    tr, _, err, _, _, _ = _run(_rig(stereo=False), texture, np.array([0.2, 0.6, 0.1]), np.zeros(3), n_frames=5,
                               config=cfg)
    assert np.median(err) <= 0.1  # measured 0.025 px
    assert tr.stats.tracked >= 0.8 * 4 * 200  # measured 761 of 800


def test_without_imu_still_tracks(texture):
    tr, _, err, _, _, _ = _run(_rig(stereo=False), texture, np.array([0.0, 0.2, 0.0]), np.zeros(3), n_frames=5,
                               use_imu=False)
    assert np.median(err) <= 0.1  # measured 0.022 px
    assert tr.stats.tracked >= 0.9 * 4 * 200  # measured 795 of 800


def test_fisheye_camera(texture):
    tr, _, err, serr, _, _ = _run(_rig(model="equidistant"), texture, np.array([0.2, 0.5, 0.1]), np.zeros(3),
                                  n_frames=5)
    assert np.median(err) <= 0.1  # measured 0.026 px
    assert np.median(serr) <= 0.1  # measured 0.037 px


def test_rolling_shutter_times_and_accuracy(texture):
    rt = 30e-6
    rig = _rig(row_time=rt)
    tr, frames, err, serr, _, _ = _run(rig, texture, np.array([0.2, 0.6, 0.1]), np.zeros(3), n_frames=5)
    assert np.median(err) <= 0.1  # measured 0.028 px
    assert np.median(serr) <= 0.1  # measured 0.034 px
    f = frames[-1]
    # t_obs = t + v * row_time with v the distorted row of the observation
    ids, uv = tr.pixels(0)
    m = f.cam == 0
    order = np.argsort(f.point_id[m])
    assert np.array_equal(f.point_id[m][order], np.sort(ids))
    v = uv[np.argsort(ids), 1]
    np.testing.assert_allclose(f.t_obs[m][order], f.t + v * rt, atol=1e-12)
    np.testing.assert_allclose(f.xy[m][order], undistort_pixels(rig[0], uv[np.argsort(ids)]), atol=1e-12)


def test_ids_stable_and_memory_bounded(texture):
    tr, frames, _, _, _, _ = _run(_rig(stereo=False), texture, np.array([0.0, 0.8, 0.0]), np.zeros(3), n_frames=10)
    seen = [set(f.point_id.tolist()) for f in frames]
    kept = [len(a & b) / max(len(a), 1) for a, b in zip(seen, seen[1:])]
    assert min(kept) >= 0.8  # measured 0.935: ids persist across frames
    assert all(len(f) <= 200 for f in frames)
    st = tr.stats
    assert st.live_tracks <= 200 and tr._uv.shape[1] <= 200
    assert st.track_length_hist.sum() + st.live_tracks == st.detected


def test_injected_mismatches_removed_by_ransac(texture):
    """Raw matches of the tracker with 10 % moved to random pixels before RANSAC."""
    rig = _rig(stereo=False)
    scene = PlanarScene(rig, texture, depth_m=3.0)
    omega, v = np.array([0.1, 0.4, 0.05]), np.array([0.5, 0.1, 0.2])
    pose = constant_twist(omega, v)
    imu = constant_twist_imu(omega, 0.0, 1.0)
    tr = FeatureTracker(rig)
    rng = np.random.default_rng(5)
    removed, kept = [], []
    from visfm_gtsam.frontend import camera_rotation, gyro_rotation
    prev = None
    for k in range(6):
        t = k * DT
        tr.process(t, scene.render(t, pose), imu)
        ids, uv = tr.pixels(0)
        if prev is not None:
            _, ia, ib = np.intersect1d(prev[0], ids, return_indices=True)
            uv0, uv1 = prev[1][ia], uv[ib].copy()
            bad = rng.random(uv1.shape[0]) < 0.10
            uv1[bad] = rng.uniform([0, 0], [752, 480], (int(bad.sum()), 2))
            R = camera_rotation(rig[0], gyro_rotation(imu, prev[2], t))
            res = rotation_ransac(undistort_pixels(rig[0], uv0), undistort_pixels(rig[0], uv1), R, rig[0].focal_px,
                                  1.0, rng, 100)
            removed.append((~res.inliers[bad]).mean())
            kept.append(res.inliers[~bad].mean())
        prev = (ids, uv, t)
    assert np.mean(removed) >= 0.9  # measured 0.97 (a random pixel near its epipolar line passes)
    assert np.mean(kept) >= 0.95  # measured 1.0


def test_track_sequence_returns_observations(texture):
    rig = _rig()
    scene = PlanarScene(rig, texture, depth_m=3.0)
    omega = np.array([0.1, 0.3, 0.0])
    pose = constant_twist(omega, np.zeros(3))
    imu = constant_twist_imu(omega, 0.0, 0.3)
    seen = []
    obs, st = track_sequence(((k * DT, scene.render(k * DT, pose)) for k in range(4)), rig, imu,
                             progress=lambda i, f: seen.append(i))
    assert isinstance(obs, Observations) and seen == [0, 1, 2, 3]
    assert st.frames == 4 and np.unique(obs.frame_t).size == 4
    assert set(np.unique(obs.cam).tolist()) == {0, 1}
    frames, _ = track_sequence(((k * DT, scene.render(k * DT, pose)) for k in range(2)), rig, imu,
                               as_observations=False)
    assert len(frames) == 2 and frames[1].t == DT


@pytest.mark.parametrize("ransac", [True, False], ids=["ransac_on", "ransac_off"])
def test_the_tracker_drops_the_matches_its_ransac_rejects(texture, monkeypatch, ransac):
    """Gross mismatches injected into the tracker's own KLT output never reach its frames; with
    ``ransac=False`` (the stage switched off explicitly) every one of them does."""
    import visfm_gtsam.frontend.tracker as tracker_mod

    rig = _rig(stereo=False)
    scene = PlanarScene(rig, texture, depth_m=3.0)
    omega, v = np.array([0.1, 0.3, 0.05]), np.array([0.4, 0.1, 0.1])
    pose = constant_twist(omega, v)
    imu = constant_twist_imu(omega, 0.0, 4 * DT)
    tr = FeatureTracker(rig, FrontendConfig(ransac=ransac))
    rng = np.random.default_rng(5)
    bad_ids: list = []
    real_klt = tracker_mod.klt_track

    def corrupt(img0, img1, uv0, guess, cfg, *a, **kw):
        uv1, ok, fb = real_klt(img0, img1, uv0, guess, cfg, *a, **kw)
        idx = np.flatnonzero(ok)
        pick = rng.choice(idx, size=max(1, idx.size // 10), replace=False)
        uv1 = uv1.copy()
        uv1[pick] += rng.uniform(15, 40, (pick.size, 2)) * rng.choice([-1, 1], (pick.size, 2))
        bad_ids.extend(tr._ids[pick].tolist())
        return uv1, ok, fb

    monkeypatch.setattr(tracker_mod, "klt_track", corrupt)
    for k in range(4):
        frame = tr.process(k * DT, scene.render(k * DT, pose), imu)
    out = set(frame.point_id.tolist())
    assert len(bad_ids) > 40
    if not ransac:
        assert tr.stats.rejected_ransac == 0
        # the last frame's corrupted tracks are all output (earlier ones may have left the image)
        last = bad_ids[-max(1, len(bad_ids) // 4):]
        assert sum(i in out for i in last) >= 0.5 * len(last)
        return
    # a corruption along its epipolar line is invisible to any two-view test: over the generator seeds 5-14, 0-3
    # of the 58 corrupted tracks reach the frame (0-2 with klt_epsilon 0.01); a RANSAC that stopped rejecting
    # would let ~all through
    assert len([i for i in bad_ids if i in out]) <= 0.1 * len(bad_ids)
    # measured 47-56 rejections for the 58 corruptions over the seeds 5-14 (others leave the image first)
    assert tr.stats.rejected_ransac >= 0.75 * len(bad_ids)
