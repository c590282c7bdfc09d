"""Table I and Fig. 5 of the paper (Sec. VI-D): the closed forms on front-end tracks of rendered images.

1. Sequences: one per motion in ``sequence.motions`` (walking; running, with
   its vertical bounce; head-moving, with fast rotations -- the paper's
   WALKING, RUNNING, HEADMOVING), each in its own textured room
   (:func:`visfm_gtsam.sim.rendered.make_sequence`), ``sequence.duration`` s,
   rendered as stereo rolling-shutter VGA at ``rig.fps`` (30 Hz, the paper's
   10 ms readout) with grey-level noise, and an ``imu.rate`` (800 Hz) IMU with
   the EuRoC ADIS16448 white noise, bias random walks and initial biases.  The
   seeds of a motion come from the run seed and the motion's index in
   :data:`visfm_gtsam.sim.motions.MOTIONS` (``numpy.random.SeedSequence``).
2. Known bias (``imu.known_bias``): "initial" (default) subtracts the biases
   at the sequence start from every IMU sample -- a calibrated device, whose
   remaining bias is the random walk since then, as in the paper's set-up
   (noise and time-varying biases from the calibrated variances, Sec. VI-A)
   and its solvers, which take gyro-corrected data (Sec. II) and do not model
   b_a in Table I (the 6x6 systems, ``acc_bias=False``); "exact" subtracts the
   true bias at every sample; "none" feeds the raw IMU.  The corrected IMU
   feeds the tracker (gyro prediction), the solvers, the refiner and the VIO.
3. Front end: :class:`visfm_gtsam.frontend.FeatureTracker` (at most
   ``frontend.tracker.max_tracks`` = 200 tracks per frame) over every frame; a second
   tracker with RANSAC switched off (``FrontendConfig.ransac`` false) runs on the same images
   for the "before RANSAC" outlier rate.
4. Tracker quality against the renderer's exact correspondences
   (:func:`visfm_gtsam.sim.render.cast_pixels`: the world point hit by a
   pixel's ray at its row time; :func:`~visfm_gtsam.sim.render.project_visible`:
   its pixel in another frame or camera): frame-to-frame error (a track's
   pixel against the exact correspondence of its pixel in the previous
   frame), stereo error (camera 1 against the exact correspondence of the
   same frame's camera-0 pixel), and per window the error of every
   observation against the exact correspondence of its track's first
   camera-0 observation in the window -- what the solvers see; an
   observation is an outlier beyond ``frontend.outlier_px`` (2 px).  Track
   lengths count the frames in which camera 0 holds a track.
5. Windows of ``windows.n_frames`` = 5 frames every ``windows.stride`` = N_f = 3
   frames (13 frames, 0.4 s), one starting at every ``windows.step``-th frame;
   windows slower than ``windows.min_speed`` are discarded.  Ground truth in
   the RCS (IMU frame at the window's first frame time, as
   :class:`visfm_gtsam.sim.WindowTruth`): v0 = R0^T v_w(t0), g0 = R0^T g_w.
6. Per window: p2o and o2o (``NO_GATES``, |g0| = ``solvers.gravity``), each
   refined by :func:`visfm_gtsam.graph.refine` with a Gaussian and a Cauchy
   loss (``lm.cauchy_k`` sigmas), at most ``lm.max_iterations`` = 15 LM
   iterations, biases held at the known values by default (``lm.estimate_*``).
7. VIO baseline (in place of the paper's EKF): :meth:`VioSmoother.from_state`
   at the true state of the first frame, then fed every later front-end frame;
   its online estimate at a window's first frame (the keyframe update or the
   IMU prediction -- what a filter would report then) in its own body frame,
   compared with the same truth.
8. Rows: one per window x method (p2o, o2o, their Gaussian and Cauchy
   refinements, vio); the window's tracker-quality counts and the sequence's
   tracker statistics (``seq_*``) are repeated on every row of the window /
   sequence.  Report: ``summary.csv`` (per motion x method),
   ``summary_ratios.csv`` (p2o / o2o), ``summary_table1.csv`` (the Table I
   layout next to the paper's numbers), ``summary_tracker.csv`` and the Fig. 5
   PNG (per-window absolute velocity and gravity errors over time).
"""

from __future__ import annotations

import enum
import functools
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import ConfigError
from ..frontend.config import FrontendConfig
from ..metrics import gravity_error_deg, velocity_error
from ..sim.motions import MOTIONS
from ..sim.rendered import EUROC_LIKE_IMU
from .accuracy import Backend, SolverName, _ensure_warm

__all__ = ["MotionName", "KnownBias", "LossName", "RenderedScene", "RenderedRig", "RenderedImu", "TrackerSettings",
           "RenderedWindows", "RenderedSolvers", "RenderedLm", "VioSettings", "RenderedConfig", "RenderedTask",
           "RENDERED_COLUMNS", "PAPER_TABLE_I", "rendered_tasks", "execute_rendered", "summarise_rendered",
           "report_rendered", "describe_rendered", "method_names"]


class MotionName(str, enum.Enum):
    WALKING = "walking"
    RUNNING = "running"
    HEAD = "head"
    FLIGHT = "flight"


class KnownBias(str, enum.Enum):
    """IMU bias subtracted before anything sees the samples (see module doc, step 2)."""

    NONE = "none"
    INITIAL = "initial"
    EXACT = "exact"


class LossName(str, enum.Enum):
    GAUSSIAN = "gaussian"
    CAUCHY = "cauchy"


def _positive(where: str, value, strict: bool = True):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (strict and value == 0):
        raise ConfigError(where, "a positive number" if strict else "a non-negative number", repr(value))


def _count(where: str, value, minimum: int = 1):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(where, f"an integer >= {minimum}", repr(value))


def _distinct(where: str, values, what: str):
    if not values or len(set(values)) != len(values):
        raise ConfigError(where, f"a non-empty list of distinct {what}", repr(values))


@dataclass(frozen=True)
class RenderedScene:
    """Motions and the rendered rooms (:func:`visfm_gtsam.sim.rendered.make_sequence`).

    duration s per sequence; room_size m; texture kind; n_boxes inner blocks;
    texel_size m; supersample s x s samples per pixel; pixel_noise grey-level
    std; vignetting relative darkening at the corners.
    """

    motions: tuple[MotionName, ...] = (MotionName.WALKING, MotionName.RUNNING, MotionName.HEAD)
    duration: float = 10.0
    room_size: tuple[float, float, float] = (8.0, 6.0, 3.0)
    texture: str = "mixed"
    n_boxes: int = 4
    texel_size: float = 0.01
    supersample: int = 1
    pixel_noise: float = 2.0
    vignetting: float = 0.15

    def __post_init__(self):
        _distinct("sequence.motions", self.motions, "motions (walking, running, head, flight)")
        _positive("sequence.duration", self.duration)
        for v in self.room_size:
            _positive("sequence.room_size", v)
        _count("sequence.n_boxes", self.n_boxes, 0)
        _positive("sequence.texel_size", self.texel_size)
        _count("sequence.supersample", self.supersample)
        _positive("sequence.pixel_noise", self.pixel_noise, strict=False)
        _positive("sequence.vignetting", self.vignetting, strict=False)


@dataclass(frozen=True)
class RenderedRig:
    """Forward-looking stereo VGA rig (:func:`visfm_gtsam.sim.make_rig`, no lens distortion).

    width, height px; focal px; baseline m; fps frames/s; row_time s per row
    (default: the paper's 10 ms readout of 480 rows; 0 = global shutter).
    """

    stereo: bool = True
    width: int = 640
    height: int = 480
    focal: float = 460.0
    baseline: float = 0.1
    fps: float = 30.0
    row_time: float = 10e-3 / 480

    def __post_init__(self):
        _count("rig.width", self.width, 16)
        _count("rig.height", self.height, 16)
        _positive("rig.focal", self.focal)
        _positive("rig.baseline", self.baseline)
        _positive("rig.fps", self.fps)
        _positive("rig.row_time", self.row_time, strict=False)


@dataclass(frozen=True)
class RenderedImu:
    """IMU rate (Hz) and error model (:class:`~visfm_gtsam.sim.ImuNoise`): densities per sqrt(Hz), initial
    biases in gtsam sign (measured = true + bias; defaults: :data:`visfm_gtsam.sim.rendered.EUROC_LIKE_IMU`,
    EuRoC's densities), and the bias known to the estimators (:class:`KnownBias`)."""

    rate: float = 800.0
    gyro_noise_density: float = EUROC_LIKE_IMU.gyro_noise_density   # rad/s/sqrt(Hz)
    acc_noise_density: float = EUROC_LIKE_IMU.acc_noise_density     # m/s^2/sqrt(Hz)
    gyro_random_walk: float = EUROC_LIKE_IMU.gyro_random_walk       # rad/s^2/sqrt(Hz)
    acc_random_walk: float = EUROC_LIKE_IMU.acc_random_walk         # m/s^3/sqrt(Hz)
    gyro_bias: tuple[float, float, float] = EUROC_LIKE_IMU.gyro_bias  # rad/s
    acc_bias: tuple[float, float, float] = EUROC_LIKE_IMU.acc_bias    # m/s^2
    known_bias: KnownBias = KnownBias.INITIAL

    def __post_init__(self):
        _positive("imu.rate", self.rate)
        for name in ("gyro_noise_density", "acc_noise_density", "gyro_random_walk", "acc_random_walk"):
            _positive(f"imu.{name}", getattr(self, name), strict=False)
        for name in ("gyro_bias", "acc_bias"):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ConfigError(f"imu.{name}", "three finite numbers", repr(getattr(self, name)))


@dataclass(frozen=True)
class TrackerSettings:
    """The front end of the experiment and its quality measure.

    tracker: the front end itself, the :class:`visfm_gtsam.frontend.FrontendConfig` that ``visfm
    track`` and ``visfm vio`` take (its ``stereo`` follows ``rig.stereo``); outlier_px: an
    observation farther than this from its exact correspondence is an outlier; without_ransac: also
    run the same tracker with RANSAC off (``FrontendConfig.ransac`` false: the "before" rate).
    """

    tracker: FrontendConfig = field(default_factory=FrontendConfig)
    outlier_px: float = 2.0
    without_ransac: bool = True

    def __post_init__(self):
        if not isinstance(self.tracker, FrontendConfig):
            raise ConfigError("frontend.tracker", "a FrontendConfig mapping", type(self.tracker).__name__)
        _positive("frontend.outlier_px", self.outlier_px)

    @property
    def max_tracks(self) -> int:
        return self.tracker.max_tracks


@dataclass(frozen=True)
class RenderedWindows:
    """Windows of ``n_frames`` frames every ``stride`` (N_f) frames, one every ``step`` frames;
    slower than ``min_speed`` m/s (true speed at the first frame) discarded."""

    n_frames: int = 5
    stride: int = 3
    step: int = 1
    min_speed: float = 0.01

    def __post_init__(self):
        _count("windows.n_frames", self.n_frames, 2)
        _count("windows.stride", self.stride)
        _count("windows.step", self.step)
        _positive("windows.min_speed", self.min_speed, strict=False)


@dataclass(frozen=True)
class RenderedSolvers:
    """Closed forms: names; gravity: |g0| enforced (m/s^2); backend of p2o."""

    names: tuple[SolverName, ...] = (SolverName.P2O, SolverName.O2O)
    gravity: float = 9.81
    backend: Backend = Backend.NUMBA

    def __post_init__(self):
        _distinct("solvers.names", self.names, "solvers (p2o, o2o)")
        _positive("solvers.gravity", self.gravity)


@dataclass(frozen=True)
class RenderedLm:
    """Refinement of every closed form: losses; cauchy_k in sigmas; pixel_sigma px;
    max_iterations; estimate_gyro_bias / estimate_acc_bias (false: held at the known value)."""

    losses: tuple[LossName, ...] = (LossName.GAUSSIAN, LossName.CAUCHY)
    cauchy_k: float = 2.0
    pixel_sigma: float = 1.0
    max_iterations: int = 15
    estimate_gyro_bias: bool = False
    estimate_acc_bias: bool = False

    def __post_init__(self):
        if len(set(self.losses)) != len(self.losses):
            raise ConfigError("lm.losses", "a list of distinct losses (gaussian, cauchy)", repr(self.losses))
        _positive("lm.cauchy_k", self.cauchy_k)
        _positive("lm.pixel_sigma", self.pixel_sigma)
        _count("lm.max_iterations", self.max_iterations)


@dataclass(frozen=True)
class VioSettings:
    """VIO baseline: enabled; pixel_sigma px and cauchy_k of its projection factors."""

    enabled: bool = True
    pixel_sigma: float = 1.0
    cauchy_k: float = 2.0

    def __post_init__(self):
        _positive("vio.pixel_sigma", self.pixel_sigma)
        _positive("vio.cauchy_k", self.cauchy_k)


@dataclass(frozen=True)
class RenderedConfig:
    """Table I / Fig. 5: closed forms, refinements and VIO on front-end tracks of rendered sequences."""

    seed: int = 2024
    sequence: RenderedScene = field(default_factory=RenderedScene)
    rig: RenderedRig = field(default_factory=RenderedRig)
    imu: RenderedImu = field(default_factory=RenderedImu)
    frontend: TrackerSettings = field(default_factory=TrackerSettings)
    windows: RenderedWindows = field(default_factory=RenderedWindows)
    solvers: RenderedSolvers = field(default_factory=RenderedSolvers)
    lm: RenderedLm = field(default_factory=RenderedLm)
    vio: VioSettings = field(default_factory=VioSettings)


def method_names(cfg: RenderedConfig) -> list[tuple[str, str, str]]:
    """(method, solver, refinement) in row order: closed forms, their refinements per loss, vio."""
    out = [(s.value, s.value, "none") for s in cfg.solvers.names]
    out += [(f"{s.value}_{loss.value}", s.value, loss.value) for s in cfg.solvers.names for loss in cfg.lm.losses]
    if cfg.vio.enabled:
        out.append(("vio", "vio", "none"))
    return out


#: the paper's Table I: method -> motion -> (velocity error %, gravity error deg)
PAPER_TABLE_I = {
    "o2o": {"walking": (2.98, 0.147), "running": (5.01, 0.607), "head": (9.82, 0.216)},
    "p2o": {"walking": (2.76, 0.143), "running": (2.42, 0.339), "head": (6.52, 0.205)},
    "o2o_gaussian": {"walking": (2.77, 0.141), "running": (0.45, 0.145), "head": (5.40, 0.164)},
    "p2o_gaussian": {"walking": (2.77, 0.140), "running": (0.45, 0.145), "head": (5.40, 0.163)},
    "o2o_cauchy": {"walking": (2.72, 0.124), "running": (2.96, 0.313), "head": (4.77, 0.149)},
    "p2o_cauchy": {"walking": (2.71, 0.125), "running": (0.62, 0.166), "head": (4.76, 0.148)},
    "vio": {"walking": (3.05, 0.099), "running": (3.84, 0.258), "head": (4.85, 0.151)},
}
#: the paper's sequence names
MOTION_LABELS = {"walking": "WALKING", "running": "RUNNING", "head": "HEADMOVING", "flight": "FLIGHT"}
PAPER_LABELS = {"o2o": "o2o closed-form", "p2o": "p2o closed-form", "o2o_gaussian": "o2o refined",
                "p2o_gaussian": "p2o refined", "o2o_cauchy": "o2o refined (Cauchy)",
                "p2o_cauchy": "p2o refined (Cauchy)", "vio": "VIO (paper: Kalman filter; here: iSAM2 from truth)"}


# ------------------------------------------------------------------ sequences


def _motion_seeds(seed: int, motion: MotionName) -> tuple[int, np.random.Generator]:
    """(sequence seed for make_sequence, image-noise generator) of one motion."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(MOTIONS.index(motion.value),))
    a, b = ss.spawn(2)
    return int(a.generate_state(1, np.uint32)[0]), np.random.default_rng(b)


def _make_rig(rc: RenderedRig):
    from ..sim import make_rig

    return make_rig(stereo=rc.stereo, baseline=rc.baseline, focal=rc.focal, width=rc.width, height=rc.height,
                    row_time=rc.row_time)


@functools.lru_cache(maxsize=4)
def _sequence(cfg: RenderedConfig, motion: MotionName):
    """The motion's RenderedSequence (nothing rendered yet; cached per process)."""
    from ..sim import ImuNoise
    from ..sim.rendered import make_sequence

    im, sc = cfg.imu, cfg.sequence
    noise = ImuNoise(gyro_noise_density=im.gyro_noise_density, gyro_random_walk=im.gyro_random_walk,
                     acc_noise_density=im.acc_noise_density, acc_random_walk=im.acc_random_walk,
                     gyro_bias=tuple(im.gyro_bias), acc_bias=tuple(im.acc_bias))
    seq_seed, _ = _motion_seeds(cfg.seed, motion)
    return make_sequence(motion=motion.value, duration=sc.duration, fps=cfg.rig.fps, imu_rate=im.rate,
                         rig=_make_rig(cfg.rig), imu_noise=noise, pixel_noise=sc.pixel_noise, seed=seq_seed,
                         room_size=sc.room_size, texture=sc.texture, n_boxes=sc.n_boxes, texel_size=sc.texel_size,
                         supersample=sc.supersample, vignetting=sc.vignetting)


def _window_starts(cfg: RenderedConfig, seq) -> np.ndarray:
    w = cfg.windows
    n = seq.frame_times.shape[0]
    span = (w.n_frames - 1) * w.stride
    starts = np.arange(0, max(n - span, 0), w.step)
    if starts.size == 0:
        return starts
    speed = np.linalg.norm(seq.traj.velocity(seq.frame_times[starts]), axis=1)
    return starts[speed >= w.min_speed]


def _known_bias(cfg: RenderedConfig, seq) -> tuple[np.ndarray, np.ndarray]:
    """(gyro, acc) bias (K, 3) subtracted from the IMU samples."""
    k = cfg.imu.known_bias
    if k is KnownBias.EXACT:
        return seq.gyro_bias, seq.acc_bias
    z = np.zeros_like(seq.gyro_bias)
    if k is KnownBias.NONE:
        return z, z
    return z + seq.gyro_bias[0], z + seq.acc_bias[0]


# ------------------------------------------------------------------ tasks


@dataclass(frozen=True)
class RenderedTask:
    """One motion: render, track, every window, every method."""

    cfg: RenderedConfig
    motion: MotionName
    n_windows: int

    @property
    def key(self) -> str:
        return self.motion.value

    @property
    def n_rows(self) -> int:
        return self.n_windows * len(method_names(self.cfg))


RENDERED_COLUMNS: tuple[tuple[str, type], ...] = (
    ("task", str), ("motion", str), ("seed", int), ("window_id", int), ("t0", float), ("speed", float),
    ("n_frames", int), ("stride", int), ("integration_time", float),
    ("method", str), ("solver", str), ("refinement", str), ("status", str), ("lm_status", str),
    ("iterations", int), ("converged", bool),
    ("v_err_pct", float), ("v_abs_err", float), ("speed_err_pct", float), ("g_err_deg", float), ("t_ms", float),
    ("n_obs", int), ("n_tracks", int),
    ("trk_n", int), ("trk_err_mean_px", float), ("trk_err_median_px", float), ("trk_outliers", int),
    ("trk_n_noransac", int), ("trk_err_mean_px_noransac", float), ("trk_outliers_noransac", int),
    ("seq_frames", int), ("seq_tracks_per_frame", float), ("seq_track_len_mean", float),
    ("seq_track_len_median", float), ("seq_tracks_ge_window_pct", float),
    ("seq_f2f_err_median_px", float), ("seq_f2f_err_mean_px", float), ("seq_f2f_err_p95_px", float),
    ("seq_stereo_err_median_px", float), ("seq_stereo_err_mean_px", float), ("seq_stereo_match_pct", float),
    ("seq_ransac_rejected_pct", float), ("seq_render_s", float), ("seq_track_ms", float), ("seq_vio_resets", int),
)


def describe_rendered(cfg: RenderedConfig) -> dict:
    """Frames and windows per motion for meta.json."""
    out = {}
    for m in cfg.sequence.motions:
        seq = _sequence(cfg, m)
        out[f"{m.value}_frames"] = int(seq.frame_times.shape[0])
        out[f"{m.value}_windows"] = int(_window_starts(cfg, seq).size)
    return out


def rendered_tasks(cfg: RenderedConfig) -> list[RenderedTask]:
    return [RenderedTask(cfg, m, int(_window_starts(cfg, _sequence(cfg, m)).size)) for m in cfg.sequence.motions]


class _TrackLog:
    """Per frame: camera-0 ids, pixels and exact world points; camera-1 ids and pixels."""

    def __init__(self):
        self.ids0, self.uv0, self.P0, self.ids1, self.uv1 = [], [], [], [], []

    def add(self, tracker, seq, t: float):
        from ..sim.render import cast_pixels

        ids, uv = tracker.pixels(0)
        P, _, _, _ = cast_pixels(seq.scene, seq.traj, seq.rig[0], t, uv) if ids.size else (np.zeros((0, 3)),) * 4
        self.ids0.append(ids)
        self.uv0.append(uv)
        self.P0.append(P)
        if len(seq.rig) > 1 and tracker.config.stereo:
            ids1, uv1 = tracker.pixels(1)
        else:
            ids1, uv1 = np.zeros(0, np.int64), np.zeros((0, 2))
        self.ids1.append(ids1)
        self.uv1.append(uv1)


def _project(seq, cam: int, t: float, P: np.ndarray) -> np.ndarray:
    """Exact pixels (n, 2) of world points P in camera ``cam`` of the frame at t (NaN: not projectable)."""
    from ..sim.render import project_visible

    if P.shape[0] == 0:
        return np.zeros((0, 2))
    ok = np.all(np.isfinite(P), axis=1)
    out = np.full((P.shape[0], 2), np.nan)
    if np.any(ok):
        uv, _, _ = project_visible(seq.scene, seq.traj, seq.rig[cam], t, P[ok])
        out[ok] = uv
    return out


def _errors(uv: np.ndarray, uv_exact: np.ndarray) -> np.ndarray:
    """Pixel distances; inf where the exact correspondence does not exist."""
    e = np.linalg.norm(uv - uv_exact, axis=1)
    return np.where(np.isfinite(e), e, np.inf)


def _sequence_quality(log: _TrackLog, seq, span: int) -> dict:
    """Frame-to-frame and stereo errors (px), track lengths (frames; the share >= ``span``, a window's
    frame span), tracks per frame."""
    ft = seq.frame_times
    f2f, stereo = [], []
    lengths: dict[int, int] = {}
    for k in range(len(log.ids0)):
        ids = log.ids0[k]
        for i in ids:
            lengths[int(i)] = lengths.get(int(i), 0) + 1
        if k > 0 and ids.size and log.ids0[k - 1].size:
            _, a, b = np.intersect1d(log.ids0[k - 1], ids, return_indices=True)
            if a.size:
                f2f.append(_errors(log.uv0[k][b], _project(seq, 0, float(ft[k]), log.P0[k - 1][a])))
        if log.ids1[k].size:
            _, a, b = np.intersect1d(ids, log.ids1[k], return_indices=True)
            stereo.append(_errors(log.uv1[k][b], _project(seq, 1, float(ft[k]), log.P0[k][a])))
    f2f = np.concatenate(f2f) if f2f else np.zeros(0)
    stereo = np.concatenate(stereo) if stereo else np.zeros(0)
    lens = np.array(list(lengths.values()), float)

    def stat(x, f):
        x = x[np.isfinite(x)]
        return float(f(x)) if x.size else float("nan")

    n0 = sum(i.size for i in log.ids0)
    n1 = sum(i.size for i in log.ids1)
    return {"seq_frames": len(log.ids0), "seq_tracks_per_frame": n0 / max(len(log.ids0), 1),
            "seq_track_len_mean": stat(lens, np.mean), "seq_track_len_median": stat(lens, np.median),
            "seq_tracks_ge_window_pct": 100.0 * float(np.mean(lens >= span)) if lens.size else float("nan"),
            "seq_f2f_err_median_px": stat(f2f, np.median), "seq_f2f_err_mean_px": stat(f2f, np.mean),
            "seq_f2f_err_p95_px": stat(f2f, lambda x: np.percentile(x, 95)),
            "seq_stereo_err_median_px": stat(stereo, np.median), "seq_stereo_err_mean_px": stat(stereo, np.mean),
            "seq_stereo_match_pct": 100.0 * n1 / max(n0, 1)}


def _window_quality(log: _TrackLog, seq, idx, outlier_px: float) -> tuple[int, float, float, int]:
    """(observations checked, mean and median error px, outliers) of one window: every observation
    against the exact correspondence of its track's first camera-0 observation in the window."""
    ft = seq.frame_times
    ref_ids = np.zeros(0, np.int64)
    ref_P = np.zeros((0, 3))
    errs = []
    for k in idx:
        t = float(ft[k])
        ids, P = log.ids0[k], log.P0[k]
        seen = np.isin(ids, ref_ids)
        if np.any(seen):
            pos = np.searchsorted(ref_ids, ids[seen])
            errs.append(_errors(log.uv0[k][seen], _project(seq, 0, t, ref_P[pos])))
        if np.any(~seen):
            ref_ids = np.concatenate([ref_ids, ids[~seen]])
            ref_P = np.concatenate([ref_P, P[~seen]])
            order = np.argsort(ref_ids)
            ref_ids, ref_P = ref_ids[order], ref_P[order]
        ids1 = log.ids1[k]
        m = np.isin(ids1, ref_ids)
        if np.any(m):
            pos = np.searchsorted(ref_ids, ids1[m])
            errs.append(_errors(log.uv1[k][m], _project(seq, 1, t, ref_P[pos])))
    e = np.concatenate(errs) if errs else np.zeros(0)
    fin = e[np.isfinite(e)]
    return (int(e.size), float(fin.mean()) if fin.size else float("nan"),
            float(np.median(fin)) if fin.size else float("nan"), int(np.sum(e > outlier_px)))


def _state_row(v0, g0, v_true, g_true) -> dict:
    v0, g0 = np.asarray(v0, float), np.asarray(g0, float)
    if not (np.all(np.isfinite(v0)) and np.all(np.isfinite(g0))):
        nan = float("nan")
        return {"v_err_pct": nan, "v_abs_err": nan, "speed_err_pct": nan, "g_err_deg": nan}
    sp = max(float(np.linalg.norm(v_true)), 1e-12)
    return {"v_err_pct": 100.0 * velocity_error(v0, v_true), "v_abs_err": float(np.linalg.norm(v0 - v_true)),
            "speed_err_pct": 100.0 * (float(np.linalg.norm(v0)) / sp - 1.0),
            "g_err_deg": gravity_error_deg(g0, g_true)}


def _run_vio(cfg: RenderedConfig, seq, imu, frames, starts, residual_bias):
    """Online VIO estimates (v0, g0 in the estimated body frame) at the window start frames; resets."""
    from ..vio.smoother import SmootherConfig, VioSmoother

    traj = seq.traj
    W = traj.world_R.T  # traj world -> the smoother's (gravity along -z)
    t0 = float(seq.frame_times[0])
    R = W @ traj.rotation(t0)[0]
    sc = SmootherConfig(pixel_sigma=cfg.vio.pixel_sigma, cauchy_k=cfg.vio.cauchy_k,
                        default_focal=cfg.rig.focal)
    bg, ba = residual_bias
    sm = VioSmoother.from_state(seq.rig, t0, R, W @ traj.position(t0)[0], W @ traj.velocity(t0)[0], ba, bg,
                                config=sc, gravity=float(np.linalg.norm(traj.g_world)), imu=imu)
    g_w = np.array([0.0, 0.0, -float(np.linalg.norm(traj.g_world))])
    est = {0: sm.estimate()}
    want = set(int(s) for s in starts)
    timing = {}
    for k in range(1, len(frames)):
        f = frames[k]
        a = time.perf_counter()
        e = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
        if k in want:
            est[k] = e
            timing[k] = time.perf_counter() - a
    out = {}
    for k in want:
        e = est[k]
        out[k] = (e.R_wb.T @ e.v_w, e.R_wb.T @ g_w, 1e3 * timing.get(k, 0.0))
    return out, int(sm.stats.get("resets", 0))


def execute_rendered(task: RenderedTask) -> list[dict]:
    """Rows of one motion: windows x methods (see the module doc)."""
    from ..frontend import FeatureTracker
    from ..graph import GraphConfig, RefineConfig, refine
    from ..types import ImuData
    from ..vio.initialise import frames_window

    _ensure_warm()
    cfg, motion = task.cfg, task.motion
    seq = _sequence(cfg, motion)
    seq_seed, rng_pix = _motion_seeds(cfg.seed, motion)
    bg_known, ba_known = _known_bias(cfg, seq)
    imu = ImuData(seq.imu.t, seq.imu.gyro - bg_known, seq.imu.acc - ba_known)
    residual = (seq.gyro_bias[0] - bg_known[0], seq.acc_bias[0] - ba_known[0])
    fc = replace(cfg.frontend.tracker, stereo=cfg.rig.stereo)
    trackers = [FeatureTracker(seq.rig, fc)]
    if cfg.frontend.without_ransac:
        trackers.append(FeatureTracker(seq.rig, replace(fc, ransac=False)))
    logs = [_TrackLog() for _ in trackers]
    frames = []
    t_render = 0.0
    it = seq.frames(rng=rng_pix)
    while True:
        a = time.perf_counter()
        item = next(it, None)
        t_render += time.perf_counter() - a
        if item is None:
            break
        t, images = item
        for j, (tr, log) in enumerate(zip(trackers, logs)):
            fr = tr.process(t, images, imu)
            if j == 0:
                frames.append(fr)
            log.add(tr, seq, t)
    st = trackers[0].stats
    w = cfg.windows
    seq_row = _sequence_quality(logs[0], seq, (w.n_frames - 1) * w.stride + 1)
    seq_row.update({"seq_ransac_rejected_pct": 100.0 * st.rejected_ransac / max(st.tracked, 1),
                    "seq_render_s": t_render, "seq_track_ms": 1e3 * sum(st.time_s.values()) / max(st.frames, 1)})
    starts = _window_starts(cfg, seq)
    vio_est, resets = (_run_vio(cfg, seq, imu, frames, starts, residual) if cfg.vio.enabled else ({}, 0))
    seq_row["seq_vio_resets"] = resets
    traj = seq.traj
    methods = method_names(cfg)
    losses = {LossName.GAUSSIAN.value: None, LossName.CAUCHY.value: cfg.lm.cauchy_k}
    rcs = {name: RefineConfig(graph=GraphConfig(pixel_sigma=cfg.lm.pixel_sigma, cauchy_k=k,
                                                estimate_gyro_bias=cfg.lm.estimate_gyro_bias,
                                                estimate_acc_bias=cfg.lm.estimate_acc_bias,
                                                default_focal=cfg.rig.focal),
                              max_iterations=cfg.lm.max_iterations, compute_marginals=False)
           for name, k in losses.items()}
    t_int = (w.n_frames - 1) * w.stride / cfg.rig.fps
    rows = []
    for s in starts:
        s = int(s)
        idx = s + w.stride * np.arange(w.n_frames)
        t0 = float(seq.frame_times[s])
        R0 = traj.rotation(t0)[0]
        v_true, g_true = R0.T @ traj.velocity(t0)[0], R0.T @ traj.g_world
        window = frames_window(imu, seq.rig, frames[s: idx[-1] + 1], w.stride)
        q = _window_quality(logs[0], seq, idx, cfg.frontend.outlier_px)
        qn = _window_quality(logs[1], seq, idx, cfg.frontend.outlier_px) if len(logs) > 1 else (0, math.nan, 0, 0)
        base = {"task": task.key, "motion": motion.value, "seed": seq_seed, "window_id": s, "t0": t0,
                "speed": float(np.linalg.norm(v_true)), "n_frames": w.n_frames, "stride": w.stride,
                "integration_time": t_int,
                "n_obs": len(window.obs) if window is not None else 0,
                "n_tracks": int(np.unique(window.obs.point_id).size) if window is not None else 0,
                "trk_n": q[0], "trk_err_mean_px": q[1], "trk_err_median_px": q[2], "trk_outliers": q[3],
                "trk_n_noransac": qn[0], "trk_err_mean_px_noransac": qn[1], "trk_outliers_noransac": qn[3],
                **seq_row}
        closed = {}
        for method, solver, refinement in methods:
            row = {**base, "method": method, "solver": solver, "refinement": refinement, "lm_status": "",
                   "iterations": 0, "converged": False}
            if solver == "vio":
                v0, g0, ms = vio_est[s]
                rows.append({**row, "status": "ok", "t_ms": ms, **_state_row(v0, g0, v_true, g_true)})
                continue
            if window is None:
                rows.append({**row, "status": "no_tracks", "t_ms": float("nan"),
                             **_state_row([np.nan] * 3, [np.nan] * 3, v_true, g_true)})
                continue
            if refinement == "none":
                f = solve_p2o if solver == "p2o" else solve_o2o
                a = time.perf_counter()
                res = f(window, acc_bias=False, gravity=cfg.solvers.gravity, gates=NO_GATES,
                        backend=cfg.solvers.backend.value)
                ms = 1e3 * (time.perf_counter() - a)
                closed[solver] = res
                rows.append({**row, "status": str(res.status), "t_ms": ms, **_state_row(res.v0, res.g0, v_true,
                                                                                        g_true)})
                continue
            seed = closed[solver]
            if not (np.all(np.isfinite(seed.v0)) and np.all(np.isfinite(seed.g0))):
                rows.append({**row, "status": "no_seed", "t_ms": float("nan"),
                             **_state_row(seed.v0, seed.g0, v_true, g_true)})
                continue
            a = time.perf_counter()
            rr = refine(window, seed, rcs[refinement])
            ms = 1e3 * (time.perf_counter() - a)
            err = _state_row(rr.v0, rr.g0, v_true, g_true)
            rows.append({**row, "status": "ok" if math.isfinite(err["v_err_pct"]) else str(rr.status),
                         "lm_status": str(rr.status), "iterations": int(rr.iterations),
                         "converged": bool(rr.converged), "t_ms": ms, **err})
    return rows


# ------------------------------------------------------------------ report


def _mean(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _median(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def summarise_rendered(cfg: RenderedConfig, rows: list[dict]) -> dict[str, list[dict]]:
    """{"summary", "ratios", "table1", "tracker"} rows (see the module doc)."""
    motions = [m.value for m in cfg.sequence.motions]
    methods = method_names(cfg)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["motion"], r["method"]), []).append(r)
    summary = []
    for m in motions:
        for method, solver, refinement in methods:
            g = groups.get((m, method), [])
            if not g:
                continue
            refined = refinement != "none"
            summary.append({
                "motion": m, "method": method, "solver": solver, "refinement": refinement, "windows": len(g),
                "n_not_ok": sum(r["status"] != "ok" for r in g),
                "v_err_pct_mean": _mean([r["v_err_pct"] for r in g]),
                "v_err_pct_median": _median([r["v_err_pct"] for r in g]),
                "v_abs_err_mean": _mean([r["v_abs_err"] for r in g]),
                "speed_err_pct_mean": _mean([r["speed_err_pct"] for r in g]),
                "g_err_deg_mean": _mean([r["g_err_deg"] for r in g]),
                "g_err_deg_median": _median([r["g_err_deg"] for r in g]),
                "iterations_mean": _mean([r["iterations"] for r in g]) if refined else float("nan"),
                "converged_pct": 100.0 * float(np.mean([r["converged"] for r in g])) if refined else float("nan"),
                "t_ms_median": _median([r["t_ms"] for r in g])})
    index = {(o["motion"], o["method"]): o for o in summary}
    ratios = []
    for m in motions:
        for suffix in [""] + [f"_{loss.value}" for loss in cfg.lm.losses]:
            a, b = index.get((m, f"p2o{suffix}")), index.get((m, f"o2o{suffix}"))
            if a is None or b is None:
                continue
            out = {"motion": m, "refinement": suffix[1:] or "none"}
            for k in ("v_err_pct", "g_err_deg"):
                den = b[f"{k}_mean"]
                out[f"{k}_ratio"] = a[f"{k}_mean"] / den if den and math.isfinite(den) else float("nan")
            ratios.append(out)
    table = []
    for method, _, _ in methods:
        out = {"method": method, "label": PAPER_LABELS.get(method, method)}
        for m in motions:
            o = index.get((m, method))
            out[f"{m}_v_pct"] = o["v_err_pct_mean"] if o else float("nan")
            out[f"{m}_g_deg"] = o["g_err_deg_mean"] if o else float("nan")
            paper = PAPER_TABLE_I.get(method, {}).get(m)
            out[f"{m}_paper_v_pct"] = paper[0] if paper else float("nan")
            out[f"{m}_paper_g_deg"] = paper[1] if paper else float("nan")
        table.append(out)
    tracker = []
    first_method = methods[0][0] if methods else None
    for m in motions:
        g = groups.get((m, first_method), [])
        if not g:
            continue
        r0 = g[0]
        n, n_out = sum(r["trk_n"] for r in g), sum(r["trk_outliers"] for r in g)
        nn, nn_out = sum(r["trk_n_noransac"] for r in g), sum(r["trk_outliers_noransac"] for r in g)
        out = {"motion": m, "frames": r0["seq_frames"], "windows": len(g),
               "tracks_per_frame": r0["seq_tracks_per_frame"], "track_len_mean": r0["seq_track_len_mean"],
               "track_len_median": r0["seq_track_len_median"], "tracks_ge_window_pct": r0["seq_tracks_ge_window_pct"],
               "f2f_err_median_px": r0["seq_f2f_err_median_px"], "f2f_err_mean_px": r0["seq_f2f_err_mean_px"],
               "f2f_err_p95_px": r0["seq_f2f_err_p95_px"], "stereo_err_median_px": r0["seq_stereo_err_median_px"],
               "stereo_err_mean_px": r0["seq_stereo_err_mean_px"], "stereo_match_pct": r0["seq_stereo_match_pct"],
               "window_obs": n, "window_err_mean_px": _mean([r["trk_err_mean_px"] for r in g]),
               "window_err_median_px": _median([r["trk_err_median_px"] for r in g]),
               "outlier_pct_after_ransac": 100.0 * n_out / n if n else float("nan"),
               "outlier_pct_without_ransac": 100.0 * nn_out / nn if nn else float("nan"),
               "ransac_rejected_pct": r0["seq_ransac_rejected_pct"], "render_s": r0["seq_render_s"],
               "track_ms_per_frame": r0["seq_track_ms"], "vio_resets": r0["seq_vio_resets"]}
        tracker.append(out)
    return {"summary": summary, "ratios": ratios, "table1": table, "tracker": tracker}


#: methods drawn in the Fig. 5 plot: (method, colour, line style)
FIG5_METHODS = (("o2o", "#d0342c", "-"), ("p2o", "#1f5fbf", "-"), ("o2o_cauchy", "#f08a84", "--"),
                ("p2o_cauchy", "#7fa7e6", "--"), ("vio", "#222222", ":"))


def plot_rendered(cfg: RenderedConfig, rows: list[dict], path: Path, title: str) -> Path:
    """Fig. 5: per-window absolute velocity error (m/s) and gravity error (deg) over time, one column per motion."""
    from .plots import _figure

    motions = [m.value for m in cfg.sequence.motions]
    fig = _figure(4.6 * len(motions), 6.0)
    axes = np.array(fig.subplots(2, len(motions), squeeze=False))
    have = {r["method"] for r in rows}
    for j, m in enumerate(motions):
        for method, colour, style in FIG5_METHODS:
            if method not in have:
                continue
            sel = sorted((r for r in rows if r["motion"] == m and r["method"] == method), key=lambda r: r["t0"])
            t = [r["t0"] for r in sel]
            for i, (k, lab) in enumerate((("v_abs_err", "velocity error (m/s)"), ("g_err_deg", "gravity error (deg)"))):
                ax = axes[i, j]
                ax.plot(t, [r[k] for r in sel], color=colour, linestyle=style, linewidth=1.0,
                        label=PAPER_LABELS.get(method, method).split(" (paper")[0])
                ax.set_ylabel(lab)
        axes[0, j].set_title(f"{MOTION_LABELS.get(m, m)} ({m})", fontsize=10)
        axes[1, j].set_xlabel("window start t0 (s)")
        for i in range(2):
            axes[i, j].grid(True, alpha=0.3)
            axes[i, j].set_ylim(bottom=0)
    axes[0, 0].legend(fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    # ~1700 noisy line segments: a 128-colour palette keeps the file at a third of its size
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    buf.seek(0)
    Image.open(buf).convert("RGB").quantize(colors=128).save(path, format="PNG", optimize=True)
    return Path(path)


def report_rendered(cfg: RenderedConfig, rows: list[dict], folder: Path) -> list[Path]:
    from .tables import write_csv

    s = summarise_rendered(cfg, rows)
    files = [write_csv(folder / "summary.csv", s["summary"]), write_csv(folder / "summary_ratios.csv", s["ratios"]),
             write_csv(folder / "summary_table1.csv", s["table1"]),
             write_csv(folder / "summary_tracker.csv", s["tracker"])]
    w, r = cfg.windows, cfg.rig
    sub = (f"{w.n_frames} {'stereo' if r.stereo else 'mono'} {'rolling' if r.row_time > 0 else 'global'}-shutter "
           f"{r.width}x{r.height} frames, N_f = {w.stride} ({(w.n_frames - 1) * w.stride / r.fps:.2f} s), "
           f"front-end tracks (<= {cfg.frontend.max_tracks}), IMU {cfg.imu.rate:g} Hz, "
           f"LM <= {cfg.lm.max_iterations} iterations; VIO: iSAM2 started from the true state")
    files.append(plot_rendered(cfg, rows, folder / "rendered.png",
                               f"Fig. 5: per-window errors on rendered sequences\n{sub}"))
    return files
