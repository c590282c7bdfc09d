"""Lazy image source for EuRoC ASL folders (``mav0/camN/data.csv`` + ``camN/data/*.png``).

1. Each camera's ``data.csv`` (timestamp [ns], filename) lists its images.
2. Frames are the camera-0 timestamps for which every selected camera has an
   image within ``tolerance_ns`` (EuRoC's cameras are hardware-synchronised,
   so the timestamps agree exactly).
3. Images are decoded one frame at a time with ``cv2.imread`` as grayscale,
   keeping 16-bit depth (``IMREAD_GRAYSCALE | IMREAD_ANYDEPTH``): colour files
   come back grayscale, uint16 files as uint16.

Times are seconds from ``t0_ns`` -- by default the first IMU sample
(``imu0/data.csv``), the clock of :func:`visfm_gtsam.io.read_euroc`; else the
first frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from ..errors import InputError
from ._common import data_error, find_file, parse_table
from .euroc import _camera_folders, resolve_mav0

__all__ = ["EurocImages"]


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
    ``(t, [image per camera])``; ``src.frames(start, stop, step)`` iterates a range.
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
        import cv2

        n = len(self)
        if not isinstance(i, (int, np.integer)) or not -n <= i < n:
            raise InputError("frame index", f"an integer in [{-n}, {n - 1}]", repr(i))
        i = int(i) % n
        imgs = []
        for p in self.paths(i):
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
            if img is None:
                raise data_error(p, "image", "a readable image file", "missing or undecodable")
            imgs.append(img)
        return float(self.times[i]), imgs

    def frames(self, start: int = 0, stop: int | None = None, step: int = 1) -> Iterator[tuple]:
        """Frames start, start + step, ... (< stop), decoded one at a time."""
        for i in range(*slice(start, stop, step).indices(len(self))):
            yield self[i]

    def __iter__(self) -> Iterator[tuple]:
        return self.frames()
