"""Typed outcomes and input errors shared by every module.

A quantity that is undefined for a given input is never returned as NaN or inf: it is
one of the exceptions below, carrying what the caller needs to understand it.

- :class:`RobustPiezoError`: base of every error raised on purpose by robustpiezo.
- :class:`InputError`: a parameter outside its physical domain (also a ``ValueError``);
  the message names the parameter, its value and its unit.
- :class:`SensorInsensitive`: the displacement-to-charge coefficient ``dp`` is 0 (floats)
  or its enclosure contains 0 (intervals), so the observer gain ``1/dp`` is unbounded.
- :class:`RobustPiezoWarning`, :class:`DepolarizationWarning`: warnings (the input is
  legal but physically doubtful, e.g. a drive field beyond the coercive field).
"""

from __future__ import annotations

from typing import Any

__all__ = ["DepolarizationWarning", "InputError", "RobustPiezoError", "RobustPiezoWarning", "SensorInsensitive"]


class RobustPiezoError(Exception):
    """Base class of the errors robustpiezo raises on purpose."""


class InputError(RobustPiezoError, ValueError):
    """A parameter outside its domain: ``name = value unit`` and why it is refused."""

    def __init__(self, name: str, value: Any, unit: str, reason: str) -> None:
        self.name = name
        self.value = value
        self.unit = unit
        self.reason = reason
        unit_txt = f" {unit}" if unit else ""
        super().__init__(f"{name} = {value!r}{unit_txt}: {reason}")


class SensorInsensitive(RobustPiezoError, ValueError):  # noqa: N818 - a typed outcome, named by what it means
    """The sensor's displacement-to-charge coefficient ``dp`` is (or may be) zero.

    ``dp`` is the coefficient (C/m), ``stack`` the layer stack (or any description of the
    design) and ``params`` the parameter mapping it came from, when known.
    """

    def __init__(self, dp: Any, stack: Any = None, params: Any = None, detail: str = "") -> None:
        self.dp = dp
        self.stack = stack
        self.params = params
        msg = f"sensor insensitive: dp contains 0 (dp = {_hull_text(dp)} C/m)"
        if detail:
            msg += f"; {detail}"
        if stack is not None:
            msg += f"; stack: {stack}"
        super().__init__(msg)


def _hull_text(value: Any) -> str:
    """``value`` for a one-line message: an interval (or dual, or array of them) as the hull
    ``[lo, hi]`` of its value, each end rounded outward; anything else as its repr, cut."""
    v = getattr(value, "value", value)  # an AD dual: its value part
    lo, hi = getattr(v, "lo", None), getattr(v, "hi", None)
    if lo is None or hi is None:
        text = repr(value)
        return text if len(text) <= 120 else text[:120] + "..."
    import numpy as np

    from .formatting import format_lower, format_upper

    return f"[{format_lower(float(np.min(lo)), digits=6)}, {format_upper(float(np.max(hi)), digits=6)}]"


class RobustPiezoWarning(UserWarning):
    """Base class of robustpiezo's warnings."""


class DepolarizationWarning(RobustPiezoWarning):
    """A drive field beyond a typical coercive field: the PZT may depolarise."""
