"""The one initialisation policy: which window, how it grows, when it is accepted, the time offset.

:func:`initialise_from` decides from a list of frames and a start index; ``visfm init`` (start
at ``--t0``, every frame of the recording available) and the stream of ``visfm vio`` (start at
the oldest frame not yet refused, the frames received so far) call it alike, so the same frames
give the same outcome.

1. Window sizes: ``InitConfig.sizes`` (15 frames every 3rd, then 21, 28, 41), each clipped to the
   frames available after the start; ``complete`` says whether the whole schedule fitted.
2. Time offset (``InitConfig.time_offset``; on a rig with a baseline unless ``single_camera``):
   on the first window, the camera-IMU offset and the gyroscope bias minimising the p2o residual
   (:func:`visfm_gtsam.closed_form.time_offset.estimate_time_offset`).  When the window observes
   it, every window of the schedule is shifted by it (observation times moved onto the IMU
   clock); otherwise the prior (the calibration's ``timeshift_cam_imu``) stays, and the decision
   says so (``time_offset_source`` "calibration").
3. For each size in turn: :func:`visfm_gtsam.vio.initialise.initialise_window` (gyroscope bias,
   closed form, gates, cheirality recovery, LM).  The first window that passes with LM's marginal
   gravity-direction std at most ``max_tilt_std_deg`` is accepted; when none meets the limit, the
   passing window with the smallest std is, flagged ``weak``; when none passes, the first
   window's refusal is the answer.  LM estimates each window's pixel sigma and IMU noise scale
   (``refine.noise_passes``, docs/consistency.md); a longer window tried after an accepted one
   starts from that window's estimate.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, check_int, describe, finite_scalar, float_array
from ..closed_form.time_offset import TimeOffsetEstimate, estimate_time_offset
from ..errors import InputError
from ..types import Frame, ImuData, Rig, Window
from .config import InitConfig
from .initialise import InitOutcome, frames_window, initialise_window

__all__ = ["InitDecision", "initialise_from", "shift_frames"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class InitDecision:
    """What :func:`initialise_from` decided.

    outcome: the accepted :class:`InitOutcome` (or the first window's refusal); frames: its window
    size; attempts: per size tried a dict (frames, window_s, status, tilt_std_deg); complete: every
    size of the schedule fitted in the frames given; weak: accepted although no size met
    ``max_tilt_std_deg``.  time_offset: the total camera-IMU offset in force, s (Kalibr's sign:
    t_imu = t_cam + offset; the prior when not estimated or not significantly different from it);
    time_offset_std: the std of the window's estimate, s (None when not estimated or not
    observable); time_offset_source: "estimated" or "calibration"; time_offset_estimate: the
    :class:`TimeOffsetEstimate` (None when the search is off); shift: what the windows were shifted
    by, s (time_offset - prior), which a stream applies to every later frame.  elapsed: s spent in
    this call (windows found in ``memo`` cost nothing).  pending: sizes were left unsolved
    (``max_new_windows``), so the decision may still change.
    """

    outcome: InitOutcome
    frames: int
    attempts: tuple
    complete: bool
    weak: bool
    time_offset: float
    time_offset_std: float | None
    time_offset_source: str
    time_offset_estimate: TimeOffsetEstimate | None
    shift: float
    elapsed: float = 0.0
    pending: bool = False
    time_offset_skipped: str = ""

    @property
    def ok(self) -> bool:
        return bool(self.outcome.ok)

    @property
    def final(self) -> bool:
        """Whether more frames or more work cannot change the decision: accepted under the tilt limit,
        or every size of the schedule solved."""
        strong = self.ok and not self.weak
        return strong or (self.complete and not self.pending)

    @property
    def warnings(self) -> list[str]:
        """Plain-language warnings about the decision (weak window, offset not observable)."""
        out = []
        if self.weak:
            tilt = self.outcome.tilt_std_deg
            out.append(f"weak window: gravity-direction std {tilt:.2f} deg above the limit"
                       + ("" if self.complete and not self.pending else
                          " (larger windows of the schedule were not available: the data ended or a stream "
                          "stopped waiting)"))
        est = self.time_offset_estimate
        if est is not None and not est.observable:
            out.append(f"time offset not observable in this window ({est.reason}); kept {self.time_offset:+.4f} s")
        return out

    @property
    def time_offset_note(self) -> str:
        """Why the offset in force is what it is (for summaries and the JSON output)."""
        est = self.time_offset_estimate
        if est is None:
            return self.time_offset_skipped or "not estimated"
        if not est.observable:
            return f"not observable: {est.reason}"
        if self.time_offset_source == "calibration":
            return (f"estimate {est.time_offset:+.4f} s +- {est.std:.4f} s does not differ significantly from "
                    f"the prior {est.prior:+.4f} s; the prior is kept")
        return f"estimated {est.time_offset:+.4f} s +- {est.std:.4f} s"


def shift_frames(frames, shift: float, imu: ImuData | None = None) -> list:
    """``frames`` with every observation time and frame time moved by ``shift`` s (onto the IMU clock);
    with ``imu``, frames that leave its span are dropped."""
    shift = finite_scalar("shift", shift)
    if shift == 0.0:
        return list(frames)
    out = []
    for f in frames:
        g = Frame(f.t + shift, f.cam, f.point_id, f.xy, f.t_obs + shift)
        if imu is not None and (g.t_obs.min(initial=g.t) < imu.t[0] or g.t_obs.max(initial=g.t) > imu.t[-1]):
            continue
        out.append(g)
    return out


def _window(imu, rig, frames, i0, n_frames, stride, shift) -> Window | None:
    """The window of ``n_frames`` frames every ``stride``-th from ``frames[i0]`` (anchored at its start:
    a shifted frame that leaves the IMU drops out at the end, the start stays), shifted by ``shift``."""
    fr = frames[i0:i0 + (n_frames - 1) * stride + 1:stride]
    if shift:
        fr = shift_frames(fr, shift, imu)
        if len(fr) < 3:
            return None
    return frames_window(imu, rig, fr, 1)


def initialise_from(imu: ImuData, rig: Rig, frames, i0: int, config: InitConfig = InitConfig(), *,
                    gravity: float = 9.81, prior_offset: float = 0.0, do_refine: bool = True,
                    memo: dict | None = None, max_new_windows: int | None = None) -> InitDecision:
    """The initialisation policy (module docstring) on ``frames[i0:]``.

    imu, rig: the recording's; frames: :class:`Frame` list in time order whose times already include
    ``prior_offset`` (the readers add a calibration's ``timeshift_cam_imu``); i0: the start frame;
    config: :class:`InitConfig` (its ``refine.graph.imu`` is the noise LM uses: resolve the tree
    with :meth:`VioConfig.resolved` first); gravity m/s^2; do_refine: False stops after the closed
    form (no growth by tilt std then); memo: a dict a caller keeps between calls on the same frames
    (a stream) so that windows already solved are not solved again; max_new_windows: solve at most
    this many windows not in ``memo`` in this call (a stream spreads the work over its frames): the
    decision is then ``pending`` while sizes remain unsolved and none has been accepted yet.
    InputError when ``i0`` leaves no window of at least 3 frames.
    """
    if not isinstance(imu, ImuData):
        raise InputError("imu", "an ImuData", describe(imu))
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    if not isinstance(config, InitConfig):
        raise InputError("config", "an InitConfig", describe(config))
    check_bool("do_refine", do_refine)
    prior = finite_scalar("prior_offset", prior_offset)
    gravity = finite_scalar("gravity", gravity, positive=True)
    n = len(frames)
    check_int("i0", i0, minimum=0)
    check_int("max_new_windows", max_new_windows, minimum=1, allow_none=True)
    stride = config.window_stride
    n_fit = (n - 1 - i0) // stride + 1 if i0 < n else 0
    if n_fit < 3:
        raise InputError("i0", f"a start that leaves a window of >= 3 frames every {stride} (frames: {n})", repr(i0))
    memo = {} if memo is None else memo
    t_start = time.perf_counter()
    sizes = []
    for f in config.sizes:
        f = min(f, n_fit)
        if not sizes or f > sizes[-1]:
            sizes.append(f)
    complete = config.sizes[-1] <= n_fit

    # 2. the time offset, on the first window
    tc = config.time_offset
    est = None
    shift = 0.0
    source = "calibration"
    skipped = ""
    if tc.estimate and tc.applies_to(rig.baseline):
        key = ("time_offset", i0, sizes[0])
        est = memo.get(key)
        if est is None:
            w0 = _window(imu, rig, frames, i0, sizes[0], stride, 0.0)
            if w0 is not None:
                est = estimate_time_offset(w0, search=(prior + tc.search[0], prior + tc.search[1]), prior=prior,
                                           acc_bias=tc.acc_bias or config.acc_bias, gravity=gravity,
                                           gates=config.gates, imu_noise=config.refine.graph.imu)
                memo[key] = est
        if est is not None and est.observable:
            delta = float(est.time_offset - prior)
            if tc.significant(delta, est.std):
                shift = delta
                source = "estimated"
    elif not tc.estimate:
        skipped = "not estimated (init.time_offset.estimate is false)"
    else:
        skipped = ("not estimated on a single camera (init.time_offset.single_camera is false: one camera's "
                   "estimate is biased by the pixel noise)")

    # 3. the windows in turn
    attempts = []
    best = first = None
    solved = 0
    pending = False
    refine = config.refine
    for n_frames in sizes:
        key = ("window", i0, n_frames, shift)
        got = memo.get(key)
        if got is None:
            if max_new_windows is not None and solved >= max_new_windows:
                pending = True
                break
            solved += 1
            w = _window(imu, rig, frames, i0, n_frames, stride, shift)
            if w is None:
                break
            out = initialise_window(w, solver=config.solver, estimate_gyro=config.estimate_gyro_bias,
                                    acc_bias=config.acc_bias, gravity=gravity, gates=config.gates,
                                    refine_config=refine, do_refine=do_refine)
            tilt = out.tilt_std_deg
            got = (out, {"frames": n_frames, "window_s": float(w.t_end - w.t0), "status": out.status,
                         "tilt_std_deg": tilt if np.isfinite(tilt) else None})
            memo[key] = got
        out, rec = got
        attempts.append(rec)
        first = (out, n_frames) if first is None else first
        if out.ok and (best is None or out.tilt_std_deg < best[0].tilt_std_deg):
            best = (out, n_frames)
        if out.ok and (not do_refine or out.tilt_std_deg <= config.max_tilt_std_deg):
            break
        if out.ok and out.refine is not None and out.refine.noise is not None:
            # the next, longer window (same start) starts from this window's estimated noise levels
            refine = dataclasses.replace(refine, graph=dataclasses.replace(
                refine.graph, pixel_sigma=out.refine.pixel_sigma, imu_noise_scale=out.refine.imu_noise_scale))
    if first is None and pending:
        raise InputError("max_new_windows", "room for the first window", "0 windows left in this call")
    if first is None:
        raise InputError("i0", "a start whose window holds feature tracks", f"no track in the window at frame {i0}")
    out, n_frames = best if best is not None else first
    weak = bool(out.ok and do_refine and not out.tilt_std_deg <= config.max_tilt_std_deg)
    std = None
    if est is not None and est.observable and np.isfinite(est.std):
        std = float(est.std)
    return InitDecision(outcome=out, frames=n_frames, attempts=tuple(attempts), complete=complete, weak=weak,
                        time_offset=prior + shift, time_offset_std=std, time_offset_source=source,
                        time_offset_estimate=est, shift=shift, elapsed=time.perf_counter() - t_start,
                        pending=pending, time_offset_skipped=skipped)


def known_acc_bias_config(config: InitConfig, imu: ImuData, acc_bias) -> tuple[InitConfig, ImuData, np.ndarray]:
    """A known accelerometer bias (3,) m/s^2, gtsam sign: removed from the IMU and held in LM."""
    ba = float_array("--acc-bias", acc_bias, (3,))
    imu2 = ImuData(imu.t, imu.gyro, imu.acc - ba)
    refine = dataclasses.replace(config.refine, graph=dataclasses.replace(config.refine.graph,
                                                                          estimate_acc_bias=False))
    return dataclasses.replace(config, refine=refine), imu2, ba
