"""Random inputs for fuzzing the GTSAM side (tests/test_fuzz_graph.py, scripts/fuzz_pipeline.py).

* :func:`random_refine_case`: a random *valid* refinement -- a window of
  :func:`harness_closed_form.random_window` (every motion, rig and shutter
  kind, wrong matches, raw random tracks) or a named degenerate scene, a
  closed-form seed with random gates and solver options (``ok=False`` seeds
  included), and a random graph / LM configuration.  :func:`check_refine`
  runs it and lists contract violations: ``refine`` must return a
  :class:`RefineResult` (an InputError only for a seed without finite
  numbers or negative point ids), ``ok=True`` only with a finite state and, when marginals were
  asked for, finite positive-definite covariances.
* :func:`random_malformed_graph_call`: one random caller mistake against one
  public entry point of ``visfm_gtsam.graph`` (configs, build_graph, refine,
  export_for_smoother, VioSmoother.from_state / from_refine / add_imu /
  add_frame / predict) or ``visfm_gtsam.vio`` (configs, VioPipeline,
  run_vio, initialise_window, init_at); it must raise :class:`InputError`.

The valid objects the malformed calls start from are built once
(:class:`GraphFuzzBase`, ~1 s); everything else is drawn from ``rng``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from visfm_gtsam.closed_form import NO_GATES, OutlierConfig, solve_o2o, solve_p2o
from visfm_gtsam.errors import InputError
from visfm_gtsam.graph import (GraphConfig, ImuNoiseModel, RefineConfig, RefineResult, build_graph,
                               export_for_smoother, refine)
from visfm_gtsam.vio.keyframes import KeyframeConfig
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
from visfm_gtsam.cli.init import init_at
from visfm_gtsam.vio import InitPolicyConfig, VioConfig, VioPipeline, initialise_window, run_vio
from visfm_gtsam.types import ClosedFormResult, Frame, Observations, Status, Window
from visfm_gtsam.sim.degenerate import DEGENERATE_SCENES, degenerate_scene
from harness_closed_form import random_window
from visfm_gtsam.sim.scene import ImuNoise

__all__ = ["RefineCase", "random_refine_case", "check_refine", "GraphFuzzBase", "random_malformed_graph_call"]


@dataclass(frozen=True, eq=False)
class RefineCase:
    window: Window
    seed: ClosedFormResult
    config: RefineConfig
    label: str

    @property
    def seed_finite(self) -> bool:
        s = self.seed
        return bool(all(np.all(np.isfinite(x)) for x in (s.v0, s.g0, s.acc_bias, s.gyro_bias))
                    and np.linalg.norm(s.g0) > 1e-6)


def random_refine_case(rng: np.random.Generator) -> RefineCase:
    if rng.random() < 0.25:
        name = str(rng.choice(DEGENERATE_SCENES))
        stereo = bool(rng.random() < 0.5)
        sw = degenerate_scene(name, stereo=stereo, rng=rng, sigma_px=float(rng.choice([0.0, 0.3, 1.0])),
                              imu_noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3),
                              start=int(rng.integers(5, 40)))
        w, label = sw.window, f"scene:{name}:{'stereo' if stereo else 'mono'}"
    else:
        w, label = random_window(rng)
        o = w.obs
        if o.point_id.min() < 0 and rng.random() < 0.9:  # mostly ids usable as landmark keys L(id)
            w = w.with_obs(Observations(o.t, o.cam, o.point_id - o.point_id.min(), o.xy, o.frame_t))
    solver = solve_p2o if rng.random() < 0.7 else solve_o2o
    seed = solver(w, acc_bias=bool(rng.random() < 0.2),
                  gates=[None, NO_GATES, NO_GATES][int(rng.integers(3))],
                  outliers=OutlierConfig() if rng.random() < 0.2 else None,
                  gravity=9.81 if rng.random() < 0.9 else None)
    n = len(w.obs)
    include = None if rng.random() < 0.8 else rng.random(n) < float(rng.uniform(0.3, 1.0))
    graph = GraphConfig(pixel_sigma=float(rng.choice([0.3, 1.0, 3.0])),
                        cauchy_k=None if rng.random() < 0.2 else float(rng.uniform(0.5, 5.0)),
                        estimate_gyro_bias=bool(rng.random() < 0.7), estimate_acc_bias=bool(rng.random() < 0.7),
                        min_track_length=int(rng.integers(2, 5)), min_parallax_deg=float(rng.choice([0.0, 0.5, 2.0])),
                        include=include)
    config = RefineConfig(graph=graph, max_iterations=int(rng.integers(0, 12)),
                          relative_tol=float(10 ** rng.uniform(-9, -3)), absolute_tol=float(10 ** rng.uniform(-9, -3)),
                          compute_marginals=bool(rng.random() < 0.7),
                          state_tol=None if rng.random() < 0.5 else float(10 ** rng.uniform(-5, -2)))
    return RefineCase(w, seed, config, f"{label}:{solver.__name__}:seed_{seed.status.value}")


def _cov_ok(c: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(c)) and np.allclose(c, c.T, rtol=1e-6, atol=1e-12 * np.abs(c).max())
                and np.linalg.eigvalsh(0.5 * (c + c.T)).min() > 0)


def check_refine(case: RefineCase) -> list[str]:
    """Run ``refine`` on the case; contract violations (empty list = fine).  Other exceptions propagate."""
    try:
        rr = refine(case.window, case.seed, case.config)
    except InputError as exc:
        if exc.field == "window.obs.point_id" and case.window.obs.point_id.min() < 0:
            return []  # landmark keys L(id) need non-negative ids: a documented refusal
        if case.seed_finite:
            return [f"InputError for a finite seed: {exc}"]
        return [] if exc.field.startswith("seed.") else [f"InputError not about the seed: {exc}"]
    if not case.seed_finite:
        return ["no InputError for a seed without finite numbers"]
    bad = []
    if not isinstance(rr, RefineResult):
        return [f"not a RefineResult: {type(rr).__name__}"]
    if rr.ok != (rr.status is Status.OK):
        bad.append("ok disagrees with status")
    if rr.iterations != len(rr.trace) - 1:
        bad.append("iterations disagrees with the trace")
    if rr.ok:
        for name in ("v0", "g0", "acc_bias", "gyro_bias", "points"):
            if not np.all(np.isfinite(getattr(rr, name))):
                bad.append(f"non-finite {name} with ok=True")
        if rr.reason:
            bad.append("reason set with ok=True")
        if abs(np.linalg.norm(rr.g0) - rr.window_graph.gravity) > 1e-6 * rr.window_graph.gravity:
            bad.append("|g0| differs from the graph's gravity")
        if rr.point_ids.shape[0] == 0:
            bad.append("ok=True without a landmark")
        if case.config.compute_marginals:
            for name in ("cov_pose0", "cov_velocity0", "cov_bias0", "cov_pose_last", "cov_velocity_last",
                         "cov_bias_last"):
                if not _cov_ok(getattr(rr, name)):
                    bad.append(f"{name} not finite positive definite with ok=True")
    elif not rr.reason:
        bad.append("no reason with ok=False")
    return bad


# ---------------------------------------------------------------- malformed


class GraphFuzzBase:
    """Valid objects for the malformed calls: a 4 s stereo stream, a refined window and a recording."""

    def __init__(self, seed: int = 0):
        from visfm_gtsam.recording import Recording
        from visfm_gtsam.sim.stream import simulate_stream

        rng = np.random.default_rng(seed)
        self.stream = s = simulate_stream(rng, duration=4.0, sigma_px=0.5, n_landmarks=1500)
        self.window = s.window(10, 7, 3)
        self.seed = solve_p2o(self.window)
        self.result = refine(self.window, self.seed, RefineConfig(graph=GraphConfig(pixel_sigma=0.5)))
        if not self.result.ok:  # pragma: no cover - the base scene is a good one
            raise RuntimeError(f"base refinement failed: {self.result.reason}")
        self.recording = Recording(name="sim", imu=s.imu, rig=s.rig, frames=list(s.frames), t0_abs=0.0, truth=None,
                                   source="sim", path=Path("sim"))

    def smoother(self) -> VioSmoother:
        return VioSmoother.from_refine(self.result, self.window, SmootherConfig(pixel_sigma=0.5))

    def next_frame(self) -> Frame:
        i = int(np.searchsorted(self.stream.frame_times, self.result.keyframe_times[-1], side="right"))
        return self.stream.frames[i]


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


BAD_REALS = (float("nan"), float("inf"), -1.0, 0.0, "1.0", None, True, [1.0], np.array([1.0, 2.0]))
BAD_FLAGS = ("yes", "no", 1, 0, None, 1.0, [True])


def _bad_real(rng, allow_zero=False, allow_negative=False):
    while True:
        v = _pick(rng, BAD_REALS)
        if isinstance(v, float) and ((v == 0.0 and allow_zero) or (v < 0 and allow_negative)):
            continue
        return v


def _m_configs(rng, base):
    k = int(rng.integers(8))
    if k == 0:
        f = str(rng.choice(["gyro_noise_density", "acc_noise_density", "gyro_random_walk", "acc_random_walk",
                            "integration_sigma"]))
        v = _bad_real(rng, allow_zero=f != "integration_sigma")  # zero densities: a noise-free simulation
        return (lambda: ImuNoiseModel(**{f: v})), f"ImuNoiseModel:{f}"
    if k == 1:
        f = str(rng.choice(["pixel_sigma", "gyro_bias_sigma", "acc_bias_sigma", "hold_sigma", "gauge_position_sigma",
                            "gauge_yaw_sigma", "tilt_sigma", "default_focal", "cauchy_k", "min_parallax_deg"]))
        v = _bad_real(rng, allow_zero=f == "min_parallax_deg")
        if f == "cauchy_k" and v is None:
            v = "2"
        return (lambda: GraphConfig(**{f: v})), f"GraphConfig:{f}"
    if k == 2:
        f = str(rng.choice(["estimate_gyro_bias", "estimate_acc_bias", "min_track_length", "imu", "include"]))
        v = {"min_track_length": _pick(rng, [1, 0, 2.0, "3", True]), "imu": _pick(rng, [None, {}, "adis"]),
             "include": _pick(rng, ["all", np.ones((3, 2), bool), np.ones(4), [1, 0, 1]])}.get(f, _pick(rng, BAD_FLAGS))
        return (lambda: GraphConfig(**{f: v})), f"GraphConfig:{f}"
    if k == 3:
        f = str(rng.choice(["graph", "max_iterations", "relative_tol", "absolute_tol", "lambda_initial",
                            "compute_marginals", "state_tol"]))
        v = {"graph": _pick(rng, [None, {}, GraphConfig]), "max_iterations": _pick(rng, [-1, 2.5, "10", True]),
             "compute_marginals": _pick(rng, BAD_FLAGS)}.get(f, _bad_real(rng))
        if f == "state_tol" and v is None:
            v = 0.0
        return (lambda: RefineConfig(**{f: v})), f"RefineConfig:{f}"
    if k == 4:
        f = str(rng.choice(["pixel_sigma", "prior_inflate", "kf_min_dt", "kf_max_dt", "kf_parallax_deg",
                            "lm_min_parallax_deg", "lm_max_reproj_px", "lm_min_depth", "lm_max_depth", "outlier_px",
                            "relinearize_threshold", "zero_velocity_sigma", "default_focal", "kf_track_ratio",
                            "cauchy_k", "seed", "lm_min_obs", "relinearize_skip", "extra_updates", "imu"]))
        v = {"kf_track_ratio": _pick(rng, [-0.1, 1.5, np.nan, "0.5"]), "cauchy_k": _pick(rng, [0.0, -1.0, "2"]),
             "seed": _pick(rng, ["graphs", None, 1]), "lm_min_obs": _pick(rng, [1, 0, 3.0, "3"]),
             "relinearize_skip": _pick(rng, [-1, 1.5, True]), "extra_updates": _pick(rng, [-2, "1", 0.5]),
             "imu": _pick(rng, [None, GraphConfig()]), "kf_max_dt": _pick(rng, [0.05, np.nan, "1"])}.get(
            f, _bad_real(rng))
        if f.startswith("kf_"):  # the keyframe rules: section smoother.keyframes
            return (lambda: SmootherConfig(keyframes=KeyframeConfig(**{f[3:]: v}))), f"KeyframeConfig:{f[3:]}"
        return (lambda: SmootherConfig(**{f: v})), f"SmootherConfig:{f}"
    if k == 5:
        f = str(rng.choice(["window_frames", "window_stride", "try_every", "solver", "estimate_gyro_bias", "acc_bias",
                            "gates", "refine", "static_init", "static_window", "static_acc_std", "static_gyro_std",
                            "static_px", "max_attempts"]))
        v = {"window_frames": _pick(rng, [2, 0, 5.0, "10"]), "window_stride": _pick(rng, [0, -1, 1.5, None]),
             "try_every": _pick(rng, [0, True, "2"]), "solver": _pick(rng, ["P2O", "p3o", None, 1]),
             "gates": _pick(rng, [None, {}, "default"]), "refine": _pick(rng, [None, GraphConfig(), {}]),
             "max_attempts": _pick(rng, [-1, 2.5, "3", True])}.get(f)
        if v is None and f not in ("window_stride", "solver", "gates", "refine"):
            v = _pick(rng, BAD_FLAGS) if f in ("estimate_gyro_bias", "acc_bias", "static_init") else _bad_real(rng)
        return (lambda: InitPolicyConfig(**{f: v})), f"InitPolicyConfig:{f}"
    if k == 6:
        f = str(rng.choice(["init", "smoother", "imu", "frontend"]))
        v = {"init": _pick(rng, [None, {}, SmootherConfig()]), "smoother": _pick(rng, [None, {}, InitPolicyConfig()])
             }.get(f, _bad_real(rng))
        return (lambda: VioConfig(**{f: v})), f"VioConfig:{f}"
    v = _pick(rng, BAD_REALS[:5])
    return (lambda: export_for_smoother(base.result, **{str(rng.choice(["inflate", "min_sigma"])): v})), \
        "export_for_smoother"


def _bad_seed(rng, base):
    s, w = base.seed, base.window
    n = len(w.obs)
    k = int(rng.integers(10))
    if k == 0:
        return dataclasses.replace(s, v0=_pick(rng, [np.full(3, np.nan), np.zeros(2), "0", None])), "v0"
    if k == 1:
        return dataclasses.replace(s, g0=_pick(rng, [np.zeros(3), np.array([0, 0, np.inf]), np.zeros(4)])), "g0"
    if k == 2:
        return dataclasses.replace(s, depths=s.depths[: int(rng.integers(0, n))]), "depths short"
    if k == 3:
        return dataclasses.replace(s, depths=np.r_[s.depths, 1.0]), "depths long"
    if k == 4:
        return dataclasses.replace(s, points=s.points[:, :2]), "points shape"
    if k == 5:
        m = s.point_ids.shape[0]
        return dataclasses.replace(s, points=s.points[: int(rng.integers(0, m))]), "points count"
    if k == 6:
        ids = s.point_ids.copy()
        ids[-1] = ids[0]
        return dataclasses.replace(s, point_ids=ids), "duplicate ids"
    if k == 7:
        return dataclasses.replace(s, inliers=_pick(rng, [np.ones(n - 1, bool), np.ones(n), np.ones((n, 1), bool)])), \
            "inliers"
    if k == 8:
        return dataclasses.replace(s, t0=s.t0 + float(rng.choice([-0.5, 0.05, np.nan]))), "t0"
    return dataclasses.replace(s, acc_bias=_pick(rng, [np.full(3, np.nan), np.zeros(6), "zero"])), "acc_bias"


def _m_refine(rng, base):
    k = int(rng.integers(6))
    w = base.window
    if k == 0:
        bad, what = _bad_seed(rng, base)
        f = build_graph if rng.random() < 0.3 else refine
        return (lambda: f(w, bad)), f"{f.__name__}:seed {what}"
    if k == 1:
        other = base.stream.window(int(rng.integers(20, 40)), int(rng.integers(3, 8)), 2)
        return (lambda: refine(other, base.seed)), "refine:another window's seed"
    if k == 2:
        v = _pick(rng, ["window", None, base.window.obs, base.seed])
        return (lambda: refine(v, base.seed)), "refine:window"
    if k == 3:
        v = _pick(rng, ["seed", None, base.result, {}])
        return (lambda: build_graph(w, v)), "build_graph:seed"
    if k == 4:
        v = _pick(rng, [{}, GraphConfig(), "cfg"])
        cfg = GraphConfig(include=np.ones(int(rng.integers(1, len(w.obs))), bool))
        if rng.random() < 0.5:
            return (lambda: build_graph(w, base.seed, cfg)), "build_graph:include size"
        return (lambda: refine(w, base.seed, v)), "refine:config"
    v = _pick(rng, ["truth", 1.0, base.seed.diagnostics])
    return (lambda: refine(w, base.seed, RefineConfig(max_iterations=1), truth=v)), "refine:truth"


def _m_smoother(rng, base):
    k = int(rng.integers(9))
    rig = base.stream.rig
    args = dict(t=1.0, R_wb=np.eye(3), p_w=np.zeros(3), v_w=np.zeros(3), acc_bias=np.zeros(3), gyro_bias=np.zeros(3))
    if k == 0:
        f = str(rng.choice(list(args)))
        args[f] = {"t": _pick(rng, [np.nan, "1", None, [1.0]]),
                   "R_wb": _pick(rng, [2 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.eye(4), np.full((3, 3), np.nan)])
                   }.get(f, _pick(rng, [np.zeros(2), np.array([np.nan, 0, 0]), "0", None]))
        return (lambda: VioSmoother.from_state(rig, **args)), f"from_state:{f}"
    if k == 1:
        if rng.random() < 0.2:
            r = _pick(rng, ["rig", rig.cameras, None])
            return (lambda: VioSmoother.from_state(r, **args)), "from_state:rig"
        kw = _pick(rng, [dict(sigmas=(0.1,) * int(rng.choice([0, 3, 8, 10]))), dict(sigmas=(0.1,) * 8 + (-1.0,)),
                         dict(sigmas="0.1"), dict(imu="imu"), dict(config={}), dict(gravity=_bad_real(rng))])
        return (lambda: VioSmoother.from_state(rig, **args, **kw)), "from_state:kw"
    if k == 2:
        other = base.stream.window(int(rng.integers(20, 40)), 5, 2)
        v = _pick(rng, [other, "window", None])
        return (lambda: VioSmoother.from_refine(base.result, v)), "from_refine:window"
    if k == 3:
        failed = dataclasses.replace(base.result, ok=False, status=Status.NOT_CONVERGED, reason="x")
        v = _pick(rng, ["result", failed, base.seed])
        return (lambda: VioSmoother.from_refine(v, base.window)), "from_refine:result"
    sm = base.smoother()
    fr = base.next_frame()
    if k == 4:
        t = np.array([base.stream.imu.t[-1] + 0.01, base.stream.imu.t[-1] + 0.02])
        g, a = np.zeros((2, 3)), np.tile([0, 0, 9.81], (2, 1))
        j = int(rng.integers(4))
        call = [lambda: sm.add_imu(t[::-1], g, a), lambda: sm.add_imu(t, g[:1], a),
                lambda: sm.add_imu(t, np.where(np.eye(2, 3) > 0, np.nan, g), a), lambda: sm.add_imu(t.astype(str), g, a)
                ][j]
        return call, f"add_imu:{j}"
    if k == 5:
        return (lambda: sm.predict(_pick(rng, [np.nan, "1", None, -np.inf]))), "predict"
    d = dict(t=fr.t, cam=fr.cam, point_id=fr.point_id, xy=fr.xy, t_obs=fr.t_obs)
    n = len(fr)
    j = int(rng.integers(13))
    if j == 0:
        d["t"] = float(base.result.keyframe_times[-1]) - float(rng.choice([0.0, 0.05, 1.0]))
    elif j == 1:
        d["t"] = _pick(rng, [np.nan, "t", None])
    elif j == 2:
        d["cam"] = np.where(np.arange(n) == n // 2, int(rng.choice([-1, 2, 7])), fr.cam)
    elif j == 3:
        d["point_id"] = np.where(np.arange(n) == 1, fr.point_id[0], fr.point_id) if n > 1 else np.r_[fr.point_id, 0]
        d["cam"] = np.zeros(n, int)
    elif j == 4:
        d["xy"] = fr.xy[:, :1] if rng.random() < 0.5 else fr.xy[: n - 1]
    elif j == 5:
        xy = fr.xy.copy()
        xy[0, 0] = _pick(rng, [np.nan, np.inf, 1e6])
        d["xy"] = xy
    elif j == 6:
        d["t_obs"] = fr.t_obs - float(rng.uniform(0.01, 1.0))
    elif j == 7:
        d["t_obs"] = fr.t_obs + 100.0
    elif j == 8:
        d["point_id"] = fr.point_id + 0.5
    elif j == 9:
        d["t"] = base.stream.imu.t[-1] + float(rng.uniform(0.01, 10))
        d["t_obs"] = None
    elif j == 10:
        return (lambda: sm.add_frame(**d, zero_velocity=_pick(rng, BAD_FLAGS))), "add_frame:zero_velocity"
    elif j == 11:
        d["cam"] = fr.cam.astype(float) + 0.25
    else:
        d["t_obs"] = _pick(rng, [np.full(n + 1, fr.t), "now", np.full(n, np.nan)])
    return (lambda: sm.add_frame(**d)), f"add_frame:{j}"


def _m_pipeline(rng, base):
    s = base.stream
    k = int(rng.integers(8))
    if k == 0:
        a = [s.rig, s.imu, VioConfig()]
        i = int(rng.integers(3))
        a[i] = _pick(rng, ["x", None, {}, s.frames[0]])
        return (lambda: VioPipeline(*a)), f"VioPipeline:{i}"
    if k == 1:
        fr = list(s.frames[:30])
        j = int(rng.integers(6))
        i = int(rng.integers(1, 12))  # before the first initialisation attempt
        if j == 0:
            fr[i], fr[i - 1] = fr[i - 1], fr[i]
        elif j == 1:
            fr.insert(i, fr[i - 1])
        elif j == 2:
            fr[i] = _pick(rng, ["frame", None, 3.0, {"t": 1.0}])
        elif j == 3:
            f = fr[5]
            fr[5] = Frame(f.t, np.full(len(f), len(s.rig)), f.point_id, f.xy, f.t_obs)
        elif j == 4:
            f = fr[7]
            fr[7] = Frame(f.t, np.zeros(len(f), int), np.zeros(len(f), int), f.xy, f.t_obs)
        else:
            return (lambda: run_vio(s.imu, s.rig, _pick(rng, ["frames", 3, None]))), "run_vio:frames"
        return (lambda: run_vio(s.imu, s.rig, fr)), f"run_vio:{j}"
    if k == 2:
        return (lambda: run_vio(s.imu, s.rig, s.frames[:5], progress=_pick(rng, [3, "tqdm", []]))), "run_vio:progress"
    if k == 3:
        return (lambda: run_vio(s.imu, s.rig, s.frames[:5], config=_pick(rng, [{}, SmootherConfig(), None]))), \
            "run_vio:config"
    if k == 4:
        kw = _pick(rng, [dict(solver="p3o"), dict(gravity=_pick(rng, [-9.81, 0.0, np.nan, "9.81", True])),
                         dict(estimate_gyro=_pick(rng, BAD_FLAGS)), dict(acc_bias="no"), dict(do_refine=1),
                         dict(refine_config={}), dict(gates={})])
        w = base.window if rng.random() < 0.8 else "window"
        return (lambda: initialise_window(w, **kw)), "initialise_window"
    rec = base.recording
    kw = _pick(rng, [dict(frames=int(rng.choice([0, 2, -3]))), dict(frames=5.0), dict(stride=0), dict(stride="2"),
                     dict(frames=len(rec.frames) + int(rng.integers(0, 10))), dict(solver="P2O"), dict(do_refine="y"),
                     dict(known_acc_bias=_pick(rng, ["0,0,0", [0.0, 0.0], [np.nan, 0.0, 0.0]])),
                     dict(recording="rec")])
    t0 = _pick(rng, [0.5, 0.5, 0.5, np.nan, -1.0, "1", 1e9]) if "recording" not in kw else 0.5
    kw.setdefault("recording", rec)
    return (lambda: init_at(None, t0, **kw)), "init_at"


MALFORMED_GRAPH_KINDS = (_m_configs, _m_refine, _m_smoother, _m_pipeline)


def random_malformed_graph_call(rng: np.random.Generator, base: GraphFuzzBase) -> tuple[Callable[[], object], str]:
    """(thunk, label): calling the thunk must raise InputError."""
    make = MALFORMED_GRAPH_KINDS[int(rng.integers(len(MALFORMED_GRAPH_KINDS)))]
    return make(rng, base)
