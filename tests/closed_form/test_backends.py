"""The compiled (numba) path computes what the numpy reference computes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visfm_gtsam import NO_GATES, InputError, Observations, Status, solve_p2o
from visfm_gtsam.backend import numba_available, resolve
from visfm_gtsam.closed_form.p2o import solve_p2o_residuals
from visfm_gtsam.kinematics import ImuKinematics
from visfm_gtsam.sim import ImuNoise

from conftest import forbid_processes, make_sequence, spy_kernel

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")


@pytest.mark.parametrize("acc_bias", [False, True])
@pytest.mark.parametrize("gravity", [9.81, None])
@pytest.mark.parametrize("kind", ["stereo", "mono_rs"])
def test_p2o_backends_agree(acc_bias, gravity, kind):
    seq = make_sequence(seed=61, stereo=kind == "stereo", row_time=0.0 if kind == "stereo" else 2e-5,
                        noise=ImuNoise(acc_bias=(0.05, -0.02, 0.03)))
    sw = seq.window(25, 7, 3, rng=np.random.default_rng(2), sigma_px=0.3)
    # shuffled observation order exercises the unsorted code paths
    perm = np.random.default_rng(3).permutation(len(sw.window.obs))
    w = sw.window.with_obs(sw.window.obs.subset(perm))
    a = solve_p2o(w, acc_bias=acc_bias, gravity=gravity, backend="numpy")
    b = solve_p2o(w, acc_bias=acc_bias, gravity=gravity, backend="numba")
    tol = 1e-7 if acc_bias else 1e-9
    assert np.allclose(a.v0, b.v0, atol=tol) and np.allclose(a.g0, b.g0, atol=tol)
    assert np.allclose(a.acc_bias, b.acc_bias, atol=tol)
    assert np.array_equal(a.point_ids, b.point_ids)
    assert np.allclose(a.points, b.points, atol=1e-6)
    assert np.allclose(a.depths, b.depths, atol=1e-6)
    da, db = a.diagnostics, b.diagnostics
    for name in ("cond", "cheirality", "residual_rms", "parallax_deg", "rotation_deg", "rotation_axes_deg",
                 "acc_excitation"):
        assert np.isclose(getattr(da, name), getattr(db, name), rtol=1e-6), name
    assert a.status == b.status


def _agree(w, tol=1e-9, **kw):
    """Both backends on one window: state, structure, residuals and every diagnostic agree."""
    a, ra = solve_p2o_residuals(w, backend="numpy", **kw)
    b, rb = solve_p2o_residuals(w, backend="numba", **kw)
    assert a.status == b.status and a.reason.split(" ")[0] == b.reason.split(" ")[0]
    for name in ("v0", "g0", "acc_bias", "gyro_bias"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(np.isnan(x), np.isnan(y)) and np.allclose(x, y, atol=tol, equal_nan=True), name
    assert np.array_equal(a.point_ids, b.point_ids)
    for x, y in ((a.points, b.points), (a.depths, b.depths), (ra, rb)):
        assert np.allclose(x, y, atol=1e-6, equal_nan=True)
    da, db = a.diagnostics, b.diagnostics
    for name in ("cond", "cheirality", "residual_rms", "parallax_deg", "rotation_deg", "rotation_axes_deg",
                 "acc_excitation"):
        assert np.isclose(getattr(da, name), getattr(db, name), rtol=1e-6, equal_nan=True), name
    assert np.allclose(da.gravity_unconstrained, db.gravity_unconstrained, atol=1e-6, equal_nan=True)
    for name in ("cond", "cheirality", "residual_rms", "parallax_deg", "rotation_deg", "rotation_axes_deg",
                 "acc_excitation", "t_integrate", "t_build", "t_solve", "t_gates", "t_total"):
        assert type(getattr(da, name)) is float and type(getattr(db, name)) is float, name  # CSV/JSON-ready
    assert (da.n_points, da.n_frames, da.n_observations) == (db.n_points, db.n_frames, db.n_observations)
    return a, b


def test_p2o_backends_agree_with_known_gyro_bias_and_sparse_point_ids():
    """A gyroscope bias removed before integration, and point ids far apart (the sorting branch of the
    compiled point index instead of its lookup table)."""
    seq = make_sequence(seed=63, noise=ImuNoise(gyro_bias=(0.01, -0.02, 0.015)))
    w = seq.window(20, 7, 3, rng=np.random.default_rng(4), sigma_px=0.3).window
    o = w.obs
    w = w.with_obs(Observations(o.t, o.cam, o.point_id * 1_000_003 + 7, o.xy, o.frame_t))
    a, b = _agree(w, gyro_bias=[0.01, -0.02, 0.015])
    assert a.ok and np.allclose(b.gyro_bias, [0.01, -0.02, 0.015])


def test_p2o_backends_agree_on_points_without_parallax():
    """A point seen by both cameras of the stereo rig at one time along the same bearing (a point at
    infinity): its rays are parallel, the per-point block ``sum P`` has rank 2 and both backends take its
    pseudo-inverse."""
    seq = make_sequence(seed=64)
    w = seq.window(30, 5, 3, rng=np.random.default_rng(5), sigma_px=0.0).window
    R_ic = w.rig.R_imu_cam
    assert np.allclose(R_ic[0], R_ic[1])  # same orientation: same xy = same ray in the RCS
    o = w.obs
    i = int(np.flatnonzero(o.cam == 0)[0])
    extra = Observations(np.r_[o.t, o.t[i], o.t[i]], np.r_[o.cam, 0, 1], np.r_[o.point_id, 10 ** 6, 10 ** 6],
                         np.r_[o.xy, o.xy[[i, i]]], np.r_[o.frame_t, o.frame_t[i], o.frame_t[i]])
    u = np.r_[o.xy[i], 1.0]
    u /= np.linalg.norm(u)
    assert np.linalg.matrix_rank(2 * (np.eye(3) - np.outer(u, u))) == 2
    _agree(w.with_obs(extra), gates=NO_GATES)


@pytest.mark.parametrize("n_frames", [2, 3])
def test_p2o_backends_agree_on_failing_windows(n_frames):
    """Too few frames (a singular reduced system) and a minimal one: same status, same NaNs, no exception."""
    seq = make_sequence(seed=65, stereo=False)
    w = seq.window(10, n_frames, 3, rng=np.random.default_rng(6), sigma_px=0.3).window
    a, b = _agree(w, tol=1e-6)
    assert not b.ok and b.status in (Status.TOO_FEW_FRAMES, Status.ILL_CONDITIONED)


def test_compiled_timing_split_adds_up():
    seq = make_sequence(seed=66)
    w = seq.window(25, 7, 3, rng=np.random.default_rng(7), sigma_px=0.3).window
    d = solve_p2o(w, backend="numba").diagnostics
    parts = (d.t_integrate, d.t_build, d.t_solve, d.t_gates)
    assert all(p > 0 for p in parts) and sum(parts) <= d.t_total


def test_kinematics_backends_agree():
    seq = make_sequence(seed=62, imu_rate=200.0)
    t = np.linspace(1.0, 1.6, 41) + 0.0013
    a = ImuKinematics(seq.imu, 1.0, 1.7, gyro_bias=[0.01, 0.0, -0.02], backend="numpy").at(t)
    b = ImuKinematics(seq.imu, 1.0, 1.7, gyro_bias=[0.01, 0.0, -0.02], backend="numba").at(t)
    for x, y in ((a.R, b.R), (a.S, b.S), (a.B, b.B)):
        assert np.allclose(x, y, rtol=0, atol=1e-12)


def test_unknown_backend_is_an_input_error():
    with pytest.raises(InputError, match="backend"):
        resolve("fortran")


def test_cold_cache_is_numpy_for_the_process_and_starts_no_process(monkeypatch):
    """No warm-up, cold cache: the automatic backend is numpy for the whole process, a solve runs on it, nothing
    is compiled and no process is started -- also when the cache turns warm later in the process."""
    from visfm_gtsam import backend as be

    started = forbid_processes(monkeypatch)
    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: False)
    seq = make_sequence(seed=67)
    w = seq.window(20, 5, 3, rng=np.random.default_rng(8), sigma_px=0.3).window
    assert resolve(None) == "numpy"
    calls = spy_kernel(monkeypatch)
    assert solve_p2o(w).ok and calls == []                 # the numpy reference served
    monkeypatch.setattr(be, "kernels_cached", lambda: True)  # e.g. another process ran `visfm warmup` meanwhile
    assert [resolve(None) for _ in range(3)] == ["numpy"] * 3
    be.mark_warm()                                          # a decision already taken is kept
    assert resolve(None) == "numpy"
    # an explicit choice and the environment variable still win
    assert resolve("numba") == "numba"
    monkeypatch.setenv("VISFM_BACKEND", "numba")
    assert resolve(None) == "numba"
    assert started == []


def test_unreadable_cache_is_numpy(monkeypatch):
    """numba's cache state cannot be read (other numba internals): numpy, nothing compiled implicitly."""
    from visfm_gtsam import backend as be

    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: None)
    assert resolve(None) == "numpy"


def test_warm_cache_decides_numba_and_warm_up_before_any_call_too(monkeypatch):
    from visfm_gtsam import backend as be

    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: True)
    assert resolve(None) == "numba"
    monkeypatch.setattr(be, "_auto", None)
    be.mark_warm()
    monkeypatch.setattr(be, "kernels_cached", lambda: False)
    assert resolve(None) == "numba"


@settings(max_examples=300, deadline=None)
@given(gaps=st.lists(st.floats(1e-4, 1.0), min_size=1, max_size=40),
       u=st.floats(-0.5, 1.5), hint=st.integers(-3, 45))
def test_interval_search_from_any_hint_is_searchsorted(gaps, u, hint):
    """The galloping interval search of the compiled kinematics: the interval numpy's searchsorted gives,
    for any start hint and for times outside the grid (clipped to the first / last interval)."""
    from visfm_gtsam import _kernels

    tg = np.concatenate(([0.0], np.cumsum(gaps)))
    t = u * tg[-1]
    ref = int(np.clip(np.searchsorted(tg, t, side="right") - 1, 0, tg.shape[0] - 2))
    assert _kernels._locate(tg, t, hint) == ref
    for node in tg[:-1]:                                   # exactly on a node
        assert _kernels._locate(tg, node, hint) == int(np.clip(np.searchsorted(tg, node, side="right") - 1,
                                                               0, tg.shape[0] - 2))


def test_time_runs_group_consecutive_equal_times():
    from visfm_gtsam import _kernels

    t = np.array([0.1, 0.1, 0.2, 0.2, 0.2, 0.1, 0.3])
    run, tr = _kernels.time_runs(t)
    assert run.tolist() == [0, 0, 1, 1, 1, 2, 3] and tr.tolist() == [0.1, 0.2, 0.1, 0.3]
