"""Observability and quality gates of a closed-form solve.

A failing gate turns the result into ``ok=False`` with a :class:`Status` and a
reason that names the measured value and the threshold; the numbers are still
returned (they are what the solver computed).  Gates detect windows whose
state is *unobservable or nearly so*; they do not promise accuracy (see the
single-camera note at the end).

Defaults, calibrated on the paper's set-up (800 Hz IMU with 2e-3 m/s^2/sqrt(Hz)
and 1.7e-4 rad/s/sqrt(Hz) noise, 30 Hz VGA, 5 frames every 3rd frame, 100
points at 1-15 m, 0.3-1 px pixel noise; 30 walking windows per configuration,
and the named scenes of :mod:`visfm_gtsam.sim.degenerate`):

* ``min_frames``: the paper's resolvability notes (Sec. IV): with varying
  acceleration a single camera needs 5 frames (6 with accelerometer bias), a
  stereo or multi-camera rig 3 (4 with bias).  ``None`` picks those numbers.
  Two frames leave the reduced system singular: the status is still
  TOO_FEW_FRAMES (the cause), not ILL_CONDITIONED.
* ``min_points`` = 5 points with >= 2 observations: fewer makes the
  structure-dependent terms of the reduced system rank-deficient in practice
  (3-4 points gave 4-27 % velocity error where 100 points give 1-4 %).
* ``static_max_rotation_deg`` = 1 deg (single camera): a window whose IMU
  shows neither rotation above this nor acceleration variation (below
  ``min_acc_excitation``) and whose rays show no parallax is ``STATIC``.  The
  IMU then gives v0 = 0 and g0 (the numbers returned are right), but depths are
  unobservable: use a static initialisation.  Measured at rest: 0 deg
  (noise-free), 0.13-0.16 deg with the noise above plus a 0.005 rad/s
  uncorrected gyro bias; moving windows rotate >= 1.1 deg (3 frames) and
  >= 2.8 deg (5 frames).  A stereo rig at rest is *solvable* (the baseline
  triangulates the points, the still image sequence gives v0 = 0, the
  accelerometer g0; measured |v0| error 0.01 m/s, gravity 0.35 deg) and gets
  ``OK`` (unbiased model).
* ``min_acc_excitation`` = 0.1 m/s^2 RMS variation of the frame-to-frame mean
  linear acceleration, single camera only: below it a single camera cannot see
  metric scale (constant velocity is the textbook degenerate case: measured
  1e-14 noise-free, 0.010 and 0.049 m/s^2 with 2e-3 and 1e-2 m/s^2/sqrt(Hz)
  accelerometer noise, so the former 0.05 let noisy constant-velocity windows
  through); good windows measured >= 0.77 (walking), >= 0.82 (planar).  The
  former 0.25 refused real EuRoC V1_01 2.1 s windows at 0.19-0.25 m/s^2 whose
  refined velocity agreed with the VIO to 0.02-0.05 m/s (T = 7-9.5 s); among
  accepted windows the refined velocity error does not depend on this measure
  (Spearman rho -0.03 over 43 windows), so the gate is only a degeneracy test.
  How well a window determines the state is LM's marginal covariance
  (``InitOutcome.tilt_std_deg`` / ``velocity_std``), not this number.  A rig
  with a baseline measures scale directly, so the gate does not apply to it:
  a stereo rig at constant velocity is solvable (measured 2.6 % median
  velocity error, like general motion).
* ``min_rotation_deg`` = 5 deg (biased model only): without rotation the
  accelerometer bias is inseparable from gravity (Sec. III, B_i = t^2/2 I).
  Planar motion without rotation, static and constant-velocity scenes measure
  0 deg; below ~5 deg every noisy biased window measured had > 10 deg gravity
  error.
* ``min_rotation_axes_deg`` = 1 deg (biased model without the gravity
  constraint): rotation about a second axis is then required (Property 15 of
  Martinelli's IJCV paper, quoted in Sec. III).
* ``min_parallax_deg`` = 0.5 deg median (over points) of the largest angle
  between two rays of a point: below it depths are unobservable at 0.1-0.3 deg
  tracking noise.  Measured: mono at rest 0.10-0.12 deg, mono pure rotation
  0.11-0.16 deg (only the 5 cm lever arm translates the camera); good mono
  windows >= 0.43 deg at 5 frames (>= 1.07 median), stereo >= 1.45; stereo at
  rest or rotating in place 0.61-0.82 (the baseline).
* ``max_cond`` = 5e3 on the Jacobi-scaled reduced normal matrix of the unbiased
  (6x6) model: good windows measured 40-70 (stereo) and 60-1.4e3 (mono, up to
  2 s windows); all points on one bearing of the reference camera (a line of
  points) measured 2e2-7e4 (mono) and 2e2-1.3e4 (stereo), so the gate flags
  most such windows.  ``max_cond_biased`` = 1e7 for the 9x9 biased model, whose
  good windows already measure 1e3-3e6 (bias and gravity are nearly parallel
  over short windows): there the condition number does not separate good from
  bad and ``max_acc_bias`` does the work.
* ``max_acc_bias`` = 1 m/s^2 (biased model): no calibrated MEMS accelerometer is
  that far off (consumer parts specify 0.2-0.8 m/s^2 zero-g offset); a larger
  estimate is the bias absorbing gravity because the window does not separate
  them.  Measured on noisy 5-7 frame windows: |b_a| error 5-19 m/s^2 where the
  gravity error was 10-175 deg, < 0.7 m/s^2 where it was < 4 deg.
* ``min_cheirality`` = 0.95 share of positive depths (the paper saw none
  negative; noisy mono windows measured >= 0.957 at 1 px).
* ``max_gravity_deviation`` = 0.1: relative deviation of the unconstrained
  |g0| from the expected magnitude; a larger one means the model does not fit
  (bad calibration, time offset, bias, outliers, weak geometry), even if the
  constrained solve hides it.  Good stereo windows measured <= 0.01 (0.3 px)
  and <= 0.05 (1 px), mono 1 s windows <= 0.003; 5-frame mono windows reach
  0.12-0.22, and those are the ones with 20-110 % velocity error.  Broken
  inputs on a good stereo window measured: 30 ms camera-IMU time offset
  0.16-0.20, accelerometer scale 1.3 0.23, gyro sign flipped 0.23-0.27 -- all
  passed the former 0.25 with 0.2-1.4 m/s velocity error.

Single camera, honestly: over 0.46 s at 0.3 px a single camera's scale is
noise-limited even when every gate passes (measured median velocity error
23 % walking, 74 % planar); with 1-2 s windows it is 2-10 %.  Use longer
windows for a single camera; a stereo rig gives 1-4 % at 0.46 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .._checks import describe, finite_scalar
from ..errors import InputError
from ..types import Status

__all__ = ["QualityGates", "DEFAULT_GATES", "NO_GATES", "BASELINE_MIN_M", "evaluate_gates"]

#: A rig whose cameras are more than this apart (m) measures scale itself (the single-camera gates
#: do not apply to it).
BASELINE_MIN_M = 1e-3


@dataclass(frozen=True)
class QualityGates:
    """Thresholds of the gates (see the module docstring for each default and why)."""

    min_frames: int | None = None
    min_points: int = 5
    min_acc_excitation: float = 0.1
    min_rotation_deg: float = 5.0
    min_rotation_axes_deg: float = 1.0
    min_parallax_deg: float = 0.5
    max_cond: float = 5e3
    min_cheirality: float = 0.95
    max_gravity_deviation: float = 0.1
    max_cond_biased: float = 1e7
    max_acc_bias: float = 1.0
    static_max_rotation_deg: float = 1.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            name = f"gates.{f.name}"
            if f.name in ("min_frames", "min_points"):
                if v is None and f.name == "min_frames":
                    continue
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 1:
                    raise InputError(name, ("None or " if f.name == "min_frames" else "") + "a positive integer",
                                     describe(v))
                object.__setattr__(self, f.name, int(v))
                continue
            if f.name.startswith("max_") and isinstance(v, (int, float, np.floating)) \
                    and not isinstance(v, bool) and v == float("inf"):
                object.__setattr__(self, f.name, float("inf"))
                continue
            x = finite_scalar(name, v, nonneg=True)
            if f.name == "min_cheirality" and x > 1.0:
                raise InputError(name, "a share in [0, 1]", repr(x))
            if f.name.startswith("max_cond") and x < 1.0:
                raise InputError(name, "a condition number >= 1 (or inf)", repr(x))
            object.__setattr__(self, f.name, x)

    def frames_needed(self, multi_camera: bool, acc_bias: bool) -> int:
        if self.min_frames is not None:
            return self.min_frames
        if multi_camera:
            return 4 if acc_bias else 3
        return 6 if acc_bias else 5


DEFAULT_GATES = QualityGates()

#: Gates that only refuse what cannot be computed at all (for experiments that
#: must report every window).
NO_GATES = QualityGates(min_frames=1, min_points=1, min_acc_excitation=0.0, min_rotation_deg=0.0,
                        min_rotation_axes_deg=0.0, min_parallax_deg=0.0, max_cond=float("inf"),
                        min_cheirality=0.0, max_gravity_deviation=float("inf"), max_cond_biased=float("inf"),
                        max_acc_bias=float("inf"), static_max_rotation_deg=0.0)


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def evaluate_gates(gates: QualityGates, *, multi_camera: bool, n_frames: int, n_points: int, acc_bias: bool,
                   gamma: float | None, cond: float, cheirality: float, g_free_norm: float,
                   excitation: float, rot_deg: float, rot_axes_deg: float, parallax_deg: float,
                   acc_bias_norm: float | None = None, solved: bool = True) -> tuple[Status, str]:
    """First failing gate (fixed order, the root cause first) and a reason listing every failure.

    Every input is a number the solver already computed (plain floats: both backends share this
    logic).  g_free_norm: |g0| of the unconstrained solve (NaN if singular); acc_bias_norm: |b_a|
    of the biased model (None without).  The gates up to the rotation ones depend only on the data
    (IMU, bearings, counts), so with ``solved=False`` (singular or non-finite solve) they still name
    the cause; otherwise the status is ILL_CONDITIONED.
    """
    fails: list[tuple[Status, str]] = []
    multi = bool(multi_camera)
    need = gates.frames_needed(multi, acc_bias)
    nf = n_frames
    low_exc = _finite(excitation) and excitation < gates.min_acc_excitation
    if (not multi and rot_deg < gates.static_max_rotation_deg and low_exc
            and parallax_deg < gates.min_parallax_deg):
        fails.append((Status.STATIC, f"single camera at rest: rotation {rot_deg:.3g} deg < "
                      f"{gates.static_max_rotation_deg:g} deg, acceleration variation {excitation:.3g} m/s^2, "
                      f"parallax {parallax_deg:.3g} deg (v0 = 0 and g0 are determined, depths are not: "
                      "use a static initialisation)"))
    if nf < need:
        fails.append((Status.TOO_FEW_FRAMES, f"{nf} frames, need {need} for a "
                      f"{'multi-camera' if multi else 'single-camera'} {'biased' if acc_bias else 'unbiased'} model"))
    if n_points < gates.min_points:
        fails.append((Status.TOO_FEW_POINTS, f"{n_points} points, need {gates.min_points}"))
    if parallax_deg < gates.min_parallax_deg:
        fails.append((Status.LOW_PARALLAX, f"median parallax {parallax_deg:.3g} deg < {gates.min_parallax_deg:g} deg"))
    if not multi and low_exc:
        fails.append((Status.LOW_ACCELERATION, f"acceleration variation {excitation:.3g} m/s^2 < "
                      f"{gates.min_acc_excitation:g} m/s^2 (scale unobservable for a single camera)"))
    if acc_bias and rot_deg < gates.min_rotation_deg:
        fails.append((Status.LOW_ROTATION, f"rotation {rot_deg:.3g} deg < {gates.min_rotation_deg:g} deg: "
                      "accelerometer bias inseparable from gravity"))
    elif acc_bias and gamma is None and rot_axes_deg < gates.min_rotation_axes_deg:
        fails.append((Status.LOW_ROTATION, f"rotation about a second axis {rot_axes_deg:.3g} deg < "
                      f"{gates.min_rotation_axes_deg:g} deg: the unconstrained biased model needs two axes"))
    if not solved:
        fails.append((Status.ILL_CONDITIONED, f"reduced system numerically singular (condition number {cond:.3g})"))
        return fails[0][0], "; ".join(r for _, r in fails)
    max_cond = gates.max_cond_biased if acc_bias else gates.max_cond
    if not (cond <= max_cond):
        fails.append((Status.ILL_CONDITIONED, f"condition number {cond:.3g} > {max_cond:.3g}"))
    if acc_bias and _finite(acc_bias_norm):
        if acc_bias_norm > gates.max_acc_bias:
            fails.append((Status.ILL_CONDITIONED, f"estimated accelerometer bias |b_a| = {acc_bias_norm:.3g} m/s^2 > "
                          f"{gates.max_acc_bias:g} m/s^2: the window does not separate bias from gravity "
                          "(more rotation or a longer window needed)"))
    if _finite(cheirality) and cheirality < gates.min_cheirality:
        fails.append((Status.CHEIRALITY, f"{100 * (1 - cheirality):.3g} % negative depths "
                      f"(allowed {100 * (1 - gates.min_cheirality):.3g} %)"))
    if gamma is not None and _finite(g_free_norm):
        dev = abs(g_free_norm - gamma) / gamma
        if dev > gates.max_gravity_deviation:
            fails.append((Status.GRAVITY_MISMATCH, f"unconstrained |g0| = {g_free_norm:.4g} m/s^2 "
                          f"deviates {100 * dev:.3g} % from {gamma:g} "
                          f"(allowed {100 * gates.max_gravity_deviation:.3g} %)"))
    if not fails:
        return Status.OK, ""
    return fails[0][0], "; ".join(r for _, r in fails)
