"""``visfm`` command line: thin wrappers over library functions.

Subcommands: ``demo``, ``init``, ``vio``, ``track``, ``experiment``, ``warmup``.  Caller mistakes
(:class:`InputError`, and argument vectors argparse refuses) print one line
``visfm: error: ...`` on stderr and exit with code 2; no traceback, no usage
dump (``--help`` prints the usage).
"""

from __future__ import annotations

import argparse
import os
import sys

from ..errors import InputError, VisfmError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error: ``visfm: error: <message> (see 'visfm init --help')``, exit code 2."""

    def error(self, message):
        self.exit(2, f"visfm: error: {' '.join(message.split())} (see '{self.prog} --help')\n")


def _args_demo(p):
    p.add_argument("--out", default="visfm_demo", help="output folder (default ./visfm_demo)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_demo)


def _run_demo(args) -> int:
    from .demo import run_demo
    return run_demo(out=args.out, plots=not args.no_plots, progress=not args.quiet)


_DATA_HELP = ("EqVIO/tracks CSV, EuRoC ASL folder (images: the front end) or ROS bag (with --calib); "
              "default: the embedded data")


def _add_source(p, tracks: bool = True):
    if tracks:
        p.add_argument("--tracks", choices=("auto", "frontend", "groundtruth"), default="auto",
                       help="where the tracks come from: auto (the file's, else the front end on the images), "
                            "frontend, or groundtruth (synthesised from an ASL folder's ground truth)")
    p.add_argument("--calib", default=None, metavar="CAMCHAIN",
                   help="Kalibr camchain-imucam.yaml (cameras, image topics, timeshift); required for a bag")
    p.add_argument("--imu-calib", default=None, metavar="IMU_YAML", help="Kalibr imu.yaml (noise, IMU topic)")
    p.add_argument("--strict", action="store_true",
                   help="stop at the first damaged image (default: skip its frame, count it, warn)")
    p.add_argument("--max-imu-gap", type=float, default=None, metavar="S",
                   help="largest accepted interval between IMU samples, s (default 10x the median interval)")
    p.add_argument("--cameras", default=None, metavar="I,J",
                   help="indices of the cameras to use, e.g. 0 for a stereo folder whose cam1 is empty "
                        "(default: all)")


def _source_options(args) -> dict:
    """strict / max_imu_gap / cameras of :func:`visfm_gtsam.recording.load_recording` from ``args``."""
    cams = None
    if args.cameras is not None:
        try:
            cams = tuple(int(x) for x in args.cameras.split(","))
        except ValueError:
            raise InputError("--cameras", "comma-separated camera indices, e.g. 0 or 0,1", repr(args.cameras)) from None
    return {"strict": args.strict, "max_imu_gap": args.max_imu_gap, "cameras": cams}


def _add_config(p):
    p.add_argument("--config", default=None, metavar="FILE",
                   help="YAML preset of the configuration tree (sections frontend, imu, init, smoother); it "
                        "states only what it changes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one value of the tree, e.g. --set init.window_frames=21 --set "
                        "frontend.max_tracks=150 --set imu.acc_noise_density=0.02 (repeatable)")


def _load_config(args):
    from ..vio.config import load_vio_config

    return load_vio_config(args.config, args.set)


def _add_rerun(p):
    p.add_argument("--rerun", nargs="?", const="", default=None, metavar="FILE.rrd",
                   help="write a Rerun recording of the run (without FILE: open the viewer); needs the viewer "
                        "extra: pip install \"visfm_gtsam[viewer]\"")
    p.add_argument("--rerun-every", type=int, default=4, metavar="N",
                   help="log the images and their tracks every N-th frame (default 4)")


def _args_init(p):
    from .init import InitDefaults
    d = InitDefaults()
    p.add_argument("data", nargs="?", default=None, help=_DATA_HELP)
    p.add_argument("--t0", type=float, required=True, help="window start, s from the start of the data")
    p.add_argument("--frames", type=int, default=None,
                   help=f"frames in the window (default {d.frames}, fewer when the data is shorter)")
    p.add_argument("--stride", type=int, default=None, help=f"use every S-th frame (default {d.stride})")
    p.add_argument("--solver", choices=("p2o", "o2o"), default=None, help="default: init.solver (p2o)")
    p.add_argument("--no-refine", action="store_true", help="closed form only (no LM)")
    p.add_argument("--acc-bias", default=None, metavar="BX,BY,BZ",
                   help="known accelerometer bias, m/s^2, gtsam sign (removed and held; e.g. from a previous vio)")
    p.add_argument("--no-grow", action="store_true",
                   help=f"only the first window (default: also {', '.join(map(str, d.grow))} frames while the "
                        f"window is refused or its gravity tilt std exceeds {d.max_tilt_std_deg:g} deg)")
    _add_source(p)
    _add_config(p)
    _add_rerun(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.set_defaults(func=_run_init)


def _run_init(args) -> int:
    import json

    from .init import init_at

    ba = None
    if args.acc_bias is not None:
        try:
            ba = [float(x) for x in args.acc_bias.split(",")]
        except ValueError:
            ba = None
        if ba is None or len(ba) != 3:
            raise InputError("--acc-bias", "three comma-separated numbers BX,BY,BZ", repr(args.acc_bias))
    kw = {"grow": ()} if args.no_grow else {}
    if args.rerun is not None:
        from ..viewer import require_rerun

        require_rerun(spawn=not args.rerun)
    cfg = _load_config(args)
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        def bar(it):
            return tqdm(it, unit="frame", file=sys.stderr, leave=False, desc="track")
    rep = init_at(args.data, args.t0, frames=args.frames, stride=args.stride, solver=args.solver,
                  do_refine=not args.no_refine, known_acc_bias=ba, tracks=args.tracks, calib=args.calib,
                  imu_calib=args.imu_calib, config=cfg, progress=bar, rerun=args.rerun, rerun_every=args.rerun_every,
                  **_source_options(args), **kw)
    if args.json:
        print(json.dumps(rep))
    else:
        for k, v in rep.items():
            print(f"{k:>12s}: {v}")
    return 0


def _args_vio(p):
    p.add_argument("data", nargs="?", default=None, help=_DATA_HELP)
    _add_config(p)
    p.add_argument("--out", default="traj.txt", help="TUM trajectory file; a .csv, PNGs and the resolved "
                                                      "configuration go next to it")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_source(p)
    _add_rerun(p)
    p.set_defaults(func=_run_vio)


def _run_vio(args) -> int:
    from .vio import run_vio_command
    return run_vio_command(args.data, out=args.out, config_file=args.config, overrides=args.set,
                           plots=not args.no_plots, progress=not args.quiet, tracks=args.tracks,
                           calib=args.calib, imu_calib=args.imu_calib, rerun=args.rerun, rerun_every=args.rerun_every,
                           **_source_options(args))


def _args_track(p):
    p.add_argument("data", help="EuRoC ASL folder with images, or a ROS bag (with --calib)")
    p.add_argument("--out", default="tracks.csv", help="tracks CSV (.csv or .csv.gz); an overlay PNG goes next to it")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_source(p, tracks=False)
    _add_config(p)
    p.set_defaults(func=_run_track)


def _run_track(args) -> int:
    from .track import run_track_command
    cfg = _load_config(args)
    return run_track_command(args.data, out=args.out, calib=args.calib, imu_calib=args.imu_calib,
                             config=cfg, progress=not args.quiet, **_source_options(args))


def _args_experiment(p):
    try:
        from . import experiment as exp_cli
    except ImportError:  # pragma: no cover - the experiments package is optional at import time
        p.set_defaults(func=lambda a: _fail("experiments are not available in this install"))
        return
    exp_cli.configure(p)
    p.set_defaults(func=exp_cli.run)


def _args_warmup(p):
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.set_defaults(func=_run_warmup)


def _run_warmup(args) -> int:
    import json

    from ..warmup import warm_up

    r = warm_up()
    if args.json:
        print(json.dumps({"backend": r.backend, "seconds": r.seconds, "was_cached": r.was_cached,
                          "compiled": r.compiled}))
    elif not r.compiled:
        print("numba is not installed: nothing to compile, the numpy reference serves")
    else:
        how = "loaded from numba's cache" if r.was_cached else "compiled into numba's cache"
        print(f"p2o kernels {how} in {r.seconds:.1f} s; backend=None resolves to {r.backend!r} "
              f"(later processes: 'numba' while the cache holds the kernels)")
    return 0


def _fail(msg: str) -> int:
    print(f"visfm: error: {msg}", file=sys.stderr)
    return 2


#: subcommand -> (one-line help, the function adding its arguments)
COMMANDS = {
    "demo": ("vio on the embedded real data (EuRoC V1_01, 30 s) with default settings", _args_demo),
    "init": ("initialise on the window that starts at --t0 (closed form + gates + LM)", _args_init),
    "vio": ("initialise and run iSAM2 VIO to the end of the data", _args_vio),
    "track": ("run the image front end alone and write the tracks (a CSV init/vio read)", _args_track),
    "experiment": ("run a paper experiment (see --list)", _args_experiment),
    "warmup": ("compile the p2o kernels (numba) into numba's cache, once after installing; later processes use "
               "the compiled path", _args_warmup),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``visfm`` parser.  command: build only that subcommand's arguments (the others are listed with
    their help line but take none) -- what :func:`main` does for the subcommand it runs, so that a run does
    not import the modules another subcommand's defaults come from; None: every subcommand in full."""
    parser = _Parser(prog="visfm", description="closed-form visual-inertial initialisation")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (text, add_args) in COMMANDS.items():
        p = sub.add_parser(name, help=text)
        if command is None or name == command:
            add_args(p)
    return parser


def main(argv=None) -> int:
    """Run ``visfm`` with ``argv`` (default: sys.argv[1:]); returns the exit code (0, 1 or 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a refused argument vector (2, one line already printed)
        return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        return _fail(str(exc))
    except VisfmError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:  # pragma: no cover
        return 130
    except BrokenPipeError:  # output piped into e.g. head
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:  # pragma: no cover
            pass
        return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
