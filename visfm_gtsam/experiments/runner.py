"""The experiment runner: tasks -> pool -> run folder.

An :class:`Experiment` is data: a config class with its defaults, a task list
built from a config, a module-level ``execute(task) -> rows`` (picklable, so it
runs in worker processes or on a Dask cluster), the CSV columns and a
``report(cfg, rows, folder)`` that writes summaries and figures.

:func:`run_experiment` does, in a run folder:

1. ``config.yaml``: the resolved config.  A folder that already holds results
   of a *different* config is refused (use ``overwrite`` or another folder).
2. ``results.csv``: the tidy table, one row per task output row (window x
   realisation x setting x solver variant) with a ``task`` column.  Tasks whose
   rows are all present are reused, the others computed; rows are appended as
   tasks finish (an interrupted run resumes) and the file is rewritten in task
   order at the end, so it does not depend on the number of jobs.
3. the experiment's report: summary CSVs and PNG figures.
4. ``meta.json``: seed, package version, command line, start/end time, wall
   time, jobs, pool, load average, task counts, and earlier invocations.

Progress is a tqdm bar on stderr (only when ``progress`` is true and stderr is
a terminal).
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import logging
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from .. import __version__
from ..errors import ConfigError
from ..config import dump_yaml, from_mapping, load_yaml, to_mapping
from .executor import default_jobs, open_pool

__all__ = ["Experiment", "RunResult", "run_experiment", "read_results", "RESULTS", "CONFIG", "META"]

log = logging.getLogger(__name__)

RESULTS = "results.csv"
CONFIG = "config.yaml"
META = "meta.json"


@dataclass(frozen=True)
class Experiment:
    """One reproducible experiment (see module docstring)."""

    name: str
    title: str
    config_cls: type
    defaults: Callable[[], object]
    tasks: Callable[[object], list]
    execute: Callable[[object], list]
    columns: tuple[tuple[str, type], ...]
    report: Callable[[object, list, Path], list]
    default_jobs: int | None = None  # None: every core
    describe: Callable[[object], dict] | None = None  # extra facts for meta.json


@dataclass(frozen=True)
class RunResult:
    folder: Path
    n_tasks: int
    n_computed: int
    n_reused: int
    wall_time: float
    files: tuple[Path, ...] = field(default_factory=tuple)


def _parse(value: str, tp: type):
    if value == "" or value == "nan":
        return float("nan") if tp is float else (None if tp is not str else "")
    if tp is bool:
        return value == "True"
    if tp is int:
        return int(value)
    if tp is float:
        return float(value)
    return value


def read_results(path: Path, columns: Sequence[tuple[str, type]]) -> list[dict]:
    """Rows of a results CSV, typed by ``columns``; a missing file is no rows."""
    if not path.is_file():
        return []
    types = dict(columns)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None:
            return []
        if list(reader.fieldnames) != [c for c, _ in columns]:
            raise ConfigError(str(path), f"the columns {[c for c, _ in columns]}",
                              f"{reader.fieldnames} (results of another version; use --overwrite)")
        rows = []
        for r in reader:
            if None in r or any(v is None for v in r.values()):  # a truncated last line
                continue
            rows.append({k: _parse(v, types[k]) for k, v in r.items()})
        return rows


def _fmt(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_rows(fh, names, rows):
    w = csv.writer(fh, lineterminator="\n")
    for r in rows:
        w.writerow([_fmt(r[n]) for n in names])


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def _loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def _prepare_folder(exp: Experiment, cfg, folder: Path, overwrite: bool):
    cfg_path = folder / CONFIG
    if overwrite and folder.exists():
        for p in [folder / RESULTS, folder / META, cfg_path, *folder.glob("*.png"), *folder.glob("summary*.csv")]:
            if p.is_file():
                p.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    if cfg_path.is_file():
        try:
            old = from_mapping(exp.config_cls, load_yaml(cfg_path), base=exp.defaults())
        except ConfigError as exc:
            raise ConfigError(str(cfg_path), "the config of this experiment (use --overwrite to replace the run)",
                              str(exc)) from exc
        if to_mapping(old) != to_mapping(cfg):
            raise ConfigError(str(folder), "a run folder of the same config, or --overwrite",
                              f"a folder holding results of another config ({cfg_path})")
    cfg_path.write_text(dump_yaml(cfg))


def run_experiment(exp: Experiment, cfg, out: str | Path, *, jobs: int | None = None, scheduler: str | None = None,
                   overwrite: bool = False, progress: bool = False, command: str = "") -> RunResult:
    """Run (or complete) ``exp`` with ``cfg`` in the folder ``out``; see the module docstring."""
    folder = Path(out)
    t_wall = time.perf_counter()
    started = _now()
    load_start = _loadavg()
    _prepare_folder(exp, cfg, folder, overwrite)
    names = [c for c, _ in exp.columns]
    tasks = exp.tasks(cfg)
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):  # pragma: no cover - a bug in a task list
        raise RuntimeError(f"{exp.name}: duplicate task keys")
    res_path = folder / RESULTS
    rows = read_results(res_path, exp.columns)
    by_task: dict[str, list] = {}
    for r in rows:
        by_task.setdefault(r["task"], []).append(r)
    done = {t.key for t in tasks if len(by_task.get(t.key, ())) == t.n_rows}
    pending = [t for t in tasks if t.key not in done]
    # keep only complete tasks of this task list, then append the new ones
    with res_path.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerow(names)
        _write_rows(fh, names, [r for t in tasks if t.key in done for r in by_task[t.key]])
    log.info("%s: %d tasks, %d reused, %d to compute", exp.name, len(tasks), len(done), len(pending))
    jobs_used = None if scheduler else (jobs if jobs is not None else (exp.default_jobs or default_jobs()))
    pool_desc = "none (all tasks reused)"
    t_compute = 0.0
    if pending:
        from tqdm import tqdm

        t_c = time.perf_counter()
        with open_pool(jobs_used, scheduler) as pool, res_path.open("a", newline="") as fh:
            pool_desc = pool.description
            bar = tqdm(total=len(pending), desc=exp.name, unit="task", file=sys.stderr, dynamic_ncols=True,
                       disable=None if progress else True)
            try:
                for task, out_rows in pool.imap_unordered(exp.execute, pending):
                    if len(out_rows) != task.n_rows:  # pragma: no cover - a bug in an experiment
                        raise RuntimeError(f"{exp.name}: task {task.key} returned {len(out_rows)} rows, "
                                           f"expected {task.n_rows}")
                    by_task[task.key] = out_rows
                    _write_rows(fh, names, out_rows)
                    fh.flush()
                    bar.update(1)
            finally:
                bar.close()
        t_compute = time.perf_counter() - t_c
    all_rows = [r for t in tasks for r in by_task[t.key]]
    with res_path.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerow(names)
        _write_rows(fh, names, all_rows)
    files = list(exp.report(cfg, all_rows, folder))
    wall = time.perf_counter() - t_wall
    meta_path = folder / META
    history = []
    if meta_path.is_file() and not overwrite:
        try:
            old = json.loads(meta_path.read_text())
            history = old.get("history", []) + [{k: old.get(k) for k in
                                                 ("start_time", "end_time", "wall_time_s", "tasks_computed",
                                                  "jobs", "pool", "loadavg_start", "loadavg_end")}]
        except (OSError, ValueError):  # pragma: no cover - an unreadable old meta is replaced
            history = []
    meta = {
        "experiment": exp.name,
        "seed": getattr(cfg, "seed", None),
        "package": "visfm_gtsam",
        "version": __version__,
        "command": command,
        "start_time": started,
        "end_time": _now(),
        "wall_time_s": round(wall, 3),
        "compute_time_s": round(t_compute, 3),
        "jobs": jobs_used,
        "scheduler": scheduler,
        "pool": pool_desc,
        "tasks": len(tasks),
        "tasks_computed": len(pending),
        "tasks_reused": len(done),
        "rows": len(all_rows),
        "loadavg_start": load_start,
        "loadavg_end": _loadavg(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "history": history,
    }
    if exp.describe is not None:
        meta.update(exp.describe(cfg))
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    return RunResult(folder, len(tasks), len(pending), len(done), wall,
                     tuple([res_path, folder / CONFIG, meta_path, *files]))
