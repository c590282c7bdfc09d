"""The `visfm` command line: machine-readable contract, outputs, caller errors -> exit 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, forbid_processes
from visfm_gtsam.backend import numba_available
from visfm_gtsam.cli import main
from visfm_gtsam.io import read_tum

CONTRACT = {"t0", "t0_abs", "status", "reason", "v0_imu", "g0_imu", "acc_bias", "gyro_bias", "iterations", "solver"}


def test_init_json_contract(capsys):
    assert main(["init", "--t0", "12", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    rep = json.loads(out[-1])
    assert CONTRACT <= set(rep)
    assert rep["solver"] == "p2o" and rep["status"] == "ok"
    assert abs(rep["t0"] - 12.0) < 0.06 and abs(rep["t0_abs"] - (1403715273.2621431 + rep["t0"])) < 1e-6
    assert abs(np.linalg.norm(rep["g0_imu"]) - 9.81) < 1e-9
    assert 0.05 < abs(rep["gyro_bias"][2]) < 0.1  # the V1_01 gyroscope bias about z (~0.077 rad/s)
    assert rep["iterations"] >= 1


def test_init_closed_form_only_and_o2o(capsys):
    assert main(["init", "--t0", "20", "--no-refine", "--solver", "o2o", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["solver"] == "o2o" and rep["iterations"] == 0 and rep["refined"] is False


@pytest.mark.parametrize("argv, text", [
    (["init", "--t0", "100", "--json"], "--t0"),
    (["init", "--t0", "-1"], "--t0"),
    (["init", "--t0", "5", "--frames", "2"], "--frames"),
    (["vio", "/nonexistent/data.csv"], "DATA"),
])
def test_caller_errors_exit_2_with_one_line(argv, text, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("visfm: error:") and text in err[0]


def test_malformed_file_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("row_type,t_abs\nimu,1\n")
    assert main(["init", str(bad), "--t0", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0]


def test_vio_outputs_tum_csv_and_plots(tmp_path, capsys):
    out = tmp_path / "run" / "traj.txt"
    assert main(["vio", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "initialised at t =" in text and "real time" in text
    tum = read_tum(out)
    assert tum.t.shape[0] > 400 and np.all(np.diff(tum.t) > 0)
    assert tum.t[0] > 1.4e9  # the dataset's own clock
    assert np.ptp(tum.p_w, axis=0).max() < 10.0  # a few metres in a room
    for name in ("traj.csv", "traj_online.txt", "traj_topdown.png", "traj_velocity_bias.png"):
        assert (out.parent / name).stat().st_size > 0
    header = (out.parent / "traj.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "online_px", "online_py", "online_pz"] and "smoothed_px" in header
    assert "update_ms" in header
    rows = (out.parent / "traj.csv").read_text().splitlines()[1:]
    t_csv = np.array([float(r.split(",")[0]) for r in rows])
    assert np.allclose(t_csv, read_tum(out.parent / "traj_online.txt").t)  # one time base: the dataset clock
    assert out.read_text().startswith("# visfm vio: smoothed estimate")
    assert (out.parent / "traj_online.txt").read_text().startswith("# visfm vio: online estimate")


def test_console_script_runs_and_help():
    r = subprocess.run([sys.executable, "-m", "visfm_gtsam.cli.main", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "demo" in r.stdout and "init" in r.stdout and "vio" in r.stdout


def test_vio_config_preset_equals_defaults_and_overrides(tmp_path):

    from visfm_gtsam import ConfigError
    from visfm_gtsam.vio.config import load_vio_config
    from visfm_gtsam.vio.config import VioConfig

    preset = ROOT / "configs" / "vio.yaml"
    assert load_vio_config(preset) == VioConfig()  # a preset states only what it changes
    cfg = load_vio_config(preset, ["smoother.pixel_sigma=0.7", "init.window_frames=12"])
    assert cfg.smoother.pixel_sigma == 0.7 and cfg.init.window_frames == 12
    # the former section name "policy" still reads as "init"
    assert load_vio_config(None, ["policy.window_frames=12"]).init.window_frames == 12
    with pytest.raises(ConfigError, match="valid keys of smoother"):
        load_vio_config(None, ["smoother.pixel_sgima=1"])


def test_frontend_section_reads_as_the_whole_tree(tmp_path):
    """``visfm vio`` reads the frontend section first (its process starts before the rest of the tree loads): the
    same values as the whole tree's loader, the same error for a mistake in that section, and the other sections'
    mistakes left to the whole tree."""
    from visfm_gtsam import ConfigError
    from visfm_gtsam.config import load_section
    from visfm_gtsam.frontend import FrontendConfig
    from visfm_gtsam.vio.config import load_vio_config

    preset = tmp_path / "p.yaml"
    preset.write_text("frontend:\n  max_tracks: 150\n  klt_window: 11\nsmoother:\n  pixel_sigma: 0.7\n")
    sets = ["frontend.fast_threshold=30", "init.window_frames=12", "frontend.max_tracks=120"]
    fe = load_section(FrontendConfig, "frontend", preset, sets)
    assert fe == load_vio_config(preset, sets).frontend
    assert (fe.max_tracks, fe.klt_window, fe.fast_threshold) == (120, 11, 30)
    assert load_section(FrontendConfig, "frontend", None, ()) == FrontendConfig()
    for bad in (["frontend.klt_windw=11"], ["frontend.klt_window=12"]):
        with pytest.raises(ConfigError) as whole:
            load_vio_config(None, bad)
        with pytest.raises(Exception) as part:
            load_section(FrontendConfig, "frontend", None, bad)
        assert str(part.value) == str(whole.value)
    preset.write_text("frontend:\n  max_trakcs: 150\n")
    with pytest.raises(ConfigError) as whole:
        load_vio_config(preset)
    with pytest.raises(ConfigError) as part:
        load_section(FrontendConfig, "frontend", preset)
    assert str(part.value) == str(whole.value) and "max_trakcs" in str(part.value)
    assert load_section(FrontendConfig, "frontend", None, ["smoother.pixel_sgima=1"]) == FrontendConfig()


def test_vio_reaches_its_front_end_without_the_smoother_modules():
    """What ``visfm vio`` runs before it starts the front-end process -- its parser, the frontend section, the
    recording's loader -- imports neither gtsam nor scipy (~0.4 s: they load while the front end starts); the full
    parser (``visfm --help``) does."""
    code = ("import sys\n"
            "from visfm_gtsam.cli.main import build_parser\n"
            "from visfm_gtsam.config import load_section\n"
            "from visfm_gtsam.frontend.config import FrontendConfig\n"
            "from visfm_gtsam.recording import load_recording\n"
            "build_parser('vio').parse_args(['vio', 'x', '--set', 'frontend.max_tracks=150'])\n"
            "load_section(FrontendConfig, 'frontend', None, ['frontend.max_tracks=150'])\n"
            "print(sorted(m for m in ('gtsam', 'scipy') if m in sys.modules))\n"
            "build_parser()\n"
            "print(sorted(m for m in ('gtsam', 'scipy') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[:2] == ["[]", "['gtsam', 'scipy']"]


def test_vio_bad_config_on_images_stops_the_front_end_process(tmp_path):
    """A mistake outside the frontend section is found after the front-end process has started (``visfm vio`` on
    images starts it first): the error is raised and the process is gone."""
    import multiprocessing

    from visfm_gtsam import ConfigError
    from visfm_gtsam.cli.vio import run_vio_command
    from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence

    folder = render_sequence(tmp_path / "seq", duration=1.0, rig=euroc_like_rig(scale=0.5, stereo=False), tracks=False)
    with pytest.raises(ConfigError, match="pixel_sgima"):
        run_vio_command(folder, out=tmp_path / "t.txt", overrides=["smoother.pixel_sgima=1"], plots=False,
                        progress=False, print_fn=lambda *a: None)
    assert multiprocessing.active_children() == []


def test_vio_timeline_script_marks_both_processes_in_causal_order(tmp_path):
    """scripts/vio_timeline.py (the start-up figures of docs/benchmarks.md): marks from the caller and from the
    front-end process it starts, on one clock, in the order the run makes them happen."""
    from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence

    folder = render_sequence(tmp_path / "seq", duration=1.0, rig=euroc_like_rig(scale=0.5, stereo=False), tracks=False)
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "vio_timeline.py"), "--json", "--", str(folder),
                          "--out", str(tmp_path / "t.txt"), "--quiet", "--no-plots"],
                         capture_output=True, text=True, cwd=tmp_path)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["rc"] in (0, 1), out.stderr[-2000:]
    t = {(m["process"], m["event"].split(" (")[0]): m["t"] for m in res["marks"]}
    order = [("main", "python up"), ("main", "front-end process started"), ("child", "front end starts"),
             ("child", "frame 1 handed over"), ("main", "frame 1 taken"), ("main", "last frame taken"),
             ("main", "command done")]
    assert all(k in t for k in order), sorted(t)
    assert [t[k] for k in order] == sorted(t[k] for k in order)
    assert t[("child", "front end done")] <= t[("main", "last frame taken")]


def test_vio_bad_override_is_exit_2(capsys):
    assert main(["vio", "--set", "smoother.keyframes.max_dt=-1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "keyframes.max_dt" in err[0]


@pytest.mark.parametrize("argv, code", [
    (["--help"], 0),                                   # help: exit 0, usage on stdout
    (["init", "--t0", "abc"], 2),                      # argparse refusal
    (["init", "--t0", "100"], 2),                      # InputError from the library: a caller mistake
    (["bogus"], 2),
])
def test_exit_codes_cross_the_process_boundary(argv, code):
    """The process exit status is main()'s return value: 0 success/help, 2 caller error (one stderr line)."""
    code_py = "import sys; from visfm_gtsam.cli import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code_py, *argv], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == code, (r.returncode, r.stderr)
    err = r.stderr.strip().splitlines()
    if code == 0:
        assert "usage" in r.stdout and not err
    else:
        assert len(err) == 1 and err[0].startswith("visfm: error:") and "Traceback" not in r.stderr


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_warmup_command_makes_the_compiled_path_the_automatic_one(monkeypatch, capsys):
    """`visfm warmup` in a process that has not chosen yet: the kernels run here (no other process), and
    backend=None resolves to numba afterwards; --json reports it on the last line."""
    from visfm_gtsam import backend as be

    started = forbid_processes(monkeypatch)
    monkeypatch.delenv("VISFM_BACKEND", raising=False)
    monkeypatch.setattr(be, "_auto", None)
    monkeypatch.setattr(be, "kernels_cached", lambda: False)
    assert main(["warmup", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["backend"] == "numba" and rep["compiled"] and rep["was_cached"] in (True, False) and rep["seconds"] > 0
    assert be.resolve(None) == "numba" and started == []
    monkeypatch.setattr(be, "_auto", None)
    assert main(["warmup"]) == 0
    assert "p2o kernels" in capsys.readouterr().out
