"""The ``visfm`` command: thin wrappers over library calls (see :mod:`.main`).

``main`` (parser and dispatch), ``init`` (``visfm init``'s JSON), ``demo`` and
``report`` (``visfm vio`` / ``visfm demo`` outputs), ``experiment``.
"""

from .main import build_parser, main

__all__ = ["main", "build_parser"]
