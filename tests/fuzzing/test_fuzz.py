"""Property and fuzz tests of the closed-form side's public API.

* random valid windows (simulated and raw, mono/stereo/three cameras, rolling
  shutter, degenerate motions, wrong matches, all solver options) never raise
  and never return NaN with ok=True;
* random caller mistakes against every public entry point raise InputError;
* arrays drawn by hypothesis for the data model either build or raise InputError;
* solutions are invariant to observation order and point-id renaming.

Counts here total ~3000 inputs in well under a minute; scripts/fuzz_closed_form.py
runs the same generators longer.
"""

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from visfm_gtsam import (Camera, ImuData, InputError, Observations, OutlierConfig, Rig, Window, solve_o2o,
                         solve_p2o)
from visfm_gtsam.sim import SimSequence, make_rig, walking_trajectory
from harness_closed_form import check_result, random_malformed_call, random_solve_case

FUZZ = dict(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
SEEDS = st.integers(0, 2**63 - 1)


@settings(max_examples=500, **FUZZ)
@given(seed=SEEDS)
def test_valid_windows_never_raise_nor_return_nan_with_ok(seed):
    case = random_solve_case(np.random.default_rng(seed))
    res = case.solver(case.window, **case.kwargs)
    assert check_result(res, case.window) == [], case.label


@settings(max_examples=2500, **FUZZ)
@given(seed=SEEDS)
def test_malformed_calls_raise_input_error(seed):
    thunk, label = random_malformed_call(np.random.default_rng(seed))
    try:
        thunk()
    except InputError as e:
        assert e.field and "expected" in str(e) and "got" in str(e), label
    else:
        raise AssertionError(f"{label}: no InputError")


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
any_dtype = st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128])


@settings(max_examples=150, **FUZZ)
@given(t=hnp.arrays(any_dtype, hnp.array_shapes(min_dims=1, max_dims=2, max_side=6), elements=None),
       g=hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, max_side=6), elements=finite_or_not))
def test_imu_from_arbitrary_arrays(t, g):
    try:
        imu = ImuData(t, g, g)
    except InputError:
        return
    assert imu.t.ndim == 1 and np.all(np.diff(imu.t) > 0) and np.all(np.isfinite(imu.gyro))


@settings(max_examples=150, **FUZZ)
@given(n=st.integers(0, 6), xy=hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=6),
                                          elements=finite_or_not),
       cam=st.lists(st.integers(-2, 3), max_size=6), pid=st.lists(st.integers(-5, 5), max_size=6))
def test_observations_and_window_from_arbitrary_arrays(n, xy, cam, pid):
    t = np.linspace(0.1, 0.3, n)
    try:
        obs = Observations(t, cam, pid, xy)
    except InputError:
        return
    assert np.all(np.isfinite(obs.xy)) and np.all(obs.cam >= 0)
    imu = ImuData(np.arange(50) * 0.01, np.zeros((50, 3)), np.tile([0, 0, 9.81], (50, 1)))
    try:
        w = Window(imu, Rig((Camera(np.eye(4)),)), obs)
    except InputError:
        return
    res = solve_p2o(w)
    assert check_result(res, w) == []


@settings(max_examples=100, **FUZZ)
@given(b=hnp.arrays(np.float64, (4, 3), elements=st.floats(-2, 2)), tol=st.floats(1e-9, 1e-2))
def test_bearings_from_arbitrary_vectors(b, tol):
    try:
        obs = Observations.from_bearings([0.0, 0.0, 0.1, 0.1], [0, 0, 0, 0], [1, 2, 1, 2], b, tol=tol)
    except InputError:
        n = np.linalg.norm(b, axis=1)
        assert np.any(np.abs(n - 1) > tol) or np.any(b[:, 2] <= 0) or np.any(np.abs(b[:, :2]) > 1e3 * b[:, 2:3])
        return
    assert np.allclose(obs.bearings(), b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-6)


@settings(max_examples=40, **FUZZ)
@given(seed=st.integers(0, 2**31 - 1), stereo=st.booleans(), rs=st.booleans(), start=st.integers(0, 40),
       n_frames=st.integers(5, 7), sigma=st.sampled_from([0.0, 0.3, 1.0]),
       solver=st.sampled_from([solve_p2o, solve_o2o]), with_stage=st.booleans(), offset=st.integers(-10**9, 10**9),
       scale=st.integers(1, 1000))
def test_invariant_to_observation_order_and_id_renaming(seed, stereo, rs, start, n_frames, sigma, solver,
                                                        with_stage, offset, scale):
    rng = np.random.default_rng(seed)
    seq = SimSequence(walking_trajectory(rng), make_rig(stereo=stereo, row_time=2e-5 if rs else 0.0),
                      duration=(start + 3 * n_frames) / 30 + 0.3, imu_rate=400.0)
    w = seq.window(start, n_frames, 3, rng=rng, sigma_px=sigma).window
    cfg = OutlierConfig() if with_stage else None
    a = solver(w, outliers=cfg)
    o = w.obs
    perm = rng.permutation(len(o))
    ids = np.unique(o.point_id)
    mapping = dict(zip(ids.tolist(), (rng.permutation(ids.size) * scale + offset).tolist()))
    pid = np.array([mapping[i] for i in o.point_id.tolist()], dtype=np.int64)
    b = solver(w.with_obs(Observations(o.t[perm], o.cam[perm], pid[perm], o.xy[perm], o.frame_t[perm])),
               outliers=cfg)
    assert a.status == b.status
    for x, y in ((a.v0, b.v0), (a.g0, b.g0)):
        assert np.allclose(x, y, rtol=0, atol=1e-7) or not (np.all(np.isfinite(x)) and a.ok)
    if a.ok:
        assert np.allclose(a.depths[perm], b.depths, atol=1e-6)
        assert np.array_equal(a.inliers[perm], b.inliers)
        back = {v: k for k, v in mapping.items()}
        order = np.argsort([back[i] for i in b.point_ids.tolist()])
        assert np.allclose(b.points[order], a.points, atol=1e-6)
