"""Drop-in hand-off of a refined initialisation to your own GTSAM smoother.

Two ways to continue from a :class:`RefineResult`:

* keep the whole refined window: ``handoff.graph`` / ``handoff.values`` use the
  standard ``symbol_shorthand`` keys X(i), V(i), B(i), L(j) (world = the
  gravity-aligned nav frame of :mod:`.build`, ``g_W = [0, 0, -|g|]``);
* or start fresh from the newest keyframe: ``handoff.priors`` holds a
  ``PriorFactorPose3``, a ``PriorFactorVector`` (velocity) and a
  ``PriorFactorConstantBias`` on X(k), V(k), B(k) with the marginal
  covariances, and ``handoff.initial`` the matching values.

``handoff.navstate`` / ``handoff.bias`` give the newest state for a
``PreintegratedCombinedMeasurements`` started at ``handoff.time``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X

from .._checks import finite_scalar
from ..errors import InputError
from .refine import RefineResult

__all__ = ["HandOff", "export_for_smoother"]


@dataclass(frozen=True, eq=False)
class HandOff:
    """A refined window, ready for your own smoother.

    Frames and keys: W is the gravity-aligned world of the window graph (z up, ``g_W = [0, 0,
    -|g|]``, origin and yaw of the RCS = the IMU frame at the window's t0); X(i) is the Pose3 of
    the IMU in W, V(i) its velocity in W (m/s), B(i) its ``imuBias.ConstantBias`` (gtsam sign),
    L(j) the landmark of point id j in W (m); i = 0 .. index, one per keyframe of the window.

    graph, values: the whole refined window graph and its optimum (keys above).
    priors, initial: ``PriorFactorPose3`` / ``PriorFactorVector`` / ``PriorFactorConstantBias`` on
    X(index), V(index), B(index) with their marginal covariances (inflated and floored as
    requested), and their values -- to start a fresh smoother from the newest keyframe.
    index: the newest keyframe's index k.  time: its time, s (the window's clock, e.g. the
    recording's seconds from the data start).  navstate, bias: its state, to start a
    ``PreintegratedCombinedMeasurements`` at ``time`` (see :func:`.build.preintegrate`).
    params: the preintegration parameters of the window graph (noise model, gravity).
    R_w_rcs (3, 3): rotation from the RCS into W (``v_W = R_w_rcs @ v_rcs``).
    """

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    priors: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    index: int                 # newest keyframe index k (keys X(k), V(k), B(k))
    time: float                # its time, s (the window's clock)
    navstate: gtsam.NavState
    bias: gtsam.imuBias.ConstantBias
    params: gtsam.PreintegrationCombinedParams
    R_w_rcs: np.ndarray


def _psd(c: np.ndarray, floor: float) -> np.ndarray:
    c = 0.5 * (c + c.T)
    w, U = np.linalg.eigh(c)
    return (U * np.maximum(w, floor)) @ U.T


def export_for_smoother(result: RefineResult, inflate: float = 1.0, min_sigma: float = 1e-6) -> HandOff:
    """Graph, values and newest-keyframe priors of a refined window (see module doc).

    inflate: factor on the marginal covariances (>1 to be conservative);
    min_sigma: floor on the prior standard deviations (keeps them invertible).
    """
    if not isinstance(result, RefineResult):
        raise InputError("result", "a RefineResult", type(result).__name__)
    inflate = finite_scalar("inflate", inflate, positive=True)
    min_sigma = finite_scalar("min_sigma", min_sigma, positive=True)
    if not result.ok:
        raise InputError("result", "a successful refinement (ok=True)", f"status {result.status}: {result.reason}")
    for name in ("cov_pose_last", "cov_velocity_last", "cov_bias_last"):
        if not np.all(np.isfinite(getattr(result, name))):
            raise InputError(f"result.{name}", "finite marginals (RefineConfig(compute_marginals=True))", "NaN")
    k = result.n_keyframes - 1
    vals = result.values
    pose = vals.atPose3(X(k))
    vel = vals.atVector(V(k))
    bias = vals.atConstantBias(B(k))
    floor = min_sigma ** 2
    priors = gtsam.NonlinearFactorGraph()
    priors.add(gtsam.PriorFactorPose3(X(k), pose, gtsam.noiseModel.Gaussian.Covariance(
        _psd(inflate * result.cov_pose_last, floor))))
    priors.add(gtsam.PriorFactorVector(V(k), vel, gtsam.noiseModel.Gaussian.Covariance(
        _psd(inflate * result.cov_velocity_last, floor))))
    priors.add(gtsam.PriorFactorConstantBias(B(k), bias, gtsam.noiseModel.Gaussian.Covariance(
        _psd(inflate * result.cov_bias_last, floor))))
    initial = gtsam.Values()
    initial.insert(X(k), pose)
    initial.insert(V(k), vel)
    initial.insert(B(k), bias)
    return HandOff(graph=result.graph, values=gtsam.Values(vals), priors=priors, initial=initial, index=k,
                   time=float(result.keyframe_times[-1]), navstate=gtsam.NavState(pose, vel), bias=bias,
                   params=result.window_graph.params, R_w_rcs=result.window_graph.R_w_rcs)
