"""The compiled (numba) path computes what the numpy reference computes."""

import numpy as np
import pytest

from visfm_gtsam import InputError, solve_p2o
from visfm_gtsam.backend import numba_available, resolve
from visfm_gtsam.kinematics import ImuKinematics
from visfm_gtsam.sim import ImuNoise

from conftest import make_sequence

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


class _FakeCompile:
    """Stands in for the background compilation process: finishes when told to."""

    def __init__(self, *args, **kwargs):
        self.returncode = None

    def poll(self):
        return self.returncode


def test_automatic_backend_is_decided_once_per_process(monkeypatch):
    """Cold cache: numpy for the whole process, even after the background compilation has finished."""
    from visfm_gtsam import backend as be

    started = []

    def fake_popen(*args, **kwargs):
        started.append(_FakeCompile())
        return started[-1]

    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "_warm_proc", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: False)
    monkeypatch.setattr(be.subprocess, "Popen", fake_popen)
    assert resolve(None) == "numpy" and len(started) == 1   # compiles for the next process
    started[0].returncode = 0                              # ... which has now finished
    monkeypatch.setattr(be, "kernels_cached", lambda: True)
    assert [resolve(None) for _ in range(3)] == ["numpy"] * 3 and len(started) == 1
    be.mark_warm()                                         # a decision already taken is kept
    assert resolve(None) == "numpy"
    # an explicit choice and the environment variable still win
    assert resolve("numba") == "numba"
    monkeypatch.setenv("VISFM_BACKEND", "numba")
    assert resolve(None) == "numba"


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
