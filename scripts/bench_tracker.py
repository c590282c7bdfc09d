"""The image front end alone on an ASL folder: CPU per stereo frame, two code trees or settings side by side.

Usage::

    python scripts/bench_tracker.py runs/messy/clean runs/speed/fisheye --baseline-tree BASE
    python scripts/bench_tracker.py runs/messy/clean --baseline-set frontend.klt_epsilon=0.01

Each measurement is a fresh process (``PYTHONPATH`` = the tree) that decodes the first ``--frames`` frames into
memory, then runs :class:`visfm_gtsam.frontend.FeatureTracker` over them with the folder's IMU (single-threaded
OpenCV, as in ``visfm vio``'s front-end process) and reports the CPU time of the tracking loop per frame and the
tracker's counters.  The two sides alternate, the order swapped every round (``--repeat``), so that the machine's
drift affects both; printed: the median per side and baseline / current.  ``--set`` / ``--baseline-set`` take
``frontend.KEY=VALUE`` (YAML values).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _worker(folder: str, frames: int, sets: list) -> dict:
    import dataclasses
    import time

    import cv2
    import yaml

    from visfm_gtsam.frontend import FeatureTracker, FrontendConfig
    from visfm_gtsam.io.euroc import read_euroc
    from visfm_gtsam.io.images import EurocImages

    cv2.setNumThreads(1)
    kw = {}
    for s in sets:
        key, _, value = s.partition("=")
        if not key.startswith("frontend."):
            raise SystemExit(f"bench_tracker: only frontend.KEY=VALUE settings, got {s!r}")
        kw[key.split(".", 1)[1]] = yaml.safe_load(value)
    cfg = dataclasses.replace(FrontendConfig(), **kw)
    d = read_euroc(folder)
    src = EurocImages(folder)
    images = [src[i] for i in range(min(frames, len(src)))]
    tracker = FeatureTracker(d.rig, cfg)
    c = time.process_time()
    for t, imgs in images:
        tracker.process(t, imgs, d.imu)
    cpu = time.process_time() - c
    st = tracker.stats
    return {"cpu_ms_per_frame": 1e3 * cpu / len(images), "frames": len(images), "tracked": st.tracked,
            "stereo_matched": st.stereo_matched, "stereo_attempted": st.stereo_attempted, "detected": st.detected}


def _measure(tree: Path, folder: str, frames: int, sets: list) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, __file__, "--worker", folder, "--frames", str(frames),
                          *sum((["--set", s] for s in sets), [])],
                         capture_output=True, text=True, env=env, cwd=str(tree), check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", help="EuRoC ASL folders with images")
    ap.add_argument("--baseline-tree", default=None, help="code tree of the baseline (default: this one)")
    ap.add_argument("--tree", default=str(ROOT), help="code tree measured against it (default: this one)")
    ap.add_argument("--set", action="append", default=[], metavar="frontend.KEY=VALUE", help="current side")
    ap.add_argument("--baseline-set", action="append", default=[], metavar="frontend.KEY=VALUE", help="baseline side")
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(args.folders[0], args.frames, args.set)))
        return 0
    sides = {"baseline": (Path(args.baseline_tree or args.tree).resolve(), args.baseline_set),
             "current": (Path(args.tree).resolve(), args.set)}
    result = {"frames": args.frames, "repeat": args.repeat,
              "sides": {k: {"tree": str(v[0]), "set": v[1]} for k, v in sides.items()}, "folders": {}}
    for folder in args.folders:
        runs = {k: [] for k in sides}
        for r in range(args.repeat):
            order = list(sides) if r % 2 == 0 else list(sides)[::-1]
            for k in order:
                runs[k].append(_measure(sides[k][0], folder, args.frames, sides[k][1]))
        med = {k: float(np.median([x["cpu_ms_per_frame"] for x in v])) for k, v in runs.items()}
        result["folders"][folder] = {"median_ms": med, "ratio": med["baseline"] / med["current"], "runs": runs}
        if not args.json:
            print(f"{folder}: {args.frames} frames, median CPU ms per frame: baseline {med['baseline']:.2f}, "
                  f"current {med['current']:.2f}, baseline / current {med['baseline'] / med['current']:.3f}; "
                  f"stereo matched {runs['baseline'][0]['stereo_matched']} / {runs['current'][0]['stereo_matched']}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
