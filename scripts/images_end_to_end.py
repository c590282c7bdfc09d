#!/usr/bin/env python
"""From rendered images to initialisation and VIO, on several varied scenes (the image acceptance run).

For each scene (motion, room size, textures, speed, seed) it renders a stereo sequence as an EuRoC
ASL folder (EuRoC-like calibration and distortion, 20 Hz, 200 Hz IMU with EuRoC-like noise and
biases, pixel noise), then

* ``visfm init FOLDER --t0 T --json`` for T every ``--init-every`` s while the platform moves,
  compared with the ground truth (velocity error % of the speed, gravity direction deg);
* ``visfm vio FOLDER`` (the front end in its own process, images decoded included), its wall time
  (real-time factor), peak RSS, and the ATE of the final (smoothed) and online estimates.

Rendered folders are kept under ``--work`` and reused unless ``--overwrite``.  The last line is one
JSON object with the per-scene and overall numbers.

    python scripts/images_end_to_end.py [--duration 20] [--scenes flight,walking,head] [--work runs/e2e]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.tum import read_tum
from visfm_gtsam.lie import angle_between
from visfm_gtsam.metrics import ate_rmse, velocity_error
from visfm_gtsam.sim.rendered import render_sequence

#: name -> render_sequence options: varied motions, room sizes (depth range), textures and seeds
SCENES = {
    "flight": dict(motion="flight", seed=3, room_size=(8.0, 6.0, 3.0), texture="mixed"),
    "walking": dict(motion="walking", seed=21, room_size=(12.0, 9.0, 3.5), texture=("bricks", "noise", "rects")),
    "head": dict(motion="head", seed=8, room_size=(7.0, 6.0, 2.8), texture=("blobs", "checker", "noise")),
    "running": dict(motion="running", seed=13, room_size=(10.0, 7.0, 3.0), texture="mixed"),
}


def _init(folder: Path, t0: float) -> dict:
    r = subprocess.run([sys.executable, "-m", "visfm_gtsam.cli", "init", str(folder), "--t0", f"{t0:g}", "--json"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return {"status": f"exit {r.returncode}", "reason": r.stderr.strip()[-200:]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_scene(name: str, opts: dict, duration: float, work: Path, init_every: float, overwrite: bool) -> dict:
    folder = work / name
    if overwrite or not (folder / "mav0").is_dir():
        t = time.perf_counter()
        render_sequence(folder, duration=duration, overwrite=True, **opts)
        print(f"{name}: rendered {duration:g} s in {time.perf_counter() - t:.0f} s", flush=True)
    d = read_euroc(folder)
    gt = d.ground_truth
    rows = []
    for t0 in np.arange(1.0, duration - 6.5, init_every):
        r = _init(folder, float(t0))
        row = {"t0": float(t0), "status": r["status"]}
        if r["status"] == "ok":
            s = gt.at(np.array([r["t0"]]))
            R = s.R_w[0]
            row["v_err_pct"] = 100.0 * velocity_error(np.array(r["v0_imu"]), R.T @ s.v_w[0])
            row["g_err_deg"] = float(np.degrees(angle_between(np.array(r["g0_imu"]), R.T @ np.array([0, 0, -1.0]))))
            row["window_s"] = r["window_s"]
        rows.append(row)
        print(f"  init T = {t0:5.1f} s: {row['status']:>14s}  "
              + (f"v {row['v_err_pct']:.2f} %  g {row['g_err_deg']:.3f} deg  window {row['window_s']:.2f} s"
                 if "v_err_pct" in row else r.get("reason", "")[:90]), flush=True)
    out = work / f"{name}_traj.txt"
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c",
                        "import resource, sys; from visfm_gtsam.cli import main; rc = main(sys.argv[1:]); "
                        "print('RSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss + "
                        "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)",
                        "vio", str(folder), "--out", str(out), "--quiet", "--no-plots"],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    rss = next((int(x.split()[1]) for x in r.stdout.splitlines() if x.startswith("RSS_KB")), 0) / 1024
    res = {"scene": name, **{k: v for k, v in opts.items() if k != "texture"}, "duration_s": duration}
    ok = [x for x in rows if x["status"] == "ok"]
    res.update(init_windows=len(rows), init_ok=len(ok),
               init_ok_pct=100.0 * len(ok) / max(len(rows), 1),
               v_err_pct_median=float(np.median([x["v_err_pct"] for x in ok])) if ok else None,
               g_err_deg_median=float(np.median([x["g_err_deg"] for x in ok])) if ok else None)
    if r.returncode == 0:
        ate = {}
        for key, path in (("ate_final_m", out), ("ate_online_m", out.with_name(out.stem + "_online.txt"))):
            tum = read_tum(path)
            tt = tum.t - d.t0_abs
            m = (tt >= gt.t_start) & (tt <= gt.t_end)
            ate[key] = ate_rmse(tum.p_w[m], gt.at(tt[m]).p_w)
        res.update(ate, vio_wall_s=wall, real_time_factor=duration / wall, peak_rss_mb=rss)
        print(f"  vio: ATE final {ate['ate_final_m']:.3f} m, online {ate['ate_online_m']:.3f} m; "
              f"{wall:.1f} s wall = {duration / wall:.2f}x real time (images decoded included); "
              f"peak RSS {rss:.0f} MB", flush=True)
    else:
        res.update(vio_error=r.stderr.strip()[-300:])
        print(f"  vio failed: {res['vio_error']}", flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--scenes", default="flight,walking,head")
    ap.add_argument("--init-every", type=float, default=1.0)
    ap.add_argument("--work", default="runs/e2e")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    names = [s for s in args.scenes.split(",") if s]
    bad = [s for s in names if s not in SCENES]
    if bad:
        ap.error(f"--scenes: expected names from {list(SCENES)}, got {bad}")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    results = [run_scene(n, SCENES[n], args.duration, work, args.init_every, args.overwrite) for n in names]
    print("\n| scene | init ok | median v err % | median g err deg | ATE final m | ATE online m | x real time |"
          " peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        def f(k, fmt):
            return "-" if r.get(k) is None else format(r[k], fmt)
        print(f"| {r['scene']} | {r['init_ok']}/{r['init_windows']} | {f('v_err_pct_median', '.2f')} | "
              f"{f('g_err_deg_median', '.3f')} | {f('ate_final_m', '.3f')} | {f('ate_online_m', '.3f')} | "
              f"{f('real_time_factor', '.2f')} | {f('peak_rss_mb', '.0f')} |")
    print(json.dumps({"scenes": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
