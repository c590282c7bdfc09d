"""Images to trajectory: rendered sequences (exact ground truth) and the real EuRoC frames at rest.

Every path a user takes with images: an ASL folder through ``visfm vio`` / ``visfm init`` / ``visfm
track``, the same sequence as ROS1 and ROS2 bags with Kalibr files, a fisheye stereo rig, the real
static frames (static start), and the refusals.  Measured values are written beside the assertions.
"""

import json

import numpy as np
import pytest

from conftest import DATA, EUROC_V102
from visfm_gtsam.cli import main
from visfm_gtsam.cli.init import init_at
from visfm_gtsam.recording import load_recording
from visfm_gtsam.io.convert import asl_to_rosbag
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.tum import read_tum
from visfm_gtsam.metrics import ate_rmse, velocity_error
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence
from visfm_gtsam.types import Camera, Rig

STATIC = DATA / "euroc_v101_static"

#: The 3 s rendered flights are shorter than the default initialisation window (15 frames every 3rd,
#: 2.1 s): their streams start with a 10-frame window every 2nd frame (0.9 s), set through the tree.
SHORT = ["--set", "init.window_frames=10", "--set", "init.window_stride=2"]


def _json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def _ate(folder, traj):
    gt = read_euroc(folder).ground_truth
    tum = read_tum(traj)
    t = tum.t - read_euroc(folder).t0_abs
    ok = (t >= gt.t_start) & (t <= gt.t_end)
    return ate_rmse(tum.p_w[ok], gt.at(t[ok]).p_w)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """3 s of a room flight at ~1 m/s, half-resolution EuRoC-like stereo (376 x 240, radtan), 200 Hz IMU
    with EuRoC-like noise and biases."""
    root = tmp_path_factory.mktemp("flight")
    return render_sequence(root / "flight", motion="flight", duration=3.0, seed=7, rig=euroc_like_rig(scale=0.5))


def test_vio_on_a_rendered_folder_meets_the_ate_target(flight, tmp_path, capsys):
    out = tmp_path / "traj.txt"
    assert main(["vio", str(flight), "--out", str(out), "--quiet", "--no-plots", *SHORT]) == 0
    text = capsys.readouterr().out
    assert "tracks: frontend" in text
    assert _ate(flight, out) < 0.03  # measured 0.004 m (target 0.05)
    assert _ate(flight, tmp_path / "traj_online.txt") < 0.05  # measured 0.006 m (target 0.10)


def test_init_on_a_rendered_folder_against_ground_truth(flight, capsys):
    gt = read_euroc(flight).ground_truth
    errs = []
    for t0 in (0.3, 0.8):
        assert main(["init", str(flight), "--t0", str(t0), "--json"]) == 0
        r = _json(capsys)
        assert r["status"] == "ok" and r["tracks"] == "frontend"
        s = gt.at(np.array([r["t0"]]))
        errs.append(100.0 * velocity_error(np.array(r["v0_imu"]), s.R_w[0].T @ s.v_w[0]))
    assert max(errs) < 4.0  # percent; measured 1.09 and 1.63 % (target: median 5 %)


def test_track_then_init_on_the_csv_gives_the_same_answer(flight, tmp_path, capsys):
    csv = tmp_path / "tracks.csv"
    assert main(["track", str(flight), "--out", str(csv), "--quiet"]) == 0
    capsys.readouterr()
    assert (tmp_path / "tracks_overlay.png").stat().st_size > 10_000
    assert main(["init", str(csv), "--t0", "0.5", "--json"]) == 0
    a = _json(capsys)
    # the same tracks through the library: the front end over the whole folder, as visfm track ran it
    b = init_at(None, 0.5, recording=load_recording(flight))
    assert a["tracks"] == "file" and b["tracks"] == "frontend"
    assert np.allclose(a["v0_imu"], b["v0_imu"], atol=1e-9) and np.allclose(a["g0_imu"], b["g0_imu"], atol=1e-9)
    # visfm init on the folder tracks only from t0 (the frames its windows can use): other tracks,
    # the same answer within the window's accuracy
    assert main(["init", str(flight), "--t0", "0.5", "--json"]) == 0
    c = _json(capsys)
    assert c["status"] == "ok" and c["t0"] == pytest.approx(a["t0"], abs=1e-9)
    gt = read_euroc(flight).ground_truth
    s = gt.at(np.array([c["t0"]]))
    v_true = s.R_w[0].T @ s.v_w[0]
    errs = [100.0 * velocity_error(np.array(r["v0_imu"]), v_true) for r in (a, c)]
    assert max(errs) < 4.0, errs  # percent; measured 1.22 (tracks from the start) and 0.59 (from t0)


@pytest.mark.parametrize("version", ["ros1", "ros2"])
def test_a_bag_with_kalibr_files_gives_the_folder_trajectory(flight, tmp_path, version, capsys):
    bag = tmp_path / ("seq.bag" if version == "ros1" else "seq")
    paths = asl_to_rosbag(flight, bag, version=version)
    ref = tmp_path / "ref.txt"
    out = tmp_path / "bag.txt"
    assert main(["vio", str(flight), "--out", str(ref), "--quiet", "--no-plots", *SHORT]) == 0
    assert main(["vio", str(bag), "--calib", str(paths["camchain"]), "--imu-calib", str(paths["imu_yaml"]),
                 "--out", str(out), "--quiet", "--no-plots", *SHORT]) == 0
    capsys.readouterr()
    a, b = _ate(flight, ref), _ate(flight, out)
    assert abs(a - b) <= 0.1 * a + 1e-4  # same images, same calibration: measured identical
    assert main(["init", str(bag), "--calib", str(paths["camchain"]), "--t0", "0.5", "--json"]) == 0
    assert _json(capsys)["status"] == "ok"


def test_a_bag_without_calibration_is_refused(flight, tmp_path, capsys):
    bag = tmp_path / "seq.bag"
    asl_to_rosbag(flight, bag)
    assert main(["init", str(bag), "--t0", "0.5"]) == 2
    assert "--calib" in capsys.readouterr().err


def test_fisheye_stereo_runs_end_to_end(tmp_path, capsys):
    base = euroc_like_rig()
    K = np.array([[95.5, 0, 127.5], [0, 95.5, 127.5], [0, 0, 1.0]])  # ~190 deg diagonal, TUM-VI-like
    rig = Rig(tuple(Camera(c.T_imu_cam, K=K, dist=[0.0034, 0.0007, -0.0020, 0.0002], width=256, height=256,
                           model="equidistant") for c in base.cameras))
    folder = render_sequence(tmp_path / "fish", motion="flight", duration=3.0, seed=5, rig=rig)
    out = tmp_path / "traj.txt"
    assert main(["vio", str(folder), "--out", str(out), "--quiet", "--no-plots", *SHORT]) == 0
    capsys.readouterr()
    assert _ate(folder, out) < 0.03  # measured 0.010 m (target 0.05); 0.004 m at 512 x 512 over 6 s
    # (python scripts/render_sequence.py F --fisheye --duration 6 --seed 5 && visfm vio F)


def test_real_static_frames_init_answers_zero_velocity_and_the_accelerometer_gravity(capsys):
    assert main(["init", str(STATIC), "--t0", "0", "--json"]) == 0
    r = _json(capsys)
    assert r["status"] in ("ok", "static") and r["tracks"] == "frontend"
    assert np.linalg.norm(r["v0_imu"]) < 0.02  # m/s; measured 0.003
    d = read_euroc(STATIC)
    f = d.imu.acc[d.imu.t <= 0.3].mean(axis=0)
    cos = -np.dot(r["g0_imu"], f) / (np.linalg.norm(r["g0_imu"]) * np.linalg.norm(f))
    assert np.degrees(np.arccos(min(cos, 1.0))) < 1.0  # gravity along the mean specific force; measured 0.2 deg


def test_real_static_frames_vio_starts_static_and_stays_put(tmp_path, capsys):
    out = tmp_path / "traj.txt"
    # the 6 frames span 0.25 s: a static window of 0.2 s
    assert main(["vio", str(STATIC), "--out", str(out), "--quiet", "--no-plots",
                 "--set", "init.static_window=0.2"]) == 0
    assert "static initialisation" in capsys.readouterr().out
    p = read_tum(out).p_w
    assert np.abs(p - p[0]).max() < 0.01  # m; measured < 1e-3


def test_a_folder_without_images_needs_explicit_ground_truth_tracks(capsys):
    assert main(["init", str(EUROC_V102), "--t0", "5"]) == 2
    err = capsys.readouterr().err
    assert "--tracks groundtruth" in err and len(err.strip().splitlines()) == 1
    assert main(["init", str(EUROC_V102), "--t0", "5", "--tracks", "groundtruth", "--json"]) == 0
    assert _json(capsys)["tracks"] == "groundtruth"


def test_a_folder_with_neither_images_nor_tracks_is_refused(tmp_path, capsys):
    import shutil

    shutil.copytree(EUROC_V102, tmp_path / "d")
    shutil.rmtree(tmp_path / "d" / "mav0" / "state_groundtruth_estimate0")
    assert main(["vio", str(tmp_path / "d"), "--out", str(tmp_path / "t.txt")]) == 2
    err = capsys.readouterr().err
    assert "images" in err and len(err.strip().splitlines()) == 1


def test_a_missing_image_is_reported_from_the_front_end_process(tmp_path, capsys):
    """With --strict the first damaged frame stops the run: one line from the front end's process,
    naming the file; without it the frame is skipped and counted (tests/io/test_damaged_recordings.py)."""
    import shutil

    shutil.copytree(STATIC, tmp_path / "d")
    victim = sorted((tmp_path / "d" / "mav0" / "cam1" / "data").glob("*.png"))[3]
    victim.unlink()
    assert main(["vio", str(tmp_path / "d"), "--out", str(tmp_path / "t.txt"), "--quiet", "--no-plots",
                 "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and victim.name in err[0] and "readable image" in err[0]
    assert main(["vio", str(tmp_path / "d"), "--out", str(tmp_path / "t2.txt"), "--quiet", "--no-plots",
                 "--set", "init.static_window=0.2"]) == 0  # 6 frames over 0.25 s: a static window of 0.2 s
    out = capsys.readouterr().out
    assert "skipped 1 frame" in out and victim.name in out


def test_every_section_of_the_tree_reaches_its_stage(flight, tmp_path, capsys):
    """--config / --set change what each command does, for each section of the one tree."""
    # frontend, through visfm track --config: fewer tracks per frame
    preset = tmp_path / "few_tracks.yaml"
    preset.write_text("frontend:\n  max_tracks: 40\n")
    counts = {}
    for name, extra in (("default", []), ("preset", ["--config", str(preset)])):
        csv = tmp_path / f"{name}.csv"
        assert main(["track", str(flight), "--out", str(csv), "--quiet", *extra]) == 0
        text = capsys.readouterr().out
        counts[name] = int(text.split(" observations")[0].rsplit(", ", 1)[-1])
    assert counts["preset"] < 0.6 * counts["default"], counts
    assert "max_tracks: 40" in (tmp_path / "preset_config.yaml").read_text()
    # init, through visfm init --set: the window the policy starts with
    assert main(["init", str(flight), "--t0", "0.3", "--json", *SHORT]) == 0
    short = _json(capsys)
    assert main(["init", str(flight), "--t0", "0.3", "--json", *SHORT, "--set", "init.grow_frames=[]",
                 "--set", "init.window_frames=8"]) == 0
    eight = _json(capsys)
    assert short["attempts"][0]["frames"] == 10 and eight["attempts"][0]["frames"] == 8
    assert eight["frames"] == 8 and eight["v0_imu"] != short["v0_imu"]
    # smoother, through visfm vio --set: the keyframe rule changes the run
    runs = {}
    for name, extra in (("default", []), ("kf", ["--set", "smoother.keyframes.parallax_deg=0.3",
                                                 "--set", "smoother.keyframes.min_dt=0.05"])):
        out = tmp_path / f"vio_{name}.txt"
        assert main(["vio", str(flight), "--out", str(out), "--quiet", "--no-plots", *SHORT, *extra]) == 0
        text = capsys.readouterr().out
        runs[name] = int(text.split(" keyframes)")[0].rsplit("(", 1)[-1])
    assert runs["kf"] > runs["default"], runs
