"""Closed-form accuracy sweeps: the paper's Fig. 2 (noise) and Fig. 3 (integration time).

1. Windows: every ``windows.step``-th window start along one walking-like
   sequence (:mod:`.scene`), slower than ``windows.min_speed`` discarded; the same
   windows at every setting of a sweep.
2. Settings: the pixel noise ``sigma_u`` (Fig. 2, ``noise.sigma_px`` a list) or
   the frame down-sampling ``N_f`` (Fig. 3, ``windows.strides``; integration time
   ``(n_frames - 1) N_f / fps``).
3. A task is one window at one setting: ``windows.realisations`` realisations
   (fresh point depths, pixel noise and IMU noise; the seeds depend on the
   window and the realisation only, so every setting sees the same draws), each
   solved by every solver in ``solvers.names`` with and without the gravity
   magnitude constraint (``solvers.gravity_constraint``), with the 6x6 model or
   the 9x9 model with accelerometer bias (``solvers.acc_bias``).  Every window
   is reported (:data:`~visfm_gtsam.NO_GATES`).
4. Metrics (:mod:`visfm_gtsam.metrics`): relative velocity error (%), gravity
   direction error (deg), point error normalised by the point's distance (%;
   mean over the window's points), accelerometer bias error (m/s^2, only
   when estimated); also the signed relative speed error
   ``|v0| / |v0_true| - 1`` (%), which shows a scale bias.
5. Report: ``summary.csv`` (mean and median per setting x solver x
   constraint), ``summary_ratios.csv`` (p2o / o2o ratio of the means) and one
   PNG with a panel per metric against the swept value.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import ConfigError
from ..metrics import bias_error, gravity_error_deg, point_errors, velocity_error
from .scene import (ImuConfig, RigConfig, SequenceConfig, WindowReference, build_sequence, realisation_seed,
                    simulate, window_ids)

__all__ = ["SolverName", "Backend", "SolversConfig", "WindowsConfig", "StrideSweepWindows", "NoiseLevels",
           "PixelNoise", "NoiseSweepConfig", "IntegrationTimeConfig", "Setting", "AccuracyTask", "ACCURACY_COLUMNS",
           "accuracy_tasks", "execute_accuracy", "summarise_accuracy", "report_accuracy"]


class SolverName(str, enum.Enum):
    P2O = "p2o"
    O2O = "o2o"


class Backend(str, enum.Enum):
    NUMBA = "numba"
    NUMPY = "numpy"


def _count(where: str, value: int, minimum: int = 1):
    if value < minimum:
        raise ConfigError(where, f"an integer >= {minimum}", repr(value))


@dataclass(frozen=True)
class SolversConfig:
    """Which closed-form variants run on every realisation.

    names: solvers; gravity_constraint: solve with |g0| = gravity (true), without
    (false), or both; acc_bias: the 9x9 model that estimates the accelerometer
    bias; gravity: the enforced magnitude, m/s^2; p2o_backend: p2o's compute
    path (o2o integrates the IMU with the same backend).
    """

    names: tuple[SolverName, ...] = (SolverName.P2O, SolverName.O2O)
    gravity_constraint: tuple[bool, ...] = (True, False)
    acc_bias: bool = False
    gravity: float = 9.81
    p2o_backend: Backend = Backend.NUMBA

    def __post_init__(self):
        if not self.names or len(set(self.names)) != len(self.names):
            raise ConfigError("solvers.names", "a non-empty list of distinct solvers (p2o, o2o)", repr(self.names))
        if not self.gravity_constraint or len(set(self.gravity_constraint)) != len(self.gravity_constraint):
            raise ConfigError("solvers.gravity_constraint", "[true], [false] or [true, false]",
                              repr(self.gravity_constraint))
        if not (self.gravity > 0 and math.isfinite(self.gravity)):
            raise ConfigError("solvers.gravity", "a positive magnitude in m/s^2", repr(self.gravity))


@dataclass(frozen=True)
class _WindowsBase:
    n_frames: int = 5
    step: int = 8
    min_speed: float = 0.01
    n_points: int = 100
    realisations: int = 50
    reference: WindowReference = WindowReference.MIDDLE

    def _check(self):
        _count("windows.n_frames", self.n_frames, 2)
        _count("windows.step", self.step)
        _count("windows.n_points", self.n_points, 5)
        _count("windows.realisations", self.realisations)
        if not self.min_speed >= 0:
            raise ConfigError("windows.min_speed", "a non-negative speed in m/s", repr(self.min_speed))


@dataclass(frozen=True)
class WindowsConfig(_WindowsBase):
    """Windows of ``n_frames`` frames every ``stride`` frames (N_f), one every ``step`` frames.

    n_points: grid points back-projected from the reference frame; realisations:
    noise realisations per window; min_speed m/s: slower windows are discarded.
    """

    stride: int = 3

    def __post_init__(self):
        self._check()
        _count("windows.stride", self.stride)


@dataclass(frozen=True)
class StrideSweepWindows(_WindowsBase):
    """As :class:`WindowsConfig`, with the down-sampling factor N_f swept over ``strides``."""

    strides: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 8, 9)

    def __post_init__(self):
        self._check()
        if not self.strides or min(self.strides) < 1 or len(set(self.strides)) != len(self.strides):
            raise ConfigError("windows.strides", "a non-empty list of distinct integers >= 1", repr(self.strides))


@dataclass(frozen=True)
class NoiseLevels:
    """Pixel noise levels sigma_u of the sweep, px."""

    sigma_px: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)

    def __post_init__(self):
        if not self.sigma_px or min(self.sigma_px) < 0 or len(set(self.sigma_px)) != len(self.sigma_px):
            raise ConfigError("noise.sigma_px", "a non-empty list of distinct levels >= 0 px", repr(self.sigma_px))


@dataclass(frozen=True)
class PixelNoise:
    """Pixel noise sigma_u, px."""

    sigma_px: float = 0.3

    def __post_init__(self):
        if not self.sigma_px >= 0:
            raise ConfigError("noise.sigma_px", "a level >= 0 px", repr(self.sigma_px))


@dataclass(frozen=True)
class Setting:
    sigma_px: float
    stride: int


@dataclass(frozen=True)
class NoiseSweepConfig:
    """Fig. 2: errors against the pixel noise sigma_u (5 stereo frames, N_f = 3)."""

    seed: int = 2024
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    windows: WindowsConfig = field(default_factory=WindowsConfig)
    noise: NoiseLevels = field(default_factory=NoiseLevels)
    solvers: SolversConfig = field(default_factory=SolversConfig)

    x_column = "sigma_px"
    x_label = "tracking error sigma_u (px)"

    def settings(self) -> list[Setting]:
        return [Setting(float(s), self.windows.stride) for s in self.noise.sigma_px]

    @property
    def max_stride(self) -> int:
        return self.windows.stride


@dataclass(frozen=True)
class IntegrationTimeConfig:
    """Fig. 3: errors against the integration time (n_frames - 1) N_f / fps at one sigma_u."""

    seed: int = 2024
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    windows: StrideSweepWindows = field(default_factory=StrideSweepWindows)
    noise: PixelNoise = field(default_factory=PixelNoise)
    solvers: SolversConfig = field(default_factory=SolversConfig)

    x_column = "integration_time"
    x_label = "integration time (s)"

    def settings(self) -> list[Setting]:
        return [Setting(self.noise.sigma_px, int(s)) for s in self.windows.strides]

    @property
    def max_stride(self) -> int:
        return max(self.windows.strides)


@dataclass(frozen=True)
class AccuracyTask:
    """One window at one setting (all its realisations and solver variants)."""

    cfg: object
    window_id: int
    setting: Setting

    @property
    def key(self) -> str:
        return f"w{self.window_id:04d}-sigma{self.setting.sigma_px:g}-nf{self.setting.stride}"

    @property
    def n_rows(self) -> int:
        s = self.cfg.solvers
        return self.cfg.windows.realisations * len(s.names) * len(s.gravity_constraint)


ACCURACY_COLUMNS: tuple[tuple[str, type], ...] = (
    ("task", str), ("window_id", int), ("t0", float), ("speed", float), ("realisation", int), ("seed", int),
    ("sigma_px", float), ("n_frames", int), ("stride", int), ("integration_time", float),
    ("solver", str), ("backend", str), ("gravity_constraint", bool), ("acc_bias", bool),
    ("status", str), ("v_err_pct", float), ("speed_err_pct", float), ("g_err_deg", float), ("p_err_pct", float),
    ("bias_err", float),
    ("n_obs", int), ("n_points", int),
    ("t_integrate_ms", float), ("t_build_ms", float), ("t_solve_ms", float), ("t_total_ms", float),
)


def describe_windows(cfg) -> dict:
    """Window counts for meta.json: candidates along the sequence, used, discarded as too slow."""
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    kept, cand = window_ids(seq, cfg.windows.n_frames, cfg.max_stride, cfg.windows.step, cfg.windows.min_speed,
                            with_candidates=True)
    return {"windows_candidates": int(cand.size), "windows_used": int(kept.size),
            "windows_discarded_slow": int(cand.size - kept.size)}


def accuracy_tasks(cfg) -> list[AccuracyTask]:
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    ids = window_ids(seq, cfg.windows.n_frames, cfg.max_stride, cfg.windows.step, cfg.windows.min_speed)
    return [AccuracyTask(cfg, int(w), s) for s in cfg.settings() for w in ids]


_warm = False


def _ensure_warm():
    """Load the compiled kernels once per worker process, before anything is timed."""
    global _warm
    if not _warm:
        from ..warmup import warm_up
        warm_up()
        _warm = True


def solve(name: SolverName, window, *, acc_bias: bool, gravity, backend: str):
    f = solve_p2o if name is SolverName.P2O else solve_o2o
    return f(window, acc_bias=acc_bias, gravity=gravity, gates=NO_GATES, backend=backend)


def error_row(res, truth, acc_bias: bool) -> dict:
    """Metrics of one solve against the truth (NaN where the solve produced none)."""
    with np.errstate(invalid="ignore"):
        pe = point_errors(res.point_ids, res.points, truth.point_ids, truth.points)
    finite = np.all(np.isfinite(res.v0)) and np.all(np.isfinite(res.g0))
    d = res.diagnostics
    return {
        "status": str(res.status),
        "v_err_pct": 100.0 * velocity_error(res.v0, truth.v0) if finite else float("nan"),
        "speed_err_pct": 100.0 * (float(np.linalg.norm(res.v0)) / max(float(np.linalg.norm(truth.v0)), 1e-12) - 1.0)
        if finite else float("nan"),
        "g_err_deg": gravity_error_deg(res.g0, truth.g0) if finite else float("nan"),
        "p_err_pct": 100.0 * float(np.mean(pe)) if finite and pe.size and np.all(np.isfinite(pe)) else float("nan"),
        "bias_err": bias_error(res.acc_bias, truth.acc_bias) if acc_bias and finite else float("nan"),
        "n_obs": int(d.n_observations), "n_points": int(d.n_points),
        "t_integrate_ms": 1e3 * d.t_integrate, "t_build_ms": 1e3 * d.t_build, "t_solve_ms": 1e3 * d.t_solve,
        "t_total_ms": 1e3 * d.t_total,
    }


def execute_accuracy(task: AccuracyTask) -> list[dict]:
    """Rows of one task: realisations x solvers x constraint flags (in that order)."""
    _ensure_warm()
    cfg = task.cfg
    w, s, sv = cfg.windows, task.setting, cfg.solvers
    seq = build_sequence(cfg.sequence, cfg.rig, cfg.imu)
    t_int = (w.n_frames - 1) * s.stride / cfg.rig.fps
    rows = []
    for r in range(w.realisations):
        seed = realisation_seed(cfg.seed, task.window_id, r)
        sw = simulate(seq, cfg.imu, task.window_id, w.n_frames, s.stride, task_seed=seed, sigma_px=s.sigma_px,
                      n_points=w.n_points, reference=w.reference)
        base = {"task": task.key, "window_id": task.window_id, "t0": float(sw.truth.t0),
                "speed": float(np.linalg.norm(sw.truth.v0)), "realisation": r, "seed": seed,
                "sigma_px": s.sigma_px, "n_frames": w.n_frames, "stride": s.stride, "integration_time": t_int}
        for name in sv.names:
            for constrained in sv.gravity_constraint:
                res = solve(name, sw.window, acc_bias=sv.acc_bias, gravity=sv.gravity if constrained else None,
                            backend=sv.p2o_backend.value)
                rows.append({**base, "solver": name.value, "backend": sv.p2o_backend.value,
                             "gravity_constraint": constrained, "acc_bias": sv.acc_bias,
                             **error_row(res, sw.truth, sv.acc_bias)})
    return rows


METRICS = (("v_err_pct", "velocity error (%)"), ("g_err_deg", "gravity direction error (deg)"),
           ("p_err_pct", "point error / depth (%)"), ("bias_err", "acc. bias error (m/s^2)"))
#: summarised too, not plotted: signed relative speed error (scale bias), %
SIGNED = (("speed_err_pct", "signed speed error (%)"),)


def _stats(values: np.ndarray) -> tuple[float, float]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(v)), float(np.median(v))


def summarise_accuracy(cfg, rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """(summary, ratios): per setting x solver x constraint, and the p2o / o2o ratios of the means."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["sigma_px"], r["stride"], r["solver"], r["gravity_constraint"]), []).append(r)
    summary = []
    for s in cfg.settings():
        for name in cfg.solvers.names:
            for constrained in cfg.solvers.gravity_constraint:
                g = groups.get((s.sigma_px, s.stride, name.value, constrained), [])
                if not g:
                    continue
                out = {"sigma_px": s.sigma_px, "stride": s.stride, "integration_time": g[0]["integration_time"],
                       "solver": name.value, "gravity_constraint": constrained, "acc_bias": cfg.solvers.acc_bias,
                       "windows": len({r["window_id"] for r in g}), "n": len(g),
                       "n_not_ok": sum(r["status"] != "ok" for r in g),
                       "n_nan": int(sum(not math.isfinite(r["v_err_pct"]) for r in g))}
                for m, _ in METRICS + SIGNED:
                    mean, med = _stats(np.array([r[m] for r in g], float))
                    out[f"{m}_mean"], out[f"{m}_median"] = mean, med
                summary.append(out)
    ratios = []
    index = {(o["sigma_px"], o["stride"], o["solver"], o["gravity_constraint"]): o for o in summary}
    names = {n.value for n in cfg.solvers.names}
    if {"p2o", "o2o"} <= names:
        for s in cfg.settings():
            for constrained in cfg.solvers.gravity_constraint:
                a = index.get((s.sigma_px, s.stride, "p2o", constrained))
                b = index.get((s.sigma_px, s.stride, "o2o", constrained))
                if a is None or b is None:
                    continue
                out = {"sigma_px": s.sigma_px, "stride": s.stride, "integration_time": a["integration_time"],
                       "gravity_constraint": constrained, "acc_bias": cfg.solvers.acc_bias}
                for m, _ in METRICS:
                    den = b[f"{m}_mean"]
                    out[f"{m}_ratio"] = a[f"{m}_mean"] / den if den and math.isfinite(den) else float("nan")
                ratios.append(out)
    return summary, ratios


def report_accuracy(cfg, rows: list[dict], folder: Path, *, name: str, title: str) -> list[Path]:
    from .plots import plot_accuracy
    from .tables import write_csv

    summary, ratios = summarise_accuracy(cfg, rows)
    files = [write_csv(folder / "summary.csv", summary)]
    if ratios:
        files.append(write_csv(folder / "summary_ratios.csv", ratios))
    metrics = [m for m in METRICS if m[0] != "bias_err" or cfg.solvers.acc_bias]
    n_win = max((o["windows"] for o in summary), default=0)
    sub = (f"{cfg.windows.n_frames} {'stereo' if cfg.rig.stereo else 'mono'} "
           f"{'rolling' if cfg.rig.row_time > 0 else 'global'}-shutter frames, "
           + (f"N_f = {cfg.windows.stride}" if isinstance(cfg, NoiseSweepConfig)
              else f"sigma_u = {cfg.noise.sigma_px:g} px")
           + f", {n_win} windows x {cfg.windows.realisations} realisations, IMU {cfg.imu.rate:g} Hz"
           + (f", acc. bias {list(cfg.imu.acc_bias)} m/s^2" if any(cfg.imu.acc_bias) else ""))
    files.append(plot_accuracy(summary, folder / f"{name}.png", x=cfg.x_column, x_label=cfg.x_label,
                               metrics=metrics, title=f"{title}\n{sub}"))
    return files
