"""Degenerate motion and structure get the right status; good windows pass the gates.

"Right" (see closed_form/gates.py): a single camera needs translation with
varying acceleration; a stereo rig measures scale with its baseline, so at rest,
at constant velocity or rotating in place it is solvable (unbiased model) and
must come back OK with accurate numbers.  The biased model needs rotation.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from visfm_gtsam import DEFAULT_GATES, NO_GATES, InputError, QualityGates, Status, solve_o2o, solve_p2o
from visfm_gtsam.metrics import gravity_error_deg
from visfm_gtsam.sim import ImuNoise
from visfm_gtsam.sim.degenerate import DEGENERATE_SCENES, degenerate_scene

NOISY_IMU = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_bias=(0.003, -0.002, 0.004))

# (scene, stereo, acc_bias) -> expected status
EXPECTED = {
    ("walking", True, False): Status.OK,
    ("walking", True, True): Status.ILL_CONDITIONED,      # bias not separable in 0.46 s at 0.3 px
    ("static", True, False): Status.OK,                   # stereo at rest: solvable
    ("static", False, False): Status.STATIC,
    ("static", True, True): Status.LOW_ROTATION,
    ("static", False, True): Status.STATIC,
    ("constant_velocity", True, False): Status.OK,        # stereo: the baseline gives scale
    ("constant_velocity", False, False): Status.LOW_ACCELERATION,
    ("constant_velocity", True, True): Status.LOW_ROTATION,
    ("pure_rotation", True, False): Status.OK,
    ("pure_rotation", False, False): Status.LOW_PARALLAX,
    ("planar", True, True): Status.LOW_ROTATION,
    ("planar", True, False): Status.OK,
    ("same_bearing", False, False): Status.ILL_CONDITIONED,
    ("few_points", True, False): Status.TOO_FEW_POINTS,
    ("few_points", False, False): Status.TOO_FEW_POINTS,
    ("few_frames", True, False): Status.TOO_FEW_FRAMES,
    ("few_frames", False, False): Status.TOO_FEW_FRAMES,
    ("few_frames", False, True): Status.TOO_FEW_FRAMES,
}


# solvable scenes: worst |v0| error (m/s) and gravity error (deg) measured over p2o/o2o, ideal/noisy IMU and
# both backends (rng 4); the test allows 2.5x
MEASURED_OK = {
    ("walking", True, False): (0.0661, 0.815),
    ("static", True, False): (0.0481, 0.608),
    ("constant_velocity", True, False): (0.0814, 0.617),
    ("pure_rotation", True, False): (0.0435, 0.490),
    ("planar", True, False): (0.111, 0.831),
}


@pytest.mark.parametrize("key", list(EXPECTED), ids=lambda k: f"{k[0]}-{'stereo' if k[1] else 'mono'}"
                         f"-{'biased' if k[2] else 'unbiased'}")
@pytest.mark.parametrize("noisy_imu", [False, True], ids=["ideal_imu", "noisy_imu"])
def test_scene_status(key, noisy_imu, backend):
    name, stereo, acc_bias = key
    sw = degenerate_scene(name, stereo=stereo, rng=np.random.default_rng(4), imu_noise=NOISY_IMU if noisy_imu else None)
    for solver in (solve_p2o, solve_o2o):
        res = solver(sw.window, acc_bias=acc_bias)
        assert res.status is EXPECTED[key], (solver.__name__, res.status, res.reason)
        assert res.ok == (res.status is Status.OK)
        assert (res.reason == "") == res.ok
        if res.ok:
            assert np.all(np.isfinite(res.v0)) and np.all(np.isfinite(res.points))
            dv, dg = MEASURED_OK[key]
            assert np.linalg.norm(res.v0 - sw.truth.v0) < 2.5 * dv
            assert gravity_error_deg(res.g0, sw.truth.g0) < 2.5 * dg


def test_static_single_camera_still_returns_the_right_state():
    sw = degenerate_scene("static", stereo=False, rng=np.random.default_rng(1))
    res = solve_p2o(sw.window)
    assert res.status is Status.STATIC and "static initialisation" in res.reason
    assert np.linalg.norm(res.v0) < 1e-6 and gravity_error_deg(res.g0, sw.truth.g0) < 1e-4


def test_singular_systems_name_the_structural_cause():
    sw = degenerate_scene("few_frames", stereo=True, rng=np.random.default_rng(2))
    res = solve_p2o(sw.window)
    assert res.status is Status.TOO_FEW_FRAMES and "singular" in res.reason
    assert not res.ok and np.all(np.isnan(res.v0))


def test_good_noisy_windows_pass_every_gate(stereo_seq):
    rng = np.random.default_rng(8)
    for start in range(0, 90, 9):
        sw = stereo_seq.window(start, 5, 3, rng=rng, sigma_px=0.5)
        for solver in (solve_p2o, solve_o2o):
            res = solver(sw.window)
            assert res.ok, (start, res.reason)


def test_no_gates_report_everything_computable():
    for name in DEGENERATE_SCENES:
        sw = degenerate_scene(name, stereo=True, rng=np.random.default_rng(3))
        res = solve_p2o(sw.window, gates=NO_GATES)
        if name == "few_frames":
            assert res.status is Status.ILL_CONDITIONED
        else:
            assert res.ok, (name, res.reason)


@pytest.mark.parametrize("kw, field", [
    (dict(min_frames=0), "gates.min_frames"),
    (dict(min_frames=2.5), "gates.min_frames"),
    (dict(min_points=True), "gates.min_points"),
    (dict(max_cond=0.5), "gates.max_cond"),
    (dict(max_cond_biased=float("nan")), "gates.max_cond_biased"),
    (dict(min_cheirality=1.5), "gates.min_cheirality"),
    (dict(min_parallax_deg=-1.0), "gates.min_parallax_deg"),
    (dict(max_acc_bias="1"), "gates.max_acc_bias"),
    (dict(min_acc_excitation=float("inf")), "gates.min_acc_excitation"),
])
def test_gate_validation(kw, field):
    with pytest.raises(InputError) as e:
        QualityGates(**kw)
    assert e.value.field == field


def test_gates_accept_numpy_scalars_and_must_be_gates():
    g = QualityGates(min_points=np.int64(7), max_cond=np.float64(1e4))
    assert g.min_points == 7 and isinstance(g.min_points, int)
    sw = degenerate_scene("walking", stereo=True, rng=np.random.default_rng(3))
    with pytest.raises(InputError, match="gates"):
        solve_p2o(sw.window, gates={"max_cond": 1e4})
    assert DEFAULT_GATES == QualityGates()


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**31 - 1), stereo=st.booleans(),
       name=st.sampled_from(["static", "constant_velocity", "pure_rotation"]),
       sigma=st.sampled_from([0.0, 0.3, 1.0]), start=st.integers(5, 60))
def test_degenerate_scenes_fuzzed(seed, stereo, name, sigma, start):
    """Over random seeds, noise and start frames the verdicts hold: mono degenerate, stereo solvable."""
    sw = degenerate_scene(name, stereo=stereo, rng=np.random.default_rng(seed), sigma_px=sigma, start=start)
    res = solve_p2o(sw.window)
    if stereo:
        # solvable; without translation the only parallax is the 10 cm baseline's, which for
        # scenes drawn mostly far away can fall under the parallax gate (a verdict on the
        # scene depth, not on the motion)
        allowed = {Status.OK} if name == "constant_velocity" else {Status.OK, Status.LOW_PARALLAX}
        assert res.status in allowed, res.reason
        assert np.linalg.norm(res.v0 - sw.truth.v0) < 0.05 + 0.35 * sigma
    else:
        assert res.status is {"static": Status.STATIC, "constant_velocity": Status.LOW_ACCELERATION,
                              "pure_rotation": Status.LOW_PARALLAX}[name], res.reason
