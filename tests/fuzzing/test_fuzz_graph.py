"""Robustness of the GTSAM side: graph, refinement, smoother and pipeline.

* random valid windows (every motion, rig and shutter kind, degenerate scenes,
  ok=False seeds, random graph/LM options) through build_graph/refine never
  raise and never return NaN or an unusable covariance with ok=True;
* random caller mistakes against every public entry point of
  visfm_gtsam.graph and visfm_gtsam.pipeline raise InputError;
* named degenerate windows come back with an honest status;
* the smoother's reset path works when iSAM2 throws, and a rejected frame
  leaves the smoother as it was.

scripts/fuzz_pipeline.py runs the same generators longer.
"""

import dataclasses

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import L, X
from hypothesis import HealthCheck, given, settings, strategies as st

from visfm_gtsam import InputError, Observations, Rig, Status, solve_p2o
from visfm_gtsam.graph import GraphConfig, RefineConfig, build_graph, export_for_smoother, refine
from visfm_gtsam.vio import landmarks
from visfm_gtsam.vio.keyframes import KeyframeConfig
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
from visfm_gtsam.imu_noise import ImuNoiseModel
from visfm_gtsam.vio.config import ImuConfig, VioConfig
from visfm_gtsam.vio.pipeline import VioPipeline, run_vio
from visfm_gtsam.sim import ImuNoise, make_rig
from visfm_gtsam.sim.degenerate import degenerate_scene
from harness_graph import GraphFuzzBase, check_refine, random_malformed_graph_call, random_refine_case
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.types import Frame

FUZZ = dict(deadline=None, derandomize=True, database=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SEEDS = st.integers(0, 2**63 - 1)
NOISY = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3)


@pytest.fixture(scope="module")
def base():
    return GraphFuzzBase()


@settings(max_examples=300, **FUZZ)
@given(seed=SEEDS)
def test_random_valid_refinements_are_honest(seed):
    case = random_refine_case(np.random.default_rng(seed))
    assert check_refine(case) == [], case.label


@settings(max_examples=3000, **FUZZ)
@given(seed=SEEDS)
def test_malformed_graph_and_pipeline_calls_raise_input_error(seed, base):
    thunk, label = random_malformed_graph_call(np.random.default_rng(seed), base)
    try:
        thunk()
    except InputError as e:
        assert e.field and "expected" in str(e) and "got" in str(e), label
    else:
        raise AssertionError(f"{label}: no InputError")


@pytest.mark.parametrize("name, stereo, allowed", [
    ("static", False, {"not_converged", "numerical_failure", "too_few_points"}),
    ("constant_velocity", False, {"too_few_points", "not_converged", "numerical_failure"}),
    ("pure_rotation", False, {"not_converged", "numerical_failure", "too_few_points"}),
    ("few_points", False, {"not_converged", "numerical_failure", "too_few_points"}),
    ("same_bearing", False, {"not_converged", "numerical_failure", "too_few_points"}),
    ("static", True, {"ok"}),
    ("pure_rotation", True, {"ok"}),
    ("few_points", True, {"ok", "not_converged", "numerical_failure"}),
])
def test_degenerate_windows_refine_honestly(name, stereo, allowed):
    """A single camera that cannot see scale never gets ok=True; a stereo rig does, with usable covariances."""
    sw = degenerate_scene(name, stereo=stereo, rng=np.random.default_rng(4), imu_noise=NOISY)
    rr = refine(sw.window, solve_p2o(sw.window))     # the seed's own status is ignored by refine
    assert rr.status.value in allowed, (rr.status, rr.reason)
    if rr.ok:
        assert np.all(np.isfinite(rr.v0)) and np.linalg.norm(rr.v0 - sw.truth.v0) < 0.2
        for c in (rr.cov_pose0, rr.cov_velocity0, rr.cov_bias_last):
            assert np.all(np.isfinite(c)) and np.linalg.eigvalsh(c).min() > 0
    else:
        assert rr.reason and np.all(np.isnan(rr.cov_velocity0))


def test_seed_without_landmarks_is_too_few_points(base):
    w, s = base.window, base.seed
    for bad in (dataclasses.replace(s, depths=-s.depths), dataclasses.replace(s, inliers=np.zeros(len(w.obs), bool)),
                dataclasses.replace(s, points=np.full_like(s.points, np.nan))):
        rr = refine(w, bad)
        assert not rr.ok and rr.status is Status.TOO_FEW_POINTS and "no landmark" in rr.reason
        assert rr.iterations == 0 and np.all(np.isfinite(rr.v0))


@pytest.mark.parametrize("make, field", [
    (lambda b: refine(b.stream.window(30, 5, 3), b.seed), "seed.t0"),
    (lambda b: refine(b.window, dataclasses.replace(b.seed, depths=b.seed.depths[:5])), "seed.depths"),
    (lambda b: refine(b.window, dataclasses.replace(b.seed, inliers=np.ones(3, bool))), "seed.inliers"),
    (lambda b: refine(b.window, dataclasses.replace(b.seed, g0=np.zeros(3))), "seed.g0"),
    (lambda b: refine(b.window, dataclasses.replace(b.seed, points=b.seed.points[:4])), "seed.points"),
    (lambda b: refine(b.window, b.seed, truth="truth"), "truth"),
    (lambda b: refine(b.window.with_obs(Observations(b.window.obs.t, b.window.obs.cam, b.window.obs.point_id - 10**6,
                                                     b.window.obs.xy, b.window.obs.frame_t)),
                      b.seed), "window.obs.point_id"),
    (lambda b: GraphConfig(estimate_gyro_bias="no"), "graph.estimate_gyro_bias"),
    (lambda b: RefineConfig(compute_marginals=1), "refine.compute_marginals"),
    (lambda b: export_for_smoother(b.result, inflate="2"), "inflate"),
    (lambda b: SmootherConfig(keyframes=KeyframeConfig(track_ratio=2.0)), "smoother.keyframes.track_ratio"),
    (lambda b: SmootherConfig(imu=None), "smoother.imu"),
    (lambda b: VioSmoother.from_state(b.stream.rig, np.nan, np.eye(3), *[np.zeros(3)] * 4), "t"),
    (lambda b: VioSmoother.from_state(b.stream.rig, 0.0, 2 * np.eye(3), *[np.zeros(3)] * 4), "R_wb"),
    (lambda b: VioSmoother.from_state(b.stream.rig, 0.0, np.eye(3), *[np.zeros(3)] * 4, sigmas=(0.1,) * 3), "sigmas"),
    (lambda b: VioSmoother.from_refine(b.result, b.stream.window(30, 5, 3)), "window"),
    (lambda b: b.smoother().predict("later"), "t"),
    (lambda b: VioConfig(imu=ImuConfig(gravity=-9.81)), "imu.gravity"),
    (lambda b: GraphConfig(imu=ImuNoiseModel(gyro_noise_density=0.0)), "graph.imu"),
    (lambda b: ImuConfig(acc_noise_density=0.0), "imu.acc_noise_density"),
    (lambda b: VioConfig(init=None), "init"),
    (lambda b: run_vio(b.stream.imu, b.stream.rig, b.stream.frames[:5][::-1]), "frame.t"),
    (lambda b: run_vio(b.stream.imu, b.stream.rig, ["frame"]), "frame"),
    (lambda b: VioPipeline(b.stream.rig, b.stream.imu).add_frame(None), "frame"),
])
def test_graph_and_pipeline_holes_are_input_errors(make, field, base):
    with pytest.raises(InputError) as e:
        make(base)
    assert e.value.field == field, str(e.value)


def test_unsorted_seed_ids_are_accepted(base):
    s = base.seed
    flipped = dataclasses.replace(s, point_ids=s.point_ids[::-1].copy(), points=s.points[::-1].copy())
    a, b = refine(base.window, s, RefineConfig(max_iterations=3)), refine(base.window, flipped,
                                                                          RefineConfig(max_iterations=3))
    assert np.allclose(a.v0, b.v0) and np.array_equal(a.point_ids, b.point_ids)


def test_rejected_frame_leaves_the_smoother_unchanged_and_empty_frames_are_valid(base):
    sm = base.smoother()
    fr = base.next_frame()
    before = (list(sm._kf_times), dict(sm.stats))
    for kw in (dict(t_obs=fr.t_obs + 100.0), dict(point_id=np.zeros(len(fr), int)), dict(t_obs=fr.t_obs - 1.0)):
        d = dict(t=fr.t, cam=fr.cam, point_id=fr.point_id, xy=fr.xy, t_obs=fr.t_obs)
        d.update(kw)
        with pytest.raises(InputError):
            sm.add_frame(**d)
        assert (list(sm._kf_times), dict(sm.stats)) == before
    est = sm.add_frame(fr.t, fr.cam, fr.point_id, fr.xy, fr.t_obs)
    assert np.all(np.isfinite(est.p_w))
    # a frame without observations: IMU prediction, or an IMU-only keyframe
    t = fr.t
    for _ in range(12):
        t += 0.05
        est = sm.add_frame(t, [], [], np.zeros((0, 2)))
        assert np.all(np.isfinite(est.p_w)) and np.all(np.isfinite(est.v_w))
    assert sm.stats["resets"] == 0 and np.all(np.isfinite(sm.covariance()["velocity"]))


def _twin_camera_stream():
    rig1 = make_rig(stereo=False)
    s = simulate_stream(np.random.default_rng(3), duration=3.0, sigma_px=0.5, rig=rig1, n_landmarks=1500)
    return s, Rig((rig1[0], rig1[0]))


def test_smoother_reset_path_after_an_indeterminate_update(monkeypatch):
    """Force a landmark seen only from one centre (two identical cameras) into iSAM2: it throws, the smoother is
    rebuilt from priors on the predicted state, counts the reset and carries on tracking."""
    s, twin = _twin_camera_stream()
    t0 = s.frames[0].t
    sm = VioSmoother.from_state(twin, t0, s.traj.rotation(t0)[0], s.traj.position(t0)[0], s.traj.velocity(t0)[0],
                                np.zeros(3), np.zeros(3), imu=s.imu, config=SmootherConfig(lm_min_obs=2))
    real_triangulate = landmarks.triangulate_midpoint

    def accept_the_degenerate_track(T_wc, xy, focal, config):
        centers = np.asarray(T_wc)[:, :3, 3]   # (n, 4, 4) world <- camera
        if np.abs(centers - centers[0]).max() == 0.0:  # every view from one centre: the twin cameras of one frame
            return T_wc[0][:3, :3] @ (np.array([xy[0][0], xy[0][1], 1.0]) * 5.0) + centers[0]
        return real_triangulate(T_wc, xy, focal, config)

    injected = False
    for f in s.frames[1:60]:
        cam, pid, xy = f.cam, f.point_id, f.xy
        if not injected and f.t >= 0.5:  # one track seen by both (identical) cameras of one frame
            monkeypatch.setattr(landmarks, "triangulate_midpoint", accept_the_degenerate_track)
            cam, pid, xy = np.r_[cam, 0, 1], np.r_[pid, 10**6, 10**6], np.r_[xy, [[0.01, 0.02], [0.01, 0.02]]]
        est = sm.add_frame(f.t, cam, pid, xy)
        if not injected and f.t >= 0.5 and est.keyframe:
            injected = True
            monkeypatch.setattr(landmarks, "triangulate_midpoint", real_triangulate)
            assert sm.stats["resets"] == 1
    assert injected and sm.stats["resets"] == 1
    assert sm.stats["landmarks_added"] > 10  # tracking resumed after the reset
    p_true = s.traj.position(est.t)[0]
    assert np.all(np.isfinite(est.p_w)) and np.linalg.norm(est.p_w - p_true) < 0.5
    cov = sm.covariance()
    assert np.all(np.isfinite(cov["pose"])) and np.all(np.isfinite(cov["velocity"]))
    assert sm.keyframe_states().t[0] >= 0.5  # keyframes before the reset are gone, as documented


def test_graph_seed_that_isam_refuses_starts_from_priors(base):
    """A refined graph iSAM2 cannot factor (a landmark with a single ray added by hand) -> priors start, one reset."""
    rr = refine(base.window, base.seed, RefineConfig(graph=GraphConfig(pixel_sigma=0.5)))
    pose = rr.values.atPose3(X(0))
    rr.values.insert(L(10**7), pose.transformFrom(np.array([0.0, 0.0, 5.0])))
    cam = base.window.rig[0]
    rr.graph.add(gtsam.GenericProjectionFactorCal3_S2(np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e-3), X(0),
                                                      L(10**7), gtsam.Cal3_S2(1, 1, 0, 0, 0), False, False,
                                                      gtsam.Pose3(cam.T_imu_cam)))
    sm = VioSmoother.from_refine(rr, base.window, SmootherConfig(seed="graph", pixel_sigma=0.5))
    assert sm.stats["resets"] == 1
    fr = base.next_frame()
    est = sm.add_frame(fr.t, fr.cam, fr.point_id, fr.xy, fr.t_obs)
    assert np.all(np.isfinite(est.p_w))


def test_pipeline_frames_in_order_and_valid(base):
    s = base.stream
    pipe = VioPipeline(s.rig, s.imu)
    pipe.add_frame(s.frames[0])
    f = s.frames[1]
    with pytest.raises(InputError, match="frame.t"):
        pipe.add_frame(s.frames[0])
    with pytest.raises(InputError, match="frame.cam"):
        pipe.add_frame(Frame(f.t, np.full(len(f), 5), f.point_id, f.xy))
    assert pipe.add_frame(f) is None  # the rejected frames were not kept


def test_build_graph_rejects_landmark_ids_gtsam_cannot_key(base):
    o = base.window.obs
    w = base.window.with_obs(Observations(o.t, o.cam, o.point_id + 2**56, o.xy, o.frame_t))
    with pytest.raises(InputError, match="L\\(point_id\\)"):
        build_graph(w, base.seed)
