"""Observability and quality gates of a closed-form solve.

A failing gate turns the result into ``ok=False`` with a :class:`Status` and a
reason that names the measured value and the threshold; the numbers are still
returned (they are what the solver computed).  Gates detect windows whose
state is *unobservable or nearly so*; they do not promise accuracy (see the
single-camera note at the end).  Below, each gate's rule, its default and why.
What each gate's quantity measures on good windows, on the named scenes of
:mod:`visfm_gtsam.sim.degenerate` and on broken inputs is printed by
``python scripts/gate_calibration.py`` (tables in docs/robustness.md, "Gate
thresholds and what they were measured on").

* ``min_frames`` (None: by rig and model): the paper's resolvability notes
  (Sec. IV): with varying acceleration a single camera needs 5 frames (6 with
  accelerometer bias), a stereo or multi-camera rig 3 (4 with bias).  A single
  camera sees its positions only up to one common scale, which the IMU must
  supply besides v0 and g0 (and b_a), so it needs more frames than a rig whose
  baseline measures the positions.  On noise-free windows the calibration shows
  the single-camera counts one frame above the first regular system, the
  unbiased stereo count at it, and the biased stereo count still nearly
  singular (``max_cond_biased`` refuses those).  Two frames leave the reduced
  system singular: the status is still TOO_FEW_FRAMES (the cause), not
  ILL_CONDITIONED.
* ``min_points`` = 5 points with >= 2 observations: not a rank limit (a
  stereo window with fewer points is still solvable) but a floor against
  solving from a handful of tracks, where the noise of each one enters the
  solution at full weight; the velocity error shrinks steadily with the point
  count.
* ``static_max_rotation_deg`` = 1 deg (single camera): a window whose IMU
  shows neither rotation above this nor acceleration variation (below
  ``min_acc_excitation``) and whose rays show no parallax (below
  ``min_parallax_deg``) is ``STATIC``.  The IMU then gives v0 = 0 and g0 (the
  numbers returned are right), but a camera that does not move cannot
  triangulate, so depths are unobservable: use a static initialisation.  The
  threshold sits between what the gyroscope integrates at rest (its noise and
  an uncorrected bias) and what the slowest moving windows rotate.  A stereo
  rig at rest is *solvable* (the baseline triangulates the points, the still
  image sequence gives v0 = 0, the accelerometer g0) and gets ``OK``
  (unbiased model).
* ``min_acc_excitation`` = 0.1 m/s^2 RMS variation of the mean linear
  acceleration between consecutive frames, single camera only: a single
  camera's translation is known up to scale, and the metric scale comes from
  the variation of the acceleration the IMU measures; at constant velocity
  (the textbook degenerate case) there is none, and what the measure then
  shows is accelerometer noise.  The threshold sits above constant-velocity
  windows with a noisier accelerometer than the paper's and below walking,
  planar and real EuRoC V1_01 windows.  Among accepted windows the measure
  does not predict accuracy (planar single-camera windows pass it with large
  velocity errors): the gate is only a degeneracy test.  How well a window
  determines the state is LM's marginal covariance
  (``InitOutcome.tilt_std_deg`` / ``velocity_std``), not this number.  A rig
  with a baseline measures scale directly, so the gate does not apply to it: a
  stereo rig at constant velocity is solvable.
* ``min_rotation_deg`` = 5 deg (biased model only): without rotation the
  accelerometer bias is inseparable from gravity (Sec. III, B_i = t^2/2 I):
  both are then constant in the body frame, and only a change of orientation
  turns gravity against the bias.  Scenes without rotation (planar, static,
  constant velocity) measure practically zero; biased windows just under the
  threshold still have large gravity errors.
* ``min_rotation_axes_deg`` = 1 deg (biased model without the gravity
  constraint): rotation about a second axis is then required (Property 15 of
  Martinelli's IJCV paper, quoted in Sec. III).  About a single axis the bias
  and gravity components along that axis stay constant in the body frame;
  only the constraint |g0| = gamma would fix them.
* ``min_parallax_deg`` = 0.5 deg: median over points of twice the largest
  angle between a ray and the point's mean ray.  Depth comes from
  triangulation; when a point's rays are nearly parallel their angle is
  comparable to the tracking noise and the depth is unobservable.  A single
  camera at rest or rotating in place sees only the parallax of its lever arm
  and stays below the threshold; a stereo baseline alone (at rest, rotating in
  place) clears it, as do moving windows.
* ``max_cond`` = 5e3 on the 2-norm condition number of the Jacobi-scaled
  reduced normal matrix of the unbiased (6x6) model: a large one means a
  direction of (v0, g0) the window barely constrains.  Good stereo and mono
  windows (also of 1-2 s), planar scenes and real V1_01 windows stay well
  below; all points on one ray of the reference camera (a line of points), the
  structure degeneracy, exceeds it in most single-camera and many stereo
  windows.  ``max_cond_biased`` = 1e7 for the 9x9 biased model, whose good
  windows already have large condition numbers (bias and gravity columns are
  nearly parallel over short windows): there the condition number does not
  separate good from bad, the threshold only refuses nearly singular systems
  and ``max_acc_bias`` does the work.
* ``max_acc_bias`` = 1 m/s^2 (biased model): no calibrated MEMS accelerometer
  is that far off; a larger estimate is the bias absorbing gravity because the
  window does not separate them.  Biased windows above it are the ones with
  large gravity errors, those below it have small ones.
* ``min_cheirality`` = 0.95 share of positive depths: points behind the
  camera mean a wrong model or wrong data (a mirrored image, wrong matches),
  not noise; noisy synthetic windows stay above it.
* ``max_gravity_deviation`` = 0.1: relative deviation of the unconstrained
  |g0| from the expected magnitude; a larger one means the model does not fit
  (bad calibration, time offset, bias, outliers, weak geometry), even if the
  constrained solve hides it.  Good stereo windows and 1 s single-camera
  windows stay below it; short single-camera windows spread up to and beyond
  it, and those beyond it have the larger velocity errors on the median.
  Broken inputs on a good stereo window: an accelerometer scale error is
  caught, a camera-IMU time offset mostly, a flipped gyroscope sign only in
  part (the other windows come back ``OK`` with large velocity errors).

Single camera, honestly: over a 5-frame window (every 3rd frame at 30 Hz) at
0.3 px a single camera's scale is noise-limited even when every gate passes;
measured median velocity errors, printed by ``scripts/gate_calibration.py``
(30 windows each, seed 0): 20 % walking, 77 % planar; 10 % over 1 s and 6 %
over 2 s; a stereo rig 2.4 % over the same 5 frames.  Use longer windows for a
single camera.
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
