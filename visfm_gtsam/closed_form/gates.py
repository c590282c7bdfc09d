"""Observability and quality gates of a closed-form solve.

A failing gate turns the result into ``ok=False`` with a :class:`Status` and a
reason that names the measured value and the threshold; the numbers are still
returned (they are what the solver computed).  Defaults and why:

* ``min_frames``: the paper's resolvability notes (Sec. IV): with varying
  acceleration a single camera needs 5 frames (6 with accelerometer bias), a
  stereo or multi-camera rig 3 (4 with bias).  ``None`` picks those numbers.
* ``min_points`` = 5 points with >= 2 observations: fewer makes the
  structure-dependent terms of the reduced system rank-deficient in practice.
* ``min_acc_excitation`` = 0.05 m/s^2 RMS variation of the frame-to-frame mean
  linear acceleration: below it a *single* camera cannot see metric scale
  (constant velocity is the textbook degenerate case).  A rig with a baseline
  measures scale directly, so the gate only applies to rigs whose camera
  centres coincide.
* ``min_rotation_deg`` = 2 deg (biased model only): without rotation the
  accelerometer bias is inseparable from gravity (Sec. III, B_i = t^2/2 I).
* ``min_rotation_axes_deg`` = 1 deg (biased model without the gravity
  constraint): rotation about a second axis is then required (Property 15 of
  Martinelli's IJCV paper, quoted in Sec. III).
* ``min_parallax_deg`` = 0.5 deg median (over points) of the largest angle
  between two rays of a point: below it depths are unobservable at typical
  0.1-0.3 deg tracking noise.
* ``max_cond`` = 1e10 on the Jacobi-scaled reduced normal matrix: measured
  well-posed windows sit at 1e2-1e6 (see ``scripts/bench_closed_form.py``).
* ``min_cheirality`` = 0.95 share of positive depths (the paper saw none negative).
* ``max_gravity_deviation`` = 0.25: relative deviation of the unconstrained
  |g0| from the expected magnitude; a larger one means the model does not fit
  (bad calibration, time offset, bias, outliers), even if the constrained
  solve hides it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .._checks import finite_scalar
from ..errors import InputError

__all__ = ["QualityGates", "DEFAULT_GATES", "NO_GATES"]


@dataclass(frozen=True)
class QualityGates:
    min_frames: int | None = None
    min_points: int = 5
    min_acc_excitation: float = 0.05
    min_rotation_deg: float = 2.0
    min_rotation_axes_deg: float = 1.0
    min_parallax_deg: float = 0.5
    max_cond: float = 1e10
    min_cheirality: float = 0.95
    max_gravity_deviation: float = 0.25

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "min_frames":
                if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                    raise InputError("gates.min_frames", "None or a positive integer", repr(v))
                continue
            if f.name == "min_points":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise InputError("gates.min_points", "a positive integer", repr(v))
                continue
            if f.name.startswith("max_") and isinstance(v, (int, float)) and v == float("inf"):
                continue
            finite_scalar(f"gates.{f.name}", v, nonneg=True)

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
                        min_cheirality=0.0, max_gravity_deviation=float("inf"))
