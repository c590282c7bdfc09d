"""Streaming initialisation policy + VIO: closed form -> LM -> iSAM2.

:class:`VioPipeline` consumes IMU samples and frames in time order:

1. Until initialised, every ``try_every`` frames it looks at the last frames:
   * static start: if the tracks have not moved over the last ``static_window``
     s (median displacement below ``static_px``) and the IMU shows no motion
     beyond vibration (:meth:`VioPipeline._static`), it initialises statically
     -- gravity from the mean specific force, zero velocity, gyroscope bias from
     the mean rate -- and the smoother takes over with zero-velocity
     constraints while the platform stays at rest;
   * otherwise the closed form on a sliding window of ``window_frames`` frames
     every ``window_stride`` frames: gyroscope bias by :func:`estimate_gyro_bias`,
     the p2o (or o2o) solve at that bias with the quality gates, then LM
     refinement; accepted only when the gates pass and LM converged, else it
     waits for the next attempt (the reasons are kept).
2. Once initialised, frames go to :class:`VioSmoother`.

One attempt on one window is :func:`.initialise.initialise_window`.

``run_vio`` drives it over recorded data and returns per-frame estimates and a
report (which policy fired, when, attempts, timings).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .._checks import check_bool, check_int, describe, finite_scalar
from ..closed_form import QualityGates
from ..errors import InputError
from ..graph.build import gravity_aligned_rotation
from ..graph.refine import RefineConfig
from ..states import StateTrajectory
from ..types import Frame, ImuData, Rig
from .initialise import INIT_REFINE, InitOutcome, frames_window, initialise_window
from .interpolate import final_estimate
from .smoother import FrameEstimate, SmootherConfig, VioSmoother, check_frame

__all__ = ["InitPolicyConfig", "VioConfig", "InitReport", "VioRun", "VioPipeline", "run_vio"]


@dataclass(frozen=True)
class InitPolicyConfig:
    """When and how to initialise (see module doc).  Units: s, m/s^2, rad/s, px."""

    window_frames: int = 10
    window_stride: int = 2
    try_every: int = 2
    solver: str = "p2o"
    estimate_gyro_bias: bool = True
    acc_bias: bool = False
    gates: QualityGates = field(default_factory=QualityGates)
    refine: RefineConfig = INIT_REFINE
    static_init: bool = True
    static_window: float = 0.5
    static_acc_std: float = 0.08
    static_gyro_std: float = 0.01
    static_px: float = 1.0
    static_min_tracks: int = 10
    static_vibration_acc_std: float = 0.3
    max_attempts: int | None = None

    def __post_init__(self):
        for name in ("window_frames", "window_stride", "try_every"):
            v = getattr(self, name)
            check_int(f"policy.{name}", v, minimum=3 if name == "window_frames" else 1,
                      expected="a positive integer (window_frames >= 3)")
        if self.solver not in ("p2o", "o2o"):
            raise InputError("policy.solver", "'p2o' or 'o2o'", repr(self.solver))
        check_int("policy.static_min_tracks", self.static_min_tracks, minimum=1)
        for name in ("static_window", "static_acc_std", "static_gyro_std", "static_px", "static_vibration_acc_std"):
            finite_scalar(f"policy.{name}", getattr(self, name), positive=True)
        for name in ("estimate_gyro_bias", "acc_bias", "static_init"):
            check_bool(f"policy.{name}", getattr(self, name))
        if not isinstance(self.gates, QualityGates):
            raise InputError("policy.gates", "a QualityGates", describe(self.gates))
        if not isinstance(self.refine, RefineConfig):
            raise InputError("policy.refine", "a RefineConfig", describe(self.refine))
        m = self.max_attempts
        check_int("policy.max_attempts", m, minimum=0, allow_none=True)


@dataclass(frozen=True)
class VioConfig:
    """Initialisation policy, smoother and the gravity magnitude (m/s^2) of a VIO run.

    smoother_tracks: after initialisation the smoother gets at most this many tracks of each
    frame (the oldest ones -- the smallest point ids of camera 0 --, with every camera's
    observations of them; None: all).  The closed form uses every track; a front end's 200
    tracks a frame are more than the smoother needs (on a rendered 20 s stereo flight, 120 tracks
    cost half the smoother's time at the same ATE: scripts/images_end_to_end.py).
    """

    policy: InitPolicyConfig = field(default_factory=InitPolicyConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    gravity: float = 9.81
    smoother_tracks: int | None = 120

    def __post_init__(self):
        if not isinstance(self.policy, InitPolicyConfig):
            raise InputError("policy", "an InitPolicyConfig", describe(self.policy))
        if not isinstance(self.smoother, SmootherConfig):
            raise InputError("smoother", "a SmootherConfig", describe(self.smoother))
        finite_scalar("gravity", self.gravity, positive=True)
        check_int("smoother_tracks", self.smoother_tracks, minimum=1, allow_none=True)


@dataclass(frozen=True, eq=False)
class InitReport:
    """How a run initialised.

    policy: "static" or "closed_form" (None if it never initialised); t: time of
    the accepted state (s, the data's clock from its start); attempts:
    closed-form attempts; failures: list of (t, status, reason) of the refused
    attempts; outcome: the accepted :class:`InitOutcome` of a closed-form
    initialisation (None for a static one); elapsed: s spent initialising.
    """

    policy: str | None
    t: float | None
    attempts: int
    failures: list
    outcome: InitOutcome | None = None
    elapsed: float = 0.0

    @property
    def window_t0(self) -> float | None:
        """t0 of the accepted closed-form window, s (None for a static start)."""
        return None if self.outcome is None else float(self.outcome.window.t0)

    @property
    def refine(self):
        """The accepted window's RefineResult (None for a static start)."""
        return None if self.outcome is None else self.outcome.refine


@dataclass(frozen=True, eq=False)
class VioRun:
    """A VIO run over recorded data.

    estimates: :class:`FrameEstimate` per frame after initialisation, each the
    estimate known when that frame arrived (the online estimate; :attr:`online`
    as a trajectory); keyframes: the smoothed keyframe states at the end of the
    run; smoothed: the final (smoothed) estimate at every frame of ``estimates``
    (:func:`final_estimate`); init: how it initialised; wall_time / data_duration s;
    stats: the smoother's counters.  Times are the data's clock from its start, s.
    """

    estimates: list
    init: InitReport
    wall_time: float
    data_duration: float
    stats: dict
    keyframes: StateTrajectory | None = None
    smoothed: StateTrajectory | None = None

    @property
    def online(self) -> StateTrajectory:
        """The online estimate (what was known when each frame arrived) as a trajectory."""
        return StateTrajectory.from_states(self.estimates)

    @property
    def real_time_factor(self) -> float:
        return self.data_duration / self.wall_time if self.wall_time > 0 else float("inf")

    def update_times(self) -> np.ndarray:
        return np.array([e.update_time for e in self.estimates])


class VioPipeline:
    """Initialisation policy followed by the smoother, fed in time order."""

    def __init__(self, rig: Rig, imu: ImuData, config: VioConfig = VioConfig()):
        if not isinstance(rig, Rig):
            raise InputError("rig", "a Rig", type(rig).__name__)
        if not isinstance(imu, ImuData):
            raise InputError("imu", "an ImuData", type(imu).__name__)
        if not isinstance(config, VioConfig):
            raise InputError("config", "a VioConfig", type(config).__name__)
        self.rig = rig
        self.imu = imu
        self.config = config
        self.smoother: VioSmoother | None = None
        self._frames: list = []
        self._n_frames = 0
        self._attempts = 0
        self._failures: list = []
        self._init_elapsed = 0.0
        self.init: InitReport = InitReport(None, None, 0, [])
        self._last_t = -np.inf
        self._focal = rig[0].focal_or(config.smoother.default_focal)

    # ---------------------------------------------------------------- static

    def _static(self, t: float) -> bool:
        """Whether the platform is at rest over the last ``static_window`` s.

        With at least ``static_min_tracks`` tracks common to the first and last frame of the window,
        the images decide: at rest when their median displacement (camera 0) is below ``static_px``
        and the 50 ms means of the specific force vary by less than ``static_vibration_acc_std``
        (a vehicle on the ground with its motors running shakes its IMU far above the raw
        thresholds -- EuRoC V1_01: 0.6-1.3 m/s^2 raw, 0.10-0.16 m/s^2 in 50 ms means -- while its
        images stay within 0.2 px).  Without enough tracks the raw IMU decides (standard deviations
        below ``static_acc_std`` and ``static_gyro_std``).
        """
        c = self.config.policy
        imu = self.imu
        m = (imu.t >= t - c.static_window) & (imu.t <= t)
        if m.sum() < 5 or t - imu.t[0] < c.static_window:
            return False
        fr = [f for f in self._frames if f.t >= t - c.static_window]
        if len(fr) < 2:
            return False
        a, b = fr[0], fr[-1]
        ma, mb = a.cam == 0, b.cam == 0
        common, ia, ib = np.intersect1d(a.point_id[ma], b.point_id[mb], return_indices=True)
        if common.size < c.static_min_tracks:
            return bool(imu.acc[m].std(axis=0).max() <= c.static_acc_std
                        and imu.gyro[m].std(axis=0).max() <= c.static_gyro_std)
        d = np.linalg.norm(a.xy[ma][ia] - b.xy[mb][ib], axis=1) * self._focal
        if not np.median(d) < c.static_px:
            return False
        acc = imu.acc[m]
        dt = float(np.median(np.diff(imu.t[m])))
        k = max(1, int(round(0.05 / dt)))
        n = acc.shape[0] // k * k
        if n < 2 * k:
            return bool(acc.std(axis=0).max() <= c.static_vibration_acc_std)
        means = acc[:n].reshape(-1, k, 3).mean(axis=1)
        return bool(means.std(axis=0).max() <= c.static_vibration_acc_std)

    def _static_init(self, t: float):
        c = self.config.policy
        imu = self.imu
        m = (imu.t >= t - c.static_window) & (imu.t <= t)
        f_mean = imu.acc[m].mean(axis=0)
        g_body = -f_mean / np.linalg.norm(f_mean) * self.config.gravity
        R_wb = gravity_aligned_rotation(g_body)
        bg = imu.gyro[m].mean(axis=0)
        self.smoother = VioSmoother.from_state(self.rig, t, R_wb, np.zeros(3), np.zeros(3), np.zeros(3), bg,
                                               sigmas=(0.02, 0.02, 1e-4, 1e-4, 1e-4, 1e-4, 0.01, 0.1, 0.002),
                                               config=self.config.smoother, gravity=self.config.gravity)
        self.smoother.add_imu(imu.t, imu.gyro, imu.acc)
        self.init = InitReport("static", float(t), self._attempts, list(self._failures),
                               elapsed=self._init_elapsed)

    # ---------------------------------------------------------------- dynamic

    def _try_closed_form(self):
        c = self.config.policy
        need = (c.window_frames - 1) * c.window_stride + 1
        if len(self._frames) < need:
            return False
        self._attempts += 1
        fr = self._frames[-need:]
        try:
            w = frames_window(self.imu, self.rig, fr, c.window_stride)
        except InputError as exc:
            self._failures.append((fr[-1].t, "input", str(exc)))
            return False
        if w is None:
            self._failures.append((fr[-1].t, "no_data", "no tracks in the window"))
            return False
        out = initialise_window(w, solver=c.solver, estimate_gyro=c.estimate_gyro_bias, acc_bias=c.acc_bias,
                                gravity=self.config.gravity, gates=c.gates, refine_config=c.refine)
        if not out.ok:
            self._failures.append((fr[-1].t, out.status, out.reason))
            return False
        rr = out.refine
        self.smoother = VioSmoother.from_refine(rr, out.window, self.config.smoother)  # tracks may be dropped
        self.smoother.add_imu(self.imu.t, self.imu.gyro, self.imu.acc)
        self.init = InitReport("closed_form", float(rr.keyframe_times[-1]), self._attempts, list(self._failures),
                               outcome=out, elapsed=self._init_elapsed)
        return True

    # ---------------------------------------------------------------- frames

    def _check(self, frame) -> Frame:
        """The frame as a validated :class:`Frame` (rig indices, one point per camera, after the previous frame)."""
        try:
            parts = (frame.t, frame.cam, frame.point_id, frame.xy, getattr(frame, "t_obs", None))
        except AttributeError:
            raise InputError("frame", "a Frame (t, cam, point_id, xy, t_obs)", describe(frame)) from None
        t, cam, pid, xy, t_obs = check_frame(self.rig, *parts, prefix="frame.")
        if t <= self._last_t:
            raise InputError("frame.t", f"a time after the previous frame {self._last_t!r} (frames in time order)",
                             repr(t))
        return frame if isinstance(frame, Frame) else Frame(t, cam, pid, xy, t_obs)

    def add_frame(self, frame) -> FrameEstimate | None:
        """Process one frame (an object with t, cam, point_id, xy, t_obs); None until initialised.

        Frames must come in strictly increasing time; a malformed frame raises
        InputError and is not kept.
        """
        frame = self._check(frame)
        self._last_t = float(frame.t)
        if self.smoother is not None:
            zv = self.init.policy == "static" and self._static(frame.t)
            self._frames.append(frame)
            self._frames = self._frames[-200:]
            f = _limit_tracks(frame, self.config.smoother_tracks)
            return self.smoother.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs, zero_velocity=zv)
        t_start = time.perf_counter()
        self._frames.append(frame)
        self._n_frames += 1
        c = self.config.policy
        keep = (c.window_frames - 1) * c.window_stride + 1
        done = False
        if c.static_init and self._static(frame.t):
            self._init_elapsed += time.perf_counter() - t_start
            self._static_init(frame.t)
            done = True
        elif self._n_frames % c.try_every == 0 and (c.max_attempts is None or self._attempts < c.max_attempts):
            done = self._try_closed_form()
            self._init_elapsed += time.perf_counter() - t_start
            if done:
                self.init = dataclasses.replace(self.init, elapsed=self._init_elapsed)
        self._frames = self._frames[-max(keep, 200):]
        if done:
            return self.smoother.estimate()
        return None


def _limit_tracks(frame: Frame, n: int | None) -> Frame:
    """``frame`` with at most ``n`` tracks: the smallest point ids seen by camera 0 (the oldest tracks of
    a front end, which numbers them in order of birth), all cameras' observations of them."""
    if n is None:
        return frame
    ids0 = np.unique(frame.point_id[frame.cam == 0])
    if ids0.size <= n:
        return frame
    keep = np.isin(frame.point_id, ids0[:n])
    return Frame(frame.t, frame.cam[keep], frame.point_id[keep], frame.xy[keep], frame.t_obs[keep])


def run_vio(imu: ImuData, rig: Rig, frames, config: VioConfig = VioConfig(), progress=None) -> VioRun:
    """Run the pipeline over recorded frames (each with t, cam, point_id, xy, t_obs), in time order.

    frames: a sequence or any iterable of frames (e.g. a :class:`visfm_gtsam.recording.FrameStream`,
    consumed as it is produced).  progress: optional callable wrapping the frame iterable (e.g. tqdm).
    """
    from collections.abc import Iterable, Mapping

    pipe = VioPipeline(rig, imu, config)
    if isinstance(frames, (str, bytes, Mapping)) or not isinstance(frames, Iterable):
        raise InputError("frames", "a sequence or iterable of Frame (t, cam, point_id, xy, t_obs) in time order",
                         describe(frames))
    if progress is not None and not callable(progress):
        raise InputError("progress", "None or a callable wrapping the frame iterable", describe(progress))
    t_start = time.perf_counter()
    estimates = []
    it = progress(frames) if progress is not None else frames
    t_first = t_last = None
    for f in it:
        t = getattr(f, "t", None)
        if isinstance(t, (int, float, np.number)) and t > imu.t[-1]:  # the IMU ends here
            t_last = float(imu.t[-1]) if t_first is not None else None
            break
        est = pipe.add_frame(f)
        t_first = pipe._last_t if t_first is None else t_first
        t_last = pipe._last_t
        if est is not None:
            estimates.append(est)
    wall = time.perf_counter() - t_start
    stats = dict(pipe.smoother.stats) if pipe.smoother is not None else {}
    kfs = pipe.smoother.keyframe_states() if pipe.smoother is not None else None
    smoothed = None
    if kfs is not None and estimates and len(kfs):
        smoothed = final_estimate(kfs, imu, StateTrajectory.from_states(estimates), config.gravity)
    return VioRun(estimates=estimates, init=pipe.init, wall_time=wall,
                  data_duration=float(t_last - t_first) if t_first is not None else 0.0, stats=stats, keyframes=kfs,
                  smoothed=smoothed)
