"""Benchmark of the image front end: milliseconds per frame and accuracy, KLT vs ECC, mono vs stereo.

Recipe:

1. Synthetic: a textured plane 3 m away seen by a 752x480 EuRoC-like rig (radtan
   distortion, 11 cm baseline) under constant rotation (0.1, 0.4, 0.05) rad/s and
   velocity (0.4, 0.1, 0.2) m/s at 20 Hz; exact correspondences by ray casting
   (:mod:`visfm_gtsam.sim.planar`); images rendered before timing.
2. Real: the EuRoC folder ``--euroc`` (default tests/data/euroc_v101_static), its
   calibration and IMU; accuracy there is the frame-to-frame motion (the
   platform is at rest) and the stereo epipolar distance.
3. For each tracker (klt, ecc) and mode (mono, stereo): ``FeatureTracker.process``
   timed per frame (median and mean over ``--frames`` frames, the first frame
   included), plus per-stage times from ``tracker.stats.time_s``; each case is
   run ``--repeat`` times and the fastest run reported (a shared machine's load
   only ever adds time).

Prints one table row per case and, on the last line, a JSON object with every
number (``--json`` prints only that line).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from visfm_gtsam.frontend import FeatureTracker, FrontendConfig, epipolar_distance_px, relative_pose
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.types import Camera, Rig, undistort_pixels

K = np.array([[458.654, 0, 367.215], [0, 457.296, 248.375], [0, 0, 1.0]])
DIST = np.array([-0.283, 0.074, 0.0002, 1.8e-5])
DT = 0.05


def _synthetic(n_frames: int, seed: int):
    T1 = np.eye(4)
    T1[0, 3] = 0.11
    rig = Rig((Camera(np.eye(4), K, DIST, 752, 480), Camera(T1, K, DIST, 752, 480)))
    scene = PlanarScene(rig, random_texture(np.random.default_rng(seed)), depth_m=3.0)
    omega, v = np.array([0.1, 0.4, 0.05]), np.array([0.4, 0.1, 0.2])
    pose = constant_twist(omega, v)
    imu = constant_twist_imu(omega, 0.0, (n_frames + 1) * DT)
    frames = [(k * DT, scene.render(k * DT, pose)) for k in range(n_frames)]
    return rig, imu, frames, (scene, pose)


def _euroc(path: Path, n_frames: int):
    from visfm_gtsam.io.euroc import read_euroc
    from visfm_gtsam.io.images import EurocImages

    data = read_euroc(path)
    src = EurocImages(path)
    frames = list(src.frames(0, n_frames))
    return data.rig, data.imu, frames


def _run(rig, imu, frames, config: FrontendConfig, truth=None) -> dict:
    tr = FeatureTracker(rig, config)
    ms, err, motion, epi, prev = [], [], [], [], None
    stereo = config.stereo and len(rig) > 1
    for t, imgs in frames:
        t0 = time.perf_counter()
        tr.process(t, imgs, imu)
        ms.append(1000.0 * (time.perf_counter() - t0))
        ids, uv = tr.pixels(0)
        if prev is not None:
            _, ia, ib = np.intersect1d(prev[0], ids, return_indices=True)
            if truth is not None:
                scene, pose = truth
                err.append(np.linalg.norm(scene.transfer(prev[1][ia], 0, prev[2], 0, t, pose) - uv[ib], axis=1))
            motion.append(np.linalg.norm(prev[1][ia] - uv[ib], axis=1))
        if stereo:
            ids1, uv1 = tr.pixels(1)
            _, ia, ib = np.intersect1d(ids, ids1, return_indices=True)
            R, p = relative_pose(rig[0], rig[1])
            epi.append(epipolar_distance_px(undistort_pixels(rig[0], uv[ia]), undistort_pixels(rig[1], uv1[ib]),
                                            R, p, rig[1].focal_px))
        prev = (ids, uv, t)
    st = tr.stats
    med = lambda a: float(np.median(np.concatenate(a))) if a else float("nan")  # noqa: E731
    return dict(ms_median=float(np.median(ms)), ms_mean=float(np.mean(ms)),
                stage_ms={k: round(1000 * v / len(frames), 2) for k, v in st.time_s.items()},
                track_err_px=med(err), motion_px=med(motion), epipolar_px=med(epi),
                tracks=int(np.mean([len(tr.pixels(0)[0])])), tracked=st.tracked, lost_fb=st.lost_fb,
                lost_track=st.lost_track, rejected_ransac=st.rejected_ransac, stereo_matched=st.stereo_matched,
                stereo_attempted=st.stereo_attempted)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="frames per case (default 40)")
    ap.add_argument("--seed", type=int, default=0, help="texture seed (default 0)")
    ap.add_argument("--euroc", type=Path, default=Path(__file__).resolve().parents[1] / "tests" / "data"
                    / "euroc_v101_static", help="EuRoC ASL folder with images (default: the test data)")
    ap.add_argument("--trackers", default="klt,ecc", help="comma-separated: klt,ecc")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per case; the fastest (lowest median) is reported, the machine may be shared")
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args(argv)
    cases = {"synthetic": _synthetic(args.frames, args.seed)}
    if args.euroc.is_dir():
        cases["euroc"] = (*_euroc(args.euroc, args.frames), None)
    out = {"seed": args.seed, "frames": args.frames, "results": []}
    if not args.json:
        print(f"{'data':10s} {'tracker':7s} {'mode':6s} {'ms med':>7s} {'ms mean':>7s} {'err px':>7s} "
              f"{'motion':>7s} {'epi px':>7s}  stages ms")
    for name, (rig, imu, frames, truth) in cases.items():
        for kind in args.trackers.split(","):
            for mode in ("mono", "stereo"):
                cfg = FrontendConfig(tracker=kind, stereo=(mode == "stereo"))
                r = min((_run(rig, imu, frames, cfg, truth) for _ in range(max(args.repeat, 1))),
                        key=lambda x: x["ms_median"])
                r.update(data=name, tracker=kind, mode=mode, n_frames=len(frames))
                out["results"].append(r)
                if not args.json:
                    print(f"{name:10s} {kind:7s} {mode:6s} {r['ms_median']:7.2f} {r['ms_mean']:7.2f} "
                          f"{r['track_err_px']:7.3f} {r['motion_px']:7.3f} {r['epipolar_px']:7.3f}  {r['stage_ms']}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
