#!/usr/bin/env python
"""Consistency of `visfm init` on real data, measured against the VIO's smoothed estimate.

The embedded data (EuRoC V1_01, first 30 s) has no ground truth here, so each
initialisation window's velocity and gravity direction (IMU frame at t0) are
compared with the smoothed iSAM2 estimate at t0 of a full `visfm vio` run over
the same data.  This measures agreement with a much longer-baseline estimate,
not absolute accuracy (both use the same tracks and IMU).

Column "acc bias": "-" not modelled, "LM" estimated in the refinement only,
"9x9" estimated by the biased closed form (and LM), "known": passed as known
(``visfm init --acc-bias``), here the vio run's own final estimate -- those rows
isolate how much of the gravity difference is the bias that a short window
cannot separate from the tilt.

Prints, per setting (frames x stride, solver, refinement), the success rate and
the median / 90th-percentile velocity difference (m/s) and gravity-direction
difference (deg) over windows starting at keyframe times in [t_min, t_max].

    python scripts/real_init_consistency.py [DATA] [--t-min 6] [--t-max 27] [--step 0.5]
"""

from __future__ import annotations

import argparse

import numpy as np

from dataclasses import replace

from visfm_gtsam.closed_form import DEFAULT_GATES
from visfm_gtsam.recording import load_recording
from visfm_gtsam.lie import angle_between
from visfm_gtsam.cli.init import init_at
from visfm_gtsam.vio.pipeline import run_vio

SETTINGS = [  # frames, stride, solver, refine, accelerometer bias: "known", "9x9" (estimated in the closed form) or ""
    (10, 2, "p2o", False, ""), (10, 2, "p2o", True, ""),
    (10, 4, "p2o", False, ""), (10, 4, "p2o", True, ""),
    (15, 3, "p2o", False, ""), (15, 3, "p2o", True, ""), (20, 2, "p2o", True, ""),
    (15, 3, "o2o", False, ""), (15, 3, "o2o", True, ""),
    (15, 3, "p2o", False, "9x9"), (15, 3, "p2o", True, "9x9"),
    (15, 3, "p2o", False, "known"), (15, 3, "p2o", True, "known"),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", nargs="?", default=None)
    ap.add_argument("--t-min", type=float, default=6.0)
    ap.add_argument("--t-max", type=float, default=27.0)
    ap.add_argument("--step", type=float, default=0.5)
    args = ap.parse_args(argv)
    rec = load_recording(args.data)
    run = run_vio(rec.imu, rec.rig, rec.frames)
    kf = run.keyframes
    print(f"reference: visfm vio, initialised by {run.init.policy} at {run.init.t:.2f} s, "
          f"{len(kf['t'])} keyframes")
    grid = np.arange(args.t_min, args.t_max, args.step)
    picks = sorted({int(np.argmin(np.abs(kf.t - t))) for t in grid})
    print()
    ba_known = kf.acc_bias[-1]
    print(f"accelerometer bias at the end of the vio run: {np.round(ba_known, 3).tolist()} m/s^2")
    print()
    print("| frames | stride | window s | solver | LM | acc bias | windows | ok % | median dv m/s | p90 dv m/s | "
          "median dg deg | p90 dg deg |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for frames, stride, solver, do_refine, known in SETTINGS:
        dv, dg, n_ok, n = [], [], 0, 0
        for k in picks:
            t0 = float(kf.t[k])
            i0 = rec.frame_index_at(t0)
            if i0 + (frames - 1) * stride >= len(rec.frames):
                continue
            n += 1
            rep = init_at(None, t0, frames=frames, stride=stride, solver=solver, do_refine=do_refine, recording=rec,
                          known_acc_bias=ba_known if known == "known" else None, acc_bias=known == "9x9")
            if rep["status"] != "ok":
                continue
            n_ok += 1
            R = kf.R_wb[k]
            dv.append(float(np.linalg.norm(np.array(rep["v0_imu"]) - R.T @ kf.v_w[k])))
            dg.append(float(np.degrees(angle_between(np.array(rep["g0_imu"]), R.T @ np.array([0.0, 0.0, -1.0])))))
        span = (frames - 1) * stride / 20.0
        head = (f"| {frames} | {stride} | {span:.2f} | {solver} | {'yes' if do_refine else 'no'} | "
                f"{known or ('LM' if do_refine else '-')} | {n} | {100 * n_ok / max(n, 1):.0f} |")
        if dv:
            print(f"{head} {np.median(dv):.3f} | {np.percentile(dv, 90):.3f} | {np.median(dg):.2f} | "
                  f"{np.percentile(dg, 90):.2f} |")
        else:
            print(f"{head} - | - | - | - |")
    # what the acceleration gate refuses: the same windows solved with that gate off
    print()
    print("Recommended setting (15 x 3, p2o, LM): windows accepted by the default gates, and the windows "
          "refused as low_acceleration solved again with that gate off:")
    print()
    print("| windows | count | median dv m/s | p90 dv m/s | median dg deg | p90 dg deg |")
    print("|---|---|---|---|---|---|")
    groups = {"accepted": ([], []), "refused low_acceleration, gate off": ([], [])}
    for k in picks:
        t0 = float(kf.t[k])
        if rec.frame_index_at(t0) + 14 * 3 >= len(rec.frames):
            continue
        rep = init_at(None, t0, recording=rec)
        if rep["status"] == "ok":
            key = "accepted"
        elif rep["status"] == "low_acceleration":
            rep = init_at(None, t0, recording=rec, gates=replace(DEFAULT_GATES, min_acc_excitation=0.0))
            key = "refused low_acceleration, gate off"
            if rep["status"] != "ok":
                continue
        else:
            continue
        R = kf.R_wb[k]
        groups[key][0].append(float(np.linalg.norm(np.array(rep["v0_imu"]) - R.T @ kf.v_w[k])))
        groups[key][1].append(float(np.degrees(angle_between(np.array(rep["g0_imu"]), R.T @ np.array([0, 0, -1.0])))))
    for key, (dv, dg) in groups.items():
        if dv:
            print(f"| {key} | {len(dv)} | {np.median(dv):.3f} | {np.percentile(dv, 90):.3f} | {np.median(dg):.2f} | "
                  f"{np.percentile(dg, 90):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
