"""Closed-form visual-inertial structure from motion (numpy + scipy only; no gtsam)."""

from .gates import DEFAULT_GATES, NO_GATES, QualityGates
from .o2o import solve_o2o
from .outliers import OutlierConfig
from .p2o import solve_p2o

__all__ = ["solve_p2o", "solve_o2o", "QualityGates", "DEFAULT_GATES", "NO_GATES", "OutlierConfig"]
