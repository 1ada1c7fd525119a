"""Rounding: the one place where the kernel decides how a bound is rounded outward.

numpy's ``+ - * /`` and ``sqrt`` are IEEE 754 operations correctly rounded to nearest,
so the exact result lies within one ulp of the computed one: stepping one float outward
yields a guaranteed bound ("ulp mode" in IntervalArithmetic.jl's terms). This module
holds every such step and every argument for it:

* :func:`_down`/:func:`_up` (``np.nextafter``), their variants for callers that already
  ignore overflow (:func:`_pred`/:func:`_succ`), and the bit-pattern steps for positive
  values (:func:`_pred_pos`/:func:`_succ_pos`, :func:`_round_out` over a block), which
  give the same floats as ``np.nextafter``;
* :func:`_widen_down`/:func:`_widen_up` and :func:`_libm_trig_down`/:func:`_libm_trig_up`:
  results of numpy's libm functions (``exp``, ``log``; ``sin``, ``cos``, ``arctan``),
  which are *not* correctly rounded, widened by ``_TRANSCENDENTAL_ULPS`` ulps
  (``_LIBM_TRIG_STEPS`` floats); the error is measured on this machine against mpmath in
  ``tests/test_intervals_rounding.py`` so that a worse libm is caught;
* the error-free transformations that keep exact results exact: Dekker's product
  (:func:`_dekker`, :func:`_product_bounds_plain`) and Knuth's TwoSum
  (:func:`_two_sum`, :func:`_diff_upper`).

The arithmetic, elementary-function and type modules call these; none of them steps a
float outward by itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__: list[str] = []  # internal: every rounding step, used by the other modules

_INF = np.inf
_MAX = np.finfo(np.float64).max
_TINY = np.finfo(np.float64).smallest_subnormal
_EPS = np.finfo(np.float64).eps  # 2**-52

# ---------------------------------------------------------------------------------
# rounding: the only place where outward rounding happens
# ---------------------------------------------------------------------------------


def _down(x: np.ndarray) -> np.ndarray:
    """A float <= the exact value whose round-to-nearest is ``x``.

    For a correctly rounded operation the exact value lies strictly within one ulp of
    ``x``, so the next float towards -inf is a lower bound. If ``x`` overflowed to +inf,
    the exact value is finite and above the largest float, which nextafter returns.
    """
    if np.size(x) >= _BIT_STEP_MIN:
        return _next_float(x, -1)
    with np.errstate(over="ignore"):  # nextafter(MAX, inf) = inf "overflows": intended
        return np.nextafter(x, -_INF)


def _up(x: np.ndarray) -> np.ndarray:
    """A float >= the exact value whose round-to-nearest is ``x`` (see :func:`_down`)."""
    if np.size(x) >= _BIT_STEP_MIN:
        return _next_float(x, 1)
    with np.errstate(over="ignore"):
        return np.nextafter(x, _INF)


# The same steps without their own ``np.errstate`` (entering one costs about as much as
# a numpy call on 300 elements): for callers already inside a context that ignores
# overflow. The arithmetic is that of _down/_up, so the bounds are the same floats.


def _pred(x: np.ndarray) -> np.ndarray:
    """:func:`_down` for a caller that already ignores overflow (same result)."""
    if np.size(x) >= _BIT_STEP_MIN:
        return _next_float(x, -1)
    return np.nextafter(x, -_INF)


def _succ(x: np.ndarray) -> np.ndarray:
    """:func:`_up` for a caller that already ignores overflow (same result)."""
    if np.size(x) >= _BIT_STEP_MIN:
        return _next_float(x, 1)
    return np.nextafter(x, _INF)


#: from this many elements :func:`_next_float` (a few integer numpy calls) is cheaper
#: than ``np.nextafter`` (a libm call per element, ~100 instructions each)
_BIT_STEP_MIN = 64


def _next_float(x: Any, direction: int) -> np.ndarray:
    """``np.nextafter(x, direction * inf)`` (``direction`` -1 or +1), bit for bit, as a fresh
    float64 array: the neighbouring bit pattern, with the reference call where it is not.

    Binary64 is sign-magnitude: with ``i`` the int64 pattern of ``x`` and ``s = (i >> 63)
    | 1`` (+1 for a clear sign bit, -1 for a set one), the next float down is ``i - s``
    and the next float up ``i + s`` (so pred(+inf) = MAX, pred(-MAX) = -inf, pred(-0) =
    -tiny, succ(-tiny) = -0, succ(MAX) = +inf, as nextafter gives). The formula is wrong
    exactly for pred(+0), pred(-inf), succ(-0), succ(+inf), and there it yields a NaN
    pattern (the integer steps into the NaN range or wraps to it); these elements (found
    by one sum: a sum is NaN iff an element is NaN, or +inf meets -inf, a harmless false
    alarm) are recomputed with ``np.nextafter``. An input holding a NaN (an empty
    interval) takes ``np.nextafter`` for the whole array: a NaN's pattern plus or minus
    one need not be a NaN, whatever its payload.
    """
    x = np.asarray(x, dtype=np.float64)
    toward = direction * _INF
    with np.errstate(over="ignore", invalid="ignore"):  # nextafter(MAX, inf) = inf: intended
        if np.isnan(np.add.reduce(x, axis=None)):
            return np.nextafter(x, toward)
        i = x.view(_I64)
        s = np.right_shift(i, 63)
        np.bitwise_or(s, 1, out=s)
        if direction < 0:
            np.subtract(i, s, out=s)
        else:
            np.add(i, s, out=s)
        out = s.view(np.float64)
        if np.isnan(np.add.reduce(out, axis=None)):
            bad = np.isnan(out)
            out[bad] = np.nextafter(x[bad], toward)
    return out


def _pred_pos(x: Any) -> np.ndarray:
    """``np.nextafter(x, -inf)`` for ``x > 0`` elementwise (``+inf`` allowed), cheaper.

    Binary64 is sign-magnitude and, for positive floats, ordered like its int64 bit
    patterns; so the next float down of a positive float (``+inf`` included: pred is
    MAX; the smallest subnormal: pred is +0) has the pattern minus one (see
    :func:`_round_out`). Callers check ``x > 0`` everywhere first (a reduction, False
    for NaN), so this is bit for bit ``np.nextafter(x, -inf)``. ``x`` is a result the
    caller owns (it is overwritten when it is an array).
    """
    return _step_pos(x, -1)


def _succ_pos(x: Any) -> np.ndarray:
    """``np.nextafter(x, +inf)`` for ``0 < x < inf`` elementwise, see :func:`_pred_pos`.

    The next float up of a positive finite float has the pattern plus one (that of MAX
    plus one is +inf, as nextafter gives); callers check ``0 < x < inf`` first.
    """
    return _step_pos(x, 1)


def _step_pos(x: Any, step: int) -> np.ndarray:
    if isinstance(x, np.ndarray) and x.ndim:  # a fresh result array: step in place
        i = x.view(_I64)
        np.add(i, step, out=i)
        return x
    return np.asarray(np.asarray(x, dtype=np.float64).view(_I64) + step).view(np.float64)


# numpy's exp/log error bound in ulps of the result. SVML (AVX-512) documents <= 4 ulp,
# glibc's libm <= 1 ulp; we take 8 for margin: the cost is ~2e-15 relative width.
_TRANSCENDENTAL_ULPS = 8
_REL = _TRANSCENDENTAL_ULPS * _EPS


def _widen_down(r: np.ndarray) -> np.ndarray:
    """Lower bound for a value computed to within ``_TRANSCENDENTAL_ULPS`` ulps.

    One ulp of ``r`` is at most ``eps*|r|`` for normal ``r`` and ``_TINY`` for
    subnormal ``r``; subtracting ``k*(eps*|r| + tiny)`` and stepping one more float down
    covers the k-ulp error plus the rounding of this correction itself.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        out = _pred(r - (np.abs(r) * _REL + _TRANSCENDENTAL_ULPS * _TINY))  # = _down here
    # an overflowed +inf lower bound means the exact value exceeds _MAX
    return np.where(np.isposinf(r), _MAX, np.where(np.isneginf(r), -_INF, out))


def _widen_up(r: np.ndarray) -> np.ndarray:
    """Upper bound for a value computed to within ``_TRANSCENDENTAL_ULPS`` ulps."""
    with np.errstate(invalid="ignore", over="ignore"):
        out = _succ(r + (np.abs(r) * _REL + _TRANSCENDENTAL_ULPS * _TINY))  # = _up here
    return np.where(np.isneginf(r), -_MAX, np.where(np.isposinf(r), _INF, out))


_SPLITTER = 134217729.0  # 2**27 + 1, Veltkamp's splitting constant for binary64
# Dekker's product a*a = p + err is exact when nothing underflows or overflows:
# Boldo (2006, "Pitfalls of a full floating-point proof", Veltkamp/Dekker) requires
# e_a + e_a >= e_min + p - 1 = -970, i.e. a >= 2**-485; we take 2**-480 (a*a >= 2**-960,
# and al*al, the smallest partial product, stays above the subnormal range as the
# error term it carries is then exact). Above 2**510 a*a could overflow (2**1020 is
# the limit kept with margin; the split 2**27 * a stays finite).
_SAFE_LO = 2.0**-480
_SAFE_HI = 2.0**510


def _product_bounds_plain(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight directed bounds of ``x*y`` (``x, y >= 0``).

    Dekker's product gives the exact error ``e = x*y - fl(x*y)`` when no intermediate
    under- or overflows; then the rounded value is itself a bound on the side of the
    error, and the product is exact (``[4, 4]`` for ``2**2``) when ``e == 0``. The safe
    range is checked on the product (``2**-960 <= fl(x*y) <= 2**1020``, which for a
    square is ``2**-480 <= a <= 2**510``, see ``_SAFE_LO``) and on the factors (the
    split ``2**27 * x`` must stay finite). Outside it we fall back to one ulp outward.
    """
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        p = x * y
        cx, cy = _SPLITTER * x, _SPLITTER * y
        xh, yh = cx - (cx - x), cy - (cy - y)
        xl, yl = x - xh, y - yh
        err = (((xh * yh - p) + xh * yl) + xl * yh) + xl * yl
        safe = (p >= _SAFE_LO * _SAFE_LO) & (p <= _SAFE_HI * _SAFE_HI) & (x <= 2.0**995) & (y <= 2.0**995)
    lo = np.where(safe & (err >= 0), p, _down(p))
    hi = np.where(safe & (err <= 0), p, _up(p))
    zero = (x == 0) | (y == 0)
    return np.where(zero, 0.0, lo), np.where(zero, 0.0, hi)


def _diff_upper(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A tight upper bound of ``a - b``.

    Knuth's TwoSum gives the exact error ``e = (a - b) - fl(a - b)`` when nothing
    overflows; if ``e <= 0`` the rounded difference is already an upper bound (exact
    when ``e == 0``), otherwise one float up is. Infinite or overflowed differences
    make ``e`` NaN, and then one float up (inf) is used.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        s = a - b
        bb = s - a
        err = (a - (s - bb)) + (-b - bb)
    return np.where(err <= 0, s, _up(s))


_I64 = np.int64
_U64 = np.uint64
_MAX_BITS = np.uint64(0x7FEFFFFFFFFFFFFF)  # the bit pattern of MAX, the largest finite float
_ONE_U64 = np.uint64(1)

# Entering ``np.errstate(all="ignore")`` costs about as much as a numpy call on 2000
# elements (it builds numpy's error-state object anew each time). The fast paths instead
# set the context variable that numpy's errstate sets to one error-state object built
# once here with the same arguments, and reset it after: the same state for the same
# operations (no warning, no exception), at a fraction of the cost. numpy >= 2 keeps its
# error state in this context variable; without it the fast paths use np.errstate.
try:
    from numpy._core._ufunc_config import _extobj_contextvar as _FP_STATE  # noqa: N812
    from numpy._core._ufunc_config import _make_extobj

    _IGNORE_ALL: Any = _make_extobj(all="ignore")
except ImportError:  # pragma: no cover - other numpy layouts
    _FP_STATE = None
    _IGNORE_ALL = None


class _quiet:  # noqa: N801 - used like np.errstate
    """``with _quiet():`` is ``with np.errstate(all="ignore"):``, cheaper (see above)."""

    __slots__ = ("_cm", "_token")

    def __enter__(self) -> None:
        if _FP_STATE is None:  # pragma: no cover - other numpy layouts
            self._cm = np.errstate(all="ignore")
            self._cm.__enter__()
        else:
            self._token = _FP_STATE.set(_IGNORE_ALL)

    def __exit__(self, *exc: object) -> None:
        if _FP_STATE is None:  # pragma: no cover
            self._cm.__exit__(*exc)
        else:
            _FP_STATE.reset(self._token)


def _step_out_positive(c: np.ndarray) -> bool:
    """``c[0] = pred(c[0])``, ``c[1] = succ(c[1])`` in place when every ``c[0]`` is in
    ``(0, +inf]`` and every ``c[1]`` in ``[+0, MAX]``; else False (``c`` is then spoilt).

    ``c``: a fresh ``(2, ...)`` array whose rows are correctly rounded lower and upper
    values (positive fast paths of :mod:`.arithmetic`). One reduction decides both
    conditions: after subtracting 1 from the int64 patterns of row 0, every pattern of
    ``c``, read as an unsigned integer, is at most that of MAX exactly when they hold.
    Row 0: a pattern ``i`` with ``i - 1`` in ``[0, MAX bits]`` is one of ``[1, +inf
    bits]``, the floats of ``(0, +inf]`` (``+0`` wraps to ``2**64 - 1``; every negative
    float, ``-0`` included, has a pattern ``>= 2**63`` and NaNs lie above ``+inf``'s).
    Row 1: unstepped, ``[0, MAX bits]`` are the floats of ``[+0, MAX]``. There, as in
    :func:`_pred_pos`/:func:`_succ_pos`, binary64 is ordered like its patterns, so the
    next float down of a positive float (``+inf`` included) is its pattern minus one,
    and the next float up of a finite non-negative float its pattern plus one, which is
    bit for bit ``np.nextafter(x, -+inf)``: a correctly rounded value lies within one
    ulp of the exact one, so one float outward bounds it. No assumption on NaN payloads.
    """
    cu = c.view(_U64)  # (unsigned arithmetic wraps like int64's: the same patterns)
    lo_u = cu[0, ...]
    np.subtract(lo_u, _ONE_U64, out=lo_u)
    if not np.maximum.reduce(cu, axis=None) <= _MAX_BITS:
        return False
    hi_u = cu[1, ...]
    np.add(hi_u, _ONE_U64, out=hi_u)
    return True


def _round_out(
    c: np.ndarray, m: int, out_lo: np.ndarray, out_hi: np.ndarray, tmp: np.ndarray, exact_zero_lo: bool = False
) -> bool:
    """``out_lo = pred(c[:m])``, ``out_hi = succ(c[m:2m])``: one float outward.

    Why this is sound: each ``c`` is a correctly rounded (to nearest) result, so the
    exact value lies strictly between pred(c) and succ(c); stepping one float outward is
    a guaranteed bound (the same as ``np.nextafter``, but vectorised integer arithmetic
    instead of a libm call per element). Binary64 is sign-magnitude, so for a finite
    nonzero ``c`` the neighbouring floats have the neighbouring bit patterns: with
    ``i`` the int64 view of ``c`` and ``s = (i >> 63) | 1`` (+1 for ``c >= +0``, -1
    for ``c <= -0``), ``pred(c) = i - s`` and ``succ(c) = i + s``; ``pred(+inf) =
    MAX`` and ``succ(-inf) = -MAX`` (the exact value of an overflowed result is finite)
    follow from the same formula. The cases where the formula is wrong are exactly
    ``pred(+0)``, ``pred(-inf)``, ``succ(-0)``, ``succ(+inf)``: there it yields a NaN
    bit pattern (the integer wraps into the NaN range), as it does for NaN input
    (empty intervals: all NaNs here are quiet NaNs from ``np.nan`` or an invalid
    operation, and +-1 keeps them NaN). Every NaN result is then recomputed with
    ``np.nextafter``, so specials and empties get the reference value.

    ``exact_zero_lo`` (sums and differences): a lower bound that rounded to ``+0`` or
    ``-0`` stays 0, because in round-to-nearest binary64 with gradual underflow
    ``fl(x + y) == 0`` only when ``x + y == 0`` exactly (a sum that small is
    representable, hence exact).
    This costs nothing: ``pred(+0)`` is on the NaN path anyway. By the same argument an
    upper bound that rounded to ``+-0`` stays 0 (found by one comparison per block, only
    in blocks that are not all positive), so sums of exact zeros stay exact zeros (the
    zero partial derivatives of forward-mode AD keep a known sign).

    Returns whether the NaN path was taken (the block had zeros, infinities or empties),
    so that callers can apply exact sign information in that rare case only.
    """
    ci, ti = c[: 2 * m].view(_I64), tmp[: 2 * m].view(_I64)
    lo_c, hi_c = c[:m], c[m : 2 * m]
    out_lo_i, out_hi_i = out_lo.view(_I64), out_hi.view(_I64)
    if np.minimum.reduce(c[: 2 * m]) > 0:
        # Every value positive (and none NaN: a NaN minimum compares False): then
        # s = +1 throughout, so pred = i - 1 (pred(tiny) = +0, pred(+inf) = MAX) and
        # succ = i + 1 (succ(MAX) = +inf); only succ(+inf) needs the reference value.
        np.subtract(ci[:m], 1, out=out_lo_i)
        np.add(ci[m:], 1, out=out_hi_i)
        if np.maximum.reduce(hi_c) == _INF:
            np.copyto(out_hi, _INF, where=hi_c == _INF)
            return True
        return False
    if exact_zero_lo:
        # -0 + 0 = +0 and x + 0 = x otherwise: a lower sum of -0 (exact, like +0, see
        # below) takes the +0 path and stays 0, as in the whole-array path of add/sub
        np.add(lo_c, 0.0, out=lo_c)
    np.right_shift(ci, 63, out=ti)
    np.bitwise_or(ti, 1, out=ti)  # s = +1 for c >= +0, -1 for c <= -0
    np.subtract(ci[:m], ti[:m], out=out_lo_i)
    np.add(ci[m:], ti[m:], out=out_hi_i)
    special = _fix_nan(out_lo, lo_c, -1, exact_zero_lo)
    special = _fix_nan(out_hi, hi_c, +1, exact_zero_lo) or special
    if exact_zero_lo and not np.all(hi_c):  # some upper bound rounded to +-0: exact
        np.copyto(out_hi, 0.0, where=hi_c == 0)
    return special


def _fix_nan(out: np.ndarray, c: np.ndarray, direction: int, exact_zero: bool) -> bool:
    """Recompute NaN results of the bit-level step with ``np.nextafter`` (see _round_out)."""
    # A sum is NaN iff some element is NaN (or +inf meets -inf: a harmless false alarm).
    if not np.isnan(np.add.reduce(out)):
        return False
    bad = np.isnan(out)
    src = c[bad]
    fixed = np.nextafter(src, direction * _INF)
    if exact_zero:
        fixed[src == 0] = 0.0
    out[bad] = fixed
    return True


def _dekker_sides(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row 0: the lower, row 1: the upper bound of ``x*y`` from :func:`_product_bounds_plain`.

    Only for operands where that function's ``safe`` test holds everywhere (``x, y >
    0``, ``x, y <= 2**995``, ``2**-960 <= fl(x*y) <= 2**1020``; callers prove it from
    the range of their inputs). Same arithmetic in the same order, so the same ``p`` and
    exact error ``err``; there the plain formula gives ``p`` where ``err >= 0`` (lower)
    or ``err <= 0`` (upper), else ``nextafter(p, -+inf)``, which for the positive normal
    finite ``p`` is its bit pattern -1 / +1 (:func:`_pred_pos`); ``x*y > 0`` so the
    zero case does not arise. Computed branch-free as ``p - [err < 0]``, ``p + [err > 0]``.
    """
    p, err = _dekker(x, y)
    pi = p.view(_I64)
    pi[0] -= err[0] < 0
    pi[1] += err[1] > 0
    return p


def _dekker(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``fl(x*y)`` and its error term: the arithmetic of :func:`_product_bounds_plain`."""
    p = x * y
    c = _SPLITTER * x  # Veltkamp split x = xh + xl
    xh = c - (c - x)
    xl = x - xh
    if y is x:
        yh, yl = xh, xl
    else:
        c = _SPLITTER * y
        yh = c - (c - y)
        yl = y - yh
    err = (((xh * yh - p) + xh * yl) + xl * yh) + xl * yl
    return p, err


def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knuth's TwoSum: ``s = fl(a + b)`` and the exact error ``e = (a + b) - s``.

    Exact in round-to-nearest binary64 for finite ``a``, ``b`` whose sum does not
    overflow (Knuth, TAOCP vol. 2, Thm. B; no condition on the order of magnitudes).
    """
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


# numpy's sin, cos, arctan and arctan2 (sin and cos on reduced arguments only): SVML
# (AVX-512) documents <= 4 ulp, glibc <= 1 ulp; measured here below 0.75 ulp
# (tests/test_intervals_rounding.py asserts < 4). A result r within e ulps of the exact
# value x (ulps of x) has at most 2e floats between them: the float spacing between r and
# x is at least half the spacing at x (it halves at most once, below a power of 2). So
# stepping ceil(2e) + 1 floats outward is a bound; for e < 4 that is 9 floats. Counted
# in floats, not in eps*|r| like _widen_down, so the bound stays within ~9 floats of r.
_LIBM_TRIG_STEPS = 9
_SIGN_BITS = np.int64(-(2**63))  # the int64 pattern of -0.0
_MAGNITUDE_BITS = np.int64(2**63 - 1)


def _step_floats(r: np.ndarray, n: int) -> np.ndarray:
    """The float ``n`` floats above ``r`` (``n < 0``: below), elementwise; for finite ``r``
    at least ``|n|`` floats inside the finite range (libm values of sin/cos/arctan), NaN
    stays NaN.

    Binary64 is sign-magnitude, so away from 0 a step of ``n`` floats is ``i + n s`` on
    the int64 pattern ``i``, with ``s = +1`` for a non-negative and ``-1`` for a negative
    pattern (the magnitude moves the other way for negative numbers). Where a magnitude
    is below ``|n|`` floats (the step may cross zero) or a value is NaN, every element
    takes the ordinal form instead: floats in order map to consecutive integers by
    ``o = i`` for a non-negative pattern and ``o = -(magnitude bits of i)`` for a
    negative one (``-0`` and ``+0`` both give 0), and the step is ``o + n`` mapped back.
    """
    i = np.asarray(r, dtype=np.float64).view(_I64)
    if not (((i & _MAGNITUDE_BITS) < abs(n)).any() or np.isnan(r).any()):
        return (i + n * ((i >> 63) | 1)).view(np.float64)
    o = np.where(i >= 0, i, -(i & _MAGNITUDE_BITS)) + n
    out = np.where(o >= 0, o, (-o) | _SIGN_BITS).view(np.float64)
    return np.where(np.isnan(r), r, out)


def _libm_trig_down(r: np.ndarray) -> np.ndarray:
    """A lower bound of the exact value whose numpy sin/cos/arctan is ``r`` (see above)."""
    return _step_floats(r, -_LIBM_TRIG_STEPS)


def _libm_trig_up(r: np.ndarray) -> np.ndarray:
    """An upper bound of the exact value whose numpy sin/cos/arctan is ``r``."""
    return _step_floats(r, _LIBM_TRIG_STEPS)
