"""Reusing the window's landmarks in your own iSAM2, as a GTSAM user would (graph/export.py).

A landmark of the refined window re-observed once from the next keyframe is free along its
ray unless it comes with a prior: the hand-off's landmark priors make that first update
succeed, and without them it throws.
"""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, L, V, X

from visfm_gtsam import InputError, solve_p2o
from visfm_gtsam.graph import GraphConfig, RefineConfig, export_for_smoother, gravity_aligned_rotation, refine
from visfm_gtsam.graph.build import preintegrate
from visfm_gtsam.sim.scene import project_points

from conftest import make_sequence

PIXEL_SIGMA = 0.3
CAL = gtsam.Cal3_S2(1.0, 1.0, 0.0, 0.0, 0.0)  # normalized image coordinates, as graph/build.py


@pytest.fixture(scope="module")
def window():
    seq = make_sequence(seed=95, duration=4.0)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(1), sigma_px=PIXEL_SIGMA)
    rr = refine(sw.window, solve_p2o(sw.window), RefineConfig(graph=GraphConfig(pixel_sigma=PIXEL_SIGMA)))
    assert rr.ok, rr.reason
    return seq, sw, rr


def _truth_w(sw):
    """True landmark positions in the hand-off's world W (gravity-aligned, RCS origin and yaw), m."""
    return sw.truth.points @ gravity_aligned_rotation(sw.truth.g0).T


def _visible(seq, sw, h, t1, max_depth=np.inf):
    """Indices into the truth of exported landmarks seen by camera 0 at t1, and their normalized xy."""
    cam = seq.rig.cameras[0]
    uv, z = project_points(sw.traj, cam, sw.truth.points_w, np.full(sw.truth.point_ids.shape[0], t1))
    inside = (uv[:, 0] > 20) & (uv[:, 0] < cam.width - 20) & (uv[:, 1] > 20) & (uv[:, 1] < cam.height - 20)
    ok = inside & (z > 0.5) & (z < max_depth) & np.isin(sw.truth.point_ids, h.landmark_ids)
    xy = (uv - cam.K[:2, 2]) / np.diag(cam.K)[:2]
    return np.flatnonzero(ok), xy


def _next_keyframe(seq, sw, h, t1, rows, rng):
    """What a user adds for the next keyframe: a CombinedImuFactor from the preintegrated IMU and one
    projection factor per re-observed window landmark (rows into the truth), with initial values."""
    k = h.index
    pim = preintegrate(seq.imu, h.time, t1, h.params, h.bias)
    pred = pim.predict(h.navstate, h.bias)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.CombinedImuFactor(X(k), V(k), X(k + 1), V(k + 1), B(k), B(k + 1), pim))
    values.insert(X(k + 1), pred.pose())
    values.insert(V(k + 1), pred.velocity())
    values.insert(B(k + 1), h.bias)
    cam = seq.rig.cameras[0]
    noise = gtsam.noiseModel.Isotropic.Sigma(2, PIXEL_SIGMA / cam.K[0, 0])
    _, xy = _visible(seq, sw, h, t1)
    for n in rows:
        z = xy[n] + rng.normal(0.0, PIXEL_SIGMA / cam.K[0, 0], 2)
        graph.add(gtsam.GenericProjectionFactorCal3_S2(z, noise, X(k + 1), L(int(sw.truth.point_ids[n])), CAL,
                                                       False, False, gtsam.Pose3(cam.T_imu_cam)))
    return graph, values


def test_isam2_reuses_a_window_landmark_with_one_new_observation(window):
    seq, sw, rr = window
    h = export_for_smoother(rr)
    assert h.landmark_ids.shape[0] == rr.point_ids.shape[0] == h.landmark_priors.size() == 100
    assert h.dropped_landmark_ids.shape == (0,) and h.landmark_note == ""
    t1 = h.time + 0.1
    rows, _ = _visible(seq, sw, h, t1, max_depth=6.0)
    n = int(rows[0])
    j = int(sw.truth.point_ids[n])
    g, v = _next_keyframe(seq, sw, h, t1, [n], np.random.default_rng(7))
    # exactly the user's calls
    isam = gtsam.ISAM2()
    isam.update(h.priors, h.initial)
    isam.update(h.landmark_priors, h.landmark_initial)
    isam.update(g, v)
    est = isam.calculateEstimate()
    truth = _truth_w(sw)[n]
    m = int(np.searchsorted(h.landmark_ids, j))
    before = h.landmarks[m] - truth
    after = est.atPoint3(L(j)) - truth
    cov = h.landmark_covariances[m]
    # measured: 3.1 cm from the truth before and after (squared Mahalanobis 0.82)
    assert np.linalg.norm(after) < 0.05 and after @ np.linalg.solve(cov, after) < 3.0 ** 2
    assert np.linalg.norm(after) < np.linalg.norm(before) + 0.005
    R1, p1 = sw.truth.poses(sw.traj, [t1])
    R_w = gravity_aligned_rotation(sw.truth.g0)
    assert np.linalg.norm(est.atPose3(X(h.index + 1)).translation() - R_w @ p1[0]) < 0.02  # 1.9 mm measured
    v_true = R_w @ sw.truth.velocities(sw.traj, [t1])[0]
    assert np.linalg.norm(est.atVector(V(h.index + 1)) - v_true) < 0.02  # 7.3 mm/s measured


def test_without_the_landmark_prior_the_same_update_throws(window):
    seq, sw, rr = window
    h = export_for_smoother(rr, max_landmarks=0)
    assert h.landmark_priors.size() == 0 and h.landmark_elapsed == 0.0
    full = export_for_smoother(rr)
    t1 = h.time + 0.1
    rows, _ = _visible(seq, sw, full, t1, max_depth=6.0)
    n = int(rows[0])
    j = int(sw.truth.point_ids[n])
    g, v = _next_keyframe(seq, sw, h, t1, [n], np.random.default_rng(7))
    v.insert(L(j), h.values.atPoint3(L(j)))  # the window's estimate, no prior
    isam = gtsam.ISAM2()
    isam.update(h.priors, h.initial)
    with pytest.raises(RuntimeError, match="Indeterminate linear system"):
        isam.update(g, v)


def test_max_landmarks_keeps_those_seen_from_the_newest_keyframe_and_says_so(window):
    _, _, rr = window
    h = export_for_smoother(rr, max_landmarks=10)
    assert h.landmark_ids.shape == (10,) and np.all(np.diff(h.landmark_ids) > 0)
    assert h.landmark_priors.size() == 10 and h.landmark_initial.size() == 10
    assert h.landmarks.shape == (10, 3) and h.landmark_covariances.shape == (10, 3, 3)
    assert np.array_equal(np.union1d(h.landmark_ids, h.dropped_landmark_ids), rr.point_ids)
    assert h.dropped_landmark_ids.shape == (90,) and "90 over max_landmarks=10" in h.landmark_note
    index = gtsam.VariableIndex(rr.graph)
    newest = set(index.at(X(h.index)))
    assert all(newest & set(index.at(L(int(j)))) for j in h.landmark_ids)
    none = export_for_smoother(rr, max_landmarks=0)
    assert none.landmark_ids.shape == (0,) and none.landmarks.shape == (0, 3)
    assert "100 over max_landmarks=0" in none.landmark_note
    assert export_for_smoother(rr, max_landmarks=1000).landmark_ids.shape == (100,)


def test_landmark_priors_are_the_inflated_marginals_in_the_world_frame(window):
    _, _, rr = window
    h1 = export_for_smoother(rr, max_landmarks=20)
    h2 = export_for_smoother(rr, inflate=2.0, max_landmarks=20)
    m = gtsam.Marginals(rr.graph, rr.values)
    for n, j in enumerate(h1.landmark_ids):
        c = m.marginalCovariance(L(int(j)))
        assert np.allclose(h1.landmark_covariances[n], c, rtol=1e-6, atol=1e-15)
        assert np.allclose(h2.landmark_covariances[n], 2.0 * c, rtol=1e-6, atol=1e-15)
        assert np.allclose(h1.landmarks[n], rr.values.atPoint3(L(int(j))))
        f = h1.landmark_priors.at(n)
        assert isinstance(f, gtsam.PriorFactorPoint3) and f.keys()[0] == L(int(j))
        assert np.allclose(f.noiseModel().covariance(), h1.landmark_covariances[n], rtol=1e-6, atol=1e-15)
    # the floor: a min_sigma above every landmark sigma makes every prior that isotropic sigma
    big = export_for_smoother(rr, min_sigma=5.0, max_landmarks=3)
    assert np.allclose(big.landmark_covariances, 25.0 * np.eye(3))


def test_unavailable_marginals_are_left_out_and_counted(window, monkeypatch):
    _, _, rr = window
    ids = [int(j) for j in rr.point_ids[:3]]
    real = gtsam.Marginals

    class Partial:
        """gtsam.Marginals that fails for the first landmark and returns unusable matrices for two more."""

        def __init__(self, graph, values):
            self._m = real(graph, values)

        def marginalCovariance(self, key):
            if key == L(ids[0]):
                raise RuntimeError("\nIndeterminate linear system detected near variable l0")
            if key == L(ids[1]):
                return np.full((3, 3), np.nan)
            if key == L(ids[2]):
                return -np.eye(3)
            return self._m.marginalCovariance(key)

    monkeypatch.setattr(gtsam, "Marginals", Partial)
    h = export_for_smoother(rr)
    assert np.array_equal(h.dropped_landmark_ids, ids) and h.landmark_ids.shape == (97,)
    assert h.landmark_priors.size() == 97 and not np.isin(ids, h.landmark_ids).any()
    note = h.landmark_note
    assert note.startswith("3 of 100 landmarks without a prior")
    assert "1 no marginal (RuntimeError: Indeterminate" in note
    assert "1 marginal non-finite" in note and "1 marginal not positive definite" in note


def test_independent_priors_drop_the_pose_landmark_correlation_and_inflate_2_covers_a_pair(window):
    """The law of the module doc: diag(P_xx, P_ll) under-states the joint P by up to 2x, 2 diag(...) never."""
    _, _, rr = window
    m = gtsam.Marginals(rr.graph, rr.values)
    k = rr.n_keyframes - 1
    worst = []
    for j in rr.point_ids[::10]:
        P = m.jointMarginalCovariance(gtsam.KeyVector([X(k), L(int(j))])).fullMatrix()
        D = np.zeros_like(P)
        D[:6, :6], D[6:, 6:] = P[:6, :6], P[6:, 6:]
        w, U = np.linalg.eigh(D)
        Dm = (U / np.sqrt(w)) @ U.T
        lam = np.linalg.eigvalsh(Dm @ P @ Dm)
        worst.append(lam.max())
        assert lam.max() <= 2.0 + 1e-6  # 2 diag(P_xx, P_ll) - P >= 0
    assert min(worst) > 1.9  # measured 1.9999: the newest pose and the landmarks share the window's drift


def test_joint_prior_keeps_the_correlations_the_independent_priors_drop(window):
    """Next keyframe re-observing every visible window landmark: the joint prior matches the full window
    graph; independent priors are over-confident on the orientation (the numbers of the module doc)."""
    seq, sw, rr = window
    h = export_for_smoother(rr)
    t1 = h.time + 0.1
    rows, _ = _visible(seq, sw, h, t1)
    g, v = _next_keyframe(seq, sw, h, t1, rows, np.random.default_rng(3))
    k1 = h.index + 1
    # exact: the whole window graph plus the new factors
    full, full_v = gtsam.NonlinearFactorGraph(), gtsam.Values(h.values)
    full.push_back(h.graph)
    full.push_back(g)
    full_v.insert(v)
    exact = gtsam.LevenbergMarquardtOptimizer(full, full_v).optimize()
    sig_exact = np.sqrt(np.diag(gtsam.Marginals(full, exact).marginalCovariance(X(k1))))
    # joint prior in iSAM2
    jg, jv = h.joint_prior()
    assert jg.size() == 1 and jv.size() == 3 + h.landmark_ids.shape[0]
    isam = gtsam.ISAM2()
    isam.update(jg, jv)
    isam.update(g, v)
    isam.update()
    sig_joint = np.sqrt(np.diag(isam.marginalCovariance(X(k1))))
    p_joint = isam.calculateEstimate().atPose3(X(k1)).translation()
    # independent priors in iSAM2
    isam = gtsam.ISAM2()
    isam.update(h.priors, h.initial)
    isam.update(h.landmark_priors, h.landmark_initial)
    isam.update(g, v)
    isam.update()
    sig_indep = np.sqrt(np.diag(isam.marginalCovariance(X(k1))))
    # measured (69 landmarks): joint/exact 0.98-1.00; independent/exact orientation 0.13-0.15
    assert rows.shape[0] > 50
    assert np.all(np.abs(sig_joint / sig_exact - 1.0) < 0.05), sig_joint / sig_exact
    assert np.linalg.norm(p_joint - exact.atPose3(X(k1)).translation()) < 2e-3  # 0.21 mm measured
    assert np.all(sig_indep[:3] / sig_exact[:3] < 0.3), sig_indep / sig_exact


@pytest.mark.parametrize("value", [-1, True, 2.5, "10"])
def test_bad_max_landmarks_is_an_input_error(window, value):
    with pytest.raises(InputError) as e:
        export_for_smoother(window[2], max_landmarks=value)
    assert e.value.field == "max_landmarks"
