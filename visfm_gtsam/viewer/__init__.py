"""Rerun recordings of a run (the optional ``viewer`` extra: ``pip install "visfm_gtsam[viewer]"``).

:class:`RunLogger` records a ``visfm vio`` / ``visfm init`` run, or your own loop, into a ``.rrd``
file or a spawned viewer; :func:`read_recording` reads a recording back (entities, rows, times) with
Rerun's own reader.  Nothing here imports ``rerun`` until a logger is made or a file read, and no
stage of the pipeline imports this package: the pipeline talks to it through
:class:`visfm_gtsam.vio.pipeline.VioObserver`.  Entities and colours: docs/viewer.md.
"""

from ._rerun import INSTALL_HINT, require_rerun
from .config import ViewerConfig
from .logger import COLORS, TIMELINE, RunLogger, default_blueprint, record_init
from .readback import EntityData, read_recording

__all__ = ["RunLogger", "record_init", "default_blueprint", "ViewerConfig", "read_recording", "EntityData",
           "require_rerun", "INSTALL_HINT", "TIMELINE", "COLORS"]
