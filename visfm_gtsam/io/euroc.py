"""Reader of EuRoC MAV datasets in the ASL folder layout.

::

    mav0/imu0/data.csv                      timestamp [ns], w_RS_S_x/y/z [rad/s], a_RS_S_x/y/z [m/s^2]
    mav0/imu0/sensor.yaml                   noise densities, random walks, rate_hz, T_BS
    mav0/cam0/sensor.yaml  (cam1, ...)      T_BS, intrinsics fu fv cu cv, distortion, resolution, rate_hz
    mav0/cam0/data.csv     (optional)       timestamp [ns], filename: image times
    mav0/state_groundtruth_estimate0/data.csv  (optional)  timestamp, p_RS_R, q_RS (w x y z),
                                            v_RS_R, b_w_RS_S, b_a_RS_S

Every ``data.csv`` may also be gzip-compressed as ``data.csv.gz``.

Frames and conventions:

* ``T_BS`` (4x4, row-major) is the pose of the sensor in the body frame.  The
  cameras' ``T_imu_cam`` are ``inv(T_BS_imu) @ T_BS_cam`` (EuRoC: imu0 is the
  body, ``T_BS_imu = I``).
* Ground truth is the pose of the body (= IMU) frame in the world (z up), its
  velocity in the world and the IMU biases, sign ``corrected = measured - bias``
  (see :mod:`.groundtruth`).
* Times are seconds relative to the first IMU sample; ``t0_abs`` (s) and
  ``t0_ns`` (ns) are that sample's dataset clock.  Differences are taken on the
  integer nanoseconds, so no precision is lost.
* ``sensor.yaml`` files start with the OpenCV directive ``%YAML:1.0``, which
  is stripped before parsing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataFormatError, InputError
from ..imu_noise import ImuNoiseModel
from ..types import Camera, ImuData, Rig
from ._common import (as_path, check_imu, check_increasing, data_error, find_file, load_yaml, parse_table,
                      yaml_matrix, yaml_number, yaml_numbers)
from .groundtruth import GroundTruth

__all__ = ["ImuNoiseParams", "EurocData", "read_euroc", "read_euroc_imu_yaml", "read_euroc_camera_yaml",
           "resolve_mav0", "check_time_base"]

IMU_COLUMNS = ("timestamp", "w_RS_S_x", "w_RS_S_y", "w_RS_S_z", "a_RS_S_x", "a_RS_S_y", "a_RS_S_z")
GT_COLUMNS = ("timestamp", "p_RS_R_x", "p_RS_R_y", "p_RS_R_z", "q_RS_w", "q_RS_x", "q_RS_y", "q_RS_z",
              "v_RS_R_x", "v_RS_R_y", "v_RS_R_z", "b_w_RS_S_x", "b_w_RS_S_y", "b_w_RS_S_z",
              "b_a_RS_S_x", "b_a_RS_S_y", "b_a_RS_S_z")
CAM_COLUMNS = ("timestamp",)
_RADTAN = ("radial-tangential", "radtan", "plumb_bob")
_EQUIDISTANT = ("equidistant",)
_NO_DISTORTION = ("none",)
_GT_FOLDER = "state_groundtruth_estimate0"
_NOISE_KEYS = (("gyro_noise_density", "gyroscope_noise_density"), ("gyro_random_walk", "gyroscope_random_walk"),
               ("acc_noise_density", "accelerometer_noise_density"),
               ("acc_random_walk", "accelerometer_random_walk"))


#: The former name of :class:`visfm_gtsam.imu_noise.ImuNoiseModel` (the one IMU noise type).
ImuNoiseParams = ImuNoiseModel


@dataclass(frozen=True, eq=False)
class EurocData:
    """Contents of an EuRoC ASL folder.

    path: the ``mav0`` folder.  imu: samples, t in s from the first sample.
    imu_noise: :class:`ImuNoiseModel` of ``imu0/sensor.yaml`` (source "calibration").  T_body_imu
    (4, 4): ``T_BS`` of imu0.  rig: the cameras present (cam0, cam1, ...) with
    K, OpenCV distortion (k1, k2, p1, p2), width, height and T_imu_cam; None
    when there is no camera folder.  camera_names: ("cam0", "cam1", ...).
    camera_rates: rate_hz of each camera (None if not given).  camera_times:
    per camera the image times (s, same clock) from its ``data.csv``, or None
    when that file is absent.  ground_truth: :class:`GroundTruth` or None.
    t0_abs (s) / t0_ns (ns): dataset clock of t = 0.
    """

    path: Path
    imu: ImuData
    imu_noise: ImuNoiseModel
    T_body_imu: np.ndarray
    rig: Rig | None
    camera_names: tuple
    camera_rates: tuple
    camera_times: tuple
    ground_truth: GroundTruth | None
    t0_abs: float
    t0_ns: int

    @property
    def duration(self) -> float:
        """Time spanned by the IMU, s."""
        return float(self.imu.t[-1] - self.imu.t[0])


def resolve_mav0(folder) -> Path:
    """The ``mav0`` folder of an ASL dataset given it or its parent."""
    p = as_path(folder)
    if not p.exists():
        raise data_error(p, "folder", "an existing EuRoC ASL folder", "no such file or directory")
    if not p.is_dir():
        raise data_error(p, "folder", "a folder (EuRoC ASL layout)", "a file")
    if (p / "mav0").is_dir():
        return p / "mav0"
    if (p / "imu0").is_dir():
        return p
    raise data_error(p, "mav0", "an EuRoC ASL folder: it or its 'mav0' subfolder holds imu0/",
                     f"contents {sorted(x.name for x in p.iterdir())[:10]}")


def _check_rigid(path, key: str, T: np.ndarray) -> None:
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-6 or np.linalg.det(R) <= 0:
        raise data_error(path, key, "a rigid transform (orthonormal rotation with det +1, within 1e-6)",
                         f"|R^T R - I| = {err:.2e}, det = {np.linalg.det(R):.6f}")
    if np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 1e-9:
        raise data_error(path, key, "last row [0, 0, 0, 1]", f"{T[3].tolist()}")


def read_euroc_imu_yaml(path) -> tuple:
    """``imu0/sensor.yaml`` (or a Kalibr imu yaml) -> (ImuNoiseModel, T_BS (4, 4)).

    Required keys: gyroscope_noise_density, gyroscope_random_walk,
    accelerometer_noise_density, accelerometer_random_walk.  Optional: rate_hz
    (or Kalibr's update_rate), T_BS (identity when absent).
    """
    path = find_file(as_path(path), gz=False)
    y = load_yaml(path)
    vals = {}
    for name, key in _NOISE_KEYS:
        vals[name] = yaml_number(path, y, key)
        if vals[name] < 0:
            raise data_error(path, key, "a non-negative noise parameter", repr(vals[name]))
    rate_key = "rate_hz" if "rate_hz" in y else "update_rate"
    rate = yaml_number(path, y, rate_key, required=False, positive=True)
    T = yaml_matrix(path, y, "T_BS", 4, 4, required=False)
    if T is None:
        T = np.eye(4)
    _check_rigid(path, "T_BS", T)
    return ImuNoiseModel(rate_hz=rate, source="calibration", path=str(path), **vals), T


def read_euroc_camera_yaml(path) -> tuple:
    """``camN/sensor.yaml`` -> (Camera with T_imu_cam = T_BS, rate_hz or None).

    Required keys: T_BS (4x4), intrinsics [fu, fv, cu, cv] px, resolution
    [width, height] px.  camera_model must be pinhole (default); distortion_model
    radial-tangential (also radtan / plumb_bob; 4 or 5 OpenCV coefficients
    k1 k2 p1 p2 [k3]), equidistant (4 coefficients k1..k4, OpenCV's fisheye
    model -> Camera(model="equidistant")) or none.  Optional (not in EuRoC):
    row_time, the rolling-shutter readout time per image row, s (default 0).
    """
    path = find_file(as_path(path), gz=False)
    y = load_yaml(path)
    T = yaml_matrix(path, y, "T_BS", 4, 4)
    _check_rigid(path, "T_BS", T)
    model = y.get("camera_model", "pinhole")
    if model != "pinhole":
        raise data_error(path, "camera_model", "'pinhole'", repr(model))
    fu, fv, cu, cv = yaml_numbers(path, y, "intrinsics", (4,))
    if fu <= 0 or fv <= 0:
        raise data_error(path, "intrinsics", "positive focal lengths fu, fv (pixels)", f"{fu}, {fv}")
    res = yaml_numbers(path, y, "resolution", (2,))
    if np.any(res <= 0) or np.any(res != np.round(res)):
        raise data_error(path, "resolution", "two positive integers [width, height]", f"{res.tolist()}")
    dmodel = y.get("distortion_model", "none" if "distortion_coefficients" not in y else "radial-tangential")
    if not isinstance(dmodel, str) or dmodel.lower() not in _RADTAN + _EQUIDISTANT + _NO_DISTORTION:
        raise data_error(path, "distortion_model", f"one of {list(_RADTAN + _EQUIDISTANT + _NO_DISTORTION)}",
                         repr(dmodel))
    dist = None
    lens = "radtan"
    if dmodel.lower() in _RADTAN:
        dist = yaml_numbers(path, y, "distortion_coefficients", (4, 5))
    elif dmodel.lower() in _EQUIDISTANT:
        dist = yaml_numbers(path, y, "distortion_coefficients", (4,))
        lens = "equidistant"
    rate = yaml_number(path, y, "rate_hz", required=False, positive=True)
    row_time = yaml_number(path, y, "row_time", required=False, default=0.0)
    if row_time < 0:
        raise data_error(path, "row_time", "a non-negative readout time per row (s)", repr(row_time))
    K = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    try:
        cam = Camera(T, K=K, dist=dist, width=int(res[0]), height=int(res[1]), row_time=row_time, model=lens)
    except InputError as exc:  # pragma: no cover - the checks above cover Camera's contract
        raise data_error(path, exc.field, exc.expected, exc.actual) from None
    return cam, rate


def _timestamps(table, column: str = "timestamp") -> np.ndarray:
    ns = table.ints(column, what="integer nanoseconds")
    check_increasing(table.path, table.names[table.index([column])[0]], ns, table.lines)
    return ns


_UNITS = (("microseconds", 1e3), ("milliseconds", 1e6), ("seconds", 1e9))


def check_time_base(cam_ns: tuple, imu_ns: tuple, cam_where: str, imu_where: str) -> None:
    """Camera stamps against IMU stamps, before any work: their ranges must overlap.

    cam_ns, imu_ns: (first, last) stamps as read, in what should be nanoseconds; cam_where /
    imu_where: the file (or bag topic) each came from.  Ranges that do not overlap raise one
    DataFormatError naming both sources and both ranges; when the ratio of the two is about 1e3,
    1e6 or 1e9 it names the likely unit (microseconds, milliseconds, seconds instead of ns).
    """
    c0, c1 = int(cam_ns[0]), int(cam_ns[1])
    i0, i1 = int(imu_ns[0]), int(imu_ns[1])
    if c0 <= i1 and c1 >= i0:
        return
    hint = "the camera and IMU clocks do not overlap"
    cm, im = 0.5 * (c0 + c1), 0.5 * (i0 + i1)
    if cm > 0 and im > 0:
        r = float(np.log10(im / cm))
        for unit, f in _UNITS:
            e = np.log10(f)
            if abs(r - e) < 0.5:
                hint = f"the camera stamps look like {unit}, not nanoseconds (x {f:.0e} puts them in the IMU's range)"
            elif abs(r + e) < 0.5:
                hint = f"the IMU stamps look like {unit}, not nanoseconds (the camera's are {f:.0e} times larger)"
    raise DataFormatError(f"{cam_where}: timestamp", f"camera stamps overlapping the IMU's ({imu_where}: "
                          f"{i0} .. {i1} ns, {(i1 - i0) / 1e9:.1f} s)", f"{c0} .. {c1}", hint)


def _read_imu(path: Path, max_gap):
    tab = parse_table(path, delimiter=",", default_names=IMU_COLUMNS, min_rows=2)
    ns = _timestamps(tab)
    vals = tab.floats(IMU_COLUMNS[1:])
    t_name = tab.names[tab.index(["timestamp"])[0]]
    a_name = tab.names[tab.index(["a_RS_S_x"])[0]]
    try:
        check_imu(path, ns - ns[0], vals[:, 3:6], tab.lines, t_name, a_name, max_gap=max_gap, t_scale=1e-9)
    except DataFormatError as exc:
        if "gap" not in exc.expected:
            raise
        raise DataFormatError(exc.field, exc.expected, exc.actual,
                              "pass --max-imu-gap S (load_recording(max_imu_gap=S)) to accept it") from None
    return ns, vals


def _read_gt(path: Path, ns0: int) -> GroundTruth:
    tab = parse_table(path, delimiter=",", default_names=GT_COLUMNS, min_rows=2)
    ns = _timestamps(tab)
    v = tab.floats(GT_COLUMNS[1:])
    q = v[:, 3:7]
    qn = np.linalg.norm(q, axis=1)
    bad = np.abs(qn - 1.0) > 1e-2
    if np.any(bad):
        i = int(np.argmax(bad))
        raise data_error(path, "columns q_RS_w, q_RS_x, q_RS_y, q_RS_z",
                         "unit quaternions w, x, y, z (|q| = 1 within 1e-2)",
                         f"|q| = {qn[i]:.6g} at line {tab.lines[i]}")
    q = q / qn[:, None]
    return GroundTruth(t=(ns - ns0) / 1e9, p_w=v[:, 0:3], q_w=q, v_w=v[:, 7:10], gyro_bias=v[:, 10:13],
                       acc_bias=v[:, 13:16])


def _camera_folders(mav0: Path, cameras=None) -> list:
    found = {}
    for p in mav0.iterdir():
        if p.is_dir() and p.name.startswith("cam") and p.name[3:].isdigit():
            found[int(p.name[3:])] = p
    if cameras is None:
        return [found[i] for i in sorted(found)]
    missing = [i for i in cameras if i not in found]
    if missing:
        raise InputError("--cameras", f"indices of the camera folders of {mav0} ({sorted(found)})",
                         f"{list(cameras)} (no cam{missing[0]})")
    return [found[i] for i in cameras]


def read_euroc(folder, *, max_imu_gap: float | None = None, cameras=None) -> EurocData:
    """Read an EuRoC ASL dataset (the folder holding ``mav0`` or ``mav0`` itself).

    max_imu_gap: largest accepted interval between IMU samples, s (None: 10x
    the median interval).  cameras: indices N of the ``camN`` folders to read, in
    rig order (None: every camera folder); the others are not opened.

    Raises :class:`DataFormatError` naming the file and the column, key or line
    for: a missing folder or file (imu0/data.csv, imu0/sensor.yaml, a camera
    folder without sensor.yaml), missing columns or keys, non-numeric or
    non-finite cells, non-increasing or duplicate timestamps, IMU gaps, an
    accelerometer not in m/s^2 (e.g. in g), malformed YAML, matrices or lists
    of the wrong size, non-rigid T_BS, non-unit ground-truth quaternions.
    """
    mav0 = resolve_mav0(folder)
    imu_csv = find_file(mav0 / "imu0" / "data.csv")
    ns, vals = _read_imu(imu_csv, max_imu_gap)
    ns0 = int(ns[0])
    imu = ImuData((ns - ns0) / 1e9, vals[:, 0:3], vals[:, 3:6])
    noise, T_b_imu = read_euroc_imu_yaml(mav0 / "imu0" / "sensor.yaml")
    T_imu_b = np.eye(4)
    T_imu_b[:3, :3] = T_b_imu[:3, :3].T
    T_imu_b[:3, 3] = -T_b_imu[:3, :3].T @ T_b_imu[:3, 3]

    cams, names, rates, times = [], [], [], []
    folders = _camera_folders(mav0, cameras)
    if cameras is None:
        bare = [f for f in folders if not (f / "sensor.yaml").is_file()]
        if bare:
            ok = [f.name[3:] for f in folders if f not in bare]
            hint = (f"use --cameras {','.join(ok)} (load_recording(cameras=({', '.join(ok)},))) to read only "
                    "the others" if ok else "")
            raise data_error(bare[0] / "sensor.yaml", "file", "a camera calibration in every camera folder",
                             "no such file" + (" (the folder is empty)" if not any(bare[0].iterdir()) else ""), hint)
    for folder_c in folders:
        cam, rate = read_euroc_camera_yaml(folder_c / "sensor.yaml")
        T = T_imu_b @ cam.T_imu_cam
        cams.append(Camera(T, K=cam.K, dist=cam.dist, width=cam.width, height=cam.height, row_time=cam.row_time,
                           model=cam.model))
        names.append(folder_c.name)
        rates.append(rate)
        csv = folder_c / "data.csv"
        if csv.is_file() or csv.with_name("data.csv.gz").is_file():
            tab = parse_table(find_file(csv), delimiter=",", default_names=("timestamp", "filename"))
            tc = (_timestamps(tab) - ns0) / 1e9
            tc.setflags(write=False)
            times.append(tc)
        else:
            times.append(None)
    rig = Rig(tuple(cams)) if cams else None

    gt = None
    gt_csv = mav0 / _GT_FOLDER / "data.csv"
    if gt_csv.is_file() or gt_csv.with_name("data.csv.gz").is_file():
        if np.abs(T_b_imu - np.eye(4)).max() > 1e-9:
            raise data_error(mav0 / "imu0" / "sensor.yaml", "T_BS",
                             "identity when ground truth is present (it is the pose of the body = IMU frame)",
                             f"{T_b_imu.tolist()}")
        gt = _read_gt(find_file(gt_csv), ns0)
    return EurocData(path=mav0, imu=imu, imu_noise=noise, T_body_imu=T_b_imu, rig=rig, camera_names=tuple(names),
                     camera_rates=tuple(rates), camera_times=tuple(times), ground_truth=gt, t0_abs=ns0 / 1e9,
                     t0_ns=ns0)
