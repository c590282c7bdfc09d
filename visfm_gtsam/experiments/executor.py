"""Parallel execution of independent experiment tasks.

Three interchangeable back-ends behind :func:`open_pool`, each yielding
``(task, result)`` pairs as tasks finish (:meth:`Pool.imap_unordered`):

* ``jobs == 1``: in this process, in order (no pickling; easiest to debug);
* ``jobs > 1``: :class:`concurrent.futures.ProcessPoolExecutor`;
* ``scheduler="tcp://HOST:PORT"``: a Dask distributed cluster through
  ``distributed.Client`` (a concurrent.futures-style executor).  ``distributed``
  is optional (``pip install visfm_gtsam[dask]``) and imported only here, only
  when a scheduler is given.

Results never depend on the back-end: every task carries its own seeds.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

from ..errors import ConfigError

__all__ = ["Pool", "open_pool", "default_jobs"]

log = logging.getLogger(__name__)


def default_jobs() -> int:
    """Cores available to this process."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


class Pool:
    """Common interface: ``imap_unordered(fn, tasks)`` and a description for meta.json."""

    description = ""
    workers = 1

    def imap_unordered(self, fn: Callable, tasks: Iterable) -> Iterator[tuple[object, object]]:
        raise NotImplementedError


class _SerialPool(Pool):
    description = "serial"

    def imap_unordered(self, fn, tasks):
        for t in tasks:
            yield t, fn(t)


class _ProcessPool(Pool):
    def __init__(self, ex: cf.ProcessPoolExecutor, jobs: int):
        self._ex = ex
        self.workers = jobs
        self.description = f"process pool ({jobs} workers)"

    def imap_unordered(self, fn, tasks):
        futures = {self._ex.submit(fn, t): t for t in tasks}
        try:
            for f in cf.as_completed(futures):
                yield futures[f], f.result()
        finally:
            for f in futures:
                f.cancel()


class _DaskPool(Pool):
    def __init__(self, client, as_completed):
        self._client = client
        self._as_completed = as_completed
        try:
            self.workers = max(sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()), 1)
        except Exception:  # pragma: no cover - informational only
            self.workers = 0
        self.description = f"dask distributed at {client.scheduler.address} ({self.workers} threads)"

    def imap_unordered(self, fn, tasks):
        tasks = list(tasks)
        futures = self._client.map(fn, tasks, pure=False)
        index = {f.key: t for f, t in zip(futures, tasks)}
        try:
            with self._client.as_current():
                for f in self._as_completed(futures):
                    yield index[f.key], f.result()
        finally:
            self._client.cancel(futures)


@contextmanager
def open_pool(jobs: int | None = None, scheduler: str | None = None) -> Iterator[Pool]:
    """A :class:`Pool` for ``jobs`` local processes or the Dask scheduler at ``scheduler``."""
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError as exc:
            raise ConfigError("--scheduler", "the optional 'distributed' package (pip install 'visfm_gtsam[dask]')",
                              "it is not installed") from exc
        try:
            client = Client(scheduler, timeout=30, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ConfigError("--scheduler", "the address of a running Dask scheduler (tcp://HOST:PORT)",
                              f"{scheduler!r}: {exc}") from exc
        try:
            yield _DaskPool(client, as_completed)
        finally:
            client.close()
        return
    jobs = default_jobs() if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError("--jobs", "a positive integer", repr(jobs))
    if jobs == 1:
        yield _SerialPool()
        return
    ex = cf.ProcessPoolExecutor(max_workers=jobs)
    try:
        yield _ProcessPool(ex, jobs)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
