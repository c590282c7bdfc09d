"""The optional Rerun SDK: imported only when a recording is asked for."""

from __future__ import annotations

import os
import sys

from ..errors import InputError

__all__ = ["INSTALL_HINT", "require_rerun"]

#: What to install for ``--rerun`` (the package's ``viewer`` extra).
INSTALL_HINT = 'pip install "visfm_gtsam[viewer]"  (or: pip install rerun-sdk)'


def require_rerun(field: str = "--rerun", *, spawn: bool = False):
    """The ``rerun`` module; InputError naming ``field`` and the one line to install when it is missing.

    spawn: a viewer is to be opened (``--rerun`` without a file): on Linux without a display
    (neither DISPLAY nor WAYLAND_DISPLAY set) that is refused up front, asking for a file instead."""
    try:
        import rerun
    except ImportError as exc:
        raise InputError(field, f"the Rerun SDK ({INSTALL_HINT})", f"{type(exc).__name__}: {exc}") from None
    if spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                           or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError(field, "a .rrd file to write (no display here to open the viewer on)", "no file name")
    return rerun
