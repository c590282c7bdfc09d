"""``visfm init``: one window of a recording, initialised, as the CLI's JSON object.

The JSON keys are part of the CLI contract (t0, t0_abs, status, reason, v0_imu,
g0_imu, acc_bias, gyro_bias, iterations, solver), plus details.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, check_int, describe, finite_scalar, float_array
from ..closed_form import QualityGates
from ..errors import InputError
from ..graph.refine import RefineConfig
from ..recording import Recording, load_recording
from ..types import ImuData
from ..vio.initialise import INIT_REFINE, InitOutcome, frames_window, initialise_window

__all__ = ["InitDefaults", "InitRun", "init_at", "init_json", "run_init"]


@dataclass(frozen=True)
class InitDefaults:
    """The window of ``visfm init`` on real 20 Hz data (see docs/real_data.md): 15 frames every 3rd
    frame, i.e. 2.1 s; then longer windows at the same stride (``grow``: 3.0, 4.05, 6.0 s) while the
    window is refused or its gravity direction is weakly determined (LM's marginal tilt std above
    ``max_tilt_std_deg``): rotation over a longer window separates the accelerometer bias from the
    tilt.  When the data holds fewer frames than the default window, the window is shortened to fit
    (at least 3 frames; every frame when fewer than 5 fit at the default stride)."""

    frames: int = 15
    stride: int = 3
    grow: tuple = (21, 28, 41)
    max_tilt_std_deg: float = 0.15


@dataclass(frozen=True, eq=False)
class InitRun:
    """What :func:`run_init` decided: the returned window's :class:`InitOutcome` (its ``refine`` holds
    LM's marginals), its size ``frames`` at ``stride``, the ``solver``, ``attempts`` (one dict per window tried),
    ``elapsed`` s over all attempts, the ``recording`` and the known accelerometer bias removed from the
    IMU (None when estimated)."""

    outcome: InitOutcome
    frames: int
    stride: int
    solver: str
    attempts: list
    elapsed: float
    recording: Recording
    known_acc_bias: np.ndarray | None


def init_at(data, t0: float, *, frames: int | None = None, stride: int | None = None, solver: str = "p2o",
            do_refine: bool = True, recording=None, known_acc_bias=None, gates: QualityGates | None = None,
            acc_bias: bool = False, grow=InitDefaults.grow, max_tilt_std_deg: float = InitDefaults.max_tilt_std_deg,
            tracks: str = "auto", calib=None, imu_calib=None, refine_config: RefineConfig | None = None) -> dict:
    """``visfm init``: :func:`run_init` as the CLI's JSON-ready dict (the arguments are :func:`run_init`'s).

    Returns a JSON-ready dict (CLI contract: t0, t0_abs, status, reason, v0_imu, g0_imu, acc_bias,
    gyro_bias, iterations, solver; plus details, among them ``tracks``: where the tracks came from).
    """
    run = run_init(data, t0, frames=frames, stride=stride, solver=solver, do_refine=do_refine, recording=recording,
                   known_acc_bias=known_acc_bias, gates=gates, acc_bias=acc_bias, grow=grow,
                   max_tilt_std_deg=max_tilt_std_deg, tracks=tracks, calib=calib, imu_calib=imu_calib,
                   refine_config=refine_config)
    return init_json(run)


def run_init(data, t0: float, *, frames: int | None = None, stride: int | None = None, solver: str = "p2o",
             do_refine: bool = True, recording=None, known_acc_bias=None, gates: QualityGates | None = None,
             acc_bias: bool = False, grow=InitDefaults.grow, max_tilt_std_deg: float = InitDefaults.max_tilt_std_deg,
             tracks: str = "auto", calib=None, imu_calib=None, refine_config: RefineConfig | None = None) -> InitRun:
    """Initialise on the window starting at the first frame at or after t0 (what ``visfm init`` runs).

    frames / stride: the first window (None: :class:`InitDefaults`, shortened to fit short data).
    grow: window sizes (frames, same stride) tried in turn after ``frames`` while the window is
    refused or (with LM) its marginal gravity-direction std exceeds ``max_tilt_std_deg``; the first
    that passes is returned, else the accepted one with the smallest tilt std, else the first
    window's refusal.  A size reaching past the data is clipped to the data's end.  ``()`` or None:
    the single window.  ``attempts`` in the result lists (frames, window_s, status, tilt_std_deg)
    per window tried.
    gates: quality gates of the closed form (default :data:`DEFAULT_GATES`).
    acc_bias: the 9x9 closed form that estimates the accelerometer bias.
    known_acc_bias (3,) m/s^2 (gtsam sign): an accelerometer bias known from elsewhere (a previous
    run, a calibration); it is removed from the IMU and held in LM.
    tracks, calib, imu_calib: how to load ``data`` (:func:`visfm_gtsam.recording.load_recording`);
    ignored with ``recording``.
    refine_config: LM settings (default :data:`INIT_REFINE`, which estimates each window's pixel sigma
    and IMU noise scale; a longer window tried after an accepted one starts from its estimate).
    Returns an :class:`InitRun`; :func:`init_at` formats it as the CLI's JSON object.
    """
    defaults = frames is None and stride is None
    frames = InitDefaults.frames if frames is None else frames
    stride = InitDefaults.stride if stride is None else stride
    for name, v in (("frames", frames), ("stride", stride)):
        check_int(f"--{name}", v, minimum=3 if name == "frames" else 1)
    check_bool("do_refine", do_refine)
    if solver not in ("p2o", "o2o"):
        raise InputError("--solver", "'p2o' or 'o2o'", repr(solver))
    t0 = finite_scalar("--t0", t0)
    if t0 < 0:
        raise InputError("--t0", "seconds from the start of the data (>= 0)", repr(t0))
    if recording is not None and not isinstance(recording, Recording):
        raise InputError("recording", "None or a Recording", describe(recording))
    grow = tuple(grow or ())
    for f in grow:
        check_int("grow", f, minimum=3, expected="window sizes in frames (integers >= 3)")
    max_tilt = finite_scalar("max_tilt_std_deg", max_tilt_std_deg, positive=True)
    rec = load_recording(data, tracks=tracks, calib=calib, imu_calib=imu_calib) if recording is None else recording
    i0 = rec.frame_index_at(t0)
    n_fit = (len(rec.frames) - 1 - i0) // stride + 1  # frames a window from i0 can hold at this stride
    if defaults and n_fit < frames:
        if n_fit < 5:  # short data: every frame rather than a 2-frame window
            stride = 1
            n_fit = len(rec.frames) - i0
        frames = max(3, min(frames, n_fit))
    span = (frames - 1) * stride
    if span >= len(rec.frames):
        raise InputError("--frames", f"a window of {frames} frames every {stride} inside the data's "
                         f"{len(rec.frames)} frames (at most {(len(rec.frames) - 1) // stride + 1} frames at this "
                         "stride)", repr(frames))
    if i0 + span >= len(rec.frames):
        raise InputError("--t0", f"a window of {frames} frames every {stride} inside the data "
                         f"(last start {rec.frames[len(rec.frames) - 1 - span].t:.2f} s)", f"{t0!r}")
    imu = rec.imu
    if refine_config is not None and not isinstance(refine_config, RefineConfig):
        raise InputError("refine_config", "None or a RefineConfig", describe(refine_config))
    refine_config = INIT_REFINE if refine_config is None else refine_config
    ba = None
    if known_acc_bias is not None:
        ba = float_array("--acc-bias", known_acc_bias, (3,))
        imu = ImuData(imu.t, imu.gyro, imu.acc - ba)
        refine_config = dataclasses.replace(refine_config, graph=dataclasses.replace(refine_config.graph,
                                                                                     estimate_acc_bias=False))
    sizes = [frames]
    for f in sorted(grow):
        f = min(f, n_fit)
        if f > sizes[-1]:
            sizes.append(f)
    attempts = []
    best = first = None
    elapsed = 0.0
    for n_frames in sizes:
        window = frames_window(imu, rec.rig, rec.frames[i0:i0 + (n_frames - 1) * stride + 1], stride)
        if window is None:
            if first is None:
                raise InputError("--t0", "a window with feature tracks", f"no track in the window at {t0!r}")
            break
        out = initialise_window(window, solver=solver, do_refine=do_refine, refine_config=refine_config,
                                gates=gates, acc_bias=acc_bias)
        tilt = out.tilt_std_deg
        elapsed += out.elapsed
        attempts.append({"frames": n_frames, "window_s": float(window.t_end - window.t0), "status": out.status,
                         "tilt_std_deg": tilt if np.isfinite(tilt) else None})
        first = (out, n_frames) if first is None else first
        if out.ok and (best is None or tilt < best[0].tilt_std_deg):
            best = (out, n_frames)
        if out.ok and (not do_refine or tilt <= max_tilt):
            break
        if out.ok and out.refine.noise is not None:
            # the next, longer window (same start) starts from this window's estimated noise levels
            refine_config = dataclasses.replace(refine_config, graph=dataclasses.replace(
                refine_config.graph, pixel_sigma=out.refine.pixel_sigma, imu_noise_scale=out.refine.imu_noise_scale))
    out, n_frames = best if best is not None else first
    return InitRun(outcome=out, frames=n_frames, stride=stride, solver=solver, attempts=attempts, elapsed=elapsed,
                   recording=rec, known_acc_bias=ba)


def init_json(run: InitRun) -> dict:
    """The CLI's JSON object of an :class:`InitRun` (keys: see :func:`init_at`)."""
    out, n_frames, rec, ba = run.outcome, run.frames, run.recording, run.known_acc_bias
    window = out.window
    cf = out.closed_form

    def vec(x):
        return [float(v) for v in np.asarray(x)]

    tilt = out.tilt_std_deg
    return {
        "t0": float(window.t0), "t0_abs": float(window.t0 + rec.t0_abs), "status": out.status, "reason": out.reason,
        "v0_imu": vec(out.v0), "g0_imu": vec(out.g0),
        "acc_bias": vec(out.acc_bias if ba is None else out.acc_bias + ba), "gyro_bias": vec(out.gyro_bias),
        "acc_bias_known": ba is not None,
        "iterations": out.iterations, "solver": run.solver, "refined": out.refine is not None,
        "tracks": rec.tracks,
        "frames": n_frames, "stride": run.stride, "window_s": float(window.t_end - window.t0),
        "n_observations": len(window.obs), "n_points": int(cf.diagnostics.n_points),
        "n_dropped_tracks": out.n_dropped_tracks,
        "tilt_std_deg": tilt if np.isfinite(tilt) else None,
        "velocity_std": out.velocity_std if np.isfinite(out.velocity_std) else None,
        "pixel_sigma": float(out.refine.pixel_sigma) if out.refine is not None else None,
        "imu_noise_scale": float(out.refine.imu_noise_scale) if out.refine is not None else None,
        "attempts": run.attempts,
        "elapsed_ms": run.elapsed * 1e3,
        "closed_form": {"status": str(cf.status), "reason": cf.reason, "v0_imu": vec(cf.v0), "g0_imu": vec(cf.g0),
                        "cond": float(cf.diagnostics.cond), "parallax_deg": float(cf.diagnostics.parallax_deg)},
    }
