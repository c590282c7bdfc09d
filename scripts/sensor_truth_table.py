#!/usr/bin/env python
"""Sensor truth: ``visfm init`` and ``visfm vio`` on IMU variants of one rendered folder.

Users' sensors are not EuRoC's: unsynchronised clocks and consumer-grade IMUs.  This recipe

1. renders (or reuses) ``WORKDIR/source``: ``--duration`` s of ``--motion``, half-resolution
   EuRoC-like stereo (``--scale``), 200 Hz IMU with EuRoC-like noise and biases, ``--seed``;
2. makes its IMU variants (:func:`visfm_gtsam.sim.variants.imu_variant`; same images, same noise
   draws, the IMU re-sampled) under ``WORKDIR/<variant>``, see :data:`VARIANTS`;
3. per variant, initialises at T = ``--t0-step``, 2 ``--t0-step``, ..., ``--t0-max`` s with
   :func:`visfm_gtsam.cli.init.init_at` (what ``visfm init DST --t0 T --json`` runs, without a
   process per window) and compares with the ground truth (IMU clock): the time offset against
   the variant's, the velocity and the gravity direction in the IMU frame at the window's t0, and
   the errors over LM's own stds (``tilt_std_deg``, ``velocity_std``);
4. runs ``visfm vio`` on each variant (:func:`visfm_gtsam.cli.vio.run_vio_command`) and measures
   the ATE of the final and online trajectories against the ground truth;
5. writes ``<name>_windows.csv`` (one row per window), ``<name>.png`` (time-offset error per window)
   and ``<name>.json`` (settings and summary) in WORKDIR (``--name``, default ``sensor_truth``; the
   VIO trajectories under ``<name>_vio/``), prints one table and, as its last line, the summary JSON.

Columns: init ok % (status "ok"); td<=2ms % (share of all windows whose reported time_offset is
within 2 ms of the truth); median time-offset error ms; median velocity error % of the speed;
median gravity error deg; median |e|/std for the tilt (gravity error / tilt_std_deg) and the
velocity (|v0 - v0_true| / velocity_std), over ok windows; the offset VIO applied, ms; ATE m.

    python scripts/sensor_truth_table.py [--workdir runs/sensor_truth] [--duration 20] [--t0-max 16]
        [--t0-step 2] [--motion walking] [--seed 3] [--scale 0.5] [--set init.acc_bias=true] [--no-vio]
        [--name sensor_truth] [--overwrite]

``--set`` (repeatable) changes the configuration tree of both commands, as on their command lines.
The rendered source and the variants are reused unless ``--overwrite`` (a variant is remade when
its parameters differ).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.errors import InputError
from visfm_gtsam.io.euroc import read_euroc
from visfm_gtsam.io.tum import read_tum
from visfm_gtsam.metrics import ate_rmse, gravity_error_deg, velocity_error
from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence
from visfm_gtsam.sim.variants import imu_variant, read_variant

#: name -> imu_variant options (the source's seed: every variant shares its noise draws).
VARIANTS = {
    "sync": dict(),
    "+15ms": dict(time_offset=0.015),
    "consumer10x": dict(noise_scale=10.0),
    "consumer10x_euroc_stated": dict(noise_scale=10.0, state_noise=False),
    "+5ms": dict(time_offset=0.005),
}
TD_TOL_S = 0.002


def source_folder(work: Path, args) -> tuple[Path, bool]:
    """The rendered source (rendered now when missing or with --overwrite); (folder, rendered now)."""
    folder = work / "source"
    info = folder / "sequence.json"
    want = dict(motion=args.motion, duration=float(args.duration), seed=int(args.seed))
    if not args.overwrite and info.is_file():
        have = json.loads(info.read_text())
        if all(have.get(k) == v for k, v in want.items()):
            return folder, False
    t = time.perf_counter()
    render_sequence(folder, motion=args.motion, duration=args.duration, seed=args.seed,
                    rig=euroc_like_rig(scale=args.scale), tracks=False, overwrite=True)
    print(f"source: rendered {args.duration:g} s of {args.motion} in {time.perf_counter() - t:.0f} s", flush=True)
    return folder, True


def variant_folder(src: Path, work: Path, name: str, opts: dict, remake: bool) -> Path:
    """``WORKDIR/name``, made unless it exists with the same parameters."""
    folder = work / name
    if not remake and (folder / "variant.json").is_file():
        v = read_variant(folder)
        same = (v.source == str(src.resolve()) and v.time_offset == opts.get("time_offset", 0.0)
                and v.noise_scale == opts.get("noise_scale", 1.0) and v.state_noise == opts.get("state_noise", True))
        if same:
            return folder
    return imu_variant(src, folder, overwrite=True, **opts)


def init_row(folder: Path, gt, t0: float, truth: float, config) -> dict:
    """One ``visfm init --t0 t0 --json`` against the ground truth."""
    from visfm_gtsam.cli.init import init_at

    row = {"t0_request": t0, "status": "error", "time_offset": None, "td_err_ms": None}
    try:
        r = init_at(folder, t0, config=config)
    except InputError as exc:
        row["reason"] = str(exc)
        return row
    row.update(status=r["status"], t0=r["t0"], time_offset=r["time_offset"],
               td_err_ms=1e3 * (r["time_offset"] - truth), td_std_ms=1e3 * r["time_offset_std"]
               if r["time_offset_std"] is not None else None, td_source=r["time_offset_source"],
               frames=r["frames"], window_s=r["window_s"], tilt_std_deg=r["tilt_std_deg"],
               velocity_std=r["velocity_std"], imu_noise_source=r["imu_noise_source"], reason=r["reason"])
    if r["status"] == "ok":
        s = gt.at(np.array([r["t0"]]))
        R = s.R_w[0]
        v_true = R.T @ s.v_w[0]
        v = np.array(r["v0_imu"])
        row.update(v_err_pct=100.0 * velocity_error(v, v_true), v_err_mps=float(np.linalg.norm(v - v_true)),
                   g_err_deg=gravity_error_deg(np.array(r["g0_imu"]), R.T @ np.array([0.0, 0.0, -9.81])))
        if row["tilt_std_deg"]:
            row["tilt_nees"] = row["g_err_deg"] / row["tilt_std_deg"]
        if row["velocity_std"]:
            row["vel_nees"] = row["v_err_mps"] / row["velocity_std"]
    return row


def run_vio(folder: Path, out_dir: Path, name: str, overrides) -> dict:
    """``visfm vio`` on the folder: the offset it applied and the ATE of its final and online trajectories."""
    from visfm_gtsam.cli.vio import run_vio_command

    out = out_dir / f"{name}.txt"
    lines = []
    t = time.perf_counter()
    rc = run_vio_command(folder, out=out, overrides=overrides, plots=False, progress=False, print_fn=lines.append)
    res = {"vio_rc": rc, "vio_wall_s": time.perf_counter() - t}
    m = next((re.search(r"time offset: ([+-]\d+\.\d+) ms", x) for x in lines if "time offset:" in x), None)
    res["vio_offset_ms"] = float(m.group(1)) if m else None
    d = read_euroc(folder)
    gt = d.ground_truth
    for key, path in (("ate_final_m", out), ("ate_online_m", out.with_name(out.stem + "_online.txt"))):
        if path.is_file():
            tum = read_tum(path)
            tt = tum.t - d.t0_abs
            ok = (tt >= gt.t_start) & (tt <= gt.t_end)
            res[key] = ate_rmse(tum.p_w[ok], gt.at(tt[ok]).p_w) if ok.sum() > 2 else None
    return res


def _median(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.median(vals)) if vals else None


def summarise(name: str, truth: float, rows: list, vio: dict) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    within = [r for r in rows if r["time_offset"] is not None and abs(r["td_err_ms"]) <= 1e3 * TD_TOL_S]
    return {"variant": name, "time_offset_truth_ms": 1e3 * truth, "windows": len(rows),
            "init_ok_pct": 100.0 * len(ok) / max(len(rows), 1),
            "td_within_2ms_pct": 100.0 * len(within) / max(len(rows), 1),
            "td_err_median_ms": _median(rows, "td_err_ms"),
            "v_err_median_pct": _median(ok, "v_err_pct"), "g_err_median_deg": _median(ok, "g_err_deg"),
            "tilt_nees_median": _median(ok, "tilt_nees"), "vel_nees_median": _median(ok, "vel_nees"), **vio}


def plot(rows_by: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, rows in rows_by.items():
        pts = [(r["t0_request"], r["td_err_ms"]) for r in rows if r["td_err_ms"] is not None]
        if pts:
            ax.plot(*zip(*pts), "o-", ms=3, lw=1, label=name)
    ax.axhspan(-1e3 * TD_TOL_S, 1e3 * TD_TOL_S, color="0.9")
    ax.set_xlabel("window start T [s]")
    ax.set_ylabel("time offset - truth [ms]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", default="runs/sensor_truth")
    ap.add_argument("--duration", type=float, default=20.0, help="rendered seconds (default 20)")
    ap.add_argument("--t0-max", type=float, default=16.0, help="last window start, s (default 16)")
    ap.add_argument("--t0-step", type=float, default=2.0, help="window starts every S s from S (default 2)")
    ap.add_argument("--motion", default="walking", choices=("walking", "flight", "running", "head"))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--scale", type=float, default=0.5, help="image scale of the EuRoC-like rig (default 0.5)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="configuration override for init and vio, e.g. init.acc_bias=true (repeatable)")
    ap.add_argument("--no-vio", action="store_true", help="skip visfm vio")
    ap.add_argument("--name", default="sensor_truth", help="stem of the output files in WORKDIR")
    ap.add_argument("--overwrite", action="store_true", help="render and make the variants again")
    args = ap.parse_args(argv)
    if args.t0_step <= 0 or args.t0_max < args.t0_step:
        ap.error("--t0-step: expected a positive step not above --t0-max")
    from visfm_gtsam.vio.config import load_vio_config

    try:
        config = load_vio_config(None, args.set)
    except InputError as exc:
        ap.error(str(exc))
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    src, rendered = source_folder(work, args)
    t0s = [float(x) for x in np.arange(args.t0_step, args.t0_max + 1e-9, args.t0_step)]
    rows_by, summary = {}, []
    for name, opts in VARIANTS.items():
        folder = variant_folder(src, work, name, opts, remake=rendered or args.overwrite)
        truth = read_variant(folder).time_offset
        gt = read_euroc(folder).ground_truth
        t = time.perf_counter()
        rows = []
        for t0 in t0s:
            row = init_row(folder, gt, t0, truth, config)
            rows.append(row)
            print(f"{name:>26s} T = {t0:5.1f} s: {row['status']:>8s}  td {_fmt(row.get('time_offset'), 1e3, '+.2f')}"
                  f" ms (err {_fmt(row.get('td_err_ms'), 1, '+.2f')})  v {_fmt(row.get('v_err_pct'), 1, '.2f')} %"
                  f"  g {_fmt(row.get('g_err_deg'), 1, '.3f')} deg", flush=True)
        print(f"{name:>26s} init: {time.perf_counter() - t:.0f} s for {len(t0s)} windows", flush=True)
        vio = {} if args.no_vio else run_vio(folder, work / f"{args.name}_vio", name, args.set)
        if vio:
            print(f"{name:>26s} vio: offset {_fmt(vio.get('vio_offset_ms'), 1, '+.2f')} ms, ATE final "
                  f"{_fmt(vio.get('ate_final_m'), 1, '.4f')} m, online {_fmt(vio.get('ate_online_m'), 1, '.4f')} m "
                  f"({vio['vio_wall_s']:.0f} s)", flush=True)
        rows_by[name] = rows
        summary.append(summarise(name, truth, rows, vio))
    keys = sorted({k for rows in rows_by.values() for r in rows for k in r})
    with open(work / f"{args.name}_windows.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["variant"] + keys)
        w.writeheader()
        for name, rows in rows_by.items():
            for r in rows:
                w.writerow({"variant": name, **r})
    plot(rows_by, work / f"{args.name}.png")
    result = {"settings": {"duration": args.duration, "motion": args.motion, "seed": args.seed, "scale": args.scale,
                           "t0": t0s, "set": args.set, "variants": VARIANTS}, "summary": summary}
    (work / f"{args.name}.json").write_text(json.dumps(result, indent=1) + "\n")
    print("\n| variant | truth ms | init ok % | td<=2ms % | td err ms | v err % | g err deg | tilt e/std | "
          "vel e/std | VIO offset ms | ATE final m | ATE online m |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        print(f"| {s['variant']} | {s['time_offset_truth_ms']:+.0f} | {s['init_ok_pct']:.0f} | "
              f"{s['td_within_2ms_pct']:.0f} | {_fmt(s['td_err_median_ms'], 1, '+.2f')} | "
              f"{_fmt(s['v_err_median_pct'], 1, '.2f')} | {_fmt(s['g_err_median_deg'], 1, '.3f')} | "
              f"{_fmt(s['tilt_nees_median'], 1, '.2f')} | {_fmt(s['vel_nees_median'], 1, '.2f')} | "
              f"{_fmt(s.get('vio_offset_ms'), 1, '+.2f')} | {_fmt(s.get('ate_final_m'), 1, '.4f')} | "
              f"{_fmt(s.get('ate_online_m'), 1, '.4f')} |")
    print(json.dumps({"summary": summary}))
    return 0


def _fmt(x, scale, spec) -> str:
    return "-" if x is None else format(x * scale, spec)


if __name__ == "__main__":
    sys.exit(main())
