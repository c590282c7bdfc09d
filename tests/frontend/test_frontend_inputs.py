"""Caller mistakes raise InputError naming the field; image formats are handled."""

import numpy as np
import pytest

from visfm_gtsam.errors import InputError
from visfm_gtsam.frontend import FeatureTracker, FrontendConfig, TrackerKind, detect_corners, gyro_rotation, to_gray
from visfm_gtsam.types import Camera, ImuData, Rig

K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])


def _rig(n=1):
    cams = []
    for i in range(n):
        T = np.eye(4)
        T[0, 3] = 0.1 * i
        cams.append(Camera(T, K, np.zeros(4), 320, 240))
    return Rig(tuple(cams))


def _img(seed=0, shape=(240, 320)):
    import cv2
    rng = np.random.default_rng(seed)
    small = (rng.random((shape[0] // 8, shape[1] // 8)) * 255).astype(np.uint8)
    return cv2.GaussianBlur(cv2.resize(small, shape[::-1], interpolation=cv2.INTER_NEAREST), (0, 0), 1.0)


@pytest.mark.parametrize("field, value", [
    ("max_tracks", 0), ("max_tracks", 2.5), ("fast_threshold", 0), ("grid_cols", 0), ("min_distance_px", -1.0),
    ("klt_window", 20), ("klt_levels", -1), ("fb_threshold_px", 0.0), ("fb_threshold_px", float("nan")),
    ("ransac_threshold_px", -1.0), ("ransac_iterations", 0), ("stereo", 1), ("stereo_depth_m", 0.0),
    ("tracker", "sift"), ("uint16_bits", 20), ("ecc_min_correlation", 2.0), ("equalize", "yes"),
])
def test_invalid_config_names_field(field, value):
    with pytest.raises(InputError) as exc:
        FrontendConfig(**{field: value})
    assert exc.value.field == f"frontend.{field}"


def test_config_tracker_from_string():
    assert FrontendConfig(tracker="ecc").tracker is TrackerKind.ECC


def test_tracker_rejects_bad_inputs():
    tr = FeatureTracker(_rig(2))
    with pytest.raises(InputError, match="images"):
        tr.process(0.0, [_img()])  # one image for a stereo rig
    with pytest.raises(InputError, match=r"images\[1\]"):
        tr.process(0.0, [_img(), _img(shape=(120, 160))])  # wrong size
    with pytest.raises(InputError, match=r"images\[0\]"):
        tr.process(0.0, [_img().astype(np.float32), _img()])  # float image
    with pytest.raises(InputError, match=r"images\[0\]"):
        tr.process(0.0, [np.zeros((240, 320, 2), np.uint8), _img()])
    tr.process(0.0, [_img(), _img()])
    with pytest.raises(InputError, match="^t:"):
        tr.process(0.0, [_img(), _img()])  # not after the previous frame
    imu = ImuData(np.array([0.5, 1.0]), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="imu.t"):
        tr.process(0.05, [_img(), _img()], imu)  # IMU does not cover [0, 0.05]
    with pytest.raises(InputError, match="gyro_bias"):
        tr.process(0.06, [_img(), _img()], None, gyro_bias=[0.0, 0.0])
    with pytest.raises(InputError, match="rig"):
        FeatureTracker("not a rig")
    with pytest.raises(InputError, match="K"):
        FeatureTracker(Rig((Camera(np.eye(4)),)))


def test_image_formats_handled():
    g = _img()
    bgr = np.dstack([g, g, g])
    np.testing.assert_array_equal(to_gray(bgr, "x"), g)
    np.testing.assert_array_equal(to_gray(g[:, :, None], "x"), g)
    np.testing.assert_array_equal(to_gray(g.astype(np.uint16) << 8, "x"), g)
    np.testing.assert_array_equal(to_gray(g.astype(np.uint16) << 4, "x", uint16_bits=12), g)
    tr = FeatureTracker(_rig(1), FrontendConfig(max_tracks=50))
    f0 = tr.process(0.0, bgr)  # a single array for a one-camera rig
    f1 = tr.process(0.05, [g.astype(np.uint16) << 8])
    assert len(f0) > 20 and set(f0.point_id) == set(f1.point_id)  # same content: every track survives


def test_detection_spread_and_spacing():
    cfg = FrontendConfig(max_tracks=60, min_distance_px=12.0, grid_cols=4, grid_rows=3)
    uv = detect_corners(_img(3), np.zeros((0, 2)), 60, cfg)
    assert 40 <= len(uv) <= 60
    d = np.linalg.norm(uv[:, None] - uv[None], axis=2) + np.eye(len(uv)) * 1e9
    assert d.min() >= 11.0  # min spacing (pixel-rounded)
    cells = (np.minimum(uv[:, 1] * 3 // 240, 2) * 4 + np.minimum(uv[:, 0] * 4 // 320, 3)).astype(int)
    assert np.bincount(cells, minlength=12).min() >= 2  # every cell gets corners
    live = uv[:10].astype(np.float64)
    new = detect_corners(_img(3), live, 20, cfg)
    assert np.linalg.norm(new[:, None] - live[None], axis=2).min() >= 11.0  # masked around live tracks


def test_gyro_rotation_matches_constant_rate():
    from visfm_gtsam.lie import so3_exp
    w = np.array([0.3, -0.2, 0.5])
    t = np.linspace(0, 1, 201)
    imu = ImuData(t, np.tile(w, (201, 1)), np.zeros((201, 3)))
    np.testing.assert_allclose(gyro_rotation(imu, 0.0123, 0.3456), so3_exp(w * (0.3456 - 0.0123)), atol=1e-12)
    bias = np.array([0.01, 0.02, -0.03])
    np.testing.assert_allclose(gyro_rotation(imu, 0.1, 0.2, bias), so3_exp((w - bias) * 0.1), atol=1e-12)
