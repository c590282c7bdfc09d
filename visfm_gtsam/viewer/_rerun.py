"""The optional Rerun SDK: imported only when a recording is asked for."""

from __future__ import annotations

from ..errors import InputError

__all__ = ["INSTALL_HINT", "require_rerun"]

#: What to install for ``--rerun`` (the package's ``viewer`` extra).
INSTALL_HINT = 'pip install "visfm_gtsam[viewer]"  (or: pip install rerun-sdk)'


def require_rerun(field: str = "--rerun"):
    """The ``rerun`` module; InputError naming ``field`` and the one line to install when it is missing."""
    try:
        import rerun
    except ImportError as exc:
        raise InputError(field, f"the Rerun SDK ({INSTALL_HINT})", f"{type(exc).__name__}: {exc}") from None
    return rerun
