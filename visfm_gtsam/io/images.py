"""Image conversion for every image source, and the lazy image source of EuRoC ASL folders.

:func:`gray_image` is the one grayscale conversion of the package: ROS bags
(each message's encoding gives its channel order), ASL folders (files decode
as BGR) and the front end (:func:`visfm_gtsam.frontend.to_gray`) all go
through it, with the significant bits of 16-bit data from
``FrontendConfig.uint16_bits``.

:class:`EurocImages` (``mav0/camN/data.csv`` + ``camN/data/*.png``):

1. Each camera's ``data.csv`` (timestamp [ns], filename) lists its images.
2. Frames are the camera-0 timestamps for which every selected camera has an
   image within ``tolerance_ns`` (EuRoC's cameras are hardware-synchronised,
   so the timestamps agree exactly).
3. Images are decoded one frame at a time: the file's bytes are read by
   Python and checked (:func:`check_image_bytes`: a missing file, a zero-byte
   file, a PNG whose chunks are truncated or fail their CRC, a JPEG without
   its end marker) before ``cv2.imdecode`` keeps their depth and colour
   (``IMREAD_ANYDEPTH | IMREAD_ANYCOLOR``), so a damaged file is named by the
   reader instead of by libpng on stderr; :func:`gray_image` turns them
   grayscale at their native depth: colour files come back grayscale, uint16
   files as uint16.
4. A damaged image raises :class:`DamagedImage` (a ``DataFormatError`` with
   its ``kind``: "missing", "empty" or "corrupt"); ``frames(on_damaged=...)``
   skips such frames instead, handing each to the callback.

Times are seconds from ``t0_ns`` -- by default the first IMU sample
(``imu0/data.csv``), the clock of :func:`visfm_gtsam.io.read_euroc`; else the
first frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from .._checks import describe
from ..errors import DataFormatError, InputError
from ._common import data_error, find_file, parse_table
from .euroc import _camera_folders, resolve_mav0

__all__ = ["EurocImages", "gray_image", "check_uint16_bits", "CHANNEL_ORDERS", "DamagedImage", "DAMAGE_KINDS",
           "check_image_bytes", "decode_image_bytes", "read_image_file", "silence_opencv_log"]

#: channel order of a colour image -> its number of channels (None: a mono image, 1 channel)
CHANNEL_ORDERS = {"bgr": 3, "rgb": 3, "bgra": 4, "rgba": 4}


#: kinds of :class:`DamagedImage`: a file listed but absent, a zero-byte file or message, undecodable data
DAMAGE_KINDS = ("missing", "empty", "corrupt")

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class DamagedImage(DataFormatError):
    """An image that cannot be used: ``kind`` one of :data:`DAMAGE_KINDS`, ``detail`` what is wrong
    (field: the file or message, as every DataFormatError)."""

    def __init__(self, field: str, expected: str, actual: str, hint: str = "", kind: str = "corrupt"):
        super().__init__(field, expected, actual, hint)
        self.kind = kind
        self.detail = actual

    def __reduce__(self):  # picklable across process pools
        return (type(self), (self.field, self.expected, self.actual, self.hint, self.kind))


def check_image_bytes(data: bytes, where: str) -> None:
    """Structure of encoded image bytes, checked without a decoder (so no decoder writes to stderr).

    Zero bytes: DamagedImage kind "empty".  PNG (its signature): every chunk's length inside the
    data and its CRC-32 right, IHDR first, IEND last -- otherwise kind "corrupt" (a truncated file
    ends inside a chunk).  JPEG (FF D8): the end marker FF D9 within the last bytes.  Other formats
    are left to the decoder.  where: the file or message named in the error.
    """
    import zlib

    if len(data) == 0:
        raise DamagedImage(where, "image", "0 bytes", kind="empty")
    if data[:8] == _PNG_SIGNATURE:
        pos, n, first = 8, len(data), True
        while True:
            if pos + 12 > n:
                raise DamagedImage(where, "a complete PNG file", f"truncated at byte {n} (no IEND chunk)")
            length = int.from_bytes(data[pos:pos + 4], "big")
            ctype = data[pos + 4:pos + 8]
            end = pos + 12 + length
            if end > n:
                raise DamagedImage(where, "a complete PNG file",
                                   f"truncated at byte {n} inside chunk {ctype!r} (needs {end} bytes)")
            if first and ctype != b"IHDR":
                raise DamagedImage(where, "a PNG file whose first chunk is IHDR", f"chunk {ctype!r}")
            crc = int.from_bytes(data[end - 4:end], "big")
            if zlib.crc32(data[pos + 4:end - 4]) & 0xFFFFFFFF != crc:
                raise DamagedImage(where, "a PNG file with valid chunk CRCs",
                                   f"bad CRC in chunk {ctype!r} at byte {pos}")
            if ctype == b"IEND":
                return
            pos, first = end, False
    if data[:2] == b"\xff\xd8" and b"\xff\xd9" not in data[-64:]:
        raise DamagedImage(where, "a complete JPEG file", f"truncated ({len(data)} bytes, no end marker)")


def decode_image_bytes(data: bytes, where: str, flags: int | None = None) -> np.ndarray:
    """Encoded image bytes -> the decoded array (``cv2.imdecode``, default flags IMREAD_ANYDEPTH |
    IMREAD_ANYCOLOR), after :func:`check_image_bytes`; DamagedImage when the data is damaged or
    the decoder refuses it."""
    import cv2

    check_image_bytes(data, where)
    if flags is None:
        flags = cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    if img is None:
        raise DamagedImage(where, "image data that cv2.imdecode reads", f"undecodable ({len(data)} bytes)")
    return img


def read_image_file(path: Path) -> np.ndarray:
    """A file's image (see :func:`decode_image_bytes`); a missing file is DamagedImage kind "missing"."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise DamagedImage(str(path), "a readable image file (listed in data.csv)", "missing (no such file)",
                           kind="missing") from None
    except OSError as exc:
        raise DamagedImage(str(path), "a readable image file", f"{type(exc).__name__}: {exc}") from None
    return decode_image_bytes(data, str(path))


def silence_opencv_log() -> None:
    """Silence OpenCV's own log (its WARN / ERROR lines on stderr), in the calling process: for a
    command line or a worker process whose errors are reported as one message (not called at import)."""
    import cv2

    lg = getattr(getattr(cv2, "utils", None), "logging", None)
    if lg is not None and hasattr(lg, "setLogLevel"):
        lg.setLogLevel(getattr(lg, "LOG_LEVEL_SILENT", 0))
    elif hasattr(cv2, "setLogLevel"):
        cv2.setLogLevel(0)


def check_uint16_bits(uint16_bits) -> int | None:
    """``uint16_bits`` of :func:`gray_image` checked: None or an int in [8, 16] (InputError otherwise)."""
    if uint16_bits is None:
        return None
    if isinstance(uint16_bits, bool) or not isinstance(uint16_bits, (int, np.integer)) or not 8 <= uint16_bits <= 16:
        raise InputError("uint16_bits", "None or an integer in [8, 16] (significant bits of 16-bit data)",
                         repr(uint16_bits))
    return int(uint16_bits)


def gray_image(image, order: str | None = None, uint16_bits: int | None = 16, *, name: str = "image") -> np.ndarray:
    """A grayscale (h, w) image of ``image``, C-contiguous.

    image: uint8 or uint16 numpy array, (h, w) or (h, w, 1) for ``order=None`` (mono), (h, w, 3)
    for "bgr" / "rgb", (h, w, 4) for "bgra" / "rgba" (alpha ignored).  uint16_bits: the number of
    significant bits of 16-bit data (8..16; a 12-bit camera stores 0..4095), or None to keep the
    native depth.  name: the field named in errors.

    1. Colour -> gray with ``cv2.cvtColor`` in the given order (0.299 R + 0.587 G + 0.114 B), at
       the native depth.
    2. uint16 with ``uint16_bits = b``: ``min(value >> (b - 8), 255)`` as uint8 (values above
       2^b - 1 saturate); uint8 is kept as is.

    InputError (naming ``name``) for a non-array, a dtype other than uint8 / uint16, an empty
    image or a shape that does not match ``order``; naming ``channel order`` / ``uint16_bits``
    for an unknown order or bit count.
    """
    import cv2

    if order is not None and (not isinstance(order, str) or order not in CHANNEL_ORDERS):
        raise InputError("channel order", f"None (mono) or one of {sorted(CHANNEL_ORDERS)}", repr(order))
    uint16_bits = check_uint16_bits(uint16_bits)
    if not isinstance(image, np.ndarray):
        raise InputError(name, "a numpy image array", describe(image))
    if image.dtype not in (np.uint8, np.uint16):
        raise InputError(name, "a uint8 or uint16 image", f"dtype {image.dtype}")
    ch = 1 if order is None else CHANNEL_ORDERS[order]
    ok = (image.ndim == 3 and image.shape[2] == ch) or (ch == 1 and image.ndim == 2)
    if not ok or image.shape[0] == 0 or image.shape[1] == 0:
        want = "(h, w) or (h, w, 1)" if ch == 1 else f"(h, w, {ch})"
        raise InputError(name, f"a non-empty image of shape {want} for channel order {order!r}",
                         f"shape {image.shape}")
    if ch == 1:
        gray = image.reshape(image.shape[:2])
    else:
        code = {"bgr": cv2.COLOR_BGR2GRAY, "rgb": cv2.COLOR_RGB2GRAY, "bgra": cv2.COLOR_BGRA2GRAY,
                "rgba": cv2.COLOR_RGBA2GRAY}[order]
        gray = cv2.cvtColor(np.ascontiguousarray(image), code)
    if gray.dtype == np.uint16 and uint16_bits is not None:
        gray = np.minimum(gray >> (uint16_bits - 8), 255).astype(np.uint8)
    return np.ascontiguousarray(gray)


def _first_imu_ns(mav0: Path) -> int | None:
    for name in ("data.csv", "data.csv.gz"):
        p = mav0 / "imu0" / name
        if p.is_file():
            tab = parse_table(find_file(p), delimiter=",")
            return int(tab.ints("timestamp")[0])
    return None


class EurocImages:
    """The images of an EuRoC ASL folder, frame by frame (all selected cameras).

    folder: the folder holding ``mav0`` (or ``mav0``).  cameras: camera folder
    names to use, in rig order (default all ``camN``).  t0_ns: clock origin (ns).
    tolerance_ns: largest timestamp difference between cameras of one frame.

    ``len(src)`` frames; ``src.times`` (F,) s; ``src[i]`` or iteration gives
    ``(t, [image per camera])``, each image (h, w) grayscale at its file's depth (uint8, or
    uint16 for 16-bit files); ``src.frames(start, stop, step)`` iterates a range.  A frame with a
    damaged image raises :class:`DamagedImage`; ``src.frames(..., on_damaged=f)`` skips it
    instead, calling ``f(t, error)`` (t s; error the DamagedImage).
    """

    def __init__(self, folder, cameras: Sequence[str] | None = None, t0_ns: int | None = None,
                 tolerance_ns: int = 1_000_000):
        mav0 = resolve_mav0(folder)
        found = {p.name: p for p in _camera_folders(mav0)}
        if cameras is None:
            cameras = list(found)
        cameras = list(cameras)
        if not cameras:
            raise data_error(mav0, "camN", "at least one camera folder (cam0, cam1, ...)", "none")
        for c in cameras:
            if c not in found:
                raise InputError("cameras", f"camera folders of {mav0} ({sorted(found)})", repr(c))
        stamps, files = [], []
        for c in cameras:
            csv = found[c] / "data.csv"
            tab = parse_table(find_file(csv), delimiter=",", default_names=("timestamp", "filename"))
            ns = tab.ints("timestamp")
            (j,) = tab.index(["filename"])
            names = [r[j].strip() for r in tab.rows]
            order = np.argsort(ns, kind="stable")
            stamps.append(ns[order])
            files.append([found[c] / "data" / names[i] for i in order])
        ref = stamps[0]
        keep = np.ones(ref.size, bool)
        idx = [np.arange(ref.size)]
        for ns in stamps[1:]:
            if ns.size == 0:
                keep[:] = False
                idx.append(np.zeros(ref.size, np.int64))
                continue
            k1 = np.clip(np.searchsorted(ns, ref), 0, ns.size - 1)
            k0 = np.clip(k1 - 1, 0, ns.size - 1)
            k = np.where(np.abs(ns[k0] - ref) < np.abs(ns[k1] - ref), k0, k1)
            keep &= np.abs(ns[k] - ref) <= tolerance_ns
            idx.append(k)
        self.path = mav0
        self.camera_names = tuple(cameras)
        self.ns = ref[keep]
        self._files = [[files[c][i] for i in idx[c][keep]] for c in range(len(cameras))]
        if t0_ns is None:
            t0_ns = _first_imu_ns(mav0)
        if t0_ns is None:
            t0_ns = int(self.ns[0]) if self.ns.size else 0
        self.t0_ns = int(t0_ns)
        self.times = (self.ns - self.t0_ns) / 1e9
        self.times.setflags(write=False)

    def __len__(self) -> int:
        return int(self.ns.size)

    def paths(self, i: int) -> list:
        """Image files of frame i, one per camera."""
        return [f[i] for f in self._files]

    def __getitem__(self, i: int) -> tuple:
        n = len(self)
        if not isinstance(i, (int, np.integer)) or not -n <= i < n:
            raise InputError("frame index", f"an integer in [{-n}, {n - 1}]", repr(i))
        i = int(i) % n
        imgs = []
        for p in self.paths(i):
            img = read_image_file(p)
            order = None if img.ndim == 2 else {3: "bgr", 4: "bgra"}.get(img.shape[2])   # cv2 decodes BGR(A)
            imgs.append(gray_image(img, order, None, name=str(p)))
        return float(self.times[i]), imgs

    def frames(self, start: int = 0, stop: int | None = None, step: int = 1, *, on_damaged=None) -> Iterator[tuple]:
        """Frames start, start + step, ... (< stop), decoded one at a time.

        on_damaged: None (a damaged image raises :class:`DamagedImage`) or a callable
        ``f(t, error)`` called for each frame with a damaged image, which is then skipped."""
        for i in range(*slice(start, stop, step).indices(len(self))):
            try:
                yield self[i]
            except DamagedImage as exc:
                if on_damaged is None:
                    raise
                on_damaged(float(self.times[i]), exc)

    def __iter__(self) -> Iterator[tuple]:
        return self.frames()
