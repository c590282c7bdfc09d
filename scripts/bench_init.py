#!/usr/bin/env python
"""What the closed form's speed buys downstream: the gyroscope-bias estimate and ``visfm init``.

Prints, for the installed (or ``PYTHONPATH``-selected) package, warm (kernels loaded first):

1. ``estimate_gyro_bias`` on synthetic stereo windows of 7 keyframes (N_f = 3, ~200 points,
   sigma_u = 0.3 px, noisy 800 Hz IMU with a gyroscope bias): median wall time, p2o solves per
   estimate and time per solve;
2. ``visfm init``'s library call (``init_at``, default windows) on the embedded real data (the
   first 30 s of EuRoC V1_01: 200 Hz IMU, 20 Hz monocular tracks) at t0 = 3, 5, ..., 23 s: median
   wall time with LM refinement (the whole command minus start-up and loading) and without it
   (``--no-refine``: the closed form and the gyroscope-bias estimate alone).

The last line is one JSON object.  Before/after a change: run it on both versions side by side,
e.g. ``git worktree add /tmp/before <commit>`` then ``PYTHONPATH=/tmp/before python
scripts/bench_init.py`` and ``python scripts/bench_init.py`` (the package used is printed).

    python scripts/bench_init.py [--windows 20] [--repeat 3] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import visfm_gtsam
from visfm_gtsam.cli.init import init_at
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory
from visfm_gtsam.warmup import warm_up

T0S = tuple(np.arange(3.0, 24.0, 2.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--windows", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    args = ap.parse_args(argv)
    out = (lambda *a, **k: None) if args.json else print
    warm_up()
    out(f"package: {visfm_gtsam.__file__}")
    rng = np.random.default_rng(args.seed)
    bg = (0.01, -0.008, 0.012)
    seq = SimSequence(walking_trajectory(np.random.default_rng(args.seed + 1)), make_rig(stereo=True),
                      duration=13.0, imu_rate=800.0, rng=np.random.default_rng(args.seed + 2),
                      imu_noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_bias=bg))
    starts = rng.choice(seq.window_starts(7, 3), size=args.windows, replace=False)
    ws = [seq.window(int(s), 7, 3, rng=rng, sigma_px=0.3, n_points=200).window for s in starts]
    gyro_ms, solves = [], []
    for w in ws:
        estimate_gyro_bias(w)  # untimed first call
        for _ in range(args.repeat):
            t = time.perf_counter()
            est = estimate_gyro_bias(w)
            gyro_ms.append(1e3 * (time.perf_counter() - t))
            solves.append(est.n_solves)
    g_ms, g_solves = float(np.median(gyro_ms)), float(np.median(solves))
    out(f"gyroscope-bias estimate: {g_ms:.2f} ms median over {len(ws)} windows x {args.repeat}, "
        f"{g_solves:.0f} p2o solves, {g_ms / g_solves:.3f} ms per solve")
    rec = load_recording(None)
    init = {}
    for refine in (False, True):
        times = []
        for t0 in T0S:
            init_at(None, t0, recording=rec, do_refine=refine)  # untimed first call
            for _ in range(args.repeat):
                t = time.perf_counter()
                init_at(None, t0, recording=rec, do_refine=refine)
                times.append(1e3 * (time.perf_counter() - t))
        init["refine" if refine else "no_refine"] = float(np.median(times))
    out(f"visfm init (init_at, embedded data, {len(T0S)} t0 x {args.repeat}): "
        f"{init['no_refine']:.1f} ms without LM, {init['refine']:.1f} ms with LM (median)")
    print(json.dumps({"package": visfm_gtsam.__file__, "gyro_bias_ms": g_ms, "gyro_bias_solves": g_solves,
                      "init_no_refine_ms": init["no_refine"], "init_refine_ms": init["refine"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
