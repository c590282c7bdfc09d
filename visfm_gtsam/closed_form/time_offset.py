"""Camera-IMU time offset before the graph: minimise the p2o residual over td and b_g.

Convention (Kalibr's): ``t_imu = t_cam + td``; an observation stamped ``t`` on
the camera clock happened at IMU time ``t + td``.  ``td`` is the TOTAL offset:
the window's observation times already include ``prior`` (the calibration's
``timeshift_cam_imu``, which the readers add to the camera stamps; 0 for raw
stamps), so the window is evaluated at ``td`` by shifting every observation
time, every frame time and ``t0`` by ``td - prior`` (:func:`shift_window`).

The p2o residual ``P_ji (p_C(t_ji) - m_j)`` (m) is linear in (v0, g0, b_a) and
the points only for known times and rotations; a time offset moves every
observation along the IMU trajectory, a gyroscope bias rotates every bearing.
Both are found by variable projection as in :mod:`.gyro_bias`: each cost
evaluation is a full p2o solve (:func:`solve_p2o_residuals`), which re-solves
v0, g0, b_a and the points exactly.

1. Fixed measure: observations whose shifted time would leave the IMU for some
   td in ``search`` are dropped once (and ``t0`` moved in if needed), so every
   evaluation sums the same residuals (``n_dropped``; usually 0).  When too
   little is left, or the shifted window meets an IMU gap, the offset is not
   observable (reason given).
2. Excitation: a time offset is absorbed by v0 and g0 when the angular rate and
   the linear acceleration are constant over the window (a straight line at
   constant velocity, a constant screw, rest).  When the RMS variation of the
   frame-to-frame mean angular rate (:func:`rate_excitation`) is below
   ``min_rate_excitation`` AND that of the linear acceleration
   (``ClosedFormDiagnostics.acc_excitation``) below ``min_acc_excitation``,
   td is not observable and no search is run (one solve).
3. Coarse scan of the cost over ``search`` every ``scan_step`` s with b_g at
   ``init``.  The cost is unimodal over +-50 ms on every walking window
   measured (stereo and mono, noise-free and 0.5 px), so the grid minimum and
   its neighbours bracket it.
4. b_g at the grid minimum (:func:`estimate_gyro_bias` from ``init``), then the
   grid minimum and its neighbours at that bias (the whole grid again if the
   minimum moved).  A wrong ``init`` matters: with a 0.1 rad/s bias left in, a
   single camera's scan can be monotonic over the range.
5. The vertex of the parabola through the grid minimum and its two neighbours (b_g held): the
   start of step 6.
6. Joint Levenberg-Marquardt on (td, b_g): 4 unknowns, forward-difference
   Jacobian (``time_step`` s, ``step`` rad/s: 4 solves per iteration), td kept
   inside ``search``; stop when the step is below ``tol_time`` s and ``tol``
   rad/s, or the cost stops decreasing.
7. Uncertainty: the Gauss-Newton covariance of (td, b_g) -- the curvature of
   the cost at the minimum -- scaled by the residual variance ``cost / dof``,
   ``dof = 2N - 3M - (free parameters of v0, g0, b_a) - 4`` (each residual is a
   2-vector in its ray's normal plane); ``std`` is its td marginal (s),
   ``curvature`` the GN second derivative of the cost profile over td (b_g
   re-fitted, m^2/s^2), ``sensitivity_px_per_ms`` the RMS angular residual
   change (pixel equivalents through the rig's mean focal length) that 1 ms
   of td causes with b_g re-fitted: how flat the cost is, independent of the
   noise level.  The cost's own scatter sees only the images (``std_pixels``):
   with ``imu_noise`` given, the IMU's share is added (``std_imu``): draws of
   the IMU's white noise and bias random walk (that model's densities, on the
   samples the window spans) perturb the residual at the estimate, and the
   Gauss-Newton step each perturbation causes, -(J^T J)^-1 J^T dr, is the
   estimate's first-order error from it; ``std_imu`` is their RMS over
   ``imu_draws`` draws (one p2o solve each) and ``std = sqrt(std_pixels^2 +
   std_imu^2)``.  Without it, on an IMU 10x noisier than EuRoC's, the RMS error
   over 12 noise draws was 20x the std; with it, 1.04x
   (tests/closed_form/test_time_offset.py).
8. Cost curve: the grid at the final b_g, plus the estimate (``cost_curve``).
9. Verdict (``observable``, ``reason``; every failing test is named): the
   estimate within ``max(edge_margin, 2 std)`` of a bound of ``search`` (the
   minimum is on the edge or beyond it); a flat cost (``std_pixels > max_std`` or
   ``sensitivity_px_per_ms < min_sensitivity_px_per_ms``); the p2o solve at
   the estimate failing its own gates.  When td is not observable the
   estimate is ``prior``, b_g is ``init`` and ``result`` / ``window`` are the
   solve and the window there (keep the calibration's value); ``candidate``
   keeps what the search found.

Default thresholds, measured on the paper's set-up (800 Hz IMU, 30 Hz VGA, 7
frames every 3rd, 100 points at 1-15 m, 0.5 px, 2e-3 m/s^2/sqrt(Hz) and
1.7e-4 rad/s/sqrt(Hz); 32 walking windows over 4 trajectories per rig, and
the named scenes of :mod:`visfm_gtsam.sim.degenerate`):

* ``min_rate_excitation`` = 0.02 rad/s and ``min_acc_excitation`` = 0.1
  m/s^2 (the gates' single-camera value of the same measure): static and
  constant-velocity windows measure 0 noise-free and 0.0007-0.0009 rad/s,
  0.008-0.011 m/s^2 with the noise above; walking windows >= 0.096 rad/s and
  >= 3.3 m/s^2, pure rotation >= 0.17 rad/s, the planar scene (constant
  orientation) 0 rad/s but >= 1.2 m/s^2 (it passes, and the flat-cost test
  refuses it).
* ``max_std`` = 0.75 ms: accepted walking windows measure std <= 0.54 ms
  (stereo, median 0.33) and <= 0.55 ms (mono, the trajectory whose errors
  stay within 2 ms); with the excitation test off, static, constant-velocity
  and planar windows measure 1.5-16 ms, and 5-frame mono windows 1.7 ms.
* ``min_sensitivity_px_per_ms`` = 0.005: walking windows >= 0.032; noise-free
  static and constant-velocity windows <= 1e-9 (where std, scaled by a zero
  residual, says nothing); the planar scene 0.001-0.0025, refused although
  its noise-free estimate is exact, because at 0.5 px its std is 7-11 ms.

Accuracy (same set-up; tests/closed_form/test_time_offset.py): noise-free,
the integration error only (<= 3e-5 ms stereo, 2e-4 ms mono).  With the noise
above, stereo windows give RMS 0.95 ms (max 2.0 ms, mean -0.8 ms) at 1-15 m
and 0.52 ms at 1-5 m; single-camera windows 2.3 ms at 1-5 m and 9 ms at
1-15 m (<= 2 ms on one trajectory, 4-18 ms on the three others, where the
synchronised p2o itself has 16-50 % velocity error).  The error is the p2o
residual's own pixel-noise bias, not the search: it grows as sigma^2 (mono,
one window, mean of 6 draws: 0.18, 0.87, 3.0, 8.2 ms at 0.1, 0.25, 0.5, 1 px;
IMU noise alone gives <= 0.33 ms).  ``std`` matches the scatter over noise
draws (scatter 0.30 and 0.71 ms, std 0.34 and 0.56 ms on two mono windows)
but not that bias, and the verdict does not catch a biased single-camera
estimate whose std is small.

Cost: 45-130 p2o solves (each ~0.3 ms compiled, ~5 ms numpy) plus a shifted
``Window`` per solve (~0.45 ms, its validation): ~65 ms (numba) and ~430 ms
(numpy) of CPU for a 7-frame stereo window of ~1200 observations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, check_int, finite_scalar, float_array
from ..errors import InputError
from ..imu_noise import ImuNoiseModel, sample_errors
from ..types import DEFAULT_FOCAL_PX, ClosedFormResult, ImuData, Observations, Window
from .gates import QualityGates
from .gyro_bias import GyroBiasEstimate, estimate_gyro_bias
from .p2o import solve_p2o_residuals

__all__ = ["TimeOffsetEstimate", "estimate_time_offset", "shift_window", "rate_excitation"]


@dataclass(frozen=True, eq=False)
class TimeOffsetEstimate:
    """Camera-IMU time offset of a window (Kalibr's sign: ``t_imu = t_cam + time_offset``).

    time_offset: total offset, s (``prior`` when not observable).  std: its
    standard deviation, s (inf when no search ran).  observable / reason: the
    verdict of step 9 of the module docstring (reason "" when observable).
    candidate: the minimiser the search found, s (NaN when no search ran).
    gyro_bias (3,) rad/s, gtsam sign (``init`` when not observable).
    result: the p2o solve of ``window`` at (time_offset, gyro_bias); its RCS is
    the IMU frame at IMU time ``window.t0``.  window: the input window with its
    observation times on the IMU clock (shifted by ``time_offset - prior``, the
    dropped observations removed).  prior: the offset the input window's times
    already included, s.  offsets (n,) s and costs (n,) m^2: the cost curve (sum
    of squared p2o residuals over the fixed observation set, at the final b_g;
    empty when no search ran).  cost: the cost at the estimate, m^2.
    curvature: GN second derivative of the cost profile over td, m^2/s^2.
    sensitivity_px_per_ms: RMS angular residual change per ms of td, pixel
    equivalents.  rate_excitation (rad/s), acc_excitation (m/s^2): RMS
    variation of the frame-to-frame mean angular rate and linear acceleration.
    n_dropped: observations dropped so the IMU covers every shift of the search.
    iterations (LM), n_solves (p2o solves), elapsed (s), converged (LM).
    std_pixels, std_imu: the images' and the IMU's shares of ``std``, s (step 7;
    std_imu 0 when no IMU noise was given).
    """

    time_offset: float
    std: float
    observable: bool
    reason: str
    candidate: float
    gyro_bias: np.ndarray
    result: ClosedFormResult
    window: Window
    prior: float
    offsets: np.ndarray
    costs: np.ndarray
    cost: float
    curvature: float
    sensitivity_px_per_ms: float
    rate_excitation: float
    acc_excitation: float
    n_dropped: int
    iterations: int
    n_solves: int
    elapsed: float
    converged: bool
    std_pixels: float = float("inf")
    std_imu: float = 0.0

    @property
    def cost_curve(self) -> tuple[np.ndarray, np.ndarray]:
        """(offsets (n,) s, costs (n,) m^2), sorted by offset."""
        return self.offsets, self.costs


def shift_window(window: Window, shift: float) -> Window:
    """``window`` with every observation time, frame time and ``t0`` moved by ``shift`` s
    (same IMU, rig and gap limit).  Raises InputError when the IMU does not cover the result."""
    if not isinstance(window, Window):
        raise InputError("window", "a Window", type(window).__name__)
    shift = finite_scalar("shift", shift)
    o = window.obs
    obs = Observations(o.t + shift, o.cam, o.point_id, o.xy, o.frame_t + shift)
    return Window(window.imu, window.rig, obs, window.t0 + shift, window.max_imu_gap)


def rate_excitation(window: Window) -> float:
    """RMS variation of the mean angular rate between consecutive frames of ``window``, rad/s.

    The mean rate over [t_i, t_i+1] is the trapezoid integral of the gyroscope
    over the interval divided by its length (a constant gyroscope bias drops
    out); NaN with fewer than 3 frames.  The rotational analogue of the
    acceleration variation of :class:`~visfm_gtsam.types.ClosedFormDiagnostics`.
    """
    ft = np.clip(window.frame_times, window.imu.t[0], window.imu.t[-1])
    if ft.shape[0] < 3 or np.any(np.diff(ft) <= 0):
        return float("nan")
    imu = window.imu.slice(float(ft[0]), float(ft[-1]))
    cum = np.concatenate([np.zeros((1, 3)),
                          np.cumsum(0.5 * (imu.gyro[1:] + imu.gyro[:-1]) * np.diff(imu.t)[:, None], axis=0)])
    # the integral at a time between samples: trapezoid of the linearly interpolated gyroscope
    i = np.clip(np.searchsorted(imu.t, ft, side="right") - 1, 0, len(imu) - 2)
    h = (ft - imu.t[i])[:, None]
    dt = (imu.t[i + 1] - imu.t[i])[:, None]
    w_at = imu.gyro[i] + (imu.gyro[i + 1] - imu.gyro[i]) * (h / dt)
    integral = cum[i] + 0.5 * (imu.gyro[i] + w_at) * h
    w_mean = np.diff(integral, axis=0) / np.diff(ft)[:, None]
    w_mean -= w_mean.mean(axis=0)
    return float(np.sqrt(np.einsum("ij,ij->", w_mean, w_mean) / w_mean.shape[0]))


def _check_search(search, prior: float) -> tuple[float, float]:
    if isinstance(search, (str, bytes)) or not hasattr(search, "__len__") or len(search) != 2:
        raise InputError("search", "a (lo, hi) pair of offsets, s", repr(search))
    lo = finite_scalar("search", search[0])
    hi = finite_scalar("search", search[1])
    if not lo < hi:
        raise InputError("search", "lo < hi", f"({lo!r}, {hi!r})")
    if not lo <= prior <= hi:
        raise InputError("search", f"a range containing the prior {prior!r}", f"({lo!r}, {hi!r})")
    return lo, hi


def _fixed_set(window: Window, s_lo: float, s_hi: float) -> tuple[Window | None, int, str]:
    """The window restricted to observations whose time stays inside the IMU for every shift in
    [s_lo, s_hi] (t0 moved in when needed): (window or None, number dropped, reason)."""
    imu_t0, imu_t1 = float(window.imu.t[0]), float(window.imu.t[-1])
    eps = 1e-12
    t0 = max(window.t0, imu_t0 - s_lo)
    obs = window.obs
    keep = (obs.t >= t0 - eps) & (obs.t + s_hi <= imu_t1 + eps) & (obs.t + s_lo >= imu_t0 - eps)
    n_drop = int(obs.t.shape[0] - np.count_nonzero(keep))
    if n_drop == 0 and t0 == window.t0:
        return window, 0, ""
    why = (f"the IMU [{imu_t0!r}, {imu_t1!r}] covers too little of the window [{window.t0!r}, {window.t_end!r}] "
           f"shifted by [{s_lo:+.4g}, {s_hi:+.4g}] s")
    if not np.any(keep):
        return None, n_drop, why
    kept = obs.subset(keep).drop_short_tracks(2)
    n_drop = int(obs.t.shape[0] - len(kept))
    if len(kept) == 0 or np.unique(kept.frame_t).shape[0] < 2:
        return None, n_drop, why
    return Window(window.imu, window.rig, kept, min(t0, float(kept.t.min())), window.max_imu_gap), n_drop, ""


def _perturbed_imu(imu: ImuData, noise: ImuNoiseModel, rng: np.random.Generator, t_lo: float,
                   t_hi: float) -> ImuData:
    """``imu`` plus one draw of ``noise``'s errors (:func:`visfm_gtsam.imu_noise.sample_errors`: white noise
    and a bias random walk, zero at the first sample) on its samples in [t_lo, t_hi]."""
    t = imu.t
    i0, i1 = int(t.searchsorted(t_lo, side="left")), int(t.searchsorted(t_hi, side="right"))
    i0, i1 = max(i0 - 1, 0), min(i1 + 1, t.shape[0])
    dt = float(np.median(np.diff(t))) if t.shape[0] > 1 else 0.0
    gyro, acc = imu.gyro.copy(), imu.acc.copy()
    if i1 > i0 and dt > 0:
        g_white, a_white, g_walk, a_walk = sample_errors(noise, i1 - i0, 1.0 / dt, rng)
        gyro[i0:i1] += g_white + g_walk
        acc[i0:i1] += a_white + a_walk
    return ImuData(t, gyro, acc)


def estimate_time_offset(window: Window, *, search=(-0.05, 0.05), prior: float = 0.0, init=None,
                         acc_bias: bool = False, gravity: float | None = 9.81, scan_step: float = 0.01,
                         max_iterations: int = 10, tol_time: float = 1e-6, tol: float = 1e-6,
                         time_step: float = 1e-5, step: float = 1e-5, min_rate_excitation: float = 0.02,
                         min_acc_excitation: float = 0.1, max_std: float = 0.00075,
                         min_sensitivity_px_per_ms: float = 0.005, edge_margin: float = 1e-4,
                         gates: QualityGates | None = None, imu_noise: ImuNoiseModel | None = None,
                         imu_draws: int = 24, rng: np.random.Generator | None = None,
                         backend: str | None = None) -> TimeOffsetEstimate:
    """Camera-IMU time offset td (s) and gyroscope bias minimising the p2o residual of ``window``.

    window: observation times on the camera clock plus ``prior`` (s).
    search (lo, hi): range of the total offset, s; finite, lo < hi, containing
    ``prior`` (the default +-50 ms covers unsynchronised phones, RealSense and
    Pi camera + MPU set-ups).  init (3,): starting gyroscope bias, rad/s
    (default zeros).  scan_step: coarse grid step, s (10 ms: the cost is
    unimodal well beyond that, and 11 solves cover +-50 ms).  max_iterations,
    tol_time (s), tol (rad/s), time_step (s), step (rad/s): the joint LM and
    its forward-difference steps.  min_rate_excitation (rad/s),
    min_acc_excitation (m/s^2), max_std (s), min_sensitivity_px_per_ms: the
    observability thresholds (module docstring, steps 2 and 9, with the
    measurements behind the defaults); edge_margin: the smallest distance of
    an accepted estimate from a bound of ``search``, s (0.1 ms; twice the std
    when that is larger).  acc_bias, gravity, gates, backend: as for
    :func:`solve_p2o`.  imu_noise: the IMU's noise model, whose share of the
    estimate's error is added to ``std`` (step 7; None: the IMU is taken as
    exact, ``std`` is the images' alone); imu_draws: its draws; rng: their
    generator (default ``np.random.default_rng(0)``: the same std every run).

    Caller mistakes raise InputError; an unobservable offset comes back with
    ``observable=False``, a reason, and ``time_offset = prior``.
    """
    t_start = time.perf_counter()
    if not isinstance(window, Window):
        raise InputError("window", "a Window", type(window).__name__)
    prior = finite_scalar("prior", prior)
    lo, hi = _check_search(search, prior)
    b_init = np.zeros(3) if init is None else np.array(float_array("init", init, (3,)))
    check_bool("acc_bias", acc_bias)
    gamma = finite_scalar("gravity", gravity, positive=True, allow_none=True)
    scan_step = finite_scalar("scan_step", scan_step, positive=True)
    if scan_step > hi - lo:
        raise InputError("scan_step", f"a step <= the search width {hi - lo!r} s", repr(scan_step))
    check_int("max_iterations", max_iterations, minimum=1)
    tol_time = finite_scalar("tol_time", tol_time, positive=True)
    tol = finite_scalar("tol", tol, positive=True)
    time_step = finite_scalar("time_step", time_step, positive=True)
    step = finite_scalar("step", step, positive=True)
    min_rate_excitation = finite_scalar("min_rate_excitation", min_rate_excitation, nonneg=True)
    min_acc_excitation = finite_scalar("min_acc_excitation", min_acc_excitation, nonneg=True)
    max_std = finite_scalar("max_std", max_std, positive=True)
    min_sens = finite_scalar("min_sensitivity_px_per_ms", min_sensitivity_px_per_ms, nonneg=True)
    edge_margin = finite_scalar("edge_margin", edge_margin, nonneg=True)
    if imu_noise is not None and not isinstance(imu_noise, ImuNoiseModel):
        raise InputError("imu_noise", "None or an ImuNoiseModel", type(imu_noise).__name__)
    check_int("imu_draws", imu_draws, minimum=2)
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise InputError("rng", "None or a numpy.random.Generator", type(rng).__name__)

    n_solves = 0

    def solve(td: float, bg: np.ndarray):
        nonlocal n_solves
        n_solves += 1
        w = base if td == prior else shift_window(base, td - prior)
        res, r = solve_p2o_residuals(w, acc_bias=acc_bias, gravity=gamma, gyro_bias=bg, gates=gates,
                                     backend=backend)
        r = r.reshape(-1)
        c = float(r @ r)
        return res, r, (c if np.isfinite(c) else np.inf), w

    def fit_gyro_bias(td: float) -> GyroBiasEstimate:
        nonlocal n_solves
        w = base if td == prior else shift_window(base, td - prior)
        est = estimate_gyro_bias(w, acc_bias=acc_bias, gravity=gamma, init=b_init, max_iterations=max_iterations,
                                 tol=tol, step=step, gates=gates, backend=backend)
        n_solves += est.n_solves
        return est

    def finish(*, td, w, observable, reason, bg=None, res=None, cost=None, candidate=np.nan, std=np.inf,
               offsets=(), costs=(), curvature=np.nan, sens=np.nan, iterations=0, converged=False,
               std_pixels=np.inf, std_imu=0.0):
        return TimeOffsetEstimate(
            time_offset=float(td), std=float(std), observable=bool(observable), reason=reason,
            candidate=float(candidate), gyro_bias=np.array(b_init if bg is None else bg, dtype=float),
            result=res0 if res is None else res, window=w, prior=prior,
            offsets=np.asarray(offsets, dtype=float), costs=np.asarray(costs, dtype=float),
            cost=float(cost0 if cost is None else cost), curvature=float(curvature),
            sensitivity_px_per_ms=float(sens), rate_excitation=rate, acc_excitation=acc, n_dropped=n_dropped,
            iterations=int(iterations), n_solves=n_solves, elapsed=time.perf_counter() - t_start,
            converged=bool(converged), std_pixels=float(std_pixels), std_imu=float(std_imu))

    # 1. one observation set for every shift of the search
    base, n_dropped, why = _fixed_set(window, lo - prior, hi - prior)
    rate = acc = float("nan")
    if base is None:
        base = window
        res0, _, cost0, _ = solve(prior, b_init)
        return finish(td=prior, w=window, observable=False, reason=why)
    res0, _, cost0, _ = solve(prior, b_init)
    try:
        shift_window(base, lo - prior)
        shift_window(base, hi - prior)
    except InputError as err:
        return finish(td=prior, w=base, observable=False,
                      reason=f"the window cannot be shifted over the search range: {err}")

    # 2. excitation
    rate = rate_excitation(base)
    acc = float(res0.diagnostics.acc_excitation)
    if not (np.isfinite(rate) and np.isfinite(acc)):
        return finish(td=prior, w=base, observable=False,
                      reason=f"excitation not measurable ({base.n_frames} frames; 3 needed)")
    if rate < min_rate_excitation and acc < min_acc_excitation:
        return finish(td=prior, w=base, observable=False,
                      reason=f"too little motion change for a time offset: angular rate variation {rate:.3g} rad/s "
                             f"< {min_rate_excitation:g} and acceleration variation {acc:.3g} m/s^2 "
                             f"< {min_acc_excitation:g} (constant velocity or at rest)")

    # 3. coarse scan at the initial bias; 4. b_g at its minimum; the scan again at that bias
    n_grid = int(np.floor((hi - lo) / scan_step + 1e-9)) + 1
    grid = lo + scan_step * np.arange(n_grid)
    if hi - grid[-1] > 1e-12:
        grid = np.append(grid, hi)

    def scan_at(bg):
        return np.array([solve(float(t), bg)[2] for t in grid])

    scan = scan_at(b_init)
    i = int(np.argmin(scan))
    b_1 = np.array(fit_gyro_bias(float(grid[i])).gyro_bias)
    if not np.array_equal(b_1, b_init):
        # at the new bias, the grid minimum and its neighbours; the whole grid again if it moved
        near = [k for k in (i - 1, i, i + 1) if 0 <= k < grid.shape[0]]
        local = {k: solve(float(grid[k]), b_1)[2] for k in near}
        if 0 < i < grid.shape[0] - 1 and local[i] <= min(local[i - 1], local[i + 1]):
            scan = np.full(grid.shape[0], np.inf)
            scan[near] = [local[k] for k in near]
        else:
            scan = scan_at(b_1)
            i = int(np.argmin(scan))

    # 5. the vertex of the parabola through the grid minimum and its neighbours (the cost is close to
    # quadratic across two grid steps); the joint LM below starts there
    td = float(grid[i])
    if 0 < i < grid.shape[0] - 1 and np.all(np.isfinite(scan[i - 1:i + 2])):
        t_a, t_b, t_c = (float(v) for v in grid[i - 1:i + 2])
        c_a, c_b, c_c = (float(v) for v in scan[i - 1:i + 2])
        num = (t_b - t_a) ** 2 * (c_b - c_c) - (t_b - t_c) ** 2 * (c_b - c_a)
        den = (t_b - t_a) * (c_b - c_c) - (t_b - t_c) * (c_b - c_a)
        if den != 0.0:
            td = float(np.clip(t_b - 0.5 * num / den, t_a, t_c))

    # 6. joint LM on x = (td, b_g)
    x = np.concatenate([[td], b_1])
    res, r, cost, w = solve(x[0], x[1:])
    h = np.array([time_step, step, step, step])

    def jacobian(x, r):
        J = np.empty((r.shape[0], 4))
        for k in range(4):
            dx = np.zeros(4)
            dx[k] = h[k] if (k > 0 or x[0] + h[0] <= hi) else -h[0]
            J[:, k] = (solve(x[0] + dx[0], x[1:] + dx[1:])[1] - r) / dx[k]
        return J

    lam = 1e-3
    converged = False
    it = 0
    J = None
    J_at = None
    for it in range(1, max_iterations + 1):
        if not np.isfinite(cost):
            break
        J = jacobian(x, r)
        J_at = x.copy()
        JtJ = J.T @ J
        g = J.T @ r
        improved = None
        delta = np.zeros(4)
        for _ in range(8):
            try:
                delta = -np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ)) + 1e-30 * np.eye(4), g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            xn = x + delta
            xn[0] = min(max(xn[0], lo), hi)
            delta = xn - x
            res_n, r_n, cost_n, w_n = solve(xn[0], xn[1:])
            if cost_n <= cost:
                improved = cost - cost_n
                x, res, r, cost, w = xn, res_n, r_n, cost_n, w_n
                lam = max(lam / 10.0, 1e-9)
                break
            lam *= 10.0
        small = abs(delta[0]) < tol_time and np.linalg.norm(delta[1:]) < tol
        if improved is None or small or improved <= 1e-12 * cost:
            converged = improved is not None or small
            break
    # the Jacobian at the estimate (the last one is kept when the last step was below the tolerances)
    moved = J_at is None or abs(x[0] - J_at[0]) >= tol_time or np.linalg.norm(x[1:] - J_at[1:]) >= tol
    if J is None or moved:
        J = jacobian(x, r) if np.isfinite(cost) else np.full((r.shape[0], 4), np.nan)

    # 7. uncertainty and flatness
    n_obs = r.shape[0] // 3
    n_free = (9 if acc_bias else 6) - (0 if gamma is None else 1)
    dof = max(2 * n_obs - 3 * len(res.point_ids) - n_free - 4, 1)
    std = curvature = std_pixels = np.inf
    std_imu = 0.0
    sens = 0.0
    if np.all(np.isfinite(J)):
        JtJ = J.T @ J
        try:
            cov = np.linalg.inv(JtJ)
        except np.linalg.LinAlgError:
            cov = None
        if cov is not None and cov[0, 0] > 0:
            std = float(np.sqrt(cov[0, 0] * cost / dof))
            curvature = float(2.0 / cov[0, 0])
            if imu_noise is not None and imu_noise.usable and np.isfinite(std):
                # the IMU's share: the first-order change of td under draws of the IMU's noise
                gen = np.random.default_rng(0) if rng is None else rng
                row = cov[0] @ J.T
                imu_w = w.imu.slice(float(w.t0), float(w.t_end))
                d_td = np.empty(imu_draws)
                for k in range(imu_draws):
                    noisy = _perturbed_imu(imu_w, imu_noise, gen, float(w.t0), float(w.t_end))
                    w_k = Window(noisy, w.rig, w.obs, w.t0, w.max_imu_gap)
                    n_solves += 1
                    _, r_k = solve_p2o_residuals(w_k, acc_bias=acc_bias, gravity=gamma, gyro_bias=x[1:],
                                                 gates=gates, backend=backend)
                    d_td[k] = -float(row @ (r_k.reshape(-1) - r))
                std_imu = float(np.sqrt(np.mean(d_td * d_td))) if np.all(np.isfinite(d_td)) else np.inf
        std_pixels = std
        std = float(np.hypot(std_pixels, std_imu))
        Jb = J[:, 1:]
        coef, *_ = np.linalg.lstsq(Jb, J[:, 0], rcond=None)
        j_perp = (J[:, 0] - Jb @ coef).reshape(-1, 3)
        depth = np.maximum(np.abs(res.depths), 0.05)
        focal = float(np.mean([c.focal_or(DEFAULT_FOCAL_PX) for c in base.rig.cameras]))
        ang = np.linalg.norm(j_perp, axis=1) / depth
        sens = float(np.sqrt(np.mean(ang * ang)) * focal * 1e-3)

    # 8. the cost curve at the final bias
    bg = x[1:].copy()
    curve = scan if np.array_equal(bg, b_1) and np.all(np.isfinite(scan)) else scan_at(bg)
    order = np.argsort(np.append(grid, x[0]), kind="stable")
    offsets = np.append(grid, x[0])[order]
    costs = np.append(curve, cost)[order]

    # 9. verdict
    td = float(x[0])
    reasons = []
    margin = max(edge_margin, 2.0 * std) if np.isfinite(std) else edge_margin
    if td - lo < margin or hi - td < margin:
        reasons.append(f"the minimum {td:+.5f} s is within {margin:.2g} s of the edge of the search range "
                       f"[{lo:+.4f}, {hi:+.4f}] s (widen it, or the offset is not observable)")
    if not std_pixels <= max_std or sens < min_sens:
        reasons.append(f"flat cost: std {std_pixels:.3g} s (limit {max_std:g}), sensitivity {sens:.3g} px per ms "
                       f"(minimum {min_sens:g})")
    if not res.ok:
        reasons.append(f"the p2o solve at the estimate failed ({res.status}): {res.reason}")
    reason = "; ".join(reasons)
    common = dict(candidate=td, std=std, offsets=offsets, costs=costs, curvature=curvature, sens=sens,
                  iterations=it, converged=converged, std_pixels=std_pixels, std_imu=std_imu)
    if reason:
        return finish(td=prior, w=base, observable=False, reason=reason, **common)
    return finish(td=td, bg=bg, res=res, w=w, observable=True, reason="", cost=cost, **common)
