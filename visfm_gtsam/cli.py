"""``visfm`` command line: thin wrappers over library functions.

Subcommands: ``demo``, ``init``, ``vio``, ``experiment``.  Caller mistakes
(:class:`InputError`) print one line ``visfm: error: ...`` and exit with code 2;
no traceback.
"""

from __future__ import annotations

import argparse
import sys

from .errors import InputError, VisfmError

__all__ = ["main", "build_parser"]


def _add_demo(sub):
    p = sub.add_parser("demo", help="run the closed-form solvers on synthetic and embedded real windows")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic part")
    p.set_defaults(func=_run_demo)


def _run_demo(args) -> int:
    from .demo import run_demo
    return run_demo(seed=args.seed)


def _add_experiment(sub):
    p = sub.add_parser("experiment", help="run a paper experiment (see --list)")
    try:
        from .experiments import cli as exp_cli
    except ImportError:  # pragma: no cover - the experiments package is optional at import time
        p.set_defaults(func=lambda a: _fail("experiments are not available in this install"))
        return
    exp_cli.configure(p)
    p.set_defaults(func=exp_cli.run)


def _fail(msg: str) -> int:
    print(f"visfm: error: {msg}", file=sys.stderr)
    return 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="visfm", description="closed-form visual-inertial initialisation")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_demo(sub)
    _add_experiment(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        return _fail(str(exc))
    except VisfmError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:  # pragma: no cover
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
