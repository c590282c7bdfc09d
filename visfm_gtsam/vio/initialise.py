"""One initialisation attempt on one window: closed form -> quality gates -> LM.

1. Gyroscope bias by minimising the p2o residual (:func:`estimate_gyro_bias`),
   optional;
2. the closed form (p2o or o2o) at that bias, with the quality gates;
3. cheirality recovery: when a few tracks come out behind the cameras (short,
   low-parallax tracks, mistracks), they are dropped whole and 1-2 solved
   again; when most would go, the solution itself is wrong and stays refused;
4. if the gates pass, Levenberg-Marquardt on the window graph (:func:`refine`);
   a landmark that gtsam reports as making the system indeterminate is
   dropped and LM run again.

The outcome carries LM's marginal standard deviations of the gravity
direction and the velocity (:attr:`InitOutcome.tilt_std_deg`,
:attr:`InitOutcome.velocity_std`): how well the window determined the state.

The outcome says which stage decided (status/reason) and carries every
intermediate result.  :func:`frames_window` cuts a :class:`Window` from a list
of frames.
"""

from __future__ import annotations

import dataclasses
import re
import time
from dataclasses import dataclass

import numpy as np

from .._checks import check_bool, check_int, describe
from ..closed_form import QualityGates, solve_o2o, solve_p2o
from ..closed_form.gyro_bias import estimate_gyro_bias
from ..errors import InputError
from ..graph.build import GraphConfig
from ..graph.refine import RefineConfig, refine
from ..types import ImuData, Rig, Status, Window, observations_from_frames

__all__ = ["INIT_REFINE", "InitOutcome", "initialise_window", "frames_window", "tilt_std_deg"]

#: LM settings of an initialisation window (the policy's, ``visfm init``'s and
#: :func:`initialise_window`'s default): :class:`RefineConfig`'s own defaults (they
#: converge on real windows, see its docstring), with landmarks of >= 3
#: observations and >= 1 deg parallax only, and the window's pixel sigma and IMU
#: noise scale estimated from its residuals (up to 3 passes, see
#: :mod:`visfm_gtsam.graph.noise`): with the configured 1 px and the IMU's
#: datasheet noise the marginals were 3-4x too confident on EuRoC (docs/consistency.md).
INIT_REFINE = RefineConfig(graph=GraphConfig(min_track_length=3, min_parallax_deg=1.0), noise_passes=3)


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
    of the last stage that ran, iterations (LM, 0 without), elapsed (s), solver ("p2o" | "o2o").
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
    n_dropped_tracks: int = 0
    solver: str = "p2o"

    @property
    def tilt_std_deg(self) -> float:
        """Marginal standard deviation of the gravity direction after LM, deg (inf without LM)."""
        return tilt_std_deg(self.refine)

    @property
    def velocity_std(self) -> float:
        """sqrt(trace) of LM's marginal covariance of v0 (IMU frame at t0, ``RefineResult.cov_v0_rcs``:
        the world velocity's covariance with the tilt's share), m/s (inf without LM)."""
        rr = self.refine
        if rr is None or not np.all(np.isfinite(rr.cov_v0_rcs)):
            return float("inf")
        return float(np.sqrt(np.trace(rr.cov_v0_rcs)))


def tilt_std_deg(rr) -> float:
    """Standard deviation (deg) of the gravity direction in the IMU frame at t0 from LM's marginal pose
    covariance (rotation block, body tangent): the rotation error perpendicular to gravity.  inf for
    None or non-finite marginals."""
    if rr is None or not np.all(np.isfinite(rr.cov_pose0)):
        return float("inf")
    g = np.asarray(rr.g0, dtype=float)
    g = g / np.linalg.norm(g)
    P = np.eye(3) - np.outer(g, g)
    return float(np.degrees(np.sqrt(max(np.trace(P @ rr.cov_pose0[:3, :3] @ P), 0.0))))


def _drop_negative_tracks(window: Window, res) -> Window | None:
    """The window without the tracks that have a non-positive (or non-finite) depth in ``res``; None if
    nothing would be dropped or fewer than half the tracks (or 5) would remain."""
    obs = window.obs
    d = np.asarray(res.depths)
    bad = ~(np.isfinite(d) & (d > 0))
    if not np.any(bad):
        return None
    bad_ids = np.unique(obs.point_id[bad])
    n_tracks = np.unique(obs.point_id).shape[0]
    if n_tracks - bad_ids.shape[0] < max(0.5 * n_tracks, 5):
        return None
    keep = ~np.isin(obs.point_id, bad_ids)
    o2 = obs.subset(keep).drop_short_tracks(2)
    if len(o2) == 0:
        return None
    return Window(window.imu, window.rig, o2, t0=window.t0)


_NEAR_LANDMARK = re.compile(r"near variable l(\d+)")


def _refine_pruning(window: Window, seed, config: RefineConfig, max_prunes: int = 3):
    """refine(); when gtsam finds the system indeterminate near a landmark (a point LM pushed behind the
    cameras or to infinity: zero Jacobians), drop that landmark's observations and refine again (at most
    ``max_prunes`` times).  Measured on V1_01: T = 14 s (3-6 s windows) failed in the marginals at l43."""
    cfg = config
    rr = refine(window, seed, cfg)
    for _ in range(max_prunes):
        if rr.status is not Status.NUMERICAL_FAILURE:
            break
        m = _NEAR_LANDMARK.search(rr.reason)
        if m is None:
            break
        pid = int(m.group(1))
        inc = np.ones(len(window.obs), dtype=bool) if cfg.graph.include is None else np.array(cfg.graph.include)
        inc &= window.obs.point_id != pid
        cfg = dataclasses.replace(cfg, graph=dataclasses.replace(cfg.graph, include=inc))
        rr = refine(window, seed, cfg)
    return rr


def initialise_window(window: Window, *, solver: str = "p2o", estimate_gyro: bool = True, acc_bias: bool = False,
                      gravity: float = 9.81, gates: QualityGates | None = None,
                      refine_config: RefineConfig | None = None, do_refine: bool = True,
                      cheirality_rounds: int = 3) -> InitOutcome:
    """Closed form (with gyroscope-bias estimation) -> quality gates -> LM on one window.

    solver: "p2o" or "o2o"; estimate_gyro: b_g by :func:`estimate_gyro_bias` first (p2o
    at that bias is then the seed; o2o is solved at that bias); acc_bias: the 9x9 model;
    gravity m/s^2; gates: the closed form's quality gates (default DEFAULT_GATES);
    refine_config: LM settings (default :data:`INIT_REFINE`); do_refine: False stops
    after the closed form; cheirality_rounds: when the closed form fails the cheirality
    gate, drop every track with a non-positive depth and solve again, at most this many
    times (0 = off); the outcome's ``window`` is then the reduced window
    (``n_dropped_tracks``).  Refused when fewer than half the tracks would remain (the
    solution itself is then wrong, e.g. a wrong gyroscope bias, not a few tracks).
    Expected failures come back in the outcome's status.
    """
    if solver not in ("p2o", "o2o"):
        raise InputError("solver", "'p2o' or 'o2o'", repr(solver))
    for name, v in (("estimate_gyro", estimate_gyro), ("acc_bias", acc_bias), ("do_refine", do_refine)):
        check_bool(name, v)
    if refine_config is not None and not isinstance(refine_config, RefineConfig):
        raise InputError("refine_config", "None or a RefineConfig", describe(refine_config))
    check_int("cheirality_rounds", cheirality_rounds, minimum=0)
    t_start = time.perf_counter()
    window0 = window

    def solve(w):
        gyro = None
        bg = None
        if estimate_gyro:
            gyro = estimate_gyro_bias(w, acc_bias=acc_bias, gravity=gravity, gates=gates)
            bg = gyro.gyro_bias
        if solver == "p2o":
            seed = gyro.result if gyro is not None else solve_p2o(w, acc_bias=acc_bias, gravity=gravity, gates=gates)
        else:
            seed = solve_o2o(w, acc_bias=acc_bias, gravity=gravity, gyro_bias=bg, gates=gates)
        return gyro, seed

    gyro, seed = solve(window)
    rounds = 0
    while seed.status is Status.CHEIRALITY and rounds < cheirality_rounds:
        w2 = _drop_negative_tracks(window, seed)
        if w2 is None:
            break
        rounds += 1
        window = w2
        gyro, seed = solve(window)
    rr = None
    state = (seed.v0, seed.g0, seed.acc_bias, seed.gyro_bias)
    status, reason, ok, iters = str(seed.status), seed.reason, seed.ok, 0
    if seed.ok and do_refine:
        rr = _refine_pruning(window, seed, refine_config if refine_config is not None else INIT_REFINE)
        iters = rr.iterations
        state = (rr.v0, rr.g0, rr.acc_bias, rr.gyro_bias)
        ok, status, reason = rr.ok, str(rr.status), rr.reason  # rr.ok implies converged
    return InitOutcome(window=window, closed_form=seed, gyro=gyro, refine=rr, ok=bool(ok), status=status,
                       reason=reason, v0=np.asarray(state[0]), g0=np.asarray(state[1]),
                       acc_bias=np.asarray(state[2]), gyro_bias=np.asarray(state[3]), iterations=int(iters),
                       elapsed=time.perf_counter() - t_start,
                       n_dropped_tracks=int(np.unique(window0.obs.point_id).shape[0]
                                            - np.unique(window.obs.point_id).shape[0]), solver=solver)
