#!/usr/bin/env python
"""The p2o residual against the camera-IMU time offset, for one simulated window.

A walking trajectory, its IMU (optionally noisy) and a 30 Hz rig; one window
whose observations are stamped on a camera clock ``--offset-ms`` behind the IMU
(Kalibr's t_imu = t_cam + td).  :func:`estimate_time_offset` finds td and the
gyroscope bias; its cost curve (the summed squared p2o residuals at the final
bias, every ``--scan-step-ms``) is written as CSV and plotted.

Writes to OUT (default runs/time_offset_curve): curve.csv (offset_s, cost_m2),
curve.png, config.json (the resolved options, the seed and the estimate).  An
existing OUT/curve.csv is kept unless --overwrite.

    python scripts/time_offset_curve.py [OUT] [--offset-ms 15] [--seed 0] [--mono] [--overwrite]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from visfm_gtsam.closed_form.time_offset import estimate_time_offset, shift_window
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory

DEFAULT_OUT = Path("runs") / "time_offset_curve"


def simulate(conf: dict):
    """(window stamped on the camera clock, the sim window with true times)."""
    rng = np.random.default_rng(conf["seed"])
    noise = ImuNoise(gyro_noise_density=conf["gyro_noise_density"], acc_noise_density=conf["acc_noise_density"],
                     gyro_bias=tuple(conf["gyro_bias"]))
    seq = SimSequence(walking_trajectory(rng), make_rig(stereo=conf["stereo"]), duration=4.0,
                      imu_rate=conf["imu_rate"], imu_noise=noise, rng=rng)
    sw = seq.window(conf["start"], conf["frames"], conf["stride"], rng=rng, sigma_px=conf["sigma_px"])
    return shift_window(sw.window, -conf["offset_ms"] * 1e-3), sw


def run(conf: dict, out: Path) -> Path:
    """Estimate, then write curve.csv, curve.png and config.json to ``out``; returns the CSV path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window, sw = simulate(conf)
    half = conf["search_ms"] * 1e-3
    est = estimate_time_offset(window, search=(-half, half), scan_step=conf["scan_step_ms"] * 1e-3,
                               backend=conf["backend"])
    offsets, costs = est.cost_curve
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "curve.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["offset_s", "cost_m2"])
        w.writerows([f"{o:.9f}", f"{c:.9e}"] for o, c in zip(offsets, costs))
    summary = {
        "time_offset_s": est.time_offset, "std_s": est.std, "observable": est.observable, "reason": est.reason,
        "candidate_s": est.candidate, "true_offset_s": conf["offset_ms"] * 1e-3,
        "gyro_bias": est.gyro_bias.tolist(), "true_gyro_bias": list(conf["gyro_bias"]),
        "sensitivity_px_per_ms": est.sensitivity_px_per_ms, "n_observations": len(window.obs),
        "n_solves": est.n_solves, "elapsed_s": est.elapsed,
    }
    (out / "config.json").write_text(json.dumps({"config": conf, "estimate": summary}, indent=2) + "\n")

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.semilogy(offsets * 1e3, costs, "o-", ms=3, label="p2o cost at the estimated b_g")
    ax.axvline(conf["offset_ms"], color="k", ls="--", lw=1, label=f"true {conf['offset_ms']:g} ms")
    ax.axvline(est.candidate * 1e3, color="C3", lw=1,
               label=f"estimate {est.candidate * 1e3:.2f} ms (std {est.std * 1e3:.2f})")
    ax.set_xlabel("time offset td (ms), t_imu = t_cam + td")
    ax.set_ylabel("sum of squared point-to-ray residuals (m^2)")
    rig = "stereo" if conf["stereo"] else "mono"
    ax.set_title(f"{rig}, {conf['frames']} frames, {conf['sigma_px']:g} px, seed {conf['seed']}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "curve.png", dpi=120)
    plt.close(fig)
    return csv_path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", default=str(DEFAULT_OUT), help="output folder (default %(default)s)")
    ap.add_argument("--offset-ms", type=float, default=15.0, help="simulated offset td, ms")
    ap.add_argument("--seed", type=int, default=0, help="trajectory, IMU noise, points and pixel noise")
    ap.add_argument("--mono", action="store_true", help="one camera instead of the stereo rig")
    ap.add_argument("--sigma-px", type=float, default=0.5)
    ap.add_argument("--imu-rate", type=float, default=800.0)
    ap.add_argument("--gyro-noise-density", type=float, default=1.7e-4, help="rad/s/sqrt(Hz)")
    ap.add_argument("--acc-noise-density", type=float, default=2e-3, help="m/s^2/sqrt(Hz)")
    ap.add_argument("--gyro-bias", type=float, nargs=3, default=(0.0, 0.0, 0.0), help="rad/s")
    ap.add_argument("--start", type=int, default=20, help="first frame of the window")
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--stride", type=int, default=3)
    ap.add_argument("--search-ms", type=float, default=50.0, help="search +-this, ms")
    ap.add_argument("--scan-step-ms", type=float, default=2.5, help="spacing of the cost curve, ms")
    ap.add_argument("--backend", choices=("numpy", "numba"), default=None)
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if (out / "curve.csv").exists() and not args.overwrite:
        print(f"{out / 'curve.csv'} exists (--overwrite to redo)")
        return 0
    conf = {k: v for k, v in vars(args).items() if k not in ("out", "overwrite", "mono")}
    conf["stereo"] = not args.mono
    conf["gyro_bias"] = list(args.gyro_bias)
    path = run(conf, out)
    summary = json.loads((out / "config.json").read_text())["estimate"]
    print(f"{path}: td {summary['time_offset_s'] * 1e3:.3f} ms (true {args.offset_ms:g}, "
          f"std {summary['std_s'] * 1e3:.3f}), observable {summary['observable']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
