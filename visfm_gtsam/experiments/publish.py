"""Collect finished run folders into the documentation and derive the headline numbers.

:func:`publish` copies, per run folder ``runs/<label>``, the PNG figure, the
summary CSVs and meta.json into ``docs/figures`` and ``docs/results`` (small
files; the per-row ``results.csv`` stays in the run folder).
:func:`headline_markdown` turns the same summaries into the tables quoted in
the README: p2o / o2o mean-error ratios at one sigma_u, their range over the
integration times, the timing medians and ratios, and each run's wall time.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from .tables import read_csv

__all__ = ["publish", "headline_markdown", "DEFAULT_RUNS"]

#: run folder label -> what it is (the README's order)
DEFAULT_RUNS = {
    "noise_sweep": "Fig. 2, rolling shutter (default)",
    "integration_time": "Fig. 3, rolling shutter (default)",
    "noise_sweep_bias": "Fig. 2 with accelerometer bias, 9x9 solvers",
    "integration_time_bias": "Fig. 3 with accelerometer bias, 9x9 solvers",
    "noise_sweep_global_shutter": "Fig. 2, global shutter (rig.row_time=0)",
    "noise_sweep_bias_no_gyro_noise": "Fig. 2 with accelerometer bias, 9x9 solvers, no gyroscope noise",
    "timing": "Table II timing",
    "lm_iterations": "Fig. 4, LM from the p2o / o2o seed (Gaussian noise model)",
    "lm_iterations_cauchy": "Fig. 4 with the Cauchy loss (lm.cauchy_k=2)",
}


def _meta(folder: Path) -> dict:
    return json.loads((folder / "meta.json").read_text())


def publish(runs: Path, dest: Path, labels=None) -> list[Path]:
    """Copy figures and summaries of the finished runs under ``runs`` to ``dest``/{figures,results}."""
    runs, dest = Path(runs), Path(dest)
    (dest / "figures").mkdir(parents=True, exist_ok=True)
    (dest / "results").mkdir(parents=True, exist_ok=True)
    out = []
    for label in labels or DEFAULT_RUNS:
        folder = runs / label
        if not (folder / "meta.json").is_file():
            continue
        for png in sorted(folder.glob("*.png")):
            target = dest / "figures" / (f"{label}.png" if png.stem != label else png.name)
            shutil.copyfile(png, target)
            out.append(target)
        for name, suffix in (("summary.csv", "summary"), ("summary_ratios.csv", "ratios"),
                             ("summary_iterations.csv", "iterations"), ("meta.json", "meta")):
            src = folder / name
            if src.is_file():
                target = dest / "results" / f"{label}_{suffix}{src.suffix}"
                shutil.copyfile(src, target)
                out.append(target)
    return out


def _f(x: str | float, nd: int = 2) -> str:
    v = float(x)
    return "n/a" if not math.isfinite(v) else f"{v:.{nd}f}"


def _accuracy_rows(folder: Path, sigma: float) -> list[str]:
    ratios = [r for r in read_csv(folder / "summary_ratios.csv") if math.isclose(float(r["sigma_px"]), sigma)]
    summ = [r for r in read_csv(folder / "summary.csv") if math.isclose(float(r["sigma_px"]), sigma)]
    lines = []
    for r in ratios:
        c = r["gravity_constraint"]
        mean = {s["solver"]: s for s in summ if s["gravity_constraint"] == c}
        p, o = mean["p2o"], mean["o2o"]
        cells = [f"{_f(r['v_err_pct_ratio'])} ({_f(p['v_err_pct_mean'])} / {_f(o['v_err_pct_mean'])} %)",
                 f"{_f(r['g_err_deg_ratio'])} ({_f(p['g_err_deg_mean'], 3)} / {_f(o['g_err_deg_mean'], 3)} deg)",
                 f"{_f(r['p_err_pct_ratio'])} ({_f(p['p_err_pct_mean'])} / {_f(o['p_err_pct_mean'])} %)"]
        cells.append(f"{float(p['speed_err_pct_mean']):+.2f} / {float(o['speed_err_pct_mean']):+.2f} %")
        if r["acc_bias"] == "True":
            cells.append(f"{_f(r['bias_err_ratio'])} ({_f(p['bias_err_mean'], 4)} / {_f(o['bias_err_mean'], 4)} m/s^2)")
        else:
            cells.append("-")
        lines.append(f"| {'on' if c == 'True' else 'off'} | " + " | ".join(cells) + " |")
    return lines


def _range_rows(folder: Path) -> list[str]:
    ratios = read_csv(folder / "summary_ratios.csv")
    lines = []
    for c in ("True", "False"):
        sel = [r for r in ratios if r["gravity_constraint"] == c]
        if not sel:
            continue
        cells = []
        for m in ("v_err_pct", "g_err_deg", "p_err_pct"):
            v = [float(r[f"{m}_ratio"]) for r in sel]
            cells.append(f"{min(v):.2f} - {max(v):.2f}")
        t = [float(r["integration_time"]) for r in sel]
        lines.append(f"| {'on' if c == 'True' else 'off'} | {min(t):.2f} - {max(t):.2f} s | "
                     + " | ".join(cells) + " |")
    return lines


def headline_markdown(runs: Path, sigma: float = 0.3, labels=None) -> str:
    """Markdown tables of the headline numbers from the run folders under ``runs``."""
    runs = Path(runs)
    labels = labels or DEFAULT_RUNS
    out = []
    acc = [l for l in labels if (runs / l / "summary_ratios.csv").is_file()
           and _meta(runs / l)["experiment"].startswith("noise_sweep")]
    if acc:
        out += [f"p2o / o2o ratio of the mean errors at sigma_u = {sigma:g} px (p2o / o2o means in brackets; "
                "< 1: p2o better):", ""]
        for l in acc:
            out += [f"*{labels[l]}* (`runs/{l}`)", "",
                    "| abs(g0) constraint | velocity | gravity direction | points | signed speed error p2o / o2o "
                    "| acc. bias |",
                    "|---|---|---|---|---|---|", *_accuracy_rows(runs / l, sigma), ""]
    rng = [l for l in labels if (runs / l / "summary_ratios.csv").is_file()
           and _meta(runs / l)["experiment"].startswith("integration_time")]
    if rng:
        out += ["Range of the p2o / o2o ratio of the mean errors over the integration times (sigma_u = 0.3 px):", ""]
        for l in rng:
            out += [f"*{labels[l]}* (`runs/{l}`)", "",
                    "| abs(g0) constraint | integration time | velocity | gravity direction | points |",
                    "|---|---|---|---|---|", *_range_rows(runs / l), ""]
    if "timing" in labels and (runs / "timing" / "summary.csv").is_file():
        out += ["Closed-form time per window, median over windows (ms; o2o / solver in the last columns):", "",
                "| frames | observations | solver | total | IMU integration | build | solve | gates | build + solve "
                "| o2o / solver (total) | o2o / solver (build + solve) |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in read_csv(runs / "timing" / "summary.csv"):
            out.append(f"| {r['n_frames']} | {float(r['n_obs_median']):.0f} | {r['solver']} | "
                       f"{_f(r['t_total_ms_median'], 3)} | {_f(r['t_integrate_ms_median'], 3)} | "
                       f"{_f(r['t_build_ms_median'], 3)} | {_f(r['t_solve_ms_median'], 3)} | "
                       f"{_f(r.get('t_gates_ms_median', 'nan'), 3)} | {_f(r['t_build_solve_ms_median'], 3)} | "
                       f"{_f(r['o2o_over_total_median'])} | "
                       f"{_f(r['o2o_over_build_solve_median'])} |")
        out.append("")
    lm = [l for l in labels if (runs / l / "summary_iterations.csv").is_file()]
    for l in lm:
        out += [f"LM iterations, *{labels[l]}* (`runs/{l}`): iterations until the mean error reaches the p2o "
                "closed-form error (0 = already there) / the variant's floor (within 1 %); median iterations to "
                "convergence; median ms per iteration:", "",
                "| seed | gyro bias | velocity: to p2o CF / to floor | gravity | points | floor v % / g deg / p % "
                "| iterations | ms / iteration |", "|---|---|---|---|---|---|---|---|"]
        for r in read_csv(runs / l / "summary_iterations.csv"):
            est = str(r["gyro_bias_estimated"]) == "True"
            out.append(f"| {r['solver']} | {'estimated' if est else 'held'} | "
                       f"{r['v_err_pct_to_p2o_closed_form']} / {r['v_err_pct_to_floor']} | "
                       f"{r['g_err_deg_to_p2o_closed_form']} / {r['g_err_deg_to_floor']} | "
                       f"{r['p_err_pct_to_p2o_closed_form']} / {r['p_err_pct_to_floor']} | "
                       f"{_f(r['v_err_pct_floor'], 3)} / {_f(r['g_err_deg_floor'], 3)} / "
                       f"{_f(r['p_err_pct_floor'], 3)} | "
                       f"{_f(r['median_iterations'], 0)} | {_f(r['ms_per_iteration'], 2)} |")
        out.append("")
    done = [l for l in labels if (runs / l / "meta.json").is_file()]
    if done:
        out += ["Run times (meta.json):", "",
                "| run | tasks | rows | wall time | jobs | load average at start / end (1 min) |",
                "|---|---|---|---|---|---|"]
        for l in done:
            m = _meta(runs / l)
            runs_with_work = [h for h in [*m.get("history", []), m] if h.get("tasks_computed")]
            if not runs_with_work:
                out.append(f"| `{l}` | {m['tasks']} | {m['rows']} | (nothing computed) | - | - |")
                continue
            c = runs_with_work[-1]
            ls = (c.get("loadavg_start") or [float("nan")])[0]
            le = (c.get("loadavg_end") or [float("nan")])[0]
            part = "" if c["tasks_computed"] == m["tasks"] else f" ({c['tasks_computed']} tasks)"
            out.append(f"| `{l}` | {m['tasks']} | {m['rows']} | {c['wall_time_s'] / 60:.1f} min{part} | "
                       f"{c['jobs']} | {ls:.2f} / {le:.2f} |")
        out.append("")
    return "\n".join(out)
