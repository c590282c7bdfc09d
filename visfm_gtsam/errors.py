"""Exception hierarchy.

Caller mistakes raise :class:`InputError` (a ``ValueError``) whose message names
the field, what was expected and what was received.  Expected failures of the
method itself (weak excitation, too little parallax, ...) are *not* exceptions:
solvers return a result with ``ok=False`` and a status/reason instead.
"""

from __future__ import annotations

__all__ = [
    "VisfmError",
    "InputError",
    "DataFormatError",
    "ConfigError",
    "DegenerateWindowError",
]


class VisfmError(Exception):
    """Base class of every error raised on purpose by visfm_gtsam."""


class InputError(VisfmError, ValueError):
    """An argument does not satisfy the documented contract.

    ``field`` names the offending field (``"imu.gyro"``), ``expected`` and
    ``actual`` describe the mismatch; ``str(err)`` reads
    ``"imu.gyro: expected shape (K, 3), got (100, 2)"``.
    """

    def __init__(self, field: str, expected: str, actual: str, hint: str = ""):
        self.field = field
        self.expected = expected
        self.actual = actual
        self.hint = hint
        msg = f"{field}: expected {expected}, got {actual}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)

    def __reduce__(self):  # picklable across process pools
        return (type(self), (self.field, self.expected, self.actual, self.hint))


class DataFormatError(InputError):
    """A dataset file is malformed; ``field`` is ``"<path>: <column or key>"``."""


class ConfigError(InputError):
    """A configuration file or override is invalid (unknown key, bad type)."""


class DegenerateWindowError(VisfmError):
    """An expected failure turned into an exception on request (``result.raise_for_status()``).

    The solvers and the refinement never raise it themselves: they return
    ``ok=False`` with a status and a reason, which this error carries.
    """

    def __init__(self, status, reason: str = ""):
        self.status = status
        self.reason = reason
        super().__init__(f"{status}: {reason}" if reason else str(status))

    def __reduce__(self):
        return (type(self), (self.status, self.reason))
