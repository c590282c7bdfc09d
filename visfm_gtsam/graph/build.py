"""A GTSAM factor graph seeded from a closed-form solution (the paper's Sec. V).

Layout, in the vocabulary a GTSAM user expects (``gtsam.symbol_shorthand``):

* X(i) ``Pose3`` (IMU/body in the world), V(i) velocity, B(i)
  ``imuBias.ConstantBias`` for every keyframe i, L(j) ``Point3`` for landmark
  id j.  Keyframes are the window's frame times (the first-row time of a
  rolling-shutter image).
* World ("nav") frame W: gravity-aligned (``g_W = [0, 0, -|g|]``, as
  ``PreintegrationParams.MakeSharedU``), origin at the RCS origin (IMU at t0)
  and the RCS yaw: W's x axis is the RCS x axis projected on the horizontal.
* Initial values: every keyframe's pose and velocity from the closed form
  (v0, g0, b_a, b_g) propagated through the IMU -- never from ground truth;
  landmarks from the closed-form points.
* ``CombinedImuFactor`` between consecutive keyframes.  The preintegration is
  fed consistently with the second-order kinematics of the closed form: for
  each integration interval h the gyro sample is the midpoint
  ``(w_k + w_k+1)/2`` (so the rotation equals the closed form's midpoint rule)
  and the accelerometer sample is ``(f_k + dR f_k+1)/2`` expressed in the
  interval's start frame (``dR = Exp(w_mid h)``), which makes gtsam's
  start-of-interval update reproduce the trapezoidal velocity exactly and the
  position to second order.  Raw samples would carry a first-order error.
* ``GenericProjectionFactorCal3_S2`` for every observation, measured in
  normalized coordinates (``Cal3_S2(1, 1, 0, 0, 0)``, sigma = pixel sigma / fx),
  ``noiseModel.Robust(Cauchy(k), Isotropic(2, sigma))``, the camera-IMU
  extrinsic as ``body_P_sensor``.  Rolling shutter: an observation taken
  ``d = t - t_frame`` after its keyframe gets
  ``body_P_sensor = T_b(t_frame) b(t) * T_imu_cam``, the body motion over ``d``
  computed once from the IMU and the seed velocity and gravity (rotation exact
  up to the gyro-bias error; translation error ~ |dv| d, below 1 mm for a
  5 cm/s seed error over a 10 ms readout).
* Gauge: a prior on X(0) whose information is tight on position and on
  rotation about the world vertical (yaw) and loose (``tilt_sigma``) on the two
  tilt axes, so roll/pitch -- i.e. the gravity direction -- move with the data;
  |g| is fixed by the nav frame.  Bias prior on B(0) (a held bias gets a
  ``hold_sigma`` prior).
* Landmarks are only added with >= ``min_track_length`` observations, a ray
  parallax (largest angle between a ray and the landmark's mean ray, doubled,
  seed rotations) >= ``min_parallax_deg``, a finite
  seed position and positive seed depths in every view (gtsam's projection
  factor silently returns zero Jacobians behind the camera).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from .._checks import check_bool, check_int, describe, finite_scalar, float_array, int_array
from ..errors import InputError
from ..kinematics import ImuKinematics
from ..imu_noise import ImuNoiseModel
from ..lie import so3_exp
from ..types import DEFAULT_FOCAL_PX, ClosedFormResult, ImuData, Window

__all__ = ["ImuNoiseModel", "GraphConfig", "WindowGraph", "build_graph", "gravity_aligned_rotation",
           "preintegrate", "make_preintegration_params", "check_noise_usable", "scaled_imu_noise", "check_bool",
           "check_landmark_ids"]


@dataclass(frozen=True)
class GraphConfig:
    """Options of :func:`build_graph` (units: px, rad/s, m/s^2, m, rad).

    cauchy_k: Cauchy scale in units of the pixel sigma (None = plain Gaussian).
    imu_noise_scale: factor on every value of ``imu`` (densities, random walks, integration
    sigma): the preintegration covariance scales by its square (set by the noise estimate of
    :func:`visfm_gtsam.graph.refine.refine`, see :mod:`visfm_gtsam.graph.noise`).
    estimate_gyro_bias / estimate_acc_bias: False holds that bias at the seed.
    include: optional boolean mask over the window's observations.
    """

    imu: ImuNoiseModel = field(default_factory=ImuNoiseModel)
    pixel_sigma: float = 1.0
    cauchy_k: float | None = 2.0
    estimate_gyro_bias: bool = True
    estimate_acc_bias: bool = True
    gyro_bias_sigma: float = 0.02
    acc_bias_sigma: float = 0.2
    hold_sigma: float = 1e-6
    gauge_position_sigma: float = 1e-4
    gauge_yaw_sigma: float = 1e-4
    tilt_sigma: float = 1.0
    min_track_length: int = 2
    min_parallax_deg: float = 0.0
    default_focal: float = DEFAULT_FOCAL_PX
    include: np.ndarray | None = None
    imu_noise_scale: float = 1.0

    def __post_init__(self):
        finite_scalar("graph.min_parallax_deg", self.min_parallax_deg, nonneg=True)
        for name in ("pixel_sigma", "imu_noise_scale", "gyro_bias_sigma", "acc_bias_sigma", "hold_sigma",
                     "gauge_position_sigma", "gauge_yaw_sigma", "tilt_sigma", "default_focal"):
            finite_scalar(f"graph.{name}", getattr(self, name), positive=True)
        finite_scalar("graph.cauchy_k", self.cauchy_k, positive=True, allow_none=True)
        check_int("graph.min_track_length", self.min_track_length, minimum=2)
        check_noise_usable("graph.imu", self.imu)
        for name in ("estimate_gyro_bias", "estimate_acc_bias"):
            check_bool(f"graph.{name}", getattr(self, name))
        if self.include is not None:
            inc = np.asarray(self.include) if not isinstance(self.include, (str, bytes)) else None
            if inc is None or inc.dtype != bool or inc.ndim != 1:
                raise InputError("graph.include", "None or a 1-D boolean mask over the window's observations",
                                 describe(self.include))


#: landmark keys are ``L(point_id)``: a gtsam Symbol index is unsigned with 56 bits
MAX_LANDMARK_ID = 2 ** 56 - 1


def check_landmark_ids(name: str, point_id: np.ndarray) -> None:
    """Point ids usable as landmark keys L(id): integers in [0, 2^56)."""
    if point_id.size and (point_id.min() < 0 or point_id.max() > MAX_LANDMARK_ID):
        bad = point_id[(point_id < 0) | (point_id > MAX_LANDMARK_ID)][0]
        raise InputError(name, "point ids in [0, 2^56) (the landmark keys are L(point_id))", f"{int(bad)}")


@dataclass(eq=False)
class WindowGraph:
    """The graph, its initial values and the bookkeeping to read states back.

    R_w_rcs (3, 3): rotation RCS -> W.  keyframe_times (K,) s.  point_ids (M,)
    landmarks in the graph.  obs_mask (N,) observations turned into factors.
    obs_keyframe (N,) keyframe index of each observation.
    """

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    R_w_rcs: np.ndarray
    gravity: float
    keyframe_times: np.ndarray
    point_ids: np.ndarray
    obs_mask: np.ndarray
    obs_keyframe: np.ndarray
    params: gtsam.PreintegrationCombinedParams
    n_projection_factors: int
    n_imu_factors: int


def gravity_aligned_rotation(g0: np.ndarray) -> np.ndarray:
    """R_w_rcs (3, 3) with R g0 = [0, 0, -|g0|] and the RCS yaw (W x = RCS x projected)."""
    g = float_array("g0", g0, (3,))
    if not np.linalg.norm(g) > 0:
        raise InputError("g0", "a non-zero gravity vector", f"{g}")
    up = -g / np.linalg.norm(g)
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - up * (ref @ up)
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    return np.stack([x, y, up])  # rows: W axes in RCS coordinates


def projection_noises(rig, pixel_sigma: float, cauchy_k: float | None, default_focal: float) -> list:
    """Per camera: ``Robust(Cauchy(k), Isotropic(2, pixel_sigma / fx))`` for normalized-plane measurements
    (plain isotropic when ``cauchy_k`` is None); f = Camera.focal_px, else ``default_focal``."""
    out = []
    for cam in rig.cameras:
        fx = cam.focal_or(default_focal)
        base = gtsam.noiseModel.Isotropic.Sigma(2, pixel_sigma / fx)
        out.append(base if cauchy_k is None else
                   gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(cauchy_k), base))
    return out


def check_noise_usable(field: str, noise) -> None:
    """InputError unless ``noise`` is an ImuNoiseModel with every density and random walk positive."""
    if not isinstance(noise, ImuNoiseModel):
        raise InputError(field, "an ImuNoiseModel", type(noise).__name__)
    if not noise.usable:
        raise InputError(field, "positive noise densities and random walks (an estimator cannot trust an IMU "
                         "without noise)", noise.describe())


def scaled_imu_noise(noise: ImuNoiseModel, scale: float) -> ImuNoiseModel:
    """``noise`` with every density, random walk and the integration sigma times ``scale``
    (covariances by its square); the source stays the same (the window's estimate of how far
    the stated noise is off, ``graph/noise.py``)."""
    return noise.raised(scale)


def make_preintegration_params(noise: ImuNoiseModel, gravity: float) -> gtsam.PreintegrationCombinedParams:
    """gtsam's combined preintegration parameters (z up, ``gravity`` m/s^2) with ``noise``'s covariances."""
    check_noise_usable("imu_noise", noise)
    p = gtsam.PreintegrationCombinedParams.MakeSharedU(gravity)
    I3 = np.eye(3)
    p.setGyroscopeCovariance(noise.gyro_noise_density ** 2 * I3)
    p.setAccelerometerCovariance(noise.acc_noise_density ** 2 * I3)
    p.setIntegrationCovariance(noise.integration_sigma ** 2 * I3)
    p.setBiasOmegaCovariance(noise.gyro_random_walk ** 2 * I3)
    p.setBiasAccCovariance(noise.acc_random_walk ** 2 * I3)
    return p


def preintegrate(imu, t_a: float, t_b: float, params, bias: gtsam.imuBias.ConstantBias,
                 pim: gtsam.PreintegratedCombinedMeasurements | None = None):
    """IMU preintegration over [t_a, t_b] with the closed form's second-order samples.

    imu: :class:`ImuData` covering [t_a, t_b] (s, the window's clock); params: a
    ``gtsam.PreintegrationCombinedParams`` (e.g. ``HandOff.params``); bias: the
    ``gtsam.imuBias.ConstantBias`` to integrate at (e.g. ``HandOff.bias``); pim: an
    existing ``PreintegratedCombinedMeasurements`` to extend (default: a new one).
    Midpoint rotation and linearly interpolated samples are fed to gtsam (module
    doc), so the factor agrees with the closed form's kinematics.  Returns the
    ``PreintegratedCombinedMeasurements``; caller mistakes raise InputError.
    """
    if not isinstance(imu, ImuData):
        raise InputError("imu", "an ImuData", describe(imu))
    t_a = finite_scalar("t_a", t_a)
    t_b = finite_scalar("t_b", t_b)
    if t_b <= t_a:
        raise InputError("t_b", f"a time after t_a = {t_a!r}", repr(t_b))
    if t_a < imu.t[0] - 1e-9 or t_b > imu.t[-1] + 1e-9:
        raise InputError("t_b" if t_b > imu.t[-1] else "t_a", f"times inside the IMU samples "
                         f"[{float(imu.t[0])!r}, {float(imu.t[-1])!r}]", f"[{t_a!r}, {t_b!r}]")
    if not isinstance(params, gtsam.PreintegrationCombinedParams):
        raise InputError("params", "a gtsam.PreintegrationCombinedParams (e.g. HandOff.params)", describe(params))
    if not isinstance(bias, gtsam.imuBias.ConstantBias):
        raise InputError("bias", "a gtsam.imuBias.ConstantBias (e.g. HandOff.bias)", describe(bias))
    if pim is not None and not isinstance(pim, gtsam.PreintegratedCombinedMeasurements):
        raise InputError("pim", "None or a gtsam.PreintegratedCombinedMeasurements", describe(pim))
    if pim is None:
        pim = gtsam.PreintegratedCombinedMeasurements(params, bias)
    kin = ImuKinematics(imu, t_a, t_b)
    tg, w, f = kin.arrays()[:3]
    if tg.shape[0] < 2:
        return pim
    h = np.diff(tg)
    w_mid = 0.5 * (w[:-1] + w[1:])
    dR = so3_exp((w_mid - bias.gyroscope()) * h[:, None])
    f_eff = 0.5 * (f[:-1] + np.einsum("nij,nj->ni", dR, f[1:]))
    for k in range(h.shape[0]):
        pim.integrateMeasurement(f_eff[k], w_mid[k], float(h[k]))
    return pim


def _seed_states(window: Window, seed: dict, times: np.ndarray):
    """R (n,3,3), p (n,3), v (n,3) of the IMU in the RCS at absolute times from the closed form
    (``seed``: the validated arrays of :func:`_check_seed`)."""
    t_end = max(float(times.max()), window.t_end)
    kin = ImuKinematics(window.imu, window.t0, t_end, gyro_bias=seed["gyro_bias"])
    terms = kin.at(times)
    dt = terms.dt
    ba, v0, g0 = seed["acc_bias"], seed["v0"], seed["g0"]
    p = dt[:, None] * v0 + 0.5 * (dt * dt)[:, None] * g0 + terms.S - terms.B @ ba
    Vy, VR = kin.velocity_terms(times)
    v = v0 + dt[:, None] * g0 + Vy - VR @ ba
    return terms.R, p, v, kin


def _parallax_ok(obs, R_ob, rig, mask, min_deg) -> np.ndarray:
    """Per observation: does its landmark's ray spread (over ``mask``) reach ``min_deg``?"""
    u = np.column_stack([obs.xy, np.ones(len(obs))])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    q = np.einsum("nij,nj->ni", R_ob @ rig.R_imu_cam[obs.cam], u)
    ids, inv = np.unique(obs.point_id, return_inverse=True)
    w = mask.astype(float)
    mean = np.zeros((ids.size, 3))
    np.add.at(mean, inv, q * w[:, None])
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    ang = np.arccos(np.clip(np.einsum("ni,ni->n", q, mean[inv]), -1.0, 1.0))
    spread = np.zeros(ids.size)
    np.maximum.at(spread, inv[mask], ang[mask])
    return np.degrees(2.0 * spread[inv]) >= min_deg


def _check_seed(window: Window, seed: ClosedFormResult) -> dict:
    """The seed's arrays, validated against the window (shapes, finiteness, one depth per observation).

    Returns v0, g0, acc_bias, gyro_bias (3,), point_ids (M,) sorted, points (M, 3), depths (N,), inliers (N,)
    or None.  A seed solved on another window, or edited by hand into an inconsistent state, is a caller
    mistake (InputError), not a failed refinement.
    """
    out = {}
    for name in ("v0", "g0", "acc_bias", "gyro_bias"):
        v = float_array(f"seed.{name}", getattr(seed, name), (3,), finite=False)
        if not np.all(np.isfinite(v)):
            raise InputError(f"seed.{name}", "finite values (a solved closed form)", f"{v}")
        out[name] = v
    if not np.linalg.norm(out["g0"]) > 1e-6:
        raise InputError("seed.g0", "a non-zero gravity vector (its norm is the graph's |g|)", f"{out['g0']}")
    t0 = finite_scalar("seed.t0", seed.t0)
    if abs(t0 - window.t0) > 1e-9:
        raise InputError("seed.t0", f"the window's t0 {window.t0!r}", repr(t0))
    sizes: dict = {}
    ids = int_array("seed.point_ids", seed.point_ids, ("M",), sizes)
    pts = float_array("seed.points", seed.points, ("M", 3), sizes, finite=False)
    uniq, first = np.unique(ids, return_index=True)
    if uniq.shape[0] != ids.shape[0]:
        raise InputError("seed.point_ids", "distinct point ids", f"{ids.shape[0] - uniq.shape[0]} repeated id(s)")
    out["point_ids"], out["points"] = uniq, pts[first]
    N = len(window.obs)
    if np.shape(seed.depths) != (N,):
        raise InputError("seed.depths", f"one depth per window observation, shape ({N},) (a seed solved on this "
                         "window)", f"shape {np.shape(seed.depths)}")
    out["depths"] = float_array("seed.depths", seed.depths, (N,), finite=False)
    inl = seed.inliers
    if inl is not None:
        inl = np.asarray(inl)
        if inl.dtype != bool or inl.shape != (N,):
            raise InputError("seed.inliers", f"None or a boolean mask of shape ({N},) (the seed's window)",
                             describe(seed.inliers))
    out["inliers"] = inl
    return out


def build_graph(window: Window, seed: ClosedFormResult, config: GraphConfig = GraphConfig()) -> WindowGraph:
    """Factor graph and initial values for ``window`` seeded by the closed form ``seed``.

    Keys (``gtsam.symbol_shorthand``): X(k) Pose3 of the IMU in the world W, V(k) its velocity in W,
    B(k) the bias (gtsam sign), one k per distinct frame time of the window (k = 0 at t0); L(j) the
    landmark of point id j, in W.  W is gravity-aligned (z up, ``g_W = [0, 0, -|g0|]``) with the
    origin and yaw of the RCS (``WindowGraph.R_w_rcs`` rotates RCS vectors into W).  Factors: a
    ``CombinedImuFactor`` per consecutive keyframe pair (second-order feed, :func:`preintegrate`),
    a projection factor per kept observation (normalized coordinates, sigma ``pixel_sigma`` / f,
    Cauchy loss unless ``cauchy_k`` is None; rolling-shutter rows through ``body_P_sensor``), bias
    priors, and the gauge prior on X(0) (position and yaw fixed, roll/pitch left to the data).
    Observations are kept by ``config``'s filters (track length, parallax, positive seed depths,
    ``include`` / the seed's inliers).  See the module doc for the details.
    """
    if not isinstance(window, Window):
        raise InputError("window", "a Window", type(window).__name__)
    if not isinstance(seed, ClosedFormResult):
        raise InputError("seed", "a ClosedFormResult", type(seed).__name__)
    if not isinstance(config, GraphConfig):
        raise InputError("config", "a GraphConfig", type(config).__name__)
    obs = window.obs
    N = len(obs)
    check_landmark_ids("window.obs.point_id", obs.point_id)
    s = _check_seed(window, seed)
    gamma = float(np.linalg.norm(s["g0"]))
    R_w_rcs = gravity_aligned_rotation(s["g0"])
    # keyframes: distinct frame start times (never before t0)
    kf_times = np.unique(np.maximum(obs.frame_t, window.t0))
    obs_kf = np.searchsorted(kf_times, np.maximum(obs.frame_t, window.t0))
    R_all, p_all, v_all, kin = _seed_states(window, s, np.concatenate([kf_times, obs.t]))
    K = kf_times.shape[0]
    R_kf, p_kf, v_kf = R_all[:K], p_all[:K], v_all[:K]
    R_ob, p_ob = R_all[K:], p_all[K:]
    # observation mask: include, finite seed point, positive depth, track length
    mask = np.ones(N, dtype=bool)
    if config.include is not None:
        inc = np.asarray(config.include)
        if inc.shape != (N,) or inc.dtype != bool:
            raise InputError("graph.include", f"a boolean mask of shape ({N},)", f"{inc.dtype} {inc.shape}")
        mask &= inc
    if s["inliers"] is not None:
        mask &= s["inliers"]
    seed_ids, seed_pts, depths = s["point_ids"], s["points"], s["depths"]
    pidx = np.searchsorted(seed_ids, obs.point_id)
    pidx = np.clip(pidx, 0, max(seed_ids.shape[0] - 1, 0))
    known = seed_ids.shape[0] > 0
    known_ok = (seed_ids[pidx] == obs.point_id) if known else np.zeros(N, dtype=bool)
    mask &= known_ok
    pts_finite = np.all(np.isfinite(seed_pts), axis=1) if known else np.zeros(0, dtype=bool)
    mask &= pts_finite[pidx] if known else False
    mask &= np.isfinite(depths) & (depths > 0)
    # a landmark with a non-positive seed depth anywhere is dropped entirely
    bad_pts = np.unique(obs.point_id[~(np.isfinite(depths) & (depths > 0)) & known_ok])
    mask &= ~np.isin(obs.point_id, bad_pts)
    ids, inv, counts = np.unique(np.where(mask, obs.point_id, np.iinfo(np.int64).min), return_inverse=True,
                                 return_counts=True)
    mask &= counts[inv] >= config.min_track_length
    if config.min_parallax_deg > 0 and np.any(mask):
        mask &= _parallax_ok(obs, R_ob, window.rig, mask, config.min_parallax_deg)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    # states
    R_wb = R_w_rcs @ R_kf
    p_w = p_kf @ R_w_rcs.T
    v_w = v_kf @ R_w_rcs.T
    bias0 = gtsam.imuBias.ConstantBias(s["acc_bias"], s["gyro_bias"])
    for i in range(K):
        values.insert(X(i), gtsam.Pose3(gtsam.Rot3(R_wb[i]), p_w[i]))
        values.insert(V(i), v_w[i])
        values.insert(B(i), bias0)
    # IMU factors
    params = make_preintegration_params(scaled_imu_noise(config.imu, config.imu_noise_scale), gamma)
    for i in range(K - 1):
        pim = preintegrate(window.imu, float(kf_times[i]), float(kf_times[i + 1]), params, bias0)
        graph.add(gtsam.CombinedImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(i), B(i + 1), pim))
    # gauge prior on X0: tight position and yaw, loose tilt, expressed in the body tangent
    Rw0 = R_wb[0]
    info_w = np.diag([1.0 / config.tilt_sigma ** 2, 1.0 / config.tilt_sigma ** 2, 1.0 / config.gauge_yaw_sigma ** 2])
    info = np.zeros((6, 6))
    info[:3, :3] = Rw0.T @ info_w @ Rw0
    info[3:, 3:] = np.eye(3) / config.gauge_position_sigma ** 2
    graph.add(gtsam.PriorFactorPose3(X(0), values.atPose3(X(0)), gtsam.noiseModel.Gaussian.Information(info)))
    # bias prior (gtsam ConstantBias vector order: acc, gyro)
    s_acc = config.acc_bias_sigma if config.estimate_acc_bias else config.hold_sigma
    s_gyr = config.gyro_bias_sigma if config.estimate_gyro_bias else config.hold_sigma
    graph.add(gtsam.PriorFactorConstantBias(B(0), bias0, gtsam.noiseModel.Diagonal.Sigmas(
        np.array([s_acc] * 3 + [s_gyr] * 3))))
    # landmarks and projection factors
    kept_ids = np.unique(obs.point_id[mask])
    pts_w = seed_pts @ R_w_rcs.T
    for pid in kept_ids:
        j = int(np.searchsorted(seed_ids, pid))
        values.insert(L(int(pid)), pts_w[j])
    cal = gtsam.Cal3_S2(1.0, 1.0, 0.0, 0.0, 0.0)
    noises = projection_noises(window.rig, config.pixel_sigma, config.cauchy_k, config.default_focal)
    T_ic = [gtsam.Pose3(c.T_imu_cam) for c in window.rig.cameras]
    sel = np.flatnonzero(mask)
    sensor_cache: dict = {}
    for n in sel:
        i = int(obs_kf[n])
        c = int(obs.cam[n])
        d = float(obs.t[n] - kf_times[i])
        if d == 0.0:
            bps = T_ic[c]
        else:
            key = (float(obs.t[n]), c, i)
            bps = sensor_cache.get(key)
            if bps is None:
                R_rel = R_kf[i].T @ R_ob[n]
                p_rel = R_kf[i].T @ (p_ob[n] - p_kf[i])
                bps = gtsam.Pose3(gtsam.Rot3(R_rel), p_rel).compose(T_ic[c])
                sensor_cache[key] = bps
        graph.add(gtsam.GenericProjectionFactorCal3_S2(obs.xy[n], noises[c], X(i), L(int(obs.point_id[n])), cal,
                                                       False, False, bps))
    return WindowGraph(graph=graph, values=values, R_w_rcs=R_w_rcs, gravity=gamma, keyframe_times=kf_times,
                       point_ids=kept_ids, obs_mask=mask, obs_keyframe=obs_kf, params=params,
                       n_projection_factors=int(sel.shape[0]), n_imu_factors=K - 1)
