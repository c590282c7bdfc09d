"""Front end on real EuRoC stereo images at rest (tests/data/euroc_v101_static, 6 frames).

Measured values are written next to each assertion; thresholds are within 2-3x of them.
"""

from pathlib import Path

import numpy as np
import pytest

from visfm_gtsam.errors import InputError
from visfm_gtsam.frontend import FeatureTracker, FrontendConfig, epipolar_distance_px, relative_pose, track_sequence
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.images import EurocImages
from visfm_gtsam.types import undistort_pixels

DATA = Path(__file__).resolve().parents[1] / "data" / "euroc_v101_static"


@pytest.fixture(scope="module")
def euroc():
    return read_euroc(DATA), EurocImages(DATA)


def test_image_source(euroc):
    data, src = euroc
    assert len(src) == 6 and src.camera_names == ("cam0", "cam1")
    np.testing.assert_allclose(np.diff(src.times), 0.05, atol=1e-6)
    np.testing.assert_allclose(src.times, data.camera_times[0][:6], atol=1e-9)  # the clock of read_euroc
    t, imgs = src[0]
    assert t == src.times[0] and len(imgs) == 2
    assert all(im.shape == (480, 752) and im.dtype == np.uint8 for im in imgs)
    assert len(list(src.frames(1, 4))) == 3
    with pytest.raises(InputError, match="frame index"):
        src[6]
    with pytest.raises(InputError, match="cameras"):
        EurocImages(DATA, cameras=["cam7"])


@pytest.fixture(scope="module")
def tracked(euroc):
    data, src = euroc
    tr = FeatureTracker(data.rig)
    out = []
    gyro_bias = data.imu.gyro.mean(axis=0)  # at rest the mean gyro is its bias, ~(-0.003, 0.020, 0.078) rad/s
    for t, imgs in src:
        frame = tr.process(t, imgs, data.imu, gyro_bias=gyro_bias)
        out.append((frame, tr.pixels(0), tr.pixels(1)))
    return data, tr, out


def test_tracks_per_frame(tracked):
    _, tr, out = tracked
    n0 = [len(p0[0]) for _, p0, _ in out]
    n1 = [len(p1[0]) for _, _, p1 in out]
    assert min(n0) >= 150  # measured 200 every frame
    assert min(n1) >= 70  # measured 119-124 (cam1 misses the body-occluded corner and the nearest floor)
    assert tr.stats.lost_track + tr.stats.lost_fb <= 30  # measured 0
    assert tr.stats.rejected_ransac <= 20  # measured 0 of 1000


def test_uncompensated_gyro_bias_costs_little(euroc):
    """Without the bias the predicted rotation is ~0.9 px off per frame; RANSAC still keeps most tracks."""
    data, src = euroc
    tr = FeatureTracker(data.rig)
    for t, imgs in src:
        tr.process(t, imgs, data.imu)
    assert tr.stats.lost_track + tr.stats.lost_fb <= 30  # measured 0: KLT converges from the biased guess
    assert tr.stats.rejected_ransac <= 150  # measured 56 of 1000 (residuals 1.0-1.5 px, threshold 1 px)


def test_frame_to_frame_motion_small(tracked):
    _, _, out = tracked
    motion = []
    for (_, (ida, uva), _), (_, (idb, uvb), _) in zip(out, out[1:]):
        _, ia, ib = np.intersect1d(ida, idb, return_indices=True)
        motion.append(np.linalg.norm(uva[ia] - uvb[ib], axis=1))
    m = np.concatenate(motion)
    assert np.median(m) < 0.1  # measured 0.033 px (the platform is at rest)
    assert np.percentile(m, 90) < 0.25  # measured 0.10 px


def test_stereo_consistent_with_calibration(tracked):
    data, _, out = tracked
    c0, c1 = data.rig[0], data.rig[1]
    R, p = relative_pose(c0, c1)
    epi = []
    for frame, (id0, uv0), (id1, uv1) in out:
        _, ia, ib = np.intersect1d(id0, id1, return_indices=True)
        epi.append(epipolar_distance_px(undistort_pixels(c0, uv0[ia]), undistort_pixels(c1, uv1[ib]), R, p,
                                        c1.focal_px))
        # stereo observations share the point id and come out undistorted
        assert set(frame.point_id[frame.cam == 1]) <= set(frame.point_id[frame.cam == 0])
    e = np.concatenate(epi)
    assert np.median(e) < 0.3  # measured 0.10 px
    assert np.percentile(e, 90) < 0.8  # measured 0.31 px


def test_track_sequence_on_folder(euroc):
    data, src = euroc
    obs, st = track_sequence(src.frames(0, 3), data.rig, data.imu)
    assert st.frames == 3 and len(np.unique(obs.frame_t)) == 3
    assert st.detected >= 150  # measured 223
    assert np.all(np.isfinite(obs.xy))


def test_without_stereo_and_without_imu(euroc):
    data, src = euroc
    tr = FeatureTracker(data.rig, FrontendConfig(stereo=False))
    for t, imgs in src.frames(0, 3):
        frame = tr.process(t, imgs)
    assert np.all(frame.cam == 0) and len(frame) >= 150  # measured 200
