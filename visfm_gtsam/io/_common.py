"""Shared parsing and validation for the dataset readers (numpy, csv-free, yaml).

Every problem with a file raises :class:`DataFormatError` whose field is
``"<path>: <column, key or row>"`` and whose message says what was expected and
what was found, with the 1-based line number where it applies.  Nothing here
lets a numpy, yaml or gzip exception escape.
"""

from __future__ import annotations

import gzip
import os
import zlib
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import DataFormatError

__all__ = ["data_error", "find_file", "read_text", "load_yaml", "Table", "parse_table", "check_increasing",
           "check_imu", "scalar_text", "yaml_number", "yaml_numbers", "yaml_matrix", "norm_name", "as_path"]

#: median |acc| (m/s^2) outside this range means the accelerometer is not in m/s^2
ACC_NORM_RANGE = (4.0, 20.0)
#: median |acc| in this range reads as "in units of g"
ACC_G_RANGE = (0.5, 2.0)
#: default largest IMU interval, as a multiple of the median interval (as in Window)
IMU_GAP_FACTOR = 10.0


def data_error(path, what: str, expected: str, actual: str, hint: str = "") -> DataFormatError:
    """A :class:`DataFormatError` with field ``"<path>: <what>"``."""
    return DataFormatError(f"{path}: {what}", expected, actual, hint)


def write_text_file(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path``, gzip-compressed for a ``.gz`` suffix; an OSError becomes an
    InputError naming the path."""
    import gzip

    from ..errors import InputError

    try:
        if path.suffix == ".gz":
            with gzip.open(path, "wt", encoding="utf-8") as fh:
                fh.write(text)
        else:
            path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError("path", "a writable file path", f"{path} ({type(exc).__name__}: {exc})") from None
    return path


def find_file(path, *, gz: bool = True) -> Path:
    """``path`` itself, else ``path + ".gz"`` when ``gz``; raise if neither is a file."""
    p = Path(path)
    if p.is_file():
        return p
    if gz and p.suffix != ".gz":
        pg = p.with_name(p.name + ".gz")
        if pg.is_file():
            return pg
    if p.exists():
        raise data_error(p, "file", "a regular file", "a directory" if p.is_dir() else "not a regular file")
    raise data_error(p, "file", "an existing file" + (" (or the same name + .gz)" if gz else ""), "no such file")


def read_text(path: Path) -> str:
    """Whole file as text (UTF-8; gzip-decompressed when the name ends in .gz)."""
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rb") as fh:
                raw = fh.read()
        else:
            with open(path, "rb") as fh:
                raw = fh.read()
    except (OSError, EOFError, zlib.error) as exc:  # gzip.BadGzipFile is an OSError
        raise data_error(path, "file", "a readable file" + (" (gzip)" if path.suffix == ".gz" else ""),
                         f"{type(exc).__name__}: {exc}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise data_error(path, f"line {line}", "UTF-8 text", f"undecodable byte at offset {exc.start}") from None


# -------------------------------------------------------------------------- YAML


def load_yaml(path: Path) -> dict:
    """Parse a YAML mapping; an OpenCV/ROS ``%YAML:1.0`` directive line is dropped.

    (PyYAML only knows ``%YAML 1.1``; EuRoC and Kalibr files start with the
    OpenCV spelling.  Every leading ``%`` directive line is skipped.)
    """
    import yaml

    text = read_text(path)
    lines = text.splitlines()
    n_skip = 0
    while n_skip < len(lines) and lines[n_skip].lstrip().startswith("%"):
        n_skip += 1
    body = "\n" * n_skip + "\n".join(lines[n_skip:])  # keep line numbers for messages
    try:
        data = yaml.safe_load(body)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise data_error(path, "yaml", "valid YAML", f"{problem}{where}") from None
    if not isinstance(data, dict):
        raise data_error(path, "yaml", "a mapping of keys to values", type(data).__name__)
    return data


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def yaml_number(path: Path, data: dict, key: str, *, required: bool = True, positive: bool = False,
                default=None):
    """A finite real number stored under ``key`` (None/default when absent and not required)."""
    if key not in data:
        if required:
            raise data_error(path, key, "the key to be present", f"missing (keys: {sorted(map(str, data))})")
        return default
    v = data[key]
    if not _is_number(v) or not np.isfinite(v):
        raise data_error(path, key, "a finite number", repr(v)[:80])
    if positive and v <= 0:
        raise data_error(path, key, "a positive number", repr(v))
    return float(v)


def yaml_numbers(path: Path, data: dict, key: str, sizes: Sequence[int], *, required: bool = True):
    """A flat list of finite numbers under ``key`` whose length is one of ``sizes``."""
    if key not in data:
        if required:
            raise data_error(path, key, "the key to be present", f"missing (keys: {sorted(map(str, data))})")
        return None
    v = data[key]
    want = " or ".join(str(s) for s in sizes)
    if not isinstance(v, (list, tuple)):
        raise data_error(path, key, f"a list of {want} numbers", repr(v)[:80])
    if len(v) not in sizes:
        raise data_error(path, key, f"a list of {want} numbers", f"{len(v)} values")
    for i, x in enumerate(v):
        if not _is_number(x) or not np.isfinite(x):
            raise data_error(path, f"{key}[{i}]", "a finite number", repr(x)[:80])
    return np.array(v, dtype=float)


def yaml_matrix(path: Path, data: dict, key: str, rows: int, cols: int, *, required: bool = True):
    """A rows x cols matrix: OpenCV/EuRoC ``{rows, cols, data}`` (row-major) or nested lists."""
    if key not in data:
        if required:
            raise data_error(path, key, "the key to be present", f"missing (keys: {sorted(map(str, data))})")
        return None
    v = data[key]
    shape = f"a {rows}x{cols} matrix"
    if isinstance(v, dict):
        for sub in ("rows", "cols", "data"):
            if sub not in v:
                raise data_error(path, f"{key}.{sub}", f"{shape} given as rows, cols and data", "missing")
        if v["rows"] != rows or v["cols"] != cols:
            raise data_error(path, key, f"{shape} (rows: {rows}, cols: {cols})",
                             f"rows: {v['rows']!r}, cols: {v['cols']!r}")
        flat = v["data"]
        if not isinstance(flat, (list, tuple)) or len(flat) != rows * cols:
            n = len(flat) if isinstance(flat, (list, tuple)) else type(flat).__name__
            raise data_error(path, f"{key}.data", f"{rows * cols} values (row-major {rows}x{cols})", f"{n}")
        cells = list(flat)
    elif isinstance(v, (list, tuple)):
        if len(v) == rows and all(isinstance(r, (list, tuple)) for r in v):
            bad = [len(r) for r in v if len(r) != cols]
            if bad:
                raise data_error(path, key, shape, f"rows of lengths {[len(r) for r in v]}")
            cells = [x for r in v for x in r]
        elif len(v) == rows * cols and not any(isinstance(x, (list, tuple)) for x in v):
            cells = list(v)
        else:
            raise data_error(path, key, f"{shape} (nested lists or {rows * cols} row-major values)",
                             f"a list of length {len(v)}")
    else:
        raise data_error(path, key, shape, repr(v)[:80])
    for i, x in enumerate(cells):
        if not _is_number(x) or not np.isfinite(x):
            raise data_error(path, f"{key}[{i // cols}][{i % cols}]", "a finite number", repr(x)[:80])
    return np.array(cells, dtype=float).reshape(rows, cols)


# --------------------------------------------------------------------------- CSV


def norm_name(cell: str) -> str:
    """Header cell -> comparable name: ``"#timestamp [ns]"`` -> ``"timestamp"``, lower case."""
    s = cell.strip().lstrip("#").strip()
    if "[" in s:
        s = s[: s.index("[")].strip()
    return s.lower()


class Table:
    """Rows of a delimited text file: header names, cells as strings and file line numbers."""

    def __init__(self, path: Path, names: list, rows: list, lines: np.ndarray):
        self.path = path
        self.names = names          # header names as written (stripped)
        self.rows = rows            # list of lists of str
        self.lines = lines          # (n,) 1-based line numbers in the file
        self._keys = [norm_name(n) for n in names]

    def __len__(self) -> int:
        return len(self.rows)

    def has(self, name: str) -> bool:
        """Whether the header has column ``name`` (compared by :func:`norm_name`)."""
        return norm_name(name) in self._keys

    def index(self, names: Sequence[str]) -> list:
        """Column indices of ``names`` (compared by :func:`norm_name`); raises listing the missing ones."""
        idx, missing = [], []
        for n in names:
            k = norm_name(n)
            if k in self._keys:
                idx.append(self._keys.index(k))
            else:
                missing.append(n)
        if missing:
            raise data_error(self.path, "header", f"columns {list(names)}",
                             f"missing {missing}; the header has {self.names}")
        return idx

    def _column(self, j: int, rows=None) -> list:
        rows = self.rows if rows is None else rows
        return [r[j] for r in rows]

    def floats(self, names: Sequence[str], *, finite: bool = True, select=None) -> np.ndarray:
        """(n, len(names)) float64; non-numeric or (with ``finite``) NaN/inf cells raise with their line."""
        idx = self.index(names)
        rows = self.rows if select is None else [self.rows[i] for i in select]
        lines = self.lines if select is None else self.lines[np.asarray(select, dtype=int)]
        out = np.empty((len(rows), len(idx)))
        for k, j in enumerate(idx):
            col = self._column(j, rows)
            try:
                out[:, k] = np.array(col, dtype=str).astype(np.float64) if col else []
            except ValueError:
                for i, c in enumerate(col):
                    try:
                        float(c)
                    except ValueError:
                        raise data_error(self.path, f"column '{self.names[j]}'", "a number",
                                         f"{c.strip()!r} at line {lines[i]}") from None
                raise  # pragma: no cover - unreachable: numpy and float() disagree
            if finite and not np.all(np.isfinite(out[:, k])):
                i = int(np.argmax(~np.isfinite(out[:, k])))
                raise data_error(self.path, f"column '{self.names[j]}'", "a finite number",
                                 f"{col[i].strip()!r} at line {lines[i]}")
        return out

    def ints(self, name: str, *, select=None, what: str = "an integer") -> np.ndarray:
        """(n,) int64 of one column; non-integer cells raise with their line."""
        (j,) = self.index([name])
        rows = self.rows if select is None else [self.rows[i] for i in select]
        lines = self.lines if select is None else self.lines[np.asarray(select, dtype=int)]
        col = self._column(j, rows)
        try:
            return np.array(col, dtype=str).astype(np.int64) if col else np.empty(0, np.int64)
        except (ValueError, OverflowError):
            for i, c in enumerate(col):
                try:
                    v = int(c)
                    if not -(2 ** 63) <= v < 2 ** 63:
                        raise OverflowError
                except (ValueError, OverflowError):
                    raise data_error(self.path, f"column '{self.names[j]}'", what,
                                     f"{c.strip()!r} at line {lines[i]}") from None
            raise  # pragma: no cover


def parse_table(path: Path, *, delimiter: str | None = ",", comment: str | None = None,
                default_names: Sequence[str] | None = None, min_rows: int = 1, header: bool = True) -> Table:
    """Split a delimited text file into a :class:`Table`.

    With ``header``, the header is the first non-empty line if it starts with
    ``#`` or its first cell is not a number; without one (or with
    ``header=False``), ``default_names`` name the columns.  ``delimiter=None``
    splits on whitespace.  ``comment``: prefix of lines to skip (after the
    header).  Every data row must have as many cells as there are names.
    """
    if not header:
        names_fixed = list(default_names)
    text = read_text(path)
    raw = text.splitlines()
    names = None if header else names_fixed
    rows, lines = [], []
    for ln, line in enumerate(raw, start=1):
        s = line.strip()
        if not s:
            continue
        cells = s.split(delimiter) if delimiter is not None else s.split()
        if names is None and not rows:
            first = cells[0].strip()
            is_header = first.startswith("#")
            if not is_header:
                try:
                    float(first)
                except ValueError:
                    is_header = True
            if is_header:
                if first == "#" and delimiter is None:  # "# t x y": the marker is its own cell
                    cells = cells[1:]
                names = [c.strip().lstrip("#").strip() for c in cells]
                continue
            if default_names is None:
                raise data_error(path, "header", "a header line naming the columns", f"{s[:60]!r} at line {ln}")
            names = list(default_names)
        if comment is not None and s.startswith(comment):
            continue
        rows.append(cells)
        lines.append(ln)
    if names is None:
        if default_names is None:
            raise data_error(path, "header", "a header line naming the columns", "an empty file")
        names = list(default_names)
    n = len(names)
    for cells, ln in zip(rows, lines):
        if len(cells) != n:
            sep = "comma-separated" if delimiter == "," else "whitespace-separated"
            raise data_error(path, f"line {ln}", f"{n} {sep} cells (columns {names})", f"{len(cells)} cells")
    if len(rows) < min_rows:
        raise data_error(path, "rows", f"at least {min_rows} data row(s)", f"{len(rows)}")
    return Table(path, names, rows, np.asarray(lines, dtype=np.int64))


def scalar_text(x) -> str:
    """A numpy scalar as plain text (``0.055``, not ``np.float64(0.055)``)."""
    return repr(int(x)) if isinstance(x, (int, np.integer)) else repr(float(x))


def check_increasing(path: Path, column: str, t: np.ndarray, lines: np.ndarray) -> None:
    """Strictly increasing times; a duplicate or a step back names both lines."""
    dt = np.diff(t)
    bad = dt <= 0
    if np.any(bad):
        i = int(np.argmax(bad))
        kind = "a duplicate timestamp" if dt[i] == 0 else "a timestamp going back"
        raise data_error(path, f"column '{column}'", "strictly increasing timestamps",
                         f"{kind} at line {lines[i + 1]} ({scalar_text(t[i + 1])} after {scalar_text(t[i])} "
                         f"at line {lines[i]})")


def check_imu(path: Path, t: np.ndarray, acc: np.ndarray, lines: np.ndarray, t_column: str, acc_column: str,
              max_gap: float | None = None, t_scale: float = 1.0) -> float:
    """IMU sanity: no gap longer than ``max_gap`` s (None: 10x the median interval)
    and accelerometer readings in m/s^2 (median |acc| near 9.8, not near 1 = units of g).

    ``t`` in file units, ``t_scale`` converts them to seconds.  Returns the gap limit used, s.
    """
    dts = np.diff(t) * t_scale
    if dts.size:
        med = float(np.median(dts))
        limit = IMU_GAP_FACTOR * med if max_gap is None else float(max_gap)
        if np.any(dts > limit):
            i = int(np.argmax(dts))
            raise data_error(path, f"column '{t_column}'",
                             f"no IMU gap longer than {limit:.4g} s (median interval {med:.4g} s)",
                             f"a gap of {dts[i]:.4g} s between lines {lines[i]} and {lines[i + 1]}",
                             "pass max_imu_gap=... to accept it")
    else:
        limit = np.inf if max_gap is None else float(max_gap)
    med_acc = float(np.median(np.linalg.norm(acc, axis=1)))
    lo, hi = ACC_NORM_RANGE
    if not lo <= med_acc <= hi:
        g_lo, g_hi = ACC_G_RANGE
        hint = ("the accelerometer looks like it is in units of g: multiply by 9.80665"
                if g_lo <= med_acc <= g_hi else "check the accelerometer unit and columns")
        raise data_error(path, f"column '{acc_column}'",
                         f"accelerometer in m/s^2 (median |acc| in [{lo:g}, {hi:g}], ~9.8 for a vehicle near rest)",
                         f"median |acc| = {med_acc:.4g}", hint)
    return limit


def as_path(path) -> Path:
    """``os.PathLike`` or str -> Path (any other type is a DataFormatError-free InputError)."""
    from ..errors import InputError

    if not isinstance(path, (str, os.PathLike)):
        raise InputError("path", "a file path (str or os.PathLike)", type(path).__name__)
    return Path(path)
