"""The :class:`Interval` type: construction, properties, predicates, set operations.

An :class:`Interval` holds two float64 numpy arrays of one shape, the lower and upper
bounds. Its operators and numpy protocols dispatch to the arithmetic, elementary and
interop modules (bound at the end of this module, which they import).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable
from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

from .rounding import _INF, _MAX, _diff_upper, _down, _up

__all__ = ["Interval", "hull"]


class Interval(NDArrayOperatorsMixin):
    """An array of closed real intervals ``[lo, hi]`` (IEEE 1788 bare intervals).

    ``Interval(lo, hi)`` builds an interval array from bounds (scalars, sequences or
    arrays, broadcast together); ``Interval(x)`` is the degenerate ``[x, x]``. Bounds
    given as decimal strings, ``Fraction``, ``Decimal`` or ``int`` are enclosed exactly:
    ``Interval("0.1")`` contains 1/10. Refused: ``lo > hi``, NaN bounds, ``lo = +inf``
    or ``hi = -inf``, shapes that do not broadcast, non-numeric types.
    """

    __slots__ = ("_b", "_hi", "_lo")
    __array_priority__ = 20

    # the bounds, always float64 arrays (0-d for a scalar interval); the kernel works on
    # these, the public ``lo``/``hi`` hand out floats for scalars
    _lo: np.ndarray
    _hi: np.ndarray
    #: the bounds stacked, shape ``(2, *shape)``, when ``_lo`` and ``_hi`` are exactly its
    #: rows 0 and 1 (views: in-place changes of either are changes of it); else None.
    #: Only :meth:`_from_stack` sets it; every other constructor clears it, so it never
    #: outlives the arrays it stacks (the positive fast paths of the arithmetic read it
    #: to run one numpy call over both bounds)
    _b: np.ndarray | None

    def __init__(self, lo: Any, hi: Any = None) -> None:
        lo_lo, lo_hi = _bounds_of(lo, "lo")
        _hi_lo, hi_hi = (lo_lo, lo_hi) if hi is None else _bounds_of(hi, "hi")
        a, b = lo_lo, hi_hi
        try:
            a, b = np.broadcast_arrays(a, b)
        except ValueError:
            raise ValueError(f"bounds of shapes {np.shape(a)} and {np.shape(b)} do not broadcast") from None
        if np.isnan(a).any() or np.isnan(b).any():
            raise ValueError(f"NaN bound in interval (lo={lo!r}, hi={hi!r}); use Interval.empty() for the empty set")
        bad = a > b
        if bad.any():
            i = np.argwhere(bad)[0] if bad.ndim else ()
            raise ValueError(f"interval with lo > hi: lo={a[tuple(i)]!r} > hi={b[tuple(i)]!r}")
        if np.isposinf(a).any() or np.isneginf(b).any():
            raise ValueError("an interval bound lo = +inf or hi = -inf encloses no real number")
        self._lo = np.array(a, dtype=np.float64)
        self._hi = np.array(b, dtype=np.float64)
        self._b = None

    # -- construction without checks (internal) --------------------------------------
    @classmethod
    def _make(cls, lo: np.ndarray, hi: np.ndarray) -> Interval:
        self = object.__new__(cls)
        self._lo = np.asarray(lo, dtype=np.float64)
        self._hi = np.asarray(hi, dtype=np.float64)
        self._b = None
        return self

    @classmethod
    def _from_stack(cls, b: np.ndarray) -> Interval:
        """The interval array whose bounds are the rows of the fresh float64 array ``b``
        of shape ``(2, *shape)`` (row 0: lower, row 1: upper bounds; owned from now on)."""
        self = object.__new__(cls)
        self._b = b
        self._lo = b[0, ...]  # views (0-d arrays for a scalar interval, not floats)
        self._hi = b[1, ...]
        return self

    def __reduce__(self) -> tuple[Any, ...]:
        # pickled (and copied) as its two bounds: a stacked ``_b`` would come back as a
        # separate copy of ``_lo`` and ``_hi``, no longer their storage
        return (Interval._make, (self._lo, self._hi))

    @classmethod
    def empty(cls, shape: int | tuple[int, ...] = ()) -> Interval:
        """An array of empty intervals."""
        nan = np.full(shape, np.nan)
        return cls._make(nan, nan.copy())

    @classmethod
    def entire(cls, shape: int | tuple[int, ...] = ()) -> Interval:
        """An array of ``[-inf, inf]``."""
        return cls._make(np.full(shape, -_INF), np.full(shape, _INF))

    @classmethod
    def from_midrad(cls, mid: Any, rad: Any) -> Interval:
        """``[mid - rad, mid + rad]``, rounded outward (``rad >= 0``)."""
        m_lo, m_hi = _bounds_of(mid, "mid")
        r_lo, r_hi = _bounds_of(rad, "rad")
        if (r_lo < 0).any():
            raise ValueError(f"negative radius {rad!r}")
        return cls._make(_down(m_lo - r_hi), _up(m_hi + r_hi))

    # -- bounds ---------------------------------------------------------------------
    @property
    def lo(self) -> Any:
        """Lower bounds: a float64 array, or a float (``np.float64``, a ``float``
        subclass) for a scalar interval. NaN for an empty interval (see ``inf``)."""
        return self._lo[()] if self._lo.ndim == 0 else self._lo

    @property
    def hi(self) -> Any:
        """Upper bounds: a float64 array, or a float for a scalar interval (see ``lo``)."""
        return self._hi[()] if self._hi.ndim == 0 else self._hi

    # -- array protocol ---------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self._lo.shape

    @property
    def ndim(self) -> int:
        return self._lo.ndim

    @property
    def size(self) -> int:
        return self._lo.size

    def __len__(self) -> int:
        return len(self._lo)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, key: Any) -> Interval:
        return Interval._make(self._lo[key], self._hi[key])

    def __setitem__(self, key: Any, value: Any) -> None:
        v = _as_interval(value)
        self._lo[key] = v._lo
        self._hi[key] = v._hi

    def reshape(self, *shape: Any) -> Interval:
        return Interval._make(self._lo.reshape(*shape), self._hi.reshape(*shape))

    @property
    def T(self) -> Interval:  # noqa: N802 - numpy's name
        return Interval._make(self._lo.T, self._hi.T)

    def copy(self) -> Interval:
        return Interval._make(self._lo.copy(), self._hi.copy())

    def __repr__(self) -> str:
        """Every bound printed outward (lower ends rounded down, upper ends up, at 17
        significant digits: robustpiezo.formatting), so that the printed interval, read
        as decimals, is never narrower than the stored one (``repr`` of a float rounds to
        nearest and can print a lower bound above the true one)."""
        from ..formatting import format_lower, format_upper, interval_text  # imported on use

        if self.ndim == 0:
            return f"Interval({interval_text(self._lo[()], self._hi[()])})"

        def side(bounds: np.ndarray, fmt: Callable[..., str]) -> str:
            def one(v: float) -> str:
                return "nan" if np.isnan(v) else fmt(v, digits=17, trim=True)

            return np.array2string(bounds, separator=", ", formatter={"float_kind": one})

        return f"Interval(shape={self.shape}, lo={side(self._lo, format_lower)}, hi={side(self._hi, format_upper)})"

    def __bool__(self) -> bool:
        raise TypeError("the truth value of an interval is undefined; use a predicate such as .contains()")

    def __float__(self) -> float:
        if self.size == 1 and self._lo == self._hi:
            return float(self._lo)
        raise TypeError(f"only a degenerate scalar interval converts to float, not {self!r}")

    __hash__ = None  # type: ignore[assignment]

    # -- numpy dispatch ---------------------------------------------------------------
    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: Any, **kwargs: Any) -> Any:
        if method != "__call__" or kwargs.get("out") is not None:
            return NotImplemented
        impl = _UFUNCS.get(ufunc)
        if impl is None:
            if ufunc in _REFUSED_UFUNCS:
                raise TypeError(_REFUSED_UFUNCS[ufunc])
            raise TypeError(f"np.{ufunc.__name__} is not supported on intervals (it would not be enclosed)")
        args = []
        for x in inputs:
            if isinstance(x, Interval):
                args.append(x)
            elif isinstance(x, (np.ndarray, numbers.Number)) and not isinstance(x, (bool, np.bool_)):
                args.append(x)
            else:
                return NotImplemented
        return impl(*args)

    def __array_function__(self, func: Callable, types: Iterable[type], args: Any, kwargs: Any) -> Any:
        impl = _FUNCTIONS.get(func)
        if impl is None:
            raise TypeError(f"np.{func.__name__} is not supported on intervals")
        return impl(*args, **kwargs)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        raise TypeError("an Interval cannot be converted to a plain numpy array; use .lo, .hi or .mid()")

    # -- operators -------------------------------------------------------------------
    # ``a * b`` through NDArrayOperatorsMixin goes np.multiply -> __array_ufunc__ -> mul;
    # for the operand types __array_ufunc__ accepts as they are (Interval, ndarray,
    # Python and numpy numbers) these call the same kernel function with the operands
    # in the same order, so the results are the same; any other type takes the mixin's
    # path unchanged (NotImplemented for types that opt out of ufuncs, TypeError else).
    def __add__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return add(self, other)
        return NDArrayOperatorsMixin.__add__(self, other)

    def __radd__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return add(other, self)
        return NDArrayOperatorsMixin.__radd__(self, other)

    def __sub__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return sub(self, other)
        return NDArrayOperatorsMixin.__sub__(self, other)

    def __rsub__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return sub(other, self)
        return NDArrayOperatorsMixin.__rsub__(self, other)

    def __mul__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return mul(self, other)
        return NDArrayOperatorsMixin.__mul__(self, other)

    def __rmul__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return mul(other, self)
        return NDArrayOperatorsMixin.__rmul__(self, other)

    def __truediv__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return div(self, other)
        return NDArrayOperatorsMixin.__truediv__(self, other)

    def __rtruediv__(self, other: Any) -> Interval:
        if type(other) in _DIRECT:
            return div(other, self)
        return NDArrayOperatorsMixin.__rtruediv__(self, other)

    def __neg__(self) -> Interval:
        return neg(self)

    def __pos__(self) -> Interval:
        return pos(self)

    def __abs__(self) -> Interval:
        return fabs(self)

    # -- power ---------------------------------------------------------------------
    def __pow__(self, n: Any) -> Interval:
        return pown(self, n)

    # -- set operators and membership ---------------------------------------------------
    # ``x & y`` is the (elementwise) set intersection, exactly :meth:`intersection`;
    # ``x | y`` is refused: the union of two intervals is not an interval in general, and
    # silently returning the hull (a superset) would be surprising next to ``&``.
    def __and__(self, other: Any) -> Interval:
        return self.intersection(other)

    def __rand__(self, other: Any) -> Interval:
        return _as_interval(other).intersection(self)

    def __or__(self, other: Any) -> Interval:
        raise TypeError(_NO_UNION)

    __ror__ = __or__

    def __contains__(self, x: Any) -> bool:
        """``1.5 in x``: set membership of a real number in a scalar interval.

        Same semantics as :meth:`contains` (exact decimals are members when their whole
        enclosure is; infinities never are). Refused for interval arrays (use
        ``x.contains(v)``, elementwise) and for an interval on the left (use
        ``y.subset(x)``).
        """
        if self.ndim:
            raise TypeError(
                f"'in' needs a scalar interval, not one of shape {self.shape}; use x.contains(v) (elementwise)"
            )
        if isinstance(x, Interval):
            raise TypeError("'interval in interval' is ambiguous; use y.subset(x) or y.interior(x)")
        return bool(self.contains(x))

    # -- numeric functions (IEEE 1788 Sec. 9.4) -------------------------------------
    @property
    def inf(self) -> np.ndarray:
        """Lower bounds (+inf for an empty interval, as IEEE 1788's ``inf``)."""
        return np.where(np.isnan(self._lo), _INF, self._lo)

    @property
    def sup(self) -> np.ndarray:
        """Upper bounds (-inf for an empty interval, as IEEE 1788's ``sup``)."""
        return np.where(np.isnan(self._hi), -_INF, self._hi)

    def _refuse_empty(self, what: str) -> None:
        if np.isnan(self._lo).any():
            raise ValueError(f"{what} of an empty interval is undefined")

    def mid(self) -> np.ndarray:
        """A point inside each interval, the midpoint up to rounding (IEEE 1788 ``mid``).

        Unbounded intervals give 0 (entire) or -+MAX (half-bounded).
        """
        self._refuse_empty("mid")
        lo, hi = self._lo, self._hi
        with np.errstate(over="ignore", invalid="ignore"):
            m = (lo + hi) * 0.5
            m = np.where(np.isfinite(m), m, lo * 0.5 + hi * 0.5)
        m = np.where(np.isneginf(lo) & np.isposinf(hi), 0.0, m)
        m = np.where(np.isneginf(lo) & np.isfinite(hi), -_MAX, m)
        m = np.where(np.isfinite(lo) & np.isposinf(hi), _MAX, m)
        return np.clip(m, lo, hi)

    def wid(self) -> np.ndarray:
        """Width ``hi - lo`` rounded up (IEEE 1788 ``wid``)."""
        self._refuse_empty("wid")
        return _diff_upper(self._hi, self._lo)

    def rad(self) -> np.ndarray:
        """Radius: the smallest float ``r`` with ``[mid - r, mid + r]`` covering it."""
        m = self.mid()
        # the max of two upper bounds bounds the max of the exact distances
        return np.maximum(_diff_upper(m, self._lo), _diff_upper(self._hi, m))

    def mag(self) -> np.ndarray:
        """Magnitude ``max |x|`` (exact)."""
        self._refuse_empty("mag")
        return np.maximum(np.abs(self._lo), np.abs(self._hi))

    def mig(self) -> np.ndarray:
        """Mignitude ``min |x|`` (exact)."""
        self._refuse_empty("mig")
        return np.where((self._lo <= 0) & (self._hi >= 0), 0.0, np.minimum(np.abs(self._lo), np.abs(self._hi)))

    # -- predicates (IEEE 1788 Sec. 9.3) -------------------------------------------
    def is_empty(self) -> np.ndarray:
        return np.isnan(self._lo)

    def is_entire(self) -> np.ndarray:
        return np.isneginf(self._lo) & np.isposinf(self._hi)

    def is_degenerate(self) -> np.ndarray:
        return self._lo == self._hi

    def contains(self, x: Any) -> np.ndarray:
        """Whether the real ``x`` (float, array, or exact decimal) is in each interval.

        An exact decimal ``x`` is contained when its whole enclosure is. Infinities are
        not real numbers and are contained in no interval (IEEE 1788 ``isMember``).
        """
        lo, hi = _bounds_of(x, "x")
        return (self._lo <= lo) & (hi <= self._hi) & np.isfinite(lo) & np.isfinite(hi)

    def subset(self, other: Any) -> np.ndarray:
        """Whether each interval is a subset of ``other`` (empty is a subset of all)."""
        o = _as_interval(other)
        return self.is_empty() | ((o._lo <= self._lo) & (self._hi <= o._hi))

    def interior(self, other: Any) -> np.ndarray:
        """Whether each interval lies in the interior of ``other`` (IEEE 1788 ``interior``)."""
        o = _as_interval(other)
        left = (o._lo < self._lo) | (np.isneginf(o._lo) & np.isneginf(self._lo))
        right = (self._hi < o._hi) | (np.isposinf(o._hi) & np.isposinf(self._hi))
        return self.is_empty() | (left & right)

    def disjoint(self, other: Any) -> np.ndarray:
        o = _as_interval(other)
        return self.is_empty() | o.is_empty() | (self._hi < o._lo) | (o._hi < self._lo)

    def set_equal(self, other: Any) -> np.ndarray:
        o = _as_interval(other)
        both_empty = self.is_empty() & o.is_empty()
        return both_empty | ((self._lo == o._lo) & (self._hi == o._hi))

    def straddles_zero(self) -> np.ndarray:
        """Whether 0 is in each interval."""
        return (self._lo <= 0) & (self._hi >= 0)

    # -- set operations ---------------------------------------------------------------
    def intersection(self, other: Any) -> Interval:
        o = _as_interval(other)
        lo = np.maximum(self._lo, o._lo)
        hi = np.minimum(self._hi, o._hi)
        empty = (lo > hi) | np.isnan(lo) | np.isnan(hi)
        return Interval._make(np.where(empty, np.nan, lo), np.where(empty, np.nan, hi))

    def hull(self, other: Any) -> Interval:
        o = _as_interval(other)
        lo = np.fmin(self._lo, o._lo)  # fmin ignores the NaN of an empty operand
        hi = np.fmax(self._hi, o._hi)
        return Interval._make(lo, hi)

    # -- bisection ----------------------------------------------------------------
    def bisect(self, index: Any = None, fraction: float = 0.5) -> tuple[Interval, Interval]:
        """Split into two halves sharing the cut point.

        For a scalar-per-element array (``index=None``) every element is split. For a
        batch of boxes of shape ``(..., d)``, ``index`` (an int or an int array of shape
        ``(...)``) names which component of each box is split; the other components are
        copied. ``fraction`` in (0, 1) places the cut (IntervalRootFinding uses
        127/256 to avoid cutting at a symmetric zero). Both halves together cover the
        input exactly: the cut point belongs to both.
        """
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
        if index is None:
            cut = self._cut(self._lo, self._hi, fraction)
            return Interval._make(self._lo.copy(), cut), Interval._make(cut, self._hi.copy())
        idx = np.broadcast_to(np.asarray(index), self.shape[:-1])
        sel = np.expand_dims(idx, -1)
        lo_j = np.take_along_axis(self._lo, sel, -1)
        hi_j = np.take_along_axis(self._hi, sel, -1)
        cut = self._cut(lo_j, hi_j, fraction)
        left_hi = self._hi.copy()
        np.put_along_axis(left_hi, sel, cut, -1)
        right_lo = self._lo.copy()
        np.put_along_axis(right_lo, sel, cut, -1)
        return Interval._make(self._lo.copy(), left_hi), Interval._make(right_lo, self._hi.copy())

    @staticmethod
    def _cut(lo: np.ndarray, hi: np.ndarray, fraction: float) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            c = lo + fraction * (hi - lo)
            c = np.where(np.isfinite(c), c, (1 - fraction) * lo + fraction * hi)
        c = np.where(np.isneginf(lo) & np.isposinf(hi), 0.0, c)
        c = np.where(np.isneginf(lo) & np.isfinite(hi), np.minimum(-_MAX, hi), c)
        c = np.where(np.isfinite(lo) & np.isposinf(hi), np.maximum(_MAX, lo), c)
        return np.clip(c, lo, hi)


# Operand types the operators pass straight to the kernel functions (see
# Interval.__add__): exactly those __array_ufunc__ passes on unchanged (not bool).
_DIRECT = frozenset(
    {Interval, float, int, complex, np.ndarray, np.float64, np.float32, np.float16, np.int64, np.int32, np.int16}
    | {np.int8, np.uint64, np.uint32, np.uint16, np.uint8, np.complex128, np.longdouble, Fraction, Decimal}
)

_NO_UNION = (
    "the union of two intervals is not an interval in general: use x.hull(y) for the interval "
    "hull (a superset of the union); x & y is the intersection"
)

_EXACT_INT = 2**53  # every integer of magnitude <= 2**53 is a binary64 float


def _as_interval(x: Any) -> Interval:
    """``x`` as an Interval: ``Interval(x)``, with shortcuts giving the same bounds.

    The physics passes small integers (``12``, ``2``) and floats as constants on every
    call, and ``Interval(x)`` (exact rational conversion and the input checks) costs
    far more than the arithmetic that follows, so the common exact cases skip it.
    """
    if isinstance(x, Interval):
        return x
    t = type(x)
    if t is float or t is np.float64:
        if -_MAX <= x <= _MAX:  # a finite float is exact (NaN and +-inf fail, and
            v = np.float64(x)  # Interval(x) refuses them): [x, x], -0.0 kept as is
            return Interval._make(v, v)  # _make makes two separate 0-d arrays
    elif t is int or isinstance(x, np.integer):
        # Interval(n) encloses the rational n exactly (numeric.exact_bounds); for
        # |n| <= 2**53 that is float(n) itself on both sides, and float(n) is exact.
        n = int(x)
        if -_EXACT_INT <= n <= _EXACT_INT:
            v = np.float64(n)
            return Interval._make(v, v)
    elif t is np.ndarray and x.dtype == np.float64 and np.isfinite(x).all():
        # Interval(x) of finite floats: [x, x] after its checks (which only refuse NaN
        # and infinities), as two fresh copies (never the caller's array, nor one
        # array for both bounds, which item assignment would break)
        return Interval._make(np.array(x), np.array(x))  # order "K", as Interval(x)
    return Interval(x)


def hull(*xs: Any) -> Interval:
    """The interval hull of the arguments, elementwise (empty arguments are ignored)."""
    if not xs:
        raise ValueError("hull() of nothing")
    out = _as_interval(xs[0])
    for x in xs[1:]:
        out = out.hull(x)
    return out


# The implementations behind the operators and numpy protocols live in modules that
# import this one; they are bound here, once Interval exists (the import cycle is
# resolved by order: robustpiezo.intervals imports this module first).
from .arithmetic import add, div, fabs, mul, neg, pos, pown, sub  # noqa: E402
from .interop import _FUNCTIONS, _REFUSED_UFUNCS, _UFUNCS, _bounds_of  # noqa: E402
