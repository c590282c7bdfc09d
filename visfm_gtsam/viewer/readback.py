"""Read a recording back with Rerun's own reader (``rerun.chunk.RrdReader``): per entity, its rows,
their times on the recording's timeline and the values of each component."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._rerun import require_rerun

__all__ = ["EntityData", "read_recording"]


@dataclass(eq=False)
class EntityData:
    """The rows of one entity: ``times`` (n,) int64 ns on the timeline (empty for static rows),
    ``static`` rows' count, and ``columns``: component name (e.g. ``"Points3D:positions"``) -> list of
    the n row values (each a list, as Arrow holds them), in time order."""

    path: str
    times: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    static: int = 0
    columns: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.times.size)


def read_recording(path, timeline: str = "time") -> dict:
    """{entity path: :class:`EntityData`} of the first recording in the .rrd file ``path``; rows
    sorted by their time on ``timeline``."""
    require_rerun("path")
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise InputError("path", "an existing .rrd file", repr(str(p)))
    parts: dict = {}
    for chunk in RrdReader(p).stream().to_chunks():
        batch = chunk.to_record_batch()
        ent = parts.setdefault(chunk.entity_path, {"rows": [], "static": 0})
        n = chunk.num_rows
        if chunk.is_static or timeline not in batch.schema.names:
            ent["static"] += n * chunk.is_static
            times = [-1] * n
        else:
            col = batch.column(timeline)
            times = [-1 if v is None else int(v) for v in col.cast("int64").to_pylist()]
        cols = {k: batch.column(k).to_pylist() for k in batch.schema.names if ":" in k}
        for i in range(n):
            ent["rows"].append((times[i], {k: v[i] for k, v in cols.items()}))
    out = {}
    for name, ent in parts.items():
        rows = sorted((r for r in ent["rows"] if r[0] >= 0), key=lambda r: r[0])
        keys = sorted({k for _, d in rows for k in d})
        out[name] = EntityData(name, np.array([r[0] for r in rows], np.int64), ent["static"],
                               {k: [d.get(k) for _, d in rows] for k in keys})
    return out
