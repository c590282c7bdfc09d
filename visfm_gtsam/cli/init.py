"""``visfm init``: one window of a recording, initialised, as the CLI's JSON object.

The JSON keys are part of the CLI contract (t0, t0_abs, status, reason, v0_imu,
g0_imu, acc_bias, gyro_bias, iterations, solver), plus details.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, check_int, describe, finite_scalar
from ..closed_form import QualityGates
from ..errors import InputError
from ..graph.refine import RefineConfig
from ..recording import Recording, load_recording
from ..vio.config import InitConfig, VioConfig
from ..vio.init_policy import InitDecision, initialise_from, known_acc_bias_config

__all__ = ["InitDefaults", "InitRun", "init_at", "init_json", "run_init"]


@dataclass(frozen=True)
class InitDefaults:
    """The first window and the growth schedule of ``visfm init`` as the help text shows them: the
    defaults of the ``init`` section (:class:`visfm_gtsam.vio.config.InitConfig`), which ``visfm
    vio`` uses too.  When the data holds fewer frames than the default window, the window is
    shortened to fit (at least 3 frames; every frame when fewer than 5 fit at the default stride)."""

    frames: int = InitConfig.window_frames
    stride: int = InitConfig.window_stride
    grow: tuple = InitConfig.grow_frames
    max_tilt_std_deg: float = InitConfig.max_tilt_std_deg


_UNSET = object()


@dataclass(frozen=True, eq=False)
class InitRun:
    """What :func:`run_init` decided: the policy's :class:`InitDecision` (its ``outcome`` is the
    returned window's :class:`InitOutcome`, whose ``refine`` holds LM's marginals and noise levels),
    the resolved configuration ``config``, the ``stride`` used, the ``recording`` and the known
    accelerometer bias removed from the IMU (None when estimated)."""

    decision: InitDecision
    config: VioConfig
    stride: int
    recording: Recording
    known_acc_bias: np.ndarray | None

    @property
    def outcome(self):
        """The returned window's :class:`InitOutcome`."""
        return self.decision.outcome


def init_at(data, t0: float, **kwargs) -> dict:
    """``visfm init``: :func:`run_init` (same arguments) as the CLI's JSON-ready dict (:func:`init_json`)."""
    return init_json(run_init(data, t0, **kwargs))


def run_init(data, t0: float, *, frames: int | None = None, stride: int | None = None, solver: str | None = None,
             do_refine: bool = True, recording=None, known_acc_bias=None, gates: QualityGates | None = None,
             acc_bias: bool | None = None, grow=_UNSET, max_tilt_std_deg: float | None = None,
             tracks: str = "auto", calib=None, imu_calib=None, config: VioConfig | None = None,
             progress=None, strict: bool = False, max_imu_gap=None, cameras=None,
             refine_config: RefineConfig | None = None, rerun=None, rerun_every: int = 4) -> InitRun:
    """Initialise on the window starting at the first frame at or after t0 (what ``visfm init`` runs).

    config: the configuration tree (:class:`VioConfig`; its ``init`` section is the policy,
    :func:`visfm_gtsam.vio.init_policy.initialise_from`, shared with ``visfm vio``; its ``imu``
    section with the recording's stated noise gives the IMU noise).  The keyword arguments
    frames / stride / solver / gates / acc_bias / grow / max_tilt_std_deg override that section
    (None: the section's value).  frames / stride None with the default window: shortened to fit
    short data.  grow: window sizes (frames, same stride) tried after ``frames`` (``()``: the single
    window); a size reaching past the data is clipped to the data's end.
    known_acc_bias (3,) m/s^2 (gtsam sign): an accelerometer bias known from elsewhere (a previous
    run, a calibration); it is removed from the IMU and held in LM.
    tracks, calib, imu_calib, strict, max_imu_gap, cameras: how to load ``data``
    (:func:`visfm_gtsam.recording.load_recording`);
    ignored with ``recording``.  On images the front end runs only on the frames the window and its
    growth can use (from the first frame at or after t0), so tracks begin at t0; ``progress``
    wraps that frame iterable (e.g. tqdm).
    refine_config: LM settings in place of the ``init.refine`` section (default :data:`INIT_REFINE`,
    which estimates each window's pixel sigma and IMU noise scale, docs/consistency.md); its IMU
    noise is still the resolved ``imu`` section's.
    Returns an :class:`InitRun`; :func:`init_json` formats it as a JSON-ready dict (CLI contract:
    t0, t0_abs, status, reason, v0_imu, g0_imu, acc_bias, gyro_bias, iterations, solver;
    time_offset, time_offset_std, time_offset_source, tilt_std_deg, velocity_std, imu_noise_source,
    warnings; pixel_sigma and imu_noise_scale, LM's noise levels; plus details, among them ``tracks``: where the tracks
    came from, ``skipped_frames``: frames skipped for a damaged image (named in ``warnings``, as
    spans without tracks are), and ``attempts``: (frames, window_s, status, tilt_std_deg) per window
    tried).  rerun: a .rrd file to record every window tried and the decision into ("" opens a viewer;
    :func:`visfm_gtsam.viewer.record_init`), images and tracks every ``rerun_every`` frames.
    """
    if config is not None and not isinstance(config, VioConfig):
        raise InputError("config", "None or a VioConfig", describe(config))
    cfg = config if config is not None else VioConfig()
    ic = cfg.init
    defaults = frames is None and stride is None
    frames = ic.window_frames if frames is None else frames
    stride = ic.window_stride if stride is None else stride
    for name, v in (("frames", frames), ("stride", stride)):
        check_int(f"--{name}", v, minimum=3 if name == "frames" else 1)
    check_bool("do_refine", do_refine)
    solver = ic.solver if solver is None else solver
    if solver not in ("p2o", "o2o"):
        raise InputError("--solver", "'p2o' or 'o2o'", repr(solver))
    t0 = finite_scalar("--t0", t0)
    if t0 < 0:
        raise InputError("--t0", "seconds from the start of the data (>= 0)", repr(t0))
    if recording is not None and not isinstance(recording, Recording):
        raise InputError("recording", "None or a Recording", describe(recording))
    grow = ic.grow_frames if grow is _UNSET else tuple(grow or ())
    for f in grow:
        check_int("grow", f, minimum=3, expected="window sizes in frames (integers >= 3)")
    max_tilt = ic.max_tilt_std_deg if max_tilt_std_deg is None else finite_scalar(
        "max_tilt_std_deg", max_tilt_std_deg, positive=True)
    def load(n_frames: int) -> Recording:
        return load_recording(data, tracks=tracks, calib=calib, imu_calib=imu_calib, frontend=cfg.frontend,
                              start=t0, max_frames=n_frames, progress=progress, strict=strict,
                              max_imu_gap=max_imu_gap, cameras=cameras)

    def decide(rec: Recording, frames: int, stride: int, memo: dict):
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
                             f"{len(rec.frames)} frames (at most {(len(rec.frames) - 1) // stride + 1} frames at "
                             "this stride)", repr(frames))
        if i0 + span >= len(rec.frames):
            raise InputError("--t0", f"a window of {frames} frames every {stride} inside the data "
                             f"(last start {rec.frames[len(rec.frames) - 1 - span].t:.2f} s)", f"{t0!r}")
        over = {"window_frames": frames, "window_stride": stride, "solver": solver, "grow_frames": grow,
                "max_tilt_std_deg": max_tilt}
        if gates is not None:
            over["gates"] = gates
        if acc_bias is not None:
            over["acc_bias"] = acc_bias
        if refine_config is not None:
            if not isinstance(refine_config, RefineConfig):
                raise InputError("refine_config", "None or a RefineConfig", describe(refine_config))
            over["refine"] = refine_config
        rcfg = dataclasses.replace(cfg, init=dataclasses.replace(ic, **over)).resolved(rec.imu_noise, imu=rec.imu)
        ric = rcfg.init
        imu = rec.imu
        ba = None
        if known_acc_bias is not None:
            ric, imu, ba = known_acc_bias_config(ric, imu, known_acc_bias)
        dec = initialise_from(imu, rec.rig, rec.frames, i0, ric, gravity=rcfg.gravity, prior_offset=rec.time_offset,
                              do_refine=do_refine, memo=memo)
        return dec, rcfg, stride, ba

    memo: dict = {}
    if recording is not None:
        rec = recording
        dec, cfg, stride, ba = decide(rec, frames, stride, memo)
    else:
        # track the first window's frames; the growth's only when the first window does not settle it
        # (front end causal and deterministic: the longer run repeats the first frames' tracks, and the
        # windows already solved are reused through ``memo``)
        first = (frames - 1) * stride + 1
        need = (max((frames, *grow)) - 1) * stride + 1  # the largest window of the schedule
        rec = load(first)
        dec, cfg2, stride2, ba = decide(rec, frames, stride, memo)
        if not dec.final and need > first and len(rec.frames) >= first:
            rec = load(need)
            dec, cfg2, stride2, ba = decide(rec, frames, stride, memo)
        cfg, stride = cfg2, stride2
    if rerun is not None:
        from ..viewer import record_init

        record_init(rerun, rec, dec, memo, rec.frame_index_at(t0), image_every=rerun_every)
    return InitRun(decision=dec, config=cfg, stride=stride, recording=rec, known_acc_bias=ba)


def init_json(run: InitRun) -> dict:
    """The CLI's JSON object of an :class:`InitRun` (keys: see :func:`run_init`)."""
    dec, cfg, rec, ba, stride = run.decision, run.config, run.recording, run.known_acc_bias, run.stride
    out = dec.outcome
    solver = cfg.init.solver
    window = out.window
    cf = out.closed_form
    noise = cfg.imu_noise

    def vec(x):
        return [float(v) for v in np.asarray(x)]

    def fin(x):
        return float(x) if x is not None and np.isfinite(x) else None

    warnings = list(dec.warnings)
    if noise.source == "default" and rec.source != "eqvio":
        warnings.append("IMU noise: no calibration states it; EuRoC's ADIS16448 values assumed")
    from .report import recording_warnings

    warnings.extend(recording_warnings(rec.skipped, rec.blackouts))
    return {
        "t0": float(window.t0), "t0_abs": float(window.t0 + rec.t0_abs), "status": out.status, "reason": out.reason,
        "v0_imu": vec(out.v0), "g0_imu": vec(out.g0),
        "acc_bias": vec(out.acc_bias if ba is None else out.acc_bias + ba), "gyro_bias": vec(out.gyro_bias),
        "acc_bias_known": ba is not None,
        "iterations": out.iterations, "solver": solver, "refined": out.refine is not None,
        "time_offset": float(dec.time_offset), "time_offset_std": fin(dec.time_offset_std),
        "time_offset_source": dec.time_offset_source, "time_offset_note": dec.time_offset_note,
        "tilt_std_deg": fin(out.tilt_std_deg), "velocity_std": fin(out.velocity_std),
        "pixel_sigma": fin(out.refine.pixel_sigma) if out.refine is not None else None,
        "imu_noise_scale": fin(out.refine.imu_noise_scale) if out.refine is not None else None,
        "weak": dec.weak,
        "imu_noise_source": noise.source, "imu_noise": noise.describe(),
        "imu_noise_rest_scale": float(noise.rest_scale),
        "imu_noise_rest_span": list(noise.rest_span) if noise.rest_span is not None else None,
        "warnings": warnings,
        "skipped_frames": len(rec.skipped),
        "tracks": rec.tracks,
        "frames": dec.frames, "stride": stride, "window_s": float(window.t_end - window.t0),
        "n_observations": len(window.obs), "n_points": int(cf.diagnostics.n_points),
        "n_dropped_tracks": out.n_dropped_tracks,
        "attempts": list(dec.attempts),
        "elapsed_ms": dec.elapsed * 1e3,
        "closed_form": {"status": str(cf.status), "reason": cf.reason, "v0_imu": vec(cf.v0), "g0_imu": vec(cf.g0),
                        "cond": float(cf.diagnostics.cond), "parallax_deg": float(cf.diagnostics.parallax_deg)},
    }
