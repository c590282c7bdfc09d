"""TUM trajectory files: one pose per line, ``t tx ty tz qx qy qz qw``.

The pose is the IMU (body) frame in the world: ``x_w = R_w x_imu + p_w``;
t in seconds (whatever clock the caller chose; the ``visfm vio`` command
writes the dataset's own clock).  Note the TUM quaternion order (x, y, z, w)
on disk versus the package's [w, x, y, z] in memory.  Numbers are written with
``repr`` (shortest text that reads back to the same float64), so a write/read
round trip is exact.  Lines starting with ``#`` and blank lines are skipped
when reading; a ``.gz`` name is gzip-compressed/decompressed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import float_array
from ..errors import InputError
from ..lie import quat_to_rot, rot_to_quat
from ._common import as_path, check_increasing, data_error, find_file, parse_table, read_text, write_text_file

__all__ = ["TumTrajectory", "read_tum", "write_tum"]

TUM_COLUMNS = ("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw")


@dataclass(frozen=True, eq=False)
class TumTrajectory:
    """A TUM trajectory: t (n,) s, p_w (n, 3) m, q_w (n, 4) unit [w, x, y, z]; path read from."""

    t: np.ndarray
    p_w: np.ndarray
    q_w: np.ndarray
    path: Path | None = None

    def __post_init__(self):
        sizes: dict = {}
        object.__setattr__(self, "t", float_array("tum.t", self.t, ("n",), sizes))
        object.__setattr__(self, "p_w", float_array("tum.p_w", self.p_w, ("n", 3), sizes))
        object.__setattr__(self, "q_w", float_array("tum.q_w", self.q_w, ("n", 4), sizes))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def R_w(self) -> np.ndarray:
        """(n, 3, 3) rotations of the IMU frame in the world."""
        return quat_to_rot(self.q_w)


def _rotations_to_quats(R_or_q, n: int) -> np.ndarray:
    arr = np.asarray(R_or_q) if not isinstance(R_or_q, (str, bytes)) else R_or_q
    if isinstance(arr, np.ndarray) and arr.ndim == 3:
        R = float_array("R_or_q", arr, (n, 3, 3))
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2)) if n else np.zeros(0)
        det = np.linalg.det(R) if n else np.zeros(0)
        bad = (err > 1e-6) | (det <= 0)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise InputError("R_or_q", "rotation matrices (orthonormal within 1e-6, det +1)",
                             f"|R^T R - I| = {err[i]:.2e}, det = {det[i]:.6f} at index {i}")
        return rot_to_quat(R) if n else np.zeros((0, 4))
    q = float_array("R_or_q", arr, (n, 4))
    qn = np.linalg.norm(q, axis=1)
    bad = np.abs(qn - 1.0) > 1e-6
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError("R_or_q", "(n, 3, 3) rotations or (n, 4) unit quaternions [w, x, y, z]",
                         f"|q| = {qn[i]:.8g} at index {i}")
    return q


def write_tum(path, t, p, R_or_q, comment: str | None = None) -> Path:
    """Write a TUM trajectory file; returns the path.

    t (n,) s, strictly increasing; p (n, 3) m, IMU position in the world;
    R_or_q: (n, 3, 3) rotations R_w or (n, 4) unit quaternions [w, x, y, z].
    comment: text written first as ``# ...`` lines (what the estimate is; TUM
    readers such as evo skip them).  Every number is written at full precision
    (round trip exact).
    """
    path = as_path(path)
    sizes: dict = {}
    t = float_array("t", t, ("n",), sizes)
    p = float_array("p", p, ("n", 3), sizes)
    if t.shape[0] > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InputError("t", "strictly increasing times",
                         f"{float(t[i])!r} after {float(t[i - 1])!r} at index {i}")
    q = _rotations_to_quats(R_or_q, t.shape[0])
    rows = np.column_stack([t, p, q[:, 1:4], q[:, 0]]) if t.shape[0] else np.zeros((0, 8))
    text = "".join(" ".join(repr(float(x)) for x in r) + "\n" for r in rows)
    if comment:
        text = "".join(f"# {line}\n" for line in str(comment).splitlines()) + text
    return write_text_file(path, text)


def read_tum(path) -> TumTrajectory:
    """Read a TUM trajectory (``t tx ty tz qx qy qz qw`` per line, space- or comma-separated).

    Raises :class:`DataFormatError` naming the file and the column/line for a
    missing file, a wrong number of cells, non-numeric or non-finite values,
    non-increasing or duplicate times, or a quaternion that is not unit
    (|q| - 1 > 1e-3).  Quaternions are normalized.
    """
    path = find_file(as_path(path))
    # comma or whitespace: decided on the first data line
    sample = next((ln for ln in read_text(path).splitlines() if ln.strip() and not ln.lstrip().startswith("#")), "")
    delim = "," if "," in sample else None
    tab = parse_table(path, delimiter=delim, comment="#", default_names=TUM_COLUMNS, header=False)
    v = tab.floats(TUM_COLUMNS)
    check_increasing(path, "t", v[:, 0], tab.lines)
    q = np.column_stack([v[:, 7], v[:, 4:7]])
    qn = np.linalg.norm(q, axis=1)
    bad = np.abs(qn - 1.0) > 1e-3
    if np.any(bad):
        i = int(np.argmax(bad))
        raise data_error(path, "columns 'qx qy qz qw'", "a unit quaternion (|q| = 1 within 1e-3)",
                         f"|q| = {qn[i]:.6g} at line {tab.lines[i]}")
    # normalize, leaving quaternions that are unit to rounding bit-exact
    q = np.where((np.abs(qn - 1.0) > 1e-12)[:, None], q / qn[:, None], q)
    return TumTrajectory(t=v[:, 0], p_w=v[:, 1:4], q_w=q, path=path)
