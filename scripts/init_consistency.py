#!/usr/bin/env python
"""Are the uncertainties `visfm init` reports consistent with its errors?  Measured where the truth is exact.

For every window the initialisation runs exactly as ``visfm init --t0 T`` does
(:func:`visfm_gtsam.cli.init.run_init` with its defaults: window growth, LM,
marginals) and its state is compared with the truth at the window's t0, in the
RCS (IMU frame at t0):

* gravity direction: e_g = u_true - u_est (u = g0 / |g0|; |e_g| = the angle, rad),
  covariance C_g = [u]x S_rot [u]x^T from LM's marginal pose covariance (rotation
  block S_rot, body tangent; rank 2); ``tilt_std_deg`` = sqrt(trace C_g);
* velocity: e_v = v0_est - v0_true, covariance ``cov_v0_rcs`` (v0 = R0^T V(0) with
  R0 the refined X(0) rotation: the joint marginal of X(0) and V(0) propagated);
  ``velocity_std`` = sqrt(trace).  The JSON also has the statistics with the
  world-frame marginal rotated by R0 (``v_*_world``: the definition before
  ``cov_v0_rcs``, which leaves out the correlation of tilt and world velocity).

Per data set: accepted windows (status ok), median |e|, median |e| / std, the share
of windows inside the 95 % region (NEES e^T C^-1 e below the chi-square 95 %
quantile: 5.99 for the 2-D tilt, 7.81 for the 3-D velocity) and the reference
median of |e| / std a consistent estimator would give with the same covariances
(Monte Carlo: e ~ N(0, C) per window; for an isotropic C it is sqrt(ln 2) = 0.833
in 2-D and sqrt(chi2_3 median / 3) = 0.888 in 3-D, lower when C is elongated,
0.674 in the 1-D limit).  A consistent estimator has |e| / std near its
reference and 95 % inside.

Data sets (the truth is exact in each):

* ``sim-mono-<px>``: :func:`visfm_gtsam.sim.stream.simulate_stream` (walking, 20 Hz
  mono VGA, at most 30 tracks per frame like the V1_01 windows, 200 Hz IMU with
  EuRoC's noise densities, random walks and V1_02-like biases), Gaussian pixel
  noise of 0.3, 1 and 2 px, seeds 0-2, T = 1..8 s;
* ``v102-mono``: the real V1_02 IMU (real noise, real biases) with mono tracks
  synthesised from the ground truth through the real calibration (0.5 px),
  ``load_recording(tests/data/euroc_v102_imu_gt_40s, tracks="groundtruth")``; the
  truth at t0 is the nearest ground-truth sample (40 Hz) propagated by the IMU
  with the ground-truth biases (< 1 mm/s, < 0.001 deg against 2-6 mm/s and
  0.05 deg for interpolating the 40 Hz samples);
* ``rendered-<folder>`` (with ``--rendered FOLDER[,FOLDER]``): a sequence written
  by ``scripts/render_sequence.py`` (EuRoC-like stereo rig, the IMU's datasheet
  noise and V1_02-like biases) through the image front end (its tracks, its
  errors), ground truth at the IMU rate; windows every second.

    python scripts/init_consistency.py [--quick] [--compare] [--sets sim,v102] [--rendered FOLDER] [--out DIR]

``--compare`` runs every window twice: with the noise levels estimated per window
(``visfm init``'s default) and with the graph's configured noise throughout
(1 px, the IMU's datasheet values).  Prints a table and, as its last line, a JSON
object {data set: {noise setting: summary}}.  With
``--out`` the per-window rows go to ``DIR/init_consistency.csv`` and the summary
with the settings to ``DIR/init_consistency.json`` (kept unless ``--overwrite``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from gtsam.symbol_shorthand import X

from visfm_gtsam.cli.init import run_init
from visfm_gtsam.vio.initialise import INIT_REFINE
from visfm_gtsam.lie import so3_exp
from visfm_gtsam.recording import Recording, load_recording
from visfm_gtsam.sim.rendered import EUROC_IMU_NOISE
from visfm_gtsam.sim.scene import make_rig
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.types import Frame, Rig

V102 = Path(__file__).resolve().parents[1] / "tests" / "data" / "euroc_v102_imu_gt_40s"
CHI2_95 = {2: 5.991, 3: 7.815}
SIM_PIXEL_SIGMAS = (0.3, 1.0, 2.0)
G_W = np.array([0.0, 0.0, -1.0])


def skew(u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


@dataclass(frozen=True)
class DataSet:
    """A recording with an exact truth ``truth(t) -> (R_w_imu (3, 3), v_w (3,))`` (world z up) and the
    window starts ``times`` (s from the data start) to initialise at."""

    name: str
    recording: Recording
    truth: object
    times: tuple


def sim_set(sigma_px: float, seed: int, times) -> DataSet:
    rng = np.random.default_rng(seed)
    s = simulate_stream(rng, duration=max(times) + 7.0, fps=20.0, imu_rate=200.0, rig=make_rig(stereo=False),
                        sigma_px=sigma_px, imu_noise=EUROC_IMU_NOISE, max_features=30)
    rec = Recording(name=f"sim seed {seed}", imu=s.imu, rig=s.rig, frames=[f for f in s.frames if len(f)],
                    t0_abs=0.0, truth=None, source="sim", path=Path("."), tracks="groundtruth")

    def truth(t):
        return s.traj.rotation(np.array([t]))[0], s.traj.velocity(np.array([t]))[0]

    return DataSet(f"sim-mono-{sigma_px:g}px", rec, truth, tuple(times))


def v102_set(times) -> DataSet:
    rec = load_recording(V102, tracks="groundtruth")
    mono = [Frame(f.t, f.cam[f.cam == 0], f.point_id[f.cam == 0], f.xy[f.cam == 0], f.t_obs[f.cam == 0])
            for f in rec.frames]
    rec = Recording(name=rec.name, imu=rec.imu, rig=Rig((rec.rig[0],)), frames=[f for f in mono if len(f)],
                    t0_abs=rec.t0_abs, truth=rec.truth, source=rec.source, path=rec.path, tracks=rec.tracks)
    return DataSet("v102-mono", rec, imu_propagated_truth(rec), tuple(times))


def rendered_set(folder, quick: bool) -> DataSet:
    """The front end on a folder of scripts/render_sequence.py; windows every second (quick: 3 s) from
    0.5 s while a 6 s window fits."""
    rec = load_recording(folder)

    def truth(t):
        s = rec.truth.at(np.array([t]))
        return s.R_w[0], s.v_w[0]

    times = np.arange(0.5, max(rec.duration - 6.0, 1.0), 3.0 if quick else 1.0)
    return DataSet(f"rendered-{Path(folder).name}", rec, truth, tuple(times))


def imu_propagated_truth(rec: Recording, gravity: float = 9.81):
    """truth(t): the nearest ground-truth sample propagated to t through the IMU (midpoint rotation,
    trapezoidal velocity, 20 sub-steps, ground-truth biases of that sample)."""
    gt, imu = rec.truth, rec.imu
    g = np.array([0.0, 0.0, -gravity])

    def truth(t):
        k = int(np.argmin(np.abs(gt.t - t)))
        R, v = gt.R_w[k].copy(), gt.v_w[k].copy()
        ts = np.linspace(gt.t[k], t, 21)
        w = np.column_stack([np.interp(ts, imu.t, imu.gyro[:, i]) for i in range(3)]) - gt.gyro_bias[k]
        a = np.column_stack([np.interp(ts, imu.t, imu.acc[:, i]) for i in range(3)]) - gt.acc_bias[k]
        for i in range(20):
            h = ts[i + 1] - ts[i]
            Rn = R @ so3_exp(0.5 * (w[i] + w[i + 1]) * h)
            v = v + 0.5 * (R @ a[i] + Rn @ a[i + 1]) * h + g * h
            R = Rn
        return R, v

    return truth


#: the settings compared: ``visfm init``'s (INIT_REFINE: noise estimated per window) and the graph's
#: configured noise throughout (1 px, the IMU's datasheet values: the behaviour before the estimate)
NOISE_SETTINGS = {"estimated": INIT_REFINE, "configured": replace(INIT_REFINE, noise_passes=0)}


def window_row(ds: DataSet, T: float, run, noise: str = "estimated") -> dict:
    """Errors, standard deviations and NEES of one initialisation against the truth."""
    out = run.outcome
    row = {"set": ds.name, "noise": noise, "T": float(T), "status": out.status,
           "window_s": float(out.window.t_end - out.window.t0), "t0": float(out.window.t0)}
    if not out.ok or out.refine is None:
        return row
    rr = out.refine
    row.update(pixel_sigma=rr.pixel_sigma, imu_noise_scale=rr.imu_noise_scale,
               kf0_minus_t0=float(rr.keyframe_times[0] - out.window.t0))
    R_true, v_w = ds.truth(out.window.t0)
    v_true = R_true.T @ v_w
    u_true = R_true.T @ G_W
    u = out.g0 / np.linalg.norm(out.g0)
    e_g = u_true - u
    C_g = skew(u) @ rr.cov_pose0[:3, :3] @ skew(u).T
    R0 = rr.values.atPose3(X(0)).rotation().matrix()
    C_w = R0.T @ rr.cov_velocity0 @ R0
    C_v = rr.cov_v0_rcs
    e_v = out.v0 - v_true
    ang = float(np.arctan2(np.linalg.norm(np.cross(u, u_true)), u @ u_true))
    std_g = float(np.sqrt(np.trace(C_g)))
    std_v = float(np.sqrt(np.trace(C_v)))
    row.update(g_err_deg=float(np.degrees(ang)), tilt_std_deg=float(np.degrees(std_g)), g_ratio=ang / std_g,
               g_nees=float(e_g @ np.linalg.pinv(C_g, rcond=1e-9, hermitian=True) @ e_g),
               v_err=float(np.linalg.norm(e_v)), velocity_std=std_v, v_ratio=float(np.linalg.norm(e_v)) / std_v,
               v_nees=float(e_v @ np.linalg.solve(C_v, e_v)), C_g=C_g, C_v=C_v,
               v_ratio_world=float(np.linalg.norm(e_v)) / float(np.sqrt(np.trace(C_w))),
               v_nees_world=float(e_v @ np.linalg.solve(C_w, e_v)))
    return row


def reference_median(covs, rng: np.random.Generator, draws: int = 400) -> float:
    """Median of |e| / sqrt(trace C) over e ~ N(0, C), pooled over the windows' covariances."""
    r = []
    for C in covs:
        w, U = np.linalg.eigh(0.5 * (C + C.T))
        e = rng.standard_normal((draws, 3)) * np.sqrt(np.maximum(w, 0.0)) @ U.T
        r.append(np.linalg.norm(e, axis=1) / np.sqrt(np.trace(C)))
    return float(np.median(np.concatenate(r))) if r else float("nan")


def summarise(rows: list, rng: np.random.Generator) -> dict:
    ok = [r for r in rows if "g_err_deg" in r]

    def col(k):
        return np.array([r[k] for r in ok])

    s = {"windows": len(rows), "ok": len(ok), "ok_percent": 100.0 * len(ok) / max(len(rows), 1)}
    if ok:
        s.update(g_err_deg_median=float(np.median(col("g_err_deg"))),
                 g_ratio_median=float(np.median(col("g_ratio"))),
                 g_ratio_reference=reference_median([r["C_g"] for r in ok], rng),
                 g_inside_95_percent=float(100.0 * np.mean(col("g_nees") <= CHI2_95[2])),
                 tilt_std_deg_median=float(np.median(col("tilt_std_deg"))),
                 v_err_median=float(np.median(col("v_err"))),
                 v_ratio_median=float(np.median(col("v_ratio"))),
                 v_ratio_reference=reference_median([r["C_v"] for r in ok], rng),
                 v_inside_95_percent=float(100.0 * np.mean(col("v_nees") <= CHI2_95[3])),
                 v_ratio_world_median=float(np.median(col("v_ratio_world"))),
                 v_inside_world_95_percent=float(100.0 * np.mean(col("v_nees_world") <= CHI2_95[3])),
                 velocity_std_median=float(np.median(col("velocity_std"))),
                 window_s_median=float(np.median(col("window_s"))),
                 pixel_sigma_median=float(np.median(col("pixel_sigma"))),
                 imu_noise_scale_median=float(np.median(col("imu_noise_scale"))),
                 ms_median=float(np.median([r["ms"] for r in rows])))
    return s


def data_sets(names, quick: bool, rendered: str | None) -> list:
    sim_times = np.arange(1.0, 9.0, 3.0 if quick else 1.0)
    seeds = (0,) if quick else (0, 1, 2)
    out = []
    for name in names:
        if name == "sim":
            for px in SIM_PIXEL_SIGMAS:
                for seed in seeds:
                    out.append(sim_set(px, seed, sim_times))
        elif name == "v102":
            out.append(v102_set(np.arange(2.0, 35.0, 4.0 if quick else 1.0)))
        elif name == "rendered":
            if not rendered:
                raise SystemExit("--sets rendered needs --rendered FOLDER[,FOLDER] (python scripts/render_sequence.py "
                                 "FOLDER --motion walking --duration 20 --seed 4)")
        else:
            raise SystemExit(f"unknown data set {name!r}: sim, v102, rendered")
    for folder in (rendered.split(",") if rendered else ()):
        out.append(rendered_set(folder, quick))
    return out


def run_sets(sets: list, noise=("estimated",), progress=None) -> list:
    """One row per data set, window start and noise setting (keys of :data:`NOISE_SETTINGS`)."""
    rows = []
    for ds in sets:
        for label in noise:
            for T in ds.times:
                t = time.perf_counter()
                run = run_init(None, float(T), recording=ds.recording, refine_config=NOISE_SETTINGS[label])
                row = window_row(ds, T, run, label)
                row["ms"] = 1e3 * (time.perf_counter() - t)
                rows.append(row)
                if progress is not None:
                    progress(row)
    return rows


def table(rows: list, seed: int = 0) -> dict:
    """Print the summary table; returns {data set: {noise setting: summary}}."""
    groups = list(dict.fromkeys((r["set"], r["noise"]) for r in rows))
    summary: dict = {}
    for n, lab in groups:
        summary.setdefault(n, {})[lab] = summarise([r for r in rows if r["set"] == n and r["noise"] == lab],
                                                   np.random.default_rng(seed))
    print("| data set | noise | windows | ok % | window s | px | IMU x | g err deg | tilt std deg | g err/std "
          "(consistent) | g in 95 % | v err m/s | v std m/s | v err/std (consistent) | v in 95 % | ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n, lab in groups:
        s = summary[n][lab]
        if not s["ok"]:
            print(f"| {n} | {lab} | {s['windows']} | 0 |" + " - |" * 12)
            continue
        print(f"| {n} | {lab} | {s['windows']} | {s['ok_percent']:.0f} | {s['window_s_median']:.1f} | "
              f"{s['pixel_sigma_median']:.2f} | {s['imu_noise_scale_median']:.1f} | "
              f"{s['g_err_deg_median']:.3f} | {s['tilt_std_deg_median']:.3f} | "
              f"{s['g_ratio_median']:.2f} ({s['g_ratio_reference']:.2f}) | {s['g_inside_95_percent']:.0f} % | "
              f"{s['v_err_median']:.4f} | {s['velocity_std_median']:.4f} | "
              f"{s['v_ratio_median']:.2f} ({s['v_ratio_reference']:.2f}) | {s['v_inside_95_percent']:.0f} % | "
              f"{s['ms_median']:.0f} |")
    print("\nmedians over the accepted windows; px / IMU x: the pixel sigma and the factor on the IMU noise the "
          "graph used; (consistent): the median a consistent estimator would give with the same covariances; "
          "in 95 %: NEES below the chi-square 95 % quantile")
    return summary


CSV_KEYS = ("set", "noise", "T", "t0", "status", "window_s", "pixel_sigma", "imu_noise_scale", "kf0_minus_t0",
            "g_err_deg", "tilt_std_deg", "g_ratio", "g_nees", "v_err", "velocity_std", "v_ratio", "v_nees",
            "v_ratio_world", "v_nees_world", "ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one seed, fewer windows (~2 min)")
    ap.add_argument("--sets", default="sim,v102", help="comma-separated: sim, v102, rendered")
    ap.add_argument("--rendered", default=None, help="folder(s) written by scripts/render_sequence.py, comma-separated")
    ap.add_argument("--out", default=None, help="folder for the per-window CSV and the summary JSON")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--compare", action="store_true",
                    help="also run every window with the configured noise (no estimate), for the before/after table")
    ap.add_argument("--verbose", action="store_true", help="one line per window on stderr")
    args = ap.parse_args(argv)
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None and (out_dir / "init_consistency.json").exists() and not args.overwrite:
        print(f"{out_dir / 'init_consistency.json'} exists (--overwrite to run again)", file=sys.stderr)
        print(json.dumps(json.loads((out_dir / "init_consistency.json").read_text())["summary"]))
        return 0
    sets = data_sets([s for s in args.sets.split(",") if s], args.quick, args.rendered)

    def progress(r):
        if args.verbose:
            extra = (f" g {r['g_err_deg']:.3f}/{r['tilt_std_deg']:.3f} deg v {r['v_err']:.4f}/{r['velocity_std']:.4f}"
                     if "g_err_deg" in r else "")
            print(f"{r['set']} {r['noise']} T={r['T']:g} {r['status']} {r['window_s']:.2f} s{extra} "
                  f"{r['ms']:.0f} ms", file=sys.stderr, flush=True)

    t = time.perf_counter()
    rows = run_sets(sets, ("configured", "estimated") if args.compare else ("estimated",), progress)
    summary = table(rows)
    print(f"\n{len(rows)} windows in {time.perf_counter() - t:.0f} s")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        with open(out_dir / "init_consistency.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=CSV_KEYS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        settings = {"sets": args.sets, "quick": args.quick, "rendered": args.rendered, "compare": args.compare,
                    "seeds": "sim 0-2 (quick: 0)", "reference_rng_seed": 0}
        (out_dir / "init_consistency.json").write_text(json.dumps({"settings": settings, "summary": summary},
                                                                  indent=1))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
