"""Forward-mode automatic differentiation over any number kind.

A :class:`Dual` carries a ``value`` and a gradient: the value is a float, a numpy array
or a kernel :class:`~robustpiezo.intervals.Interval` of some batch shape ``S``; the
gradient is of the same kind with shape ``S + (n,)``, ``n`` the number of independent
variables. The operators ``+ - * /``, integer ``**`` and the math layer's
``sqrt/exp/log/abs/sin/cos/atan/atan2`` propagate both by the chain rule, so the physics code written once
(:mod:`robustpiezo.model`) runs on duals unchanged.

Sparse columns
--------------
The gradient is stored column-sparse: ``cols`` is a sorted tuple of variable indices and
``part`` holds the partial derivatives for those variables only (shape ``S + (len(cols),)``);
every column *not* in ``cols`` is an implicit exact zero. ``grad`` gives the dense
``S + (n,)`` array (zeros scattered in) for the rare code that needs it, and
``Dual(value, grad)`` takes a dense gradient (all ``n`` columns kept). A seed has the one
column of its variable; a constant operand keeps the other operand's columns; two duals
give the union of theirs. Where the two column sets differ, both operands are first
scattered into the union (exact zeros in the added columns) and the rule is then applied
to the union only, with the operations and operand order of the dense code: so every
kept column gets the floats the dense gradient would have there (up to the sign of a zero
bound), and a column no
operation ever touched costs nothing (intermediates of the model depend on few of the
variables, and exact zeros would also force the kernel's slow special-value rounding).

Soundness (Interval-valued duals)
---------------------------------
Each rule computes the gradient of a result from the values and gradients of the
operands with the *same formula* as the real chain rule, evaluated in interval
arithmetic. By induction over the expression: if, for every point ``x`` of the box,
the operands' true values and true gradients lie in their enclosures, then the result's
true value and true gradient (the real formula applied to those true numbers) lie in
the interval evaluation of that formula (inclusion property of the kernel). The seeds
satisfy the hypothesis (the variable's box and the exact unit vector). So
``value_and_gradient`` returns enclosures of ``f`` and of every ``df/dx_i`` over the
whole box: the interval-Taylor ("gradient enclosure") used by :mod:`robustpiezo.bounds`
for monotonicity tests and mean-value forms. Where a function is not differentiable
(``abs`` at 0) the rule gives the hull of the one-sided derivatives, which is a
valid Lipschitz / Clarke generalized-gradient enclosure, enough for the mean-value form;
``sqrt`` at 0 gives an unbounded derivative enclosure (never a wrong finite one).

The implicit zeros are part of the same induction: a column ``j`` is outside ``cols``
only if no seed of variable ``j`` entered the expression (seeds carry their own column,
constants carry none, and every rule keeps the union of its operands' columns), so the
intermediate is a function of the other variables alone and its partial derivative in
``x_j`` is exactly 0 at every point: the degenerate enclosure ``[0, 0]``. The kept
columns are computed as above with the missing operand columns as exact zeros, which is
the dense computation, so the argument holds for them unchanged. (A dense gradient could
lose a structurally zero column's exactness: ``[0, 0]`` times an empty value is empty;
the sparse column stays the exact ``[0, 0]``, a subset and still true.)

Constants
---------
``numeric.constant("pi", x)`` with ``x`` a dual asks the dual kind for a constant: an
Interval-valued dual returns a guaranteed two-float enclosure (an ``Interval``, not a
dual: a constant has zero gradient), a float-valued dual the nearest float. This is why
there are two concrete classes, :class:`IntervalDual` and :class:`FloatDual`;
``Dual(value, grad)`` picks the right one.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from . import numeric
from .intervals import Interval

__all__ = ["Dual", "FloatDual", "IntervalDual", "is_dual", "mean_value_form", "seed", "value_and_gradient"]


def _expand(v: Any, part: Any = None) -> Any:
    """``v`` with a trailing axis of length 1, to broadcast against a gradient; a scalar
    ``v`` (0-d: a constant) as it is, which broadcasts against any gradient block; an
    interval ``v`` of the batch shape of the interval block ``part`` of ``k > 1``
    columns, repeated into ``part``'s shape. The same floats every way (the kernel's
    operations are elementwise: an operand broadcast or repeated is the same value at
    every element), but operands of one shape, or a scalar, keep the kernel's fast paths,
    which a ``(1,)`` or ``(n, 1)`` operand against an ``(n, k)`` block misses (and numpy
    broadcasts against a short last axis slowly)."""
    if isinstance(v, Interval):
        if v.lo.ndim == 0:
            return v
        if isinstance(part, Interval) and part.lo.shape[:-1] == v.lo.shape and part.lo.shape[-1] > 1:
            lo, hi = np.empty(part.lo.shape), np.empty(part.lo.shape)
            for c in range(part.lo.shape[-1]):
                lo[..., c] = v.lo
                hi[..., c] = v.hi
            return Interval._make(lo, hi)
        return Interval._make(v.lo[..., None], v.hi[..., None])
    a = np.asarray(v, dtype=np.float64)
    return a if a.ndim == 0 else a[..., None]


def _value_of(x: Any) -> Any:
    return x.value if isinstance(x, Dual) else x


def _check_constant(x: Any) -> None:
    # Python bools would silently be numbers; everything else numeric is accepted.
    if isinstance(x, (bool, np.bool_)):
        raise TypeError(f"booleans are not numbers (operand {x!r})")


def _scatter(part: Any, cols: tuple[int, ...], into: tuple[int, ...]) -> Any:
    """``part`` (columns ``cols``) as columns ``into`` (a superset), exact zeros elsewhere."""
    if cols == into:
        return part
    pos = [into.index(c) for c in cols]
    if isinstance(part, Interval):
        shape = (*part.lo.shape[:-1], len(into))
        lo, hi = np.zeros(shape), np.zeros(shape)
        lo[..., pos] = part.lo
        hi[..., pos] = part.hi
        return Interval._make(lo, hi)
    part = np.asarray(part)
    out = np.zeros((*part.shape[:-1], len(into)), dtype=np.result_type(part.dtype, np.float64))
    out[..., pos] = part
    return out


_UNIONS: dict[tuple[tuple[int, ...], tuple[int, ...]], tuple[int, ...]] = {}


def _union(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    key = (a, b)
    u = _UNIONS.get(key)
    if u is None:
        u = tuple(sorted(set(a) | set(b)))
        if len(_UNIONS) > 4096:  # pragma: no cover - many distinct column sets
            _UNIONS.clear()
        _UNIONS[key] = u
    return u


def _aligned(pa: Any, ca: tuple[int, ...], pb: Any, cb: tuple[int, ...]) -> tuple[Any, Any, tuple[int, ...]]:
    """Both partial blocks on the union of their columns (scattered only when they differ)."""
    if ca == cb:
        return pa, pb, ca
    u = _union(ca, cb)
    return _scatter(pa, ca, u), _scatter(pb, cb, u), u


class Dual:
    """A value and its gradient with respect to ``n`` variables (trailing axis of ``grad``).

    Build with ``Dual(value, grad)`` (``grad`` dense, shape ``S + (n,)``); the result is
    an :class:`IntervalDual` when ``value`` is an :class:`Interval`, a
    :class:`FloatDual` otherwise. Plain numbers (float, int, ndarray, Interval) mix
    freely as constants on either side of an operator. Order comparisons are not
    defined (physics code never branches).

    The gradient is stored column-sparse (module docstring): ``cols`` are the indices of
    the variables whose partial derivatives may be nonzero, ``part`` their enclosures
    (trailing axis ``len(cols)``); ``grad`` is the dense gradient, built on access.
    """

    __slots__ = ("_n", "cols", "part", "value")
    __array_ufunc__ = None  # numpy defers to our reflected operators
    __array_priority__ = 30

    value: Any
    part: Any
    cols: tuple[int, ...]
    _n: int

    def __new__(cls, value: Any, grad: Any) -> Dual:
        if cls is Dual:
            cls = IntervalDual if isinstance(value, Interval) or isinstance(grad, Interval) else FloatDual
        return object.__new__(cls)

    def __init__(self, value: Any, grad: Any) -> None:
        if isinstance(value, Dual) or isinstance(grad, Dual):
            raise TypeError("nested duals (higher-order AD) are not supported")
        if isinstance(self, IntervalDual) and not isinstance(value, Interval):
            value = Interval(value)
        shape = np.shape(grad) if not isinstance(grad, Interval) else grad.shape
        if not shape:
            raise ValueError("a dual's gradient needs a trailing axis (one entry per variable)")
        self.value = value
        self.part = grad
        self._n = int(shape[-1])
        self.cols = tuple(range(self._n))

    @staticmethod
    def _of(value: Any, part: Any, cols: tuple[int, ...], n: int) -> Dual:
        """A dual from a value and the partial derivatives for the variables ``cols``."""
        if isinstance(value, Interval) or isinstance(part, Interval):
            d = object.__new__(IntervalDual)
            if not isinstance(value, Interval):
                value = Interval(value)
        else:
            d = object.__new__(FloatDual)
        d.value = value
        d.part = part
        d.cols = cols
        d._n = n
        return d

    def _same(self, value: Any, part: Any) -> Dual:
        """A dual with this one's columns."""
        return Dual._of(value, part, self.cols, self._n)

    def _check_n(self, other: Dual) -> None:
        if other._n != self._n:
            raise ValueError(f"duals over different numbers of variables ({self._n} and {other._n})")

    # -- helpers ---------------------------------------------------------------
    @property
    def grad(self) -> Any:
        """The dense gradient, shape ``S + (n,)``: ``part`` with exact zeros for the other columns."""
        return _scatter(self.part, self.cols, tuple(range(self._n)))

    @grad.setter
    def grad(self, grad: Any) -> None:
        self.__init__(self.value, grad)  # type: ignore[misc]

    @property
    def n(self) -> int:
        """Number of independent variables (length of the gradient's trailing axis)."""
        return self._n

    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape of the value."""
        return tuple(np.shape(self.value)) if not isinstance(self.value, Interval) else self.value.shape

    def __repr__(self) -> str:
        return f"{type(self).__name__}(value={self.value!r}, grad={self.grad!r})"

    def __bool__(self) -> bool:
        raise TypeError("the truth value of a dual number is undefined (physics code never branches)")

    __hash__ = None  # type: ignore[assignment]

    # -- arithmetic ----------------------------------------------------------------
    # Each rule is the dense rule applied to the kept columns (module docstring): the
    # same operations, in the same order, on the same operands.
    def __neg__(self) -> Dual:
        return self._same(-self.value, -self.part)

    def __pos__(self) -> Dual:
        return self

    def __add__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            self._check_n(other)
            pa, pb, cols = _aligned(self.part, self.cols, other.part, other.cols)
            return Dual._of(self.value + other.value, pa + pb, cols, self._n)
        _check_constant(other)
        return self._same(self.value + other, self.part)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            self._check_n(other)
            pa, pb, cols = _aligned(self.part, self.cols, other.part, other.cols)
            return Dual._of(self.value - other.value, pa - pb, cols, self._n)
        _check_constant(other)
        return self._same(self.value - other, self.part)

    def __rsub__(self, other: Any) -> Dual:
        _check_constant(other)
        return self._same(other - self.value, -self.part)

    def __mul__(self, other: Any) -> Dual:
        # (a b)' = a' b + a b'
        if isinstance(other, Dual):
            self._check_n(other)
            ta = self.part * _expand(other.value, self.part)
            tb = other.part * _expand(self.value, other.part)
            ta, tb, cols = _aligned(ta, self.cols, tb, other.cols)
            return Dual._of(self.value * other.value, ta + tb, cols, self._n)
        _check_constant(other)
        return self._same(self.value * other, self.part * _expand(other, self.part))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            # q = a/b, q' = (a' - q b')/b: at every point the true q lies in the value
            # enclosure, so this real identity evaluated on enclosures is an enclosure.
            self._check_n(other)
            q = self.value / other.value
            tb = _expand(q, other.part) * other.part
            pa, tb, cols = _aligned(self.part, self.cols, tb, other.cols)
            return Dual._of(q, (pa - tb) / _expand(other.value, tb), cols, self._n)
        _check_constant(other)
        return self._same(self.value / other, self.part / _expand(other, self.part))

    def __rtruediv__(self, other: Any) -> Dual:
        # (c/b)' = -(c/b) b'/b
        _check_constant(other)
        q = other / self.value
        return self._same(q, -(_expand(q, self.part) * self.part) / _expand(self.value, self.part))

    def __pow__(self, n: Any) -> Dual:
        if isinstance(n, Dual):
            raise TypeError("a dual exponent is not supported; use exp(b*log(a))")
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral):
            if isinstance(n, float) and n.is_integer():
                n = int(n)
            else:
                raise TypeError(f"dual power needs an integer exponent, got {n!r}; use sqrt/exp/log")
        n = int(n)
        if n == 0:
            return self._same(self.value**0, self.part * 0)
        if n == 1:
            return self
        # (a^n)' = n a^(n-1) a'
        return self._same(self.value**n, (n * _expand(self.value ** (n - 1), self.part)) * self.part)

    # -- building blocks for code outside the operators ----------------------------------
    def chain(self, value: Any, slope: Any) -> Dual:
        """The dual of ``g(self)``, given ``value`` enclosing ``g(self.value)`` and ``slope``
        enclosing ``g'`` over it (chain rule: ``slope * self.grad``, the same columns)."""
        return self._same(value, _expand(slope, self.part) * self.part)

    def map_rows(self, f: Callable[[Any], Any]) -> Dual:
        """``f`` applied to the value and to the kept partials (``f`` acts on the leading
        batch axis only, e.g. selecting or scattering rows); the columns are kept, so a
        partial that no operation touched stays the exact zero."""
        return self._same(f(self.value), f(self.part))

    # -- math layer ------------------------------------------------------------------
    def sqrt(self) -> Dual:
        r = numeric.sqrt(self.value)
        return self._same(r, self.part / _expand(2 * r, self.part))

    def exp(self) -> Dual:
        r = numeric.exp(self.value)
        return self._same(r, _expand(r, self.part) * self.part)

    def log(self) -> Dual:
        return self._same(numeric.log(self.value), self.part / _expand(self.value, self.part))

    def sin(self) -> Dual:
        """``sin(u)' = cos(u) u'``."""
        return self._same(numeric.sin(self.value), _expand(numeric.cos(self.value)) * self.part)

    def cos(self) -> Dual:
        """``cos(u)' = -sin(u) u'``."""
        return self._same(numeric.cos(self.value), -(_expand(numeric.sin(self.value)) * self.part))

    def atan(self) -> Dual:
        """``atan(u)' = u' / (1 + u**2)``."""
        v = self.value
        return self._same(numeric.atan(v), self.part / _expand(1 + v**2))

    @staticmethod
    def atan2(y: Any, x: Any) -> Dual:
        """``d atan2(y, x) = (x dy - y dx) / (x**2 + y**2)`` (either argument a dual).

        The dual ``(vx * y - vy * x) / (vx**2 + vy**2)`` (values as constants) carries
        exactly that gradient; its value is replaced by the angle.
        """
        vy = y.value if isinstance(y, Dual) else y
        vx = x.value if isinstance(x, Dual) else x
        slope = (vx * y - vy * x) / (vx**2 + vy**2)
        return slope._same(numeric.atan2(vy, vx), slope.part)

    def abs(self) -> Dual:
        v = self.value
        if isinstance(v, Interval):
            # If a >= 0 on the whole box then |a| == a there and (|a|)' = a' exactly;
            # likewise -a' for a <= 0. Only where a takes both signs is |a| possibly not
            # differentiable: [-1, 1] * a' encloses every one-sided derivative (Clarke).
            s_lo = np.where(v.lo >= 0, 1.0, -1.0)
            s_hi = np.where(v.hi <= 0, -1.0, 1.0)
            s_lo, s_hi = np.minimum(s_lo, s_hi), np.maximum(s_lo, s_hi)
            return self._same(numeric.abs(v), _expand(Interval._make(s_lo, s_hi)) * self.part)
        return self._same(np.abs(v), _expand(np.sign(v)) * self.part)


class IntervalDual(Dual):
    """A :class:`Dual` whose value and gradient are :class:`Interval` enclosures."""

    __slots__ = ()


class FloatDual(Dual):
    """A :class:`Dual` whose value and gradient are floats / numpy arrays."""

    __slots__ = ()


def is_dual(x: Any) -> bool:
    """Whether ``x`` is a :class:`Dual`."""
    return isinstance(x, Dual)


# registration with the math layer: the physics code calls numeric.sqrt(x) etc.
numeric.register_kind(
    IntervalDual,
    numeric.Kind(
        "Dual[Interval]",
        20,
        Dual.sqrt,
        Dual.exp,
        Dual.log,
        Dual.abs,
        # a constant's enclosure [lo, hi] (exact decimal or proved bracket) stays an
        # Interval: sound, and a constant has no gradient.
        lambda lo, hi: Interval._make(np.float64(lo), np.float64(hi)),
        True,
        bounds=lambda d: numeric.bounds(d.value),  # input checks apply to the value
        sin=Dual.sin,
        cos=Dual.cos,
        atan=Dual.atan,
        atan2=Dual.atan2,
    ),
)
numeric.register_kind(
    FloatDual,
    numeric.Kind(
        "Dual[float]",
        20,
        Dual.sqrt,
        Dual.exp,
        Dual.log,
        Dual.abs,
        lambda lo, hi: lo if lo == hi else 0.5 * lo + 0.5 * hi,
        False,
        bounds=lambda d: numeric.bounds(d.value),
        sin=Dual.sin,
        cos=Dual.cos,
        atan=Dual.atan,
        atan2=Dual.atan2,
    ),
)


# ---------------------------------------------------------------------------------
# the contract used by bounds.py and design.py
# ---------------------------------------------------------------------------------


def _batch_shape(x: Any) -> tuple[int, ...]:
    return x.shape if isinstance(x, Interval) else np.shape(x)


def seed(box: Mapping[str, Any], wrt: Sequence[str]) -> dict[str, Any]:
    """A copy of ``box`` whose entries named in ``wrt`` are duals seeded with unit vectors.

    The gradient of variable ``wrt[i]`` is ``e_i`` (exact), broadcast to the common
    batch shape of the seeded values; other entries are passed through unchanged. It is
    stored as the single column ``i`` (ones; the other columns are implicit zeros).
    """
    wrt = list(wrt)
    if len(set(wrt)) != len(wrt):
        raise ValueError(f"wrt names a variable twice: {wrt}")
    missing = [name for name in wrt if name not in box]
    if missing:
        raise KeyError(f"wrt names {missing} are not in the box; box has {sorted(box)}")
    n = len(wrt)
    try:
        shape = np.broadcast_shapes(*(_batch_shape(box[name]) for name in wrt)) if wrt else ()
    except ValueError:
        raise ValueError(
            "the batch shapes of the variables do not broadcast: "
            + ", ".join(f"{name}: {_batch_shape(box[name])}" for name in wrt)
        ) from None
    out = dict(box)
    for i, name in enumerate(wrt):
        x = box[name]
        e = np.ones((*shape, 1))
        if isinstance(x, Interval):
            out[name] = Dual._of(x, Interval._make(e, e.copy()), (i,), n)
        else:
            arr = np.asarray(x, dtype=np.float64)
            if arr.dtype.kind not in "f":  # pragma: no cover - asarray to float64 above
                raise TypeError(f"{name}: unsupported value {x!r}")
            out[name] = Dual._of(arr if arr.ndim else float(arr), e, (i,), n)
    return out


def value_and_gradient(
    f: Callable[[Mapping[str, Any]], Any], box: Mapping[str, Any], wrt: Sequence[str]
) -> tuple[Any, dict[str, Any]]:
    """Value of ``f`` over ``box`` and its partial derivatives with respect to ``wrt``.

    ``box`` maps parameter names to values of one kind (floats / ndarrays, or
    :class:`Interval` s of any batch shape, broadcast together). Returns ``(value,
    {name: df/dname})``: for an interval box, guaranteed enclosures of ``f`` and of each
    partial derivative over the whole box (module docstring), vectorised over the batch
    shape; for a float box, the value and the exact-arithmetic gradient up to rounding.
    A variable that ``f`` never combines with anything gets the exact zero (``[0, 0]``).
    Units: ``df/dname`` is in (unit of f)/(unit of name).
    """
    wrt = list(wrt)
    out = f(seed(box, wrt))
    if isinstance(out, Dual):
        value, part = out.value, out.part
        shape = _batch_shape(value)
        where = {c: k for k, c in enumerate(out.cols)}
        interval = isinstance(part, Interval)
        grads = {}
        for i, name in enumerate(wrt):
            k = where.get(i)
            if k is None:  # no operation touched this column: exactly zero
                if interval:
                    g: Any = Interval._make(np.zeros(shape), np.zeros(shape))
                else:
                    g = np.zeros(shape) if shape else 0.0
            elif interval:
                g = part[..., k]
                g = Interval._make(np.broadcast_to(g.lo, shape), np.broadcast_to(g.hi, shape))
            else:
                g = np.broadcast_to(np.asarray(part)[..., k], shape)
                g = g if np.ndim(g) else float(g)
            grads[name] = g
        return value, grads
    # f does not depend on the variables: its gradient is exactly zero.
    shape = _batch_shape(out)
    if isinstance(out, Interval):
        zero: Any = Interval._make(np.zeros(shape), np.zeros(shape))
    else:
        zero = np.zeros(shape) if shape else 0.0
    return out, {name: zero for name in wrt}


def mean_value_form(
    fc: Interval, g_lo: np.ndarray, g_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray
) -> Interval:
    """The mean-value (centred) form ``f(c) + sum_j G_j ([lo_j, hi_j] - c_j)``: an
    enclosure of ``f`` over each box ``[lo, hi]`` (rows of the ``(m, k)`` float arrays).

    ``fc`` (``(m,)``): an enclosure of ``f(c)`` at a point ``c`` of each box (any point:
    the centre only affects tightness; ``c`` must lie in ``[lo, hi]``). ``[g_lo, g_hi]``
    (``(m, k)``): enclosures of ``df/dx_j`` on a convex set holding the box (e.g. from
    :func:`value_and_gradient` on the box or on a box containing it; an unknown partial
    is ``[-inf, inf]``; a NaN bound makes that row's result NaN, which the caller must
    read as "no enclosure"). Units: ``f``'s.

    Sound: for ``x`` in the box, ``f(x) - f(c) = sum_j df/dx_j(xi) (x_j - c_j)`` with
    ``xi`` on the segment ``[c, x]``, inside the convex set, so each term lies in
    ``G_j ([lo_j, hi_j] - c_j)``; the kernel rounds every subtraction, product and sum
    outward. A column thin on every row (``lo_j = hi_j``, hence ``c_j = lo_j``) adds the
    exact 0 and is skipped (its enclosure may then be unbounded). The terms are added
    column by column, left to right, onto ``fc`` (one order, so that a caller's results
    do not depend on the batch). The one implementation of the form, for the paving's
    centred faces (:mod:`robustpiezo.paving.classify`) and the bound engine's
    mean-value lower bounds (its ``.lo``).
    """
    cols = np.flatnonzero((lo < hi).any(axis=0))
    if not cols.size:
        return fc
    # the differences and products of every wide column in one kernel call each
    # (elementwise: the floats of a column-by-column loop), then the sums in order
    dz = Interval._make(lo[:, cols], hi[:, cols]) - c[:, cols]
    terms = Interval._make(g_lo[:, cols], g_hi[:, cols]) * dz
    acc = fc
    for t in range(cols.size):
        acc = acc + terms[:, t]
    return acc
