"""The positive fast paths over stacked bounds (``Interval._b``) give the general code's floats.

``arithmetic._add_pos``, ``_sub_pos``, ``_mul_pos`` and ``_div_pos`` compute both bounds in
one ``(2, ...)`` array and test their range in one reduction
(``rounding._step_out_positive``); each is claimed to be bit for bit the result of the
general code it bypasses, which these tests run by disabling the fast paths. Inputs mix
every kind of bound (zeros of both signs, subnormals, huge values, infinities, empties,
mixed signs), stacked or not, scalar or array; results must also enclose the exact values
at the corners (exact rational arithmetic with ``fractions``).
"""

from __future__ import annotations

import copy
import pickle
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustpiezo.intervals import Interval, arithmetic
from robustpiezo.intervals.rounding import _step_out_positive

_FAST = ("_add_pos", "_sub_pos", "_mul_pos", "_div_pos")
_TINY = float(np.finfo(np.float64).smallest_subnormal)
_MAX = float(np.finfo(np.float64).max)
_EDGES = [0.0, -0.0, _TINY, 2 * _TINY, 2.0**-1022, 1e-300, 1e-160, 0.5, 1.0, 3.0, 1e160, 1e300, _MAX, np.inf]

OPS = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
}


def _same(x: Interval, y: Interval) -> bool:
    return (
        x.shape == y.shape
        and np.array_equal(x._lo, y._lo, equal_nan=True)
        and np.array_equal(x._hi, y._hi, equal_nan=True)
        and np.array_equal(np.signbit(x._lo), np.signbit(y._lo))
        and np.array_equal(np.signbit(x._hi), np.signbit(y._hi))
    )


def _general(fn):
    """``fn()`` with every stacked fast path declining (the general code alone)."""
    saved = {name: getattr(arithmetic, name) for name in _FAST}
    try:
        for name in _FAST:
            setattr(arithmetic, name, lambda a, b: None)
        return fn()
    finally:
        for name, f in saved.items():
            setattr(arithmetic, name, f)


def _stacked(lo, hi) -> Interval:
    return Interval._from_stack(np.stack([np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)]))


def _interval_of(lo: np.ndarray, hi: np.ndarray, stacked: bool) -> Interval:
    return _stacked(lo, hi) if stacked else Interval._make(lo.copy(), hi.copy())


_bound = st.one_of(
    st.sampled_from(_EDGES + [-x for x in _EDGES]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(min_value=0.5, max_value=8.0),
)


@st.composite
def _operand(draw, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``n`` intervals (``n == 0``: a scalar), some empty (NaN)."""
    size = max(n, 1)
    pairs = [sorted((draw(_bound), draw(_bound))) for _ in range(size)]
    lo = np.array([p[0] for p in pairs])
    hi = np.array([p[1] for p in pairs])
    bad = (lo == np.inf) | (hi == -np.inf)
    lo[bad], hi[bad] = 1.0, 2.0
    empty = np.array([draw(st.booleans()) and draw(st.booleans()) and draw(st.booleans()) for _ in range(size)])
    lo[empty] = hi[empty] = np.nan
    if n == 0:
        return lo.reshape(()), hi.reshape(())
    return lo, hi


@settings(max_examples=300, deadline=None)
@given(
    op=st.sampled_from(sorted(OPS)),
    na=st.sampled_from([0, 1, 5]),
    nb=st.sampled_from([0, 5]),
    stacked=st.tuples(st.booleans(), st.booleans()),
    data=st.data(),
)
def test_fast_paths_match_general_code(op, na, nb, stacked, data) -> None:
    if na and nb and na != nb:
        nb = na
    alo, ahi = data.draw(_operand(na))
    blo, bhi = data.draw(_operand(nb))
    a, b = _interval_of(alo, ahi, stacked[0]), _interval_of(blo, bhi, stacked[1])
    f = OPS[op]
    fast = f(a, b)
    general = _general(lambda: f(_interval_of(alo, ahi, False), _interval_of(blo, bhi, False)))
    assert _same(fast, general)


@settings(max_examples=300, deadline=None)
@given(
    op=st.sampled_from(sorted(OPS)),
    a=st.tuples(_bound, _bound).map(sorted),
    b=st.tuples(_bound, _bound).map(sorted),
    stacked=st.booleans(),
)
def test_fast_paths_enclose_exact_corner_values(op, a, b, stacked) -> None:
    """Every exact value at the corners lies in the result (finite operands)."""
    if not all(np.isfinite(v) for v in (*a, *b)):
        return
    x = _interval_of(np.array(a[0]), np.array(a[1]), stacked)
    y = _interval_of(np.array(b[0]), np.array(b[1]), stacked)
    r = OPS[op](x, y)
    exact = {
        "add": lambda u, v: u + v,
        "sub": lambda u, v: u - v,
        "mul": lambda u, v: u * v,
        "div": lambda u, v: u / v,
    }[op]
    for u in a:
        for v in b:
            if op == "div" and v == 0:
                continue
            e = exact(Fraction(u), Fraction(v))
            lo, hi = float(r._lo), float(r._hi)
            assert lo == -np.inf or Fraction(lo) <= e, (op, a, b, r)
            assert hi == np.inf or e <= Fraction(hi), (op, a, b, r)


def test_fast_paths_taken_on_positive_operands() -> None:
    """Positive operands come back stacked (the fast path ran), and the bounds enclose."""
    rng = np.random.default_rng(7)
    lo = rng.uniform(1, 2, 50) * 10.0 ** rng.integers(-100, 100, 50)
    a = Interval(lo, lo * 1.5)
    for f in OPS.values():
        r = f(a, a * 0.25)  # a - a/4 > 0 (a_lo > 1.5 a_lo / 4): positive differences too
        assert r._b is not None
        assert (r._lo <= r._hi).all()


@pytest.mark.parametrize("v", _EDGES + [-x for x in _EDGES] + [np.nan])
def test_step_out_positive_is_nextafter_on_its_range(v: float) -> None:
    """Row 0 (lower) accepted on ``(0, +inf]``, row 1 (upper) on ``[+0, MAX]``: there the
    step is ``np.nextafter`` outward; anything else is refused."""
    for row in (0, 1):
        c = np.array([[3.0], [4.0]])
        c[row, 0] = v
        ok = _step_out_positive(c)
        want = (0 < v <= np.inf) if row == 0 else (0 <= v <= _MAX and not np.signbit(v))
        assert ok == bool(want)
        if ok:
            with np.errstate(over="ignore"):  # nextafter(MAX, inf) = inf "overflows": intended
                ref = np.nextafter(np.array([[3.0 if row else v], [v if row else 4.0]]), [[-np.inf], [np.inf]])
            assert np.array_equal(c, ref)


def test_step_out_positive_refuses_every_nan_pattern() -> None:
    """NaNs of any payload and sign (including the all-ones pattern) are refused."""
    patterns = [0x7FF0000000000001, 0x7FF8000000000000, 0x7FFFFFFFFFFFFFFF, 0xFFF8000000000000, 0xFFFFFFFFFFFFFFFF]
    for p in patterns:
        for row in (0, 1):
            c = np.array([[3.0], [4.0]])
            c.view(np.uint64)[row, 0] = p
            assert not _step_out_positive(c)


def test_stacked_bounds_are_views_and_stay_in_step() -> None:
    r = Interval([1.0, 2.0], [3.0, 4.0]) * 2.0
    assert r._b is not None and r._lo.base is r._b and r._hi.base is r._b
    r[0] = Interval(-5.0, 7.0)  # item assignment writes through to the stacked rows
    assert r._b[0, 0] == -5.0 and r._b[1, 0] == 7.0
    assert _same(r * Interval(1.0, 1.0), Interval._make(r._lo.copy(), r._hi.copy()) * Interval(1.0, 1.0))


@pytest.mark.parametrize("clone", [lambda x: pickle.loads(pickle.dumps(x)), copy.deepcopy, copy.copy])
def test_pickled_and_copied_intervals_hold_their_bounds(clone) -> None:
    r = Interval([1.0, 2.0], [3.0, 4.0]) * 2.0
    c = clone(r)
    assert _same(c, r)
    if c._b is not None:  # a shallow copy shares the storage: then it must be the same
        assert c._lo.base is c._b
    c[0] = Interval(-1.0, 1.0)
    assert c._lo[0] == -1.0
    assert _same(c + 0.0, Interval._make(c._lo.copy(), c._hi.copy()) + 0.0)


_SPECIAL = [0.0, -0.0, _TINY, -_TINY, 2.0**-1022, -(2.0**-1022), 1.0, -1.0, _MAX, -_MAX, np.inf, -np.inf]


@settings(max_examples=200, deadline=None)
@given(
    values=st.lists(st.one_of(st.floats(), st.sampled_from(_SPECIAL)), min_size=64, max_size=200),
    direction=st.sampled_from([-1, 1]),
    nan=st.booleans(),
)
def test_next_float_is_nextafter_bit_for_bit(values, direction, nan) -> None:
    """The bit-pattern step of ``_down``/``_up``/``_pred``/``_succ`` on arrays (zeros of
    both signs, subnormals, +-MAX, infinities, NaN) is ``np.nextafter`` exactly."""
    from robustpiezo.intervals.rounding import _down, _next_float, _pred, _succ, _up

    x = np.array(values, dtype=np.float64)
    if not nan:
        x = x[~np.isnan(x)]
        if x.size < 64:
            x = np.resize(np.array(_SPECIAL), 64)
    with np.errstate(over="ignore"):
        ref = np.nextafter(x, direction * np.inf)
    for got in (_next_float(x, direction), (_down if direction < 0 else _up)(x)):
        if np.isnan(x).any():
            assert np.array_equal(got, ref, equal_nan=True)
        else:
            assert np.array_equal(got.view(np.int64), ref.view(np.int64))
    with np.errstate(over="ignore"):
        got = (_pred if direction < 0 else _succ)(x.reshape(-1, 1)[::2])
    assert np.array_equal(got, ref.reshape(-1, 1)[::2], equal_nan=True)
