"""The VIO pipeline on a stream: initialisation policy, then the smoother.

:class:`VioPipeline` consumes IMU samples and frames in time order:

1. Until initialised, on every frame:
   * static start (``init.static_init``): if the tracks have not moved over the last
     ``static_window`` s (median displacement below ``static_px``) and the IMU shows no motion
     beyond vibration (:meth:`VioPipeline._static`), it initialises statically -- gravity from the
     mean specific force, zero velocity, gyroscope bias from the mean rate -- and the smoother takes
     over with zero-velocity constraints while the platform stays at rest;
   * otherwise, every ``try_every`` frames, the one initialisation policy
     (:func:`visfm_gtsam.vio.init_policy.initialise_from`, also ``visfm init``'s) on the frames
     from the current start frame: time offset, window growth, gates and LM.  Accepted when a
     window passes with its tilt std under the limit, when the whole growth schedule was solved,
     or ``stream_max_wait`` s after a window first passed (the best so far, flagged weak); a start
     refused at every size moves on to the newest frames.
2. Once initialised, frames -- shifted by the estimated camera-IMU time offset -- go to
   :class:`VioSmoother`.
3. ``init.time_offset.recheck_after`` s after initialisation, on a rig with a baseline (or with
   ``init.time_offset.single_camera``), the offset is estimated once more on a longer window of
   the recent frames (the smoother's gyroscope bias as the start) and, when it differs
   significantly from the offset in force, applied to the frames that follow
   (:class:`TimeOffsetRecheck`, ``VioRun.time_offset_recheck``).

``run_vio`` drives it over recorded data and returns per-frame estimates and a
report (which policy fired, when, attempts, the time offset, timings).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .._checks import describe
from ..errors import InputError
from ..graph.build import gravity_aligned_rotation, scaled_imu_noise
from ..states import StateTrajectory
from ..types import Frame, ImuData, Rig
from .config import InitConfig, VioConfig
from ..closed_form.time_offset import estimate_time_offset
from .init_policy import InitDecision, initialise_from
from .initialise import frames_window
from .initialise import InitOutcome
from .interpolate import final_estimate
from .smoother import FrameEstimate, VioSmoother, check_frame

__all__ = ["InitPolicyConfig", "VioConfig", "InitReport", "TimeOffsetRecheck", "VioRun", "VioObserver", "VioPipeline",
           "run_vio"]

#: The former name of the ``init`` section's type.
InitPolicyConfig = InitConfig


@dataclass(frozen=True, eq=False)
class InitReport:
    """How a run initialised.

    policy: "static" or "closed_form" (None if it never initialised); t: time of
    the accepted state (s, the data's clock from its start); attempts:
    closed-form attempts (windows solved); failures: list of (t, status, reason) of the refused
    attempts; outcome: the accepted :class:`InitOutcome` of a closed-form
    initialisation (None for a static one); elapsed: s spent initialising; decision: the
    :class:`InitDecision` that accepted it (None for a static start); time_offset: the camera-IMU
    offset applied to the frames, s (Kalibr's sign, total); time_offset_std (s or None) and
    time_offset_source ("estimated" | "calibration"); smoother_imu_noise_scale: the factor on the
    configured IMU noise the smoother runs with (``init.hand_over_imu_noise``: the accepted window's
    estimate; 1 otherwise).
    """

    policy: str | None
    t: float | None
    attempts: int
    failures: list
    outcome: InitOutcome | None = None
    elapsed: float = 0.0
    decision: InitDecision | None = None
    time_offset: float = 0.0
    time_offset_std: float | None = None
    time_offset_source: str = "calibration"
    smoother_imu_noise_scale: float = 1.0

    @property
    def window_t0(self) -> float | None:
        """t0 of the accepted closed-form window, s (None for a static start)."""
        return None if self.outcome is None else float(self.outcome.window.t0)

    @property
    def refine(self):
        """The accepted window's RefineResult (None for a static start)."""
        return None if self.outcome is None else self.outcome.refine

    @property
    def warnings(self) -> list[str]:
        return [] if self.decision is None else self.decision.warnings


@dataclass(frozen=True, eq=False)
class TimeOffsetRecheck:
    """The camera-IMU time offset estimated again once the run has a longer history.

    t: time of the frame that triggered it (s, the data's clock); window_s: the window's span, s;
    before: the total offset in force until then, s; time_offset: the new estimate, s (Kalibr's
    sign, total; ``before`` when not observable); std: its std, s (None when not observable);
    observable / reason: the estimate's verdict; applied: whether the frames after ``t`` use it (an
    observable estimate that differs from ``before`` by more than ``max(min_shift, significance x
    std)``); estimate: the :class:`TimeOffsetEstimate`.
    """

    t: float
    window_s: float
    before: float
    time_offset: float
    std: float | None
    observable: bool
    reason: str
    applied: bool
    estimate: object = None

    @property
    def note(self) -> str:
        """One line for a summary."""
        head = f"time offset re-estimated at t = {self.t:.2f} s on a {self.window_s:.1f} s window: "
        if not self.observable:
            return head + f"not observable ({self.reason}); kept {self.before * 1e3:+.2f} ms"
        got = f"{self.time_offset * 1e3:+.2f} ms +- {self.std * 1e3:.2f} ms"
        if self.applied:
            return head + f"{got}, applied from then on (was {self.before * 1e3:+.2f} ms)"
        if self.reason:
            return head + f"{got}, not applied ({self.reason}); kept {self.before * 1e3:+.2f} ms"
        return head + f"{got}, within its error of {self.before * 1e3:+.2f} ms (kept)"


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
    time_offset_recheck: TimeOffsetRecheck | None = None

    @property
    def online(self) -> StateTrajectory:
        """The online estimate (what was known when each frame arrived) as a trajectory."""
        return StateTrajectory.from_states(self.estimates)

    @property
    def real_time_factor(self) -> float:
        return self.data_duration / self.wall_time if self.wall_time > 0 else float("inf")

    def update_times(self) -> np.ndarray:
        return np.array([e.update_time for e in self.estimates])


class VioObserver:
    """What a run reports as it goes, for a caller that shows or records it (e.g.
    :class:`visfm_gtsam.viewer.RunLogger`, a Rerun recording).  Every method does nothing here:
    subclass it and override what you need, then pass it as ``observer`` to :class:`VioPipeline`
    or :func:`run_vio`.  Times are the data's clock from its start, s; the objects passed are the
    pipeline's own (read them, do not change them)."""

    def on_frame(self, frame: Frame) -> None:
        """A validated frame, before the pipeline uses it (its times as the front end gave them)."""

    def on_init_window(self, t: float, outcome: InitOutcome, attempt: dict) -> None:
        """One initialisation window solved at the frame time ``t``: its :class:`InitOutcome` and the
        policy's record (frames, window_s, status, tilt_std_deg)."""

    def on_init(self, report: InitReport) -> None:
        """The run initialised (static start or closed form, :class:`InitReport`)."""

    def on_time_offset(self, recheck: TimeOffsetRecheck) -> None:
        """The time offset was estimated again on a longer window (:class:`TimeOffsetRecheck`; applied to
        the frames after ``recheck.t`` when ``recheck.applied``)."""

    def on_estimate(self, estimate: FrameEstimate, smoother: VioSmoother) -> None:
        """The online estimate of a frame (after initialisation) and the smoother that made it."""

    def on_run(self, run: VioRun) -> None:
        """The run ended (:func:`run_vio` only): the whole :class:`VioRun`, smoothed trajectory included."""


class VioPipeline:
    """Initialisation policy followed by the smoother, fed in time order."""

    def __init__(self, rig: Rig, imu: ImuData, config: VioConfig = VioConfig(), *, prior_offset: float = 0.0,
                 observer: VioObserver | None = None):
        """config: the tree, resolved (:meth:`VioConfig.resolved`) by the caller when a calibration
        states the IMU noise; prior_offset: the camera-IMU offset the frames' times already include
        (a calibration's ``timeshift_cam_imu``), s; observer: a :class:`VioObserver` told about every
        frame, initialisation window and estimate (None: nobody)."""
        if observer is not None and not isinstance(observer, VioObserver):
            raise InputError("observer", "None or a VioObserver", describe(observer))
        self.observer = observer if observer is not None else VioObserver()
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
        self._prior_offset = float(prior_offset)
        self._shift = 0.0        # applied to every frame once initialised (estimated offset - prior)
        # until initialised, self._frames starts at the candidate start frame (index 0 of initialise_from)
        self._memo: dict = {}    # windows already solved from the candidate start
        self._weak_since = None  # when a window from the candidate start first passed (s)
        self.init: InitReport = InitReport(None, None, 0, [], time_offset=self._prior_offset)
        self.time_offset_recheck: TimeOffsetRecheck | None = None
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
        c = self.config.init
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
        c = self.config.init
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
                               elapsed=self._init_elapsed, time_offset=self._prior_offset)
        self.observer.on_init(self.init)

    # ---------------------------------------------------------------- dynamic

    def _try_closed_form(self) -> bool:
        """One call of the initialisation policy on the frames from the current start frame."""
        c = self.config.init
        n_fit = (len(self._frames) - 1) // c.window_stride + 1
        if n_fit < c.window_frames:
            return False
        n_before = len(self._memo)
        try:
            dec = initialise_from(self.imu, self.rig, self._frames, 0, c, gravity=self.config.gravity,
                                  prior_offset=self._prior_offset, memo=self._memo, max_new_windows=1)
        except InputError as exc:
            dec = None
            self._failures.append((self._frames[-1].t, "input", str(exc)))
        new = [k for k in list(self._memo)[n_before:] if k[0] == "window"]
        self._attempts += len(new)
        t_now = float(self._frames[-1].t)
        for k in new:
            self.observer.on_init_window(t_now, *self._memo[k])
        if dec is not None and dec.ok and self._weak_since is None:
            self._weak_since = t_now
        waited = self._weak_since is not None and t_now - self._weak_since >= c.stream_max_wait - 1e-9
        if dec is not None and dec.ok and (dec.final or waited):
            out = dec.outcome
            rr = out.refine
            self._shift = dec.shift
            sm_cfg = self.config.smoother
            scale = float(rr.imu_noise_scale) if c.hand_over_imu_noise else 1.0
            scale = scale if np.isfinite(scale) and scale > 0 else 1.0
            if scale != 1.0:  # the window's graph ran at the scaled noise: the smoother continues with it
                sm_cfg = dataclasses.replace(sm_cfg, imu=scaled_imu_noise(sm_cfg.imu, scale))
            self.smoother = VioSmoother.from_refine(rr, out.window, sm_cfg)  # tracks may be dropped
            self.smoother.add_imu(self.imu.t, self.imu.gyro, self.imu.acc)
            self.init = InitReport("closed_form", float(rr.keyframe_times[-1]), self._attempts, list(self._failures),
                                   outcome=out, elapsed=self._init_elapsed, decision=dec,
                                   time_offset=dec.time_offset, time_offset_std=dec.time_offset_std,
                                   time_offset_source=dec.time_offset_source, smoother_imu_noise_scale=scale)
            self.observer.on_init(self.init)
            return True
        if dec is not None and not dec.ok and not dec.pending:
            self._failures.append((self._frames[-1].t, dec.outcome.status, dec.outcome.reason))
        if dec is None or (dec.final and not dec.ok):
            # refused at every size of the schedule: start again with the newest frames (the first
            # window of the next start ends at the newest frame)
            span = (c.window_frames - 1) * c.window_stride
            self._frames = self._frames[max(c.try_every, len(self._frames) - 1 - span):]
            self._memo = {}
            self._weak_since = None
        return False

    def _recheck_offset(self):
        """Step 3 of the module docstring, on the newest frames (their times on the camera clock plus the
        prior).  Sets :attr:`time_offset_recheck`; the shift changes only when the new estimate is
        significant and keeps the frames in time order."""
        c = self.config.init
        tc = c.time_offset
        frames = self._frames[-((tc.recheck_frames - 1) * tc.recheck_stride + 1):]
        before = self._prior_offset + self._shift
        t = float(frames[-1].t)
        w = frames_window(self.imu, self.rig, frames, tc.recheck_stride)
        span = float(w.t_end - w.t0) if w is not None else 0.0
        est = None
        if w is None:
            observable, reason = False, "no tracks in the recent frames"
        else:
            try:
                est = estimate_time_offset(w, search=(before + tc.search[0], before + tc.search[1]),
                                           prior=self._prior_offset, init=self.smoother.estimate().gyro_bias,
                                           acc_bias=tc.acc_bias or c.acc_bias, gravity=self.config.gravity,
                                           gates=c.gates, imu_noise=self.config.imu_noise)
                observable, reason = bool(est.observable), est.reason
            except InputError as exc:  # e.g. the IMU does not cover the shifted window
                observable, reason = False, str(exc)
        if not observable:
            self.time_offset_recheck = TimeOffsetRecheck(t, span, before, before, None, False, reason, False, est)
            self.observer.on_time_offset(self.time_offset_recheck)
            return
        new = float(est.time_offset)
        significant = tc.significant(new - before, est.std)
        # a later frame must stay after the smoother's newest one: a shift may not jump back past it
        in_order = new - before > -0.5 * float(np.median(np.diff([f.t for f in frames])))
        applied = bool(significant and in_order)
        if applied:
            self._shift = new - self._prior_offset
        reason = "" if in_order or not significant else "a change larger than half the frame interval backwards"
        self.time_offset_recheck = TimeOffsetRecheck(t, span, before, new, float(est.std), True, reason, applied,
                                                     est)
        self.observer.on_time_offset(self.time_offset_recheck)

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
        self.observer.on_frame(frame)
        if self.smoother is not None:
            zv = self.init.policy == "static" and self._static(frame.t)
            self._frames.append(frame)
            self._frames = self._frames[-200:]
            tc = self.config.init.time_offset
            if (self.time_offset_recheck is None and tc.recheck_after is not None and self.init.t is not None
                    and tc.applies_to(self.rig.baseline)
                    and frame.t - self.init.t >= tc.recheck_after):
                self._recheck_offset()
            f = _limit_tracks(frame, self.config.smoother_tracks)
            if self._shift:  # onto the IMU clock with the estimated offset
                if f.t + self._shift > self.imu.t[-1] or f.t_obs.max(initial=f.t) + self._shift > self.imu.t[-1]:
                    return None
                f = Frame(f.t + self._shift, f.cam, f.point_id, f.xy, f.t_obs + self._shift)
            est = self.smoother.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs, zero_velocity=zv)
            self.observer.on_estimate(est, self.smoother)
            return est
        t_start = time.perf_counter()
        self._frames.append(frame)
        self._n_frames += 1
        c = self.config.init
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
        if done:
            est = self.smoother.estimate()
            self.observer.on_estimate(est, self.smoother)
            return est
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


def run_vio(imu: ImuData, rig: Rig, frames, config: VioConfig = VioConfig(), progress=None, *,
            prior_offset: float = 0.0, observer: VioObserver | None = None) -> VioRun:
    """Run the pipeline over recorded frames (each with t, cam, point_id, xy, t_obs), in time order.

    frames: a sequence or any iterable of frames (e.g. a :class:`visfm_gtsam.recording.FrameStream`,
    consumed as it is produced).  config: the tree (resolve it with the recording's stated IMU noise:
    :meth:`VioConfig.resolved`).  progress: optional callable wrapping the frame iterable (e.g. tqdm).
    prior_offset: the camera-IMU offset the frame times already include, s (``Recording.time_offset``).
    observer: a :class:`VioObserver` (e.g. :class:`visfm_gtsam.viewer.RunLogger`), also told about the
    finished run (``on_run``).
    """
    from collections.abc import Iterable, Mapping

    pipe = VioPipeline(rig, imu, config, prior_offset=prior_offset, observer=observer)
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
    run = VioRun(estimates=estimates, init=pipe.init, wall_time=wall,
                 data_duration=float(t_last - t_first) if t_first is not None else 0.0, stats=stats, keyframes=kfs,
                 smoothed=smoothed, time_offset_recheck=pipe.time_offset_recheck)
    pipe.observer.on_run(run)
    return run
