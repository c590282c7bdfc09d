"""ROS bags: write small ROS1/ROS2 bags, read them back exactly, lazily, with clear errors."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from visfm_gtsam.errors import DataFormatError, InputError
from visfm_gtsam.io import rosbag as rb
from visfm_gtsam.io.kalibr import read_kalibr_camchain, read_kalibr_imu
from visfm_gtsam.io.rosbag import open_rosbag, write_rosbag
from visfm_gtsam.types import ImuData

T0_ABS = 1403715273.25
W, H = 64, 48
FORMATS = [("ros1", "sqlite3"), ("ros2", "sqlite3"), ("ros2", "mcap")]


def _imu(rng, n=101, rate=200.0) -> ImuData:
    t = np.arange(n) / rate
    return ImuData(t, rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.5, (n, 3)) + [0.0, 0.0, 9.81])


def _frames(rng, n=5, n_cam=2, shape=(H, W), dtype=np.uint8, start=0.05, rate=20.0):
    hi = 256 if dtype == np.uint8 else 65536
    return [(start + k / rate, [rng.integers(0, hi, shape, dtype=dtype) for _ in range(n_cam)]) for k in range(n)]


def _camchain(tmp_path, n_cam=2, timeshift=(0.0, 0.0), topics=None, size=(W, H)) -> Path:
    data = {}
    for i in range(n_cam):
        T = np.eye(4)
        T[0, 3] = 0.1 * i
        data[f"cam{i}"] = dict(T_cam_imu=T.tolist(), camera_model="pinhole", distortion_model="radtan",
                               distortion_coeffs=[-0.1, 0.01, 0.0, 0.0], intrinsics=[60.0, 60.0, 32.0, 24.0],
                               resolution=list(size), rostopic=(topics or [f"/cam{j}/image_raw" for j in
                                                                           range(n_cam)])[i],
                               timeshift_cam_imu=float(timeshift[i]))
    p = tmp_path / f"camchain-{len(list(tmp_path.glob('camchain-*')))}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _bag_path(tmp_path, version, name="data"):
    return tmp_path / (f"{name}.bag" if version == "ros1" else name)


@pytest.mark.parametrize("version, storage", FORMATS)
@pytest.mark.parametrize("compressed", [False, True])
def test_round_trip_exact(tmp_path, version, storage, compressed):
    rng = np.random.default_rng(1)
    imu, frames = _imu(rng), _frames(rng)
    bag = write_rosbag(_bag_path(tmp_path, version), imu=imu, t0_abs=T0_ABS, frames=frames, version=version,
                       storage=storage, compressed=compressed)
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    assert rec.format == ("ros1" if version == "ros1" else f"ros2-{storage}")
    assert rec.t0_abs == T0_ABS and rec.t0_ns == 1403715273250000000
    np.testing.assert_allclose(rec.imu.t, imu.t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rec.imu.gyro, imu.gyro)
    np.testing.assert_array_equal(rec.imu.acc, imu.acc)
    assert rec.imu_topic == "/imu0" and rec.imu_duplicates == 0
    want_t = np.array([t for t, _ in frames])
    assert len(rec) == 5 and rec.unmatched == (0, 0) and rec.image_duplicates == (0, 0)
    np.testing.assert_allclose(rec.frame_times, want_t, rtol=0, atol=1e-9)
    for c in range(2):
        np.testing.assert_allclose(rec.camera_times[c], want_t, rtol=0, atol=1e-9)
    got = list(rec.iter_frames())
    assert len(got) == 5
    for (t, images), (t_w, images_w) in zip(got, frames):
        assert abs(t - t_w) < 1e-9
        for a, b in zip(images, images_w):
            assert a.dtype == np.uint8 and a.shape == (H, W)
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("encoding", ["mono16", "bgr8", "rgb8", "bgra8", "rgba8"])
@pytest.mark.parametrize("compressed", [False, True])
def test_encodings_to_gray(tmp_path, encoding, compressed):
    rng = np.random.default_rng(2)
    ch = {"mono16": 1, "bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4}[encoding]
    shape, dtype = ((H, W), np.uint16) if ch == 1 else ((H, W, ch), np.uint8)
    frames = _frames(rng, n=3, shape=shape, dtype=dtype)
    bag = write_rosbag(tmp_path / "b.bag", imu=_imu(rng), t0_abs=T0_ABS, frames=frames, encoding=encoding,
                       compressed=compressed)
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    code = {"bgr8": cv2.COLOR_BGR2GRAY, "rgb8": cv2.COLOR_RGB2GRAY, "bgra8": cv2.COLOR_BGRA2GRAY,
            "rgba8": cv2.COLOR_RGBA2GRAY}
    for (_, images), (_, images_w) in zip(rec.iter_frames(), frames, strict=True):
        for a, b in zip(images, images_w):
            want = (b >> 8).astype(np.uint8) if ch == 1 else cv2.cvtColor(b, code[encoding])
            np.testing.assert_array_equal(a, want)


def test_jpeg_compressed(tmp_path):
    rng = np.random.default_rng(3)
    smooth = [cv2.GaussianBlur(rng.integers(0, 256, (H, W), dtype=np.uint8), (9, 9), 3) for _ in range(2)]
    bag = write_rosbag(tmp_path / "b", imu=_imu(rng), t0_abs=T0_ABS, frames=[(0.1, smooth)], version="ros2",
                       compressed="jpeg")
    (_, images), = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path))).iter_frames()
    for a, b in zip(images, smooth):
        assert a.shape == (H, W) and np.abs(a.astype(int) - b).mean() < 3


def test_header_stamps_and_timeshift(tmp_path):
    rng = np.random.default_rng(4)
    imu, frames = _imu(rng), _frames(rng)
    want_t = np.array([t for t, _ in frames])
    shift = (0.002, 0.0025)
    # header stamps on the camera clock, receive times 30 ms later: times come from the stamps
    bag = write_rosbag(tmp_path / "a.bag", imu=imu, t0_abs=T0_ABS, frames=frames, receive_delay=0.03)
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path, timeshift=shift)))
    np.testing.assert_allclose(rec.imu.t, imu.t, rtol=0, atol=1e-9)
    for c in range(2):
        np.testing.assert_allclose(rec.camera_times[c], want_t + shift[c], rtol=0, atol=1e-9)
        np.testing.assert_allclose(rec.frame_camera_times[:, c], want_t + shift[c], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.frame_times, want_t + shift[0], rtol=0, atol=1e-9)
    assert rec.timeshift == shift and len(rec) == 5
    # the writer puts stamps on the camera clock: reading back with the same calibration returns t
    bag2 = write_rosbag(tmp_path / "b.bag", imu=imu, t0_abs=T0_ABS, frames=frames, timeshift=shift)
    rec2 = open_rosbag(bag2, read_kalibr_camchain(_camchain(tmp_path, timeshift=shift)))
    np.testing.assert_allclose(rec2.frame_camera_times, np.stack([want_t, want_t], 1), rtol=0, atol=1e-9)


def test_synchronisation_drops_unmatched(tmp_path):
    rng = np.random.default_rng(5)
    frames = _frames(rng)
    # cam1 stamped 10 ms early on its own clock
    bag = write_rosbag(tmp_path / "a.bag", imu=_imu(rng), t0_abs=T0_ABS, frames=frames, timeshift=(0.0, 0.01))
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    assert len(rec) == 0 and rec.unmatched == (5, 5) and list(rec.iter_frames()) == []
    assert len(rec.camera_times[1]) == 5
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)), sync_tol=0.011)
    assert len(rec) == 5 and rec.unmatched == (0, 0)
    # a duplicated frame (same stamps) is dropped and counted
    dup = frames[:3] + [frames[2]] + frames[3:]
    bag = write_rosbag(tmp_path / "d.bag", imu=_imu(rng), t0_abs=T0_ABS, frames=dup)
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    assert len(rec) == 5 and rec.image_duplicates == (1, 1)
    for (_, images), (_, images_w) in zip(rec.iter_frames(), frames, strict=True):
        np.testing.assert_array_equal(images[0], images_w[0])


def test_iter_frames_is_lazy_and_windowed(tmp_path, monkeypatch):
    rng = np.random.default_rng(6)
    frames = _frames(rng, n=8)
    bag = write_rosbag(tmp_path / "a", imu=_imu(rng), t0_abs=T0_ABS, frames=frames, version="ros2")
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    calls = []
    real = rb._decode
    monkeypatch.setattr(rb, "_decode", lambda *a: calls.append(a[3]) or real(*a))
    it = rec.iter_frames()
    assert calls == []                                   # nothing read before the first next()
    t, images = next(it)
    assert len(calls) == 2 and abs(t - frames[0][0]) < 1e-9    # one image per camera, nothing beyond
    it.close()
    calls.clear()
    got = list(rec.iter_frames(t_start=0.149, t_end=0.251))
    np.testing.assert_allclose([t for t, _ in got], [0.15, 0.2, 0.25], atol=1e-9)
    np.testing.assert_array_equal(got[0][1][1], frames[2][1][1])
    assert len(calls) == 6


def test_imu_topic_sources(tmp_path):
    rng = np.random.default_rng(7)
    bag = write_rosbag(tmp_path / "a.bag", imu=_imu(rng), t0_abs=T0_ABS, frames=_frames(rng, n=2),
                       imu_topic="/sensors/imu")
    cams = read_kalibr_camchain(_camchain(tmp_path))
    assert open_rosbag(bag, cams).imu_topic == "/sensors/imu"          # the bag's only Imu topic
    imu_yaml = tmp_path / "imu.yaml"
    imu_yaml.write_text(yaml.safe_dump({"imu0": {
        "accelerometer_noise_density": 0.002, "accelerometer_random_walk": 3e-3, "gyroscope_noise_density": 1.7e-4,
        "gyroscope_random_walk": 2e-5, "update_rate": 200.0, "rostopic": "/sensors/imu"}}))
    rec = open_rosbag(bag, cams, imu_calib=read_kalibr_imu(imu_yaml))
    assert rec.imu_topic == "/sensors/imu" and rec.imu_noise.acc_noise_density == 0.002
    with pytest.raises(DataFormatError, match=r"topic /imu0.*missing.*/sensors/imu \(sensor_msgs/msg/Imu"):
        open_rosbag(bag, cams, imu_topic="/imu0")


def test_missing_and_wrong_topics(tmp_path):
    rng = np.random.default_rng(8)
    bag = write_rosbag(tmp_path / "a", imu=_imu(rng), t0_abs=T0_ABS, frames=_frames(rng, n=2), version="ros2",
                       storage="mcap")
    cams = read_kalibr_camchain(_camchain(tmp_path, topics=["/cam0/image_raw", "/right/image_raw"]))
    with pytest.raises(DataFormatError, match=r"topic /right/image_raw.*missing.*/cam0/image_raw "
                                              r"\(sensor_msgs/msg/Image, 2 messages\).*/imu0"):
        open_rosbag(bag, cams)
    rec = open_rosbag(bag, cams, image_topics=["/cam0/image_raw", "/cam1/image_raw"])
    assert len(rec) == 2
    bare = open_rosbag(next(bag.glob("*.mcap")), cams, image_topics=["/cam0/image_raw", "/cam1/image_raw"])
    assert bare.format == "ros2-mcap" and len(bare) == 2                  # the storage file without its folder
    with pytest.raises(DataFormatError, match=r"topic /imu0.*sensor_msgs/msg/Image or"):
        open_rosbag(bag, cams, image_topics=["/cam0/image_raw", "/imu0"])
    with pytest.raises(InputError, match="image_topics"):
        open_rosbag(bag, cams, image_topics=["/cam0/image_raw"])
    no_topic = tmp_path / "nt.yaml"
    data = yaml.safe_load(_camchain(tmp_path).read_text())
    del data["cam1"]["rostopic"]
    no_topic.write_text(yaml.safe_dump(data))
    with pytest.raises(DataFormatError, match=r"nt\.yaml: cam1\.rostopic.*image_topics"):
        open_rosbag(bag, read_kalibr_camchain(no_topic))


def _raw_bag(path: Path, imu_ns, image_encoding="mono8", width=W, height=H):
    """A ROS1 bag written with rosbags directly (cases the writer refuses to make)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Time, Header, V3 = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"]
    with Writer(path) as w:
        ci = w.add_connection("/imu0", rb.IMU_TYPE, typestore=ts)
        for k, ns in enumerate(imu_ns):
            m = T[rb.IMU_TYPE](header=Header(seq=k, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                               orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                               orientation_covariance=np.zeros(9), angular_velocity=V3(x=float(k), y=0.0, z=0.0),
                               angular_velocity_covariance=np.zeros(9), linear_acceleration=V3(x=0.0, y=0.0, z=9.8),
                               linear_acceleration_covariance=np.zeros(9))
            w.write(ci, 10**9 + k, ts.serialize_ros1(m, rb.IMU_TYPE))
        for c in range(2):
            cc = w.add_connection(f"/cam{c}/image_raw", rb.IMAGE_TYPE, typestore=ts)
            ns = int(imu_ns[0]) + 10**7
            m = T[rb.IMAGE_TYPE](header=Header(seq=0, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                                 height=height, width=width, encoding=image_encoding, is_bigendian=0, step=width * 2,
                                 data=np.zeros(height * width * 2, np.uint8))
            w.write(cc, 10**9 + 500, ts.serialize_ros1(m, rb.IMAGE_TYPE))
    return path


def test_imu_sorted_and_duplicates_dropped(tmp_path):
    ns0 = 1_600_000_000 * 10**9
    order = [0, 2, 1, 3, 3, 4, 5]                      # out of order, one duplicate stamp
    bag = _raw_bag(tmp_path / "a.bag", [ns0 + 5_000_000 * k for k in order])
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    assert rec.imu_duplicates == 1 and rec.t0_ns == ns0
    np.testing.assert_allclose(rec.imu.t, 0.005 * np.arange(6), atol=1e-12)
    np.testing.assert_array_equal(rec.imu.gyro[:, 0], [0, 2, 1, 3, 5, 6])   # first of the duplicates kept


@pytest.mark.parametrize("encoding, match", [("yuv422", r"encoding.*mono8"), ("bayer_rggb8", r"encoding")])
def test_unknown_encoding(tmp_path, encoding, match):
    bag = _raw_bag(tmp_path / "a.bag", [10**18 + 5_000_000 * k for k in range(10)], image_encoding=encoding)
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path)))
    assert len(rec) == 1
    with pytest.raises(DataFormatError, match=match) as info:
        next(rec.iter_frames())
    assert "a.bag" in str(info.value) and "/cam0/image_raw" in str(info.value)


def test_image_size_must_match_calibration(tmp_path):
    rng = np.random.default_rng(9)
    bag = write_rosbag(tmp_path / "a.bag", imu=_imu(rng), t0_abs=T0_ABS, frames=_frames(rng, n=1))
    rec = open_rosbag(bag, read_kalibr_camchain(_camchain(tmp_path, size=(752, 480))))
    with pytest.raises(DataFormatError, match=r"752x480.*64x48"):
        list(rec.iter_frames())


def test_bad_bags(tmp_path):
    cams = read_kalibr_camchain(_camchain(tmp_path))
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(DataFormatError, match=r"junk\.bag: bag"):
        open_rosbag(junk, cams)
    folder = tmp_path / "empty_folder"
    folder.mkdir()
    with pytest.raises(DataFormatError, match=r"empty_folder: bag"):
        open_rosbag(folder, cams)
    with pytest.raises(DataFormatError, match="no such file"):
        open_rosbag(tmp_path / "missing.bag", cams)
    bag = _raw_bag(tmp_path / "g.bag", [10**18 + 5_000_000 * k for k in (0, 1, 2, 30, 31)])
    with pytest.raises(DataFormatError, match=r"topic /imu0.*gap"):
        open_rosbag(bag, cams)
    assert len(open_rosbag(bag, cams, max_imu_gap=0.2).imu) == 5
    with pytest.raises(InputError, match="cameras"):
        open_rosbag(bag, "camchain.yaml")


def test_writer_rejects_bad_arguments(tmp_path):
    rng = np.random.default_rng(10)
    imu, frames = _imu(rng), _frames(rng, n=1)
    write_rosbag(tmp_path / "a.bag", imu=imu, t0_abs=T0_ABS, frames=frames)
    cases = [
        (dict(path=tmp_path / "a.bag"), "path"),
        (dict(path=tmp_path / "x.db"), "path"),
        (dict(version="ros3"), "version"),
        (dict(storage="mcap"), "storage"),
        (dict(compressed="webp"), "compressed"),
        (dict(encoding="yuv422"), "encoding"),
        (dict(frames=[(0.1, [np.zeros((H, W), np.float32)] * 2)]), r"frames\[0\]\[0\]"),
        (dict(frames=[(0.1, [np.zeros((H, W), np.uint8)])], image_topics=["/a", "/b"]), "image_topics"),
        (dict(imu=np.zeros((3, 7))), "imu"),
    ]
    for kw, match in cases:
        args = dict(path=tmp_path / "new.bag", imu=imu, t0_abs=T0_ABS, frames=frames) | kw
        with pytest.raises(InputError, match=match):
            write_rosbag(args.pop("path"), **args)
