#!/usr/bin/env python
"""Closed-form timing, measured side by side in one run.

Prints:
1. median wall time of p2o (compiled and numpy reference) and o2o for 5- and
   7-frame stereo windows with ~200 tracked points and an 800 Hz IMU, with the
   split IMU integration / build / solve and the ratio o2o / p2o;
2. p2o time versus the number of observations (500 ... 20 000) and the time
   per 1000 observations (flat = linear growth).

Every solver call is the public ``solve_*`` (IMU integration + build + solve +
back-substitution + gates).  Calls of the solvers are interleaved window by
window so that machine load affects them equally.

    python scripts/bench_closed_form.py [--windows 40] [--repeat 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from visfm_gtsam import NO_GATES, solve_o2o, solve_p2o
from visfm_gtsam.backend import numba_available
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.sim import SimSequence, make_rig, walking_trajectory

SOLVERS = {
    "p2o": lambda w: solve_p2o(w, gates=NO_GATES),
    "p2o-numpy": lambda w: solve_p2o(w, gates=NO_GATES, backend="numpy"),
    "o2o": lambda w: solve_o2o(w, gates=NO_GATES),
}


def windows(seq, n_frames, n_points, count, rng, sigma_px=0.3):
    starts = seq.window_starts(n_frames, 3, step=1)
    pick = rng.choice(starts, size=min(count, starts.size), replace=False)
    return [seq.window(int(s), n_frames, 3, rng=rng, n_points=n_points, sigma_px=sigma_px).window for s in pick]


def time_calls(ws, solvers, repeat):
    """Median seconds per call and median split per solver, interleaved."""
    times = {k: [] for k in solvers}
    split = {k: [] for k in solvers}
    for w in ws:
        for _ in range(repeat):
            for name, f in solvers.items():
                t = time.perf_counter()
                r = f(w)
                times[name].append(time.perf_counter() - t)
                d = r.diagnostics
                split[name].append((d.t_integrate, d.t_build, d.t_solve))
    return ({k: float(np.median(v)) for k, v in times.items()},
            {k: np.median(np.array(v), axis=0) for k, v in split.items()})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--windows", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if numba_available():
        warm_up()
    rng = np.random.default_rng(args.seed)
    seq = SimSequence(walking_trajectory(np.random.default_rng(args.seed + 1)), make_rig(stereo=True),
                      duration=13.0, imu_rate=800.0)
    solvers = dict(SOLVERS)
    if not numba_available():
        solvers.pop("p2o-numpy")
    print(f"seed {args.seed}; {args.windows} windows x {args.repeat} repeats; stereo VGA 30 Hz, IMU 800 Hz, "
          f"N_f = 3, ~200 points, sigma_u = 0.3 px; numba {'on' if numba_available() else 'off'}")
    print()
    print("| frames | obs (median) | solver | median ms | integrate ms | build ms | solve ms | o2o / solver |")
    print("|---|---|---|---|---|---|---|---|")
    for nf in (5, 7):
        ws = windows(seq, nf, 200, args.windows, rng)
        n_obs = int(np.median([len(w.obs) for w in ws]))
        med, split = time_calls(ws, solvers, args.repeat)
        for name in solvers:
            s = split[name] * 1e3
            print(f"| {nf} | {n_obs} | {name} | {med[name] * 1e3:.3f} | {s[0]:.3f} | {s[1]:.3f} | {s[2]:.3f} | "
                  f"{med['o2o'] / med[name]:.2f} |")
    print()
    print("p2o time versus number of observations (7 stereo frames):")
    print()
    print("| points | obs (median) | p2o ms | us per 1000 obs | p2o-numpy ms | o2o ms |")
    print("|---|---|---|---|---|---|")
    rows = []
    for n_points in (40, 100, 200, 400, 800, 1600):
        ws = windows(seq, 7, n_points, max(args.windows // 4, 5), rng)
        n_obs = int(np.median([len(w.obs) for w in ws]))
        med, _ = time_calls(ws, solvers, args.repeat)
        rows.append((n_obs, med["p2o"]))
        print(f"| {n_points} | {n_obs} | {med['p2o'] * 1e3:.3f} | {med['p2o'] / n_obs * 1e9:.1f} | "
              f"{med.get('p2o-numpy', float('nan')) * 1e3:.3f} | {med['o2o'] * 1e3:.3f} |")
    obs = np.array([r[0] for r in rows], float)
    tms = np.array([r[1] for r in rows])
    slope, icpt = np.polyfit(obs, tms, 1)
    fit = slope * obs + icpt
    print()
    print(f"linear fit: {icpt * 1e3:.3f} ms + {slope * 1e9:.1f} ns/obs; max relative deviation from the "
          f"line {np.max(np.abs(tms - fit) / tms) * 100:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
