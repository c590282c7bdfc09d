#!/usr/bin/env python
"""Render a sequence as an EuRoC ASL folder (images, IMU, calibration, ground truth) that every
``visfm`` command reads like a real recording.

    python scripts/render_sequence.py FOLDER [--motion flight|walking|running|head] [--duration S]
        [--seed N] [--fps HZ] [--imu-rate HZ] [--scale F] [--row-time S] [--fisheye] [--overwrite]

The rig is EuRoC-like (752 x 480 x ``--scale``, EuRoC's intrinsics and radtan distortion, 11 cm
stereo baseline; ``--fisheye``: 512 x 512 equidistant, ~190 deg diagonal); the IMU noise and
biases EuRoC-like (:data:`visfm_gtsam.sim.rendered.EUROC_LIKE_IMU`).  Deterministic with the seed.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from visfm_gtsam.sim.rendered import euroc_like_rig, render_sequence
from visfm_gtsam.types import Camera, Rig


def fisheye_rig() -> Rig:
    """A TUM-VI-like stereo fisheye: 512 x 512, f = 191 px, equidistant, on the EuRoC-like extrinsics."""
    K = np.array([[190.98, 0.0, 254.93], [0.0, 190.98, 256.90], [0.0, 0.0, 1.0]])
    return Rig(tuple(Camera(c.T_imu_cam, K=K, dist=[0.0034, 0.0007, -0.0020, 0.0002], width=512, height=512,
                            model="equidistant") for c in euroc_like_rig().cameras))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--motion", default="flight", choices=("flight", "walking", "running", "head"))
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fps", type=float, default=20.0)
    ap.add_argument("--imu-rate", type=float, default=200.0)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--row-time", type=float, default=0.0, help="rolling-shutter readout per row, s")
    ap.add_argument("--fisheye", action="store_true")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    rig = fisheye_rig() if args.fisheye else euroc_like_rig(scale=args.scale, row_time=args.row_time)
    t = time.perf_counter()
    path = render_sequence(args.folder, motion=args.motion, duration=args.duration, fps=args.fps,
                           imu_rate=args.imu_rate, rig=rig, seed=args.seed, overwrite=args.overwrite)
    print(f"{path}: {args.duration:g} s of {args.motion}, {len(rig)} cameras, rendered in "
          f"{time.perf_counter() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
