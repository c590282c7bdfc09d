#!/usr/bin/env python
"""What a Rerun recording costs a run: ``visfm vio`` with and without ``--rerun``, side by side.

1. A rendered flight (EuRoC-like stereo rig, 752 x 480, 20 Hz, 200 Hz IMU, ground truth;
   :func:`visfm_gtsam.sim.rendered.render_sequence`) is written to ``WORK/flight`` unless
   ``--folder`` names an ASL folder to use instead.
2. ``visfm vio``'s library call (:func:`visfm_gtsam.cli.vio.run_vio_command`: the image front end in
   its own process, initialisation, iSAM2, the outputs) runs on it ``--repeat`` times without and
   ``--repeat`` times with ``--rerun WORK/run.rrd`` at the default decimation (images and tracks
   every ``--every`` = 4th frame), alternating which goes first, after one untimed run that loads
   everything.  Timed: the whole call's wall time and the time spent inside the recorder's methods
   (its ``on_*`` calls and the final flush), measured by a subclass of
   :class:`visfm_gtsam.viewer.RunLogger` that the calls are routed through.
   Also the CPU time of the run (this process with its threads, Rerun's writer among them, and the
   front end's finished process).
3. Overhead = median wall time with / median without - 1, and the same of the CPU time.  Other load
   on the machine moves the wall times a lot (the front end's process and the main loop share the
   cores with it); the CPU times and the recorder's own time are the steadier numbers.

Writes ``WORK/bench_viewer.csv`` (one row per run) and prints a table, then ONE JSON object as the
last line (``overhead_percent``, ``recorder_percent``, the medians, the .rrd size)::

    python scripts/bench_viewer.py [--work /tmp/bench_viewer] [--folder ASL] [--duration 10] [--repeat 2]
        [--every 4] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import time
from pathlib import Path

import numpy as np

import visfm_gtsam
import visfm_gtsam.viewer as viewer
from visfm_gtsam.cli.vio import run_vio_command
from visfm_gtsam.sim.rendered import render_sequence
from visfm_gtsam.warmup import warm_up

_TIMED = ("on_frame", "on_estimate", "on_init_window", "on_init", "on_run", "close")


def _timed_logger(base):
    """A RunLogger subclass that adds the wall time of its calls to ``cls.spent`` (s)."""

    class Timed(base):
        spent = 0.0

    def wrap(name):
        fn = getattr(base, name)

        def call(self, *a, **k):
            t = time.perf_counter()
            try:
                return fn(self, *a, **k)
            finally:
                Timed.spent += time.perf_counter() - t

        call.__name__ = name
        return call

    for name in _TIMED:
        setattr(Timed, name, wrap(name))
    return Timed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/bench_viewer")
    ap.add_argument("--folder", default=None, help="an ASL folder with images (default: render a flight)")
    ap.add_argument("--duration", type=float, default=10.0, help="rendered flight length, s")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--every", type=int, default=4, help="--rerun-every (the default decimation)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    args = ap.parse_args(argv)
    out = (lambda *a, **k: None) if args.json else print
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    folder = Path(args.folder) if args.folder else work / "flight"
    if args.folder is None and not (folder / "mav0").is_dir():
        render_sequence(folder, motion="flight", duration=args.duration, seed=args.seed)
    warm_up()
    out(f"package: {visfm_gtsam.__file__}; data: {folder}")
    rrd = work / "run.rrd"
    timed = _timed_logger(viewer.RunLogger)
    real = viewer.RunLogger
    viewer.RunLogger = timed  # run_vio_command imports it from visfm_gtsam.viewer when it records

    def cpu() -> float:
        """CPU time so far of this process (its threads: the recorder's writer too) and of its
        finished children (the front end's process), s."""
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    def run(record: bool) -> dict:
        timed.spent = 0.0
        c = cpu()
        t = time.perf_counter()
        code = run_vio_command(str(folder), out=str(work / ("rec" if record else "plain") / "traj.txt"),
                               plots=False, progress=False, print_fn=lambda *a: None,
                               rerun=str(rrd) if record else None, rerun_every=args.every)
        wall = time.perf_counter() - t
        if code != 0:
            raise SystemExit(f"visfm vio exited with {code}")
        return {"record": record, "wall_s": wall, "cpu_s": cpu() - c, "recorder_s": timed.spent if record else 0.0}

    try:
        run(True)  # untimed: loads the front end, gtsam and rerun
        rows = []
        for k in range(args.repeat):
            for record in ((False, True) if k % 2 == 0 else (True, False)):
                rows.append(dict(run(record), repeat=k))
                out(f"  repeat {k}  {'with' if record else 'without':>7s} --rerun: {rows[-1]['wall_s']:7.2f} s wall, "
                    f"{rows[-1]['cpu_s']:7.2f} s CPU"
                    + (f"  (recorder {rows[-1]['recorder_s']:.2f} s)" if record else ""))
    finally:
        viewer.RunLogger = real
    with open(work / "bench_viewer.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["repeat", "record", "wall_s", "cpu_s", "recorder_s"])
        w.writeheader()
        w.writerows(rows)
    plain = float(np.median([r["wall_s"] for r in rows if not r["record"]]))
    rec = float(np.median([r["wall_s"] for r in rows if r["record"]]))
    spent = float(np.median([r["recorder_s"] for r in rows if r["record"]]))
    cpu_plain = float(np.median([r["cpu_s"] for r in rows if not r["record"]]))
    cpu_rec = float(np.median([r["cpu_s"] for r in rows if r["record"]]))
    res = {"wall_s_without": round(plain, 3), "wall_s_with": round(rec, 3),
           "overhead_percent": round(100 * (rec / plain - 1), 2), "cpu_s_without": round(cpu_plain, 3),
           "cpu_s_with": round(cpu_rec, 3), "cpu_overhead_percent": round(100 * (cpu_rec / cpu_plain - 1), 2),
           "recorder_s": round(spent, 3),
           "recorder_percent": round(100 * spent / rec, 2), "rrd_mb": round(rrd.stat().st_size / 2**20, 2),
           "every": args.every, "repeat": args.repeat, "data": str(folder)}
    out(f"median wall time: {plain:.2f} s without, {rec:.2f} s with --rerun ({res['overhead_percent']:+.1f} %); "
        f"CPU {cpu_plain:.2f} s without, {cpu_rec:.2f} s with ({res['cpu_overhead_percent']:+.1f} %); "
        f"inside the recorder {spent:.2f} s ({res['recorder_percent']:.1f} % of the run); .rrd {res['rrd_mb']} MB")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
