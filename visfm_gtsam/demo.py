"""``visfm demo``: the solvers on synthetic windows with ground truth.

Returns an exit code; prints a small table.  (Later stages extend the demo to
the embedded real data and the whole pipeline.)
"""

from __future__ import annotations

import numpy as np

from .closed_form import NO_GATES, solve_o2o, solve_p2o
from .metrics import gravity_error_deg, point_errors, velocity_error
from .sim import SimSequence, make_rig, walking_trajectory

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


def run_demo(seed: int = 0) -> int:
    rows = synthetic_table(seed)
    print("synthetic stereo windows: 5 frames, N_f = 3, sigma_u = 0.3 px, IMU 800 Hz (mean over windows)")
    print(f"{'solver':8s} {'velocity %':>11s} {'gravity deg':>12s} {'points %':>9s} {'ms/solve':>9s}")
    for name in ("p2o", "o2o"):
        sel = [r for r in rows if r["solver"] == name]
        print(f"{name:8s} {100 * np.mean([r['v_err'] for r in sel]):11.3f} "
              f"{np.mean([r['g_err'] for r in sel]):12.4f} {100 * np.mean([r['p_err'] for r in sel]):9.3f} "
              f"{np.median([r['ms'] for r in sel]):9.3f}")
    return 0
