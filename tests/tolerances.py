"""Machine-precision tolerances derived from the problem, and a record of every tight bound's margin.

A noise-free test can only promise what floating point allows, and that depends
on the system it checks, not on the machine it ran on.  Different BLAS kernels
(``OPENBLAS_CORETYPE=Haswell`` against ``Sandybridge``), numba's loop order
and fused multiply-adds all change the last digits; a fixed ``1e-9`` that
happens to hold on one machine fails on another.  The rule here:

* a linear solve with (Jacobi-scaled) condition number ``cond`` built from
  ``n`` accumulated terms carries a relative forward error of about
  ``cond * sqrt(n) * eps`` (the statistical model of rounding in a sum of n
  terms, Higham, *Accuracy and Stability of Numerical Algorithms*, Sec. 2.8,
  times the condition number of the solve);
* :func:`solve_tol` multiplies that by :data:`SAFETY`, which covers the
  constants the model leaves out (the Schur complements of the reduction
  subtract sums much larger than their result; the back-substitution of the
  points; the gravity-constraint solve).  ``python scripts/portability_check.py``
  records the ratio error / (cond sqrt(n) eps) on every kernel and backend:
  the largest seen is ~90 (docs/testing.md), so SAFETY = 500 leaves a
  margin of > 5x while still failing a bug at the 1e-7 level on a well
  conditioned window;
* :func:`within` asserts ``err <= bound`` and, when ``VISFM_MARGIN_LOG`` names
  a file, appends the test, the quantity, the error and the bound to it as one
  JSON line, so the portability check can list the tightest margins.
"""

from __future__ import annotations

import json
import os

import numpy as np

EPS = float(np.finfo(float).eps)

#: Constant of :func:`solve_tol` (see the module docstring for how it was chosen).
SAFETY = 500.0


def solve_tol(cond: float, n_terms: int, safety: float = SAFETY) -> float:
    """Relative forward-error bound of a solve with condition ``cond`` from ``n_terms`` accumulated terms."""
    if not np.isfinite(cond) or cond < 1.0:
        raise ValueError(f"cond: expected a finite condition number >= 1, got {cond!r}")
    return float(safety * cond * np.sqrt(max(int(n_terms), 1)) * EPS)


def agreement_tol(scale: float, cond: float = 1.0, n_terms: int = 1, safety: float = SAFETY) -> float:
    """Absolute tolerance for two computations of the same quantity of magnitude ``scale``."""
    return float(max(abs(scale), np.finfo(float).tiny)) * solve_tol(cond, n_terms, safety)


def within(err, bound: float, what: str) -> None:
    """Assert ``err <= bound`` (err a scalar or array: its largest value), recording the margin."""
    e = float(np.max(np.abs(np.asarray(err, dtype=float))))
    log = os.environ.get("VISFM_MARGIN_LOG")
    if log:
        test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" (", 1)[0]
        with open(log, "a") as f:
            f.write(json.dumps({"test": test, "what": what, "err": e, "bound": float(bound)}) + "\n")
    assert np.isfinite(e) and e <= bound, f"{what}: {e:.3g} > bound {bound:.3g}"
