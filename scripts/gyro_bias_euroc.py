#!/usr/bin/env python
"""Closed-form gyroscope-bias estimate on the real EuRoC V1_02 IMU.

Tracks are synthesised from the ground-truth poses through the real stereo
calibration (0.5 px noise; the ground-truth accelerometer bias is removed so
that only the gyroscope bias matters); the IMU samples, their noise and the
~0.078 rad/s gyroscope bias are real.  Per 1 s window (21 frames at 20 Hz):
the estimate against the ground-truth bias, its cost in p2o solves and
milliseconds, and the p2o velocity / gravity errors without and with it.

    python scripts/gyro_bias_euroc.py [FOLDER] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from visfm_gtsam import solve_p2o
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.io import read_euroc
from visfm_gtsam.metrics import gravity_error_deg
from visfm_gtsam.sim import euroc_window

DEFAULT = Path(__file__).resolve().parent.parent / "tests" / "data" / "euroc_v102_imu_gt_40s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", nargs="?", default=str(DEFAULT))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    warm_up()
    d = read_euroc(args.folder)
    print("| t0 s | obs | b_g error rad/s | solves | ms | dv m/s without -> with | dg deg without -> with |")
    print("|---|---|---|---|---|---|---|")
    errs, solves, ms = [], [], []
    for t0 in np.arange(5.0, 36.0, 5.0):
        ew = euroc_window(d, float(t0), 21, rng=np.random.default_rng(args.seed + int(t0)), sigma_px=0.5,
                          subtract_acc_bias=True)
        tr = ew.truth
        est = estimate_gyro_bias(ew.window)
        plain = solve_p2o(ew.window)
        e = float(np.linalg.norm(est.gyro_bias - tr.gyro_bias))
        errs.append(e)
        solves.append(est.n_solves)
        ms.append(est.elapsed * 1e3)
        print(f"| {t0:.0f} | {len(ew.window.obs)} | {e:.4f} | {est.n_solves} | {est.elapsed * 1e3:.0f} | "
              f"{np.linalg.norm(plain.v0 - tr.v0):.3f} -> {np.linalg.norm(est.result.v0 - tr.v0):.3f} | "
              f"{gravity_error_deg(plain.g0, tr.g0):.2f} -> {gravity_error_deg(est.result.g0, tr.g0):.2f} |")
    print()
    print(f"median: b_g error {np.median(errs):.4f} rad/s, {np.median(solves):.0f} solves, {np.median(ms):.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
