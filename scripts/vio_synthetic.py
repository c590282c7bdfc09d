#!/usr/bin/env python
"""End-to-end VIO on the synthetic 30 s walking stream, against its ground truth.

The stream of the end-to-end tests (``tests/test_vio.py``): walking-like
motion through a static landmark field, 20 Hz frames with tracks that enter and
leave view, a noisy and biased 200 Hz IMU (ADIS16448-like densities, constant
biases 0.01-0.02 rad/s and 0.05-0.1 m/s^2), sigma_u = 0.5 px.  For a stereo
global-shutter rig and a single rolling-shutter camera it prints the final
position drift (aligned at the first pose: yaw + translation, the VIO gauge)
relative to the distance travelled, the velocity RMS error and the ATE after a
yaw + translation fit (online and final estimates), and the run time.

    python scripts/vio_synthetic.py [--seed 1] [--duration 30]
"""

from __future__ import annotations

import argparse

import numpy as np

from visfm_gtsam.vio.smoother import SmootherConfig
from visfm_gtsam.metrics import ate_rmse, drift_errors
from visfm_gtsam.vio.config import InitConfig, VioConfig
from visfm_gtsam.vio.pipeline import run_vio
from visfm_gtsam.sim import ImuNoise, make_rig
from visfm_gtsam.sim.stream import simulate_stream

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    print("| rig | distance m | final drift m | drift % | velocity RMS m/s | ATE online m | ATE final m | "
          "init at s | real time x |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, stereo, row_time, frames in (("stereo, global shutter", True, 0.0, 7),
                                           ("mono, rolling shutter", False, 2e-5, 10)):
        s = simulate_stream(np.random.default_rng(args.seed), duration=args.duration, sigma_px=0.5, imu_noise=NOISE,
                            rig=make_rig(stereo=stereo, row_time=row_time))
        cfg = VioConfig(init=InitConfig(static_init=False, window_frames=frames, window_stride=3, grow_frames=()),
                        smoother=SmootherConfig(pixel_sigma=0.5))
        run = run_vio(s.imu, s.rig, s.frames, cfg)
        est = run.estimates
        t = np.array([e.t for e in est])
        R_true, p_true = s.pose(t)
        e = drift_errors([x.p_w for x in est], [x.v_w for x in est], est[0].R_wb, p_true, s.velocity(t), R_true[0])
        print(f"| {name} | {e['distance']:.1f} | {e['drift']:.3f} | {100 * e['drift_fraction']:.2f} | "
              f"{e['velocity_rms']:.4f} | {e['ate']:.3f} | {ate_rmse(run.smoothed.p_w, p_true):.3f} | "
              f"{run.init.t:.2f} | {run.real_time_factor:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
