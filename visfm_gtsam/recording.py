"""One interface over the supported data sources: a :class:`Recording`.

``load_recording(path, ...)`` accepts

* nothing: the embedded EqVIO file of the gtsam wheel (EuRoC V1_01_easy, first 30 s);
* a processed EqVIO CSV (``.csv`` or ``.csv.gz``), also what ``visfm track`` writes;
* an EuRoC ASL folder (``mav0/imu0``, ``mav0/cam*/sensor.yaml``): with images
  (``cam*/data/*.png``) the image front end (:mod:`visfm_gtsam.frontend`) makes the
  tracks, images decoded one frame at a time; tracks synthesised from the
  folder's ground truth (through its real calibration, over its real IMU) only
  when asked for with ``tracks="groundtruth"``;
* a ROS1 ``.bag`` file or a ROS2 bag folder, with a Kalibr camchain
  (``calib=``, and optionally ``imu_calib=``): the front end on its images.

``calib`` (a Kalibr ``camchain-imucam.yaml``) also replaces an ASL folder's own
calibration.  Times are seconds from the start of the data (the first IMU
sample); ``t0_abs`` converts to the dataset's own clock.  ``Recording.tracks``
says where the tracks came from: "file", "frontend" or "groundtruth".

Messy recordings: a damaged image (a file listed but missing, a zero-byte file or
message, a truncated or undecodable file) skips its frame, recorded in
``Recording.skipped`` with one ``logging`` warning (``strict=True`` raises at the
first instead); spans of at least :data:`BLACKOUT_S` without any track are
recorded in ``Recording.blackouts``; camera stamps whose range misses the IMU's
(e.g. microseconds instead of nanoseconds) are one DataFormatError before any
image is read.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ._checks import check_bool, check_int, describe, finite_scalar
from .errors import InputError
from .types import ImuData, Rig, frames_from_observations

__all__ = ["Recording", "load_recording", "TRACK_SOURCES", "is_rosbag", "FrameStream", "BLACKOUT_S"]

_log = logging.getLogger(__name__)
_log.addHandler(logging.NullHandler())

#: shortest span without any feature track recorded in ``Recording.blackouts``, s
BLACKOUT_S = 0.5

#: ``tracks=`` of :func:`load_recording`: "auto" (the file's tracks, else the front end on the images),
#: "frontend" (the images, required), "groundtruth" (synthesised from an ASL folder's ground truth).
TRACK_SOURCES = ("auto", "frontend", "groundtruth")


@dataclass(frozen=True, eq=False)
class Recording:
    """A recording: IMU, rig and feature tracks on one clock.

    name: short label; imu: samples (t s from the data start); rig: the cameras; frames: list of
    :class:`Frame` in time order (the tracks); t0_abs: dataset clock of t = 0, s; truth: ground
    truth with ``at(t)`` or None; source: "eqvio", "euroc" or "rosbag"; path: what was read;
    tracks: where the tracks came from ("file", "frontend", "groundtruth"); frontend_stats:
    the front end's :class:`FrontendStats` (None otherwise); images: the lazy image source
    (``source[i] -> (t, [image per camera])``) when there are images, else None; imu_noise:
    the IMU noise the data's calibration states (:class:`~visfm_gtsam.imu_noise.ImuNoiseModel`, source
    "calibration"), else None;
    snapshot: with the front end, one frame for an overlay picture -- a dict with ``t`` (s),
    ``image`` (camera 0, uint8) and ``trails`` ({point id: (k, 2) pixels over the last frames});
    time_offset: the camera-IMU offset the frame times already include, s (Kalibr's
    ``timeshift_cam_imu`` of camera 0, t_imu = t_cam + offset; 0 when no calibration states one).
    skipped: frames skipped for a damaged image, list of (t s, kind, detail) with kind one of
    :data:`visfm_gtsam.io.images.DAMAGE_KINDS` and detail naming the file or message;
    blackouts: spans of at least :data:`BLACKOUT_S` without any track, list of (t_first, t_last,
    n_frames) -- the first and last frame without tracks, s, and their number.  For a stream both
    lists fill when the stream has been consumed.
    """

    name: str
    imu: ImuData
    rig: Rig
    frames: list
    t0_abs: float
    truth: object
    source: str
    path: Path
    tracks: str = "file"
    frontend_stats: object = None
    images: object = None
    imu_noise: object = None
    snapshot: object = None
    time_offset: float = 0.0
    skipped: list = ()
    blackouts: list = ()

    @property
    def duration(self) -> float:
        """Span of the tracks (or, for a stream, of the IMU), s."""
        if isinstance(self.frames, FrameStream):
            return float(self.imu.t[-1] - self.imu.t[0])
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
        if isinstance(self.frames, FrameStream):
            raise InputError("recording", "frames in memory (load_recording(..., stream=False))", "a FrameStream")
        times = np.array([f.t for f in self.frames])
        if not times.size:
            raise InputError("DATA", "a recording with frames", "no frame")
        i = int(np.searchsorted(times, t - 1e-9))
        if i >= len(self.frames):
            raise InputError(field, f"a time before the last frame ({times[-1]:.3f} s)", f"{t!r}")
        return i


class FrameStream:
    """Front-end frames of an image source, produced by a child process while the caller consumes them.

    Iterating starts a process that decodes the images one frame at a time and runs the front end;
    its :class:`Frame` objects come through a bounded queue (``queue_frames`` frames, ~16 kB each at 200
    tracks: memory stays flat however long the sequence; the default 256 lets the child run ahead while
    the caller loads its own modules), so on two cores the front end and the caller's smoother run in
    parallel.  After the iteration, :attr:`stats` and :attr:`snapshot` hold what the front end
    reported, :attr:`skipped` and :attr:`blackouts` its skipped frames and spans without tracks (as
    :class:`Recording`'s, also when the child stopped on an error).  A failure in the child is
    raised in the caller as the same error type.  Iterable once.  :meth:`start` starts the child
    before the iteration (the caller can do other work while the front end opens the source and
    tracks its first frames); iterating starts it otherwise.

    spec: the image source the caller opened, handed to the child as it is (no second reading of
    the IMU, calibration or bag index there) -- ("euroc", :class:`~visfm_gtsam.io.images.EurocImages`,
    timeshift s, options) or ("rosbag", :class:`~visfm_gtsam.io.rosbag.RosbagRecording`, options),
    options a dict of load_recording's max_imu_gap, cameras and strict; rig, imu: the recording's
    (the front end's too); n_frames: the number of image frames (for progress bars), or None.
    """

    def __init__(self, spec: tuple, rig: Rig, imu: ImuData, frontend=None, n_frames: int | None = None,
                 queue_frames: int = 256):
        self.spec = spec
        self.rig = rig
        self.imu = imu
        self.frontend = frontend
        self.n_frames = n_frames
        self.queue_frames = int(queue_frames)
        self.stats = None
        self.snapshot = None
        self.skipped: list = []
        self.blackouts: list = []
        self._used = False
        self._child = None  # (process, queue) once started

    def __len__(self) -> int:
        return int(self.n_frames or 0)

    def start(self) -> None:
        """Start the front-end process now (nothing happens when it has started already)."""
        import multiprocessing as mp

        if self._used:
            raise InputError("frames", "a FrameStream iterated once (load the recording again)", "a second pass")
        if self._child is None:
            ctx = mp.get_context("spawn")
            q = ctx.Queue(maxsize=self.queue_frames)
            proc = ctx.Process(target=_stream_child, args=(self.spec, self.rig, self.imu, self.frontend, q),
                               daemon=True)
            proc.start()
            self._child = (proc, q)

    def close(self) -> None:
        """Stop the front-end process if it is running (a stream started but not iterated, e.g. when the
        caller fails before consuming it); the stream cannot be iterated afterwards."""
        self._used = True
        if self._child is not None:
            proc, _ = self._child
            if proc.is_alive():
                proc.terminate()
            proc.join(timeout=5.0)

    def __iter__(self):
        from .types import Frame

        self.start()
        self._used = True
        proc, q = self._child
        try:
            while True:
                try:
                    kind, payload = q.get(timeout=120.0)
                except Exception:  # queue.Empty: the child died without a word
                    if not proc.is_alive():
                        raise InputError("DATA", "a front-end process that runs to the end",
                                         f"exit code {proc.exitcode}") from None
                    continue
                if kind == "frame":
                    t, cam, pid, xy, t_obs = payload
                    yield Frame(t, cam, pid, xy, t_obs)
                elif kind == "notes":
                    self.skipped.extend(payload[0])
                    self.blackouts.extend(payload[1])
                elif kind == "done":
                    self.stats, self.snapshot = payload
                    break
                else:  # "error"
                    cls, field, expected, actual, hint, text = payload
                    if cls == "InputError":
                        raise InputError(field, expected, actual, hint)
                    if cls in ("DataFormatError", "DamagedImage"):
                        from .errors import DataFormatError

                        raise DataFormatError(field, expected, actual, hint)
                    raise InputError("DATA", "images the front end can process", text)
        finally:
            if proc.is_alive():
                proc.terminate()
            proc.join(timeout=5.0)


def _prefetch(items, depth: int = 3):
    """Iterate ``items`` with the next ``depth`` produced by a background thread (image decoding --
    cv2.imread releases the GIL -- overlaps the front end's work on the previous frame)."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()

    def work():
        try:
            for x in items:
                q.put(("item", x))
        except BaseException as exc:  # handed to the consumer
            q.put(("error", exc))
        q.put(("item", done))

    th = threading.Thread(target=work, daemon=True)
    th.start()
    while True:
        kind, x = q.get()
        if kind == "error":
            raise x
        if x is done:
            break
        yield x


def _stream_child(spec, rig, imu, frontend, q) -> None:
    """Child process of :class:`FrameStream`: open the source, run the front end, send frames.

    OpenCV runs single-threaded here: the other core belongs to the consumer (the smoother), and
    OpenCV's own thread pool would only compete with it; its log is silenced (errors come back
    through the queue as one message)."""
    skips = _Skips(True)
    blackouts: list = []
    try:
        import cv2

        from .io.images import silence_opencv_log

        cv2.setNumThreads(1)
        silence_opencv_log()
        if spec[0] == "euroc":
            _, src, shift, opt = spec
            skips = _Skips(opt["strict"])
            it = _prefetch((t + shift, imgs) for t, imgs in src.frames(on_damaged=skips.callback))
            n = len(src)
        else:
            _, bag, opt = spec
            skips = _Skips(opt["strict"])
            frames = bag.iter_frames(uint16_bits=_uint16_bits(frontend), on_damaged=skips.callback)
            it, n = _prefetch(frames), len(bag.frame_times)

        def send(f):
            q.put(("frame", (f.t, np.asarray(f.cam), np.asarray(f.point_id), np.asarray(f.xy), np.asarray(f.t_obs))))

        _, stats, snap = _run_frontend(rig, imu, it, frontend, None, n, emit=send, blackouts=blackouts)
        q.put(("notes", (skips.items, blackouts)))
        q.put(("done", (stats, snap)))
    except Exception as exc:  # reported to the parent, which raises it
        q.put(("notes", (skips.items, blackouts)))
        q.put(("error", (type(exc).__name__, getattr(exc, "field", None), getattr(exc, "expected", None),
                         getattr(exc, "actual", None), getattr(exc, "hint", "") or "",
                         f"{type(exc).__name__}: {exc}")))


class _Skips:
    """Collects the frames skipped for a damaged image: ``callback`` is the ``on_damaged`` of the
    image sources (None with ``strict``: the first damaged image raises); one logging warning at
    the first."""

    def __init__(self, strict: bool):
        self.items: list = []
        self.callback = None if strict else self._skip

    def _skip(self, t: float, exc) -> None:
        if not self.items:
            _log.warning("skipping a frame with a damaged image at t = %.3f s (%s); further ones are "
                         "counted silently (strict=True / --strict stops at the first)", t, exc)
        self.items.append((float(t), str(exc.kind), f"{exc.field}: {exc.actual}"))


def _subset(kal, cameras):
    """The Kalibr cameras ``cameras`` (indices, rig order) of ``kal`` (None: all; kal None: None)."""
    if kal is None or cameras is None:
        return kal
    from .types import Rig

    n = len(kal)
    bad = [i for i in cameras if i >= n]
    if bad:
        raise InputError("--cameras", f"indices of the cameras of {kal.path} (0..{n - 1})", f"{list(cameras)}")
    pos = {c: k for k, c in enumerate(cameras)}
    return replace(kal, rig=Rig(tuple(kal.rig[i] for i in cameras)), names=tuple(kal.names[i] for i in cameras),
                   topics=tuple(kal.topics[i] for i in cameras), timeshift=tuple(kal.timeshift[i] for i in cameras),
                   overlaps=tuple(tuple(pos[j] for j in kal.overlaps[i] if j in pos) for i in cameras))


def is_rosbag(path) -> bool:
    """Whether ``path`` is a ROS1 ``.bag`` file, a ROS2 bag folder (``metadata.yaml``) or a bare
    ``.db3`` / ``.mcap`` file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix in (".bag", ".db3", ".mcap")


def load_recording(path=None, *, tracks: str = "auto", calib=None, imu_calib=None, frontend=None,
                   euroc_pixel_sigma: float = 0.5, seed: int = 0, progress=None, stream: bool = False,
                   start: float | None = None, max_frames: int | None = None, strict: bool = False,
                   max_imu_gap: float | None = None, cameras=None) -> Recording:
    """Read a supported data source (see the module doc) into a :class:`Recording`.

    tracks: one of :data:`TRACK_SOURCES`.  calib / imu_calib: Kalibr ``camchain-imucam.yaml`` /
    ``imu.yaml`` (required for a bag: its topics and calibration).  frontend: a
    :class:`visfm_gtsam.frontend.FrontendConfig` (default settings when None).
    euroc_pixel_sigma (px) and seed: noise of ground-truth tracks.  progress: optional callable
    wrapping the frame iterable of the front end (e.g. ``tqdm``).  stream: for an image source, do
    not run the front end now: ``frames`` is then a :class:`FrameStream` that runs it in a child
    process while the frames are consumed (what ``visfm vio`` does; iterable once, no random access,
    so :meth:`Recording.window` needs ``stream=False``).  The child is started with
    multiprocessing's "spawn" method: a script that streams must guard its entry point with
    ``if __name__ == "__main__":``, as multiprocessing requires.
    start (s from the data start) and max_frames: for an image source, run the front end only on
    the frames from the first one at or after ``start``, at most ``max_frames`` of them (what
    ``visfm init`` needs: its window and the window's growth); tracks then begin at ``start``.  A
    ``start`` past the last frame is an InputError before any image is read.  Other sources
    ignore them (their tracks are in the file).
    strict: a damaged image (missing, zero-byte, truncated or undecodable) raises
    :class:`visfm_gtsam.io.images.DamagedImage`; False (default): its frame is skipped and listed
    in ``Recording.skipped``.  max_imu_gap: largest accepted interval between IMU samples, s (None:
    10x the median interval; every source).  cameras: indices of the cameras to use, in rig order
    (ASL folder's ``camN`` folders, a camchain's ``camN`` blocks; None: all), e.g. ``(0,)`` for a
    stereo folder whose cam1 is empty.
    """
    from .io._common import as_path
    from .io.eqvio import default_eqvio_path, read_eqvio

    if tracks not in TRACK_SOURCES:
        raise InputError("tracks", f"one of {TRACK_SOURCES}", repr(tracks))
    euroc_pixel_sigma = finite_scalar("euroc_pixel_sigma", euroc_pixel_sigma, nonneg=True)
    check_int("seed", seed, minimum=0)
    if progress is not None and not callable(progress):
        raise InputError("progress", "None or a callable wrapping the frame iterable", describe(progress))
    start = finite_scalar("start", start, allow_none=True)
    check_bool("strict", strict)
    max_imu_gap = finite_scalar("max_imu_gap", max_imu_gap, positive=True, allow_none=True)
    cameras = _check_cameras(cameras)
    check_int("max_frames", max_frames, minimum=1, allow_none=True)
    if stream and (start is not None or max_frames is not None):
        raise InputError("start", "None with stream=True (a stream runs the front end over every frame)",
                         repr(start if start is not None else max_frames))
    sel = (start, max_frames)
    opt = {"strict": strict, "max_imu_gap": max_imu_gap, "cameras": cameras}
    if path is None:
        p = default_eqvio_path()
    else:
        p = as_path(path)
        if not p.exists():
            raise InputError("DATA", "an EqVIO CSV file, an EuRoC ASL folder or a ROS bag",
                             f"{str(p)!r} (does not exist)")
    cams = _read_calib(calib, imu_calib)
    if is_rosbag(p):
        if tracks == "groundtruth":
            raise InputError("tracks", "'auto' or 'frontend' for a ROS bag (a bag has no ground truth to "
                             "synthesise tracks from)", repr(tracks))
        return _rosbag(p, cams, frontend, progress, stream, sel, opt)
    if p.is_dir():
        return _euroc(p, tracks, cams, frontend, euroc_pixel_sigma, seed, progress, stream, sel, opt)
    if cameras is not None:
        raise InputError("cameras", "None for an EqVIO CSV (its tracks name their cameras)", repr(cameras))
    if tracks != "auto" or cams[0] is not None:
        raise InputError("tracks" if tracks != "auto" else "calib",
                         "nothing else for an EqVIO CSV (it holds its tracks and calibration)",
                         repr(tracks if tracks != "auto" else str(calib)))
    d = read_eqvio(p, max_imu_gap=max_imu_gap)
    frames = frames_from_observations(d.obs)
    return Recording(name=p.name, imu=d.imu, rig=d.rig, frames=frames, t0_abs=float(d.t0_abs), truth=None,
                     source="eqvio", path=p, tracks="file")


def _check_cameras(cameras):
    """``cameras`` of :func:`load_recording` checked: None or distinct non-negative ints -> tuple."""
    if cameras is None:
        return None
    try:
        out = tuple(cameras)
    except TypeError:
        raise InputError("cameras", "None or a sequence of camera indices, e.g. (0,)", describe(cameras)) from None
    ok = out and all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) and c >= 0 for c in out)
    if not ok or len(set(out)) != len(out):
        raise InputError("cameras", "None or distinct non-negative camera indices, e.g. (0,) or (0, 1)", repr(cameras))
    return tuple(int(c) for c in out)


def _read_calib(calib, imu_calib):
    from .io.kalibr import read_kalibr_camchain, read_kalibr_imu

    cams = read_kalibr_camchain(calib) if calib is not None else None
    imu = read_kalibr_imu(imu_calib) if imu_calib is not None else None
    return cams, imu


def _run_frontend(rig: Rig, imu: ImuData, frame_iter, frontend, progress, n_frames: int | None, emit=None,
                  blackouts: list | None = None):
    """Front end over ``frame_iter`` ((t, [images])); frames outside the IMU span are skipped.

    blackouts: a list that receives each run of consecutive frames without any track spanning at
    least :data:`BLACKOUT_S` (from the last frame with tracks before it to the first after it, or the
    ends of the data) as (t_first, t_last, n_frames) of its frames without tracks.

    Returns (frames with observations, stats, snapshot) -- with ``emit``, each frame with
    observations is passed to it instead of kept (the list comes back empty).  The snapshot (see
    :class:`Recording`) is
    taken at frame ``min(n_frames // 2, 40)`` (frame 40 when the length is unknown) with the pixel
    trails of its tracks over the previous 10 frames; only those 10 frames' pixels are kept, so
    memory does not grow with the sequence.
    """
    from collections import deque

    from .frontend import FeatureTracker, FrontendConfig, to_gray

    if frontend is not None and not isinstance(frontend, FrontendConfig):
        raise InputError("frontend", "None or a FrontendConfig", describe(frontend))
    tracker = FeatureTracker(rig, frontend)
    it = progress(frame_iter) if progress is not None else frame_iter
    out = []
    t_lo, t_hi = float(imu.t[0]), float(imu.t[-1])
    at = 40 if n_frames is None else max(0, min(n_frames // 2, 40))
    recent: deque = deque(maxlen=10)
    snapshot = None
    k = 0
    dark: list = []          # frames without tracks since the last frame with tracks: [t_prev, t_first, t_last, n]

    def close_dark(t_next):
        if dark and dark[3] and blackouts is not None:
            t_prev = dark[1] if dark[0] is None else dark[0]
            if t_next - t_prev >= BLACKOUT_S - 1e-9:
                blackouts.append((dark[1], dark[2], dark[3]))
                _log.warning("no feature track from t = %.2f to %.2f s (%d frames)", dark[1], dark[2], dark[3])

    t_tracked = None
    for t, images in it:
        if t < t_lo or t > t_hi:
            continue
        f = tracker.process(t, images, imu)
        if len(f):
            close_dark(t)
            dark = []
            t_tracked = t
            if emit is None:
                out.append(f)
            else:
                emit(f)
        elif k > 0:
            if not dark:
                dark = [t_tracked, t, t, 0]
            dark[2] = t
            dark[3] += 1
        if snapshot is None:
            ids, uv = tracker.pixels(0)
            recent.append(dict(zip(ids.tolist(), uv)))
            if k >= at:
                trails = {i: np.array([d[i] for d in recent if i in d]) for i in ids.tolist()}
                img = to_gray(images[0], "images[0]", tracker.config.uint16_bits)
                snapshot = {"t": float(t), "image": img.copy(), "trails": trails}
                recent.clear()
        k += 1
    if dark:
        close_dark(dark[2])
    return out, tracker.stats, snapshot


def _uint16_bits(frontend) -> int:
    """The significant bits of 16-bit images for the front end ``frontend`` (a FrontendConfig or None;
    anything else gets the default here and is refused by :func:`_run_frontend`)."""
    from .frontend import FrontendConfig

    return (frontend if isinstance(frontend, FrontendConfig) else FrontendConfig()).uint16_bits


def _select(times: np.ndarray, sel, where: str) -> np.ndarray:
    """Indices of the frames ``sel = (start, max_frames)`` keeps (all when both are None)."""
    start, n = sel
    idx = np.arange(times.shape[0])
    if start is not None:
        if times.shape[0] == 0 or start > times[-1]:
            last = f"{times[-1]:.2f}" if times.shape[0] else "none"
            raise InputError("--t0", f"a time inside the images of {where} (last frame at {last} s)", f"{start!r}")
        idx = idx[times >= start - 1e-9]
    if n is not None:
        idx = idx[:n]
    return idx


def _rosbag(p: Path, cams, frontend, progress, stream, sel=(None, None), opt=None) -> Recording:
    from .io.rosbag import open_rosbag

    opt = opt or {"strict": False, "max_imu_gap": None, "cameras": None}
    kal, kimu = cams
    if kal is None:
        raise InputError("--calib", "a Kalibr camchain-imucam.yaml for a ROS bag (its cameras, topics and "
                         "timeshift)", "none given")
    bag = open_rosbag(p, _subset(kal, opt["cameras"]), imu_calib=kimu, max_imu_gap=opt["max_imu_gap"])
    if stream:
        fs = FrameStream(("rosbag", bag, opt), bag.rig, bag.imu, frontend, len(bag.frame_times))
        return Recording(name=p.name, imu=bag.imu, rig=bag.rig, frames=fs, t0_abs=float(bag.t0_abs), truth=None,
                         source="rosbag", path=p, tracks="frontend", imu_noise=bag.imu_noise,
                         time_offset=float(bag.timeshift[0]), skipped=fs.skipped, blackouts=fs.blackouts)
    idx = _select(bag.frame_times, sel, str(p))
    t_lo = float(bag.frame_times[idx[0]]) if idx.size else None
    t_hi = float(bag.frame_times[idx[-1]]) if idx.size else None
    skips, blackouts = _Skips(opt["strict"]), []
    it = bag.iter_frames(t_lo, t_hi, uint16_bits=_uint16_bits(frontend), on_damaged=skips.callback)
    frames, stats, snap = _run_frontend(bag.rig, bag.imu, it, frontend, progress, int(idx.size), blackouts=blackouts)
    if not frames:
        raise InputError("DATA", "a bag whose images give feature tracks", f"{p}: no tracks" + _skip_note(skips))
    return Recording(name=p.name, imu=bag.imu, rig=bag.rig, frames=frames, t0_abs=float(bag.t0_abs), truth=None,
                     source="rosbag", path=p, tracks="frontend", frontend_stats=stats, images=None,
                     imu_noise=bag.imu_noise, snapshot=snap, time_offset=float(bag.timeshift[0]),
                     skipped=skips.items, blackouts=blackouts)


def _skip_note(skips) -> str:
    return f" ({len(skips.items)} frames skipped for damaged images)" if skips.items else ""


def _has_images(mav0: Path, camera: str | None = None) -> bool:
    """Whether any camera folder (or the folder ``camera``) holds images."""
    folders = mav0.glob("cam*") if camera is None else [mav0 / camera]
    return any((c / "data").is_dir() and any((c / "data").iterdir()) for c in folders)


def _euroc(p: Path, tracks: str, cams, frontend, sigma: float, seed: int, progress, stream=False,
           sel=(None, None), opt=None) -> Recording:
    from .io.euroc import check_time_base, read_euroc, resolve_mav0

    opt = opt or {"strict": False, "max_imu_gap": None, "cameras": None}
    d = read_euroc(p, max_imu_gap=opt["max_imu_gap"], cameras=opt["cameras"])
    kal, kimu = cams
    kal = _subset(kal, opt["cameras"])
    rig = d.rig if kal is None else kal.rig
    imu_ns = (d.t0_ns, d.t0_ns + int(round(float(d.imu.t[-1]) * 1e9)))
    for name, tc in zip(d.camera_names, d.camera_times):
        if tc is not None and tc.size:
            cam_ns = (d.t0_ns + int(round(float(tc[0]) * 1e9)), d.t0_ns + int(round(float(tc[-1]) * 1e9)))
            check_time_base(cam_ns, imu_ns, d.path / name / "data.csv", d.path / "imu0" / "data.csv")
    noise = d.imu_noise if kimu is None else kimu.noise
    mav0 = resolve_mav0(p)
    images = _has_images(mav0)
    if rig is None:
        raise InputError(f"{p}: mav0/cam*", "camera folders with sensor.yaml (or --calib)", "no camera")
    if tracks == "groundtruth" or (tracks == "auto" and not images):
        if d.ground_truth is None or tracks == "auto":
            what = "images (mav0/cam*/data/*.png) for the front end"
            if d.ground_truth is not None:
                what += ", or tracks='groundtruth' (--tracks groundtruth) to synthesise them from the ground truth"
            raise InputError(f"{p}: mav0/cam*/data", what, "no images" if not images else "no ground truth")
        from .sim.euroc_tracks import euroc_stream

        frames = euroc_stream(d, rng=np.random.default_rng(seed), sigma_px=sigma)
        return Recording(name=p.name, imu=d.imu, rig=d.rig, frames=frames, t0_abs=float(d.t0_abs),
                         truth=d.ground_truth, source="euroc", path=p, tracks="groundtruth", imu_noise=noise)
    if not images:
        raise InputError(f"{p}: mav0/cam*/data", "images (mav0/cam*/data/*.png) for the front end", "no images")
    from .io.images import EurocImages

    if kal is not None:
        names = tuple(f"cam{i}" for i in (opt["cameras"] or range(len(rig))))
    else:
        names = d.camera_names
    empty = [n for n in names if not _has_images(mav0, n)]
    if empty:
        rest = [n[3:] for n in names if n not in empty]
        hint = f"use --cameras {','.join(rest)} (load_recording(cameras=({', '.join(rest)},)))" if rest else ""
        raise InputError(f"{mav0 / empty[0]}", "images (data.csv and data/*.png) in every camera used", "none",
                         hint)
    src = EurocImages(mav0, cameras=names, t0_ns=d.t0_ns)
    shift = 0.0 if kal is None else float(kal.timeshift[0])
    if stream:
        fs = FrameStream(("euroc", src, shift, opt), rig, d.imu, frontend, len(src))
        return Recording(name=p.name, imu=d.imu, rig=rig, frames=fs, t0_abs=float(d.t0_abs), truth=d.ground_truth,
                         source="euroc", path=p, tracks="frontend", images=src, imu_noise=noise,
                         time_offset=shift, skipped=fs.skipped, blackouts=fs.blackouts)
    idx = _select(src.times + shift, sel, f"{p}") if sel != (None, None) else None
    skips, blackouts = _Skips(opt["strict"]), []
    it = _prefetch((t + shift, imgs) for t, imgs in _frames_of(src, idx, skips.callback))
    frames, stats, snap = _run_frontend(rig, d.imu, it, frontend, progress, len(src) if idx is None else int(idx.size),
                                        blackouts=blackouts)
    if not frames:
        raise InputError(f"{p}: mav0/cam*/data", "images that give feature tracks", "no tracks" + _skip_note(skips))
    return Recording(name=p.name, imu=d.imu, rig=rig, frames=frames, t0_abs=float(d.t0_abs), truth=d.ground_truth,
                     source="euroc", path=p, tracks="frontend", frontend_stats=stats, images=src, imu_noise=noise,
                     snapshot=snap, time_offset=shift, skipped=skips.items, blackouts=blackouts)


def _frames_of(src, idx, on_damaged):
    """Frames of an :class:`EurocImages` (all, or the indices ``idx``), damaged ones to ``on_damaged``
    (None: raised)."""
    from .io.images import DamagedImage

    if idx is None:
        yield from src.frames(on_damaged=on_damaged)
        return
    for i in idx:
        try:
            yield src[int(i)]
        except DamagedImage as exc:
            if on_damaged is None:
                raise
            on_damaged(float(src.times[int(i)]), exc)
