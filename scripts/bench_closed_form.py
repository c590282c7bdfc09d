#!/usr/bin/env python
"""Closed-form timing: p2o (compiled and numpy reference) and o2o, measured side by side in one run.

Every call is the public ``solve_p2o`` / ``solve_o2o`` (argument checks, IMU integration, build,
solve, back-substitution, gates, result), warm (kernels loaded before timing).  Calls are
interleaved window by window, the order rotated every repeat, so that machine load affects every
solver alike.  Prints:

1. per window size (5 and 7 stereo frames with ~200 tracked points, 7 frames with ~700 points, i.e.
   ~9 000 observations): the median wall time of the call, the median CPU time of the calling thread
   (the same on an idle machine; lower when other processes share the cores), its split from the solver's own
   diagnostics (IMU integration / build / solve incl. back-substitution / gates' numbers and
   evaluation) and the rest of the wall time (Python overhead: checks, result), o2o / solver, and
   numpy / compiled (the numpy reference path of p2o against its compiled path, measured in the same
   interleaved run; wall time, and CPU time in parentheses);
2. wall time versus the number of observations (500 ... 20 000) for the three solvers and a linear
   fit per solver (intercept, slope per observation, largest relative deviation from the line).

With ``--baseline-tree BASE`` (e.g. a worktree of main) the numpy path of BASE's package runs too,
interleaved with the others in the same process (the package is copied under the name
``visfm_baseline``, the same windows are rebuilt from its own types), as the row ``p2o-numpy-baseline``
and the column baseline / numpy; the largest difference of v0, g0 and the points between the two numpy
paths is printed with it.

The last line is one JSON object with the medians and the ratios.

    python scripts/bench_closed_form.py [--windows 40] [--repeat 5] [--seed 0] [--no-sweep] [--json]
    python scripts/bench_closed_form.py --no-sweep --baseline-tree BASE
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from visfm_gtsam import NO_GATES, solve_o2o, solve_p2o
from visfm_gtsam.backend import numba_available
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.sim import SimSequence, make_rig, walking_trajectory

SOLVERS = {
    "p2o": lambda w: solve_p2o(w, gates=NO_GATES, backend="numba"),
    "p2o-numpy": lambda w: solve_p2o(w, gates=NO_GATES, backend="numpy"),
    "o2o": lambda w: solve_o2o(w, gates=NO_GATES),
}
SIZES = ((5, 200), (7, 200), (7, 700))       # (frames, points)
SWEEP = (40, 100, 200, 400, 800, 1600)       # points, 7 frames


def load_baseline(tree: Path, tmp: Path):
    """BASE's package imported as ``visfm_baseline`` (copied into tmp, its own name rewritten)."""
    dst = tmp / "visfm_baseline"
    shutil.copytree(tree / "visfm_gtsam", dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for f in dst.rglob("*.py"):
        text = f.read_text()
        if "visfm_gtsam" in text:
            f.write_text(text.replace("visfm_gtsam", "visfm_baseline"))
    sys.path.insert(0, str(tmp))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    return importlib.import_module("visfm_baseline")


def as_baseline(base, w):
    """The window w rebuilt from the baseline package's types (the same arrays)."""
    cams = tuple(base.Camera(c.T_imu_cam, K=c.K, dist=c.dist, width=c.width, height=c.height, row_time=c.row_time,
                             model=c.model) for c in w.rig.cameras)
    o = w.obs
    return base.Window(base.ImuData(w.imu.t, w.imu.gyro, w.imu.acc), base.Rig(cams),
                       base.Observations(o.t, o.cam, o.point_id, o.xy, o.frame_t), t0=w.t0)


def max_difference(ws, solve, solve_baseline, convert) -> float:
    """Largest |difference| of v0, g0 and the points between two solvers over the windows (inf if a status or
    the point ids differ)."""
    worst = 0.0
    for w in ws:
        a, b = solve(w), solve_baseline(convert(w))
        if a.status.value != b.status.value or not np.array_equal(a.point_ids, b.point_ids):
            return float("inf")
        for x, y in ((a.v0, b.v0), (a.g0, b.g0), (a.points, b.points)):
            worst = max(worst, float(np.abs(x - y).max()))
    return worst


def windows(seq, n_frames, n_points, count, rng, sigma_px=0.3):
    starts = seq.window_starts(n_frames, 3, step=1)
    pick = rng.choice(starts, size=min(count, starts.size), replace=False)
    return [seq.window(int(s), n_frames, 3, rng=rng, n_points=n_points, sigma_px=sigma_px).window for s in pick]


def time_calls(ws, solvers, repeat, convert=None):
    """Per solver: median wall s, median (integrate, build, solve, gates, overhead) s and median CPU s of the
    calling thread (time.thread_time: what the call itself computed, without the time other processes held
    the core); interleaved."""
    names = list(solvers)
    wall = {k: [] for k in names}
    cpu = {k: [] for k in names}
    split = {k: [] for k in names}
    for w in ws:
        wb = convert(w) if convert else None
        for rep in range(repeat):
            k = rep % len(names)
            for name in names[k:] + names[:k]:
                arg = wb if name == "p2o-numpy-baseline" else w
                c = time.thread_time()
                t = time.perf_counter()
                r = solvers[name](arg)
                dt = time.perf_counter() - t
                cpu[name].append(time.thread_time() - c)
                d = r.diagnostics
                parts = (d.t_integrate, d.t_build, d.t_solve, d.t_gates)
                wall[name].append(dt)
                split[name].append(parts + (dt - sum(parts),))
    return ({k: float(np.median(v)) for k, v in wall.items()},
            {k: np.median(np.array(v), axis=0) for k, v in split.items()},
            {k: float(np.median(v)) for k, v in cpu.items()})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--windows", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-sweep", action="store_true", help="only the table per window size (skip 2.)")
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--baseline-tree", type=Path, default=None,
                    help="also time the numpy path of this code tree's package, interleaved")
    args = ap.parse_args(argv)
    out = (lambda *a, **k: None) if args.json else print
    solvers = dict(SOLVERS)
    if numba_available():
        warm_up()
    else:
        solvers.pop("p2o")
    main_name = "p2o" if "p2o" in solvers else "p2o-numpy"
    convert = None
    if args.baseline_tree is not None:
        base = load_baseline(args.baseline_tree.resolve(), Path(tempfile.mkdtemp(prefix="bench_cf_")))
        solvers["p2o-numpy-baseline"] = lambda w: base.solve_p2o(w, gates=base.NO_GATES, backend="numpy")

        def convert(w):
            return as_baseline(base, w)
    rng = np.random.default_rng(args.seed)
    seq = SimSequence(walking_trajectory(np.random.default_rng(args.seed + 1)), make_rig(stereo=True),
                      duration=13.0, imu_rate=800.0)
    result = {"seed": args.seed, "windows": args.windows, "repeat": args.repeat, "sizes": [], "fit": {}}
    out(f"seed {args.seed}; {args.windows} windows x {args.repeat} repeats; stereo VGA 30 Hz, IMU 800 Hz, "
        f"N_f = 3, sigma_u = 0.3 px; numba {'on' if numba_available() else 'off'}")
    out()
    extra = " baseline / numpy (CPU) | max difference |" if convert else ""
    out("| frames | obs (median) | solver | median ms | CPU ms | integrate | build | solve | gates | Python "
        "| o2o / solver | numpy / compiled |" + extra)
    out("|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if convert else ""))
    for nf, n_points in SIZES:
        ws = windows(seq, nf, n_points, args.windows, rng)
        n_obs = int(np.median([len(w.obs) for w in ws]))
        med, split, cpu = time_calls(ws, solvers, args.repeat, convert)
        ratio = med["p2o-numpy"] / med["p2o"] if "p2o" in med else float("nan")
        ratio_cpu = cpu["p2o-numpy"] / cpu["p2o"] if "p2o" in cpu else float("nan")
        base_cols = ""
        if convert:
            diff = max_difference(ws, solvers["p2o-numpy"], solvers["p2o-numpy-baseline"], convert)
            b_ratio = med["p2o-numpy-baseline"] / med["p2o-numpy"]
            b_ratio_cpu = cpu["p2o-numpy-baseline"] / cpu["p2o-numpy"]
            base_cols = f" {b_ratio:.3f} ({b_ratio_cpu:.3f}) | {diff:.2g} |"
        for name in solvers:
            s = split[name] * 1e3
            out(f"| {nf} | {n_obs} | {name} | {med[name] * 1e3:.3f} | {cpu[name] * 1e3:.3f} | {s[0]:.3f} | "
                f"{s[1]:.3f} | {s[2]:.3f} | "
                f"{s[3]:.3f} | {s[4]:.3f} | {med['o2o'] / med[name]:.2f} | "
                + (f"{ratio:.2f} (CPU {ratio_cpu:.2f}) |" if name == "p2o-numpy" else "|")
                + (base_cols if name == "p2o-numpy" else (" | |" if convert else "")))
        if convert:
            result.setdefault("baseline", []).append({"frames": nf, "points": n_points,
                                                      "baseline_over_numpy": b_ratio,
                                                      "baseline_over_numpy_cpu": b_ratio_cpu, "max_difference": diff})
        result["sizes"].append({"frames": nf, "points": n_points, "obs": n_obs,
                                "ms": {k: v * 1e3 for k, v in med.items()},
                                "cpu_ms": {k: v * 1e3 for k, v in cpu.items()},
                                "o2o_over_p2o": med["o2o"] / med[main_name], "numpy_over_compiled": ratio,
                                "numpy_over_compiled_cpu": ratio_cpu})
    if args.no_sweep:
        print(json.dumps(result))
        return 0
    out()
    out("time versus number of observations (7 stereo frames), ms:")
    out()
    out("| points | obs (median) | " + " | ".join(solvers) + " | o2o / p2o |")
    out("|---|---|" + "---|" * len(solvers) + "---|")
    rows = []
    for n_points in SWEEP:
        ws = windows(seq, 7, n_points, max(args.windows // 4, 5), rng)
        n_obs = int(np.median([len(w.obs) for w in ws]))
        med, _, _ = time_calls(ws, solvers, args.repeat, convert)
        rows.append((n_obs, med))
        out(f"| {n_points} | {n_obs} | " + " | ".join(f"{med[k] * 1e3:.3f}" for k in solvers)
            + f" | {med['o2o'] / med[main_name]:.2f} |")
    obs = np.array([r[0] for r in rows], float)
    out()
    out("linear fit t = intercept + slope x observations:")
    out()
    out("| solver | intercept ms | slope ns/obs | max deviation from the line |")
    out("|---|---|---|---|")
    for name in solvers:
        tms = np.array([r[1][name] for r in rows])
        slope, icpt = np.polyfit(obs, tms, 1)
        dev = float(np.max(np.abs(tms - (slope * obs + icpt)) / tms))
        out(f"| {name} | {icpt * 1e3:.3f} | {slope * 1e9:.1f} | {dev * 100:.1f} % |")
        result["fit"][name] = {"intercept_ms": icpt * 1e3, "slope_ns_per_obs": slope * 1e9, "max_dev": dev}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
