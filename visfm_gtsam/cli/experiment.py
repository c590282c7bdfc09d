"""``visfm experiment``: run a paper experiment into a run folder.

::

    visfm experiment --list
    visfm experiment NAME [--config FILE] [--set KEY=VALUE ...] [--jobs N]
                          [--scheduler tcp://HOST:PORT] [--out DIR] [--overwrite]

The config is the experiment's defaults (identical to ``configs/NAME.yaml``),
updated by ``--config FILE`` and then by each ``--set`` (e.g.
``--set noise.sigma_px=0.2``, ``--set windows.step=8``).  ``--out`` defaults to
``runs/NAME``.  Each script ``scripts/NAME.py`` is the same command with NAME
fixed (:func:`script_main`).
"""

from __future__ import annotations

import argparse
import shlex
import sys

from ..errors import InputError, VisfmError

__all__ = ["configure", "run", "script_main"]


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML preset loaded over the experiment's defaults")
    p.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config value, e.g. noise.sigma_px=0.2 (repeatable)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local worker processes (default: every core; 1 for timing)")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="run on the Dask distributed scheduler at ADDR (tcp://HOST:PORT) instead")
    p.add_argument("--out", metavar="DIR", default=None, help="run folder (default: runs/NAME)")
    p.add_argument("--overwrite", action="store_true", help="recompute everything in an existing run folder")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as YAML and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``experiment`` arguments to ``parser`` (the ``visfm experiment`` subparser)."""
    parser.add_argument("name", nargs="?", metavar="NAME", help="experiment to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the experiments and exit")
    _add_options(parser)


def _list() -> str:
    from ..experiments import EXPERIMENTS

    width = max(len(n) for n in EXPERIMENTS)
    return "\n".join(f"{n:<{width}}  {e.title}" for n, e in EXPERIMENTS.items())


def run(args: argparse.Namespace) -> int:
    """Run ``args.name``; returns an exit code.  Caller mistakes raise :class:`ConfigError`."""
    from ..config import dump_yaml, load_config
    from ..experiments import EXPERIMENTS, get_experiment
    from ..experiments.runner import run_experiment

    if args.list:
        print(_list())
        return 0
    if not args.name:
        raise InputError("NAME", f"an experiment name, one of {', '.join(EXPERIMENTS)}", "none")
    exp = get_experiment(args.name)
    cfg = load_config(exp.config_cls, args.config, args.overrides, base=exp.defaults())
    if args.print_config:
        print(dump_yaml(cfg), end="")
        return 0
    out = args.out or f"runs/{exp.name}"
    res = run_experiment(exp, cfg, out, jobs=args.jobs, scheduler=args.scheduler, overwrite=args.overwrite,
                         progress=not args.no_progress, command=shlex.join(sys.argv))
    print(f"{exp.name}: {res.n_tasks} tasks ({res.n_computed} computed, {res.n_reused} reused) "
          f"in {res.wall_time:.1f} s -> {res.folder}")
    for f in res.files:
        print(f"  {f}")
    return 0


def script_main(name: str, argv=None) -> int:
    """Entry point of ``scripts/<name>.py``: the ``visfm experiment`` options with NAME fixed."""
    parser = argparse.ArgumentParser(prog=f"{name}.py", description=f"visfm experiment {name}")
    _add_options(parser)
    args = parser.parse_args(argv)
    args.name, args.list = name, False
    try:
        return run(args)
    except (InputError, VisfmError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        return 130
