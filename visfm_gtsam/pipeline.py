"""Streaming initialisation policy + VIO: closed form -> LM -> iSAM2.

:class:`VioPipeline` consumes IMU samples and frames in time order:

1. Until initialised, every ``try_every`` frames it looks at the last frames:
   * static start: if the IMU over the last ``static_window`` s is quiet
     (accelerometer and gyroscope standard deviations below thresholds) and the
     tracks do not move (median displacement below ``static_px``), it
     initialises statically -- gravity from the mean specific force, zero
     velocity, gyroscope bias from the mean rate -- and the smoother takes over
     with zero-velocity constraints while the platform stays at rest;
   * otherwise the closed form on a sliding window of ``window_frames`` frames
     every ``window_stride`` frames: gyroscope bias by :func:`estimate_gyro_bias`,
     the p2o (or o2o) solve at that bias with the quality gates, then LM
     refinement; accepted only when the gates pass and LM converged, else it
     waits for the next attempt (the reasons are kept).
2. Once initialised, frames go to :class:`VioSmoother`.

``run_vio`` drives it over recorded data and returns per-frame estimates and a
report (which policy fired, when, attempts, timings).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ._checks import describe, finite_scalar
from .closed_form import QualityGates, solve_o2o, solve_p2o
from .closed_form.gyro_bias import estimate_gyro_bias
from .errors import InputError
from .graph.build import GraphConfig, check_bool, gravity_aligned_rotation
from .graph.refine import RefineConfig, refine
from .graph.smoother import FrameEstimate, SmootherConfig, VioSmoother, check_frame
from .types import Frame, ImuData, Rig, Window, observations_from_frames

__all__ = ["InitPolicyConfig", "VioConfig", "InitReport", "VioRun", "VioPipeline", "run_vio", "frames_window", "InitDefaults", "init_at", "smooth_frames",
           "InitOutcome", "initialise_window"]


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
    refine: RefineConfig = field(default_factory=lambda: RefineConfig(
        graph=GraphConfig(min_track_length=3, min_parallax_deg=1.0), max_iterations=20, relative_tol=1e-6,
        absolute_tol=1e-6, state_tol=1e-3))
    static_init: bool = True
    static_window: float = 0.5
    static_acc_std: float = 0.08
    static_gyro_std: float = 0.01
    static_px: float = 1.0
    max_attempts: int | None = None

    def __post_init__(self):
        for name in ("window_frames", "window_stride", "try_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (3 if name == "window_frames" else 1):
                raise InputError(f"policy.{name}", "a positive integer (window_frames >= 3)", repr(v))
        if self.solver not in ("p2o", "o2o"):
            raise InputError("policy.solver", "'p2o' or 'o2o'", repr(self.solver))
        for name in ("static_window", "static_acc_std", "static_gyro_std", "static_px"):
            finite_scalar(f"policy.{name}", getattr(self, name), positive=True)
        for name in ("estimate_gyro_bias", "acc_bias", "static_init"):
            check_bool(f"policy.{name}", getattr(self, name))
        if not isinstance(self.gates, QualityGates):
            raise InputError("policy.gates", "a QualityGates", describe(self.gates))
        if not isinstance(self.refine, RefineConfig):
            raise InputError("policy.refine", "a RefineConfig", describe(self.refine))
        m = self.max_attempts
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 0):
            raise InputError("policy.max_attempts", "None or a non-negative integer", repr(m))


@dataclass(frozen=True)
class VioConfig:
    """Initialisation policy, smoother and the gravity magnitude (m/s^2) of a VIO run."""

    policy: InitPolicyConfig = field(default_factory=InitPolicyConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    gravity: float = 9.81

    def __post_init__(self):
        if not isinstance(self.policy, InitPolicyConfig):
            raise InputError("policy", "an InitPolicyConfig", describe(self.policy))
        if not isinstance(self.smoother, SmootherConfig):
            raise InputError("smoother", "a SmootherConfig", describe(self.smoother))
        finite_scalar("gravity", self.gravity, positive=True)


@dataclass(frozen=True, eq=False)
class InitReport:
    """policy: "static" or "closed_form" (None if it never initialised); t: time of
    the accepted state (s, the data's clock from its start); attempts: closed-form
    attempts; failures: list of (t, status, reason); window_t0 and refine (the
    RefineResult) for a closed-form initialisation; elapsed: s spent initialising."""

    policy: str | None
    t: float | None
    attempts: int
    failures: list
    window_t0: float | None = None
    refine: object = None
    elapsed: float = 0.0


@dataclass(frozen=True, eq=False)
class VioRun:
    estimates: list            # FrameEstimate per frame after initialisation
    init: InitReport
    wall_time: float           # s for the whole run
    data_duration: float       # s of data processed
    stats: dict
    keyframes: dict | None = None  # smoothed keyframe states at the end (VioSmoother.keyframe_states)
    smoothed: dict | None = None   # the final estimate at every frame of ``estimates`` (smooth_frames)

    @property
    def real_time_factor(self) -> float:
        return self.data_duration / self.wall_time if self.wall_time > 0 else float("inf")

    def update_times(self) -> np.ndarray:
        return np.array([e.update_time for e in self.estimates])


def frames_window(imu: ImuData, rig: Rig, frames: list, stride: int) -> Window | None:
    """A Window over ``frames[::stride]`` (the last frame included), or None if it has no track."""
    fr = frames[::-1][::stride][::-1]
    if sum(len(f) for f in fr) == 0:
        return None
    obs = observations_from_frames(fr).drop_short_tracks(2)
    if len(obs) == 0:
        return None
    return Window(imu, rig, obs, t0=float(min(fr[0].t, obs.t.min())))


@dataclass(frozen=True, eq=False)
class InitOutcome:
    """One initialisation attempt on a window.

    v0, g0 (3,): IMU velocity and gravity in the RCS (IMU frame at window.t0;
    refined frame when LM ran), acc_bias, gyro_bias (gtsam sign), status/reason
    of the last stage that ran, iterations (LM, 0 without), elapsed (s).
    """

    window: Window
    closed_form: object
    gyro: object
    refine: object
    ok: bool
    status: str
    reason: str
    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    iterations: int
    elapsed: float


def initialise_window(window: Window, *, solver: str = "p2o", estimate_gyro: bool = True, acc_bias: bool = False,
                      gravity: float = 9.81, gates: QualityGates | None = None,
                      refine_config: RefineConfig | None = None, do_refine: bool = True) -> InitOutcome:
    """Closed form (with gyroscope-bias estimation) -> quality gates -> LM on one window."""
    if solver not in ("p2o", "o2o"):
        raise InputError("solver", "'p2o' or 'o2o'", repr(solver))
    for name, v in (("estimate_gyro", estimate_gyro), ("acc_bias", acc_bias), ("do_refine", do_refine)):
        check_bool(name, v)
    if refine_config is not None and not isinstance(refine_config, RefineConfig):
        raise InputError("refine_config", "None or a RefineConfig", describe(refine_config))
    t_start = time.perf_counter()
    gyro = None
    bg = None
    if estimate_gyro:
        gyro = estimate_gyro_bias(window, acc_bias=acc_bias, gravity=gravity, gates=gates)
        bg = gyro.gyro_bias
    if solver == "p2o":
        seed = gyro.result if gyro is not None else solve_p2o(window, acc_bias=acc_bias, gravity=gravity, gates=gates)
    else:
        seed = solve_o2o(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=bg, gates=gates)
    rr = None
    state = (seed.v0, seed.g0, seed.acc_bias, seed.gyro_bias)
    status, reason, ok, iters = str(seed.status), seed.reason, seed.ok, 0
    if seed.ok and do_refine:
        rr = refine(window, seed, refine_config if refine_config is not None else InitPolicyConfig().refine)
        iters = rr.iterations
        state = (rr.v0, rr.g0, rr.acc_bias, rr.gyro_bias)
        ok, status, reason = rr.ok, str(rr.status), rr.reason  # rr.ok implies converged
    return InitOutcome(window=window, closed_form=seed, gyro=gyro, refine=rr, ok=bool(ok), status=status,
                       reason=reason, v0=np.asarray(state[0]), g0=np.asarray(state[1]),
                       acc_bias=np.asarray(state[2]), gyro_bias=np.asarray(state[3]), iterations=int(iters),
                       elapsed=time.perf_counter() - t_start)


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
        focal = [c.K[0, 0] for c in rig.cameras if c.K is not None]
        self._focal = float(focal[0]) if focal else config.smoother.default_focal

    # ---------------------------------------------------------------- static

    def _static(self, t: float) -> bool:
        c = self.config.policy
        imu = self.imu
        m = (imu.t >= t - c.static_window) & (imu.t <= t)
        if m.sum() < 5 or t - imu.t[0] < c.static_window:
            return False
        if imu.acc[m].std(axis=0).max() > c.static_acc_std or imu.gyro[m].std(axis=0).max() > c.static_gyro_std:
            return False
        fr = [f for f in self._frames if f.t >= t - c.static_window]
        if len(fr) < 2:
            return False
        a, b = fr[0], fr[-1]
        ma, mb = a.cam == 0, b.cam == 0
        common, ia, ib = np.intersect1d(a.point_id[ma], b.point_id[mb], return_indices=True)
        if common.size == 0:
            return True  # nothing tracked: the IMU decides
        d = np.linalg.norm(a.xy[ma][ia] - b.xy[mb][ib], axis=1) * self._focal
        return bool(np.median(d) < c.static_px)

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
        self.smoother = VioSmoother.from_refine(rr, w, self.config.smoother)
        self.smoother.add_imu(self.imu.t, self.imu.gyro, self.imu.acc)
        self.init = InitReport("closed_form", float(rr.keyframe_times[-1]), self._attempts, list(self._failures),
                               window_t0=float(w.t0), refine=rr, elapsed=self._init_elapsed)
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
            return self.smoother.add_frame(frame.t, frame.cam, frame.point_id, frame.xy, frame.t_obs,
                                           zero_velocity=zv)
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
                self.init = InitReport(self.init.policy, self.init.t, self.init.attempts, self.init.failures,
                                       self.init.window_t0, self.init.refine, self._init_elapsed)
        self._frames = self._frames[-max(keep, 200):]
        if done:
            return self.smoother.estimate()
        return None


def run_vio(imu: ImuData, rig: Rig, frames: list, config: VioConfig = VioConfig(), progress=None) -> VioRun:
    """Run the pipeline over recorded frames (each with t, cam, point_id, xy, t_obs).

    progress: optional callable wrapping the frame iterable (e.g. tqdm).
    """
    pipe = VioPipeline(rig, imu, config)
    if isinstance(frames, (str, bytes)) or not hasattr(frames, "__len__") or not hasattr(frames, "__getitem__"):
        raise InputError("frames", "a sequence of Frame (t, cam, point_id, xy, t_obs) in time order",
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
    if kfs is not None and estimates and kfs["t"].size:
        smoothed = _final_estimate(kfs, imu, estimates, config.gravity)
    return VioRun(estimates=estimates, init=pipe.init, wall_time=wall,
                  data_duration=float(t_last - t_first) if t_first is not None else 0.0, stats=stats, keyframes=kfs,
                  smoothed=smoothed)


@dataclass(frozen=True)
class InitDefaults:
    """Recommended window for ``visfm init`` on real 20 Hz data (see README, "Real data"):
    15 frames every 3rd frame, i.e. 2.1 s."""

    frames: int = 15
    stride: int = 3


def init_at(data, t0: float, *, frames: int = InitDefaults.frames, stride: int = InitDefaults.stride,
            solver: str = "p2o", do_refine: bool = True, recording=None, known_acc_bias=None,
            gates: QualityGates | None = None, acc_bias: bool = False) -> dict:
    """``visfm init``: initialise on the window starting at the first frame at or after t0.

    gates: quality gates of the closed form (default :data:`DEFAULT_GATES`).
    acc_bias: the 9x9 closed form that estimates the accelerometer bias.

    known_acc_bias (3,) m/s^2 (gtsam sign): an accelerometer bias known from
    elsewhere (a previous run, a calibration); it is removed from the IMU and
    held in LM.  A 2 s window cannot separate that bias from the tilt (see
    README, "Real data"), so a known bias is what brings the gravity direction
    below ~0.5 deg.
    Returns a JSON-ready dict (CLI contract: t0, t0_abs, status, reason, v0_imu,
    g0_imu, acc_bias, gyro_bias, iterations, solver; plus details).
    """
    from .io import Recording, load_recording

    for name, v in (("frames", frames), ("stride", stride)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (3 if name == "frames" else 1):
            raise InputError(f"--{name}", "an integer >= 3" if name == "frames" else "a positive integer", repr(v))
    check_bool("do_refine", do_refine)
    if solver not in ("p2o", "o2o"):
        raise InputError("--solver", "'p2o' or 'o2o'", repr(solver))
    t0 = finite_scalar("--t0", t0)
    if t0 < 0:
        raise InputError("--t0", "seconds from the start of the data (>= 0)", repr(t0))
    if recording is not None and not isinstance(recording, Recording):
        raise InputError("recording", "None or a Recording", describe(recording))
    rec = load_recording(data) if recording is None else recording
    span = (frames - 1) * stride
    if span >= len(rec.frames):
        raise InputError("--frames", f"a window of {frames} frames every {stride} inside the data's "
                         f"{len(rec.frames)} frames (at most {(len(rec.frames) - 1) // stride + 1} frames at this "
                         "stride)", repr(frames))
    i0 = rec.frame_index_at(t0)
    last = i0 + span
    if last >= len(rec.frames):
        raise InputError("--t0", f"a window of {frames} frames every {stride} inside the data "
                         f"(last start {rec.frames[len(rec.frames) - 1 - span].t:.2f} s)", f"{t0!r}")
    imu = rec.imu
    refine_config = InitPolicyConfig().refine
    ba = None
    if known_acc_bias is not None:
        from ._checks import float_array

        ba = float_array("--acc-bias", known_acc_bias, (3,))
        imu = ImuData(imu.t, imu.gyro, imu.acc - ba)
        refine_config = dataclasses.replace(refine_config, graph=dataclasses.replace(refine_config.graph,
                                                                                     estimate_acc_bias=False))
    window = frames_window(imu, rec.rig, rec.frames[i0:last + 1], stride)
    if window is None:
        raise InputError("--t0", "a window with feature tracks", f"no track in the window at {t0!r}")
    out = initialise_window(window, solver=solver, do_refine=do_refine, refine_config=refine_config, gates=gates,
                            acc_bias=acc_bias)
    cf = out.closed_form

    def vec(x):
        return [float(v) for v in np.asarray(x)]

    return {
        "t0": float(window.t0), "t0_abs": float(window.t0 + rec.t0_abs), "status": out.status, "reason": out.reason,
        "v0_imu": vec(out.v0), "g0_imu": vec(out.g0),
        "acc_bias": vec(out.acc_bias if ba is None else out.acc_bias + ba), "gyro_bias": vec(out.gyro_bias),
        "acc_bias_known": ba is not None,
        "iterations": out.iterations, "solver": solver, "refined": out.refine is not None,
        "frames": frames, "stride": stride, "window_s": float(window.t_end - window.t0),
        "n_observations": len(window.obs), "n_points": int(cf.diagnostics.n_points),
        "elapsed_ms": out.elapsed * 1e3,
        "closed_form": {"status": str(cf.status), "reason": cf.reason, "v0_imu": vec(cf.v0), "g0_imu": vec(cf.g0),
                        "cond": float(cf.diagnostics.cond), "parallax_deg": float(cf.diagnostics.parallax_deg)},
    }


def _final_estimate(kfs, imu, estimates, gravity) -> dict:
    """smooth_frames at every estimate's time; frames before the first smoothed keyframe (only after a
    smoother reset) keep their online estimate."""
    t = np.array([e.t for e in estimates])
    late = t >= kfs["t"][0]
    out = smooth_frames(kfs, imu, t[late], gravity)
    if np.all(late):
        return out
    early = [e for e, l in zip(estimates, late) if not l]
    full = {"t": t}
    for key, attr in (("R_wb", "R_wb"), ("p_w", "p_w"), ("v_w", "v_w"), ("acc_bias", "acc_bias"),
                      ("gyro_bias", "gyro_bias")):
        full[key] = np.concatenate([np.array([getattr(e, attr) for e in early]), out[key]])
    return full


def smooth_frames(keyframes: dict, imu: ImuData, times, gravity: float = 9.81) -> dict:
    """The smoother's final estimate at arbitrary times (e.g. every frame).

    Between keyframes k and k+1 the state is the IMU propagation from the
    smoothed keyframe k (its bias, second-order kinematics), with the mismatch
    found at keyframe k+1 spread linearly over the interval (position, velocity,
    and rotation through the tangent space), so the curve passes through every
    smoothed keyframe.  Times after the last keyframe are propagated from it
    (no correction); times before the first are clipped to it.
    Returns t (n,), R_wb (n,3,3), p_w (n,3), v_w (n,3), acc_bias, gyro_bias (n,3).
    """
    from .kinematics import ImuKinematics
    from .lie import so3_exp, so3_log

    kt = keyframes["t"]
    times = np.maximum(np.asarray(times, dtype=float), kt[0])
    n = times.shape[0]
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    v = np.empty((n, 3))
    ba = np.empty((n, 3))
    bg = np.empty((n, 3))
    seg = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, kt.shape[0] - 1)
    g_w = np.array([0.0, 0.0, -gravity])
    for k in np.unique(seg):
        m = seg == k
        Rk, pk, vk = keyframes["R_wb"][k], keyframes["p_w"][k], keyframes["v_w"][k]
        bak, bgk = keyframes["acc_bias"][k], keyframes["gyro_bias"][k]
        ba[m], bg[m] = bak, bgk
        last = k == kt.shape[0] - 1
        t_a = float(kt[k])
        t_b = float(times[m].max()) if last else float(kt[k + 1])
        if t_b <= t_a:
            R[m], p[m], v[m] = Rk, pk, vk
            continue
        q = np.append(times[m], t_b)
        kin = ImuKinematics(imu, t_a, t_b, gyro_bias=bgk)
        terms = kin.at(q)
        Vy, VR = kin.velocity_terms(q)
        d = terms.dt
        v_b = Rk.T @ vk
        g_b = Rk.T @ g_w
        p_b = d[:, None] * v_b + 0.5 * (d * d)[:, None] * g_b + terms.S - terms.B @ bak
        vel_b = v_b + d[:, None] * g_b + Vy - VR @ bak
        Rw = Rk @ terms.R
        pw = pk + p_b @ Rk.T
        vw = vel_b @ Rk.T
        if last:
            R[m], p[m], v[m] = Rw[:-1], pw[:-1], vw[:-1]
            continue
        # mismatch at the next keyframe, spread linearly
        a = (d[:-1] / (t_b - t_a))[:, None]
        dp = keyframes["p_w"][k + 1] - pw[-1]
        dv = keyframes["v_w"][k + 1] - vw[-1]
        dphi = so3_log(Rw[-1].T @ keyframes["R_wb"][k + 1])
        R[m] = Rw[:-1] @ so3_exp(a * dphi)
        p[m] = pw[:-1] + a * dp
        v[m] = vw[:-1] + a * dv
    return {"t": times, "R_wb": R, "p_w": p, "v_w": v, "acc_bias": ba, "gyro_bias": bg}
