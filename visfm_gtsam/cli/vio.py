"""``visfm vio``: load a recording, run the pipeline with the configuration tree, write the outputs."""

from __future__ import annotations

import sys

import numpy as np

from ..errors import InputError, VisfmError
from ..metrics import ate_rmse
from ._paths import output_path, write_resolved_config

__all__ = ["run_vio_command"]


def _load_kernels() -> None:
    """Load the compiled p2o kernels from numba's cache now, when the automatic backend is numba (the
    initialisation would load them at its first window); nothing on a cold cache or another backend."""
    from ..backend import resolve

    if resolve(None) == "numba":
        from ..warmup import warm_up

        warm_up()


def _import_plotting() -> None:
    """Import matplotlib (Agg) for the plots written at the end; run in a thread while the front end starts
    and the frames arrive (the main thread mostly waits then), it takes ~0.3 s off the end of the command."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
    except Exception:  # noqa: BLE001 -- a failed import is raised where the plots are drawn, not in this thread
        pass


def run_vio_command(data, *, out="traj.txt", config_file=None, overrides=(), plots=True, progress=True,
                    recording=None, print_fn=print, tracks: str = "auto", calib=None, imu_calib=None,
                    strict: bool = False, max_imu_gap=None, cameras=None, rerun=None, rerun_every: int = 4) -> int:
    """``visfm vio``: load (tracks / calib / imu_calib / strict / max_imu_gap / cameras as
    :func:`load_recording`), run, write outputs, print a summary; returns the exit code.

    An error while the frames are read (e.g. a damaged image with ``strict``) ends the run there:
    what was estimated so far is written, marked partial (``# partial: stopped at t = ... s:
    <reason>`` in the TUM files, a line of the summary), and the error is raised after it.
    rerun: a .rrd file to record the run into, "" to open a viewer, None for none; rerun_every: log the
    images and tracks every this many frames (:mod:`visfm_gtsam.viewer`)."""
    from ..config import load_section
    from ..frontend.config import FrontendConfig
    from ..recording import load_recording

    out = output_path(out)
    if rerun is not None:
        from ..viewer import ViewerConfig, require_rerun

        require_rerun(spawn=not rerun)
        viewer_cfg = ViewerConfig(image_every=rerun_every)
    # images: the front end runs in its own process while the frames are consumed (one progress bar below).
    # It starts first, with the tree's frontend section; the rest of the tree and the smoother's modules
    # (gtsam, scipy: ~0.4 s) load while it opens the source and tracks the first frames.
    if recording is None:
        frontend = load_section(FrontendConfig, "frontend", config_file, overrides)
        rec = load_recording(data, tracks=tracks, calib=calib, imu_calib=imu_calib, stream=True,
                             frontend=frontend, strict=strict, max_imu_gap=max_imu_gap, cameras=cameras)
    else:
        rec = recording
    start = getattr(rec.frames, "start", None)
    if start is not None:
        start()
    try:  # a failure before the frames are consumed stops the front-end process
        from ..vio.config import load_vio_config
        from ..vio.pipeline import run_vio
        from .report import recording_warnings, summary_lines, write_run

        cfg = load_vio_config(config_file, overrides)
        if plots:
            import threading

            threading.Thread(target=_import_plotting, name="visfm-import-matplotlib", daemon=True).start()
        cfg = cfg.resolved(rec.imu_noise, imu=rec.imu)
        if start is not None:
            _load_kernels()
        bar = None
        if progress:
            from tqdm import tqdm

            def bar(it):
                return tqdm(it, total=len(rec.frames), unit="frame", file=sys.stderr, leave=False,
                            desc=f"vio {rec.name}")
        stop: dict = {}

        def frames():
            try:
                for f in rec.frames:
                    stop["t"] = f.t
                    yield f
            except VisfmError as exc:  # the run ends here; its estimates are written, then the error is raised
                stop["error"] = exc

        logger = None
        if rerun is not None:
            from ..viewer import RunLogger

            logger = RunLogger.for_recording(rec, rerun or None, spawn=not rerun, config=viewer_cfg)
        try:
            run = run_vio(rec.imu, rec.rig, frames(), cfg, progress=bar, prior_offset=rec.time_offset,
                          observer=logger)
        finally:
            if logger is not None:
                logger.close()
    except BaseException:
        if start is not None:
            rec.frames.close()
        raise
    partial = None
    if "error" in stop:
        partial = f"stopped at t = {stop.get('t', 0.0):.3f} s: {stop['error']}"
    try:
        paths = write_run(run, out, rec.t0_abs, plots=plots, partial=partial)
        paths["config"] = write_resolved_config(cfg, out)
    except OSError as exc:
        raise InputError("--out", "a writable output path", f"{str(out)!r} ({type(exc).__name__}: {exc})") from None
    print_fn(f"{rec.name}: {rec.duration:.1f} s, {len(rec.frames)} frames, {len(rec.rig)} camera(s), "
             f"IMU {len(rec.imu)} samples, tracks: {rec.tracks}")
    print_fn(f"IMU noise: {cfg.imu_noise.describe()}")
    for line in summary_lines(run):
        print_fn(line)
    for w in recording_warnings(rec.skipped, rec.blackouts):
        print_fn(f"warning: {w}")
    if partial is not None:
        print_fn(f"partial run: {partial}")
    if rec.truth is not None and run.estimates:
        t = np.array([e.t for e in run.estimates])
        p_online = np.array([e.p_w for e in run.estimates])
        p_final = run.smoothed.p_w if run.smoothed is not None else p_online
        ok = (t >= rec.truth.t_start) & (t <= rec.truth.t_end)
        if ok.sum() > 2:
            p_true = rec.truth.at(t[ok]).p_w
            print_fn(f"ATE against the ground truth (yaw + translation alignment): final estimate "
                     f"{ate_rmse(p_final[ok], p_true):.3f} m, online {ate_rmse(p_online[ok], p_true):.3f} m")
    print_fn("outputs: " + ", ".join(str(v) for v in paths.values()) + (f", {rerun}" if rerun else ""))
    if "error" in stop:
        raise stop["error"]
    return 0 if run.init.policy is not None else 1
