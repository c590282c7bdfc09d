"""Outputs of a VIO run: TUM trajectory, per-frame CSV, PNG plots, a text summary.

Explicit writer functions called by the CLI (the library objects never plot).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..io.tum import write_tum
from ..vio.pipeline import VioRun

__all__ = ["write_run", "summary_lines", "CSV_COLUMNS", "recording_warnings"]

_STATE = ("px", "py", "pz", "vx", "vy", "vz", "bax", "bay", "baz", "bgx", "bgy", "bgz")

#: ``<stem>.csv``: t on the dataset's clock (as the TUM files), the online estimate (known when the
#: frame arrived), the smoothed estimate (final, after the whole run; empty cells without one), the
#: smoother's update time and whether the frame became a keyframe.
CSV_COLUMNS = ("t", *(f"online_{c}" for c in _STATE), *(f"smoothed_{c}" for c in _STATE), "update_ms", "keyframe")

_SMOOTHED = ("visfm vio: smoothed estimate (the smoother's final estimate at every processed frame)\n"
             "IMU pose in the world (z up), TUM: t tx ty tz qx qy qz qw; t on the dataset's clock, s")
_ONLINE = ("visfm vio: online estimate (what the smoother knew when each frame arrived)\n"
           "IMU pose in the world (z up), TUM: t tx ty tz qx qy qz qw; t on the dataset's clock, s")


def recording_warnings(skipped, blackouts) -> list[str]:
    """One warning per kind of skipped frame and per span without tracks (``Recording.skipped`` /
    ``Recording.blackouts``): counts, times (s from the data start) and the first file named."""
    from collections import defaultdict

    out = []
    by_kind = defaultdict(list)
    for t, kind, detail in skipped:
        by_kind[kind].append((t, detail))
    for kind, items in by_kind.items():
        times = ", ".join(f"{t:.2f}" for t, _ in items[:5]) + (", ..." if len(items) > 5 else "")
        out.append(f"skipped {len(items)} frame(s), image {kind}, at t = {times} s (first: {items[0][1]})")
    for t_first, t_last, n in blackouts:
        out.append(f"no feature track from t = {t_first:.2f} to {t_last:.2f} s ({n} frames: black, blurred or "
                   "featureless images)")
    return out


def write_run(run: VioRun, out: Path, t0_abs: float, plots: bool = True, partial: str | None = None) -> dict:
    """Write the outputs of a run; returns their paths.  Every time is on the dataset's clock.

    * ``out`` (TUM): the smoothed estimate -- the smoother's final estimate at every
      processed frame (:func:`visfm_gtsam.vio.interpolate.final_estimate`);
    * ``<stem>_online.txt`` (TUM): the online estimate, what the smoother knew when each
      frame arrived;
    * ``<stem>.csv``: both estimates per frame with velocity and biases, update time and
      keyframe flag (columns :data:`CSV_COLUMNS`);
    * ``<stem>_topdown.png`` (both estimates), ``<stem>_velocity_bias.png`` (smoothed).
    Each TUM file starts with ``#`` lines saying which estimate it holds; ``partial`` (the text
    ``stopped at t = ... s: <reason>`` of a run cut short by an error) adds a first line
    ``# partial: <partial>``.  A run without any estimate (never initialised) writes nothing and
    returns an empty dict.
    """
    out = Path(out)
    est = run.estimates
    paths = {"tum": out, "tum_online": Path(f"{out.with_suffix('')}_online.txt"), "csv": out.with_suffix(".csv")}
    if not est:
        return {}
    out.parent.mkdir(parents=True, exist_ok=True)
    head = "" if partial is None else f"partial: {partial}\n"
    on = run.online
    write_tum(paths["tum_online"], on.t + t0_abs, on.p_w, on.R_wb, comment=head + _ONLINE)
    sm = run.smoothed
    if sm is not None:
        write_tum(out, sm.t + t0_abs, sm.p_w, sm.R_wb, comment=head + _SMOOTHED)
    else:
        write_tum(out, on.t + t0_abs, on.p_w, on.R_wb, comment=head + _SMOOTHED.replace(
            "smoothed estimate", "smoothed estimate unavailable: online estimate"))

    def cells(traj, i):
        if traj is None:
            return [""] * len(_STATE)
        return [repr(float(x)) for x in (*traj.p_w[i], *traj.v_w[i], *traj.acc_bias[i], *traj.gyro_bias[i])]

    with open(paths["csv"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for i, e in enumerate(est):
            w.writerow([repr(float(on.t[i] + t0_abs))] + cells(on, i) + cells(sm, i)
                       + [f"{e.update_time * 1e3:.4f}", int(e.keyframe)])
    if plots:
        if sm is not None:
            paths.update(_plots(out, on.t, sm.p_w, sm.v_w, sm.acc_bias, sm.gyro_bias, run, on.p_w))
        else:
            paths.update(_plots(out, on.t, on.p_w, on.v_w, on.acc_bias, on.gyro_bias, run, None))
    return paths


def _plots(out: Path, t, p, v, ba, bg, run: VioRun, p_online) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = out.with_suffix("")
    paths = {}
    # fixed margins instead of tight_layout (it costs a third of the plotting time at the end of a run)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.1, top=0.93)
    if p_online is not None:
        ax.plot(p_online[:, 0], p_online[:, 1], lw=0.6, color="0.6", label="online (as frames arrived)")
    ax.plot(p[:, 0], p[:, 1], lw=1.2, label="final (smoothed)")
    kf = np.array([e.keyframe for e in run.estimates])
    ax.plot(p[kf, 0], p[kf, 1], ".", ms=3, label="keyframes")
    ax.plot(p[0, 0], p[0, 1], "go", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"top-down trajectory ({run.init.policy} init at {run.init.t:.2f} s)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    paths["topdown_png"] = Path(f"{stem}_topdown.png")
    fig.savefig(paths["topdown_png"], dpi=110)
    plt.close(fig)
    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.95, hspace=0.12)
    for i, lab in enumerate("xyz"):
        axs[0].plot(t, v[:, i], lw=1, label=f"v{lab}")
        axs[1].plot(t, ba[:, i], lw=1, label=f"b_a{lab}")
        axs[2].plot(t, bg[:, i], lw=1, label=f"b_g{lab}")
    axs[0].set_title("smoothed estimate (final)" if p_online is not None else "online estimate", fontsize=9)
    axs[0].set_ylabel("velocity [m/s]")
    axs[1].set_ylabel("acc bias [m/s^2]")
    axs[2].set_ylabel("gyro bias [rad/s]")
    axs[2].set_xlabel("time from data start [s]")
    for a in axs:
        a.legend(loc="upper right", fontsize=7, ncol=3)
        a.grid(alpha=0.3)
    paths["states_png"] = Path(f"{stem}_velocity_bias.png")
    fig.savefig(paths["states_png"], dpi=110)
    plt.close(fig)
    return paths


def summary_lines(run: VioRun) -> list[str]:
    """Human-readable summary of a run."""
    lines = []
    ini = run.init
    if ini.policy is None:
        lines.append(f"never initialised: {ini.attempts} closed-form attempts, last failure: "
                     f"{ini.failures[-1][1] + ': ' + ini.failures[-1][2] if ini.failures else 'none'}")
        return lines
    if ini.policy == "static":
        how = "static initialisation (gravity from the mean specific force, zero velocity)"
    else:
        out = ini.outcome
        parts = [out.solver] + (["gyro bias"] if out.gyro is not None else [])
        how = f"closed form ({' + '.join(parts)}) refined by LM"
        dec = ini.decision
        if dec is not None:
            how += f", {dec.frames}-frame window ({out.window.t_end - out.window.t0:.2f} s)"
    lines.append(f"initialised at t = {ini.t:.2f} s by {how}, after {ini.attempts} closed-form attempt(s) "
                 f"({ini.elapsed * 1e3:.0f} ms spent initialising)")
    std = "" if ini.time_offset_std is None else f" +- {ini.time_offset_std * 1e3:.2f} ms"
    lines.append(f"camera-IMU time offset: {ini.time_offset * 1e3:+.2f} ms{std} ({ini.time_offset_source}; "
                 "t_imu = t_cam + offset, applied to every frame)")
    if ini.smoother_imu_noise_scale != 1.0:
        lines.append(f"smoother IMU noise: {ini.smoother_imu_noise_scale:.1f}x the configured one (the accepted "
                     "window's estimate; init.hand_over_imu_noise)")
    if run.time_offset_recheck is not None:
        lines.append(run.time_offset_recheck.note)
    for w in ini.warnings:
        lines.append(f"warning: {w}")
    if ini.failures:
        from collections import Counter

        counts = Counter(f[1] for f in ini.failures)
        lines.append(f"attempts refused before that: {len(ini.failures)} from t = {ini.failures[0][0]:.2f} s ("
                     + ", ".join(f"{k} {v}" for k, v in counts.most_common()) + ")")
    est = run.estimates
    ut = run.update_times() * 1e3
    n_kf = sum(e.keyframe for e in est)
    lines.append(f"frames processed: {len(est)} after initialisation ({n_kf} keyframes); "
                 f"{run.data_duration:.1f} s of data in {run.wall_time:.2f} s = {run.real_time_factor:.1f}x real time")
    if ut.size:
        kfu = np.array([e.update_time for e in est if e.keyframe]) * 1e3
        lines.append(f"update time per frame: median {np.median(ut):.2f} ms, p95 {np.percentile(ut, 95):.2f} ms, "
                     f"max {ut.max():.1f} ms (keyframes: median {np.median(kfu) if kfu.size else 0:.1f} ms)")
        sm = run.smoothed
        p = sm.p_w if sm is not None else np.array([e.p_w for e in est])
        length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
        ext = np.ptp(p, axis=0)
        speed = np.linalg.norm(sm.v_w if sm is not None else np.array([e.v_w for e in est]), axis=1)
        lines.append(f"trajectory (final estimate): {length:.1f} m long, "
                     f"extent {ext[0]:.2f} x {ext[1]:.2f} x {ext[2]:.2f} m, "
                     f"speed median {np.median(speed):.2f} m/s (max {speed.max():.2f})")
        last = est[-1]
        lines.append(f"final biases: acc {np.round(last.acc_bias, 3).tolist()} m/s^2, "
                     f"gyro {np.round(last.gyro_bias, 4).tolist()} rad/s")
    st = run.stats
    if st:
        lines.append(f"landmarks added {st.get('landmarks_added', 0)}, observations rejected "
                     f"{st.get('observations_rejected', 0)}, smoother resets {st.get('resets', 0)}")
    return lines
