"""Conventions every loader path must share: Kalibr's time shift, the EuRoC T_BS chain, 16-bit byte order.

* ``t_imu = t_cam + timeshift_cam_imu`` (Kalibr): a camchain with a non-zero shift moves the frames
  the same way whether the images come from a ROS bag or from an EuRoC ASL folder, in memory or
  streamed from the front-end process.
* ``T_imu_cam = inv(T_BS_imu) @ T_BS_cam`` for an ASL folder whose IMU and cameras all have general
  rigid ``T_BS``: a point mapped through the rig equals the point mapped through both sensor.yaml poses.
* A 16-bit ``sensor_msgs/Image`` decodes to the same pixels whatever its ``is_bigendian``.

The scenes are small and exact: a textured plane (:mod:`visfm_gtsam.sim.planar`) seen by a
160 x 120 camera over a constant twist, with its exact gyroscope.
"""

import re

import numpy as np
import pytest

from visfm_gtsam.errors import InputError
from visfm_gtsam.frontend import FrontendConfig
from visfm_gtsam.io import rosbag as rb
from visfm_gtsam.io.convert import asl_to_rosbag
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.euroc_write import DEFAULT_T0_NS, write_euroc
from visfm_gtsam.io.images import gray_image
from visfm_gtsam.io.kalibr import read_kalibr_camchain, write_kalibr_camchain
from visfm_gtsam.io.rosbag import open_rosbag, write_rosbag
from visfm_gtsam.lie import so3_exp
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.types import Camera, ImuData, Rig

W, H, DT, N_FRAMES = 160, 120, 0.05, 8
K = np.array([[120.0, 0.0, 79.5], [0.0, 120.0, 59.5], [0.0, 0.0, 1.0]])
OMEGA = np.array([0.1, 0.3, 0.05])          # rad/s: ~1 px of image motion per frame
FRONTEND = FrontendConfig(max_tracks=60)


@pytest.fixture(scope="module")
def planar_folder(tmp_path_factory):
    """An ASL folder (mono 160 x 120, 8 frames at 20 Hz from t = 0, 200 Hz IMU from t = 0) and the
    same data as a ROS1 bag (header stamps = the folder's camera stamps, camera clock)."""
    root = tmp_path_factory.mktemp("planar")
    rig = Rig((Camera(np.eye(4), K, None, W, H),))
    scene = PlanarScene(rig, random_texture(np.random.default_rng(0), size=512), depth_m=3.0, texel_m=0.025)
    pose = constant_twist(OMEGA, [0.2, 0.0, 0.0])
    imu = constant_twist_imu(OMEGA, 0.0, N_FRAMES * DT)
    frames = [(k * DT, scene.render(k * DT, pose)) for k in range(N_FRAMES)]
    folder = write_euroc(root / "asl", imu=imu, rig=rig, frames=frames, camera_rate_hz=1.0 / DT)
    paths = asl_to_rosbag(folder, root / "seq.bag")
    return folder, paths["bag"], rig, np.array([t for t, _ in frames])


def _frame_times(rec) -> np.ndarray:
    return np.array([f.t for f in rec.frames])


# ----------------------------------------------------------------------- one time-shift convention


@pytest.mark.parametrize("shift", [0.0137, -0.0137])
def test_timeshift_moves_bag_and_folder_frames_alike(planar_folder, tmp_path, shift):
    folder, bag, rig, t_cam = planar_folder
    camchain = write_kalibr_camchain(tmp_path / "camchain-imucam.yaml", rig, topics=["/cam0/image_raw"],
                                     timeshift=[shift])
    # ground truth: the camera stamps (camera clock, s from the first IMU sample) moved by the shift,
    # the frames outside the IMU span [0, N_FRAMES * DT] dropped
    want = t_cam + shift
    want = want[(want >= 0.0) & (want <= N_FRAMES * DT)]
    got = {}
    for name, path in (("bag", bag), ("folder", folder)):
        rec = load_recording(path, calib=camchain, frontend=FRONTEND)
        assert rec.tracks == "frontend"
        got[name] = _frame_times(rec)
        np.testing.assert_allclose(got[name], want, rtol=0, atol=1e-9, err_msg=name)
        for f in rec.frames:
            np.testing.assert_array_equal(f.t_obs, f.t)          # global shutter: observations at the frame time
    np.testing.assert_allclose(got["bag"], got["folder"], rtol=0, atol=1e-9)


def test_timeshift_in_the_streamed_front_end(planar_folder, tmp_path):
    """The front end in its own process (``stream=True``, what ``visfm vio`` uses) keeps the same clock."""
    folder, bag, rig, t_cam = planar_folder
    shift = 0.0137
    camchain = write_kalibr_camchain(tmp_path / "camchain-imucam.yaml", rig, topics=["/cam0/image_raw"],
                                     timeshift=[shift])
    for path in (bag, folder):
        rec = load_recording(path, calib=camchain, frontend=FRONTEND, stream=True)
        np.testing.assert_allclose([f.t for f in rec.frames], t_cam + shift, rtol=0, atol=1e-9, err_msg=str(path))


def test_without_a_shift_the_frames_are_the_camera_stamps(planar_folder):
    folder, bag, _, t_cam = planar_folder
    rec = load_recording(folder, frontend=FRONTEND)                  # the folder's own calibration
    np.testing.assert_allclose(_frame_times(rec), t_cam, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------- the T_BS chain


def _rigid(rng, scale_m=0.3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3_exp(rng.normal(0.0, 1.0, 3))                    # a large rotation, every axis
    T[:3, 3] = rng.normal(0.0, scale_m, 3)
    return T


def _set_T_BS(yaml_path, T: np.ndarray) -> None:
    text = yaml_path.read_text()
    data = "  data: [" + ", ".join(f"{x:.17e}" for x in T.ravel()) + "]"
    new, n = re.subn(r"(T_BS:\n  cols: 4\n  rows: 4\n)  data: \[[^\]]*\]", lambda m: m.group(1) + data, text)
    assert n == 1, yaml_path
    yaml_path.write_text(new)


def test_general_T_BS_chain(tmp_path):
    rng = np.random.default_rng(11)
    T_BS_imu = _rigid(rng)
    T_BS_cam = [_rigid(rng), _rigid(rng)]
    rig = Rig(tuple(Camera(T, K, None, W, H) for T in T_BS_cam))      # written as the cameras' T_BS
    imu = ImuData(np.arange(50) / 200.0, np.zeros((50, 3)), np.tile([0.0, 0.0, 9.81], (50, 1)))
    folder = write_euroc(tmp_path / "asl", imu=imu, rig=rig)
    _set_T_BS(folder / "mav0" / "imu0" / "sensor.yaml", T_BS_imu)
    d = read_euroc(folder)
    np.testing.assert_allclose(d.T_body_imu, T_BS_imu, rtol=0, atol=1e-15)
    P_cam = rng.uniform(-2.0, 2.0, (20, 3)) + [0.0, 0.0, 4.0]         # points in each camera's frame
    for c, cam in enumerate(d.rig.cameras):
        # body <- camera by the camera's T_BS, then imu <- body by solving T_BS_imu (no inverse formula)
        P_body = P_cam @ T_BS_cam[c][:3, :3].T + T_BS_cam[c][:3, 3]
        P_imu_true = np.linalg.solve(T_BS_imu[:3, :3], (P_body - T_BS_imu[:3, 3]).T).T
        P_imu = P_cam @ cam.R_imu_cam.T + cam.p_imu_cam
        np.testing.assert_allclose(P_imu, P_imu_true, rtol=0, atol=1e-12)
    # the camera-to-camera pose does not depend on where the IMU sits in the body
    T_c0_c1 = np.linalg.solve(d.rig.cameras[0].T_imu_cam, d.rig.cameras[1].T_imu_cam)
    np.testing.assert_allclose(T_c0_c1, np.linalg.solve(T_BS_cam[0], T_BS_cam[1]), rtol=0, atol=1e-12)


# ----------------------------------------------------------------------- 16-bit byte order


def _image_msg(pixels: np.ndarray, big_endian: bool, pad: int = 6):
    """A sensor_msgs/Image (ROS1 types) of uint16 ``pixels`` stored in the given byte order, each row
    followed by ``pad`` bytes of padding (step > 2 * width)."""
    from rosbags.typesys import Stores, get_typestore

    T = get_typestore(Stores.ROS1_NOETIC).types
    h, w = pixels.shape
    rows = pixels.astype(">u2" if big_endian else "<u2").view(np.uint8).reshape(h, 2 * w)
    data = np.concatenate([rows, np.full((h, pad), 0xAB, np.uint8)], axis=1).reshape(-1)
    header = T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="")
    return T[rb.IMAGE_TYPE](header=header, height=h, width=w, encoding="mono16", is_bigendian=int(big_endian),
                            step=2 * w + pad, data=data)


def test_big_and_little_endian_messages_decode_to_the_same_pixels(tmp_path):
    rng = np.random.default_rng(12)
    pixels = rng.integers(0, 65536, (H, W), dtype=np.uint16)        # high and low bytes differ almost everywhere
    assert np.mean((pixels >> 8) != (pixels & 0xFF)) > 0.99
    for big in (False, True):
        native, order = rb._decode(_image_msg(pixels, big), rb.IMAGE_TYPE, tmp_path / "x.bag", "cam0")
        assert order is None and native.dtype == np.uint16
        np.testing.assert_array_equal(native, pixels, err_msg=f"is_bigendian={int(big)}")


@pytest.mark.parametrize("bits", [16, 12])
def test_big_endian_bag_reads_like_the_little_endian_bag(tmp_path, bits):
    rng = np.random.default_rng(13)
    hi = 1 << bits
    frames = [(0.05 + 0.05 * k, [rng.integers(0, hi, (H, W), dtype=np.uint16)]) for k in range(3)]
    imu = ImuData(np.arange(60) / 200.0, np.zeros((60, 3)), np.tile([0.0, 0.0, 9.81], (60, 1)))
    rig = Rig((Camera(np.eye(4), K, None, W, H),))
    camchain = read_kalibr_camchain(write_kalibr_camchain(tmp_path / "cc.yaml", rig))
    t0_abs = DEFAULT_T0_NS / 1e9
    out = {}
    for big in (False, True):
        bag = write_rosbag(tmp_path / f"be{int(big)}.bag", imu=imu, t0_abs=t0_abs, frames=frames, big_endian=big)
        raw = _raw_images(bag)
        assert len(raw) == 3 and all(m.is_bigendian == int(big) and m.encoding == "mono16" for m in raw)
        rec = open_rosbag(bag, camchain)
        out[big] = [imgs[0] for _, imgs in rec.iter_frames(uint16_bits=bits)]
        native = [imgs[0] for _, imgs in rec.iter_frames(uint16_bits=None)]
        for a, (_, want) in zip(native, frames, strict=True):
            np.testing.assert_array_equal(a, want[0])                           # the pixels as written
    for a, b, (_, want) in zip(out[False], out[True], frames, strict=True):
        expected = np.minimum(want[0] >> (bits - 8), 255).astype(np.uint8)     # the documented conversion
        np.testing.assert_array_equal(a, expected)
        np.testing.assert_array_equal(b, expected)
        np.testing.assert_array_equal(gray_image(want[0], None, bits), expected)


def test_big_endian_writer_option_is_checked(tmp_path):
    imu = ImuData(np.arange(20) / 200.0, np.zeros((20, 3)), np.tile([0.0, 0.0, 9.81], (20, 1)))
    frames = [(0.02, [np.zeros((H, W), np.uint16)])]
    for kwargs in ({"big_endian": 1}, {"big_endian": True, "compressed": True}):
        with pytest.raises(InputError) as info:
            write_rosbag(tmp_path / "x.bag", imu=imu, t0_abs=DEFAULT_T0_NS / 1e9, frames=frames, **kwargs)
        assert info.value.field == "big_endian"
        assert not (tmp_path / "x.bag").exists()


def _raw_images(bag) -> list:
    """The bag's image messages, deserialised with rosbags directly (the byte order as written)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        conns = [c for c in reader.connections if c.msgtype == rb.IMAGE_TYPE]
        return [reader.deserialize(data, conn.msgtype) for conn, _, data in reader.messages(connections=conns)]
