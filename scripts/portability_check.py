#!/usr/bin/env python
"""Run the test suite under every floating-point setting that changes the last digits, and show the margins.

The suite must pass on any x86 machine.  Which OpenBLAS kernel numpy's
``scipy-openblas`` picks depends on the CPU (an AVX2 machine takes the Haswell
kernels, an older one Sandybridge's), and the compiled kernels' rounding
depends on numba's optimisation level.  This script runs
``python -m pytest -q -p no:cacheprovider`` once per configuration:

    default   the machine's own choice                 numpy and numba backends
    Haswell   OPENBLAS_CORETYPE=Haswell  (AVX2 kernels) numpy and numba backends
    Sandybridge  OPENBLAS_CORETYPE=Sandybridge (AVX)    numpy and numba backends
    numba-O0  NUMBA_OPT=0 (no LLVM optimisation: other operation order), numba backend,
              with its own NUMBA_CACHE_DIR so the optimised cache is neither used nor spoiled

Every tight bound of the suite goes through ``tests/tolerances.py`` ``within``,
which logs (test, quantity, error, bound) when ``VISFM_MARGIN_LOG`` is set.  The
script prints, per configuration, passed / failed and the wall time, then the
tightest margins (bound / error, smallest over all configurations) and the
largest ratio error / (cond sqrt(n) eps) behind ``tolerances.SAFETY``.  Exit
code 0 only if every configuration passed and no margin is below ``--min-margin``
(2 by default).  The last stdout line is a JSON summary.

    python scripts/portability_check.py                    # all seven configurations, one after another
    python scripts/portability_check.py --only Haswell/numpy --only Sandybridge/numpy
    python scripts/portability_check.py -k machine_precision   # a subset of the tests (pytest -k)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CONFIGS = {
    "default/numpy": {"VISFM_BACKEND": "numpy"},
    "default/numba": {"VISFM_BACKEND": "numba"},
    "Haswell/numpy": {"VISFM_BACKEND": "numpy", "OPENBLAS_CORETYPE": "Haswell"},
    "Haswell/numba": {"VISFM_BACKEND": "numba", "OPENBLAS_CORETYPE": "Haswell"},
    "Sandybridge/numpy": {"VISFM_BACKEND": "numpy", "OPENBLAS_CORETYPE": "Sandybridge"},
    "Sandybridge/numba": {"VISFM_BACKEND": "numba", "OPENBLAS_CORETYPE": "Sandybridge"},
    "numba-O0": {"VISFM_BACKEND": "numba", "NUMBA_OPT": "0"},
}


def run_config(name: str, extra_env: dict, pytest_args: list, log: Path, cache_dir: Path) -> dict:
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    env.pop("NUMBA_OPT", None)
    env.update(extra_env)
    env["VISFM_MARGIN_LOG"] = str(log)
    if "NUMBA_OPT" in extra_env:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *pytest_args], cwd=ROOT,
                       env=env, capture_output=True, text=True)
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    failed = [ln.split(" - ")[0].replace("FAILED ", "").replace("ERROR ", "")
              for ln in lines if ln.startswith(("FAILED", "ERROR"))]
    return {"config": name, "rc": r.returncode, "seconds": time.perf_counter() - t0,
            "summary": lines[-1] if lines else r.stderr.strip()[-300:], "failed": failed}


def read_margins(logs: dict) -> list:
    """[(margin, test, what, config, err, bound)], the smallest margin per (test, what) over configurations."""
    best: dict = {}
    for config, path in logs.items():
        if not path.exists():
            continue
        for line in path.read_text().splitlines():
            rec = json.loads(line)
            err, bound = rec["err"], rec["bound"]
            margin = float("inf") if err == 0 else bound / err
            key = (rec["test"], rec["what"])
            if key not in best or margin < best[key][0]:
                best[key] = (margin, rec["test"], rec["what"], config, err, bound)
    return sorted(best.values())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", default=[], metavar="CONFIG",
                    help=f"run only these configurations (repeatable): {', '.join(CONFIGS)}")
    ap.add_argument("-k", default=None, help="pytest -k expression (default: the whole suite)")
    ap.add_argument("--min-margin", type=float, default=2.0, help="smallest acceptable bound / error (default 2)")
    ap.add_argument("--show", type=int, default=15, help="how many of the tightest margins to print")
    args = ap.parse_args(argv)
    unknown = set(args.only) - set(CONFIGS)
    if unknown:
        ap.error(f"unknown configuration(s) {sorted(unknown)}; known: {', '.join(CONFIGS)}")
    selected = [c for c in CONFIGS if not args.only or c in args.only]
    pytest_args = ["-k", args.k] if args.k else []
    out = []
    with tempfile.TemporaryDirectory(prefix="visfm_portability_") as tmp:
        logs = {c: Path(tmp) / f"margins_{i}.jsonl" for i, c in enumerate(selected)}
        for c in selected:
            res = run_config(c, CONFIGS[c], pytest_args, logs[c], Path(tmp) / "numba_cache_O0")
            out.append(res)
            print(f"{c:20s} rc={res['rc']}  {res['seconds']:6.0f} s  {res['summary']}", flush=True)
            for f in res["failed"]:
                print(f"    FAILED {f}", flush=True)
        margins = read_margins(logs)
    print()
    print(f"| {'margin':>8s} | {'configuration':20s} | {'error':>10s} | {'bound':>10s} | test :: quantity")
    print(f"|{'-' * 10}|{'-' * 22}|{'-' * 12}|{'-' * 12}|{'-' * 40}")
    for m, test, what, config, err, bound in margins[:args.show]:
        print(f"| {m:8.1f} | {config:20s} | {err:10.3g} | {bound:10.3g} | {test} :: {what}")
    tight = [m for m in margins if m[0] < args.min_margin]
    failed = [r["config"] for r in out if r["rc"] != 0]
    ok = not failed and not tight
    smallest = margins[0][0] if margins else None
    print(f"\n{len(margins)} recorded bounds; smallest margin {smallest if smallest is None else round(smallest, 2)}; "
          f"configurations failing: {failed or 'none'}")
    print(json.dumps({"configs": {r["config"]: r["summary"] for r in out}, "failed": failed,
                      "n_bounds": len(margins), "min_margin": smallest,
                      "below_min_margin": [f"{t} :: {w}" for _, t, w, *_ in tight], "ok": ok}))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
