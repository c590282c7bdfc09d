#!/usr/bin/env python
"""`visfm init` on real IMU data: acceptance and accuracy per window start T.

Two tables:

* EuRoC V1_01 (the embedded data, real feature tracks): ``init_at(T)`` for
  T = 6, 7, ..., 27 s with the defaults of ``visfm init``, compared with the
  smoothed estimate of a full ``visfm vio`` run at t0 (no ground truth ships with
  the embedded file: this is agreement with a longer-baseline estimate over the
  same tracks and IMU, not absolute accuracy);
* EuRoC V1_02 (``tests/data``: real IMU, real noise and biases, ground truth):
  tracks synthesised from the ground truth through the real stereo calibration
  (0.5 px), left camera only (a mono window, like V1_01), ``init_at(T)`` for
  T = 2, 3, ..., 34 s, compared with the ground truth.

Velocity error: |v0 - v0_ref| in the IMU frame at t0, m/s; gravity error: the
angle between the estimated and the reference gravity direction, deg.

``--configured-noise``: LM with the graph's configured noise (1 px, the IMU's
datasheet values) instead of the noise levels estimated per window.

``--no-rest-noise``: the stated IMU noise as it is, not raised to the noise the recording shows at rest
(both recordings begin with the MAV on the ground, rotors running).

    python scripts/real_init_table.py [--no-grow] [--configured-noise] [--no-rest-noise] [--skip-v101] [--skip-v102]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from visfm_gtsam.cli.init import init_at
from visfm_gtsam.vio.initialise import INIT_REFINE
from visfm_gtsam.lie import angle_between
from visfm_gtsam.recording import Recording, load_recording
from visfm_gtsam.types import Frame, Rig
from visfm_gtsam.vio.interpolate import smooth_frames
from visfm_gtsam.vio.config import VioConfig, load_vio_config
from visfm_gtsam.vio.pipeline import run_vio

V102 = Path(__file__).resolve().parents[1] / "tests" / "data" / "euroc_v102_imu_gt_40s"


def _table(rec, times, ref, kw) -> list:
    print("| T s | status | window s | dropped tracks | px | IMU x | tilt std deg | v std m/s | v err m/s | g err deg "
          "| ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for T in times:
        t = time.perf_counter()
        r = init_at(None, float(T), recording=rec, **kw)
        ms = 1e3 * (time.perf_counter() - t)
        v_ref, g_ref = ref(r["t0"])
        dv = float(np.linalg.norm(np.asarray(r["v0_imu"]) - v_ref))
        dg = float(np.degrees(angle_between(np.asarray(r["g0_imu"]), g_ref)))
        ts, vs = r["tilt_std_deg"], r["velocity_std"]
        px, sc = r["pixel_sigma"], r["imu_noise_scale"]
        print(f"| {T:g} | {r['status']} | {r['window_s']:.2f} | {r['n_dropped_tracks']} | "
              f"{'-' if px is None else f'{px:.2f}'} | {'-' if sc is None else f'{sc:.1f}'} | "
              f"{'-' if ts is None else f'{ts:.2f}'} | {'-' if vs is None else f'{vs:.3f}'} | {dv:.3f} | {dg:.2f} | "
              f"{ms:.0f} |")
        rows.append((r["status"] == "ok", dv, dg, ts, vs))
    ok = [r for r in rows if r[0]]
    dv = np.array([r[1] for r in ok])
    dg = np.array([r[2] for r in ok])
    g_ratio = np.median([r[2] / r[3] for r in ok if r[3]])
    v_ratio = np.median([r[1] / r[4] for r in ok if r[4]])
    print(f"\naccepted {len(ok)}/{len(rows)} ({100 * len(ok) / len(rows):.0f} %); "
          f"median velocity error {np.median(dv):.3f} m/s (p90 {np.percentile(dv, 90):.3f}); "
          f"median gravity error {np.median(dg):.2f} deg (p90 {np.percentile(dg, 90):.2f}); "
          f"median |g err| / tilt std {g_ratio:.2f}, |v err| / v std {v_ratio:.2f}\n")
    return rows


def v101(kw) -> None:
    rec = load_recording()
    run = run_vio(rec.imu, rec.rig, rec.frames, VioConfig().resolved(rec.imu_noise, imu=rec.imu))  # as visfm vio
    kf = run.keyframes
    print(f"V1_01 reference: visfm vio (init {run.init.policy} at {run.init.t:.2f} s, {len(kf)} keyframes)\n")

    def ref(t0):
        s = smooth_frames(kf, rec.imu, np.array([t0]))
        R = s.R_wb[0]
        return R.T @ s.v_w[0], R.T @ np.array([0.0, 0.0, -1.0])

    _table(rec, range(6, 28), ref, kw)


def v102(kw) -> None:
    rec = load_recording(V102, tracks="groundtruth")
    mono = [Frame(f.t, f.cam[f.cam == 0], f.point_id[f.cam == 0], f.xy[f.cam == 0], f.t_obs[f.cam == 0])
            for f in rec.frames]
    rec = Recording(name=rec.name, imu=rec.imu, rig=Rig((rec.rig[0],)), frames=[f for f in mono if len(f)],
                    t0_abs=rec.t0_abs, truth=rec.truth, source=rec.source, path=rec.path, tracks=rec.tracks)
    gt = rec.truth
    print("V1_02 reference: ground truth (mono tracks synthesised from it, real IMU)\n")

    def ref(t0):
        s = gt.at(np.array([t0]))
        R = s.R_w[0]
        return R.T @ s.v_w[0], R.T @ np.array([0.0, 0.0, -1.0])

    _table(rec, range(2, 35), ref, kw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-grow", action="store_true", help="only the first (2.1 s) window, as visfm init --no-grow")
    ap.add_argument("--configured-noise", action="store_true",
                    help="the graph's configured noise throughout (no per-window estimate)")
    ap.add_argument("--no-rest-noise", action="store_true",
                    help="the stated IMU noise not raised to the recording's noise at rest (imu.noise_from_rest=false)")
    ap.add_argument("--skip-v101", action="store_true")
    ap.add_argument("--skip-v102", action="store_true")
    args = ap.parse_args(argv)
    kw = {"grow": ()} if args.no_grow else {}
    if args.configured_noise:
        kw["refine_config"] = replace(INIT_REFINE, noise_passes=0)
    if args.no_rest_noise:
        kw["config"] = load_vio_config(None, ["imu.noise_from_rest=false"])
    if not args.skip_v101:
        v101(kw)
    if not args.skip_v102:
        v102(kw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
