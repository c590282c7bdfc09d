"""Random inputs for fuzzing the closed-form side (tests/test_fuzz.py, scripts/fuzz_closed_form.py).

* :func:`random_solve_case`: a random *valid* call -- a window (simulated:
  random trajectory incl. degenerate ones, mono/stereo/three cameras, global or
  rolling shutter, distortion, 2-9 frames, 2-150 points, pixel noise, IMU
  noise and rate, optional wrong matches, shuffled observations and renamed
  ids; or raw: random IMU samples and random tracks that satisfy the data
  model but no geometry) and random solver arguments.  The solver must
  return a result; ``ok=True`` must come with finite numbers.
* :func:`random_malformed_call`: one random caller mistake against one public
  entry point; it must raise :class:`InputError`.

Everything is drawn from the given ``rng``, so a seed reproduces a case.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from visfm_gtsam.backend import numba_available
from visfm_gtsam.closed_form import NO_GATES, OutlierConfig, QualityGates, solve_o2o, solve_p2o
from visfm_gtsam.errors import InputError
from visfm_gtsam.kinematics import ImuKinematics
from visfm_gtsam.lie import so3_exp
from visfm_gtsam.types import Camera, ClosedFormResult, ImuData, Observations, Rig, Window, observations_from_pixels
from visfm_gtsam.sim.contamination import corrupt_tracks
from visfm_gtsam.sim.scene import ImuNoise, SimSequence, make_rig
from visfm_gtsam.sim.trajectory import (constant_velocity_trajectory, planar_translation_trajectory,
                                        pure_rotation_trajectory, static_trajectory, walking_trajectory)

__all__ = ["SolveCase", "random_window", "random_solve_case", "random_malformed_call", "check_result",
           "MALFORMED_KINDS"]


@dataclass(frozen=True, eq=False)
class SolveCase:
    window: Window
    solver: Callable
    kwargs: dict
    label: str


def _sim_window(rng: np.random.Generator) -> tuple[Window, str]:
    kind = str(rng.choice(["walking", "walking", "walking", "static", "constant_velocity", "pure_rotation",
                           "planar"]))
    if kind == "walking":
        traj = walking_trajectory(rng, speed=float(rng.uniform(0.1, 2.5)))
    elif kind == "static":
        traj = static_trajectory(tilt=float(rng.uniform(-0.5, 0.5)))
    elif kind == "constant_velocity":
        traj = constant_velocity_trajectory(tuple(rng.uniform(-2, 2, 3)))
    elif kind == "pure_rotation":
        traj = pure_rotation_trajectory(rng)
    else:
        traj = planar_translation_trajectory(rng)
    n_cam = int(rng.choice([1, 2, 2, 3]))
    rs = bool(rng.random() < 0.3)
    dist = np.array([-0.2, 0.05, 1e-4, -1e-4]) * rng.uniform(0, 1) if rng.random() < 0.2 else None
    rig = make_rig(stereo=n_cam >= 2, baseline=float(rng.uniform(0.02, 0.4)), row_time=float(rng.uniform(1e-5, 4e-5))
                   if rs else 0.0, dist=dist, lever_arm=tuple(rng.uniform(-0.1, 0.1, 3)),
                   tilt_deg=float(rng.uniform(0, 15)), focal=float(rng.uniform(250, 900)))
    if n_cam == 3:
        c = rig[0]
        T = c.T_imu_cam.copy()
        T[:3, 3] += rng.uniform(-0.1, 0.1, 3)
        rig = Rig(rig.cameras + (Camera(T, K=c.K, dist=c.dist, width=c.width, height=c.height,
                                        row_time=c.row_time),))
    n_frames = int(rng.integers(2, 10))
    stride = int(rng.integers(1, 7))
    start = int(rng.integers(0, 10))
    duration = (start + (n_frames - 1) * stride) / 30.0 + 0.25
    rate = float(rng.choice([100.0, 200.0, 400.0, 800.0]))
    noise = ImuNoise(gyro_noise_density=float(rng.choice([0.0, 1.7e-4, 2e-3])),
                     acc_noise_density=float(rng.choice([0.0, 2e-3, 2e-2])),
                     gyro_bias=tuple(rng.normal(0, 0.005, 3)), acc_bias=tuple(rng.normal(0, 0.05, 3)))
    seq = SimSequence(traj, rig, duration=duration, imu_rate=rate, imu_noise=noise, rng=rng)
    sw = seq.window(start, n_frames, stride, rng=rng, n_points=int(rng.integers(2, 151)),
                    sigma_px=float(rng.choice([0.0, 0.3, 1.0, 3.0])),
                    depth_range=(float(rng.uniform(0.3, 3)), float(rng.uniform(4, 60))),
                    reference=str(rng.choice(["first", "middle", "last"])))
    w = sw.window
    label = f"sim:{kind}:{n_cam}cam:{'rs' if rs else 'gs'}:{n_frames}x{stride}"
    if rng.random() < 0.3 and len(w.obs) > 4:
        w, _ = corrupt_tracks(w, float(rng.uniform(0, 0.4)), rng, mode=str(rng.choice(["random", "swap"])))
        label += ":outliers"
    return w, label


def _raw_window(rng: np.random.Generator) -> tuple[Window, str]:
    rate = float(rng.choice([50.0, 200.0, 800.0]))
    T = float(rng.uniform(0.1, 2.0))
    t = np.arange(int(T * rate) + 2) / rate + float(rng.uniform(-5, 5))
    gyro = rng.normal(0, float(rng.choice([0.0, 0.1, 2.0])), (t.size, 3))
    acc = np.array([0, 0, 9.81]) + rng.normal(0, float(rng.choice([0.0, 0.5, 5.0])), (t.size, 3))
    imu = ImuData(t, gyro, acc)
    cams = []
    for _ in range(int(rng.integers(1, 4))):
        Tm = np.eye(4)
        Tm[:3, :3] = so3_exp(rng.normal(0, 1.0, 3))
        Tm[:3, 3] = rng.normal(0, 0.2, 3)
        cams.append(Camera(Tm, row_time=0.0))
    rig = Rig(tuple(cams))
    n_f = int(rng.integers(1, 8))
    ft = np.sort(rng.uniform(t[0], t[-1], n_f))
    rows = []
    for pid in range(int(rng.integers(1, 40))):
        k = int(rng.integers(2, 2 * n_f * len(cams) + 2))
        fi = rng.integers(0, n_f, k)
        ci = rng.integers(0, len(cams), k)
        key = np.unique(fi * 8 + ci)
        if key.size < 2:
            continue
        for kk in key:
            rows.append((ft[kk // 8], kk % 8, pid))
    if not rows:
        rows = [(ft[0], 0, 0), (ft[-1] if n_f > 1 else ft[0], 0 if n_f > 1 else len(cams) - 1, 0)]
        if rows[0][:2] == rows[1][:2]:
            rows[1] = (ft[0], 0, 0) if len(cams) == 1 else (ft[0], 1, 0)
    tt, cc, pp = (np.array(x) for x in zip(*rows))
    scale = float(rng.choice([0.0, 1e-3, 0.5, 2.0]))
    xy = rng.uniform(-scale, scale, (tt.size, 2))
    if rng.random() < 0.2:  # all the same bearing
        xy[:] = xy[0]
    obs = Observations(tt, cc, pp * int(rng.choice([1, -3, 1000003])), xy)
    try:
        w = Window(imu, rig, obs, t0=float(min(tt.min(), t[0] + rng.uniform(0, 0.01))))
    except InputError:
        w = Window(imu, rig, obs)
    return w, f"raw:{len(cams)}cam:{n_f}f"


def random_window(rng: np.random.Generator) -> tuple[Window, str]:
    """A random valid window (see the module docstring); retries if a draw sees no track."""
    for _ in range(20):
        try:
            w, label = (_sim_window if rng.random() < 0.7 else _raw_window)(rng)
        except InputError:
            continue  # e.g. every point seen only once: not a window
        if rng.random() < 0.5:  # shuffle observations, rename ids
            o = w.obs
            perm = rng.permutation(len(o))
            ids = np.unique(o.point_id)
            new = dict(zip(ids.tolist(), (rng.permutation(ids.size) * int(rng.integers(1, 50))
                                          - int(rng.integers(0, 10**6))).tolist()))
            pid = np.array([new[i] for i in o.point_id.tolist()], dtype=np.int64)
            w = w.with_obs(Observations(o.t[perm], o.cam[perm], pid[perm], o.xy[perm], o.frame_t[perm]))
        return w, label
    raise RuntimeError("no valid window in 20 draws")  # pragma: no cover - practically unreachable


def random_solve_case(rng: np.random.Generator) -> SolveCase:
    w, label = random_window(rng)
    solver = solve_p2o if rng.random() < 0.7 else solve_o2o
    backends = [None, "numpy"] + (["numba"] if numba_available() else [])
    kw = dict(acc_bias=bool(rng.random() < 0.3), gravity=[9.81, None, float(rng.uniform(1, 20))][int(rng.integers(3))],
              gyro_bias=None if rng.random() < 0.8 else rng.normal(0, 0.01, 3),
              gates=[None, NO_GATES, QualityGates(min_points=int(rng.integers(1, 10)),
                                                  max_cond=float(10 ** rng.uniform(0, 12)))][int(rng.integers(3))],
              outliers=[None, None, OutlierConfig(), OutlierConfig(ransac_trials=int(rng.integers(1, 15)),
                                                                   max_iterations=int(rng.integers(0, 4)))]
              [int(rng.integers(4))],
              backend=backends[int(rng.integers(len(backends)))])
    return SolveCase(w, solver, kw, label + f":{solver.__name__}")


def check_result(res, window: Window) -> list[str]:
    """Contract violations of a result (empty list = fine)."""
    bad = []
    if not isinstance(res, ClosedFormResult):
        return [f"not a ClosedFormResult: {type(res).__name__}"]
    n = len(window.obs)
    if res.depths.shape != (n,) or res.inliers is None or res.inliers.shape != (n,):
        bad.append("depths/inliers not per observation")
    if res.ok != (res.status.value == "ok"):
        bad.append("ok disagrees with status")
    if res.ok:
        for name in ("v0", "g0", "acc_bias", "points", "depths"):
            if not np.all(np.isfinite(getattr(res, name))):
                bad.append(f"non-finite {name} with ok=True")
        if res.reason:
            bad.append("reason set with ok=True")
    elif not res.reason:
        bad.append("no reason with ok=False")
    if res.inliers is not None and res.diagnostics.n_outliers != int((~res.inliers).sum()):
        bad.append("n_outliers disagrees with inliers")
    return bad


# ---------------------------------------------------------------- malformed


def _base(rng):
    K = 60
    t = np.arange(K) * 0.01
    imu = dict(t=t, gyro=rng.normal(0, 0.1, (K, 3)), acc=np.tile([0, 0, 9.81], (K, 1)))
    obs = dict(t=np.array([0.1, 0.1, 0.2, 0.2, 0.3, 0.3]), cam=np.zeros(6, dtype=int),
               point_id=np.array([1, 2, 1, 2, 1, 2]), xy=rng.uniform(-0.3, 0.3, (6, 2)))
    cam = dict(T_imu_cam=np.eye(4), K=np.array([[400.0, 0, 320], [0, 400, 240], [0, 0, 1]]), width=640, height=480)
    return imu, obs, cam


def _bad_value(rng):
    return [np.nan, np.inf, -np.inf][int(rng.integers(3))]


def _poke(a, rng, value):
    a = np.array(a, dtype=float)
    a.flat[int(rng.integers(a.size))] = value
    return a


def _window(imu, obs, cam, **kw):
    return Window(ImuData(**imu), Rig((Camera(**cam),)), Observations(**obs), **kw)


def _m_imu(rng, imu, obs, cam):
    k = int(rng.integers(9))
    d = dict(imu)
    if k == 0:
        d[str(rng.choice(["gyro", "acc"]))] = np.zeros((60, int(rng.choice([1, 2, 4]))))
    elif k == 1:
        d["acc"] = np.zeros((int(rng.integers(1, 59)), 3))
    elif k == 2:
        f = str(rng.choice(["t", "gyro", "acc"]))
        d[f] = _poke(d[f], rng, _bad_value(rng))
    elif k == 3:
        t = d["t"].copy()
        i = int(rng.integers(1, 60))
        t[i] = t[i - 1] - float(rng.choice([0.0, 0.005]))
        d["t"] = t
    elif k == 4:
        d["t"] = d["t"].astype(str)
    elif k == 5:
        d["gyro"] = d["gyro"] > 0
    elif k == 6:
        d[str(rng.choice(["t", "gyro", "acc"]))] = None
    elif k == 7:
        d = dict(t=d["t"][:1], gyro=d["gyro"][:1], acc=d["acc"][:1])
    else:
        d["acc"] = d["acc"].astype(complex)
    return lambda: ImuData(**d), f"ImuData:{k}"


def _m_camera(rng, imu, obs, cam):
    k = int(rng.integers(9))
    d = dict(cam)
    T = np.eye(4)
    if k == 0:
        d["T_imu_cam"] = np.eye(int(rng.choice([3, 5])))
    elif k == 1:
        T[:3, :3] = np.diag([1, 1, -1.0])
        d["T_imu_cam"] = T
    elif k == 2:
        T[:3, :3] *= float(rng.uniform(1.01, 3))
        d["T_imu_cam"] = T
    elif k == 3:
        T[3, 2] = 1.0
        d["T_imu_cam"] = T
    elif k == 4:
        d["T_imu_cam"] = _poke(T, rng, _bad_value(rng))
    elif k == 5:
        Kb = d["K"].copy()
        Kb[0, 0] = -float(rng.uniform(1, 500))
        d["K"] = Kb
    elif k == 6:
        d["dist"] = np.zeros(int(rng.choice([1, 2, 3, 6, 7])))
    elif k == 7:
        d[str(rng.choice(["width", "height"]))] = [0, -5, 640.5, "640", True][int(rng.integers(5))]
    else:
        d["row_time"] = [-1e-5, np.nan, "fast"][int(rng.integers(3))]
    return lambda: Camera(**d), f"Camera:{k}"


def _m_rig(rng, imu, obs, cam):
    k = int(rng.integers(3))
    arg = [(), (Camera(**cam), "camera"), [None]][k]
    return lambda: Rig(arg), f"Rig:{k}"


def _m_obs(rng, imu, obs, cam):
    k = int(rng.integers(9))
    d = dict(obs)
    if k == 0:
        d["xy"] = np.zeros((6, int(rng.choice([1, 3]))))
    elif k == 1:
        d["cam"] = np.array([0, 0, -1, 0, 0, 0])
    elif k == 2:
        d["point_id"] = np.array([1.5, 2, 1, 2, 1, 2])
    elif k == 3:
        f = str(rng.choice(["t", "xy"]))
        d[f] = _poke(d[f], rng, _bad_value(rng))
    elif k == 4:
        d["t"] = d["t"][: int(rng.integers(0, 5))]
    elif k == 5:
        d["frame_t"] = d["t"] + float(rng.uniform(0.001, 0.1))
    elif k == 6:
        d = dict(t=np.zeros(0), cam=np.zeros(0, int), point_id=np.zeros(0, int), xy=np.zeros((0, 2)))
    elif k == 7:
        d["xy"] = _poke(d["xy"], rng, float(rng.choice([-1, 1])) * 10 ** rng.uniform(3.1, 300))
    else:
        d["cam"] = np.array([True, False, True, False, True, False])
    return lambda: Observations(**d), f"Observations:{k}"


def _m_bearings(rng, imu, obs, cam):
    k = int(rng.integers(6))
    b = np.tile([0.0, 0.0, 1.0], (4, 1))
    t, c, p = [0.0, 0.0, 0.1, 0.1], [0, 0, 0, 0], [1, 2, 1, 2]
    tol = 1e-6
    i = int(rng.integers(4))
    if k == 0:
        b[i] = 0.0
    elif k == 1:
        b[i] *= float(rng.choice([0.5, 1.5, 1 + 1e-4]))
    elif k == 2:
        b[i] = [0.6, 0.0, -0.8] if rng.random() < 0.5 else [1.0, 0.0, 0.0]
    elif k == 3:
        b = b[:, :2]
    elif k == 4:
        b = b[:3]
    else:
        tol = [-1.0, np.nan, "x"][int(rng.integers(3))]
    return lambda: Observations.from_bearings(t, c, p, b, tol=tol), f"from_bearings:{k}"


def _m_pixels(rng, imu, obs, cam):
    k = int(rng.integers(5))
    rig = Rig((Camera(**cam),))
    ft, cc, pp, uv = [0.1, 0.2], [0, 0], [1, 1], np.array([[10.0, 10.0], [20.0, 20.0]])
    if k == 0:
        cc = [0, int(rng.integers(1, 5))]
    elif k == 1:
        uv = np.array([[10.0, 10.0], [float(rng.uniform(641, 5000)), 20.0]])
    elif k == 2:
        rig = Rig((Camera(np.eye(4)),))
    elif k == 3:
        uv = _poke(uv, rng, _bad_value(rng))
    else:
        rig = "rig"
    return lambda: observations_from_pixels(rig, ft, cc, pp, uv), f"observations_from_pixels:{k}"


def _m_window(rng, imu, obs, cam):
    k = int(rng.integers(8))
    o = dict(obs)
    kw = {}
    i = dict(imu)
    if k == 0:
        o["cam"] = np.array([0, 0, 0, 1, 0, 0])
    elif k == 1:
        o["t"] = o["t"] + float(rng.choice([0.4, -0.2]))
    elif k == 2:
        kw["t0"] = float(rng.uniform(0.11, 0.3))
    elif k == 3:
        o["point_id"] = np.array([1, 2, 1, 2, 1, 3])
    elif k == 4:
        o["t"] = np.array([0.1, 0.1, 0.1, 0.2, 0.3, 0.3])
    elif k == 5:
        t = i["t"].copy()
        t[15:] += float(rng.uniform(0.2, 1.0))
        i["t"] = t
        o["t"] = np.array([0.1, 0.1, 0.12, 0.12, 0.5, 0.5])
    elif k == 6:
        kw["max_imu_gap"] = [-1.0, 0.0, np.nan, "1"][int(rng.integers(4))]
    else:
        kw["t0"] = [np.nan, "0.1", True][int(rng.integers(3))]
    return lambda: _window(i, o, cam, **kw), f"Window:{k}"


def _m_solver(rng, imu, obs, cam):
    w = _window(imu, obs, cam)
    solver = solve_p2o if rng.random() < 0.5 else solve_o2o
    k = int(rng.integers(11))
    kw: dict = {}
    if k == 0:
        return (lambda: solver("window")), f"{solver.__name__}:window"
    if k == 1:
        kw["gravity"] = [-9.81, 0.0, np.nan, np.inf, "9.81", True][int(rng.integers(6))]
    elif k == 2:
        kw["acc_bias"] = ["yes", 1, None][int(rng.integers(3))]
    elif k == 3:
        kw["gyro_bias"] = [np.zeros(2), np.full(3, np.nan), "0"][int(rng.integers(3))]
    elif k == 4:
        kw["backend"] = str(rng.choice(["fortran", "NUMPY", ""]))
    elif k == 5:
        kw["kinematics"] = object()
    elif k == 6:
        kw["gates"] = {"max_cond": 1e4}
    elif k == 7:
        kw["outliers"] = {"n_sigma": 3.0}
    elif k == 8:
        kin = ImuKinematics(w.imu, w.t0, w.t_end)
        kw["kinematics"] = kin
        kw["gyro_bias"] = np.zeros(3)
    elif k == 9:
        class BadKin:  # returns terms of the wrong shape
            t0 = w.t0

            def at(self, t):
                from visfm_gtsam.kinematics import KinematicTerms
                n = np.atleast_1d(t).shape[0]
                return KinematicTerms(np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3, 3)))
        kw["kinematics"] = BadKin()
    else:
        class NanKin:
            t0 = w.t0

            def at(self, t):
                from visfm_gtsam.kinematics import KinematicTerms
                n = np.atleast_1d(t).shape[0]
                R = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
                return KinematicTerms(np.zeros(n), R, np.full((n, 3), np.nan), np.zeros((n, 3, 3)))
        kw["kinematics"] = NanKin()
    return (lambda: solver(w, **kw)), f"{solver.__name__}:{k}"


def _m_configs(rng, imu, obs, cam):
    k = int(rng.integers(6))
    if k == 0:
        f = str(rng.choice(["min_frames", "min_points"]))
        v = [0, -1, 2.5, "3", True][int(rng.integers(5))]
        return (lambda: QualityGates(**{f: v})), f"QualityGates:{f}"
    if k == 1:
        f = str(rng.choice(["min_acc_excitation", "min_parallax_deg", "max_cond", "min_cheirality",
                            "max_gravity_deviation", "max_acc_bias", "static_max_rotation_deg"]))
        v = [-1.0, np.nan, "1", None, 0.5 if f == "max_cond" else 2.0][int(rng.integers(5))]
        if v == 2.0 and f != "min_cheirality":
            v = -2.0
        return (lambda: QualityGates(**{f: v})), f"QualityGates:{f}"
    if k == 2:
        f = str(rng.choice(["n_sigma", "floor_px", "focal_px", "consensus_threshold_px"]))
        v = [-1.0, np.nan, "2", None][int(rng.integers(4))]
        return (lambda: OutlierConfig(**{f: v})), f"OutlierConfig:{f}"
    if k == 3:
        f = str(rng.choice(["max_iterations", "ransac_trials", "ransac_sample_tracks", "seed"]))
        v = [-1, 1.5, "2", True][int(rng.integers(4))]
        return (lambda: OutlierConfig(**{f: v})), f"OutlierConfig:{f}"
    if k == 4:
        f = str(rng.choice(["min_track_inlier_fraction", "max_outlier_fraction"]))
        v = [-0.1, 1.5, np.inf][int(rng.integers(3))]
        return (lambda: OutlierConfig(**{f: v})), f"OutlierConfig:{f}"
    imu_d = ImuData(**imu)
    j = int(rng.integers(5))
    args = [("imu", 0.0, 0.3), (imu_d, 0.3, 0.1), (imu_d, 0.0, 5.0), (imu_d, np.nan, 0.3), (imu_d, 0.0, 0.3)][j]
    gb = np.zeros(2) if j == 4 else None
    return (lambda: ImuKinematics(*args, gyro_bias=gb)), f"ImuKinematics:{j}"


MALFORMED_KINDS = (_m_imu, _m_camera, _m_rig, _m_obs, _m_bearings, _m_pixels, _m_window, _m_solver, _m_configs)


def random_malformed_call(rng: np.random.Generator) -> tuple[Callable[[], object], str]:
    """(thunk, label): calling the thunk must raise InputError."""
    imu, obs, cam = _base(rng)
    make = MALFORMED_KINDS[int(rng.integers(len(MALFORMED_KINDS)))]
    return make(rng, imu, obs, cam)
