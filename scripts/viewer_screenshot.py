#!/usr/bin/env python
"""The README's screenshot: the Rerun viewer on a recording of ``visfm vio`` on a rendered flight.

1. A rendered flight (EuRoC-like stereo rig, 752 x 480, 20 Hz, 200 Hz IMU, ground truth;
   :func:`visfm_gtsam.sim.rendered.render_sequence`, ``--seed``) in ``WORK/flight``, unless
   ``--folder`` names an ASL folder.
2. ``visfm vio WORK/flight --out WORK/traj.txt --rerun WORK/run.rrd`` (its library call,
   :func:`visfm_gtsam.cli.vio.run_vio_command`; the default decimation).
3. Rerun's own native viewer, started headless (``rerun.Viewer.spawn(headless=True)``: no window,
   rendered off-screen by whatever Vulkan device there is; on a machine without a GPU, Mesa's
   software rasteriser lavapipe, Debian/Ubuntu package ``mesa-vulkan-drivers``), opens the
   recording with the layout the recording carries (:func:`visfm_gtsam.viewer.default_blueprint`;
   the 3-D view's eye is the viewer's own choice), its time cursor is put ``--at`` seconds into the
   run (the dataset clock; default: the end, where the final trajectory and the aligned ground truth
   are drawn), and the viewer takes the screenshot itself.

The picture is the viewer's own rendering of the file, nothing drawn by this script.  Writes
``--png`` (default ``docs/figures/viewer_flight.png``) and ``WORK/run.rrd``; prints the commands to
record and view the same run::

    python scripts/viewer_screenshot.py [--work /tmp/viewer_shot] [--folder ASL] [--duration 10]
        [--seed 0] [--at S] [--size 1600x900] [--max-size 1600] [--png docs/figures/viewer_flight.png]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.cli.vio import run_vio_command
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim.rendered import render_sequence
from visfm_gtsam.viewer import TIMELINE, read_recording, require_rerun

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/viewer_shot")
    ap.add_argument("--folder", default=None, help="an ASL folder with images (default: render a flight)")
    ap.add_argument("--duration", type=float, default=10.0, help="rendered flight length, s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--at", type=float, default=None, help="time cursor, s from the start of the data "
                                                             "(default: the end of the recording)")
    ap.add_argument("--size", default="1600x900", help="viewer window, logical points")
    ap.add_argument("--max-size", type=int, default=1600, help="longest side of the PNG, px")
    ap.add_argument("--port", type=int, default=9878, help="the headless viewer's gRPC port")
    ap.add_argument("--wait", type=float, default=15.0, help="s to let the viewer load and settle")
    ap.add_argument("--reuse", action="store_true", help="use WORK/run.rrd and WORK/traj.txt if they exist")
    ap.add_argument("--png", default=str(ROOT / "docs" / "figures" / "viewer_flight.png"))
    args = ap.parse_args(argv)
    rr = require_rerun()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    folder = Path(args.folder) if args.folder else work / "flight"
    if args.folder is None and not (folder / "mav0").is_dir():
        render_sequence(folder, motion="flight", duration=args.duration, seed=args.seed)
    rrd = work / "run.rrd"
    if not (args.reuse and rrd.is_file() and (work / "traj.txt").is_file()):
        code = run_vio_command(str(folder), out=str(work / "traj.txt"), plots=False, progress=False, rerun=str(rrd))
        if code != 0:
            raise SystemExit(f"visfm vio exited with {code}")
    # the time cursor: the logged image frame nearest to --at on the dataset clock, or the last row
    t0_abs = load_recording(folder).t0_abs
    d = read_recording(rrd)
    if args.at is None:
        at_ns = int(max(e.times.max() for e in d.values() if len(e)))
    else:
        img = d["/world/imu/cam0/image"].times
        at_ns = int(img[np.argmin(np.abs(img - (args.at + t0_abs) * 1e9))])
    png = Path(args.png)
    png.parent.mkdir(parents=True, exist_ok=True)
    with rr.Viewer.spawn(headless=True, port=args.port, hide_welcome_screen=True,
                         extra_args=["--window-size", args.size]) as view:
        view.open(str(rrd))
        time.sleep(args.wait)
        view.set_time(TIMELINE, timestamp=np.datetime64(at_ns, "ns"), play_state="paused")
        time.sleep(3.0)
        png.write_bytes(view.take_screenshot(max_size=args.max_size))
        view.quit()
    print(f"wrote {png} (Rerun's viewer on {rrd}, time cursor at {at_ns * 1e-9 - t0_abs:.2f} s)")
    print(f"record: visfm vio {folder} --out {work / 'traj.txt'} --rerun {rrd}")
    print(f"view:   rerun {rrd}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
