"""Input checks shared by the physics modules (validation, not formulas).

The checks need the numeric range of a value of any kind: :func:`bounds` returns float
arrays ``(lo, hi)`` such that the value lies in ``[lo, hi]`` (for a float, ``lo == hi``).
For an interval the checks therefore use its bounds: an interval thickness whose lower
bound is <= 0 is refused, exactly as a float thickness <= 0 is.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from robustpiezo import numeric
from robustpiezo.errors import InputError

__all__ = [
    "bounds",
    "check_parameter_values",
    "require_below",
    "require_finite",
    "require_nonnegative",
    "require_positive",
    "warn_if_above",
]


def bounds(x: Any) -> tuple[np.ndarray, np.ndarray]:
    """Float arrays ``(lo, hi)`` enclosing ``x``, of any registered number kind
    (:func:`robustpiezo.numeric.bounds`); a type that is no number kind is a ``TypeError``."""
    return numeric.bounds(x)


def _show(x: Any) -> str:
    lo, hi = bounds(x)
    if lo.size == 1 and np.all(lo == hi):
        return repr(float(lo.reshape(-1)[0]))
    if lo.size == 1:
        return f"[{float(lo.reshape(-1)[0])!r}, {float(hi.reshape(-1)[0])!r}]"
    return f"array in [{float(np.nanmin(lo))!r}, {float(np.nanmax(hi))!r}]"


def require_positive(name: str, x: Any, unit: str) -> None:
    """Refuse ``x`` unless every value it may take is > 0 (NaN is refused too)."""
    lo, _ = bounds(x)
    if not np.all(lo > 0):
        raise InputError(name, _show(x), unit, "must be > 0 (every value, for an interval its lower bound)")


def require_nonnegative(name: str, x: Any, unit: str) -> None:
    """Refuse ``x`` unless every value it may take is >= 0 (NaN is refused too)."""
    lo, _ = bounds(x)
    if not np.all(lo >= 0):
        raise InputError(name, _show(x), unit, "must be >= 0 (every value, for an interval its lower bound)")


def require_finite(name: str, x: Any, unit: str) -> None:
    """Refuse NaN or infinite values."""
    lo, hi = bounds(x)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InputError(name, _show(x), unit, "must be finite")


def require_below(name: str, x: Any, limit_name: str, limit: Any, unit: str) -> None:
    """Refuse ``x`` unless every value of ``x`` is < every value of ``limit``."""
    _, hi = bounds(x)
    lim_lo, _ = bounds(limit)
    if not np.all(hi < lim_lo):
        raise InputError(
            name,
            _show(x),
            unit,
            f"must be < {limit_name} = {_show(limit)} {unit}",
        )


def warn_if_above(message: str, x: Any, limit: float, category: type[Warning], stacklevel: int = 3) -> None:
    """Warn (``category``) when the largest value ``|x|`` may take exceeds ``limit``."""
    lo, hi = bounds(x)
    worst = np.maximum(np.abs(lo), np.abs(hi))
    if np.any(worst > limit):
        warnings.warn(message.format(value=float(np.nanmax(worst))), category, stacklevel=stacklevel)


_PLAUSIBLE: dict[str, tuple[float, float, str]] = {}


def _plausible_ranges() -> dict[str, tuple[float, float, str]]:
    """``name -> (lo, hi, text)``: :data:`robustpiezo.parameters.PLAUSIBLE_RANGES` as floats (built once)."""
    if not _PLAUSIBLE:
        from robustpiezo.parameters import PARAMETERS, PLAUSIBLE_RANGES

        for name, (lo, hi) in PLAUSIBLE_RANGES.items():
            spec = PARAMETERS[name]
            _PLAUSIBLE[name] = (float(lo), float(hi), f"[{lo}, {hi}] {spec.unit} ({spec.description})")
    return _PLAUSIBLE


def check_parameter_values(p: Any, names: Any = None) -> None:
    """Refuse a parameter mapping that no formula can use, naming the field and its unit.

    Every key of ``p`` must be a name of :data:`robustpiezo.parameters.PARAMETERS` (a
    ``KeyError`` lists the unknown ones). For every ``name`` of ``p`` (or of ``names``):
    a bool or a type that is no number kind is a ``TypeError``; a NaN or infinite bound,
    or a value outside the parameter's plausible range
    (:data:`robustpiezo.parameters.PLAUSIBLE_RANGES`: beyond it the formulas overflow to
    inf or NaN, or the value is a unit mistake) an :class:`InputError`; numpy values
    whose shapes do not broadcast together a ``ValueError`` naming the parameters and
    shapes. Vectorised: one ``bounds`` and two array comparisons per parameter.
    """
    from robustpiezo.parameters import PARAMETERS

    unknown = [k for k in p if k not in PARAMETERS]
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(map(str, unknown))}; known: {sorted(PARAMETERS)}")
    ranges = _plausible_ranges()
    shapes: dict[str, tuple[int, ...]] = {}
    for name in names if names is not None else p:
        spec = PARAMETERS.get(name)
        if spec is None or name not in p:
            continue
        x = p[name]
        if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.dtype.kind not in "fiu"):
            raise TypeError(f"{name} = {x!r}: not a number ({spec.unit}); give a float, an array or an interval")
        try:
            numeric.kind_of(x)
        except TypeError:
            raise TypeError(
                f"{name} = {x!r} ({type(x).__name__}): not a number kind ({spec.unit}); "
                "give a float, a numpy array, an Interval (robustpiezo.interval('150e-6') for a decimal)"
            ) from None
        lo, hi = bounds(x)
        plo, phi, allowed = ranges[name]
        # fast path, two reductions: NaN propagates through min/max and fails the test,
        # inf lies beyond every (finite) range; a sign-fixed parameter whose range
        # reaches 0 (zeta) also needs lo > 0
        if np.ndim(lo) == 0:  # one value (the query's hull): the floats themselves, NaN kept
            least, most = float(lo), float(hi)
        else:
            least, most = (np.min(lo), np.max(hi)) if np.size(lo) else (plo, phi)  # (an empty batch: nothing to refuse)
        if np.size(lo) and not (
            least >= plo and most <= phi and (least > 0 or spec.sign <= 0) and (most < 0 or spec.sign >= 0)
        ):
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                raise InputError(name, _show(x), spec.unit, "must be finite")
            if spec.sign > 0 and not np.all(lo > 0):
                raise InputError(name, _show(x), spec.unit, f"must be > 0 ({spec.description})")
            if spec.sign < 0 and not np.all(hi < 0):
                raise InputError(name, _show(x), spec.unit, f"must be < 0 ({spec.description})")
            raise InputError(name, _show(x), spec.unit, f"outside the plausible range {allowed}")
        shape = np.shape(lo)
        if shape:
            shapes[name] = shape
    if len(shapes) > 1:
        try:
            np.broadcast_shapes(*shapes.values())
        except ValueError:
            listed = ", ".join(f"{k} {v}" for k, v in shapes.items())
            raise ValueError(f"parameter arrays of shapes that do not broadcast together: {listed}") from None
