"""Small CSV helpers for summaries (no pandas dependency)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

__all__ = ["write_csv", "read_csv"]


def _fmt(v) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else repr(v)
        return f"{v:.6g}"
    return str(v)


def write_csv(path: Path, rows: list[dict]) -> Path:
    """Rows (dicts with the same keys) as CSV; floats with 6 significant digits."""
    names = list(rows[0]) if rows else []
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        for r in rows:
            w.writerow([_fmt(r[n]) for n in names])
    return Path(path)


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV as dicts of strings."""
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))
