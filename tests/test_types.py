"""Bad input: every invalid field of every input type raises InputError naming it."""

import numpy as np
import pytest

from visfm_gtsam import (Camera, ImuData, InputError, Observations, Rig, Window, observations_from_pixels,
                         solve_o2o, solve_p2o)
from visfm_gtsam.sim import make_rig

K = 50


def imu_ok(**kw):
    t = np.arange(K) * 0.01
    d = dict(t=t, gyro=np.zeros((K, 3)), acc=np.tile([0, 0, 9.81], (K, 1)))
    d.update(kw)
    return d


def obs_ok(**kw):
    d = dict(t=np.array([0.1, 0.1, 0.2, 0.2]), cam=np.array([0, 0, 0, 0]), point_id=np.array([1, 2, 1, 2]),
             xy=np.zeros((4, 2)))
    d.update(kw)
    return d


@pytest.mark.parametrize("kw, field, text", [
    (dict(gyro=np.zeros((K, 2))), "imu.gyro", "shape (K, 3)"),
    (dict(acc=np.zeros((K - 1, 3))), "imu.acc", "K=50"),
    (dict(t=np.arange(K) * 0.01 * np.r_[np.ones(K - 1), 0.5]), "imu.t", "strictly increasing"),
    (dict(t=np.r_[np.arange(K - 1) * 0.01, 0.48]), "imu.t", "duplicate"),
    (dict(gyro=np.full((K, 3), np.nan)), "imu.gyro", "finite"),
    (dict(acc=[["a", "b", "c"]] * K), "imu.acc", "numeric"),
    (dict(t=np.array([0.0]), gyro=np.zeros((1, 3)), acc=np.zeros((1, 3))), "imu.t", "at least 2"),
    (dict(t=None), "imu.t", "array"),
])
def test_imu_bad_fields(kw, field, text):
    with pytest.raises(InputError) as e:
        ImuData(**imu_ok(**kw))
    assert e.value.field == field and text in str(e.value), str(e.value)


@pytest.mark.parametrize("kw, field, text", [
    (dict(xy=np.zeros((4, 3))), "obs.xy", "shape (N, 2)"),
    (dict(cam=np.array([0, 0, -1, 0])), "obs.cam", "non-negative"),
    (dict(point_id=np.array([1.5, 2, 1, 2])), "obs.point_id", "integer"),
    (dict(t=np.array([0.1, np.inf, 0.2, 0.2])), "obs.t", "finite"),
    (dict(t=np.array([0.1, 0.1])), "obs.cam", "N=2"),
    (dict(frame_t=np.array([0.1, 0.1, 0.25, 0.2])), "obs.frame_t", "<= observation time"),
    (dict(t=np.zeros(0), cam=np.zeros(0), point_id=np.zeros(0), xy=np.zeros((0, 2))), "obs", "at least one"),
])
def test_observation_bad_fields(kw, field, text):
    with pytest.raises(InputError) as e:
        Observations(**obs_ok(**kw))
    assert e.value.field == field and text in str(e.value), str(e.value)


def test_bearings_must_be_unit_nonzero_and_in_front():
    t, cam, pid = [0.0, 0.1], [0, 0], [3, 3]
    with pytest.raises(InputError, match="non-zero"):
        Observations.from_bearings(t, cam, pid, [[0, 0, 0], [0, 0, 1]])
    with pytest.raises(InputError, match="unit vectors"):
        Observations.from_bearings(t, cam, pid, [[0, 0, 2], [0, 0, 1]])
    with pytest.raises(InputError, match="in front"):
        Observations.from_bearings(t, cam, pid, [[0, 0, -1], [0, 0, 1]])
    o = Observations.from_bearings(t, cam, pid, [[0.6, 0, 0.8], [0, 0, 1]])
    assert np.allclose(o.xy[0], [0.75, 0.0])


@pytest.mark.parametrize("kw, field, text", [
    (dict(T_imu_cam=np.eye(3)), "camera.T_imu_cam", "shape (4, 4)"),
    (dict(T_imu_cam=np.diag([1, 1, -1, 1.0])), "camera.T_imu_cam", "rigid"),
    (dict(T_imu_cam=np.diag([2, 1, 1, 1.0])), "camera.T_imu_cam", "rigid"),
    (dict(T_imu_cam=np.r_[np.eye(4)[:3], [[0, 0, 1, 1]]]), "camera.T_imu_cam", "last row"),
    (dict(K=np.diag([-400, 400, 1.0])), "camera.K", "fx, fy > 0"),
    (dict(K=np.diag([400, -400, 1.0])), "camera.K", "fx, fy > 0"),
    (dict(K=np.diag([400, 400, 2.0])), "camera.K", "K[2,2] = 1"),
    (dict(K=np.array([[400, 0, 320], [5, 400, 240], [0, 0, 1.0]])), "camera.K", "upper-triangular"),
    (dict(K=np.array([[400, 0, 320], [0, 400, 240], [1e-3, 0, 1.0]])), "camera.K", "upper-triangular"),
    (dict(K=np.array([[400, 0, 320], [0, 400, 240], [0, 0.5, 1.0]])), "camera.K", "upper-triangular"),
    (dict(K=np.eye(2)), "camera.K", "shape (3, 3)"),
    (dict(K=np.full((3, 3), np.nan)), "camera.K", "finite"),
    (dict(T_imu_cam=np.full((4, 4), np.inf)), "camera.T_imu_cam", "finite"),
    (dict(model="pinhole"), "camera.model", "one of"),
    (dict(model="equidistant", dist=np.zeros(5)), "camera.dist", "4 equidistant"),
    (dict(dist=np.zeros(3)), "camera.dist", "4, 5, 8, 12 or 14"),
    (dict(width=0), "camera.width", "positive integer"),
    (dict(height=480.5), "camera.height", "positive integer"),
    (dict(row_time=-1e-5), "camera.row_time", "non-negative"),
])
def test_camera_bad_fields(kw, field, text):
    d = dict(T_imu_cam=np.eye(4))
    d.update(kw)
    with pytest.raises(InputError) as e:
        Camera(**d)
    assert e.value.field == field and text in str(e.value), str(e.value)


def test_camera_valid_intrinsics_are_kept():
    K = np.array([[400.0, 0.5, 320.0], [0.0, 410.0, 240.0], [0.0, 0.0, 1.0]])   # skew is allowed
    cam = Camera(np.eye(4), K=K, dist=np.zeros(5), width=640, height=480, row_time=2e-5)
    assert np.array_equal(cam.K, K) and cam.focal_px == 405.0 and cam.rolling_shutter


def test_rig_bad_fields():
    with pytest.raises(InputError, match="rig.cameras"):
        Rig(())
    with pytest.raises(InputError, match=r"rig.cameras\[1\]"):
        Rig((Camera(np.eye(4)), "camera"))


def _window(**kw):
    d = dict(imu=ImuData(**imu_ok()), rig=Rig((Camera(np.eye(4)),)), obs=Observations(**obs_ok()))
    d.update(kw)
    return Window(**d)


def _gappy_imu():
    t = np.r_[np.arange(20) * 0.01, 0.5 + np.arange(20) * 0.01]
    return ImuData(t, np.zeros((40, 3)), np.tile([0, 0, 9.81], (40, 1)))


@pytest.mark.parametrize("kw, field, text", [
    (lambda: dict(obs=Observations(**obs_ok(cam=np.array([0, 1, 0, 0])))), "obs.cam",
     r"camera indices in [0, 0]"),
    (lambda: dict(obs=Observations(**obs_ok(t=np.array([0.1, 0.1, 0.7, 0.7])))), "window.imu.t",
     "IMU samples covering"),
    (lambda: dict(t0=0.15), "window.t0", "earliest observation time"),
    (lambda: dict(t0=float("nan")), "window.t0", "finite"),
    (lambda: dict(obs=Observations(**obs_ok(point_id=np.array([1, 2, 1, 3])))), "obs.point_id", "tracks of at least 2"),
    (lambda: dict(obs=Observations(**obs_ok(t=np.array([0.1, 0.1, 0.1, 0.2]), point_id=np.array([1, 2, 1, 2])))),
     "obs", "at most one observation per"),
    (lambda: dict(imu=_gappy_imu(), obs=Observations(**obs_ok(t=np.array([0.1, 0.1, 0.6, 0.6])))), "window.imu.t",
     "gap"),
    (lambda: dict(imu="imu"), "window.imu", "an ImuData"),
    (lambda: dict(rig=[Camera(np.eye(4))]), "window.rig", "a Rig"),
    (lambda: dict(obs="obs"), "window.obs", "an Observations"),
    (lambda: dict(max_imu_gap=-1.0), "window.max_imu_gap", "positive"),
])
def test_window_bad_fields(kw, field, text):
    with pytest.raises(InputError) as e:
        _window(**kw())
    assert e.value.field == field and text in str(e.value), str(e.value)


def test_window_defaults():
    w = _window()
    assert w.t0 == 0.1 and w.t_end == 0.2 and np.array_equal(w.frame_times, [0.1, 0.2])
    assert _window(rig=Camera(np.eye(4))).rig[0].T_imu_cam.shape == (4, 4)   # a single Camera is a rig


def test_solver_bad_arguments():
    w = _window()
    for solver in (solve_p2o, solve_o2o):
        with pytest.raises(InputError, match="window"):
            solver("window")
        with pytest.raises(InputError, match="gravity"):
            solver(w, gravity=-9.81)
        with pytest.raises(InputError, match="gyro_bias"):
            solver(w, gyro_bias=np.zeros(2))
        with pytest.raises(InputError, match="acc_bias"):
            solver(w, acc_bias="yes")


def test_pixels_helper_undistorts_and_times_rolling_shutter_rows():
    dist = np.array([-0.28, 0.07, 2e-4, 2e-5])
    rig = make_rig(stereo=False, dist=dist, row_time=2e-5)
    cam = rig[0]
    xy_true = np.array([[0.1, -0.2], [-0.3, 0.25], [0.0, 0.0]])
    from visfm_gtsam.sim import distort
    uv = distort(xy_true, dist) @ cam.K[:2, :2].T + cam.K[:2, 2]
    obs = observations_from_pixels(rig, np.full(3, 1.0), np.zeros(3, int), np.arange(3), uv)
    assert np.allclose(obs.xy, xy_true, atol=1e-9)
    assert np.allclose(obs.t, 1.0 + uv[:, 1] * 2e-5)  # the distorted (measured) row
    assert np.allclose(obs.frame_t, 1.0)
    with pytest.raises(InputError, match="uv: expected pixels inside"):
        observations_from_pixels(rig, [1.0], [0], [0], [[700.0, 10.0]])
    with pytest.raises(InputError, match="cam: expected camera indices"):
        observations_from_pixels(rig, [1.0], [1], [0], [[10.0, 10.0]])
    nok = Rig((Camera(np.eye(4)),))
    with pytest.raises(InputError, match="K"):
        observations_from_pixels(nok, [1.0], [0], [0], [[10.0, 10.0]])


def test_rig_extrinsics_are_cached_read_only_and_baseline_is_the_camera_spread():
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, 3] = (0.11, 0.0, 0.0)
    rig = Rig((Camera(T0), Camera(T1)))
    assert rig.R_imu_cam is rig.R_imu_cam and rig.R_imu_cam.shape == (2, 3, 3)
    with pytest.raises(ValueError):
        rig.R_imu_cam[0, 0, 0] = 2.0      # shared by every solve of the rig: not writable
    with pytest.raises(ValueError):
        rig.p_imu_cam[1, 0] = 0.0
    assert rig.baseline == pytest.approx(0.11)
    assert Rig((Camera(T1),)).baseline == 0.0
