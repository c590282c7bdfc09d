"""Choice of the compute backend of the closed-form hot path.

``"numpy"`` is the reference implementation (vectorised numpy, readable, the
one the equations in the docstrings map onto).  ``"numba"`` runs the same
arithmetic in compiled loops: p2o is one kernel call
(:func:`visfm_gtsam._kernels.p2o_solve`); both agree to ~1e-9 (1e-7 on the
ill-conditioned biased model; tested).

Resolution order: the ``backend=`` argument, then the ``VISFM_BACKEND``
environment variable, then automatic.  The automatic choice is made once per
process, at the first call that needs it, and never changes afterwards (so
what a process computes does not depend on how fast a compiler ran):

* numba's on-disk cache already holds the compiled kernels (any run after the
  first): ``"numba"``;
* the cache is cold (the first run after an install): ``"numpy"`` for the whole
  process, while a background process compiles the kernels (~20 s on a 2-core
  machine, on the other core) into the cache, so that the next process starts
  on ``"numba"``;
* numba not importable: ``"numpy"``.

:func:`visfm_gtsam.warmup.warm_up` compiles (or loads) the kernels in this process, now
(it runs the solvers, a layer above this module, so it lives there); called before
the first automatic resolution it fixes the automatic choice to ``"numba"``.
Tests and benchmarks that compare backends pass ``backend=`` or set
``VISFM_BACKEND`` instead of relying on the automatic choice.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from .errors import InputError

__all__ = ["resolve", "numba_available", "kernels_cached", "mark_warm", "BACKENDS"]

BACKENDS = ("numpy", "numba")
#: the kernels whose cache entries make the compiled path ready (the entry points the library calls)
_KERNELS = ("build_grid", "integrate", "eval_terms", "eval_velocity", "rotation_stats", "p2o_solve")
_numba_ok: bool | None = None
_auto: str | None = None          # decided automatic backend
_warm_proc = None                 # background compilation process


def numba_available() -> bool:
    global _numba_ok
    if _numba_ok is None:
        try:
            import numba  # noqa: F401
            _numba_ok = True
        except Exception:  # pragma: no cover - depends on the install
            _numba_ok = False
    return _numba_ok


def kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds every kernel for the current source (None: cannot tell)."""
    if not numba_available():
        return False
    try:
        from . import _kernels

        return all(bool(getattr(_kernels, name)._cache._cache_file._load_index()) for name in _KERNELS)
    except Exception:  # pragma: no cover - numba internals differ between versions
        return None


def _auto_backend() -> str:
    """The automatic backend of this process: decided at the first call, then fixed (see the module doc)."""
    global _auto, _warm_proc
    if _auto is not None:
        return _auto
    cached = kernels_cached()
    if cached is None or cached:
        _auto = "numba"
        return _auto
    _auto = "numpy"
    # compile for the next process; run from the folder that holds this very package, so that the child
    # imports the same files (numba keys its cache by the module's path) and not e.g. a source tree in the
    # current directory
    root = Path(__file__).resolve().parent.parent
    try:
        _warm_proc = subprocess.Popen([sys.executable, "-c", "from visfm_gtsam.warmup import warm_up; warm_up()"],
                                      cwd=root, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
    except OSError:  # pragma: no cover - no subprocesses here: the next process compiles on first use
        _warm_proc = None
    return _auto


def resolve(backend: str | None) -> str:
    """The backend to use for an explicit choice or None (auto, see the module doc)."""
    if backend is None:
        env = os.environ.get("VISFM_BACKEND")
        if env:
            backend = env
        elif not numba_available():
            return "numpy"
        else:
            return _auto_backend()
    if backend not in BACKENDS:
        raise InputError("backend", f"one of {BACKENDS} (or None)", repr(backend))
    if backend == "numba" and not numba_available():
        raise InputError("backend", "an installed numba for backend='numba'", "numba not importable")
    return backend


def mark_warm() -> None:
    """Record that the kernels are compiled in this process (called by ``warmup.warm_up``): if the
    automatic backend has not been decided yet, it is ``"numba"`` from now on; a decision already
    taken is kept (the automatic backend never changes within a process)."""
    global _auto
    if numba_available() and _auto is None:
        _auto = "numba"
