"""Configuration of the image front end (:class:`FrontendConfig`).

All thresholds are in pixels of the distorted image unless a name says
otherwise; times in seconds.  Invalid values raise :class:`InputError` naming
the field.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["TrackerKind", "FrontendConfig"]


class TrackerKind(str, enum.Enum):
    """Frame-to-frame tracker: pyramidal Lucas-Kanade or ECC on patches."""

    KLT = "klt"
    ECC = "ecc"

    def __str__(self) -> str:
        return self.value


def _check_int(name: str, value, lo: int, hi: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo or (hi is not None and value > hi):
        rng = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
        raise InputError(f"frontend.{name}", rng, repr(value))


def _check_float(name: str, value, lo: float, *, strict: bool = True, hi: float | None = None) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > lo if strict else value >= lo) and (hi is None or value <= hi)
    if not ok:
        rel = ">" if strict else ">="
        want = f"a finite number {rel} {lo:g}" + ("" if hi is None else f" and <= {hi:g}")
        raise InputError(f"frontend.{name}", want, repr(value))


@dataclass(frozen=True)
class FrontendConfig:
    """Front-end parameters.

    Detection (camera 0): ``max_tracks`` live tracks per frame (the paper uses
    200); FAST with ``fast_threshold`` (intensity levels, retried once at half
    the value when too few corners are found); candidates spread over a
    ``grid_cols`` x ``grid_rows`` grid (round robin over cells, best response
    first); new corners at least ``min_distance_px`` from each other and from
    live tracks; none within ``border_px`` of the image edge.

    Tracking: ``tracker`` KLT (``cv2.calcOpticalFlowPyrLK``, window
    ``klt_window`` px, ``klt_levels`` pyramid levels above the base,
    ``klt_iterations``/``klt_epsilon`` stopping rule) or ECC
    (``cv2.findTransformECC``, translation model, ``ecc_patch`` px template,
    accepted with correlation >= ``ecc_min_correlation``).  Both start from
    the gyro-predicted position when an IMU is given.  ``fb_threshold_px``:
    largest forward-backward error (KLT).  KLT is the default: on
    ``scripts/bench_frontend.py`` (752x480, 200 tracks) both reach ~0.025 px
    against exact correspondences, KLT in ~2.5 ms per frame, ECC in ~17-25 ms
    and with more lost tracks.  A 15 px window costs 0.001 px of accuracy
    against 21 px and saves ~20 % of the tracking time.  ``klt_epsilon`` 0.03 px
    (each level's iteration stops once its step is below it): against 0.01 px the
    same track error against exact correspondences (0.026 px on the synthetic plane
    of scripts/bench_frontend.py), 4-8 % less front-end
    time, and the VIO ATE of five rendered folders within their seed-to-seed spread
    (docs/benchmarks.md).

    Outliers: ``ransac_threshold_px`` on the epipolar distance of the
    rotation-compensated 2-point model, ``ransac_iterations`` hypotheses,
    ``ransac_seed`` for its generator (results are reproducible);
    ``ransac=False`` switches the stage off (every tracked match is kept).

    Stereo / rig (cameras 1..C-1): each new camera-0 track is matched into the
    other cameras by KLT seeded at ``stereo_depth_m`` along the ray, and
    re-matched every frame while it stays matched, seeded at the camera's
    previous pixel of the track rotated by the gyro; accepted with epipolar
    distance <= ``stereo_epipolar_px`` and left-right error <=
    ``stereo_lr_px``.  ``stereo=False`` tracks camera 0 only.

    Images: uint8 as is; uint16 shifted right by ``uint16_bits - 8`` bits;
    ``equalize``: ``cv2.equalizeHist`` on every image (the EuRoC cameras differ
    in exposure; on its first stereo frame the left-right matches of 200
    corners go from 76 to 101).

    Wide fields of view: an observation whose ray is more than ``max_ray_angle_deg`` from its
    camera's optical axis is not output (a fisheye pixel near or beyond 90 deg has no usable
    normalized coordinates x/z, y/z: they grow as tan(angle) and change sign past 90 deg); the
    track itself keeps being tracked in the image.
    """

    max_tracks: int = 200
    fast_threshold: int = 20
    grid_cols: int = 8
    grid_rows: int = 6
    min_distance_px: float = 15.0
    border_px: int = 8
    tracker: TrackerKind = TrackerKind.KLT
    klt_window: int = 15
    klt_levels: int = 3
    klt_iterations: int = 30
    klt_epsilon: float = 0.03
    fb_threshold_px: float = 0.5
    ecc_patch: int = 21
    ecc_iterations: int = 30
    ecc_min_correlation: float = 0.8
    ransac: bool = True
    ransac_threshold_px: float = 1.0
    ransac_iterations: int = 100
    ransac_seed: int = 0
    stereo: bool = True
    stereo_depth_m: float = 5.0
    stereo_epipolar_px: float = 1.5
    stereo_lr_px: float = 0.5
    uint16_bits: int = 16
    equalize: bool = True
    max_ray_angle_deg: float = 80.0

    def __post_init__(self):
        if isinstance(self.tracker, str) and not isinstance(self.tracker, TrackerKind):
            try:
                object.__setattr__(self, "tracker", TrackerKind(self.tracker))
            except ValueError:
                raise InputError("frontend.tracker", f"one of {[k.value for k in TrackerKind]}",
                                 repr(self.tracker)) from None
        if not isinstance(self.tracker, TrackerKind):
            raise InputError("frontend.tracker", f"one of {[k.value for k in TrackerKind]}", repr(self.tracker))
        _check_int("max_tracks", self.max_tracks, 1)
        _check_int("fast_threshold", self.fast_threshold, 1, 254)
        _check_int("grid_cols", self.grid_cols, 1)
        _check_int("grid_rows", self.grid_rows, 1)
        _check_float("min_distance_px", self.min_distance_px, 0.0, strict=False)
        _check_int("border_px", self.border_px, 0)
        _check_int("klt_window", self.klt_window, 5)
        if self.klt_window % 2 == 0:
            raise InputError("frontend.klt_window", "an odd window size (px)", repr(self.klt_window))
        _check_int("klt_levels", self.klt_levels, 0, 8)
        _check_int("klt_iterations", self.klt_iterations, 1)
        _check_float("klt_epsilon", self.klt_epsilon, 0.0)
        _check_float("fb_threshold_px", self.fb_threshold_px, 0.0)
        _check_int("ecc_patch", self.ecc_patch, 7)
        _check_int("ecc_iterations", self.ecc_iterations, 1)
        _check_float("ecc_min_correlation", self.ecc_min_correlation, -1.0, strict=False, hi=1.0)
        _check_float("ransac_threshold_px", self.ransac_threshold_px, 0.0)
        _check_int("ransac_iterations", self.ransac_iterations, 1)
        _check_int("ransac_seed", self.ransac_seed, 0)
        _check_float("stereo_depth_m", self.stereo_depth_m, 0.0)
        _check_float("stereo_epipolar_px", self.stereo_epipolar_px, 0.0)
        _check_float("stereo_lr_px", self.stereo_lr_px, 0.0)
        _check_int("uint16_bits", self.uint16_bits, 8, 16)
        _check_float("max_ray_angle_deg", self.max_ray_angle_deg, 0.0, hi=89.0)
        for name in ("ransac", "stereo", "equalize"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"frontend.{name}", "a bool", repr(getattr(self, name)))
