"""IMU integration: second-order accuracy of R_I(t) and the eq. (3) position basis."""

import numpy as np
import pytest

from visfm_gtsam import ImuData, InputError
from visfm_gtsam.kinematics import ImuKinematics
from visfm_gtsam.lie import so3_log
from visfm_gtsam.sim import sample_imu, walking_trajectory

T0, T1 = 0.7, 1.1


def _errors(rate, t_query):
    traj = walking_trajectory(np.random.default_rng(3))
    imu = sample_imu(traj, 0.0, 2.0, rate)
    kin = ImuKinematics(imu, T0, T1)
    terms = kin.at(t_query)
    R0 = traj.rotation(T0)[0]
    R_true = np.einsum("ji,njk->nik", R0, traj.rotation(t_query))
    p_true = (traj.position(t_query) - traj.position(T0)) @ R0
    v0 = R0.T @ traj.velocity(T0)[0]
    g0 = R0.T @ traj.g_world
    dt = terms.dt
    p = dt[:, None] * v0 + 0.5 * (dt * dt)[:, None] * g0 + terms.S
    rot_err = np.linalg.norm(so3_log(np.einsum("nji,njk->nik", R_true, terms.R)), axis=1).max()
    return rot_err, np.linalg.norm(p - p_true, axis=1).max()


def test_second_order_convergence_between_samples(backend):
    # query times deliberately off the IMU grid (rolling-shutter rows)
    tq = np.linspace(T0, T1, 37) + 0.00031
    tq = tq[tq <= T1]
    errs = [_errors(r, tq) for r in (200, 400, 800)]
    for (r_a, p_a), (r_b, p_b) in zip(errs, errs[1:]):
        assert r_a / r_b > 3.5, errs
        assert p_a / p_b > 3.5, errs
    # measured (seed 3, both backends): rotation 4.8e-6, 1.2e-6, 3.0e-7 rad; position 4.0e-5, 9.9e-6, 2.5e-6 m
    # at 200, 400, 800 Hz (ratios 4.0)
    assert errs[0][0] < 1.2e-5 and errs[-1][0] < 7.5e-7, errs
    assert errs[0][1] < 1e-4 and errs[-1][1] < 6e-6, errs  # metres over 0.4 s


def test_literal_rectangle_rule_would_be_worse(backend):
    """The second-order scheme beats eq. (3) read literally by orders of magnitude."""
    traj = walking_trajectory(np.random.default_rng(3))
    rate = 200.0
    imu = sample_imu(traj, 0.0, 2.0, rate)
    i0 = int(np.searchsorted(imu.t, T0))
    n = int(round((T1 - T0) * rate))
    ts = imu.t[i0:i0 + n + 1]
    # rectangle rule: R_k = prod exp(w_k Ts), p = Ts^2/2 sum beta_k R_k a_k
    from visfm_gtsam.lie import so3_exp
    Ts = 1.0 / rate
    R = np.eye(3)
    Rs = []
    for k in range(n):
        Rs.append(R)
        R = R @ so3_exp(imu.gyro[i0 + k] * Ts)
    beta = 2 * (n - np.arange(n)) - 1
    S_rect = 0.5 * Ts * Ts * np.einsum("k,kij,kj->i", beta, np.array(Rs), imu.acc[i0:i0 + n])
    R0 = traj.rotation(ts[0])[0]
    dt = ts[-1] - ts[0]
    p_true = R0.T @ (traj.position(ts[-1])[0] - traj.position(ts[0])[0])
    v0 = R0.T @ traj.velocity(ts[0])[0]
    g0 = R0.T @ traj.g_world
    base = dt * v0 + 0.5 * dt * dt * g0
    kin_exact = ImuKinematics(imu, ts[0], ts[-1])
    err_second = np.linalg.norm(base + kin_exact.at([ts[-1]]).S[0] - p_true)
    err_rect = np.linalg.norm(base + S_rect - p_true)
    # measured: 4.2e-5 m against 2.8e-3 m for the rectangle rule (66x)
    assert err_second < 1e-4 and err_second * 20 < err_rect, (err_second, err_rect)


def test_grid_nodes_and_continuity():
    traj = walking_trajectory(np.random.default_rng(4))
    imu = sample_imu(traj, 0.0, 1.0, 200.0)
    kin = ImuKinematics(imu, 0.1234, 0.8)
    g = kin.grid
    a = kin.at(g)
    assert np.allclose(a.R[0], np.eye(3)) and np.allclose(a.S[0], 0) and np.allclose(a.B[0], 0)
    # limits from the left and right at an inner node agree
    k = 10
    eps = 1e-9
    left, right = kin.at([g[k] - eps]), kin.at([g[k] + eps])
    assert np.allclose(left.S, right.S, atol=1e-8) and np.allclose(left.R, right.R, atol=1e-8)
    # B(t) of a non-rotating body is dt^2/2 I
    imu0 = ImuData(imu.t, np.zeros_like(imu.gyro), imu.acc)
    b = ImuKinematics(imu0, 0.1234, 0.8).at([0.5]).B[0]
    assert np.allclose(b, 0.5 * (0.5 - 0.1234) ** 2 * np.eye(3), atol=1e-12)


def test_gyro_bias_is_removed():
    traj = walking_trajectory(np.random.default_rng(5))
    imu = sample_imu(traj, 0.0, 1.0, 400.0)
    bg = np.array([0.02, -0.05, 0.08])
    biased = ImuData(imu.t, imu.gyro + bg, imu.acc)
    a = ImuKinematics(imu, 0.2, 0.7).at([0.7])
    b = ImuKinematics(biased, 0.2, 0.7, gyro_bias=bg).at([0.7])
    assert np.allclose(a.R, b.R, atol=1e-12) and np.allclose(a.S, b.S, atol=1e-12)


def test_query_outside_window_is_an_input_error():
    traj = walking_trajectory(np.random.default_rng(5))
    imu = sample_imu(traj, 0.0, 1.0, 400.0)
    kin = ImuKinematics(imu, 0.2, 0.7)
    with pytest.raises(InputError, match="query times"):
        kin.at([0.9])
    with pytest.raises(InputError, match="covering"):
        ImuKinematics(imu, 0.2, 1.5)
