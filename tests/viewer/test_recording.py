"""Rerun recordings of a run, read back with Rerun's own reader (``rerun.chunk.RrdReader``).

The counts and times are checked against the run itself: the CLI's own outputs (the online TUM
file, the JSON of ``visfm init``) and, through the Python hook, what the pipeline handed its
observer.  A rendered 3 s stereo flight (half-resolution EuRoC-like, with ground truth).
"""

import json
import sys

import numpy as np
import pytest

pytest.importorskip("rerun")

from rerun.chunk import RrdReader  # noqa: E402

from visfm_gtsam.cli import main  # noqa: E402
from visfm_gtsam.errors import InputError  # noqa: E402
from visfm_gtsam.io.tum import read_tum  # noqa: E402
from visfm_gtsam.recording import load_recording  # noqa: E402
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence  # noqa: E402
from visfm_gtsam.vio.config import load_vio_config  # noqa: E402
from visfm_gtsam.vio.pipeline import VioObserver, run_vio  # noqa: E402
from visfm_gtsam.viewer import RunLogger, ViewerConfig, read_recording  # noqa: E402

#: The 3 s flight is shorter than the default first window (2.1 s + growth): a 10-frame window every 2nd.
SHORT = ["--set", "init.window_frames=10", "--set", "init.window_stride=2"]
EVERY = 3


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    root = tmp_path_factory.mktemp("viewer")
    return render_sequence(root / "flight", motion="flight", duration=3.0, seed=7, rig=euroc_like_rig(scale=0.5))


def _chunks(path):
    """{entity: (rows on the 'time' timeline as int64 ns, static rows, {component: [row values]})} read
    with Rerun's reader directly (not the package's helper)."""
    out = {}
    for c in RrdReader(path).stream().to_chunks():
        e = out.setdefault(c.entity_path, {"t": [], "static": 0, "cols": {}})
        b = c.to_record_batch()
        if c.is_static:
            e["static"] += c.num_rows
            continue
        assert "time" in c.timeline_names, c.entity_path
        e["t"].extend(b.column("time").cast("int64").to_pylist())
        for k in b.schema.names:
            if ":" in k:
                e["cols"].setdefault(k, []).extend(b.column(k).to_pylist())
    for e in out.values():
        order = np.argsort(e["t"], kind="stable")
        e["t"] = np.array(e["t"], np.int64)[order]
        e["cols"] = {k: [v[i] for i in order] for k, v in e["cols"].items() if len(v) == order.size}
    return out


def _ns(t_abs):
    return np.round(np.asarray(t_abs, float) * 1e9).astype(np.int64)


def test_visfm_vio_rerun_writes_the_run(flight, tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    out = tmp_path / "traj.txt"
    assert main(["vio", str(flight), "--out", str(out), "--quiet", "--no-plots", *SHORT, "--rerun", str(rrd),
                 "--rerun-every", str(EVERY)]) == 0
    assert str(rrd) in capsys.readouterr().out
    d = _chunks(rrd)
    online = read_tum(tmp_path / "traj_online.txt")
    # the online pose: one row per estimate, at the estimate's time on the dataset clock
    imu = d["/world/imu"]
    assert imu["t"].size == online.t.size
    assert np.abs(imu["t"] - _ns(online.t)).max() < 2_000  # ns (the TUM file's printed precision)
    p = np.array(imu["cols"]["Transform3D:translation"], float).reshape(-1, 3)
    assert np.allclose(p, online.p_w, atol=1e-5)  # m (Rerun stores float32)
    # the rig's frusta: static extrinsics and pinholes
    assert d["/world/imu/cam0"]["static"] >= 2 and d["/world/imu/cam1"]["static"] >= 2
    # every frame's track count; images and tracks every EVERY-th frame, in both cameras
    n_frames = d["/scalars/tracks"]["t"].size
    assert n_frames >= online.t.size
    for c in (0, 1):
        img = d[f"/world/imu/cam{c}/image"]
        assert img["t"].size == len(range(0, n_frames, EVERY))
        assert np.array_equal(img["t"], d["/scalars/tracks"]["t"][::EVERY])
    n0 = [len(a) + len(b) for a, b in zip(d["/world/imu/cam0/tracks/live"]["cols"]["Points2D:positions"],
                                          d["/world/imu/cam0/tracks/new"]["cols"]["Points2D:positions"])]
    assert n0 == [int(v[0]) for v in d["/scalars/tracks"]["cols"]["Scalars:scalars"][::EVERY]]
    assert sum(len(v) for v in d["/world/imu/cam1/tracks/stereo"]["cols"]["Points2D:positions"]) > 0
    # landmarks and smoothed keyframes at every keyframe; init attempts; truth on the same timeline
    assert d["/world/landmarks"]["t"].size >= 2
    assert d["/init/attempts"]["t"].size >= 1 and d["/init/accepted"]["t"].size >= 1
    assert d["/world/truth/position"]["t"].size == online.t.size


class _Tee(VioObserver):
    """What the pipeline handed its observer, passed on to a RunLogger."""

    def __init__(self, logger):
        self.logger = logger
        self.frames, self.estimates, self.windows, self.inits = [], [], [], []

    def on_frame(self, frame):
        self.frames.append(frame)
        self.logger.on_frame(frame)

    def on_init_window(self, t, outcome, attempt):
        self.windows.append((t, outcome, attempt))
        self.logger.on_init_window(t, outcome, attempt)

    def on_init(self, report):
        self.inits.append(report)
        self.logger.on_init(report)

    def on_estimate(self, estimate, smoother):
        self.estimates.append(estimate)
        self.logger.on_estimate(estimate, smoother)

    def on_run(self, run):
        self.logger.on_run(run)


def test_the_python_hook_records_what_the_pipeline_did(flight, tmp_path):
    rec = load_recording(flight)
    cfg = load_vio_config(None, ["init.window_frames=10", "init.window_stride=2"]).resolved(rec.imu_noise)
    rrd = tmp_path / "hook.rrd"
    with RunLogger.for_recording(rec, rrd, config=ViewerConfig(image_every=EVERY)) as log:
        tee = _Tee(log)
        run = run_vio(rec.imu, rec.rig, rec.frames, cfg, observer=tee)
    assert run.init.policy == "closed_form"
    d = read_recording(rrd)
    t0 = rec.t0_abs
    assert np.array_equal(d["/scalars/tracks"].times, _ns([f.t + t0 for f in tee.frames]))
    assert [v[0] for v in d["/scalars/tracks"].columns["Scalars:scalars"]] == \
        [np.unique(f.point_id[f.cam == 0]).size for f in tee.frames]
    logged = tee.frames[::EVERY]
    assert np.array_equal(d["/world/imu/cam0/image"].times, _ns([f.t + t0 for f in logged]))
    stereo = d["/world/imu/cam1/tracks/stereo"].columns["Points2D:positions"]
    assert [len(v) for v in stereo] == [int((f.cam == 1).sum()) for f in logged]
    # new detections: ids that camera 0 did not see in the previous frame
    prev = [np.zeros(0, int)] + [f.point_id[f.cam == 0] for f in tee.frames[:-1]]
    new = [int((~np.isin(f.point_id[f.cam == 0], p)).sum()) for f, p in zip(tee.frames, prev)][::EVERY]
    assert [len(v) for v in d["/world/imu/cam0/tracks/new"].columns["Points2D:positions"]] == new
    # online poses = the run's estimates
    assert np.array_equal(d["/world/imu"].times, _ns([e.t + t0 for e in run.estimates]))
    # landmarks: one row per keyframe, as many points as the smoother held (marginalised ones removed)
    kf = [e for e in run.estimates if e.keyframe]
    assert np.array_equal(d["/world/landmarks"].times, _ns([e.t + t0 for e in kf]))
    assert [len(v) for v in d["/world/landmarks"].columns["Points3D:positions"]] == [e.n_landmarks for e in kf]
    # every initialisation window solved, at the frame where it was solved, and the accepted state
    att = d["/init/attempts"]
    assert len(att) == run.init.attempts == len(tee.windows)
    assert np.array_equal(att.times, _ns([t + t0 for t, _, _ in tee.windows]))
    for (_, o, a), text in zip(tee.windows, att.columns["TextLog:text"]):
        assert f"window {a['frames']} frames" in text[0] and str(o.status) in text[0]
    g = np.array(d["/world/init/gravity"].columns["Arrows3D:vectors"][0])
    assert g.shape == (2, 3) and np.all(g[:, 2] < 0)  # closed form and LM, both pointing down in the world
    assert d["/world/init/points/lm"].columns["Points3D:positions"][0]
    # the ground truth on the same timeline, aligned as the ATE is
    truth = d["/world/truth/position"]
    assert np.array_equal(truth.times, d["/world/imu"].times)
    p_truth = np.array([v[0] for v in truth.columns["Points3D:positions"]])
    assert np.sqrt(np.mean(np.sum((p_truth - run.smoothed.p_w) ** 2, axis=1))) < 0.03  # m; the ATE


def test_visfm_init_rerun_records_every_window_tried(flight, tmp_path, capsys):
    rrd = tmp_path / "init.rrd"
    assert main(["init", str(flight), "--t0", "0.3", "--json", "--rerun", str(rrd)]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    d = read_recording(rrd)
    att = d["/init/attempts"]
    assert len(att) == len(r["attempts"])
    for a, text in zip(r["attempts"], att.columns["TextLog:text"]):
        assert f"window {a['frames']} frames" in text[0] and a["status"] in text[0]
    assert d["/world/keyframes"].columns["Arrows3D:origins"]
    assert len(d["/world/imu"]) == len(d["/world/keyframes"].columns["Arrows3D:origins"][0])
    assert len(d["/world/imu/cam0/image"]) > 0
    assert r["status"] in d["/init/accepted"].columns["TextLog:text"][0][0]


@pytest.mark.parametrize("command", [["vio", "--out", "x.txt"], ["init", "--t0", "0", "--json"]])
def test_without_the_extra_the_tool_says_what_to_install(command, monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--rerun", "run.rrd"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("visfm: error: --rerun:")
    assert 'pip install "visfm_gtsam[viewer]"' in err
    assert not (tmp_path / "run.rrd").exists()


def test_viewer_config_refuses_bad_values():
    with pytest.raises(InputError, match="viewer.image_every"):
        ViewerConfig(image_every=0)
    with pytest.raises(InputError, match="viewer.images"):
        ViewerConfig(images="yes")


@pytest.mark.parametrize("command", [["vio", "--out", "x.txt"], ["init", "--t0", "0", "--json"]])
def test_rerun_without_a_file_and_without_a_display_asks_for_a_file(command, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--rerun"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("visfm: error: --rerun:") and ".rrd file" in err
    assert not (tmp_path / "x.txt").exists()


def test_the_docs_own_loop_example_runs_verbatim_and_records_it(tmp_path, monkeypatch):
    """docs/viewer.md's "your own loop" block on the embedded real data: what it handed the logger is
    what the file holds (the accepted state, one pose per estimate, the landmarks per keyframe)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "viewer.md").read_text()
    code = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "VioSmoother" in b)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "docs/viewer.md own-loop block", "exec"), ns)
    rec, out = ns["rec"], ns["out"]
    assert out.ok
    d = read_recording(tmp_path / "mine.rrd")
    frames = [f for f in rec.frames if out.refine.keyframe_times[-1] < f.t < 16.0]
    assert np.array_equal(d["/scalars/tracks"].times, _ns([f.t + rec.t0_abs for f in frames]))
    assert np.array_equal(d["/world/imu"].times, d["/scalars/tracks"].times)
    g = np.array(d["/world/init/gravity"].columns["Arrows3D:vectors"][0])
    assert g.shape == (2, 3) and np.all(g[:, 2] < 0)  # closed form and LM, pointing down in the world
    assert len(d["/world/landmarks"]) >= 1 and len(d["/world/init/points/lm"].columns["Points3D:positions"][0]) > 0
