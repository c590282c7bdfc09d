#!/usr/bin/env python
"""Long fuzz run of the GTSAM side, the readers and the CLI (generators of visfm_gtsam.sim.fuzz_graph / fuzz_io).

1. ``--refine`` random valid refinements (every window kind, degenerate
   scenes, ok=False seeds, random graph/LM options): counts statuses,
   unhandled exceptions and contract violations (NaN or an unusable
   covariance with ok=True, ok vs status, a missing reason);
2. ``--malformed`` random caller mistakes against visfm_gtsam.graph and
   visfm_gtsam.pipeline: counts InputError, other exceptions and calls that
   did not fail;
3. ``--files`` damaged EqVIO / TUM / EuRoC files: counts DataFormatError or
   InputError, loads (allowed only for byte-level damage) and anything else;
4. ``--argv`` bad ``visfm`` command lines run in-process: counts exit codes
   and violations (an exit code other than 0/2, not exactly one stderr line
   on 2, an exception).

Seeds are consecutive from ``--seed``; a failing seed reproduces its case.
Exit code 1 if anything but the expected outcomes was seen.

    python scripts/fuzz_pipeline.py [--refine 2000] [--malformed 20000] [--files 5000] [--argv 3000] [--seed 0]
"""

from __future__ import annotations

import sys
import argparse
import collections
import contextlib
import io
import shutil
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fuzzing"))  # the fuzz harnesses

from visfm_gtsam import InputError
from visfm_gtsam.backend import numba_available
from visfm_gtsam.warmup import warm_up
from visfm_gtsam.cli import main as visfm_main
from visfm_gtsam.graph import refine
from harness_graph import GraphFuzzBase, check_refine, random_malformed_graph_call, random_refine_case
from harness_io import random_bad_argv, random_malformed_file


def _refine(n, seed0):
    status, kinds, errors, violations = (collections.Counter() for _ in range(4))
    for i in range(n):
        seed = seed0 + i
        case = random_refine_case(np.random.default_rng(seed))
        kinds[case.label.split(":")[0]] += 1
        try:
            bad = check_refine(case)
            try:
                status[refine(case.window, case.seed, case.config).status.value] += 1
            except InputError as e:
                status[f"InputError {e.field}"] += 1
        except Exception as exc:
            errors[type(exc).__name__] += 1
            print(f"refine seed {seed} ({case.label}): {type(exc).__name__}: {exc}")
            traceback.print_exc(limit=-3)
            continue
        for v in bad:
            violations[v] += 1
            print(f"refine seed {seed} ({case.label}): {v}")
    return status, kinds, errors, violations


def _malformed(n, seed0, base):
    outcome, entry = collections.Counter(), collections.Counter()
    for i in range(n):
        seed = 10**9 + seed0 + i
        thunk, label = random_malformed_graph_call(np.random.default_rng(seed), base)
        entry[label.split(":")[0]] += 1
        try:
            thunk()
            outcome["no error"] += 1
            print(f"malformed seed {seed} ({label}): no error")
        except InputError:
            outcome["InputError"] += 1
        except Exception as exc:
            outcome[type(exc).__name__] += 1
            print(f"malformed seed {seed} ({label}): {type(exc).__name__}: {exc}")
    return outcome, entry


def _files(n, seed0, tmp):
    outcome, kinds = collections.Counter(), collections.Counter()
    for i in range(n):
        seed = 2 * 10**9 + seed0 + i
        case = random_malformed_file(np.random.default_rng(seed), tmp)
        kinds[case.label.split(":")[0]] += 1
        try:
            case.read()
            outcome["loaded (byte-level damage)" if not case.must_fail else "loaded a must-fail file"] += 1
            if case.must_fail:
                print(f"file seed {seed} ({case.label}): loaded")
        except InputError:
            outcome["DataFormatError/InputError"] += 1
        except Exception as exc:
            outcome[type(exc).__name__] += 1
            print(f"file seed {seed} ({case.label}): {type(exc).__name__}: {exc}")
        if i % 200 == 199:
            shutil.rmtree(tmp, ignore_errors=True)
    return outcome, kinds


def _argv(n, seed0, tmp):
    codes, commands, bad = collections.Counter(), collections.Counter(), collections.Counter()
    for i in range(n):
        seed = 3 * 10**9 + seed0 + i
        argv = random_bad_argv(np.random.default_rng(seed), tmp)
        commands[argv[0] if argv and not argv[0].startswith("-") else "(none)"] += 1
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = visfm_main(argv)
        except BaseException as exc:  # SystemExit or a traceback: both are violations here
            bad[type(exc).__name__] += 1
            print(f"argv seed {seed} {argv}: {type(exc).__name__}: {exc}")
            continue
        codes[code] += 1
        lines = err.getvalue().strip().splitlines()
        if code not in (0, 2) or (code == 2 and (len(lines) != 1 or not lines[0].startswith("visfm: error:"))):
            bad[f"exit {code} with {len(lines)} stderr lines"] += 1
            print(f"argv seed {seed} {argv}: exit {code}, stderr {lines[:3]}")
    return codes, commands, bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--refine", type=int, default=2000)
    ap.add_argument("--malformed", type=int, default=20000)
    ap.add_argument("--files", type=int, default=5000)
    ap.add_argument("--argv", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if numba_available():
        warm_up()
    tmp = Path(tempfile.mkdtemp(prefix="visfm_fuzz_"))
    n_bad = 0
    try:
        t = time.perf_counter()
        status, kinds, errors, viol = _refine(args.refine, args.seed)
        print(f"valid refinements: {args.refine} in {time.perf_counter() - t:.1f} s ({dict(kinds)})")
        print(f"  unhandled exceptions: {sum(errors.values())} {dict(errors)}; contract violations (NaN or unusable "
              f"covariance with ok=True etc.): {sum(viol.values())} {dict(viol)}")
        print("  outcomes: " + ", ".join(f"{k} {v}" for k, v in status.most_common()))
        n_bad += sum(errors.values()) + sum(viol.values())
        t = time.perf_counter()
        base = GraphFuzzBase()
        outcome, entry = _malformed(args.malformed, args.seed, base)
        print(f"malformed calls: {args.malformed} in {time.perf_counter() - t:.1f} s over {len(entry)} entry points "
              f"({dict(entry)})")
        other = {k: v for k, v in outcome.items() if k != "InputError"}
        print(f"  InputError: {outcome['InputError']}; other exceptions or no error: {sum(other.values())} {other}")
        n_bad += sum(other.values())
        t = time.perf_counter()
        outcome, kinds = _files(args.files, args.seed, tmp / "files")
        print(f"damaged files: {args.files} in {time.perf_counter() - t:.1f} s ({dict(kinds)})")
        other = {k: v for k, v in outcome.items() if k not in ("DataFormatError/InputError",
                                                                "loaded (byte-level damage)")}
        print("  " + ", ".join(f"{k} {v}" for k, v in outcome.most_common()) + f"; violations: {sum(other.values())}")
        n_bad += sum(other.values())
        t = time.perf_counter()
        codes, commands, bad = _argv(args.argv, args.seed, tmp / "cli")
        print(f"bad command lines: {args.argv} in {time.perf_counter() - t:.1f} s ({dict(commands)})")
        print(f"  exit codes: {dict(sorted(codes.items()))}; violations (traceback, exit code, stderr lines): "
              f"{sum(bad.values())} {dict(bad)}")
        n_bad += sum(bad.values())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if n_bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
