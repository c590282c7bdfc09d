"""Levenberg-Marquardt refinement of a closed-form seed, one recorded iteration at a time.

1. :func:`build_graph` turns the window and the seed into a factor graph.
2. ``gtsam.LevenbergMarquardtOptimizer`` is stepped with ``iterate()``; after
   every step the state is read back (a copy of the values: the optimiser's
   ``values()`` is a view) and stored as an :class:`IterationRecord`
   (iteration 0 is the seed).  Convergence is ``gtsam.checkConvergence`` with
   the configured tolerances (the paper lets LM terminate at 1e-9).
3. The refined state is reported in the closed form's conventions: the RCS is
   the *refined* IMU frame at t0, so v0 = R_wb0^T V(0), g0 = R_wb0^T g_W, points
   R_wb0^T (L_j - p_wb0).
4. Optionally (``noise_passes``), the pixel sigma and the IMU noise scale are
   estimated from the residuals at the solution (:mod:`.noise`), the graph is
   rebuilt with them and LM continues from the solution; repeated
   ``noise_passes`` times.
5. ``gtsam.Marginals`` gives the covariances of the first and last keyframe's
   pose, velocity and bias (also used by the drop-in export).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from .._checks import check_bool, check_int, describe, finite_scalar, float_array, int_array
from ..errors import InputError
from ..metrics import gravity_error_deg, point_errors, velocity_error
from ..types import ClosedFormResult, Status, Window
from .build import GraphConfig, WindowGraph, build_graph
from .noise import NoiseEstimate, estimate_noise

#: what gtsam's Python bindings raise (std::runtime_error and gtsam's own exceptions, std::out_of_range,
#: std::invalid_argument); caught around every optimiser / marginals call and turned into a status
#: What gtsam's Python bindings raise for a failed solve: std::runtime_error ("Indeterminant linear
#: system"), std::out_of_range and std::invalid_argument map to these.  Catch them only around
#: gtsam calls.
GTSAM_ERRORS = (RuntimeError, IndexError, ValueError)

__all__ = ["RefineConfig", "IterationRecord", "RefineResult", "refine", "read_state", "GTSAM_ERRORS",
           "gtsam_reason"]


@dataclass(frozen=True)
class RefineConfig:
    """LM settings; lambda_initial is gtsam's default.

    Defaults: relative/absolute error tolerance 1e-6, ``state_tol`` 1e-4, 50 iterations.  The paper's
    tolerance, 1e-9, is not the default; pass it explicitly to reproduce its iteration counts
    (``python scripts/bench_refine.py`` prints LM iterations at 1e-9 and at gtsam's 1e-5 on synthetic
    stereo windows).  On real windows that tolerance is often not reached within a few dozen iterations:
    with the Cauchy loss gtsam's robust whitening is iteratively reweighted least squares, which converges
    linearly once lambda has dropped, while far landmarks keep creeping along their rays long after the
    initial state has settled.  Hence the looser error tolerances and ``state_tol``, which stop LM once
    the state the initialisation hands on has stopped moving.  A landmark that makes the system
    indeterminate is pruned by :func:`visfm_gtsam.vio.initialise.initialise_window`.

    state_tol: also declare convergence when one iteration changes v0 by less
    than state_tol m/s, the gravity direction by less than state_tol rad and the
    biases by less than state_tol (their units) -- the initial state has
    settled even if far, weakly constrained landmarks keep creeping (None: off).

    noise_passes: after LM converges, estimate the window's pixel sigma and IMU
    noise scale from its residuals (:func:`.noise.estimate_noise`), rebuild the
    graph with them and continue LM from the solution, at most this many times
    (0: the graph's configured noise throughout); it stops early when an
    estimate is within ``noise_tol`` (relative) of the levels the graph has.
    Each estimate solves the IMU's variance component on the linearised window
    (REML); the pixel sigma and the nonlinearity leave a correction for the
    next pass (measured on EuRoC V1_02, 2.1 s windows at T = 6 and 10 s: IMU
    scale 6.0 and 5.8 from the datasheet solution, 6.9 and 6.5 after one
    re-solve, where the plain variance factor chi2 / r says 1.1 and 1.4).  The
    marginals use the final graph.  pixel_sigma_bounds (px) and imu_scale_bounds (factor on the
    configured IMU noise) clip the estimates: the IMU never more confident than
    its configured model (lower bound 1); pixels within 0.1-5 px (below 0.1 px
    a near-exact fit would make the Cauchy scale vanish; above 5 px a window is
    dominated by mistracks and the Cauchy loss must still reject them).
    correlated_pixel_floor (px): the pixel sigma's lower bound when the residuals
    are correlated along the tracks (a tracker's drift, which the residuals
    understate; :mod:`.noise`): the tracker noise the graph is configured with
    by default (None: no such bound).
    """

    graph: GraphConfig = field(default_factory=GraphConfig)
    max_iterations: int = 50
    relative_tol: float = 1e-6
    absolute_tol: float = 1e-6
    lambda_initial: float = 1e-5
    compute_marginals: bool = True
    state_tol: float | None = 1e-4
    noise_passes: int = 0
    noise_tol: float = 0.05
    correlated_pixel_floor: float | None = 1.0
    pixel_sigma_bounds: tuple[float, float] = (0.1, 5.0)
    imu_scale_bounds: tuple[float, float] = (1.0, 20.0)

    def __post_init__(self):
        if not isinstance(self.graph, GraphConfig):
            raise InputError("refine.graph", "a GraphConfig", type(self.graph).__name__)
        check_int("refine.max_iterations", self.max_iterations, minimum=0)
        for name in ("relative_tol", "absolute_tol", "lambda_initial"):
            finite_scalar(f"refine.{name}", getattr(self, name), positive=True)
        finite_scalar("refine.state_tol", self.state_tol, positive=True, allow_none=True)
        check_bool("refine.compute_marginals", self.compute_marginals)
        check_int("refine.noise_passes", self.noise_passes, minimum=0)
        finite_scalar("refine.noise_tol", self.noise_tol, positive=True)
        finite_scalar("refine.correlated_pixel_floor", self.correlated_pixel_floor, positive=True, allow_none=True)
        for name in ("pixel_sigma_bounds", "imu_scale_bounds"):
            b = float_array(f"refine.{name}", getattr(self, name), (2,))
            if not 0 < b[0] <= b[1]:
                raise InputError(f"refine.{name}", "(low, high) with 0 < low <= high", repr(getattr(self, name)))


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """State after one LM iteration (0 = the seed), in the closed form's conventions.

    error: total graph error; lambda_: LM damping after the step; elapsed: s
    since the optimiser started.  v_err (fraction), g_err_deg, p_err (mean
    relative point error) are filled when a ground truth is given.
    """

    iteration: int
    error: float
    lambda_: float
    elapsed: float
    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    points: np.ndarray | None = None
    v_err: float | None = None
    g_err_deg: float | None = None
    p_err: float | None = None


@dataclass(frozen=True, eq=False)
class RefineResult:
    """Refined initial state (RCS = refined IMU frame at t0) plus the graph for hand-off.

    cov_pose0 (6x6, rotation then translation, body tangent), cov_velocity0
    (3x3, world), cov_bias0 (6x6, acc then gyro); the same for the last keyframe
    (``*_last``); cov_v0_rcs (3x3): the covariance of ``v0`` itself (RCS: the world
    velocity rotated into the IMU frame at t0, the uncertain tilt included, from the
    joint marginal of X(0) and V(0)).  NaN matrices when marginals were not computed
    or failed.
    pixel_sigma (px) and imu_noise_scale: the noise levels of the final graph
    (the configured ones, or the last estimate with ``noise_passes``); noise:
    that last :class:`~visfm_gtsam.graph.noise.NoiseEstimate` (None without).
    """

    v0: np.ndarray
    g0: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    trace: list
    iterations: int
    converged: bool
    ok: bool
    status: Status
    reason: str
    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    window_graph: WindowGraph
    seed: ClosedFormResult
    t0: float
    cov_pose0: np.ndarray
    cov_velocity0: np.ndarray
    cov_bias0: np.ndarray
    cov_pose_last: np.ndarray
    cov_velocity_last: np.ndarray
    cov_bias_last: np.ndarray
    elapsed: float
    pixel_sigma: float = float("nan")
    imu_noise_scale: float = float("nan")
    noise: NoiseEstimate | None = None
    cov_v0_rcs: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))

    @property
    def keyframe_times(self) -> np.ndarray:
        return self.window_graph.keyframe_times

    def raise_for_status(self) -> "RefineResult":
        """Return self if ok, else raise :class:`DegenerateWindowError` with the status and reason."""
        if not self.ok:
            from ..errors import DegenerateWindowError
            raise DegenerateWindowError(self.status, self.reason)
        return self

    @property
    def n_keyframes(self) -> int:
        return int(self.window_graph.keyframe_times.shape[0])


def read_state(values: gtsam.Values, wg: WindowGraph, with_points: bool = True):
    """(v0, g0, acc_bias, gyro_bias, points) in the refined RCS from graph values."""
    pose0 = values.atPose3(X(0))
    R = pose0.rotation().matrix()
    p = pose0.translation()
    v0 = R.T @ values.atVector(V(0))
    g0 = R.T @ np.array([0.0, 0.0, -wg.gravity])
    bias = values.atConstantBias(B(0))
    pts = None
    if with_points:
        if wg.point_ids.shape[0]:
            P = np.array([values.atPoint3(L(int(j))) for j in wg.point_ids])
            pts = (P - p) @ R
        else:
            pts = np.zeros((0, 3))
    return v0, g0, np.asarray(bias.accelerometer()), np.asarray(bias.gyroscope()), pts


def _record(it, error, lam, elapsed, values, wg, truth):
    v0, g0, ba, bg, pts = read_state(values, wg)
    ve = ge = pe = None
    if truth is not None:
        ve = velocity_error(v0, truth.v0)
        ge = gravity_error_deg(g0, truth.g0)
        e = point_errors(wg.point_ids, pts, truth.point_ids, truth.points)
        pe = float(np.mean(e)) if e.size else None
    return IterationRecord(it, float(error), float(lam), float(elapsed), v0, g0, ba, bg, pts, ve, ge, pe)


def gtsam_reason(exc: BaseException) -> str:
    """First non-empty line of a gtsam exception (its messages often start with a newline), plus the
    variable it names ("... near variable x0")."""
    text = str(exc)
    line = next((ln.strip() for ln in text.splitlines() if ln.strip()), "")
    sym = re.search(r"\(Symbol: (\w+)\)", text)
    if sym and sym.group(1) not in line:
        line = f"{line} {sym.group(1)}"
    return f"{type(exc).__name__}: {line}" if line else type(exc).__name__


def _cov_problem(c: np.ndarray) -> str:
    """Why a marginal covariance is not usable ("" if it is finite, symmetric and positive definite)."""
    if not np.all(np.isfinite(c)):
        return "non-finite"
    scale = float(np.abs(c).max())
    if scale == 0.0 or np.abs(c - c.T).max() > 1e-6 * scale:
        return "zero" if scale == 0.0 else "not symmetric"
    if np.linalg.eigvalsh(0.5 * (c + c.T)).min() <= 0.0:
        return "not positive definite"
    return ""


def _v0_rcs_covariance(joint: np.ndarray, values: gtsam.Values) -> np.ndarray:
    """Covariance (3, 3) of v0 = R_wb0^T V(0) in the refined RCS from the joint marginal of (X(0), V(0))
    (9 x 9: pose tangent, rotation first, then velocity): R_wb0 -> R_wb0 Exp(d) moves v0 by [v0]x d."""
    R = values.atPose3(X(0)).rotation().matrix()
    v0 = R.T @ values.atVector(V(0))
    J = np.zeros((3, 9))
    J[:, :3] = np.array([[0.0, -v0[2], v0[1]], [v0[2], 0.0, -v0[0]], [-v0[1], v0[0], 0.0]])
    J[:, 6:] = R.T
    return J @ joint @ J.T


def _marginals(graph, values, K):
    """[cov X(0), V(0), B(0), X(K-1), V(K-1), B(K-1), cov of v0 in the RCS] and "" , or NaN matrices and why."""
    nan6, nan3 = np.full((6, 6), np.nan), np.full((3, 3), np.nan)
    nans = [nan6, nan3, nan6] * 2 + [nan3]
    try:
        m = gtsam.Marginals(graph, values)
        out = []
        for i in (0, K - 1):
            out += [m.marginalCovariance(X(i)), m.marginalCovariance(V(i)), m.marginalCovariance(B(i))]
        jm = m.jointMarginalCovariance(gtsam.KeyVector([X(0), V(0)]))
        # assembled block by block: the order of fullMatrix() has changed between gtsam versions
        joint = np.block([[jm.at(X(0), X(0)), jm.at(X(0), V(0))], [jm.at(V(0), X(0)), jm.at(V(0), V(0))]])
    except GTSAM_ERRORS as exc:
        return nans, f"marginals failed (the refined system is singular): {gtsam_reason(exc)}"
    out = [np.asarray(c, dtype=float) for c in out] + [_v0_rcs_covariance(np.asarray(joint, dtype=float), values)]
    names = [f"{v}({i})" for i in (0, K - 1) for v in ("X", "V", "B")] + ["v0 (RCS)"]
    for name, c in zip(names, out):
        why = _cov_problem(c)
        if why:
            return nans, f"marginal covariance of {name} is {why}"
    return out, ""


def _check_truth(truth):
    """Ground truth for the trace: v0, g0 (3,), point_ids (M,), points (M, 3) in the RCS."""
    if truth is None:
        return None
    try:
        fields = {k: getattr(truth, k) for k in ("v0", "g0", "point_ids", "points")}
    except AttributeError:
        raise InputError("truth", "None or ground truth with v0, g0, point_ids, points (e.g. WindowTruth)",
                         describe(truth)) from None
    float_array("truth.v0", fields["v0"], (3,))
    float_array("truth.g0", fields["g0"], (3,))
    sizes: dict = {}
    int_array("truth.point_ids", fields["point_ids"], ("M",), sizes)
    float_array("truth.points", fields["points"], ("M", 3), sizes, finite=False)
    return truth


def _state_finite(rec) -> bool:
    parts = [rec.v0, rec.g0, rec.acc_bias, rec.gyro_bias] + ([rec.points] if rec.points is not None else [])
    return bool(np.isfinite(rec.error) and all(np.all(np.isfinite(x)) for x in parts))


def _settled(trace, tol) -> bool:
    if tol is None or len(trace) < 2:
        return False
    a, b = trace[-2], trace[-1]
    dg = float(np.arccos(np.clip(a.g0 @ b.g0 / (np.linalg.norm(a.g0) * np.linalg.norm(b.g0)), -1.0, 1.0)))
    return bool(np.linalg.norm(a.v0 - b.v0) < tol and dg < tol and np.linalg.norm(a.acc_bias - b.acc_bias) < tol
                and np.linalg.norm(a.gyro_bias - b.gyro_bias) < tol)


def _iterate(opt, params, config: RefineConfig, wg: WindowGraph, truth, trace: list, t_opt: float, values=None):
    """Step ``opt`` until convergence (``checkConvergence`` or the settled state), at most
    ``config.max_iterations`` times, appending one record per step to ``trace`` (numbered on from its
    end).  Returns (values, status, reason, converged); ``values`` (the start) is returned if no step
    succeeded."""
    values = wg.values if values is None else values
    status, reason, converged = Status.OK, "", False
    it0 = len(trace) - 1
    for it in range(1, config.max_iterations + 1):
        try:
            e_before = opt.error()
            opt.iterate()
            e_after = opt.error()
            values = gtsam.Values(opt.values())
            lam = opt.lambda_()
            done = gtsam.checkConvergence(params, e_before, e_after)
        except GTSAM_ERRORS as exc:
            status, reason = Status.NUMERICAL_FAILURE, f"gtsam: {gtsam_reason(exc)}"
            break
        trace.append(_record(it0 + it, e_after, lam, time.perf_counter() - t_opt, values, wg, truth))
        if done or _settled(trace, config.state_tol):
            converged = True
            break
    if status is Status.OK:
        if config.max_iterations == 0:
            converged = True
        elif not converged:
            status, reason = Status.NOT_CONVERGED, f"no convergence in {config.max_iterations} iterations"
    return values, status, reason, converged


def refine(window: Window, seed: ClosedFormResult, config: RefineConfig = RefineConfig(), truth=None) -> RefineResult:
    """Refine a closed-form seed with Levenberg-Marquardt on the window's factor graph.

    truth: optional ground truth with ``v0, g0`` (RCS), ``point_ids, points``
    (e.g. ``visfm_gtsam.sim.WindowTruth``) to record per-iteration errors.
    Expected failures come back with ``ok=False`` and a status/reason, never
    as a gtsam exception: no landmark left for the graph (``too_few_points``),
    no convergence (``not_converged``), gtsam finding the system indeterminate,
    a non-finite state or a marginal covariance that is not positive definite
    (``numerical_failure``).  ``ok=True`` comes with a finite state and, when
    ``compute_marginals``, finite positive-definite covariances.  A seed that
    does not belong to ``window`` (another window's depths, inliers or t0) is
    an InputError.
    """
    if not isinstance(config, RefineConfig):
        raise InputError("config", "a RefineConfig", type(config).__name__)
    truth = _check_truth(truth)
    t_start = time.perf_counter()
    wg = build_graph(window, seed, config.graph)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_tol)
    params.setAbsoluteErrorTol(config.absolute_tol)
    params.setlambdaInitial(config.lambda_initial)
    params.setVerbosityLM("SILENT")
    status, reason = Status.OK, ""
    converged = False
    values = wg.values
    trace = []
    if wg.point_ids.shape[0] == 0:
        # IMU factors and the gauge prior alone leave the velocity free: nothing for LM to do
        g = config.graph
        trace.append(_record(0, wg.graph.error(wg.values), float("nan"), 0.0, wg.values, wg, truth))
        nan6, nan3 = np.full((6, 6), np.nan), np.full((3, 3), np.nan)
        first = trace[0]
        return RefineResult(
            v0=first.v0, g0=first.g0, acc_bias=first.acc_bias, gyro_bias=first.gyro_bias, point_ids=wg.point_ids,
            points=first.points, trace=trace, iterations=0, converged=False, ok=False, status=Status.TOO_FEW_POINTS,
            reason=f"no landmark in the graph: none of the {len(window.obs)} observations passed the filters (seed "
                   f"point known and finite, positive seed depths on its whole track, >= {g.min_track_length} "
                   f"observations, parallax >= {g.min_parallax_deg:g} deg, inside include/inliers)",
            graph=wg.graph, values=wg.values, window_graph=wg, seed=seed, t0=float(window.t0), cov_pose0=nan6,
            cov_velocity0=nan3, cov_bias0=nan6, cov_pose_last=nan6, cov_velocity_last=nan3, cov_bias_last=nan6,
            elapsed=time.perf_counter() - t_start)
    # only gtsam calls sit inside the try blocks: a bug in the package's own bookkeeping (reading the
    # state, the trace) raises as itself instead of being reported as a numerical failure
    opt = None
    try:
        opt = gtsam.LevenbergMarquardtOptimizer(wg.graph, wg.values, params)
        e0, lam0 = opt.error(), opt.lambda_()
    except GTSAM_ERRORS as exc:
        status, reason = Status.NUMERICAL_FAILURE, f"gtsam: {gtsam_reason(exc)}"
        trace.append(_record(0, float("nan"), float("nan"), 0.0, wg.values, wg, truth))
    gcfg, noise = config.graph, None
    if opt is not None:
        t_opt = time.perf_counter()
        trace.append(_record(0, e0, lam0, 0.0, wg.values, wg, truth))
        values, status, reason, converged = _iterate(opt, params, config, wg, truth, trace, t_opt)
        for _ in range(config.noise_passes):
            if status is not Status.OK:
                break
            try:
                noise = estimate_noise(window, wg, values, gcfg, config.pixel_sigma_bounds, config.imu_scale_bounds,
                                       config.correlated_pixel_floor)
            except (*GTSAM_ERRORS, np.linalg.LinAlgError):
                noise = None  # a singular system: the marginals below report it (and name the landmark)
                break
            if (abs(noise.pixel_sigma / gcfg.pixel_sigma - 1.0) <= config.noise_tol
                    and abs(noise.imu_scale / gcfg.imu_noise_scale - 1.0) <= config.noise_tol):
                break  # the graph's noise levels are what its residuals say
            gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma, imu_noise_scale=noise.imu_scale)
            wg = build_graph(window, seed, gcfg)  # same keys and observations, new noise models
            try:
                opt = gtsam.LevenbergMarquardtOptimizer(wg.graph, values, params)
            except GTSAM_ERRORS as exc:
                status, reason = Status.NUMERICAL_FAILURE, f"gtsam: {gtsam_reason(exc)}"
                break
            values, status, reason, converged = _iterate(opt, params, config, wg, truth, trace, t_opt, values)
    final = trace[-1]
    if not _state_finite(final):
        status, reason = Status.NUMERICAL_FAILURE, reason or "non-finite refined state"
    K = int(wg.keyframe_times.shape[0])
    if config.compute_marginals and status is Status.OK:
        covs, why = _marginals(wg.graph, values, K)
        if why:
            status, reason = Status.NUMERICAL_FAILURE, why
    else:
        nan6, nan3 = np.full((6, 6), np.nan), np.full((3, 3), np.nan)
        covs = [nan6, nan3, nan6] * 2 + [nan3]
    return RefineResult(
        v0=final.v0, g0=final.g0, acc_bias=final.acc_bias, gyro_bias=final.gyro_bias, point_ids=wg.point_ids,
        points=final.points, trace=trace, iterations=len(trace) - 1, converged=converged,
        ok=status is Status.OK, status=status, reason=reason, graph=wg.graph, values=values, window_graph=wg,
        seed=seed, t0=float(window.t0), cov_pose0=covs[0], cov_velocity0=covs[1], cov_bias0=covs[2],
        cov_pose_last=covs[3], cov_velocity_last=covs[4], cov_bias_last=covs[5], cov_v0_rcs=covs[6],
        elapsed=time.perf_counter() - t_start, pixel_sigma=float(gcfg.pixel_sigma),
        imu_noise_scale=float(gcfg.imu_noise_scale), noise=noise)
