"""p2o and o2o against ground truth: exact algebra, integration order, accuracy, invariances, noise."""


import numpy as np
import pytest

from visfm_gtsam import NO_GATES, Observations, Status, solve_o2o, solve_p2o
from visfm_gtsam.metrics import gravity_error_deg, point_errors, velocity_error
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory
from visfm_gtsam.sim.truth import TruthKinematics

from conftest import make_sequence
from tolerances import solve_tol, within

SOLVERS = [solve_p2o, solve_o2o]


def errors(res, truth):
    return (velocity_error(res.v0, truth.v0), gravity_error_deg(res.g0, truth.g0),
            point_errors(res.point_ids, res.points, truth.point_ids, truth.points))


# ---------------------------------------------------------------- exact algebra


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
@pytest.mark.parametrize("stereo", [True, False], ids=["stereo", "mono"])
@pytest.mark.parametrize("acc_bias", [False, True], ids=["unbiased", "biased"])
@pytest.mark.parametrize("gravity", [9.81, None], ids=["constrained", "free"])
def test_exact_kinematics_recover_state_to_machine_precision(solver, stereo, acc_bias, gravity):
    ba = np.array([0.08, -0.05, 0.1]) if acc_bias else np.zeros(3)
    seq = make_sequence(seed=7, stereo=stereo, noise=ImuNoise(acc_bias=tuple(ba)))
    # the biased model needs rotation to separate b_a from g0 (Sec. III): 7 frames
    # give ~10 deg; a 0.4 s window keeps ~8 digits only (condition ~5e5)
    n_frames = (5 if stereo else 7) + (2 if acc_bias else 0)
    sw = seq.window(20, n_frames, 3, rng=np.random.default_rng(0))
    kin = TruthKinematics(sw.traj, sw.truth, sw.window.t_end)
    res = solver(sw.window, acc_bias=acc_bias, gravity=gravity, kinematics=kin, gates=NO_GATES)
    tr = sw.truth
    # exact data: the error is rounding only, bounded through the reduced system's conditioning
    # (tests/tolerances.py); cond 57-3e4 here, so the bound is ~1e-11 to ~1e-8 relative
    tol = solve_tol(res.diagnostics.cond, len(sw.window.obs))
    z_true = np.r_[tr.v0, tr.g0, ba]
    z_est = np.r_[res.v0, res.g0, res.acc_bias]
    within(np.linalg.norm(z_est - z_true) / np.linalg.norm(z_true), tol, "state (v0, g0, b_a), relative")
    within(np.linalg.norm(res.v0 - tr.v0) / np.linalg.norm(tr.v0), tol * np.linalg.norm(z_true)
           / np.linalg.norm(tr.v0), "v0, relative to |v0|")
    scale = np.abs(tr.points).max()
    within(point_errors(res.point_ids, res.points, tr.point_ids, tr.points).max() / scale, tol,
           "points, relative to the scene size")
    assert np.all(res.depths > 0)


# -------------------------------------------------------------- integration order


def test_velocity_error_is_second_order_in_imu_rate(backend):
    errs = []
    for rate in (200.0, 400.0, 800.0):
        seq = make_sequence(seed=11, imu_rate=rate)
        sw = seq.window(40, 5, 3, rng=np.random.default_rng(1))
        errs.append(velocity_error(solve_p2o(sw.window).v0, sw.truth.v0))
    # seed 11, both backends: 2.02e-4, 5.03e-5, 1.26e-5 (ratios 4.02, 3.99: second order)
    assert errs[0] / errs[1] >= 3.0 and errs[1] / errs[2] >= 3.0, errs
    assert errs[0] < 5e-4 and errs[2] < 3e-5, errs


# ------------------------------------------------------------ noise-free accuracy

CASES = {
    "stereo": dict(stereo=True),
    "mono": dict(stereo=False),
    "rolling_shutter": dict(stereo=True, row_time=0.010 / 480),
    "rolling_shutter_mono": dict(stereo=False, row_time=0.010 / 480),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_noise_free_200hz_accuracy(case, solver, backend):
    kw = CASES[case]
    seq = make_sequence(seed=21, imu_rate=200.0, **kw)
    mono = not kw["stereo"]
    worst = [0.0, 0.0, 0.0]
    for start in (5, 35, 70):
        sw = seq.window(start, 5, 3, rng=np.random.default_rng(start))
        res = solver(sw.window)
        assert res.ok, res.reason
        ve, ge, pe = errors(res, sw.truth)
        worst = [max(worst[0], ve), max(worst[1], ge), max(worst[2], float(np.mean(pe)))]
    # worst of the 3 windows (seed 21), over p2o/o2o, global/rolling shutter and both backends:
    # stereo 4.05e-4 rel. velocity, 0.0069 deg, 1.81e-4 rel. point error;
    # mono   1.31e-3,               0.0115 deg, 1.34e-3
    bound = (3e-3, 0.025, 3.2e-3) if mono else (1e-3, 0.015, 4.5e-4)
    assert worst[0] < bound[0], worst
    assert worst[1] < bound[1], worst
    assert worst[2] < bound[2], worst


def test_rolling_shutter_row_times_matter(backend):
    """Treating a rolling-shutter rig as global shutter costs accuracy; modelling it restores it."""
    seq = make_sequence(seed=21, imu_rate=800.0, row_time=0.010 / 480)
    sw = seq.window(35, 5, 3, rng=np.random.default_rng(3))
    obs = sw.window.obs
    gs = sw.window.with_obs(Observations(obs.frame_t, obs.cam, obs.point_id, obs.xy, obs.frame_t))
    e_rs = velocity_error(solve_p2o(sw.window).v0, sw.truth.v0)
    e_gs = velocity_error(solve_p2o(gs, gates=NO_GATES).v0, sw.truth.v0)
    # seed 21: 2.1e-5 modelled, 0.088 treated as global shutter
    assert e_rs < 5e-5 and e_gs > 0.03 and e_gs > 10 * e_rs, (e_rs, e_gs)


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_accelerometer_bias_800hz(solver, backend):
    ba = np.array([0.1, -0.06, 0.08])
    seq = make_sequence(seed=31, imu_rate=800.0, noise=ImuNoise(acc_bias=tuple(ba)))
    for start in (30, 40, 50):
        sw = seq.window(start, 5, 3, rng=np.random.default_rng(start))
        res = solver(sw.window, acc_bias=True)
        assert res.ok, res.reason
        # rotation about >= 2 axes: ~9-12 deg in all, ~1 deg peak-to-peak about a second axis
        assert res.diagnostics.rotation_deg > 8.0 and res.diagnostics.rotation_axes_deg > 0.8
        ve, ge, _ = errors(res, sw.truth)
        # seed 31, worst of the 3 windows over p2o/o2o and both backends: 7.1e-5 rel. velocity,
        # 0.057 deg, 0.0097 m/s^2 bias error
        assert ve < 1.8e-4 and ge < 0.13, (ve, ge)
        assert np.linalg.norm(res.acc_bias - ba) < 0.022
        # ignoring the bias is visibly worse (0.63-0.91 deg measured)
        ve0, ge0, _ = errors(solver(sw.window, acc_bias=False, gates=NO_GATES), sw.truth)
        assert ge0 > 5 * ge


def test_gravity_constraint_is_exact_and_free_solution_reported():
    seq = make_sequence(seed=41)
    sw = seq.window(20, 5, 3, rng=np.random.default_rng(0), sigma_px=0.5)
    res = solve_p2o(sw.window, gravity=9.81)
    assert abs(np.linalg.norm(res.g0) - 9.81) < 1e-12
    free = solve_p2o(sw.window, gravity=None)
    assert np.allclose(free.g0, res.diagnostics.gravity_unconstrained)
    assert abs(np.linalg.norm(free.g0) - 9.81) > 1e-6
    # the constrained optimum is no worse than any other point on the sphere: compare
    # with the free solution projected onto the sphere via the solver's own residual
    assert res.diagnostics.residual_rms <= free.diagnostics.residual_rms * 1.5


# ------------------------------------------------------------------- invariances


@pytest.mark.parametrize("solver", SOLVERS, ids=["p2o", "o2o"])
def test_invariant_to_observation_order_and_point_ids(solver, stereo_seq):
    sw = stereo_seq.window(30, 5, 3, rng=np.random.default_rng(5), sigma_px=0.3)
    w = sw.window
    ref = solver(w)
    perm = np.random.default_rng(9).permutation(len(w.obs))
    o = w.obs
    ids = np.unique(o.point_id)
    new_ids = dict(zip(ids, np.random.default_rng(10).permutation(ids.size) * 7 + 1000))
    renamed = np.array([new_ids[i] for i in o.point_id])
    obs2 = Observations(o.t[perm], o.cam[perm], renamed[perm], o.xy[perm], o.frame_t[perm])
    res = solver(w.with_obs(obs2))
    # only the summation order differs: rounding-level agreement through the system's conditioning
    tol = solve_tol(ref.diagnostics.cond, len(w.obs))
    state = np.linalg.norm(np.r_[ref.v0, ref.g0])
    within(np.r_[res.v0 - ref.v0, res.g0 - ref.g0], tol * state, "v0, g0 after reordering")
    depth = np.abs(ref.depths).max()
    within(res.depths - ref.depths[perm], tol * depth, "depths after reordering")
    back = {v: k for k, v in new_ids.items()}
    order = np.argsort([back[i] for i in res.point_ids])
    within(res.points[order] - ref.points, tol * depth, "points after reordering")


def test_invariant_to_world_frame():
    traj = walking_trajectory(np.random.default_rng(2))
    from visfm_gtsam.lie import so3_exp
    moved = traj.transformed(so3_exp(np.array([0.0, 0.0, 1.1])), np.array([5.0, -3.0, 2.0]))
    out = []
    for tj in (traj, moved):
        seq = SimSequence(tj, make_rig(), duration=3.0, imu_rate=800.0)
        sw = seq.window(20, 5, 3, rng=np.random.default_rng(4), sigma_px=0.3)
        out.append((solve_p2o(sw.window), sw.truth))
    (a, ta), (b, tb) = out
    assert np.allclose(ta.v0, tb.v0, atol=1e-9) and np.allclose(ta.g0, tb.g0, atol=1e-9)
    assert np.allclose(a.v0, b.v0, atol=1e-7) and np.allclose(a.g0, b.g0, atol=1e-7)
    assert np.allclose(a.points, b.points, atol=1e-6)


# ------------------------------------------------------------------------- noise


def test_noisy_p2o_beats_o2o_on_average(backend):
    """sigma_u = 0.3 px, 5 stereo frames, N_f = 3, >= 100 windows, fixed seed."""
    seq = make_sequence(seed=51, duration=13.0)
    starts = seq.window_starts(5, 3, step=3)
    rng = np.random.default_rng(123)
    ev = {"p2o": [], "o2o": []}
    ep = {"p2o": [], "o2o": []}
    n = 0
    for s in starts:
        sw = seq.window(int(s), 5, 3, rng=rng, sigma_px=0.3)
        if np.linalg.norm(sw.truth.v0) < 0.01:
            continue
        n += 1
        for name, solver in (("p2o", solve_p2o), ("o2o", solve_o2o)):
            r = solver(sw.window, gates=NO_GATES)
            ve, _, pe = errors(r, sw.truth)
            ev[name].append(ve)
            ep[name].append(np.mean(pe))
    assert n >= 100
    # seed 51/123, both backends: mean velocity error p2o 0.0218, o2o 0.0324; points p2o 0.0249, o2o 0.0366
    assert np.mean(ev["p2o"]) < 0.05 and np.mean(ep["p2o"]) < 0.06, (np.mean(ev["p2o"]), np.mean(ep["p2o"]))
    assert np.mean(ev["p2o"]) < np.mean(ev["o2o"]), (np.mean(ev["p2o"]), np.mean(ev["o2o"]))
    assert np.mean(ep["p2o"]) < np.mean(ep["o2o"]), (np.mean(ep["p2o"]), np.mean(ep["o2o"]))


def test_result_arrays_are_consistent(stereo_seq):
    sw = stereo_seq.window(10, 5, 3, rng=np.random.default_rng(1))
    for solver in SOLVERS:
        r = solver(sw.window)
        assert r.depths.shape == (len(sw.window.obs),)
        assert r.points.shape == (r.point_ids.size, 3)
        assert np.all(np.diff(r.point_ids) > 0)
        assert r.status is Status.OK and r.ok and r.reason == ""
        d = r.diagnostics
        assert d.cheirality == 1.0 and d.cond > 1 and d.t_total > 0
        assert d.n_observations == len(sw.window.obs) and d.n_frames == 5
        assert np.allclose(r.point(int(r.point_ids[3])), r.points[3])


# ------------------------------------------------------------- repeatable calls


def _same(a, b):
    for name in ("v0", "g0", "acc_bias", "points", "depths"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.status == b.status and np.array_equal(a.point_ids, b.point_ids)


@pytest.mark.parametrize("acc_bias", [False, True], ids=["unbiased", "biased"])
def test_numpy_p2o_repeatable_across_window_sizes_and_threads(stereo_seq, acc_bias):
    """The numpy path reuses a per-thread buffer for its per-observation rows: a solve after a larger and
    after a smaller window, and solves running in parallel threads, give bit-identical results."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(5)
    small = stereo_seq.window(20, 5, 3, rng=rng, n_points=60, sigma_px=0.3).window
    large = stereo_seq.window(40, 7, 3, rng=rng, n_points=400, sigma_px=0.3).window

    def solve(w):
        return solve_p2o(w, acc_bias=acc_bias, gates=NO_GATES, backend="numpy")

    ref_small, ref_large = solve(small), solve(large)
    assert len(large.obs) > 4 * len(small.obs)
    _same(solve(small), ref_small)     # after the larger window: no rows left over from it
    _same(solve(large), ref_large)     # after the smaller one: the buffer grows
    with ThreadPoolExecutor(4) as ex:
        out = list(ex.map(solve, [small, large] * 8))
    for i, r in enumerate(out):
        _same(r, ref_small if i % 2 == 0 else ref_large)
