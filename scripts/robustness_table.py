#!/usr/bin/env python
"""Robustness of the closed form, as three markdown tables.

1. Named bad and degenerate cases: what each input gets from the solvers
   (a status with its reason, or the InputError message), with the velocity
   error where a solution exists; then the same for the GTSAM side (LM
   refinement of degenerate windows and of mismatched seeds, the iSAM2
   smoother and the pipeline), the dataset readers (damaged files) and the
   ``visfm`` command line (exit code 2 and its one stderr line).
2. Outlier experiment in the paper's synthetic set-up (stereo VGA 30 Hz,
   800 Hz IMU, 5 frames, N_f = 3, sigma_u = 0.3 px, every 3rd window start of
   a 13 s walking sequence, fixed seed): 0 / 10 / 20 % of the tracks get wrong
   matches (``random``: the track jumps to random pixels in 1-2 of its frames;
   ``swap``: two tracks exchange their observations in 1-2 frames); p2o
   without the outlier stage, with it, and with RANSAC over tracks first.
   Errors are means over the windows (velocity: relative, %; gravity: deg);
   times are the best of 3 calls per window, the time ratio the median over
   windows of (time with the stage) / (plain p2o time on the same window).
3. The same contamination followed by Levenberg-Marquardt with the Cauchy
   loss (every 6th window start): p2o with or without the outlier stage as
   the seed, against LM from the clean window.

    python scripts/robustness_table.py [--seed 0] [--skip-outliers] [--skip-lm]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fuzzing"))  # the fuzz harnesses

from visfm_gtsam import (NO_GATES, Camera, ImuData, InputError, Observations, OutlierConfig, QualityGates, Rig,
                         Window, solve_o2o, solve_p2o)
from visfm_gtsam.backend import numba_available
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.sim import ImuNoise, SimSequence, corrupt_tracks, make_rig, walking_trajectory
from visfm_gtsam.sim.degenerate import degenerate_scene

NOISY_IMU = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3)


def _cell(text: str, width: int = 170) -> str:
    text = text.replace("|", "\\|").replace("\n", " ")
    return text if len(text) <= width else text[: width - 3] + "..."


def _scene_rows(seed: int):
    rng = np.random.default_rng
    rows = []

    def solve_row(case, desc, window, truth, solver=solve_p2o, **kw):
        res = solver(window, **kw)
        err = (f"{np.linalg.norm(res.v0 - truth.v0):.3g}" if np.all(np.isfinite(res.v0)) else "-") if truth else "-"
        rows.append((case, desc, solver.__name__.replace("solve_", ""), res.status.value, _cell(res.reason), err))

    scenes = [
        ("walking", True, False, "good reference window"),
        ("walking", True, True, "good window, biased model"),
        ("static", True, False, "rig at rest (stereo: solvable)"),
        ("static", False, False, "rig at rest (single camera)"),
        ("constant_velocity", True, False, "straight line (stereo: baseline gives scale)"),
        ("constant_velocity", False, False, "straight line (single camera)"),
        ("pure_rotation", True, False, "rotation in place (stereo)"),
        ("pure_rotation", False, False, "rotation in place (single camera)"),
        ("planar", True, True, "no rotation, biased model"),
        ("planar", False, False, "no rotation, single camera (noise-limited, passes)"),
        ("same_bearing", False, False, "all points on one ray"),
        ("few_points", True, False, "3 points"),
        ("few_frames", True, False, "2 frames"),
    ]
    for name, stereo, biased, desc in scenes:
        sw = degenerate_scene(name, stereo=stereo, rng=rng(seed + 4), imu_noise=NOISY_IMU)
        label = f"{name} {'stereo' if stereo else 'mono'}{' biased' if biased else ''}"
        solve_row(label, desc, sw.window, sw.truth, acc_bias=biased)

    sw = degenerate_scene("walking", stereo=True, rng=rng(seed + 4), imu_noise=NOISY_IMU)
    w, imu, tr = sw.window, sw.window.imu, sw.truth
    solve_row("accelerometer scale", "acc x 1.3", Window(ImuData(imu.t, imu.gyro, 1.3 * imu.acc), w.rig, w.obs, w.t0),
              tr)
    solve_row("time offset", "IMU clock 30 ms late", Window(ImuData(imu.t + 0.03, imu.gyro, imu.acc), w.rig, w.obs,
                                                             w.t0), tr)
    solve_row("gyro sign", "gyro x -1", Window(ImuData(imu.t, -imu.gyro, imu.acc), w.rig, w.obs, w.t0), tr)
    o = w.obs
    solve_row("mirrored image", "xy x -1 (camera frame flipped)",
              w.with_obs(Observations(o.t, o.cam, o.point_id, -o.xy, o.frame_t)), tr)
    bad_w, _ = corrupt_tracks(w, 0.2, rng(seed + 5))
    solve_row("wrong matches", "20 % of tracks, no outlier stage", bad_w, tr)
    solve_row("wrong matches", "20 % of tracks, OutlierConfig()", bad_w, tr, outliers=OutlierConfig())
    solve_row("wrong matches", "20 % of tracks, o2o + OutlierConfig()", bad_w, tr, solver=solve_o2o,
              outliers=OutlierConfig())
    bad_w, _ = corrupt_tracks(w, 0.7, rng(seed + 6), frames=(3, 5))
    solve_row("mostly wrong matches", "70 % of tracks, 3-5 frames each", bad_w, tr, outliers=OutlierConfig())

    # caller mistakes
    K = 60
    t = np.arange(K) * 0.01
    gyro, acc = np.zeros((K, 3)), np.tile([0, 0, 9.81], (K, 1))
    ot, oc, op, oxy = np.array([0.1, 0.1, 0.2, 0.2]), np.zeros(4, int), np.array([1, 2, 1, 2]), np.zeros((4, 2))
    imu0 = ImuData(t, gyro, acc)
    rig0 = Rig((Camera(np.eye(4)),))
    obs0 = Observations(ot, oc, op, oxy)
    gap_t = np.r_[np.arange(20) * 0.01, 0.5 + np.arange(20) * 0.01]
    bad_calls = [
        ("gyro shape", "gyro (K, 2)", lambda: ImuData(t, np.zeros((K, 2)), acc)),
        ("non-finite IMU", "acc with a NaN",
         lambda: ImuData(t, gyro, np.where(np.arange(K)[:, None] == 7, np.nan, acc))),
        ("duplicate timestamp", "imu.t[10] = imu.t[9]", lambda: ImuData(np.r_[t[:10], t[9], t[11:]], gyro, acc)),
        ("decreasing timestamp", "imu.t[10] < imu.t[9]", lambda: ImuData(np.r_[t[:10], t[9] - 0.005, t[11:]], gyro,
                                                                          acc)),
        ("bool array", "gyro of bools", lambda: ImuData(t, gyro > 0, acc)),
        ("IMU gap", "0.3 s without samples", lambda: Window(ImuData(gap_t, np.zeros((40, 3)), np.tile([0, 0, 9.81],
                                                                                                     (40, 1))),
                                                         rig0, Observations(np.array([0.1, 0.1, 0.6, 0.6]), oc, op,
                                                                            oxy))),
        ("outside the IMU span", "observations at 0.7 s, IMU to 0.59 s",
         lambda: Window(imu0, rig0, Observations(np.array([0.1, 0.1, 0.7, 0.7]), oc, op, oxy))),
        ("unknown camera", "cam index 1 in a 1-camera rig",
         lambda: Window(imu0, rig0, Observations(ot, np.array([0, 1, 0, 0]), op, oxy))),
        ("single-observation track", "point 3 seen once",
         lambda: Window(imu0, rig0, Observations(ot, oc, np.array([1, 2, 1, 3]), oxy))),
        ("zero bearing", "bearing (0, 0, 0)",
         lambda: Observations.from_bearings(ot, oc, op, [[0, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, 1]])),
        ("non-unit bearing", "bearing of norm 2",
         lambda: Observations.from_bearings(ot, oc, op, [[0, 0, 2], [0, 0, 1], [0, 0, 1], [0, 0, 1]])),
        ("point behind the camera", "bearing z < 0",
         lambda: Observations.from_bearings(ot, oc, op, [[0.6, 0, -0.8], [0, 0, 1], [0, 0, 1], [0, 0, 1]])),
        ("grazing bearing", "xy = (1e6, 0)", lambda: Observations(ot, oc, op, [[1e6, 0], [0, 0], [0, 0], [0, 0]])),
        ("non-rigid extrinsic", "T_imu_cam with a scaled rotation", lambda: Camera(np.diag([2.0, 1, 1, 1]))),
        ("negative gravity", "gravity=-9.81", lambda: solve_p2o(Window(imu0, rig0, obs0), gravity=-9.81)),
        ("bad gate", "QualityGates(min_points=0)", lambda: QualityGates(min_points=0)),
        ("bad outlier config", "OutlierConfig(n_sigma=0)", lambda: OutlierConfig(n_sigma=0.0)),
        ("unknown backend", "backend='fortran'", lambda: solve_o2o(Window(imu0, rig0, obs0), backend="fortran")),
    ]
    for case, desc, thunk in bad_calls:
        try:
            thunk()
            rows.append((case, desc, "-", "no error (!)", "", "-"))
        except InputError as e:
            rows.append((case, desc, "-", "InputError", _cell(str(e)), "-"))
    return rows


def _graph_rows(seed: int):
    """Rows of the GTSAM side, the readers and the CLI (same columns as :func:`_scene_rows`)."""
    import contextlib
    import dataclasses
    import gzip
    import io
    import os
    import shutil
    import tempfile
    from pathlib import Path

    import gtsam
    from gtsam.symbol_shorthand import L, X

    from visfm_gtsam.cli import main as visfm_main
    from visfm_gtsam.graph import GraphConfig, RefineConfig, refine
    from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
    from visfm_gtsam.io import read_eqvio, read_euroc, read_tum
    from visfm_gtsam.vio.pipeline import VioConfig, run_vio
    from harness_io import write_valid_files
    from visfm_gtsam.sim.stream import simulate_stream

    rng = np.random.default_rng
    rows = []

    def refine_row(case, desc, window, seed_res, truth):
        try:
            rr = refine(window, seed_res)
        except InputError as e:
            rows.append((case, desc, "p2o + LM", "InputError", _cell(str(e)), "-"))
            return
        err = f"{np.linalg.norm(rr.v0 - truth.v0):.3g}" if rr.ok else "-"
        rows.append((case, desc, "p2o + LM", rr.status.value, _cell(rr.reason), err))

    for name, stereo, desc in [("walking", True, "good reference window"),
                               ("static", False, "rig at rest (single camera)"),
                               ("constant_velocity", False, "straight line (single camera)"),
                               ("pure_rotation", False, "rotation in place (single camera)"),
                               ("few_points", False, "3 points, single camera"),
                               ("same_bearing", True, "all points on one ray")]:
        sw = degenerate_scene(name, stereo=stereo, rng=rng(seed + 4), imu_noise=NOISY_IMU)
        cf = solve_p2o(sw.window)
        refine_row(f"refine {name} {'stereo' if stereo else 'mono'}", f"{desc}; seed {cf.status.value}", sw.window, cf,
                   sw.truth)
    sw = degenerate_scene("walking", stereo=True, rng=rng(seed + 4), imu_noise=NOISY_IMU)
    w, good = sw.window, solve_p2o(sw.window)
    refine_row("refine: seed without landmarks", "every seed depth negative", w, dataclasses.replace(good,
                                                                                                    depths=-good.depths),
               sw.truth)
    other = degenerate_scene("walking", stereo=True, rng=rng(seed + 5), imu_noise=NOISY_IMU, start=31)
    refine_row("refine: another window's seed", "seed solved on a window starting 1 frame later", w,
               solve_p2o(other.window), sw.truth)
    ff = degenerate_scene("few_frames", stereo=True, rng=rng(seed + 4), imu_noise=NOISY_IMU)
    refine_row("refine: seed with NaN", "few_frames seed (v0 = NaN)", ff.window, solve_p2o(ff.window), ff.truth)
    o = w.obs
    refine_row("refine: negative point ids", "ids - 10^6 (not a landmark key L(id))",
               w.with_obs(Observations(o.t, o.cam, o.point_id - 10**6, o.xy, o.frame_t)), good, sw.truth)

    # smoother and pipeline on a short synthetic stereo stream
    s = simulate_stream(rng(seed + 8), duration=4.0, sigma_px=0.5, n_landmarks=1500)
    win = s.window(10, 7, 3)
    rr = refine(win, solve_p2o(win), RefineConfig(graph=GraphConfig(pixel_sigma=0.5)))
    rr.values.insert(L(10**7), rr.values.atPose3(X(0)).transformFrom(np.array([0.0, 0.0, 5.0])))
    rr.graph.add(gtsam.GenericProjectionFactorCal3_S2(np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e-3), X(0),
                                                      L(10**7), gtsam.Cal3_S2(1, 1, 0, 0, 0), False, False,
                                                      gtsam.Pose3(win.rig[0].T_imu_cam)))
    sm = VioSmoother.from_refine(rr, win, SmootherConfig(pixel_sigma=0.5))
    i = int(np.searchsorted(s.frame_times, rr.keyframe_times[-1], side="right"))
    for f in s.frames[i:i + 20]:
        est = sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs)
    rows.append(("smoother: iSAM2 refuses the start", "refined graph + a landmark seen along one ray", "iSAM2",
                 f"reset (stats['resets'] = {sm.stats['resets']})",
                 f"started from the newest keyframe's priors; {sm.stats['keyframes']} keyframes and "
                 f"{sm.stats['landmarks_added']} landmarks added over the next 20 frames", "-"))
    f = s.frames[i + 20]
    bad_calls = [
        ("smoother: frame out of order", "a frame time before the previous frame",
         lambda: sm.add_frame(est.t - 0.05, f.cam, f.point_id, f.xy)),
        ("smoother: point twice in a frame", "same id twice in camera 0",
         lambda: sm.add_frame(f.t, np.zeros(2, int), [7, 7], np.zeros((2, 2)))),
        ("smoother: rolling-shutter time beyond the IMU", "t_obs = t + 100 s",
         lambda: sm.add_frame(f.t, f.cam, f.point_id, f.xy, f.t_obs + 100.0)),
        ("smoother: not a rotation", "from_state(R_wb = 2 I)",
         lambda: VioSmoother.from_state(s.rig, 0.0, 2 * np.eye(3), *[np.zeros(3)] * 4)),
        ("pipeline: frames out of order", "run_vio with two frames swapped",
         lambda: run_vio(s.imu, s.rig, [s.frames[1], s.frames[0]] + s.frames[2:10])),
        ("pipeline: wrong config type", "VioConfig(smoother={})", lambda: VioConfig(smoother={})),
    ]
    for case, desc, thunk in bad_calls:
        try:
            thunk()
            rows.append((case, desc, "-", "no error (!)", "", "-"))
        except InputError as e:
            rows.append((case, desc, "-", "InputError", _cell(str(e)), "-"))

    # damaged files
    tmp = Path(tempfile.mkdtemp(prefix="visfm_table_"))
    paths = write_valid_files(tmp, rng(seed))

    def edit(path, fn):
        path.write_text(fn(path.read_text()))
        return path

    eq, tum, euroc = paths["eqvio"], paths["tum"], paths["euroc"]
    imu_csv = euroc / "mav0" / "imu0" / "data.csv"

    def gz_truncated():
        gz = eq.with_name("eq.csv.gz")
        gz.write_bytes(gzip.compress(eq.read_bytes())[:300])
        return read_eqvio(gz)

    def acc_in_g():
        lines = imu_csv.read_text().splitlines()
        out = [lines[0]] + [",".join(c.split(",")[:4] + [repr(float(x) / 9.80665) for x in c.split(",")[4:]])
                            for c in lines[1:]]
        imu_csv.write_text("\n".join(out) + "\n")
        return read_euroc(euroc)

    garbage = tmp / "g.txt"
    garbage.write_bytes(b"\xff\xfe\x00\x13garbage")
    file_calls = [
        ("EqVIO NaN cell", "v_norm = nan in one row",
         lambda: read_eqvio(edit(eq, lambda t: t.replace(",0.05,,\n", ",nan,,\n", 1)))),
        ("EqVIO truncated gzip", "eq.csv.gz cut at 300 bytes", gz_truncated),
        ("EuRoC accelerometer in g", "imu0/data.csv a_RS_S / 9.81", acc_in_g),
        ("TUM time going back", "two lines swapped",
         lambda: read_tum(edit(tum, lambda t: "\n".join((lambda L: L[:3] + [L[4], L[3]] + L[5:])(t.splitlines()))))),
        ("garbage bytes", "binary bytes as a TUM file", lambda: read_tum(garbage)),
    ]
    for case, desc, thunk in file_calls:
        try:
            thunk()
            rows.append((case, desc, "-", "no error (!)", "", "-"))
        except InputError as e:
            rows.append((case, desc, "-", type(e).__name__, _cell(str(e).replace(str(tmp) + os.sep, "")), "-"))

    # the command line
    (tmp / "a_file").write_text("x")
    for case, argv in [("visfm init --t0 abc", ["init", "--t0", "abc"]),
                       ("visfm init --frames 100000", ["init", "--t0", "12", "--frames", "100000"]),
                       ("visfm vio --out under a file", ["vio", "--out", str(tmp / "a_file" / "traj.txt"), "--quiet"]),
                       ("visfm bogus", ["bogus"])]:
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = visfm_main(argv)
        lines = err.getvalue().strip().splitlines()
        rows.append((case, f"{len(lines)} stderr line(s)", "CLI", f"exit {code}",
                     _cell(" / ".join(lines).replace(str(tmp) + os.sep, "")), "-"))
    shutil.rmtree(tmp, ignore_errors=True)
    return rows


def _best_time(f, repeat: int = 3) -> float:
    """Shortest of ``repeat`` wall times of f(), s (robust to load from other processes)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def outlier_experiment(seed: int):
    rng = np.random.default_rng(seed)
    seq = SimSequence(walking_trajectory(np.random.default_rng(seed + 1)), make_rig(stereo=True), duration=13.0,
                      imu_rate=800.0)
    cases = [(0.0, "-"), (0.1, "random"), (0.2, "random"), (0.1, "swap"), (0.2, "swap")]
    stages = [("none", None), ("iterative", OutlierConfig()), ("RANSAC + iterative", OutlierConfig(ransac_trials=100))]
    acc = {(c, s): {"v": [], "g": [], "t": [], "t0": [], "caught": [], "lost": []} for c in cases for s, _ in stages}
    n_win = 0
    clean_ratio: dict = {}
    for start in seq.window_starts(5, 3, step=3):
        sw = seq.window(int(start), 5, 3, rng=rng, sigma_px=0.3)
        if np.linalg.norm(sw.truth.v0) < 0.01:
            continue
        n_win += 1
        for frac, mode in cases:
            w, hit = (sw.window, np.zeros(len(sw.window.obs), bool)) if frac == 0 else \
                corrupt_tracks(sw.window, frac, rng, mode=mode)
            solve_p2o(w, gates=NO_GATES)  # untimed: fills the window's cached frame times
            t_plain = _best_time(lambda: solve_p2o(w, gates=NO_GATES))
            for name, cfg in stages:
                res = solve_p2o(w, gates=NO_GATES, outliers=cfg)
                dt = _best_time(lambda: solve_p2o(w, gates=NO_GATES, outliers=cfg))
                a = acc[((frac, mode), name)]
                a["v"].append(100 * velocity_error(res.v0, sw.truth.v0))
                a["g"].append(gravity_error_deg(res.g0, sw.truth.g0))
                a["t"].append(dt)
                a["t0"].append(t_plain)
                if hit.any():
                    a["caught"].append(np.mean(~res.inliers[hit]))
                a["lost"].append(np.mean(~res.inliers[~hit]))
            if frac == 0:
                for key, f in (("p2o-numpy", lambda c: solve_p2o(w, gates=NO_GATES, outliers=c, backend="numpy")),
                               ("o2o", lambda c: solve_o2o(w, gates=NO_GATES, outliers=c))):
                    f(None)
                    clean_ratio.setdefault(key, []).append(_best_time(lambda: f(OutlierConfig()))
                                                           / _best_time(lambda: f(None)))
    lines = [f"{n_win} windows (seed {seed}); errors are means over the windows; clean p2o is the first row; "
             "time ratio = median over windows of (time with the stage) / (plain p2o time).",
             "",
             "| contamination | wrong matches | outlier stage | mean velocity error % | mean gravity error deg | "
             "wrong obs. rejected % | good obs. rejected % | median ms | time ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for frac, mode in cases:
        for name, _ in stages:
            if frac == 0 and name.startswith("RANSAC"):
                continue
            a = acc[((frac, mode), name)]
            ratio = float(np.median(np.asarray(a["t"]) / np.asarray(a["t0"])))
            caught = f"{100 * np.mean(a['caught']):.1f}" if a["caught"] else "-"
            lines.append(f"| {100 * frac:.0f} % | {mode} | {name} | {np.mean(a['v']):.2f} | {np.mean(a['g']):.3f} | "
                         f"{caught} | {100 * np.mean(a['lost']):.2f} | {1e3 * np.median(a['t']):.2f} | {ratio:.2f} |")
    lines.append("")
    lines.append("Clean windows, time ratio of the stage for the other solvers: " + ", ".join(
        f"{k} {np.median(v):.2f}" for k, v in clean_ratio.items()) + " (the compiled p2o above is the fastest "
                 "solve, so the same absolute overhead weighs most there).")
    return lines


def lm_experiment(seed: int, step: int = 6):
    """Closed form (with / without the outlier stage) followed by LM with the Cauchy loss."""
    from visfm_gtsam.graph import GraphConfig, RefineConfig, refine

    rng = np.random.default_rng(seed + 7)
    seq = SimSequence(walking_trajectory(np.random.default_rng(seed + 1)), make_rig(stereo=True), duration=13.0,
                      imu_rate=800.0)
    cfg = RefineConfig(graph=GraphConfig(pixel_sigma=0.3), compute_marginals=False)
    cases = [(0.1, "random"), (0.2, "random"), (0.1, "swap"), (0.2, "swap")]
    acc = {k: {"v": [], "g": []} for k in ["clean"] + [(c, s) for c in cases for s in ("none", "iterative")]}
    n_win = 0
    for start in seq.window_starts(5, 3, step=step):
        sw = seq.window(int(start), 5, 3, rng=rng, sigma_px=0.3)
        if np.linalg.norm(sw.truth.v0) < 0.01:
            continue
        n_win += 1
        rr = refine(sw.window, solve_p2o(sw.window, gates=NO_GATES), cfg, truth=sw.truth)
        acc["clean"]["v"].append(100 * rr.trace[-1].v_err)
        acc["clean"]["g"].append(rr.trace[-1].g_err_deg)
        for frac, mode in cases:
            w, _ = corrupt_tracks(sw.window, frac, rng, mode=mode)
            for name, oc in (("none", None), ("iterative", OutlierConfig())):
                seed_res = solve_p2o(w, gates=NO_GATES, outliers=oc)
                rr = refine(w, seed_res, cfg, truth=sw.truth)
                acc[((frac, mode), name)]["v"].append(100 * rr.trace[-1].v_err)
                acc[((frac, mode), name)]["g"].append(rr.trace[-1].g_err_deg)
    cv, cg = np.mean(acc["clean"]["v"]), np.mean(acc["clean"]["g"])
    lines = [f"Closed form followed by Levenberg-Marquardt (Cauchy loss, pixel sigma 0.3 px, observations rejected "
             f"by the outlier stage left out of the graph); {n_win} windows (seed {seed}), means; ratios to the "
             "clean run.",
             "",
             "| contamination | wrong matches | outlier stage | mean velocity error % | x clean | "
             "mean gravity error deg | x clean |",
             "|---|---|---|---|---|---|---|",
             f"| 0 % | - | - | {cv:.2f} | 1.00 | {cg:.3f} | 1.00 |"]
    for frac, mode in cases:
        for name in ("none", "iterative"):
            a = acc[((frac, mode), name)]
            v, g = np.mean(a["v"]), np.mean(a["g"])
            lines.append(f"| {100 * frac:.0f} % | {mode} | {name} | {v:.2f} | {v / cv:.2f} | {g:.3f} | {g / cg:.2f} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-outliers", action="store_true", help="only the first table")
    ap.add_argument("--skip-lm", action="store_true", help="without the closed form + LM table")
    args = ap.parse_args(argv)
    if numba_available():
        warm_up()
    print("| case | input | solver | status / exception | reason / message | v0 error m/s |")
    print("|---|---|---|---|---|---|")
    for row in _scene_rows(args.seed) + _graph_rows(args.seed):
        print("| " + " | ".join(row) + " |")
    if not args.skip_outliers:
        print()
        for line in outlier_experiment(args.seed):
            print(line)
    if not args.skip_lm:
        print()
        for line in lm_experiment(args.seed):
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
