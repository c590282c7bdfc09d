"""Shared fixtures: seeded synthetic scenes in the paper's set-up, and the compute backend.

Backend: the suite never depends on numba's cache state.  ``VISFM_BACKEND``
defaults to ``numpy`` for the whole session (set it to ``numba`` to run every
test on the compiled kernels); accuracy tests take the ``backend`` fixture,
which runs them once per backend and checks that the backend asked for is the
one the library resolves.
"""

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("VISFM_BACKEND", "numpy")

from visfm_gtsam.backend import numba_available, resolve  # noqa: E402
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory  # noqa: E402

#: The repository root, the test data folder and the EuRoC V1_02 sample (real IMU + ground truth).
ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
EUROC_V102 = DATA / "euroc_v102_imu_gt_40s"


def smoother_at_truth(s, config):
    """A VioSmoother started at the true state of stream ``s`` at t = 0 (zero biases) with its IMU, no
    observations yet."""
    from visfm_gtsam.vio.smoother import VioSmoother

    R, p = s.pose([0.0])
    return VioSmoother.from_state(s.rig, 0.0, R[0], p[0], s.velocity([0.0])[0], np.zeros(3), np.zeros(3),
                                  config=config, imu=s.imu)


def make_sequence(seed=1, stereo=True, imu_rate=800.0, duration=4.0, row_time=0.0, dist=None,
                  noise=None, rng_seed=None):
    traj = walking_trajectory(np.random.default_rng(seed))
    rig = make_rig(stereo=stereo, row_time=row_time, dist=dist)
    rng = np.random.default_rng(rng_seed if rng_seed is not None else seed + 100)
    return SimSequence(traj, rig, duration=duration, imu_rate=imu_rate, imu_noise=noise or ImuNoise(), rng=rng)


@pytest.fixture(scope="session")
def stereo_seq():
    return make_sequence()


@pytest.fixture(scope="session")
def mono_seq():
    return make_sequence(stereo=False)


BACKENDS = [pytest.param("numpy", id="numpy"),
            pytest.param("numba", id="numba", marks=pytest.mark.skipif(not numba_available(),
                                                                       reason="numba not installed"))]


@pytest.fixture(params=BACKENDS)
def backend(request, monkeypatch):
    """Run the test on the numpy reference and on the compiled kernels (``VISFM_BACKEND`` for its duration)."""
    monkeypatch.setenv("VISFM_BACKEND", request.param)
    assert resolve(None) == request.param
    return request.param


def forbid_processes(monkeypatch) -> list:
    """Make every way of starting a process fail the test (and record it)."""
    import multiprocessing
    import os
    import subprocess

    started = []

    def refuse(*args, **kwargs):
        started.append(args)
        raise AssertionError(f"the library started a process: {args!r}")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    monkeypatch.setattr(multiprocessing.Process, "start", refuse)
    for name in ("fork", "forkpty", "posix_spawn", "posix_spawnp", "system", "spawnv", "spawnve", "execv"):
        if hasattr(os, name):
            monkeypatch.setattr(os, name, refuse)
    return started


def spy_kernel(monkeypatch) -> list:
    """The calls of the compiled p2o kernel from now on (the compiled path is one call of it)."""
    from visfm_gtsam import _kernels

    calls = []
    real = _kernels.p2o_solve

    def spy(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(_kernels, "p2o_solve", spy)
    return calls
