#!/usr/bin/env python
"""Re-sample the IMU of a rendered folder: the same images, another clock offset or IMU grade.

    python scripts/imu_variant.py SRC DST [--noise-scale X] [--time-offset S] [--seed N] [--wrong-noise]
        [--link symlink|hardlink|copy] [--overwrite]

SRC: a folder written by ``scripts/render_sequence.py`` (``render_sequence``).  DST gets the same
camera folders (images linked, not copied), an IMU sampled from the same motion with every density
and random walk times ``--noise-scale`` (10: consumer grade), its clock ``--time-offset`` s ahead
of the cameras' (Kalibr's sign, t_imu = t_cam + offset; stated nowhere in DST's calibration), the
ground truth on the IMU clock, and ``variant.json`` (the parameters).  ``imu0/sensor.yaml`` states
the noise used, or with ``--wrong-noise`` EuRoC's ADIS16448.  ``--seed``: the IMU draws (default:
SRC's own, i.e. its noise realisation).  See :func:`visfm_gtsam.sim.variants.imu_variant`.
"""

from __future__ import annotations

import argparse
import sys

from visfm_gtsam.errors import InputError
from visfm_gtsam.sim.variants import LINK_MODES, imu_variant, read_variant


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="folder written by render_sequence")
    ap.add_argument("dst", help="the variant's folder")
    ap.add_argument("--noise-scale", type=float, default=1.0, help="factor on the IMU noise (default 1)")
    ap.add_argument("--time-offset", type=float, default=0.0, metavar="S",
                    help="IMU clock ahead of the cameras', s (t_imu = t_cam + S; default 0)")
    ap.add_argument("--seed", type=int, default=None, help="seed of the IMU draws (default: the source's)")
    ap.add_argument("--wrong-noise", action="store_true", help="state EuRoC's noise in imu0/sensor.yaml")
    ap.add_argument("--link", choices=LINK_MODES, default="symlink", help="how the images are shared")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    try:
        path = imu_variant(args.src, args.dst, noise_scale=args.noise_scale, time_offset=args.time_offset,
                           seed=args.seed, state_noise=not args.wrong_noise, link=args.link,
                           overwrite=args.overwrite)
    except InputError as exc:
        print(f"imu_variant: error: {exc}", file=sys.stderr)
        return 2
    v = read_variant(path)
    print(f"{path}: IMU noise x{v.noise_scale:g} ({'stated' if v.state_noise else 'EuRoC noise stated'}), "
          f"time offset {v.time_offset * 1e3:+.1f} ms, seed {v.seed}, images by {v.link}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
