"""Compile (or load from numba's cache) the p2o kernels in this process, now.

The kernels are compiled for the argument types the library passes (read-only
arrays of the data model, the solvers' own temporaries), so warming up runs a
tiny mono and stereo window through the public calls.  It sits above the
solvers and the simulator it uses; :mod:`visfm_gtsam.backend` starts it in a
background process on the first run after an install.
"""

from __future__ import annotations

import numpy as np

from .backend import mark_warm, numba_available
from .closed_form import NO_GATES, solve_o2o, solve_p2o
from .kinematics import ImuKinematics
from .sim import SimSequence, make_rig, walking_trajectory

__all__ = ["warm_up"]


def warm_up() -> None:
    """Load (or compile) the numba kernels in this process rather than on the first solve."""
    if not numba_available():
        return
    for stereo in (False, True):
        seq = SimSequence(walking_trajectory(np.random.default_rng(0)), make_rig(stereo=stereo), duration=1.2,
                          imu_rate=200.0)
        w = seq.window(1, 5, 2, rng=np.random.default_rng(1), n_points=16).window
        for acc_bias in (False, True):
            solve_p2o(w, acc_bias=acc_bias, gates=NO_GATES, backend="numba")
        solve_o2o(w, gates=NO_GATES, backend="numba")  # its IMU integration and rotation statistics
        kin = ImuKinematics(w.imu, w.t0, w.t_end, backend="numba")
        for times in (w.obs.t, np.array(w.obs.t)):  # read-only (data model) and writable query times
            kin.at(times)
            kin.velocity_terms(times)
    mark_warm()
