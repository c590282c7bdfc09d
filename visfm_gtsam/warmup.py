"""Compile (or load from numba's cache) the p2o kernels in this process, now.

The library never compiles on its own (see :mod:`visfm_gtsam.backend`): on a
cold cache the automatic backend is the numpy reference.  :func:`warm_up`
(``visfm warmup`` on the command line) is the explicit step:

1. if numba is not importable, nothing happens: the numpy reference serves;
2. otherwise a tiny mono and a tiny stereo window run through the public calls
   with ``backend="numba"`` (the kernels are compiled for the argument types the
   library passes: read-only arrays of the data model, the solvers' own
   temporaries), which compiles every kernel into numba's on-disk cache, or
   loads it from there when an earlier process compiled it;
3. if this process has not decided its automatic backend yet, it is
   ``"numba"`` from now on; later processes find the cache warm and decide
   ``"numba"`` too.

It sits above the solvers and the simulator it uses.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .backend import kernels_cached, mark_warm, numba_available, resolve
from .closed_form import NO_GATES, solve_o2o, solve_p2o
from .kinematics import ImuKinematics
from .sim import SimSequence, make_rig, walking_trajectory

__all__ = ["warm_up", "WarmUp"]


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did.

    backend: what ``backend=None`` resolves to in this process after the call: ``VISFM_BACKEND`` if set, else
        the automatic choice ("numba"; "numpy" without numba, or when this process had decided "numpy" before
        the call -- the automatic choice never changes within a process).
    seconds: wall time of the call, s (compilation on a cold cache, loading on a warm one).
    was_cached: whether numba's cache held every kernel before the call (None: cannot tell; False without
        numba).
    compiled: whether the kernels ran (False without numba).
    """

    backend: str
    seconds: float
    was_cached: bool | None
    compiled: bool


def warm_up() -> WarmUp:
    """Load (or compile) the numba kernels in this process now rather than on a first solve.

    Returns a :class:`WarmUp`; never starts a process.  Without numba it returns at once
    (``compiled=False``, backend "numpy").
    """
    t_start = time.perf_counter()
    if not numba_available():
        return WarmUp("numpy", time.perf_counter() - t_start, False, False)
    was_cached = kernels_cached()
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
    return WarmUp(resolve(None), time.perf_counter() - t_start, was_cached, True)
