"""Writer of EuRoC MAV datasets in the ASL folder layout (read back by :func:`.euroc.read_euroc`).

::

    <folder>/mav0/cam0/data/<ns>.png        8-bit grey images, written as they arrive
    <folder>/mav0/cam0/data.csv             #timestamp [ns],filename
    <folder>/mav0/cam0/sensor.yaml          T_BS, rate_hz, resolution, pinhole intrinsics, distortion
                                            (radial-tangential / equidistant / none), row_time if > 0
    <folder>/mav0/imu0/data.csv             timestamp [ns], w_RS_S_x/y/z [rad/s], a_RS_S_x/y/z [m/s^2]
    <folder>/mav0/imu0/sensor.yaml          noise densities, random walks, rate_hz, T_BS = I
    <folder>/mav0/state_groundtruth_estimate0/data.csv  (optional)  p, q (w x y z), v, b_w, b_a

Steps of :func:`write_euroc`:

1. Check the inputs (rig intrinsics and image sizes, times, shapes) and create the folders.
2. Write imu0 (and the ground truth): times ``t0_ns + round(t * 1e9)`` ns, floats with
   17 significant digits so the values read back exactly.
3. Write each camera's ``sensor.yaml``: ``T_BS`` is the camera pose in the IMU (= body)
   frame, ``T_imu_cam``; the non-EuRoC key ``row_time`` (s per row) for rolling shutter.
4. Consume the frames iterator one frame at a time: each image goes to its PNG file at
   once (nothing is kept in memory but the timestamps), then ``data.csv`` per camera.

Image timestamps are the exposure time of the first row (rolling shutter) or of the whole
image (global shutter), the convention of :mod:`visfm_gtsam.types`.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Iterable

import numpy as np

from .._checks import describe, finite_scalar
from ..errors import InputError
from ..types import ImuData, Rig
from ..imu_noise import ImuNoiseModel
from .euroc import GT_COLUMNS
from .groundtruth import GroundTruth

__all__ = ["write_euroc", "DEFAULT_T0_NS"]

DEFAULT_T0_NS = 1_600_000_000_000_000_000
_IMU_HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
               "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
_GT_UNITS = ("", " [m]", " [m]", " [m]", " []", " []", " []", " []", " [m s^-1]", " [m s^-1]", " [m s^-1]",
             " [rad s^-1]", " [rad s^-1]", " [rad s^-1]", " [m s^-2]", " [m s^-2]", " [m s^-2]")
_GT_HEADER = "#" + ", ".join(c + u for c, u in zip(GT_COLUMNS, _GT_UNITS))


def _ns(t: np.ndarray, t0_ns: int) -> np.ndarray:
    return t0_ns + np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _rows(ns: np.ndarray, vals: np.ndarray) -> str:
    return "".join(f"{int(n)}," + ",".join(repr(float(x)) for x in row) + "\n" for n, row in zip(ns, vals))


def _yf(v) -> str:
    """A float that YAML 1.1 (PyYAML) reads back as the same float: '2e-05' would be a string, '2.0e-05' is not."""
    s = repr(float(v))
    if "e" in s and "." not in s.split("e")[0]:
        s = s.replace("e", ".0e")
    return s


def _yaml_list(vals) -> str:
    return "[" + ", ".join(_yf(v) for v in vals) + "]"


def _camera_yaml(cam, i: int, rate_hz) -> str:
    K = cam.K
    lines = ["%YAML:1.0", "# General sensor definitions.", "sensor_type: camera",
             f"comment: cam{i} written by visfm_gtsam.io.euroc_write", "",
             "# Sensor extrinsics wrt. the body-frame (= imu0).", "T_BS:", "  cols: 4", "  rows: 4",
             "  data: " + _yaml_list(cam.T_imu_cam.ravel()), "", "# Camera specific definitions."]
    if rate_hz is not None:
        lines.append(f"rate_hz: {_yf(rate_hz)}")
    lines += [f"resolution: [{cam.width}, {cam.height}]", "camera_model: pinhole",
              "intrinsics: " + _yaml_list([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]) + " #fu, fv, cu, cv"]
    if cam.dist is None:
        lines.append("distortion_model: none")
    else:
        lines.append("distortion_model: " + ("equidistant" if cam.model == "equidistant" else "radial-tangential"))
        lines.append("distortion_coefficients: " + _yaml_list(cam.dist))
    if cam.row_time > 0:
        lines.append(f"row_time: {_yf(cam.row_time)}  # rolling-shutter readout per row [s] (not EuRoC)")
    return "\n".join(lines) + "\n"


def _imu_yaml(noise: ImuNoiseModel, rate_hz: float) -> str:
    return "\n".join([
        "%YAML:1.0", "#Default imu sensor yaml file", "sensor_type: imu",
        "comment: imu0 written by visfm_gtsam.io.euroc_write", "", "# Sensor extrinsics wrt. the body-frame.",
        "T_BS:", "  cols: 4", "  rows: 4", "  data: " + _yaml_list(np.eye(4).ravel()), f"rate_hz: {_yf(rate_hz)}", "",
        "# inertial sensor noise model parameters (static)",
        f"gyroscope_noise_density: {_yf(noise.gyro_noise_density)}     # [ rad / s / sqrt(Hz) ]",
        f"gyroscope_random_walk: {_yf(noise.gyro_random_walk)}       # [ rad / s^2 / sqrt(Hz) ]",
        f"accelerometer_noise_density: {_yf(noise.acc_noise_density)}  # [ m / s^2 / sqrt(Hz) ]",
        f"accelerometer_random_walk: {_yf(noise.acc_random_walk)}    # [ m / s^3 / sqrt(Hz) ]", ""])


def _check_rig(rig) -> Rig:
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    for i, c in enumerate(rig.cameras):
        if c.K is None or c.width is None or c.height is None:
            raise InputError(f"rig.cameras[{i}]", "K, width and height (EuRoC sensor.yaml needs them)",
                             f"K={'set' if c.K is not None else None}, width={c.width}, height={c.height}")
        if abs(c.K[0, 1]) > 0:
            raise InputError(f"rig.cameras[{i}].K", "zero skew (EuRoC intrinsics are fu, fv, cu, cv)",
                             f"K[0, 1] = {c.K[0, 1]!r}")
        if c.dist is not None and c.model == "radtan" and c.dist.shape[0] not in (4, 5):
            raise InputError(f"rig.cameras[{i}].dist", "4 or 5 radial-tangential coefficients for EuRoC",
                             f"{c.dist.shape[0]}")
    return rig


def _check_image(img, cam, where: str) -> np.ndarray:
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 2:
        raise InputError(where, "a 2-D uint8 grey image", describe(img))
    if img.shape != (cam.height, cam.width):
        raise InputError(where, f"shape ({cam.height}, {cam.width}) (camera height, width)", f"shape {img.shape}")
    return img


def write_euroc(folder, *, imu: ImuData, rig: Rig, frames: Iterable | None = None,
                imu_noise: ImuNoiseModel | None = None, ground_truth: GroundTruth | None = None,
                camera_rate_hz: float | None = None, imu_rate_hz: float | None = None,
                t0_ns: int = DEFAULT_T0_NS, overwrite: bool = False, png_compression: int = 1) -> Path:
    """Write an EuRoC ASL dataset under ``folder`` (``folder/mav0/...``); returns ``folder``.

    imu: samples, t s (any origin; written as ``t0_ns + t * 1e9`` ns).  rig: cameras with
    K (zero skew), width, height, T_imu_cam (= T_BS, the IMU is the body), dist and model
    (radtan: 4 or 5 coefficients; equidistant: 4), row_time.  frames: iterable of
    ``(t, images)`` with t s (same clock as imu; strictly increasing) and images one
    (height, width) uint8 array per camera, consumed lazily; None: no images nor
    data.csv.  imu_noise: :class:`ImuNoiseModel` (default all zero).  ground_truth:
    :class:`GroundTruth` (t s, same clock) written to state_groundtruth_estimate0.
    camera_rate_hz, imu_rate_hz: the yaml rate_hz (imu default: 1 / median interval).
    overwrite: replace an existing ``folder/mav0``.  png_compression: 0-9 (zlib level).

    The reader (:func:`visfm_gtsam.io.euroc.read_euroc`) returns times relative to the
    first IMU sample.
    """
    if not isinstance(imu, ImuData):
        raise InputError("imu", "an ImuData", describe(imu))
    rig = _check_rig(rig)
    if imu_noise is None:
        imu_noise = ImuNoiseModel(gyro_noise_density=0.0, gyro_random_walk=0.0, acc_noise_density=0.0,
                                  acc_random_walk=0.0)
    if not isinstance(imu_noise, ImuNoiseModel):
        raise InputError("imu_noise", "an ImuNoiseModel", describe(imu_noise))
    if ground_truth is not None and not isinstance(ground_truth, GroundTruth):
        raise InputError("ground_truth", "a GroundTruth or None", describe(ground_truth))
    if isinstance(t0_ns, bool) or not isinstance(t0_ns, (int, np.integer)) or t0_ns < 0:
        raise InputError("t0_ns", "a non-negative integer (ns)", describe(t0_ns))
    cam_rate = finite_scalar("camera_rate_hz", camera_rate_hz, positive=True, allow_none=True)
    imu_rate = finite_scalar("imu_rate_hz", imu_rate_hz, positive=True, allow_none=True)
    if imu_rate is None:
        imu_rate = float(1.0 / np.median(np.diff(imu.t)))
    if isinstance(png_compression, bool) or not isinstance(png_compression, (int, np.integer)) \
            or not 0 <= png_compression <= 9:
        raise InputError("png_compression", "an integer in [0, 9]", describe(png_compression))
    root = Path(folder)
    if root.exists() and not root.is_dir():
        raise InputError("folder", "a folder path", f"{str(root)!r} is a file")
    mav0 = root / "mav0"
    if mav0.exists():
        if not overwrite:
            raise InputError("folder", "a folder without mav0/ (or overwrite=True)", f"{str(mav0)!r} exists")
        shutil.rmtree(mav0)
    t0_ns = int(t0_ns)
    imu_ns = _ns(imu.t, t0_ns)
    if np.any(np.diff(imu_ns) <= 0):
        raise InputError("imu.t", "sample times at least 1 ns apart", "two samples in the same nanosecond")
    (mav0 / "imu0").mkdir(parents=True)
    (mav0 / "imu0" / "data.csv").write_text(_IMU_HEADER + "\n" + _rows(imu_ns, np.hstack([imu.gyro, imu.acc])))
    (mav0 / "imu0" / "sensor.yaml").write_text(_imu_yaml(imu_noise, imu_rate))
    if ground_truth is not None:
        gt = ground_truth
        gt_ns = _ns(gt.t, t0_ns)
        (mav0 / "state_groundtruth_estimate0").mkdir()
        vals = np.hstack([gt.p_w, gt.q_w, gt.v_w, gt.gyro_bias, gt.acc_bias])
        (mav0 / "state_groundtruth_estimate0" / "data.csv").write_text(_GT_HEADER + "\n" + _rows(gt_ns, vals))
    cam_dirs = []
    for i, cam in enumerate(rig.cameras):
        d = mav0 / f"cam{i}"
        d.mkdir()
        (d / "sensor.yaml").write_text(_camera_yaml(cam, i, cam_rate))
        cam_dirs.append(d)
    if frames is None:
        return root
    import cv2

    params = [int(cv2.IMWRITE_PNG_COMPRESSION), int(png_compression)]
    for d in cam_dirs:
        (d / "data").mkdir()
    stamps = []
    last = None
    for k, item in enumerate(frames):
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise InputError(f"frames[{k}]", "a pair (t, images)", describe(item))
        t, images = item
        t = finite_scalar(f"frames[{k}].t", t)
        ns = int(_ns(np.array([t]), t0_ns)[0])
        if last is not None and ns <= last:
            raise InputError(f"frames[{k}].t", f"a time after the previous frame ({last} ns)", f"{ns} ns")
        if not isinstance(images, (tuple, list)) or len(images) != len(rig):
            raise InputError(f"frames[{k}].images", f"{len(rig)} images (one per camera)", describe(images))
        for i, (img, cam) in enumerate(zip(images, rig.cameras)):
            img = _check_image(img, cam, f"frames[{k}].images[{i}]")
            if not cv2.imwrite(str(cam_dirs[i] / "data" / f"{ns}.png"), img, params):
                raise OSError(f"cv2.imwrite failed for {cam_dirs[i] / 'data' / f'{ns}.png'}")
        stamps.append(ns)
        last = ns
    for d in cam_dirs:
        (d / "data.csv").write_text("#timestamp [ns],filename\n" + "".join(f"{n},{n}.png\n" for n in stamps))
    return root

