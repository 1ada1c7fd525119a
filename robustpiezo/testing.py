"""Property-based testing kit: hypothesis strategies and enclosure assertions.

State the inclusion property of your own model function in three lines::

    from hypothesis import given
    from robustpiezo.testing import assert_encloses, box_and_point, tolerance_box

    @given(box_and_point(tolerance_box()))          # sub-boxes of the default tolerance box
    def test_my_model_is_enclosed(bp):
        assert_encloses(my_model, *bp)              # my_model(p) written once for all kinds

``my_model(p)`` is a function of one parameter mapping (names of
:data:`robustpiezo.parameters.PARAMETERS`, SI units) written with ``+ - * /``, ``**``
with integer exponents and :mod:`robustpiezo.numeric` (``sqrt``, ``exp``, ``log``,
``abs``, ``constant``). :func:`assert_encloses` evaluates it on the interval box and, for
points of the box, *rigorously* at 50 significant digits (mpmath interval arithmetic,
see :class:`MPInterval`), and fails with the escaping point, its value and the
enclosure when a point value lies outside the enclosure.

Requires the test extra (``hypothesis``, ``mpmath``; ``pip install robustpiezo[test]``).

Contents
--------
Strategies (``hypothesis.strategies.SearchStrategy``):

- :func:`intervals`: scalar :class:`~robustpiezo.intervals.Interval` values of every
  family a kernel must get right: degenerate, thin (one ulp), huge (near the overflow
  threshold), tiny (subnormal), negative, containing 0, half-unbounded and entire,
  optionally empty.
- :func:`interval_arrays`: interval arrays of random shapes.
- :func:`boxes`: sub-boxes ``{name: Interval}`` of an outer box (default
  :func:`tolerance_box`: every parameter's default tolerance, inputs over
  :data:`INPUT_RANGES`), including degenerate boxes and the outer box itself.
- :func:`points`: points ``{name: float}`` of a box, including its corners and bounds.
- :func:`box_and_point`: ``(box, point)`` pairs, point inside box.
- :func:`parameter_sets`, :func:`physical_boxes`: complete parameter mappings (floats)
  and boxes drawn within the physical ranges :data:`PHYSICAL_RANGES`.
- :func:`stacks`: :class:`robustpiezo.physics.stack.Stack` layer stacks of 1..5 layers
  with physical thicknesses and materials.
- :func:`design_specs`: design requirements ``{quantity: Interval}`` (required ranges of
  named quantities of :data:`robustpiezo.model.QUANTITIES`).

Assertions:

- :func:`assert_encloses`: the inclusion property ``f(x) in F(box)`` for points ``x``.
- :func:`assert_valid_interval`: well-formed bounds (``lo <= hi``, NaN only as empty).
- :func:`assert_subset`: ``inner`` is contained in ``outer`` element-wise.

Rigorous reference values:

- :class:`MPInterval`: a number kind (registered with :mod:`robustpiezo.numeric`) holding
  an mpmath interval at :data:`DIGITS` significant digits; :func:`reference_value`
  evaluates a model function at one point with it. Constants given to
  ``numeric.constant`` enter as a *point of their float enclosure* (the midpoint), so
  a reference value is ``f`` at the point for one admissible value of each constant;
  the enclosures of the constants themselves (pi, lambda1) are proved by their own
  tests (``tests/test_numeric.py``, ``tests/physics``).

Campaign (used by ``tests/test_soundness_campaign.py`` and
``benchmarks/soundness_campaign.py``):

- :func:`random_boxes`, :func:`random_points`: vectorised sampling (thousands of boxes
  in one interval array) with numpy's generator.
- :func:`soundness_campaign`: random (box, point) pairs for one quantity; counts
  escapes (must be 0), undecided cases and refused boxes; optionally cross-checks
  pyinterval scalar evaluation against the kernel's interval arrays.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from mpmath import libmp
from mpmath.ctx_iv import MPIntervalContext

from robustpiezo import numeric, parameters
from robustpiezo.intervals import Interval

__all__ = [
    "DIGITS",
    "INPUT_RANGES",
    "PHYSICAL_RANGES",
    "CampaignResult",
    "EnclosureViolation",
    "MPInterval",
    "assert_encloses",
    "assert_subset",
    "assert_valid_interval",
    "box_and_point",
    "boxes",
    "classify",
    "design_specs",
    "interval_arrays",
    "intervals",
    "parameter_sets",
    "physical_boxes",
    "points",
    "random_boxes",
    "random_points",
    "reference_value",
    "soundness_campaign",
    "stacks",
    "tolerance_box",
]

_MAX = float(np.finfo(np.float64).max)
_TINY = float(np.finfo(np.float64).smallest_subnormal)

#: Significant decimal digits of the rigorous reference evaluation.
DIGITS = 50

# ---------------------------------------------------------------------------------
# rigorous high-precision reference kind
# ---------------------------------------------------------------------------------

# A private mpmath interval context: its precision is ours and does not disturb the
# global ``mpmath.iv`` of the user. mpmath's interval context rounds every endpoint
# outward (round-down for lower, round-up for upper bounds, ``libmp/libmpi.py``), so
# every value below encloses the exact real result of the operations applied.
_CTX = MPIntervalContext()
_CTX.dps = DIGITS


def _to_iv(x: Any) -> Any:
    """An mpmath interval enclosing ``x`` exactly (or ``NotImplemented``)."""
    if isinstance(x, MPInterval):
        return x.v
    if isinstance(x, (bool, np.bool_)):
        raise TypeError(f"booleans are not numbers (value {x!r})")
    if isinstance(x, (int, np.integer)):
        return _CTX.mpf(int(x))  # integers are exact at any precision mpmath needs
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if math.isnan(f):
            raise ValueError("NaN cannot enter a reference evaluation")
        return _CTX.mpf(f)  # a binary64 float is exact at 167 bits
    if isinstance(x, Fraction):
        # quotient of two exact integers, rounded outward by the interval division
        return _CTX.mpf(x.numerator) / _CTX.mpf(x.denominator)
    if isinstance(x, (str, Decimal)):
        # mpmath's interval context encloses a decimal string (it rounds outward)
        return _CTX.mpf(str(x))
    if isinstance(x, np.ndarray) and x.ndim == 0:
        return _to_iv(x[()])
    return NotImplemented


def _raw_lo(v: Any) -> Any:
    return v._mpi_[0]


def _raw_hi(v: Any) -> Any:
    return v._mpi_[1]


class MPInterval:
    """A real interval held by mpmath at :data:`DIGITS` digits: a rigorous reference kind.

    Supports ``+ - * /``, ``**`` with integer exponents and, through
    :mod:`robustpiezo.numeric`, ``sqrt``, ``exp``, ``log``, ``abs``, ``sin``, ``cos``, ``atan``. Operands may be
    ``int``, ``float`` (exact), ``Fraction`` (enclosed), decimal ``str``/``Decimal``
    (enclosed) or other :class:`MPInterval` values. ``.lo``/``.hi`` are float bounds
    rounded outward (so the physics input checks can read them). Truth values and
    order comparisons raise ``TypeError``, as for the kernel's intervals.
    """

    __slots__ = ("v",)
    __array_ufunc__ = None  # numpy defers to our reflected operators

    def __init__(self, value: Any) -> None:
        v = _to_iv(value)
        if v is NotImplemented:
            raise TypeError(f"cannot make an MPInterval from {type(value).__name__} (value {value!r})")
        self.v = v

    @classmethod
    def _wrap(cls, v: Any) -> MPInterval:
        out = object.__new__(cls)
        out.v = v
        return out

    @classmethod
    def from_bounds(cls, lo: float, hi: float) -> MPInterval:
        """The interval ``[lo, hi]`` (floats, exact)."""
        return cls._wrap(_CTX.mpf([float(lo), float(hi)]))

    @property
    def lo(self) -> np.float64:
        """Lower bound rounded down to binary64 (``libmp.to_float(rnd='f')`` floors)."""
        return np.float64(libmp.to_float(_raw_lo(self.v), rnd="f"))

    @property
    def hi(self) -> np.float64:
        """Upper bound rounded up to binary64."""
        return np.float64(libmp.to_float(_raw_hi(self.v), rnd="c"))

    def __repr__(self) -> str:
        return f"MPInterval({self.v})"

    def __bool__(self) -> bool:
        raise TypeError("the truth value of an MPInterval is undefined")

    def _binary(self, other: Any, op: Callable[[Any, Any], Any]) -> Any:
        o = _to_iv(other)
        if o is NotImplemented:
            return NotImplemented
        return MPInterval._wrap(op(self.v, o))

    def __add__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: a + b)

    def __radd__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: b + a)

    def __sub__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: a - b)

    def __rsub__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: b - a)

    def __mul__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: a * b)

    def __rmul__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: b * a)

    def __truediv__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: a / b)

    def __rtruediv__(self, o: Any) -> Any:
        return self._binary(o, lambda a, b: b / a)

    def __neg__(self) -> MPInterval:
        return MPInterval._wrap(-self.v)

    def __pos__(self) -> MPInterval:
        return self

    def __abs__(self) -> MPInterval:
        return MPInterval._wrap(abs(self.v))

    def __pow__(self, n: Any) -> MPInterval:
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            raise TypeError(f"MPInterval ** {n!r}: only integer exponents are supported")
        n = int(n)
        if n == 0:
            return MPInterval._wrap(_CTX.mpf(1))
        if n < 0:
            return MPInterval._wrap(_CTX.mpf(1) / (self.v ** (-n)))
        return MPInterval._wrap(self.v**n)

    def __lt__(self, other: Any) -> bool:
        raise TypeError("order comparisons of MPInterval values are undefined; use classify()")

    __le__ = __gt__ = __ge__ = __lt__


numeric.register_kind(
    MPInterval,
    numeric.Kind(
        "mpmath-interval",
        8,
        lambda x: MPInterval._wrap(_CTX.sqrt(x.v)),
        lambda x: MPInterval._wrap(_CTX.exp(x.v)),
        lambda x: MPInterval._wrap(_CTX.log(x.v)),
        abs,
        # A constant enters as the midpoint of its float enclosure [lo, hi] (exact at
        # our precision): one admissible value of the constant (module docstring).
        lambda lo, hi: MPInterval._wrap(_CTX.mpf(lo) if lo == hi else (_CTX.mpf(lo) + _CTX.mpf(hi)) / 2),
        True,
        bounds=lambda x: (x.lo, x.hi),
        sin=lambda x: MPInterval._wrap(_CTX.sin(x.v)),
        cos=lambda x: MPInterval._wrap(_CTX.cos(x.v)),
        # mpmath's interval context has atan2 but no atan: atan(x) = atan2(x, 1)
        atan=lambda x: MPInterval._wrap(_CTX.atan2(x.v, _CTX.mpf(1))),
    ),
)


def reference_value(f: Callable[[Mapping[str, Any]], Any], point: Mapping[str, Any]) -> Any:
    """``f(point)`` evaluated rigorously at :data:`DIGITS` digits (an :class:`MPInterval`).

    ``point`` maps names to scalars (floats are exact binary numbers). If ``f`` returns
    a plain ``int``/``Fraction``/``float`` (a quantity that does not depend on the point
    kind), that value is returned as it is (taken as exact).
    """
    p = {k: MPInterval(v) for k, v in point.items()}
    return f(p)


def _cmp(raw: Any, x: float) -> int:
    """Exact comparison of an mpmath raw mpf with a float: -1, 0 or +1."""
    return libmp.mpf_cmp(raw, libmp.from_float(float(x)))


def classify(ref: Any, lo: float, hi: float) -> str:
    """Where a rigorous reference value lies with respect to the enclosure ``[lo, hi]``.

    ``ref`` is an :class:`MPInterval` (an enclosure of the exact value), or an exact
    ``int``/``Fraction``/``float``/``Decimal``. Returns ``"inside"`` (the exact value is
    certainly in ``[lo, hi]``), ``"escape"`` (certainly outside; ``lo`` NaN, i.e. an
    empty enclosure, always gives ``"escape"``) or ``"undecided"`` (the reference
    straddles a bound: raise :data:`DIGITS` to decide).
    """
    if math.isnan(lo) or math.isnan(hi):
        return "escape"
    if isinstance(ref, MPInterval):
        a, b = _raw_lo(ref.v), _raw_hi(ref.v)
    else:
        v = _to_iv(ref)
        if v is NotImplemented:
            raise TypeError(f"reference value of type {type(ref).__name__} (value {ref!r}) is not a number")
        a, b = _raw_lo(v), _raw_hi(v)
    if _cmp(a, lo) >= 0 and _cmp(b, hi) <= 0:
        return "inside"
    if _cmp(b, lo) < 0 or _cmp(a, hi) > 0:
        return "escape"
    return "undecided"


# ---------------------------------------------------------------------------------
# assertions
# ---------------------------------------------------------------------------------


class EnclosureViolation(AssertionError):  # noqa: N818 - it is an assertion failure
    """A point value outside an enclosure: ``point``, ``value``, ``enclosure``, ``index``."""

    def __init__(self, message: str, point: Any, value: Any, enclosure: Any, index: Any = None) -> None:
        super().__init__(message)
        self.point = point
        self.value = value
        self.enclosure = enclosure
        self.index = index


def _fmt_box(box: Mapping[str, Any]) -> str:
    return "{" + ", ".join(f"{k}: {v}" for k, v in box.items()) + "}"


def _scalar_lo_hi(F: Any, index: tuple[int, ...]) -> tuple[float, float]:  # noqa: N803
    if isinstance(F, Interval):
        return float(F.lo[index]), float(F.hi[index])
    if hasattr(F, "lo") and hasattr(F, "hi"):
        return float(np.asarray(F.lo)[index]), float(np.asarray(F.hi)[index])
    if hasattr(F, "components"):  # pyinterval: the hull of its components (inf, sup) pairs
        comps = list(F)
        if not comps:
            return math.nan, math.nan
        return float(min(c[0] for c in comps)), float(max(c[1] for c in comps))
    raise TypeError(f"F(box) returned {type(F).__name__} (value {F!r}), not an interval")


def _default_points(box: Mapping[str, Any], max_corners: int = 64) -> list[dict[str, Any]]:
    """Midpoint and corners of a box (all corners up to 6 dimensions, else 64 fixed ones)."""
    names = list(box)
    lo = {k: np.asarray(Interval(box[k]).lo if not isinstance(box[k], Interval) else box[k].lo) for k in names}
    hi = {k: np.asarray(Interval(box[k]).hi if not isinstance(box[k], Interval) else box[k].hi) for k in names}
    lo = {k: np.clip(v, -_MAX, _MAX) for k, v in lo.items()}
    hi = {k: np.clip(v, -_MAX, _MAX) for k, v in hi.items()}
    # the midpoint rounded into the box (0.5*lo + 0.5*hi cannot overflow)
    pts = [{k: np.clip(0.5 * lo[k] + 0.5 * hi[k], lo[k], hi[k]) for k in names}]
    d = len(names)
    if d <= 6:
        masks: Iterable[int] = range(2**d)
    else:
        rng = np.random.default_rng(0)
        masks = [0, 2**d - 1, *(int(m) for m in rng.integers(0, 2**d, max_corners - 2))]
    for m in masks:
        pts.append({k: (hi[k] if (m >> j) & 1 else lo[k]) for j, k in enumerate(names)})
    return pts


def assert_encloses(
    F: Callable[[Mapping[str, Any]], Any],  # noqa: N803 - F(box) vs f(point)
    f: Any,
    box: Any = None,
    points: Any = None,
) -> None:
    """Assert the inclusion property: for each point ``x`` of ``box``, ``f(x)`` lies in ``F(box)``.

    Two forms:

    - ``assert_encloses(F, box, points)``: ``F`` is written once for all number kinds
      (the usual case); it is evaluated on the interval ``box`` and rigorously at each
      point with :class:`MPInterval` numbers (:func:`reference_value`).
    - ``assert_encloses(F, f, box, points)``: a separate point function ``f(point)``
      returning an exact or rigorous value (``Fraction``, ``int``, :class:`MPInterval`,
      or a ``float`` taken as exact).

    ``box`` maps names to kernel :class:`Interval` values (scalars or arrays of one
    shape; for arrays each element is one box and point values are arrays of that
    shape). ``points`` is one point mapping, a list of them, or ``None`` for the
    midpoint and the corners of the box. A point outside the box is a usage error
    (``ValueError``). Raises :class:`EnclosureViolation` naming the escaping point, the
    value at the point and the enclosure; a reference straddling a bound of the
    enclosure also fails ("undecided"), since it cannot be confirmed.
    """
    if isinstance(f, Mapping):  # the one-function form: (F, box, points)
        F, f, box, points = F, F, f, box  # noqa: N806
    if not isinstance(box, Mapping):
        raise TypeError(f"box must be a mapping name -> Interval, got {type(box).__name__}")
    box = {k: (v if isinstance(v, Interval) else Interval(v)) for k, v in box.items()}
    if points is None:
        pts = _default_points(box)
    elif isinstance(points, Mapping):
        pts = [points]
    else:
        pts = list(points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # physics warnings (e.g. depolarisation) are not at issue
        enclosure = F(box)
    shape = np.shape(getattr(enclosure, "lo", ()))
    for point in pts:
        _check_point_in_box(point, box)
        for index in np.ndindex(shape) if shape else [()]:
            p = {k: (np.asarray(v)[index] if np.ndim(v) else v) for k, v in point.items()}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                value = reference_value(f, p)
            lo, hi = _scalar_lo_hi(enclosure, index)
            verdict = classify(value, lo, hi)
            if verdict != "inside":
                where = f" (box element {index})" if index else ""
                sub = {k: (v[index] if v.shape else v) for k, v in box.items()}
                raise EnclosureViolation(
                    f"enclosure {verdict}{where}: f(point) = {value} is not inside F(box) = [{lo!r}, {hi!r}]\n"
                    f"  point = {_fmt_point(p)}\n  box   = {_fmt_box(sub)}",
                    p,
                    value,
                    (lo, hi),
                    index,
                )


def _fmt_point(p: Mapping[str, Any]) -> str:
    return "{" + ", ".join(f"{k}: {float(v)!r}" for k, v in p.items()) + "}"


def _check_point_in_box(point: Mapping[str, Any], box: Mapping[str, Interval]) -> None:
    missing = set(box) - set(point)
    if missing:
        raise ValueError(f"point lacks the box coordinate(s) {sorted(missing)}")
    for k, iv in box.items():
        v = np.asarray(point[k], dtype=float)
        if np.isnan(v).any() or not np.all((iv.lo <= v) & (v <= iv.hi)):
            raise ValueError(f"point coordinate {k} = {point[k]!r} is not inside the box's {k} = {iv}")


def assert_valid_interval(x: Any) -> None:
    """Assert that ``x`` is a well-formed :class:`Interval` array.

    Bounds are float64 arrays of one shape; NaN appears only as an empty element
    (``lo`` and ``hi`` both NaN); otherwise ``lo <= hi``, ``lo != +inf``, ``hi != -inf``.
    """
    if not isinstance(x, Interval):
        raise AssertionError(f"expected an Interval, got {type(x).__name__}: {x!r}")
    lo, hi = np.asarray(x.lo), np.asarray(x.hi)
    if lo.shape != hi.shape or lo.dtype != np.float64 or hi.dtype != np.float64:
        raise AssertionError(f"malformed bounds: lo {lo.dtype}{lo.shape}, hi {hi.dtype}{hi.shape}")
    nan_lo, nan_hi = np.isnan(lo), np.isnan(hi)
    if (nan_lo != nan_hi).any():
        i = np.argwhere(nan_lo != nan_hi)[0]
        raise AssertionError(f"half-empty element at {tuple(i)}: [{lo[tuple(i)]}, {hi[tuple(i)]}]")
    ok = nan_lo | ((lo <= hi) & (lo != np.inf) & (hi != -np.inf))
    if not ok.all():
        i = tuple(np.argwhere(~ok)[0]) if ok.ndim else ()
        raise AssertionError(f"invalid interval element at {i}: [{lo[i]!r}, {hi[i]!r}]")


def assert_subset(inner: Any, outer: Any) -> None:
    """Assert ``inner`` is a subset of ``outer`` element-wise (kernel intervals, broadcast)."""
    inner_i = inner if isinstance(inner, Interval) else Interval(inner)
    outer_i = outer if isinstance(outer, Interval) else Interval(outer)
    ok = np.asarray(inner_i.subset(outer_i))
    if not ok.all():
        lo_i, hi_i = np.broadcast_arrays(inner_i.lo, inner_i.hi)
        lo_o, hi_o = np.broadcast_arrays(outer_i.lo, outer_i.hi)
        i = tuple(np.argwhere(~ok)[0]) if ok.ndim else ()
        raise AssertionError(
            f"not a subset at {i}: [{lo_i[i]!r}, {hi_i[i]!r}] is not inside [{lo_o[i]!r}, {hi_o[i]!r}]"
        )


# ---------------------------------------------------------------------------------
# strategies: intervals and interval arrays
# ---------------------------------------------------------------------------------

_FAMILIES = ("any", "degenerate", "thin", "zero", "negative", "huge", "tiny", "unbounded")


def _clamp(x: float, lo: float | None, hi: float | None) -> float:
    if lo is not None and x < lo:
        return lo
    if hi is not None and x > hi:
        return hi
    return x


@st.composite
def _bounds(
    draw: Any,
    min_value: float | None,
    max_value: float | None,
    allow_infinity: bool,
    families: Sequence[str],
) -> tuple[float, float]:
    fin = st.floats(allow_nan=False, allow_infinity=False)
    fam = draw(st.sampled_from(families))
    if fam == "degenerate":
        a = b = draw(fin)
    elif fam == "thin":
        a = draw(st.floats(allow_nan=False, allow_infinity=False, max_value=np.nextafter(_MAX, 0)))
        b = math.nextafter(a, math.inf)
    elif fam == "zero":
        a = -draw(st.floats(min_value=0.0, max_value=_MAX))
        b = draw(st.floats(min_value=0.0, max_value=_MAX))
    elif fam == "negative":
        x, y = draw(st.floats(min_value=-_MAX, max_value=-_TINY)), draw(st.floats(min_value=-_MAX, max_value=-_TINY))
        a, b = min(x, y), max(x, y)
    elif fam == "huge":
        mag = st.floats(min_value=1e300, max_value=_MAX)
        x, y = draw(mag) * draw(st.sampled_from((-1.0, 1.0))), draw(mag) * draw(st.sampled_from((-1.0, 1.0)))
        a, b = min(x, y), max(x, y)
    elif fam == "tiny":
        mag = st.floats(min_value=0.0, max_value=1e-300)
        x, y = draw(mag) * draw(st.sampled_from((-1.0, 1.0))), draw(mag) * draw(st.sampled_from((-1.0, 1.0)))
        a, b = min(x, y), max(x, y)
    elif fam == "unbounded" and allow_infinity:
        x = draw(fin)
        a, b = draw(st.sampled_from(((-math.inf, x), (x, math.inf), (-math.inf, math.inf))))
    else:
        x, y = draw(fin), draw(fin)
        a, b = min(x, y), max(x, y)
    a, b = _clamp(a, min_value, max_value), _clamp(b, min_value, max_value)
    if a == math.inf:  # a clamp cannot produce these, but keep the kernel's rules explicit
        a = _MAX
    if b == -math.inf:
        b = -_MAX
    return a, b


def intervals(
    *,
    min_value: float | None = None,
    max_value: float | None = None,
    allow_infinity: bool = True,
    allow_empty: bool = False,
    families: Sequence[str] = _FAMILIES,
) -> st.SearchStrategy[Interval]:
    """Scalar kernel intervals from every family a kernel must get right.

    Families: ``"any"`` (two floats sorted), ``"degenerate"`` ``[x, x]``, ``"thin"``
    ``[x, next float]``, ``"zero"`` (contains 0), ``"negative"``, ``"huge"`` (bounds of
    magnitude >= 1e300), ``"tiny"`` (magnitude <= 1e-300, subnormals included) and
    ``"unbounded"`` (``[-inf, x]``, ``[x, inf]``, entire; only with
    ``allow_infinity``). ``min_value``/``max_value`` clamp both bounds into a range (the
    interval then lies within it). ``allow_empty`` adds the empty interval.
    """
    unknown = set(families) - set(_FAMILIES)
    if unknown:
        raise ValueError(f"unknown interval families {sorted(unknown)}; known: {list(_FAMILIES)}")
    if min_value is not None and max_value is not None and min_value > max_value:
        raise ValueError(f"min_value = {min_value!r} > max_value = {max_value!r}")
    inf_ok = allow_infinity and min_value is None and max_value is None
    s = _bounds(min_value, max_value, inf_ok, tuple(families)).map(lambda ab: Interval(ab[0], ab[1]))
    if allow_empty:
        s = st.one_of(s, st.just(None).map(lambda _: Interval.empty()))
    return s


@st.composite
def interval_arrays(
    draw: Any,
    shape: int | tuple[int, ...] | st.SearchStrategy[tuple[int, ...]] | None = None,
    *,
    elements: st.SearchStrategy[Interval] | None = None,
    max_dims: int = 3,
    max_side: int = 5,
) -> Interval:
    """Kernel interval arrays: ``shape`` fixed, a strategy, or ``None`` (random shapes,
    0..``max_dims`` dimensions of side 0..``max_side``); ``elements`` draws each element
    (default :func:`intervals` ``(allow_empty=True)``).
    """
    if shape is None:
        shp = draw(hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=max_side))
    elif isinstance(shape, st.SearchStrategy):
        shp = draw(shape)
    else:
        shp = (shape,) if isinstance(shape, int) else tuple(shape)
    elems = intervals(allow_empty=True) if elements is None else elements
    n = int(np.prod(shp, dtype=np.int64))
    items = draw(st.lists(elems, min_size=n, max_size=n))
    lo = np.array([float(x.lo) for x in items], dtype=np.float64).reshape(shp)
    hi = np.array([float(x.hi) for x in items], dtype=np.float64).reshape(shp)
    empty = np.isnan(lo)
    out = Interval(np.where(empty, 0.0, lo), np.where(empty, 0.0, hi))
    out._lo[empty] = np.nan  # empty elements, stored as the kernel stores them
    out._hi[empty] = np.nan
    return out


# ---------------------------------------------------------------------------------
# boxes and points
# ---------------------------------------------------------------------------------

#: Default ranges of the inputs (SI units) in :func:`tolerance_box`: drive ``u`` (V),
#: time since reset ``t`` (s), tip force ``F`` (N), true displacement ``y`` (m).
INPUT_RANGES: dict[str, tuple[str, str]] = {
    "u": ("-100", "100"),
    "t": ("0", "1"),
    "F": ("-1e-3", "1e-3"),
    "y": ("-3e-4", "3e-4"),
}

#: Physical ranges of every parameter (SI units) for :func:`parameter_sets` and
#: :func:`physical_boxes`: wide, but inside the domain of validity of the model
#: (thin layers, ``t << Rp*Cp``, a PZT field below about twice the coercive field).
PHYSICAL_RANGES: dict[str, tuple[str, str]] = {
    "L": ("2e-3", "100e-3"),
    "w": ("0.2e-3", "20e-3"),
    "hah": ("20e-6", "1e-3"),
    "hal": ("20e-6", "1e-3"),
    "hs": ("5e-6", "500e-6"),
    "d31a": ("-600e-12", "-50e-12"),
    "s11a": ("8e-12", "30e-12"),
    "rho_a": ("5000", "9000"),
    "d31s": ("5e-12", "40e-12"),
    "s11s": ("1e-10", "1e-9"),
    "rho_s": ("1000", "2500"),
    "C": ("1e-12", "1e-7"),
    "Cp": ("1e-9", "1e-6"),
    "Rp": ("1e10", "1e13"),
    "ibias": ("-1e-10", "1e-10"),
    "rail": ("1", "100"),
    "Rc": ("0", "1e3"),
    "Cc": ("0", "1e-9"),
    "zeta": ("0.001", "0.2"),
    "u": ("-20", "20"),
    "t": ("0", "1"),
    "F": ("-1e-2", "1e-2"),
    "y": ("-1e-3", "1e-3"),
    "f": ("0.1", "1e4"),
}


def _enclose(lo: Fraction, hi: Fraction) -> Interval:
    """The tightest float interval containing the exact rational interval [lo, hi]."""
    return Interval(numeric.exact_bounds(lo)[0], numeric.exact_bounds(hi)[1])


def tolerance_box(
    names: Iterable[str] | None = None,
    *,
    inputs: Mapping[str, tuple[str, str]] | None = None,
    overrides: Mapping[str, Any] | None = None,
    scale: str | int | Fraction = 1,
) -> dict[str, Interval]:
    """The default tolerance box ``{name: Interval}`` of :data:`parameters.PARAMETERS`.

    Each parameter with a tolerance gets ``nominal -+ scale*tol`` (``("rel", r)``:
    ``nominal*(1 -+ r)``; ``("abs", a)``: ``nominal -+ a``), computed exactly in
    rationals and rounded outward; one without a tolerance gets the enclosure of its
    nominal decimal. The inputs (``u, t, F, y``) span ``inputs`` (default
    :data:`INPUT_RANGES`). ``overrides`` replaces entries: a value is an
    :class:`Interval`, a ``(lo, hi)`` pair or a number (exact decimal strings allowed);
    ``names`` selects the parameters (default: all).
    """
    k = Fraction(scale)
    if k < 0:
        raise ValueError(f"scale = {scale!r}: must be >= 0")
    rng = dict(INPUT_RANGES if inputs is None else inputs)
    wanted = list(parameters.PARAMETERS) if names is None else list(names)
    overrides = dict(overrides or {})
    unknown = (set(wanted) | set(overrides)) - set(parameters.PARAMETERS)
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(parameters.PARAMETERS)}")
    box: dict[str, Interval] = {}
    for name in wanted:
        spec = parameters.PARAMETERS[name]
        if name in overrides:
            box[name] = _as_box_value(name, overrides[name])
            continue
        if name in rng:
            a, b = rng[name]
            box[name] = _enclose(Fraction(a), Fraction(b))
            continue
        nom = Fraction(spec.nominal)
        if spec.tolerance is None:
            box[name] = _enclose(nom, nom)
            continue
        how, amount = spec.tolerance
        delta = abs(nom) * Fraction(amount) if how == "rel" else Fraction(amount)
        box[name] = _enclose(nom - k * delta, nom + k * delta)
    for name in overrides:
        if name not in box:
            box[name] = _as_box_value(name, overrides[name])
    return box


def _as_box_value(name: str, v: Any) -> Interval:
    if isinstance(v, Interval):
        return v
    if isinstance(v, tuple) and len(v) == 2:
        try:
            return Interval(*v)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    return Interval(v)


def _sub_interval(draw: Any, outer: Interval) -> Interval:
    if outer.ndim:  # array boxes: per element full / degenerate / sub-interval
        lo_a, hi_a = np.clip(outer.lo, -_MAX, _MAX), np.clip(outer.hi, -_MAX, _MAX)
        fa = draw(hnp.arrays(np.float64, outer.shape, elements=st.floats(0.0, 1.0)))
        fb = draw(hnp.arrays(np.float64, outer.shape, elements=st.floats(0.0, 1.0)))
        mode = draw(hnp.arrays(np.int8, outer.shape, elements=st.integers(0, 2)))
        fb = np.where(mode == 1, fa, fb)  # degenerate
        f0, f1 = np.minimum(fa, fb), np.maximum(fa, fb)
        f0, f1 = np.where(mode == 0, 0.0, f0), np.where(mode == 0, 1.0, f1)  # full
        a = np.clip(lo_a * (1 - f0) + hi_a * f0, lo_a, hi_a)
        b = np.clip(lo_a * (1 - f1) + hi_a * f1, a, hi_a)  # clip: inside the outer box, a <= b
        return Interval(np.where(mode == 0, outer.lo, a), np.where(mode == 0, outer.hi, b))
    lo = float(np.clip(outer.lo, -_MAX, _MAX))
    hi = float(np.clip(outer.hi, -_MAX, _MAX))
    kind = draw(st.sampled_from(("full", "degenerate", "sub", "sub")))
    if kind == "full":
        return outer
    x = draw(st.floats(min_value=lo, max_value=hi)) if lo < hi else lo
    if kind == "degenerate":
        return Interval(x)
    y = draw(st.floats(min_value=lo, max_value=hi)) if lo < hi else lo
    return Interval(min(x, y), max(x, y))


@st.composite
def boxes(draw: Any, outer: Mapping[str, Any] | None = None) -> dict[str, Interval]:
    """Sub-boxes of ``outer`` (default :func:`tolerance_box`): per coordinate the full
    range, a degenerate point or a random sub-interval (all bounds are floats of the
    outer range). ``outer`` values are :class:`Interval` scalars or ``(lo, hi)`` pairs.
    """
    base = tolerance_box() if outer is None else {k: _as_box_value(k, v) for k, v in outer.items()}
    return {k: _sub_interval(draw, v) for k, v in base.items()}


@st.composite
def points(draw: Any, box: Mapping[str, Any]) -> dict[str, Any]:
    """Points of ``box``: per coordinate its lower bound, its upper bound or a float in
    between (infinite bounds are replaced by the largest finite floats). For array boxes
    the point has arrays of the box's shape, each element inside its element box.
    """
    out: dict[str, Any] = {}
    for k, v in box.items():
        iv = _as_box_value(k, v)
        lo = np.clip(iv.lo, -_MAX, _MAX)
        hi = np.clip(iv.hi, -_MAX, _MAX)
        if iv.ndim == 0:
            lo_f, hi_f = float(lo), float(hi)
            out[k] = draw(st.one_of(st.just(lo_f), st.just(hi_f), st.floats(min_value=lo_f, max_value=hi_f)))
        else:
            frac = draw(hnp.arrays(np.float64, iv.shape, elements=st.floats(0.0, 1.0)))
            mode = draw(hnp.arrays(np.int8, iv.shape, elements=st.integers(0, 2)))
            inner = np.clip(lo * (1 - frac) + hi * frac, lo, hi)  # clip: rounding stays in the box
            out[k] = np.where(mode == 0, lo, np.where(mode == 1, hi, inner))
    return out


@st.composite
def box_and_point(draw: Any, box: Mapping[str, Any] | st.SearchStrategy | None = None) -> tuple[dict, dict]:
    """``(box, point)`` with ``point`` in ``box``.

    ``box`` is a fixed box (a mapping; the pair's box is then a random *sub-box* of it,
    see :func:`boxes`), a strategy of boxes (drawn as they come), or ``None`` (sub-boxes
    of :func:`tolerance_box`).
    """
    if isinstance(box, st.SearchStrategy):
        b = draw(box)
    else:
        b = draw(boxes(box))
    return b, draw(points(b))


@st.composite
def parameter_sets(draw: Any, ranges: Mapping[str, tuple[str, str]] | None = None) -> dict[str, float]:
    """Complete parameter mappings of floats drawn within ``ranges`` (default
    :data:`PHYSICAL_RANGES`; names missing from ``ranges`` take their nominal value).
    """
    rng = dict(PHYSICAL_RANGES if ranges is None else ranges)
    p = parameters.nominal()
    for name, (a, b) in rng.items():
        if name not in p:
            raise KeyError(f"unknown parameter {name!r} in ranges; known: {sorted(p)}")
        lo, hi = numeric.exact_bounds(Fraction(a))[1], numeric.exact_bounds(Fraction(b))[0]
        p[name] = draw(st.floats(min_value=min(lo, hi), max_value=max(lo, hi)))
    return p


@st.composite
def physical_boxes(
    draw: Any, ranges: Mapping[str, tuple[str, str]] | None = None, max_rel_radius: float = 0.2
) -> dict[str, Interval]:
    """Boxes around a :func:`parameter_sets` point: each coordinate ``x -+ r|x|`` with a
    relative radius ``r`` in ``[0, max_rel_radius]`` (rounded outward), clipped to keep
    strictly signed parameters (``PARAMETERS[name].sign``) on their side of 0.
    """
    p = draw(parameter_sets(ranges))
    out: dict[str, Interval] = {}
    for name, x in p.items():
        r = draw(st.floats(min_value=0.0, max_value=max_rel_radius))
        iv = Interval.from_midrad(x, abs(x) * r)
        sign = parameters.PARAMETERS[name].sign
        if sign > 0:
            iv = Interval(max(float(iv.lo), x / 2), float(iv.hi)) if x > 0 else iv
        elif sign < 0:
            iv = Interval(float(iv.lo), min(float(iv.hi), x / 2)) if x < 0 else iv
        out[name] = iv
    return out


@st.composite
def stacks(draw: Any, max_layers: int = 5) -> Any:
    """Layer stacks (:class:`robustpiezo.physics.stack.Stack`) of 1..``max_layers`` layers:
    thicknesses 5 um..1 mm, compliances 5e-12..1e-9 m^2/N, ``|d31|`` up to 600e-12 m/V,
    densities 1000..9000 kg/m^3, roles and drives (-1, 0, +1) at random.
    """
    from robustpiezo.physics.materials import Material
    from robustpiezo.physics.stack import Layer, Role, Stack

    n = draw(st.integers(1, max_layers))
    layers = []
    for i in range(n):
        role = draw(st.sampled_from(list(Role)))
        mat = Material(
            f"M{i}",
            s11=draw(st.floats(5e-12, 1e-9)),
            d31=draw(st.floats(-600e-12, 600e-12)),
            rho=draw(st.floats(1000.0, 9000.0)),
        )
        drive = draw(st.sampled_from((-1, 1))) if role is Role.ACTUATOR else 0
        layers.append(Layer(mat, draw(st.floats(5e-6, 1e-3)), role, drive, f"layer {i}"))
    return Stack(tuple(layers))


@st.composite
def design_specs(draw: Any, quantities: Sequence[str] = ("y", "f_r", "F_b", "rail_margin")) -> dict[str, Interval]:
    """Design requirements: ``{quantity: Interval}``, the required range of each named
    quantity of :data:`robustpiezo.model.QUANTITIES` (SI units of the quantity), drawn
    around the quantity's nominal value (one-sided ``[x, inf]``/``[-inf, x]`` or
    two-sided). A subset of ``quantities`` (at least one) is constrained.
    """
    from robustpiezo import model

    chosen = draw(st.lists(st.sampled_from(list(quantities)), min_size=1, unique=True))
    nominal = parameters.nominal(**model.OBSERVER_DESIGN)
    out: dict[str, Interval] = {}
    for q in chosen:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            x = float(model.QUANTITIES[q].func(nominal))
        a = x * draw(st.floats(0.5, 1.5))
        b = x * draw(st.floats(0.5, 1.5))
        lo, hi = min(a, b), max(a, b)
        form = draw(st.sampled_from(("at_least", "at_most", "between")))
        if form == "at_least":
            out[q] = Interval(lo, math.inf)
        elif form == "at_most":
            out[q] = Interval(-math.inf, hi)
        else:
            out[q] = Interval(lo, hi)
    return out


# ---------------------------------------------------------------------------------
# vectorised campaign
# ---------------------------------------------------------------------------------


def random_boxes(outer: Mapping[str, Interval], n: int, rng: np.random.Generator) -> dict[str, Interval]:
    """``n`` random sub-boxes of ``outer`` as one box of interval arrays of shape ``(n,)``.

    Per coordinate: 5 % the full range, 5 % degenerate, otherwise a sub-interval whose
    relative width is log-uniform in ``[1e-12, 1]`` (many scales), placed uniformly.
    """
    out: dict[str, Interval] = {}
    for k, iv in outer.items():
        lo, hi = float(np.clip(iv.lo, -_MAX, _MAX)), float(np.clip(iv.hi, -_MAX, _MAX))
        wid = hi - lo
        rel = 10.0 ** rng.uniform(-12, 0, n)
        mode = rng.uniform(size=n)
        rel = np.where(mode < 0.05, 1.0, np.where(mode < 0.10, 0.0, rel))
        start = rng.uniform(size=n) * (1 - rel)
        a = np.clip(lo + start * wid, lo, hi)
        b = np.clip(a + rel * wid, a, hi)  # clip: the sub-box stays inside the outer box
        out[k] = Interval(a, b)
    return out


def random_points(box: Mapping[str, Interval], rng: np.random.Generator, corner: float = 0.1) -> dict[str, np.ndarray]:
    """One random point per box element (arrays of the box shape), each inside its box;
    each coordinate is its lower bound with probability ``corner``, its upper bound with
    probability ``corner``, else uniform in between.
    """
    out: dict[str, np.ndarray] = {}
    for k, iv in box.items():
        lo, hi = np.clip(iv.lo, -_MAX, _MAX), np.clip(iv.hi, -_MAX, _MAX)
        u = rng.uniform(size=lo.shape)
        mode = rng.uniform(size=lo.shape)
        inner = np.clip(lo * (1 - u) + hi * u, lo, hi)
        out[k] = np.where(mode < corner, lo, np.where(mode < 2 * corner, hi, inner))
    return out


@dataclass
class CampaignResult:
    """Counts of one soundness campaign (see :func:`soundness_campaign`)."""

    name: str
    pairs: int = 0  #: (box, point) pairs decided "inside" or "escape"
    escapes: int = 0  #: point values outside the kernel enclosure (must be 0)
    undecided: int = 0  #: reference straddled a bound (not counted in pairs)
    refused: int = 0  #: boxes on which the quantity raised a typed RobustPiezoError
    pyinterval_pairs: int = 0  #: boxes also evaluated with pyinterval scalars
    pyinterval_escapes: int = 0  #: point values outside the pyinterval enclosure
    disjoint: int = 0  #: kernel and pyinterval enclosures disjoint (one is unsound)
    width_ratios: list[float] = field(default_factory=list)  #: kernel width / pyinterval width
    seconds: float = 0.0
    examples: list[str] = field(default_factory=list)  #: the first escapes, described

    @property
    def ok(self) -> bool:
        return self.escapes == 0 and self.pyinterval_escapes == 0 and self.disjoint == 0


def _evaluate_batch(func: Callable, box: Mapping[str, Interval], idx: np.ndarray, out: dict[int, Any]) -> None:
    """Evaluate ``func`` on the boxes ``idx``; on a typed refusal, split the batch."""
    from robustpiezo.errors import RobustPiezoError

    sub = {k: v[idx] for k, v in box.items()}
    try:
        enc = func(sub)
    except RobustPiezoError:
        if len(idx) == 1:
            out[int(idx[0])] = None  # refused: no claim made on this box
            return
        half = len(idx) // 2
        _evaluate_batch(func, box, idx[:half], out)
        _evaluate_batch(func, box, idx[half:], out)
        return
    lo = np.broadcast_to(enc.lo, idx.shape)
    hi = np.broadcast_to(enc.hi, idx.shape)
    for j, i in enumerate(idx):
        out[int(i)] = (float(lo[j]), float(hi[j]))


def soundness_campaign(
    name: str,
    func: Callable[[Mapping[str, Any]], Any],
    outer: Mapping[str, Interval],
    pairs: int,
    *,
    seed: int = 0,
    pyinterval_pairs: int = 0,
    batch: int = 4096,
) -> CampaignResult:
    """Check ``func``'s kernel enclosures on ``pairs`` random (box, point) pairs.

    Boxes are random sub-boxes of ``outer`` (:func:`random_boxes`), evaluated ``batch``
    at a time as interval arrays; one point per box (:func:`random_points`) is
    evaluated rigorously at :data:`DIGITS` digits (:func:`reference_value`) and
    classified (:func:`classify`). For the first ``pyinterval_pairs`` boxes the quantity
    is also evaluated with pyinterval scalars: the point value must lie in that
    enclosure too and the two enclosures must intersect; their width ratio is recorded.
    Boxes on which the quantity raises a typed error (e.g. ``SensorInsensitive``) are
    counted as refused.
    """
    from robustpiezo.errors import RobustPiezoError

    res = CampaignResult(name)
    rng = np.random.default_rng(seed)
    pyi = None
    if pyinterval_pairs:
        from interval import interval as pyi  # optional reference dependency
    start = time.perf_counter()
    done = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # physics warnings (depolarisation) are not at issue
        while done < pairs:
            n = min(batch, pairs - done)
            box = random_boxes(outer, n, rng)
            pt = random_points(box, rng)
            encl: dict[int, Any] = {}
            _evaluate_batch(func, box, np.arange(n), encl)
            for i in range(n):
                e = encl[i]
                if e is None:
                    res.refused += 1
                    continue
                p = {k: float(v[i]) for k, v in pt.items()}
                try:
                    ref = reference_value(func, p)
                except RobustPiezoError:
                    # undefined at this point (e.g. a calibrated gain that may be 0): the box's
                    # enclosure must be the whole line (a batch row left undecided), or it
                    # claims a value where there is none
                    if e[0] == -math.inf and e[1] == math.inf:
                        res.refused += 1
                        continue
                    ref = None
                verdict = "escape" if ref is None else classify(ref, *e)
                if verdict == "undecided":
                    res.undecided += 1
                    continue
                res.pairs += 1
                if verdict == "escape":
                    res.escapes += 1
                    if len(res.examples) < 5:
                        b = {k: v[i] for k, v in box.items()}
                        res.examples.append(f"{name}: f(point) = {ref} not in [{e[0]!r}, {e[1]!r}] at {p}, box {b}")
                if pyi is not None and ref is not None and done + i < pyinterval_pairs:
                    _pyinterval_check(res, func, box, i, e, ref, pyi)
            done += n
    res.seconds = time.perf_counter() - start
    return res


def _pyinterval_check(
    res: CampaignResult, func: Callable, box: Mapping[str, Interval], i: int, e: Any, ref: Any, pyi: Any
) -> None:
    from robustpiezo.errors import RobustPiezoError

    pbox = {k: pyi[float(v.lo[i]), float(v.hi[i])] for k, v in box.items()}
    try:
        pv = func(pbox)
    except RobustPiezoError:
        return
    plo, phi = _scalar_lo_hi(pv, ())
    res.pyinterval_pairs += 1
    if classify(ref, plo, phi) == "escape":
        res.pyinterval_escapes += 1
        if len(res.examples) < 5:
            res.examples.append(f"{res.name}: pyinterval [{plo!r}, {phi!r}] misses {ref} on box {i}")
    if e[1] < plo or phi < e[0]:
        res.disjoint += 1
    pw, kw = phi - plo, e[1] - e[0]
    if pw > 0 and math.isfinite(pw) and math.isfinite(kw):
        res.width_ratios.append(kw / pw)


#: Ranges of the calibration parameters (SI units) in the campaign's observer box: 10x
#: the embedded default error bounds of robustpiezo.calibration.Calibration, read times
#: and the observer's assumed tau0 varied too.
CALIBRATION_RANGES: dict[str, tuple[Fraction, Fraction]] = {
    "cal_stroke": (Fraction("20e-6"), Fraction("300e-6")),
    "cal_stroke_time": (Fraction("1e-3"), Fraction("1")),
    "cal_ref_error": (Fraction("-1e-6"), Fraction("1e-6")),
    "cal_stroke_noise": (Fraction("-1e-2"), Fraction("1e-2")),
    "cal_rest_time": (Fraction("1"), Fraction("100")),
    "cal_rest_noise": (Fraction("-1e-2"), Fraction("1e-2")),
    "shift_d31s": (Fraction("-0.2"), Fraction("0.2")),
    "shift_s11s": (Fraction("-0.2"), Fraction("0.2")),
    "obs_tau": (Fraction("2000"), Fraction("5000")),
}

#: Ranges that switch on the optional calibration steps of :data:`CALIBRATION_RANGES`'
#: observer: the tau_p step (``cal_tau_time`` > 0 always: a range holding 0 would mix
#: "step off" and "step on") and a change of ibias since the calibration.
CALIBRATION_STEP_RANGES: dict[str, tuple[Fraction, Fraction]] = {
    "cal_tau_time": (Fraction("50"), Fraction("500")),
    "cal_tau_noise": (Fraction("-1e-2"), Fraction("1e-2")),
    "shift_ibias": (Fraction("-2e-13"), Fraction("2e-13")),
}


def campaign_boxes() -> dict[str, dict[str, Interval]]:
    """The outer boxes of the soundness campaign (SI units):

    - ``"paper"``: :func:`tolerance_box` (the paper's symmetric stack, ``hal = hah``:
      ``dp`` straddles 0, so observer quantities are refused there, as they must be);
    - ``"observer"``: the same with the asymmetric ``hal = 150 um +- 2 um`` of the
      observer design (``robustpiezo.model.OBSERVER_DESIGN``) and the calibration
      parameters in :data:`CALIBRATION_RANGES`;
    - ``"calibrated+tau"``: the observer box with the tau_p step and a bias-current
      change switched on (:data:`CALIBRATION_STEP_RANGES`); only the calibration
      quantities differ there, so the suite runs only those on it;
    - ``"physical"``: the whole :data:`PHYSICAL_RANGES` (huge boxes, many scales).
    """
    physical = {k: _enclose(Fraction(a), Fraction(b)) for k, (a, b) in PHYSICAL_RANGES.items()}
    return {
        "paper": tolerance_box(),
        "observer": tolerance_box(overrides={"hal": (Fraction("148e-6"), Fraction("152e-6")), **CALIBRATION_RANGES}),
        "calibrated+tau": tolerance_box(
            overrides={"hal": (Fraction("148e-6"), Fraction("152e-6")), **CALIBRATION_RANGES, **CALIBRATION_STEP_RANGES}
        ),
        "physical": tolerance_box(overrides=physical),
    }
