"""Closed-form visual-inertial structure from motion (numpy + scipy only; no gtsam).

Modules, bottom up: ``gravity`` (the |g0| = gamma constrained solve), ``gates``
(quality gates), ``common`` (pre-processing shared by the solvers),
``solvers`` (the registry), ``outliers`` (the outlier stage around any
registered solver), ``p2o`` and ``o2o`` (the solvers), ``gyro_bias`` (b_g by
minimising the p2o residual), ``time_offset`` (the camera-IMU time offset with b_g, by
the same residual).  See docs/design.md.
"""

from .gates import DEFAULT_GATES, NO_GATES, QualityGates
from .o2o import solve_o2o
from .outliers import OutlierConfig
from .p2o import solve_p2o
from .solvers import SolverSpec, get_solver, solver_names
from .time_offset import TimeOffsetEstimate, estimate_time_offset

__all__ = ["solve_p2o", "solve_o2o", "QualityGates", "DEFAULT_GATES", "NO_GATES", "OutlierConfig", "SolverSpec",
           "get_solver", "solver_names", "estimate_time_offset", "TimeOffsetEstimate"]
