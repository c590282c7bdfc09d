"""Mutation check: plant known bugs, one at a time, and require the test suite to catch each.

Every entry of ``MUTATIONS`` is a small edit (an exact snippet and its replacement) in one package
file, plus the tests that must fail when it is applied.  For each mutation the script

1. copies the package, the tests and the configs into a temporary folder (the test data is linked),
2. checks that the snippet occurs exactly once (otherwise the mutation is *stale*: the code it targets
   was refactored, so the entry must be updated -- reported as not caught),
3. applies the edit and runs ``python -m pytest -x -q -p no:cacheprovider <tests>`` inside the copy with
   ``PYTHONPATH=<copy>`` (verified: ``visfm_gtsam.__file__`` in the copy), ``VISFM_BACKEND`` set to the
   backend whose code the mutation touches, and a timeout;
4. records *caught* (the tests failed), *MISSED* (they passed) or *timeout* (counted as caught: the bug
   hangs the tests).

A baseline (the same test selections on an unmodified copy) must pass first.  Output: a table, then, as
the last line, one JSON object ``{"total": N, "caught": K, "missed": [names]}``.

    python scripts/mutation_check.py              # all mutations, 2 workers
    python scripts/mutation_check.py --json       # table on stderr, only the JSON object on stdout
    python scripts/mutation_check.py --only gravity_scale_free_unbiased --keep
    python scripts/mutation_check.py --list       # names, stages and whether each snippet still applies

Adding a mutation: see docs/testing.md ("Mutation check").
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("visfm_gtsam", "tests", "configs", "pyproject.toml")
LINKED = ("tests/data",)          # large, read-only: linked instead of copied
IGNORE_NAMES = ("__pycache__", "*.pyc", ".hypothesis", "*.egg-info")


@dataclass(frozen=True)
class Mutation:
    """name: unique id; stage: pipeline stage; path: file relative to the repository root; old/new: the exact
    snippet and its replacement; tests: pytest arguments (paths, node ids, -k ...); backend: the
    VISFM_BACKEND the tests run with (the backend whose code path the edit touches)."""

    name: str
    stage: str
    path: str
    old: str
    new: str
    tests: tuple
    backend: str = "numpy"
    why: str = ""


M = Mutation
MUTATIONS = [
    # ------------------------------------------------------------------ kinematics
    M("kinematics_first_order_rotation", "kinematics", "visfm_gtsam/kinematics.py",
      "q[1:] = quat_exp(0.5 * (w[:-1] + w[1:]) * h[:, None])",
      "q[1:] = quat_exp(w[:-1] * h[:, None])",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numpy"),
      why="midpoint rotation -> left-endpoint (first order), numpy reference"),
    M("kinematics_first_order_rotation_kernel", "kinematics", "visfm_gtsam/_kernels.py",
      "_rodrigues(0.5 * (w[k, 0] + w[k + 1, 0]) * h, 0.5 * (w[k, 1] + w[k + 1, 1]) * h,\n"
      "                   0.5 * (w[k, 2] + w[k + 1, 2]) * h, E)",
      "_rodrigues(w[k, 0] * h, w[k, 1] * h, w[k, 2] * h, E)",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="the same in the compiled kernels: caught by the accuracy tests, not only by backend agreement"),
    M("kinematics_interval_search_strict", "kinematics", "visfm_gtsam/_kernels.py",
      "        if tg[mid] <= t:\n            lo = mid", "        if tg[mid] < t:\n            lo = mid",
      ("tests/closed_form/test_backends.py", "-k", "interval_search"), backend="numba",
      why="compiled interval search: a time exactly on an IMU node lands in the interval before it"),
    M("kinematics_position_rectangle", "kinematics", "visfm_gtsam/kinematics.py",
      "dSy = h[:, None] * Vy[:-1] + h2[:, None] * (2.0 * y[:-1] + y[1:])",
      "dSy = h[:, None] * Vy[:-1] + 3.0 * h2[:, None] * y[:-1]",
      ("tests/test_kinematics.py",), why="double integral of R f with the left sample only"),
    M("kinematics_partial_step_rotation", "kinematics", "visfm_gtsam/kinematics.py",
      "R_t = self._R[k] @ so3_exp(0.5 * (self._w[k] + w_t) * d[:, None])",
      "R_t = self._R[k] @ so3_exp(self._w[k] * d[:, None])",
      ("tests/test_kinematics.py",), why="first-order rotation between IMU samples (rolling-shutter rows)"),
    # ------------------------------------------------------------------ p2o / o2o
    M("p2o_depth_projection", "p2o", "visfm_gtsam/closed_form/p2o.py",
      "    A -= w.T @ w\n", "    A -= 0.5 * (w.T @ w)\n",
      ("tests/closed_form/test_closed_form.py", "-k", "exact and p2o"),
      why="sum V^T P V with half the rank-one depth term"),
    M("p2o_kernel_point_term", "p2o", "visfm_gtsam/_kernels.py",
      "            s = -k[j, i]\n", "            s = k[j, i]\n",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="eq. (8) back-substitution sign on the compiled path"),
    M("p2o_kernel_depth_projection", "p2o", "visfm_gtsam/_kernels.py",
      "                A[i, j] -= dt * dt * S[i, j]\n", "                A[i, j] -= 0.5 * dt * dt * S[i, j]\n",
      ("tests/closed_form/test_closed_form.py", "-k", "noise_free_200hz and numba"), backend="numba",
      why="the per-run depth term of the compiled build, v0 block halved"),
    M("p2o_kernel_bias_block", "p2o", "visfm_gtsam/_kernels.py",
      "A[6 + i, 6 + j] += cnt * sBB - sBSB", "A[6 + i, 6 + j] += cnt * sBB",
      ("tests/closed_form/test_closed_form.py", "-k", "accelerometer_bias and numba"), backend="numba",
      why="the depth term of the bias block dropped in the compiled 9x9 build"),
    M("o2o_gravity_column", "o2o", "visfm_gtsam/closed_form/o2o.py",
      "D[:, idx, idx + 3] = (0.5 * (dtr * dtr - dto * dto))[:, None]",
      "D[:, idx, idx + 3] = (dtr * dtr - dto * dto)[:, None]",
      ("tests/closed_form/test_closed_form.py", "-k", "exact and o2o"), why="dt^2 instead of dt^2/2"),
    # ------------------------------------------------------------------ gravity
    M("gravity_scale_free_unbiased", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "g, mu = sphere_constrained_min(M, M @ g_f, gamma, hint)",
      "g, mu = (g_f * (gamma / np.linalg.norm(g_f)), 0.0) if not biased else "
      "sphere_constrained_min(M, M @ g_f, gamma, hint)",
      ("tests/closed_form/test_gravity.py",), why="exact minimiser -> free solution scaled to 9.81, 6x6 model"),
    M("gravity_scale_free_biased", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "g, mu = sphere_constrained_min(M, M @ g_f, gamma, hint)",
      "g, mu = (g_f * (gamma / np.linalg.norm(g_f)), 0.0) if biased else "
      "sphere_constrained_min(M, M @ g_f, gamma, hint)",
      ("tests/closed_form/test_gravity.py",), why="the same in the 9x9 biased model"),
    M("gravity_hard_case_dropped", "gravity", "visfm_gtsam/closed_form/gravity.py",
      "    if abs(beta[0]) <= tiny * gamma:\n        # hard case", "    if False:\n        # hard case",
      ("tests/closed_form/test_gravity.py", "-k", "numpy"), why="trust-region hard case handled as the ordinary one"),
    M("gravity_kernel_hard_case_dropped", "gravity", "visfm_gtsam/_kernels.py",
      "    if abs(beta[0]) <= tiny * gamma:\n        rest", "    if False:\n        rest",
      ("tests/closed_form/test_gravity.py", "-k", "numba"), backend="numba",
      why="the same in the compiled gravity solve"),
    M("gravity_kernel_scale_free", "gravity", "visfm_gtsam/_kernels.py",
      "    g, mu = _sphere_min(Minv, m, gamma, hint)\n",
      "    g, mu = g_f * (gamma / np.sqrt(g_f @ g_f)), 0.0\n",
      ("tests/closed_form/test_gravity.py", "-k", "numba"), backend="numba",
      why="compiled solve: the free gravity scaled to gamma instead of the exact minimiser"),
    # ------------------------------------------------------------------ gates
    M("gate_cheirality_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if _finite(cheirality) and cheirality < gates.min_cheirality:", "if False:",
      ("tests/closed_form/test_gates.py",)),
    M("gate_gravity_mismatch_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if dev > gates.max_gravity_deviation:", "if False:",
      ("tests/closed_form/test_gates.py",)),
    M("gate_parallax_flipped", "gates", "visfm_gtsam/closed_form/gates.py",
      "    if parallax_deg < gates.min_parallax_deg:\n", "    if parallax_deg > gates.min_parallax_deg:\n",
      ("tests/closed_form/test_gates.py",)),
    M("gate_scale_on_stereo", "gates", "visfm_gtsam/closed_form/gates.py",
      "    if not multi and low_exc:\n", "    if low_exc:\n",
      ("tests/closed_form/test_gates.py",), why="the single-camera scale gate applied to a baseline rig"),
    M("gate_acc_bias_off", "gates", "visfm_gtsam/closed_form/gates.py",
      "if acc_bias_norm > gates.max_acc_bias:", "if False:", ("tests/closed_form/test_gates.py",)),
    # ------------------------------------------------------------------ outlier stage
    M("outliers_track_fraction_ignored", "outliers", "visfm_gtsam/closed_form/outliers.py",
      "inl = self.track_rule(r <= thr, cfg.min_track_inlier_fraction)",
      "inl = self.track_rule(r <= thr, 0.0)",
      ("tests/closed_form/test_outliers.py", "-k", "fraction"), why="min_track_inlier_fraction ignored"),
    # ------------------------------------------------------------------ gyroscope bias
    M("gyro_bias_jacobian_sign", "gyro_bias", "visfm_gtsam/closed_form/gyro_bias.py",
      "J[:, i] = (evaluate(db)[1] - r) / step", "J[:, i] = (r - evaluate(db)[1]) / step",
      ("tests/closed_form/test_gyro_bias.py", "-k", "numpy")),
    # ------------------------------------------------------------------ data model
    M("types_camera_K_structure", "types", "visfm_gtsam/types.py",
      "if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or np.any(K[[1, 2, 2], [0, 0, 1]] != 0):",
      "if K[0, 0] <= 0 or K[1, 1] <= 0:",
      ("tests/test_types.py",), why="Camera.K upper-triangular / K[2,2] = 1 check removed"),
    M("types_window_imu_coverage", "types", "visfm_gtsam/types.py",
      "if imu.t[0] > t0 + 1e-12 or imu.t[-1] < t_last - 1e-12:", "if imu.t[0] > t0 + 1e-12:",
      ("tests/test_types.py",)),
    # ------------------------------------------------------------------ graph / refine
    M("graph_cauchy_dropped", "graph", "visfm_gtsam/graph/build.py",
      "noises = projection_noises(window.rig, config.pixel_sigma, config.cauchy_k, config.default_focal)",
      "noises = projection_noises(window.rig, config.pixel_sigma, None, config.default_focal)",
      ("tests/graph/test_refine.py",), why="Cauchy loss dropped in the window graph"),
    M("refine_seed_t0_unchecked", "refine", "visfm_gtsam/graph/build.py",
      "if abs(t0 - window.t0) > 1e-9:", "if False:", ("tests/graph/test_refine.py",),
      why="another window's seed accepted"),
    M("refine_held_gyro_bias_free", "refine", "visfm_gtsam/graph/build.py",
      "s_gyr = config.gyro_bias_sigma if config.estimate_gyro_bias else config.hold_sigma",
      "s_gyr = config.gyro_bias_sigma", ("tests/graph/test_refine.py",),
      why="estimate_gyro_bias=False ignored"),
    M("refine_pixel_sigma_estimate_unused", "refine", "visfm_gtsam/graph/refine.py",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma, imu_noise_scale=noise.imu_scale)",
      "gcfg = replace(gcfg, imu_noise_scale=noise.imu_scale)",
      ("tests/graph/test_consistency.py", "-k", "pixel"), why="the window's pixel sigma estimate not applied"),
    M("refine_imu_scale_estimate_unused", "refine", "visfm_gtsam/graph/refine.py",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma, imu_noise_scale=noise.imu_scale)",
      "gcfg = replace(gcfg, pixel_sigma=noise.pixel_sigma)",
      ("tests/graph/test_consistency.py", "-k", "imu"), why="the window's IMU noise scale estimate not applied"),
    M("noise_imu_reml_gradient_dropped", "refine", "visfm_gtsam/graph/noise.py",
      "a = W.T @ solve_triangular(L, g_rest, lower=True)", "a = 0.0 * W.T @ solve_triangular(L, g_rest, lower=True)",
      ("tests/graph/test_consistency.py", "-k", "imu"), why="the REML likelihood without the other factors' gradient"),
    # ------------------------------------------------------------------ smoother / policy
    M("smoother_cauchy_dropped", "smoother", "visfm_gtsam/vio/smoother.py",
      "self._noise = projection_noises(rig, config.pixel_sigma, config.cauchy_k, config.default_focal)",
      "self._noise = projection_noises(rig, config.pixel_sigma, None, config.default_focal)",
      ("tests/vio/test_vio.py", "-k", "cauchy")),
    M("policy_zero_velocity_never_released", "policy", "visfm_gtsam/vio/policy.py",
      'zv = self.init.policy == "static" and self._static(frame.t)', 'zv = self.init.policy == "static"',
      ("tests/vio/test_vio.py", "-k", "static_start_then_motion")),
    M("policy_zero_velocity_never_applied", "policy", "visfm_gtsam/vio/policy.py",
      'zv = self.init.policy == "static" and self._static(frame.t)', "zv = False",
      ("tests/vio/test_vio.py", "-k", "static_start_then_motion")),
    M("policy_static_ignores_tracks", "policy", "visfm_gtsam/vio/policy.py",
      "        if not np.median(d) < c.static_px:\n", "        if False:\n",
      ("tests/vio/test_vio.py", "-k", "static or constant_velocity")),
    # ------------------------------------------------------------------ readers
    M("readers_acc_unit_check_off", "readers", "visfm_gtsam/io/_common.py",
      "    if not lo <= med_acc <= hi:\n", "    if False:\n", ("tests/io/test_io.py",)),
    M("readers_time_order_check_off", "readers", "visfm_gtsam/io/_common.py",
      "    bad = dt <= 0\n", "    bad = dt < -1e300\n", ("tests/io/test_io.py",)),
    # ------------------------------------------------------------------ CLI
    M("cli_caller_error_exit_1", "cli", "visfm_gtsam/cli/main.py",
      'print(f"visfm: error: {msg}", file=sys.stderr)\n    return 2',
      'print(f"visfm: error: {msg}", file=sys.stderr)\n    return 1',
      ("tests/cli/test_cli.py", "tests/fuzzing/test_fuzz_io_cli.py")),
    M("cli_argparse_error_exit_1", "cli", "visfm_gtsam/cli/main.py",
      "self.exit(2, f\"visfm: error:", "self.exit(1, f\"visfm: error:",
      ("tests/cli/test_cli.py", "-k", "exit_codes")),
    # ------------------------------------------------------------------ front end
    M("frontend_ransac_threshold", "frontend", "visfm_gtsam/frontend/ransac.py",
      "    thr = threshold_px / focal_px\n", "    thr = 100.0 * threshold_px / focal_px\n",
      ("tests/frontend/test_frontend_ransac.py",), why="RANSAC accepts every match"),
    M("frontend_keeps_ransac_rejects", "frontend", "visfm_gtsam/frontend/tracker.py",
      "            ok[idx[~inl]] = False\n", "            pass\n",
      ("tests/frontend/test_frontend_synthetic.py", "-k", "ransac_rejects"),
      why="the tracker keeps the matches its RANSAC rejected"),
]


@dataclass
class Outcome:
    mutation: Mutation | None
    result: str           # caught, MISSED, stale, timeout, passed, FAILED (baseline)
    seconds: float
    detail: str = ""
    copy: str = ""
    extra: dict = field(default_factory=dict)


def _ignore(folder, names):
    """copytree filter: caches, and the linked folders (exactly those paths)."""
    skip = set(shutil.ignore_patterns(*IGNORE_NAMES)(folder, names))
    for rel in LINKED:
        target = ROOT / rel
        if Path(folder).resolve() == target.parent.resolve() and target.name in names:
            skip.add(target.name)
    return skip


def make_copy(base: Path) -> Path:
    dst = Path(tempfile.mkdtemp(prefix="visfm_mut_", dir=base))
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=_ignore)
        elif src.exists():
            shutil.copy2(src, dst / name)
    for rel in LINKED:
        if (ROOT / rel).exists():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            os.symlink(ROOT / rel, dst / rel)
    return dst


def env_for(copy: Path, backend: str) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["VISFM_BACKEND"] = backend
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("PYTEST_ADDOPTS", None)
    return env


def check_import(copy: Path, backend: str) -> str | None:
    """None if the copy is what gets imported, else the path that was imported."""
    r = subprocess.run([sys.executable, "-c", "import visfm_gtsam; print(visfm_gtsam.__file__)"], cwd=copy,
                       env=env_for(copy, backend), capture_output=True, text=True, timeout=120)
    path = r.stdout.strip()
    return None if path.startswith(str(copy)) else (path or r.stderr.strip()[-300:])


def run_tests(copy: Path, tests: tuple, backend: str, timeout: float) -> tuple[str, str]:
    args = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    try:
        r = subprocess.run(args, cwd=copy, env=env_for(copy, backend), capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", f"no result after {timeout:.0f} s"
    tail = [ln for ln in r.stdout.splitlines() if ln.strip()]
    failed = [ln.split(" - ")[0].replace("FAILED ", "").replace("ERROR ", "") for ln in tail
              if ln.startswith(("FAILED", "ERROR"))]
    summary = tail[-1] if tail else r.stderr.strip()[-200:]
    if r.returncode == 0:
        return "passed", summary
    if r.returncode == 5:
        return "no_tests", summary
    return "failed", (failed[0] if failed else summary)


def apply(copy: Path, m: Mutation) -> str | None:
    """Apply m in the copy; None on success, else why it is stale."""
    f = copy / m.path
    if not f.exists():
        return f"{m.path} does not exist"
    text = f.read_text()
    n = text.count(m.old)
    if n != 1:
        return f"snippet found {n} times in {m.path} (expected exactly once)"
    f.write_text(text.replace(m.old, m.new))
    return None


def run_mutation(base: Path, m: Mutation, timeout: float, keep: bool) -> Outcome:
    t0 = time.perf_counter()
    copy = make_copy(base)
    try:
        stale = apply(copy, m)
        if stale:
            return Outcome(m, "stale", time.perf_counter() - t0, stale)
        wrong = check_import(copy, m.backend)
        if wrong:
            return Outcome(m, "FAILED", time.perf_counter() - t0, f"imported {wrong}, not the copy")
        res, detail = run_tests(copy, m.tests, m.backend, timeout)
        result = {"failed": "caught", "timeout": "caught (timeout)", "passed": "MISSED",
                  "no_tests": "no tests"}[res]
        return Outcome(m, result, time.perf_counter() - t0, detail, str(copy) if keep else "")
    finally:
        if not keep:
            shutil.rmtree(copy, ignore_errors=True)


def run_baseline(base: Path, selected: list, timeout: float, jobs: int) -> list:
    """The distinct (tests, backend) selections of the mutations, on one unmodified copy: all must pass."""
    copy = make_copy(base)
    try:
        groups = sorted({(m.tests, m.backend) for m in selected})
        wrong = check_import(copy, "numpy")
        if wrong:
            return [Outcome(None, "FAILED", 0.0, f"imported {wrong}, not the copy")]

        def one(g):
            t0 = time.perf_counter()
            res, detail = run_tests(copy, g[0], g[1], timeout)
            return Outcome(None, res, time.perf_counter() - t0, detail, extra={"tests": g[0], "backend": g[1]})

        with ThreadPoolExecutor(max_workers=jobs) as ex:
            return list(ex.map(one, groups))
    finally:
        shutil.rmtree(copy, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="table on stderr; stdout is only the JSON object")
    ap.add_argument("--only", action="append", default=[], metavar="NAME", help="run only these (repeatable)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel workers (default 2)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per test run (default 600)")
    ap.add_argument("--keep", action="store_true", help="keep the mutated copies (paths in the table)")
    ap.add_argument("--list", action="store_true", help="list the mutations and whether their snippets apply")
    ap.add_argument("--skip-baseline", action="store_true", help="do not run the unmodified baseline first")
    args = ap.parse_args(argv)
    table = sys.stderr if args.json else sys.stdout

    def say(*a):
        print(*a, file=table, flush=True)

    names = [m.name for m in MUTATIONS]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SystemExit(f"duplicate mutation names: {sorted(dup)}")
    unknown = set(args.only) - set(names)
    if unknown:
        raise SystemExit(f"unknown mutation(s) {sorted(unknown)}; known: {', '.join(names)}")
    selected = [m for m in MUTATIONS if not args.only or m.name in args.only]
    # the front end is optional (added later): skip its mutations only when it is absent altogether
    selected = [m for m in selected if (ROOT / m.path).exists() or m.stage != "frontend"]
    if args.list:
        for m in selected:
            text = (ROOT / m.path).read_text() if (ROOT / m.path).exists() else ""
            n = text.count(m.old)
            say(f"{m.name:40s} {m.stage:10s} {m.path:40s} {'ok' if n == 1 else f'STALE ({n}x)'}")
        return 0
    base = Path(tempfile.mkdtemp(prefix="visfm_mutation_check_"))
    try:
        if not args.skip_baseline:
            say(f"baseline: {len({(m.tests, m.backend) for m in selected})} test selection(s) on an unmodified copy")
            base_out = run_baseline(base, selected, args.timeout, args.jobs)
            bad = [o for o in base_out if o.result != "passed"]
            for o in base_out:
                say(f"  {o.result:8s} {o.seconds:6.1f} s  {o.extra.get('backend', '')}  "
                    f"{' '.join(o.extra.get('tests', ()))}  {o.detail if o.result != 'passed' else ''}")
            if bad:
                say("baseline failed: fix the tests (or the package) before judging mutations")
                print(json.dumps({"total": len(selected), "caught": 0, "missed": [m.name for m in selected],
                                  "baseline": "failed"}))
                return 1
        with ThreadPoolExecutor(max_workers=args.jobs) as ex:
            outcomes = list(ex.map(lambda m: run_mutation(base, m, args.timeout, args.keep), selected))
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    say("")
    say(f"| {'mutation':40s} | {'stage':10s} | {'result':16s} | {'s':>6s} | first failing test / detail")
    say(f"|{'-' * 42}|{'-' * 12}|{'-' * 18}|{'-' * 8}|{'-' * 40}")
    for o in outcomes:
        say(f"| {o.mutation.name:40s} | {o.mutation.stage:10s} | {o.result:16s} | {o.seconds:6.1f} | "
            f"{o.detail[:110]}{'  ' + o.copy if o.copy else ''}")
    caught = [o for o in outcomes if o.result.startswith("caught")]
    missed = [o.mutation.name for o in outcomes if not o.result.startswith("caught")]
    stages = sorted({o.mutation.stage for o in outcomes})
    say(f"\n{len(caught)} of {len(outcomes)} mutations caught over {len(stages)} stages ({', '.join(stages)})")
    print(json.dumps({"total": len(outcomes), "caught": len(caught), "missed": missed}))
    return 0 if not missed else 1


if __name__ == "__main__":
    raise SystemExit(main())
