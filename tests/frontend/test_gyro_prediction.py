"""The KLT guess from the gyroscope: integrated rotation, camera rotation, infinite homography.

For a camera that only rotates, the pixel of a point in the next image follows from the previous pixel
alone: undistort, rotate the ray by ``c1_R_c0 = c_R_b b1_R_b0 b_R_c``, re-distort.  The rigs here have
a camera-IMU rotation far from the identity (and no lever arm, so the camera does not translate), the
true projections come from the trajectory and an independent lens model, and every check is paired
with the transposed rotation to show that the scene tells the two apart.

Measured (seeded): the integrated gyroscope 4e-8 to 9.5e-8 rad from the true rotation at 800 Hz (the
midpoint rule on a varying rate); predicted pixels 2e-5 to 7.4e-5 px from the projections (that
rotation error times the focal length) for 15-52 px of image motion, against 31-105 px with the
rotation transposed; the tracker's guess 5e-13 px from the renderer's exact correspondences (constant
rate: exact up to rounding), KLT 0.03-0.037 px.
"""

import numpy as np
import pytest

import visfm_gtsam.frontend.tracker as tracker_mod
from visfm_gtsam.frontend import FeatureTracker, camera_rotation, gyro_rotation, rotate_pixels
from visfm_gtsam.lie import so3_exp, so3_log
from visfm_gtsam.sim import ImuNoise, distort
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.sim.scene import sample_imu
from visfm_gtsam.sim.trajectory import pure_rotation_trajectory
from visfm_gtsam.types import Camera, Rig

K = np.array([[458.6, 0.0, 367.2], [0.0, 457.3, 248.4], [0.0, 0.0, 1.0]])
W, H = 752, 480
DIST = {"pinhole": None, "radtan": np.array([-0.283, 0.074, 0.0002, 1.8e-5]),
        "equidistant": np.array([-0.013, 0.021, -0.012, 0.003])}
#: b_R_c: the camera looks along body x, then a 25 deg rotation about a skew axis (no symmetry to hide behind)
B_R_C = so3_exp(np.radians(25.0) * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])) @ \
    np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _camera(model: str) -> Camera:
    T = np.eye(4)
    T[:3, :3] = B_R_C
    return Camera(T, K=K, dist=DIST[model], width=W, height=H, model="equidistant" if model == "equidistant"
                  else "radtan")


def _project(model: str, rays: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of camera rays (n, 3) (z > 0), lens models written out here (sim's radtan; the
    equidistant theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8))."""
    xy = rays[:, :2] / rays[:, 2:3]
    if model == "equidistant":
        r = np.linalg.norm(xy, axis=1)
        th = np.arctan(r)
        k1, k2, k3, k4 = DIST[model]
        thd = th * (1 + k1 * th ** 2 + k2 * th ** 4 + k3 * th ** 6 + k4 * th ** 8)
        xy = xy * (thd / r)[:, None]
    else:
        xy = distort(xy, DIST[model])
    return xy @ K[:2, :2].T + K[:2, 2]


def _angle(R_a, R_b) -> float:
    return float(np.linalg.norm(so3_log(R_a.T @ R_b)))


@pytest.fixture(scope="module")
def motion():
    """A pure rotation about all axes (up to ~45 deg/s) and its noise-free 800 Hz gyroscope, plus a biased one."""
    traj = pure_rotation_trajectory(np.random.default_rng(4))
    imu = sample_imu(traj, 0.0, 2.0, 800.0, ImuNoise())
    bias = np.array([0.02, -0.015, 0.01])
    biased = sample_imu(traj, 0.0, 2.0, 800.0, ImuNoise(gyro_bias=tuple(bias)))
    return traj, imu, biased, bias


INTERVALS = [(0.30, 0.35), (0.71, 0.81), (1.203, 1.3417)]


@pytest.mark.parametrize("t0, t1", INTERVALS)
def test_gyro_rotation_is_the_true_body_rotation(motion, t0, t1):
    traj, imu, biased, bias = motion
    R0, R1 = traj.rotation([t0, t1])
    b0_R_b1 = R0.T @ R1
    assert _angle(b0_R_b1, np.eye(3)) > 0.02   # a real rotation (measured 0.037-0.106 rad)
    assert _angle(gyro_rotation(imu, t0, t1), b0_R_b1) < 2.5e-7   # measured 4e-8 to 9.5e-8 rad
    assert _angle(gyro_rotation(biased, t0, t1, bias), b0_R_b1) < 2.5e-7   # the same
    # the transposed rotation is far off (twice the rotation)
    assert _angle(gyro_rotation(imu, t0, t1).T, b0_R_b1) > 1.5 * _angle(b0_R_b1, np.eye(3))


@pytest.mark.parametrize("t0, t1", INTERVALS)
def test_camera_rotation_maps_rays_of_the_first_view_into_the_second(motion, t0, t1):
    traj, _, _, _ = motion
    cam = _camera("pinhole")
    R0, R1 = traj.rotation([t0, t1])
    c1_R_c0_true = (R1 @ B_R_C).T @ (R0 @ B_R_C)
    c1_R_c0 = camera_rotation(cam, R0.T @ R1)
    np.testing.assert_allclose(c1_R_c0, c1_R_c0_true, atol=1e-12)
    # a world direction seen in both views: its ray in view 1 is c1_R_c0 times its ray in view 0
    d_w = np.random.default_rng(0).normal(size=(20, 3))
    rays0 = d_w @ (R0 @ B_R_C)        # (R_wc0^T d)^T
    rays1 = d_w @ (R1 @ B_R_C)
    np.testing.assert_allclose(rays0 @ c1_R_c0.T, rays1, atol=1e-12)


def _scene_rays(rng, n=200, half_fov=0.55):
    """Camera rays (n, 3) spread over the image (within half_fov rad of the axis)."""
    a = rng.uniform(-half_fov, half_fov, (n, 2))
    r = np.column_stack([np.tan(a[:, 0]), np.tan(a[:, 1]) * 0.7, np.ones(n)])
    return r * rng.uniform(1.0, 20.0, (n, 1))   # any depth: a pure rotation does not care


@pytest.mark.parametrize("model", ["pinhole", "radtan", "equidistant"])
@pytest.mark.parametrize("t0, t1", INTERVALS)
def test_predicted_pixels_of_a_pure_rotation_equal_the_projections(motion, model, t0, t1):
    traj, imu, _, _ = motion
    cam = _camera(model)
    R0, R1 = traj.rotation([t0, t1])
    X_c0 = _scene_rays(np.random.default_rng(1))
    X_c1 = X_c0 @ ((R1 @ B_R_C).T @ (R0 @ B_R_C)).T
    uv0, uv1 = _project(model, X_c0), _project(model, X_c1)
    inside = (X_c1[:, 2] > 0) & np.all((uv1 >= 0) & (uv1 <= [W - 1, H - 1]), axis=1) \
        & np.all((uv0 >= 0) & (uv0 <= [W - 1, H - 1]), axis=1)
    uv0, uv1 = uv0[inside], uv1[inside]
    assert uv0.shape[0] >= 50
    assert np.median(np.linalg.norm(uv1 - uv0, axis=1)) > 10.0   # the image really moves (measured 15-52 px)
    b0_R_b1 = gyro_rotation(imu, t0, t1)
    pred = rotate_pixels(cam, uv0, camera_rotation(cam, b0_R_b1))
    err = np.linalg.norm(pred - uv1, axis=1)
    assert np.all(np.isfinite(err)) and err.max() < 2e-4, err.max()   # measured 2e-5 to 7.4e-5 px
    # the same prediction with the body rotation transposed misses by tens of pixels
    wrong = rotate_pixels(cam, uv0, camera_rotation(cam, b0_R_b1.T))
    assert np.nanmedian(np.linalg.norm(wrong - uv1, axis=1)) > 10.0   # measured 31-105 px


def test_rotate_pixels_is_the_infinite_homography_for_a_pinhole():
    """Without distortion the prediction is K R K^-1 on homogeneous pixels."""
    cam = _camera("pinhole")
    R = so3_exp(np.array([0.03, -0.05, 0.02]))
    uv = np.random.default_rng(2).uniform([50, 50], [W - 50, H - 50], (30, 2))
    h = np.column_stack([uv, np.ones(30)]) @ (K @ R @ np.linalg.inv(K)).T
    np.testing.assert_allclose(rotate_pixels(cam, uv, R), h[:, :2] / h[:, 2:3], atol=1e-9)
    assert np.median(np.linalg.norm(rotate_pixels(cam, uv, R.T) - h[:, :2] / h[:, 2:3], axis=1)) > 10.0


@pytest.mark.parametrize("model", ["radtan", "equidistant"])
def test_tracker_seeds_klt_with_the_predicted_pixels(model, monkeypatch):
    """The guess the tracker hands to KLT on rendered images of a rotating camera is the exact pixel of
    the renderer (PlanarScene.transfer), and KLT ends there."""
    rig = Rig((_camera(model),))
    scene = PlanarScene(rig, random_texture(np.random.default_rng(0)), depth_m=3.0)
    omega = np.array([0.25, -0.4, 0.5])   # body rad/s; ~0.035 rad per 50 ms frame
    pose = constant_twist(omega, np.zeros(3), w_R_b0=B_R_C.T)   # camera 0 facing the plane at t = 0
    imu = constant_twist_imu(omega, 0.0, 0.3, rate_hz=400.0)
    seen = []
    original = tracker_mod.klt_track

    def spy(img0, img1, uv0, guess, config, *args, **kwargs):
        out = original(img0, img1, uv0, guess, config, *args, **kwargs)
        seen.append((uv0.copy(), guess.copy(), out[0].copy(), out[1].copy()))
        return out

    monkeypatch.setattr(tracker_mod, "klt_track", spy)
    tr = FeatureTracker(rig)
    times = [0.0, 0.05, 0.1, 0.15]
    for t in times:
        tr.process(t, scene.render(t, pose), imu)
    assert len(seen) == len(times) - 1
    for (uv0, guess, uv1, ok), ta, tb in zip(seen, times[:-1], times[1:]):
        true = scene.transfer(uv0, 0, ta, 0, tb, pose)
        fin = np.all(np.isfinite(true), axis=1) & np.all((true >= 0) & (true <= [W - 1, H - 1]), axis=1)
        assert fin.sum() >= 50
        moved = np.linalg.norm(true[fin] - uv0[fin], axis=1)
        assert np.median(moved) > 8.0   # measured 14.9-15.3 px
        err = np.linalg.norm(guess[fin] - true[fin], axis=1)
        assert err.max() < 1e-9, err.max()   # measured 5e-13 px: exact up to rounding
        klt = np.linalg.norm(uv1[fin & ok] - true[fin & ok], axis=1)
        assert np.median(klt) < 0.1   # measured 0.032-0.037 px
