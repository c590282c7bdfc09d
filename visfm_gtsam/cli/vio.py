"""``visfm vio``: load a recording, run the pipeline with the configuration tree, write the outputs."""

from __future__ import annotations

import sys

import numpy as np

from ..errors import InputError
from ..metrics import ate_rmse
from ._paths import output_path, write_resolved_config

__all__ = ["run_vio_command"]


def run_vio_command(data, *, out="traj.txt", config_file=None, overrides=(), plots=True, progress=True,
                    recording=None, print_fn=print, tracks: str = "auto", calib=None, imu_calib=None) -> int:
    """``visfm vio``: load (tracks / calib / imu_calib as :func:`load_recording`), run, write outputs,
    print a summary; returns the exit code."""
    from ..recording import load_recording
    from ..vio.config import load_vio_config
    from ..vio.pipeline import run_vio
    from .report import summary_lines, write_run

    cfg = load_vio_config(config_file, overrides)
    out = output_path(out)
    # images: the front end runs in its own process while the frames are consumed (one progress bar below)
    rec = load_recording(data, tracks=tracks, calib=calib, imu_calib=imu_calib, stream=True,
                         frontend=cfg.frontend) if recording is None else recording
    cfg = cfg.resolved(rec.imu_noise)
    bar = None
    if progress:
        from tqdm import tqdm

        def bar(it):
            return tqdm(it, total=len(rec.frames), unit="frame", file=sys.stderr, leave=False,
                        desc=f"vio {rec.name}")
    run = run_vio(rec.imu, rec.rig, rec.frames, cfg, progress=bar, prior_offset=rec.time_offset)
    try:
        paths = write_run(run, out, rec.t0_abs, plots=plots)
        paths["config"] = write_resolved_config(cfg, out)
    except OSError as exc:
        raise InputError("--out", "a writable output path", f"{str(out)!r} ({type(exc).__name__}: {exc})") from None
    print_fn(f"{rec.name}: {rec.duration:.1f} s, {len(rec.frames)} frames, {len(rec.rig)} camera(s), "
             f"IMU {len(rec.imu)} samples, tracks: {rec.tracks}")
    print_fn(f"IMU noise: {cfg.imu_noise.describe()}")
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
