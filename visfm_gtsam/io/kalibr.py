"""Reader of Kalibr calibration files: ``camchain-imucam.yaml`` and ``imu.yaml``.

``camchain-imucam.yaml`` (one block per camera, ``cam0``, ``cam1``, ...)::

    cam0:
      T_cam_imu: 4x4 nested list      maps IMU-frame points into the camera frame
      camera_model: pinhole           (the only supported projection)
      distortion_model: radtan        radtan (k1 k2 p1 p2), equidistant (k1 k2 k3 k4) or none
      distortion_coeffs: [...]
      intrinsics: [fu, fv, cu, cv]    px
      resolution: [width, height]     px
      rostopic: /cam0/image_raw       (optional)
      timeshift_cam_imu: 0.0          s, optional: t_imu = t_cam + timeshift_cam_imu
      cam_overlaps: [1]               (optional)
    cam1:
      T_cn_cnm1: 4x4                  (optional) cam0 -> cam1 points; cross-checked
      ...

Conventions:

1. ``T_cam_imu`` is Kalibr's transform of IMU-frame points into the camera
   frame, the inverse of this package's ``Camera.T_imu_cam`` (the pose of the
   camera in the IMU frame): ``T_imu_cam = inv(T_cam_imu)``.
2. ``radtan`` maps to ``Camera.model == "radtan"`` (OpenCV's k1 k2 p1 p2),
   ``equidistant`` to ``"equidistant"`` (OpenCV's fisheye model), ``none`` to
   ``"radtan"`` without coefficients.
3. ``timeshift_cam_imu`` is kept per camera; the bag reader
   (:mod:`visfm_gtsam.io.rosbag`) adds it to image header stamps to put them on
   the IMU clock.
4. ``T_cn_cnm1`` (cam n-1 to cam n) must equal ``T_cn_imu @ inv(T_cnm1_imu)``
   within ``chain_tol`` (max abs difference of the matrix entries).

``imu.yaml`` holds ``imu0`` (or the same keys at the top level):
accelerometer_noise_density, accelerometer_random_walk, gyroscope_noise_density,
gyroscope_random_walk, update_rate (Hz, optional), rostopic (optional).

Every problem with a file raises :class:`DataFormatError` naming the file and the
key, e.g. ``".../camchain-imucam.yaml: cam1.T_cam_imu"``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import finite_scalar
from ..errors import InputError
from ..types import Camera, Rig
from ._common import as_path, data_error, find_file, load_yaml, yaml_matrix, yaml_number, yaml_numbers
from ..imu_noise import ImuNoiseModel

__all__ = ["KalibrCameras", "KalibrImu", "read_kalibr_camchain", "write_kalibr_camchain", "read_kalibr_imu",
           "write_kalibr_imu", "CAMERA_MODELS_KALIBR", "DISTORTION_MODELS_KALIBR"]

#: Kalibr ``camera_model`` values this reader accepts.
CAMERA_MODELS_KALIBR = ("pinhole",)
#: Kalibr ``distortion_model`` -> (``Camera.model``, number of coefficients; 0 = none).
DISTORTION_MODELS_KALIBR = {"radtan": ("radtan", 4), "equidistant": ("equidistant", 4), "none": ("radtan", 0)}

_CAM_KEY = re.compile(r"^cam(\d+)$")
_IMU_KEYS = (("acc_noise_density", "accelerometer_noise_density"), ("acc_random_walk", "accelerometer_random_walk"),
             ("gyro_noise_density", "gyroscope_noise_density"), ("gyro_random_walk", "gyroscope_random_walk"))


@dataclass(frozen=True, eq=False)
class KalibrCameras:
    """Cameras of a Kalibr camchain.

    rig: :class:`Rig` in file order (cam0, cam1, ...), ``T_imu_cam = inv(T_cam_imu)``.
    names: ("cam0", "cam1", ...).  topics: each camera's ``rostopic`` (None if absent).
    timeshift: each camera's ``timeshift_cam_imu``, s (t_imu = t_cam + timeshift; 0 if absent).
    overlaps: each camera's ``cam_overlaps`` (indices of cameras it overlaps; empty if absent).
    path: the file read.
    """

    rig: Rig
    names: tuple
    topics: tuple
    timeshift: tuple
    overlaps: tuple
    path: Path

    def __len__(self) -> int:
        return len(self.rig)


@dataclass(frozen=True, eq=False)
class KalibrImu:
    """Contents of a Kalibr ``imu.yaml``: noise model, topic (None if absent) and the file."""

    noise: ImuNoiseModel
    topic: str | None
    path: Path


def _block_error(path, key: str, exc: InputError):
    """A DataFormatError of ``key`` from a yaml helper's error on a sub-mapping."""
    head = f"{path}: "
    sub = exc.field[len(head):] if exc.field.startswith(head) else exc.field
    return data_error(path, f"{key}.{sub}", exc.expected, exc.actual, getattr(exc, "hint", ""))


def _check_rigid(path, key: str, T: np.ndarray) -> None:
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > 1e-6 or det <= 0:
        raise data_error(path, key, "a rigid transform (orthonormal rotation with det +1, within 1e-6)",
                         f"|R^T R - I| = {err:.2e}, det = {det:.6f}")
    if np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 1e-9:
        raise data_error(path, key, "last row [0, 0, 0, 1]", f"{T[3].tolist()}")


def _inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (R^T, -R^T p)."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _topic(path, key: str, block: dict):
    """``block["rostopic"]`` (None if absent); ``key``: its name in messages."""
    v = block.get("rostopic")
    if v is None:
        return None
    if not isinstance(v, str) or not v.strip():
        raise data_error(path, key, "a topic name (string)", repr(v)[:80])
    return v.strip()


def _read_camera(path: Path, key: str, block: dict):
    """One ``camN`` block -> (Camera, T_cam_imu, topic, timeshift, overlaps)."""
    if not isinstance(block, dict):
        raise data_error(path, key, "a mapping of camera parameters", type(block).__name__)
    try:
        T_cam_imu = yaml_matrix(path, block, "T_cam_imu", 4, 4)
        fu, fv, cu, cv = yaml_numbers(path, block, "intrinsics", (4,))
        res = yaml_numbers(path, block, "resolution", (2,))
        shift = yaml_number(path, block, "timeshift_cam_imu", required=False, default=0.0)
        line_delay = yaml_number(path, block, "line_delay", required=False, default=0.0)
    except InputError as exc:
        raise _block_error(path, key, exc) from None
    _check_rigid(path, f"{key}.T_cam_imu", T_cam_imu)
    model = block.get("camera_model", "pinhole")
    if model not in CAMERA_MODELS_KALIBR:
        raise data_error(path, f"{key}.camera_model", f"one of {list(CAMERA_MODELS_KALIBR)} (the supported models)",
                         repr(model)[:80])
    if fu <= 0 or fv <= 0:
        raise data_error(path, f"{key}.intrinsics", "positive focal lengths fu, fv (pixels)", f"{fu}, {fv}")
    if np.any(res <= 0) or np.any(res != np.round(res)):
        raise data_error(path, f"{key}.resolution", "two positive integers [width, height]", f"{res.tolist()}")
    dmodel = block.get("distortion_model", "none")
    if not isinstance(dmodel, str) or dmodel.lower() not in DISTORTION_MODELS_KALIBR:
        raise data_error(path, f"{key}.distortion_model", f"one of {list(DISTORTION_MODELS_KALIBR)}",
                         repr(dmodel)[:80])
    cam_model, n_coef = DISTORTION_MODELS_KALIBR[dmodel.lower()]
    dist = None
    if n_coef:
        try:
            dist = yaml_numbers(path, block, "distortion_coeffs", (n_coef,))
        except InputError as exc:
            raise _block_error(path, key, exc) from None
    overlaps = block.get("cam_overlaps", [])
    if overlaps is None:
        overlaps = []
    if not isinstance(overlaps, list) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0
                                                 for i in overlaps):
        raise data_error(path, f"{key}.cam_overlaps", "a list of camera indices (non-negative integers)",
                         repr(overlaps)[:80])
    K = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    try:
        if line_delay < 0:
            raise InputError(f"{key}.line_delay", "a non-negative rolling-shutter readout time per row (s)",
                             repr(line_delay))
        cam = Camera(_inverse(T_cam_imu), K=K, dist=dist, width=int(res[0]), height=int(res[1]), model=cam_model,
                     row_time=line_delay)
    except InputError as exc:  # pragma: no cover - the checks above cover Camera's contract
        raise data_error(path, key, exc.expected, exc.actual) from None
    return cam, T_cam_imu, _topic(path, f"{key}.rostopic", block), float(shift), tuple(overlaps)


def read_kalibr_camchain(path, *, chain_tol: float | None = 1e-6) -> KalibrCameras:
    """Read a Kalibr ``camchain-imucam.yaml`` (or ``camchain.yaml`` with T_cam_imu blocks).

    chain_tol: largest accepted max-abs difference between a camera's ``T_cn_cnm1``
    and the one implied by the ``T_cam_imu`` of it and its predecessor (rotation
    entries and metres alike); None skips the check.

    Raises :class:`DataFormatError` naming the file and key for: no ``camN`` block,
    camera indices not 0..C-1, missing keys, wrong sizes or non-finite numbers,
    non-rigid transforms, an unsupported ``camera_model`` or ``distortion_model``
    (the message lists the supported), non-positive focal lengths or resolution,
    bad ``rostopic`` / ``cam_overlaps``, an inconsistent ``T_cn_cnm1``.
    """
    chain_tol = finite_scalar("chain_tol", chain_tol, nonneg=True, allow_none=True)
    path = find_file(as_path(path), gz=False)
    y = load_yaml(path)
    found = {}
    for k in y:
        m = _CAM_KEY.match(str(k))
        if m:
            found[int(m.group(1))] = str(k)
    if not found:
        raise data_error(path, "cam0", "camera blocks cam0, cam1, ... (a Kalibr camchain)",
                         f"none (keys: {sorted(map(str, y))[:10]})")
    if sorted(found) != list(range(len(found))):
        raise data_error(path, "cameras", f"consecutive blocks cam0..cam{len(found) - 1}",
                         f"{[found[i] for i in sorted(found)]}")
    cams, names, topics, shifts, overlaps, T_c_i = [], [], [], [], [], []
    for i in range(len(found)):
        key = found[i]
        cam, T, topic, shift, ov = _read_camera(path, key, y[key])
        bad = [j for j in ov if j >= len(found) or j == i]
        if bad:
            raise data_error(path, f"{key}.cam_overlaps", f"indices of other cameras (0..{len(found) - 1}, not {i})",
                             f"{list(ov)}")
        if "T_cn_cnm1" in y[key]:
            try:
                T_chain = yaml_matrix(path, y[key], "T_cn_cnm1", 4, 4)
            except InputError as exc:
                raise _block_error(path, key, exc) from None
            _check_rigid(path, f"{key}.T_cn_cnm1", T_chain)
            if i == 0:
                pass  # Kalibr writes no T_cn_cnm1 for cam0; an extra one has no predecessor to check
            elif chain_tol is not None:
                implied = T @ _inverse(T_c_i[i - 1])
                err = float(np.abs(implied - T_chain).max())
                if err > chain_tol:
                    raise data_error(path, f"{key}.T_cn_cnm1",
                                     f"{key}.T_cam_imu @ inv({found[i - 1]}.T_cam_imu) within {chain_tol:g}",
                                     f"a max abs difference of {err:.3g}",
                                     "the file mixes calibrations; pass chain_tol=None to skip the check")
        cams.append(cam)
        names.append(key)
        topics.append(topic)
        shifts.append(shift)
        overlaps.append(ov)
        T_c_i.append(T)
    return KalibrCameras(rig=Rig(tuple(cams)), names=tuple(names), topics=tuple(topics), timeshift=tuple(shifts),
                         overlaps=tuple(overlaps), path=path)


def read_kalibr_imu(path) -> KalibrImu:
    """Read a Kalibr ``imu.yaml``: the ``imu0`` block, or the same keys at the top level.

    Noise densities and random walks must be non-negative; update_rate (Hz) is
    optional and positive; rostopic optional.
    """
    path = find_file(as_path(path), gz=False)
    y = load_yaml(path)
    prefix = ""
    if "imu0" in y:
        block = y["imu0"]
        prefix = "imu0."
        if not isinstance(block, dict):
            raise data_error(path, "imu0", "a mapping of IMU parameters", type(block).__name__)
    else:
        block = y
    vals = {}
    try:
        for name, key in _IMU_KEYS:
            vals[name] = yaml_number(path, block, key)
        rate = yaml_number(path, block, "update_rate", required=False, positive=True)
    except InputError as exc:
        if not prefix:
            raise
        raise _block_error(path, "imu0", exc) from None
    for name, key in _IMU_KEYS:
        if vals[name] < 0:
            raise data_error(path, prefix + key, "a non-negative noise parameter", repr(vals[name]))
    topic = _topic(path, prefix + "rostopic", block)
    return KalibrImu(noise=ImuNoiseModel(rate_hz=rate, source="calibration", path=str(path), **vals), topic=topic,
                     path=path)


def write_kalibr_camchain(path, rig: Rig, *, topics=None, timeshift=None) -> Path:
    """Write ``rig`` as a Kalibr ``camchain-imucam.yaml`` (readable by :func:`read_kalibr_camchain`).

    Per camera: ``T_cam_imu`` = inverse of ``Camera.T_imu_cam``, pinhole ``intrinsics``,
    ``distortion_model`` radtan / equidistant / none with ``distortion_coeffs``, ``resolution``,
    ``rostopic`` (``topics[i]``, default ``/cam<i>/image_raw``), ``timeshift_cam_imu``
    (``timeshift[i]`` s, default 0), ``cam_overlaps`` (every other camera), ``line_delay`` (the
    rolling-shutter ``row_time``, only when > 0), and ``T_cn_cnm1`` for cameras after the first.
    Cameras need K and a size.  Returns the path.
    """
    import yaml

    from .._checks import describe
    from ._common import as_path

    path = as_path(path)
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    n = len(rig)
    topics = [f"/cam{i}/image_raw" for i in range(n)] if topics is None else list(topics)
    timeshift = [0.0] * n if timeshift is None else [float(x) for x in timeshift]
    if len(topics) != n or len(timeshift) != n:
        raise InputError("topics/timeshift", f"one entry per camera ({n})", f"{len(topics)} / {len(timeshift)}")
    out = {}
    prev = None
    for i, cam in enumerate(rig.cameras):
        if cam.K is None or cam.width is None or cam.height is None:
            raise InputError(f"rig.cameras[{i}]", "intrinsics K and the image size", "missing")
        T_cam_imu = _inverse(cam.T_imu_cam)
        if cam.dist is None or not np.any(cam.dist):
            dmodel, coeffs = "none", []
        elif cam.model == "equidistant":
            dmodel, coeffs = "equidistant", [float(x) for x in cam.dist[:4]]
        else:
            if cam.dist.shape[0] > 4 and np.any(cam.dist[4:] != 0):
                raise InputError(f"rig.cameras[{i}].dist", "4 radtan coefficients (Kalibr's radtan has no k3)",
                                 f"{cam.dist.shape[0]} with non-zero higher terms")
            dmodel, coeffs = "radtan", [float(x) for x in cam.dist[:4]]
        block = {
            "T_cam_imu": [[float(x) for x in row] for row in T_cam_imu],
            "cam_overlaps": [j for j in range(n) if j != i],
            "camera_model": "pinhole",
            "distortion_coeffs": coeffs,
            "distortion_model": dmodel,
            "intrinsics": [float(cam.K[0, 0]), float(cam.K[1, 1]), float(cam.K[0, 2]), float(cam.K[1, 2])],
            "resolution": [int(cam.width), int(cam.height)],
            "rostopic": str(topics[i]),
            "timeshift_cam_imu": timeshift[i],
        }
        if cam.row_time > 0:
            block["line_delay"] = float(cam.row_time)
        if prev is not None:
            block["T_cn_cnm1"] = [[float(x) for x in row] for row in T_cam_imu @ _inverse(prev)]
        prev = T_cam_imu
        out[f"cam{i}"] = block
    path.write_text(yaml.safe_dump(out, sort_keys=False), encoding="utf-8")
    return path


def write_kalibr_imu(path, noise: ImuNoiseModel, *, topic: str = "/imu0") -> Path:
    """Write a Kalibr ``imu.yaml`` (``imu0`` block: noise densities, random walks, update_rate, rostopic)."""
    import yaml

    from .._checks import describe
    from ._common import as_path

    path = as_path(path)
    if not isinstance(noise, ImuNoiseModel):
        raise InputError("noise", "an ImuNoiseModel", describe(noise))
    block = {"accelerometer_noise_density": float(noise.acc_noise_density),
             "accelerometer_random_walk": float(noise.acc_random_walk),
             "gyroscope_noise_density": float(noise.gyro_noise_density),
             "gyroscope_random_walk": float(noise.gyro_random_walk),
             "rostopic": str(topic)}
    if noise.rate_hz is not None:
        block["update_rate"] = float(noise.rate_hz)
    path.write_text(yaml.safe_dump({"imu0": block}, sort_keys=False), encoding="utf-8")
    return path
