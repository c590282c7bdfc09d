"""Incremental visual-inertial odometry with iSAM2, continued from an initialisation.

:class:`VioSmoother` keeps a ``gtsam.IncrementalFixedLagSmoother`` (default,
``SmootherConfig.lag`` seconds or ``lag_keyframes`` keyframes) or a full
``gtsam.ISAM2`` (``lag=None``) over keyframe states X(k), V(k), B(k) (same keys
and world frame as :mod:`.build`) and landmarks L(j).  The parts: this module
(configuration, frame checks, IMU buffer, keyframe factors, the iSAM2 update,
gauge anchor, reset path), :mod:`.keyframes` (when a frame becomes a keyframe)
and :mod:`.landmarks` (tracks, held-back observations, triangulation and
admission of landmarks).

1. Start: from a :class:`RefineResult` -- either the whole refined window graph
   and values (``seed="graph"``), or priors on its newest keyframe from the
   refined marginals (``seed="priors"``) -- or from an explicit state
   (:meth:`VioSmoother.from_state`, e.g. a static initialisation).
2. IMU samples arrive with :meth:`add_imu`; frames with :meth:`add_frame`.
   Every frame is answered: a keyframe with the smoother's estimate, any other
   frame with the IMU prediction from the last keyframe.
3. Keyframe selection (:class:`~.keyframes.KeyframePolicy`, config section
   ``keyframes``): at least ``keyframes.min_dt`` after the last keyframe, and
   either ``keyframes.max_dt`` elapsed, the median rotation-compensated parallax
   of the features shared with the last keyframe above ``keyframes.parallax_deg``,
   or fewer than ``keyframes.track_ratio`` of them still tracked.
4. A keyframe adds a ``CombinedImuFactor`` from the last keyframe (the same
   second-order-consistent preintegration as :mod:`.build`), optional
   zero-velocity constraints while static (``zero_velocity_sigma``), and
   projection factors with a Cauchy loss for landmarks already in the graph.
5. Landmark management (:class:`~.landmarks.Landmarks`) -- how indeterminate
   systems are avoided: a new track is held back (not in the graph) until it has
   ``lm_min_obs`` observations over views at least ``lm_min_baseline`` apart, its
   midpoint triangulation from the current keyframe estimates has a ray parallax
   >= ``lm_min_parallax_deg`` and a condition <= ``lm_max_cond``, a positive
   depth in ``[lm_min_depth, lm_max_depth]`` in every view and a reprojection
   error below ``lm_max_reproj_px``; only then are the landmark and all its
   held-back observations added.  Observations of graph landmarks whose predicted
   reprojection error exceeds ``outlier_px`` are not added.  Tracks that leave
   view simply stop receiving factors; held-back tracks not seen for
   ``lm_horizon_kf`` x ``keyframes.max_dt`` are dropped.  If gtsam still reports
   an indeterminate system, the smoother is rebuilt from priors on the last good
   state (sigmas ``reset_sigmas``; counted in ``stats['resets']``) -- the ISAM2
   object is never updated after such an exception.  The same holds for the
   start: if iSAM2 refuses the refined window graph (``seed="graph"``), the
   smoother starts from the newest keyframe's priors instead and counts a reset.
   No gtsam exception reaches the caller; :meth:`VioSmoother.covariance` returns
   NaN matrices if the marginals cannot be computed.
6. Inputs are validated before any state changes: a malformed frame (times
   not after the previous frame, rolling-shutter times before the frame time
   or beyond the IMU, unknown cameras, a point twice in one camera, non-finite
   or grazing coordinates) raises InputError and leaves the smoother as it
   was.  A frame without observations is valid (IMU prediction; as a keyframe
   it adds only the IMU factor).
7. Rolling shutter: as in :mod:`.build`, each observation's ``body_P_sensor``
   includes the body motion from the frame start to its row time.
8. Fixed lag (flat cost and memory on long runs): keyframe states are stamped
   with their time (or index, for ``lag_keyframes``), a landmark with the
   keyframe of its newest factor (re-stamped when it gets another).  Every
   update marginalises -- does not drop -- the keyframes older than the lag
   and the landmarks whose newest factor is on one of them; their factors
   become a linear marginal factor on what stays.  Held-back observations
   from keyframes that left are dropped, tracks of marginalised landmarks are
   forgotten (a landmark seen again later starts a new track under the same
   key), and the IMU buffer keeps only samples from the newest keyframe on,
   so the smoother's own bookkeeping is bounded too (plus 22 floats per
   keyframe for :meth:`VioSmoother.keyframe_states`).  Batches
   (``marginalize_slack``; by default 0.2 with two or more cameras, 0 -- off --
   with one): keyframes older than the lag stay (re-stamped at
   the lag's horizon, as below) until the oldest is ``marginalize_slack`` x the
   lag past it, then all of them leave in one update.  An update that
   marginalises re-eliminates nearly the whole window (gtsam's constrained
   ordering moves the leaving variables to the leaves, and the anchor moves with
   them), one that does not only the part the new factors touch: on a rendered
   20 s stereo walk and a 15 s flight (752 x 480, 5 s lag) a slack of 0.2 cut
   the mean keyframe update about 2x with the same ATE
   (scripts/bench_vio_speed.py).  Live landmarks
   (``max_lag_factor``; by default 3 with one camera, 1 -- off -- with
   more): a keyframe older than the lag is kept while it holds a factor of a
   landmark still being observed (its newest factor within the lag), up to
   ``max_lag_factor`` x the lag; the window stays contiguous (the first
   keyframe kept keeps the newer ones).  gtsam marginalises by timestamp, so
   the kept keyframes' states, and the landmarks whose newest factor is on
   one of them, are re-stamped at the lag's horizon on every update (a
   landmark still leaves with the keyframe of its newest factor).  On
   monocular data this is what keeps a long track's first observations
   relinearisable instead of frozen in the marginal factor (measured:
   docs/long_runs.md).  Gauge: the marginal
   factor carries the start prior's position and yaw ever more weakly (VIO
   cannot observe them), which leaves the window's system badly conditioned
   (ever worse as the run goes on, until iSAM2 reports "indeterminate" systems);
   so the oldest keyframe in the window carries an anchor prior on its
   position and yaw at their current estimate (sigmas ``anchor_sigma``, m and
   rad; tilt ``anchor_tilt_sigma``, rad, left to gravity), moved to the
   next keyframe -- and removed from the graph, never marginalised -- when it
   leaves.  Cost of the lag: estimates older than the lag are no longer
   corrected (:meth:`VioSmoother.keyframe_states` returns them as they were
   when they left), and :meth:`VioSmoother.covariance` reflects the window
   and its anchor, not the position and yaw uncertainty accumulated since the
   start.  Measured trade-offs: docs/long_runs.md.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from .._checks import check_bool, check_int, describe, finite_scalar, float_array, int_array
from ..errors import InputError
from ..kinematics import ImuKinematics
from ..types import MAX_NORMALIZED_COORD, ImuData, Rig, Window
from ..graph.build import (ImuNoiseModel, check_landmark_ids, check_noise_usable, make_preintegration_params,
                           preintegrate, projection_noises)
from ..graph.export import export_for_smoother
from ..graph.refine import GTSAM_ERRORS, RefineResult, gtsam_reason
from ..states import StateTrajectory
from .keyframes import KeyframeConfig, KeyframePolicy
from .landmarks import Landmarks

__all__ = ["SmootherConfig", "KeyframeConfig", "FrameEstimate", "VioSmoother", "check_frame", "MONO_MAX_LAG_FACTOR",
           "MULTI_CAMERA_MARGINALIZE_SLACK"]

_log = logging.getLogger(__name__)

#: ``SmootherConfig.max_lag_factor`` left None, one camera: keyframes with live landmarks stay up to 3x the lag.
#: Monocular depth is only known through parallax, and a long track's first observations frozen in the marginal
#: factor cost embedded V1_01 ~40 % of its online accuracy; stereo lost nothing to the plain lag and would pay
#: ~2x per update for the longer window (docs/long_runs.md).
MONO_MAX_LAG_FACTOR = 3.0

#: ``SmootherConfig.marginalize_slack`` left None, two or more cameras: keyframes leave in batches once the oldest is
#: 0.2 x the lag past it.  On a rendered 20 s stereo walk and a 15 s flight it halved the mean keyframe update with
#: the same ATE; with one camera the live window (:data:`MONO_MAX_LAG_FACTOR`) keeps the oldest keyframes anyway,
#: and the monocular stream of tests/vio/test_live_window.py lost accuracy with it, so it stays 0 there.
MULTI_CAMERA_MARGINALIZE_SLACK = 0.2


@dataclass(frozen=True)
class SmootherConfig:
    """Options of :class:`VioSmoother` (units: s, px, deg, m; the module docstring says where each acts).

    keyframes: the keyframe rules (:class:`KeyframeConfig`).  lm_*: landmark admission
    (:mod:`.landmarks`): lm_min_obs observations over views lm_min_baseline (m) apart, parallax
    lm_min_parallax_deg, condition of the triangulation's normal matrix <= lm_max_cond, depth in
    [lm_min_depth, lm_max_depth], reprojection <= lm_max_reproj_px; held-back tracks unseen for
    lm_horizon_kf x keyframes.max_dt are dropped.  outlier_px: gate on graph landmarks' observations.
    lag: the fixed-lag window, s: keyframes older than ``lag`` behind the newest one are marginalised
    (>= lm_min_obs x keyframes.max_dt).  lag_keyframes: the window as a number of keyframes instead (lag
    must then be None).  max_lag_factor (>= 1; fixed lag only): a keyframe older than the lag stays while it
    holds a factor of a landmark still being observed (newest factor within the lag), up to max_lag_factor x
    the lag (in the window's unit: s, or keyframe indices); 1: every keyframe leaves at the lag; None:
    :data:`MONO_MAX_LAG_FACTOR` for a one-camera rig, 1 for more (measured: docs/long_runs.md).
    marginalize_slack (>= 0, a fraction of the lag; fixed lag only): keyframes leave in batches -- none while
    the oldest is within lag x (1 + marginalize_slack), then every one older than the lag at once; 0: one
    update after another marginalises; None: :data:`MULTI_CAMERA_MARGINALIZE_SLACK` for a rig of two or more
    cameras, 0 for one (:meth:`slack_fraction`).  lag and
    lag_keyframes both None: full iSAM2, which keeps every keyframe and landmark (cost and memory grow with
    the run; see docs/long_runs.md).  anchor_sigma (m for position, rad for yaw) and
    anchor_tilt_sigma (rad): the fixed-lag gauge anchor on the oldest window keyframe.  reset_sigmas:
    the priors of the reset path on the last good state -- rotation (rad), position (m), velocity
    (m/s), accelerometer bias (m/s^2), gyroscope bias (rad/s).
    """

    imu: ImuNoiseModel = field(default_factory=ImuNoiseModel)
    pixel_sigma: float = 1.0
    cauchy_k: float | None = 2.0
    seed: str = "graph"
    prior_inflate: float = 1.0
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    lm_min_obs: int = 3
    lm_min_parallax_deg: float = 1.0
    lm_max_reproj_px: float = 3.0
    lm_min_depth: float = 0.2
    lm_max_depth: float = 60.0
    lm_min_baseline: float = 1e-3
    lm_max_cond: float = 1e8
    lm_horizon_kf: float = 4.0
    outlier_px: float = 15.0
    relinearize_threshold: float = 0.1
    relinearize_skip: int = 10
    extra_updates: int = 1
    zero_velocity_sigma: float = 0.01
    default_focal: float = 460.0
    lag: float | None = 5.0
    lag_keyframes: int | None = None
    max_lag_factor: float | None = None
    marginalize_slack: float | None = None
    anchor_sigma: float = 0.1
    anchor_tilt_sigma: float = 10.0
    reset_sigmas: tuple[float, float, float, float, float] = (0.01, 0.05, 0.1, 0.1, 0.01)

    @property
    def fixed_lag(self) -> bool:
        """True for the fixed-lag smoother (``lag`` or ``lag_keyframes`` set), False for full iSAM2."""
        return self.lag is not None or self.lag_keyframes is not None

    def __post_init__(self):
        if self.seed not in ("graph", "priors"):
            raise InputError("smoother.seed", "'graph' or 'priors'", repr(self.seed))
        if not isinstance(self.keyframes, KeyframeConfig):
            raise InputError("smoother.keyframes", "a KeyframeConfig", describe(self.keyframes))
        for name in ("pixel_sigma", "prior_inflate", "lm_min_parallax_deg", "lm_max_reproj_px", "lm_min_depth",
                     "lm_max_depth", "lm_min_baseline", "lm_horizon_kf", "outlier_px", "relinearize_threshold",
                     "zero_velocity_sigma", "default_focal", "anchor_sigma", "anchor_tilt_sigma"):
            finite_scalar(f"smoother.{name}", getattr(self, name), positive=True)
        if finite_scalar("smoother.lm_max_cond", self.lm_max_cond, positive=True) < 1:
            raise InputError("smoother.lm_max_cond", "a condition number >= 1", repr(self.lm_max_cond))
        finite_scalar("smoother.cauchy_k", self.cauchy_k, positive=True, allow_none=True)
        for name in ("lm_min_obs", "relinearize_skip", "extra_updates"):
            v = getattr(self, name)
            low = 2 if name == "lm_min_obs" else 0
            check_int(f"smoother.{name}", v, minimum=low, expected=f"an integer >= {low}")
        if self.lm_max_depth <= self.lm_min_depth:
            raise InputError("smoother.lm_max_depth", f"> lm_min_depth = {self.lm_min_depth}", repr(self.lm_max_depth))
        sig = self.reset_sigmas
        if not isinstance(sig, (tuple, list, np.ndarray)) or len(sig) != 5:
            raise InputError("smoother.reset_sigmas", "5 standard deviations (rotation rad, position m, velocity "
                             "m/s, acc bias m/s^2, gyro bias rad/s)", describe(sig))
        object.__setattr__(self, "reset_sigmas", tuple(
            finite_scalar(f"smoother.reset_sigmas[{i}]", s, positive=True) for i, s in enumerate(sig)))
        check_noise_usable("smoother.imu", self.imu)
        # the window must hold a held-back track's lm_min_obs keyframes
        finite_scalar("smoother.lag", self.lag, positive=True, allow_none=True)
        min_lag = self.lm_min_obs * self.keyframes.max_dt
        if self.lag is not None and self.lag < min_lag:
            raise InputError("smoother.lag", f"None (full iSAM2) or >= lm_min_obs x keyframes.max_dt = {min_lag:g} s",
                             repr(self.lag))
        check_int("smoother.lag_keyframes", self.lag_keyframes, minimum=self.lm_min_obs + 1, allow_none=True,
                  expected=f"None or an integer >= lm_min_obs + 1 = {self.lm_min_obs + 1}")
        if self.lag is not None and self.lag_keyframes is not None:
            raise InputError("smoother.lag_keyframes", "None when smoother.lag is set (the window is measured in "
                             "seconds or in keyframes, not both)", repr(self.lag_keyframes))
        finite_scalar("smoother.marginalize_slack", self.marginalize_slack, nonneg=True, allow_none=True)
        f = finite_scalar("smoother.max_lag_factor", self.max_lag_factor, positive=True, allow_none=True)
        if f is not None and f < 1:
            raise InputError("smoother.max_lag_factor", "None or a factor >= 1 (1: keyframes leave at the lag)",
                             repr(self.max_lag_factor))

    def window_factor(self, n_cameras: int) -> float:
        """The max_lag_factor in force for a rig of ``n_cameras`` (None resolved: docs of the field)."""
        if self.max_lag_factor is not None:
            return float(self.max_lag_factor)
        return MONO_MAX_LAG_FACTOR if n_cameras == 1 else 1.0

    def slack_fraction(self, n_cameras: int) -> float:
        """The marginalize_slack in force for a rig of ``n_cameras`` (None resolved: docs of the field)."""
        if self.marginalize_slack is not None:
            return float(self.marginalize_slack)
        return MULTI_CAMERA_MARGINALIZE_SLACK if n_cameras > 1 else 0.0


def check_frame(rig: Rig, t, cam, point_id, xy, t_obs=None, prefix: str = ""):
    """Validated (t, cam, point_id, xy, t_obs) of one frame against ``rig``.

    t: finite frame (first-row) time, s; cam (n,) indices into the rig;
    point_id (n,) in [0, 2^56) (landmark keys L(id)), each point at most once per camera; xy (n, 2) finite
    normalized coordinates within +-MAX_NORMALIZED_COORD; t_obs (n,) >= t
    (defaults to t).  ``prefix`` is put before the field names ("frame.").
    """
    t = finite_scalar(f"{prefix}t", t)
    sizes: dict = {}
    cam = int_array(f"{prefix}cam", cam, ("n",), sizes)
    pid = int_array(f"{prefix}point_id", point_id, ("n",), sizes)
    xy = float_array(f"{prefix}xy", xy, ("n", 2), sizes)
    if t_obs is None:
        t_obs = np.full(cam.shape[0], t)
    else:
        t_obs = float_array(f"{prefix}t_obs", t_obs, ("n",), sizes)
    if cam.size and np.any((cam < 0) | (cam >= len(rig))):
        i = int(np.argmax((cam < 0) | (cam >= len(rig))))
        raise InputError(f"{prefix}cam", f"camera indices in [0, {len(rig) - 1}] (rig has {len(rig)})",
                         f"{int(cam[i])} at index {i}")
    check_landmark_ids(f"{prefix}point_id", pid)
    if xy.size and np.abs(xy).max() > MAX_NORMALIZED_COORD:
        i = int(np.argmax(np.abs(xy).max(axis=1)))
        raise InputError(f"{prefix}xy", f"normalized coordinates within +-{MAX_NORMALIZED_COORD:g}",
                         f"{xy[i].tolist()} at index {i}")
    if t_obs.size and t_obs.min() < t - 1e-12:
        i = int(np.argmin(t_obs))
        raise InputError(f"{prefix}t_obs", f"observation times >= the frame time {t!r}",
                         f"{float(t_obs[i])!r} at index {i}")
    if cam.size > 1:
        key = np.lexsort((pid, cam))
        same = (np.diff(cam[key]) == 0) & (np.diff(pid[key]) == 0)
        if np.any(same):
            i = int(key[np.argmax(same) + 1])
            raise InputError(f"{prefix}point_id", "each point at most once per camera in a frame",
                             f"point {int(pid[i])} twice in camera {int(cam[i])} (index {i})")
    return t, cam, pid, xy, t_obs


@dataclass(frozen=True, eq=False)
class FrameEstimate:
    """State at a frame time t: R_wb (3, 3), p_w (3,), v_w (3,) in the world, biases
    (gtsam sign), whether the frame became a keyframe, wall time of the update (s)."""

    t: float
    R_wb: np.ndarray
    p_w: np.ndarray
    v_w: np.ndarray
    acc_bias: np.ndarray
    gyro_bias: np.ndarray
    keyframe: bool
    update_time: float
    n_landmarks: int
    n_observations: int


class _ImuBuffer:
    """IMU samples in time order: numpy storage, amortised O(1) append at the end and trim at the front."""

    def __init__(self):
        self._t = np.empty(0)
        self._w = np.empty((0, 3))
        self._a = np.empty((0, 3))
        self._i0 = 0  # live samples are [_i0, _n)
        self._n = 0

    def __len__(self) -> int:
        return self._n - self._i0

    @property
    def t(self) -> np.ndarray:
        return self._t[self._i0:self._n]

    @property
    def last(self) -> float | None:
        return float(self._t[self._n - 1]) if self._n > self._i0 else None

    def extend(self, t: np.ndarray, w: np.ndarray, a: np.ndarray) -> None:
        m = t.shape[0]
        if self._n + m > self._t.shape[0]:
            live = len(self)
            cap = max(2 * (live + m), 1024)
            for name, shape in (("_t", (cap,)), ("_w", (cap, 3)), ("_a", (cap, 3))):
                new = np.empty(shape)
                new[:live] = getattr(self, name)[self._i0:self._n]
                setattr(self, name, new)
            self._i0, self._n = 0, live
        self._t[self._n:self._n + m] = t
        self._w[self._n:self._n + m] = w
        self._a[self._n:self._n + m] = a
        self._n += m

    def drop_front(self, i: int) -> None:
        """Forget the ``i`` oldest samples."""
        self._i0 += max(0, min(int(i), len(self)))

    def data(self, i0: int, i1: int) -> ImuData:
        """Samples i0..i1-1 (indices into :attr:`t`) as a copy."""
        a, b = self._i0 + i0, self._i0 + i1
        return ImuData(self._t[a:b].copy(), self._w[a:b].copy(), self._a[a:b].copy())


class _KeyframeLog:
    """One row per keyframe index k: time, R_wb, p_w, v_w, biases (22 floats); grows by doubling."""

    def __init__(self):
        self._rows = np.full((256, 22), np.nan)

    def put(self, k: int, t: float, pose: gtsam.Pose3, vel, bias: gtsam.imuBias.ConstantBias) -> None:
        if k >= self._rows.shape[0]:
            rows = np.full((max(2 * self._rows.shape[0], k + 1), 22), np.nan)
            rows[:self._rows.shape[0]] = self._rows
            self._rows = rows
        self._rows[k] = np.concatenate([[t], pose.rotation().matrix().ravel(), np.asarray(pose.translation()),
                                        np.asarray(vel), np.asarray(bias.accelerometer()),
                                        np.asarray(bias.gyroscope())])

    def trajectory(self) -> StateTrajectory:
        r = self._rows[np.isfinite(self._rows[:, 0])]
        if not r.shape[0]:
            return StateTrajectory.empty()
        return StateTrajectory(r[:, 0], r[:, 1:10].reshape(-1, 3, 3), r[:, 10:13], r[:, 13:16], r[:, 16:19],
                               r[:, 19:22])


class VioSmoother:
    """Keyframe-based VIO on iSAM2 or its fixed-lag variant (see module doc)."""

    def __init__(self, rig: Rig, config: SmootherConfig = SmootherConfig(), gravity: float = 9.81):
        if not isinstance(rig, Rig):
            raise InputError("rig", "a Rig", type(rig).__name__)
        if not isinstance(config, SmootherConfig):
            raise InputError("config", "a SmootherConfig", type(config).__name__)
        self.rig = rig
        self.config = config
        self.gravity = finite_scalar("gravity", gravity, positive=True)
        self.params = make_preintegration_params(config.imu, self.gravity)
        self._T_ic = [gtsam.Pose3(c.T_imu_cam) for c in rig.cameras]
        self._focal = [c.focal_or(config.default_focal) for c in rig.cameras]
        self._noise = projection_noises(rig, config.pixel_sigma, config.cauchy_k, config.default_focal)
        self._cal = gtsam.Cal3_S2(1.0, 1.0, 0.0, 0.0, 0.0)
        self._imu_buf = _ImuBuffer()
        self._keyframes = KeyframePolicy(config.keyframes, rig.R_imu_cam[0])
        self._landmarks = Landmarks(config, self._focal, config.fixed_lag)
        # keyframe index -> time: the keyframes in the window (every keyframe since the last reset for full iSAM2)
        self._kf_t: dict[int, float] = {}
        self._t_kf = None  # time of the newest keyframe
        # fixed lag: the smoother's lag in its stamp unit (s, or keyframe indices), the last estimate of every
        # keyframe
        self._lag = None if not config.fixed_lag else (
            float(config.lag) if config.lag is not None else float(config.lag_keyframes - 1))
        # the longest a keyframe holding a live landmark may stay, same unit
        self._max_lag = None if self._lag is None else self._lag * config.window_factor(len(rig))
        self._slack = 0.0 if self._lag is None else self._lag * config.slack_fraction(len(rig))
        self._log = _KeyframeLog()
        self._anchor = None  # (keyframe, factor index) of the gauge anchor
        self.stats = {"frames": 0, "keyframes": 0, "landmarks_added": 0, "observations_rejected": 0,
                      "resets": 0, "updates": 0, "keyframes_marginalized": 0, "landmarks_marginalized": 0,
                      "window_keyframes": 0}  # summed over the keyframe updates: / keyframes = the mean window
        self._isam = None

    # ------------------------------------------------------------------ the smoother

    def _new_isam(self):
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(self.config.relinearize_threshold)
        p.relinearizeSkip = self.config.relinearize_skip
        if self._lag is None:
            return gtsam.ISAM2(p)
        p.findUnusedFactorSlots = True  # marginalised factors' slots are reused: the factor list stays bounded
        return gtsam.IncrementalFixedLagSmoother(self._lag, p)

    def _stamp(self, k: int) -> float:
        """The fixed-lag smoother's timestamp of keyframe k (its time, or its index for ``lag_keyframes``)."""
        return float(k) if self.config.lag_keyframes is not None else self._kf_t[k]

    def _update(self, graph, values, stamps: dict, remove=()) -> None:
        if self._lag is None:
            self._isam.update(graph, values)
        else:
            self._isam.update(graph, values, stamps, list(remove))

    def _anchor_factor(self, k: int):
        """Gauge anchor: position and yaw of keyframe k held at their current estimate (tilt left free)."""
        c = self.config
        pose = self._isam.calculateEstimatePose3(X(k))
        R = pose.rotation().matrix()
        info = np.zeros((6, 6))
        info[:3, :3] = R.T @ np.diag([1 / c.anchor_tilt_sigma ** 2] * 2 + [1 / c.anchor_sigma ** 2]) @ R
        info[3:, 3:] = np.eye(3) / c.anchor_sigma ** 2
        return gtsam.PriorFactorPose3(X(k), pose, gtsam.noiseModel.Gaussian.Information(info))

    def _log_keyframes(self, ks) -> None:
        for k in ks:
            self._log.put(k, self._kf_t[k], self._isam.calculateEstimatePose3(X(k)),
                          self._isam.calculateEstimateVector(V(k)), self._isam.calculateEstimateConstantBias(B(k)))

    def _leaving(self, k_new: int) -> tuple[list, list]:
        """(keyframes that the update stamped with keyframe ``k_new`` marginalises, keyframes older than the lag
        that it keeps), both oldest first.  A keyframe older than the lag is kept while it holds a factor of a
        landmark whose newest factor is within the lag, up to ``max_lag_factor`` x the lag; the window stays
        contiguous (the first kept keyframe keeps all newer ones).  While the oldest keyframe is within the lag plus
        ``marginalize_slack`` x the lag, every keyframe is kept (batched marginalisation)."""
        if self._lag is None:
            return [], []
        now = self._stamp(k_new)
        horizon, hard = now - self._lag, now - self._max_lag
        gone, kept = [], []
        # batched marginalisation: nothing leaves while the oldest keyframe is within the lag plus the slack
        hold = self._stamp(next(iter(self._kf_t))) >= horizon - self._slack
        for k in self._kf_t:  # insertion order = time order
            s = self._stamp(k)
            if k == k_new or s >= horizon:
                break
            if kept or hold or (s >= hard and self._holds_live_landmark(k, horizon)):
                kept.append(k)
            else:
                gone.append(k)
        return gone, kept

    def _holds_live_landmark(self, k: int, horizon: float) -> bool:
        """Whether keyframe k has a factor of a graph landmark whose newest factor is stamped >= horizon."""
        for p in self._landmarks.on_keyframe(k):
            kk = self._landmarks.last_keyframe(p)
            if kk is not None and kk in self._kf_t and self._stamp(kk) >= horizon:
                return True
        return False

    def _keep(self, stamps: dict, kept: list, k_new: int) -> None:
        """Re-stamp the states of the ``kept`` keyframes, and the landmarks whose newest factor is on one of them,
        at the lag's horizon so that gtsam keeps them."""
        if not kept:
            return
        s = self._stamp(k_new) - self._lag + 1e-6
        for k in kept:
            stamps[X(k)] = stamps[V(k)] = stamps[B(k)] = s
            for p in self._landmarks.newest_on(k):
                stamps[L(p)] = s

    # ------------------------------------------------------------------ starting

    @classmethod
    def from_state(cls, rig: Rig, t: float, R_wb, p_w, v_w, acc_bias, gyro_bias, *,
                   sigmas=(0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.1, 0.2, 0.02),
                   config: SmootherConfig = SmootherConfig(), gravity: float = 9.81,
                   imu: ImuData | None = None) -> "VioSmoother":
        """Start from an explicit state with Gaussian priors.

        sigmas: (tilt, tilt, yaw [rad], position x3 [m], velocity [m/s],
        acc bias [m/s^2], gyro bias [rad/s]).
        """
        sm = cls(rig, config, gravity)
        t = finite_scalar("t", t)
        R = float_array("R_wb", R_wb, (3, 3))
        err = float(np.abs(R.T @ R - np.eye(3)).max())
        if err > 1e-6 or np.linalg.det(R) <= 0:
            raise InputError("R_wb", "a rotation matrix (orthonormal within 1e-6, det +1)",
                             f"|R^T R - I| = {err:.2e}, det = {np.linalg.det(R):.4f}")
        pose = gtsam.Pose3(gtsam.Rot3(R), float_array("p_w", p_w, (3,)))
        vel = float_array("v_w", v_w, (3,))
        bias = gtsam.imuBias.ConstantBias(float_array("acc_bias", acc_bias, (3,)),
                                          float_array("gyro_bias", gyro_bias, (3,)))
        if isinstance(sigmas, (str, bytes)) or np.ndim(sigmas) != 1 or len(sigmas) != 9:
            raise InputError("sigmas", "9 standard deviations (tilt, tilt, yaw, position x3, velocity, acc bias, "
                             "gyro bias)", describe(sigmas))
        if imu is not None and not isinstance(imu, ImuData):
            raise InputError("imu", "None or an ImuData", describe(imu))
        s = [finite_scalar(f"sigmas[{i}]", x, positive=True) for i, x in enumerate(sigmas)]
        info_w = np.diag([1 / s[0] ** 2, 1 / s[1] ** 2, 1 / s[2] ** 2])
        info = np.zeros((6, 6))
        info[:3, :3] = R.T @ info_w @ R
        info[3:, 3:] = np.diag([1 / s[3] ** 2, 1 / s[4] ** 2, 1 / s[5] ** 2])
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.PriorFactorPose3(X(0), pose, gtsam.noiseModel.Gaussian.Information(info)))
        g.add(gtsam.PriorFactorVector(V(0), vel, gtsam.noiseModel.Isotropic.Sigma(3, s[6])))
        g.add(gtsam.PriorFactorConstantBias(B(0), bias, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([s[7]] * 3 + [s[8]] * 3))))
        v = gtsam.Values()
        v.insert(X(0), pose)
        v.insert(V(0), vel)
        v.insert(B(0), bias)
        sm._start(g, v, [t])
        if imu is not None:
            sm.add_imu(imu.t, imu.gyro, imu.acc)
        return sm

    @classmethod
    def from_refine(cls, result: RefineResult, window, config: SmootherConfig = SmootherConfig()) -> "VioSmoother":
        """Continue after a refined initialisation window (seed mode from ``config.seed``).

        The IMU of ``window`` is loaded; frames after the window's last
        keyframe can be added at once.
        """
        if not isinstance(result, RefineResult):
            raise InputError("result", "a RefineResult", type(result).__name__)
        if not result.ok:
            raise InputError("result", "a successful refinement (ok=True)", f"{result.status}: {result.reason}")
        if not isinstance(window, Window):
            raise InputError("window", "the Window that was refined", describe(window))
        wg = result.window_graph
        if abs(float(window.t0) - result.t0) > 1e-9 or len(window.obs) != wg.obs_mask.shape[0] \
                or window.t_end < float(wg.keyframe_times[-1]) - 1e-9:
            raise InputError("window", f"the Window that was refined (t0 {result.t0!r}, "
                             f"{wg.obs_mask.shape[0]} observations)",
                             f"t0 {float(window.t0)!r}, {len(window.obs)} observations")
        sm = cls(window.rig, config, result.window_graph.gravity)
        kf_times = [float(t) for t in wg.keyframe_times]
        if config.seed == "graph":
            graph = gtsam.NonlinearFactorGraph(result.graph)
            values = gtsam.Values(result.values)
            # the window's landmarks with the keyframe of their newest factor; the newest keyframe's camera-0
            # features for the keyframe rules
            newest = len(kf_times) - 1
            landmarks: dict[int, int] = {}
            on_keyframes: dict[int, set] = {}
            features: dict = {}
            obs = window.obs
            for n in np.flatnonzero(wg.obs_mask):
                pid = int(obs.point_id[n])
                k = int(wg.obs_keyframe[n])
                landmarks[pid] = max(landmarks.get(pid, -1), k)
                on_keyframes.setdefault(pid, set()).add(k)
                if k == newest and int(obs.cam[n]) == 0:
                    features[pid] = obs.xy[n].copy()
            try:
                sm._start(graph, values, kf_times, landmarks, features, on_keyframes)
            except GTSAM_ERRORS:
                # iSAM2 refused the window graph (a weak landmark LM's damping had carried): start from the
                # newest keyframe's priors instead -- the documented reset, counted as one
                sm._start(*_priors_start(result, config))
                sm.stats["resets"] += 1
        else:
            sm._start(*_priors_start(result, config))
        sm.add_imu(window.imu.t, window.imu.gyro, window.imu.acc)
        return sm

    def _start(self, graph, values, kf_times, landmarks: dict | None = None, features: dict | None = None,
               on_keyframes: dict | None = None):
        """A new iSAM2 from ``graph`` and ``values`` over keyframes 0.. with times ``kf_times``; landmarks: point
        id -> keyframe of its newest factor for the landmarks of ``graph``; features: the newest keyframe's
        camera-0 observations (point id -> xy); on_keyframes: point id -> the keyframes of its factors."""
        landmarks = landmarks or {}
        self._isam = self._new_isam()
        self._anchor = None
        self._kf_t = {k: float(t) for k, t in enumerate(kf_times)}
        self._log = _KeyframeLog()
        self._t_kf = float(kf_times[-1])
        self._k = len(kf_times) - 1
        self._landmarks = Landmarks(self.config, self._focal, self.config.fixed_lag)
        on = on_keyframes or {}
        for pid, k in landmarks.items():
            self._landmarks.add_graph_landmark(pid, k, on.get(pid, ()))
        stamps = {}
        gone, kept = self._leaving(self._k)
        if self._lag is not None:
            for k in self._kf_t:
                stamps[X(k)] = stamps[V(k)] = stamps[B(k)] = self._stamp(k)
            for pid, k in landmarks.items():
                stamps[L(pid)] = self._stamp(k)
            self._keep(stamps, kept, self._k)
            for key in values.keys():
                stamps.setdefault(key, self._stamp(self._k))
        self._update(graph, values, stamps)
        self._last_t = float(kf_times[-1])
        for k in gone:  # a window longer than the lag: its oldest keyframes are already marginalised
            self._log.put(k, self._kf_t[k], values.atPose3(X(k)), values.atVector(V(k)),
                          values.atConstantBias(B(k)))
        for k in gone:
            del self._kf_t[k]
        self._landmarks.leave(gone)
        self._read_latest()
        if self._lag is not None:
            self._log_keyframes(self._kf_t)
        self._keyframes.remember(dict(features or {}))

    # ------------------------------------------------------------------ inputs

    def add_imu(self, t, gyro, acc) -> None:
        """Append IMU samples (times strictly after the last one are kept)."""
        t = np.atleast_1d(float_array("imu.t", np.atleast_1d(t), (None,)))
        gyro = float_array("imu.gyro", np.atleast_2d(gyro), (t.shape[0], 3))
        acc = float_array("imu.acc", np.atleast_2d(acc), (t.shape[0], 3))
        last = self._imu_buf.last
        keep = t > (last if last is not None else -np.inf)
        if np.any(np.diff(t[keep]) <= 0):
            raise InputError("imu.t", "strictly increasing times", "non-increasing samples")
        self._imu_buf.extend(t[keep], gyro[keep], acc[keep])

    def _imu(self, t_a: float, t_b: float) -> ImuData:
        ts = self._imu_buf.t
        if ts.size < 2 or ts[0] > t_a + 1e-9 or ts[-1] < t_b - 1e-9:
            raise InputError("imu", f"samples covering [{t_a!r}, {t_b!r}] (call add_imu first)",
                             f"[{ts[0] if ts.size else None}, {ts[-1] if ts.size else None}]")
        i0 = max(int(np.searchsorted(ts, t_a, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(ts, t_b, side="left")) + 1, ts.size)
        i1 = max(i1, i0 + 2)
        return self._imu_buf.data(i0, i1)

    def _trim_imu(self):
        """Forget the samples before the newest keyframe (two are kept before it)."""
        i = int(np.searchsorted(self._imu_buf.t, self._t_kf, side="right")) - 2
        if i > 0:
            self._imu_buf.drop_front(i)

    # ------------------------------------------------------------------ state

    def _read_latest(self):
        k = self._k
        self._pose = self._isam.calculateEstimatePose3(X(k))
        self._vel = np.asarray(self._isam.calculateEstimateVector(V(k)))
        self._bias = self._isam.calculateEstimateConstantBias(B(k))

    def predict(self, t: float) -> gtsam.NavState:
        """IMU prediction of the state at time t from the last keyframe."""
        t = finite_scalar("t", t)
        t_k = self._t_kf
        ns = gtsam.NavState(self._pose, self._vel)
        if t <= t_k:
            return ns
        pim = preintegrate(self._imu(t_k, t), t_k, t, self.params, self._bias)
        return pim.predict(ns, self._bias)

    def estimate(self) -> FrameEstimate:
        """The latest keyframe's state."""
        return self._frame_estimate(self._t_kf, gtsam.NavState(self._pose, self._vel), True, 0.0, 0)

    def keyframe_states(self) -> StateTrajectory:
        """Smoothed states of every keyframe so far (world frame of the smoother, times s).

        Keyframes before the last reset (if any) are not included.  Fixed lag:
        those in the window as currently smoothed, the marginalised ones with
        their estimate from just before they left the window (22 floats kept
        per keyframe).
        """
        if self._lag is not None:
            self._log_keyframes(self._kf_t)
            return self._log.trajectory()
        vals = self._isam.calculateEstimate()
        ks = [k for k in self._kf_t if vals.exists(X(k))]
        R = np.array([vals.atPose3(X(k)).rotation().matrix() for k in ks])
        p = np.array([vals.atPose3(X(k)).translation() for k in ks])
        v = np.array([vals.atVector(V(k)) for k in ks])
        b = [vals.atConstantBias(B(k)) for k in ks]
        if not ks:
            return StateTrajectory.empty()
        return StateTrajectory(np.array([self._kf_t[k] for k in ks]), R, p, v,
                               np.array([x.accelerometer() for x in b]), np.array([x.gyroscope() for x in b]))

    @property
    def _kf_times(self) -> list:
        """Times of the keyframes the smoother holds, oldest first (s)."""
        return list(self._kf_t.values())

    def n_variables(self) -> int:
        """Number of variables (poses, velocities, biases, landmarks) currently in the smoother."""
        return int(self._isam.calculateEstimate().size())

    def landmark_estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """(point ids (n,), positions (n, 3) in the world, m) of the landmarks now in the smoother."""
        vals = self._isam.calculateEstimate()
        ids = np.array([p for p, tr in self._landmarks.tracks.items() if tr.in_graph and vals.exists(L(p))], np.int64)
        return ids, np.array([vals.atPoint3(L(int(p))) for p in ids]).reshape(-1, 3)

    def covariance(self) -> dict:
        """Marginal covariances of the latest keyframe: pose (6x6), velocity (3x3), bias (6x6).

        NaN matrices if iSAM2 cannot compute them (never a gtsam exception).
        """
        k = self._k
        try:
            return {"pose": self._isam.marginalCovariance(X(k)), "velocity": self._isam.marginalCovariance(V(k)),
                    "bias": self._isam.marginalCovariance(B(k))}
        except GTSAM_ERRORS:
            return {"pose": np.full((6, 6), np.nan), "velocity": np.full((3, 3), np.nan),
                    "bias": np.full((6, 6), np.nan)}

    def _frame_estimate(self, t, ns, kf, dt, n_obs):
        pose = ns.pose()
        return FrameEstimate(t=float(t), R_wb=pose.rotation().matrix(), p_w=np.asarray(pose.translation()),
                             v_w=np.asarray(ns.velocity()), acc_bias=np.asarray(self._bias.accelerometer()),
                             gyro_bias=np.asarray(self._bias.gyroscope()), keyframe=kf, update_time=dt,
                             n_landmarks=self._landmarks.n_in_graph, n_observations=n_obs)

    # ------------------------------------------------------------------ frames

    def add_frame(self, t: float, cam, point_id, xy, t_obs=None, zero_velocity: bool = False) -> FrameEstimate:
        """Process one frame (all cameras): start time t, observations cam (n,), point_id (n,),
        xy (n, 2) normalized, optional per-observation times t_obs (rolling shutter).

        zero_velocity: the platform is known to be at rest (adds V = 0 and no
        motion since the last keyframe if this frame becomes one).
        """
        t0 = time.perf_counter()
        t, cam, pid, xy, t_obs = check_frame(self.rig, t, cam, point_id, xy, t_obs)
        zero_velocity = check_bool("zero_velocity", zero_velocity)
        if t <= self._last_t:
            raise InputError("t", f"a frame time after the last frame {self._last_t!r}", repr(t))
        t_need = max(t, float(t_obs.max())) if t_obs.size else t
        last = self._imu_buf.last
        if last is None or last < t_need - 1e-9:
            raise InputError("imu", f"samples up to the frame's last observation time {t_need!r} (call add_imu "
                             "first)", f"samples up to {last!r}")
        ns = self.predict(t)
        self.stats["frames"] += 1
        self._last_t = t
        if not self._is_keyframe(t, cam, pid, xy, ns, zero_velocity):
            return self._frame_estimate(t, ns, False, time.perf_counter() - t0, int(cam.shape[0]))
        self._add_keyframe(t, cam, pid, xy, t_obs, ns, zero_velocity)
        est = self._frame_estimate(t, gtsam.NavState(self._pose, self._vel), True, time.perf_counter() - t0,
                                   int(cam.shape[0]))
        return est

    def _is_keyframe(self, t, cam, pid, xy, ns, zero_velocity) -> bool:
        kf_R_b = self._pose.rotation().matrix().T @ ns.pose().rotation().matrix()   # b_kf <- b_now
        return self._keyframes.decide(t - self._t_kf, cam, pid, xy, kf_R_b, zero_velocity)

    def _sensor_poses(self, t, t_obs, cam, ns):
        """body_P_sensor per observation (rolling-shutter offsets from the IMU)."""
        out = [self._T_ic[int(c)] for c in cam]
        late = np.flatnonzero(t_obs > t + 1e-12)
        if late.size == 0:
            return out
        t_end = float(t_obs.max())
        kin = ImuKinematics(self._imu(t, t_end), t, t_end, gyro_bias=np.asarray(self._bias.gyroscope()))
        R_wb = ns.pose().rotation().matrix()
        v_b = R_wb.T @ np.asarray(ns.velocity())
        g_b = R_wb.T @ np.array([0.0, 0.0, -self.gravity])
        terms = kin.at(t_obs[late])
        ba = np.asarray(self._bias.accelerometer())
        d = terms.dt
        p_rel = d[:, None] * v_b + 0.5 * (d * d)[:, None] * g_b + terms.S - terms.B @ ba
        for j, n in enumerate(late):
            out[n] = gtsam.Pose3(gtsam.Rot3(terms.R[j]), p_rel[j]).compose(self._T_ic[int(cam[n])])
        return out

    def _motion_factors(self, k_prev: int, k: int, t_prev: float, t: float, ns, zero_velocity: bool):
        """(graph, values) of the new keyframe k: the IMU factor from k_prev, the zero-velocity constraints when
        at rest, and the predicted state ``ns`` as the initial values."""
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        pim = preintegrate(self._imu(t_prev, t), t_prev, t, self.params, self._bias)
        graph.add(gtsam.CombinedImuFactor(X(k_prev), V(k_prev), X(k), V(k), B(k_prev), B(k), pim))
        values.insert(X(k), ns.pose())
        values.insert(V(k), np.asarray(ns.velocity()))
        values.insert(B(k), self._bias)
        if zero_velocity:
            sigma = self.config.zero_velocity_sigma
            graph.add(gtsam.PriorFactorVector(V(k), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, sigma)))
            graph.add(gtsam.BetweenFactorPose3(X(k_prev), X(k), gtsam.Pose3(),
                                               gtsam.noiseModel.Isotropic.Sigma(6, sigma * (t - t_prev))))
        return graph, values

    def _move_anchor(self, graph, gone: list):
        """Fixed lag, once keyframes have been marginalised: the gauge anchor on the oldest keyframe left,
        added to ``graph`` as its last factor.  Returns (factor indices to remove, the anchored keyframe or
        None when the anchor stays where it is)."""
        if self._lag is None or not (gone or self._anchor is not None):
            return [], None
        oldest = next(iter(self._kf_t))
        if self._anchor is not None and self._anchor[0] == oldest:
            return [], None
        graph.add(self._anchor_factor(oldest))
        return ([self._anchor[1]] if self._anchor is not None else []), oldest

    def _add_keyframe(self, t, cam, pid, xy, t_obs, ns, zero_velocity):
        c = self.config
        k_prev, t_prev = self._k, self._t_kf
        k = k_prev + 1
        graph, values = self._motion_factors(k_prev, k, t_prev, t, ns, zero_velocity)
        self._kf_t[k] = float(t)
        self._t_kf = float(t)
        self._k = k
        stamp = self._stamp(k)
        stamps = {X(k): stamp, V(k): stamp, B(k): stamp}
        # fixed lag: keyframes this update marginalises -- keep their last estimates, forget their times so that
        # held-back observations from them are dropped
        gone, kept = self._leaving(k)
        self._keep(stamps, kept, k)
        self.stats["window_keyframes"] += len(self._kf_t) - len(gone)
        self._log_keyframes(gone)
        for kk in gone:
            del self._kf_t[kk]
        # landmarks: gated observations of graph landmarks, admitted held-back tracks
        adm = self._landmarks.observe(k, cam, pid, xy, self._sensor_poses(t, t_obs, cam, ns), self._kf_t,
                                      ns.pose(), lambda kk: self._isam.calculateEstimatePose3(X(kk)),
                                      lambda p: self._isam.calculateEstimatePoint3(L(p)))
        for p, pt in adm.new_points.items():
            values.insert(L(p), pt)
        for xx, cc, kk, p, sp in adm.factors:
            graph.add(self._factor(xx, cc, kk, p, sp))
        for p in adm.restamped:
            stamps[L(p)] = stamp
        self.stats["observations_rejected"] += adm.rejected
        # landmarks whose newest factor is on a leaving keyframe leave the window with it (the smoother
        # marginalises them); stale held-back tracks are dropped
        self.stats["landmarks_marginalized"] += self._landmarks.leave(gone)
        self.stats["keyframes_marginalized"] += len(gone)
        self._landmarks.drop_stale(t - c.lm_horizon_kf * c.keyframes.max_dt, self._kf_t)
        remove, anchor = self._move_anchor(graph, gone)
        try:
            self._update(graph, values, stamps, remove)
            if anchor is not None:
                self._anchor = (anchor, int(self._isam.getISAM2Result().getNewFactorsIndices()[-1]))
            for _ in range(c.extra_updates):
                self._isam.update()
            self.stats["updates"] += 1 + c.extra_updates
            self._read_latest()
        except GTSAM_ERRORS as exc:
            _log.warning("smoother reset at keyframe %d (t = %.3f s): %s", k, t, gtsam_reason(exc))
            self._reset(t, ns)
            return
        if self._lag is not None:
            self._log.put(k, t, self._pose, self._vel, self._bias)
        self.stats["keyframes"] += 1
        self.stats["landmarks_added"] += len(adm.new_points)
        self._keyframes.remember({int(p): xy[i] for i, p in enumerate(pid) if cam[i] == 0})
        self._trim_imu()

    def _factor(self, xy, cam, k, p, sensor):
        return gtsam.GenericProjectionFactorCal3_S2(np.asarray(xy, float), self._noise[cam], X(k), L(p), self._cal,
                                                    False, False, sensor)

    # ------------------------------------------------------------------ reset

    def _reset(self, t, ns):
        """Rebuild the smoother from priors (``config.reset_sigmas``) on the last good state after a gtsam
        failure."""
        self.stats["resets"] += 1
        s_rot, s_pos, s_vel, s_acc, s_gyr = self.config.reset_sigmas
        bias = self._bias
        k = self._k
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.PriorFactorPose3(X(k), ns.pose(),
                                     gtsam.noiseModel.Diagonal.Sigmas(np.array([s_rot] * 3 + [s_pos] * 3))))
        g.add(gtsam.PriorFactorVector(V(k), np.asarray(ns.velocity()), gtsam.noiseModel.Isotropic.Sigma(3, s_vel)))
        g.add(gtsam.PriorFactorConstantBias(B(k), bias, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([s_acc] * 3 + [s_gyr] * 3))))
        v = gtsam.Values()
        v.insert(X(k), ns.pose())
        v.insert(V(k), np.asarray(ns.velocity()))
        v.insert(B(k), bias)
        self._isam = self._new_isam()
        self._anchor = None
        self._kf_t = {k: self._t_kf}
        stamp = self._stamp(k)
        self._update(g, v, {X(k): stamp, V(k): stamp, B(k): stamp})
        self._landmarks = Landmarks(self.config, self._focal, self.config.fixed_lag)
        self._keyframes.remember({})
        self._read_latest()
        if self._lag is not None:
            self._log = _KeyframeLog()  # as for full iSAM2: the trajectory restarts at the reset
            self._log.put(k, self._t_kf, self._pose, self._vel, self._bias)


def _priors_start(result: RefineResult, config: SmootherConfig):
    """(graph, values, keyframe times): the newest refined keyframe renumbered as keyframe 0, with the
    priors of :func:`export_for_smoother` (its marginals, inflated by ``config.prior_inflate``)."""
    h = export_for_smoother(result, inflate=config.prior_inflate, max_landmarks=0)  # pose priors only
    k = h.index
    graph = gtsam.NonlinearFactorGraph()
    for i in range(h.priors.size()):
        f = h.priors.at(i)
        if isinstance(f, gtsam.PriorFactorPose3):
            graph.add(gtsam.PriorFactorPose3(X(0), f.prior(), f.noiseModel()))
        elif isinstance(f, gtsam.PriorFactorVector):
            graph.add(gtsam.PriorFactorVector(V(0), f.prior(), f.noiseModel()))
        elif isinstance(f, gtsam.PriorFactorConstantBias):
            graph.add(gtsam.PriorFactorConstantBias(B(0), f.prior(), f.noiseModel()))
    values = gtsam.Values()
    values.insert(X(0), h.initial.atPose3(X(k)))
    values.insert(V(0), h.initial.atVector(V(k)))
    values.insert(B(0), h.initial.atConstantBias(B(k)))
    return graph, values, [float(h.time)]
