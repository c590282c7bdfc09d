"""``visfm vio`` / ``init`` / ``track`` on messy copies of a small rendered ASL folder.

Each case damages a copy the way real recordings are damaged -- a truncated PNG, a PNG listed
but missing, zero-byte files, camera stamps in microseconds, a 0.5 s IMU gap, an empty cam1, a
1 s blackout -- and checks the exit code, what the output says, and that stderr holds no
third-party log line (OpenCV / libpng).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from visfm_gtsam.cli.main import main
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence

_NOISE = ("libpng", "[ WARN", "[ERROR", "global grfmt", "loadsave.cpp")


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return render_sequence(tmp_path_factory.mktemp("messy") / "base", duration=3.0, rig=euroc_like_rig(scale=0.5),
                           tracks=False)


def _copy(base, tmp_path, name="data"):
    dst = tmp_path / name
    shutil.copytree(base, dst)
    return dst


def _pngs(folder, cam="cam0"):
    return sorted((folder / "mav0" / cam / "data").glob("*.png"))


def _damage(folder):
    """Frame 30 truncated, frame 35 missing, frames 40-42 zero bytes (camera 0)."""
    files = _pngs(folder)
    b = files[30].read_bytes()
    files[30].write_bytes(b[: len(b) // 2])
    files[35].unlink()
    for i in (40, 41, 42):
        files[i].write_bytes(b"")
    return files


def _no_noise(err: str) -> None:
    bad = [ln for ln in err.splitlines() if any(k in ln for k in _NOISE)]
    assert not bad, bad


def _error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("visfm: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def damaged(base, tmp_path_factory):
    folder = _copy(base, tmp_path_factory.mktemp("damaged"))
    _damage(folder)
    return folder


def test_vio_skips_damaged_frames(damaged, tmp_path, capfd):
    rc = main(["vio", str(damaged), "--out", str(tmp_path / "traj.txt"), "--no-plots", "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 0, out + err
    assert "skipped 1 frame(s), image corrupt, at t = 1.50 s" in out
    assert "skipped 1 frame(s), image missing, at t = 1.75 s" in out and "missing (no such file)" in out
    assert "skipped 3 frame(s), image empty, at t = 2.00, 2.05, 2.10 s" in out
    assert (tmp_path / "traj.txt").stat().st_size > 0
    _no_noise(err)


def test_init_json_counts_skipped_frames(damaged, capfd):
    rc = main(["init", str(damaged), "--t0", "0", "--json"])
    out, err = capfd.readouterr()
    assert rc == 0, err
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["skipped_frames"] == 5
    ws = " | ".join(rep["warnings"])
    assert "image corrupt" in ws and "image missing" in ws and "image empty" in ws
    _no_noise(err)


def test_track_skips_and_strict_stops(damaged, tmp_path, capfd):
    rc = main(["track", str(damaged), "--out", str(tmp_path / "t.csv"), "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 0, err
    assert "image missing" in out and "image empty" in out and "image corrupt" in out
    _no_noise(err)
    rc = main(["track", str(damaged), "--out", str(tmp_path / "s.csv"), "--quiet", "--strict"])
    out, err = capfd.readouterr()
    assert rc == 2
    line = _error_line(err)
    assert "1600000001500000000.png" in line and "truncated" in line
    _no_noise(err)


def test_microsecond_camera_stamps_are_one_line(base, tmp_path, capfd):
    folder = _copy(base, tmp_path)
    csv = folder / "mav0" / "cam0" / "data.csv"
    lines = csv.read_text().splitlines()
    rows = [f"{int(r.split(',')[0]) // 1000},{r.split(',')[1]}" for r in lines[1:]]
    csv.write_text("\n".join([lines[0], *rows]) + "\n")
    for argv in (["vio", str(folder), "--out", str(tmp_path / "traj.txt"), "--no-plots", "--quiet"],
                 ["init", str(folder), "--t0", "0"], ["track", str(folder), "--out", str(tmp_path / "t.csv")]):
        rc = main(argv)
        out, err = capfd.readouterr()
        assert rc == 2, (argv, out, err)
        line = _error_line(err)
        assert "cam0/data.csv" in line and "imu0/data.csv" in line and "microseconds" in line, line
        assert "1600000000000000 .. " in line and "1600000000000000000 .. " in line, line
    assert not (tmp_path / "traj.txt").exists()


def _refused_then_accepted(folder, tmp_path, capfd, needles, option) -> str:
    """`visfm track` on ``folder`` stops with one line holding every needle; with ``option`` it runs.
    Returns the second run's stdout."""
    rc = main(["track", str(folder), "--out", str(tmp_path / "t.csv"), "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 2
    line = _error_line(err)
    assert all(n in line for n in needles), line
    rc = main(["track", str(folder), "--out", str(tmp_path / "t.csv"), "--quiet", *option])
    out, err = capfd.readouterr()
    assert rc == 0, err
    return out


def test_imu_gap_option(base, tmp_path, capfd):
    folder = _copy(base, tmp_path)
    csv = folder / "mav0" / "imu0" / "data.csv"
    lines = csv.read_text().splitlines()
    t = np.array([int(r.split(",")[0]) for r in lines[1:]])
    keep = ~((t > t[0] + 1_000_000_000) & (t < t[0] + 1_500_000_000))
    csv.write_text("\n".join([lines[0], *[r for r, k in zip(lines[1:], keep) if k]]) + "\n")
    _refused_then_accepted(folder, tmp_path, capfd, ("imu0/data.csv", "--max-imu-gap"), ("--max-imu-gap", "0.6"))


def test_empty_cam1_and_cameras_option(base, tmp_path, capfd):
    folder = _copy(base, tmp_path)
    cam1 = folder / "mav0" / "cam1"
    shutil.rmtree(cam1)
    cam1.mkdir()
    out = _refused_then_accepted(folder, tmp_path, capfd, ("cam1/sensor.yaml", "--cameras 0"), ("--cameras", "0"))
    assert "1 camera(s)" in out


def test_blackout_is_a_warning(base, tmp_path, capfd):
    import cv2

    folder = _copy(base, tmp_path)
    for cam in ("cam0", "cam1"):
        files = _pngs(folder, cam)
        shape = cv2.imread(str(files[0]), cv2.IMREAD_GRAYSCALE).shape
        for f in files[20:40]:  # t = 1.00 .. 1.95 s
            cv2.imwrite(str(f), np.zeros(shape, np.uint8))
    rc = main(["init", str(folder), "--t0", "0", "--json", "--no-grow"])
    out, err = capfd.readouterr()
    rep = json.loads(out.strip().splitlines()[-1])
    assert rc == 0, err
    assert any("no feature track from t = 1.00 to 1.95 s (20 frames" in w for w in rep["warnings"]), rep["warnings"]
    rc = main(["vio", str(folder), "--out", str(tmp_path / "traj.txt"), "--no-plots", "--quiet"])
    out, err = capfd.readouterr()
    assert "warning: no feature track from t = 1.00 to 1.95 s (20 frames" in out, out + err
    _no_noise(err)


def test_strict_vio_writes_partial_outputs(base, tmp_path, capfd):
    folder = _copy(base, tmp_path)
    files = _pngs(folder)
    files[56].write_bytes(files[56].read_bytes()[:1000])  # t = 2.80 s, after initialisation (~2.35 s)
    out_path = tmp_path / "traj.txt"
    rc = main(["vio", str(folder), "--out", str(out_path), "--no-plots", "--quiet", "--strict"])
    out, err = capfd.readouterr()
    assert rc == 2, out + err
    line = _error_line(err)
    assert "1600000002800000000.png" in line
    assert "partial run: stopped at t = 2.750 s" in out
    for p in (out_path, tmp_path / "traj_online.txt"):
        head = p.read_text().splitlines()
        assert head[0].startswith("# partial: stopped at t = 2.750 s: ") and "truncated" in head[0]
        assert any(not ln.startswith("#") for ln in head)
    _no_noise(err)


def test_never_initialised_writes_no_empty_files(base, tmp_path, capfd):
    folder = _copy(base, tmp_path)
    for f in _pngs(folder)[12:]:
        f.unlink()
    rc = main(["vio", str(folder), "--out", str(tmp_path / "traj.txt"), "--no-plots", "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 1, out + err
    for name in ("traj.txt", "traj_online.txt", "traj.csv"):
        assert not (tmp_path / name).exists()
    assert "skipped 49 frame(s), image missing" in out


def test_init_tracks_only_the_frames_its_windows_use(base):
    """`visfm init --t0 T` on an image folder runs the front end from the first frame at or after T, on
    the first window's frames, and on the growth's only when the first window does not settle it; the
    answer is the one on the same frames tracked in one go (the front end is causal and deterministic)."""
    from visfm_gtsam.cli.init import run_init
    from visfm_gtsam.recording import load_recording

    run = run_init(str(base), 0.5)
    fr = run.recording.frames
    cfg = run.config.init
    assert run.decision.ok and not run.decision.weak, run.outcome.reason
    # 61 frames at 20 Hz; from 0.5 s the first window (15 every 3rd) needs 43 of the 51 left
    assert fr[0].t == pytest.approx(0.5) and len(fr) == (cfg.window_frames - 1) * cfg.window_stride + 1 == 43
    assert run.outcome.window.t0 == pytest.approx(fr[0].t)

    # a tilt limit no window meets: the growth's frames are tracked too (to the data's end here)
    grown = run_init(str(base), 0.5, max_tilt_std_deg=1e-6)
    assert len(grown.recording.frames) == 51 and len(grown.decision.attempts) > 1
    once = load_recording(str(base), start=0.5, max_frames=(max(cfg.sizes) - 1) * cfg.window_stride + 1)
    again = run_init(None, 0.5, recording=once, max_tilt_std_deg=1e-6)
    assert again.decision.frames == grown.decision.frames
    np.testing.assert_array_equal(again.outcome.v0, grown.outcome.v0)
    np.testing.assert_array_equal(again.outcome.g0, grown.outcome.g0)


def test_init_t0_past_the_data_is_refused_before_any_image(base, monkeypatch, capfd):
    """`--t0 100` on 3 s of data: one line naming --t0 and the last frame's time, before the front end
    has tracked a single frame."""
    import visfm_gtsam.recording as recording

    def no_tracking(*args, **kwargs):
        raise AssertionError("the front end ran")

    monkeypatch.setattr(recording, "_run_frontend", no_tracking)
    rc = main(["init", str(base), "--t0", "100", "--json"])
    out, err = capfd.readouterr()
    assert rc == 2, out + err
    line = _error_line(err)
    assert "--t0" in line and "100" in line and "last frame at 3.00 s" in line, line
    _no_noise(err)


def test_vio_summary_names_the_solver_it_used(base, tmp_path, capfd):
    """The summary says o2o without the gyroscope bias when that is what the policy ran."""
    rc = main(["vio", str(base), "--out", str(tmp_path / "traj.txt"), "--no-plots", "--quiet",
               "--set", "init.solver=o2o", "--set", "init.estimate_gyro_bias=false"])
    out, err = capfd.readouterr()
    assert rc == 0, out + err
    line = next(ln for ln in out.splitlines() if ln.startswith("initialised at"))
    assert "closed form (o2o) refined by LM" in line, line
