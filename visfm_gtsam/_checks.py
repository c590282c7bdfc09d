"""Validation helpers shared by the data model, readers and configs.

Each helper either returns a clean numpy array or raises :class:`InputError`
naming the field, the expectation and what was received.
"""

from __future__ import annotations

from typing import Sequence

import math

import numpy as np

from .errors import InputError

__all__ = ["float_array", "int_array", "describe", "finite_scalar", "check_int", "check_bool"]


def describe(value) -> str:
    """Short description of a value for error messages (type, shape, dtype)."""
    if isinstance(value, np.ndarray):
        return f"array of shape {tuple(value.shape)} and dtype {value.dtype}"
    if value is None:
        return "None"
    if isinstance(value, (list, tuple)):
        return f"{type(value).__name__} of length {len(value)}"
    return f"{type(value).__name__} {value!r}"[:120]


def _fmt_shape(shape: Sequence) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _as_array(name: str, value, dtype_kind: str) -> np.ndarray:
    if value is None:
        raise InputError(name, "an array", "None")
    if isinstance(value, (str, bytes)):
        raise InputError(name, "a numeric array", describe(value))
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise InputError(name, "a numeric array", f"{type(value).__name__} ({exc})") from None
    if arr.dtype == object or arr.dtype.kind not in "iuf":
        raise InputError(name, f"{'an' if dtype_kind[0] in 'aeiou' else 'a'} {dtype_kind} numeric array "
                         "(not bool, complex, str or object)", describe(arr))
    return arr


def _check_shape(name: str, arr: np.ndarray, shape: Sequence, sizes: dict) -> None:
    """``shape`` holds ints (exact), None (any) or letters (must agree across fields)."""
    if arr.ndim != len(shape):
        raise InputError(name, f"shape {_fmt_shape(shape)}", f"shape {tuple(arr.shape)}")
    for dim, want in zip(arr.shape, shape):
        if want is None:
            continue
        if isinstance(want, str):
            if want in sizes and sizes[want] != dim:
                raise InputError(
                    name,
                    f"shape {_fmt_shape(shape)} with {want}={sizes[want]}",
                    f"shape {tuple(arr.shape)}",
                )
            sizes.setdefault(want, dim)
        elif dim != want:
            raise InputError(name, f"shape {_fmt_shape(shape)}", f"shape {tuple(arr.shape)}")


def float_array(name: str, value, shape: Sequence, sizes: dict | None = None,
                finite: bool = True) -> np.ndarray:
    """Validate and return a read-only float64 copy of ``value``."""
    arr = _as_array(name, value, "float")
    _check_shape(name, arr, shape, {} if sizes is None else sizes)
    out = np.array(arr, dtype=np.float64, copy=True)
    if finite and out.size and not np.all(np.isfinite(out)):
        bad = np.argwhere(~np.isfinite(out))[0]
        raise InputError(name, "finite values", f"{out[tuple(bad)]} at index {tuple(int(b) for b in bad)}")
    out.setflags(write=False)
    return out


def int_array(name: str, value, shape: Sequence, sizes: dict | None = None) -> np.ndarray:
    """Validate and return a read-only int64 copy; floats must be integral."""
    arr = _as_array(name, value, "integer")
    _check_shape(name, arr, shape, {} if sizes is None else sizes)
    if arr.dtype.kind == "f":
        if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
            raise InputError(name, "integer values", describe(arr) + " with non-integral entries")
    out = np.array(arr, dtype=np.int64, copy=True)
    out.setflags(write=False)
    return out


def finite_scalar(name: str, value, *, positive: bool = False, nonneg: bool = False,
                  allow_none: bool = False):
    """Validate a real scalar; returns ``float`` (or None when allowed)."""
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, "a real number", describe(value))
    v = float(value)
    if not math.isfinite(v):
        raise InputError(name, "a finite number", repr(v))
    if positive and v <= 0:
        raise InputError(name, "a positive number", repr(v))
    if nonneg and v < 0:
        raise InputError(name, "a non-negative number", repr(v))
    return v


def check_int(name: str, value, *, minimum: int | None = None, maximum: int | None = None,
              allow_none: bool = False, expected: str | None = None, show=repr) -> int | None:
    """Validate an integer (bool is not one) within [minimum, maximum]; returns ``int``.

    expected: the wording of the expectation (default from the bounds); show: how the
    received value is described (``repr`` or :func:`describe`).
    """
    if value is None and allow_none:
        return None
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))
    if ok and minimum is not None and value < minimum:
        ok = False
    if ok and maximum is not None and value > maximum:
        ok = False
    if not ok:
        if expected is None:
            if minimum == 1 and maximum is None:
                expected = "a positive integer"
            elif minimum == 0 and maximum is None:
                expected = "a non-negative integer"
            else:
                lo = "" if minimum is None else f" >= {minimum}"
                hi = "" if maximum is None else f" <= {maximum}"
                expected = f"an integer{lo}{' and' if lo and hi else ''}{hi}"
            if allow_none:
                expected = f"None or {expected}"
        raise InputError(name, expected, show(value))
    return int(value)


def check_bool(name: str, value) -> bool:
    """A flag must be a bool (``"no"`` or ``1`` are caller mistakes, not truthy values)."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(name, "True or False", describe(value))
    return bool(value)
