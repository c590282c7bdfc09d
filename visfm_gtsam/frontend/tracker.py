"""The feature tracker: images of a rig in, :class:`visfm_gtsam.types.Frame` out.

Per frame (``FeatureTracker.process``):

1. Images are checked (one per camera, 2-D or colour, uint8/uint16, the
   camera's size) and turned into 8-bit grayscale, histogram-equalised
   (``equalize``: cameras of a rig often differ in exposure, which KLT does
   not model).
2. Camera-0 tracks are tracked from the previous frame (KLT or ECC) from the
   position predicted by the gyroscope rotation between the two frame times
   (no IMU: from the previous position).
3. Raw matches go through the rotation-compensated 2-point RANSAC
   (:mod:`.ransac`; no IMU: OpenCV's 5-point RANSAC).
4. When fewer than ``max_tracks`` survive, FAST corners are detected away
   from them (:mod:`.detect`) and start new tracks with new ids.
5. New tracks, and tracks that camera c saw in the previous frame, are
   matched from camera 0 into cameras c = 1..C-1 (:mod:`.stereo`), seeded
   with the gyro-rotated previous pixel of camera c when there is one; a
   track camera c lost is not retried.  Stereo observations share the point id.
6. Observations are undistorted through each camera's model, once per pixel (the tracker keeps each
   track's undistorted coordinates next to its pixel: prediction, RANSAC, stereo and the output use
   them); rolling shutter: t_obs = t + v * row_time with v the distorted row.

State per track: id, last pixel per camera and its undistorted coordinates, age.  Nothing else
is kept, so memory does not grow with the sequence length.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import cv2
import numpy as np

from .._checks import describe
from ..errors import InputError
from ..types import Camera, Frame, ImuData, Rig, observations_from_frames, undistort_pixels
from .config import FrontendConfig, TrackerKind
from .detect import detect_corners
from .geometry import camera_rotation, gyro_rotation, rotate_pixels
from .ransac import essential_ransac, rotation_ransac
from .stereo import stereo_match
from .track import ecc_track, inside, klt_track

__all__ = ["FrontendStats", "FeatureTracker", "track_sequence", "to_gray"]

_log = logging.getLogger(__name__)
_log.addHandler(logging.NullHandler())

#: track-length histogram bins: lengths 1 .. HIST_BINS-1, the last bin counts longer tracks
HIST_BINS = 101


@dataclass(frozen=True, eq=False)
class FrontendStats:
    """Counts since the tracker was created.

    frames: processed frames.  detected: new tracks started.  tracked: camera-0
    matches the tracker produced (before RANSAC).  lost_track: tracks the
    tracker failed on (not found, left the image).  lost_fb: rejected by the
    forward-backward check (KLT) or low correlation (ECC).  rejected_ransac:
    rejected by RANSAC.  stereo_attempted / stereo_matched: matches into
    cameras 1..C-1 tried / accepted (summed over cameras and frames).
    live_tracks: tracks alive after the last frame.  track_length_hist
    (HIST_BINS,): ended tracks by length in frames (index = length, last bin =
    longer).  time_s: seconds spent per stage (prepare, track, ransac, detect,
    stereo, output).
    """

    frames: int = 0
    detected: int = 0
    tracked: int = 0
    lost_track: int = 0
    lost_fb: int = 0
    rejected_ransac: int = 0
    stereo_attempted: int = 0
    stereo_matched: int = 0
    live_tracks: int = 0
    track_length_hist: np.ndarray = field(default_factory=lambda: np.zeros(HIST_BINS, np.int64))
    time_s: dict = field(default_factory=dict)


def to_gray(image, name: str, uint16_bits: int = 16) -> np.ndarray:
    """An 8-bit grayscale view of ``image``: (h, w), (h, w, 1), BGR (h, w, 3) or BGRA (h, w, 4);
    uint8 as is, uint16 shifted right by ``uint16_bits - 8`` (:func:`visfm_gtsam.io.images.gray_image`)."""
    from ..io.images import gray_image

    order = None
    if isinstance(image, np.ndarray):
        if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3, 4)):
            raise InputError(name, "an image of shape (h, w), (h, w, 1), (h, w, 3) or (h, w, 4)",
                             f"shape {image.shape}")
        if image.ndim == 3 and image.shape[2] > 1:
            order = "bgr" if image.shape[2] == 3 else "bgra"
    return gray_image(image, order, uint16_bits, name=name)


class FeatureTracker:
    """Stateful front end for one rig: call :meth:`process` once per frame, in time order.

    rig: the cameras (camera 0 detects and tracks; the others are matched into);
    cameras need K.  config: :class:`FrontendConfig`.
    """

    def __init__(self, rig: Rig, config: FrontendConfig | None = None):
        if isinstance(rig, Camera):
            rig = Rig((rig,))
        if not isinstance(rig, Rig):
            raise InputError("rig", "a Rig", describe(rig))
        for i, cam in enumerate(rig.cameras):
            if cam.K is None:
                raise InputError(f"rig.cameras[{i}].K", "intrinsics (the front end works in pixels)", "None")
        config = FrontendConfig() if config is None else config
        if not isinstance(config, FrontendConfig):
            raise InputError("config", "a FrontendConfig", describe(config))
        self.rig = rig
        self.config = config
        self._max_tan2 = float(np.tan(np.radians(config.max_ray_angle_deg)) ** 2)
        self._rng = np.random.default_rng(config.ransac_seed)
        self._shape: list = [None if c.width is None or c.height is None else (c.height, c.width)
                             for c in rig.cameras]
        n_cams = len(rig) if config.stereo else 1
        self._n_cams = n_cams
        self._ids = np.zeros(0, np.int64)
        self._uv = np.zeros((n_cams, 0, 2))
        self._xy = np.zeros((n_cams, 0, 2))  # _uv undistorted (computed once per pixel, NaN where _uv is)
        self._age = np.zeros(0, np.int64)
        self._next_id = 0
        self._prev_t: float | None = None
        self._prev_img: list | None = None
        self._counts = dict(frames=0, detected=0, tracked=0, lost_track=0, lost_fb=0, rejected_ransac=0,
                            stereo_attempted=0, stereo_matched=0)
        self._hist = np.zeros(HIST_BINS, np.int64)
        self._time = dict(prepare=0.0, track=0.0, ransac=0.0, detect=0.0, stereo=0.0, output=0.0)

    # ------------------------------------------------------------------ state
    @property
    def stats(self) -> FrontendStats:
        """A snapshot of the counters (:class:`FrontendStats`)."""
        return FrontendStats(**self._counts, live_tracks=int(self._ids.size), track_length_hist=self._hist.copy(),
                             time_s=dict(self._time))

    @property
    def n_tracks(self) -> int:
        """Live tracks after the last frame."""
        return int(self._ids.size)

    def _end_tracks(self, dead: np.ndarray) -> None:
        if np.any(dead):
            self._hist += np.bincount(np.minimum(self._age[dead] + 1, HIST_BINS - 1), minlength=HIST_BINS)

    def _keep(self, keep: np.ndarray) -> None:
        self._end_tracks(~keep)
        self._ids = self._ids[keep]
        self._uv = self._uv[:, keep]
        self._xy = self._xy[:, keep]
        self._age = self._age[keep]

    # ------------------------------------------------------------------ input
    def _prepare(self, images) -> list:
        if isinstance(images, np.ndarray) and images.ndim in (2, 3) and len(self.rig) == 1:
            if images.ndim == 2 or images.shape[2] in (1, 3, 4):
                images = [images]
        if isinstance(images, np.ndarray) or not hasattr(images, "__len__"):
            raise InputError("images", f"a sequence of {len(self.rig)} image(s), one per camera", describe(images))
        if len(images) != len(self.rig):
            raise InputError("images", f"{len(self.rig)} image(s), one per camera of the rig", f"{len(images)}")
        grays = []
        for c in range(self._n_cams):
            g = to_gray(images[c], f"images[{c}]", self.config.uint16_bits)
            if self.config.equalize:
                g = cv2.equalizeHist(g)
            want = self._shape[c]
            if want is None:
                self._shape[c] = g.shape
            elif g.shape != want:
                raise InputError(f"images[{c}]", f"an image of {want[1]}x{want[0]} px (width x height)",
                                 f"{g.shape[1]}x{g.shape[0]}")
            grays.append(g)
        return grays

    # ---------------------------------------------------------------- process
    def process(self, t: float, images, imu: ImuData | None = None, gyro_bias=None) -> Frame:
        """Track one frame taken at time t (s; strictly after the previous frame).

        images: one array per camera of the rig.  imu: samples covering the
        previous and the current frame time (None: no rotation prediction, and
        the 5-point RANSAC).  gyro_bias (3,) rad/s, gtsam sign.
        Returns the frame's observations (all cameras, undistorted).
        """
        cfg = self.config
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise InputError("t", "a frame time in seconds", describe(t)) from None
        if not np.isfinite(t):
            raise InputError("t", "a finite frame time", repr(t))
        if self._prev_t is not None and t <= self._prev_t:
            raise InputError("t", f"a time after the previous frame ({self._prev_t!r})", repr(t))
        if imu is not None and not isinstance(imu, ImuData):
            raise InputError("imu", "an ImuData or None", describe(imu))
        if gyro_bias is not None:
            gb = np.asarray(gyro_bias, dtype=float)
            if gb.shape != (3,) or not np.all(np.isfinite(gb)):
                raise InputError("gyro_bias", "a finite (3,) vector, rad/s", describe(gyro_bias))
        t_a = time.perf_counter()
        grays = self._prepare(images)
        t_b = time.perf_counter()
        self._time["prepare"] += t_b - t_a
        cams = self.rig.cameras
        cam0 = cams[0]
        b0_R_b1 = None
        if self._prev_t is not None and imu is not None:
            b0_R_b1 = gyro_rotation(imu, self._prev_t, t, gyro_bias)

        if self._prev_t is not None and self._ids.size:
            self._track_camera0(grays, b0_R_b1)
        n_new = cfg.max_tracks - self._ids.size
        t_c = time.perf_counter()
        if n_new > 0:
            new_uv = detect_corners(grays[0], self._uv[0], n_new, cfg).astype(np.float64)
            m = new_uv.shape[0]
            if m:
                self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + m)])
                self._next_id += m
                add = np.full((self._n_cams, m, 2), np.nan)
                add[0] = new_uv
                self._uv = np.concatenate([self._uv, add], axis=1)
                add[0] = undistort_pixels(cam0, new_uv)
                self._xy = np.concatenate([self._xy, add], axis=1)
                self._age = np.concatenate([self._age, np.zeros(m, np.int64)])
                self._counts["detected"] += m
        t_d = time.perf_counter()
        self._time["detect"] += t_d - t_c
        for c in range(1, self._n_cams):
            # new tracks, and tracks camera c saw in the previous frame (seeded there)
            seen = np.isfinite(self._uv[c][:, 0])
            todo = np.flatnonzero(seen | (self._age == 0))
            seed = self._uv[c][todo]
            if b0_R_b1 is not None and np.any(seen):
                fin = np.isfinite(seed[:, 0])
                seed[fin] = rotate_pixels(cams[c], seed[fin], camera_rotation(cams[c], b0_R_b1),
                                          xy=self._xy[c][todo][fin])
            uvc, ok, xyc = stereo_match(grays[0], grays[c], self._uv[0][todo], seed, cam0, cams[c], cfg,
                                        xy0=self._xy[0][todo], with_xy=True)
            self._uv[c][:] = np.nan
            self._uv[c][todo] = uvc
            self._xy[c][:] = np.nan
            self._xy[c][todo] = xyc
            self._counts["stereo_attempted"] += int(todo.size)
            self._counts["stereo_matched"] += int(ok.sum())
        t_e = time.perf_counter()
        self._time["stereo"] += t_e - t_d
        frame = self._frame(t)
        self._time["output"] += time.perf_counter() - t_e
        self._prev_t = t
        self._prev_img = grays
        self._counts["frames"] += 1
        return frame

    def _track_camera0(self, grays, b0_R_b1) -> None:
        cfg = self.config
        cam0 = self.rig.cameras[0]
        t0 = time.perf_counter()
        uv0, xy0_all = self._uv[0], self._xy[0]
        c1_R_c0 = None
        if b0_R_b1 is not None:
            c1_R_c0 = camera_rotation(cam0, b0_R_b1)
            guess = rotate_pixels(cam0, uv0, c1_R_c0, xy=xy0_all)
        else:
            guess = uv0.copy()
        if cfg.tracker is TrackerKind.KLT:
            uv1, ok, fb_fail = klt_track(self._prev_img[0], grays[0], uv0, guess, cfg)
        else:
            uv1, ok, fb_fail = ecc_track(self._prev_img[0], grays[0], uv0, guess, cfg)
        ok &= inside(uv1, grays[0].shape, 0.0)
        self._counts["tracked"] += int(ok.sum())
        self._counts["lost_fb"] += int(fb_fail.sum())
        self._counts["lost_track"] += int((~ok & ~fb_fail).sum())
        t1 = time.perf_counter()
        self._time["track"] += t1 - t0
        tracked = np.flatnonzero(ok)
        xy1_all = np.full_like(uv1, np.nan)
        xy1_all[tracked] = undistort_pixels(cam0, uv1[tracked])
        idx = tracked if cfg.ransac else np.zeros(0, int)
        if idx.size:
            xy0 = xy0_all[idx]
            xy1 = xy1_all[idx]
            fin = np.all(np.isfinite(xy0), axis=1) & np.all(np.isfinite(xy1), axis=1)
            inl = np.zeros(idx.size, bool)
            f = cam0.focal_px
            if np.any(fin):
                if c1_R_c0 is not None:
                    inl[fin] = rotation_ransac(xy0[fin], xy1[fin], c1_R_c0, f, cfg.ransac_threshold_px,
                                               self._rng, cfg.ransac_iterations).inliers
                else:
                    inl[fin] = essential_ransac(xy0[fin], xy1[fin], f, cfg.ransac_threshold_px, cfg.ransac_seed)
            self._counts["rejected_ransac"] += int((~inl).sum())
            ok[idx[~inl]] = False
        self._time["ransac"] += time.perf_counter() - t1
        self._uv[0] = np.where(ok[:, None], uv1, np.nan)
        self._xy[0] = np.where(ok[:, None], xy1_all, np.nan)
        self._keep(ok)
        self._age = self._age + 1

    def _frame(self, t: float) -> Frame:
        cams, pids, xys, ts = [], [], [], []
        for c in range(self._n_cams):
            uv = self._uv[c]
            m = np.isfinite(uv[:, 0])
            if not np.any(m):
                continue
            xy = self._xy[c][m]
            # rays beyond max_ray_angle_deg (fisheye) have no usable normalized coordinates: not output
            good = np.all(np.isfinite(xy), axis=1) & (np.einsum("ni,ni->n", xy, xy) <= self._max_tan2)
            pid = self._ids[m][good]
            cams.append(np.full(pid.size, c, np.int64))
            pids.append(pid)
            xys.append(xy[good])
            rt = self.rig.cameras[c].row_time
            ts.append(t + uv[m][good, 1].clip(min=0.0) * rt if rt > 0 else np.full(pid.size, t))
        if not cams:
            return Frame(t, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
        return Frame(t, np.concatenate(cams), np.concatenate(pids), np.concatenate(xys), np.concatenate(ts))

    def pixels(self, cam: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(point_id (n,), uv (n, 2)) of the live tracks seen by camera ``cam`` in the last frame, px."""
        if not 0 <= cam < self._n_cams:
            raise InputError("cam", f"a camera index in [0, {self._n_cams - 1}]", repr(cam))
        m = np.isfinite(self._uv[cam][:, 0])
        return self._ids[m].copy(), self._uv[cam][m].copy()


def track_sequence(images: Iterable, rig: Rig, imu: ImuData | None = None, config: FrontendConfig | None = None,
                   gyro_bias=None, progress: Callable[[int, Frame], None] | None = None,
                   as_observations: bool = True) -> tuple:
    """Run a :class:`FeatureTracker` over ``images``, an iterable of (t, [image per camera]).

    Returns (Observations, stats) -- or (list[Frame], stats) with
    ``as_observations=False``; ``progress(i, frame)`` is called after each frame.
    Observations need at least one observation (InputError otherwise).
    """
    tracker = FeatureTracker(rig, config)
    frames = []
    for i, item in enumerate(images):
        try:
            t, imgs = item
        except (TypeError, ValueError):
            raise InputError(f"images[{i}]", "a pair (t, images)", describe(item)) from None
        fr = tracker.process(t, imgs, imu, gyro_bias)
        frames.append(fr)
        if progress is not None:
            progress(i, fr)
    if as_observations:
        return observations_from_frames([f for f in frames if len(f)] or frames), tracker.stats
    return frames, tracker.stats
