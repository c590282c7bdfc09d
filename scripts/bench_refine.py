#!/usr/bin/env python
"""Refinement timing and iteration counts, measured side by side in one run.

For synthetic stereo windows of 7 keyframes (N_f = 3) with ~200 landmarks
(sigma_u = 0.3 px, noisy 800 Hz IMU), prints:

1. graph building, LM time per iteration and to convergence (tolerances 1e-9
   as in the paper, and gtsam's default 1e-5), Marginals;
2. LM iterations to convergence from the p2o and from the o2o seed (both
   without gyroscope bias, b_g = 0), and from the p2o seed at the closed-form
   gyroscope-bias estimate ("p2o+b_g"), with the bias held at the seed or
   estimated in the graph;
3. the cost of the closed-form gyroscope-bias estimate (solves, ms).

    python scripts/bench_refine.py [--windows 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from visfm_gtsam import NO_GATES, solve_o2o, solve_p2o
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.graph import GraphConfig, RefineConfig, build_graph, refine
from visfm_gtsam.sim import ImuNoise, SimSequence, make_rig, walking_trajectory


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--windows", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args(argv)
    warm_up()
    rng = np.random.default_rng(args.seed)
    bg = (0.01, -0.008, 0.012)
    seq = SimSequence(walking_trajectory(np.random.default_rng(args.seed + 1)), make_rig(stereo=True),
                      duration=13.0, imu_rate=800.0, rng=np.random.default_rng(args.seed + 2),
                      imu_noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_bias=bg))
    starts = rng.choice(seq.window_starts(7, 3), size=args.windows, replace=False)
    rows = []
    for s in starts:
        sw = seq.window(int(s), 7, 3, rng=rng, sigma_px=0.3, n_points=args.points)
        w = sw.window
        seeds = {"p2o": solve_p2o(w, gates=NO_GATES), "o2o": solve_o2o(w, gates=NO_GATES)}
        t = time.perf_counter()
        build_graph(w, seeds["p2o"], GraphConfig(pixel_sigma=0.3))
        t_build = time.perf_counter() - t
        t = time.perf_counter()
        est = estimate_gyro_bias(w, gates=NO_GATES)
        t_gyro = time.perf_counter() - t
        seeds["p2o+b_g"] = est.result
        row = dict(n_obs=len(w.obs), n_lm=0, t_build=t_build, t_gyro=t_gyro, gyro_solves=est.n_solves,
                   gyro_err=float(np.linalg.norm(est.gyro_bias - np.array(bg))))
        for name, seed in seeds.items():
            for est_bg in (False, True):
                for tol in (1e-9, 1e-5):
                    cfg = RefineConfig(graph=GraphConfig(pixel_sigma=0.3, estimate_gyro_bias=est_bg),
                                       relative_tol=tol, absolute_tol=tol, compute_marginals=False)
                    rr = refine(w, seed, cfg)
                    key = f"{name}/{'bg' if est_bg else 'hold'}/{tol:g}"
                    row[key + "/it"] = rr.iterations
                    row[key + "/lm"] = rr.trace[-1].elapsed
                    row[key + "/per_it"] = rr.trace[-1].elapsed / max(rr.iterations, 1)
        t = time.perf_counter()
        rr = refine(w, seeds["p2o"], RefineConfig(graph=GraphConfig(pixel_sigma=0.3), compute_marginals=True,
                                                  max_iterations=0))
        row["t_marg"] = time.perf_counter() - t - rr.trace[-1].elapsed
        row["n_lm"] = rr.window_graph.n_projection_factors
        rows.append(row)

    def med(key):
        return float(np.median([r[key] for r in rows]))

    print(f"seed {args.seed}; {args.windows} windows; 7 stereo keyframes, N_f = 3, ~{args.points} landmarks, "
          f"median {med('n_obs'):.0f} projection factors (Cauchy), sigma_u = 0.3 px, 800 Hz noisy IMU, "
          f"gyro bias {bg} rad/s")
    print()
    print(f"graph building: {med('t_build') * 1e3:.1f} ms (median); Marginals + build, 0 iterations: "
          f"{med('t_marg') * 1e3:.1f} ms")
    print()
    print("| seed | gyro bias | tolerance | LM iterations (median) | ms / iteration | ms to convergence |")
    print("|---|---|---|---|---|---|")
    for name in ("p2o", "o2o", "p2o+b_g"):
        for est_bg in ("hold", "bg"):
            for tol in (1e-9, 1e-5):
                key = f"{name}/{est_bg}/{tol:g}"
                held = "held at the seed" + (" (0)" if name != "p2o+b_g" else "")
                print(f"| {name} | {'estimated' if est_bg == 'bg' else held} | {tol:g} | "
                      f"{med(key + '/it'):.1f} | {med(key + '/per_it') * 1e3:.2f} | {med(key + '/lm') * 1e3:.1f} |")
    print()
    print(f"closed-form gyroscope-bias estimate: median {med('gyro_solves'):.0f} p2o solves, "
          f"{med('t_gyro') * 1e3:.1f} ms, error {med('gyro_err'):.4f} rad/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
