"""Choice of the compute backend of the closed-form hot path.

``"numpy"`` is the reference implementation (vectorised numpy, readable, the
one the equations in the docstrings map onto).  ``"numba"`` runs the same
arithmetic in compiled loops (one pass over the observations, no temporaries)
and is the default when numba imports; both agree to ~1e-9 (1e-7 on the ill-conditioned
biased model; tested).

Resolution order: the ``backend=`` argument, then the ``VISFM_BACKEND``
environment variable, then numba if available.  The first numba call of a
process loads the kernels from numba's on-disk cache (compiling them once,
a few seconds, on a fresh install); :func:`warm_up` does that eagerly.
"""

from __future__ import annotations

import os

from .errors import InputError

__all__ = ["resolve", "numba_available", "warm_up", "BACKENDS"]

BACKENDS = ("numpy", "numba")
_numba_ok: bool | None = None


def numba_available() -> bool:
    global _numba_ok
    if _numba_ok is None:
        try:
            import numba  # noqa: F401
            _numba_ok = True
        except Exception:  # pragma: no cover - depends on the install
            _numba_ok = False
    return _numba_ok


def resolve(backend: str | None) -> str:
    """The backend to use for an explicit choice or None (auto)."""
    if backend is None:
        backend = os.environ.get("VISFM_BACKEND") or ("numba" if numba_available() else "numpy")
    if backend not in BACKENDS:
        raise InputError("backend", f"one of {BACKENDS} (or None)", repr(backend))
    if backend == "numba" and not numba_available():
        raise InputError("backend", "an installed numba for backend='numba'", "numba not importable")
    return backend


def warm_up() -> None:
    """Load (or compile) the numba kernels now rather than on the first solve."""
    if numba_available():
        from . import _kernels
        _kernels.warm_up()
