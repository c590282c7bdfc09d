#!/usr/bin/env python
"""Damaged recordings and the cost of ``visfm init``, measured on one rendered 20 s stereo folder.

1. Renders (or reuses) ``WORKDIR/clean``: ``--duration`` s of ``--motion`` through an EuRoC-like
   stereo rig at ``--scale`` (1.0: 752 x 480), 200 Hz IMU with EuRoC-like noise and biases.
2. Copies it to ``WORKDIR/damaged`` with ``--damage`` (default 1 %) of its image files damaged:
   drawn with ``--seed`` over every camera and frame, half truncated to a third of their bytes,
   half deleted (still listed in ``data.csv``).
3. ``visfm vio`` on both (the whole command, in a process of its own): exit code, frames skipped,
   wall time, the ATE of the final and online trajectories against the ground truth and the
   damaged / clean ratio (acceptance: <= 1.2).
4. ``visfm init CLEAN --t0 T --json`` for T = ``--t0`` values, each a process of its own, after
   ``visfm warmup`` and one warm-up run (numba's cache and the OS file cache warm): wall time of the
   whole command (acceptance: <= 3 s) and CPU time (user + system, which a loaded machine does not
   inflate as much; the 1-minute load average is printed beside it), against the same window
   initialised on the recording tracked from its first frame (``load_recording`` of the whole
   folder, the behaviour before ``visfm init`` tracked only what its windows use): the answer's
   difference and each one's error against the truth.

Prints one table per part and, as its last line, a JSON summary; writes ``WORKDIR/messy.json``.

    python scripts/messy_recording_table.py [--workdir runs/messy] [--duration 20] [--scale 1.0]
        [--damage 0.01] [--t0 2,6,10,14] [--seed 5] [--overwrite]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.tum import read_tum
from visfm_gtsam.metrics import ate_rmse, gravity_error_deg, velocity_error
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence


def clean_folder(work: Path, args) -> Path:
    folder = work / "clean"
    want = dict(motion=args.motion, duration=float(args.duration), seed=int(args.render_seed))
    info = folder / "sequence.json"
    if not args.overwrite and info.is_file():
        have = json.loads(info.read_text())
        if all(have.get(k) == v for k, v in want.items()):
            return folder
    t = time.perf_counter()
    render_sequence(folder, motion=args.motion, duration=args.duration, seed=args.render_seed,
                    rig=euroc_like_rig(scale=args.scale), tracks=False, overwrite=True)
    print(f"clean: rendered {args.duration:g} s of {args.motion} in {time.perf_counter() - t:.0f} s", flush=True)
    return folder


def damaged_copy(src: Path, dst: Path, share: float, rng: np.random.Generator) -> list:
    """``dst`` = ``src`` with ``share`` of its image files damaged; returns (camera, file, kind) per file."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    files = []
    mav0 = dst / "mav0" if (dst / "mav0").is_dir() else dst
    for cam in sorted(p for p in mav0.iterdir() if p.name.startswith("cam") and (p / "data.csv").is_file()):
        with open(cam / "data.csv") as f:
            names = [row[1].strip() for row in csv.reader(f) if row and not row[0].startswith("#")]
        files.extend((cam.name, n) for n in names)
    n = max(1, int(round(share * len(files))))
    picked = sorted(rng.choice(len(files), size=n, replace=False))
    done = []
    for k, i in enumerate(picked):
        cam, name = files[i]
        path = mav0 / cam / "data" / name
        if k % 2 == 0:
            data = path.read_bytes()
            path.write_bytes(data[:len(data) // 3])
            done.append((cam, name, "truncated"))
        else:
            path.unlink()
            done.append((cam, name, "missing"))
    return done


def ate(folder: Path, traj: Path) -> float | None:
    if not traj.is_file():
        return None
    d = read_euroc(folder)
    gt = d.ground_truth
    tum = read_tum(traj)
    tt = tum.t - d.t0_abs
    ok = (tt >= gt.t_start) & (tt <= gt.t_end)
    return float(ate_rmse(tum.p_w[ok], gt.at(tt[ok]).p_w)) if ok.sum() > 2 else None


def run_vio(folder: Path, out: Path) -> dict:
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "visfm_gtsam.cli", "vio", str(folder), "--out", str(out), "--no-plots"],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    skipped = [ln for ln in p.stdout.splitlines() if "skipped" in ln]
    return {"rc": p.returncode, "wall_s": wall, "ate_final_m": ate(folder, out),
            "ate_online_m": ate(folder, out.with_name(out.stem + "_online.txt")), "skipped_lines": skipped,
            "stderr_tail": p.stderr.strip().splitlines()[-1:] if p.returncode else []}


def init_cmd(folder: Path, t0: float) -> tuple[dict, float, float]:
    """(JSON answer, wall time s, CPU time s of the child: user + system) of one ``visfm init``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "visfm_gtsam.cli", "init", str(folder), "--t0", str(t0), "--json"],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if p.returncode:
        raise SystemExit(f"visfm init --t0 {t0} failed: {p.stderr.strip()}")
    return json.loads(p.stdout.strip().splitlines()[-1]), wall, cpu


def errors(r: dict, gt) -> dict:
    if r["status"] != "ok":
        return {"v_err_pct": None, "g_err_deg": None}
    s = gt.at(np.array([r["t0"]]))
    R = s.R_w[0]
    v_true = R.T @ s.v_w[0]
    return {"v_err_pct": 100.0 * velocity_error(np.array(r["v0_imu"]), v_true),
            "g_err_deg": gravity_error_deg(np.array(r["g0_imu"]), R.T @ np.array([0.0, 0.0, -9.81]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workdir", default="runs/messy")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--motion", default="walking")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--render-seed", type=int, default=3)
    ap.add_argument("--damage", type=float, default=0.01, help="share of image files damaged")
    ap.add_argument("--seed", type=int, default=5, help="seed of the damaged files' draw")
    ap.add_argument("--t0", default="2,6,10,14")
    ap.add_argument("--skip-vio", action="store_true")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    clean = clean_folder(work, args)
    summary = {"settings": {k: v for k, v in vars(args).items()}}

    if not args.skip_vio:
        damaged = work / "damaged"
        files = damaged_copy(clean, damaged, args.damage, np.random.default_rng(args.seed))
        res = {"clean": run_vio(clean, work / "vio_clean.txt"), "damaged": run_vio(damaged, work / "vio_damaged.txt")}
        res["damaged_files"] = files
        c, d = res["clean"], res["damaged"]
        for k in ("ate_final_m", "ate_online_m"):
            res[k.replace("_m", "_ratio")] = (d[k] / c[k]) if c[k] and d[k] else None
        summary["vio"] = res
        print(f"\nvisfm vio, {len(files)} damaged image files ({args.damage:.0%}: "
              f"{sum(f[2] == 'truncated' for f in files)} truncated, {sum(f[2] == 'missing' for f in files)} missing)")
        print("| folder | exit | ATE final m | ATE online m | wall s |\n|---|---|---|---|---|")
        for name in ("clean", "damaged"):
            r = res[name]
            print(f"| {name} | {r['rc']} | {r['ate_final_m']:.4f} | {r['ate_online_m']:.4f} | {r['wall_s']:.1f} |"
                  if r["ate_final_m"] is not None else f"| {name} | {r['rc']} | - | - | {r['wall_s']:.1f} |")
        print(f"damaged / clean: final {res['ate_final_ratio']:.3f}, online {res['ate_online_ratio']:.3f}"
              if res["ate_final_ratio"] else "damaged / clean: -")
        for ln in d["skipped_lines"]:
            print("  " + ln.strip())

    from visfm_gtsam.cli.init import init_at
    from visfm_gtsam.recording import load_recording

    gt = read_euroc(clean).ground_truth
    t0s = [float(x) for x in args.t0.split(",")]
    # warm: the compiled kernels in numba's cache (``visfm warmup``), then one run for the file cache
    subprocess.run([sys.executable, "-m", "visfm_gtsam.cli", "warmup"], check=True, capture_output=True)
    init_cmd(clean, t0s[0])
    full = load_recording(clean)  # tracked from the first frame: the behaviour before
    rows = []
    for T in t0s:
        load = os.getloadavg()[0]
        r, wall, cpu = init_cmd(clean, T)
        ref = init_at(None, T, recording=full)
        e, e_ref = errors(r, gt), errors(ref, gt)
        diff_v = float(np.linalg.norm(np.subtract(r["v0_imu"], ref["v0_imu"])))
        diff_g = gravity_error_deg(np.array(r["g0_imu"]), np.array(ref["g0_imu"]))
        rows.append({"t0": T, "wall_s": wall, "cpu_s": cpu, "load_avg_1min": load, "status": r["status"],
                     "ref_status": ref["status"],
                     "frames": r["frames"], "ref_frames": ref["frames"], "diff_v_mps": diff_v, "diff_g_deg": diff_g,
                     **e, **{f"ref_{k}": v for k, v in e_ref.items()}})
    summary["init"] = rows
    print("\nvisfm init CLEAN --t0 T --json (whole command, warm cache) against the window on the recording "
          "tracked from its first frame")
    print("| T s | wall s | CPU s | load | status (ref) | frames (ref) | v err % (ref) | g err deg (ref) | |dv| m/s "
          "| dg deg |")
    print("|---|---|---|---|---|---|---|---|---|---|")

    def f(x, spec):
        return "-" if x is None else format(x, spec)

    for r in rows:
        print(f"| {r['t0']:g} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['load_avg_1min']:.1f} | "
              f"{r['status']} ({r['ref_status']}) | {r['frames']} "
              f"({r['ref_frames']}) | {f(r['v_err_pct'], '.2f')} ({f(r['ref_v_err_pct'], '.2f')}) | "
              f"{f(r['g_err_deg'], '.3f')} ({f(r['ref_g_err_deg'], '.3f')}) | {r['diff_v_mps']:.4f} | "
              f"{r['diff_g_deg']:.3f} |")
    walls = [r["wall_s"] for r in rows]
    summary["init_wall_s_max"] = max(walls)
    summary["machine"] = {"cpus": os.cpu_count()}
    (work / "messy.json").write_text(json.dumps(summary, indent=1, default=str))
    print(json.dumps({"ate_final_ratio": summary.get("vio", {}).get("ate_final_ratio"),
                      "ate_online_ratio": summary.get("vio", {}).get("ate_online_ratio"),
                      "init_wall_s": walls, "init_cpu_s": [r["cpu_s"] for r in rows]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
