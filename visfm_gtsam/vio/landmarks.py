"""Landmarks of the VIO smoother: tracks, held-back observations, triangulation and admission.

:class:`Landmarks` keeps one :class:`Track` per point id and decides, keyframe by keyframe, which
observations reach the graph (:meth:`Landmarks.observe`); the smoother turns its answer
(:class:`Admission`) into projection factors and landmark values.  The thresholds are fields of
:class:`visfm_gtsam.vio.smoother.SmootherConfig` (``lm_*``, ``outlier_px``).

1. A graph landmark's new observation is gated against the current estimate: it is refused when the
   point is behind the camera or reprojects more than ``outlier_px`` away (counted in
   :attr:`Admission.rejected`).
2. A new track is held back -- its observations are kept, not added -- so that gtsam never sees a
   landmark it cannot determine ("indeterminant linear system").  Held-back observations from
   keyframes that left the fixed-lag window are dropped.
3. Once a held-back track has ``lm_min_obs`` observations it is triangulated from the current keyframe
   estimates (:func:`triangulate_midpoint`) and admitted when the views are at least
   ``lm_min_baseline`` apart, the rays' parallax is >= ``lm_min_parallax_deg``, the normal matrix of the
   midpoint system has condition <= ``lm_max_cond``, the depth is within [``lm_min_depth``,
   ``lm_max_depth``] in every view and every reprojection error is <= ``lm_max_reproj_px``.  Then the
   landmark gets its point and all its held-back observations at once.
4. Fixed lag: a graph landmark belongs to the keyframe of its newest factor (:attr:`Admission.restamped`
   lists the landmarks whose newest factor moved to this keyframe); when that keyframe leaves the window
   its landmarks are forgotten (:meth:`Landmarks.leave`: a point seen again later starts a new track).
   The keyframes of each graph landmark's factors are kept too (:meth:`Landmarks.on_keyframe`), so that
   the smoother can keep a keyframe whose landmarks are still observed (``SmootherConfig.max_lag_factor``).
5. Held-back tracks not seen for ``lm_horizon_kf`` x ``keyframes.max_dt`` are dropped
   (:meth:`Landmarks.drop_stale`).

Triangulation: the midpoint of the rays (least squares on the distances to the rays), kept in
preference to ``gtsam.triangulateSafe``.  Compared with gtsam 4.3's DLT there
(``TriangulationParameters(rankTolerance=1e-9, dynamicOutlierRejectionThreshold=lm_max_reproj_px / f)``;
the default rankTolerance of 1 refused a well-posed point 5 m away over a 1 m baseline as degenerate),
followed by the parallax and depth checks, which gtsam does not make, on the streams of tests/vio --
30 s stereo and 20 s rolling-shutter mono through ``run_vio`` (full iSAM2 and the default 5 s lag),
the 13 s stream of test_fixed_lag.py from the true start (2 s lag and full iSAM2) -- over 3-12 seeds
each:

* admitted landmarks: the same on every stream of the tests (406, 209, 247, 232), within 4 of
  209-448 on the other seeds;
* online ATE, mean midpoint / gtsam: 2 s lag 0.038 / 0.035 m (12 seeds; gtsam better on 7), full
  iSAM2 0.032 / 0.033 m (6), stereo 0.030 / 0.029 m and with the 5 s lag 0.042 / 0.040 m (3 each),
  mono 0.065 / 0.062 m and with the 5 s lag 0.059 / 0.061 m (4 each): a tie within the
  seed-to-seed spread, no resets with either;
* time: gtsam's call alone 33 us per triangulation (4.6 views on average) against the midpoint's
  250 us, but with the checks it lacks 215 us -- under 1 % of a run either way.

gtsam's version would replace only the 3x3 solve and the condition check: it measures the distance
to the camera, not the depth, uses one reprojection threshold in normalized units for all cameras
rather than pixels per camera, and has no parallax test, so the checks above stay.  And it changes
every output of the smoother: on test_fixed_lag.py's own stream the online ATE goes from 0.019 to
0.025 m and that of the smoothed keyframes from 0.007 to 0.015 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import gtsam
import numpy as np

__all__ = ["Track", "HeldObservation", "Admission", "Landmarks", "triangulate_midpoint", "reprojects_within"]


class HeldObservation(NamedTuple):
    """An observation kept back until its track is admitted: keyframe index, camera index, normalized
    xy (2,), body_P_sensor (Pose3: the camera in the body frame at the keyframe, rolling shutter included)."""

    k: int
    cam: int
    xy: np.ndarray
    sensor: gtsam.Pose3


@dataclass
class Track:
    """One point id: held-back observations (empty once in the graph), whether it is in the graph, and the
    newest keyframe that observed it (in the graph: that gave it a factor; -1 before)."""

    obs: list = field(default_factory=list)
    in_graph: bool = False
    last_kf: int = -1


@dataclass
class Admission:
    """What one keyframe's observations give the graph (in the order they are added).

    factors: (xy (2,), cam, keyframe, point id, body_P_sensor) per projection factor; new_points: point id
    -> world point (3,) of the landmarks admitted at this keyframe; restamped: graph landmarks whose newest
    factor is now on this keyframe (fixed lag only); rejected: observations refused by the outlier gate.
    """

    factors: list = field(default_factory=list)
    new_points: dict = field(default_factory=dict)
    restamped: list = field(default_factory=list)
    rejected: int = 0


def reprojects_within(T_wc: np.ndarray, pts: np.ndarray, xy: np.ndarray, tol) -> np.ndarray:
    """(n,) bool: world point ``pts[i]`` (n, 3) is in front of camera ``T_wc[i]`` ((n, 4, 4) world <- camera
    matrices) and reprojects within ``tol`` (normalized units, scalar or (n,)) of the normalized observation
    ``xy[i]`` (n, 2)."""
    pc = np.einsum("nji,nj->ni", T_wc[:, :3, :3], pts - T_wc[:, :3, 3])    # the points in the cameras
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.hypot(pc[:, 0] / pc[:, 2] - xy[:, 0], pc[:, 1] / pc[:, 2] - xy[:, 1])
    return (pc[:, 2] > 0) & (err <= tol)


def triangulate_midpoint(T_wc, xy, focal, config) -> np.ndarray | None:
    """Midpoint triangulation with the admission checks of the module docstring (step 3).

    T_wc: camera poses in the world per observation, a list of Pose3 or an (n, 4, 4) array of their
    matrices; xy: normalized observations (n, 2); focal: focal length per observation, px (reprojection
    errors in pixels); config: the smoother's config (its ``lm_*`` fields).  Returns the world point (3,)
    or None when a check refuses it.
    """
    c = config
    M = T_wc if isinstance(T_wc, np.ndarray) else np.array([T.matrix() for T in T_wc])  # world <- camera
    R, centers = M[:, :3, :3], M[:, :3, 3]
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    d = R[:, :, 0] * xy[:, :1] + R[:, :, 1] * xy[:, 1:] + R[:, :, 2]     # R [x, y, 1]
    rays = d / np.sqrt(np.einsum("ni,ni->n", d, d))[:, None]
    dc = centers - centers[0]
    if np.einsum("ni,ni->n", dc, dc).max() < c.lm_min_baseline ** 2:
        return None
    mean = rays.sum(axis=0)
    mean /= np.sqrt(mean @ mean)
    par = 2.0 * np.degrees(np.arccos(min(max((rays @ mean).min(), -1.0), 1.0)))
    if par < c.lm_min_parallax_deg:
        return None
    # sum of the projectors I - r r^T and their products with the centres
    A = rays.shape[0] * np.eye(3) - rays.T @ rays
    rhs = centers.sum(axis=0) - rays.T @ np.einsum("ni,ni->n", rays, centers)
    ev = np.linalg.eigvalsh(A)  # A is symmetric positive semi-definite: its condition number is max / min
    if not ev[0] > 0 or ev[-1] / ev[0] > c.lm_max_cond:
        return None
    pt = np.linalg.solve(A, rhs)
    pc = np.einsum("nji,nj->ni", R, pt[None, :] - centers)        # the point in each camera
    z = pc[:, 2]
    if not np.all((z >= c.lm_min_depth) & (z <= c.lm_max_depth)):
        return None
    err = np.hypot(pc[:, 0] / z - xy[:, 0], pc[:, 1] / z - xy[:, 1]) * np.asarray(focal, dtype=float)
    if np.any(err > c.lm_max_reproj_px):
        return None
    return pt


class Landmarks:
    """The smoother's landmark bookkeeping (module docstring).

    config: the smoother's config (``lm_*``, ``outlier_px``); focal: focal length per camera, px;
    fixed_lag: whether landmarks leave with the keyframe of their newest factor.
    """

    def __init__(self, config, focal: list, fixed_lag: bool):
        self.config = config
        self._focal = list(focal)
        self._fixed_lag = bool(fixed_lag)
        self.tracks: dict[int, Track] = {}
        self._by_kf: dict[int, set] = {}  # fixed lag: graph landmarks by the keyframe of their newest factor
        self._on_kf: dict[int, set] = {}  # fixed lag: graph landmarks with a factor on each window keyframe
        self._n_in_graph = 0

    @property
    def n_in_graph(self) -> int:
        """Number of landmarks in the graph."""
        return self._n_in_graph

    def add_graph_landmark(self, p: int, k: int, keyframes=()) -> None:
        """Landmark p is already in the graph (a refined window) with its newest factor on keyframe k and
        factors on ``keyframes`` (k included or not)."""
        self.tracks[p] = Track(in_graph=True, last_kf=k)
        self._n_in_graph += 1
        if self._fixed_lag:
            self._by_kf.setdefault(k, set()).add(p)
            for kk in set(keyframes) | {k}:
                self._on_kf.setdefault(kk, set()).add(p)

    def last_keyframe(self, p: int) -> int | None:
        """The keyframe of graph landmark p's newest factor (None if p is not in the graph)."""
        tr = self.tracks.get(p)
        return tr.last_kf if tr is not None and tr.in_graph else None

    def newest_on(self, k: int) -> set:
        """Fixed lag: the graph landmarks whose newest factor is on keyframe k (they leave with it)."""
        return self._by_kf.get(k, set())

    def on_keyframe(self, k: int) -> set:
        """Fixed lag: the graph landmarks with a factor on keyframe k (empty once k has left)."""
        return self._on_kf.get(k, set())

    def observe(self, k: int, cam, pid, xy, sensor: list, kf_t: dict, pose_k: gtsam.Pose3,
                pose_of: Callable[[int], gtsam.Pose3], point_of: Callable[[int], np.ndarray]) -> Admission:
        """One keyframe's observations: cam (n,), pid (n,), xy (n, 2) normalized, sensor (n,) body_P_sensor.

        k: the new keyframe (pose estimate ``pose_k``); kf_t: the keyframes in the window (held-back
        observations from others are dropped); pose_of(k) and point_of(p): the smoother's current
        estimates of keyframe poses and graph landmarks.
        """
        c = self.config
        out = Admission()
        tracks = self.tracks
        mats: dict = {}     # id(body_P_sensor) -> its matrix (the objects are alive during the call)
        poses = {k: pose_k.matrix()}

        def sensor_matrix(sp):
            m = mats.get(id(sp))
            if m is None:
                m = mats[id(sp)] = sp.matrix()
            return m

        # observations of landmarks already in the graph: gated in one batch against the current estimate
        n_obs = pid.shape[0]
        gated = np.zeros(n_obs, bool)
        gated[[n for n in range(n_obs) if (tr := tracks.get(int(pid[n]))) is not None and tr.in_graph]] = True
        passed = np.zeros(n_obs, bool)
        gi = np.flatnonzero(gated)
        if gi.size:
            pts = np.array([point_of(int(pid[n])) for n in gi], dtype=float).reshape(-1, 3)
            T = poses[k] @ np.array([sensor_matrix(sensor[n]) for n in gi])        # world <- camera
            passed[gi] = reprojects_within(T, pts, xy[gi], c.outlier_px / np.array([self._focal[int(cam[n])]
                                                                                    for n in gi]))
        for n in range(n_obs):
            p = int(pid[n])
            ci = int(cam[n])
            tr = tracks.get(p)
            if tr is None:
                tr = tracks[p] = Track()
            if tr.in_graph:
                # gate gross outliers against the current estimate (batched above; a landmark admitted at this
                # keyframe is gated here against its new point)
                ok = passed[n] if gated[n] else reprojects_within(
                    (poses[k] @ sensor_matrix(sensor[n]))[None], out.new_points[p][None], xy[n][None],
                    c.outlier_px / self._focal[ci])[0]
                if not ok:
                    out.rejected += 1
                    continue
                out.factors.append((xy[n], ci, k, p, sensor[n]))
                self._restamp(p, tr, k, out)
                if self._fixed_lag:
                    self._on_kf.setdefault(k, set()).add(p)
                continue
            if tr.obs and tr.obs[0].k not in kf_t:  # observations from keyframes that left the window
                tr.obs = [o for o in tr.obs if o.k in kf_t]
            tr.obs.append(HeldObservation(k, ci, xy[n].copy(), sensor[n]))
            tr.last_kf = k
            if len(tr.obs) < c.lm_min_obs:
                continue
            for o in tr.obs:
                if o.k not in poses:
                    poses[o.k] = pose_of(o.k).matrix()
            T_wc = np.array([poses[o.k] @ sensor_matrix(o.sensor) for o in tr.obs])
            pt = triangulate_midpoint(T_wc, [o.xy for o in tr.obs], [self._focal[o.cam] for o in tr.obs], c)
            if pt is None:
                continue
            out.new_points[p] = pt
            out.factors.extend((o.xy, o.cam, o.k, p, o.sensor) for o in tr.obs)
            if self._fixed_lag:
                for o in tr.obs:
                    self._on_kf.setdefault(o.k, set()).add(p)
            tr.in_graph = True
            tr.obs = []
            self._n_in_graph += 1
            tr.last_kf = -1
            self._restamp(p, tr, k, out)
        return out

    def _restamp(self, p: int, tr: Track, k: int, out: Admission) -> None:
        """Graph landmark p got a factor on keyframe k: it stays in the window as long as k does."""
        if self._fixed_lag and tr.last_kf != k:
            old = self._by_kf.get(tr.last_kf)
            if old is not None:
                old.discard(p)
            self._by_kf.setdefault(k, set()).add(p)
            out.restamped.append(p)
        tr.last_kf = k

    def leave(self, keyframes) -> int:
        """Forget the graph landmarks whose newest factor is on one of ``keyframes`` (they leave the window
        with it); returns their number."""
        n = 0
        for k in keyframes:
            for p in self._by_kf.pop(k, ()):
                del self.tracks[p]
                self._n_in_graph -= 1
                n += 1
        for k in keyframes:
            self._on_kf.pop(k, None)
        return n

    def drop_stale(self, horizon: float, kf_t: dict) -> None:
        """Drop held-back tracks last seen before time ``horizon`` (s) or on a keyframe no longer in
        ``kf_t`` (keyframe index -> time)."""
        for p in [p for p, tr in self.tracks.items() if not tr.in_graph and kf_t.get(tr.last_kf, -np.inf) < horizon]:
            del self.tracks[p]
