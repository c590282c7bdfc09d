"""``visfm demo``: the whole chain on the embedded data.

``visfm demo`` = ``visfm vio`` (:mod:`.vio`) on the embedded EqVIO file (EuRoC V1_01_easy,
first 30 s, inside the gtsam wheel) with default settings, writing its outputs
to a folder, followed by a short closed-form check (p2o vs o2o on synthetic
windows with ground truth).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..backend import resolve
from ..closed_form import NO_GATES, solve_o2o, solve_p2o
from ..errors import InputError
from ..metrics import gravity_error_deg, point_errors, velocity_error
from ..sim import SimSequence, make_rig, walking_trajectory
from .vio import run_vio_command

__all__ = ["run_demo", "synthetic_table"]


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
    code = run_vio_command(None, out=out / "traj.txt", plots=plots, progress=progress)  # defaults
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
             "numpy reference -- `visfm warmup` compiles the kernels once, later runs use them)"))
    return code
