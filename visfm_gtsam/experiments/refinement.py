"""Fig. 4 of the paper: errors per Levenberg-Marquardt iteration, from the p2o and the o2o seed.

1. Windows as in Fig. 2 (5 stereo frames, N_f = 3, sigma_u = 0.3 px, the
   rolling-shutter rig and noisy IMU of :mod:`.scene`), ``windows.realisations``
   noise realisations per window (same seeding as the other experiments).
2. Each realisation is solved by p2o and o2o (``NO_GATES``); each solution
   seeds :func:`visfm_gtsam.graph.refine` with the gyroscope bias held at the
   seed's (zero) value or estimated in the graph (the paper's dashed lines);
   the accelerometer bias is held (the paper's refiner models only b_g).  The
   noise model is Gaussian by default (the paper's synthetic refiner; the
   Cauchy loss is ``--set lm.cauchy_k=2``) with sigma = ``noise.sigma_px``.
   LM tolerances 1e-9 (the paper lets it terminate) and at most
   ``lm.max_iterations``; iteration 0 is the closed form.
3. Rows: one per realisation x seed x mode x iteration, the errors of the
   state after that iteration (padded with the final state after convergence,
   ``padded`` true), the total graph error and the elapsed optimiser time.
4. Report: ``summary.csv`` (mean errors per iteration, seed and mode),
   ``summary_iterations.csv`` (per seed and mode: iterations to reach the
   p2o closed-form accuracy -- the mean error of p2o at iteration 0 -- and to
   reach the floor -- within ``lm.floor_margin`` of that variant's final mean
   error --, median LM iterations to convergence, milliseconds per iteration),
   and the three-panel PNG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import ConfigError
from .accuracy import PixelNoise, SolverName, WindowsConfig, _ensure_warm, describe_windows
from .scene import ImuConfig, RigConfig, SequenceConfig, build_sequence, realisation_seed, simulate, window_ids

__all__ = ["LmSettings", "LmIterationsConfig", "LmTask", "LM_COLUMNS", "lm_tasks", "execute_lm", "summarise_lm",
           "report_lm", "describe_windows"]


@dataclass(frozen=True)
class LmSettings:
    """LM of the experiment.

    seeds: closed forms that seed it; gyro_bias: hold (false) and/or estimate
    (true) the gyroscope bias in the graph; cauchy_k: Cauchy scale in sigmas
    (null = Gaussian); max_iterations; tolerance: relative and absolute error
    tolerance; floor_margin: relative margin that counts as "at the floor".
    """

    seeds: tuple[SolverName, ...] = (SolverName.P2O, SolverName.O2O)
    gyro_bias: tuple[bool, ...] = (False, True)
    cauchy_k: float | None = None
    max_iterations: int = 20
    tolerance: float = 1e-9
    floor_margin: float = 0.01

    def __post_init__(self):
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError("lm.seeds", "a non-empty list of distinct solvers (p2o, o2o)", repr(self.seeds))
        if not self.gyro_bias or len(set(self.gyro_bias)) != len(self.gyro_bias):
            raise ConfigError("lm.gyro_bias", "[false], [true] or [false, true]", repr(self.gyro_bias))
        if self.cauchy_k is not None and not (self.cauchy_k > 0 and math.isfinite(self.cauchy_k)):
            raise ConfigError("lm.cauchy_k", "null or a positive number", repr(self.cauchy_k))
        if self.max_iterations < 1:
            raise ConfigError("lm.max_iterations", "an integer >= 1", repr(self.max_iterations))
        if not (self.tolerance > 0 and math.isfinite(self.tolerance)):
            raise ConfigError("lm.tolerance", "a positive number", repr(self.tolerance))
        if not (self.floor_margin >= 0 and math.isfinite(self.floor_margin)):
            raise ConfigError("lm.floor_margin", "a non-negative number", repr(self.floor_margin))


@dataclass(frozen=True)
class LmIterationsConfig:
    """Fig. 4: per-iteration errors of LM from the p2o and the o2o seed (N_f = 3, sigma_u = 0.3 px)."""

    seed: int = 2024
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    windows: WindowsConfig = field(default_factory=lambda: WindowsConfig(realisations=10))
    noise: PixelNoise = field(default_factory=PixelNoise)
    lm: LmSettings = field(default_factory=LmSettings)

    @property
    def max_stride(self) -> int:
        return self.windows.stride


@dataclass(frozen=True)
class LmTask:
    cfg: LmIterationsConfig
    window_id: int

    @property
    def key(self) -> str:
        return f"w{self.window_id:04d}"

    @property
    def n_rows(self) -> int:
        lm = self.cfg.lm
        return self.cfg.windows.realisations * len(lm.seeds) * len(lm.gyro_bias) * (lm.max_iterations + 1)


LM_COLUMNS: tuple[tuple[str, type], ...] = (
    ("task", str), ("window_id", int), ("t0", float), ("realisation", int), ("seed", int), ("sigma_px", float),
    ("solver", str), ("gyro_bias_estimated", bool), ("iteration", int), ("padded", bool), ("iterations", int),
    ("converged", bool), ("status", str), ("error", float), ("v_err_pct", float), ("g_err_deg", float),
    ("p_err_pct", float), ("elapsed_ms", float), ("n_obs", int),
)


def lm_tasks(cfg: LmIterationsConfig) -> list[LmTask]:
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    ids = window_ids(seq, cfg.windows.n_frames, cfg.max_stride, cfg.windows.step, cfg.windows.min_speed)
    return [LmTask(cfg, int(w)) for w in ids]


def execute_lm(task: LmTask) -> list[dict]:
    """Rows of one window: realisations x seeds x gyro-bias modes x iterations 0..max."""
    from ..graph import GraphConfig, RefineConfig, refine

    _ensure_warm()
    cfg = task.cfg
    w, lm = cfg.windows, cfg.lm
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    sigma = cfg.noise.sigma_px
    rows = []
    for r in range(w.realisations):
        seed = realisation_seed(cfg.seed, task.window_id, r)
        sw = simulate(seq, cfg.imu, task.window_id, w.n_frames, w.stride, task_seed=seed, sigma_px=sigma,
                      n_points=w.n_points, reference=w.reference)
        base = {"task": task.key, "window_id": task.window_id, "t0": float(sw.truth.t0), "realisation": r,
                "seed": seed, "sigma_px": sigma, "n_obs": len(sw.window.obs)}
        for name in lm.seeds:
            solver = solve_p2o if name is SolverName.P2O else solve_o2o
            closed = solver(sw.window, gates=NO_GATES)
            for est_bg in lm.gyro_bias:
                rc = RefineConfig(graph=GraphConfig(pixel_sigma=max(sigma, 0.05), cauchy_k=lm.cauchy_k,
                                                    estimate_gyro_bias=est_bg, estimate_acc_bias=False),
                                  max_iterations=lm.max_iterations, relative_tol=lm.tolerance,
                                  absolute_tol=lm.tolerance, compute_marginals=False)
                rr = refine(sw.window, closed, rc, truth=sw.truth)
                trace = rr.trace
                for it in range(lm.max_iterations + 1):
                    rec = trace[min(it, len(trace) - 1)]
                    rows.append({**base, "solver": name.value, "gyro_bias_estimated": est_bg, "iteration": it,
                                 "padded": it >= len(trace), "iterations": rr.iterations, "converged": rr.converged,
                                 "status": str(rr.status), "error": rec.error,
                                 "v_err_pct": 100.0 * rec.v_err if rec.v_err is not None else float("nan"),
                                 "g_err_deg": rec.g_err_deg if rec.g_err_deg is not None else float("nan"),
                                 "p_err_pct": 100.0 * rec.p_err if rec.p_err is not None else float("nan"),
                                 "elapsed_ms": 1e3 * rec.elapsed})
    return rows


METRICS = (("v_err_pct", "velocity error (%)"), ("g_err_deg", "gravity direction error (deg)"),
           ("p_err_pct", "point error / depth (%)"))


def _mean(values) -> float:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def summarise_lm(cfg: LmIterationsConfig, rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """(per-iteration means, per-variant iteration counts); see the module doc."""
    lm = cfg.lm
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["solver"], r["gyro_bias_estimated"], r["iteration"]), []).append(r)
    summary = []
    for name in lm.seeds:
        for est in lm.gyro_bias:
            for it in range(lm.max_iterations + 1):
                g = groups.get((name.value, est, it), [])
                if not g:
                    continue
                out = {"solver": name.value, "gyro_bias_estimated": est, "iteration": it, "n": len(g),
                       "error_mean": _mean([x["error"] for x in g])}
                for m, _ in METRICS:
                    out[f"{m}_mean"] = _mean([x[m] for x in g])
                summary.append(out)
    index = {(o["solver"], o["gyro_bias_estimated"], o["iteration"]): o for o in summary}
    p2o0 = {m: index.get(("p2o", est, 0), {}).get(f"{m}_mean", float("nan"))
            for m, _ in METRICS for est in lm.gyro_bias[:1]}
    counts = []
    for name in lm.seeds:
        for est in lm.gyro_bias:
            curve = [index[(name.value, est, it)] for it in range(lm.max_iterations + 1)
                     if (name.value, est, it) in index]
            if not curve:
                continue
            g = [x for x in rows if x["solver"] == name.value and x["gyro_bias_estimated"] == est
                 and x["iteration"] == 0]
            out = {"solver": name.value, "gyro_bias_estimated": est, "realisations": len(g),
                   "median_iterations": float(np.median([x["iterations"] for x in g])),
                   "converged_pct": 100.0 * float(np.mean([x["converged"] for x in g]))}
            last = [x for x in rows if x["solver"] == name.value and x["gyro_bias_estimated"] == est
                    and x["iteration"] == lm.max_iterations]
            per_it = [x["elapsed_ms"] / max(x["iterations"], 1) for x in last]
            out["ms_per_iteration"] = float(np.median(per_it)) if per_it else float("nan")
            for m, _ in METRICS:
                vals = np.array([c[f"{m}_mean"] for c in curve])
                floor = vals[-1]
                target = p2o0[m]
                reach = np.flatnonzero(vals <= target * (1 + 1e-12)) if np.isfinite(target) else np.zeros(0, int)
                at_floor = np.flatnonzero(vals <= floor * (1 + lm.floor_margin) + 1e-12)
                out[f"{m}_to_p2o_closed_form"] = int(reach[0]) if reach.size else -1
                out[f"{m}_to_floor"] = int(at_floor[0]) if at_floor.size else -1
                out[f"{m}_floor"] = float(floor)
            counts.append(out)
    return summary, counts


def report_lm(cfg: LmIterationsConfig, rows: list[dict], folder: Path) -> list[Path]:
    from .plots import plot_iterations
    from .tables import write_csv

    summary, counts = summarise_lm(cfg, rows)
    files = [write_csv(folder / "summary.csv", summary), write_csv(folder / "summary_iterations.csv", counts)]
    n_win = len({r["window_id"] for r in rows})
    sub = (f"{cfg.windows.n_frames} {'stereo' if cfg.rig.stereo else 'mono'} "
           f"{'rolling' if cfg.rig.row_time > 0 else 'global'}-shutter frames, N_f = {cfg.windows.stride}, "
           f"sigma_u = {cfg.noise.sigma_px:g} px, {n_win} windows x {cfg.windows.realisations} realisations, "
           f"{'Cauchy' if cfg.lm.cauchy_k else 'Gaussian'} LM; dashed: gyroscope bias estimated")
    files.append(plot_iterations(summary, folder / "lm_iterations.png", metrics=METRICS,
                                 title=f"Fig. 4: errors per LM iteration\n{sub}"))
    return files
