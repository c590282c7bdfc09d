"""EuRoC ASL writer and rendered sequences: round trip through read_euroc, exact tracks, bad inputs."""

import numpy as np
import pytest

from visfm_gtsam.errors import DataFormatError, InputError
from visfm_gtsam.imu_noise import ImuNoiseModel
from visfm_gtsam.io.euroc import read_euroc, read_euroc_camera_yaml
from visfm_gtsam.io.euroc_write import write_euroc
from visfm_gtsam.sim.render import project_visible
from visfm_gtsam.sim.rendered import (EUROC_IMU_NOISE, correspondences, euroc_like_rig, exact_tracks,
                                      load_exact_tracks, load_sequence, make_sequence, render_sequence)
from visfm_gtsam.types import Camera, ImuData, Rig


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("asl") / "walk"
    rig = euroc_like_rig(scale=0.25, row_time=1e-4)
    path = render_sequence(folder, motion="walking", duration=0.6, rig=rig, seed=3)
    return path, rig


def test_round_trip_through_read_euroc(rendered):
    import cv2

    path, rig = rendered
    seq = make_sequence(motion="walking", duration=0.6, rig=rig, seed=3)
    data = read_euroc(path)
    assert data.rig is not None and len(data.rig) == 2 and data.camera_names == ("cam0", "cam1")
    for got, want in zip(data.rig.cameras, rig.cameras):
        np.testing.assert_array_equal(got.K, want.K)
        np.testing.assert_array_equal(got.dist, want.dist)
        np.testing.assert_array_equal(got.T_imu_cam, want.T_imu_cam)
        assert got.model == "radtan" and got.row_time == want.row_time == 1e-4
        assert (got.width, got.height) == (188, 120)
    assert data.camera_rates == (20.0, 20.0)
    for tc in data.camera_times:
        np.testing.assert_allclose(tc, seq.frame_times, atol=1e-9)
    np.testing.assert_array_equal(data.imu.gyro, seq.imu.gyro)
    np.testing.assert_array_equal(data.imu.acc, seq.imu.acc)
    np.testing.assert_allclose(data.imu.t, seq.imu.t, atol=1e-9)
    assert data.imu_noise.gyro_noise_density == EUROC_IMU_NOISE.gyro_noise_density
    assert data.imu_noise.acc_random_walk == EUROC_IMU_NOISE.acc_random_walk and data.imu_noise.rate_hz == 200.0
    gt = data.ground_truth
    assert gt is not None
    np.testing.assert_array_equal(gt.p_w, seq.traj.position(seq.imu.t))
    np.testing.assert_allclose(gt.R_w, seq.traj.rotation(seq.imu.t), atol=1e-12)
    np.testing.assert_array_equal(gt.v_w, seq.traj.velocity(seq.imu.t))
    np.testing.assert_array_equal(gt.gyro_bias, seq.gyro_bias)
    np.testing.assert_array_equal(gt.acc_bias, seq.acc_bias)
    assert np.abs(seq.gyro_bias[0] - EUROC_IMU_NOISE.gyro_bias).max() == 0 and np.ptp(seq.acc_bias, axis=0).max() > 0
    # IMU = truth + bias + white noise of the stated density
    resid = data.imu.gyro - seq.traj.omega_body(seq.imu.t) - seq.gyro_bias
    assert 0.5 < resid.std() / (EUROC_IMU_NOISE.gyro_noise_density * np.sqrt(200.0)) < 1.5
    # images: one PNG per frame and camera, grey, the right size
    names = sorted((path / "mav0" / "cam1" / "data").iterdir())
    assert len(names) == len(seq.frame_times)
    img = cv2.imread(str(names[3]), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and img.shape == (120, 188) and img.std() > 20


def test_same_seed_same_folder(rendered, tmp_path):
    import cv2

    path, rig = rendered
    again = render_sequence(tmp_path / "again", motion="walking", duration=0.6, rig=rig, seed=3, tracks=False)
    other = render_sequence(tmp_path / "other", motion="walking", duration=0.6, rig=rig, seed=4, tracks=False)
    for name in ("imu0/data.csv", "state_groundtruth_estimate0/data.csv", "cam0/data.csv"):
        assert (path / "mav0" / name).read_text() == (again / "mav0" / name).read_text()
    assert (path / "mav0/imu0/data.csv").read_text() != (other / "mav0/imu0/data.csv").read_text()
    f = sorted((path / "mav0/cam0/data").iterdir())[2].name
    a = cv2.imread(str(path / "mav0/cam0/data" / f), cv2.IMREAD_UNCHANGED)
    b = cv2.imread(str(again / "mav0/cam0/data" / f), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(a, b)
    seq = load_sequence(path, rig=rig)
    assert np.array_equal(seq.imu.acc, read_euroc(path).imu.acc)


def test_exact_tracks_saved_and_consistent(rendered):
    path, rig = rendered
    tracks = load_exact_tracks(path)
    seq = load_sequence(path, rig=rig)
    assert len(tracks) > 500 and set(np.unique(tracks.cam)) == {0, 1}
    ids, counts = np.unique(tracks.point_id, return_counts=True)
    assert np.median(counts) >= 6  # points are tracked over many frames and both cameras
    sel = tracks.frame == 4
    for c in (0, 1):
        m = sel & (tracks.cam == c)
        uv, vis, t = project_visible(seq.scene, seq.traj, rig[c], float(seq.frame_times[4]),
                                     tracks.points_w[tracks.point_id[m]], margin_px=8.0)
        assert vis.all() and np.abs(uv - tracks.uv[m]).max() < 1e-9
        np.testing.assert_allclose(tracks.t[m], seq.frame_times[4] + tracks.uv[m, 1] * rig[c].row_time, atol=1e-12)
    again = exact_tracks(seq, n_points=20, seed_every=100, rng=np.random.default_rng(0))
    assert len(np.unique(again.point_id)) == 20 and np.all(again.frame_t[again.frame == 0] == 0.0)
    uv0 = np.array([[90.0, 60.0], [20.0, 30.0]])
    uv1, vis = correspondences(seq, 0, 0, uv0, 1, 1)
    assert vis.any() and np.all(np.isnan(uv1[~vis]))


def test_equidistant_and_global_shutter_round_trip(tmp_path):
    rig = euroc_like_rig(scale=0.1, model="equidistant")
    imu = ImuData(np.arange(5) * 0.005, np.ones((5, 3)) * 0.1, np.tile([0.0, 0.0, 9.81], (5, 1)))
    noise = ImuNoiseModel(gyro_noise_density=1e-4, gyro_random_walk=2e-5, acc_noise_density=2e-3, acc_random_walk=3e-3)
    frames = [(0.0, [np.zeros((48, 75), np.uint8)] * 2), (0.01, [np.full((48, 75), 7, np.uint8)] * 2)]
    write_euroc(tmp_path, imu=imu, rig=rig, frames=iter(frames), imu_noise=noise, t0_ns=123)
    data = read_euroc(tmp_path)
    for got, want in zip(data.rig.cameras, rig.cameras):
        assert got.model == "equidistant" and got.row_time == 0.0
        np.testing.assert_array_equal(got.dist, want.dist)
    assert data.t0_ns == 123 and data.ground_truth is None and data.camera_rates == (None, None)
    np.testing.assert_allclose(data.camera_times[1], [0.0, 0.01], atol=1e-12)
    assert data.imu_noise.gyro_random_walk == 2e-5
    with pytest.raises(InputError) as exc:
        write_euroc(tmp_path, imu=imu, rig=rig)
    assert exc.value.field == "folder"
    write_euroc(tmp_path, imu=imu, rig=rig, overwrite=True)  # no frames: calibration only
    assert read_euroc(tmp_path).camera_times == (None, None)


def test_reader_rejects_bad_equidistant_and_row_time(tmp_path):
    rig = euroc_like_rig(scale=0.1, model="equidistant", stereo=False, row_time=2e-5)
    imu = ImuData(np.arange(3) * 0.005, np.zeros((3, 3)), np.tile([0.0, 0.0, 9.81], (3, 1)))
    write_euroc(tmp_path, imu=imu, rig=rig)
    yaml = tmp_path / "mav0" / "cam0" / "sensor.yaml"
    cam, _ = read_euroc_camera_yaml(yaml)
    assert cam.model == "equidistant" and cam.row_time == 2e-5
    text = yaml.read_text()
    yaml.write_text(text.replace("distortion_coefficients: [", "distortion_coefficients: [0.0, "))
    with pytest.raises(DataFormatError) as exc:
        read_euroc_camera_yaml(yaml)
    assert "distortion_coefficients" in exc.value.field
    yaml.write_text(text.replace("row_time: 2.0e-05", "row_time: -1.0"))
    with pytest.raises(DataFormatError) as exc:
        read_euroc_camera_yaml(yaml)
    assert "row_time" in exc.value.field


def test_writer_bad_inputs_name_the_field(tmp_path):
    rig = euroc_like_rig(scale=0.1)
    imu = ImuData(np.arange(3) * 0.005, np.zeros((3, 3)), np.tile([0.0, 0.0, 9.81], (3, 1)))
    good = np.zeros((48, 75), np.uint8)
    skew = Camera(np.eye(4), K=[[100.0, 1.0, 37.0], [0, 100.0, 24.0], [0, 0, 1]], width=75, height=48)
    cases = [
        (dict(rig=Rig((Camera(np.eye(4)),))), "rig.cameras[0]"),
        (dict(rig=Rig((skew,))), "rig.cameras[0].K"),
        (dict(rig="cam0"), "rig"),
        (dict(imu=np.zeros(3)), "imu"),
        (dict(frames=[(0.0, [good, good.astype(float)])]), "frames[0].images[1]"),
        (dict(frames=[(0.0, [good, good[:10]])]), "frames[0].images[1]"),
        (dict(frames=[(0.0, [good])]), "frames[0].images"),
        (dict(frames=[(0.1, [good, good]), (0.1, [good, good])]), "frames[1].t"),
        (dict(frames=[0.0]), "frames[0]"),
        (dict(t0_ns=-5), "t0_ns"),
        (dict(imu_noise=(1, 2, 3, 4)), "imu_noise"),
        (dict(camera_rate_hz=0.0), "camera_rate_hz"),
    ]
    for i, (kw, field) in enumerate(cases):
        args = dict(imu=imu, rig=rig)
        args.update(kw)
        with pytest.raises(InputError) as exc:
            write_euroc(tmp_path / f"case{i}", **args)
        assert exc.value.field == field, (field, str(exc.value))
    for kw, field in [(dict(motion="crawling"), "motion"), (dict(seed=-1), "seed"), (dict(duration=0.0), "duration"),
                      (dict(imu_rate=10.0), "imu_rate"), (dict(rig="stereo"), "rig")]:
        with pytest.raises(InputError) as exc:
            make_sequence(**kw)
        assert exc.value.field == field
    with pytest.raises(InputError) as exc:
        load_exact_tracks(tmp_path)
    assert exc.value.field == "folder"
