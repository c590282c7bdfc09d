"""Reader of the processed EqVIO CSV shipped with the gtsam wheel.

``eqvio_processed_30s.csv`` (``gtsam.findExampleDataFile``) holds the first
30 s of EuRoC V1_01_easy: 200 Hz IMU and 20 Hz feature tracks of the left
camera, in one CSV with the header
``row_type,t_abs,t_rel,seq,frame_idx,landmark_id,gx,gy,gz,ax,ay,az,bgx,bgy,bgz,bax,bay,baz,u_norm,v_norm,key,value``:

* ``meta`` rows: ``key``/``value`` pairs (camera_fx/fy/cx/cy in pixels;
  ``T_ci_tx..tz`` m and ``T_ci_qw..qz``: pose of the camera in the IMU frame,
  like EuRoC's ``T_BS``; ``t0_abs``: dataset clock of the first row, s; ...).
* ``imu`` rows: gyro ``gx gy gz`` rad/s and specific force ``ax ay az`` m/s^2 in
  the IMU frame (the ``b*`` columns are zeros and ignored).
* ``vision_feature`` rows: ``frame_idx``, ``landmark_id`` and ``u_norm v_norm``,
  *undistorted* normalized image coordinates (x/z, y/z).

Times are the ``t_rel`` column: seconds from the start of the data (t = 0 at
the first row); ``t0_abs + t`` is the dataset clock.

The same format carries the tracks of the package's front end
(:func:`write_eqvio`, ``visfm track``), extended where the original has no
room for it: an optional ``cam`` column (camera index, default 0), an optional
``t_obs`` column (each observation's exposure time for a rolling shutter;
default the frame time ``t_rel``), and per-camera meta keys for cameras
c >= 1 written ``cam<c>.<key>`` (``cam1.camera_fx``, ``cam1.T_ci_tx``, ...),
with ``n_cameras`` and ``camera_row_time`` (``cam<c>.camera_row_time``).
"""

from __future__ import annotations

import importlib.util
import types as _pytypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import describe
from ..errors import InputError
from ..lie import quat_to_rot, rot_to_quat
from ..types import MAX_NORMALIZED_COORD, Camera, Frame, ImuData, Observations, Rig
from ._common import as_path, check_imu, check_increasing, data_error, find_file, parse_table, write_text_file

__all__ = ["EqvioData", "read_eqvio", "write_eqvio", "default_eqvio_path", "EQVIO_FILENAME"]

EQVIO_FILENAME = "eqvio_processed_30s.csv"

#: image size of the EuRoC cameras, used when the meta rows do not give one
DEFAULT_SIZE = (752, 480)

_COLUMNS = ("row_type", "t_abs", "t_rel", "frame_idx", "landmark_id", "gx", "gy", "gz", "ax", "ay", "az",
            "u_norm", "v_norm", "key", "value")
_META_INTRINSICS = ("camera_fx", "camera_fy", "camera_cx", "camera_cy")
_META_EXTRINSIC = ("T_ci_tx", "T_ci_ty", "T_ci_tz", "T_ci_qw", "T_ci_qx", "T_ci_qy", "T_ci_qz")


@dataclass(frozen=True, eq=False)
class EqvioData:
    """Contents of a processed EqVIO file.

    imu: 200 Hz samples, t in s from the data start.  obs: the
    observations, frame_t = frame time (s, same clock), t = exposure time
    (the frame time unless the file has ``t_obs``), cam (0 unless the file
    has ``cam``), xy undistorted normalized coordinates, point_id = landmark id.  frame_index (N,): the
    ``frame_idx`` of each observation; frame_times (F,): times of the frames
    that have observations, in frame-index order, s.  rig: one pinhole camera (K from the
    meta rows, no distortion because the coordinates are already undistorted,
    T_imu_cam from ``T_ci_*``).  t0_abs: dataset clock of t = 0, s.  meta:
    read-only mapping of the raw meta key/value strings.  path: the file read.
    """

    imu: ImuData
    obs: Observations
    rig: Rig
    frame_index: np.ndarray
    frame_times: np.ndarray
    t0_abs: float
    meta: _pytypes.MappingProxyType
    path: Path

    @property
    def duration(self) -> float:
        """Time spanned by the IMU, s."""
        return float(self.imu.t[-1] - self.imu.t[0])


def default_eqvio_path() -> Path:
    """Location of ``eqvio_processed_30s.csv`` inside the installed gtsam wheel.

    Looks in the wheel's ``Data`` folder without importing gtsam; falls back to
    ``gtsam.findExampleDataFile``.
    """
    spec = importlib.util.find_spec("gtsam")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            p = Path(loc) / "Data" / EQVIO_FILENAME
            if p.is_file():
                return p
    try:
        import gtsam  # only for the example-data lookup
        return Path(gtsam.findExampleDataFile(EQVIO_FILENAME))
    except Exception as exc:  # ImportError, or gtsam's own "not found"
        raise data_error(EQVIO_FILENAME, "file", "the example file shipped with the gtsam wheel",
                         f"not found ({type(exc).__name__}: {exc})", "pass the path explicitly") from None


def _meta_float(path, meta: dict, key: str, lines: dict) -> float:
    if key not in meta:
        raise data_error(path, f"meta '{key}'", "a meta row with this key", "missing")
    try:
        v = float(meta[key])
    except ValueError:
        raise data_error(path, f"meta '{key}'", "a number", f"{meta[key]!r} at line {lines[key]}") from None
    if not np.isfinite(v):
        raise data_error(path, f"meta '{key}'", "a finite number", f"{meta[key]!r} at line {lines[key]}")
    return v


def _meta_camera(path, meta: dict, lines: dict, prefix: str) -> Camera:
    """The camera whose meta keys start with ``prefix`` ("" for camera 0, "cam1." ...)."""
    fx, fy, cx, cy = (_meta_float(path, meta, prefix + k, lines) for k in _META_INTRINSICS)
    if fx <= 0 or fy <= 0:
        raise data_error(path, f"meta '{prefix}camera_fx'/'{prefix}camera_fy'", "positive focal lengths (pixels)",
                         f"{fx}, {fy}")
    tx, ty, tz, qw, qx, qy, qz = (_meta_float(path, meta, prefix + k, lines) for k in _META_EXTRINSIC)
    q = np.array([qw, qx, qy, qz])
    qn = float(np.linalg.norm(q))
    if abs(qn - 1.0) > 1e-3:
        raise data_error(path, f"meta '{prefix}T_ci_q*'", "a unit quaternion (|q| = 1 within 1e-3)",
                         f"|q| = {qn:.6g}")
    T = np.eye(4)
    T[:3, :3] = quat_to_rot(q / qn)[0]
    T[:3, 3] = (tx, ty, tz)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    width, height = _meta_size(path, meta, lines, prefix)
    row_time = 0.0
    if prefix + "camera_row_time" in meta:
        row_time = _meta_float(path, meta, prefix + "camera_row_time", lines)
        if row_time < 0:
            raise data_error(path, f"meta '{prefix}camera_row_time'", "a non-negative readout time per row (s)",
                             f"{row_time!r}")
    return Camera(T, K=K, dist=None, width=width, height=height, row_time=row_time)


def _meta_size(path, meta: dict, lines: dict, prefix: str = "") -> tuple:
    out = []
    for keys, default in ((("camera_width", "image_width", "width"), DEFAULT_SIZE[0]),
                          (("camera_height", "image_height", "height"), DEFAULT_SIZE[1])):
        keys = tuple(prefix + k for k in keys)
        key = next((k for k in keys if k in meta), None)
        if key is None:
            out.append(default)
            continue
        v = _meta_float(path, meta, key, lines)
        if v <= 0 or v != int(v):
            raise data_error(path, f"meta '{key}'", "a positive integer (pixels)", f"{meta[key]!r}")
        out.append(int(v))
    return tuple(out)


def read_eqvio(path=None, *, max_imu_gap: float | None = None) -> EqvioData:
    """Read a processed EqVIO CSV (default: the file shipped with gtsam).

    path: the CSV (``.csv`` or ``.csv.gz``); None = :func:`default_eqvio_path`.
    max_imu_gap: largest accepted interval between IMU samples, s (None: 10x
    the median interval).

    Raises :class:`DataFormatError` naming the file and the column, key or line
    for: a missing file or column, missing meta keys (intrinsics, ``T_ci_*``),
    non-numeric or non-finite cells, non-increasing IMU times, frames whose
    rows disagree on the time or go back in time, a landmark twice in a frame,
    IMU gaps, an accelerometer not in m/s^2, a non-unit extrinsic quaternion,
    or a ``measurement_space`` other than normalized.
    """
    path = default_eqvio_path() if path is None else find_file(as_path(path))
    table = parse_table(path, delimiter=",")
    idx = table.index(_COLUMNS)
    col = dict(zip(_COLUMNS, idx))
    j_type = col["row_type"]
    kinds = [r[j_type].strip() for r in table.rows]
    sel = {"meta": [], "imu": [], "vision_feature": []}
    for i, k in enumerate(kinds):
        b = sel.get(k)
        if b is None:
            raise data_error(path, "column 'row_type'", "one of 'meta', 'imu', 'vision_feature'",
                             f"{k!r} at line {table.lines[i]}")
        b.append(i)

    # meta rows: key -> value (raw strings)
    meta, meta_lines = {}, {}
    jk, jv = col["key"], col["value"]
    for i in sel["meta"]:
        key = table.rows[i][jk].strip()
        if not key:
            raise data_error(path, "column 'key'", "a non-empty meta key", f"'' at line {table.lines[i]}")
        if key in meta:
            raise data_error(path, f"meta '{key}'", "each meta key once",
                             f"repeated at lines {meta_lines[key]} and {table.lines[i]}")
        meta[key] = table.rows[i][jv].strip()
        meta_lines[key] = int(table.lines[i])
    space = meta.get("measurement_space")
    if space is not None and space != "normalized":
        raise data_error(path, "meta 'measurement_space'", "'normalized' (undistorted normalized coordinates)",
                         f"{space!r}")

    # IMU
    if len(sel["imu"]) < 2:
        raise data_error(path, "row_type 'imu'", "at least 2 imu rows", f"{len(sel['imu'])}")
    imu_rows = sel["imu"]
    imu_vals = table.floats(("t_rel", "gx", "gy", "gz", "ax", "ay", "az"), select=imu_rows)
    imu_lines = table.lines[imu_rows]
    t_imu = imu_vals[:, 0]
    check_increasing(path, "t_rel", t_imu, imu_lines)
    check_imu(path, t_imu, imu_vals[:, 4:7], imu_lines, "t_rel", "ax", max_gap=max_imu_gap)
    imu = ImuData(t_imu, imu_vals[:, 1:4], imu_vals[:, 4:7])

    # vision features
    vis_rows = sel["vision_feature"]
    if not vis_rows:
        raise data_error(path, "row_type 'vision_feature'", "at least one vision_feature row", "none")
    vis_lines = table.lines[vis_rows]
    fv = table.floats(("t_rel", "u_norm", "v_norm"), select=vis_rows)
    frame = table.ints("frame_idx", select=vis_rows, what="an integer frame index")
    lid = table.ints("landmark_id", select=vis_rows, what="an integer landmark id")
    if np.any(frame < 0):
        i = int(np.argmax(frame < 0))
        raise data_error(path, "column 'frame_idx'", "a non-negative frame index",
                         f"{frame[i]} at line {vis_lines[i]}")
    t_obs = fv[:, 0]
    cam = table.ints("cam", select=vis_rows, what="an integer camera index") if table.has("cam") \
        else np.zeros(t_obs.shape[0], dtype=np.int64)
    t_exp = table.floats(("t_obs",), select=vis_rows)[:, 0] if table.has("t_obs") else t_obs
    big = np.abs(fv[:, 1:3]).max(axis=1) > MAX_NORMALIZED_COORD
    if np.any(big):
        i = int(np.argmax(big))
        raise data_error(path, "columns 'u_norm', 'v_norm'", f"normalized coordinates within "
                         f"+-{MAX_NORMALIZED_COORD:g} (undistorted x/z, y/z)",
                         f"{fv[i, 1:3].tolist()} at line {vis_lines[i]}")
    # one time per frame, increasing with the frame index (indices may be sparse: compact them first)
    present_idx, frame_c = np.unique(frame, return_inverse=True)
    order = np.argsort(frame_c, kind="stable")
    fs = frame_c[order]
    starts = np.flatnonzero(np.r_[True, fs[1:] != fs[:-1]])
    first = order[starts]              # first row of each present frame, in frame-index order
    ft = t_obs[first]
    mismatch = t_obs != ft[frame_c]
    if np.any(mismatch):
        i = int(np.argmax(mismatch))
        c = int(frame_c[i])
        raise data_error(path, "column 't_rel'", f"one time per frame (frame {int(present_idx[c])}: {float(ft[c])!r} "
                         f"at line {vis_lines[first[c]]})", f"{float(t_obs[i])!r} at line {vis_lines[i]}")
    check_increasing(path, "t_rel", ft, vis_lines[first])
    o2 = np.lexsort((lid, cam, frame))
    same = (np.diff(frame[o2]) == 0) & (np.diff(cam[o2]) == 0) & (np.diff(lid[o2]) == 0)
    if np.any(same):
        a, b = sorted(o2[[int(np.argmax(same)), int(np.argmax(same)) + 1]])
        raise data_error(path, "column 'landmark_id'", "each landmark at most once per frame and camera",
                         f"landmark {lid[a]} twice in frame {frame[a]} (lines {vis_lines[a]} and {vis_lines[b]})")
    early = t_exp < t_obs - 1e-12
    if np.any(early):
        i = int(np.argmax(early))
        raise data_error(path, "column 't_obs'", "exposure times at or after the frame time t_rel",
                         f"{float(t_exp[i])!r} < {float(t_obs[i])!r} at line {vis_lines[i]}")

    # cameras from the meta rows
    n_cam = 1
    if "n_cameras" in meta:
        v = _meta_float(path, meta, "n_cameras", meta_lines)
        if v < 1 or v != int(v):
            raise data_error(path, "meta 'n_cameras'", "a positive integer", f"{meta['n_cameras']!r}")
        n_cam = int(v)
    if np.any(cam < 0) or np.any(cam >= n_cam):
        i = int(np.argmax((cam < 0) | (cam >= n_cam)))
        raise data_error(path, "column 'cam'", f"a camera index in [0, {n_cam - 1}] (meta n_cameras = {n_cam})",
                         f"{cam[i]} at line {vis_lines[i]}")
    rig = Rig(tuple(_meta_camera(path, meta, meta_lines, "" if c == 0 else f"cam{c}.") for c in range(n_cam)))
    obs = Observations(t_exp, cam, lid, fv[:, 1:3], t_obs)

    if "t0_abs" in meta:
        t0_abs = _meta_float(path, meta, "t0_abs", meta_lines)
    else:  # the dataset clock of the first data row minus its relative time
        i0 = min(imu_rows[0], vis_rows[0])
        (tab,) = table.floats(("t_abs", "t_rel"), select=[i0])
        t0_abs = float(tab[0] - tab[1])
    frame_times = ft
    frame_times.setflags(write=False)
    frame.setflags(write=False)
    return EqvioData(imu=imu, obs=obs, rig=rig, frame_index=frame, frame_times=frame_times, t0_abs=t0_abs,
                     meta=_pytypes.MappingProxyType(meta), path=path)


def write_eqvio(path, *, imu: ImuData, rig: Rig, frames, t0_abs: float = 0.0, meta: dict | None = None) -> Path:
    """Write IMU samples and feature tracks as a processed EqVIO CSV (readable by :func:`read_eqvio`).

    imu: samples (t s from the data start); rig: the cameras (K, T_imu_cam, size, row_time; the
    coordinates written are already undistorted, so no distortion is stored); frames: iterable of
    :class:`visfm_gtsam.types.Frame` in time order (t, cam, point_id, xy undistorted normalized,
    t_obs); t0_abs: dataset clock of t = 0, s; meta: extra key/value pairs (strings).  Columns
    ``cam`` and ``t_obs`` are written (see the module doc).  ``.csv.gz`` is gzip-compressed.
    Numbers at full precision (round trip exact).  Returns the path.
    """
    path = as_path(path)
    if not isinstance(imu, ImuData):
        raise InputError("imu", "an ImuData", describe(imu))
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    header = ("row_type,t_abs,t_rel,seq,frame_idx,landmark_id,gx,gy,gz,ax,ay,az,bgx,bgy,bgz,bax,bay,baz,"
              "u_norm,v_norm,key,value,cam,t_obs")
    n_col = header.count(",") + 1

    def row(**cells):
        out = [""] * n_col
        for k, v in cells.items():
            out[_W_INDEX[k]] = v
        return ",".join(out)

    lines = [header]
    kv = {"measurement_space": "normalized", "t0_abs": repr(float(t0_abs)), "n_cameras": str(len(rig))}
    for c, camera in enumerate(rig.cameras):
        pre = "" if c == 0 else f"cam{c}."
        if camera.K is None:
            raise InputError(f"rig.cameras[{c}].K", "intrinsics (the file stores fx, fy, cx, cy)", "None")
        q = rot_to_quat(camera.R_imu_cam)
        vals = dict(camera_fx=camera.K[0, 0], camera_fy=camera.K[1, 1], camera_cx=camera.K[0, 2],
                    camera_cy=camera.K[1, 2], T_ci_tx=camera.p_imu_cam[0], T_ci_ty=camera.p_imu_cam[1],
                    T_ci_tz=camera.p_imu_cam[2], T_ci_qw=q[0], T_ci_qx=q[1], T_ci_qy=q[2], T_ci_qz=q[3],
                    camera_row_time=camera.row_time)
        if camera.width is not None:
            vals["camera_width"] = camera.width
            vals["camera_height"] = camera.height
        for k, v in vals.items():
            kv[pre + k] = repr(float(v)) if not isinstance(v, int) else str(v)
    kv.update({str(k): str(v) for k, v in (meta or {}).items()})
    for k, v in kv.items():
        lines.append(row(row_type="meta", key=k, value=v))
    t_imu = imu.t
    for i in range(t_imu.shape[0]):
        g, a = imu.gyro[i], imu.acc[i]
        lines.append(row(row_type="imu", t_abs=repr(float(t_imu[i] + t0_abs)), t_rel=repr(float(t_imu[i])),
                         gx=repr(float(g[0])), gy=repr(float(g[1])), gz=repr(float(g[2])), ax=repr(float(a[0])),
                         ay=repr(float(a[1])), az=repr(float(a[2]))))
    for k, f in enumerate(frames):
        if not isinstance(f, Frame):
            raise InputError("frames", "Frame objects", describe(f))
        ta = repr(float(f.t + t0_abs))
        tr = repr(float(f.t))
        for n in range(len(f)):
            lines.append(row(row_type="vision_feature", t_abs=ta, t_rel=tr, frame_idx=str(k),
                             landmark_id=str(int(f.point_id[n])), u_norm=repr(float(f.xy[n, 0])),
                             v_norm=repr(float(f.xy[n, 1])), cam=str(int(f.cam[n])),
                             t_obs=repr(float(f.t_obs[n]))))
    return write_text_file(path, "\n".join(lines) + "\n")


_W_INDEX = {k: i for i, k in enumerate(
    "row_type,t_abs,t_rel,seq,frame_idx,landmark_id,gx,gy,gz,ax,ay,az,bgx,bgy,bgz,bax,bay,baz,u_norm,v_norm,key,value,"
    "cam,t_obs".split(","))}
