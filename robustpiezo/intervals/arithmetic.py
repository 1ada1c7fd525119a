"""Interval arithmetic: ``+ - * /``, ``sqr``, ``sqrt``, integer powers, ``abs``, ``min``, ``max``.

Every function returns an interval array enclosing the exact real result for every
choice of reals inside the operands (IEEE 1788-2015 ``add``, ``sub``, ``mul``, ``div``,
``recip``, ``sqr``, ``sqrt``, ``pown``, ``abs``, ``min``, ``max``). The outward steps and
error-free transformations come from :mod:`.rounding`. Tightenings, each argued where it
is made: an exact zero sum keeps 0; a product or quotient whose exact values all have
one sign is clamped at 0 (so ``[0, 0] * x == [0, 0]``); squares, odd powers and square
roots use Dekker's error-free product to keep exact results exact.

Speed without changing results: arrays above ``_SMALL`` elements run over cache-sized
blocks (:func:`_blockwise`), and sign-specialised shortcuts give the same floats as the
general formulas (argued at each; tests force every path with ``_SMALL``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .core import Interval, _as_interval
from .rounding import (
    _FP_STATE,
    _I64,
    _IGNORE_ALL,
    _INF,
    _SAFE_HI,
    _SAFE_LO,
    _SPLITTER,
    _dekker,
    _dekker_sides,
    _down,
    _pred,
    _pred_pos,
    _product_bounds_plain,
    _quiet,
    _round_out,
    _step_out_positive,
    _succ,
    _succ_pos,
    _up,
)

__all__ = [
    "add",
    "div",
    "extended_div",
    "fabs",
    "maximum",
    "minimum",
    "mul",
    "neg",
    "pos",
    "pown",
    "recip",
    "sqr",
    "sqrt",
    "sub",
]


def _product_bounds(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight directed bounds of ``x*y`` (``x, y >= 0``), see :func:`_product_bounds_plain`.

    Large arrays run blockwise (:func:`_prod_kernel`, the same arithmetic in cache).
    """
    if max(np.size(x), np.size(y)) > _SMALL:
        return _blockwise(_prod_kernel, 6, np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return _product_bounds_plain(x, y)


def _prod_kernel(out_lo, out_hi, m, scr, x, y) -> None:
    """Blockwise :func:`_product_bounds_plain` with preallocated scratch buffers.

    The common block (every rounded product in the safe range ``[2**-960, 2**1020]``,
    factors <= 2**995, no NaN) uses Dekker's product exactly as the plain formula: the
    rounded ``p`` is a bound on the side of the exact error ``e``, otherwise one float
    outward; for ``p > 0`` finite, pred/succ are the neighbouring int64 bit patterns
    (see :func:`_round_out`). Any other block (zeros, tiny/huge values, infinities,
    empties) takes the plain formula, so results are identical to it element by element.
    """
    p, t1, u, t2, v, e = (scr[k][:m] for k in range(6))
    np.multiply(x, y, out=p)
    pmin, pmax = np.minimum.reduce(p), np.maximum.reduce(p)
    if not (
        pmin >= _SAFE_LO * _SAFE_LO
        and pmax <= _SAFE_HI * _SAFE_HI
        and np.maximum.reduce(x, axis=None) <= 2.0**995
        and np.maximum.reduce(y, axis=None) <= 2.0**995
    ):  # NaN compares False: the plain path handles it
        lo, hi = _product_bounds_plain(np.broadcast_to(x, (m,)), np.broadcast_to(y, (m,)))
        out_lo[:], out_hi[:] = lo, hi
        return
    np.multiply(x, _SPLITTER, out=t1)  # Veltkamp split x = xh + xl
    np.subtract(t1, x, out=u)
    np.subtract(t1, u, out=t1)  # t1 = xh
    np.subtract(x, t1, out=u)  # u = xl
    np.multiply(y, _SPLITTER, out=t2)  # y = yh + yl
    np.subtract(t2, y, out=v)
    np.subtract(t2, v, out=t2)  # t2 = yh
    np.subtract(y, t2, out=v)  # v = yl
    np.multiply(t1, t2, out=e)
    np.subtract(e, p, out=e)
    np.multiply(t1, v, out=t1)
    np.add(e, t1, out=e)
    np.multiply(u, t2, out=t2)
    np.add(e, t2, out=e)
    np.multiply(u, v, out=u)
    np.add(e, u, out=e)  # e = (((xh*yh - p) + xh*yl) + xl*yh) + xl*yl, exact here
    # lo = p where e >= 0, else pred(p); hi = p where e <= 0, else succ(p). For p > 0
    # finite these are the int64 patterns p - [e < 0] and p + [e > 0] (branch-free:
    # a masked copy is several times slower on random masks)
    pi = p.view(_I64)
    mask = t1.view(np.bool_)[:m]
    np.less(e, 0.0, out=mask)
    np.subtract(pi, mask, out=out_lo.view(_I64))
    np.greater(e, 0.0, out=mask)
    np.add(pi, mask, out=out_hi.view(_I64))


def _square_bounds(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight directed bounds of ``a*a`` (``a >= 0``), see :func:`_product_bounds`."""
    return _product_bounds(a, a)


def _pow_nonneg_side(a: np.ndarray, n: int, upper: bool) -> np.ndarray:
    """A lower (``upper=False``) or upper bound of ``a**n`` for ``a >= 0``, integer ``n >= 1``.

    Square-and-multiply with each product rounded in the one direction asked for: for
    non-negative factors multiplication is monotone, so chaining lower (upper) bounds
    gives a lower (upper) bound. Only that side is computed (half the work of both).
    """
    side = 1 if upper else 0
    if n == 1:
        return a.copy()
    if n == 2:
        r = _square_bounds(a)[side]
    else:
        half = _pow_nonneg_side(a, n // 2, upper)
        with np.errstate(over="ignore", under="ignore"):
            r = _square_bounds(half)[side]
            if n % 2:
                r = _product_bounds(r, a)[side]
    zero = a == 0
    r = np.where(zero, 0.0, r)
    return r if upper else np.maximum(r, 0.0)


def _pow_nonneg_bounds(a: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Directed bounds ``(lo, hi)`` of ``a**n`` for ``a >= 0`` and integer ``n >= 1``."""
    if n == 1:
        return a.copy(), a.copy()
    return _pow_nonneg_side(a, n, False), _pow_nonneg_side(a, n, True)


def _operands(a: Any, b: Any) -> tuple[Interval, Interval]:
    return _as_interval(a), _as_interval(b)


# ---------------------------------------------------------------------------------
# positive fast paths: both bounds in one buffer, one reduction for every range test
# ---------------------------------------------------------------------------------
# Most quantities of the model are positive, so most operations take the positive
# shortcuts of add/sub/mul/div below (a float result and its one-float outward step as
# a bit pattern). These paths give those shortcuts' floats in fewer numpy calls: the
# rounded lower and upper values go into the rows of one fresh (2, ...) array (one call
# over both rows when both operands are themselves stacked: ``Interval._b``), and
# :func:`~.rounding._step_out_positive` tests the shortcut's range conditions in one
# reduction and steps outward. When a test fails they return None and the operation runs
# its general code from the start, so every result is the general code's.


def _rows_of(ufunc: np.ufunc, a: Interval, b: Interval, cross: bool) -> np.ndarray | None:
    """A fresh ``(2, *shape)`` array: row 0 ``ufunc(a_lo, b_lo)`` and row 1 ``ufunc(a_hi,
    b_hi)`` (``cross``: ``b_hi`` and ``b_lo`` swapped), correctly rounded to nearest; None
    for shapes other than equal or one scalar, or no elements (the general code then)."""
    sa, sb = a._lo.shape, b._lo.shape
    if sa == sb:
        shape = sa
    elif not sa:
        shape = sb
    elif not sb:
        shape = sa
    else:
        return None
    c = np.empty((2, *shape))
    if not c.size:
        return None
    ab, bb = a._b, b._b
    # IEEE flags are the general code's business: it runs whenever a test below fails.
    # np.errstate(all="ignore"), cheaper (see rounding._IGNORE_ALL)
    if _FP_STATE is None:  # pragma: no cover - other numpy layouts
        with np.errstate(all="ignore"):
            _rows_into(c, ufunc, a, b, ab, bb, cross)
        return c
    token = _FP_STATE.set(_IGNORE_ALL)
    try:
        _rows_into(c, ufunc, a, b, ab, bb, cross)
    finally:
        _FP_STATE.reset(token)
    return c


def _rows_into(c, ufunc, a, b, ab, bb, cross) -> None:
    if ab is not None and bb is not None and ab.shape == bb.shape:
        ufunc(ab, bb[::-1] if cross else bb, out=c)  # both rows in one call
    else:
        ufunc(a._lo, b._hi if cross else b._lo, out=c[0, ...])
        ufunc(a._hi, b._lo if cross else b._hi, out=c[1, ...])


def _nonneg(a: Interval) -> bool:
    """Every lower bound of ``a`` is ``>= 0`` (False for an empty element: NaN fails)."""
    return bool(np.minimum.reduce(a._lo if a._b is None else a._b, axis=None) >= 0)


def _add_pos(a: Interval, b: Interval) -> Interval | None:
    """:func:`add` where every rounded lower sum is ``> 0`` and every upper sum finite:
    then the general code (the whole-array :func:`_small_sum_bounds` and, above
    ``_SMALL``, the positive shortcut or the blockwise kernel, whose :func:`_round_out`
    sees every sum ``> 0`` and none infinite) steps each sum one float outward, as here."""
    c = _rows_of(np.add, a, b, False)
    if c is None or not _step_out_positive(c):
        return None
    return Interval._from_stack(c)


def _sub_pos(a: Interval, b: Interval) -> Interval | None:
    """:func:`sub` where every rounded ``a_lo - b_hi`` is ``> 0`` and every ``a_hi - b_lo``
    finite: one float outward, as the general code steps them (see :func:`_add_pos`)."""
    c = _rows_of(np.subtract, a, b, True)
    if c is None or not _step_out_positive(c):
        return None
    return Interval._from_stack(c)


def _mul_pos(a: Interval, b: Interval) -> Interval | None:
    """:func:`mul` where ``a >= 0`` and every rounded ``a_lo*b_lo`` is ``> 0`` and every
    ``a_hi*b_hi`` finite. A positive ``a_lo*b_lo`` with ``a_lo >= 0`` means ``b_lo > 0``
    (elementwise, a scalar operand broadcast), so both operands are ``>= 0`` and the
    general code takes its shortcut: ``[a_lo*b_lo, a_hi*b_hi]``, one float outward."""
    if not _nonneg(a):
        if not _nonneg(b):
            return None
        a, b = b, a  # x*y == y*x, and the shortcut is symmetric
    c = _rows_of(np.multiply, a, b, False)
    if c is None or not _step_out_positive(c):
        return None
    return Interval._from_stack(c)


def _div_pos(a: Interval, b: Interval) -> Interval | None:
    """:func:`div` where ``a >= 0``, every rounded ``a_lo/b_hi`` is ``> 0`` and every
    ``a_hi/b_lo`` finite and ``>= +0``. Then ``a_lo > 0``, so ``a_hi > 0`` (``lo <= hi``,
    the type's invariant) and ``b_lo > 0`` (a non-negative ``a_hi/b_lo``; ``b_lo = +inf``
    would make ``a_lo/b_hi`` zero): the general code takes its shortcut
    ``[a_lo/b_hi, a_hi/b_lo]``, one float outward."""
    if not _nonneg(a):
        return None
    c = _rows_of(np.divide, a, b, True)
    if c is None or not _step_out_positive(c):
        return None
    return Interval._from_stack(c)


# ---------------------------------------------------------------------------------
# blockwise evaluation of + - * / (speed without losing soundness)
# ---------------------------------------------------------------------------------
# A plain numpy expression on 10**6 elements streams every temporary through main
# memory. The binary operations below instead run over blocks of ``_BLOCK`` elements
# with preallocated scratch buffers, so temporaries stay in cache and only the
# operands and the two result arrays touch main memory. The arithmetic per element is
# the same as the whole-array formulas; blocking changes speed, never results.

_BLOCK = 16384


def _flat(x: np.ndarray, shape: tuple[int, ...], size: int) -> np.ndarray:
    """``x`` as a 1-d array of ``size`` elements in C order, or as a 0-d scalar array."""
    if x.size == 1 and size != 1:
        return x.reshape(())
    if x.shape == shape:
        return np.ravel(x)  # a view when x is C-contiguous
    return np.ascontiguousarray(np.broadcast_to(x, shape)).ravel()


def _blockwise(kernel: Callable[..., None], n_scratch: int, *operands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run ``kernel(out_lo, out_hi, m, scratch, *blocks)`` over blocks of the broadcast shape."""
    shape = np.broadcast_shapes(*(x.shape for x in operands))
    size = int(np.prod(shape, dtype=np.int64))
    lo, hi = np.empty(size), np.empty(size)
    if size:
        flat = [_flat(x, shape, size) for x in operands]
        step = min(_BLOCK, size)
        scratch = np.empty((n_scratch, 2 * step))
        with np.errstate(all="ignore"):
            for s in range(0, size, step):
                e = min(s + step, size)
                blocks = [x if x.ndim == 0 else x[s:e] for x in flat]
                kernel(lo[s:e], hi[s:e], e - s, scratch, *blocks)
    return lo.reshape(shape), hi.reshape(shape)


def _clamp_by_sign(out_lo: np.ndarray, out_hi: np.ndarray, nonneg: np.ndarray, nonpos: np.ndarray) -> None:
    """Where every exact result is >= 0 (<= 0), 0 is also a lower (upper) bound.

    The max (min) of two lower (upper) bounds is one, so this keeps soundness and makes
    results with an exact zero operand exact (``[0, 0] * [-inf, inf] == [0, 0]``).
    NaN (empty) stays NaN: ``np.maximum`` propagates it.
    """
    np.maximum(out_lo, 0.0, out=out_lo, where=nonneg)
    np.minimum(out_hi, 0.0, out=out_hi, where=nonpos)


def _add_kernel(out_lo, out_hi, m, scr, a_lo, a_hi, b_lo, b_hi) -> None:
    c = scr[0]
    np.add(a_lo, b_lo, out=c[:m])
    np.add(a_hi, b_hi, out=c[m : 2 * m])
    _round_out(c, m, out_lo, out_hi, scr[1], exact_zero_lo=True)


def _sub_kernel(out_lo, out_hi, m, scr, a_lo, a_hi, b_lo, b_hi) -> None:
    c = scr[0]
    np.subtract(a_lo, b_hi, out=c[:m])
    np.subtract(a_hi, b_lo, out=c[m : 2 * m])
    _round_out(c, m, out_lo, out_hi, scr[1], exact_zero_lo=True)


def _mul_kernel(out_lo, out_hi, m, scr, a_lo, a_hi, b_lo, b_hi) -> None:
    c, p0, p1 = scr[0], scr[1][:m], scr[2][:m]
    lo, hi = c[:m], c[m : 2 * m]
    a_pos = np.minimum.reduce(a_lo, axis=None) >= 0  # False for NaN (empty)
    b_pos = np.minimum.reduce(b_lo, axis=None) >= 0
    if a_pos and b_pos:
        # both >= 0 throughout the block (the common case in the model): x*y is
        # increasing in both, so [a_lo*b_lo, a_hi*b_hi]; 0*inf (NaN) is caught below
        np.multiply(a_lo, b_lo, out=lo)
        np.multiply(a_hi, b_hi, out=hi)
    elif a_pos or b_pos:
        if not b_pos:
            a_lo, a_hi, b_lo, b_hi = b_lo, b_hi, a_lo, a_hi  # a*b == b*a
        # b >= 0 throughout the block (NaN compares False): for fixed x, x*y is
        # monotone in y, and the extremes over x sit at a_lo (minimum) and a_hi
        # (maximum) whatever the signs, so min = min(a_lo*b_lo, a_lo*b_hi) and
        # max = max(a_hi*b_lo, a_hi*b_hi): two min/max instead of six (a masked
        # selection of the factor would be cheaper in flops but is branchy and slow).
        # A 0*inf product (NaN) is caught below like in the general path.
        np.multiply(a_lo, b_lo, out=lo)
        np.multiply(a_lo, b_hi, out=p0)
        np.minimum(lo, p0, out=lo)
        np.multiply(a_hi, b_lo, out=hi)
        np.multiply(a_hi, b_hi, out=p0)
        np.maximum(hi, p0, out=hi)
    else:
        # the four bound products, each correctly rounded; min/max are exact
        np.multiply(a_lo, b_lo, out=lo)
        np.multiply(a_lo, b_hi, out=p0)
        np.maximum(lo, p0, out=hi)
        np.minimum(lo, p0, out=lo)
        np.multiply(a_hi, b_lo, out=p0)
        np.multiply(a_hi, b_hi, out=p1)
        np.minimum(lo, p0, out=lo)
        np.maximum(hi, p0, out=hi)
        np.minimum(lo, p1, out=lo)
        np.maximum(hi, p1, out=hi)
    # 0*inf or an empty operand (rare): exact case analysis. A NaN sum means a NaN
    # element; one check over the contiguous [lo | hi] buffer covers both halves.
    if np.isnan(np.add.reduce(c[: 2 * m])):
        lo[:], hi[:] = _mul_special(a_lo, a_hi, b_lo, b_hi, m)
    # -0 + 0 = +0 and x + 0 = x otherwise: a zero lower bound becomes +0, whose outward
    # step takes the special-value path below (where the exact signs are applied)
    np.add(lo, 0.0, out=lo)
    if _round_out(c, m, out_lo, out_hi, scr[1]):
        # a zero, an infinity or an empty in this block: use the exact signs of the
        # products (x*y >= 0 for all x in a, y in b iff both >= 0, both <= 0, or one is [0,0])
        a_zero = (a_lo == 0) & (a_hi == 0)
        b_zero = (b_lo == 0) & (b_hi == 0)
        nonneg = ((a_lo >= 0) & (b_lo >= 0)) | ((a_hi <= 0) & (b_hi <= 0)) | a_zero | b_zero
        nonpos = ((a_lo >= 0) & (b_hi <= 0)) | ((a_hi <= 0) & (b_lo >= 0)) | a_zero | b_zero
        _clamp_by_sign(out_lo, out_hi, np.broadcast_to(nonneg, (m,)), np.broadcast_to(nonpos, (m,)))


def _mul_special(a_lo, a_hi, b_lo, b_hi, m):
    """Rounded-to-nearest extreme products where some product is ``0 * inf`` or NaN.

    ``0 * inf`` products count as 0: IEEE 1788 multiplies sets of reals, and an
    infinite bound is not a member, so a factor 0 times any real of the other operand
    is 0 (``[0, 0] * [-inf, inf] == [0, 0]``). An empty operand gives empty.
    """
    shape = (m,) if isinstance(m, int) else m
    p = [np.broadcast_to(x * y, shape) for x, y in ((a_lo, b_lo), (a_lo, b_hi), (a_hi, b_lo), (a_hi, b_hi))]
    p = [np.where(np.isnan(q), 0.0, q) for q in p]
    lo, hi = _min4(p), _max4(p)
    empty = np.broadcast_to(np.isnan(a_lo) | np.isnan(b_lo), shape)
    return np.where(empty, np.nan, lo), np.where(empty, np.nan, hi)


def _div_kernel(out_lo, out_hi, m, scr, a_lo, a_hi, b_lo, b_hi) -> None:
    c, p0, p1 = scr[0], scr[1][:m], scr[2][:m]
    lo, hi = c[:m], c[m : 2 * m]
    b_pos = np.minimum.reduce(b_lo, axis=None) > 0  # False for NaN (empty)
    if b_pos and np.minimum.reduce(a_lo, axis=None) >= 0:
        # a >= 0, b > 0 throughout the block (the common case): x/y increases in x and
        # decreases in y, so [a_lo/b_hi, a_hi/b_lo]; no inf/inf (a_lo and b_lo are finite)
        np.divide(a_lo, b_hi, out=lo)
        np.divide(a_hi, b_lo, out=hi)
    elif b_pos:
        # b > 0 throughout the block (the common case; NaN of an empty b compares
        # False): x/y is increasing in x, and for fixed x monotone in y, so
        # lo = min(a_lo/b_lo, a_lo/b_hi) and hi = max(a_hi/b_lo, a_hi/b_hi): two min/max
        # instead of six. An inf/inf quotient (NaN) is caught below.
        np.divide(a_lo, b_lo, out=lo)
        np.divide(a_lo, b_hi, out=p0)
        np.minimum(lo, p0, out=lo)
        np.divide(a_hi, b_lo, out=hi)
        np.divide(a_hi, b_hi, out=p0)
        np.maximum(hi, p0, out=hi)
        if np.isnan(np.add.reduce(lo)) or np.isnan(np.add.reduce(hi)):  # inf/inf or empty a (rare)
            lo[:], hi[:] = _div_nonzero(a_lo, a_hi, b_lo, b_hi, m)
    else:
        # 0 in b or an empty b needs the IEEE 1788 case table: b_lo*b_hi > 0 for every
        # element only if no b contains 0 and none is empty (NaN compares False; an
        # underflowed product is a harmless false alarm).
        np.multiply(b_lo, b_hi, out=p0)
        if not (p0 > 0.0).all():
            out_lo[:], out_hi[:] = _div_general(a_lo, a_hi, b_lo, b_hi, m)
            return
        _div_four(a_lo, a_hi, b_lo, b_hi, m, lo, hi, p0, p1)
    np.add(lo, 0.0, out=lo)  # -0 -> +0, see _mul_kernel
    if _round_out(c, m, out_lo, out_hi, scr[1]):
        # exact signs of the quotients (0 is not in b here): x/y >= 0 iff a >= 0 and
        # b > 0, or a <= 0 and b < 0; this makes [0, 0] / b exactly [0, 0]
        nonneg = ((a_lo >= 0) & (b_lo > 0)) | ((a_hi <= 0) & (b_hi < 0))
        nonpos = ((a_lo >= 0) & (b_hi < 0)) | ((a_hi <= 0) & (b_lo > 0))
        _clamp_by_sign(out_lo, out_hi, np.broadcast_to(nonneg, (m,)), np.broadcast_to(nonpos, (m,)))


def _div_four(a_lo, a_hi, b_lo, b_hi, m, lo, hi, p0, p1) -> None:
    """Nearest-rounded extremes of the four bound quotients into ``lo``, ``hi`` (0 not in b)."""
    np.divide(a_lo, b_lo, out=lo)
    np.divide(a_lo, b_hi, out=p0)
    np.maximum(lo, p0, out=hi)
    np.minimum(lo, p0, out=lo)
    np.divide(a_hi, b_lo, out=p0)
    np.divide(a_hi, b_hi, out=p1)
    np.minimum(lo, p0, out=lo)
    np.maximum(hi, p0, out=hi)
    np.minimum(lo, p1, out=lo)
    np.maximum(hi, p1, out=hi)
    if np.isnan(np.add.reduce(lo)):  # inf/inf or an empty a (rare)
        lo[:], hi[:] = _div_nonzero(a_lo, a_hi, b_lo, b_hi, m)


def _div_nonzero(a_lo, a_hi, b_lo, b_hi, m):
    """Nearest-rounded extreme quotients for ``0 not in b``, ignoring NaN quotients.

    ``inf/inf`` quotients are ignored: when both a bound of ``a`` and of ``b`` are
    infinite, the quotients ``a_lo/b_hi`` or ``a_hi/b_lo`` already give the extremes
    (0 and +-inf). An empty ``a`` or ``b`` (all quotients NaN) stays NaN.
    """
    shape = (m,) if isinstance(m, int) else m
    q = [np.broadcast_to(x / y, shape) for x, y in ((a_lo, b_lo), (a_lo, b_hi), (a_hi, b_lo), (a_hi, b_hi))]
    lo = np.fmin(np.fmin(q[0], q[1]), np.fmin(q[2], q[3]))
    hi = np.fmax(np.fmax(q[0], q[1]), np.fmax(q[2], q[3]))
    return lo, hi


def _div_general(a_lo, a_hi, b_lo, b_hi, m):  # m: an int (block length) or a shape
    """Rounded bounds of ``a / b`` for any operands, following IEEE 1788 (hull form).

    For ``0 in b`` the table of IEEE 1788 (and Hickey et al. 2001) applies; every
    quotient that becomes a bound is rounded outward with ``nextafter``.
    """
    shape = (m,) if isinstance(m, int) else m
    a_lo, a_hi, b_lo, b_hi = (np.broadcast_to(x, shape) for x in (a_lo, a_hi, b_lo, b_hi))
    lo, hi = _div_nonzero(a_lo, a_hi, b_lo, b_hi, shape)
    lo, hi = _down(lo), _up(hi)
    z = (b_lo <= 0) & (b_hi >= 0)
    if z.any():
        b_zero = (b_lo == 0) & (b_hi == 0)
        neg_a = a_hi < 0
        pos_a = a_lo > 0
        b_left = (b_hi == 0) & (b_lo < 0)  # [c, 0]
        b_right = (b_lo == 0) & (b_hi > 0)  # [0, d]
        # default for 0 in b: [-inf, inf] (a contains 0, or 0 interior to b)
        new_lo = np.full(shape, -_INF)
        new_hi = np.full(shape, _INF)
        # a < 0: [c,0] -> [a_hi/c, inf];  [0,d] -> [-inf, a_hi/d]
        new_lo = np.where(neg_a & b_left, _down(a_hi / b_lo), new_lo)
        new_hi = np.where(neg_a & b_right, _up(a_hi / b_hi), new_hi)
        # a > 0: [c,0] -> [-inf, a_lo/c];  [0,d] -> [a_lo/d, inf]
        new_hi = np.where(pos_a & b_left, _up(a_lo / b_lo), new_hi)
        new_lo = np.where(pos_a & b_right, _down(a_lo / b_hi), new_lo)
        # a = [0, 0]: 0/y = 0 for every nonzero y in b (b != [0, 0])
        a_zero = (a_lo == 0) & (a_hi == 0)
        new_lo = np.where(a_zero, 0.0, new_lo)
        new_hi = np.where(a_zero, 0.0, new_hi)
        # b = [0, 0] has no nonzero member: empty; an empty a stays empty
        gone = b_zero | np.isnan(a_lo)
        new_lo = np.where(gone, np.nan, new_lo)
        new_hi = np.where(gone, np.nan, new_hi)
        lo = np.where(z, new_lo, lo)
        hi = np.where(z, new_hi, hi)
    # 0 not in b: exact signs of the quotients (see _div_kernel); [0, 0] / b == [0, 0]
    nonneg = ~z & (((a_lo >= 0) & (b_lo > 0)) | ((a_hi <= 0) & (b_hi < 0)))
    nonpos = ~z & (((a_lo >= 0) & (b_hi < 0)) | ((a_hi <= 0) & (b_lo > 0)))
    return np.where(nonneg, np.maximum(lo, 0.0), lo), np.where(nonpos, np.minimum(hi, 0.0), hi)


# Below this many elements the whole-array formulas (a few numpy calls, np.nextafter)
# are cheaper than the blockwise kernels (many small calls); both are sound and tested
# (tests force either path by setting this to -1 or a huge value).
_SMALL = 2048


def _may_be_nonneg(x: np.ndarray) -> bool:
    """False when a strided sample of a large ``x`` has an element < 0 (or NaN).

    A cheap pre-test for the positive shortcuts above ``_SMALL``: it only decides
    whether a shortcut is tried (the shortcut's own test reads every element), so
    results never depend on it; it saves the full reduction on arrays of mixed signs.
    """
    return x.size < 2**16 or np.minimum.reduce(x.flat[::1021]) >= 0


def _is_small(a: Interval, b: Interval | None = None) -> bool:
    return max(a._lo.size, 0 if b is None else b._lo.size) <= _SMALL


def add(a: Any, b: Any) -> Interval:
    """``a + b`` (IEEE 1788 ``add``)."""
    a, b = _operands(a, b)
    if _SMALL >= 0:  # (_SMALL < 0: tests force the blockwise kernels)
        fast = _add_pos(a, b)
        if fast is not None:
            return fast
    if _is_small(a, b):
        with np.errstate(over="ignore"):  # one context for the sums and the steps
            s, t = a._lo + b._lo, a._hi + b._hi
            return Interval._make(*_small_sum_bounds(s, t))
    if (
        _SMALL >= 0
        and _may_be_nonneg(a._lo)
        and _may_be_nonneg(b._lo)
        and np.minimum.reduce(a._lo, axis=None) > 0
        and np.minimum.reduce(b._lo, axis=None) > 0
    ):
        # Larger arrays of positive operands (NaN fails the tests): whole-array sums
        # and bit steps beat the blockwise kernel at every size and give its floats:
        # there every c of _round_out is > 0 (a sum of positive floats rounds to a
        # positive float, and t >= s), so it steps the patterns by -1 / +1, and only an
        # upper sum of +inf (kept as inf) differs from the plain step: that case runs
        # the kernel. (_SMALL < 0, set by tests to force the kernels, skips this.)
        with np.errstate(over="ignore"):
            s, t = a._lo + b._lo, a._hi + b._hi
            if np.maximum.reduce(t, axis=None) < _INF:
                return Interval._make(_pred_pos(s), _succ_pos(t))
    return Interval._make(*_blockwise(_add_kernel, 2, a._lo, a._hi, b._lo, b._hi))


def _small_sum_bounds(s: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward bounds of the rounded sums ``s`` (lower) and ``t`` (upper), whole-array.

    A sum rounds to 0 only when it is exactly 0 (see _round_out), so a zero bound of
    either side stays 0; otherwise one float outward (nextafter: the sum is correctly
    rounded). Caller ignores overflow.
    """
    if s.size and np.minimum.reduce(s, axis=None) > 0 and np.maximum.reduce(t, axis=None) < _INF:
        # Shortcut, same floats: every s > 0 and every t < inf (NaN fails both), and
        # t >= s > 0 (lo <= hi, and rounding is monotone): no bound is 0, so the
        # result is pred(s), succ(t), which for positive s (+inf included) and
        # positive finite t are the bit patterns -1 / +1 (see _pred_pos).
        return _pred_pos(s), _succ_pos(t)
    return np.where(s == 0, 0.0, _pred(s)), np.where(t == 0, 0.0, _succ(t))


def sub(a: Any, b: Any) -> Interval:
    """``a - b`` (IEEE 1788 ``sub``)."""
    a, b = _operands(a, b)
    if _SMALL >= 0:
        fast = _sub_pos(a, b)
        if fast is not None:
            return fast
    if _is_small(a, b):
        with np.errstate(over="ignore"):
            s, t = a._lo - b._hi, a._hi - b._lo  # t >= s as for sums
            return Interval._make(*_small_sum_bounds(s, t))
    return Interval._make(*_blockwise(_sub_kernel, 2, a._lo, a._hi, b._lo, b._hi))


def neg(a: Interval) -> Interval:
    """``-a`` (exact)."""
    return Interval._make(-a._hi, -a._lo)


def pos(a: Interval) -> Interval:
    return a.copy()


def _min4(p: Sequence[np.ndarray]) -> np.ndarray:
    return np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))


def _max4(p: Sequence[np.ndarray]) -> np.ndarray:
    return np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))


def mul(a: Any, b: Any) -> Interval:
    """``a * b`` (IEEE 1788 ``mul``): extremes of the four bound products, outward.

    Each exact bound product lies within one ulp of its rounded value and rounding to
    nearest is monotone, so stepping the smallest (largest) rounded product one float
    down (up) bounds the smallest (largest) exact product. ``0 * inf`` products are 0
    (see :func:`_mul_special`).
    """
    a, b = _operands(a, b)
    if _SMALL >= 0:
        fast = _mul_pos(a, b)
        if fast is not None:
            return fast
    small = _is_small(a, b)
    a_pos = b_pos = False  # a >= 0 (b >= 0) throughout; False for NaN (empty)
    if (small or _SMALL >= 0) and a._lo.size and b._lo.size:  # _SMALL < 0: tests force the kernel
        if small:
            a_pos = np.minimum.reduce(a._lo, axis=None) >= 0
            b_pos = np.minimum.reduce(b._lo, axis=None) >= 0
        elif _may_be_nonneg(a._lo) and _may_be_nonneg(b._lo):  # large: only both-positive is used
            a_pos = np.minimum.reduce(a._lo, axis=None) >= 0
            b_pos = a_pos and np.minimum.reduce(b._lo, axis=None) >= 0
    if a_pos and b_pos:
        # both >= 0 (no NaN: a NaN minimum compares False): [a_lo*b_lo, a_hi*b_hi],
        # the same bounds as the general formula below. A zero lower product stays 0
        # (x*y >= 0 here); the upper bound is exactly 0 only where an operand is [0, 0]
        # (a product that underflowed to 0 steps up to the smallest subnormal).
        # 0*inf (NaN) takes the general path.
        with np.errstate(over="ignore", invalid="ignore"):
            lo, hi = a._lo * b._lo, a._hi * b._hi
            if np.minimum.reduce(lo, axis=None) > 0 and np.maximum.reduce(hi, axis=None) < _INF:
                # Shortcut, same floats as the lines below: no NaN (both tests fail
                # for it), no zero lower product, and hi >= lo > 0 so no operand is
                # [0, 0]: the lines below give nextafter(lo, -inf), nextafter(hi, inf),
                # i.e. the bit patterns -1 / +1 (lo > 0, 0 < hi < inf: _pred_pos).
                # Also for arrays above _SMALL (faster than the kernel at every size):
                # _mul_kernel takes its both->=0 branch in every block, finds no NaN,
                # and _round_out sees every product > 0 and none inf: the same steps.
                return Interval._make(_pred_pos(lo), _succ_pos(hi))
            if small and not np.isnan(np.add.reduce(hi, axis=None) + np.add.reduce(lo, axis=None)):
                lo = np.where(lo == 0, 0.0, np.nextafter(lo, -_INF))
                hi = np.where((a._hi == 0) | (b._hi == 0), 0.0, np.nextafter(hi, _INF))
                return Interval._make(lo, hi)
    if not small:
        return Interval._make(*_blockwise(_mul_kernel, 3, a._lo, a._hi, b._lo, b._hi))
    if a_pos or b_pos:
        return _mul_one_nonneg(a, b, b_pos)
    with np.errstate(invalid="ignore", over="ignore", under="ignore"):
        p = (a._lo * b._lo, a._lo * b._hi, a._hi * b._lo, a._hi * b._hi)
        lo, hi = _min4(p), _max4(p)
        if np.isnan(lo).any():  # 0*inf or an empty operand
            lo, hi = _mul_special(a._lo, a._hi, b._lo, b._hi, np.shape(lo))
        z = (lo == 0) | (hi == 0)
        lo, hi = _pred(lo), _succ(hi)  # = _down, _up (overflow is ignored here)
    if z.any():  # exact signs of the products, see _mul_kernel
        a_zero = (a._lo == 0) & (a._hi == 0)
        b_zero = (b._lo == 0) & (b._hi == 0)
        nonneg = ((a._lo >= 0) & (b._lo >= 0)) | ((a._hi <= 0) & (b._hi <= 0)) | a_zero | b_zero
        nonpos = ((a._lo >= 0) & (b._hi <= 0)) | ((a._hi <= 0) & (b._lo >= 0)) | a_zero | b_zero
        lo = np.where(nonneg, np.maximum(lo, 0.0), lo)
        hi = np.where(nonpos, np.minimum(hi, 0.0), hi)
    return Interval._make(lo, hi)


def _mul_one_nonneg(a: Interval, b: Interval, b_pos: bool) -> Interval:
    """:func:`mul`'s general whole-array code when ``b >= 0`` (``b_pos``) or ``a >= 0``
    throughout, with the same floats in fewer operations.

    Let ``y`` be the operand that is >= 0 and ``x`` the other (``x*y == y*x`` exactly,
    and the sign masks of the general code are symmetric in ``a``, ``b``). For fixed
    ``v >= 0``, ``fl(u*v)`` is nondecreasing in ``u`` (rounding is monotone), so of
    the four bound products the smallest is ``min(x_lo*y_lo, x_lo*y_hi)`` and the
    largest ``max(x_hi*y_lo, x_hi*y_hi)`` (as in _mul_kernel): the same values as
    _min4/_max4 (a zero may come out with the other sign, but ``==`` ignores the sign
    and nextafter steps -0 and +0 to the same float, so the results do not differ).
    Every product is among these four, so "some product is NaN" is "lo or hi is NaN",
    which runs the same special case. With ``y_lo >= 0`` (and ``y_lo <= y_hi``) the
    general sign masks reduce to ``nonneg = x_lo >= 0 or y == [0, 0]`` and ``nonpos =
    x_hi <= 0 or y == [0, 0]``, and ``y == [0, 0]`` is ``y_hi == 0``; where ``x`` is
    empty the bounds are NaN, which the clamps keep whatever the masks say.
    """
    x, y = (a, b) if b_pos else (b, a)
    with np.errstate(invalid="ignore", over="ignore", under="ignore"):
        lo = np.minimum(x._lo * y._lo, x._lo * y._hi)
        hi = np.maximum(x._hi * y._lo, x._hi * y._hi)
        if np.isnan(lo).any() or np.isnan(hi).any():  # 0*inf or an empty operand
            lo, hi = _mul_special(a._lo, a._hi, b._lo, b._hi, np.shape(lo))
        z = (lo == 0) | (hi == 0)
        lo, hi = _pred(lo), _succ(hi)  # = _down, _up (overflow is ignored here)
    if z.any():  # exact signs of the products, see mul
        y_zero = y._hi == 0
        lo = np.where((x._lo >= 0) | y_zero, np.maximum(lo, 0.0), lo)
        hi = np.where((x._hi <= 0) | y_zero, np.minimum(hi, 0.0), hi)
    return Interval._make(lo, hi)


def div(a: Any, b: Any) -> Interval:
    """``a / b`` (IEEE 1788 ``div``); the hull of the result when ``0 in b``.

    ``b == [0, 0]`` gives the empty interval; ``[0, 0] / b`` is ``[0, 0]`` otherwise.
    """
    a, b = _operands(a, b)
    if _SMALL >= 0:
        fast = _div_pos(a, b)
        if fast is not None:
            return fast
    small = _is_small(a, b)
    # _SMALL < 0: tests force the blockwise kernel
    if small or (_SMALL >= 0 and _may_be_nonneg(a._lo) and _may_be_nonneg(b._lo)):
        with np.errstate(all="ignore"):
            # (x > 0).all() as a reduction (initial: True for no elements; NaN fails)
            if np.minimum.reduce(a._lo, axis=None, initial=_INF) >= 0 and (
                np.minimum.reduce(b._lo, axis=None, initial=_INF) > 0
            ):
                # a >= 0, b > 0 (the common case, see _div_kernel): [a_lo/b_hi, a_hi/b_lo],
                # and quotients of non-negative numbers are >= 0
                # (0 / y = 0 exactly: a zero upper bound of a stays 0)
                q_lo, q_hi = a._lo / b._hi, a._hi / b._lo
                if np.minimum.reduce(q_lo, axis=None, initial=_INF) > 0 and (
                    np.maximum.reduce(q_hi, axis=None, initial=0.0) < _INF
                ):
                    # Shortcut, same floats as the two lines below: q_hi >= q_lo > 0
                    # (so a_hi != 0, and the clamp at 0 changes nothing) and q_hi < inf:
                    # nextafter outward is the bit pattern -1 / +1 (_pred_pos). Also
                    # for arrays above _SMALL (faster than the kernel at every size):
                    # _div_kernel takes its a >= 0, b > 0 branch in every block and
                    # _round_out sees every quotient > 0 and none inf: the same steps.
                    return Interval._make(_pred_pos(q_lo), _succ_pos(q_hi))
                if small:
                    hi = np.where(a._hi == 0, 0.0, _succ(q_hi))  # _succ = _up: all ignored here
                    return Interval._make(np.maximum(_pred(q_lo), 0.0), hi)
            if small:
                shape = np.broadcast_shapes(a.shape, b.shape)
                return Interval._make(*_div_general(a._lo, a._hi, b._lo, b._hi, shape))
    return Interval._make(*_blockwise(_div_kernel, 3, a._lo, a._hi, b._lo, b._hi))


def extended_div(a: Any, b: Any) -> tuple[Interval, Interval]:
    """``a / b`` as two pieces whose union is the exact set (IEEE 1788 ``mulRevToPair``).

    Where the result is one interval, the second piece is empty. Where ``0`` is
    interior to ``b`` and ``0 not in a``, the pieces are ``[-inf, x]`` and ``[y, inf]``.
    """
    a, b = _operands(a, b)
    first = div(a, b)
    shape = first.shape
    second = Interval.empty(shape)
    a_lo, a_hi = np.broadcast_to(a._lo, shape), np.broadcast_to(a._hi, shape)
    b_lo, b_hi = np.broadcast_to(b._lo, shape), np.broadcast_to(b._hi, shape)
    split = (b_lo < 0) & (b_hi > 0) & ((a_hi < 0) | (a_lo > 0))
    if split.any():
        with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
            # a < 0: (-inf, a_hi/b_hi] u [a_hi/b_lo, inf);  a > 0: (-inf, a_lo/b_lo] u [a_lo/b_hi, inf)
            x = np.where(a_hi < 0, _up(a_hi / b_hi), _up(a_lo / b_lo))
            y = np.where(a_hi < 0, _down(a_hi / b_lo), _down(a_lo / b_hi))
        flo, fhi = first._lo.copy(), first._hi.copy()
        flo[split], fhi[split] = -_INF, x[split]
        slo, shi = second._lo.copy(), second._hi.copy()
        slo[split], shi[split] = y[split], _INF
        first, second = Interval._make(flo, fhi), Interval._make(slo, shi)
    return first, second


def recip(a: Any) -> Interval:
    """``1 / a`` (IEEE 1788 ``recip``)."""
    return div(1.0, a)


_STACK_BLOCK = 4096  # elements per block: 64 KiB temporaries (below malloc's mmap threshold)


def _stacked_fast(a: Interval, fn: Callable[[np.ndarray], np.ndarray | None]) -> Interval | None:
    """``fn`` on the bounds stacked as ``x = [a._lo, a._hi]`` (shape ``(2, m)``), or None.

    The positive fast paths below (:func:`_pow_pos_fast`, :func:`sqrt`) compute row 0
    (lower bounds) and row 1 (upper bounds) with one numpy call per step. ``fn`` returns
    the stacked result, or None when its range test fails (then the caller runs its
    general code, so None from any block declines the whole array). Above ``_STACK_BLOCK``
    elements it runs over blocks of ``_STACK_BLOCK`` so temporaries stay in cache; ``fn`` is
    elementwise, so blocking changes speed, never results. ``_SMALL < 0`` (tests forcing
    the blockwise kernels) declines.
    """
    lo, hi = a._lo, a._hi
    if _SMALL < 0 or lo.shape != hi.shape or not lo.size:
        return None
    with _quiet():  # = np.errstate(all="ignore"): nothing is reported
        if lo.size <= _STACK_BLOCK:
            x = a._b  # the bounds already stacked (fn only reads x)
            if x is None:
                x = np.empty((2, *lo.shape))
                x[0], x[1] = lo, hi
            r = fn(x)
            return None if r is None else Interval._from_stack(r)  # r: fn's fresh array
        size = lo.size
        flo, fhi = lo.ravel(), hi.ravel()
        out = np.empty((2, size))
        x = np.empty((2, _STACK_BLOCK))
        for s in range(0, size, _STACK_BLOCK):
            e = min(s + _STACK_BLOCK, size)
            xb = x[:, : e - s]
            xb[0], xb[1] = flo[s:e], fhi[s:e]
            r = fn(xb)
            if r is None:
                return None
            out[:, s:e] = r
    return Interval._make(out[0].reshape(lo.shape), out[1].reshape(lo.shape))


def _pow_pos_fast(a: Interval, n: int) -> Interval | None:
    """``pown(a, n)`` for ``n >= 2`` when every bound lies in ``[2**-(900//n), 2**(990//n)]``.

    None when it does not (or for shapes the shortcut does not handle); then the general
    code runs. Same floats as the general code: there ``a > 0``, so ``mig = a._lo``
    and ``mag = a._hi`` (even ``n``) and both odd-``n`` sides are ``_pow_nonneg_side``
    of ``a._lo`` (lower) and ``a._hi`` (upper), which is square-and-multiply with the
    one-sided bounds of :func:`_product_bounds` at each step (its zero and clamp steps
    change nothing for positive values). Row 0 of the stacked bounds carries the lower
    chain, row 1 the upper chain, in the same order of steps (the bits of ``n`` from the
    top, as the recursion unrolls). Every step meets :func:`_dekker_sides`'s range: the
    exact powers ``x**k`` (``k <= n``) lie in ``[2**-900, 2**990]``, and each of the
    fewer than ``2 log2(n) + 2`` roundings moves a bound by a factor within ``1 +- 2**-51``,
    so every bound and product stays in ``[2**-902, 2**992]``, inside the safe range
    ``[2**-960, 2**1020]`` with factors ``<= 2**995``. (The blockwise product kernel
    used for large arrays gives the same floats as the plain formula, see _prod_kernel.)
    """
    e_lo, e_hi = 2.0 ** -(900 // n), 2.0 ** (990 // n)

    def chain(x: np.ndarray) -> np.ndarray | None:
        if not (np.minimum.reduce(x, axis=None) >= e_lo and np.maximum.reduce(x, axis=None) <= e_hi):
            return None  # (NaN, i.e. empty, fails)
        r = x
        for bit in bin(n)[3:]:
            r = _dekker_sides(r, r)
            if bit == "1":
                r = _dekker_sides(r, x)
        return r

    return _stacked_fast(a, chain)  # errstate as the general code: nothing is reported


def sqr(a: Any) -> Interval:
    """``a**2`` with the dependency handled (``sqr([-1, 2]) == [0, 4]``), tight."""
    a = _as_interval(a)
    fast = _pow_pos_fast(a, 2)
    if fast is not None:
        return fast
    mig, mag = _mig_mag(a)
    lo = np.maximum(_square_bounds(mig)[0], 0.0)  # a square is >= 0 (NaN of empty stays)
    hi = _square_bounds(mag)[1]
    return Interval._make(lo, hi)


def _mig_mag(a: Interval) -> tuple[np.ndarray, np.ndarray]:
    abs_lo, abs_hi = np.abs(a._lo), np.abs(a._hi)
    mig = np.where((a._lo <= 0) & (a._hi >= 0), 0.0, np.minimum(abs_lo, abs_hi))
    mig = np.where(np.isnan(a._lo), np.nan, mig)
    return mig, np.maximum(abs_lo, abs_hi)


def pown(a: Any, n: Any) -> Interval:
    """``a**n`` for an integer ``n`` (IEEE 1788 ``pown``); ``a**0 == [1, 1]``."""
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral):
        if isinstance(n, float) and n.is_integer():
            n = int(n)
        else:
            raise TypeError(f"interval power needs an integer exponent, got {n!r}; use sqrt/exp/log for real exponents")
    n = int(n)
    a = _as_interval(a)
    if n == 0:
        one = np.ones(a.shape)
        return Interval._make(np.where(np.isnan(a._lo), np.nan, one), np.where(np.isnan(a._lo), np.nan, one))
    if n < 0:
        return recip(pown(a, -n))
    if n == 2:
        return sqr(a)
    if n > 2:
        fast = _pow_pos_fast(a, n)
        if fast is not None:
            return fast
    if n % 2 == 0:
        mig, mag = _mig_mag(a)
        return Interval._make(_pow_nonneg_side(mig, n, False), _pow_nonneg_side(mag, n, True))
    # odd n: increasing on the reals; x**n = sign(x) * |x|**n, so a lower bound of x**n
    # is a lower bound of |x|**n for x >= 0 and minus an upper bound of it for x < 0
    # (likewise for the upper bound). Only the sides that some element needs are
    # computed; NaN (empty) elements fail both "all" tests and get both sides (NaN).
    return Interval._make(_odd_pow_bound(a._lo, n, False), _odd_pow_bound(a._hi, n, True))


def _odd_pow_bound(x: np.ndarray, n: int, upper: bool) -> np.ndarray:
    """A lower (upper) bound of ``x**n`` for odd ``n >= 3``, elementwise (see :func:`pown`)."""
    if (x >= 0).all():
        return _pow_nonneg_side(x, n, upper)
    if (x < 0).all():
        return -_pow_nonneg_side(-x, n, not upper)
    ax = np.abs(x)
    return np.where(x < 0, -_pow_nonneg_side(ax, n, not upper), _pow_nonneg_side(ax, n, upper))


def _sqrt_kernel(out_lo, out_hi, m, scr, a_lo, a_hi) -> None:
    x, r, sq, t, u = (scr[k][: 2 * m] for k in range(5))
    np.maximum(a_lo, 0.0, out=x[:m])  # NaN (empty) propagates
    np.maximum(a_hi, 0.0, out=x[m:])
    np.sqrt(x, out=r)  # correctly rounded (IEEE 754)
    _round_out(r, m, out_lo, out_hi, t)  # sound: one float outward
    # Tighten with the side of the error, e = r*r - fl(r*r) (Dekker's error-free
    # product, exact for 2**-480 <= r <= 2**510, see _SAFE_LO). r**2 = fl(r*r) + e and
    # x is a float, so r <= sqrt(x) holds when fl(r*r) < x (rounding is monotone), or
    # fl(r*r) == x and e <= 0; then r itself is a lower bound. Symmetrically for the
    # upper bound. Perfect squares (e == 0, fl(r*r) == x) give exact roots.
    np.multiply(r, r, out=sq)
    np.multiply(r, _SPLITTER, out=t)  # split r = rh + rl (Veltkamp)
    np.subtract(t, r, out=u)
    np.subtract(t, u, out=t)  # t = rh
    np.subtract(r, t, out=u)  # u = rl
    err = scr[5][: 2 * m]
    np.multiply(t, t, out=err)
    np.subtract(err, sq, out=err)
    np.multiply(t, u, out=t)
    np.add(t, t, out=t)
    np.add(err, t, out=err)
    np.multiply(u, u, out=u)
    np.add(err, u, out=err)  # e = ((rh*rh - p) + 2*rh*rl) + rl*rl
    safe = (r >= _SAFE_LO) & (r <= _SAFE_HI)
    tie = (sq == x) & safe
    np.copyto(out_lo, r[:m], where=(sq[:m] < x[:m]) | (tie[:m] & (err[:m] <= 0)))
    np.copyto(out_hi, r[m:], where=(sq[m:] > x[m:]) | (tie[m:] & (err[m:] >= 0)))
    # domain: lo <= 0 gives lower bound 0 (sqrt(0) = 0); hi < 0 or NaN: empty
    if not np.minimum.reduce(a_lo, axis=None) > 0:
        np.copyto(out_lo, 0.0, where=np.broadcast_to(a_lo <= 0, (m,)))
        empty = np.broadcast_to(~(a_hi >= 0), (m,))
        np.copyto(out_lo, np.nan, where=empty)
        np.copyto(out_hi, np.nan, where=empty)


def sqrt(a: Any) -> Interval:
    """Square root on the domain ``[0, inf]`` (IEEE 1788 ``sqrt``); empty for ``a < 0``.

    numpy's sqrt is correctly rounded, so one float outward is a bound; the bound is
    tightened to the rounded root itself where squaring it shows which side of the
    exact root it lies on, and perfect squares give exact roots (see
    :func:`_sqrt_kernel` for why each step is sound).
    """
    a = _as_interval(a)
    fast = _stacked_fast(a, _sqrt_pos)
    if fast is not None:
        return fast
    if not _is_small(a):
        return Interval._make(*_blockwise(_sqrt_kernel, 6, a._lo, a._hi))
    with np.errstate(invalid="ignore"):
        r_lo = np.sqrt(np.maximum(a._lo, 0.0))
        r_hi = np.sqrt(np.maximum(a._hi, 0.0))
    # r is a lower (upper) bound when r*r <= x (>= x) for certain (Dekker, exact bounds)
    lo = np.where(_square_bounds(r_lo)[1] <= a._lo, r_lo, np.maximum(_down(r_lo), 0.0))
    hi = np.where(_square_bounds(r_hi)[0] >= a._hi, r_hi, _up(r_hi))
    lo = np.where(a._lo <= 0, 0.0, lo)
    empty = ~(a._hi >= 0)  # also true for NaN (empty input)
    return Interval._make(np.where(empty, np.nan, lo), np.where(empty, np.nan, hi))


def _sqrt_pos(x: np.ndarray) -> np.ndarray | None:
    """:func:`sqrt` of the stacked bounds ``x`` (see :func:`_stacked_fast`) when every
    root is in ``[2**-480, 2**510]``, else None.

    The same floats as the whole-array code of :func:`sqrt`: every root in that range
    (NaN fails the test) means both bounds are > 0 (the max with 0 and the domain cases
    change nothing), and r*r meets :func:`_dekker_sides`'s range, so the bounds of the
    square are those of _square_bounds. Row 0: r_lo stays where the upper bound of its
    square is <= a._lo, else pred(r_lo); row 1: r_hi stays where the lower bound of its
    square is >= a._hi, else succ(r_hi); pred/succ of these positive normal floats are
    the patterns -1 / +1. It also gives the blockwise kernel's floats for large arrays:
    in this range _sqrt_kernel keeps r_lo iff fl(r*r) < x or (== x and e <= 0), which
    is the test here (x is a float: succ(p) <= x iff p < x), and its error term
    ((rh*rh - p) + 2*rh*rl) + rl*rl passes through the same exact partial sums as
    _dekker's, so it has the same sign; likewise r_hi.
    """
    r = np.sqrt(x)  # correctly rounded: the r_lo, r_hi of sqrt
    if not (np.minimum.reduce(r, axis=None) >= _SAFE_LO and np.maximum.reduce(r, axis=None) <= _SAFE_HI):
        return None
    sq, err = _dekker(r, r)
    si = sq.view(_I64)
    si[0] += err[0] > 0  # row 0: the upper bound of r_lo**2
    si[1] -= err[1] < 0  # row 1: the lower bound of r_hi**2
    ri = r.view(_I64)
    ri[0] -= ~(sq[0] <= x[0])
    ri[1] += ~(sq[1] >= x[1])
    return r


# The float just above ln(MAX) = 709.782712893383996843...: exp of any x >= it exceeds


def fabs(a: Any) -> Interval:
    """``|a|`` (exact)."""
    a = _as_interval(a)
    mig, mag = _mig_mag(a)
    return Interval._make(mig, np.where(np.isnan(a._lo), np.nan, mag))


def minimum(a: Any, b: Any) -> Interval:
    """Elementwise ``min`` (IEEE 1788 ``min``, exact)."""
    a, b = _operands(a, b)
    return Interval._make(np.minimum(a._lo, b._lo), np.minimum(a._hi, b._hi))


def maximum(a: Any, b: Any) -> Interval:
    """Elementwise ``max`` (IEEE 1788 ``max``, exact)."""
    a, b = _operands(a, b)
    return Interval._make(np.maximum(a._lo, b._lo), np.maximum(a._hi, b._hi))
