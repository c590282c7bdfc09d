"""Kalibr camchain-imucam.yaml and imu.yaml: conventions, round trip against EuRoC, bad files."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from visfm_gtsam.errors import DataFormatError
from visfm_gtsam.imu_noise import ImuNoiseModel
from visfm_gtsam.io.euroc import read_euroc_camera_yaml
from visfm_gtsam.io.kalibr import KalibrCameras, read_kalibr_camchain, read_kalibr_imu
from visfm_gtsam.lie import so3_exp

EUROC = Path(__file__).resolve().parents[1] / "data" / "euroc_v102_imu_gt_40s" / "mav0"

# EuRoC MAV cam0 as published in Kalibr's camchain-imucam.yaml (T_cam_imu = inv(T_BS of cam0/sensor.yaml)).
EUROC_CAM0 = """\
cam0:
  T_cam_imu:
  - [0.0148655429818, 0.999557249008, -0.0257744366974, 0.0652229738619]
  - [-0.999880929698, 0.0149672133247, 0.00375618835797, -0.0207064380171]
  - [0.00414029679422, 0.025715529948, 0.999660727178, -0.00805460927071]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.0
"""


def _inv(T):
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _rows(T) -> str:
    return "".join(f"  - [{', '.join(repr(float(x)) for x in row)}]\n" for row in T)


def _euroc_camchain(tmp_path, timeshift1=0.0, chain_offset=0.0) -> Path:
    """cam0 literal (published numbers), cam1 from EuRoC's cam1/sensor.yaml with an exact T_cn_cnm1."""
    cam0, _ = read_euroc_camera_yaml(EUROC / "cam0" / "sensor.yaml")
    cam1, _ = read_euroc_camera_yaml(EUROC / "cam1" / "sensor.yaml")
    T1 = _inv(cam1.T_imu_cam)
    chain = T1 @ cam0.T_imu_cam
    chain[0, 3] += chain_offset
    d = ", ".join(repr(float(x)) for x in cam1.dist)
    k = cam1.K
    text = EUROC_CAM0 + (
        "cam1:\n  T_cam_imu:\n" + _rows(T1) + "  T_cn_cnm1:\n" + _rows(chain)
        + "  cam_overlaps: [0]\n  camera_model: pinhole\n"
        + f"  distortion_coeffs: [{d}]\n  distortion_model: radtan\n"
        + f"  intrinsics: [{float(k[0, 0])!r}, {float(k[1, 1])!r}, {float(k[0, 2])!r}, {float(k[1, 2])!r}]\n"
        + f"  resolution: [{cam1.width}, {cam1.height}]\n  rostopic: /cam1/image_raw\n"
        + f"  timeshift_cam_imu: {timeshift1!r}\n")
    p = tmp_path / "camchain-imucam.yaml"
    p.write_text(text)
    return p


def _tumvi_camchain() -> dict:
    """A fisheye stereo camchain shaped like TUM-VI's (equidistant, 512x512)."""
    blocks = {}
    for i, (rv, p, intr, dist) in enumerate([
            ([0.031, -0.012, -1.589], [0.047, -0.047, -0.068], [190.978, 190.973, 254.932, 256.897],
             [0.00340, 0.00071, -0.00203, 0.00021]),
            ([0.027, -0.010, -1.573], [-0.055, -0.047, -0.069], [190.442, 190.434, 252.597, 254.917],
             [0.00340, 0.00077, -0.00271, 0.00066])]):
        T = np.eye(4)
        T[:3, :3] = so3_exp(np.array(rv))
        T[:3, 3] = p
        blocks[f"cam{i}"] = dict(T_cam_imu=T.tolist(), camera_model="pinhole", distortion_model="equidistant",
                                 distortion_coeffs=dist, intrinsics=intr, resolution=[512, 512],
                                 rostopic=f"/cam{i}/image_raw", timeshift_cam_imu=0.0012 + 1e-5 * i,
                                 cam_overlaps=[1 - i])
    return blocks


def _write(tmp_path, data: dict, name="camchain.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_euroc_camchain_matches_sensor_yaml(tmp_path):
    kc = read_kalibr_camchain(_euroc_camchain(tmp_path, timeshift1=-0.0005))
    assert isinstance(kc, KalibrCameras) and len(kc) == 2
    assert kc.names == ("cam0", "cam1")
    assert kc.topics == ("/cam0/image_raw", "/cam1/image_raw")
    assert kc.timeshift == (0.0, -0.0005)
    assert kc.overlaps == ((1,), (0,))
    for i in range(2):
        ref, _ = read_euroc_camera_yaml(EUROC / f"cam{i}" / "sensor.yaml")
        cam = kc.rig[i]
        # T_BS = inv(T_cam_imu); the published numbers carry 12 digits: they agree to ~6e-8 m
        np.testing.assert_allclose(cam.T_imu_cam[:3, :3], ref.T_imu_cam[:3, :3], atol=1e-9)
        np.testing.assert_allclose(cam.T_imu_cam[:3, 3], ref.T_imu_cam[:3, 3], atol=1e-7)
        np.testing.assert_array_equal(cam.K, ref.K)
        np.testing.assert_array_equal(cam.dist, ref.dist)
        assert (cam.width, cam.height, cam.model) == (752, 480, "radtan")


def test_T_imu_cam_is_inverse_of_T_cam_imu(tmp_path):
    data = _tumvi_camchain()
    kc = read_kalibr_camchain(_write(tmp_path, data))
    for i, cam in enumerate(kc.rig.cameras):
        T_cam_imu = np.array(data[f"cam{i}"]["T_cam_imu"])
        np.testing.assert_allclose(cam.T_imu_cam @ T_cam_imu, np.eye(4), atol=1e-12)
        x_imu = np.array([0.3, -1.2, 4.0])
        x_cam = T_cam_imu[:3, :3] @ x_imu + T_cam_imu[:3, 3]          # Kalibr: IMU point -> camera frame
        np.testing.assert_allclose(cam.R_imu_cam @ x_cam + cam.p_imu_cam, x_imu, atol=1e-12)


def test_equidistant_fisheye(tmp_path):
    kc = read_kalibr_camchain(_write(tmp_path, _tumvi_camchain()))
    cam = kc.rig[1]
    assert cam.model == "equidistant" and (cam.width, cam.height) == (512, 512)
    np.testing.assert_array_equal(cam.dist, [0.00340, 0.00077, -0.00271, 0.00066])
    np.testing.assert_array_equal(cam.K, [[190.442, 0, 252.597], [0, 190.434, 254.917], [0, 0, 1]])
    assert kc.timeshift == (0.0012, 0.0012 + 1e-5)


def test_no_distortion_and_optional_keys(tmp_path):
    data = _tumvi_camchain()
    for k in ("distortion_coeffs", "rostopic", "timeshift_cam_imu", "cam_overlaps"):
        del data["cam1"][k]
    data["cam1"]["distortion_model"] = "none"
    kc = read_kalibr_camchain(_write(tmp_path, data))
    assert kc.rig[1].dist is None and kc.rig[1].model == "radtan"
    assert kc.topics == ("/cam0/image_raw", None) and kc.timeshift[1] == 0.0 and kc.overlaps[1] == ()


def test_chain_cross_check(tmp_path):
    read_kalibr_camchain(_euroc_camchain(tmp_path, chain_offset=5e-7))
    p = _euroc_camchain(tmp_path, chain_offset=1e-3)
    with pytest.raises(DataFormatError, match=r"cam1\.T_cn_cnm1"):
        read_kalibr_camchain(p)
    assert len(read_kalibr_camchain(p, chain_tol=None)) == 2


def _mutate(data, cam, key, value):
    if value is KeyError:
        del data[cam][key]
    else:
        data[cam][key] = value
    return data


@pytest.mark.parametrize("cam, key, value, match", [
    ("cam0", "camera_model", "omni", r"cam0\.camera_model.*pinhole"),
    ("cam1", "distortion_model", "fov", r"cam1\.distortion_model.*radtan.*equidistant"),
    ("cam1", "T_cam_imu", [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], r"cam1\.T_cam_imu.*rigid"),
    ("cam1", "T_cam_imu", [[1, 0, 0], [0, 1, 0], [0, 0, 1]], r"cam1\.T_cam_imu"),
    ("cam0", "T_cam_imu", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], r"cam0\.T_cam_imu.*last row"),
    ("cam0", "intrinsics", KeyError, r"cam0\.intrinsics.*present"),
    ("cam0", "intrinsics", [190.0, -1.0, 250.0, 250.0], r"cam0\.intrinsics.*positive"),
    ("cam1", "resolution", [512.5, 512], r"cam1\.resolution"),
    ("cam1", "distortion_coeffs", [0.1, 0.2, 0.3, 0.4, 0.5], r"cam1\.distortion_coeffs"),
    ("cam0", "distortion_coeffs", [0.1, "x", 0.3, 0.4], r"cam0\.distortion_coeffs\[1\]"),
    ("cam0", "timeshift_cam_imu", "soon", r"cam0\.timeshift_cam_imu"),
    ("cam0", "rostopic", 5, r"cam0\.rostopic"),
    ("cam0", "cam_overlaps", [0], r"cam0\.cam_overlaps"),
    ("cam1", "T_cn_cnm1", np.eye(4).tolist(), r"cam1\.T_cn_cnm1"),
])
def test_bad_camchain(tmp_path, cam, key, value, match):
    p = _write(tmp_path, _mutate(_tumvi_camchain(), cam, key, value))
    with pytest.raises(DataFormatError, match=match) as info:
        read_kalibr_camchain(p)
    assert str(p) in str(info.value)


@pytest.mark.parametrize("text, match", [
    ("imu0: {}\n", r": cam0.*camera blocks"),
    ("cam0: [1, 2]\n", r": cam0.*mapping"),
    ("cam0: {\n", r": yaml"),
    ("- 1\n", r": yaml.*mapping"),
])
def test_bad_camchain_structure(tmp_path, text, match):
    p = tmp_path / "camchain.yaml"
    p.write_text(text)
    with pytest.raises(DataFormatError, match=match):
        read_kalibr_camchain(p)


def test_camera_indices_must_be_consecutive(tmp_path):
    data = _tumvi_camchain()
    data["cam2"] = data.pop("cam1")
    data["cam2"]["cam_overlaps"] = []
    with pytest.raises(DataFormatError, match=r"cameras.*cam0\.\.cam1"):
        read_kalibr_camchain(_write(tmp_path, data))


def test_missing_file(tmp_path):
    with pytest.raises(DataFormatError, match="no such file"):
        read_kalibr_camchain(tmp_path / "nope.yaml")


IMU_YAML = {"accelerometer_noise_density": 0.0028, "accelerometer_random_walk": 0.00086,
            "gyroscope_noise_density": 0.00016, "gyroscope_random_walk": 2.2e-05, "model": "calibrated",
            "rostopic": "/imu0", "time_offset": 0.0, "update_rate": 200.0}


@pytest.mark.parametrize("nested", [True, False])
def test_imu_yaml(tmp_path, nested):
    p = _write(tmp_path, {"imu0": IMU_YAML} if nested else IMU_YAML, "imu.yaml")
    ki = read_kalibr_imu(p)
    assert ki.topic == "/imu0" and ki.path == p
    assert ki.noise == ImuNoiseModel(gyro_noise_density=0.00016, gyro_random_walk=2.2e-05, acc_noise_density=0.0028,
                                     acc_random_walk=0.00086, rate_hz=200.0, source="calibration", path=str(p))


@pytest.mark.parametrize("change, match", [
    ({"gyroscope_noise_density": -1.0}, r"imu0\.gyroscope_noise_density.*non-negative"),
    ({"gyroscope_random_walk": None}, r"imu0\.gyroscope_random_walk.*finite"),
    ({"update_rate": 0}, r"imu0\.update_rate.*positive"),
    ({"rostopic": ["/imu0"]}, r"imu0\.rostopic"),
])
def test_bad_imu_yaml(tmp_path, change, match):
    p = _write(tmp_path, {"imu0": {**IMU_YAML, **change}}, "imu.yaml")
    with pytest.raises(DataFormatError, match=match) as info:
        read_kalibr_imu(p)
    assert str(p) in str(info.value)


def test_imu_yaml_missing_key_flat(tmp_path):
    data = dict(IMU_YAML)
    del data["accelerometer_random_walk"]
    with pytest.raises(DataFormatError, match=r": accelerometer_random_walk.*present"):
        read_kalibr_imu(_write(tmp_path, data, "imu.yaml"))
