"""``visfm demo`` and ``visfm vio``: the whole chain on recorded data.

``visfm demo`` = ``visfm vio`` on the embedded EqVIO file (EuRoC V1_01_easy,
first 30 s, inside the gtsam wheel) with default settings, writing its outputs
to a folder, followed by a short closed-form check (p2o vs o2o on synthetic
windows with ground truth).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..backend import resolve
from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import InputError
from ..metrics import ate_rmse, gravity_error_deg, point_errors, velocity_error
from ..sim import SimSequence, make_rig, walking_trajectory

__all__ = ["run_demo", "run_vio_command", "synthetic_table", "load_vio_config"]


def load_vio_config(config_file=None, overrides=()):
    """VioConfig from an optional YAML file and ``key=value`` overrides."""
    from ..config import load_config
    from ..vio.policy import VioConfig

    if config_file is None and not overrides:
        return VioConfig()
    return load_config(VioConfig, config_file, list(overrides))


def run_vio_command(data, *, out="traj.txt", config_file=None, overrides=(), plots=True, progress=True,
                    recording=None, print_fn=print, tracks: str = "auto", calib=None, imu_calib=None) -> int:
    """``visfm vio``: load (tracks / calib / imu_calib as :func:`load_recording`), run, write outputs,
    print a summary; returns the exit code."""
    from ..recording import load_recording
    from ..vio.policy import run_vio
    from .report import summary_lines, write_run

    cfg = load_vio_config(config_file, overrides)
    out = _output_path(out)
    # images: the front end runs in its own process while the frames are consumed (one progress bar below)
    rec = load_recording(data, tracks=tracks, calib=calib, imu_calib=imu_calib, stream=True) \
        if recording is None else recording
    bar = None
    if progress:
        from tqdm import tqdm

        def bar(it):
            return tqdm(it, total=len(rec.frames), unit="frame", file=sys.stderr, leave=False,
                        desc=f"vio {rec.name}")
    run = run_vio(rec.imu, rec.rig, rec.frames, cfg, progress=bar)
    try:
        paths = write_run(run, out, rec.t0_abs, plots=plots)
    except OSError as exc:
        raise InputError("--out", "a writable output path", f"{str(out)!r} ({type(exc).__name__}: {exc})") from None
    print_fn(f"{rec.name}: {rec.duration:.1f} s, {len(rec.frames)} frames, {len(rec.rig)} camera(s), "
             f"IMU {len(rec.imu)} samples, tracks: {rec.tracks}")
    for line in summary_lines(run):
        print_fn(line)
    if rec.truth is not None and run.estimates:
        t = np.array([e.t for e in run.estimates])
        p_online = np.array([e.p_w for e in run.estimates])
        p_final = run.smoothed.p_w if run.smoothed is not None else p_online
        ok = (t >= rec.truth.t_start) & (t <= rec.truth.t_end)
        if ok.sum() > 2:
            p_true = rec.truth.at(t[ok]).p_w
            print_fn(f"ATE against the ground truth (yaw + translation alignment): final estimate "
                     f"{ate_rmse(p_final[ok], p_true):.3f} m, online {ate_rmse(p_online[ok], p_true):.3f} m")
    print_fn("outputs: " + ", ".join(str(v) for v in paths.values()))
    return 0 if run.init.policy is not None else 1


def _output_path(out) -> Path:
    """``--out``: a file path whose folder exists or can be created (checked before the run, not after it)."""
    out = Path(out)
    if out.is_dir():
        raise InputError("--out", "a file path for the TUM trajectory", f"{str(out)!r} is a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", "a path whose folder exists or can be created",
                         f"{str(out)!r} ({type(exc).__name__}: {exc})") from None
    return out


def synthetic_table(seed: int = 0, n_windows: int = 20, sigma_px: float = 0.3) -> list[dict]:
    """p2o vs o2o on ``n_windows`` synthetic stereo windows (5 frames, N_f = 3)."""
    rng = np.random.default_rng(seed)
    seq = SimSequence(walking_trajectory(np.random.default_rng(seed + 1)), make_rig(stereo=True),
                      duration=13.0, imu_rate=800.0)
    starts = seq.window_starts(5, 3, step=1)
    rows = []
    for s in rng.choice(starts, size=min(n_windows, starts.size), replace=False):
        sw = seq.window(int(s), 5, 3, rng=rng, sigma_px=sigma_px)
        for name, solver in (("p2o", solve_p2o), ("o2o", solve_o2o)):
            r = solver(sw.window, gates=NO_GATES)
            rows.append(dict(solver=name, v_err=velocity_error(r.v0, sw.truth.v0),
                             g_err=gravity_error_deg(r.g0, sw.truth.g0),
                             p_err=float(np.mean(point_errors(r.point_ids, r.points, sw.truth.point_ids,
                                                              sw.truth.points))),
                             ms=r.diagnostics.t_total * 1e3))
    return rows


def run_demo(out="visfm_demo", plots: bool = True, progress: bool = True) -> int:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("--out", "a folder", f"{str(out)!r} is a file")
    print("== visfm demo: closed form -> LM -> iSAM2 on the embedded EuRoC V1_01 data ==")
    code = run_vio_command(None, out=out / "traj.txt", plots=plots, progress=progress)
    print()
    print("== closed-form check: p2o vs o2o on 20 synthetic stereo windows "
          "(5 frames, N_f = 3, sigma_u = 0.3 px, 800 Hz IMU) ==")
    rows = synthetic_table(0)
    print(f"{'solver':8s} {'velocity %':>11s} {'gravity deg':>12s} {'points %':>9s} {'ms/solve':>9s}")
    for name in ("p2o", "o2o"):
        sel = [r for r in rows if r["solver"] == name]
        print(f"{name:8s} {100 * np.mean([r['v_err'] for r in sel]):11.3f} "
              f"{np.mean([r['g_err'] for r in sel]):12.4f} {100 * np.mean([r['p_err'] for r in sel]):9.3f} "
              f"{np.median([r['ms'] for r in sel]):9.3f}")
    backend = resolve(None)
    print("(errors: means; ms/solve: median of the whole call; p2o backend: "
          + ("numba, compiled)" if backend == "numba" else
             "numpy reference -- the compiled kernels are built in the background on a first run, the next "
             "run uses them)"))
    return code
