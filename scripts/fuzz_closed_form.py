#!/usr/bin/env python
"""Long fuzz run of the closed-form side (the generators of visfm_gtsam.sim.fuzz).

1. ``--valid`` random valid solver calls (simulated and raw windows of every
   kind, all solver options): counts statuses, unhandled exceptions and
   contract violations (NaN with ok=True, mask/depth shapes, ok vs status);
2. ``--malformed`` random caller mistakes against every public entry point:
   counts InputError, other exceptions and calls that did not fail.

Seeds are consecutive from ``--seed``; a failing seed reproduces its case.
Exit code 1 if anything but InputError / a valid result was seen.

    python scripts/fuzz_closed_form.py [--valid 5000] [--malformed 20000] [--seed 0]
"""

from __future__ import annotations

import sys
from pathlib import Path
import argparse
import collections
import time
import traceback

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fuzzing"))  # the fuzz harnesses

from visfm_gtsam import InputError
from visfm_gtsam.backend import numba_available
from visfm_gtsam.warmup import warm_up
from harness_closed_form import check_result, random_malformed_call, random_solve_case


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--valid", type=int, default=5000)
    ap.add_argument("--malformed", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if numba_available():
        warm_up()
    status = collections.Counter()
    kinds = collections.Counter()
    errors = collections.Counter()
    violations = collections.Counter()
    t = time.perf_counter()
    for i in range(args.valid):
        seed = args.seed + i
        try:
            case = random_solve_case(np.random.default_rng(seed))
        except Exception as exc:  # the generator itself: report, do not hide
            errors[f"generator {type(exc).__name__}"] += 1
            print(f"seed {seed}: generator {type(exc).__name__}: {exc}")
            continue
        kinds[case.label.split(":")[0] + ("+outliers" if ":outliers" in case.label else "")] += 1
        try:
            res = case.solver(case.window, **case.kwargs)
        except Exception as exc:
            errors[type(exc).__name__] += 1
            print(f"seed {seed} ({case.label}): {type(exc).__name__}: {exc}")
            traceback.print_exc(limit=-2)
            continue
        for v in check_result(res, case.window):
            violations[v] += 1
            print(f"seed {seed} ({case.label}): {v}")
        status[res.status.value] += 1
    t_valid = time.perf_counter() - t
    mal = collections.Counter()
    entry = collections.Counter()
    t = time.perf_counter()
    for i in range(args.malformed):
        seed = 10**9 + args.seed + i
        thunk, label = random_malformed_call(np.random.default_rng(seed))
        entry[label.split(":")[0]] += 1
        try:
            thunk()
            mal["no error"] += 1
            print(f"malformed seed {seed} ({label}): no error")
        except InputError:
            mal["InputError"] += 1
        except Exception as exc:
            mal[type(exc).__name__] += 1
            print(f"malformed seed {seed} ({label}): {type(exc).__name__}: {exc}")
    t_mal = time.perf_counter() - t
    n_solved = sum(status.values())
    print()
    print(f"valid calls: {args.valid} in {t_valid:.1f} s ({dict(kinds)})")
    print(f"  results: {n_solved}; unhandled exceptions: {sum(errors.values())} {dict(errors)}; "
          f"contract violations (NaN with ok=True etc.): {sum(violations.values())} {dict(violations)}")
    print("  statuses: " + ", ".join(f"{k} {v}" for k, v in status.most_common()))
    print(f"malformed calls: {args.malformed} in {t_mal:.1f} s over {len(entry)} entry points ({dict(entry)})")
    print(f"  InputError: {mal['InputError']}; other exceptions or no error: {args.malformed - mal['InputError']} "
          f"{ {k: v for k, v in mal.items() if k != 'InputError'} }")
    bad = sum(errors.values()) + sum(violations.values()) + args.malformed - mal["InputError"]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
