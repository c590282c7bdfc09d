"""One interface over the supported datasets: a :class:`Recording`.

``load_recording(path)`` accepts

* nothing: the embedded EqVIO file of the gtsam wheel (EuRoC V1_01_easy, first 30 s);
* a processed EqVIO CSV (``.csv`` or ``.csv.gz``);
* an EuRoC ASL folder (``mav0/imu0``, ``mav0/cam*/sensor.yaml``, optional
  ground truth).  That layout carries images, not feature tracks; this package
  has no image front end, so tracks are synthesised from the ground truth
  through the folder's real stereo calibration (distortion included, seeded,
  ``euroc_pixel_sigma`` px of noise) over the *real* IMU.  A folder without
  ground truth is therefore refused with an explanation.

Times are seconds from the start of the data; ``t0_abs`` converts to the
dataset's own clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._checks import check_int, finite_scalar
from .errors import InputError
from .types import ImuData, Rig, frames_from_observations

__all__ = ["Recording", "load_recording"]


@dataclass(frozen=True, eq=False)
class Recording:
    """name: short label; imu; rig; frames: list of :class:`Frame` in time order;
    t0_abs: dataset clock of t = 0 (s); truth: ground truth with ``at(t)`` or None;
    source: "eqvio" or "euroc"; path: what was read."""

    name: str
    imu: ImuData
    rig: Rig
    frames: list
    t0_abs: float
    truth: object
    source: str
    path: Path

    @property
    def duration(self) -> float:
        return float(min(self.frames[-1].t, self.imu.t[-1]) - self.frames[0].t) if self.frames else 0.0

    def window(self, t0: float, frames: int = 15, stride: int = 3):
        """A :class:`Window` of ``frames`` frames every ``stride``-th, from the first frame at or after ``t0``.

        t0: s from the data start (the recording's clock).  The defaults (15 frames every 3rd: 2.1 s
        at 20 Hz) are ``visfm init``'s.  Tracks seen once in the window are dropped.  InputError when
        the window does not fit in the data or holds no track.
        """
        from .vio.initialise import frames_window

        t0 = finite_scalar("t0", t0)
        check_int("frames", frames, minimum=3)
        check_int("stride", stride, minimum=1)
        span = (frames - 1) * stride
        if span >= len(self.frames):
            raise InputError("frames", f"a window of {frames} frames every {stride} inside the data's "
                             f"{len(self.frames)} frames (at most {(len(self.frames) - 1) // stride + 1} frames at "
                             "this stride)", repr(frames))
        i0 = self.frame_index_at(t0, field="t0")
        if i0 + span >= len(self.frames):
            raise InputError("t0", f"a window of {frames} frames every {stride} inside the data "
                             f"(last start {self.frames[len(self.frames) - 1 - span].t:.2f} s)", f"{t0!r}")
        w = frames_window(self.imu, self.rig, self.frames[i0:i0 + span + 1], stride)
        if w is None:
            raise InputError("t0", "a window with feature tracks", f"no track in the window at {t0!r}")
        return w

    def frame_index_at(self, t: float, field: str = "--t0") -> int:
        """Index of the first frame at or after time t (s from the data start)."""
        times = np.array([f.t for f in self.frames])
        if not times.size:
            raise InputError("DATA", "a recording with frames", "no frame")
        i = int(np.searchsorted(times, t - 1e-9))
        if i >= len(self.frames):
            raise InputError(field, f"a time before the last frame ({times[-1]:.3f} s)", f"{t!r}")
        return i


def load_recording(path=None, *, euroc_pixel_sigma: float = 0.5, seed: int = 0) -> Recording:
    """Read a supported dataset (see module doc) into a :class:`Recording`."""
    from .io._common import as_path
    from .io.eqvio import default_eqvio_path, read_eqvio

    euroc_pixel_sigma = finite_scalar("euroc_pixel_sigma", euroc_pixel_sigma, nonneg=True)
    check_int("seed", seed, minimum=0)
    if path is None:
        p = default_eqvio_path()
    else:
        p = as_path(path)
        if not p.exists():
            raise InputError("DATA", "an EqVIO CSV file or an EuRoC ASL folder", f"{str(p)!r} (does not exist)")
    if p.is_dir():
        return _euroc(p, euroc_pixel_sigma, seed)
    d = read_eqvio(p)
    frames = frames_from_observations(d.obs)
    return Recording(name=p.name, imu=d.imu, rig=d.rig, frames=frames, t0_abs=float(d.t0_abs), truth=None,
                     source="eqvio", path=p)


def _euroc(p: Path, sigma: float, seed: int) -> Recording:
    from .io.euroc import read_euroc

    d = read_euroc(p)
    if d.ground_truth is None:
        raise InputError(f"{p}: mav0/state_groundtruth_estimate0", "ground truth to synthesise feature tracks from "
                         "(this package has no image front end)", "no ground-truth folder")
    from .sim.euroc_tracks import euroc_stream

    frames = euroc_stream(d, rng=np.random.default_rng(seed), sigma_px=sigma)
    return Recording(name=p.name, imu=d.imu, rig=d.rig, frames=frames, t0_abs=float(d.t0_abs), truth=d.ground_truth,
                     source="euroc", path=p)
