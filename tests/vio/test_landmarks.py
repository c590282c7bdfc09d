"""The smoother's landmark step (visfm_gtsam.vio.landmarks): the outlier gate on graph landmarks and the
admission of held-back tracks, on exact geometry."""

import gtsam
import numpy as np

from visfm_gtsam.vio.landmarks import Landmarks, triangulate_midpoint
from visfm_gtsam.vio.smoother import SmootherConfig

F = 400.0                                     # focal length, px
CFG = SmootherConfig()                        # outlier_px 15, lm_min_obs 3, lm_max_reproj_px 3
B_P_C = [gtsam.Pose3(), gtsam.Pose3(gtsam.Rot3(), np.array([0.11, 0.0, 0.0]))]   # body_P_sensor of cam0, cam1


def _pose(k):
    """World <- body at keyframe k: a sideways walk with a slow turn (camera looks along +z)."""
    return gtsam.Pose3(gtsam.Rot3.Yaw(0.02 * k), np.array([0.3 * k, 0.0, 0.0]))


def _xy(k, cam, pt):
    pc = (_pose(k).compose(B_P_C[cam])).transformTo(pt)
    return pc[:2] / pc[2]


def test_outlier_gate_refuses_what_reprojects_beyond_outlier_px_and_nothing_else():
    rng = np.random.default_rng(0)
    pts = {p: np.array([rng.uniform(-2, 2), rng.uniform(-1.5, 1.5), rng.uniform(4, 9)]) for p in range(40)}
    lm = Landmarks(CFG, [F, F], fixed_lag=False)
    for p in pts:
        lm.add_graph_landmark(p, 0)
    k = 1
    cam, pid, xy, sensor = [], [], [], []
    off = {}                                  # point id -> pixel offset of its camera-0 observation
    for p, pt in pts.items():
        for c in (0, 1):
            e = 0.0
            if c == 0:
                e = (rng.uniform(16, 40) if p % 4 == 0 else rng.uniform(0, 14)) * rng.choice([-1, 1])
                off[p] = e
            cam.append(c)
            pid.append(p)
            xy.append(_xy(k, c, pt) + np.array([e / F, 0.0]))
            sensor.append(B_P_C[c])
    adm = lm.observe(k, np.array(cam), np.array(pid), np.array(xy), sensor, {0: 0.0, 1: 0.1}, _pose(k),
                     lambda kk: _pose(kk), lambda p: pts[p])
    far = {p for p, e in off.items() if abs(e) > CFG.outlier_px}
    assert len(far) == 10 and adm.rejected == len(far)
    kept = [(p, c) for (_, c, _, p, _) in adm.factors]
    assert sorted(kept) == sorted([(p, 0) for p in pts if p not in far] + [(p, 1) for p in pts])
    assert adm.new_points == {}


def test_a_track_admitted_at_a_keyframe_gates_its_other_cameras_there():
    """A held-back track reaches lm_min_obs with its camera-0 observation and is triangulated; its camera-1
    observation of the same keyframe is then gated against the new point: kept when right, refused when 30 px off."""
    pt = np.array([0.4, -0.2, 6.0])
    kf_t = {1: 0.1, 2: 0.2, 3: 0.3}
    for cam1_px, rejected in ((0.0, 0), (30.0, 1)):
        lm = Landmarks(CFG, [F, F], fixed_lag=False)
        for k in (1, 2):
            adm = lm.observe(k, np.array([0]), np.array([7]), np.array([_xy(k, 0, pt)]), [B_P_C[0]], kf_t, _pose(k),
                             _pose, lambda p: None)
            assert adm.factors == [] and adm.new_points == {}       # held back: 1, then 2 of lm_min_obs = 3
        xy = np.array([_xy(3, 0, pt), _xy(3, 1, pt) + np.array([cam1_px / F, 0.0])])
        adm = lm.observe(3, np.array([0, 1]), np.array([7, 7]), xy, B_P_C, kf_t, _pose(3), _pose, lambda p: None)
        np.testing.assert_allclose(adm.new_points[7], pt, atol=1e-9)   # exact views: the midpoint is the point
        assert adm.rejected == rejected
        want = [(0, 1), (0, 2), (0, 3)] + ([(1, 3)] if not rejected else [])
        assert [(c, k) for (_, c, k, _, _) in adm.factors] == want


def test_triangulation_takes_pose_matrices_or_poses_alike():
    pt = np.array([0.4, -0.2, 6.0])
    T = [_pose(k).compose(B_P_C[c]) for k in (1, 2, 3) for c in (0, 1)]
    xy = [T_.transformTo(pt)[:2] / T_.transformTo(pt)[2] for T_ in T]
    a = triangulate_midpoint(T, xy, [F] * 6, CFG)
    b = triangulate_midpoint(np.array([T_.matrix() for T_ in T]), xy, [F] * 6, CFG)
    np.testing.assert_allclose(a, pt, atol=1e-9)
    assert np.array_equal(a, b)
    # one centre for every view: no baseline, refused
    assert triangulate_midpoint([T[0]] * 3, [xy[0]] * 3, [F] * 3, CFG) is None
