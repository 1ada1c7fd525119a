"""Interop: exact conversion of user input, numpy dispatch tables, pyinterval, ``numeric``.

* :func:`_bounds_of` and :func:`interval`: decimal strings, ``Fraction``, ``Decimal``
  and large ``int`` are enclosed exactly (the tightest two floats);
* ``_UFUNCS``/``_FUNCTIONS``: the tables ``Interval.__array_ufunc__`` and
  ``__array_function__`` dispatch on (a ufunc or function not listed is refused, so
  nothing un-enclosed is ever computed on the bounds);
* :func:`from_pyinterval`/:func:`to_pyinterval`, and the registration of both kinds
  with :mod:`robustpiezo.numeric`.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable
from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np

from .. import numeric
from .arithmetic import _operands, add, div, fabs, maximum, minimum, mul, neg, pos, pown, recip, sqr, sqrt, sub
from .core import _NO_UNION, Interval, _as_interval
from .elementary import atan, atan2, cos, exp, log, sin
from .rounding import _down, _up

__all__ = ["from_pyinterval", "interval", "to_pyinterval"]

_INF = np.inf

# ---------------------------------------------------------------------------------
# exact conversion of user input
# ---------------------------------------------------------------------------------

_EXACT_TYPES = (str, Fraction, Decimal, numbers.Integral)


def _bounds_of(value: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) float arrays enclosing ``value`` (scalar or nested sequence)."""
    if isinstance(value, Interval):
        return value._lo, value._hi
    if isinstance(value, _EXACT_TYPES) and not isinstance(value, (bool, np.bool_)):
        lo, hi = numeric.exact_bounds(value if not isinstance(value, numbers.Integral) else int(value))
        return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if isinstance(value, (list, tuple)) and any(
        isinstance(v, _EXACT_TYPES) for v in np.asarray(value, dtype=object).ravel()
    ):
        obj = np.asarray(value, dtype=object)
        pairs = [numeric.exact_bounds(v if not isinstance(v, float) else float(v)) for v in obj.ravel()]
        lo = np.array([p[0] for p in pairs], dtype=np.float64).reshape(obj.shape)
        hi = np.array([p[1] for p in pairs], dtype=np.float64).reshape(obj.shape)
        return lo, hi
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - numpy raises many types here
        raise TypeError(f"{name}: cannot read {value!r} as a number: {exc}") from None
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{name}: unsupported type {type(value).__name__} (value {value!r})")
    if arr.dtype.kind == "b":
        raise TypeError(f"{name}: booleans are not numbers (value {value!r})")
    if arr.dtype.kind in "iu" and arr.size and np.abs(arr.astype(object)).max() > 2**53:
        return _bounds_of(arr.astype(object).tolist(), name)  # not exact as floats
    f = arr.astype(np.float64)
    return f, f


def _equal(a: Any, b: Any) -> np.ndarray:
    a, b = _operands(a, b)
    return a.set_equal(b)


def _not_equal(a: Any, b: Any) -> np.ndarray:
    return ~_equal(a, b)


def _refuse_order(a: Any, b: Any) -> None:  # pragma: no cover - raises
    raise TypeError(
        "interval order comparisons are ambiguous; compare bounds (a.hi < b.lo) "
        "or use the predicates subset/interior/disjoint"
    )


_UFUNCS: dict[np.ufunc, Callable[..., Any]] = {
    np.add: add,
    np.subtract: sub,
    np.multiply: mul,
    np.true_divide: div,
    np.negative: neg,
    np.positive: pos,
    np.reciprocal: recip,
    np.square: sqr,
    np.sqrt: sqrt,
    np.exp: exp,
    np.log: log,
    np.sin: sin,
    np.cos: cos,
    np.arctan: atan,
    np.arctan2: atan2,
    np.absolute: fabs,
    np.minimum: minimum,
    np.maximum: maximum,
    np.power: pown,
    np.equal: _equal,
    np.not_equal: _not_equal,
    np.bitwise_and: lambda a, b: _as_interval(a).intersection(b),  # ndarray & Interval
}
_REFUSED_UFUNCS: dict[np.ufunc, str] = {
    u: "interval order comparisons are ambiguous; compare bounds (a.hi < b.lo) or use subset/interior/disjoint"
    for u in (np.less, np.less_equal, np.greater, np.greater_equal)
}
_REFUSED_UFUNCS[np.bitwise_or] = _NO_UNION


# ---------------------------------------------------------------------------------
# numpy functions (__array_function__)
# ---------------------------------------------------------------------------------


def _seq(xs: Iterable[Any]) -> list[Interval]:
    return [_as_interval(x) for x in xs]


def _stack(arrays: Iterable[Any], axis: int = 0) -> Interval:
    xs = _seq(arrays)
    return Interval._make(np.stack([x._lo for x in xs], axis), np.stack([x._hi for x in xs], axis))


def _concatenate(arrays: Iterable[Any], axis: int = 0) -> Interval:
    xs = _seq(arrays)
    return Interval._make(np.concatenate([x._lo for x in xs], axis), np.concatenate([x._hi for x in xs], axis))


def _sum(a: Interval, axis: int | None = None, keepdims: bool = False) -> Interval:
    """Sum along an axis by a pairwise tree of outward-rounded additions."""
    a = _as_interval(a)
    if axis is None:
        a, axis = a.reshape(-1), 0
    lo, hi = np.moveaxis(a._lo, axis, 0), np.moveaxis(a._hi, axis, 0)
    if lo.shape[0] == 0:
        lo, hi = np.zeros(lo.shape[1:]), np.zeros(hi.shape[1:])
    else:
        while lo.shape[0] > 1:
            n = lo.shape[0]
            half = n // 2
            with np.errstate(over="ignore"):
                s_lo = _down(lo[:half] + lo[half : 2 * half])
                s_hi = _up(hi[:half] + hi[half : 2 * half])
            if n % 2:
                s_lo = np.concatenate([s_lo, lo[-1:]])
                s_hi = np.concatenate([s_hi, hi[-1:]])
            lo, hi = s_lo, s_hi
        lo, hi = lo[0], hi[0]
    out = Interval._make(lo, hi)
    if keepdims:
        out = Interval._make(np.expand_dims(out._lo, axis), np.expand_dims(out._hi, axis))
    return out


def _shape_fn(name: str) -> Callable[..., Interval]:
    fn = getattr(np, name)

    def apply(a: Any, *args: Any, **kwargs: Any) -> Interval:
        a = _as_interval(a)
        return Interval._make(fn(a._lo, *args, **kwargs), fn(a._hi, *args, **kwargs))

    return apply


_FUNCTIONS: dict[Callable, Callable[..., Any]] = {
    np.stack: _stack,
    np.concatenate: _concatenate,
    np.sum: _sum,
    np.minimum: minimum,
    np.maximum: maximum,
    np.shape: lambda a: a.shape,
    np.ndim: lambda a: a.ndim,
    np.size: lambda a: a.size,
}
for _name in ("reshape", "broadcast_to", "squeeze", "expand_dims", "transpose", "moveaxis", "atleast_1d", "copy"):
    _FUNCTIONS[getattr(np, _name)] = _shape_fn(_name)


def interval(lo: Any, hi: Any = None) -> Interval:
    """Build an :class:`Interval`; decimal strings are enclosed exactly.

    ``interval("320e-12")`` is the tightest enclosure of 320e-12;
    ``interval(1, 2)`` is ``[1, 2]``; ``interval("[1, 2]")`` parses the bracket form.
    """
    if hi is None and isinstance(lo, str) and lo.strip().startswith("["):
        body = lo.strip()[1:-1].strip()
        if body.lower() == "empty":
            return Interval.empty()
        if body.lower() == "entire":
            return Interval.entire()
        parts = [s.strip() for s in body.split(",")]
        if len(parts) == 1:
            parts = parts * 2
        if len(parts) != 2:
            raise ValueError(f"cannot read interval {lo!r}")
        return Interval(*(_inf_aware(s) for s in parts))
    return Interval(lo, hi)


def _inf_aware(s: str) -> Any:
    t = s.lower().replace("infinity", "inf")
    if t in ("inf", "+inf"):
        return _INF
    if t == "-inf":
        return -_INF
    return s


# ---------------------------------------------------------------------------------
# pyinterval interop
# ---------------------------------------------------------------------------------


def from_pyinterval(x: Any) -> Interval:
    """Convert a pyinterval ``interval`` to a scalar :class:`Interval`.

    pyinterval intervals are unions of components; the result is their *hull* (sound,
    but it forgets the gap of a multi-component union such as ``1/[-1, 2]``). An empty
    pyinterval interval gives the empty interval.
    """
    comps = list(x)
    if not comps:
        return Interval.empty()
    lo = min(c.inf for c in comps)
    hi = max(c.sup for c in comps)
    return Interval._make(np.float64(lo), np.float64(hi))


def to_pyinterval(x: Interval) -> Any:
    """Convert a scalar :class:`Interval` to a pyinterval ``interval`` (same bounds).

    An array converts to a numpy object array of pyinterval intervals.
    """
    from interval import interval as pyi  # optional dependency, imported on use

    def one(lo: float, hi: float) -> Any:
        return pyi() if np.isnan(lo) else pyi[float(lo), float(hi)]

    if x.ndim == 0:
        return one(float(x._lo), float(x._hi))
    out = np.empty(x.shape, dtype=object)
    for i in np.ndindex(x.shape):
        out[i] = one(float(x._lo[i]), float(x._hi[i]))
    return out


# ---------------------------------------------------------------------------------
# registration with the math layer
# ---------------------------------------------------------------------------------

numeric.register_kind(
    Interval,
    numeric.Kind(
        "Interval",
        10,
        sqrt,
        exp,
        log,
        fabs,
        lambda lo, hi: Interval._make(np.float64(lo), np.float64(hi)),
        True,
        bounds=lambda x: (x._lo, x._hi),
        sin=sin,
        cos=cos,
        atan=atan,
        atan2=atan2,
    ),
)


def _register_pyinterval() -> None:
    try:
        from interval import imath
        from interval import interval as pyi
    except ImportError:  # optional: the kernel does not need it
        return

    numeric.register_kind(
        pyi,
        numeric.Kind(
            "pyinterval",
            5,
            imath.sqrt,
            imath.exp,
            imath.log,
            abs,
            lambda lo, hi: pyi[lo, hi],
            True,
            bounds=lambda x: (lambda h: (h._lo, h._hi))(from_pyinterval(x)),  # the hull of the union
            sin=imath.sin,
            cos=imath.cos,
            atan=imath.atan,
        ),
    )


_register_pyinterval()
