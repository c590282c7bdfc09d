#!/usr/bin/env python
"""What each quality gate thresholds, measured on the scenes its default was set on.

The defaults of :class:`visfm_gtsam.QualityGates` (the rule and the reasoning
behind each: ``visfm_gtsam/closed_form/gates.py``) are checked here against
the numbers the closed form computes about itself:

1. Scenes: the paper's set-up (800 Hz IMU with 1.7e-4 rad/s/sqrt(Hz) and
   2e-3 m/s^2/sqrt(Hz) white noise, stereo or mono VGA at 30 Hz, windows of
   5 frames every 3rd frame, 100 points at 1-15 m, 0.3 or 1 px pixel noise):
   windows of a 13 s walking sequence (:func:`walking_trajectory`, evenly
   spread starts; other window lengths where named), the named scenes of
   :mod:`visfm_gtsam.sim.degenerate` (static, constant velocity, pure rotation,
   planar -- varying horizontal acceleration without rotation --, all points
   on one ray, few points), broken inputs on good stereo walking windows (the
   IMU clock 30 ms late, accelerometer x 1.3, gyroscope x -1, a mirrored
   image, 20 % of the tracks with wrong matches), and the real EuRoC V1_01
   windows of ``visfm init`` (embedded data, 15 frames every 3rd at 20 Hz,
   gyroscope bias estimated by the closed form as ``visfm init`` does).
   The biased model's walking windows carry a true accelerometer bias of
   |b_a| = 0.18 m/s^2.  Every random draw comes from a generator seeded from
   ``--seed`` and the scene's label.
2. Per window: ``solve_p2o(window, gates=NO_GATES)`` (so that no gate changes
   what is measured) and the quantity the gate compares with its threshold --
   counts of frames and points, ``diagnostics.rotation_deg``,
   ``rotation_axes_deg``, ``parallax_deg``, ``acc_excitation``, ``cond`` (6x6
   unbiased or 9x9 biased system), ``|acc_bias|``, ``cheirality``, and the
   relative deviation of ``|gravity_unconstrained|`` from 9.81 -- with the
   errors against the ground truth; then the same window with the default
   gates, whose statuses are the last column.
3. Per gate one table: scene, windows, min / median / max of the measured
   quantity, the default threshold, how many windows that gate alone passes,
   median errors, and the statuses with every default gate on; then a few
   lines that split the windows at the threshold.

The last line is one JSON object: per gate and scene [n, min, median, max, passed].

    python scripts/gate_calibration.py [--windows 30] [--seed 0] [--quick] [--skip-real]
"""

from __future__ import annotations

import argparse
import json
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from visfm_gtsam import DEFAULT_GATES, NO_GATES, ImuData, Observations, Window, solve_p2o
from visfm_gtsam.backend import numba_available, resolve
from visfm_gtsam.closed_form.gates import BASELINE_MIN_M
from visfm_gtsam.closed_form.gyro_bias import estimate_gyro_bias
from visfm_gtsam.metrics import gravity_error_deg, velocity_error
from visfm_gtsam.recording import load_recording
from visfm_gtsam.sim import ImuNoise, SimSequence, corrupt_tracks, make_rig, walking_trajectory
from visfm_gtsam.sim.degenerate import degenerate_scene
from visfm_gtsam.warmup import warm_up

GAMMA = 9.81
NOISE = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3)
NOISE_ACC_BIAS = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, acc_bias=(0.08, -0.1, 0.12))
NOISE_GYRO_BIAS = ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=2e-3, gyro_bias=(0.005, 0.0, 0.0))
NOISE_FREE = ImuNoise()
SEQ_DURATION = 13.0
V101_T = tuple(range(6, 28))


# ------------------------------------------------------------------------------------------ windows


@dataclass
class Sample:
    """One window: the solve without gates, the default-gate status, the truth (None for real data)."""

    res: object
    status: str
    truth: object
    multi: bool


@dataclass(frozen=True)
class Case:
    """A scene: ``make(i, rng) -> (Window, truth or None, gyro_bias or None)`` for window i."""

    label: str
    make: Callable
    acc_bias: bool = False
    gravity: float | None = GAMMA
    real: bool = False


_SEQUENCES: dict = {}


def _sequence(stereo: bool, noise: ImuNoise, seed: int) -> SimSequence:
    key = (stereo, noise, seed)
    if key not in _SEQUENCES:
        _SEQUENCES[key] = SimSequence(walking_trajectory(np.random.default_rng(seed + 1)), make_rig(stereo=stereo),
                                      duration=SEQ_DURATION, imu_rate=800.0, imu_noise=noise,
                                      rng=np.random.default_rng(seed + 2))
    return _SEQUENCES[key]


@dataclass
class Setup:
    """Window makers of the scenes: n windows per synthetic scene, the real windows at v101_times (s)."""

    n: int
    seed: int
    v101_times: tuple = V101_T
    cache: dict = field(default_factory=dict)

    def starts(self, seq: SimSequence, n_frames: int, stride: int) -> np.ndarray:
        """Evenly spread first frames, 3 frames clear of either end (room for a 30 ms IMU shift)."""
        last = seq.window_starts(n_frames, stride)[-1] - 3
        return np.linspace(3, last, self.n).round().astype(int)

    def walking(self, stereo=True, sigma_px=0.3, n_frames=5, stride=3, n_points=100, noise=NOISE, edit=None):
        def make(i, rng):
            seq = _sequence(stereo, noise, self.seed)
            sw = seq.window(int(self.starts(seq, n_frames, stride)[i]), n_frames, stride, rng=rng,
                            sigma_px=sigma_px, n_points=n_points)
            w = sw.window if edit is None else edit(sw.window, rng)
            return w, sw.truth, None
        return make

    def scene(self, name, stereo, sigma_px=0.3, noise=NOISE):
        def make(i, rng):
            sw = degenerate_scene(name, stereo=stereo, rng=rng, sigma_px=sigma_px, imu_noise=noise,
                                  start=10 + (7 * i) % 50)
            return sw.window, sw.truth, None
        return make

    def v101(self):
        def make(i, rng):
            if "v101" not in self.cache:
                self.cache["v101"] = load_recording()
            w = self.cache["v101"].window(float(self.v101_times[i]))
            return w, None, estimate_gyro_bias(w, gates=NO_GATES).gyro_bias
        return make


def time_offset(w, rng):
    imu = w.imu
    return Window(ImuData(imu.t + 0.03, imu.gyro, imu.acc), w.rig, w.obs, w.t0)


def acc_scale(w, rng):
    imu = w.imu
    return Window(ImuData(imu.t, imu.gyro, 1.3 * imu.acc), w.rig, w.obs, w.t0)


def gyro_sign(w, rng):
    imu = w.imu
    return Window(ImuData(imu.t, -imu.gyro, imu.acc), w.rig, w.obs, w.t0)


def mirrored(w, rng):
    o = w.obs
    return w.with_obs(Observations(o.t, o.cam, o.point_id, -o.xy, o.frame_t))


def wrong_matches(w, rng):
    return corrupt_tracks(w, 0.2, rng)[0]


def run_case(case: Case, setup: Setup) -> list[Sample]:
    key = (case.label, case.acc_bias, case.gravity)
    if key in setup.cache:
        return setup.cache[key]
    n = len(setup.v101_times) if case.real else setup.n
    rng = np.random.default_rng([setup.seed, zlib.crc32(case.label.encode())])
    out = []
    for i in range(n):
        w, truth, bg = case.make(i, rng)
        kw = dict(acc_bias=case.acc_bias, gravity=case.gravity, gyro_bias=bg)
        res = solve_p2o(w, gates=NO_GATES, **kw)
        status = solve_p2o(w, **kw).status.value
        out.append(Sample(res, status, truth, w.rig.baseline > BASELINE_MIN_M))
    setup.cache[key] = out
    return out


# ------------------------------------------------------------------------------------- quantities


def g_dev(s: Sample) -> float:
    g = s.res.diagnostics.gravity_unconstrained
    return abs(float(np.linalg.norm(g)) - GAMMA) / GAMMA


def _err(fn):
    def f(s: Sample):
        if s.truth is None or not np.all(np.isfinite(s.res.v0)):
            return float("nan")
        return fn(s)
    return f


METRICS = {
    "v err m/s": _err(lambda s: float(np.linalg.norm(s.res.v0 - s.truth.v0))),
    "v err %": _err(lambda s: 100 * velocity_error(s.res.v0, s.truth.v0)
                    if np.linalg.norm(s.truth.v0) > 0.1 else float("nan")),
    "g err deg": _err(lambda s: gravity_error_deg(s.res.g0, s.truth.g0)),
    "b_a err m/s^2": _err(lambda s: float(np.linalg.norm(s.res.acc_bias - s.truth.acc_bias))),
    "cond": lambda s: s.res.diagnostics.cond,
}


@dataclass(frozen=True)
class Gate:
    """A gate: its field, what it measures, whether a value passes it, the cases and extra columns."""

    field: str
    title: str
    measure: Callable
    passes: Callable
    cases: tuple
    extras: tuple = ("v err %", "g err deg")
    splits: tuple = ()          # (description, metric, restrict to labels or None)
    threshold: str | None = None


def _at_least(name):
    return lambda x, s, c: x >= getattr(DEFAULT_GATES, name)


def _at_most(name):
    return lambda x, s, c: x <= getattr(DEFAULT_GATES, name)


def gates(st: Setup, real: bool) -> list[Gate]:
    W, S = st.walking, st.scene
    v101 = (Case("EuRoC V1_01 2.1 s mono (real)", st.v101(), real=True),) if real else ()
    wk_s03 = Case("walking stereo 0.3 px", W(True, 0.3))
    wk_s1 = Case("walking stereo 1 px", W(True, 1.0))
    wk_m03 = Case("walking mono 0.3 px", W(False, 0.3))
    wk_m1 = Case("walking mono 1 px", W(False, 1.0))
    wk_m1s = Case("walking mono 1 s (11 frames) 0.3 px", W(False, 0.3, n_frames=11))
    wk_m1s1 = Case("walking mono 1 s (11 frames) 1 px", W(False, 1.0, n_frames=11))
    wk_m2s = Case("walking mono 2 s (21 frames) 0.3 px", W(False, 0.3, n_frames=21))
    b = dict(acc_bias=True)
    bias_cases = tuple(Case(f"walking {'stereo' if stereo else 'mono'} {nf} frames {px:g} px, biased",
                            W(stereo, px, n_frames=nf, noise=NOISE_ACC_BIAS), **b)
                       for stereo, nf, px in ((True, 5, 0.3), (True, 6, 0.3), (True, 7, 0.3), (True, 5, 1.0),
                                              (True, 7, 1.0), (False, 7, 0.3), (True, 9, 0.3), (True, 15, 0.3)))
    bias4 = Case("walking stereo 4 frames 0.3 px, biased", W(True, 0.3, n_frames=4, noise=NOISE_ACC_BIAS), **b)
    bias_walking = (bias4,) + bias_cases
    frames = tuple(Case(f"walking {'stereo' if stereo else 'mono'} {nf} frames, "
                        f"{'noise-free' if px == 0 else '0.3 px, noisy IMU'}{', biased' if biased else ''}",
                        W(stereo, px, n_frames=nf, noise=NOISE_FREE if px == 0 else NOISE), acc_bias=biased)
                   for px in (0.0, 0.3)
                   for stereo, biased, nfs in ((True, False, (2, 3)), (True, True, (3, 4, 5)),
                                               (False, False, (3, 4, 5)), (False, True, (4, 5, 6)))
                   for nf in nfs)
    multi_cam = lambda x, s, c: x >= DEFAULT_GATES.frames_needed(s.multi, c.acc_bias)  # noqa: E731
    return [
        Gate("min_frames", "frames (None: 3 stereo / 4 biased, 5 mono / 6 biased)",
             lambda s: s.res.diagnostics.n_frames, multi_cam, frames, extras=("cond", "v err %", "g err deg"),
             threshold="rule"),
        Gate("min_points", "points with >= 2 observations", lambda s: s.res.diagnostics.n_points,
             _at_least("min_points"),
             tuple(Case(f"walking stereo {n} points 0.3 px", W(True, 0.3, n_points=n)) for n in (3, 4, 5, 10, 100)),
             extras=("v err %", "max v err %", "g err deg", "cond")),
        Gate("static_max_rotation_deg", "rotation, deg (STATIC also needs low excitation and parallax)",
             lambda s: s.res.diagnostics.rotation_deg, _at_least("static_max_rotation_deg"),
             (Case("static mono, noise-free IMU", S("static", False, noise=NOISE_FREE)),
              Case("static mono", S("static", False)),
              Case("static mono, 0.005 rad/s gyro bias", S("static", False, noise=NOISE_GYRO_BIAS)),
              Case("walking mono 3 frames 0.3 px", W(False, 0.3, n_frames=3)),
              wk_m03,
              Case("static stereo", S("static", True))),
             extras=("v err m/s", "g err deg")),
        Gate("min_acc_excitation", "acceleration variation, m/s^2 (single camera only)",
             lambda s: s.res.diagnostics.acc_excitation, _at_least("min_acc_excitation"),
             (Case("constant velocity mono, noise-free IMU", S("constant_velocity", False, noise=NOISE_FREE)),
              Case("constant velocity mono", S("constant_velocity", False)),
              Case("constant velocity mono, 1e-2 acc noise",
                   S("constant_velocity", False, noise=ImuNoise(gyro_noise_density=1.7e-4, acc_noise_density=1e-2))),
              wk_m03, Case("planar mono", S("planar", False)), wk_m1s) + v101
             + (Case("constant velocity stereo", S("constant_velocity", True)),),
             extras=("v err %", "g err deg")),
        Gate("min_rotation_deg", "rotation, deg (biased model only)",
             lambda s: s.res.diagnostics.rotation_deg, _at_least("min_rotation_deg"),
             (Case("planar stereo, biased", S("planar", True), **b),
              Case("static stereo, biased", S("static", True), **b),
              Case("constant velocity stereo, biased", S("constant_velocity", True), **b),
              Case("pure rotation stereo, biased", S("pure_rotation", True), **b)) + bias_walking,
             extras=("g err deg", "max g err deg", "b_a err m/s^2"),
             splits=(("gravity error of biased walking windows", "g err deg",
                      tuple(c.label for c in bias_walking)),)),
        Gate("min_rotation_axes_deg", "rotation about a second axis, deg (biased, unconstrained)",
             lambda s: s.res.diagnostics.rotation_axes_deg, _at_least("min_rotation_axes_deg"),
             (Case("planar stereo, biased, gravity free", S("planar", True), acc_bias=True, gravity=None),
              Case("pure rotation stereo, biased, gravity free", S("pure_rotation", True), acc_bias=True,
                   gravity=None),
              Case("walking stereo 5 frames, biased, gravity free", W(True, 0.3, noise=NOISE_ACC_BIAS),
                   acc_bias=True, gravity=None),
              Case("walking stereo 7 frames, biased, gravity free", W(True, 0.3, n_frames=7, noise=NOISE_ACC_BIAS),
                   acc_bias=True, gravity=None)),
             extras=("g err deg", "b_a err m/s^2")),
        Gate("min_parallax_deg", "median parallax, deg",
             lambda s: s.res.diagnostics.parallax_deg, _at_least("min_parallax_deg"),
             (Case("static mono", S("static", False)), Case("pure rotation mono", S("pure_rotation", False)),
              wk_m03, wk_m1, wk_s03,
              Case("static stereo", S("static", True)), Case("pure rotation stereo", S("pure_rotation", True)))
             + v101,
             extras=("v err m/s", "v err %")),
        Gate("max_cond", "condition number, 6x6 (unbiased)",
             lambda s: s.res.diagnostics.cond, _at_most("max_cond"),
             (wk_s03, wk_s1, wk_m03, wk_m1s, wk_m2s, Case("planar mono", S("planar", False)),
              Case("planar stereo", S("planar", True)),
              Case("same bearing mono", S("same_bearing", False)), Case("same bearing stereo", S("same_bearing", True)))
             + v101,
             extras=("v err %", "g err deg"),
             splits=(("velocity error, same-bearing scenes", "v err %",
                      ("same bearing mono", "same bearing stereo")),)),
        Gate("max_cond_biased", "condition number, 9x9 (biased)",
             lambda s: s.res.diagnostics.cond, _at_most("max_cond_biased"),
             bias_cases + (Case("same bearing stereo, biased", S("same_bearing", True), **b),
                           Case("planar stereo, biased", S("planar", True), **b)),
             extras=("g err deg", "b_a err m/s^2")),
        Gate("max_acc_bias", "|b_a| estimated, m/s^2 (true 0.18 on walking)",
             lambda s: float(np.linalg.norm(s.res.acc_bias)), _at_most("max_acc_bias"),
             bias_cases + (Case("planar stereo, biased", S("planar", True), **b),),
             extras=("g err deg", "b_a err m/s^2"),
             splits=(("gravity error of biased walking windows", "g err deg",
                      tuple(c.label for c in bias_cases)),)),
        Gate("min_cheirality", "share of positive depths",
             lambda s: s.res.diagnostics.cheirality, _at_least("min_cheirality"),
             (wk_s03, wk_s1, wk_m03, wk_m1, wk_m1s1,
              Case("mirrored image (xy x -1), stereo", W(True, 0.3, edit=mirrored)),
              Case("20 % wrong matches, stereo", W(True, 0.3, edit=wrong_matches))) + v101,
             extras=("v err m/s", "v err %")),
        Gate("max_gravity_deviation", "| |g0 unconstrained| - 9.81 | / 9.81",
             g_dev, _at_most("max_gravity_deviation"),
             (wk_s03, wk_s1, wk_m03, wk_m1, wk_m1s,
              Case("IMU clock 30 ms late, stereo", W(True, 0.3, edit=time_offset)),
              Case("accelerometer x 1.3, stereo", W(True, 0.3, edit=acc_scale)),
              Case("gyroscope x -1, stereo", W(True, 0.3, edit=gyro_sign))) + v101,
             extras=("v err m/s", "v err %"),
             splits=(("velocity error, 5-frame mono windows", "v err %", ("walking mono 0.3 px", "walking mono 1 px")),
                     ("velocity error, broken inputs", "v err m/s",
                      ("IMU clock 30 ms late, stereo", "accelerometer x 1.3, stereo", "gyroscope x -1, stereo")))),
    ]


# ------------------------------------------------------------------------------------------ output


def _g(x: float) -> str:
    return "-" if not np.isfinite(x) and not np.isinf(x) else f"{x:.3g}"


def _stats(v: np.ndarray) -> tuple[float, float, float]:
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    return float(v.min()), float(np.median(v)), float(v.max())


def _json(x: float):
    """A float for JSON: None for NaN, "inf" for an infinite value."""
    return None if np.isnan(x) else ("inf" if np.isinf(x) else float(f"{x:.4g}"))


def _range(v) -> str:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    return "-" if v.size == 0 else f"{v.min():.3g}-{v.max():.3g} (median {np.median(v):.3g}, {v.size} windows)"


def _column(name: str, samples) -> float:
    """Median of a metric over the windows, or its maximum for a name "max <metric>"; NaN without values."""
    stat, metric = (np.max, name[4:]) if name.startswith("max ") else (np.median, name)
    v = np.array([METRICS[metric](s) for s in samples])
    v = v[~np.isnan(v)]
    return float(stat(v)) if v.size else float("nan")


def gate_table(gate: Gate, setup: Setup) -> tuple[list[str], dict]:
    thr = gate.threshold or f"{getattr(DEFAULT_GATES, gate.field):g}"
    lines = [f"### {gate.field} = {thr}: {gate.title}", "",
             "| scene | windows | min | median | max | default | passed | "
             + " | ".join(e if e.startswith("max ") else f"median {e}" for e in gate.extras)
             + " | statuses with the default gates |",
             "|" + "---|" * (8 + len(gate.extras))]
    summary = {}
    split_values = {}
    for case in gate.cases:
        samples = run_case(case, setup)
        x = np.array([float(gate.measure(s)) for s in samples])
        ok = np.array([gate.passes(xi, s, case) for xi, s in zip(x, samples)])
        applies = not (gate.field == "min_acc_excitation" and samples[0].multi)
        lo, med, hi = _stats(x)
        extras = [_g(_column(e, samples)) for e in gate.extras]
        statuses = ", ".join(f"{k} {v}" for k, v in Counter(s.status for s in samples).most_common())
        passed = int(ok.sum()) if applies else None
        lines.append(f"| {case.label} | {len(samples)} | {_g(lo)} | {_g(med)} | {_g(hi)} | "
                     f"{thr if applies else 'n/a (rig has a baseline)'} | "
                     f"{passed if applies else '-'} | " + " | ".join(extras) + f" | {statuses} |")
        summary[case.label] = [len(samples), _json(lo), _json(med), _json(hi), passed]
        for desc, metric, labels in gate.splits:
            if labels is None or case.label in labels:
                d = split_values.setdefault(desc, ([], [], metric))
                for xi, oki, s in zip(x, ok, samples):
                    d[0 if oki else 1].append(METRICS[metric](s))
    for desc, (good, bad, metric) in split_values.items():
        lines.append("")
        lines.append(f"{desc} ({metric}): passing {_range(good)}; failing {_range(bad)}")
    lines.append("")
    return lines, summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--windows", type=int, default=30, help="windows per synthetic scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="5 windows per scene, 4 real windows")
    ap.add_argument("--skip-real", action="store_true", help="without the EuRoC V1_01 windows")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    if numba_available():
        warm_up()
    setup = Setup(n=5 if args.quick else args.windows, seed=args.seed, v101_times=V101_T[::6] if args.quick else V101_T)
    print(f"# Gate calibration: {setup.n} windows per synthetic scene, seed {args.seed}, backend {resolve(None)}, "
          f"solve_p2o with NO_GATES; 'passed' counts the windows that gate alone lets through at its default\n")
    out = {}
    for gate in gates(setup, real=not args.skip_real):
        lines, summary = gate_table(gate, setup)
        print("\n".join(lines), flush=True)
        out[gate.field] = summary
    runtime = time.perf_counter() - t_start
    print(f"runtime {runtime:.0f} s")
    print(json.dumps({"windows": setup.n, "seed": args.seed, "backend": resolve(None), "runtime_s": round(runtime, 1),
                      "gates": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
