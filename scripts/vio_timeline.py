"""Timeline of one ``visfm vio`` run on images: when each process starts, tracks and consumes frames.

Usage::

    python scripts/vio_timeline.py -- runs/messy/clean --out /tmp/t.txt --quiet
    PYTHONPATH=BASE python scripts/vio_timeline.py -- runs/messy/clean --out /tmp/t.txt --quiet   # another tree

Everything after ``--`` goes to ``visfm vio``.  The run is the command itself, in this process, with time marks
added around three library points: ``FrameStream.start`` (the front-end process is started), the front end's loop
in the child (``recording._run_frontend``: its start, and frames 1, 32, 100, 200, ... handed over) and the
caller's iteration over the stream (frames 1, 32, 100, ... taken, the last one).  Times are seconds since this
process started (the child's marks on the same clock), with each process's CPU time at the mark.  Prints one
line per mark in time order, then (``--json``) one JSON object.  The child is started with the "spawn" method, so
it re-imports this file: the marks are installed there by the module-level code below.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

_MARKS = (1, 32, 100, 200, 300, 400, 600, 800, 1000)


def _process_start() -> float:
    """Wall-clock time (time.time) at which this process started (Linux /proc; now elsewhere)."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = float(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return time.time() - (uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        return time.time()


if "VISFM_TIMELINE_T0" not in os.environ:
    os.environ["VISFM_TIMELINE_T0"] = repr(_process_start())
    os.environ["VISFM_TIMELINE_DIR"] = tempfile.mkdtemp(prefix="visfm_timeline_")
_T0 = float(os.environ["VISFM_TIMELINE_T0"])
_ROLE = "main" if __name__ == "__main__" else "child"
_LOG = os.path.join(os.environ["VISFM_TIMELINE_DIR"], f"{_ROLE}_{os.getpid()}.jsonl")


def _mark(event: str) -> None:
    with open(_LOG, "a") as f:
        f.write(json.dumps({"process": _ROLE, "event": event, "t": time.time() - _T0,
                            "cpu": time.process_time()}) + "\n")


def _install() -> None:
    import visfm_gtsam.recording as rec

    if _ROLE == "child":
        run_frontend = rec._run_frontend

        def marked_frontend(rig, imu, it, frontend, progress, n, emit=None, blackouts=None):
            _mark("front end starts")
            count = [0]

            def marked_emit(frame):
                count[0] += 1
                if count[0] in _MARKS:
                    _mark(f"frame {count[0]} handed over")
                emit(frame)

            out = run_frontend(rig, imu, it, frontend, progress, n, emit=marked_emit, blackouts=blackouts)
            _mark(f"front end done ({count[0]} frames)")
            return out

        rec._run_frontend = marked_frontend
        return
    start, iterate = rec.FrameStream.start, rec.FrameStream.__iter__

    def marked_start(self):
        if self._child is None:
            _mark("front-end process started")
        start(self)

    def marked_iter(self):
        k = 0
        for frame in iterate(self):
            k += 1
            if k in _MARKS:
                _mark(f"frame {k} taken")
            yield frame
        _mark(f"last frame taken ({k})")

    rec.FrameStream.start = marked_start
    rec.FrameStream.__iter__ = marked_iter


_install()


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="also print one JSON object with every mark")
    ap.add_argument("vio_args", nargs=argparse.REMAINDER, help="-- then the arguments of visfm vio")
    args = ap.parse_args(argv)
    vio_args = args.vio_args[1:] if args.vio_args[:1] == ["--"] else args.vio_args
    if not vio_args:
        ap.error("the arguments of visfm vio after --")
    from visfm_gtsam.cli.main import main as visfm

    _mark("python up")
    try:
        rc = visfm(["vio", *vio_args])
    finally:
        _mark("command done")
    folder = os.environ["VISFM_TIMELINE_DIR"]
    rows = []
    for name in sorted(os.listdir(folder)):
        with open(os.path.join(folder, name)) as f:
            rows.extend(json.loads(line) for line in f if line.strip())
    rows.sort(key=lambda r: r["t"])
    for r in rows:
        print(f"{r['t']:7.3f} s  {r['process']:5s}  cpu {r['cpu']:6.3f} s  {r['event']}")
    if args.json:
        print(json.dumps({"rc": rc, "marks": rows}))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
