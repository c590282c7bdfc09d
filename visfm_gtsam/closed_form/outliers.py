"""Outlier stage around a closed-form solver: residual-based rejection, optional RANSAC over tracks.

Wrong matches (a track jumping to another feature, a mis-associated id) pull
the linear least-squares solution of p2o/o2o far off.  This stage wraps either
solver (``solve_p2o(..., outliers=OutlierConfig())``):

1. Optional RANSAC over tracks (``ransac_trials > 0``, for heavy contamination;
   the paper's "Outlier handling" notes it): solve on random samples of
   ``ransac_sample_tracks`` whole tracks (reusing one IMU integration), score
   every observation against each hypothesis, keep the hypothesis with the
   most inlier observations (adaptive number of trials for 99 % confidence).
   Its inlier set seeds step 3.
2. Otherwise solve on all observations.
3. Score every observation by its angular reprojection error: the angle
   between its bearing and the ray from its camera (pose from the solution's
   v0, g0, b_a and the IMU rotation) to its point.  The point is the solver's
   reconstruction from the current inliers; a track that currently has no
   point is triangulated from all its observations at the current state
   (multi-view midpoint, the same as eq. 8 for fixed z).  Angles are converted
   to pixel equivalents with each camera's focal length (``focal_px`` when a
   camera has no intrinsics).
4. Robust threshold: ``max(n_sigma * sigma_hat, floor_px)`` with
   ``sigma_hat = median(r) / sqrt(2 ln 2)``.  For a 2-D Gaussian error of
   per-axis deviation sigma the error magnitude r is Rayleigh distributed and
   its median is ``sigma sqrt(2 ln 2) = 1.1774 sigma`` (the MAD about zero of
   a zero-mean residual); the median ignores up to half the observations being
   outliers.  ``P(r > 3.5 sigma) = exp(-3.5^2/2) = 0.2 %`` for inliers.  The
   floor keeps a near-perfect fit from rejecting rounding-level residuals.
5. Track rule: a track keeps its inlier observations only if at least 2 of
   them remain and at least ``min_track_inlier_fraction`` of its observations
   are inliers; otherwise the whole track is rejected.
6. Re-solve on the inliers; repeat 3-5 until the inlier set no longer changes
   (at most ``max_iterations`` re-solves).  Observations rejected earlier are
   re-scored each round and come back when the better solution explains them.

The result is the solver's result on the final inlier set, extended to the
caller's observations:

* ``inliers`` (N,) bool over the caller's observations, in input order;
  ``diagnostics.n_outliers`` = number of False, ``diagnostics.n_observations``
  = N (the caller's count), ``outlier_iterations`` and ``outlier_threshold_px``.
* ``depths`` (N,): for inliers the solver's depth; for a rejected observation
  the signed distance along its own ray to the point ``q . (m - p_C)``, where m
  is the reconstructed point if its track survived, otherwise the midpoint
  triangulation of the rejected track at the final state.  Always finite for
  a finite solution; a rejected observation's depth is informative only (it may
  be negative) and is not used by the solution.
* ``point_ids``/``points`` hold only the tracks that survived.
* ``status``: the final solve's gates; if they pass but more than
  ``max_outlier_fraction`` of the observations were rejected, ``OUTLIERS``
  (the median-based threshold assumes a majority of inliers).  If every track
  is rejected: ``OUTLIERS`` with the last solution's numbers.

On a clean window the cost is one solve plus one scoring pass; with p2o the
first scoring uses the solver's own point-to-ray residuals and depths
(``atan2(|r|, depth)`` is the angular error of step 3), so a clean window
costs one solve and a few vector operations (measured ratio in docs/robustness.md
"Robustness").
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, fields

import numpy as np

from .._checks import describe, finite_scalar
from ..backend import resolve
from ..errors import InputError
from ..types import DEFAULT_FOCAL_PX, ClosedFormResult, Status, Window
from .common import Prepared, camera_positions, check_common_args, inv_sym3, make_kinematics, prepare
from .gates import NO_GATES, QualityGates
from .solvers import SolverSpec

__all__ = ["OutlierConfig", "solve_with_outliers", "angular_errors"]

_RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))  # median of a unit Rayleigh variable


@dataclass(frozen=True)
class OutlierConfig:
    """Settings of the outlier stage (see the module docstring for the algorithm).

    n_sigma: threshold in robust standard deviations (per image axis) of the
      angular error; 3.5 rejects 0.2 % of Gaussian inliers.
    floor_px: smallest threshold, pixels (pixel-equivalent angle = px / focal);
      2 px keeps every inlier of a 0.3-0.5 px tracker and still rejects wrong
      matches, which are tens to hundreds of pixels off.
    focal_px: focal length used to convert angles of cameras without K, px.
    max_iterations: re-solves after the first solve (the loop stops earlier
      when the inlier set is stable; clean windows stop after scoring once).
    min_track_inlier_fraction: a track with fewer inliers than this share of
      its observations is rejected whole (a mostly-wrong track is a wrong track).
    max_outlier_fraction: more rejected observations than this share turns an
      otherwise good result into ``Status.OUTLIERS``.
    ransac_trials: 0 = no RANSAC; otherwise the most hypotheses tried (fewer
      when the adaptive 99 % confidence bound is reached).
    ransac_sample_tracks: whole tracks per RANSAC sample.
    consensus_threshold_px: inlier threshold of the RANSAC scoring, px.
    seed: seed of the RANSAC sampler (the stage is deterministic).
    """

    n_sigma: float = 3.5
    floor_px: float = 2.0
    focal_px: float = DEFAULT_FOCAL_PX
    max_iterations: int = 5
    min_track_inlier_fraction: float = 0.5
    max_outlier_fraction: float = 0.5
    ransac_trials: int = 0
    ransac_sample_tracks: int = 8
    consensus_threshold_px: float = 3.0
    seed: int = 0

    def __post_init__(self):
        ints = {"max_iterations": 0, "ransac_trials": 0, "ransac_sample_tracks": 1, "seed": 0}
        for f in fields(self):
            v = getattr(self, f.name)
            name = f"outliers.{f.name}"
            if f.name in ints:
                lo = ints[f.name]
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < lo:
                    raise InputError(name, f"an integer >= {lo}", describe(v))
                object.__setattr__(self, f.name, int(v))
                continue
            x = finite_scalar(name, v, positive=f.name in ("n_sigma", "focal_px", "consensus_threshold_px"),
                              nonneg=True)
            if f.name.endswith("_fraction") and x > 1.0:
                raise InputError(name, "a fraction in [0, 1]", repr(x))
            object.__setattr__(self, f.name, x)


# ------------------------------------------------------------------- scoring


def _cross_norm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a x b| row-wise for (n, 3) arrays."""
    cx = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    cy = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    cz = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return np.sqrt(cx * cx + cy * cy + cz * cz)


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs (i < k) of n items."""
    return np.triu_indices(n, 1)


@dataclass(eq=False)
class _Scorer:
    """Per-observation geometry that does not depend on the solution (computed once).

    The solvers' own pre-processing (:func:`.common.prepare`: bearings in RCS,
    eq. (4) terms per distinct time and camera, track structure) plus the focal
    length of each observation's camera.
    """

    window: Window
    prep: Prepared
    focal: np.ndarray     # (N,) px per radian of each observation's camera

    @property
    def q(self) -> np.ndarray:
        """(N, 3) unit bearings in RCS."""
        return self.prep.q

    @property
    def obs_pid(self) -> np.ndarray:
        return self.window.obs.point_id

    @property
    def pids(self) -> np.ndarray:
        """(M,) sorted distinct point ids of the window."""
        return self.prep.point_ids

    @property
    def pinv(self) -> np.ndarray:
        """(N,) observation -> track."""
        return self.prep.pid_inv

    @functools.cached_property
    def order(self) -> np.ndarray:
        """(N,) observations sorted by track."""
        return np.arange(self.prep.n) if self.prep.order is None else self.prep.order

    @property
    def starts(self) -> np.ndarray:
        return self.prep.starts

    @property
    def counts(self) -> np.ndarray:
        return self.prep.counts

    @classmethod
    def build(cls, window: Window, kin, focal_px: float) -> "_Scorer":
        rig = window.rig
        f_cam = np.array([c.focal_or(focal_px) for c in rig.cameras])
        return cls(window, prepare(window, kin), f_cam[window.obs.cam])

    def camera_positions(self, v0, g0, b_a) -> np.ndarray:
        """p_C (N, 3) in RCS: p_I + R_I p_imu_cam with p_I = dt v0 + dt^2/2 g0 + S - B b_a (eq. 3)."""
        return camera_positions(self.prep, np.concatenate([v0, g0, b_a]))

    def segment_sum(self, X: np.ndarray) -> np.ndarray:
        return np.add.reduceat(X[self.order], self.starts, axis=0)

    def midpoints(self, p_c: np.ndarray, use: np.ndarray) -> np.ndarray:
        """(M, 3) multi-view midpoint of every track from its observations where ``use``.

        m = (sum P_i)^-1 sum P_i p_C,i with P_i = I - q_i q_i^T (eq. 8 at a fixed
        state); tracks with fewer than two used observations fall back to all of theirs.
        """
        q = self.q
        n_used = np.bincount(self.pinv, weights=use.astype(float), minlength=self.pids.shape[0])
        w = np.where((n_used >= 2)[self.pinv], use, True).astype(float)
        qp = np.einsum("ni,ni->n", q, p_c)
        X = np.empty((q.shape[0], 13))
        X[:, 0] = w
        X[:, 1:10] = (q[:, :, None] * q[:, None, :]).reshape(-1, 9) * w[:, None]
        X[:, 10:13] = (p_c - q * qp[:, None]) * w[:, None]
        Y = self.segment_sum(X)
        H = -Y[:, 1:10].reshape(-1, 3, 3)
        idx = np.arange(3)
        H[:, idx, idx] += Y[:, 0:1]
        return np.einsum("mij,mj->mi", inv_sym3(H), Y[:, 10:13])

    def errors(self, z, use, point_ids=None, points=None) -> tuple[np.ndarray, np.ndarray]:
        """(angular error in pixel equivalents (N,), signed distance along each ray (N,)).

        z = (v0, g0, b_a); points: the given (point_ids, points) where supplied,
        else the midpoints of the ``use`` observations.
        """
        p_c = self.camera_positions(*z)
        m_obs = None
        if point_ids is not None and point_ids.shape[0]:
            j = np.minimum(np.searchsorted(point_ids, self.obs_pid), point_ids.shape[0] - 1)
            if np.array_equal(point_ids[j], self.obs_pid):  # every track given: no triangulation
                m_obs = points[j]
        if m_obs is None:
            m = self.midpoints(p_c, use)
            if point_ids is not None and point_ids.shape[0]:
                m[np.searchsorted(self.pids, point_ids)] = points
            m_obs = m[self.pinv]
        d = m_obs - p_c
        along = np.einsum("ni,ni->n", d, self.q)
        return np.arctan2(_cross_norm(self.q, d), along) * self.focal, along

    def robust_use(self, p_c: np.ndarray, tracks: np.ndarray, thr: float, max_obs: int = 16) -> np.ndarray:
        """Observations (N,) bool of the best two-view hypothesis of each track in ``tracks``.

        A least-squares point of a track with a wrong observation can sit closer
        to the wrong ray than to the good ones, so for a suspicious track every
        pair of its observations (of at most ``max_obs`` evenly spread ones) is
        triangulated (two-ray midpoint, both depths > 0) and scored against all
        the track's observations with the truncated quadratic cost
        sum min(r, thr)^2 (MSAC); the observations within ``thr`` of the best
        pair's point are returned (all of the track's when no pair is valid).
        """
        I, K, T, CO, OB = [], [], [], [], []
        n_cand = 0
        for j in tracks:
            idx = self.order[self.starts[j]:self.starts[j] + self.counts[j]]
            sub = idx if idx.size <= max_obs else idx[np.linspace(0, idx.size - 1, max_obs).astype(int)]
            a, b = _pairs(sub.size)
            I.append(sub[a])
            K.append(sub[b])
            T.append(np.full(a.size, j))
            CO.append(np.repeat(np.arange(a.size) + n_cand, idx.size))
            OB.append(np.tile(idx, a.size))
            n_cand += a.size
        use = np.zeros(self.q.shape[0], dtype=bool)
        use[np.isin(self.pinv, tracks)] = True
        if n_cand == 0:
            return use
        I, K, T, CO, OB = (np.concatenate(x) for x in (I, K, T, CO, OB))
        q1, q2 = self.q[I], self.q[K]
        d = p_c[K] - p_c[I]
        c = np.einsum("ni,ni->n", q1, q2)
        e1 = np.einsum("ni,ni->n", q1, d)
        e2 = np.einsum("ni,ni->n", q2, d)
        den = 1.0 - c * c
        ok = den > 1e-12
        den = np.where(ok, den, 1.0)
        s1 = (e1 - c * e2) / den
        s2 = (c * e1 - e2) / den
        ok &= (s1 > 0) & (s2 > 0)
        X = 0.5 * (p_c[I] + s1[:, None] * q1 + p_c[K] + s2[:, None] * q2)
        dd = X[CO] - p_c[OB]
        qo = self.q[OB]
        ang = np.arctan2(_cross_norm(qo, dd), np.einsum("ni,ni->n", qo, dd)) * self.focal[OB]
        cost = np.bincount(CO, weights=np.minimum(ang, thr) ** 2, minlength=n_cand)
        cost[~ok] = np.inf
        # best candidate per track: sort by (track, cost), take the first of each track
        o = np.lexsort((cost, T))
        first = np.ones(o.size, dtype=bool)
        first[1:] = T[o][1:] != T[o][:-1]
        best = o[first]
        best = best[np.isfinite(cost[best])]
        sel = np.isin(CO, best) & (ang <= thr)
        win = np.zeros(self.q.shape[0], dtype=bool)
        win[OB[sel]] = True
        n_win = np.bincount(self.pinv[win], minlength=self.pids.shape[0])
        good_tr = np.zeros(self.pids.shape[0], dtype=bool)
        good_tr[T[best]] = True
        good_tr &= n_win >= 2
        in_tr = good_tr[self.pinv]
        use[in_tr] = win[in_tr]
        return use

    def classify(self, z, use, cfg: "OutlierConfig", thr: float | None = None, point_ids=None,
                 points=None) -> tuple[np.ndarray, np.ndarray, float]:
        """(errors (N,), inlier mask (N,), threshold px) of every observation at state z.

        Points are the given ones (the solver's, from the ``use`` observations)
        and the midpoints of the ``use`` observations for the others; the threshold is
        robust (module doc, step 4) unless given.  Tracks with an observation
        above the threshold are re-triangulated from their best two-view
        hypothesis (:meth:`robust_use`); then every observation (also ones
        rejected before) is compared with the threshold and the track rule applies.
        """
        r, _ = self.errors(z, use, point_ids, points)
        if thr is None:
            fin = r[np.isfinite(r)]
            sigma = float(np.median(fin)) / _RAYLEIGH_MEDIAN if fin.size else float("inf")
            thr = max(cfg.n_sigma * sigma, cfg.floor_px)
        bad = ~(r <= thr)
        if not bad.any():  # every observation within the threshold: nothing to re-triangulate or reject
            return r, np.ones(r.shape[0], dtype=bool), float(thr)
        tracks = np.unique(self.pinv[bad])
        rob = self.robust_use(self.camera_positions(*z), tracks, thr)
        use = np.where(np.isin(self.pinv, tracks), rob, use)
        if point_ids is not None:
            keep = ~np.isin(point_ids, self.pids[tracks])
            point_ids, points = point_ids[keep], points[keep]
        r, _ = self.errors(z, use, point_ids, points)
        inl = self.track_rule(r <= thr, cfg.min_track_inlier_fraction)
        return r, inl, float(thr)

    def track_rule(self, inl: np.ndarray, min_fraction: float) -> np.ndarray:
        """Reject whole tracks with < 2 inliers or an inlier share below ``min_fraction``."""
        n_in = self.segment_sum(inl.astype(float))
        keep = (n_in >= 2) & (n_in >= min_fraction * self.counts - 1e-9)
        return inl & keep[self.pinv]


def _z(res: ClosedFormResult):
    return res.v0, res.g0, res.acc_bias


def angular_errors(window: Window, result: ClosedFormResult, *, kinematics=None, gyro_bias=None,
                   focal_px: float = DEFAULT_FOCAL_PX, backend: str | None = None) -> np.ndarray:
    """Angular reprojection error (N,) of every observation against a result, in pixel equivalents.

    The camera poses follow from the result's v0, g0, acc_bias and the IMU
    rotation; the point of a track is ``result``'s reconstruction, or for a track
    absent from it, the midpoint triangulation of all its observations.
    """
    if not isinstance(result, ClosedFormResult):
        raise InputError("result", "a ClosedFormResult", describe(result))
    check_common_args(window, False, None, gyro_bias, kinematics)
    kin = make_kinematics(window, kinematics, gyro_bias, resolve(backend) if kinematics is None else "numpy")
    sc = _Scorer.build(window, kin, finite_scalar("focal_px", focal_px, positive=True))
    r, _ = sc.errors(_z(result), np.ones(len(window.obs), dtype=bool), result.point_ids, result.points)
    return r


# --------------------------------------------------------------------- stage


def _finite(res: ClosedFormResult) -> bool:
    return bool(np.all(np.isfinite(res.v0)) and np.all(np.isfinite(res.g0)) and np.all(np.isfinite(res.acc_bias))
                and np.all(np.isfinite(res.points)))


def _ransac(solver, window: Window, sc: _Scorer, kin, cfg: OutlierConfig, acc_bias, gamma):
    """Inlier mask (N,) of the best hypothesis over track samples, or None if no sample solved."""
    n_tracks = sc.pids.shape[0]
    k = min(cfg.ransac_sample_tracks, n_tracks)
    rng = np.random.default_rng(cfg.seed)
    obs = window.obs
    all_obs = np.ones(len(obs), dtype=bool)
    best, best_score = None, -1
    needed = cfg.ransac_trials
    trial = 0
    while trial < min(needed, cfg.ransac_trials):
        trial += 1
        pick = np.zeros(n_tracks, dtype=bool)
        pick[rng.choice(n_tracks, size=k, replace=False)] = True
        sub = window.with_obs(obs.subset(pick[sc.pinv]))
        hyp = solver.solve(sub, acc_bias=acc_bias, gravity=gamma, kinematics=kin, gates=NO_GATES)
        if not _finite(hyp):
            continue
        _, inl, _ = sc.classify(_z(hyp), all_obs, cfg, thr=cfg.consensus_threshold_px)
        score = int(inl.sum())
        if score > best_score:
            best, best_score = inl, score
            # adaptive bound: share of inlier tracks w, P(sample all inliers) = w^k
            w = float(np.mean(sc.segment_sum(inl.astype(float)) > 0))
            p_good = w ** k
            if p_good >= 1.0 - 1e-12:
                needed = trial
            elif -math.log1p(-p_good) > 0.0:  # 0 when p_good underflows: keep the configured maximum
                needed = int(min(math.ceil(math.log(0.01) / math.log1p(-p_good)), cfg.ransac_trials))
    return best, trial


def solve_with_outliers(solver: SolverSpec, window: Window, *, acc_bias: bool, gravity, gyro_bias, kinematics,
                        gates: QualityGates | None, config: "OutlierConfig", backend) -> ClosedFormResult:
    """Run ``solver`` (a registered :class:`SolverSpec`: p2o or o2o) inside the outlier stage.

    See the module docstring.  When the solver also returns its point-to-ray residuals
    (``solver.solve_with_residuals``, p2o) and RANSAC is off, the first scoring uses them.
    """
    if not isinstance(solver, SolverSpec):
        raise InputError("solver", "a SolverSpec (closed_form.solvers)", describe(solver))
    t_start = time.perf_counter()
    if not isinstance(config, OutlierConfig):
        raise InputError("outliers", "an OutlierConfig or None", describe(config))
    gamma, bg = check_common_args(window, acc_bias, gravity, gyro_bias, kinematics)
    if gates is not None and not isinstance(gates, QualityGates):
        raise InputError("gates", "a QualityGates or None", describe(gates))
    obs = window.obs
    n = len(obs)
    first = None
    if solver.solve_with_residuals is not None and config.ransac_trials == 0:
        # fast path: the solver's own point-to-ray residuals r and depths give the angular errors of step 3
        # (atan2(|r|, depth) against the solver's points and cameras); a clean window stops here
        first, r = solver.solve_with_residuals(window, acc_bias=acc_bias, gravity=gravity, gyro_bias=bg,
                                               kinematics=kinematics, gates=gates, backend=backend)
        if _finite(first):
            f_cam = np.array([c.focal_or(config.focal_px) for c in window.rig.cameras])
            err = np.arctan2(np.sqrt(np.einsum("ni,ni->n", r, r)), first.depths) * f_cam[obs.cam]
            thr = max(config.n_sigma * float(np.median(err)) / _RAYLEIGH_MEDIAN, config.floor_px)
            if np.all(err <= thr):
                return _assemble(first, window, None, np.ones(n, dtype=bool), 0, thr, config, t_start)
    be = resolve(backend)
    kin = make_kinematics(window, kinematics, bg, be if kinematics is None else "numpy")
    sc = _Scorer.build(window, kin, config.focal_px)
    kw = dict(acc_bias=acc_bias, gravity=gravity, gyro_bias=gyro_bias, kinematics=kinematics, gates=gates,
              backend=backend)

    def solve_on(mask):
        return solver.solve(window if mask.all() else window.with_obs(obs.subset(mask)), **kw)

    inl = np.ones(n, dtype=bool)
    if config.ransac_trials > 0:
        seed_mask, _ = _ransac(solver, window, sc, kin, config, acc_bias, gamma)
        if seed_mask is not None and seed_mask.any():
            inl = seed_mask
    res = first if first is not None else solve_on(inl)
    iterations = 0
    thr = float("nan")
    while True:
        if not _finite(res):
            break
        _, new, thr = sc.classify(_z(res), inl, config, point_ids=res.point_ids, points=res.points)
        if np.array_equal(new, inl) or iterations >= config.max_iterations:
            break
        if not new.any():
            inl = new
            break
        inl = new
        iterations += 1
        res = solve_on(inl)
    return _assemble(res, window, sc, inl, iterations, thr, config, t_start)


def _assemble(res: ClosedFormResult, window: Window, sc: "_Scorer | None", inl: np.ndarray, iterations: int, thr: float,
              cfg: OutlierConfig, t_start: float) -> ClosedFormResult:
    n = inl.shape[0]
    n_out = int(n - inl.sum())
    depths = np.full(n, np.nan)
    if n_out == 0 and res.depths.shape[0] == n:
        depths[:] = res.depths
    elif _finite(res):
        if inl.any():
            _, along = sc.errors(_z(res), inl, res.point_ids, res.points)
        else:
            _, along = sc.errors(_z(res), inl)
        depths[:] = along
    if inl.any() and res.depths.shape[0] == int(inl.sum()):
        depths[inl] = res.depths
    depths.setflags(write=False)
    inliers = inl.copy()
    inliers.setflags(write=False)
    status, reason = res.status, res.reason
    frac = n_out / n
    if not inl.any():
        status, reason = Status.OUTLIERS, "every track was rejected by the outlier stage"
        point_ids = np.zeros(0, dtype=np.int64)
        points = np.zeros((0, 3))
    else:
        point_ids, points = res.point_ids, res.points
        if status is Status.OK and frac > cfg.max_outlier_fraction:
            status = Status.OUTLIERS
            reason = (f"{n_out} of {n} observations ({100 * frac:.3g} %) rejected as outliers, more than "
                      f"{100 * cfg.max_outlier_fraction:.3g} %")
        elif status is not Status.OK and n_out:
            reason = f"{reason}; {n_out} of {n} observations rejected as outliers"
    diag = dataclasses.replace(res.diagnostics, n_observations=n, n_outliers=n_out, outlier_iterations=iterations,
                               outlier_threshold_px=float(thr), t_total=time.perf_counter() - t_start)
    return dataclasses.replace(res, point_ids=point_ids, points=points, depths=depths, inliers=inliers,
                               ok=status is Status.OK, status=status, reason=reason, diagnostics=diag)
