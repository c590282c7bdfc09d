"""PNG figures of the experiments.

Figures are drawn on :class:`matplotlib.figure.Figure` objects rendered by the
Agg canvas: no pyplot, no global backend switch, no display needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_accuracy", "plot_timing", "plot_iterations"]

COLORS = {"p2o": "#1f5fbf", "o2o": "#d0342c", "p2o-numba": "#1f5fbf", "p2o-numpy": "#7fa7e6"}


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_accuracy(summary: list[dict], path: Path, *, x: str, x_label: str, metrics, title: str) -> Path:
    """One panel per metric: mean error against ``x``; p2o / o2o, with (solid) and without (dashed)
    the gravity-magnitude constraint."""
    fig = _figure(4.0 * len(metrics), 3.6)
    axes = fig.subplots(1, len(metrics))
    axes = np.atleast_1d(axes)
    curves = list(dict.fromkeys((r["solver"], r["gravity_constraint"]) for r in summary))  # config order
    for ax, (m, label) in zip(axes, metrics):
        for solver, constrained in curves:
            sel = sorted((r for r in summary if r["solver"] == solver and r["gravity_constraint"] == constrained),
                         key=lambda r: r[x])
            xs = [r[x] for r in sel]
            ys = [r[f"{m}_mean"] for r in sel]
            ax.plot(xs, ys, color=COLORS.get(solver, None), linestyle="-" if constrained else "--",
                    marker="o" if constrained else "s", markersize=3.5, linewidth=1.4,
                    label=f"{solver}{', |g0| constrained' if constrained else ', unconstrained'}")
        ax.set_xlabel(x_label)
        ax.set_ylabel(f"mean {label}")
        ax.grid(True, alpha=0.3)
        if m == "bias_err":  # spans orders of magnitude for short windows
            ax.set_yscale("log")
        else:
            ax.set_ylim(bottom=0)
    axes[0].legend(fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_timing(summary: list[dict], path: Path, *, title: str) -> Path:
    """Stacked bars of the median time split (integration / build / solve / gates / rest) per solver and window
    size."""
    sizes = sorted({r["n_frames"] for r in summary})
    fig = _figure(4.2 * len(sizes), 3.6)
    axes = np.atleast_1d(fig.subplots(1, len(sizes), sharey=True))
    parts = (("t_integrate_ms", "IMU integration", "#9ecae1"), ("t_build_ms", "build", "#3182bd"),
             ("t_solve_ms", "solve + back-substitution", "#08519c"), ("t_gates_ms", "gates", "#6baed6"))
    for ax, nf in zip(axes, sizes):
        sel = [r for r in summary if r["n_frames"] == nf]
        labels = [r["solver"] for r in sel]
        bottom = np.zeros(len(sel))
        for key, lab, col in parts:
            vals = np.array([r[f"{key}_median"] for r in sel])
            ax.bar(labels, vals, bottom=bottom, color=col, label=lab)
            bottom += vals
        rest = np.array([r["t_total_ms_median"] for r in sel]) - bottom
        ax.bar(labels, np.maximum(rest, 0), bottom=bottom, color="#dddddd", label="other (Python: checks, result)")
        for i, r in enumerate(sel):
            ax.text(i, r["t_total_ms_median"], f"{r['t_total_ms_median']:.2f} ms", ha="center", va="bottom",
                    fontsize=8)
        ax.set_title(f"{nf} stereo frames, ~{int(np.median([r['n_obs_median'] for r in sel]))} observations",
                     fontsize=9)
        ax.set_ylabel("median time per window (ms)")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_iterations(summary: list[dict], path: Path, *, metrics, title: str) -> Path:
    """One panel per metric: mean error against the LM iteration (0 = closed form); p2o / o2o seeds,
    gyroscope bias held (solid) or estimated (dashed)."""
    fig = _figure(4.0 * len(metrics), 3.6)
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    curves = list(dict.fromkeys((r["solver"], r["gyro_bias_estimated"]) for r in summary))
    for ax, (m, label) in zip(axes, metrics):
        for solver, est in curves:
            sel = sorted((r for r in summary if r["solver"] == solver and r["gyro_bias_estimated"] == est),
                         key=lambda r: r["iteration"])
            ax.plot([r["iteration"] for r in sel], [r[f"{m}_mean"] for r in sel], color=COLORS.get(solver),
                    linestyle="--" if est else "-", marker="s" if est else "o", markersize=3.0, linewidth=1.3,
                    label=f"{solver} seed{', b_g estimated' if est else ''}")
        ax.set_xlabel("LM iteration (0 = closed form)")
        ax.set_ylabel(f"mean {label}")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)
