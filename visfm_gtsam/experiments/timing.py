"""Closed-form timing, side by side (the paper's Table II and "Time comparison").

1. Windows of 5 and 7 stereo frames (N_f = 3), ~200 grid points, 800 Hz IMU,
   sigma_u = 0.3 px, one every ``windows.step`` frames along the sequence.
2. Per window: one untimed call of every solver variant (warm caches), then
   ``timing.repeats`` rounds in which every variant runs once, the order rotated
   each round, so machine load hits all variants alike.  Variants: p2o with the
   compiled kernels (``p2o-numba``), p2o's numpy reference (``p2o-numpy``) and
   o2o (sparse least squares; it integrates the IMU with the compiled kernels).
3. Per window x variant: the median over the rounds of the solver's own
   timing split (IMU integration, build, solve incl. back-substitution, the
   gates' numbers and evaluation, total) and of the wall time of the call.
4. Report: ``summary.csv`` with medians and means over windows and the ratios
   o2o / variant of the total and of build + solve; ``timing.png``.

Use one job (the default) for numbers to quote; the machine's load average is
in meta.json.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import ConfigError
from .accuracy import PixelNoise, _ensure_warm, error_row
from .scene import (ImuConfig, RigConfig, SequenceConfig, WindowReference, build_sequence, realisation_seed,
                    simulate, window_ids)

__all__ = ["TimedSolver", "TimingWindows", "TimingSpec", "TimingConfig", "TimingTask", "TIMING_COLUMNS",
           "timing_tasks", "execute_timing", "summarise_timing", "report_timing"]


class TimedSolver(str, enum.Enum):
    P2O_NUMBA = "p2o-numba"
    P2O_NUMPY = "p2o-numpy"
    O2O = "o2o"


def _call(variant: TimedSolver, window, gravity):
    if variant is TimedSolver.O2O:
        return solve_o2o(window, gravity=gravity, gates=NO_GATES)
    return solve_p2o(window, gravity=gravity, gates=NO_GATES,
                     backend="numba" if variant is TimedSolver.P2O_NUMBA else "numpy")


@dataclass(frozen=True)
class TimingWindows:
    """Window sizes (frames), down-sampling N_f, one window every ``step`` frames, grid points."""

    n_frames: tuple[int, ...] = (5, 7)
    stride: int = 3
    step: int = 2
    min_speed: float = 0.01
    n_points: int = 200
    reference: WindowReference = WindowReference.MIDDLE

    def __post_init__(self):
        if not self.n_frames or min(self.n_frames) < 2 or len(set(self.n_frames)) != len(self.n_frames):
            raise ConfigError("windows.n_frames", "a non-empty list of distinct integers >= 2", repr(self.n_frames))
        for name in ("stride", "step"):
            if getattr(self, name) < 1:
                raise ConfigError(f"windows.{name}", "an integer >= 1", repr(getattr(self, name)))
        if self.n_points < 5:
            raise ConfigError("windows.n_points", "an integer >= 5", repr(self.n_points))


@dataclass(frozen=True)
class TimingSpec:
    """Variants timed, timed rounds per window, and the gravity constraint of every call."""

    solvers: tuple[TimedSolver, ...] = (TimedSolver.P2O_NUMBA, TimedSolver.P2O_NUMPY, TimedSolver.O2O)
    repeats: int = 5
    gravity_constraint: bool = True
    gravity: float = 9.81

    def __post_init__(self):
        if not self.solvers or len(set(self.solvers)) != len(self.solvers):
            raise ConfigError("timing.solvers", "a non-empty list of distinct variants", repr(self.solvers))
        if self.repeats < 1:
            raise ConfigError("timing.repeats", "an integer >= 1", repr(self.repeats))
        if not (self.gravity > 0 and math.isfinite(self.gravity)):
            raise ConfigError("timing.gravity", "a positive magnitude in m/s^2", repr(self.gravity))


@dataclass(frozen=True)
class TimingConfig:
    """Table II: build-and-solve time of p2o and o2o for 5- and 7-frame stereo windows."""

    seed: int = 2024
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    windows: TimingWindows = field(default_factory=TimingWindows)
    noise: PixelNoise = field(default_factory=PixelNoise)
    timing: TimingSpec = field(default_factory=TimingSpec)


@dataclass(frozen=True)
class TimingTask:
    cfg: TimingConfig
    window_id: int
    n_frames: int

    @property
    def key(self) -> str:
        return f"w{self.window_id:04d}-frames{self.n_frames}"

    @property
    def n_rows(self) -> int:
        return len(self.cfg.timing.solvers)


TIMING_COLUMNS: tuple[tuple[str, type], ...] = (
    ("task", str), ("window_id", int), ("t0", float), ("seed", int), ("sigma_px", float), ("n_frames", int),
    ("stride", int), ("solver", str), ("gravity_constraint", bool), ("status", str), ("n_obs", int),
    ("n_points", int), ("repeats", int), ("t_call_ms", float), ("t_total_ms", float), ("t_integrate_ms", float),
    ("t_build_ms", float), ("t_solve_ms", float), ("t_gates_ms", float), ("t_build_solve_ms", float),
    ("v_err_pct", float), ("g_err_deg", float), ("p_err_pct", float),
)


def timing_tasks(cfg: TimingConfig) -> list[TimingTask]:
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    out = []
    for nf in cfg.windows.n_frames:
        ids = window_ids(seq, nf, cfg.windows.stride, cfg.windows.step, cfg.windows.min_speed)
        out += [TimingTask(cfg, int(w), int(nf)) for w in ids]
    return out


def execute_timing(task: TimingTask) -> list[dict]:
    """One row per variant: medians over the timed rounds (see module docstring)."""
    _ensure_warm()
    cfg = task.cfg
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    seed = realisation_seed(cfg.seed, task.window_id, task.n_frames)  # one realisation per window and size
    sw = simulate(seq, cfg.imu, task.window_id, task.n_frames, cfg.windows.stride, task_seed=seed,
                  sigma_px=cfg.noise.sigma_px, n_points=cfg.windows.n_points, reference=cfg.windows.reference)
    spec = cfg.timing
    gravity = spec.gravity if spec.gravity_constraint else None
    variants = list(spec.solvers)
    first = {v: _call(v, sw.window, gravity) for v in variants}  # untimed warm-up
    samples = {v: [] for v in variants}
    for rep in range(spec.repeats):
        k = rep % len(variants)
        for v in variants[k:] + variants[:k]:
            t = time.perf_counter()
            res = _call(v, sw.window, gravity)
            wall = time.perf_counter() - t
            d = res.diagnostics
            samples[v].append((wall, d.t_total, d.t_integrate, d.t_build, d.t_solve, d.t_gates))
    rows = []
    for v in variants:
        med = 1e3 * np.median(np.array(samples[v]), axis=0)
        err = error_row(first[v], sw.truth, acc_bias=False)
        rows.append({"task": task.key, "window_id": task.window_id, "t0": float(sw.truth.t0), "seed": seed,
                     "sigma_px": cfg.noise.sigma_px, "n_frames": task.n_frames, "stride": cfg.windows.stride,
                     "solver": v.value, "gravity_constraint": spec.gravity_constraint, "status": err["status"],
                     "n_obs": err["n_obs"], "n_points": err["n_points"], "repeats": spec.repeats,
                     "t_call_ms": float(med[0]), "t_total_ms": float(med[1]), "t_integrate_ms": float(med[2]),
                     "t_build_ms": float(med[3]), "t_solve_ms": float(med[4]), "t_gates_ms": float(med[5]),
                     "t_build_solve_ms": float(med[3] + med[4]),
                     "v_err_pct": err["v_err_pct"], "g_err_deg": err["g_err_deg"], "p_err_pct": err["p_err_pct"]})
    return rows


_TIMES = ("t_call_ms", "t_total_ms", "t_integrate_ms", "t_build_ms", "t_solve_ms", "t_gates_ms", "t_build_solve_ms")


def summarise_timing(cfg: TimingConfig, rows: list[dict]) -> list[dict]:
    """Per window size x variant: medians / means over windows, and o2o / variant ratios."""
    out = []
    for nf in cfg.windows.n_frames:
        sel_nf = [r for r in rows if r["n_frames"] == nf]
        per = {}
        for v in cfg.timing.solvers:
            sel = [r for r in sel_nf if r["solver"] == v.value]
            if not sel:
                continue
            o = {"n_frames": nf, "solver": v.value, "windows": len(sel),
                 "n_obs_median": float(np.median([r["n_obs"] for r in sel])),
                 "n_points_median": float(np.median([r["n_points"] for r in sel]))}
            for t in _TIMES:
                vals = np.array([r[t] for r in sel])
                o[f"{t}_median"] = float(np.median(vals))
                o[f"{t}_mean"] = float(np.mean(vals))
            per[v.value] = o
        ref = per.get(TimedSolver.O2O.value)
        for o in per.values():
            for t in ("t_total_ms", "t_build_solve_ms"):
                o[f"o2o_over_{t[2:-3]}_median"] = (ref[f"{t}_median"] / o[f"{t}_median"]) if ref else float("nan")
                o[f"o2o_over_{t[2:-3]}_mean"] = (ref[f"{t}_mean"] / o[f"{t}_mean"]) if ref else float("nan")
            out.append(o)
    return out


def report_timing(cfg: TimingConfig, rows: list[dict], folder: Path) -> list[Path]:
    from .plots import plot_timing
    from .tables import write_csv

    summary = summarise_timing(cfg, rows)
    files = [write_csv(folder / "summary.csv", summary)]
    title = (f"closed-form time per window (median of {cfg.timing.repeats} interleaved rounds, then over windows)\n"
             f"N_f = {cfg.windows.stride}, {cfg.windows.n_points} grid points, IMU {cfg.imu.rate:g} Hz, "
             f"{'rolling' if cfg.rig.row_time > 0 else 'global'} shutter, "
             f"|g0| {'constrained' if cfg.timing.gravity_constraint else 'free'}")
    files.append(plot_timing(summary, folder / "timing.png", title=title))
    return files
