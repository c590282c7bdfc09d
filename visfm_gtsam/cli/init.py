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
from ..recording import Recording, load_recording
from ..types import ImuData
from ..vio.initialise import INIT_REFINE, frames_window, initialise_window

__all__ = ["InitDefaults", "init_at"]


@dataclass(frozen=True)
class InitDefaults:
    """Recommended window for ``visfm init`` on real 20 Hz data (see docs/real_data.md):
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
    docs/real_data.md), so a known bias is what brings the gravity direction
    below ~0.5 deg.
    Returns a JSON-ready dict (CLI contract: t0, t0_abs, status, reason, v0_imu,
    g0_imu, acc_bias, gyro_bias, iterations, solver; plus details).
    """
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
    refine_config = INIT_REFINE
    ba = None
    if known_acc_bias is not None:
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
