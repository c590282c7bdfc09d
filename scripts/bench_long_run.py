#!/usr/bin/env python
"""Long-run cost of the smoother: a synthetic stereo stream of M minutes, fed in time order.

1. The stream is generated in chunks of ``--chunk`` seconds, so M minutes of
   frames are never held in memory: the walking trajectory of
   :func:`visfm_gtsam.sim.walking_trajectory` (about 1 m/s along x, head
   motion about all axes), landmarks in 10 m slabs along x (the corridor of
   :func:`visfm_gtsam.sim.stream.simulate_stream`: 8 m either side of the
   path, 1.6 m below to 2.5 m above it, none within 1.5 m of it; the same
   landmarks whenever a slab is in view, one seeded generator per slab), the
   stereo VGA rig of :func:`visfm_gtsam.sim.make_rig` at 20 Hz with at most 80
   tracked landmarks per frame (a fixed priority per landmark, as in
   ``simulate_stream``), sigma_u = 0.5 px, and a 200 Hz IMU with the noise
   densities, random walks and biases of ``scripts/vio_synthetic.py``
   (the random walk continues across chunks).  Simulated tracks, no images.
2. :class:`VioSmoother` starts from the true pose and velocity at t = 0
   (zero biases, the default priors of ``from_state``) and gets the IMU and
   frames as they are generated.
3. Recorded per keyframe update: wall time of ``add_frame`` (and its process
   CPU time, which other load on the machine disturbs less); per minute of
   data: median and 95th percentile of those times, the process RSS (VmRSS) at
   the minute's end (the baseline ``rss_start_mb`` is taken after ``warm_up()``
   has loaded the compiled kernels, ~100 MB), the variables held by the
   smoother.  At the end: drift = final
   position error of the online estimate (truth aligned at the first pose, yaw +
   translation) / distance travelled, and the real-time factor = data duration /
   wall time spent in the smoother (the simulation is timed apart).

Prints a table, then ONE JSON object as the last line::

    python scripts/bench_long_run.py --minutes 10 [--smoother fixed_lag|isam2] [--lag 5] [--seed 1] --json
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

import numpy as np

from visfm_gtsam.metrics import drift_errors
from visfm_gtsam.sim import ImuNoise, make_rig, walking_trajectory
from visfm_gtsam.types import Frame
from visfm_gtsam.vio.smoother import SmootherConfig, VioSmoother
from visfm_gtsam.warmup import warm_up

NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_random_walk=1.9e-5, acc_random_walk=3e-3,
                 gyro_bias=(0.01, -0.02, 0.015), acc_bias=(0.05, -0.08, 0.1))
FPS = 20.0
IMU_RATE = 200.0
SIGMA_PX = 0.5
MAX_FEATURES = 80
MAX_RANGE = 15.0
SLAB = 10.0          # m of x per landmark slab
DENSITY = 1.0        # landmarks per m^3 of a slab's box (before the 1.5 m clearance around the path)
ID_STRIDE = 100_000  # landmark id = slab * ID_STRIDE + index


def rss_mb() -> float:
    """Resident set size of this process, MB (VmRSS; the peak from getrusage where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class LongStream:
    """Chunked synthetic stereo stream (see the module doc, step 1)."""

    def __init__(self, seed: int):
        self.seed = seed
        self.traj = walking_trajectory(np.random.default_rng(seed))
        self.rig = make_rig(stereo=True)
        self._rng = np.random.default_rng([seed, 2])
        self._walk_g = np.zeros(3)
        self._walk_a = np.zeros(3)
        self._imu_next = 0  # index of the next IMU sample (t = i / IMU_RATE)
        self._x0 = float(self.traj.position(0.0)[0, 0]) - 6.0  # slab 0 starts 6 m behind the start
        self._slabs: dict = {}

    # ------------------------------------------------------------------ landmarks

    def _slab(self, j: int):
        """(ids, points_w (n, 3), priority (n,)) of slab j: x in [x0 + j SLAB, x0 + (j + 1) SLAB)."""
        if j in self._slabs:
            return self._slabs[j]
        rng = np.random.default_rng([self.seed, 1, j])
        x_lo = self._x0 + j * SLAB
        # the path near the slab (x advances at 0.6-1.4 m/s; 4 Hz samples around the times it is there)
        ts = np.arange(max(0.0, (x_lo - 15.0) / 1.5), (x_lo + SLAB + 15.0) / 0.55 + 0.25, 0.25)
        path = self.traj.position(ts)
        near = np.abs(path[:, 0] - (x_lo + 0.5 * SLAB)) < 0.5 * SLAB + 10.0
        path = path[near] if near.any() else path[:1]
        lo = np.array([x_lo, path[:, 1].min() - 8.0, path[:, 2].min() - 1.6])
        hi = np.array([x_lo + SLAB, path[:, 1].max() + 8.0, path[:, 2].max() + 2.5])
        n = int(DENSITY * np.prod(hi - lo))
        cand = rng.uniform(lo, hi, (n, 3))
        d = np.min(np.linalg.norm(cand[:, None, :2] - path[None, :, :2], axis=2), axis=1)
        keep = d > 1.5
        out = (j * ID_STRIDE + np.flatnonzero(keep), cand[keep], rng.random(int(keep.sum())))
        self._slabs[j] = out
        return out

    def _landmarks(self, x_min: float, x_max: float):
        """Landmarks of the slabs within [x_min - 6, x_max + MAX_RANGE]; slabs behind are forgotten."""
        j0 = int(np.floor((x_min - 6.0 - self._x0) / SLAB))
        j1 = int(np.floor((x_max + MAX_RANGE - self._x0) / SLAB))
        for j in [j for j in self._slabs if j < j0]:
            del self._slabs[j]
        parts = [self._slab(j) for j in range(max(j0, 0), j1 + 1)]
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))

    # ------------------------------------------------------------------ data

    def imu(self, t_end: float):
        """IMU samples from the last one generated up to t_end: (t, gyro, acc), noise and random walk."""
        i1 = int(np.floor(t_end * IMU_RATE + 1e-9)) + 1
        i = np.arange(self._imu_next, i1)
        self._imu_next = i1
        t = i / IMU_RATE
        sq = np.sqrt(IMU_RATE)
        gyro = self.traj.omega_body(t) + np.asarray(NOISE.gyro_bias)
        acc = self.traj.specific_force(t) + np.asarray(NOISE.acc_bias)
        gyro += self._rng.normal(0.0, NOISE.gyro_noise_density * sq, gyro.shape)
        acc += self._rng.normal(0.0, NOISE.acc_noise_density * sq, acc.shape)
        wg = self._walk_g + np.cumsum(self._rng.normal(0.0, NOISE.gyro_random_walk / sq, gyro.shape), axis=0)
        wa = self._walk_a + np.cumsum(self._rng.normal(0.0, NOISE.acc_random_walk / sq, acc.shape), axis=0)
        if t.size:
            self._walk_g, self._walk_a = wg[-1], wa[-1]
        return t, gyro + wg, acc + wa

    def frames(self, k0: int, k1: int) -> list:
        """Frames k0..k1-1 (t = k / FPS): every landmark in front of a camera, in its image and within
        MAX_RANGE; at most MAX_FEATURES of camera 0 by priority (with their stereo partners)."""
        t = np.arange(k0, k1) / FPS
        R_wb, p_wb = self.traj.rotation(t), self.traj.position(t)
        ids, P_w, prio = self._landmarks(float(p_wb[:, 0].min()), float(p_wb[:, 0].max()))
        out = []
        for n in range(t.shape[0]):
            cams, pids, uvs = [], [], []
            for ci, cam in enumerate(self.rig.cameras):
                R_wc = R_wb[n] @ cam.R_imu_cam
                X_c = (P_w - (p_wb[n] + R_wb[n] @ cam.p_imu_cam)) @ R_wc
                z = X_c[:, 2]
                with np.errstate(divide="ignore", invalid="ignore"):
                    uv = X_c[:, :2] / z[:, None] @ cam.K[:2, :2].T + cam.K[:2, 2]
                vis = ((z > 0.3) & (z < MAX_RANGE) & (uv[:, 0] >= 2) & (uv[:, 1] >= 2)
                       & (uv[:, 0] <= cam.width - 3) & (uv[:, 1] <= cam.height - 3))
                cams.append(np.full(int(vis.sum()), ci))
                pids.append(np.flatnonzero(vis))
                uvs.append(uv[vis])
            first = pids[0][np.argsort(prio[pids[0]])][:MAX_FEATURES]
            idx = np.concatenate(pids)
            sel = np.isin(idx, first)
            cam_a = np.concatenate(cams)[sel]
            uv = np.concatenate(uvs)[sel] + self._rng.normal(0.0, SIGMA_PX, (int(sel.sum()), 2))
            xy = np.empty_like(uv)
            for ci, cam in enumerate(self.rig.cameras):
                m = cam_a == ci
                uv[m] = np.clip(uv[m], 0, [cam.width - 1, cam.height - 1])
                xy[m] = (uv[m] - cam.K[:2, 2]) / np.diag(cam.K)[:2]
            out.append(Frame(float(t[n]), cam_a, ids[idx[sel]], xy))
        return out


def _pct(x, q) -> float:
    return float(np.percentile(x, q)) if len(x) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--smoother", choices=("fixed_lag", "isam2"), default="fixed_lag")
    ap.add_argument("--lag", type=float, default=None, help="fixed-lag window, s (default: SmootherConfig's)")
    ap.add_argument("--lag-keyframes", type=int, default=None, help="fixed-lag window in keyframes instead")
    ap.add_argument("--max-lag-factor", type=float, default=None,
                    help="SmootherConfig.max_lag_factor (1: keyframes leave at the lag; default: SmootherConfig's)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--chunk", type=float, default=10.0, help="seconds of data generated at a time")
    ap.add_argument("--json", action="store_true", help="print the JSON summary as the last line")
    args = ap.parse_args(argv)
    if args.minutes <= 0 or args.chunk <= 0:
        ap.error("--minutes and --chunk must be positive")
    window = {} if args.max_lag_factor is None else {"max_lag_factor": args.max_lag_factor}
    if args.smoother == "isam2":
        if args.lag is not None or args.lag_keyframes is not None or window:
            ap.error("--lag / --lag-keyframes / --max-lag-factor only apply to --smoother fixed_lag")
        config = SmootherConfig(pixel_sigma=SIGMA_PX, lag=None)
    elif args.lag_keyframes is not None:
        if args.lag is not None:
            ap.error("give --lag or --lag-keyframes, not both")
        config = SmootherConfig(pixel_sigma=SIGMA_PX, lag=None, lag_keyframes=args.lag_keyframes, **window)
    else:
        config = SmootherConfig(pixel_sigma=SIGMA_PX, **window) if args.lag is None else \
            SmootherConfig(pixel_sigma=SIGMA_PX, lag=args.lag, **window)

    warm_up()  # load the compiled kernels now: ~100 MB of RSS that is not the smoother's
    duration = 60.0 * args.minutes
    n_frames = int(np.floor(duration * FPS + 1e-9)) + 1
    stream = LongStream(args.seed)
    traj = stream.traj
    t_sim = 0.0
    t_vio = 0.0
    clock = time.perf_counter()
    t_imu, gyro, acc = stream.imu(args.chunk + 0.1)
    t_sim += time.perf_counter() - clock
    clock = time.perf_counter()
    sm = VioSmoother.from_state(stream.rig, 0.0, traj.rotation(0.0)[0], traj.position(0.0)[0],
                                traj.velocity(0.0)[0], np.zeros(3), np.zeros(3), config=config)
    sm.add_imu(t_imu, gyro, acc)
    t_vio += time.perf_counter() - clock
    p_est = np.empty((n_frames, 3))
    v_est = np.empty((n_frames, 3))
    minutes: list = []
    upd: list = []      # wall time of each keyframe update (FrameEstimate.update_time), s
    upd_cpu: list = []  # process CPU time of the same calls, s (less sensitive to other load on the machine)
    per_chunk = int(round(args.chunk * FPS))
    n_min = int(np.ceil(args.minutes - 1e-9))
    rss0 = rss_mb()
    k = 1
    p_est[0] = traj.position(0.0)[0]
    v_est[0] = traj.velocity(0.0)[0]
    while k < n_frames:
        k1 = min(k + per_chunk, n_frames)
        clock = time.perf_counter()
        frames = stream.frames(k, k1)
        t_imu, gyro, acc = stream.imu(min(k1 / FPS + 0.1, duration + 0.1))
        t_sim += time.perf_counter() - clock
        clock = time.perf_counter()
        sm.add_imu(t_imu, gyro, acc)
        t_vio += time.perf_counter() - clock
        for f in frames:
            clock, cpu = time.perf_counter(), time.process_time()
            est = sm.add_frame(f.t, f.cam, f.point_id, f.xy)
            t_vio += time.perf_counter() - clock
            p_est[k] = est.p_w
            v_est[k] = est.v_w
            if est.keyframe:
                upd.append(est.update_time)
                upd_cpu.append(time.process_time() - cpu)
            end_of_minute = (k % int(60 * FPS) == 0) or k == n_frames - 1
            if end_of_minute and len(minutes) < n_min:
                minutes.append(dict(minute=len(minutes) + 1, t=f.t, keyframes=len(upd),
                                    median_ms=1000 * _pct(upd, 50), p95_ms=1000 * _pct(upd, 95),
                                    cpu_median_ms=1000 * _pct(upd_cpu, 50), cpu_p95_ms=1000 * _pct(upd_cpu, 95),
                                    max_ms=1000 * max(upd) if upd else float("nan"), rss_mb=rss_mb(),
                                    variables=sm.n_variables(), landmarks=est.n_landmarks))
                upd, upd_cpu = [], []
            k += 1
    t = np.arange(n_frames) / FPS
    R_0 = traj.rotation(0.0)[0]  # the smoother starts at the true state: the alignment is the identity
    e = drift_errors(p_est, v_est, R_0, traj.position(t), traj.velocity(t), R_0)
    kfs = sm.keyframe_states()
    summary = {
        "update_ms_median": [round(m["median_ms"], 2) for m in minutes],
        "update_ms_p95": [round(m["p95_ms"], 2) for m in minutes],
        "rss_mb": [round(m["rss_mb"], 1) for m in minutes],
        "drift_percent": round(100 * e["drift_fraction"], 3),
        "real_time_factor": round(duration / t_vio, 2),
        "smoother": args.smoother,
        "lag_s": config.lag, "lag_keyframes": config.lag_keyframes,
        "max_lag_factor": config.window_factor(len(stream.rig)),
        "minutes": args.minutes, "seed": args.seed,
        "distance_m": round(e["distance"], 1), "drift_m": round(e["drift"], 3),
        "velocity_rms": round(e["velocity_rms"], 4), "ate_online_m": round(e["ate"], 3),
        "update_cpu_ms_median": [round(m["cpu_median_ms"], 2) for m in minutes],
        "update_cpu_ms_p95": [round(m["cpu_p95_ms"], 2) for m in minutes],
        "variables": [m["variables"] for m in minutes],
        "rss_start_mb": round(rss0, 1),
        "keyframes": sm.stats["keyframes"], "keyframe_states": len(kfs), "resets": sm.stats["resets"],
        "landmarks_added": sm.stats["landmarks_added"],
        "smoother_s": round(t_vio, 1), "simulation_s": round(t_sim, 1),
    }
    lag = (f"lag {config.lag:g} s" if config.lag is not None else
           f"lag {config.lag_keyframes} keyframes" if config.lag_keyframes is not None else "full")
    print(f"# {args.smoother} ({lag}), {args.minutes:g} min, seed {args.seed}")
    print("| minute | keyframes | median ms | p95 ms | max ms | CPU median ms | CPU p95 ms | RSS MB | variables | "
          "landmarks |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in minutes:
        print(f"| {m['minute']} | {m['keyframes']} | {m['median_ms']:.1f} | {m['p95_ms']:.1f} | {m['max_ms']:.1f} | "
              f"{m['cpu_median_ms']:.1f} | {m['cpu_p95_ms']:.1f} | {m['rss_mb']:.0f} | {m['variables']} | "
              f"{m['landmarks']} |")
    print(f"distance {e['distance']:.1f} m, final drift {e['drift']:.3f} m ({100 * e['drift_fraction']:.2f} %), "
          f"velocity RMS {e['velocity_rms']:.4f} m/s, ATE online {e['ate']:.3f} m, resets {sm.stats['resets']}, "
          f"smoother {t_vio:.1f} s ({duration / t_vio:.1f}x real time), simulation {t_sim:.1f} s")
    if args.json:
        print(json.dumps(summary))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
