#!/usr/bin/env python
"""What the first run after an install costs, and what the runs after it cost.

Every step is a fresh Python process with ``NUMBA_CACHE_DIR`` pointing to a new,
empty folder: a cold numba cache, as right after ``pip install``.  In order, on
that one cache folder:

1. ``first run``: import visfm_gtsam, then two ``solve_p2o`` calls (``backend=None``)
   on a 7-frame stereo window (~2 600 observations), then ``visfm init --t0 12
   --no-refine --json`` on the embedded data (through ``cli.main``, in the same
   process);
2. ``warm-up``: ``visfm_gtsam.warmup.warm_up()`` (what ``visfm warmup`` runs);
3. ``next run``: step 1 again, now on the warm cache.

For each it reports wall times (import, first and second call, the CLI command,
the process up to its last call), the process's CPU time, the backend ``backend=None`` resolved to, and the processes
the measured process started (``subprocess.Popen`` and
``multiprocessing.Process.start`` are wrapped in it) with the time until they
had finished and their CPU time: work done on the caller's machine that the
caller did not ask for.  Steps 1 and 3 also run without the warm-up in
between (``--skip-warmup``: a first run followed by a second one).

The last line is one JSON object.

    python scripts/bench_first_run.py [--skip-warmup] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

#: the measured process: a wrapper around subprocess.Popen / multiprocessing.Process.start, then the calls
_DRIVER = r"""
import json, os, resource, subprocess, sys, time
import multiprocessing
t_start = time.perf_counter()
children = []
_Popen = subprocess.Popen
class Popen(_Popen):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        children.append((time.perf_counter(), self))
subprocess.Popen = Popen
_start = multiprocessing.Process.start
def start(self):
    _start(self)
    children.append((time.perf_counter(), self))
multiprocessing.Process.start = start
mode = sys.argv[1]
out = {}
if mode == "warmup":
    from visfm_gtsam.warmup import warm_up
    warm_up()
    out["warmup_s"] = time.perf_counter() - t_start
else:
    import numpy as np
    t = time.perf_counter()
    import visfm_gtsam
    from visfm_gtsam.backend import resolve
    from visfm_gtsam.sim import SimSequence, make_rig, walking_trajectory
    out["import_s"] = time.perf_counter() - t
    seq = SimSequence(walking_trajectory(np.random.default_rng(1)), make_rig(stereo=True), duration=4.0,
                      imu_rate=800.0)
    w = seq.window(40, 7, 3, rng=np.random.default_rng(2), n_points=200, sigma_px=0.3).window
    out["observations"] = len(w.obs)
    for name in ("first_call_s", "second_call_s"):
        t = time.perf_counter()
        r = visfm_gtsam.solve_p2o(w)
        out[name] = time.perf_counter() - t
    out["backend"] = resolve(None)
    out["ok"] = bool(r.ok)
    from visfm_gtsam.cli import main
    t = time.perf_counter()
    sys.stdout = open(os.devnull, "w")
    code = main(["init", "--t0", "12", "--no-refine", "--json"])
    sys.stdout = sys.__stdout__
    out["cli_init_s"] = time.perf_counter() - t
    out["cli_code"] = code
out["process_s"] = time.perf_counter() - t_start
ru = resource.getrusage(resource.RUSAGE_SELF)
out["process_cpu_s"] = ru.ru_utime + ru.ru_stime
out["children"] = len(children)
t_done = []
for t0, c in children:
    (c.wait() if hasattr(c, "wait") else c.join())
    t_done.append(time.perf_counter() - t0)
out["children_wall_s"] = max(t_done) if t_done else 0.0
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
out["children_cpu_s"] = ru.ru_utime + ru.ru_stime
print(json.dumps(out))
"""


def run_step(mode: str, cache_dir: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    env.pop("VISFM_BACKEND", None)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _DRIVER, mode], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"{mode} step failed:\n{r.stderr}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["interpreter_s"] = wall  # the whole process, incl. interpreter start and exit
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-warmup", action="store_true", help="no warm-up between the first and the next run")
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    args = ap.parse_args(argv)
    out = (lambda *a, **k: None) if args.json else print
    result = {}
    with tempfile.TemporaryDirectory(prefix="visfm_numba_cache_") as cache:
        steps = [("first run", "run")] + ([] if args.skip_warmup else [("warm-up", "warmup")]) + [("next run", "run")]
        for label, mode in steps:
            result[label] = run_step(mode, cache)
    out("fresh processes, one new numba cache folder (cold at the first run):")
    out()
    out("| step | backend | import s | 1st solve ms | 2nd solve ms | visfm init --no-refine s | process s | "
        "process CPU s | processes started | their wall s | their CPU s |")
    out("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, r in result.items():
        if "warmup_s" in r:
            out(f"| {label} | | | | | | {r['process_s']:.2f} (warm_up) | {r['process_cpu_s']:.2f} | "
                f"{r['children']} | "
                f"{r['children_wall_s']:.2f} | {r['children_cpu_s']:.2f} |")
        else:
            out(f"| {label} | {r['backend']} | {r['import_s']:.2f} | {r['first_call_s'] * 1e3:.1f} | "
                f"{r['second_call_s'] * 1e3:.2f} | {r['cli_init_s']:.2f} | {r['process_s']:.2f} | "
                f"{r['process_cpu_s']:.2f} | "
                f"{r['children']} | {r['children_wall_s']:.2f} | {r['children_cpu_s']:.2f} |")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
