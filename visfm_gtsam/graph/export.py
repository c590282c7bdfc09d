"""Drop-in hand-off of a refined initialisation to your own GTSAM smoother.

Three ways to continue from a :class:`RefineResult`:

* keep the whole refined window: ``handoff.graph`` / ``handoff.values`` use the
  standard ``symbol_shorthand`` keys X(i), V(i), B(i), L(j) (world = the
  gravity-aligned nav frame of :mod:`.build`, ``g_W = [0, 0, -|g|]``);
* or start fresh from the newest keyframe with independent priors:
  ``handoff.priors`` holds a ``PriorFactorPose3``, a ``PriorFactorVector``
  (velocity) and a ``PriorFactorConstantBias`` on X(k), V(k), B(k) with the
  marginal covariances, ``handoff.initial`` the matching values, and
  ``handoff.landmark_priors`` / ``handoff.landmark_initial`` the same for the
  window's landmarks L(j) (``PriorFactorPoint3``), so that a landmark can be
  reused with a single new observation (without a prior it is free along its
  ray and iSAM2 throws an indeterminate linear system);
* or start fresh with the exact joint marginal: ``handoff.joint_prior()`` gives
  one ``LinearContainerFactor`` on X(k), V(k), B(k) and those L(j) that keeps
  every correlation between them.

``handoff.navstate`` / ``handoff.bias`` give the newest state for a
``PreintegratedCombinedMeasurements`` started at ``handoff.time``.

Steps of :func:`export_for_smoother`:

1. Priors on X(k), V(k), B(k) from the marginals the refinement computed
   (``RefineResult.cov_*_last``), times ``inflate``, eigenvalues floored at
   ``min_sigma^2``.
2. Landmarks to export: every landmark of the refined graph, or at most
   ``max_landmarks`` of them -- first those observed from the newest keyframe,
   then those with the most observations, then the lowest id.
3. One ``gtsam.Marginals`` on the refined graph and values, queried only for
   those landmarks; a landmark whose marginal gtsam cannot give, or gives
   non-finite or not positive definite, is left out and counted.
4. A ``PriorFactorPoint3`` per landmark: its marginal times ``inflate``,
   floored like the pose priors.

Independent priors drop correlations.  The marginals of X(k), V(k), B(k) and
of every L(j) are blocks of one joint distribution in which the newest pose
and the landmarks are strongly correlated: they share the window's drift
from the gauge at X(0) (position, yaw) and its gravity direction.  Priors
that treat the blocks as independent are too loose on a landmark relative to
the pose (what a projection factor measures) and too tight on what they
share.  For one pair (X(k), L(j)) the over-confidence is up to 2x in variance
(measured ~2.0 on synthetic windows: the bound is reached), and ``inflate=2``
makes any one pair conservative (``2 diag(P_xx, P_ll) - P = D P D >= 0``
with ``D = diag(I, -I)``).  n independent priors need a factor n in the worst
case, so reusing many landmarks counts the shared part once per landmark:
with all 69 landmarks of a synthetic window re-observed from the next
keyframe, the new pose's orientation sigma came out 0.13-0.15x the exact one
(0.18-0.21x with ``inflate=2``) while its velocity sigma was up to 2.6x the
exact one (tests/graph/test_handoff_landmarks.py).  When that matters use
:meth:`HandOff.joint_prior` (within 2 % of the full window graph on the same
test) or keep ``graph`` / ``values``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from .._checks import check_int, finite_scalar
from ..errors import DegenerateWindowError, InputError
from ..types import Status
from .refine import GTSAM_ERRORS, RefineResult, gtsam_reason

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

    Landmarks, to reuse a window landmark in the new smoother (with one projection factor and
    no prior a landmark is free along its ray and iSAM2 throws an indeterminate linear system):
    landmark_priors: one ``PriorFactorPoint3`` on L(j) per exported landmark, its marginal
    covariance in the refined window (W, m^2) times ``inflate``, eigenvalues floored at
    ``min_sigma^2``.  landmark_initial: the matching ``Point3`` values (W, m).  Add both in the
    same or a later ``isam.update`` as ``priors`` / ``initial``.
    landmark_ids (M,) int64: the exported point ids j, ascending.  landmarks (M, 3): their
    positions in W, m (= ``values`` at L(j)).  landmark_covariances (M, 3, 3): the covariances
    of the priors as added (W, m^2).  dropped_landmark_ids (D,) int64: the window's landmarks
    without a prior -- over ``max_landmarks``, or no usable marginal (gtsam failed, non-finite
    or not positive definite); landmark_note says how many for each reason ("" when none).
    landmark_elapsed: s spent on the landmark marginals (0 when none were asked for).

    What the independent priors drop: every older keyframe, and the correlations between
    X(k), V(k), B(k) and the landmarks and among the landmarks (module doc: inflate >= 2 makes
    any one pose-landmark pair conservative, not many landmarks together).  :meth:`joint_prior`
    keeps them.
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
    landmark_priors: gtsam.NonlinearFactorGraph
    landmark_initial: gtsam.Values
    landmark_ids: np.ndarray   # (M,) point ids j of the L(j) with a prior, ascending
    landmarks: np.ndarray      # (M, 3) W, m
    landmark_covariances: np.ndarray  # (M, 3, 3) W, m^2, as in landmark_priors
    dropped_landmark_ids: np.ndarray  # (D,) window landmarks without a prior
    landmark_note: str         # "" or how many landmarks were left out, and why
    landmark_elapsed: float    # s

    def joint_prior(self) -> tuple:
        """(graph, values): the exact joint marginal of the refined window on X(k), V(k), B(k) and
        the exported L(j) (``landmark_ids``), to start a smoother instead of ``priors`` +
        ``landmark_priors``.

        graph holds one ``gtsam.LinearContainerFactor``: the window graph linearised at its
        optimum (Cauchy weights included), every other variable eliminated (older keyframes,
        landmarks not exported), so every correlation between the kept variables stays; not
        inflated.  values: ``initial`` and ``landmark_initial`` together (the linearisation
        point).  Cost: computed on each call (measured 8 ms for 5 keyframes and 100 landmarks,
        50 ms for 7 keyframes and 200); the factor is dense in its 15 + 3M dimensions and the
        user's iSAM2 refactors that clique whenever one of its variables is touched, so cap M
        with ``max_landmarks``.  A gtsam failure raises DegenerateWindowError
        (numerical_failure).
        """
        k = self.index
        values = gtsam.Values(self.initial)
        values.insert(self.landmark_initial)
        keep = {X(k), V(k), B(k)} | {L(int(j)) for j in self.landmark_ids}
        others = gtsam.KeyVector([key for key in self.values.keys() if key not in keep])
        try:
            linear = self.graph.linearize(self.values)
            _, remaining = linear.eliminatePartialMultifrontal(others)
            factor = gtsam.LinearContainerFactor(gtsam.HessianFactor(remaining), values)
        except GTSAM_ERRORS as exc:
            raise DegenerateWindowError(Status.NUMERICAL_FAILURE,
                                        f"joint marginal of the refined window: {gtsam_reason(exc)}") from None
        graph = gtsam.NonlinearFactorGraph()
        graph.add(factor)
        return graph, values


def _psd(c: np.ndarray, floor: float) -> np.ndarray:
    c = 0.5 * (c + c.T)
    w, U = np.linalg.eigh(c)
    return (U * np.maximum(w, floor)) @ U.T


def _psd_batch(c: np.ndarray, floor: float) -> np.ndarray:
    """:func:`_psd` over a stack (n, 3, 3)."""
    c = 0.5 * (c + np.swapaxes(c, 1, 2))
    w, U = np.linalg.eigh(c)
    return np.einsum("nij,nj,nkj->nik", U, np.maximum(w, floor), U)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _cov_problems(c: np.ndarray) -> list:
    """Per covariance of a stack (n, 3, 3): why it is not usable ("" if finite, symmetric, positive definite)."""
    if c.shape[0] == 0:
        return []
    finite = np.all(np.isfinite(c), axis=(1, 2))
    c = np.where(finite[:, None, None], c, np.eye(3))
    scale = np.abs(c).max(axis=(1, 2))
    asym = np.abs(c - np.swapaxes(c, 1, 2)).max(axis=(1, 2))
    w_min = np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, 1, 2)))[:, 0]
    out = []
    for n in range(c.shape[0]):
        if not finite[n]:
            out.append("non-finite")
        elif scale[n] == 0.0:
            out.append("zero")
        elif asym[n] > 1e-6 * scale[n]:
            out.append("not symmetric")
        elif w_min[n] <= 0.0:
            out.append("not positive definite")
        else:
            out.append("")
    return out


def _rank_landmarks(graph: gtsam.NonlinearFactorGraph, ids: np.ndarray, newest: int) -> np.ndarray:
    """ids reordered: observed from X(newest) first, then most factors (projections), then lowest id."""
    index = gtsam.VariableIndex(graph)
    at_x = set(index.at(X(newest)))
    on_lm = [index.at(L(int(j))) for j in ids]
    n_obs = np.array([len(f) for f in on_lm], dtype=np.int64)
    at_newest = np.array([not at_x.isdisjoint(f) for f in on_lm], dtype=bool)
    return ids[np.lexsort((ids, -n_obs, ~at_newest))]


def _landmark_priors(result: RefineResult, newest: int, max_landmarks: int | None, scale: float, floor: float):
    """(priors, initial, ids, points, covariances, dropped ids, note, elapsed) of steps 2-4 (module doc)."""
    ids_all = np.asarray(result.point_ids, dtype=np.int64)
    chosen, over = ids_all, np.zeros(0, dtype=np.int64)
    if max_landmarks is not None and max_landmarks < ids_all.shape[0]:
        ranked = _rank_landmarks(result.graph, ids_all, newest) if max_landmarks > 0 else ids_all
        chosen, over = np.sort(ranked[:max_landmarks]), np.sort(ranked[max_landmarks:])
    failed: dict = {}  # reason -> [point id, ...]
    t_start = time.perf_counter()
    got, covs = [], []
    if chosen.shape[0]:
        # one elimination for every landmark; only gtsam calls inside the try blocks
        try:
            marginals = gtsam.Marginals(result.graph, result.values)
        except GTSAM_ERRORS as exc:
            marginals = None
            failed[f"marginals failed ({gtsam_reason(exc)})"] = [int(j) for j in chosen]
        for j in chosen if marginals is not None else ():
            try:
                c = marginals.marginalCovariance(L(int(j)))
            except GTSAM_ERRORS as exc:
                failed.setdefault(f"no marginal ({gtsam_reason(exc)})", []).append(int(j))
                continue
            got.append(int(j))
            covs.append(c)
    covs = np.array(covs, dtype=float).reshape(-1, 3, 3)
    why = _cov_problems(covs)
    for j, w in zip(got, why):
        if w:
            failed.setdefault(f"marginal {w}", []).append(j)
    good = np.array([not w for w in why], dtype=bool)
    kept = np.array(got, dtype=np.int64)[good]
    covs = _psd_batch(scale * covs[good], floor)
    priors, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    points = np.zeros((kept.shape[0], 3))
    for n, j in enumerate(kept):
        key = L(int(j))
        points[n] = result.values.atPoint3(key)
        priors.add(gtsam.PriorFactorPoint3(key, points[n], gtsam.noiseModel.Gaussian.Covariance(covs[n])))
        initial.insert(key, points[n])
    elapsed = time.perf_counter() - t_start if chosen.shape[0] else 0.0
    bad = np.array(sorted(j for js in failed.values() for j in js), dtype=np.int64)
    dropped = np.union1d(over, bad).astype(np.int64)
    parts = [f"{over.shape[0]} over max_landmarks={max_landmarks}"] if over.shape[0] else []
    for w, js in failed.items():
        shown = ", ".join(f"L({j})" for j in js[:5]) + (", ..." if len(js) > 5 else "")
        parts.append(f"{len(js)} {w}: {shown}")
    note = f"{dropped.shape[0]} of {ids_all.shape[0]} landmarks without a prior: {'; '.join(parts)}" if parts else ""
    return (priors, initial, _readonly(kept), _readonly(points), _readonly(covs), _readonly(dropped), note, elapsed)


def export_for_smoother(result: RefineResult, inflate: float = 1.0, min_sigma: float = 1e-6, *,
                        max_landmarks: int | None = None) -> HandOff:
    """Graph, values, newest-keyframe priors and landmark priors of a refined window (see module doc).

    inflate: factor on every prior's marginal covariance, X(k), V(k), B(k) and L(j) (>1 to be
    conservative; 2 makes each pose-landmark pair of independent priors conservative).
    min_sigma: floor on every prior standard deviation (keeps them invertible; rad, m, m/s or the
    bias units).  max_landmarks: at most this many landmark priors (None: every landmark of the
    window; 0: none, and no landmark marginal is computed); the rest go to
    ``HandOff.dropped_landmark_ids``.  Cost of the landmark priors: one ``gtsam.Marginals``
    (3-10 ms) plus one query per exported landmark, measured ~0.2 ms CPU per landmark with 5
    keyframes, ~0.7 ms with 15 (``HandOff.landmark_elapsed``).
    """
    if not isinstance(result, RefineResult):
        raise InputError("result", "a RefineResult", type(result).__name__)
    inflate = finite_scalar("inflate", inflate, positive=True)
    min_sigma = finite_scalar("min_sigma", min_sigma, positive=True)
    max_landmarks = check_int("max_landmarks", max_landmarks, minimum=0, allow_none=True)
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
    lm_priors, lm_initial, lm_ids, lm_points, lm_covs, dropped, note, elapsed = _landmark_priors(
        result, k, max_landmarks, inflate, floor)
    return HandOff(graph=result.graph, values=gtsam.Values(vals), priors=priors, initial=initial, index=k,
                   time=float(result.keyframe_times[-1]), navstate=gtsam.NavState(pose, vel), bias=bias,
                   params=result.window_graph.params, R_w_rcs=result.window_graph.R_w_rcs,
                   landmark_priors=lm_priors, landmark_initial=lm_initial, landmark_ids=lm_ids,
                   landmarks=lm_points, landmark_covariances=lm_covs, dropped_landmark_ids=dropped,
                   landmark_note=note, landmark_elapsed=elapsed)
