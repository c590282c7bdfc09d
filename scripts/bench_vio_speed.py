#!/usr/bin/env python
"""Speed of the whole ``visfm vio`` command, two code trees side by side, with the ATE of each.

Recipe:

1. Each run is one ``python -m visfm_gtsam.cli vio FOLDER --out ... --quiet`` process with
   ``PYTHONPATH`` set to its tree: the baseline (``--baseline-tree``, e.g. a worktree of main) and
   the current tree (``--tree``, default the tree holding this script).  The runs are interleaved
   (A B A B ...) ``--repeat`` times, so that the load of a shared machine falls on both alike;
   ``OPENBLAS_NUM_THREADS`` is 1 unless the environment sets it.
2. Timed per run: the wall time of the whole process (start-up, front-end process, initialisation,
   smoother, outputs; plots too unless ``--no-plots``), and the CPU time of the process and its
   children (the front end).  Real-time factor = the folder's duration / wall time.
3. ATE (yaw + translation alignment, :func:`visfm_gtsam.metrics.ate_rmse`, as ``visfm vio``
   prints it) of the final and of the online trajectory written by each run, against the
   folder's ground truth at the estimates' times.
4. ``--set`` overrides go to the current tree's runs only, ``--baseline-set`` to the baseline's:
   with ``--baseline-tree`` equal to ``--tree`` this compares two configurations of one tree.

Prints one row per run, the medians side by side, and ONE JSON object on the last line::

    python scripts/bench_vio_speed.py runs/messy/clean --baseline-tree ../main --repeat 3
    python scripts/bench_vio_speed.py runs/speed/clean.bag --calib runs/speed/clean-camchain-imucam.yaml \
        --imu-calib runs/speed/clean-imu.yaml --truth runs/messy/clean --baseline-tree ../main
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
_TIME_RE = re.compile(r"= ([0-9.]+)x real time")


def run_once(tree: Path, folder: Path, out: Path, overrides: list, plots: bool, source: list = ()) -> dict:
    """One ``visfm vio`` process on ``folder`` (an ASL folder, or a bag with ``source`` = its --calib /
    --imu-calib arguments) with ``tree`` first on PYTHONPATH: wall and CPU time, s."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cmd = [sys.executable, "-m", "visfm_gtsam.cli", "vio", str(folder), "--out", str(out), "--quiet", *source]
    cmd += [] if plots else ["--no-plots"]
    for s in overrides:
        cmd += ["--set", s]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(tree))
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: visfm vio failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    m = _TIME_RE.search(proc.stdout)
    return {"wall": wall, "cpu": cpu, "loop_rtf": float(m.group(1)) if m else None}


def ate_of(out: Path, truth, t0_abs: float) -> tuple[float, float]:
    """(final, online) ATE, m, of the TUM files a run wrote at ``out``."""
    from visfm_gtsam.io.tum import read_tum
    from visfm_gtsam.metrics import ate_rmse

    res = []
    for path in (out, out.with_name(out.stem + "_online" + out.suffix)):
        tr = read_tum(path)
        t = tr.t - t0_abs
        ok = (t >= truth.t_start) & (t <= truth.t_end)
        res.append(ate_rmse(tr.p_w[ok], truth.at(t[ok]).p_w))
    return res[0], res[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="EuRoC ASL folder with images and ground truth, or a ROS bag "
                    "(with --calib and --truth)")
    ap.add_argument("--calib", type=Path, default=None, help="a bag's Kalibr camchain (visfm vio --calib)")
    ap.add_argument("--imu-calib", type=Path, default=None, help="a bag's Kalibr imu.yaml (visfm vio --imu-calib)")
    ap.add_argument("--truth", type=Path, default=None,
                    help="the ASL folder holding the ground truth (default: FOLDER itself)")
    ap.add_argument("--baseline-tree", type=Path, required=True, help="code tree of the baseline (e.g. main)")
    ap.add_argument("--tree", type=Path, default=HERE, help="code tree measured against it (default: this one)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, current tree")
    ap.add_argument("--baseline-set", action="append", default=[], metavar="KEY=VALUE", help="override, baseline")
    ap.add_argument("--no-plots", action="store_true", help="pass --no-plots to visfm vio")
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat: expected an integer >= 1")

    from visfm_gtsam.recording import load_recording

    truth_folder = args.truth or args.folder
    rec = load_recording(truth_folder, stream=True)  # the truth and the clock; the front end is not run here
    if rec.truth is None:
        ap.error(f"{truth_folder}: no ground truth (state_groundtruth_estimate0) to compute the ATE against")
    source = [] if args.calib is None else ["--calib", str(args.calib)]
    source += [] if args.imu_calib is None else ["--imu-calib", str(args.imu_calib)]
    duration = float(rec.duration)
    trees = {"baseline": (args.baseline_tree.resolve(), args.baseline_set),
             "current": (args.tree.resolve(), args.set)}
    rows: dict = {k: [] for k in trees}
    say = (lambda *a: None) if args.json else print
    with tempfile.TemporaryDirectory(prefix="bench_vio_speed_") as tmp:
        for i in range(args.repeat):
            for name, (tree, overrides) in trees.items():
                out = Path(tmp) / f"{name}_{i}.txt"
                r = run_once(tree, args.folder.resolve(), out, overrides, not args.no_plots, source)
                r["ate_final"], r["ate_online"] = ate_of(out, rec.truth, rec.t0_abs)
                r["rtf"] = duration / r["wall"]
                rows[name].append(r)
                say(f"{i} {name:8s} wall {r['wall']:6.2f} s  {r['rtf']:4.2f}x real time  cpu {r['cpu']:6.2f} s  "
                    f"ATE final {r['ate_final']:.4f} m  online {r['ate_online']:.4f} m")
    med = {k: {f: float(np.median([r[f] for r in v])) for f in ("wall", "cpu", "rtf", "ate_final", "ate_online")}
           for k, v in rows.items()}
    ratio = med["baseline"]["wall"] / med["current"]["wall"]
    say(f"\nmedian of {args.repeat}  {'':10s}{'baseline':>10s}{'current':>10s}")
    for f, unit in (("wall", "s"), ("rtf", "x"), ("cpu", "s"), ("ate_final", "m"), ("ate_online", "m")):
        say(f"  {f:10s} {unit:2s}         {med['baseline'][f]:10.4f}{med['current'][f]:10.4f}")
    say(f"  speed-up (baseline wall / current wall): {ratio:.3f}")
    print(json.dumps({"folder": str(args.folder), "duration_s": duration, "repeat": args.repeat,
                      "plots": not args.no_plots,
                      "trees": {k: {"path": str(t), "set": s} for k, (t, s) in trees.items()},
                      "median": med, "speedup": ratio, "runs": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
