"""The fixed-lag smoother against full iSAM2 on one recording: ATE table with ratios.

Every variant is one run of ``run_vio`` on the same recording with one set of ``--set``-style
overrides; full iSAM2 (``smoother.lag=null``) runs beside them.  ATE (RMSE, m, yaw + translation
alignment) of the online estimates and of the final (smoothed) trajectory, against ground truth when
there is one (the recording's own, or ``--truth FILE``: a TUM file "t tx ty tz ..." or an EuRoC
``data.csv`` with ns timestamps, both in the dataset's own clock), and always against the full-iSAM2
final trajectory (the proxy where ground truth is missing, e.g. the embedded V1_01).  Ratios are to
full iSAM2's ATE.  Per-keyframe update times (median, p95, ms, wall: they follow the machine's load)
and the mean window size (keyframes) come from the same runs.

    python scripts/smoother_accuracy.py                                   # embedded V1_01, default variants
    python scripts/smoother_accuracy.py --data /path/V1_02 --tracks groundtruth --cameras 0
    python scripts/smoother_accuracy.py --variant "lag 10 s=smoother.lag=10"
    python scripts/smoother_accuracy.py --truth V1_01_easy/mav0/state_groundtruth_estimate0/data.csv

Writes <out>/smoother_accuracy.csv and the resolved variants (JSON) next to it; prints the table.  An
existing CSV is printed instead unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.metrics import ate_rmse
from visfm_gtsam.recording import load_recording
from visfm_gtsam.vio.config import load_vio_config
from visfm_gtsam.vio.pipeline import run_vio

FULL = ("full iSAM2", ("smoother.lag=null",))
DEFAULT_VARIANTS = [("default", ()), ("lag 5 s, no live window", ("smoother.max_lag_factor=1",)),
                    ("lag 10 s", ("smoother.lag=10", "smoother.max_lag_factor=1")),
                    ("lag 15 s", ("smoother.lag=15", "smoother.max_lag_factor=1"))]


def read_truth(path):
    """(t (n,) s in the dataset's clock, p (n, 3)) from a TUM file or an EuRoC ground-truth csv (ns)."""
    text = Path(path).read_text().splitlines()
    rows = [ln.replace(",", " ").split() for ln in text if ln.strip() and not ln.lstrip().startswith("#")]
    a = np.array([[float(x) for x in r[:4]] for r in rows])
    t = a[:, 0] * (1e-9 if "," in text[-1] else 1.0)
    return t, a[:, 1:4]


def parse_variant(text: str):
    """'name=key=value,key=value' -> (name, (overrides...)); 'name=' is the default configuration."""
    name, _, rest = text.partition("=")
    return name.strip(), tuple(s.strip() for s in rest.split(",") if s.strip())


def run_one(rec, overrides):
    cfg = load_vio_config(None, list(overrides)).resolved(rec.imu_noise, imu=rec.imu)
    t0, c0 = time.perf_counter(), time.process_time()
    run = run_vio(rec.imu, rec.rig, rec.frames, cfg, prior_offset=rec.time_offset)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = np.array([e.t for e in run.estimates])
    online = np.array([e.p_w for e in run.estimates])
    final = run.smoothed.p_w if run.smoothed is not None else online
    upd = np.array([e.update_time for e in run.estimates if e.keyframe]) * 1e3
    return {"t": t, "online": online, "final": final, "update_ms": upd, "wall": wall, "cpu": cpu,
            "resets": run.stats.get("resets", 0), "keyframes": run.stats.get("keyframes", 0),
            "window": run.stats.get("window_keyframes", 0) / max(run.stats.get("keyframes", 0), 1)}


def ate_on(t, p, t_ref, p_ref):
    """ATE of positions p at times t against a reference sampled at t_ref (common times only)."""
    common, i, j = np.intersect1d(np.round(t, 6), np.round(t_ref, 6), return_indices=True)
    if common.size < 3:
        return float("nan")
    return ate_rmse(p[i], p_ref[j])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="recording (default: the embedded V1_01 file)")
    ap.add_argument("--tracks", default="auto")
    ap.add_argument("--cameras", default=None, help="camera indices, e.g. 0 for mono")
    ap.add_argument("--seed", type=int, default=0, help="noise of ground-truth tracks")
    ap.add_argument("--truth", default=None, help="ground truth: TUM file or EuRoC data.csv (dataset clock)")
    ap.add_argument("--variant", action="append", default=None,
                    help="'name=key=value,key=value' (repeatable); default: the default configuration")
    ap.add_argument("--set", action="append", default=[], help="override applied to every run, full iSAM2 too")
    ap.add_argument("--out", default="results/smoother_accuracy")
    ap.add_argument("--overwrite", action="store_true", help="run again when <out>/smoother_accuracy.csv exists")
    args = ap.parse_args()
    if (Path(args.out) / "smoother_accuracy.csv").exists() and not args.overwrite:
        print(f"{Path(args.out) / 'smoother_accuracy.csv'} exists (--overwrite to run again):")
        print((Path(args.out) / "smoother_accuracy.csv").read_text(), end="")
        return
    variants = [parse_variant(v) for v in args.variant] if args.variant else DEFAULT_VARIANTS
    cams = None if args.cameras is None else tuple(int(c) for c in args.cameras.split(","))
    rec = load_recording(args.data, tracks=args.tracks, cameras=cams, seed=args.seed)
    truth = read_truth(args.truth) if args.truth else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    runs = {}
    for name, ov in [FULL] + variants:
        r = run_one(rec, tuple(args.set) + tuple(ov))
        runs[name] = r
        print(f"# {name}: {r['wall']:.1f} s ({r['cpu']:.1f} s CPU), {r['keyframes']} keyframes, "
              f"mean window {r['window']:.1f} keyframes, "
              f"resets {r['resets']}", flush=True)
    ref = runs[FULL[0]]
    for name, ov in [FULL] + variants:
        r = runs[name]
        row = {"variant": name, "overrides": " ".join(ov) or "-",
               "proxy_final": ate_on(r["t"], r["final"], ref["t"], ref["final"]),
               "proxy_online": ate_on(r["t"], r["online"], ref["t"], ref["final"]),
               "update_ms_median": float(np.median(r["update_ms"])) if r["update_ms"].size else float("nan"),
               "update_ms_p95": float(np.percentile(r["update_ms"], 95)) if r["update_ms"].size else float("nan"),
               "resets": r["resets"], "wall_s": r["wall"], "cpu_s": r["cpu"]}
        if truth is not None:
            t_abs = r["t"] + rec.t0_abs
            ok = (t_abs >= truth[0][0]) & (t_abs <= truth[0][-1])
            p_true = np.column_stack([np.interp(t_abs[ok], truth[0], truth[1][:, i]) for i in range(3)])
        elif rec.truth is not None:
            ok = (r["t"] >= rec.truth.t_start) & (r["t"] <= rec.truth.t_end)
            p_true = rec.truth.at(r["t"][ok]).p_w
        if truth is not None or rec.truth is not None:
            row["gt_final"] = ate_rmse(r["final"][ok], p_true)
            row["gt_online"] = ate_rmse(r["online"][ok], p_true)
        rows.append(row)
    base = rows[0]
    for row in rows:
        for k in ("gt_final", "gt_online"):
            if k in row:
                row[k + "_ratio"] = row[k] / base[k]
    with open(out / "smoother_accuracy.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    (out / "variants.json").write_text(json.dumps({"data": args.data, "tracks": args.tracks, "cameras": cams,
                                                   "seed": args.seed, "set": args.set, "truth": args.truth,
                                                   "variants": [[n, list(o)] for n, o in [FULL] + variants]},
                                                  indent=1))
    gt = truth is not None or rec.truth is not None
    head = "| variant | " + ("final m (x iSAM2) | online m (x iSAM2) | " if gt else "") + \
        "final vs iSAM2 final m | online vs iSAM2 final m | update ms median / p95 | resets |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for row in rows:
        cells = [row["variant"]]
        if gt:
            cells += [f"{row['gt_final']:.4f} ({row['gt_final_ratio']:.2f})",
                      f"{row['gt_online']:.4f} ({row['gt_online_ratio']:.2f})"]
        cells += [f"{row['proxy_final']:.4f}", f"{row['proxy_online']:.4f}",
                  f"{row['update_ms_median']:.1f} / {row['update_ms_p95']:.1f}", str(row["resets"])]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
