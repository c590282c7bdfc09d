"""Reader and writer of ROS bags with the pure-Python ``rosbags`` library (no ROS install).

Formats: ROS1 ``.bag`` files; ROS2 bag folders (``metadata.yaml`` with sqlite3
``.db3`` or ``.mcap`` storage) and bare ``.db3`` / ``.mcap`` files.
Messages: ``sensor_msgs/msg/Imu`` (angular_velocity, linear_acceleration),
``sensor_msgs/msg/Image`` (encodings in :data:`IMAGE_ENCODINGS`) and
``sensor_msgs/msg/CompressedImage`` (anything ``cv2.imdecode`` reads).

:func:`open_rosbag` steps:

1. Open the bag and resolve the topics: explicit arguments, else the
   calibration's ``rostopic`` fields, else (IMU only) the bag's single
   ``sensor_msgs/msg/Imu`` topic.  A missing topic lists the bag's topics.
2. Read every IMU message (the IMU is small): header stamps in integer ns,
   stable sort, duplicate stamps dropped (the first message kept, the number
   dropped reported as ``imu_duplicates``), gap and unit checks.
3. Index the header stamp of every image message, one message at a time
   (pixels are not kept).  Duplicate stamps within a camera are dropped the
   same way.  Each camera's stamps are moved to the IMU clock:
   ``t_imu = t_cam + timeshift_cam_imu`` (rounded to 1 ns).
4. Synchronise: every image of camera 0 is matched to the nearest image of
   each other camera within ``sync_tol``; unmatched images are dropped and
   counted (``unmatched``).
5. :meth:`RosbagRecording.iter_frames` reopens the bag and decodes only the
   images of the requested frames, one message at a time, yielding frames in
   time order as soon as all their images are in.

Times are header stamps (never the bag's receive times), in seconds relative
to the first IMU stamp; ``t0_abs`` / ``t0_ns`` are that stamp on the bag clock.
Each message decodes to its native array (uint8 or uint16 in the message's
byte order, ``is_bigendian``) and its encoding's channel order; frames come out
as grayscale uint8 through :func:`visfm_gtsam.io.images.gray_image`, 16-bit
data with ``uint16_bits`` significant bits (default 16: the high byte).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from .._checks import describe, finite_scalar
from ..errors import InputError, VisfmError
from ..types import ImuData, Rig
from ._common import ACC_G_RANGE, ACC_NORM_RANGE, IMU_GAP_FACTOR, as_path, data_error
from ..imu_noise import ImuNoiseModel
from .images import DamagedImage, check_uint16_bits, decode_image_bytes, gray_image
from .kalibr import KalibrCameras, KalibrImu

__all__ = ["RosbagRecording", "open_rosbag", "write_rosbag", "IMAGE_ENCODINGS", "IMU_TYPE", "IMAGE_TYPE",
           "COMPRESSED_IMAGE_TYPE"]

IMU_TYPE = "sensor_msgs/msg/Imu"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
#: ``sensor_msgs/Image`` encodings read: name -> (channels, bytes per channel, channel order of
#: :func:`visfm_gtsam.io.images.gray_image`, None for mono).
IMAGE_ENCODINGS = {"mono8": (1, 1, None), "8uc1": (1, 1, None), "mono16": (1, 2, None), "bgr8": (3, 1, "bgr"),
                   "rgb8": (3, 1, "rgb"), "bgra8": (4, 1, "bgra"), "rgba8": (4, 1, "rgba")}
#: default synchronisation tolerance between cameras, s (plus the spread of the timeshifts,
#: capped at a quarter of the frame period)
SYNC_TOL = 1e-3
_COMPRESSED_FORMATS = {"png": ".png", "jpeg": ".jpg", "jpg": ".jpg"}


# ----------------------------------------------------------------------- helpers


def _bag_format(path: Path) -> str:
    if path.suffix == ".bag":
        return "ros1"
    if path.suffix == ".mcap" or (path.is_dir() and any(path.glob("*.mcap"))):
        return "ros2-mcap"
    return "ros2-sqlite3"


def _reader(path: Path):
    """An unopened ``AnyReader`` of ``path`` (a DataFormatError when rosbags refuses it)."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    store = Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE
    try:
        return AnyReader([path], default_typestore=get_typestore(store))
    except (AnyReaderError, OSError, ValueError) as exc:
        raise data_error(path, "bag", "a ROS1 .bag file or a ROS2 bag folder (sqlite3 or mcap)",
                         f"{type(exc).__name__}: {exc}") from None


def _bag_errors():
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as ReaderError1
    from rosbags.rosbag2 import ReaderError as ReaderError2
    from rosbags.serde import SerdeError

    return (AnyReaderError, ReaderError1, ReaderError2, SerdeError, OSError, KeyError, ValueError)


def _topic_list(reader) -> str:
    items = [f"{name} ({info.msgtype}, {info.msgcount} messages)" for name, info in sorted(reader.topics.items())]
    return "; ".join(items) if items else "no topics"


def _connections(path: Path, reader, topic: str, types: Sequence[str], what: str) -> list:
    topics = reader.topics
    if topic not in topics:
        raise data_error(path, f"topic {topic}", f"the {what} topic in the bag",
                         f"missing; the bag has: {_topic_list(reader)}")
    conns = [c for c in topics[topic].connections if c.msgtype in types]
    bad = sorted({c.msgtype for c in topics[topic].connections} - set(types))
    if bad or not conns:
        raise data_error(path, f"topic {topic}", f"messages of type {' or '.join(types)}", f"{bad}")
    return conns


def _stamp_ns(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _decode(msg, msgtype: str, path: Path, where: str) -> tuple:
    """An Image or CompressedImage message -> (native array, channel order).

    The array is (H, W) or (H, W, C), uint8 or uint16 (native byte order, whatever the message's
    ``is_bigendian``); the order is the encoding's (None for mono; a CompressedImage decodes as
    BGR / BGRA), as :func:`visfm_gtsam.io.images.gray_image` takes them."""
    import cv2

    if msgtype == COMPRESSED_IMAGE_TYPE:
        fmt = str(msg.format).lower()
        if "compresseddepth" in fmt:
            raise data_error(path, where, "a CompressedImage of a camera image (png or jpeg)", repr(msg.format))
        raw = np.asarray(msg.data, dtype=np.uint8).tobytes()
        try:
            img = decode_image_bytes(raw, f"{path}: {where}", cv2.IMREAD_UNCHANGED)
        except DamagedImage as exc:
            raise DamagedImage(exc.field, "compressed image data that cv2.imdecode reads",
                               f"{exc.actual} (format {msg.format!r})", kind=exc.kind) from None
        return img, None if img.ndim == 2 else {3: "bgr", 4: "bgra"}.get(img.shape[2])
    enc = str(msg.encoding).lower()
    if enc not in IMAGE_ENCODINGS:
        raise data_error(path, f"{where}.encoding", f"one of {sorted(IMAGE_ENCODINGS)}", repr(msg.encoding))
    ch, nbytes, order = IMAGE_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    row = w * ch * nbytes
    if data.size == 0:
        raise DamagedImage(f"{path}: {where}", "image data", "an empty message (0 bytes)", kind="empty")
    if h > 0 and w > 0 and step >= row and data.size < step * h:
        raise DamagedImage(f"{path}: {where}", f"height x step = {step * h} bytes (encoding {enc})",
                           f"{data.size} bytes (truncated)")
    if h <= 0 or w <= 0 or step < row or data.size < step * h:
        raise data_error(path, where, f"height x step bytes with step >= width x {ch * nbytes} (encoding {enc})",
                         f"height {h}, width {w}, step {step}, {data.size} bytes")
    arr = data[: step * h].reshape(h, step)[:, :row]
    if nbytes == 2:
        arr = np.ascontiguousarray(arr).view(">u2" if msg.is_bigendian else "<u2").astype(np.uint16)
    arr = arr.reshape(h, w, ch) if ch > 1 else arr.reshape(h, w)
    return arr, order


def _dedupe(ns: np.ndarray, recv: np.ndarray, order_in_bag: np.ndarray):
    """Stable sort by stamp; keep the first message of each stamp. -> (ns, recv, n_dropped)."""
    idx = np.lexsort((order_in_bag, ns))
    ns, recv = ns[idx], recv[idx]
    keep = np.ones(ns.size, dtype=bool)
    keep[1:] = ns[1:] != ns[:-1]
    return ns[keep], recv[keep], int(ns.size - keep.sum())


def _match(ref: np.ndarray, other: np.ndarray, tol_ns: int) -> np.ndarray:
    """For each ref time the index of the nearest ``other`` time within tol (one-to-one), else -1."""
    out = np.full(ref.size, -1, dtype=np.int64)
    if other.size == 0 or ref.size == 0:
        return out
    j = np.searchsorted(other, ref)
    lo = np.clip(j - 1, 0, other.size - 1)
    hi = np.clip(j, 0, other.size - 1)
    d_lo, d_hi = np.abs(other[lo] - ref), np.abs(other[hi] - ref)
    best = np.where(d_hi < d_lo, hi, lo)
    dist = np.minimum(d_lo, d_hi)
    ok = np.flatnonzero(dist <= tol_ns)
    ok = ok[np.lexsort((dist[ok], best[ok]))]         # by candidate, closest first
    first = np.ones(ok.size, dtype=bool)
    first[1:] = best[ok][1:] != best[ok][:-1]
    out[ok[first]] = best[ok[first]]
    return out


# ----------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class RosbagRecording:
    """An opened bag: the IMU in memory, image stamps indexed, pixels read on demand.

    path: the bag; format: "ros1", "ros2-sqlite3" or "ros2-mcap".
    imu: :class:`ImuData`, t in s from the first IMU header stamp; imu_topic;
    imu_noise: from the Kalibr imu.yaml when given, else None; imu_duplicates:
    IMU messages dropped for a repeated stamp.
    t0_abs (s) / t0_ns (ns): bag clock (header stamps) of t = 0.
    rig, camera_names, image_topics, timeshift (s): from the calibration.
    camera_times: per camera, every image time (s, IMU clock, same origin), sorted.
    frame_times (F,): times of the synchronised frames (camera 0's, s);
    frame_camera_times (F, C): each camera's time in those frames, s.
    unmatched: per camera, images left out of every synchronised frame.
    image_duplicates: per camera, images dropped for a repeated stamp.
    sync_tol: the matching tolerance used, s.
    """

    path: Path
    format: str
    imu: ImuData
    imu_topic: str
    imu_noise: ImuNoiseModel | None
    imu_duplicates: int
    t0_abs: float
    t0_ns: int
    rig: Rig
    camera_names: tuple
    image_topics: tuple
    timeshift: tuple
    camera_times: tuple
    frame_times: np.ndarray
    frame_camera_times: np.ndarray
    unmatched: tuple
    image_duplicates: tuple
    sync_tol: float
    _stamps_ns: np.ndarray = field(repr=False)     # (F, C) header stamps as written (camera clock)
    _recv_ns: np.ndarray = field(repr=False)       # (F, C) bag receive times of those messages

    def __len__(self) -> int:
        """Number of synchronised frames."""
        return int(self.frame_times.shape[0])

    @property
    def duration(self) -> float:
        """Time spanned by the IMU, s."""
        return float(self.imu.t[-1] - self.imu.t[0])

    def iter_frames(self, t_start: float | None = None, t_end: float | None = None, *,
                    uint16_bits: int | None = 16, on_damaged=None) -> Iterator[tuple]:
        """Synchronised frames with ``t_start <= t <= t_end`` (s, same clock as ``imu.t``), in time order.

        Yields ``(t, [image per camera])``: t = :attr:`frame_times` entry, images (H, W) grayscale
        (:func:`visfm_gtsam.io.images.gray_image` in each encoding's channel order): uint8, 16-bit
        data with ``uint16_bits`` significant bits (``FrontendConfig.uint16_bits``; None keeps them
        uint16).  Lazy: the bag is opened on the first ``next`` and each image is decoded when its
        message is reached; nothing beyond the current frame is decoded.
        on_damaged: None (a damaged image -- an empty message, truncated pixel data, compressed data
        that does not decode -- raises :class:`visfm_gtsam.io.images.DamagedImage`) or a callable
        ``f(t, error)`` called once per frame holding a damaged image; that frame is skipped.
        """
        if on_damaged is not None and not callable(on_damaged):
            raise InputError("on_damaged", "None or a callable f(t, error)", describe(on_damaged))
        lo = finite_scalar("t_start", t_start, allow_none=True)
        hi = finite_scalar("t_end", t_end, allow_none=True)
        bits = check_uint16_bits(uint16_bits)
        ft = self.frame_times
        keep = np.ones(ft.shape[0], dtype=bool)
        if lo is not None:
            keep &= ft >= lo
        if hi is not None:
            keep &= ft <= hi
        return self._generate(np.flatnonzero(keep), bits, on_damaged)

    def _generate(self, sel: np.ndarray, uint16_bits: int | None, on_damaged=None) -> Iterator[tuple]:
        if sel.size == 0:
            return
        n_cam = len(self.rig)
        cam_of = {topic: c for c, topic in enumerate(self.image_topics)}
        wanted = {(c, int(self._stamps_ns[f, c])): k for k, f in enumerate(sel) for c in range(n_cam)}
        start = int(self._recv_ns[sel].min())
        stop = int(self._recv_ns[sel].max()) + 1
        pending: dict = {}
        next_k = 0
        errors = _bag_errors()
        reader = _reader(self.path)
        try:
            reader.open()
            conns = [cn for topic in self.image_topics
                     for cn in _connections(self.path, reader, topic, (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE), "image")]
            for conn, _, raw in reader.messages(connections=conns, start=start, stop=stop):
                c = cam_of[conn.topic]
                msg = reader.deserialize(raw, conn.msgtype)
                stamp = _stamp_ns(msg)
                k = wanted.get((c, stamp))
                if k is None or k < next_k or (k in pending and pending[k][c] is not None):
                    continue
                where = f"topic {conn.topic} at stamp {stamp} ns"
                try:
                    native, order = _decode(msg, conn.msgtype, self.path, where)
                except DamagedImage as exc:
                    if on_damaged is None:
                        raise
                    slot = pending.setdefault(k, [None] * n_cam)
                    if not any(isinstance(x, DamagedImage) for x in slot):
                        on_damaged(float(self.frame_times[sel[k]]), exc)
                    slot[c] = exc
                    native = None
                if native is not None:
                    try:
                        img = gray_image(native, order, uint16_bits, name=where)
                    except InputError as exc:
                        raise data_error(self.path, where, exc.expected, exc.actual) from None
                    cam = self.rig[c]
                    if cam.width is not None and img.shape != (cam.height, cam.width):
                        raise data_error(self.path, where,
                                         f"{cam.width}x{cam.height} images (the calibration of "
                                         f"{self.camera_names[c]})", f"{img.shape[1]}x{img.shape[0]}")
                    pending.setdefault(k, [None] * n_cam)[c] = img
                while next_k in pending and all(x is not None for x in pending[next_k]):
                    images = pending.pop(next_k)
                    if not any(isinstance(x, DamagedImage) for x in images):
                        yield float(self.frame_times[sel[next_k]]), images
                    next_k += 1
                if next_k == sel.size:
                    return
        except VisfmError:
            raise
        except errors as exc:
            raise data_error(self.path, "bag", "messages readable by rosbags", f"{type(exc).__name__}: {exc}") from None
        finally:
            if reader.stack is not None:
                reader.close()
        raise data_error(self.path, "images", f"the {sel.size} frames indexed when the bag was opened",
                         f"{next_k} found (was the bag modified?)")


def _resolve_topics(path, reader, cameras: KalibrCameras, imu_topic, image_topics, imu_calib):
    n_cam = len(cameras)
    if image_topics is None:
        missing = [name for name, t in zip(cameras.names, cameras.topics) if t is None]
        if missing:
            raise data_error(cameras.path, f"{missing[0]}.rostopic", "the image topic of every camera",
                             "missing", "pass image_topics=[...] to open_rosbag")
        image_topics = cameras.topics
    if isinstance(image_topics, str) or not isinstance(image_topics, (list, tuple)) \
            or not all(isinstance(t, str) for t in image_topics):
        raise InputError("image_topics", f"a sequence of {n_cam} topic names", describe(image_topics))
    if len(image_topics) != n_cam:
        raise InputError("image_topics", f"{n_cam} topic names (one per camera of the calibration)",
                         f"{len(image_topics)}")
    if len(set(image_topics)) != n_cam:
        raise InputError("image_topics", "distinct topics", f"{list(image_topics)}")
    if imu_topic is None and imu_calib is not None:
        imu_topic = imu_calib.topic
    if imu_topic is None:
        found = sorted(t for t, info in reader.topics.items() if info.msgtype == IMU_TYPE)
        if len(found) != 1:
            raise data_error(path, "imu topic", f"exactly one {IMU_TYPE} topic when none is named",
                             f"{len(found)}; the bag has: {_topic_list(reader)}",
                             "pass imu_topic=... or a Kalibr imu.yaml with rostopic")
        imu_topic = found[0]
    if not isinstance(imu_topic, str):
        raise InputError("imu_topic", "a topic name", describe(imu_topic))
    return imu_topic, tuple(image_topics)


def _read_imu(path: Path, reader, topic: str, max_gap):
    conns = _connections(path, reader, topic, (IMU_TYPE,), "IMU")
    ns, recv, vals = [], [], []
    for conn, t_recv, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        w, a = m.angular_velocity, m.linear_acceleration
        ns.append(_stamp_ns(m))
        recv.append(t_recv)
        vals.append((w.x, w.y, w.z, a.x, a.y, a.z))
    ns = np.asarray(ns, dtype=np.int64)
    if ns.size < 2:
        raise data_error(path, f"topic {topic}", "at least 2 IMU messages", f"{ns.size}")
    if np.any(ns == 0):
        raise data_error(path, f"topic {topic}", "header stamps set (non-zero)",
                         f"{int(np.sum(ns == 0))} messages with stamp 0")
    vals = np.asarray(vals, dtype=np.float64)
    order = np.arange(ns.size)
    idx = np.lexsort((order, ns))
    ns_s = ns[idx]
    keep = np.ones(ns.size, dtype=bool)
    keep[1:] = ns_s[1:] != ns_s[:-1]
    ns_s, vals = ns_s[keep], vals[idx][keep]
    dropped = int(ns.size - keep.sum())
    if ns_s.size < 2:
        raise data_error(path, f"topic {topic}", "at least 2 distinct IMU stamps", f"{ns_s.size}")
    if not np.all(np.isfinite(vals)):
        i = int(np.argmax(~np.all(np.isfinite(vals), axis=1)))
        raise data_error(path, f"topic {topic}", "finite angular velocity and acceleration",
                         f"{vals[i].tolist()} at stamp {ns_s[i]} ns")
    dts = np.diff(ns_s) / 1e9
    med = float(np.median(dts))
    limit = IMU_GAP_FACTOR * med if max_gap is None else float(max_gap)
    if np.any(dts > limit):
        i = int(np.argmax(dts))
        raise data_error(path, f"topic {topic}", f"no IMU gap longer than {limit:.4g} s (median interval {med:.4g} s)",
                         f"a gap of {dts[i]:.4g} s after stamp {ns_s[i]} ns",
                         "pass --max-imu-gap S (load_recording(max_imu_gap=S)) to accept it")
    med_acc = float(np.median(np.linalg.norm(vals[:, 3:6], axis=1)))
    if not ACC_NORM_RANGE[0] <= med_acc <= ACC_NORM_RANGE[1]:
        hint = ("the accelerometer looks like it is in units of g" if ACC_G_RANGE[0] <= med_acc <= ACC_G_RANGE[1]
                else "check the accelerometer unit")
        raise data_error(path, f"topic {topic}", f"linear_acceleration in m/s^2 (median |acc| in "
                         f"[{ACC_NORM_RANGE[0]:g}, {ACC_NORM_RANGE[1]:g}])", f"median |acc| = {med_acc:.4g}", hint)
    return ns_s, vals, dropped


def _index_images(path: Path, reader, topics: tuple) -> list:
    """Per camera (stamps ns sorted, receive ns, duplicates dropped); one message in memory at a time."""
    out = []
    for topic in topics:
        conns = _connections(path, reader, topic, (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE), "image")
        ns, recv = [], []
        for conn, t_recv, raw in reader.messages(connections=conns):
            ns.append(_stamp_ns(reader.deserialize(raw, conn.msgtype)))
            recv.append(t_recv)
        ns = np.asarray(ns, dtype=np.int64)
        if ns.size and np.any(ns == 0):
            raise data_error(path, f"topic {topic}", "header stamps set (non-zero)",
                             f"{int(np.sum(ns == 0))} messages with stamp 0")
        out.append(_dedupe(ns, np.asarray(recv, dtype=np.int64), np.arange(ns.size)))
    return out


def open_rosbag(path, cameras: KalibrCameras, imu_topic: str | None = None,
                image_topics: Sequence[str] | None = None, *, imu_calib: KalibrImu | None = None,
                sync_tol: float | None = None, max_imu_gap: float | None = None) -> RosbagRecording:
    """Open a ROS1 ``.bag`` or a ROS2 bag folder (sqlite3 or mcap) with a Kalibr calibration.

    cameras: :func:`read_kalibr_camchain` result (rig, topics, timeshifts).
    imu_topic: default the ``rostopic`` of ``imu_calib``, else the bag's only Imu topic.
    image_topics: one per camera; default the camchain's ``rostopic`` fields.
    imu_calib: :func:`read_kalibr_imu` result (topic and noise model), optional.
    sync_tol: largest difference between the (shifted) image times of one frame, s
    (default 1 ms plus the spread of the cameras' timeshifts, capped at a quarter of
    camera 0's median frame period).
    max_imu_gap: largest accepted IMU interval, s (default 10x the median).

    Raises :class:`DataFormatError` naming the bag for an unreadable bag, a missing
    topic (listing the bag's topics and types), a topic of the wrong type, unset or
    too few IMU stamps, IMU gaps, an accelerometer not in m/s^2, no image on a topic.
    """
    path = as_path(path)
    if not isinstance(cameras, KalibrCameras):
        raise InputError("cameras", "a KalibrCameras (read_kalibr_camchain)", describe(cameras))
    if imu_calib is not None and not isinstance(imu_calib, KalibrImu):
        raise InputError("imu_calib", "a KalibrImu (read_kalibr_imu) or None", describe(imu_calib))
    sync_tol = finite_scalar("sync_tol", sync_tol, positive=True, allow_none=True)
    max_imu_gap = finite_scalar("max_imu_gap", max_imu_gap, positive=True, allow_none=True)
    if not path.exists():
        raise data_error(path, "bag", "an existing ROS1 .bag file or ROS2 bag folder", "no such file or directory")
    reader = _reader(path)
    errors = _bag_errors()
    try:
        reader.open()
    except errors as exc:
        raise data_error(path, "bag", "a ROS1 .bag file or a ROS2 bag folder readable by rosbags",
                         f"{type(exc).__name__}: {exc}") from None
    try:
        imu_topic, image_topics = _resolve_topics(path, reader, cameras, imu_topic, image_topics, imu_calib)
        imu_ns, imu_vals, imu_dups = _read_imu(path, reader, imu_topic, max_imu_gap)
        images = _index_images(path, reader, image_topics)
    except VisfmError:
        raise
    except errors as exc:
        raise data_error(path, "bag", "messages readable by rosbags", f"{type(exc).__name__}: {exc}") from None
    finally:
        reader.close()
    for (ns, _, _), topic in zip(images, image_topics):
        if ns.size == 0:
            raise data_error(path, f"topic {topic}", "at least one image", "0 messages")
    from .euroc import check_time_base

    for (ns, _, _), topic in zip(images, image_topics):
        check_time_base((int(ns[0]), int(ns[-1])), (int(imu_ns[0]), int(imu_ns[-1])),
                        f"{path}: topic {topic}", f"topic {imu_topic}")
    t0_ns = int(imu_ns[0])
    shift_ns = [int(round(s * 1e9)) for s in cameras.timeshift]
    t_imu = [ns + s for (ns, _, _), s in zip(images, shift_ns)]   # IMU clock, ns
    if sync_tol is None:
        tol = SYNC_TOL + (max(cameras.timeshift) - min(cameras.timeshift))
        if t_imu[0].size > 1:
            tol = min(tol, 0.25 * float(np.median(np.diff(t_imu[0]))) / 1e9)
    else:
        tol = sync_tol
    tol_ns = int(round(tol * 1e9))
    ref = t_imu[0]
    matched = np.ones(ref.size, dtype=bool)
    idx = [np.arange(ref.size)]
    for c in range(1, len(images)):
        m = _match(ref, t_imu[c], tol_ns)
        matched &= m >= 0
        idx.append(m)
    fi = np.stack([i[matched] for i in idx], axis=1) if idx else np.zeros((0, 0), np.int64)
    stamps = np.stack([images[c][0][fi[:, c]] for c in range(len(images))], axis=1)
    recv = np.stack([images[c][1][fi[:, c]] for c in range(len(images))], axis=1)
    cam_t = np.stack([t_imu[c][fi[:, c]] for c in range(len(images))], axis=1)
    rel = (cam_t - t0_ns) / 1e9
    cam_times = []
    for t in t_imu:
        tc = (t - t0_ns) / 1e9
        tc.setflags(write=False)
        cam_times.append(tc)
    for a in (rel, stamps, recv):
        a.setflags(write=False)
    frame_times = rel[:, 0].copy()
    frame_times.setflags(write=False)
    imu = ImuData((imu_ns - t0_ns) / 1e9, imu_vals[:, 0:3], imu_vals[:, 3:6])
    return RosbagRecording(
        path=path, format=_bag_format(path), imu=imu, imu_topic=imu_topic,
        imu_noise=None if imu_calib is None else imu_calib.noise, imu_duplicates=imu_dups,
        t0_abs=t0_ns // 1_000_000_000 + (t0_ns % 1_000_000_000) / 1e9, t0_ns=t0_ns, rig=cameras.rig,
        camera_names=cameras.names, image_topics=image_topics,
        timeshift=tuple(cameras.timeshift), camera_times=tuple(cam_times), frame_times=frame_times,
        frame_camera_times=rel, unmatched=tuple(int(images[c][0].size - fi.shape[0]) for c in range(len(images))),
        image_duplicates=tuple(d for _, _, d in images), sync_tol=tol, _stamps_ns=stamps, _recv_ns=recv)


# ----------------------------------------------------------------------- writing


def _image_array(img, encoding: str | None, where: str):
    """Validate one image -> (contiguous array, encoding)."""
    a = np.asarray(img)
    if encoding is None:
        if a.ndim == 2 and a.dtype in (np.uint8, np.uint16):
            encoding = "mono8" if a.dtype == np.uint8 else "mono16"
        elif a.ndim == 3 and a.dtype == np.uint8 and a.shape[2] in (3, 4):
            encoding = "bgr8" if a.shape[2] == 3 else "bgra8"
        else:
            raise InputError(where, "an (H, W) uint8/uint16 or (H, W, 3|4) uint8 image",
                             f"shape {a.shape}, dtype {a.dtype}")
    ch, nbytes, _ = IMAGE_ENCODINGS[encoding]
    want_dtype = np.uint16 if nbytes == 2 else np.uint8
    want_shape = "(H, W)" if ch == 1 else f"(H, W, {ch})"
    ok = a.dtype == want_dtype and ((ch == 1 and a.ndim == 2) or (a.ndim == 3 and a.shape[2] == ch))
    if not ok or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(where, f"a {want_shape} {np.dtype(want_dtype).name} image for encoding {encoding}",
                         f"shape {a.shape}, dtype {a.dtype}")
    return np.ascontiguousarray(a), encoding


class _Messages:
    """Serialised Imu / Image / CompressedImage messages of one ROS version."""

    def __init__(self, is2: bool, big_endian: bool = False):
        from rosbags.typesys import Stores, get_typestore

        self.is2 = is2
        self.big_endian = big_endian
        self.typestore = get_typestore(Stores.ROS2_HUMBLE if is2 else Stores.ROS1_NOETIC)
        self.types = self.typestore.types
        self.serialize = self.typestore.serialize_cdr if is2 else self.typestore.serialize_ros1
        self.seq: dict = {}

    def header(self, topic: str, ns: int, frame_id: str):
        T = self.types
        sec, nsec = divmod(int(ns), 1_000_000_000)
        kw = {} if self.is2 else {"seq": self.seq.get(topic, 0)}   # ROS1 headers carry a sequence number
        self.seq[topic] = self.seq.get(topic, 0) + 1
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                         frame_id=frame_id, **kw)

    def imu(self, topic: str, ns: int, gyro, acc, frame_id: str):
        T = self.types
        V3 = T["geometry_msgs/msg/Vector3"]
        msg = T[IMU_TYPE](header=self.header(topic, ns, frame_id),
                          orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                          orientation_covariance=np.r_[-1.0, np.zeros(8)],        # -1: no orientation estimate
                          angular_velocity=V3(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
                          angular_velocity_covariance=np.zeros(9),
                          linear_acceleration=V3(x=float(acc[0]), y=float(acc[1]), z=float(acc[2])),
                          linear_acceleration_covariance=np.zeros(9))
        return self.serialize(msg, IMU_TYPE)

    def image(self, topic: str, ns: int, arr: np.ndarray, enc: str, fmt: str | None, frame_id: str):
        import cv2

        hdr = self.header(topic, ns, frame_id)
        ch, nbytes, order = IMAGE_ENCODINGS[enc]
        if fmt is None:
            data = arr.astype(">u2" if self.big_endian else "<u2").view(np.uint8) if nbytes == 2 else arr
            msg = self.types[IMAGE_TYPE](header=hdr, height=arr.shape[0], width=arr.shape[1], encoding=enc,
                                         is_bigendian=int(self.big_endian), step=arr.shape[1] * ch * nbytes,
                                         data=np.ascontiguousarray(data).reshape(-1))
            return self.serialize(msg, IMAGE_TYPE)
        if order in ("rgb", "rgba"):                                 # cv2.imencode expects BGR(A)
            arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR if ch == 3 else cv2.COLOR_RGBA2BGRA)
        ok, buf = cv2.imencode(_COMPRESSED_FORMATS[fmt], arr)
        if not ok:  # pragma: no cover - validated arrays always encode
            raise InputError("frames", f"an image {fmt} can encode", f"shape {arr.shape}")
        msg = self.types[COMPRESSED_IMAGE_TYPE](header=hdr, format=f"{enc}; {fmt} compressed",
                                                data=np.frombuffer(buf.tobytes(), dtype=np.uint8))
        return self.serialize(msg, COMPRESSED_IMAGE_TYPE)


def _check_write_args(path: Path, version, storage, compressed, encoding, imu_topic, big_endian):
    """Validate the writer's options -> compressed format (None, "png", "jpeg" or "jpg")."""
    if version not in ("ros1", "ros2"):
        raise InputError("version", "'ros1' or 'ros2'", describe(version))
    if storage not in ("sqlite3", "mcap"):
        raise InputError("storage", "'sqlite3' or 'mcap'", describe(storage))
    if version == "ros1" and storage != "sqlite3":
        raise InputError("storage", "the default for version 'ros1' (a .bag has no storage choice)", repr(storage))
    if version == "ros1" and path.suffix != ".bag":
        raise InputError("path", "a file name ending in .bag for version 'ros1'", str(path))
    if version == "ros2" and path.suffix == ".bag":
        raise InputError("path", "a folder name (not .bag) for version 'ros2'", str(path))
    if path.exists():
        raise InputError("path", "a path that does not exist yet", f"{path} exists")
    if encoding is not None and encoding not in IMAGE_ENCODINGS:
        raise InputError("encoding", f"None or one of {sorted(IMAGE_ENCODINGS)}", describe(encoding))
    if not isinstance(imu_topic, str):
        raise InputError("imu_topic", "a topic name", describe(imu_topic))
    if not isinstance(big_endian, bool):
        raise InputError("big_endian", "a bool", describe(big_endian))
    if big_endian and compressed is not False:
        raise InputError("big_endian", "False with compressed images (a CompressedImage has no byte order)",
                         repr(big_endian))
    if compressed is False:
        return None
    if compressed is True:
        return "png"
    if compressed not in _COMPRESSED_FORMATS:
        raise InputError("compressed", f"False, True or one of {sorted(_COMPRESSED_FORMATS)}", describe(compressed))
    return compressed


def write_rosbag(path, *, imu: ImuData, t0_abs: float, frames: Iterable = (), imu_topic: str = "/imu0",
                 image_topics: Sequence[str] | None = None, version: str = "ros1", compressed: bool | str = False,
                 storage: str = "sqlite3", encoding: str | None = None, timeshift: Sequence[float] | None = None,
                 receive_delay: float = 0.0, frame_id: str = "imu0", big_endian: bool = False) -> Path:
    """Write IMU samples and camera frames to a new ROS bag; returns its path.

    imu: samples, t relative to ``t0_abs`` (s, the bag clock).  frames: iterable of
    ``(t, [image per camera])`` with t on the same clock as ``imu.t`` (consumed lazily,
    one frame at a time; IMU messages are interleaved in time order).  Images: (H, W)
    uint8 (mono8) or uint16 (mono16), (H, W, 3) uint8 (bgr8) or (H, W, 4) uint8
    (bgra8); ``encoding`` overrides (e.g. "rgb8": the arrays are in RGB order).
    image_topics: default ``/cam<i>/image_raw``.  version: "ros1" (path ends in .bag)
    or "ros2" (path is a new folder, rosbag2 metadata version 8; ``storage`` "sqlite3"
    or "mcap").  compressed: False for sensor_msgs/Image, True / "png" / "jpeg" for
    sensor_msgs/CompressedImage.  timeshift: per camera, s; header stamps are written
    on the camera clock ``t - timeshift`` (Kalibr's t_imu = t_cam + shift), so reading
    back with the same calibration returns t.  receive_delay: added to the bag receive
    time of every message, s (header stamps are unaffected).  big_endian: sensor_msgs/Image
    messages with ``is_bigendian = 1`` (16-bit pixels stored most significant byte first; the
    pixel values are the same); False for compressed images.  Stamps are rounded to integer ns.
    On any error the partial bag is removed.
    """
    path = as_path(path)
    if not isinstance(imu, ImuData):
        raise InputError("imu", "an ImuData", describe(imu))
    t0_abs = finite_scalar("t0_abs", t0_abs, nonneg=True)
    delay_ns = int(round(finite_scalar("receive_delay", receive_delay, nonneg=True) * 1e9))
    fmt = _check_write_args(path, version, storage, compressed, encoding, imu_topic, big_endian)
    shifts = None if timeshift is None else [finite_scalar(f"timeshift[{i}]", s) for i, s in enumerate(timeshift)]
    t0_sec = int(np.floor(t0_abs))
    t0_ns = t0_sec * 1_000_000_000 + int(round((t0_abs - t0_sec) * 1e9))  # exact: no 1e18-sized float
    imu_ns = t0_ns + np.round(imu.t * 1e9).astype(np.int64)
    if imu_ns[0] <= 0:
        raise InputError("imu.t", "stamps after the bag clock's zero (t0_abs + t > 0)", f"{imu_ns[0]} ns")
    if not path.parent.is_dir():
        raise InputError("path", "a bag path whose folder exists", f"{str(path)!r} (no folder {str(path.parent)!r})")
    msgs = _Messages(version == "ros2", big_endian)
    if msgs.is2:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=8, storage_plugin=StoragePlugin[storage.upper()])
    else:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    try:
        with writer:
            c_imu = writer.add_connection(imu_topic, IMU_TYPE, typestore=msgs.typestore)
            c_img: list = []
            i_imu = 0
            for k, item in enumerate(frames):
                t, imgs = _check_frame(k, item, len(c_img))
                if not c_img:
                    c_img = _image_connections(writer, msgs, image_topics, len(imgs), shifts, fmt)
                ns_frame = t0_ns + int(round(t * 1e9))
                stop = max(i_imu, int(np.searchsorted(imu_ns, ns_frame, side="right")))
                for i in range(i_imu, stop):                      # IMU samples up to this frame first
                    writer.write(c_imu, int(imu_ns[i]) + delay_ns,
                                 msgs.imu(imu_topic, imu_ns[i], imu.gyro[i], imu.acc[i], frame_id))
                i_imu = stop
                for c, img in enumerate(imgs):
                    arr, enc = _image_array(img, encoding, f"frames[{k}][{c}]")
                    ns = ns_frame - (0 if shifts is None else int(round(shifts[c] * 1e9)))
                    if ns <= 0:
                        raise InputError(f"frames[{k}].t", "image stamps after the bag clock's zero", f"{ns} ns")
                    writer.write(c_img[c], ns + delay_ns, msgs.image(c_img[c].topic, ns, arr, enc, fmt, f"cam{c}"))
            for i in range(i_imu, imu_ns.size):
                writer.write(c_imu, int(imu_ns[i]) + delay_ns,
                             msgs.imu(imu_topic, imu_ns[i], imu.gyro[i], imu.acc[i], frame_id))
    except BaseException:
        # a partial bag: the path did not exist before this call
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        elif path.exists():
            path.unlink()
        raise
    return path


def _check_frame(k: int, item, n_cam: int):
    """frames[k] -> (t, images); n_cam: cameras of the frames so far (0 before the first)."""
    if not isinstance(item, (tuple, list)) or len(item) != 2:
        raise InputError(f"frames[{k}]", "a (t, [image per camera]) pair", describe(item))
    t, imgs = item
    t = finite_scalar(f"frames[{k}].t", t)
    if not isinstance(imgs, (list, tuple)) or len(imgs) == 0:
        raise InputError(f"frames[{k}] images", "a non-empty list of images", describe(imgs))
    if n_cam and len(imgs) != n_cam:
        raise InputError(f"frames[{k}] images", f"{n_cam} images (one per camera)", f"{len(imgs)}")
    return t, imgs


def _image_connections(writer, msgs: _Messages, image_topics, n_cam: int, shifts, fmt) -> list:
    topics = list(image_topics) if image_topics is not None else [f"/cam{i}/image_raw" for i in range(n_cam)]
    if len(topics) != n_cam or len(set(topics)) != n_cam or not all(isinstance(t, str) for t in topics):
        raise InputError("image_topics", f"{n_cam} distinct topic names (one per image of a frame)", f"{topics}")
    if shifts is not None and len(shifts) != n_cam:
        raise InputError("timeshift", f"{n_cam} values (one per camera)", f"{len(shifts)}")
    msgtype = COMPRESSED_IMAGE_TYPE if fmt else IMAGE_TYPE
    return [writer.add_connection(tp, msgtype, typestore=msgs.typestore) for tp in topics]
