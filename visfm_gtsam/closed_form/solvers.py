"""Registry of the closed-form solvers: one calling convention, looked up by name.

Every solver module (:mod:`.p2o`, :mod:`.o2o`) registers a :class:`SolverSpec`
when imported.  Stages that run a solver repeatedly -- the outlier stage
(:mod:`.outliers`), the gyroscope-bias estimate -- receive the spec instead of
testing a function's name or importing a solver's private helpers, so that
renaming a public function cannot silently change what they do.

The calling convention (``SolverSpec.solve``)::

    solve(window, *, acc_bias=False, gravity=9.81, gyro_bias=None, kinematics=None,
          gates=None, backend=None) -> ClosedFormResult

without the outlier stage.  ``solve_with_residuals`` (optional) has the same
arguments and returns ``(result, r)`` with the point-to-ray residuals r (N, 3) m
in observation order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import InputError

__all__ = ["SolverSpec", "register_solver", "get_solver", "solver_names"]


@dataclass(frozen=True)
class SolverSpec:
    """name: registry key ("p2o", "o2o"); solve: the plain solve; solve_with_residuals:
    the plain solve also returning point-to-ray residuals, or None."""

    name: str
    solve: Callable
    solve_with_residuals: Callable | None = None


_SOLVERS: dict[str, SolverSpec] = {}


def register_solver(spec: SolverSpec) -> SolverSpec:
    """Add ``spec`` to the registry (a name registered twice keeps the newest) and return it."""
    if not isinstance(spec, SolverSpec):
        raise InputError("spec", "a SolverSpec", type(spec).__name__)
    _SOLVERS[spec.name] = spec
    return spec


def solver_names() -> tuple[str, ...]:
    """Registered solver names, in registration order."""
    return tuple(_SOLVERS)


def get_solver(name: str) -> SolverSpec:
    """The registered solver ``name``; InputError listing the known names otherwise."""
    try:
        return _SOLVERS[name]
    except (KeyError, TypeError):
        raise InputError("solver", f"one of {solver_names()}", repr(name)) from None
