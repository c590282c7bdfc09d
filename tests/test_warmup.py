"""The explicit warm-up: the compiled path after it, nothing compiled or started without it."""

import numpy as np
import pytest

from visfm_gtsam import solve_p2o, warm_up
from visfm_gtsam import backend as be
from visfm_gtsam.backend import numba_available, resolve

from conftest import forbid_processes, make_sequence, spy_kernel

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba not installed")


@pytest.fixture
def undecided(monkeypatch):
    """A process whose automatic backend is not decided yet, on a cold cache, without VISFM_BACKEND."""
    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: False)


@needs_numba
def test_after_warm_up_the_compiled_backend_serves(undecided, monkeypatch):
    started = forbid_processes(monkeypatch)
    r = warm_up()
    assert r.compiled and r.backend == "numba" and r.seconds > 0 and r.was_cached in (True, False)
    assert resolve(None) == "numba"
    calls = spy_kernel(monkeypatch)
    w = make_sequence(seed=68).window(20, 5, 3, rng=np.random.default_rng(9), sigma_px=0.3).window
    assert solve_p2o(w).ok and calls == [1]                # one call of the compiled kernel
    assert started == []                                   # compiled in this process


@needs_numba
def test_warm_up_keeps_a_decision_already_taken(undecided):
    assert resolve(None) == "numpy"                        # first automatic resolution: cold cache
    r = warm_up()
    assert r.compiled and r.backend == "numpy" and resolve(None) == "numpy"
    assert resolve("numba") == "numba"                     # the compiled kernels are there when asked for


def test_warm_up_without_numba_does_nothing(undecided, monkeypatch):
    monkeypatch.setattr(be, "_numba_ok", False)
    import visfm_gtsam.warmup as wu

    monkeypatch.setattr(wu, "solve_p2o", None)             # would fail if called
    r = warm_up()
    assert not r.compiled and r.backend == "numpy" and r.was_cached is False
    assert resolve(None) == "numpy"
