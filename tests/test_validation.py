"""Input validation added for the robustness work: each case names its field."""

import numpy as np
import pytest

from visfm_gtsam import Camera, ImuData, ImuKinematics, InputError, KinematicTerms, Observations, Rig, Window, solve_p2o
from visfm_gtsam.types import MAX_NORMALIZED_COORD

K = 50
T = np.arange(K) * 0.01
G = np.zeros((K, 3))
A = np.tile([0, 0, 9.81], (K, 1))


def _window():
    obs = Observations([0.1, 0.1, 0.2, 0.2, 0.3, 0.3], [0] * 6, [1, 2, 1, 2, 1, 2],
                       [[0, 0], [0.1, 0], [0.01, 0], [0.11, 0.01], [0.02, 0], [0.12, 0.02]])
    return Window(ImuData(T, G, A), Rig((Camera(np.eye(4)),)), obs)


@pytest.mark.parametrize("make, field", [
    (lambda: ImuData(T > 0.1, G, A), "imu.t"),
    (lambda: ImuData(T, G.astype(complex), A), "imu.gyro"),
    (lambda: Observations([0.1, 0.2], [True, True], [1, 1], np.zeros((2, 2))), "obs.cam"),
    (lambda: Observations([0.1, 0.2], [0, 0], [1, 1], [[0, 0], [MAX_NORMALIZED_COORD * 2, 0]]), "obs.xy"),
    (lambda: Observations.from_bearings([0.1, 0.2, 0.3], [0, 0], [1, 1], [[0, 0, 1], [0, 0, 1]]), "obs.t"),
    (lambda: Observations.from_bearings([0.1, 0.2], [0, 0], [1, 1], [[0, 0, 1], [0, 0, 1]], tol=-1), "tol"),
    (lambda: ImuKinematics("imu", 0.0, 0.3), "imu"),
    (lambda: ImuKinematics(ImuData(T, G, A), float("nan"), 0.3), "t0"),
    (lambda: ImuKinematics(ImuData(T, G, A), 0.0, "0.3"), "t_end"),
    (lambda: ImuKinematics(ImuData(T, G, A), 0.0, 0.3, gyro_bias=[0.0, 0.0]), "gyro_bias"),
    (lambda: ImuKinematics(ImuData(T, G, A), 0.0, 0.3).at([0.1, float("nan")]), "t"),
])
def test_new_validations(make, field):
    with pytest.raises(InputError) as e:
        make()
    assert e.value.field == field, str(e.value)


def test_injected_kinematics_are_checked():
    w = _window()

    class NotRotations:
        t0 = w.t0

        def at(self, t):
            n = np.atleast_1d(t).shape[0]
            return KinematicTerms(np.asarray(t) - w.t0, np.tile(2 * np.eye(3), (n, 1, 1)), np.zeros((n, 3)),
                                  np.zeros((n, 3, 3)))

    with pytest.raises(InputError) as e:
        solve_p2o(w, kinematics=NotRotations())
    assert e.value.field == "kinematics.at(t).R"

    class NoTerms:
        t0 = w.t0

        def at(self, t):
            return {"R": None}

    with pytest.raises(InputError, match="KinematicTerms"):
        solve_p2o(w, kinematics=NoTerms())


def test_grazing_but_valid_coordinates_are_accepted():
    o = Observations([0.1, 0.2], [0, 0], [1, 1], [[999.0, -999.0], [0.0, 0.0]])
    assert np.all(np.isfinite(o.bearings()))
