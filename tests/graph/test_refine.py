"""GTSAM graph seeded from the closed form + LM refinement, against ground truth."""

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, L, V, X

from visfm_gtsam import NO_GATES, Observations, solve_o2o, solve_p2o
from visfm_gtsam.graph import GraphConfig, RefineConfig, build_graph, gravity_aligned_rotation, refine
from visfm_gtsam.sim import ImuNoise

from conftest import make_sequence


def test_gravity_aligned_rotation_keeps_rcs_yaw():
    g0 = np.array([0.5, -1.0, -9.7])
    g0 *= 9.81 / np.linalg.norm(g0)
    R = gravity_aligned_rotation(g0)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
    assert np.allclose(R @ g0, [0, 0, -9.81])
    x_w = R @ np.array([1.0, 0, 0])          # RCS x axis seen in W: no y component (same yaw)
    assert abs(x_w[1]) < 1e-12 and x_w[0] > 0


def test_graph_layout_keys_and_seed_propagation():
    seq = make_sequence(seed=91)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(0))
    seed = solve_p2o(sw.window)
    wg = build_graph(sw.window, seed)
    assert wg.keyframe_times.shape == (5,) and wg.n_imu_factors == 4
    assert wg.n_projection_factors == len(sw.window.obs)
    vals = wg.values
    for i in range(5):
        assert vals.exists(X(i)) and vals.exists(V(i)) and vals.exists(B(i))
    for j in wg.point_ids:
        assert vals.exists(L(int(j)))
    # initial keyframe states come from the closed form propagated through the IMU and match the truth
    R0, p0 = sw.truth.poses(sw.traj, wg.keyframe_times)
    v_true = sw.truth.velocities(sw.traj, wg.keyframe_times)
    for i in range(5):
        pose = vals.atPose3(X(i))
        p_rcs = wg.R_w_rcs.T @ pose.translation()
        # measured: at most 1.4e-6 m and 1.9e-5 m/s
        assert np.linalg.norm(p_rcs - p0[i]) < 3.5e-6
        assert np.linalg.norm(wg.R_w_rcs.T @ vals.atVector(V(i)) - v_true[i]) < 5e-5
    # every factor is zero at a noise-free seed, up to integration error
    assert wg.graph.error(vals) < 3.5e-3  # 1.35e-3 measured


def test_noise_free_refinement_keeps_the_exact_answer(backend):
    """No drift away from truth: what remains is the preintegration's second-order error."""
    drift = []
    for rate in (200.0, 800.0):
        seq = make_sequence(seed=71, imu_rate=rate)
        sw = seq.window(40, 5, 3, rng=np.random.default_rng(0))
        rr = refine(sw.window, solve_p2o(sw.window), RefineConfig(graph=GraphConfig(pixel_sigma=0.1)),
                    truth=sw.truth)
        assert rr.ok and rr.converged, rr.reason
        last = rr.trace[-1]
        drift.append(last.g_err_deg)
        if rate == 800.0:
            # measured (both backends): 1.5e-5 rel. velocity, 0.0044 deg, 1.2e-6 rel. points,
            # |b_a| 7.9e-4 m/s^2, |b_g| 1.0e-6 rad/s
            assert last.v_err < 4e-5 and last.g_err_deg < 0.011 and last.p_err < 3e-6
            assert np.linalg.norm(rr.acc_bias) < 2e-3 and np.linalg.norm(rr.gyro_bias) < 2.5e-6
    assert drift[0] > 10 * drift[1]  # second order in the IMU rate (0.070 vs 0.0044 deg: 15.9x)


def test_noisy_refinement_beats_the_closed_form_and_trace_is_monotone(backend):
    seq = make_sequence(seed=81, duration=13.0, noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3),
                        rng_seed=3)
    rng = np.random.default_rng(5)
    cf_v, cf_p, lm_v, lm_p = [], [], [], []
    cfg = RefineConfig(graph=GraphConfig(pixel_sigma=0.3), compute_marginals=False)
    for start in range(10, 310, 25):
        sw = seq.window(start, 5, 3, rng=rng, sigma_px=0.3)
        seed = solve_p2o(sw.window, gates=NO_GATES)
        rr = refine(sw.window, seed, cfg, truth=sw.truth)
        errs = [r.error for r in rr.trace]
        assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:])), errs
        assert rr.trace[0].iteration == 0 and np.allclose(rr.trace[0].v0, seed.v0, atol=1e-9)
        cf_v.append(rr.trace[0].v_err)
        cf_p.append(rr.trace[0].p_err)
        lm_v.append(rr.trace[-1].v_err)
        lm_p.append(rr.trace[-1].p_err)
    # measured means: velocity 0.0290 -> 0.0052, points 0.0262 -> 0.0165 (seed 81/3/5, both backends)
    assert np.mean(lm_v) < np.mean(cf_v) and np.mean(lm_p) < np.mean(cf_p), (np.mean(cf_v), np.mean(lm_v))
    assert np.mean(lm_v) < 0.013 and np.mean(lm_p) < 0.04, (np.mean(lm_v), np.mean(lm_p))


def _contaminate(window, frac, rng):
    o = window.obs
    n = len(o)
    idx = rng.choice(n, int(frac * n), replace=False)
    xy = o.xy.copy()
    xy[idx] = rng.uniform([-0.65, -0.5], [0.65, 0.5], (idx.size, 2))
    return window.with_obs(Observations(o.t, o.cam, o.point_id, xy, o.frame_t))


def test_cauchy_loss_survives_gross_outliers_where_gaussian_does_not(backend):
    seq = make_sequence(seed=81, duration=13.0)
    rng = np.random.default_rng(6)
    clean, cauchy, gauss = [], [], []
    cfg_c = RefineConfig(graph=GraphConfig(pixel_sigma=0.3, cauchy_k=2.0), compute_marginals=False)
    cfg_g = RefineConfig(graph=GraphConfig(pixel_sigma=0.3, cauchy_k=None), compute_marginals=False)
    for start in range(10, 300, 45):
        sw = seq.window(start, 5, 3, rng=rng, sigma_px=0.3)
        bad = _contaminate(sw.window, 0.10, rng)
        seed_bad = solve_p2o(bad, gates=NO_GATES)
        clean.append(refine(sw.window, solve_p2o(sw.window), cfg_c, truth=sw.truth).trace[-1].v_err)
        cauchy.append(refine(bad, seed_bad, cfg_c, truth=sw.truth).trace[-1].v_err)
        gauss.append(refine(bad, seed_bad, cfg_g, truth=sw.truth).trace[-1].v_err)
    # measured mean velocity errors: clean 0.0033, Cauchy 0.0053, Gaussian 2.38
    assert np.mean(cauchy) < 2 * np.mean(clean) and np.mean(cauchy) < 0.013, (np.mean(clean), np.mean(cauchy))
    assert np.mean(gauss) > 2 * np.mean(clean), (np.mean(clean), np.mean(gauss))


def test_held_biases_stay_at_the_seed_and_marginals_exist():
    seq = make_sequence(seed=92)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(1), sigma_px=0.3)
    seed = solve_p2o(sw.window)
    rr = refine(sw.window, seed, RefineConfig(graph=GraphConfig(estimate_gyro_bias=False, estimate_acc_bias=False,
                                                                pixel_sigma=0.3)))
    assert rr.ok
    assert np.allclose(rr.gyro_bias, seed.gyro_bias, atol=1e-5) and np.allclose(rr.acc_bias, seed.acc_bias, atol=1e-5)
    for c, n in ((rr.cov_pose0, 6), (rr.cov_velocity0, 3), (rr.cov_bias0, 6), (rr.cov_pose_last, 6)):
        assert c.shape == (n, n) and np.all(np.isfinite(c)) and np.all(np.linalg.eigvalsh(c) > 0)
    # the gauge: X0 position and yaw are pinned, tilt is free
    assert np.sqrt(rr.cov_pose0[3:, 3:].diagonal()).max() < 2e-4
    assert isinstance(rr.graph, gtsam.NonlinearFactorGraph) and isinstance(rr.values, gtsam.Values)


def test_refine_from_o2o_seed_converges_to_the_same_floor():
    seq = make_sequence(seed=93)
    sw = seq.window(40, 5, 3, rng=np.random.default_rng(2), sigma_px=0.3)
    cfg = RefineConfig(graph=GraphConfig(pixel_sigma=0.3), compute_marginals=False)
    a = refine(sw.window, solve_p2o(sw.window), cfg)
    b = refine(sw.window, solve_o2o(sw.window), cfg)
    assert a.converged and b.converged
    assert np.allclose(a.v0, b.v0, atol=1e-4) and abs(a.trace[-1].error - b.trace[-1].error) < 1e-3 * a.trace[-1].error


def test_bad_refine_inputs():
    from visfm_gtsam import InputError
    seq = make_sequence(seed=94)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(1))
    seed = solve_p2o(sw.window)
    with pytest.raises(InputError, match="seed"):
        refine(sw.window, "seed")
    with pytest.raises(InputError, match="config"):
        refine(sw.window, seed, config={"max_iterations": 3})
    with pytest.raises(InputError, match="graph.pixel_sigma"):
        GraphConfig(pixel_sigma=0)
    with pytest.raises(InputError, match="graph.include"):
        build_graph(sw.window, seed, GraphConfig(include=np.ones(3, bool)))
    # a seed solved on another window (one frame later) is the caller's mistake, named by its field
    other = solve_p2o(seq.window(31, 5, 3, rng=np.random.default_rng(1)).window)
    with pytest.raises(InputError) as e:
        refine(sw.window, other)
    assert e.value.field == "seed.t0"


@pytest.mark.parametrize("cauchy_k", [2.0, None])
def test_projection_factors_carry_the_configured_noise_model(cauchy_k):
    """Cauchy loss in the window graph when configured (the default), plain Gaussian with cauchy_k=None."""
    seq = make_sequence(seed=94)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(1), sigma_px=0.3)
    wg = build_graph(sw.window, solve_p2o(sw.window), GraphConfig(pixel_sigma=0.3, cauchy_k=cauchy_k))
    proj = [wg.graph.at(i) for i in range(wg.graph.size())
            if isinstance(wg.graph.at(i), gtsam.GenericProjectionFactorCal3_S2)]
    assert len(proj) == wg.n_projection_factors > 0
    for f in proj[:50]:
        nm = f.noiseModel()
        assert isinstance(nm, gtsam.noiseModel.Robust) == (cauchy_k is not None), nm
    assert GraphConfig().cauchy_k == 2.0


def test_export_for_smoother_continues_in_isam2():
    from visfm_gtsam.graph import export_for_smoother
    from visfm_gtsam.graph.build import preintegrate
    seq = make_sequence(seed=95, duration=4.0)
    sw = seq.window(30, 5, 3, rng=np.random.default_rng(1), sigma_px=0.3)
    rr = refine(sw.window, solve_p2o(sw.window), RefineConfig(graph=GraphConfig(pixel_sigma=0.3)))
    h = export_for_smoother(rr)
    assert h.index == 4 and h.priors.size() == 3
    # start an iSAM2 from the newest keyframe priors, add one IMU factor, predict the next state
    isam = gtsam.ISAM2()
    isam.update(h.priors, h.initial)
    t1 = h.time + 0.1
    pim = preintegrate(seq.imu, h.time, t1, h.params, h.bias)
    pred = pim.predict(h.navstate, h.bias)
    g = gtsam.NonlinearFactorGraph()
    g.add(gtsam.CombinedImuFactor(X(4), V(4), X(5), V(5), B(4), B(5), pim))
    v = gtsam.Values()
    v.insert(X(5), pred.pose())
    v.insert(V(5), pred.velocity())
    v.insert(B(5), h.bias)
    isam.update(g, v)
    est = isam.calculateEstimate()
    # the predicted velocity agrees with the truth (RCS -> W rotation from the hand-off)
    v_true = h.R_w_rcs @ sw.truth.velocities(sw.traj, [t1])[0]
    assert np.linalg.norm(est.atVector(V(5)) - v_true) < 0.015  # 0.0061 m/s measured
    from visfm_gtsam import InputError
    with pytest.raises(InputError) as e:
        export_for_smoother("not a result")
    assert e.value.field
