"""One initialisation attempt on one window: closed form -> quality gates -> LM.

1. Gyroscope bias by minimising the p2o residual (:func:`estimate_gyro_bias`),
   optional;
2. the closed form (p2o or o2o) at that bias, with the quality gates;
3. if the gates pass, Levenberg-Marquardt on the window graph (:func:`refine`).

The outcome says which stage decided (status/reason) and carries every
intermediate result.  :func:`frames_window` cuts a :class:`Window` from a list
of frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, describe
from ..closed_form import QualityGates, solve_o2o, solve_p2o
from ..closed_form.gyro_bias import estimate_gyro_bias
from ..errors import InputError
from ..graph.build import GraphConfig
from ..graph.refine import RefineConfig, refine
from ..types import ImuData, Rig, Window, observations_from_frames

__all__ = ["INIT_REFINE", "InitOutcome", "initialise_window", "frames_window"]

#: LM settings of an initialisation window (the policy's, ``visfm init``'s and
#: :func:`initialise_window`'s default): tracks of >= 3 observations with >= 1 deg
#: parallax; stop when the state moves less than ``state_tol`` between iterations.
INIT_REFINE = RefineConfig(graph=GraphConfig(min_track_length=3, min_parallax_deg=1.0), max_iterations=20,
                           relative_tol=1e-6, absolute_tol=1e-6, state_tol=1e-3)


def frames_window(imu: ImuData, rig: Rig, frames: list, stride: int) -> Window | None:
    """A Window over ``frames[::stride]`` (the last frame included), or None if it has no track."""
    fr = frames[::-1][::stride][::-1]
    if sum(len(f) for f in fr) == 0:
        return None
    obs = observations_from_frames(fr).drop_short_tracks(2)
    if len(obs) == 0:
        return None
    return Window(imu, rig, obs, t0=float(min(fr[0].t, obs.t.min())))


@dataclass(frozen=True, eq=False)
class InitOutcome:
    """One initialisation attempt on a window.

    v0, g0 (3,): IMU velocity and gravity in the RCS (IMU frame at window.t0;
    refined frame when LM ran), acc_bias, gyro_bias (gtsam sign), status/reason
    of the last stage that ran, iterations (LM, 0 without), elapsed (s).
    """

    window: Window
    closed_form: object
    gyro: object
    refine: object
    ok: bool
    status: str
    reason: str
    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    iterations: int
    elapsed: float


def initialise_window(window: Window, *, solver: str = "p2o", estimate_gyro: bool = True, acc_bias: bool = False,
                      gravity: float = 9.81, gates: QualityGates | None = None,
                      refine_config: RefineConfig | None = None, do_refine: bool = True) -> InitOutcome:
    """Closed form (with gyroscope-bias estimation) -> quality gates -> LM on one window.

    solver: "p2o" or "o2o"; estimate_gyro: b_g by :func:`estimate_gyro_bias` first (p2o
    at that bias is then the seed; o2o is solved at that bias); acc_bias: the 9x9 model;
    gravity m/s^2; gates: the closed form's quality gates (default DEFAULT_GATES);
    refine_config: LM settings (default :data:`INIT_REFINE`); do_refine: False stops
    after the closed form.  Expected failures come back in the outcome's status.
    """
    if solver not in ("p2o", "o2o"):
        raise InputError("solver", "'p2o' or 'o2o'", repr(solver))
    for name, v in (("estimate_gyro", estimate_gyro), ("acc_bias", acc_bias), ("do_refine", do_refine)):
        check_bool(name, v)
    if refine_config is not None and not isinstance(refine_config, RefineConfig):
        raise InputError("refine_config", "None or a RefineConfig", describe(refine_config))
    t_start = time.perf_counter()
    gyro = None
    bg = None
    if estimate_gyro:
        gyro = estimate_gyro_bias(window, acc_bias=acc_bias, gravity=gravity, gates=gates)
        bg = gyro.gyro_bias
    if solver == "p2o":
        seed = gyro.result if gyro is not None else solve_p2o(window, acc_bias=acc_bias, gravity=gravity, gates=gates)
    else:
        seed = solve_o2o(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=bg, gates=gates)
    rr = None
    state = (seed.v0, seed.g0, seed.acc_bias, seed.gyro_bias)
    status, reason, ok, iters = str(seed.status), seed.reason, seed.ok, 0
    if seed.ok and do_refine:
        rr = refine(window, seed, refine_config if refine_config is not None else INIT_REFINE)
        iters = rr.iterations
        state = (rr.v0, rr.g0, rr.acc_bias, rr.gyro_bias)
        ok, status, reason = rr.ok, str(rr.status), rr.reason  # rr.ok implies converged
    return InitOutcome(window=window, closed_form=seed, gyro=gyro, refine=rr, ok=bool(ok), status=status,
                       reason=reason, v0=np.asarray(state[0]), g0=np.asarray(state[1]),
                       acc_bias=np.asarray(state[2]), gyro_bias=np.asarray(state[3]), iterations=int(iters),
                       elapsed=time.perf_counter() - t_start)
