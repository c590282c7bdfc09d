"""Choice of the compute backend of the closed-form hot path.

``"numpy"`` is the reference implementation (vectorised numpy, readable, the
one the equations in the docstrings map onto).  ``"numba"`` runs the same
arithmetic in compiled loops: p2o is one kernel call
(:func:`visfm_gtsam._kernels.p2o_solve`); both agree to ~1e-9 (1e-7 on the
ill-conditioned biased model; tested).

Resolution order: the ``backend=`` argument, then the ``VISFM_BACKEND``
environment variable, then automatic.  The automatic choice is made once per
process, at the first call that needs it, and never changes afterwards (so
what a process computes does not depend on what happened to the cache while it
ran):

* numba's on-disk cache holds the compiled kernels (after ``visfm warmup``, or
  any earlier process that compiled them): ``"numba"``; the first call of the
  process loads them from the cache (~1 s, once);
* the cache is cold (the first run after an install, or after an upgrade that
  changed ``_kernels.py``): ``"numpy"`` for the whole process.  Nothing is
  compiled and no process is started: a library call does only what its caller
  asked for, and the first call costs what every later numpy call costs;
* numba not importable, or its cache cannot be read (numba internals differ
  between versions): ``"numpy"``.

The kernels are compiled only when asked for: ``visfm warmup`` on the command
line, or :func:`visfm_gtsam.warm_up` (``visfm_gtsam.warmup``; it runs the solvers,
a layer above this module, so it lives there), which compiles them in the
calling process (~20 s once on a 2-core machine) into numba's cache; called
before the first automatic resolution it also fixes this process's automatic
choice to ``"numba"``.  An explicit ``backend="numba"`` (or
``VISFM_BACKEND=numba``) on a cold cache compiles each kernel in the calling
process at its first use.  Tests and benchmarks that compare backends pass
``backend=`` or set ``VISFM_BACKEND`` instead of relying on the automatic choice.
"""

from __future__ import annotations

import os

from .errors import InputError

__all__ = ["resolve", "numba_available", "kernels_cached", "mark_warm", "BACKENDS"]

BACKENDS = ("numpy", "numba")
#: the kernels whose cache entries make the compiled path ready (the entry points the library calls)
_KERNELS = ("build_grid", "integrate", "eval_terms", "eval_velocity", "rotation_stats", "p2o_solve")
_numba_ok: bool | None = None
_auto: str | None = None          # decided automatic backend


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
    global _auto
    if _auto is None:
        cached = kernels_cached()
        _auto = "numba" if cached else "numpy"  # None (the cache cannot be read): nothing compiles implicitly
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
